"""The public blur entry points: `blur_cube` and `blur_equirect`.

Each method lives in its own module under `cubefilt_core.filters`; this module
validates, dispatches, and converts back. An equirect's "exact" and "auto" run
on the equirect grid (`filters._equirect`); its cube-face methods go through a
cube.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from . import _resampling, _validate, memory
from .auto import blur_cube_auto, blur_equirect_auto
from .blur_info import BlurInfo
from .errors import InvalidCubeError
from .filters import FILTERS, equirect_exact_filter, profile_filter
from .planner import DEFAULT_TOLERANCE, Plan, plan_blur, plan_equirect_blur
from .profiles import Profile, ProfileLike, check_profile
from .progress import ProgressCallback, report, scaled
from .region import (
    check_cube_where,
    check_region,
    cube_mask_fraction,
    cube_region_mask,
    equirect_mask_fraction,
    equirect_region_mask,
    upsampling_support_mask,
)

__all__ = ["EQUIRECT_METHODS", "METHODS", "BlurInfo", "blur_cube", "blur_equirect", "default_face_size"]

#: Names accepted by ``method=``. For a cube all run on its faces. For an equirect (`blur_equirect`),
#: "exact" and "auto" run on the equirect grid itself (`EQUIRECT_METHODS`); "angular", "block" and
#: "imitation" are the paper's cube-face methods and go through a cube of ``face_size``.
METHODS: tuple[str, ...] = tuple(FILTERS) + ("auto",)

#: Keyword options each method accepts (beyond where, progress, return_info).
_OPTIONS: dict[str, tuple[str, ...]] = {
    "angular": (),
    "block": ("lower", "upper"),
    "imitation": (),
    "exact": ("subrows", "threads"),
    "auto": ("threads",),
}


def blur_cube(
    faces: np.ndarray,
    alpha_deg: float,
    method: str = "auto",
    *,
    tolerance: float = DEFAULT_TOLERANCE,
    where: np.ndarray | tuple | None = None,
    profile: ProfileLike = "uniform",
    progress: ProgressCallback | None = None,
    return_info: bool = False,
    nonfinite: str = "error",
    **options: object,
) -> np.ndarray | tuple[np.ndarray, BlurInfo]:
    """Blur a cube map with a disk (cone) of full opening angle alpha, uniform or lens-profiled.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float16, float32 or float64
        Cube map in the conventions of `cubefilt_core.geometry`, C in 1..4.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180]; half-angle alpha / 2.
    method : str
        One of `METHODS`: "angular" (ФУМ, texel-centre inclusion), "block"
        (БМ, equal to "angular" to rounding), "imitation" (ИР, the paper's fast
        approximation), "exact" (continuous cap coverage), "auto" (the
        cheapest plan meeting `tolerance`, see `cubefilt_core.planner`).
    tolerance : float
        With "auto": the relative L1 error (solid-angle weighted) to meet,
        checked after computing against the full-resolution exact filter on
        `CHECK_TEXELS` random texels; default 0.005.
    where : (6, N, N) ndarray of bool, or (axis, half_angle_deg), optional
        Only these output texels (or those within the cone around `axis`) are
        computed; the rest are copied from `faces`.
    profile : str or sequence of float
        The disk's radial brightness (`cubefilt_core.profiles`): "uniform"
        (default), "bright_rim", "bright_center", or K ring weights w_1 .. w_K
        (innermost first; kernel value per unit solid angle in ring k of K
        equal-angle rings between 0 and alpha / 2). Other than uniform it needs
        method "exact" or "auto".
    progress : callable, optional
        ``progress(fraction) -> bool | None``; returning False cancels
        (`cubefilt_core.Cancelled` is raised, nothing is modified).
    return_info : bool
        Also return a `BlurInfo`.
    nonfinite : {'error', 'zero'}
        What to do with NaN and +-Inf values: 'error' (default) raises an
        `InvalidCubeError` giving their count and the first one's face, row,
        col and channel; 'zero' filters a copy with them set to 0 (and says
        how many in ``info.notes``).
    **options
        Method-specific options: "block" takes ``lower`` and ``upper`` levels,
        "exact" ``subrows`` and ``threads``, "auto" ``threads``.

    Returns
    -------
    out : (6, N, N, C) ndarray, dtype of `faces`
        A new array; `faces` is not modified.
    info : BlurInfo
        Only with ``return_info=True``.

    Raises
    ------
    TypeError, InvalidCubeError (a ValueError)
        For a bad argument or a non-finite value; the message names it and
        what is allowed. Nothing is computed and `faces` is never written to.
    InsufficientMemoryError (a MemoryError)
        If the estimated peak memory (`cubefilt_core.memory`) exceeds the
        memory available; raised before anything is allocated.

    Notes
    -----
    Negative values are allowed and filtered linearly like any other (every
    method is a weighted mean); the result is never negative where the input
    is non-negative everywhere.

    Examples
    --------
    >>> import numpy as np, cubefilt_core as cf
    >>> sky = np.ones((6, 8, 8, 3), dtype=np.float32)
    >>> out = cf.blur_cube(sky, 30.0, method="angular")
    >>> bool(np.allclose(out, 1.0)), out.dtype
    (True, dtype('float32'))
    """
    faces = _validate.check_cube(faces)
    alpha = _validate.check_alpha(alpha_deg)
    method = _validate.check_choice("method", method, METHODS)
    prof = _check_profile_method(profile, method)
    n = faces.shape[1]
    where = check_cube_where(where, n)
    _check_options(method, options, _OPTIONS[method])
    _validate.check_choice("nonfinite", nonfinite, _validate.NONFINITE_POLICIES)
    plan = plan_blur(n, alpha, tolerance, prof) if method == "auto" else None
    memory.check_blur_memory(faces.shape, faces.dtype, method, alpha, plan=plan, threads=options.get("threads"))
    faces, replaced = _validate.check_finite("faces", faces, nonfinite)
    out, info = _blur_cube(faces, alpha, method, plan, where, prof, progress, options)
    if replaced:
        info = dataclasses.replace(info, notes=(_replaced_note(replaced),) + info.notes)
    return (out, info) if return_info else out


def _blur_cube(faces: np.ndarray, alpha: float, method: str, plan: Plan | None, where: np.ndarray | None,
               profile: Profile, progress: ProgressCallback | None, options: dict) -> tuple[np.ndarray, BlurInfo]:
    """`blur_cube` on validated, finite arguments: `plan` is auto's (None for the other methods)."""
    n = faces.shape[1]
    notes: list[str] = []
    found: list = []  # the block method's BlockStats
    measured = None
    checked = 0
    start = time.perf_counter()
    report(progress, 0.0)
    if plan is not None and plan.method == "copy":
        notes.append(plan.reason + " The input is returned unchanged.")
        out = faces.copy()
        ran = "copy"
    elif plan is not None:
        threads = options.get("threads")
        auto = blur_cube_auto(faces.astype(np.float64), alpha, plan, where, progress, threads, profile,
                              _fits(faces, alpha, threads))
        plan, measured, checked = auto.plan, auto.measured, auto.checked
        notes += auto.notes
        out = auto.out.astype(faces.dtype)
        ran = "exact"
    else:
        ran = method
        if ran == "block":
            options = dict(options, stats=found)
        if profile.is_uniform:
            result = FILTERS[ran](faces.astype(np.float64), alpha, where=where, progress=progress, **options)
        else:
            result = profile_filter(faces.astype(np.float64), alpha, profile, where=where, progress=progress,
                                    **options)
        out = result.astype(faces.dtype)
    report(progress, 1.0)
    work = plan.work_size if plan is not None else n
    fraction = 1.0 if where is None else cube_mask_fraction(where)
    info = BlurInfo(method=ran, alpha_deg=alpha, face_size=n, work_size=work, seconds=time.perf_counter() - start,
                    notes=tuple(notes), stats=found[0] if found else None, plan=plan, measured_error=measured,
                    check_texels=checked, computed_fraction=fraction, profile=profile)
    return out, info


def _fits(data: np.ndarray, alpha: float, threads: int | None):
    """Whether auto's refined plan fits in memory for this input (`memory.refinement_fits`)."""
    return lambda finer: memory.refinement_fits(data.shape, data.dtype, finer, alpha, threads)


def _replaced_note(count: int) -> str:
    """The note of ``nonfinite='zero'`` having replaced `count` values."""
    plural = count != 1
    return (f"{count} NaN/Inf value{'s' if plural else ''} of the input {'were' if plural else 'was'} "
            "replaced by 0 (nonfinite='zero').")


def _check_profile_method(profile: object, method: str) -> Profile:
    """Validate `profile`; a non-uniform one needs method "exact" or "auto"."""
    prof = check_profile(profile)
    if not prof.is_uniform and method not in ("exact", "auto"):
        raise InvalidCubeError(
            f"method must be 'exact' or 'auto' with a lens profile (profile {str(prof)!r}); got {method!r}."
        )
    return prof


def default_face_size(width: int) -> int:
    """Cube face size matching an equirect of the given width: width / 4 (>= 1).

    A face spans 90 degrees of the equator, as do width / 4 equirect pixels.
    """
    return max(1, width // 4)


#: Methods `blur_equirect` runs on the equirect grid itself; the others go through a cube.
EQUIRECT_METHODS: tuple[str, ...] = ("exact", "auto")

#: Keyword options `blur_equirect` accepts for the methods on the equirect grid.
_EQUIRECT_OPTIONS: dict[str, tuple[str, ...]] = {"exact": ("threads",), "auto": ("threads",)}


def blur_equirect(
    img: np.ndarray,
    alpha_deg: float,
    method: str = "auto",
    *,
    face_size: int | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    where: object = None,
    outside: str = "source",
    profile: ProfileLike = "uniform",
    progress: ProgressCallback | None = None,
    return_info: bool = False,
    nonfinite: str = "error",
    **options: object,
) -> np.ndarray | tuple[np.ndarray, BlurInfo]:
    """Blur an equirect image with a disk (cone) of full opening angle alpha.

    "exact" and "auto" filter the equirect on its own grid (no cube, no
    resampling round trip: `cubefilt_core.filters._equirect`); the paper's
    cube-face methods "angular", "block" and "imitation" go equirect ->
    cube of `face_size` -> `blur_cube` -> equirect.

    Parameters
    ----------
    img : (H, W, C) ndarray of float16, float32 or float64
        Blender-convention equirect (see `cubefilt_core.geometry`), W == 2 H.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180].
    method : str
        One of `METHODS`. "exact": the continuous cap mean of the source's
        pixels at every pixel centre, on the equirect grid. "auto" (default):
        the same engine on the image halved as far as `tolerance` allows
        (`cubefilt_core.planner.plan_equirect_blur`), enlarged bilinearly, and
        checked against the exact value of the source at
        `EQUIRECT_CHECK_PIXELS` random pixels (refined when it misses).
        "angular", "block", "imitation": through a cube, see `blur_cube`.
    face_size : int, optional
        Only for the cube methods: face size of the cube; default
        `default_face_size(W)`.
    tolerance : float
        With "auto": the relative L1 error to meet (default 0.005).
    where : cone (axis, half_angle_deg) or list of cones, optional
        A region (`cubefilt_core.region`): only output pixels whose centre lies
        in it are blurred, the others are the input's, bit for bit (see
        `outside`). On the equirect grid only the rows the region reaches are
        computed.
    outside : {'source', 'coarse'}
        With `where`: the pixels outside the region are the input's ('source',
        default) or a cheap blur (`OUTSIDE_TOLERANCE`, at most a quarter of
        the width: 'coarse'), for a preview that looks blurred everywhere (the
        viewport around a camera's frame).
    profile : str or sequence of float
        Lens profile, see `blur_cube` (needs "exact" or "auto").
    progress, return_info
        See `blur_cube`.
    nonfinite : {'error', 'zero'}
        NaN and +-Inf pixels: 'error' (default) raises, giving their count
        and the first one's row, col and channel; 'zero' sets them to 0 in a
        copy (see `blur_cube`).
    **options
        "exact" and "auto": ``threads``; the cube methods: as in `blur_cube`.

    Returns
    -------
    out : (H, W, C) ndarray, dtype of `img`
        A new array; `img` is not modified.
    info : BlurInfo
        Only with ``return_info=True``; ``info.grid`` says where it ran.

    Raises
    ------
    TypeError, InvalidCubeError, InsufficientMemoryError
        As for `blur_cube` (the memory estimate is for the whole pipeline,
        `cubefilt_core.memory.estimate_peak_bytes`).

    Examples
    --------
    >>> import numpy as np, cubefilt_core as cf
    >>> sky = np.full((16, 32, 3), 0.5, dtype=np.float32)
    >>> out, info = cf.blur_equirect(sky, 30.0, "exact", return_info=True)
    >>> bool(np.allclose(out, 0.5)), info.grid
    (True, 'equirect')
    """
    img = _validate.check_equirect(img)
    alpha = _validate.check_alpha(alpha_deg)
    method = _validate.check_choice("method", method, METHODS)
    prof = _check_profile_method(profile, method)
    height, width = img.shape[:2]
    on_grid = method in EQUIRECT_METHODS
    if on_grid and face_size is not None:
        raise InvalidCubeError(
            f"face_size is only for the cube methods 'angular', 'block' and 'imitation'; method {method!r} filters "
            f"the equirect on its own grid; got face_size={face_size!r}."
        )
    n = default_face_size(width) if face_size is None else _validate.check_size("face_size", face_size)
    _check_options(method, options, _EQUIRECT_OPTIONS[method] if on_grid else _OPTIONS[method])
    region = None if where is None else check_region(where)
    _validate.check_choice("outside", outside, OUTSIDE_POLICIES)
    _validate.check_choice("nonfinite", nonfinite, _validate.NONFINITE_POLICIES)
    plan = plan_equirect_blur(width, alpha, tolerance, prof) if method == "auto" else None
    memory.check_blur_memory(img.shape, img.dtype, method, alpha, plan=plan, face_size=None if on_grid else n,
                             threads=options.get("threads"))
    img, replaced = _validate.check_finite("img", img, nonfinite)
    threads = options.get("threads")
    notes = [_replaced_note(replaced)] if replaced else []
    if method == "auto":
        out, info = _blur_equirect_auto(img, alpha, plan, region, progress, threads, prof)
    elif method == "exact":
        out, info = _blur_equirect_exact(img, alpha, region, progress, threads, prof)
    else:
        faces = _resampling.equirect_to_cube(img, n, progress=scaled(progress, 0.0, 0.1))
        cube_where = None if region is None else _region_work_mask(region, n)
        blurred, info = _blur_cube(faces, alpha, method, None, cube_where, prof, scaled(progress, 0.1, 0.9), options)
        out = _resampling.cube_to_equirect(blurred, width, height, progress=scaled(progress, 0.9, 1.0))
        if region is not None:
            out = _region_into(out, img.copy(), region)
    if region is not None and outside == "coarse":
        start, (coarse, work) = time.perf_counter(), coarse_blur(img, alpha, prof, threads)  # start: taken first
        out = _region_into(out, coarse.astype(out.dtype, copy=False), region)
        info = dataclasses.replace(info, outside_work_size=work, seconds=info.seconds + time.perf_counter() - start)
    if notes:
        info = dataclasses.replace(info, notes=tuple(notes) + info.notes)
    return (out, info) if return_info else out


#: Values of ``outside=``.
OUTSIDE_POLICIES: tuple[str, ...] = ("source", "coarse")

#: The tolerance the planner sizes ``outside="coarse"`` for (a preview of the sky beyond the region).
OUTSIDE_TOLERANCE = 0.05


def coarse_blur(img: np.ndarray, alpha: float, profile: Profile, threads: int | None) -> tuple[np.ndarray, int]:
    """The whole image blurred by exact at a low resolution, enlarged: (out (H, W, C), working width).

    The working width is the planner's for `OUTSIDE_TOLERANCE`, at most a
    quarter of the image's (so at most 1/16 of its pixels and 1/4 of its rows
    per cap: about 1/64 of the full blur).
    """
    height, width = img.shape[:2]
    work = plan_equirect_blur(width, alpha, OUTSIDE_TOLERANCE, profile).work_size
    while work > width // 4 and work % 4 == 0 and work >= 64:
        work //= 2
    small = img
    while small.shape[1] > work:
        small = _resampling.downsample_equirect(small)
    coarse = equirect_exact_filter(small, alpha, profile=profile, threads=threads)
    enlarged = coarse if work == width else _resampling.upsample_equirect(coarse, width, height, threads=threads)
    return enlarged, work


def _check_options(method: str, options: dict, allowed: tuple[str, ...]) -> None:
    """The method's keyword options: unknown names get the package's own TypeError; values are checked here.

    ``threads`` (None or an integer >= 1) and ``subrows`` (an integer >= 1)
    are checked here, once; the block method's ``lower`` and ``upper`` depend
    on N and alpha, and the block filter checks them.
    """
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise TypeError(
            f"method {method!r} takes no option(s) {', '.join(unknown)}; "
            f"allowed: {', '.join(allowed) if allowed else 'none'}."
        )
    _validate.check_threads(options.get("threads"))
    subrows = options.get("subrows", 1)
    if isinstance(subrows, bool) or not isinstance(subrows, (int, np.integer)) or subrows < 1:
        raise InvalidCubeError(f"subrows must be an integer >= 1; got {subrows!r}.")


def _blur_equirect_exact(
    img: np.ndarray, alpha: float, region: tuple | None, progress: ProgressCallback | None, threads: int | None,
    profile: Profile,
) -> tuple[np.ndarray, BlurInfo]:
    """`blur_equirect` with method "exact": the equirect engine at full resolution."""
    start = time.perf_counter()
    height, width = img.shape[:2]
    mask = None if region is None else equirect_region_mask(region, width, height)
    out = equirect_exact_filter(img, alpha, profile=profile, threads=threads, where=mask, progress=progress)
    fraction = 1.0 if mask is None else equirect_mask_fraction(mask)
    info = BlurInfo(method="exact", alpha_deg=alpha, face_size=None, work_size=width,
                    seconds=time.perf_counter() - start, computed_fraction=fraction, profile=profile, grid="equirect")
    return out, info


def _blur_equirect_auto(img: np.ndarray, alpha: float, plan: Plan, region: tuple | None,
                        progress: ProgressCallback | None, threads: int | None,
                        profile: Profile) -> tuple[np.ndarray, BlurInfo]:
    """`blur_equirect` with method "auto" and its `plan` (`auto.blur_equirect_auto`)."""
    start = time.perf_counter()
    width = img.shape[1]
    if plan.method == "copy":
        info = BlurInfo(method="copy", alpha_deg=alpha, face_size=None, work_size=width,
                        seconds=time.perf_counter() - start, notes=(plan.reason + " The input is returned unchanged.",),
                        plan=plan, profile=profile, grid="equirect")
        return img.copy(), info
    inside = None if region is None else equirect_region_mask(region, width, img.shape[0])
    auto = blur_equirect_auto(img, alpha, plan, region, inside, progress, threads, profile,
                              _fits(img, alpha, threads))
    fraction = 1.0 if inside is None else equirect_mask_fraction(inside)
    info = BlurInfo(method="exact", alpha_deg=alpha, face_size=None, work_size=auto.plan.work_size,
                    seconds=time.perf_counter() - start, notes=auto.notes, plan=auto.plan,
                    measured_error=auto.measured, check_texels=auto.checked, computed_fraction=fraction,
                    profile=profile, grid="equirect")
    return auto.out, info


def _region_work_mask(region: tuple, size: int) -> np.ndarray:
    """Texels of a face-size-`size` cube to compute so that sampling it anywhere in `region` reads only computed texels.

    The texels whose centre is in the region, widened by two texels
    (`upsampling_support_mask`): a pixel near the region's edge samples its neighbours.
    """
    return upsampling_support_mask(cube_region_mask(region, size), size)


def _region_into(blurred: np.ndarray, beyond: np.ndarray, region: tuple) -> np.ndarray:
    """`beyond` (bit for bit) with `blurred`'s pixels inside the region written into it (a region's few pixels:
    faster than copying the rest through a mask)."""
    inside = equirect_region_mask(region, beyond.shape[1], beyond.shape[0])
    beyond[inside] = blurred[inside]
    return beyond
