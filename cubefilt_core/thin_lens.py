"""The background a camera's thin lens renders, at every pixel of its frame: `blur_for_camera`.

Cycles' perspective camera focuses on the plane z = F of camera space (x
right, y up, z forward). For a sky at infinity the pixel whose chief ray
meets the plane z = 1 at p sees the directions (p - u / F, 1), u uniform
over the aperture A of radius R (`cubefilt_core.camera`). On that plane (the
camera's gnomonic plane) the background is therefore

    B(p) = (1 / |A|) ∫_A L(p - u / F) du = (L * K)(p),   K = 1_{A R/F} / |A R/F|,

a convolution with the aperture's own shape, the same at every p
(``kernel/camera/camera.h``, ``camera_sample_perspective``). Here:

1. the window (`Camera.window`, widened by `MARGIN_PIXELS` render pixels and
   two source texels for the pixel filter and the readback) gets a grid of
   spacing h = r / `RADIUS_NODES` (r the kernel's smaller half-axis on the
   plane), kept between `FINEST_SPACING` (an eighth) and a half of a source
   texel (2 pi / W, W the source's width: coarser aliases the texels), and
   widened by the kernel's half-extent;
2. the source is read at the grid's nodes as the renderer reads it
   (``interpolation``: "Linear" bilinear at pixel centres, as
   `cubefilt_core.resample.sample_equirect`; "Closest" the pixel itself);
3. the kernel is the exact share of the aperture in each cell
   (`cubefilt_core.aperture.cell_weights`): B at the nodes is one FFT
   convolution (float64, complex128);
4. every equirect pixel whose centre direction falls in the widened window
   takes B there, bilinear between nodes; the others (what the camera cannot
   see: reflections, the viewport beyond the frame) get the cap blur of the
   on-axis angle alpha = 2 atan(R / F) (``outside``);
5. with ``plate=True`` the grid itself is returned as a `WindowPlate`, which
   camera rays read instead of the equirect: the renderer then interpolates
   the values computed rather than an equirect at the source's resolution
   (docs/camera.md measures both against Cycles).

A panoramic camera focuses on a sphere: for a round aperture the cap of
alpha around every chief ray is exact, and `blur_for_camera` runs
`blur_equirect` with it. A bladed panoramic lens turns its polygon with every
chief ray; it gets the round cap of the polygon's area (a note says so). So
does a lens so far out of focus that its kernel reaches past
`MAX_KERNEL_RADIUS` on the plane.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import _validate
from ._resampling import upsample_equirect
from .aperture import Disk, cell_weights
from .blur import blur_equirect, coarse_blur
from .blur_info import BlurInfo
from .camera import Camera
from .errors import InvalidCubeError
from .geometry import directions_to_equirect_uv, equirect_uv_to_directions
from .profiles import Profile, ProfileLike, check_profile
from .progress import ProgressCallback, report

__all__ = ["RADIUS_NODES", "INTERPOLATIONS", "MARGIN_PIXELS", "OUTSIDE_CAMERA", "CameraBlurInfo",
           "WindowPlate", "blur_for_camera", "window_plate", "window_values"]

#: Grid nodes across the kernel's smaller half-axis, by default (docs/camera.md: the error against nodes).
RADIUS_NODES = 40.0

#: The finest grid spacing, in source texels (docs/camera.md: finer gains nothing the renderer shows).
FINEST_SPACING = 0.125

#: Render pixels the window is widened by on each side (the pixel filter: Blackman-Harris 1.5 px reaches 0.75).
MARGIN_PIXELS = 2.0

#: How the renderer reads the source (the Environment Texture node's interpolation).
INTERPOLATIONS: tuple[str, ...] = ("Linear", "Closest")

#: Values of ``outside=``: the sky the camera cannot see gets the cap blur of alpha coarse (at most a
#: quarter of the width), exact, or is the source's.
OUTSIDE_CAMERA: tuple[str, ...] = ("coarse", "exact", "source")

#: Beyond this kernel radius on the window plane (tan 45°: a blur of 90° across on the axis) the
#: round cap of alpha is used (`blur_for_camera`'s note says so).
MAX_KERNEL_RADIUS = 1.0

#: Most grid cells (nodes) the window's grid may have; past it the spacing grows (64 MB a channel in float64).
MAX_NODES = 8_000_000


@dataclasses.dataclass(frozen=True)
class CameraBlurInfo:
    """What `blur_for_camera` did.

    Attributes
    ----------
    path : str
        "window" (the thin lens on the window plane, the cap beyond it) or
        "cap" (a panoramic camera: the cap everywhere).
    alpha_deg : float
        The on-axis cone angle 2 atan(R / F), degrees (the cap's).
    spacing : float
        The grid's node spacing on the window plane z = 1 (0 for "cap").
    grid_shape : tuple of int
        (rows, cols) of B's grid ((0, 0) for "cap").
    window_fraction : float
        Share of the output's pixels that took the window's value.
    seconds : float
        Wall time.
    notes : tuple of str
    plate : WindowPlate or None
        With ``plate=True``: B on the window plane, for the camera's rays.
    outside_work_size : int or None
        With ``outside="coarse"``: the width the sky beyond the window was
        blurred at; None otherwise.
    """

    path: str
    alpha_deg: float
    spacing: float
    grid_shape: tuple[int, int]
    window_fraction: float
    seconds: float
    notes: tuple[str, ...] = ()
    plate: WindowPlate | None = None
    outside_work_size: int | None = None

    def as_blur_info(self, camera: Camera, work_size: int, profile: Profile) -> BlurInfo:
        """The same run as a `BlurInfo` (method "camera" on the equirect grid), for tools that keep `BlurInfo`s.

        With a plate, ``plate_window`` carries its geometry (`WindowPlate.window`).
        """
        lens = f"the blur of this camera's lens: {camera.describe()}"
        return BlurInfo(method="camera", alpha_deg=self.alpha_deg, face_size=None, work_size=work_size,
                        seconds=self.seconds, notes=(lens,) + self.notes, computed_fraction=self.window_fraction
                        if self.path == "window" else 1.0, profile=profile, grid="equirect",
                        outside_work_size=self.outside_work_size,
                        plate_window=None if self.plate is None else self.plate.window)


def _fast_length(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n (a length pocketfft transforms fast)."""
    best = 1 << max(n - 1, 1).bit_length()
    p5 = 1
    while p5 < 2 * n:
        p35 = p5
        while p35 < 2 * n:
            length = p35
            while length < n:
                length *= 2
            best = min(best, length)
            p35 *= 3
        p5 *= 5
    return best


def _convolve(values: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """The 'valid' 2-D convolution of (Y, X, C) `values` with (ky, kx) `kernel`, per channel, float64 FFT."""
    ny, nx = values.shape[0] - kernel.shape[0] + 1, values.shape[1] - kernel.shape[1] + 1
    shape = (_fast_length(values.shape[0]), _fast_length(values.shape[1]))
    spectrum = np.fft.rfft2(kernel, shape)
    out = np.empty((ny, nx, values.shape[2]))
    ky, kx = kernel.shape[0] - 1, kernel.shape[1] - 1
    for c in range(values.shape[2]):
        full = np.fft.irfft2(np.fft.rfft2(values[:, :, c], shape) * spectrum, shape)
        out[:, :, c] = full[ky:ky + ny, kx:kx + nx]
    return out


def _pole_padded(img: np.ndarray) -> np.ndarray:
    """(H + 2, W + 1, C) float32: a row beyond each pole (the row itself half a turn away) and column 0 again."""
    height, width = img.shape[:2]
    half = np.roll(img, width // 2, axis=1)
    rows = np.concatenate([half[:1], img, half[-1:]], axis=0)
    return np.concatenate([rows, rows[:, :1]], axis=1).astype(np.float32, copy=False)


def _sample(img: np.ndarray, camera: Camera, xs: np.ndarray, ys: np.ndarray, interpolation: str,
            threads: int | None = None, rows_per_chunk: int = 64) -> np.ndarray:
    """The source at the window-plane nodes (xs, ys) as the renderer reads it: (len(ys), len(xs), C) float64.

    "Linear": bilinear between pixel centres, wrapping in longitude and across
    the poles as `cubefilt_core.resample.sample_equirect` (whose result it
    equals to float32 rounding); "Closest": the pixel holding the direction.
    Blocks of rows go to `threads` worker threads (None: every core; NumPy
    releases the GIL in the trigonometry and the gathers).
    """
    right, up, forward = camera.axes
    height, width = img.shape[:2]
    channels = img.shape[2]
    out = np.empty((len(ys), len(xs), channels))
    padded = _pole_padded(img).reshape(-1, channels) if interpolation == "Linear" else None
    stride = width + 1

    def block(start: int) -> None:
        y = ys[start:start + rows_per_chunk]
        dx = xs[None, :] * right[0] + y[:, None] * up[0] + forward[0]
        dy = xs[None, :] * right[1] + y[:, None] * up[1] + forward[1]
        dz = xs[None, :] * right[2] + y[:, None] * up[2] + forward[2]
        u = 0.5 - np.arctan2(dy, dx) / (2.0 * np.pi)                  # Blender's equirect (SPEC.md)
        v = 0.5 + np.arctan2(dz, np.hypot(dx, dy)) / np.pi
        if padded is None:
            cols = np.minimum((u * width).astype(np.int64), width - 1)
            rows = np.minimum(((1.0 - v) * height).astype(np.int64), height - 1)
            out[start:start + len(y)] = img[rows, cols]
            return
        fx = u * width - 0.5
        fy = (1.0 - v) * height - 0.5
        x0 = np.floor(fx)
        y0 = np.floor(fy)
        wx = (fx - x0).astype(np.float32)[..., None]
        wy = (fy - y0).astype(np.float32)[..., None]
        index = (y0.astype(np.int64) + 1) * stride + x0.astype(np.int64) % width
        top = padded[index] * (1 - wx) + padded[index + 1] * wx
        bottom = padded[index + stride] * (1 - wx) + padded[index + stride + 1] * wx
        out[start:start + len(y)] = top * (1 - wy) + bottom * wy

    starts = range(0, len(ys), rows_per_chunk)
    workers = min(os.cpu_count() or 1, len(starts)) if threads is None else max(1, int(threads))
    if workers == 1:
        for start in starts:
            block(start)
    else:
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(block, starts))
    return out


@dataclasses.dataclass(frozen=True)
class _Grid:
    """B's nodes on the window plane: x = x0 + i h, y = y0 + j h."""

    x0: float
    y0: float
    spacing: float
    values: np.ndarray   # (ny, nx, C) float64

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """B at window-plane points (K,) each, bilinear between nodes (clamped to the grid): (K, C) float64."""
        ny, nx = self.values.shape[:2]
        gx = np.clip((x - self.x0) / self.spacing, 0.0, nx - 1.0)
        gy = np.clip((y - self.y0) / self.spacing, 0.0, ny - 1.0)
        i0 = np.minimum(gx.astype(np.int64), nx - 2)
        j0 = np.minimum(gy.astype(np.int64), ny - 2)
        fx = (gx - i0)[:, None]
        fy = (gy - j0)[:, None]
        v = self.values
        return ((v[j0, i0] * (1 - fx) + v[j0, i0 + 1] * fx) * (1 - fy)
                + (v[j0 + 1, i0] * (1 - fx) + v[j0 + 1, i0 + 1] * fx) * fy)


@dataclasses.dataclass(frozen=True)
class WindowPlate:
    """B on the camera's window plane, an image for the camera's rays to read instead of the equirect.

    A world texture in the camera's own projection: the direction d reads
    the plate at x = d.right / d.forward, y = d.up / d.forward, inside
    `bounds` and where d.forward > 0 (the add-on's nodes do this lookup;
    docs/camera.md measures it against storing B in the equirect).

    Attributes
    ----------
    pixels : (rows, cols, C) ndarray, dtype of the source
        Row 0 at the top (y = y_max), column 0 at x = x_min; pixel (r, c)
        holds B at its centre.
    bounds : (x_min, x_max, y_min, y_max)
        The plate's outer edges on the plane z = 1 of camera space.
    right, up, forward : (3,) ndarray
        Camera space's axes in world coordinates.
    """

    pixels: np.ndarray
    bounds: tuple[float, float, float, float]
    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray

    @property
    def window(self) -> tuple[float, ...]:
        """The geometry as 13 plain floats: the bounds, then right, up and forward (`from_window` reads them)."""
        return tuple(float(v) for v in (*self.bounds, *self.right, *self.up, *self.forward))

    @classmethod
    def from_window(cls, pixels: np.ndarray, window: tuple[float, ...]) -> WindowPlate:
        """Inverse of `window`, with the plate's pixels."""
        values = np.asarray(window, dtype=np.float64)
        return cls(pixels, tuple(float(v) for v in values[:4]), values[4:7], values[7:10], values[10:13])


def window_plate(grid: _Grid, camera: Camera, dtype: np.dtype) -> WindowPlate:
    """The grid itself as a plate: pixel (r, c) is node (ny - 1 - r, c), so the renderer's Linear lookup
    interpolates between the very values computed (no second resampling)."""
    ny, nx = grid.values.shape[:2]
    h = grid.spacing
    bounds = (grid.x0 - h / 2, grid.x0 + (nx - 0.5) * h, grid.y0 - h / 2, grid.y0 + (ny - 0.5) * h)
    right, up, forward = camera.axes
    return WindowPlate(grid.values[::-1].astype(dtype), bounds, right.copy(), up.copy(), forward.copy())


def window_values(img: np.ndarray, camera: Camera, *, profile: ProfileLike = "uniform",
                  radius_nodes: float = RADIUS_NODES, interpolation: str = "Linear",
                  bounds: tuple[float, float, float, float] | None = None, threads: int | None = None,
                  keep: bool = False) -> _Grid:
    """B, the thin lens's background, on a grid over the (widened) window of a perspective camera.

    Parameters
    ----------
    img : (H, W, C) ndarray
        Equirect source (checked by the caller).
    camera : Camera
        Perspective.
    profile, radius_nodes, interpolation
        See `blur_for_camera`.
    bounds : (x_min, x_max, y_min, y_max), optional
        The rectangle of the window plane to cover; default the window
        widened by the margins.
    threads : int, optional
        Worker threads reading the source (None: every core).
    keep : bool
        Keep the grid for one reuse by the next call (see Returns).

    Returns
    -------
    _Grid
        Nodes x0 + i h, y0 + j h with B's (ny, nx, C) float64 values
        (read-only). With `keep`, it is kept for the next call: the same
        request then (the add-on's plate and then its equirect, two stages)
        gets it back without computing, recognised by every value it depends
        on and a digest of the pixels; any next call drops it.
    """
    prof = profile if isinstance(profile, Profile) else check_profile(profile)
    width = img.shape[1]
    if bounds is None:
        bounds = _widened_window(camera, width)
    key = None
    with _LAST_GRID_LOCK:
        if _LAST_GRID:  # a grid kept for one reuse: taken if it is this one, dropped either way
            kept_key, kept = _LAST_GRID
            _LAST_GRID.clear()
            key = _grid_key(img, camera, prof, radius_nodes, interpolation, bounds)
            if kept_key == key:
                return kept
    grid = _compute_grid(img, camera, prof, radius_nodes, interpolation, bounds, threads)
    if keep:
        key = key or _grid_key(img, camera, prof, radius_nodes, interpolation, bounds)
        with _LAST_GRID_LOCK:
            _LAST_GRID[:] = [key, grid]
    return grid


#: A grid kept for the next call (``keep=True``): a request's plate, then its equirect (two stages), share it.
_LAST_GRID: list = []
_LAST_GRID_LOCK = threading.Lock()


def _grid_key(img: np.ndarray, camera: Camera, profile: Profile, radius_nodes: float, interpolation: str,
              bounds: tuple[float, float, float, float]) -> str:
    """Everything `_compute_grid`'s result depends on, hashed (the pixels byte for byte: BLAKE2b)."""
    h = hashlib.blake2b(digest_size=16)
    data = np.ascontiguousarray(img)
    h.update(f"{data.shape}|{data.dtype.str}|{camera.to_dict()}|{profile.weights}|{radius_nodes!r}|{interpolation}|"
             f"{tuple(map(float, bounds))}|".encode())
    h.update(memoryview(data).cast("B"))
    return h.hexdigest()


def _compute_grid(img: np.ndarray, camera: Camera, prof: Profile, radius_nodes: float, interpolation: str,
                  bounds: tuple[float, float, float, float], threads: int | None) -> _Grid:
    """`window_values` without its cache."""
    width = img.shape[1]
    aperture = camera.aperture
    radius = camera.kernel_radius
    hx, hy = aperture.half_extent
    texel = 2.0 * math.pi / width
    h = min(max(radius * min(hx, hy) / radius_nodes, texel * FINEST_SPACING), texel / 2.0)
    x_lo, x_hi, y_lo, y_hi = bounds
    # the source's nodes: the window and the kernel's half-extent beyond it on each side
    span_x, span_y = x_hi - x_lo + 2.0 * radius * hx, y_hi - y_lo + 2.0 * radius * hy
    if span_x * span_y / (h * h) > MAX_NODES:
        h = math.sqrt(span_x * span_y / MAX_NODES)
    nx = int(math.ceil((x_hi - x_lo) / h)) + 1
    ny = int(math.ceil((y_hi - y_lo) / h)) + 1
    kx = int(math.ceil(radius * hx / h + 0.5))
    ky = int(math.ceil(radius * hy / h + 0.5))
    kernel = cell_weights(aperture, radius, (np.arange(-kx, kx + 2) - 0.5) * h,
                          (np.arange(-ky, ky + 2) - 0.5) * h, prof)
    xs = x_lo + (np.arange(-kx, nx + kx)) * h
    ys = y_lo + (np.arange(-ky, ny + ky)) * h
    source = _sample(img, camera, xs, ys, interpolation, threads)
    values = np.maximum(_convolve(source, kernel), 0.0)
    values.setflags(write=False)
    return _Grid(x_lo, y_lo, h, values)


def _widened_window(camera: Camera, width: int) -> tuple[float, float, float, float]:
    """The window plus `MARGIN_PIXELS` render pixels and two source texels on each side, on the plane z = 1."""
    x0, x1, y0, y1 = camera.window()
    # a source texel (2 pi / W radians) is at most that long on the plane at the window's farthest corner
    corner = max(abs(x0), abs(x1)) ** 2 + max(abs(y0), abs(y1)) ** 2 + 1.0
    margin = MARGIN_PIXELS * camera.pixel_size() + 2.0 * (2.0 * math.pi / width) * corner
    return x0 - margin, x1 + margin, y0 - margin, y1 + margin


def _pixel_span(camera: Camera, bounds: tuple[float, float, float, float], width: int,
                height: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows (increasing) and columns (wrapping) of the equirect pixels a window-plane rectangle can reach.

    From its boundary, 512 points an edge (a great-circle arc: its latitude
    peak lies on the edge, not at a corner), widened by two pixels; every
    row and column when a pole lies inside.
    """
    right, up, forward = camera.axes
    x_lo, x_hi, y_lo, y_hi = bounds
    t = np.linspace(0.0, 1.0, 513)
    along_x, along_y = x_lo + (x_hi - x_lo) * t, y_lo + (y_hi - y_lo) * t
    xs = np.concatenate([along_x, np.full_like(t, x_hi), along_x[::-1], np.full_like(t, x_lo)])
    ys = np.concatenate([np.full_like(t, y_lo), along_y, np.full_like(t, y_hi), along_y[::-1]])
    u, v = directions_to_equirect_uv(xs[:, None] * right + ys[:, None] * up + forward)
    rows = (1.0 - v) * height
    row_lo, row_hi = int(max(math.floor(rows.min()) - 2, 0)), int(min(math.ceil(rows.max()) + 2, height))
    all_cols = np.arange(width)
    for pole in (1.0, -1.0):
        z = pole * forward[2]
        if z > 0 and x_lo <= pole * right[2] / z <= x_hi and y_lo <= pole * up[2] / z <= y_hi:
            if pole > 0:
                row_lo = 0
            else:
                row_hi = height
            return np.arange(row_lo, row_hi), all_cols
    cols = np.sort(u * width)
    gaps = np.diff(np.append(cols, cols[0] + width))
    widest = int(np.argmax(gaps))                      # the longitudes the boundary leaves out
    first = math.floor(cols[(widest + 1) % len(cols)]) - 2
    span = int(math.ceil(width - gaps[widest])) + 5
    return np.arange(row_lo, row_hi), all_cols if span >= width else (first + np.arange(span)) % width


def _read_back(grid: _Grid, camera: Camera, out: np.ndarray, bounds: tuple[float, float, float, float],
               rows_per_chunk: int = 128) -> int:
    """Set `out`'s pixels whose centre direction is in `bounds` to B there (bilinear); returns how many."""
    right, up, forward = camera.axes
    height, width = out.shape[:2]
    x_lo, x_hi, y_lo, y_hi = bounds
    span_rows, cols = _pixel_span(camera, bounds, width, height)
    u = (cols + 0.5) / width
    count = 0
    for start in range(0, len(span_rows), rows_per_chunk):
        rows = span_rows[start:start + rows_per_chunk]
        dirs = equirect_uv_to_directions(u[None, :], 1.0 - (rows[:, None] + 0.5) / height)
        z = dirs @ forward
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (dirs @ right) / z
            y = (dirs @ up) / z
        inside = (z > 0) & (x >= x_lo) & (x <= x_hi) & (y >= y_lo) & (y <= y_hi)
        if not inside.any():
            continue
        r, c = np.nonzero(inside)
        out[rows[r], cols[c]] = grid.at(x[r, c], y[r, c])
        count += len(r)
    return count


def _resized(img: np.ndarray, width: int) -> np.ndarray:
    """`img` itself at its own width, else enlarged bilinearly to width x width / 2."""
    if img.shape[1] == width:
        return img
    return upsample_equirect(img, width, width // 2).astype(img.dtype, copy=False)


def blur_for_camera(
    img: np.ndarray,
    camera: Camera,
    *,
    profile: ProfileLike = "uniform",
    outside: str = "coarse",
    radius_nodes: float = RADIUS_NODES,
    interpolation: str = "Linear",
    width: int | None = None,
    plate: bool = False,
    nonfinite: str = "error",
    threads: int | None = None,
    progress: ProgressCallback | None = None,
    return_info: bool = False,
) -> np.ndarray | tuple[np.ndarray, CameraBlurInfo]:
    """The world as `camera`'s thin lens renders it, prefiltered: render it without depth of field.

    Parameters
    ----------
    img : (H, W, C) ndarray of float16, float32 or float64
        Blender-convention equirect source (`cubefilt_core.geometry`), W == 2 H.
    camera : Camera
        The camera (`cubefilt_core.camera`): its frame, orientation, focus,
        f-stop and aperture (blades, rotation, ratio).
    profile : str or sequence of float
        Radial lens profile over the aperture (`cubefilt_core.profiles`; ring
        k covers the shape scaled by [(k - 1) / K, k / K]).
    outside : {'coarse', 'exact', 'source'}
        The pixels the camera cannot see: the cap blur of the on-axis alpha at
        a low resolution ('coarse', default: reflections and the viewport stay
        plausible), at full resolution ('exact'), or the source's.
    radius_nodes : float
        Grid nodes across the kernel's smaller half-axis on the window plane,
        > 0 (default `RADIUS_NODES`; the spacing stays within an eighth and
        a half of a source texel).
    interpolation : {'Linear', 'Closest'}
        How the renderer reads the source (the Environment Texture node's).
    width : int, optional
        The stored image's width (its height is half), default the source's:
        the renderer interpolates the stored image again, which softens the
        edges of small bokeh; a finer image keeps them (docs/camera.md).
    plate : bool
        Also return B on the window plane's grid as a `WindowPlate`, for the
        camera's rays to read instead of the equirect (``info.plate``; its
        pixels are the grid's nodes, at most `MAX_NODES`).
    nonfinite : {'error', 'zero'}
        As `blur_equirect`.
    threads : int, optional
        Worker threads for reading the source and for the cap blur beyond
        the window (None: every core); the result does not depend on it.
    progress, return_info
        As `blur_equirect`; the info is a `CameraBlurInfo`.

    Returns
    -------
    out : (width / 2, width, C) ndarray, dtype of `img`, >= 0 where `img` is
    info : CameraBlurInfo (with ``return_info=True``)
    """
    start = time.perf_counter()
    img = _validate.check_equirect(img)
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a cubefilt_core.camera.Camera; got {type(camera).__name__}.")
    prof = check_profile(profile)
    _validate.check_choice("outside", outside, OUTSIDE_CAMERA)
    _validate.check_choice("interpolation", interpolation, INTERPOLATIONS)
    radius_nodes = _validate.check_positive("radius_nodes", radius_nodes, "grid nodes across the kernel's radius")
    img, _ = _validate.check_finite("img", img, nonfinite)
    stored = img.shape[1] if width is None else _validate.check_size("width", width, 2)
    if stored % 2 or stored < img.shape[1]:
        raise InvalidCubeError(f"width must be even and at least the source's {img.shape[1]} (the stored image is "
                               f"width x width / 2); got {width}.")
    alpha = camera.alpha_deg
    notes: tuple[str, ...] = ()
    if camera.type == "PERSP" and camera.kernel_radius * max(camera.aperture.half_extent) > MAX_KERNEL_RADIUS:
        notes = (f"A lens this far out of focus (the background's blur {alpha:.3g}° across on the axis) is blurred by "
                 f"the round blur of that angle everywhere: its own shape would take a window plane far wider than "
                 f"the frame.",)
    if camera.type == "PANO" or notes:
        if camera.type == "PANO" and (not isinstance(camera.aperture, Disk) or camera.ratio != 1.0):
            area = camera.aperture.area / math.pi
            alpha = math.degrees(2.0 * math.atan(camera.kernel_radius * math.sqrt(area)))
            notes = (f"A panoramic camera turns its aperture with every ray: the background gets the round blur "
                     f"of the same area ({alpha:.3g}°), not the shape of {camera.describe()}.",)
        out = _resized(blur_equirect(img, alpha, "auto", profile=prof, threads=threads, progress=progress), stored)
        info = CameraBlurInfo("cap", alpha, 0.0, (0, 0), 0.0, time.perf_counter() - start, notes)
        return (out, info) if return_info else out
    bounds = _widened_window(camera, img.shape[1])
    grid = window_values(img, camera, profile=prof, radius_nodes=radius_nodes, interpolation=interpolation,
                         bounds=bounds, threads=threads, keep=plate)
    report(progress, 0.5)
    work = None
    if outside == "source":
        out = img.copy()
    elif outside == "exact":
        out = blur_equirect(img, alpha, "exact", profile=prof, threads=threads)
    else:
        out, work = coarse_blur(img, alpha, prof, threads)
    out = _resized(out, stored)
    count = _read_back(grid, camera, out, bounds)
    window = window_plate(grid, camera, img.dtype) if plate else None
    report(progress, 1.0)
    texels = grid.spacing / (2.0 * math.pi / img.shape[1])
    if texels > 0.5:  # `MAX_NODES` spread over a very wide frame
        notes = (f"The frame is so wide that its grid of {MAX_NODES:,} nodes is {texels:.2g} source pixels apart, "
                 f"coarser than the half pixel that keeps the sky's detail: a narrower lens, or a smaller source, "
                 f"is more accurate.",)
    info = CameraBlurInfo("window", alpha, grid.spacing, grid.values.shape[:2], count / (out.shape[0] * out.shape[1]),
                          time.perf_counter() - start, notes, plate=window, outside_work_size=work)
    return (out, info) if return_info else out

