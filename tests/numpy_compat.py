"""Same bits under every NumPy: the bench's cases run here, their results compared across two environments.

    python tests/numpy_compat.py run OUT.npz        # every case, under this interpreter's NumPy
    python tests/numpy_compat.py compare A.npz B.npz  # one line per case; exit 1 past the limits below

`make test-matrix` runs ``run`` under the main environment (NumPy 1.26) and
under Python 3.13 with the newest NumPy 2, then ``compare``. The cases are
the quick bench's (`cubefilt bench --quick`): every cube method on cubes of
64, 96 and 128 texels, and `blur_equirect` exact, auto and the cube round
trip on 1024 x 512 at alpha 2, 4, 15 and 40 and on 2048 x 1024 at alpha 15;
besides them float64 inputs (whose results are not rounded to float32, so
they show any change in the last bits of float64 arithmetic), a lens profile,
a region, the camera's own lens (`blur_for_camera`'s equirect and plate: a
float64 FFT of float32 reads, which NumPy 2 would transform in float32), and
the bench's two references (the brute-force cap mean of
`cubefilt_core.tools.brute_force` and `equirect_exact_values`). The source is the
bundled forest HDRI, so nothing but NumPy differs between the two runs.
"""

from __future__ import annotations

import platform
import sys
from typing import Callable

import numpy as np

import cubefilt_core as cf
from cubefilt_core.camera import Camera, euler_xyz_matrix
from cubefilt_core.data import EXAMPLE_HDRI
from cubefilt_core.filters import equirect_exact_values
from cubefilt_core.geometry import face_directions
from cubefilt_core.imageio import read_image
from cubefilt_core.resample import downsample_equirect
from cubefilt_core.thin_lens import blur_for_camera
from cubefilt_core.tools.brute_force import continuous_cap_mean

#: Largest relative difference (max |a - b| / max |a|) accepted where the bits of a float64 result differ.
TOLERANCE = 1e-12
#: Largest difference of a float32 result's value, in units in its last place (a float64 intermediate's last
#: bit, from another transcendental implementation, can turn one rounding to float32 the other way).
FLOAT32_ULPS = 1.0

#: The quick bench's cube configurations (face size, alpha) and its cube method settings.
CUBE_CONFIGS = ((64, 15.0), (96, 25.0), (128, 15.0))
CUBE_SETTINGS = (("angular", {}), ("block", {}), ("imitation", {}), ("exact", {"subrows": 1}), ("exact", {}),
                 ("auto", {"tolerance": 0.02}), ("auto", {"tolerance": 0.005}))

#: The equirect configurations (width, alpha) and `blur_equirect` settings.
EQUIRECT_CONFIGS = ((1024, 2.0), (1024, 4.0), (1024, 15.0), (1024, 40.0), (2048, 15.0))
EQUIRECT_SETTINGS = (("exact", {}), ("auto", {}), ("auto", {"tolerance": 0.02}), ("angular", {"face_size": 32}))


def _source() -> np.ndarray:
    return np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0).astype(np.float32)


def cases() -> dict[str, Callable[[], np.ndarray]]:
    """Name -> a function computing that case's array."""
    img = _source()
    wide = np.repeat(np.repeat(img, 2, axis=0), 2, axis=1)  # 2048 x 1024, as the bench enlarges it
    by_width = {1024: img, 2048: wide}
    out: dict[str, Callable[[], np.ndarray]] = {}
    for n, alpha in CUBE_CONFIGS:
        faces = cf.equirect_to_cube(img, n)
        out[f"equirect_to_cube N={n}"] = lambda faces=faces: faces
        for method, options in CUBE_SETTINGS:
            label = " ".join([method] + [f"{k}={v}" for k, v in options.items()])
            out[f"blur_cube N={n} alpha={alpha:g} {label}"] = (
                lambda faces=faces, alpha=alpha, method=method, options=options:
                cf.blur_cube(faces, alpha, method, **options))
        rng = np.random.default_rng(1)
        picks = rng.integers(0, 6, 40), rng.integers(0, n, 40), rng.integers(0, n, 40)
        out[f"brute force N={n} alpha={alpha:g}"] = (
            lambda faces=faces, alpha=alpha, picks=picks, n=n:
            continuous_cap_mean(faces, alpha, face_directions(n)[picks], subsamples=16))
    for width, alpha in EQUIRECT_CONFIGS:
        source = by_width[width]
        for method, options in EQUIRECT_SETTINGS:
            label = " ".join([method] + [f"{k}={v}" for k, v in options.items()])
            out[f"blur_equirect {width} alpha={alpha:g} {label}"] = (
                lambda source=source, alpha=alpha, method=method, options=options:
                cf.blur_equirect(source, alpha, method, **options))
        rng = np.random.default_rng(1)
        rows, cols = rng.integers(0, width // 2, 150), rng.integers(0, width, 150)
        out[f"equirect_exact_values {width} alpha={alpha:g}"] = (
            lambda source=source, alpha=alpha, rows=rows, cols=cols: equirect_exact_values(source, alpha, rows, cols))
    double = img.astype(np.float64)
    half = downsample_equirect(double)
    out["blur_equirect float64 1024 alpha=15 exact"] = lambda: cf.blur_equirect(double, 15.0, "exact")
    out["blur_equirect float64 512 alpha=40 exact"] = lambda: cf.blur_equirect(half, 40.0, "exact")
    out["blur_equirect float64 1024 alpha=15 auto"] = lambda: cf.blur_equirect(double, 15.0, "auto")
    out["blur_cube float64 N=64 alpha=15 exact"] = lambda: cf.blur_cube(cf.equirect_to_cube(double, 64), 15.0, "exact")
    out["blur_cube float64 N=64 alpha=25 imitation"] = (
        lambda: cf.blur_cube(cf.equirect_to_cube(double, 64), 25.0, "imitation"))
    out["blur_equirect 1024 alpha=15 exact bright_rim"] = lambda: cf.blur_equirect(img, 15.0, "exact",
                                                                                   profile="bright_rim")
    out["blur_equirect 1024 alpha=4 auto where=cone"] = (
        lambda: cf.blur_equirect(img, 4.0, "auto", where=((1.0, 0.0, 0.2), 30.0), outside="coarse"))
    # the camera's own lens: its grid is read in float32 and convolved by a float64 FFT under every NumPy
    camera = Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=24, fstop=1.4, focus_distance=0.3, blades=6,
                    blade_rotation_deg=20, ratio=1.6, resolution_x=150, resolution_y=100)
    out["blur_for_camera 1024 24mm 6 blades ratio 1.6 plate"] = (
        lambda: blur_for_camera(img, camera, plate=True, return_info=True)[1].plate.pixels)
    out["blur_for_camera 1024 24mm 6 blades ratio 1.6"] = lambda: blur_for_camera(img, camera)
    return out


def run(path: str) -> None:
    """Compute every case and save them, with the versions, to the .npz `path`."""
    results = {name: np.asarray(compute()) for name, compute in cases().items()}
    versions = f"Python {platform.python_version()}, NumPy {np.__version__}"
    np.savez_compressed(path, __versions__=np.array(versions), **results)
    print(f"numpy_compat: {len(results)} cases under {versions} -> {path}")


def compare(path_a: str, path_b: str) -> int:
    """Print one line per case (identical, or the relative difference); 1 if any exceeds `TOLERANCE`."""
    a, b = np.load(path_a), np.load(path_b)
    print(f"numpy_compat: {a['__versions__']} against {b['__versions__']}")
    names = [n for n in a.files if n != "__versions__"]
    other = set(b.files) - {"__versions__"}
    if set(names) != other:
        print(f"numpy_compat: the two runs hold different cases: {sorted(set(names) ^ other)}")
        return 1
    worst, worst_ulps, identical = 0.0, 0.0, 0
    for name in names:
        x, y = a[name], b[name]
        if x.shape != y.shape or x.dtype != y.dtype:
            print(f"  {name}: shape/dtype {x.shape} {x.dtype} against {y.shape} {y.dtype}")
            return 1
        if np.array_equal(x, y):
            identical += 1
            continue
        wide_x, wide_y = x.astype(np.float64), y.astype(np.float64)
        if x.dtype == np.float32:
            ulps = float((np.abs(wide_x - wide_y) / np.spacing(np.maximum(np.abs(x), np.abs(y)))).max())
            worst_ulps = max(worst_ulps, ulps)
            print(f"  {name} (float32): {int(np.count_nonzero(x != y))} of {x.size} values differ, by at most "
                  f"{ulps:g} ulp")
            continue
        scale = float(np.abs(wide_x).max()) or 1.0
        diff = float(np.abs(wide_x - wide_y).max()) / scale
        worst = max(worst, diff)
        print(f"  {name} ({x.dtype}): differs, max |a - b| / max |a| = {diff:.2e}")
    print(f"numpy_compat: {identical} of {len(names)} cases bit-identical; largest relative difference {worst:.2e} "
          f"(limit {TOLERANCE:g}), largest float32 difference {worst_ulps:g} ulp (limit {FLOAT32_ULPS:g})")
    return 1 if worst > TOLERANCE or worst_ulps > FLOAT32_ULPS else 0


def main(argv: list[str]) -> int:
    if len(argv) == 2 and argv[0] == "run":
        run(argv[1])
        return 0
    if len(argv) == 3 and argv[0] == "compare":
        return compare(argv[1], argv[2])
    print(__doc__.strip().splitlines()[2:4], file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
