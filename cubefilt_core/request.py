"""What a blur request is, for tools that keep results around (the Blender add-on).

A request is the source pixels plus every parameter that changes the result.
Its key decides whether an existing result can be reused; its names decide
what the result is called in Blender and on disk. No Blender needed.
"""

from __future__ import annotations

import hashlib
import json
import os
import re

import numpy as np

from . import _validate
from .resample import downsample_equirect

__all__ = [
    "pixels_digest",
    "request_key",
    "result_image_name",
    "result_file_path",
    "format_alpha",
    "output_shape",
    "reduce_to_width",
    "nothing_to_blur",
    "format_degrees",
    "blur_summary",
    "ACCURACY_TOLERANCES",
    "resolution_widths",
]

#: The add-on's Accuracy choices: the relative L1 error ``auto`` must meet (SPEC's measure).
ACCURACY_TOLERANCES: dict[str, float] = {"DRAFT": 0.02, "FINAL": 0.005, "FINE": 0.001}

#: Blender's limit on data-block names, in bytes (MAX_ID_NAME - 2).
BLENDER_NAME_BYTES = 63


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


def format_alpha(alpha_deg: float) -> str:
    """Alpha for names and labels: up to two decimals, no trailing zeros ("15", "2.5", "0.25")."""
    text = f"{float(alpha_deg):.2f}".rstrip("0").rstrip(".")
    return text or "0"


def result_image_name(source_name: str, alpha_deg: float, profile: str = "uniform") -> str:
    """Name of the blurred image data-block: "<source stem> blur <alpha>deg[ <profile>]".

    The source's file extension is dropped ("forest.exr" -> "forest blur 15deg",
    "forest blur 15deg bright rim" with a profile); a long stem is shortened
    so the name fits Blender's 63-byte limit.
    """
    stem = re.sub(r"\.(exr|hdr|png|jpe?g|tiff?|tga|bmp|webp)$", "", source_name, flags=re.IGNORECASE) or "world"
    suffix = f" blur {format_alpha(alpha_deg)}deg" + ("" if profile == "uniform" else " " + profile.replace("_", " "))
    encoded = stem.encode("utf-8")
    room = BLENDER_NAME_BYTES - len(suffix.encode("utf-8"))
    if len(encoded) > room:
        stem = encoded[:room].decode("utf-8", errors="ignore")
    return stem + suffix


def result_file_path(blend_path: str, image_name: str, key: str) -> str:
    """Where a result is written as EXR for a saved .blend: a `cubefilt` folder beside it.

    Parameters
    ----------
    blend_path : str
        Absolute path of the saved .blend file.
    image_name : str
        The result's image name (`result_image_name`).
    key : str
        The request key; its first 8 digits make the file name unique per request.

    Returns
    -------
    Absolute path "<blend dir>/cubefilt/<safe image name>_<key[:8]>.exr".
    """
    if not blend_path:
        raise ValueError("result_file_path needs the path of a saved .blend file; got an empty path.")
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", image_name).strip("_") or "world"
    return os.path.join(os.path.dirname(os.path.abspath(blend_path)), "cubefilt", f"{safe}_{key[:8]}.exr")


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
    from .planner import plan_equirect_blur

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
