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
rounded up. It is meant to be an upper bound within about 2x. Measured peak
(tracemalloc, float32 RGB input, threads=1) against the estimate, on this
project's 2-core machine:

====================================  =========  =========
call                                   measured   estimate
====================================  =========  =========
blur_cube N=64, alpha 10, angular       20.3 MB      25 MB
blur_cube N=64, alpha 60, block         69.9 MB     118 MB
blur_cube N=96, alpha 180, imitation   180.5 MB     219 MB
blur_cube N=96, alpha 10, exact         46.4 MB      64 MB
blur_equirect 1024x512, 15, auto       139.8 MB     303 MB
====================================  =========  =========

Peak RSS (``ru_maxrss``, a fresh process) agrees: blur_cube N = 128,
alpha 30, exact: 63.7 MB measured, 82 MB estimated; blur_equirect
2048 x 1024, alpha 15, auto: 315 MB measured, 489 MB estimated.

(`tests/stress/test_memory.py` re-measures a set of such calls and checks
measured <= estimate <= 2.5 x measured + 32 MB.) For scale: a 32768 x 16384
RGB equirect (6 GiB as float32) blurred by "exact" at its full face size
8192 needs about 176 GB; by "auto" at alpha = 15 about 9.1 GB, mostly the
full-size output and the first halving of the input.

``method="auto"`` may refine its working size when its self-check misses the
tolerance; the estimate covers its first plan, and every refinement is
checked again before it starts (a refinement that would not fit is skipped,
with a note in ``info.notes``).
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from . import _validate
from ._resampling import cube_to_equirect_peak_bytes, equirect_halvings_bytes, equirect_to_cube_peak_bytes
from .errors import InsufficientMemoryError
from .filters import (
    angular_peak_bytes,
    block_peak_bytes,
    equirect_peak_bytes,
    exact_peak_bytes,
    imitation_peak_bytes,
)
from .planner import DEFAULT_TOLERANCE, Plan, plan_blur, plan_equirect_blur
from .selfcheck import CHECK_TEXELS

__all__ = [
    "MEMORY_LIMIT_ENV",
    "available_bytes",
    "check_blur_memory",
    "check_memory",
    "estimate_peak_bytes",
    "format_bytes",
]

#: Environment variable overriding `available_bytes`: a size ("8G", "512M",
#: "1000000") to pretend that much is available, or "off" to switch the check off.
MEMORY_LIMIT_ENV = "CUBEFILT_MEMORY_LIMIT"

#: Margin on every estimate (allocator slack, small arrays not modelled).
_MARGIN = 1.2


def format_bytes(count: float) -> str:
    """A byte count for people: '1.5 GB', '320 MB' (powers of 1000)."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if count >= scale:
            return f"{count / scale:.3g} {unit}"
    return f"{int(count)} B"


def _parse_size(text: str) -> int | None:
    """Bytes from "8G", "512M", "64k", "1000000"; None for "off"/"0"/"none"."""
    text = text.strip().lower()
    if text in ("off", "none", "0", ""):
        return None
    scale = {"k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}
    factor = 1
    if text[-1:] in scale:
        factor, text = scale[text[-1]], text[:-1]
    elif text.endswith("b"):
        text = text[:-1]
    try:
        value = float(text)
    except ValueError:
        raise _validate.InvalidCubeError(
            f"{MEMORY_LIMIT_ENV} must be a size such as 8G, 512M or 1000000, or 'off'; got {text!r}."
        ) from None
    return int(value * factor)


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_available() -> int | None:
    """memory.max - memory.current of this process's cgroup (v2), if limited."""
    try:
        with open("/proc/self/cgroup", encoding="ascii") as handle:
            path = next((line.strip().split("::", 1)[1] for line in handle if line.startswith("0::")), None)
        if path is None:
            return None
        folder = os.path.join("/sys/fs/cgroup", path.lstrip("/"))
        with open(os.path.join(folder, "memory.max"), encoding="ascii") as handle:
            limit = handle.read().strip()
        if limit == "max":
            return None
        with open(os.path.join(folder, "memory.current"), encoding="ascii") as handle:
            current = int(handle.read().strip())
        return max(0, int(limit) - current)
    except (OSError, ValueError, StopIteration):
        return None


def available_bytes() -> int | None:
    """Memory a new job can use now, in bytes, or None if unknown (no check then).

    The smallest of: ``MemAvailable`` of /proc/meminfo, the room left under
    this process's cgroup (v2) memory limit, and (where neither exists)
    ``os.sysconf`` available pages. The environment variable
    `MEMORY_LIMIT_ENV` overrides it: a size ("8G", "512M") is used instead,
    "off" disables the check (returns None).
    """
    override = os.environ.get(MEMORY_LIMIT_ENV)
    if override is not None:
        return _parse_size(override)
    known = [v for v in (_meminfo_available(), _cgroup_available()) if v is not None]
    if not known:
        try:
            known.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            return None
    return min(known)


# --------------------------------------------------------------------------
# the pipelines: each stage's own model (``peak_bytes`` beside its code), added up


def _cube_auto_bytes(n: int, channels: int, threads: int, work: int) -> float:
    """`blur_cube` "auto" at working size `work`: the self-check, or exact at `work` and the resampling."""
    texels = 6 * n * n
    # the self-check: full-size tables, few texels
    check = exact_peak_bytes(n, channels, threads, min(texels, CHECK_TEXELS))
    if work == n:
        return max(check, exact_peak_bytes(n, channels, threads, texels))
    small = 6.0 * work * work * channels * 8
    return max(check, 2 * small + exact_peak_bytes(work, channels, threads, 6 * work * work)
               + 3 * 8.0 * channels * texels)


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
    return _cube_auto_bytes(n, channels, threads, work)


def _blur_cube_bytes(n: int, channels: int, itemsize: int, method: str, alpha: float, threads: int,
                     work: int) -> float:
    """`blur_cube`: the float64 copy, the filter, and the result cast back."""
    f64 = 8.0 * channels * 6 * n * n
    out = float(itemsize) * channels * 6 * n * n
    return f64 + max(_cube_filter_bytes(n, channels, method, alpha, threads, work), out)


def _equirect_auto_bytes(height: int, width: int, channels: int, itemsize: int, work: int, alpha: float,
                         threads: int) -> float:
    """`blur_equirect` "auto" with working width `work`.

    The larger of: the halvings (all kept, `equirect_halvings_bytes`), the
    exact engine on the working image, and the enlargement (the filtered
    working image, the output and the region's mask), each with what is
    alive beside it.
    """
    if work >= width:
        return equirect_peak_bytes(height, width, channels, alpha, itemsize, threads)
    image = float(height) * width * channels * itemsize
    levels, largest_temporary = equirect_halvings_bytes(width, work, channels, itemsize)
    filt = levels + equirect_peak_bytes(work // 2, work, channels, alpha, itemsize, threads)
    coarse = float(work // 2) * work * channels * itemsize  # the filtered working image
    enlarge = levels + coarse + image + float(height) * width
    return max(levels + largest_temporary, filt, enlarge)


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
        return _equirect_auto_bytes(height, width, channels, itemsize, plan.work_size, alpha, threads)
    n = max(1, width // 4) if face_size is None else face_size
    cube = 6.0 * n * n * channels * itemsize
    return max(
        equirect_to_cube_peak_bytes(height, n, channels, itemsize),
        cube + _blur_cube_bytes(n, channels, itemsize, method, alpha, threads, n),
        2 * cube + cube_to_equirect_peak_bytes(n, width, height, channels, itemsize),
    )


def _threads(threads: object) -> int:
    """The thread count a stage model assumes: the given one, or every core (an upper bound)."""
    if isinstance(threads, (int, np.integer)) and not isinstance(threads, bool) and threads > 0:
        return int(threads)
    return os.cpu_count() or 1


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
    >>> from cubefilt_core.memory import estimate_peak_bytes, format_bytes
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


def check_memory(needed: int, what: str, suggestion: str) -> None:
    """Raise `InsufficientMemoryError` if `needed` bytes exceed `available_bytes`.

    Parameters
    ----------
    needed : int
        Estimated peak in bytes.
    what : str
        The job, for the message ("blur_equirect of a 32768x16384 image with 'exact'").
    suggestion : str
        What to do instead, for the message.
    """
    available = available_bytes()
    if available is None or needed <= available:
        return
    raise InsufficientMemoryError(
        f"{what} needs about {format_bytes(needed)} of memory (estimated), but only "
        f"{format_bytes(available)} {'is' if available else 'are'} available; {suggestion} "
        f"(set {MEMORY_LIMIT_ENV}=off to skip this check)."
    )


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
    check_memory(needed, what, suggestion)


def refinement_fits(shape: tuple[int, ...], dtype: np.dtype, work_size: int, alpha: float,
                    threads: int | None = None) -> tuple[bool, str]:
    """Whether ``method="auto"`` can refine to `work_size`, and if not, a note saying why.

    Parameters
    ----------
    shape : tuple of int
        The input's shape: (6, N, N, C) or (H, W, C).
    dtype : dtype-like
        The input's dtype.
    work_size : int
        The working face size (equirect: width) the refinement would compute at.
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
    t = _threads(threads)
    if len(shape) == 4:
        _, n, _, channels = shape
        small = 6.0 * work_size * work_size * channels * 8
        needed = (2 * small + exact_peak_bytes(work_size, channels, t, 6 * work_size * work_size)
                  + 3 * 8.0 * channels * 6 * n * n)
    else:
        height, width, channels = shape
        needed = _equirect_auto_bytes(height, width, channels, np.dtype(dtype).itemsize, work_size, alpha, t)
    needed = int(math.ceil(needed * _MARGIN))
    available = available_bytes()
    if available is None or needed <= available:
        return True, ""
    size = f"N = {work_size}" if len(shape) == 4 else f"{work_size} x {work_size // 2}"
    return False, (f"refining to {size} would need about {format_bytes(needed)} of memory, more than the "
                   f"{format_bytes(available)} available: not refined.")
