"""Resampling between equirect images and cube maps, seam-aware sampling, mips.

Conventions are those of `cubefilt_core.geometry`. Sampling is bilinear; when
the target is coarser than the source, each target texel is the solid-angle
weighted mean of k x k bilinear sub-samples spread over its footprint, with k
chosen so the sub-samples are at least as dense as the source texels. That keeps
the energy of a small bright sun (it does not vanish between samples or alias
into one texel).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import _validate
from .geometry import (
    _area_integral,
    directions_to_equirect_uv,
    directions_to_face_st,
    equirect_uv_to_directions,
    face_st_to_directions,
    texel_centres,
    texel_edges,
    texel_solid_angles,
)
from .progress import ProgressCallback, report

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

#: Target texels are computed in bands of about this many sub-samples.
_BAND_SAMPLES = 1 << 20


def sample_equirect(img: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Bilinear sample of an equirect image in given directions.

    Longitude wraps around; across a pole the neighbour of row 0 (or H-1) is the
    same row half a turn away, so interpolation is continuous over the poles.

    Parameters
    ----------
    img : (H, W, C) ndarray of float
    dirs : (..., 3) ndarray of float, non-zero

    Returns
    -------
    (..., C) ndarray of float64
    """
    height, width = img.shape[:2]
    u, v = directions_to_equirect_uv(dirs)
    x = u * width - 0.5
    y = (1.0 - v) * height - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)

    def fetch(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        above = rows < 0
        below = rows >= height
        over = above | below
        rows = np.where(above, -1 - rows, np.where(below, 2 * height - 1 - rows, rows))
        cols = np.where(over, cols + width // 2, cols) % width
        return img[rows, cols].astype(np.float64)

    top = fetch(y0, x0) * (1.0 - fx) + fetch(y0, x0 + 1) * fx
    bottom = fetch(y0 + 1, x0) * (1.0 - fx) + fetch(y0 + 1, x0 + 1) * fx
    return top * (1.0 - fy) + bottom * fy


def _bilinear_in_face(src: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Bilinear sample within the face containing each direction, clamped to its texel centres.

    src : (6, N, N, C) ndarray; dirs : (M, 3). Returns (M, C) float64.
    """
    n = src.shape[1]
    face, s, t = directions_to_face_st(dirs)
    x = np.clip((s + 1.0) * 0.5 * n - 0.5, 0.0, n - 1.0)
    y = np.clip((t + 1.0) * 0.5 * n - 0.5, 0.0, n - 1.0)
    x0 = np.minimum(np.floor(x), max(n - 2, 0)).astype(np.int64)
    y0 = np.minimum(np.floor(y), max(n - 2, 0)).astype(np.int64)
    x1 = np.minimum(x0 + 1, n - 1)
    y1 = np.minimum(y0 + 1, n - 1)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    top = src[face, y0, x0] * (1.0 - fx) + src[face, y0, x1] * fx
    bottom = src[face, y1, x0] * (1.0 - fx) + src[face, y1, x1] * fx
    return top * (1.0 - fy) + bottom * fy


def pad_faces(faces: np.ndarray, width: int) -> np.ndarray:
    """Extend every face by `width` texels taken from its neighbours.

    A padding texel sits on the face plane's extension; its value is the
    bilinear sample, within the face that contains its direction, at that
    direction (coordinates clamped to that face's texel centres), so a filter
    or an interpolation running over the padded face sees across the seams.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray
    width : int >= 0

    Returns
    -------
    (6, N + 2 width, N + 2 width, C) ndarray, same dtype as `faces`
    """
    n = faces.shape[1]
    if width == 0:
        return faces.copy()
    m = n + 2 * width
    coords = (2.0 * (np.arange(m, dtype=np.float64) - width + 0.5)) / n - 1.0
    out = np.empty((6, m, m) + faces.shape[3:], dtype=faces.dtype)
    inner = np.zeros((m, m), dtype=bool)
    inner[width:-width, width:-width] = True
    rows, cols = np.nonzero(~inner)
    src = faces.reshape(6, n, n, -1)
    s_ext, t_ext = coords[cols], coords[rows]
    # on the diagonals of the corner regions the direction lies exactly on a cube
    # edge between two other faces: take the mean of both, so the padding (and a
    # filter using it) commutes with the cube's rotations
    tie = (np.abs(np.abs(s_ext) - np.abs(t_ext)) < 1e-9) & (np.abs(s_ext) > 1.0)
    for f in range(6):
        value = _bilinear_in_face(src, face_st_to_directions(f, s_ext, t_ext))
        if tie.any():
            nudge = 1.0 + 1e-6
            along_s = _bilinear_in_face(src, face_st_to_directions(f, s_ext[tie] * nudge, t_ext[tie]))
            along_t = _bilinear_in_face(src, face_st_to_directions(f, s_ext[tie], t_ext[tie] * nudge))
            value[tie] = 0.5 * (along_s + along_t)
        out[f, rows, cols] = value.reshape((-1,) + faces.shape[3:])
        out[f, width:-width, width:-width] = faces[f]
    return out


def sample_cube(faces: np.ndarray, dirs: np.ndarray, padded: np.ndarray | None = None) -> np.ndarray:
    """Bilinear sample of a cube map in given directions, continuous across seams.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray
    dirs : (..., 3) ndarray, non-zero
    padded : (6, N + 2, N + 2, C) ndarray, optional
        ``pad_faces(faces, 1)``, if the caller samples the same cube repeatedly.

    Returns
    -------
    (..., C) ndarray of float64
    """
    n = faces.shape[1]
    if padded is None:
        padded = pad_faces(faces, 1)
    face, s, t = directions_to_face_st(dirs)
    # continuous texel coordinates in the padded face (texel centres at k + 0.5 - 1)
    x = (s + 1.0) * 0.5 * n + 0.5
    y = (t + 1.0) * 0.5 * n + 0.5
    x0 = np.clip(np.floor(x), 0, n).astype(np.int64)
    y0 = np.clip(np.floor(y), 0, n).astype(np.int64)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    p = padded
    top = p[face, y0, x0] * (1.0 - fx) + p[face, y0, x0 + 1] * fx
    bottom = p[face, y0 + 1, x0] * (1.0 - fx) + p[face, y0 + 1, x0 + 1] * fx
    return (top * (1.0 - fy) + bottom * fy).astype(np.float64, copy=False)


def _supersampling(source_texel_angle: float, target_texel_angle: float) -> int:
    """Sub-samples per target texel axis so sub-samples are as dense as the source."""
    return max(1, math.ceil(target_texel_angle / source_texel_angle - 1e-9))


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
    out_dtype = img.dtype
    height = img.shape[0]
    k = _supersampling(math.pi / height, 2.0 / size)
    fine = size * k
    edges = texel_edges(fine)
    centres = texel_centres(fine)
    out = np.empty((6, size, size, img.shape[2]), dtype=out_dtype)
    band = max(1, _BAND_SAMPLES // (fine * k))  # target rows per band
    steps = 6 * math.ceil(size / band)
    step = 0
    for f in range(6):
        for r0 in range(0, size, band):
            r1 = min(size, r0 + band)
            rows = centres[r0 * k : r1 * k]
            tt, ss = np.meshgrid(rows, centres, indexing="ij")
            values = sample_equirect(img, face_st_to_directions(f, ss, tt))
            e_rows = edges[r0 * k : r1 * k + 1]
            a = _area_integral(e_rows[:, None], edges[None, :])
            weights = a[:-1, :-1] - a[:-1, 1:] - a[1:, :-1] + a[1:, 1:]
            shape = (r1 - r0, k, size, k)
            num = (values * weights[..., None]).reshape(shape + values.shape[-1:]).sum(axis=(1, 3))
            den = weights.reshape(shape).sum(axis=(1, 3))
            out[f, r0:r1] = num / den[..., None]
            step += 1
            report(progress, step / steps)
    return out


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
    out_dtype = faces.dtype
    n = faces.shape[1]
    padded = pad_faces(faces, 1)
    k = _supersampling(2.0 / n, math.pi / height)
    fw, fh = width * k, height * k
    u = (np.arange(fw, dtype=np.float64) + 0.5) / fw
    lat_edges = np.pi / 2 - np.pi * np.arange(fh + 1, dtype=np.float64) / fh
    row_weights = np.sin(lat_edges[:-1]) - np.sin(lat_edges[1:])  # (fh,), ∝ solid angle
    out = np.empty((height, width, faces.shape[3]), dtype=out_dtype)
    band = max(1, _BAND_SAMPLES // (fw * k))
    steps = math.ceil(height / band)
    for step, r0 in enumerate(range(0, height, band), start=1):
        r1 = min(height, r0 + band)
        v = 1.0 - (np.arange(r0 * k, r1 * k, dtype=np.float64) + 0.5) / fh
        values = sample_cube(faces, equirect_uv_to_directions(u[None, :], v[:, None]), padded)
        w = row_weights[r0 * k : r1 * k]
        values *= w[:, None, None]
        num = values.reshape(r1 - r0, k, width, k, -1).sum(axis=(1, 3))
        den = w.reshape(r1 - r0, k).sum(axis=1) * k
        out[r0:r1] = num / den[:, None, None]
        report(progress, step / steps)
    return out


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
    omega = texel_solid_angles(n)
    h = n // 2
    num = (faces.astype(np.float64) * omega[None, :, :, None]).reshape(6, h, 2, h, 2, -1).sum(axis=(2, 4))
    den = omega.reshape(h, 2, h, 2).sum(axis=(1, 3))
    return (num / den[None, :, :, None]).astype(faces.dtype)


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
    n = faces.shape[1]
    while n > size and n % 2 == 0 and n // 2 >= size:
        faces = downsample_cube(faces)
        n //= 2
    if n == size:
        return faces.copy()
    padded = pad_faces(faces, 1)
    k = _supersampling(2.0 / n, 2.0 / size)
    fine = size * k
    centres = texel_centres(fine)
    edges = texel_edges(fine)
    a = _area_integral(edges[:, None], edges[None, :])
    weights = a[:-1, :-1] - a[:-1, 1:] - a[1:, :-1] + a[1:, 1:]
    den = weights.reshape(size, k, size, k).sum(axis=(1, 3))
    out = np.empty((6, size, size, faces.shape[3]), dtype=faces.dtype)
    tt, ss = np.meshgrid(centres, centres, indexing="ij")
    for f in range(6):
        values = sample_cube(faces, face_st_to_directions(f, ss, tt), padded) * weights[..., None]
        out[f] = values.reshape(size, k, size, k, -1).sum(axis=(1, 3)) / den[..., None]
    return out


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
    dtype = np.float64 if img.dtype == np.float64 else np.float32
    lat_edges = np.pi / 2 - np.pi * np.arange(height + 1, dtype=np.float64) / height
    w = np.sin(lat_edges[:-1]) - np.sin(lat_edges[1:])  # (H,): each row's solid angle per radian
    den = 2.0 * (w[0::2] + w[1::2])
    top_w = (w[0::2] / den).astype(dtype)[:, None, None]
    bottom_w = (w[1::2] / den).astype(dtype)[:, None, None]
    quads = img.reshape(height // 2, 2, width // 2, 2, -1)
    out = np.empty((height // 2, width // 2, img.shape[2]), dtype=dtype)
    band = max(1, _BAND_SAMPLES // max(1, width * img.shape[2]))  # output rows per step: one small temporary
    pair = np.empty((band,) + out.shape[1:], dtype=dtype)
    for r0 in range(0, height // 2, band):
        r1 = min(height // 2, r0 + band)
        rows = out[r0:r1]
        np.add(quads[r0:r1, 0, :, 0], quads[r0:r1, 0, :, 1], out=rows, dtype=dtype)
        rows *= top_w[r0:r1]
        np.add(quads[r0:r1, 1, :, 0], quads[r0:r1, 1, :, 1], out=pair[: r1 - r0], dtype=dtype)
        pair[: r1 - r0] *= bottom_w[r0:r1]
        rows += pair[: r1 - r0]
    return out.astype(img.dtype, copy=False)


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
    h, w = img.shape[:2]
    x = (np.arange(width) + 0.5) * (w / width) - 0.5
    x0 = np.floor(x).astype(np.int64)
    fx = (x - x0).astype(img.dtype)[:, None]
    c0, c1 = x0 % w, (x0 + 1) % w
    y = np.clip((np.arange(height) + 0.5) * (h / height) - 0.5, 0.0, h - 1.0)
    y0 = np.minimum(np.floor(y).astype(np.int64), max(h - 2, 0))
    y1 = np.minimum(y0 + 1, h - 1)
    fy = (y - y0).astype(img.dtype)
    out = np.empty((height, width, img.shape[2]), dtype=img.dtype)

    def widen(row: int) -> np.ndarray:  # one small-image row interpolated along the columns: (width, C)
        left = img[row, c0]
        left += (img[row, c1] - left) * fx
        return left

    def block(r0: int, r1: int) -> None:
        wide: dict[int, np.ndarray] = {}
        for r in range(r0, r1):
            for k in [k for k in wide if k < y0[r]]:
                del wide[k]
            a = wide.setdefault(y0[r], widen(y0[r]))
            b = wide.setdefault(y1[r], widen(y1[r]))
            np.subtract(b, a, out=out[r])
            out[r] *= fy[r]
            out[r] += a

    workers = min(os.cpu_count() or 1, height) if threads is None else max(1, min(int(threads), height))
    cuts = np.linspace(0, height, workers + 1).astype(int)
    if workers == 1:
        block(0, height)
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(block, cuts[:-1], cuts[1:]))
    return out
