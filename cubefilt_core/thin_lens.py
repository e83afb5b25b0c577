"""The background a camera's thin lens renders, at every pixel of its frame: `blur_for_camera`.

Cycles' perspective camera focuses on the plane z = F of camera space (x
right, y up, z forward). For a sky at infinity the pixel whose chief ray
meets the plane z = 1 at p sees the directions (p - u / F, 1), u uniform
over the aperture A of radius R (`cubefilt_core.camera`). On that plane (the
camera's gnomonic plane) the background is therefore

    B(p) = (1 / |A|) ∫_A L(p - u / F) du = (L * K)(p),   K = 1_{A R/F} / |A R/F|,

a convolution with the aperture's own shape, the same at every p
(``kernel/camera/camera.h``, ``camera_sample_perspective``). Here:

The grid (steps 1 to 5) is `cubefilt_core.window_grid`'s:

1. the window (`Camera.window`, widened by `MARGIN_PIXELS` render pixels and
   two source texels for the pixel filter and the readback) gets a grid of
   spacing h, the finer of r / `RADIUS_NODES` (r the kernel's smaller
   half-axis on the plane) and a render pixel / `PIXEL_NODES`, never finer
   than `FINEST_SPACING` (a sixteenth) of a source texel (2 pi / W, W the
   source's width); a grid that would pass `WIDE_NODES` nodes (or
   `WIDE_NODES_PER_PIXEL` a render pixel, where more) is made coarser to
   keep to them, up to an eighth of a texel, and one that would
   pass `MAX_NODES` as far as it takes; widened by the kernel's half-extent
   (`window_grid.grid_layout`). Where h is coarser than a texel (a frame
   whose pixels cannot show the texels), each node holds the mean of the
   source over its cell, from reads at most a texel apart, so the texels do
   not alias;
2. the source is read at the grid's nodes as the renderer reads it
   (``interpolation``: "Linear" bilinear at pixel centres, as
   `cubefilt_core.resample.sample_equirect`; "Cubic" Cycles' cubic B-spline
   over the 4 x 4 pixels around; "Closest" the pixel itself);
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
import math
import time

import numpy as np

from . import _validate, window_grid
from ._resampling import upsample_equirect
from .aperture import Disk
from .blur import blur_equirect, coarse_blur
from .blur_info import BlurInfo
from .camera import Camera
from .errors import InvalidCubeError
from .profiles import Profile, ProfileLike, check_profile
from .progress import ProgressCallback, report
from .window_grid import RADIUS_NODES, WindowPlate, read_back, widened_window, window_plate, window_values

__all__ = ["INTERPOLATIONS", "MAX_KERNEL_RADIUS", "OUTSIDE_CAMERA", "CameraBlurInfo", "blur_for_camera",
           "on_window_plane"]

#: Beyond this kernel radius on the window plane (tan 45°: a blur of 90° across on the axis) the
#: round cap of alpha is used (`blur_for_camera`'s note says so).
MAX_KERNEL_RADIUS = 1.0

#: How the renderer reads the source (the Environment Texture node's interpolation).
INTERPOLATIONS: tuple[str, ...] = ("Linear", "Closest", "Cubic")

#: Values of ``outside=``: the sky the camera cannot see gets the cap blur of alpha coarse (at most a
#: quarter of the width), exact, or is the source's.
OUTSIDE_CAMERA: tuple[str, ...] = ("coarse", "exact", "source")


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


def on_window_plane(camera: Camera) -> bool:
    """Whether `blur_for_camera` blurs this camera's frame on its window plane (and can give a plate): a perspective
    camera whose kernel fits `MAX_KERNEL_RADIUS`; else the cap of its alpha everywhere."""
    return camera.type == "PERSP" and camera.kernel_radius * max(camera.aperture.half_extent) <= MAX_KERNEL_RADIUS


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
        > 0 (default `RADIUS_NODES`; a render pixel / `PIXEL_NODES` is the
        spacing where that is finer, and a sixteenth of a source texel the
        finest: `window_grid.grid_layout`).
    interpolation : {'Linear', 'Closest', 'Cubic'}
        How the renderer reads the source (the Environment Texture node's;
        'Cubic' is Cycles' cubic B-spline).
    width : int, optional
        The stored image's width (its height is half), default the source's:
        the renderer interpolates the stored image again, which softens the
        edges of small bokeh; a finer image keeps them (docs/camera.md).
    plate : bool
        Also return B on the window plane's grid as a `WindowPlate`, for the
        camera's rays to read instead of the equirect (``info.plate``; its
        pixels are the grid's nodes, at most `window_grid.MAX_NODES`).
    nonfinite : {'error', 'zero'}
        As `blur_equirect`.
    threads : int, optional
        Worker threads for reading the source, the grid's convolution and
        the cap blur beyond the window (None: every core); the result does
        not depend on it.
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
    threads = _validate.check_threads(threads)
    img, _ = _validate.check_finite("img", img, nonfinite)
    stored = img.shape[1] if width is None else _validate.check_size("width", width, 2)
    if stored % 2 or stored < img.shape[1]:
        raise InvalidCubeError(f"width must be even and at least the source's {img.shape[1]} (the stored image is "
                               f"width x width / 2); got {width}.")
    alpha = camera.alpha_deg
    notes: tuple[str, ...] = ()
    if camera.type == "PERSP" and not on_window_plane(camera):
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
    bounds = widened_window(camera, img.shape[1])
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
    count = read_back(grid, camera, out, bounds)
    window = window_plate(grid, camera, img.dtype) if plate else None
    report(progress, 1.0)
    layout = grid.layout
    pixels = layout.spacing / camera.pixel_size()
    texels = layout.spacing / layout.subsamples / (2.0 * math.pi / img.shape[1])
    capped = layout.spacing > layout.asked * (1 + 1e-9)  # `window_grid.MAX_NODES`, and `MAX_READS`, at work
    if capped and (pixels > 1.0 or texels > 2.0 * window_grid.READ_SPACING):
        notes = (f"The frame's grid is capped at {window_grid.MAX_NODES:,} nodes: they are {pixels:.2g} render pixels "
                 f"apart, and its reads {texels:.2g} source pixels, so the smallest bokeh soften a little (a smaller "
                 f"render, a smaller source or a lens nearer its focus keeps them).",)
    info = CameraBlurInfo("window", alpha, grid.spacing, grid.values.shape[:2], count / (out.shape[0] * out.shape[1]),
                          time.perf_counter() - start, notes, plate=window, outside_work_size=work)
    return (out, info) if return_info else out

