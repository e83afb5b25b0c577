"""Benchmarks of `blur_equirect`: the equirect engine (exact, auto) against the old cube round trip, and goals.

`run_equirect_benchmark` measures `blur_equirect` on equirects from 1024 x 512
to 8192 x 4096 against the continuous cap mean of the source equirect
(`equirect_exact_values`, which tests/test_equirect.py checks against an
independent brute force to 1e-8); `equirect_table` reports it, `measure_goals`
measures the engine's speed goals. The cube methods' bench is
`cubefilt_core.tools.bench`, whose sampling rule (`_sampled_seconds`) the cube
round trip uses too.
"""

from __future__ import annotations

import time

import numpy as np

from ..blur import blur_cube
from ..metrics import relative_l1
from ..resample import equirect_to_cube
from .bench import BenchRow, _sampled_seconds, _timed

__all__ = ["CMFT_SECONDS", "EQUIRECT_CONFIGS", "equirect_table", "measure_goals", "run_equirect_benchmark"]


#: (width, alpha) of the equirect benchmark: the source enlarged (nearest) or halved to that width.
EQUIRECT_CONFIGS: tuple[tuple[int, float], ...] = (
    (1024, 2.0), (1024, 4.0), (1024, 15.0), (1024, 40.0), (2048, 15.0), (4096, 4.0), (8192, 1.0), (8192, 15.0),
)

#: `blur_equirect` settings of the equirect benchmark: (label, method, options); "cube round trip" is
#: equirect -> cube at N = W / 4 -> the cube engine's exact -> equirect, the path before the equirect engine.
EQUIRECT_SETTINGS: tuple[tuple[str, str, dict], ...] = (
    ("exact", "exact", {}),
    ("auto tol=0.005", "auto", {}),
    ("auto tol=0.02", "auto", {"tolerance": 0.02}),
    ("cube round trip (exact)", "cube", {}),
)


def _equirect_at_width(img: np.ndarray, width: int) -> np.ndarray:
    """`img` halved (exact solid-angle means) or enlarged (nearest: the same sky, more pixels) to `width`."""
    from ..resample import downsample_equirect

    while img.shape[1] > width:
        img = downsample_equirect(img)
    factor = width // img.shape[1]
    return img if factor == 1 else np.repeat(np.repeat(img, factor, axis=0), factor, axis=1)


def _cube_round_trip(img: np.ndarray, alpha: float, rows: np.ndarray, cols: np.ndarray, budget_s: float,
                     ) -> tuple[np.ndarray, float, bool]:
    """The old path's values at (rows, cols), its seconds, and whether they are extrapolated.

    equirect -> cube at N = W / 4 -> `blur_cube` exact -> equirect. When the
    filter's predicted time exceeds the budget, only the texels the check
    pixels' bilinear lookups read are filtered, and the filter's full time is
    extrapolated from two samples of texel blocks (as `run_benchmark` does).
    """
    from ..blur import default_face_size
    from ..geometry import equirect_directions
    from ..region import upsampling_support_mask
    from ..resample import cube_to_equirect, sample_cube

    height, width = img.shape[:2]
    n = default_face_size(width)
    start = time.perf_counter()
    faces = equirect_to_cube(img, n)
    t_to_cube = time.perf_counter() - start
    predicted = _sampled_seconds(faces, alpha, "exact", {}).seconds
    if predicted <= budget_s:
        blurred, t_filter = _timed(faces, alpha, "exact", {})
        start = time.perf_counter()
        values = cube_to_equirect(blurred, width, height)[rows, cols]
        return values, t_to_cube + t_filter + time.perf_counter() - start, False
    dirs = equirect_directions(width, height)[rows, cols]
    from ..geometry import directions_to_face_st

    face, s, t = directions_to_face_st(dirs)
    mask = np.zeros((6, n, n), dtype=bool)
    mask[
        face, np.clip(((t + 1) * n / 2).astype(int), 0, n - 1), np.clip(((s + 1) * n / 2).astype(int), 0, n - 1)
    ] = True
    blurred = blur_cube(faces, alpha, "exact", where=upsampling_support_mask(mask, n))
    values = sample_cube(blurred, dirs)
    # the resampling back costs about as much as the way in
    return values, t_to_cube + predicted + t_to_cube, True


def run_equirect_benchmark(
    images: dict[str, np.ndarray],
    configs: tuple[tuple[int, float], ...] = EQUIRECT_CONFIGS,
    *,
    samples: int = 150,
    budget_s: float = 60.0,
    settings: tuple = EQUIRECT_SETTINGS,
    log=print,
) -> list[BenchRow]:
    """Time and error of `blur_equirect` settings on every (image, width, alpha).

    Parameters
    ----------
    images : dict of name -> (H, W, C) ndarray
        Equirect sources, halved or enlarged (nearest) to each configured width.
    configs : sequence of (width, alpha_deg)
    samples : int
        Random pixels (fixed seed) the error is measured on, against the
        continuous cap mean of the source equirect (`equirect_exact_values`).
    budget_s : float
        The cube round trip's filter, when predicted to take longer, runs only
        where the check needs it and its full time is extrapolated.
    settings : tuple of (label, method, options)
        ``method`` "cube" is the cube round trip.
    log : callable
        Receives one line of progress per run.

    Returns
    -------
    list of BenchRow
        With ``grid="equirect"`` and the width as ``size``.
    """
    from ..blur import blur_equirect
    from ..filters import equirect_exact_values
    from ..geometry import equirect_solid_angles

    rows_out = []
    for name, source in images.items():
        for width, alpha in configs:
            img = _equirect_at_width(source, width).astype(np.float32)
            height = img.shape[0]
            rng = np.random.default_rng(1)
            rows, cols = rng.integers(0, height, samples), rng.integers(0, width, samples)
            reference = equirect_exact_values(img, alpha, rows, cols)
            omega = equirect_solid_angles(width, height)[rows]
            for label, method, options in settings:
                extrapolated = False
                if method == "cube":
                    values, seconds, extrapolated = _cube_round_trip(img, alpha, rows, cols, budget_s)
                else:
                    start = time.perf_counter()
                    out = blur_equirect(img, alpha, method, **options)
                    seconds = time.perf_counter() - start
                    values = out[rows, cols]
                    del out
                error = relative_l1(values, reference, omega)
                rows_out.append(BenchRow(name, width, alpha, label, method, seconds, error, extrapolated,
                                         grid="equirect"))
                log(f"{name} {width}x{height} alpha={alpha:g} {label:24s} {seconds:8.2f} s"
                    f"{' (extrapolated)' if extrapolated else ''}  rel L1 {error:.2e}")
    return rows_out


def equirect_table(rows: list[BenchRow]) -> str:
    """Markdown table of `run_equirect_benchmark` rows, with each setting's speed-up over the cube round trip."""
    lines = [
        "| image | size | α | method | seconds | speed-up vs cube round trip | rel. L1 error |",
        "|---|---|---|---|---|---|---|",
    ]
    cube = {(r.image, r.size, r.alpha): r.seconds for r in rows if r.method == "cube"}
    for r in rows:
        key = (r.image, r.size, r.alpha)
        ratio = cube.get(key, float("nan")) / r.seconds if r.seconds > 0 else float("inf")
        mark = "≈" if r.extrapolated else ""
        lines.append(f"| {r.image} | {r.size} x {r.size // 2} | {r.alpha:g} | {r.label} | "
                     f"{mark}{r.seconds:.2f} | {ratio:.3g} | {r.error:.2e} |")
    return "\n".join(lines)


#: cmft (two workers, face 256) on the forest's 1024 x 512 at alpha 24: seconds, as docs/bench.md gives them.
CMFT_SECONDS = 7.9


def measure_goals(img: np.ndarray, log=print) -> list[dict]:
    """The equirect engine's speed goals, measured on equirect `img` (the bundled forest, 1024 x 512).

    1. 1024 x 512, alpha 4 and 15: exact on the equirect grid against the cube
       round trip (`blur_cube` exact at N = 256 plus both resamplings): time
       ratio and both errors (against the continuous cap mean of the source).
    2. 1024 x 512, alpha 24, exact with two threads, against cmft's time
       for the same job (`CMFT_SECONDS`; measured: docs/bench.md).
    3. 8192 x 4096 (the example enlarged 8 x, nearest), alpha 15, auto end to
       end: seconds, measured error, peak memory above the input (tracemalloc).
    4. 8192 x 4096, alpha 1, exact with two threads: the whole sky, and a
       camera region of about 10 % of the sky.

    The accuracy goal (against the independent brute force of tests/) is
    measured by ``docs/equirect_measure.py accuracy``. Returns one dict per
    measurement: name, seconds, and extra figures.
    """
    import tracemalloc

    from ..blur import blur_equirect
    from ..filters import equirect_exact_values
    from ..geometry import equirect_solid_angles

    rows = []
    img = img.astype(np.float32)
    height, width = img.shape[:2]
    rng = np.random.default_rng(1)
    pr, pc = rng.integers(0, height, 150), rng.integers(0, width, 150)
    omega = equirect_solid_angles(width, height)[pr]
    for alpha in (4.0, 15.0):
        reference = equirect_exact_values(img, alpha, pr, pc)
        start = time.perf_counter()
        exact = blur_equirect(img, alpha, "exact")
        t_exact = time.perf_counter() - start
        cube, t_cube, _ = _cube_round_trip(img, alpha, pr, pc, budget_s=1e9)
        e_exact, e_cube = relative_l1(exact[pr, pc], reference, omega), relative_l1(cube, reference, omega)
        rows.append(dict(name=f"1024x512, α={alpha:g}: exact vs cube round trip", seconds=t_exact,
                         ratio=t_cube / t_exact, error=e_exact, cube_error=e_cube, cube_seconds=t_cube))
        log(f"goal 1: alpha {alpha:g}: exact {t_exact:.2f} s (error {e_exact:.1e}), cube round trip {t_cube:.1f} s "
            f"(error {e_cube:.1e}): {t_cube / t_exact:.0f}x faster (goal >= 20x at lower error)")
    start = time.perf_counter()
    blur_equirect(img, 24.0, "exact", threads=2)
    t24 = time.perf_counter() - start
    rows.append(dict(name="1024x512, α=24: exact, 2 threads", seconds=t24, ratio=CMFT_SECONDS / t24))
    log(f"goal 2: alpha 24, two threads: {t24:.2f} s = 1/{CMFT_SECONDS / t24:.0f} of cmft's {CMFT_SECONDS:g} s "
        "(goal <= 1/8)")
    big = np.repeat(np.repeat(img, 8, axis=0), 8, axis=1)
    start = time.perf_counter()
    _, info = blur_equirect(big, 15.0, "auto", return_info=True)
    t8k = time.perf_counter() - start
    # the peak in a second run: tracing every allocation made this one about 4x slower
    tracemalloc.start()
    blur_equirect(big, 15.0, "auto")
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rows.append(dict(name="8192x4096, α=15: auto end to end", seconds=t8k, error=info.measured_error,
                     work_size=info.work_size, peak_bytes=peak))
    log(f"goal 3: 8192x4096 auto alpha 15: {t8k:.1f} s, measured error {info.measured_error:.1e} at "
        f"{info.work_size} x {info.work_size // 2}, peak {peak / 1e9:.2f} GB above the input (goal 5 s, 0.5 %, 3 GB)")
    for label, where in (("whole sky", None), ("camera region", ((1.0, 0.0, 0.2), 37.0))):
        start = time.perf_counter()
        _, info = blur_equirect(big, 1.0, "exact", threads=2, where=where, return_info=True)
        seconds = time.perf_counter() - start
        rows.append(dict(name=f"8192x4096, α=1: exact, 2 threads, {label}", seconds=seconds,
                         fraction=info.computed_fraction))
        log(f"goal 4: 8192x4096 exact alpha 1, {label} ({info.computed_fraction:.0%} of the sky): {seconds:.1f} s "
            f"(goal {'30' if where is None else '4'} s)")
    return rows
