"""Peak-memory estimates, and refusing a blur that cannot fit before it starts.

A blur that runs out of memory half way is killed by the kernel (or dies in a
``MemoryError``) after minutes of work. `blur_cube` and `blur_equirect` call
`check_blur_memory` first: from the shape alone (no pixels are touched) it
estimates the peak with `estimate_peak_bytes` and compares it with
`available_bytes`; a job that cannot fit raises `InsufficientMemoryError`
with the estimate and what to do instead, before anything is allocated.

The estimate is the memory the call allocates on top of its input, at its
peak, as the sum of the large arrays each stage holds (float64 working
copies, prefix tables, padded faces, FFT buffers, per-tile matrices,
resampling bands), with per-element costs measured with `tracemalloc` and
rounded up. It is meant to be an upper bound within about 2x
(`tests/stress/test_memory.py` checks measured <= estimate <= 2.5 x measured
+ 32 MB on a set of calls; measured figures: docs/robustness.md, "Memory").
Each stage's model is beside its code (the filters' ``peak_bytes``,
`cubefilt_core.auto`'s, `cubefilt_core._resampling`'s); this module adds them
up along the pipeline a call runs, for the plan it runs, and auto's
refinements are checked with the same sum for the refined plan
(`refinement_fits`).

``method="auto"`` may refine its working size when its self-check misses the
tolerance; the estimate covers its first plan, and every refinement is
checked again before it starts (a refinement that would not fit is skipped,
with a note in ``info.notes``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import _validate, free_memory
from ._resampling import cube_to_equirect_peak_bytes, equirect_to_cube_peak_bytes
from .auto import cube_peak_bytes as auto_cube_peak_bytes
from .auto import equirect_peak_bytes as auto_equirect_peak_bytes
from .filters import (
    angular_peak_bytes,
    block_peak_bytes,
    equirect_peak_bytes,
    exact_peak_bytes,
    imitation_peak_bytes,
)
from .planner import DEFAULT_TOLERANCE, Plan, plan_blur, plan_equirect_blur

__all__ = ["check_blur_memory", "estimate_peak_bytes", "refinement_fits"]

#: Margin on every estimate (allocator slack, small arrays not modelled).
_MARGIN = 1.2


# --------------------------------------------------------------------------
# the pipelines: each stage's own model (``peak_bytes`` beside its code), added up


def _cube_filter_bytes(n: int, channels: int, method: str, alpha: float, threads: int, work: int) -> float:
    """The filter's own peak on top of its float64 input cube (`cubefilt_core.filters`)."""
    if method == "angular":
        return angular_peak_bytes(n, channels, alpha)
    if method == "block":
        return block_peak_bytes(n, channels, alpha)
    if method == "imitation":
        return imitation_peak_bytes(n, channels, alpha)
    if method == "exact":
        return exact_peak_bytes(n, channels, threads, 6 * n * n)
    return auto_cube_peak_bytes(n, channels, threads, work)


def _blur_cube_bytes(n: int, channels: int, itemsize: int, method: str, alpha: float, threads: int,
                     work: int) -> float:
    """`blur_cube`: the float64 copy, the filter, and the result cast back."""
    f64 = 8.0 * channels * 6 * n * n
    out = float(itemsize) * channels * 6 * n * n
    return f64 + max(_cube_filter_bytes(n, channels, method, alpha, threads, work), out)


def _pipeline_bytes(shape: tuple[int, ...], itemsize: int, method: str, alpha: float, threads: int,
                    face_size: int | None, plan: Plan | None) -> float:
    """Peak bytes of `blur_cube` (4-D shape) or `blur_equirect` (3-D) given the auto `plan` (None otherwise)."""
    if len(shape) == 4:
        _, n, _, channels = shape
        if plan is not None and plan.method == "copy":
            return float(itemsize) * channels * 6 * n * n
        return _blur_cube_bytes(n, channels, itemsize, method, alpha, threads, n if plan is None else plan.work_size)
    height, width, channels = shape
    if method == "exact":
        return equirect_peak_bytes(height, width, channels, alpha, itemsize, threads)
    if method == "auto":
        if plan is None or plan.method == "copy":
            return float(height) * width * channels * itemsize
        return auto_equirect_peak_bytes(height, width, channels, itemsize, plan.work_size, alpha, threads)
    n = max(1, width // 4) if face_size is None else face_size
    cube = 6.0 * n * n * channels * itemsize
    return max(
        equirect_to_cube_peak_bytes(height, n, channels, itemsize),
        cube + _blur_cube_bytes(n, channels, itemsize, method, alpha, threads, n),
        2 * cube + cube_to_equirect_peak_bytes(n, width, height, channels, itemsize),
    )


def _threads(threads: object) -> int:
    """The thread count a stage model assumes: the given one, or every core (an upper bound)."""
    valid = isinstance(threads, (int, np.integer)) and not isinstance(threads, bool) and threads > 0
    return _validate.thread_count(int(threads) if valid else None)


def estimate_peak_bytes(
    shape: tuple[int, ...],
    method: str = "auto",
    alpha_deg: float = 15.0,
    *,
    dtype: object = "float32",
    face_size: int | None = None,
    threads: int | None = None,
    tolerance: float | None = None,
    work_size: int | None = None,
) -> int:
    """Estimated peak memory of a blur, in bytes, from the shape alone.

    Parameters
    ----------
    shape : tuple of int
        (6, N, N, C) for `blur_cube`, or (H, W, C) for `blur_equirect`.
    method : str
        One of `cubefilt_core.METHODS`.
    alpha_deg : float
        Full cone angle in degrees, in (0, 180].
    dtype : dtype-like, optional
        The input's dtype (float16, float32 or float64); default float32.
    face_size : int, optional
        For an equirect and a cube method: the cube face size (default width / 4).
    threads : int, optional
        Threads of the exact filter (default: all cores).
    tolerance : float, optional
        For "auto": the tolerance (default `planner.DEFAULT_TOLERANCE`).
    work_size : int, optional
        For "auto": the working size (cube: face size; equirect: width;
        default: the planner's first; a refinement runs larger).

    Returns
    -------
    int
        Bytes the call allocates on top of its input at its peak, rounded up
        by a 20 % margin. Measured against tracemalloc: this module's docstring.

    Examples
    --------
    >>> from cubefilt_core.free_memory import format_bytes
    >>> from cubefilt_core.memory import estimate_peak_bytes
    >>> format_bytes(estimate_peak_bytes((16384, 32768, 3), "exact", 15.0))
    '176 GB'
    """
    alpha = _validate.check_alpha(alpha_deg)
    method = _validate.check_choice("method", method, ("angular", "block", "imitation", "exact", "auto"))
    shape = tuple(int(s) for s in shape)
    if len(shape) not in (3, 4):
        raise _validate.InvalidCubeError(f"shape must be (6, N, N, C) or (H, W, C); got {shape}.")
    tolerance = DEFAULT_TOLERANCE if tolerance is None else tolerance
    plan = None
    if method == "auto":
        plan = plan_blur(shape[1], alpha, tolerance) if len(shape) == 4 else plan_equirect_blur(shape[1], alpha,
                                                                                                  tolerance)
        if work_size is not None and plan.method != "copy":
            plan = dataclasses.replace(plan, work_size=int(work_size))
    needed = _pipeline_bytes(shape, np.dtype(dtype).itemsize, method, alpha, _threads(threads),
                             None if face_size is None else int(face_size), plan)
    return int(math.ceil(needed * _MARGIN))


def check_blur_memory(shape: tuple[int, ...], dtype: np.dtype, method: str, alpha: float, *,
                      plan: Plan | None = None, face_size: int | None = None, threads: int | None = None) -> None:
    """`check_memory` for a validated `blur_cube` (4-D shape) or `blur_equirect` (3-D shape) call.

    `plan` is the call's auto plan (None for the other methods); `face_size`
    the cube of an equirect blurred by a cube method.
    """
    needed = int(math.ceil(_pipeline_bytes(shape, np.dtype(dtype).itemsize, method, alpha, _threads(threads),
                                           face_size, plan) * _MARGIN))
    if len(shape) == 4:
        what = f"blur_cube of a cube of face size {shape[1]} with method {method!r}"
        smaller = "a smaller face size (cubefilt_core.downsample_cube first)"
    else:
        size = f", face_size {face_size}" if face_size is not None else ""
        what = f"blur_equirect of a {shape[1]}x{shape[0]} image with method {method!r}{size}"
        smaller = "a lower-resolution image or a smaller face_size"
    if method == "auto":
        suggestion = f"use {smaller}"
    else:
        suggestion = f"use method 'auto' (it computes at the resolution the blur can show), or {smaller}"
    free_memory.check_memory(needed, what, suggestion)


def refinement_fits(shape: tuple[int, ...], dtype: np.dtype, plan: Plan, alpha: float,
                    threads: int | None = None) -> tuple[bool, str]:
    """Whether ``method="auto"`` can go on to the refined `plan`, and if not, a note saying why.

    The same model as the check before the blur (`check_blur_memory`), for the refined plan.

    Parameters
    ----------
    shape : tuple of int
        The input's shape: (6, N, N, C) or (H, W, C).
    dtype : dtype-like
        The input's dtype.
    plan : Plan
        The refined plan (`planner.refine`).
    alpha : float
        Full cone angle in degrees.
    threads : int, optional
        Threads of the exact filter.

    Returns
    -------
    fits : bool
    note : str
        Empty when it fits; otherwise a sentence for ``info.notes``.
    """
    needed = int(math.ceil(_pipeline_bytes(shape, np.dtype(dtype).itemsize, "auto", alpha, _threads(threads), None,
                                           plan) * _MARGIN))
    available = free_memory.available_bytes()
    if available is None or needed <= available:
        return True, ""
    return False, (f"refining to {plan.size_text(plan.work_size)} would need about "
                   f"{free_memory.format_bytes(needed)} of memory, more than the "
                   f"{free_memory.format_bytes(available)} available: not refined.")
