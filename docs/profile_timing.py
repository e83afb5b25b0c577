"""Measure the lens profiles' cost and the planner's sizing for them.

1. Time of a profile as one `exact_multi_filter` pass (shared prefix tables)
   against its disks as separate `exact_filter` calls, and against the plain
   uniform disk (one thread, the bundled forest HDRI).
2. Relative L1 error of a profile computed at a working face size M and
   upsampled, against the profile at full size N, next to the effective
   radius (texels) the planner assigns it at M (`planner.effective_tan`).

Run: ``.venv/bin/python docs/profile_timing.py [N] [ALPHA]`` (default 64 20).
"""

from __future__ import annotations

import sys
import time

import numpy as np

import cubefilt_core as cf
from cubefilt_core.data import EXAMPLE_HDRI
from cubefilt_core.filters._exact import exact_filter
from cubefilt_core.filters._profile import profile_filter
from cubefilt_core.imageio import read_image
from cubefilt_core.metrics import relative_l1
from cubefilt_core.planner import effective_tan
from cubefilt_core.resample import resize_cube


def _seconds(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 64
    alpha = float(sys.argv[2]) if len(sys.argv) > 2 else 20.0
    faces = cf.equirect_to_cube(np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0), n).astype(np.float64)
    omega = np.broadcast_to(cf.texel_solid_angles(n), (6, n, n))
    print(f"forest, N = {n}, alpha = {alpha:g}, one thread")
    print(f"uniform disk: {_seconds(lambda: exact_filter(faces, alpha, threads=1)):.2f} s")
    for name in ("bright_rim", "bright_center"):
        prof = cf.check_profile(name)
        alphas, _ = prof.disks(alpha)
        shared = _seconds(lambda: profile_filter(faces, alpha, prof, threads=1))
        separate = _seconds(lambda: [exact_filter(faces, a, threads=1) for a in alphas])
        print(f"{name}: {len(alphas)} disks, one shared pass {shared:.2f} s, separate calls {separate:.2f} s")
    print("working size M: relative L1 of the upsampled result against full size; effective radius at M (texels)")
    for name in ("uniform", "bright_rim", "bright_center"):
        prof = cf.check_profile(name)
        full = profile_filter(faces, alpha, prof, threads=1)
        tan_r = effective_tan(alpha, prof)
        rows = []
        m = n // 2
        while m >= 16:
            coarse = profile_filter(resize_cube(faces, m), alpha, prof, threads=1)
            err = relative_l1(resize_cube(coarse, n), full, omega)
            rows.append(f"M = {m}: {err:.2e} (r_eff {m / 2 * tan_r:.1f})")
            m //= 2
        print(f"{name}: " + ", ".join(rows))


if __name__ == "__main__":
    main()
