"""Benchmarks: wall time and accuracy of each method on real HDRIs.

`run_benchmark` measures time against error (relative L1 against the brute-force continuous cap
integral of `cubefilt_core.reference`, on a random sample of texels) and
`error_table` / `plot_time_vs_error` report it. Timings on a shared machine are
noisy: compare methods as ratios within one run, and quote the machine
(`machine_description`).
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

from .blur import blur_cube
from .metrics import relative_l1, sample_texels
from .reference import continuous_cap_mean
from .resample import equirect_to_cube

__all__ = [
    "EXAMPLE_HDRI",
    "PAPER_TABLE1",
    "machine_description",
    "run_benchmark",
    "error_table",
    "plot_time_vs_error",
    "measure_goals",
]

#: The paper's Table 1: (face size, alpha) -> seconds per face for ФУМ, БМ, ИР
#: on an Intel i7-3630QM.
PAPER_TABLE1: dict[tuple[int, float], tuple[float, float, float]] = {
    (512, 15.0): (14, 16, 0.5),
    (512, 25.0): (37, 27, 0.6),
    (1024, 10.0): (97, 69, 2.5),
    (1024, 15.0): (229, 120, 3),
    (1024, 25.0): (668, 218, 4),
    (2048, 10.0): (1625, 537, 17),
    (2048, 15.0): (3817, 982, 22),
}

#: The bundled example: Blender's CC0 "forest" studio HDRI, 1024 x 512.
EXAMPLE_HDRI = Path(__file__).parent / "data" / "forest.exr"


def machine_description() -> str:
    """One line naming the CPU, core count and Python/NumPy versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, NumPy {np.__version__}"


#: Method settings the benchmark runs: (label, method, options).
BENCH_SETTINGS: tuple[tuple[str, str, dict], ...] = (
    ("angular", "angular", {}),
    ("block", "block", {}),
    ("imitation", "imitation", {}),
    ("exact subrows=1", "exact", {"subrows": 1}),
    ("exact", "exact", {}),
    ("auto tol=0.02", "auto", {"tolerance": 0.02}),
    ("auto tol=0.005", "auto", {"tolerance": 0.005}),
)

#: Methods whose cost is per output texel, so a `where` sample can be timed and
#: extrapolated when a full run would be too slow.
_SAMPLEABLE = ("angular", "block", "exact")


def _timed(faces: np.ndarray, alpha: float, method: str, options: dict, where=None) -> tuple[np.ndarray, float]:
    start = time.perf_counter()
    out = blur_cube(faces, alpha, method, where=where, **options)
    return out, time.perf_counter() - start


def run_benchmark(
    images: dict[str, np.ndarray],
    configs: list[tuple[int, float]],
    *,
    samples: int = 300,
    subsamples: int | None = None,
    budget_s: float = 60.0,
    settings: tuple = BENCH_SETTINGS,
    log=print,
) -> list[dict]:
    """Time and error of every method setting on every (image, face size, alpha).

    Parameters
    ----------
    images : dict of name -> (H, W, C) ndarray
        Equirect sources; each (N, alpha) gets a float32 cube via `equirect_to_cube`.
    configs : list of (N, alpha_deg)
    samples : int
        Random texels (fixed seed) the error is measured on.
    subsamples : int, optional
        Sub-texels per axis of the reference in texels the cap's edge cuts;
        default 64 for N <= 128, 32 for N <= 512, 16 above.
    budget_s : float
        A per-texel method whose full run is predicted to take longer is timed on
        two samples of texels instead and its full time extrapolated (linear in
        the texel count: setup plus per-texel cost).
    settings : tuple of (label, method, options)
    log : callable
        Receives one line of progress per run.

    Returns
    -------
    list of dict
        image, size, alpha, label, method, seconds, extrapolated (bool), error.
    """
    rows = []
    for name, img in images.items():
        for n, alpha in configs:
            faces = equirect_to_cube(img, n).astype(np.float32)
            check = sample_texels(n, samples, seed=1)
            dirs = np.broadcast_to(_face_dirs(n), (6, n, n, 3))[check]
            start = time.perf_counter()
            # sub-texel centre counting errs ~ (sub-texel / cap radius): finer for small N
            k = subsamples or (64 if n <= 128 else 32 if n <= 512 else 16)
            reference = continuous_cap_mean(faces, alpha, dirs, k)
            log(f"{name} N={n} alpha={alpha:g}: reference ({k}x{k} sub-texels) on {int(check.sum())} texels "
                f"in {time.perf_counter() - start:.1f} s")
            omega = np.broadcast_to(_omega(n), (6, n, n))[check]
            for label, method, options in settings:
                extrapolated = False
                if method in _SAMPLEABLE:
                    # cost = setup + per-texel work: time two sets of whole 16 x 16 blocks
                    t_small = _timed(faces, alpha, method, options, where=_random_blocks(n, 4, seed=3))[1]
                    t_big = _timed(faces, alpha, method, options, where=_random_blocks(n, 36, seed=4))[1]
                    small, big = _random_blocks(n, 4, seed=3).sum(), _random_blocks(n, 36, seed=4).sum()
                    per_texel = max(t_big - t_small, 0.0) / max(int(big - small), 1)
                    predicted = t_small + per_texel * (6 * n * n - int(small))
                    # small samples stay in cache: the full run was measured up to
                    # 5x slower than predicted (angular, N = 1024), so run whole
                    # only what is well inside the budget
                    if 3.0 * predicted > budget_s:
                        # angular's tiles make a sparse sample cost nearly a full run;
                        # block gives the same values (equal to rounding, tested)
                        value_method = "block" if method == "angular" else method
                        values = _timed(faces, alpha, value_method, options, where=check)[0][check]
                        seconds, extrapolated = predicted, True
                    else:
                        out, seconds = _timed(faces, alpha, method, options)
                        values = out[check]
                else:
                    out, seconds = _timed(faces, alpha, method, options)
                    values = out[check]
                error = relative_l1(values, reference, omega)
                rows.append(dict(image=name, size=n, alpha=alpha, label=label, method=method,
                                 seconds=seconds, extrapolated=extrapolated, error=error))
                log(f"  {label:16s} {seconds:9.2f} s{' (extrapolated)' if extrapolated else ''}  rel L1 {error:.2e}")
    return rows


def _random_blocks(n: int, count: int, seed: int, size: int = 16) -> np.ndarray:
    """Mask of `count` random aligned size x size blocks of a face-size-n cube (fewer if small)."""
    per_face = -(-n // size)
    total = 6 * per_face * per_face
    picks = np.random.default_rng(seed).choice(total, size=min(count, total), replace=False)
    mask = np.zeros((6, per_face * size, per_face * size), dtype=bool)
    f, rest = np.divmod(picks, per_face * per_face)
    by, bx = np.divmod(rest, per_face)
    for face, y, x in zip(f, by, bx):
        mask[face, y * size : (y + 1) * size, x * size : (x + 1) * size] = True
    return mask[:, :n, :n]


def _face_dirs(n: int) -> np.ndarray:
    from .geometry import face_directions

    return face_directions(n)


def _omega(n: int) -> np.ndarray:
    from .geometry import texel_solid_angles

    return texel_solid_angles(n)


def error_table(rows: list[dict]) -> str:
    """Markdown table of `run_benchmark` rows, with the paper's Table 1 beside it.

    Times are for the whole cube (6 faces); "≈" marks a time extrapolated from
    a sample of texels. The paper's column gives its seconds per face × 6.
    """
    lines = [
        "| image | N | α | method | seconds | speed-up vs angular | rel. L1 error | paper (6 faces, s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    angular = {(r["image"], r["size"], r["alpha"]): r["seconds"] for r in rows if r["method"] == "angular"}
    paper_column = {"angular": 0, "block": 1, "imitation": 2}
    for r in rows:
        key = (r["image"], r["size"], r["alpha"])
        ratio = angular.get(key, float("nan")) / r["seconds"] if r["seconds"] > 0 else float("inf")
        paper = PAPER_TABLE1.get((r["size"], float(r["alpha"])))
        paper_cell = f"{6 * paper[paper_column[r['method']]]:g}" if paper and r["method"] in paper_column else ""
        mark = "≈" if r["extrapolated"] else ""
        lines.append(
            f"| {r['image']} | {r['size']} | {r['alpha']:g} | {r['label']} | {mark}{r['seconds']:.2f} | "
            f"{ratio:.2g} | {r['error']:.2e} | {paper_cell} |"
        )
    return "\n".join(lines)


def plot_time_vs_error(rows: list[dict], path: str | Path) -> None:
    """Log-log plot of time against error, one panel per (image, N, alpha).

    One marker per method setting (hollow when the time is extrapolated); the
    Pareto front (no other setting both faster and more accurate) is a line.
    Needs matplotlib.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(dict.fromkeys((r["image"], r["size"], r["alpha"]) for r in rows))
    cols = min(4, len(keys))
    nrows = -(-len(keys) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.6 * nrows), squeeze=False)
    labels = list(dict.fromkeys(r["label"] for r in rows))
    markers = dict(zip(labels, "osD^v<>pX*h"))
    colours = dict(zip(labels, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 2))
    for ax, key in zip(axes.flat, keys):
        sub = [r for r in rows if (r["image"], r["size"], r["alpha"]) == key]
        for r in sub:
            ax.scatter(r["seconds"], max(r["error"], 1e-7), marker=markers[r["label"]], s=50,
                       facecolors="none" if r["extrapolated"] else colours[r["label"]],
                       edgecolors=colours[r["label"]], label=r["label"])
        front = sorted(sub, key=lambda r: r["seconds"])
        best, pareto = float("inf"), []
        for r in front:
            if r["error"] < best:
                best = r["error"]
                pareto.append(r)
        ax.plot([r["seconds"] for r in pareto], [max(r["error"], 1e-7) for r in pareto], "k--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{key[0]}, N = {key[1]}, α = {key[2]:g}°", fontsize=10)
        ax.set_xlabel("seconds (whole cube)")
        ax.set_ylabel("relative L1 error")
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    handles, names = axes.flat[0].get_legend_handles_labels()
    unique = dict(zip(names, handles))
    fig.legend(unique.values(), unique.keys(), loc="lower center", ncol=len(unique), fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def measure_goals(img: np.ndarray, log=print) -> list[dict]:
    """The exact-filter issue's four goals, measured on equirect `img` (the bundled forest).

    1. exact vs angular at N = 96, alpha = 25 (time ratio).
    2. exact at N = 512, alpha = 24 with 1 and 2 threads (cmft: 160 s / 82 s).
    3. auto at N = 1024, alpha = 15 vs exact at N = 256 (time ratio, measured error).
    4. blur_equirect auto of an 8192 x 4096 equirect (the example enlarged 8x,
       nearest), alpha = 15: seconds and measured error (peak memory: run under
       ``/usr/bin/time -v``).

    Returns one dict per measurement: name, seconds, and extra figures.
    """
    from .blur import blur_equirect

    rows = []

    def cube(n: int) -> np.ndarray:
        return equirect_to_cube(img, n).astype(np.float32)

    f96 = cube(96)
    _, t_angular = _timed(f96, 25.0, "angular", {})
    _, t_exact = _timed(f96, 25.0, "exact", {})
    rows.append(dict(name="N=96, α=25: angular / exact", seconds=t_exact, ratio=t_angular / t_exact, angular=t_angular))
    log(f"goal 1: angular {t_angular:.2f} s, exact {t_exact:.2f} s: exact {t_angular / t_exact:.1f}x faster")
    f512 = cube(512)
    for threads in (1, 2):
        _, t = _timed(f512, 24.0, "exact", {"threads": threads})
        rows.append(dict(name=f"N=512, α=24: exact, {threads} thread(s)", seconds=t))
        log(f"goal 2: exact N=512 alpha=24 threads={threads}: {t:.1f} s (cmft: {160 if threads == 1 else 82} s)")
    del f512
    f256 = cube(256)
    _, t256 = _timed(f256, 15.0, "exact", {})
    del f256
    f1024 = cube(1024)
    start = time.perf_counter()
    _, info = blur_cube(f1024, 15.0, "auto", return_info=True)
    t1024 = time.perf_counter() - start
    del f1024
    rows.append(dict(name="N=1024, α=15: auto vs exact at N=256", seconds=t1024, ratio=t1024 / t256,
                     error=info.measured_error, work_size=info.plan.work_size))
    log(f"goal 3: auto N=1024: {t1024:.1f} s = {t1024 / t256:.2f}x exact at 256 ({t256:.1f} s); "
        f"measured error {info.measured_error:.2e} at work size {info.plan.work_size}")
    big = np.repeat(np.repeat(img, 8, axis=0), 8, axis=1)
    start = time.perf_counter()
    _, info = blur_equirect(big, 15.0, "auto", return_info=True)
    t8k = time.perf_counter() - start
    rows.append(dict(name="8192x4096 equirect, α=15: auto end to end", seconds=t8k, error=info.measured_error,
                     work_size=info.plan.work_size))
    log(f"goal 4: 8192x4096 auto: {t8k:.1f} s, measured error {info.measured_error:.2e} at work size {info.plan.work_size}")
    return rows
