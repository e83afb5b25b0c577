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

import math
import os

from . import _validate
from .errors import InsufficientMemoryError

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

#: Bytes per output texel and tile texel of the angular filter's per-tile
#: matrices (dot products, inclusion test, its float64 copy): measured 17.
_ANGULAR_TILE_BYTES = 17

#: Output texels the block filter classifies together (`filters._block._CHUNK`).
_BLOCK_CHUNK = 1024

#: Bytes per resampling sub-sample in a band (`resample._BAND_SAMPLES` of them):
#: directions, uv, four bilinear fetches; measured ~270 at C = 3.
_SAMPLE_BYTES = 150
_SAMPLE_BYTES_PER_CHANNEL = 40

#: The exact filter's per-thread tile working memory: at most ~30 MB
#: (`filters._exact._CHUNK_ELEMENTS` line samples), less for tiny cubes.
_EXACT_TILE_BYTES = 32 << 20
_EXACT_TILE_BYTES_PER_TEXEL = 4000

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
# per-stage models (bytes on top of the stage's input)


def _angular_box(n: int, theta: float, tile: int) -> int:
    """Largest bounding texel box (per input face) one output tile of the angular filter visits.

    Evaluated with the filter's own `cap_texel_ranges` on a grid of at most
    33 x 33 tiles of one face, edges and corners included (the other faces
    are the same by symmetry).
    """
    import numpy as np

    from .filters._cap import cap_texel_ranges
    from .geometry import face_st_to_directions, texel_centres

    starts = np.arange(0, n, tile)
    if starts.size > 33:
        starts = np.unique(np.concatenate([starts[:2], starts[-2:], starts[:: max(1, starts.size // 29)]]))
    c = texel_centres(n)
    r0, c0 = np.meshgrid(starts, starts, indexing="ij")
    r0, c0 = r0.reshape(-1), c0.reshape(-1)
    r1, c1 = np.minimum(r0 + tile, n) - 1, np.minimum(c0 + tile, n) - 1
    corners = [face_st_to_directions(0, c[cc], c[rr]) for rr in (r0, r1) for cc in (c0, c1)]
    corners = [d / np.linalg.norm(d, axis=-1, keepdims=True) for d in corners]
    centre = sum(corners)
    centre /= np.linalg.norm(centre, axis=-1, keepdims=True)
    spread = np.arccos(np.clip(np.min([np.sum(d * centre, axis=-1) for d in corners], axis=0), -1.0, 1.0))
    largest = 0
    for g in range(6):
        touches, k0, k1, j0, j1 = cap_texel_ranges(centre, theta + spread, g, n)
        area = np.where(touches, (k1 - k0 + 1) * (j1 - j0 + 1), 0)
        largest = max(largest, int(area.max()))
    return largest


def _cube_filter_bytes(n: int, channels: int, method: str, alpha: float, threads: int) -> float:
    """The filter's own peak on top of its float64 input cube (`filters`)."""
    texels = 6 * n * n
    f64 = 8.0 * channels * texels
    dirs = 56.0 * texels  # face_directions: the result and its temporaries
    theta = math.radians(alpha) / 2.0
    if method == "angular":
        from .filters._angular import tile_size

        radius = n / 2.0 * math.tan(min(theta, math.radians(89.0)))
        tile = tile_size(n, radius)
        box = _angular_box(n, theta, tile)
        return 2 * f64 + dirs + _ANGULAR_TILE_BYTES * tile * tile * box + box * (32.0 + 8 * channels)
    if method == "block":
        # partial (H1) leaf blocks of 8 x 8 texels per output texel: those the cap's edge crosses
        leaves = min(1.3 * math.pi * n * math.sin(min(theta, math.pi / 2)) / 8.0 + 1.0, 6 * math.ceil(n / 8) ** 2)
        chunk = min(_BLOCK_CHUNK, texels) * leaves * 64 * (56.0 + 8 * channels)
        return 5.4 * f64 + 91.0 * texels + dirs + chunk
    if method == "imitation":
        from .filters._imitation import imitation_radius

        half = max(0, math.ceil(imitation_radius(n, alpha) - 0.5))  # the disk kernel's half-width
        padded = 6.0 * (n + 2 * half) ** 2 * channels * 8
        size = n + 4 * half
        fft = float(size) ** 2 * channels * 8
        return 2 * f64 + 3.5 * (padded + fft)
    if method == "exact":
        return _exact_bytes(n, channels, threads, texels)
    if method == "auto":
        from .blur import CHECK_TEXELS
        from .planner import plan_blur

        # the self-check: full-size tables, few texels; then exact at the working size, resampled
        check = _exact_bytes(n, channels, threads, min(texels, CHECK_TEXELS))
        work = plan_blur(n, alpha).work_size
        if work == n:
            return max(check, _exact_bytes(n, channels, threads, texels))
        small = 6.0 * work * work * channels * 8
        return max(check, 2 * small + _exact_bytes(work, channels, threads, 6 * work * work) + 3 * f64)
    raise _validate.InvalidCubeError(f"unknown method {method!r}.")


def _exact_bytes(n: int, channels: int, threads: int, computed: int) -> float:
    """`filters._exact.exact_filter` on a face-size-n cube computing `computed` output texels."""
    texels = 6 * n * n
    lines = 6.0 * n * (n + 1)
    tables = 2 * (2 * 8.0 * (channels + 1) * lines + 8.0 * lines)  # prefix sums and weights, both orientations
    build = 8.0 * (channels + 1) * texels + 3 * 8.0 * channels * lines  # x, the jump temporaries
    tile = min(_EXACT_TILE_BYTES, _EXACT_TILE_BYTES_PER_TEXEL * computed) * max(1, threads)
    return 8.0 * channels * texels + tables + build + 56.0 * texels + tile


def _resample_bytes(samples_total: int, band_samples: int, channels: int) -> float:
    return min(samples_total, band_samples) * (_SAMPLE_BYTES + _SAMPLE_BYTES_PER_CHANNEL * channels)


def _equirect_to_cube_bytes(height: int, n: int, channels: int, itemsize: int) -> float:
    """`resample.equirect_to_cube`: the cube (input dtype) and one band of sub-samples."""
    from .resample import _BAND_SAMPLES, _supersampling

    k = _supersampling(math.pi / height, 2.0 / n)
    fine = n * k
    band = min(n, max(1, _BAND_SAMPLES // (fine * k)))  # target rows per band, within one face
    return 6.0 * n * n * channels * itemsize + _resample_bytes(6 * fine * fine, band * k * fine, channels)


def _cube_to_equirect_bytes(n: int, width: int, height: int, channels: int, itemsize: int) -> float:
    """`resample.cube_to_equirect`: the image, the padded cube and one band of sub-samples."""
    from .resample import _BAND_SAMPLES, _supersampling

    k = _supersampling(2.0 / n, math.pi / height)
    fw, fh = width * k, height * k
    band = min(height, max(1, _BAND_SAMPLES // (fw * k)))
    padded = 6.0 * (n + 2) ** 2 * channels * itemsize * 3
    return float(width) * height * channels * itemsize + padded + _resample_bytes(fw * fh, band * k * fw, channels)


def _blur_cube_bytes(n: int, channels: int, itemsize: int, method: str, alpha: float, threads: int) -> float:
    """`blur_cube`: the float64 copy, the filter, and the result cast back."""
    f64 = 8.0 * channels * 6 * n * n
    out = float(itemsize) * channels * 6 * n * n
    return f64 + max(_cube_filter_bytes(n, channels, method, alpha, threads), out)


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
        For an equirect: the cube face size (default width / 4).
    threads : int, optional
        Threads of the exact filter (default: all cores).
    tolerance : float, optional
        For "auto": the tolerance (default `planner.DEFAULT_TOLERANCE`).
    work_size : int, optional
        For "auto" on an equirect: the working face size (default: the
        planner's first, `planner.plan_blur`; a refinement runs larger).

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
    import numpy as np

    from .planner import DEFAULT_TOLERANCE, plan_blur, plan_equirect_blur

    alpha = _validate.check_alpha(alpha_deg)
    method = _validate.check_choice("method", method, ("angular", "block", "imitation", "exact", "auto"))
    itemsize = np.dtype(dtype).itemsize
    threads = threads if isinstance(threads, int) and threads > 0 else (os.cpu_count() or 1)
    tolerance = DEFAULT_TOLERANCE if tolerance is None else tolerance
    shape = tuple(int(s) for s in shape)
    if len(shape) == 4:
        _, n, _, channels = shape
        total = _blur_cube_bytes(n, channels, itemsize, method, alpha, threads)
        if method == "auto":
            plan = plan_blur(n, alpha, tolerance)
            if plan.method == "copy":
                total = float(itemsize) * channels * 6 * n * n
    elif len(shape) == 3:
        height, width, channels = shape
        n = max(1, width // 4) if face_size is None else int(face_size)
        image = float(height) * width * channels * itemsize
        if method == "exact":
            total = _equirect_exact_bytes(height, width, channels, itemsize, alpha, threads)
        elif method == "auto":
            plan = plan_equirect_blur(width, alpha, tolerance)
            if plan.method == "copy":
                total = image
            else:
                work = plan.work_size if work_size is None else int(work_size)
                total = _equirect_auto_bytes(height, width, channels, itemsize, work, alpha, threads)
        else:
            cube = 6.0 * n * n * channels * itemsize
            total = max(
                _equirect_to_cube_bytes(height, n, channels, itemsize),
                cube + _blur_cube_bytes(n, channels, itemsize, method, alpha, threads),
                2 * cube + _cube_to_equirect_bytes(n, width, height, channels, itemsize),
            )
    else:
        raise _validate.InvalidCubeError(f"shape must be (6, N, N, C) or (H, W, C); got {shape}.")
    return int(math.ceil(total * _MARGIN))


def _equirect_exact_bytes(height: int, width: int, channels: int, itemsize: int, alpha: float,
                          threads: int) -> float:
    """`blur_equirect` "exact": the engine's own model (`filters._equirect.peak_bytes`)."""
    from .filters._equirect import peak_bytes

    return peak_bytes(height, width, channels, alpha, itemsize, threads)


def _equirect_auto_bytes(height: int, width: int, channels: int, itemsize: int, work: int, alpha: float,
                         threads: int) -> float:
    """`blur._blur_equirect_auto` with working width `work`.

    The larger of: the halvings (all kept, input dtype, plus the float32
    temporaries of the largest), the exact engine on the working image, and
    the enlargement (the output, its column-interpolated rows and the region
    merge), each with what is alive beside it.
    """
    image = float(height) * width * channels * itemsize
    levels, largest, w = 0.0, 0.0, width
    while w > work:
        w //= 2
        levels += float(w // 2) * w * channels * itemsize
        largest = max(largest, float(w // 2) * w * channels * 4 * 3)
    halving = levels + largest
    filt = levels + _equirect_exact_bytes(work // 2, work, channels, itemsize, alpha, threads)
    small = float(work // 2) * work * channels * itemsize
    enlarge = levels + small + image + float(height) * width  # the output and the region's mask
    return max(halving, filt, enlarge) if work < width else filt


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


def check_blur_memory(shape: tuple[int, ...], dtype: object, method: str, alpha: float, *,
                      face_size: int | None = None, threads: object = None, tolerance: object = None) -> None:
    """`check_memory` for a `blur_cube` (4-D shape) or `blur_equirect` (3-D shape) call."""
    t = threads if isinstance(threads, int) and not isinstance(threads, bool) and threads > 0 else None
    tol = tolerance if isinstance(tolerance, float) and 0.0 < tolerance < 1.0 else None
    needed = estimate_peak_bytes(shape, method, alpha, dtype=dtype, face_size=face_size, threads=t, tolerance=tol)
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


def refinement_fits(shape: tuple[int, ...], dtype: object, work_size: int, alpha: float,
                    threads: object = None) -> tuple[bool, str]:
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
    import numpy as np

    t = threads if isinstance(threads, int) and not isinstance(threads, bool) and threads > 0 else (os.cpu_count() or 1)
    itemsize = np.dtype(dtype).itemsize
    if len(shape) == 4:
        _, n, _, channels = shape
        small = 6.0 * work_size * work_size * channels * 8
        needed = (2 * small + _exact_bytes(work_size, channels, t, 6 * work_size * work_size)
                  + 3 * 8.0 * channels * 6 * n * n)
    else:
        height, width, channels = shape
        needed = _equirect_auto_bytes(height, width, channels, itemsize, work_size, alpha, t)
    needed = int(math.ceil(needed * _MARGIN))
    available = available_bytes()
    if available is None or needed <= available:
        return True, ""
    size = f"N = {work_size}" if len(shape) == 4 else f"{work_size} x {work_size // 2}"
    return False, (f"refining to {size} would need about {format_bytes(needed)} of memory, more than the "
                   f"{format_bytes(available)} available: not refined.")
