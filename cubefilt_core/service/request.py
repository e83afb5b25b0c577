"""What a blur request is, for tools that keep results around (the Blender add-on).

A request is the source pixels plus every parameter that changes the result.
Its key decides whether an existing result can be reused (the names it gets
in Blender and on disk: `cubefilt_core.service.naming`). No Blender needed.

`prepare_request` makes every decision about a request that needs no
pixels and no Blender (validation, output size, nothing to blur, key, name)
and returns them as a `BlurRequest`; the add-on only gathers the values.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .. import _validate
from ..camera import Camera
from ..errors import InvalidCubeError
from ..profiles import PROFILES, check_profile
from ..progress import ProgressCallback
from ..region import camera_margin_deg, camera_region, check_region, region_from_list, region_to_list
from ..resample import downsample_equirect
from ..thin_lens import INTERPOLATIONS, on_window_plane
from .naming import result_image_name
from .setup import profile_method_problem

if TYPE_CHECKING:
    from ..blur import BlurInfo

__all__ = [
    "BlurOptions",
    "BlurRequest",
    "prepare_request",
    "renderer_interpolation",
    "METHODS",
    "SCOPES",
    "pixels_digest",
    "request_key",
    "output_shape",
    "reduce_to_width",
    "nothing_to_blur",
    "format_degrees",
    "blur_summary",
    "ACCURACY_TOLERANCES",
    "resolution_widths",
]

#: The add-on's Accuracy choices: the relative L1 error ``auto`` must meet (the measure of `cubefilt_core.geometry`).
ACCURACY_TOLERANCES: dict[str, float] = {"DRAFT": 0.02, "FINAL": 0.005, "FINE": 0.001}

#: The add-on's Method choices (`blur_equirect`'s methods, upper case).
METHODS: tuple[str, ...] = ("AUTO", "EXACT", "ANGULAR", "BLOCK", "IMITATION")
#: The add-on's Scope choices: camera rays only, or the world texture itself.
SCOPES: tuple[str, ...] = ("BACKGROUND", "ALL")


@dataclasses.dataclass(frozen=True)
class BlurRequest:
    """A blur request's validated parameters and what follows from them; made by `prepare_request`.

    Attributes
    ----------
    alpha_deg : float
        Blur angle in degrees, rounded to 4 decimals (Blender's floats are
        single precision: equal requests get equal keys).
    from_lens : bool
        The angle came from the camera's lens (changes only the wording).
    profile : str
        Lens profile, a name of `cubefilt_core.profiles.PROFILES` (lower case).
    method : str
        One of `METHODS` (upper case, as the add-on names it).
    tolerance : float
        Auto's relative L1 error, rounded to 6 decimals.
    scope : str
        One of `SCOPES`.
    resolution : int
        As asked: 0 (the source's width) or the output width.
    width, height : int
        Size of the blurred equirect (`output_shape`).
    region : tuple of ((x, y, z), half_deg) or None
        The cones to compute (scope BACKGROUND with a camera), unit axes as
        tuples of floats (a `cubefilt_core.region` region; the request
        compares and hashes); None: the whole sphere. With `camera`: the
        cone its frame sees (kept in the record; the camera path decides
        what it computes itself).
    outside : str
        `blur_equirect`'s ``outside=``: "coarse" with a region (the rest of
        the sky blurred cheaply, for the viewport), else "source".
    result_name : str
        Name of the blurred image (`result_image_name`).
    nothing_to_blur : str or None
        Why the blur would change nothing visible (`nothing_to_blur`), or None.
    key : str or None
        `request_key` of the source digest and every parameter that changes
        the result; None when made without a source digest.
    camera : Camera or None
        Scope BACKGROUND with the camera's own lens: the scene camera
        (`cubefilt_core.camera`), whose frame is blurred as its thin lens
        renders it (`thin_lens.blur_for_camera`); None: the disk of alpha.
    interpolation : str
        How the renderer reads the source, for the camera's own lens: one of
        `thin_lens.INTERPOLATIONS` (`renderer_interpolation` of the node's).
    """

    alpha_deg: float
    from_lens: bool
    profile: str
    method: str
    tolerance: float
    scope: str
    resolution: int
    width: int
    height: int
    region: tuple[tuple[tuple[float, float, float], float], ...] | None
    outside: str
    result_name: str
    nothing_to_blur: str | None
    key: str | None
    camera: Camera | None = None
    interpolation: str = "Linear"

    @property
    def core_method(self) -> str:
        """The method as `blur_equirect` takes it ("auto", "exact", ...)."""
        return self.method.lower()

    @property
    def region_list(self) -> list[list[float]] | None:
        """The region as JSON-able [[x, y, z, half_deg], ...] (`region_to_list`), or None."""
        return None if self.region is None else region_to_list(self.region)

    def options(self, *, preview: bool = False) -> BlurOptions:
        """The `blur_equirect` arguments this request means; a preview runs "exact" (no self-check)."""
        method = "exact" if preview else self.core_method
        camera = None if self.camera is None else self.camera.to_dict()
        return BlurOptions(self.alpha_deg, method, self.profile, self.tolerance, self.region_list, self.outside,
                           camera, interpolation=self.interpolation)

    def plate_options(self) -> BlurOptions | None:
        """The arguments that compute the camera's `WindowPlate` (a perspective camera's own lens, blurred on its
        window plane: `thin_lens.on_window_plane`), or None."""
        if self.camera is None or not on_window_plane(self.camera):
            return None
        return self.options()._replace(plate=True)

    def with_digest(self, source_digest: str) -> BlurRequest:
        """This request with its key: `request_key` of the source's `pixels_digest` and every parameter that
        changes the result (what `prepare_request` gives with `source_digest`, for a digest learnt later)."""
        region = self.region
        key = request_key(
            source_digest, alpha=self.alpha_deg, method=self.method,
            tolerance=self.tolerance if self.method == "AUTO" else None, scope=self.scope, profile=self.profile,
            region=None if region is None else np.round(region_to_list(region), 6),
            **({} if self.camera is None else {"camera": self.camera.to_dict()}),
            **({"interpolation": self.interpolation}
               if self.camera is not None and self.interpolation != "Linear" else {}),
        )
        return dataclasses.replace(self, key=key)

    def preview_width(self, most: int) -> int:
        """The width a quick preview is computed at, for a preview at most `most` wide: half that with a
        lens profile (it costs several disks)."""
        return most // 2 if self.profile != "uniform" else most


class BlurOptions(NamedTuple):
    """The arguments of one `blur_equirect` call besides the pixels, as plain JSON-able values.

    What a stage of a blur job runs (`cubefilt_core.service.job.Stage`), in
    this process or in a child (`cubefilt_core.service.worker`): the same
    values either way. `region` is `region_to_list`'s form (or None).
    """

    alpha_deg: float
    method: str = "auto"
    profile: str = "uniform"
    tolerance: float = ACCURACY_TOLERANCES["FINAL"]
    region: list[list[float]] | None = None
    outside: str = "source"
    camera: dict | None = None
    plate: bool = False
    interpolation: str = "Linear"

    def blur(self, pixels: np.ndarray, progress: ProgressCallback | None = None) -> tuple[np.ndarray, BlurInfo]:
        """`blur_equirect` of `pixels` (H, W, C) with these options: (result, BlurInfo).

        With `camera` (`Camera.to_dict`): the camera's own lens instead
        (`thin_lens.blur_for_camera`; the alpha, method and region are its);
        with `plate` too, the result is the camera's `WindowPlate` pixels
        (rows, cols, C), its geometry in ``info.plate_window``.
        """
        from ..blur import blur_equirect

        if self.camera is not None:
            from ..camera import Camera
            from ..thin_lens import blur_for_camera

            camera = Camera(**self.camera)
            out, info = blur_for_camera(pixels, camera, profile=self.profile, progress=progress, return_info=True,
                                        plate=self.plate, outside="source" if self.plate else self.outside,
                                        interpolation=self.interpolation)
            blur_info = info.as_blur_info(camera, pixels.shape[1], check_profile(self.profile))
            return (info.plate.pixels if self.plate else out), blur_info
        where = None if self.region is None else region_from_list(self.region)
        return blur_equirect(pixels, self.alpha_deg, self.method, profile=self.profile, tolerance=self.tolerance,
                             where=where, outside=self.outside, progress=progress, return_info=True)

    @classmethod
    def from_json(cls, data: dict) -> BlurOptions:
        """Inverse of ``_asdict()`` (a JSON object)."""
        return cls(**data)


def prepare_request(alpha_deg: float, *, from_lens: bool = False, profile: str = "UNIFORM", method: str = "AUTO",
                    tolerance: float = ACCURACY_TOLERANCES["FINAL"], scope: str = "BACKGROUND", resolution: int = 0,
                    source_name: str, source_size: tuple[int, int], source_digest: str | None = None,
                    region: object = None, camera: Camera | None = None, interpolation: str = "Linear",
                    ) -> BlurRequest:
    """Validate a blur request and decide everything about it that needs no pixels.

    Made in two steps by the add-on: first from the source's size alone, to
    learn `width` and `nothing_to_blur` before any pixel is read; then again
    with the digest of the source reduced to `width` and the camera's region,
    for the key.

    Parameters
    ----------
    alpha_deg : float
        Blur angle in degrees, in (0, 180].
    from_lens : bool
        The angle came from the camera's lens (the nothing-to-blur wording).
    profile : str
        A name of `cubefilt_core.profiles.PROFILES`, any case ("BRIGHT_RIM").
    method : str
        One of `METHODS`; a profile other than "uniform" needs one of `setup.PROFILE_METHODS`.
    tolerance : float
        Auto's relative L1 error, > 0 (ignored by the other methods).
    scope : str
        One of `SCOPES`.
    resolution : int
        0 (the source's width) or the source width divided by a power of two (`output_shape`).
    source_name : str
        Name of the source image (for `result_name`).
    source_size : (int, int)
        The source equirect's (width, height) in pixels.
    source_digest : str or None
        `pixels_digest` of the source reduced to the output width (`reduce_to_width`); None: no key yet.
    region : sequence of Cone or None
        Scope BACKGROUND only: the cones the camera sees (`cubefilt_core.region`).
        A cone of 180 degrees or more covers the sphere: no region.
    camera : Camera or None
        Scope BACKGROUND only: blur with this camera's own lens (its frame as
        its thin lens renders it, the rest with the cap of its on-axis
        alpha); `region` must then be None.
    interpolation : str
        With `camera`: how the renderer reads the source, one of
        `thin_lens.INTERPOLATIONS` (`renderer_interpolation`).

    Returns
    -------
    BlurRequest

    Raises
    ------
    InvalidCubeError
        (a ValueError) A value that is not allowed; the message names it.
    TypeError
        A value of the wrong type.

    Examples
    --------
    >>> req = prepare_request(0.05, source_name="sky.exr", source_size=(256, 128))
    >>> req.nothing_to_blur
    'a blur of 0.05°, less than one pixel of this 256-px HDRI: nothing to blur'
    """
    raw_alpha = _validate.check_alpha(alpha_deg)
    alpha = round(raw_alpha, 4)
    method = _validate.check_choice("method", method, METHODS)
    profile = _validate.check_choice("profile", str(profile).lower(), PROFILES)
    problem = profile_method_problem(profile, method)
    if problem:
        raise InvalidCubeError(problem)
    tolerance = round(_validate.check_positive("tolerance", tolerance, "relative L1 error (0.005 = 0.5 %)"), 6)
    scope = _validate.check_choice("scope", scope, SCOPES)
    source_width, source_height = (_validate.check_size(name, value) for name, value in
                                   zip(("source width", "source height"), source_size))
    width, height = output_shape(source_width, source_height, resolution)
    interpolation = _validate.check_choice("interpolation", interpolation, INTERPOLATIONS)
    if camera is not None:
        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a cubefilt_core.camera.Camera; got {type(camera).__name__}.")
        if scope != "BACKGROUND" or region is not None:
            raise InvalidCubeError("camera is for scope BACKGROUND only, without a region (the camera decides what "
                                   f"it sees); got scope {scope!r}" + (" and a region." if region is not None else "."))
    if camera is not None and camera.type == "PERSP":
        # what the record keeps of what the camera saw (the panel warns when it turns away)
        region = _unit_region(camera_region([camera.corner_directions()], camera_margin_deg(width)))
    elif region is not None:
        if scope != "BACKGROUND":
            raise InvalidCubeError(f"region is for scope BACKGROUND only; got scope {scope!r} with a region.")
        region = _unit_region(region)
        if any(half >= 180.0 for _, half in region):
            region = None
    request = BlurRequest(
        alpha_deg=alpha, from_lens=bool(from_lens), profile=profile, method=method, tolerance=tolerance,
        scope=scope, resolution=int(resolution), width=width, height=height, region=region,
        outside="coarse" if region is not None or camera is not None else "source",
        result_name=result_image_name(source_name, alpha, profile),
        nothing_to_blur=nothing_to_blur(alpha if alpha > 0 else raw_alpha, width, from_lens),
        key=None, camera=camera, interpolation=interpolation,
    )
    return request if source_digest is None else request.with_digest(source_digest)


def renderer_interpolation(node_interpolation: str) -> str:
    """How Cycles reads a texture whose node says `node_interpolation`: one of `thin_lens.INTERPOLATIONS`.

    On the CPU every interpolation but "Closest" and "Linear" ("Cubic", and "Smart", which only OSL
    tells apart) is the cubic B-spline (``kernel/device/cpu/image.h``, ``interp``).
    """
    return node_interpolation if node_interpolation in ("Closest", "Linear") else "Cubic"


def _unit_region(region: object) -> tuple[tuple[tuple[float, float, float], float], ...]:
    """`check_region` for a sequence of cones, keeping axes that are unit vectors already bit for bit.

    (`check_region` divides by the norm again, which moves the last bit of
    about a third of unit vectors: the key and the result would differ from
    those of the same region made by `cubefilt_core.region`.)
    """
    if not (isinstance(region, (list, tuple)) and all(isinstance(c, (list, tuple)) and len(c) == 2 for c in region)):
        raise TypeError(f"region must be a sequence of (axis, half_deg) cones; got {type(region).__name__}.")
    checked = check_region(region)
    given = [np.asarray(axis, dtype=np.float64) for axis, _ in region]
    return tuple((tuple(float(v) for v in (raw if abs(float(np.linalg.norm(raw)) - 1.0) < 1e-12 else axis)), half)
                 for (axis, half), raw in zip(checked, given))


def pixels_digest(pixels: np.ndarray) -> str:
    """A content hash of an image: shape, dtype and every byte (BLAKE2b, 128 bits, hex)."""
    arr = np.ascontiguousarray(pixels)
    h = hashlib.blake2b(digest_size=16)
    h.update(f"{arr.shape}|{arr.dtype.str}|".encode())
    h.update(memoryview(arr).cast("B"))
    return h.hexdigest()


def request_key(source_digest: str, **parameters: object) -> str:
    """A key equal for two requests exactly when they give the same result.

    Parameters
    ----------
    source_digest : str
        `pixels_digest` of the source pixels, as they enter the filter.
    **parameters
        Every parameter that changes the result (alpha, method, tolerance,
        scope, resolution, region, ...): JSON-able values; floats are written
        with `repr` precision, so 15.0 and 15.000001 differ.

    Returns
    -------
    str: 20 hex digits.
    """
    canonical = json.dumps({"source": source_digest, **parameters}, sort_keys=True, default=_jsonable)
    return hashlib.blake2b(canonical.encode(), digest_size=10).hexdigest()


def _jsonable(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"request parameter of type {type(value).__name__} cannot be part of a key.")


def output_shape(source_width: int, source_height: int, resolution: int) -> tuple[int, int]:
    """(width, height) of the blurred equirect.

    Parameters
    ----------
    source_width, source_height : int
        The source equirect's size (width == 2 * height).
    resolution : int
        0: the source's own size; otherwise the output width, which must be the
        source width divided by a power of two (1, 2, 4, ...), so the source is
        reduced by exact 2 x 2 solid-angle means (`downsample_equirect`). Larger
        than the source is refused: a blur cannot add detail.
    """
    resolution = _validate.check_size("resolution", resolution, minimum=0)
    if resolution == 0:
        return source_width, source_height
    allowed = []
    width, height = source_width, source_height
    while True:
        allowed.append(width)
        if width == resolution:
            return width, height
        if height % 2 or width <= 8:
            break
        width, height = width // 2, height // 2
    raise ValueError(
        f"resolution must be 0 (the source's) or the source width divided by a power of two "
        f"({', '.join(map(str, allowed))}); got {resolution}."
    )


def reduce_to_width(img: np.ndarray, width: int) -> np.ndarray:
    """Halve an equirect (`downsample_equirect`) until it is `width` wide; `img` itself if it already is."""
    while img.shape[1] > width:
        img = downsample_equirect(img)
    return img


def resolution_widths(source_width: int) -> dict[str, int]:
    """The add-on's Resolution choices for a source this wide: "ORIGINAL", "HALF", "QUARTER" -> output width.

    Only the halvings `output_shape` allows (an even height, at least 8
    pixels wide) are offered.
    """
    widths = {"ORIGINAL": source_width}
    width = source_width
    for name in ("HALF", "QUARTER"):
        if width % 4 or width // 2 < 8:
            break
        width //= 2
        widths[name] = width
    return widths


def nothing_to_blur(alpha_deg: float, width: int, from_lens: bool = False) -> str | None:
    """Why a blur by `alpha_deg` would change nothing visible on a `width`-pixel-wide HDRI, or None.

    Nothing to blur when alpha is at most one pixel at the equator (360 / W
    degrees, `planner.plan_equirect_blur`'s "copy"); worded for an artist.
    """
    from ..planner import plan_equirect_blur

    if plan_equirect_blur(width, alpha_deg).method != "copy":
        return None
    what = "the lens blurs the sky by" if from_lens else "a blur of"
    return f"{what} {format_degrees(alpha_deg)}, less than one pixel of this {width}-px HDRI: nothing to blur"


def format_degrees(alpha_deg: float) -> str:
    """An angle for people: "15°", "4.1°", "0.12°" (two significant digits below 1)."""
    value = float(alpha_deg)
    text = f"{value:.2g}" if value < 1 else f"{value:.1f}".rstrip("0").rstrip(".")
    return text + "°"


def blur_summary(alpha_deg: float, seconds: float, computed_fraction: float = 1.0,
                 measured_error: float | None = None, reused: bool = False) -> str:
    """One line for the artist: "Blurred 15° in 2.6 s · 8 % of the sky, what the camera sees · error 0.3 %"."""
    if reused:
        return f"Reused the {format_degrees(alpha_deg)} blur (nothing changed)"
    parts = [f"Blurred {format_degrees(alpha_deg)} in {seconds:.1f} s"]
    if computed_fraction < 1.0:
        parts.append(f"{max(1, round(100 * computed_fraction))} % of the sky, what the camera sees")
    if measured_error is not None and measured_error > 0:
        parts.append(f"error {100 * measured_error:.1f} %")
    return " · ".join(parts)
