"""Measurements of the equirect engine (`cubefilt_core.filters._equirect`) behind docs/equirect.md.

Subcommands (each prints a markdown table):

- ``accuracy``: relative L1 (solid-angle weighted) of `blur_equirect` exact
  and auto (default) and of the old cube round trip (equirect -> cube at
  N = W / 4 -> the cube engine's exact -> equirect), against the continuous
  cap mean of the source computed by the independent brute force of
  tests/reference.py (`ref_equirect_cap_mean`, written from SPEC alone), on
  PIXELS random pixels of each of Blender's eight studio HDRIs, alpha 2, 4,
  15, 40; with the wall time of each, and auto's error against exact over
  every pixel (its error sits on the rims of bright sources' bokeh disks,
  which a uniform sample of pixels mostly misses).
- ``quadrature``: the engine's integration choices (Gauss-Legendre points
  per piece of the cap's boundary, equal azimuth steps) against a converged
  run, and the issue's prototype rule (the midpoint of 4 sub-bands per input
  row, no kernel) for scale; one HDRI, several alpha.
- ``auto``: the error of exact on the image halved k times and enlarged,
  against exact at full resolution, by the cap radius r in working pixels:
  the table `planner.pixels_per_radius` rests on.
- ``speed``: seconds of exact at 1024 x 512 (1 and 2 threads), exact at
  8192 x 4096 at alpha = 1 (the whole sky and a 10 % camera region), and
  auto at 8192 x 4096, alpha = 15 (the example enlarged 8 x, nearest).

Run: ``.venv/bin/python docs/equirect_measure.py accuracy|quadrature|auto|speed``.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import cubefilt_core as cf  # noqa: E402
from cubefilt_core.data import EXAMPLE_HDRI  # noqa: E402
from cubefilt_core.filters import _equirect, _equirect_kernel  # noqa: E402
from cubefilt_core.imageio import read_image  # noqa: E402
from cubefilt_core.metrics import relative_l1  # noqa: E402
from cubefilt_core.resample import downsample_equirect, upsample_equirect  # noqa: E402
from cubefilt_core.tools.bench import machine_description

PIXELS = 150
ALPHAS = (2.0, 4.0, 15.0, 40.0)


def studio_hdris() -> dict[str, np.ndarray]:
    from reference import ref_hdri_path

    names = ("city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset")
    return {name: np.maximum(read_image(ref_hdri_path(name))[0], 0.0) for name in names}


def timed(fn):
    start = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - start


def accuracy() -> None:
    from reference import ref_equirect_cap_mean

    print("| image | α | exact error | exact s | default (auto) error | auto, whole image | auto s "
          "| cube round trip error | cube s |")
    print("|---|---|---|---|---|---|---|---|---|")
    summary: dict[str, list[float]] = {"exact": [], "auto": [], "cube": []}
    for name, img in studio_hdris().items():
        height, width = img.shape[:2]
        rng = np.random.default_rng(1)
        rows, cols = rng.integers(0, height, PIXELS), rng.integers(0, width, PIXELS)
        omega = cf.equirect_solid_angles(width, height)[rows]
        for alpha in ALPHAS:
            ref = ref_equirect_cap_mean(img, alpha, rows, cols)
            exact, t_exact = timed(lambda: cf.blur_equirect(img, alpha, "exact"))
            auto, t_auto = timed(lambda: cf.blur_equirect(img, alpha))

            def cube_round_trip():
                faces = cf.equirect_to_cube(img, cf.default_face_size(width))
                return cf.cube_to_equirect(cf.blur_cube(faces, alpha, "exact"), width, height)

            cube, t_cube = timed(cube_round_trip)
            errors = {key: relative_l1(out[rows, cols], ref, omega) for key, out in
                      (("exact", exact), ("auto", auto), ("cube", cube))}
            # auto's error is concentrated on the rims of bright sources' bokeh disks, which a uniform
            # sample mostly misses: also against exact (checked above) over every pixel
            whole = relative_l1(auto, exact, np.broadcast_to(cf.equirect_solid_angles(width, height)[:, None],
                                                            (height, width)))
            for key, value in errors.items():
                summary[key].append(value)
            print(f"| {name} | {alpha:g} | {errors['exact']:.1e} | {t_exact:.2f} | {errors['auto']:.1e} | "
                  f"{whole:.1e} | {t_auto:.2f} | {errors['cube']:.1e} | {t_cube:.1f} |", flush=True)
    for key, values in summary.items():
        print(f"\n{key}: mean {np.mean(values):.2e}, worst {np.max(values):.2e} over {len(values)} runs")
    print(f"\n{PIXELS} random pixels per run. Machine: {machine_description()}.")


def prototype_midpoint(img: np.ndarray, alpha: float, sub_bands: int = 4) -> np.ndarray:
    """The issue's prototype rule: each input row as `sub_bands` bands, each sampled at its middle latitude.

    For output row i and a band between latitudes phi0 > phi1 sampled at phi,
    w (F(x + d) - F(x - d)), w = sin(phi0) - sin(phi1), F the row's periodic
    prefix sum interpolated linearly, d = Delta(phi) W / (2 pi) from SPEC's
    cos Delta formula; normalised by the weight summed.
    """
    height, width, _ = img.shape
    theta = math.radians(alpha) / 2.0
    x = img.astype(np.float64)
    prefix = np.concatenate([np.zeros((height, 1, x.shape[2])), np.cumsum(x, axis=1)], axis=1)
    total = prefix[:, -1:]
    cols = np.arange(width) + 0.5
    out = np.empty_like(x)

    def at(row: int, pos: np.ndarray) -> np.ndarray:  # F continued periodically
        q, rem = np.divmod(pos, width)
        i = np.floor(rem).astype(int)
        f = (rem - i)[:, None]
        nxt = np.minimum(i + 1, width)
        return prefix[row, i] * (1 - f) + prefix[row, nxt] * f + q[:, None] * total[row]

    for i in range(height):
        lat_i = math.pi / 2 - (i + 0.5) * math.pi / height
        num, den = np.zeros((width, x.shape[2])), 0.0
        for r in range(height):
            top = math.pi / 2 - r * math.pi / height
            for b in range(sub_bands):
                lat0 = top - b * math.pi / height / sub_bands
                lat1 = lat0 - math.pi / height / sub_bands
                lat = 0.5 * (lat0 + lat1)
                c = (math.cos(theta) - math.sin(lat_i) * math.sin(lat)) / (math.cos(lat_i) * math.cos(lat))
                if c >= 1.0:
                    continue
                d = width / 2 if c <= -1.0 else math.acos(c) * width / (2 * math.pi)
                w = math.sin(lat0) - math.sin(lat1)
                num += w * (at(r, cols + d) - at(r, cols - d))
                den += w * 2 * d
        out[i] = num / den
    return out


def quadrature() -> None:
    img = np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0).astype(np.float64)[::4, ::4]  # 256 x 128: the prototype is slow
    height, width = img.shape[:2]
    omega = np.broadcast_to(cf.equirect_solid_angles(width, height)[:, None], (height, width))
    rules = ((3, 4), (3, 16), (5, 4), (5, 16), (8, 16), (5, 64))
    print(f"forest halved twice ({width} x {height}); error against 12 points x 128 azimuth steps, whole image\n")
    print("| α | " + " | ".join(f"{p} pts x {s} steps" for p, s in rules) + " | prototype: 4 midpoint sub-bands |")
    print("|---|" + "---|" * (len(rules) + 1))
    saved = (_equirect_kernel._GL_NODES, _equirect_kernel._GL_WEIGHTS, _equirect_kernel._AZIMUTH_STEPS)
    try:
        for alpha in (2.0, 8.0, 30.0, 90.0):
            _equirect_kernel._GL_NODES, _equirect_kernel._GL_WEIGHTS = np.polynomial.legendre.leggauss(12)
            _equirect_kernel._AZIMUTH_STEPS = 128
            best = _equirect.equirect_exact_filter(img, alpha)
            cells = []
            for points, steps in rules:
                _equirect_kernel._GL_NODES, _equirect_kernel._GL_WEIGHTS = np.polynomial.legendre.leggauss(points)
                _equirect_kernel._AZIMUTH_STEPS = steps
                out, seconds = timed(lambda: _equirect.equirect_exact_filter(img, alpha, threads=1))
                cells.append(f"{relative_l1(out, best, omega):.1e} ({seconds:.2f} s)")
            proto, seconds = timed(lambda: prototype_midpoint(img, alpha))
            cells.append(f"{relative_l1(proto, best, omega):.1e} ({seconds:.1f} s)")
            print(f"| {alpha:g} | " + " | ".join(cells) + " |", flush=True)
    finally:
        _equirect_kernel._GL_NODES, _equirect_kernel._GL_WEIGHTS, _equirect_kernel._AZIMUTH_STEPS = saved
    print(f"\nMachine: {machine_description()}.")


def auto_table() -> None:
    print("| image | α | working size | r (pixels) | error |")
    print("|---|---|---|---|---|")
    for name, img in studio_hdris().items():
        img = img.astype(np.float64)
        height, width = img.shape[:2]
        omega = np.broadcast_to(cf.equirect_solid_angles(width, height)[:, None], (height, width))
        for alpha in (8.0, 15.0, 30.0, 60.0):
            full = _equirect.equirect_exact_filter(img, alpha)
            small = img
            for _ in range(4):
                small = downsample_equirect(small)
                h = small.shape[0]
                r = math.radians(alpha / 2) / (math.pi / h)
                out = upsample_equirect(_equirect.equirect_exact_filter(small, alpha), width, height)
                print(f"| {name} | {alpha:g} | {2 * h} x {h} | {r:.1f} | {relative_l1(out, full, omega):.1e} |",
                      flush=True)
    print(f"\nWhole images (1024 x 512). Machine: {machine_description()}.")


def speed() -> None:
    img = np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0)
    print("| case | threads | seconds |")
    print("|---|---|---|")
    for alpha in (2.0, 4.0, 15.0, 24.0, 40.0):
        for threads in (1, 2):
            _, seconds = timed(lambda: cf.blur_equirect(img, alpha, "exact", threads=threads))
            print(f"| 1024 x 512 exact, α = {alpha:g} | {threads} | {seconds:.2f} |", flush=True)
    big = np.repeat(np.repeat(img, 8, axis=0), 8, axis=1)
    region = ((1.0, 0.0, 0.2), 37.0)
    for threads in (1, 2):
        _, seconds = timed(lambda: cf.blur_equirect(big, 1.0, "exact", threads=threads))
        print(f"| 8192 x 4096 exact, α = 1, whole sky | {threads} | {seconds:.1f} |", flush=True)
    (_, info), seconds = timed(lambda: cf.blur_equirect(big, 1.0, "exact", where=region, return_info=True))
    print(f"| 8192 x 4096 exact, α = 1, region {info.computed_fraction:.1%} of the sky | 2 | {seconds:.1f} |")
    (_, info), seconds = timed(lambda: cf.blur_equirect(big, 15.0, return_info=True))
    print(f"| 8192 x 4096 auto, α = 15 (at {info.work_size} x {info.work_size // 2}, measured error "
          f"{info.measured_error:.1e}) | 2 | {seconds:.1f} |")
    print(f"\nMachine: {machine_description()}.")


if __name__ == "__main__":
    commands = {"accuracy": accuracy, "quadrature": quadrature, "auto": auto_table, "speed": speed}
    if len(sys.argv) != 2 or sys.argv[1] not in commands:
        sys.exit(f"usage: {sys.argv[0]} {'|'.join(commands)}")
    commands[sys.argv[1]]()
