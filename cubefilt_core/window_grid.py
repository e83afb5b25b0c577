"""The thin lens's background on the camera's window plane: the source sampled there, convolved, read back.

`cubefilt_core.thin_lens` is the model and its driver (`blur_for_camera`);
this module is its grid (steps 1 to 5 of that module's reading guide):
`window_values` samples the source at the nodes of a grid over the widened
window (`widened_window`) as the renderer reads it (`_sample`), convolves it
with the aperture's exact cell weights (`cubefilt_core.aperture.cell_weights`,
float64 FFTs: `cubefilt_core._convolution`) and keeps it for one reuse when asked;
`read_back` sets the equirect pixels whose centres fall on the grid
(`pixel_span` bounds them); `window_plate` hands the grid itself over as a
`WindowPlate` for camera rays.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import _validate
from ._convolution import valid_convolution
from .aperture import cell_weights
from .camera import Camera
from .geometry import directions_to_equirect_uv, equirect_uv_to_directions
from .profiles import Profile, ProfileLike, check_profile

__all__ = ["FINEST_SPACING", "MARGIN_PIXELS", "MAX_NODES", "MAX_READS", "PIXEL_NODES", "RADIUS_NODES", "READ_SPACING",
           "WIDE_NODES", "WIDE_NODES_PER_PIXEL", "WIDE_SPACING", "GridLayout", "WindowGrid", "WindowPlate",
           "grid_layout", "pixel_span", "read_back", "widened_window", "window_plate", "window_values"]

#: Grid nodes across the kernel's smaller half-axis, by default (docs/camera.md: the error against nodes).
RADIUS_NODES = 10.0

#: Grid nodes across a render pixel, at least (docs/camera.md: a coarser plate softens small bokeh in the render).
PIXEL_NODES = 3.0

#: The farthest apart the source is read, in texels: a node coarser than that holds the mean of reads over its cell.
READ_SPACING = 1.0

#: The finest grid spacing, in source texels (docs/camera.md: finer gains nothing the renderer shows).
FINEST_SPACING = 0.0625

#: A grid that would take more than `WIDE_NODES` nodes, or `WIDE_NODES_PER_PIXEL` a render pixel where that is
#: more, is made coarser to keep to them, to `WIDE_SPACING` of a texel at most (docs/camera.md: the finest
#: spacing pays on a long lens's small frame, not on a wide one's at 960 x 540; at 3840 x 2160 an eighth of a
#: texel is two render pixels, too coarse for small bokeh).
WIDE_NODES, WIDE_NODES_PER_PIXEL, WIDE_SPACING = 1_000_000, 2.0, 0.125

#: Render pixels the window is widened by on each side (the pixel filter: Blackman-Harris 1.5 px reaches 0.75).
MARGIN_PIXELS = 2.0

#: Most grid cells (nodes) the window's grid may have; past it the spacing grows (64 MB a channel in float64).
MAX_NODES = 8_000_000

#: Most reads of the source a grid may take (its nodes times their subsamples squared): past it a node takes
#: fewer, farther apart than `READ_SPACING` (a very wide lens on a very large source).
MAX_READS = 4 * MAX_NODES


def _pole_padded(img: np.ndarray, rows: int = 1) -> np.ndarray:
    """(H + 2 * rows, W + 1, C) float32: `rows` rows beyond each pole, column 0 again.

    Row -k is row k - 1 half a turn away, row H - 1 + k row H - k (clamped to the image when H < rows).
    """
    height, width = img.shape[:2]
    beyond = np.minimum(np.arange(rows), height - 1)
    padded = np.empty((height + 2 * rows, width + 1, img.shape[2]), dtype=np.float32)  # one copy of the image
    padded[rows:rows + height, :width] = img
    padded[:rows, :width] = np.roll(img[beyond[::-1]], width // 2, axis=1)
    padded[rows + height:, :width] = np.roll(img[height - 1 - beyond], width // 2, axis=1)
    padded[:, width] = padded[:, 0]
    return padded


def _bspline_weights(t: np.ndarray) -> tuple[np.ndarray, ...]:
    """The uniform cubic B-spline's four weights at fraction t in [0, 1), taps -1 .. 2 (Cycles' Cubic)."""
    s = 1.0 - t
    w0, w3 = s * s * s / 6.0, t * t * t / 6.0
    w1 = (3.0 * t * t * (t - 2.0) + 4.0) / 6.0
    return w0, w1, 1.0 - w0 - w1 - w3, w3


def _cubic(padded: np.ndarray, stride: int, width: int, x0: np.ndarray, y0: np.ndarray, tx: np.ndarray,
           ty: np.ndarray) -> np.ndarray:
    """Cubic B-spline reads of `_pole_padded(img, 2)` (flat, rows of `stride`) at pixel coordinates x0 + tx, y0 + ty."""
    wx = [w.astype(np.float32)[..., None] for w in _bspline_weights(tx)]
    wy = [w.astype(np.float32)[..., None] for w in _bspline_weights(ty)]
    cols = [(x0.astype(np.int64) + k - 1) % width for k in range(4)]
    first = (y0.astype(np.int64) + 1) * stride  # tap -1 of row y0 sits at padded row y0 + 1
    total = None
    for j in range(4):
        row = first + j * stride
        line = sum(padded[row + cols[k]] * wx[k] for k in range(4))
        total = line * wy[j] if total is None else total + line * wy[j]
    return total


def _sample(img: np.ndarray, camera: Camera, xs: np.ndarray, ys: np.ndarray, interpolation: str,
            threads: int | None = None, rows_per_chunk: int = 64, subsamples: int = 1,
            spacing: float = 0.0) -> np.ndarray:
    """The source at the window-plane nodes (xs, ys) as the renderer reads it: (len(ys), len(xs), C).

    float64 for a float64 source, float32 otherwise.

    "Linear": bilinear between pixel centres, wrapping in longitude and across
    the poles as `cubefilt_core.resample.sample_equirect` (whose result it
    equals to float32 rounding); "Cubic": the uniform cubic B-spline through
    the 4 x 4 pixel centres around it (Cycles' Cubic, which smooths: it does
    not pass through the pixels' values), wrapping the same way; "Closest":
    the pixel holding the direction.
    With `subsamples` s > 1 a node holds the mean of s x s reads spread evenly
    over its cell, `spacing` wide (the midpoints of s x s equal parts).
    Blocks of rows go to `threads` worker threads (None: every core; NumPy
    releases the GIL in the trigonometry and the gathers).
    """
    right, up, forward = camera.axes
    height, width = img.shape[:2]
    channels = img.shape[2]
    out = np.empty((len(ys), len(xs), channels), dtype=np.float64 if img.dtype == np.float64 else np.float32)
    pad = {"Linear": 1, "Cubic": 2}.get(interpolation, 0)
    padded = _pole_padded(img, pad).reshape(-1, channels) if pad else None
    stride = width + 1
    offsets = ((np.arange(subsamples) + 0.5) / subsamples - 0.5) * spacing

    def read(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        dx = x[None, :] * right[0] + y[:, None] * up[0] + forward[0]
        dy = x[None, :] * right[1] + y[:, None] * up[1] + forward[1]
        dz = x[None, :] * right[2] + y[:, None] * up[2] + forward[2]
        u = 0.5 - np.arctan2(dy, dx) / (2.0 * np.pi)                  # Blender's equirect (SPEC.md)
        v = 0.5 + np.arctan2(dz, np.hypot(dx, dy)) / np.pi
        if padded is None:
            cols = np.minimum((u * width).astype(np.int64), width - 1)
            rows = np.minimum(((1.0 - v) * height).astype(np.int64), height - 1)
            return img[rows, cols]
        fx = u * width - 0.5
        fy = (1.0 - v) * height - 0.5
        x0 = np.floor(fx)
        y0 = np.floor(fy)
        if pad == 2:
            return _cubic(padded, stride, width, x0, y0, fx - x0, fy - y0)
        wx = (fx - x0).astype(np.float32)[..., None]
        wy = (fy - y0).astype(np.float32)[..., None]
        index = (y0.astype(np.int64) + 1) * stride + x0.astype(np.int64) % width
        top = padded[index] * (1 - wx) + padded[index + 1] * wx
        bottom = padded[index + stride] * (1 - wx) + padded[index + stride + 1] * wx
        return top * (1 - wy) + bottom * wy

    def block(start: int) -> None:
        y = ys[start:start + rows_per_chunk]
        if subsamples == 1:
            out[start:start + len(y)] = read(xs, y)
            return
        total = np.zeros((len(y), len(xs), channels))
        for oy in offsets:
            for ox in offsets:
                total += read(xs + ox, y + oy)
        out[start:start + len(y)] = total / (subsamples * subsamples)

    _validate.for_each(block, range(0, len(ys), rows_per_chunk), threads)
    return out


@dataclasses.dataclass(frozen=True)
class WindowGrid:
    """B's nodes on the window plane: x = x0 + i h, y = y0 + j h, values (ny, nx, C) float32 (float64 for a
    float64 source); `layout` is the grid `grid_layout` gave (its subsamples, the spacing asked for)."""

    x0: float
    y0: float
    spacing: float
    values: np.ndarray   # (ny, nx, C)
    layout: GridLayout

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


def window_plate(grid: WindowGrid, camera: Camera, dtype: np.dtype) -> WindowPlate:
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
                  keep: bool = False) -> WindowGrid:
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
        Worker threads reading the source and convolving it (None: every core).
    keep : bool
        Keep the grid for one reuse by the next call (see Returns).

    Returns
    -------
    WindowGrid
        Nodes x0 + i h, y0 + j h with B's (ny, nx, C) values (float32; float64 for a float64 source)
        (read-only). With `keep`, it is kept for the next call: the same
        request then (the add-on's plate and then its equirect, two stages)
        gets it back without computing, recognised by every value it depends
        on and a digest of the pixels; any next call drops it.
    """
    prof = check_profile(profile)
    threads = _validate.check_threads(threads)
    width = img.shape[1]
    if bounds is None:
        bounds = widened_window(camera, width)
    layout = grid_layout(camera, width, radius_nodes, bounds)
    key = None
    with _LAST_GRID_LOCK:
        if _LAST_GRID:  # a grid kept for one reuse: taken if it is this one, dropped either way
            kept_key, kept = _LAST_GRID
            _LAST_GRID.clear()
            key = _grid_key(img, camera, prof, layout, interpolation, bounds)
            if kept_key == key:
                return kept
    if not keep:
        return _compute_grid(img, layout, camera, prof, interpolation, bounds, threads)
    with ThreadPoolExecutor(1) as pool:  # the digest beside the grid (BLAKE2b releases the GIL): 0.5 s for 8K
        digest = pool.submit(lambda: key or _grid_key(img, camera, prof, layout, interpolation, bounds))
        grid = _compute_grid(img, layout, camera, prof, interpolation, bounds, threads)
        key = digest.result()
    with _LAST_GRID_LOCK:
        _LAST_GRID[:] = [key, grid]
    return grid


#: A grid kept for the next call (``keep=True``): a request's plate, then its equirect (two stages), share it.
_LAST_GRID: list = []
_LAST_GRID_LOCK = threading.Lock()


def _grid_key(img: np.ndarray, camera: Camera, profile: Profile, layout: GridLayout, interpolation: str,
              bounds: tuple[float, float, float, float]) -> str:
    """Everything `_compute_grid`'s result depends on, hashed (the pixels byte for byte: BLAKE2b)."""
    h = hashlib.blake2b(digest_size=16)
    data = np.ascontiguousarray(img)
    h.update(f"{data.shape}|{data.dtype.str}|{camera.to_dict()}|{profile.weights}|{layout}|{interpolation}|"
             f"{tuple(map(float, bounds))}|".encode())
    h.update(memoryview(data).cast("B"))
    return h.hexdigest()


@dataclasses.dataclass(frozen=True)
class GridLayout:
    """The grid `window_values` computes, from the camera and the source's width alone (no pixels).

    Attributes
    ----------
    spacing : float
        Between nodes, on the plane z = 1 of camera space.
    nx, ny : int
        The result's nodes across and down.
    kx, ky : int
        The kernel's half-extent in nodes: the source is read at (nx + 2 kx) x (ny + 2 ky) nodes.
    subsamples : int
        Reads across each node's cell, whose mean the node holds (s x s of them, `READ_SPACING` of a
        texel apart at most, within `MAX_READS`): 1, a read at the node, unless the spacing is coarser
        than that, where one read a node would alias the texels.
    asked : float
        The spacing the frame asks for; `spacing` is coarser where `MAX_NODES` would be exceeded.
    """

    spacing: float
    nx: int
    ny: int
    kx: int
    ky: int
    subsamples: int
    asked: float

    @property
    def nodes(self) -> int:
        """The nodes the source is read at."""
        return (self.nx + 2 * self.kx) * (self.ny + 2 * self.ky)


def grid_layout(camera: Camera, width: int, radius_nodes: float = RADIUS_NODES,
                bounds: tuple[float, float, float, float] | None = None) -> GridLayout:
    """The grid `window_values` computes for a `width`-pixel-wide source (W = 2 H).

    The spacing is the finer of the kernel's smaller half-axis / `radius_nodes` and a render pixel /
    `PIXEL_NODES`, never finer than `FINEST_SPACING` of a source texel (2 pi / W), nor than `WIDE_NODES`
    (or `WIDE_NODES_PER_PIXEL` render pixels, where more) allow where that is finer than `WIDE_SPACING`, nor
    than `MAX_NODES` allow; where it is coarser
    than `READ_SPACING` of a texel (a frame that cannot show the texels), a node holds the mean over its
    cell of enough reads that they are not (as many as `MAX_READS` allow).
    """
    radius = camera.kernel_radius
    hx, hy = camera.aperture.half_extent
    texel = 2.0 * math.pi / width
    h = max(min(radius * min(hx, hy) / radius_nodes, camera.pixel_size() / PIXEL_NODES), texel * FINEST_SPACING)
    x_lo, x_hi, y_lo, y_hi = widened_window(camera, width) if bounds is None else bounds
    # the source's nodes: the window and the kernel's half-extent beyond it on each side
    span_x, span_y = x_hi - x_lo + 2.0 * radius * hx, y_hi - y_lo + 2.0 * radius * hy
    budget = max(WIDE_NODES, WIDE_NODES_PER_PIXEL * camera.resolution_x * camera.resolution_y)
    h = max(h, min(math.sqrt(span_x * span_y / budget), texel * WIDE_SPACING))
    asked = h
    if span_x * span_y / (h * h) > MAX_NODES:
        h = math.sqrt(span_x * span_y / MAX_NODES)
    nx = int(math.ceil((x_hi - x_lo) / h)) + 1
    ny = int(math.ceil((y_hi - y_lo) / h)) + 1
    kx = int(math.ceil(radius * hx / h + 0.5))
    ky = int(math.ceil(radius * hy / h + 0.5))
    nodes = (nx + 2 * kx) * (ny + 2 * ky)
    subsamples = max(1, min(math.ceil(h / (texel * READ_SPACING) - 1e-9), math.isqrt(MAX_READS // nodes)))
    return GridLayout(h, nx, ny, kx, ky, subsamples, asked)


def _compute_grid(img: np.ndarray, layout: GridLayout, camera: Camera, prof: Profile, interpolation: str,
                  bounds: tuple[float, float, float, float], threads: int | None) -> WindowGrid:
    """`window_values` without its cache."""
    h, nx, ny, kx, ky = layout.spacing, layout.nx, layout.ny, layout.kx, layout.ky
    kernel = cell_weights(camera.aperture, camera.kernel_radius, (np.arange(-kx, kx + 2) - 0.5) * h,
                          (np.arange(-ky, ky + 2) - 0.5) * h, prof)
    xs = bounds[0] + (np.arange(-kx, nx + kx)) * h
    ys = bounds[2] + (np.arange(-ky, ny + ky)) * h
    source = _sample(img, camera, xs, ys, interpolation, threads, subsamples=layout.subsamples, spacing=h)
    values = valid_convolution(source, kernel, threads=threads)
    values.setflags(write=False)
    return WindowGrid(bounds[0], bounds[2], h, values, layout)


def widened_window(camera: Camera, width: int) -> tuple[float, float, float, float]:
    """The window plus `MARGIN_PIXELS` render pixels and two source texels on each side, on the plane z = 1."""
    x0, x1, y0, y1 = camera.window()
    # a source texel (2 pi / W radians) is at most that long on the plane at the window's farthest corner
    corner = max(abs(x0), abs(x1)) ** 2 + max(abs(y0), abs(y1)) ** 2 + 1.0
    margin = MARGIN_PIXELS * camera.pixel_size() + 2.0 * (2.0 * math.pi / width) * corner
    return x0 - margin, x1 + margin, y0 - margin, y1 + margin


def pixel_span(camera: Camera, bounds: tuple[float, float, float, float], width: int,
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


def read_back(grid: WindowGrid, camera: Camera, out: np.ndarray, bounds: tuple[float, float, float, float],
               rows_per_chunk: int = 128) -> int:
    """Set `out`'s pixels whose centre direction is in `bounds` to B there (bilinear); returns how many."""
    right, up, forward = camera.axes
    height, width = out.shape[:2]
    x_lo, x_hi, y_lo, y_hi = bounds
    span_rows, cols = pixel_span(camera, bounds, width, height)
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
