"""Argument checks shared by the public functions.

Messages follow "`param` must be EXPECTED; got ACTUAL." TypeError is raised for a
wrong type, `InvalidCubeError` (a ValueError) for a wrong value.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import InvalidCubeError

_FLOAT_TYPES = (np.float16, np.float32, np.float64)


def check_float_array(name: str, value: object) -> np.ndarray:
    """Return `value` as an ndarray of float16/32/64 without copying it.

    Integer arrays are rejected: radiance is scene-linear float, and an 8-bit
    image must be linearised first (`cubefilt_core.imageio` does that).
    """
    if not isinstance(value, np.ndarray):
        raise TypeError(f"{name} must be a numpy.ndarray; got {type(value).__name__}.")
    if value.dtype.type not in _FLOAT_TYPES:
        raise TypeError(
            f"{name} must have dtype float16, float32 or float64; got {value.dtype}."
        )
    return value


def compute_dtype(dtype: np.dtype) -> np.dtype:
    """The dtype filters compute in: float64 for float64 input, else float32."""
    return np.dtype(np.float64) if dtype == np.float64 else np.dtype(np.float32)


def check_cube(faces: object, name: str = "faces") -> np.ndarray:
    """Check a cube array of shape (6, N, N, C), C in 1..4, float dtype."""
    faces = check_float_array(name, faces)
    if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2]:
        raise InvalidCubeError(
            f"{name} must have shape (6, N, N, C); got {faces.shape}."
        )
    if faces.shape[1] < 1:
        raise InvalidCubeError(f"{name} must have N >= 1; got shape {faces.shape}.")
    if not 1 <= faces.shape[3] <= 4:
        raise InvalidCubeError(
            f"{name} must have 1 to 4 channels (last axis); got {faces.shape[3]}."
        )
    return faces


def check_equirect(img: object, name: str = "img") -> np.ndarray:
    """Check an equirect image of shape (H, W, C), W == 2 H, C in 1..4."""
    img = check_float_array(name, img)
    if img.ndim != 3:
        raise InvalidCubeError(f"{name} must have shape (H, W, C); got {img.shape}.")
    height, width, channels = img.shape
    if height < 1 or width != 2 * height:
        raise InvalidCubeError(
            f"{name} must be an equirect image with width == 2 * height; got {width}x{height}."
        )
    if not 1 <= channels <= 4:
        raise InvalidCubeError(
            f"{name} must have 1 to 4 channels (last axis); got {channels}."
        )
    return img


def check_alpha(alpha_deg: object) -> float:
    """Check the full cone opening angle: a real number in (0, 180] degrees."""
    if isinstance(alpha_deg, bool) or not isinstance(alpha_deg, numbers.Real):
        raise TypeError(
            f"alpha_deg must be a real number of degrees in (0, 180]; got {type(alpha_deg).__name__}."
        )
    alpha = float(alpha_deg)
    if not math.isfinite(alpha) or not 0.0 < alpha <= 180.0:
        raise InvalidCubeError(
            f"alpha_deg must be in (0, 180] degrees (full cone opening angle); got {alpha_deg}."
        )
    return alpha


def check_size(name: str, value: object, minimum: int = 1) -> int:
    """Check a positive integer size (a face edge, a width or height in texels)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer; got {type(value).__name__}.")
    if int(value) < minimum:
        raise InvalidCubeError(f"{name} must be an integer >= {minimum}; got {value}.")
    return int(value)


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    """Check that `value` is one of the allowed strings."""
    if not isinstance(value, str) or value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise InvalidCubeError(f"{name} must be one of {allowed}; got {value!r}.")
    return value
