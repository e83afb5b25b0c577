"""The resampling implementations behind `cubefilt_core.resample`, unchecked, and their cost models.

`cubefilt_core.resample` is the public, validating face of these functions
(same names, same arguments; its docstrings are the reference). The blur
pipeline validates its input once and calls these directly.

Sampling is bilinear; when the target is coarser than the source, each target
texel is the solid-angle weighted mean of k x k bilinear sub-samples spread
over its footprint, with k chosen so the sub-samples are at least as dense as
the source texels (`supersampling`). That keeps the energy of a small bright
sun (it does not vanish between samples or alias into one texel).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import _validate
from .geometry import (
    directions_to_equirect_uv,
    directions_to_face_st,
    equirect_uv_to_directions,
    face_rectangle_solid_angle,
    face_st_to_directions,
    texel_centres,
    texel_edges,
    texel_solid_angles,
)
from .progress import ProgressCallback, report

__all__ = [
    "BAND_SAMPLES",
    "cube_to_equirect",
    "cube_to_equirect_peak_bytes",
    "downsample_cube",
    "downsample_equirect",
    "equirect_halvings_bytes",
    "equirect_to_cube",
    "equirect_to_cube_peak_bytes",
    "pad_faces",
    "resize_cube",
    "sample_cube",
    "sample_equirect",
    "supersampling",
    "upsample_equirect",
]

#: Target texels are computed in bands of about this many sub-samples.
BAND_SAMPLES = 1 << 20

#: Bytes per resampling sub-sample in a band (`BAND_SAMPLES` of them):
#: directions, uv, four bilinear fetches; measured ~270 at C = 3.
_SAMPLE_BYTES = 150
_SAMPLE_BYTES_PER_CHANNEL = 40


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


def supersampling(source_texel_angle: float, target_texel_angle: float) -> int:
    """Sub-samples per target texel axis so sub-samples are as dense as the source."""
    return max(1, math.ceil(target_texel_angle / source_texel_angle - 1e-9))


def equirect_to_cube(
    img: np.ndarray, size: int, *, progress: ProgressCallback | None = None
) -> np.ndarray:
    """Resample an equirect image onto a cube map; unchecked (the arguments are validated by
    `cubefilt_core.resample`)."""
    out_dtype = img.dtype
    height = img.shape[0]
    k = supersampling(math.pi / height, 2.0 / size)
    fine = size * k
    edges = texel_edges(fine)
    centres = texel_centres(fine)
    out = np.empty((6, size, size, img.shape[2]), dtype=out_dtype)
    band = max(1, BAND_SAMPLES // (fine * k))  # target rows per band
    steps = 6 * math.ceil(size / band)
    step = 0
    for f in range(6):
        for r0 in range(0, size, band):
            r1 = min(size, r0 + band)
            rows = centres[r0 * k : r1 * k]
            tt, ss = np.meshgrid(rows, centres, indexing="ij")
            values = sample_equirect(img, face_st_to_directions(f, ss, tt))
            e_rows = edges[r0 * k : r1 * k + 1]
            a = face_rectangle_solid_angle(e_rows[:, None], edges[None, :])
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
    """Resample a cube map onto an equirect image; unchecked (the arguments are validated by
    `cubefilt_core.resample`)."""
    out_dtype = faces.dtype
    n = faces.shape[1]
    padded = pad_faces(faces, 1)
    k = supersampling(2.0 / n, math.pi / height)
    fw, fh = width * k, height * k
    u = (np.arange(fw, dtype=np.float64) + 0.5) / fw
    lat_edges = np.pi / 2 - np.pi * np.arange(fh + 1, dtype=np.float64) / fh
    row_weights = np.sin(lat_edges[:-1]) - np.sin(lat_edges[1:])  # (fh,), ∝ solid angle
    out = np.empty((height, width, faces.shape[3]), dtype=out_dtype)
    band = max(1, BAND_SAMPLES // (fw * k))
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
    """Halve a cube map's resolution, each texel the solid-angle weighted mean of 2 x 2; unchecked (the
    arguments are validated by `cubefilt_core.resample`)."""
    n = faces.shape[1]
    omega = texel_solid_angles(n)
    h = n // 2
    num = (faces.astype(np.float64) * omega[None, :, :, None]).reshape(6, h, 2, h, 2, -1).sum(axis=(2, 4))
    den = omega.reshape(h, 2, h, 2).sum(axis=(1, 3))
    return (num / den[None, :, :, None]).astype(faces.dtype)


def resize_cube(faces: np.ndarray, size: int) -> np.ndarray:
    """Resample a cube map to another face size; unchecked (the arguments are validated by `cubefilt_core.resample`)."""
    n = faces.shape[1]
    while n > size and n % 2 == 0 and n // 2 >= size:
        faces = downsample_cube(faces)
        n //= 2
    if n == size:
        return faces.copy()
    padded = pad_faces(faces, 1)
    k = supersampling(2.0 / n, 2.0 / size)
    fine = size * k
    centres = texel_centres(fine)
    edges = texel_edges(fine)
    a = face_rectangle_solid_angle(edges[:, None], edges[None, :])
    weights = a[:-1, :-1] - a[:-1, 1:] - a[1:, :-1] + a[1:, 1:]
    den = weights.reshape(size, k, size, k).sum(axis=(1, 3))
    out = np.empty((6, size, size, faces.shape[3]), dtype=faces.dtype)
    tt, ss = np.meshgrid(centres, centres, indexing="ij")
    for f in range(6):
        values = sample_cube(faces, face_st_to_directions(f, ss, tt), padded) * weights[..., None]
        out[f] = values.reshape(size, k, size, k, -1).sum(axis=(1, 3)) / den[..., None]
    return out


def downsample_equirect(img: np.ndarray) -> np.ndarray:
    """Halve an equirect image, each pixel the solid-angle weighted mean of 2 x 2; unchecked (the arguments
    are validated by `cubefilt_core.resample`)."""
    height, width = img.shape[:2]
    dtype = np.float64 if img.dtype == np.float64 else np.float32
    lat_edges = np.pi / 2 - np.pi * np.arange(height + 1, dtype=np.float64) / height
    w = np.sin(lat_edges[:-1]) - np.sin(lat_edges[1:])  # (H,): each row's solid angle per radian
    den = 2.0 * (w[0::2] + w[1::2])
    top_w = (w[0::2] / den).astype(dtype)[:, None, None]
    bottom_w = (w[1::2] / den).astype(dtype)[:, None, None]
    quads = img.reshape(height // 2, 2, width // 2, 2, -1)
    out = np.empty((height // 2, width // 2, img.shape[2]), dtype=dtype)
    band = max(1, BAND_SAMPLES // max(1, width * img.shape[2]))  # output rows per step: one small temporary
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
    """Enlarge an equirect bilinearly, wrapping in longitude; unchecked (see `cubefilt_core.resample`)."""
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
            for k in (y0[r], y1[r]):  # each small row widened once (not setdefault: it widens every time)
                if k not in wide:
                    wide[k] = widen(k)
            a, b = wide[y0[r]], wide[y1[r]]
            np.subtract(b, a, out=out[r])
            out[r] *= fy[r]
            out[r] += a

    workers = _validate.thread_count(threads, height)
    cuts = np.linspace(0, height, workers + 1).astype(int)
    if workers == 1:
        block(0, height)
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(block, cuts[:-1], cuts[1:]))
    return out


def _band_bytes(samples_total: int, band_samples: int, channels: int) -> float:
    return min(samples_total, band_samples) * (_SAMPLE_BYTES + _SAMPLE_BYTES_PER_CHANNEL * channels)


def equirect_to_cube_peak_bytes(height: int, n: int, channels: int, itemsize: int) -> float:
    """Peak bytes `equirect_to_cube` allocates for an equirect of `height` rows and face size `n`.

    The cube (input dtype) and one band of sub-samples (`BAND_SAMPLES`).
    """
    k = supersampling(math.pi / height, 2.0 / n)
    fine = n * k
    band = min(n, max(1, BAND_SAMPLES // (fine * k)))  # target rows per band, within one face
    return 6.0 * n * n * channels * itemsize + _band_bytes(6 * fine * fine, band * k * fine, channels)


def equirect_halvings_bytes(width: int, work: int, channels: int, itemsize: int) -> tuple[float, float]:
    """Bytes of `downsample_equirect` applied from `width` down to `work` columns, every level kept.

    Returns (the kept levels, input dtype; the largest one step's float32
    temporaries), as the equirect ``auto`` holds them.
    """
    levels, largest, w = 0.0, 0.0, width
    while w > work:
        w //= 2
        levels += float(w // 2) * w * channels * itemsize
        largest = max(largest, float(w // 2) * w * channels * 4 * 3)
    return levels, largest


def cube_to_equirect_peak_bytes(n: int, width: int, height: int, channels: int, itemsize: int) -> float:
    """Peak bytes `cube_to_equirect` allocates: the image, the padded cube and one band of sub-samples."""
    k = supersampling(2.0 / n, math.pi / height)
    fw, fh = width * k, height * k
    band = min(height, max(1, BAND_SAMPLES // (fw * k)))
    padded = 6.0 * (n + 2) ** 2 * channels * itemsize * 3
    return float(width) * height * channels * itemsize + padded + _band_bytes(fw * fh, band * k * fw, channels)
