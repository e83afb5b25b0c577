"""Measurements of the block method (`cubefilt_core.filters._block`) behind docs/methods.md.

Subcommands (each prints a markdown table):

- ``tiles``: CPU seconds of `block_filter` with each (tile, sub-tile) edge,
  at N = 512 and 1024, alpha = 15 and 25, against `angular_filter` (ФУМ) on
  the same texels: the rows 0 .. N/16 and N/2 .. N/2 + N/16 of every face
  (face edges and centres), on the bundled forest HDRI. BLAS is held to one
  thread (OPENBLAS_NUM_THREADS=1, set here before NumPy loads), so CPU time
  is the work, not how many cores BLAS found.
- ``levels``: the same for the quadtree's (lower, upper) levels at the
  default tiles, with the H1 share (the paper's figure of merit: the share
  of classified (tile, block) pairs that were partial).
- ``growth [REPEATS]``: how БМ's CPU time grows from N = 1024 to 2048 at alpha = 15 on
  those rows (an eighth of the texels at both sizes), with the default levels
  and with the upper level one lower; the least of REPEATS interleaved runs (default 1).

Run: ``.venv/bin/python docs/block_measure.py tiles|levels|growth [REPEATS]``.
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import cubefilt_core as cf  # noqa: E402
from cubefilt_core.data import EXAMPLE_HDRI  # noqa: E402
from cubefilt_core.filters import angular_filter, block_filter  # noqa: E402
from cubefilt_core.filters._block import default_levels  # noqa: E402
from cubefilt_core.imageio import read_image  # noqa: E402
from cubefilt_core.tools.bench import machine_description  # noqa: E402

CONFIGS = ((512, 15.0), (512, 25.0), (1024, 15.0), (1024, 25.0))
TILES = ((8, 8), (16, 8), (16, 4), (32, 8), (8, 4))


def _setup(n: int) -> tuple[np.ndarray, np.ndarray]:
    img = np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0)
    faces = cf.equirect_to_cube(img, n).astype(np.float64)
    where = np.zeros((6, n, n), dtype=bool)
    where[:, : n // 16] = True
    where[:, n // 2 : n // 2 + n // 16] = True
    return faces, where


def _cpu(fn) -> tuple[float, object]:
    start = time.process_time()
    result = fn()
    return time.process_time() - start, result


def tiles() -> None:
    print("| N | α | ФУМ (s) | " + " | ".join(f"БМ {t}/{s} (s)" for t, s in TILES) + " |")
    print("|---|---|---|" + "---|" * len(TILES))
    for n, alpha in CONFIGS:
        faces, where = _setup(n)
        t_angular, reference = _cpu(lambda: angular_filter(faces, alpha, where=where))
        cells = []
        for tile, subtile in TILES:
            seconds, out = _cpu(lambda: block_filter(faces, alpha, tile=tile, subtile=subtile, where=where))
            assert np.allclose(out, reference, rtol=1e-12, atol=0)
            cells.append(f"{seconds:.1f} ({t_angular / seconds:.1f}×)")
        print(f"| {n} | {alpha:g} | {t_angular:.1f} | " + " | ".join(cells) + " |", flush=True)
    print(f"\nCPU seconds, one BLAS thread; (×): ФУМ / БМ. Machine: {machine_description()}.")


def levels() -> None:
    print("| N | α | (lower, upper) | БМ (s) | H1 share |")
    print("|---|---|---|---|---|")
    for n, alpha in CONFIGS:
        faces, where = _setup(n)
        lower, upper = default_levels(n, alpha)
        for lv in sorted({(3, 3), (3, upper - 1), (3, upper), (3, upper + 1), (4, upper + 1)}):
            if not 0 <= lv[0] <= lv[1] <= int(np.ceil(np.log2(n))):
                continue
            stats: list = []
            seconds, _ = _cpu(lambda: block_filter(faces, alpha, lower=lv[0], upper=lv[1], where=where, stats=stats))
            mark = " (default)" if lv == (lower, upper) else ""
            print(f"| {n} | {alpha:g} | {lv}{mark} | {seconds:.1f} | {stats[0].h1_share:.3f} |", flush=True)
    print(f"\nCPU seconds, one BLAS thread. Machine: {machine_description()}.")


def growth(repeats: int = 1) -> None:
    print("| levels | N = 1024 (s) | N = 2048 (s) | growth |")
    print("|---|---|---|---|")
    for shift, name in ((0, "default"), (-1, "upper level one lower")):
        runs: dict[int, list[float]] = {1024: [], 2048: []}
        for _ in range(repeats):  # interleaved, so a change of load falls on both sizes
            for n in (1024, 2048):
                faces, where = _setup(n)
                lower, upper = default_levels(n, 15.0)
                run = lambda: block_filter(faces, 15.0, lower=lower, upper=upper + shift, where=where)  # noqa: E731
                runs[n].append(_cpu(run)[0])
        a, b = min(runs[1024]), min(runs[2048])
        spread = "" if repeats == 1 else f" (runs: {', '.join(f'{t:.1f}' for t in runs[1024])} and " \
                                         f"{', '.join(f'{t:.1f}' for t in runs[2048])})"
        print(f"| {name} | {a:.1f} | {b:.1f} | {b / a:.2f}×{spread} |", flush=True)
    print(f"\nCPU seconds (the least of {repeats} interleaved runs), one BLAS thread, alpha = 15. "
          f"Machine: {machine_description()}.")


if __name__ == "__main__":
    if sys.argv[1] == "growth":
        growth(int(sys.argv[2]) if len(sys.argv) > 2 else 1)
    else:
        {"tiles": tiles, "levels": levels}[sys.argv[1]]()
