"""Argument checks shared by the public functions, and the worker threads their `threads` argument starts.

Messages follow "`param` must be EXPECTED; got ACTUAL." TypeError is raised for a
wrong type, `InvalidCubeError` (a ValueError) for a wrong value.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import numpy as np

from .errors import InvalidCubeError

_FLOAT_TYPES = (np.float16, np.float32, np.float64)

T = TypeVar("T")


def check_float_array(name: str, value: object) -> np.ndarray:
    """Return `value` as an ndarray of float16/32/64 without copying it.

    Integer arrays are rejected: radiance is scene-linear float, and an 8-bit
    image must be linearised first (`cubefilt_core.imageio` does that). Masked
    arrays are rejected too: the filters would ignore their mask.
    """
    if not isinstance(value, np.ndarray):
        raise TypeError(f"{name} must be a numpy.ndarray; got {type(value).__name__}.")
    if isinstance(value, np.ma.MaskedArray):
        # its mask would be silently ignored: the masked values are whatever lies underneath
        raise TypeError(
            f"{name} must be a plain numpy.ndarray, not a masked array; got {type(value).__name__} "
            "(fill the masked values first, e.g. with .filled(0.0))."
        )
    if value.dtype.type not in _FLOAT_TYPES:
        raise TypeError(
            f"{name} must have dtype float16, float32 or float64; got {value.dtype}."
        )
    return value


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


def check_threads(threads: object) -> int | None:
    """Check a worker-thread count: None (the engine's default) or an integer >= 1."""
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, numbers.Integral) or threads < 1):
        raise InvalidCubeError(f"threads must be None or an integer >= 1; got {threads!r}.")
    return None if threads is None else int(threads)


def thread_count(threads: int | None, items: int | None = None) -> int:
    """Threads to start: `threads` (checked by `check_threads`), or every core for None; at most `items`, at least 1."""
    count = (os.cpu_count() or 1) if threads is None else int(threads)
    return max(1, count if items is None else min(count, items))


def for_each(function: Callable[[T], object], items: Sequence[T], threads: int | None) -> None:
    """Call `function` on every item: on `threads` worker threads (`thread_count`), in order on this one where
    that is one (NumPy releases the GIL in its array work; the items' results go where `function` puts them)."""
    workers = thread_count(threads, len(items))
    if workers == 1:
        for item in items:
            function(item)
        return
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(function, items))


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    """Check that `value` is one of the allowed strings."""
    if not isinstance(value, str) or value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise InvalidCubeError(f"{name} must be one of {allowed}; got {value!r}.")
    return value


def check_positive(name: str, value: object, unit: str) -> float:
    """Check a positive finite real number (not a bool); `unit` names it in messages."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number of {unit}; got {type(value).__name__}.")
    number = float(value)
    if not math.isfinite(number) or not number > 0.0:
        raise InvalidCubeError(f"{name} must be a positive finite number of {unit}; got {value}.")
    return number


#: Values of ``nonfinite=``: what to do with NaN and +-Inf pixels.
NONFINITE_POLICIES: tuple[str, ...] = ("error", "zero")

#: Elements checked at a time when looking for the first non-finite value.
_FINITE_CHUNK = 1 << 22


def _first_nonfinite(values: np.ndarray) -> tuple[int, tuple[int, ...], float]:
    """Count of NaN/Inf elements, the index of the first (C order) and its value.

    Works in chunks of `_FINITE_CHUNK` elements along the flattened array, so
    the boolean mask never costs more than a few MB.
    """
    flat = values.reshape(-1) if values.flags.c_contiguous else None
    count, first, value = 0, None, 0.0
    if flat is None:  # non-contiguous: walk the leading axis
        for i in range(values.shape[0]):
            c, f, v = _first_nonfinite(np.ascontiguousarray(values[i]))
            if c and first is None:
                first, value = (i,) + f, v
            count += c
        return count, first, value
    for start in range(0, flat.size, _FINITE_CHUNK):
        bad = ~np.isfinite(flat[start : start + _FINITE_CHUNK])
        c = int(np.count_nonzero(bad))
        if c and first is None:
            k = start + int(np.argmax(bad))
            first, value = tuple(int(i) for i in np.unravel_index(k, values.shape)), float(flat[k])
        count += c
    return count, first, value


def check_finite(name: str, values: np.ndarray, nonfinite: object = "error") -> tuple[np.ndarray, int]:
    """Apply the ``nonfinite`` policy to a cube (6, N, N, C) or equirect (H, W, C).

    Parameters
    ----------
    name : str
        The argument's name, for messages ("faces", "img").
    values : ndarray of float
        A validated cube or equirect image; never modified.
    nonfinite : {'error', 'zero'}
        'error' (the default of the public functions): raise if any value is
        NaN or +-Inf. 'zero': return a copy with those values set to 0.

    Returns
    -------
    values : ndarray
        `values` itself when all are finite, else (policy 'zero') a copy with
        NaN and +-Inf replaced by 0.
    replaced : int
        How many values were replaced (0 when all are finite).

    Raises
    ------
    InvalidCubeError
        With policy 'error' and a non-finite value: the message gives their
        count and the first one's location (face, row, col or row, col, and
        the channel). Also for an unknown policy.

    Notes
    -----
    The all-finite case costs one float64 sum over the array (no mask, no
    copy): a NaN or Inf anywhere makes the sum non-finite, and float16/32
    values cannot overflow it. Only when the sum is not finite (or a float64
    input is so large that it overflows) is the array scanned for the
    offenders, a chunk at a time.
    """
    policy = check_choice("nonfinite", nonfinite, NONFINITE_POLICIES)
    with np.errstate(invalid="ignore", over="ignore"):
        total = float(np.sum(values, dtype=np.float64)) if values.size else 0.0
    if math.isfinite(total):
        return values, 0
    count, first, value = _first_nonfinite(values)
    if count == 0:  # a float64 sum overflowed; every value is finite
        return values, 0
    if policy == "zero":
        out = np.array(values, copy=True)
        np.copyto(out, 0, where=~np.isfinite(out))
        return out, count
    if values.ndim == 4:
        label = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")[first[0]]
        where = f"face {first[0]} ({label}), row {first[1]}, col {first[2]}, channel {first[3]}"
    else:
        where = f"row {first[0]}, col {first[1]}, channel {first[2]}"
    raise InvalidCubeError(
        f"{name} must hold finite values only; got {count} NaN/Inf value{'s' if count != 1 else ''}, "
        f"the first ({value}) at {where}. Fix the image, or pass nonfinite='zero' (command line: "
        "--nonfinite zero) to replace them with 0."
    )
