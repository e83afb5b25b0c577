"""The names a blur's results get: image data-blocks as the artist reads them, and their files beside the .blend."""

from __future__ import annotations

import os
import re

__all__ = ["BLENDER_NAME_BYTES", "format_alpha", "plate_image_name", "result_file_path", "result_image_name"]

#: Blender's limit on data-block names, in bytes (MAX_ID_NAME - 2).
BLENDER_NAME_BYTES = 63


def format_alpha(alpha_deg: float) -> str:
    """Alpha for names and labels: up to two decimals, no trailing zeros ("15", "2.5", "0.25")."""
    text = f"{float(alpha_deg):.2f}".rstrip("0").rstrip(".")
    return text or "0"


def plate_image_name(result_name: str) -> str:
    """Name of a result's camera plate: "<result name> plate", the result's name shortened to fit 63 bytes."""
    suffix = " plate"
    room = BLENDER_NAME_BYTES - len(suffix)
    return result_name.encode("utf-8")[:room].decode("utf-8", errors="ignore") + suffix


def result_image_name(source_name: str, alpha_deg: float, profile: str = "uniform") -> str:
    """Name of the blurred image data-block, as the artist reads it: "Blurred <source stem> <alpha>°[ <profile>]".

    The source's file extension is dropped ("forest.exr" -> "Blurred forest 15°",
    "Blurred forest 15° bright rim" with a profile); a long stem is shortened
    so the name fits Blender's 63-byte limit.
    """
    stem = re.sub(r"\.(exr|hdr|png|jpe?g|tiff?|tga|bmp|webp)$", "", source_name, flags=re.IGNORECASE) or "world"
    prefix = "Blurred "
    suffix = f" {format_alpha(alpha_deg)}°" + ("" if profile == "uniform" else " " + profile.replace("_", " "))
    encoded = stem.encode("utf-8")
    room = BLENDER_NAME_BYTES - len((prefix + suffix).encode("utf-8"))
    if len(encoded) > room:
        stem = encoded[:room].decode("utf-8", errors="ignore")
    return prefix + stem + suffix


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
