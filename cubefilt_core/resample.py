"""Resampling between equirect images and cube maps, seam-aware sampling, mips.

Conventions are those of `cubefilt_core.geometry`. Sampling is bilinear; when
the target is coarser than the source, each target texel is the solid-angle
weighted mean of k x k bilinear sub-samples spread over its footprint, with k
chosen so the sub-samples are at least as dense as the source texels. That keeps
the energy of a small bright sun (it does not vanish between samples or alias
into one texel).
"""

from __future__ import annotations

import numpy as np

from . import _resampling, _validate
from ._resampling import pad_faces, sample_cube, sample_equirect
from .progress import ProgressCallback

__all__ = [
    "sample_equirect",
    "pad_faces",
    "sample_cube",
    "equirect_to_cube",
    "cube_to_equirect",
    "downsample_cube",
    "resize_cube",
    "downsample_equirect",
    "upsample_equirect",
]


def equirect_to_cube(
    img: np.ndarray, size: int, *, progress: ProgressCallback | None = None
) -> np.ndarray:
    """Resample an equirect image onto a cube map.

    Parameters
    ----------
    img : (H, W, C) ndarray of float16, float32 or float64
        Blender-convention equirect (see `cubefilt_core.geometry`), W == 2 H.
    size : int
        Face edge N in texels.
    progress : callable, optional
        See `cubefilt_core.progress`.

    Returns
    -------
    (6, size, size, C) ndarray, dtype of `img`

    Notes
    -----
    Bilinear, wrapping in longitude and across the poles. When a face texel is
    larger than a source pixel it is the solid-angle weighted mean of k x k
    sub-samples, k = ceil((2 / N) / (pi / H)). This is the inverse of
    `cube_to_equirect` up to resampling error.
    """
    img = _validate.check_equirect(img)
    size = _validate.check_size("size", size)
    return _resampling.equirect_to_cube(img, size, progress=progress)


def cube_to_equirect(
    faces: np.ndarray, width: int, height: int, *, progress: ProgressCallback | None = None
) -> np.ndarray:
    """Resample a cube map onto an equirect image.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float16, float32 or float64
    width, height : int
        Output size; width must be 2 * height.

    Returns
    -------
    (height, width, C) ndarray, dtype of `faces`

    Notes
    -----
    Bilinear across face edges (no seams). When an output pixel is larger than a
    cube texel it is the solid-angle weighted mean of k x k sub-samples. This is
    the inverse of `equirect_to_cube` up to resampling error.
    """
    faces = _validate.check_cube(faces)
    width = _validate.check_size("width", width)
    height = _validate.check_size("height", height)
    if width != 2 * height:
        raise _validate.InvalidCubeError(
            f"width must be 2 * height for an equirect image; got {width}x{height}."
        )
    return _resampling.cube_to_equirect(faces, width, height, progress=progress)


def downsample_cube(faces: np.ndarray) -> np.ndarray:
    """Halve a cube map's resolution, each texel the solid-angle weighted mean of 2 x 2.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float, N even

    Returns
    -------
    (6, N // 2, N // 2, C) ndarray, dtype of `faces`

    Notes
    -----
    Energy (``sum(solid_angle * radiance)``) is kept exactly, up to rounding.
    """
    faces = _validate.check_cube(faces)
    n = faces.shape[1]
    if n % 2:
        raise _validate.InvalidCubeError(f"faces must have an even face size N to halve; got N={n}.")
    return _resampling.downsample_cube(faces)


def resize_cube(faces: np.ndarray, size: int) -> np.ndarray:
    """Resample a cube map to another face size.

    Halving steps use `downsample_cube` (exact energy); any other size is
    bilinear (`sample_cube`), averaging k x k sub-samples per texel when the
    target is coarser.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float
    size : int
        Target face size.

    Returns
    -------
    (6, size, size, C) ndarray, dtype of `faces` (a copy when size == N)
    """
    faces = _validate.check_cube(faces)
    size = _validate.check_size("size", size)
    return _resampling.resize_cube(faces, size)


def downsample_equirect(img: np.ndarray) -> np.ndarray:
    """Halve an equirect image, each pixel the solid-angle weighted mean of 2 x 2.

    Parameters
    ----------
    img : (H, W, C) ndarray of float, H even

    Returns
    -------
    (H // 2, W // 2, C) ndarray, dtype of `img`; energy kept up to rounding.
    Computed in float32 (float64 for float64 input): float16 would overflow.
    """
    img = _validate.check_equirect(img)
    height, width = img.shape[:2]
    if height % 2:
        raise _validate.InvalidCubeError(f"img must have an even height to halve; got {height}.")
    return _resampling.downsample_equirect(img)


def upsample_equirect(img: np.ndarray, width: int, height: int, *, threads: int | None = None) -> np.ndarray:
    """Enlarge an equirect image bilinearly (separable), wrapping in longitude.

    For smooth (blurred) images only: rows beyond the first and last pixel
    centres are clamped, and there is no footprint averaging.

    Parameters
    ----------
    img : (h, w, C) ndarray of float, w == 2 h
    width, height : int
        Target size, width == 2 height, height >= h.
    threads : int, optional
        Worker threads over blocks of output rows (None: ``os.cpu_count()``);
        the result does not depend on it.

    Returns
    -------
    (height, width, C) ndarray, dtype of `img`
    """
    img = _validate.check_equirect(img)
    width = _validate.check_size("width", width)
    height = _validate.check_size("height", height)
    if width != 2 * height or height < img.shape[0]:
        raise _validate.InvalidCubeError(
            f"width x height must be an equirect (width == 2 * height) at least as tall as img ({img.shape[0]} rows); "
            f"got {width}x{height}."
        )
    threads = _validate.check_threads(threads)
    return _resampling.upsample_equirect(img, width, height, threads=threads)
