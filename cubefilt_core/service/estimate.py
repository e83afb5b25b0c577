"""How long a blur will make the artist wait, and the memory it needs, from the request alone (no pixels).

The add-on shows it before the click for large images, with what Half would
cost. The time is a model of the equirect engine's work (`filters._equirect`)
and of the add-on's own steps, fitted to measured runs on a 2-core machine
(docs/blender.md, "Before the click"):

- the engine, at working width w (height h = w / 2, p = w h pixels) with a
  cap spanning s = min(h, alpha h / 180 + 1) input rows:
  ``a p + c h s + b p s`` (per-pixel transforms, per row-pair kernels,
  per-pixel-row products);
- auto working below the source's width: its self-check and upsampling,
  ``d + e P`` for the result's P pixels;
- the add-on: reading, hashing and writing the pixels, ``f P_s`` for the
  source's P_s pixels.

Within about 25 % of the measured runs on that machine (the fit's table is in
the docs); other machines differ by their speed, which `SpeedCalibration`
learns from the session's blurs. Only the equirect methods (Auto, Exact) are
estimated: the cube methods are the paper's, for comparison.

The camera's own lens (`estimate_camera_blur`) costs its grid's nodes
(`window_grid.grid_layout`); an animated bake (`estimate_bake`) its images.
"""

from __future__ import annotations

import dataclasses
import math

from ..camera import Camera
from ..memory import estimate_peak_bytes
from ..planner import (
    DEFAULT_TOLERANCE,
    EQUIRECT_ERROR_EXPONENT,
    EQUIRECT_PIXELS_PER_RADIUS,
    effective_tan,
    plan_equirect_blur,
)
from ..region import region_fraction
from ..thin_lens import on_window_plane
from ..window_grid import grid_layout
from .request import BlurRequest

__all__ = ["BakeEstimate", "BlurEstimate", "SpeedCalibration", "camera_plate_pixels", "estimate_bake",
           "estimate_blur", "estimate_camera_blur", "half_resolution_error"]

#: The fit (seconds), docs/blender.md: per pixel, per (output row, input row) pair, per pixel and input row.
_PER_PIXEL, _PER_ROW_PAIR, _PER_PIXEL_ROW = 2.60e-7, 1.67e-5, 2.45e-9
#: Auto below the result's width: its self-check and upsampling, seconds + seconds per result pixel.
_CHECK_SECONDS, _CHECK_PER_PIXEL = 0.44, 1.4e-7
#: The add-on's own steps per source pixel (read, hash, hand over, write the EXR, load and pack it).
_PIPELINE_PER_PIXEL = 1.3e-7
#: The camera's own lens per node of its grid: seconds (its convolution, and each of a node's reads of the
#: source), and bytes at its peak (docs/blender.md, "Before the click"; docs/camera.md, "Speed and memory").
_CAMERA_PER_NODE, _CAMERA_PER_READ, _CAMERA_BYTES_PER_NODE = 2.2e-7, 2.3e-7, 100


@dataclasses.dataclass(frozen=True)
class BlurEstimate:
    """What a blur will cost.

    Attributes
    ----------
    seconds : float
        The wait from the click to the final image on the measured 2-core machine
        (`SpeedCalibration.scale` for this one).
    peak_bytes : int
        Memory the blur allocates at its peak (`cubefilt_core.memory.estimate_peak_bytes`),
        plus the add-on's copies of the source (its pixels read from Blender, the worker's).
    upper_bound : bool
        Scope Background before the camera's region is known: the whole sky's cost, which the
        part the camera sees does not exceed.
    """

    seconds: float
    peak_bytes: int
    upper_bound: bool = False


@dataclasses.dataclass(frozen=True)
class BakeEstimate:
    """What an animated bake will cost.

    Attributes
    ----------
    images : int
        The distinct images it computes (at most one per frame).
    seconds : float
        Its time on the measured machine (`SpeedCalibration.scale` for this one).
    disk_bytes : int
        The files it writes, raw: each image as float32 RGB, its camera plate as float16 RGB (ZIP makes
        them smaller).
    upper_bound : bool
        Frames may turn out to share images: `images` is the frame count, the most there can be.
    """

    images: int
    seconds: float
    disk_bytes: int
    upper_bound: bool


def estimate_camera_blur(camera: Camera, width: int, source_pixels: int) -> BlurEstimate:
    """The cost of the camera's own lens (`thin_lens.blur_for_camera`) at output `width`: its grid's nodes."""
    layout = grid_layout(camera, width)
    nodes = layout.nodes
    per_node = _CAMERA_PER_NODE + _CAMERA_PER_READ * layout.subsamples ** 2
    return BlurEstimate(per_node * nodes + _PIPELINE_PER_PIXEL * source_pixels,
                        int(_CAMERA_BYTES_PER_NODE * nodes + 2 * 12 * source_pixels))


def camera_plate_pixels(camera: Camera, width: int) -> int:
    """The pixels of the camera's plate at output `width` (its grid's result nodes, nx x ny), 0 where it gets none
    (the cap path)."""
    if not on_window_plane(camera):
        return 0
    layout = grid_layout(camera, width)
    return layout.nx * layout.ny


def estimate_bake(images: int, per_image: BlurEstimate, width: int, upper_bound: bool = False,
                  plate_pixels: int = 0) -> BakeEstimate:
    """An animated bake of `images` distinct images of `per_image`'s cost each, `width` pixels wide, each with
    a camera plate of `plate_pixels` (`camera_plate_pixels`; 0: none) in 16-bit floats."""
    return BakeEstimate(images, images * per_image.seconds, images * (width * (width // 2) * 12 + plate_pixels * 6),
                        upper_bound)


def _engine_seconds(width: int, alpha_deg: float) -> float:
    height = max(1, width // 2)
    pixels = width * height
    rows = min(height, alpha_deg * height / 180.0 + 1.0)
    return _PER_PIXEL * pixels + _PER_ROW_PAIR * height * rows + _PER_PIXEL_ROW * pixels * rows


def estimate_blur(request: BlurRequest, source_size: tuple[int, int]) -> BlurEstimate | None:
    """The cost of `request` on a source of `source_size` (width, height) pixels; None for a cube method.

    Without a region (`request.region`, the camera's) Scope Background is
    estimated as the whole sky and flagged `upper_bound`; with one, the
    engine's share scales with the region's solid angle.
    """
    if request.method not in ("AUTO", "EXACT"):
        return None
    width = request.width
    source_pixels = int(source_size[0]) * int(source_size[1])
    work = width
    seconds = 0.0
    if request.method == "AUTO":
        plan = plan_equirect_blur(width, request.alpha_deg, request.tolerance, profile=request.profile)
        if plan.method == "copy":
            work = 0
        else:
            work = min(width, int(plan.work_size))
            if work < width:
                seconds += _CHECK_SECONDS + _CHECK_PER_PIXEL * width * (width // 2)
    upper_bound = request.scope == "BACKGROUND" and request.region is None
    share = 1.0 if request.region is None else max(0.05, region_fraction(request.region))
    if work:
        seconds += share * _engine_seconds(work, request.alpha_deg)
    seconds += _PIPELINE_PER_PIXEL * source_pixels
    peak = estimate_peak_bytes((width // 2, width, 3), request.core_method, request.alpha_deg,
                               tolerance=request.tolerance)
    return BlurEstimate(seconds, int(peak + 2 * 12 * source_pixels), upper_bound)


def half_resolution_error(request: BlurRequest) -> float:
    """The relative L1 error the blur stored at half `request`'s width is expected to have against the blur at
    its width: the planner's measured law for the median sky (`planner.pixels_per_radius`: the error falls
    like r ** -1.3 with r the cap radius in pixels of latitude). 0 when nothing is blurred."""
    if request.alpha_deg <= 360.0 / request.width:
        return 0.0
    theta = math.atan(effective_tan(request.alpha_deg, request.profile))
    radius = theta / (math.pi / max(1, request.width // 4))  # rows across the radius at half the width
    return DEFAULT_TOLERANCE * (EQUIRECT_PIXELS_PER_RADIUS / radius) ** EQUIRECT_ERROR_EXPONENT


class SpeedCalibration:
    """This machine's speed against the measured one, learnt from the session's blurs.

    `update` after each finished blur with its estimate and its measured wait;
    `scale` turns an estimate into this machine's seconds. Starts at 1 (the
    measured machine). The ratio kept is the last blur's, clamped to [0.05, 20].
    """

    def __init__(self) -> None:
        self.ratio = 1.0

    def update(self, estimated_seconds: float, measured_seconds: float) -> None:
        if estimated_seconds > 0.0 and measured_seconds > 0.0:
            self.ratio = min(20.0, max(0.05, measured_seconds / estimated_seconds))

    def scale(self, seconds: float) -> float:
        return seconds * self.ratio
