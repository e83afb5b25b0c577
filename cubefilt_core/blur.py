"""The public blur entry points: `blur_cube` and `blur_equirect`.

Each method lives in its own module under `cubefilt_core.filters`; this module
validates, converts to float64, dispatches, and converts back.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from . import _validate, memory
from .errors import InvalidCubeError
from .filters import FILTERS
from .filters._profile import profile_filter
from .geometry import (
    FACE_FRAMES,
    directions_to_face_st,
    equirect_solid_angles,
    equirect_uv_to_directions,
    face_directions,
    texel_centres,
    texel_solid_angles,
)
from .metrics import relative_l1, sample_texels
from .planner import DEFAULT_TOLERANCE, Plan, plan_blur, refine
from .progress import ProgressCallback, report, scaled
from .profiles import UNIFORM, Profile, ProfileLike, check_profile
from .reference import equirect_profile_mean
from .region import check_region, cube_region_mask, equirect_region_mask
from .resample import (
    cube_to_equirect,
    downsample_equirect,
    equirect_to_cube,
    resize_cube,
    sample_cube,
    upsample_equirect,
)

#: Texels the ``auto`` self-check evaluates with the full-resolution exact filter.
CHECK_TEXELS = 300

#: Pixels the equirect ``auto`` self-check evaluates against the source.
EQUIRECT_CHECK_PIXELS = 200

__all__ = ["METHODS", "BlurInfo", "blur_cube", "blur_equirect", "default_face_size"]

#: Names accepted by ``method=``.
METHODS: tuple[str, ...] = tuple(FILTERS) + ("auto",)

#: Keyword options each method accepts (beyond where, progress, return_info).
_OPTIONS: dict[str, tuple[str, ...]] = {
    "angular": (),
    "block": ("lower", "upper"),
    "imitation": (),
    "exact": ("subrows", "threads"),
    "auto": ("threads",),
}


@dataclasses.dataclass(frozen=True)
class BlurInfo:
    """What a blur did, returned with ``return_info=True``.

    Attributes
    ----------
    method : str
        The method that ran ("copy" when nothing needed doing).
    alpha_deg : float
        Full cone angle in degrees.
    face_size : int
        Face size N of the full-resolution cube (for an equirect: the cube the
        equirect corresponds to, width / 4 unless given).
    work_size : int
        Face size the filter actually ran at (smaller with "auto" when the
        result cannot show more detail).
    seconds : float
        Wall time of the filter.
    notes : tuple of str
        Plain-language remarks for the user (e.g. why nothing was computed).
    stats : dict
        Method-specific figures (the block method's H0/H1/H2 counts).
    plan : Plan or None
        With ``method="auto"``: the plan that produced the result.
    measured_error : float or None
        With ``method="auto"``: relative L1 error against the full-resolution
        exact filter, measured on `check_texels` random texels.
    check_texels : int
        How many texels the self-check measured.
    computed_fraction : float
        Share of the sphere's solid angle that was computed (1.0 without
        ``where``; the rest was copied from the input).
    profile : Profile
        The lens profile of the kernel (`cubefilt_core.profiles`).
    """

    method: str
    alpha_deg: float
    face_size: int
    work_size: int
    seconds: float
    notes: tuple[str, ...] = ()
    stats: dict = dataclasses.field(default_factory=dict)
    plan: Plan | None = None
    measured_error: float | None = None
    check_texels: int = 0
    computed_fraction: float = 1.0
    profile: Profile = UNIFORM


def _check_where(where: object, n: int) -> np.ndarray | None:
    """Validate `where`: a (6, n, n) bool mask, or a region (a cone (axis, half-angle in degrees) or a list of cones)."""
    if where is None:
        return None
    if isinstance(where, (tuple, list)):
        return cube_region_mask(where, n)
    if not isinstance(where, np.ndarray) or where.dtype != np.bool_:
        raise TypeError(
            f"where must be a bool ndarray of shape (6, {n}, {n}), a cone (axis, half_angle_deg), a list of cones "
            "or None; got "
            + (f"an ndarray of dtype {where.dtype}" if isinstance(where, np.ndarray) else type(where).__name__)
            + "."
        )
    if where.shape != (6, n, n):
        raise InvalidCubeError(f"where must have shape (6, {n}, {n}); got {where.shape}.")
    return where


def _coarse_mask(where: np.ndarray, size: int) -> np.ndarray:
    """Texels of a face-size-`size` cube that bilinear upsampling of `where` reads.

    Marks the coarse texels containing each masked fine texel's direction
    offset by up to two coarse texels along both face axes, so the texels a
    bilinear sample needs are all computed, across seams too (where the
    padding it reads is itself interpolated).
    """
    n = where.shape[1]
    f, j, i = np.nonzero(where)
    c = texel_centres(n)
    mask = np.zeros((6, size, size), dtype=bool)
    step = 2.0 / size
    # a bilinear sample next to a seam reads padding, itself a bilinear read one
    # texel further into the neighbour face: two coarse texels either way
    offsets = tuple(k * step for k in (-2, -1, 0, 1, 2))
    for ds in offsets:
        for dt in offsets:
            frames = FACE_FRAMES[f]
            d = frames[:, 0] + (c[i] + ds)[:, None] * frames[:, 1] + (c[j] + dt)[:, None] * frames[:, 2]
            face, s, t = directions_to_face_st(d)
            col = np.clip(np.floor((s + 1.0) * 0.5 * size), 0, size - 1).astype(np.int64)
            row = np.clip(np.floor((t + 1.0) * 0.5 * size), 0, size - 1).astype(np.int64)
            mask[face, row, col] = True
    return mask


def _next_plan(
    plan: Plan, finer: Plan | None, measured: float, tolerance: float, pixels: np.ndarray, alpha: float,
    threads: int | None, notes: list[str],
) -> Plan | None:
    """The refined plan auto tries next, or None to stop: the check passed, nothing is finer, or it would not fit.

    NaN (from a non-finite input) never passes the check. The reason to refine
    or to stop short is appended to `notes`.
    """
    if measured <= tolerance or finer is None:
        return None
    fits, note = memory.refinement_fits(pixels.shape, pixels.dtype, finer.work_size, alpha, threads)
    if not fits:
        notes.append(note)
        return None
    notes.append(f"the self-check measured {measured:.3g} at N = {plan.work_size} (tolerance {tolerance:g}); refining.")
    return finer


def _blur_auto(
    faces: np.ndarray,
    alpha: float,
    tolerance: float,
    where: np.ndarray | None,
    progress: ProgressCallback | None,
    threads: int | None,
    profile: Profile = UNIFORM,
) -> tuple[np.ndarray, Plan, float, int, list[str]]:
    """Plan, compute, check against full-resolution exact (with the profile) on a sample, refine if needed."""

    def exact(cube: np.ndarray, alpha: float, **kw: object) -> np.ndarray:
        return profile_filter(cube, alpha, profile, **kw)

    n = faces.shape[1]
    plan = plan_blur(n, alpha, tolerance, profile)
    notes: list[str] = []
    check = sample_texels(n, CHECK_TEXELS, where=where)
    reference = exact(faces, alpha, where=check, threads=threads)[check]
    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n))[check]
    done = 0.0
    while True:
        share = 1.0 - done
        sub = scaled(progress, done, done + 0.9 * share if plan.downsampled else 1.0)
        if plan.downsampled:
            work = resize_cube(faces, plan.work_size)
            work_where = None if where is None else _coarse_mask(where, plan.work_size)
            coarse = exact(work, alpha, where=work_where, threads=threads, progress=sub)
            if where is None:
                out = resize_cube(coarse, n)
            else:
                out = faces.copy()
                out[where] = sample_cube(coarse, face_directions(n)[where])
        else:
            out = exact(faces, alpha, where=where, threads=threads, progress=sub)
        measured = relative_l1(out[check], reference, omega)
        finer = _next_plan(plan, refine(plan), measured, tolerance, faces, alpha, threads, notes)
        if finer is None:
            break
        plan = finer
        done += 0.9 * share
    if not measured <= tolerance:
        notes.append(
            f"measured error {measured:.3g} exceeds the tolerance {tolerance:g} even at full resolution "
            f"(the check compares with exact at N = {n} on {int(check.sum())} texels)."
        )
    return out, plan, measured, int(check.sum()), notes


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
    where = _check_where(where, n)
    allowed = _OPTIONS[method]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise TypeError(
            f"method {method!r} takes no option(s) {', '.join(unknown)}; "
            f"allowed: {', '.join(allowed) if allowed else 'none'}."
        )
    _validate.check_choice("nonfinite", nonfinite, _validate.NONFINITE_POLICIES)
    memory.check_blur_memory(faces.shape, faces.dtype, method, alpha, threads=options.get("threads"),
                             tolerance=tolerance)
    faces, replaced = _validate.check_finite("faces", faces, nonfinite)
    notes: list[str] = [_replaced_note(replaced)] if replaced else []
    stats: dict = {}
    plan = measured = None
    checked = 0
    start = time.perf_counter()
    report(progress, 0.0)
    if method == "auto":
        plan = plan_blur(n, alpha, tolerance, prof)
    if plan is not None and plan.method == "copy":
        notes.append(plan.reason + " The input is returned unchanged.")
        out = faces.copy()
        ran = "copy"
    elif method == "auto":
        result, plan, measured, checked, auto_notes = _blur_auto(
            faces.astype(np.float64), alpha, plan.tolerance, where, progress, options.get("threads"), prof
        )
        notes += auto_notes
        out = result.astype(faces.dtype)
        ran = "exact"
    else:
        ran = method
        if ran == "block":
            options = dict(options, stats=stats)
        if prof.is_uniform:
            result = FILTERS[ran](faces.astype(np.float64), alpha, where=where, progress=progress, **options)
        else:
            result = profile_filter(faces.astype(np.float64), alpha, prof, where=where, progress=progress, **options)
        out = result.astype(faces.dtype)
    report(progress, 1.0)
    work = plan.work_size if plan is not None else n
    fraction = 1.0 if where is None else _mask_fraction(where)
    info = BlurInfo(ran, alpha, n, work, time.perf_counter() - start, tuple(notes), stats, plan, measured, checked,
                    fraction, prof)
    return (out, info) if return_info else out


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


def _mask_fraction(where: np.ndarray) -> float:
    """Share of the sphere's solid angle in a (6, n, n) texel mask."""
    omega = np.broadcast_to(texel_solid_angles(where.shape[1]), where.shape)
    return float(omega[where].sum() / (4.0 * math.pi))


def default_face_size(width: int) -> int:
    """Cube face size matching an equirect of the given width: width / 4 (>= 1).

    A face spans 90 degrees of the equator, as do width / 4 equirect pixels.
    """
    return max(1, width // 4)


def blur_equirect(
    img: np.ndarray,
    alpha_deg: float,
    method: str = "auto",
    *,
    face_size: int | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    where: object = None,
    profile: ProfileLike = "uniform",
    progress: ProgressCallback | None = None,
    return_info: bool = False,
    nonfinite: str = "error",
    **options: object,
) -> np.ndarray | tuple[np.ndarray, BlurInfo]:
    """Blur an equirect image: equirect -> cube -> `blur_cube` -> equirect.

    Parameters
    ----------
    img : (H, W, C) ndarray of float16, float32 or float64
        Blender-convention equirect (see `cubefilt_core.geometry`), W == 2 H.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180].
    method : str
        See `blur_cube`.
    face_size : int, optional
        Cube face size of the full-resolution cube; default `default_face_size(W)`.
        With "auto" the filter may run at a smaller size (`cubefilt_core.planner`).
    tolerance : float
        With "auto": the relative L1 error to meet. The check compares the
        result, at `EQUIRECT_CHECK_PIXELS` random pixels, with the continuous cap
        mean of the source equirect itself (`cubefilt_core.reference`).
    where : cone (axis, half_angle_deg) or list of cones, optional
        A region (`cubefilt_core.region`): only output pixels whose centre lies
        in it are blurred, the others are the input's, bit for bit.
    profile : str or sequence of float
        Lens profile, see `blur_cube`. With "auto" the self-check's reference
        is the continuous profile-weighted mean of the source.
    progress, return_info, **options
        See `blur_cube`.
    nonfinite : {'error', 'zero'}
        NaN and +-Inf pixels: 'error' (default) raises, giving their count
        and the first one's row, col and channel; 'zero' sets them to 0 in a
        copy (see `blur_cube`).

    Returns
    -------
    out : (H, W, C) ndarray, dtype of `img`
    info : BlurInfo
        Only with ``return_info=True``.

    Raises
    ------
    TypeError, InvalidCubeError, InsufficientMemoryError
        As for `blur_cube` (the memory estimate is for the whole pipeline,
        `cubefilt_core.memory.estimate_peak_bytes`).
    """
    img = _validate.check_equirect(img)
    alpha = _validate.check_alpha(alpha_deg)
    _validate.check_choice("method", method, METHODS)
    prof = _check_profile_method(profile, method)
    height, width = img.shape[:2]
    n = default_face_size(width) if face_size is None else _validate.check_size("face_size", face_size)
    region = None if where is None else check_region(where)
    _validate.check_choice("nonfinite", nonfinite, _validate.NONFINITE_POLICIES)
    memory.check_blur_memory(img.shape, img.dtype, method, alpha, face_size=face_size,
                             threads=options.get("threads"), tolerance=tolerance)
    img, replaced = _validate.check_finite("img", img, nonfinite)
    if replaced:
        out, info = blur_equirect(img, alpha, method, face_size=face_size, tolerance=tolerance, where=where,
                                  profile=prof, progress=progress, return_info=True, **options)
        info = dataclasses.replace(info, notes=(_replaced_note(replaced),) + info.notes)
        return (out, info) if return_info else out
    if method == "auto":
        return _blur_equirect_auto(img, alpha, n, face_size is None, tolerance, region, progress, return_info,
                                   profile=prof, **options)
    faces = equirect_to_cube(img, n, progress=scaled(progress, 0.0, 0.1))
    cube_where = None if region is None else _region_work_mask(region, n)
    blurred, info = blur_cube(
        faces, alpha, method, where=cube_where, profile=prof, progress=scaled(progress, 0.1, 0.9), return_info=True,
        **options
    )
    out = cube_to_equirect(blurred, width, height, progress=scaled(progress, 0.9, 1.0))
    if region is not None:
        out = _keep_outside(img, out, region)
    return (out, info) if return_info else out


def _region_work_mask(region: tuple, size: int) -> np.ndarray:
    """Texels of a face-size-`size` cube to compute so that sampling it anywhere in `region` reads only computed texels.

    The texels whose centre is in the region, widened by two texels
    (`_coarse_mask`): a pixel near the region's edge samples its neighbours.
    """
    return _coarse_mask(cube_region_mask(region, size), size)


def _keep_outside(img: np.ndarray, blurred: np.ndarray, region: tuple) -> np.ndarray:
    """`blurred` inside the region, `img` (bit for bit) outside it."""
    inside = equirect_region_mask(region, img.shape[1], img.shape[0])
    out = img.copy()
    out[inside] = blurred[inside]
    return out


def _equirect_to_work_cube(img: np.ndarray, size: int) -> np.ndarray:
    """Float64 cube of face size `size` from an equirect, halving the equirect first.

    The equirect is halved (`downsample_equirect`, energy-exact) while it keeps
    at least pi * size rows, about two rows per cube texel, so the footprint
    averaging of `equirect_to_cube` sees a few sub-samples per texel, not dozens.
    """
    while img.shape[0] % 2 == 0 and img.shape[0] // 2 >= math.pi * size:
        img = downsample_equirect(img)
    return equirect_to_cube(img, size).astype(np.float64)


def _cube_to_large_equirect(faces: np.ndarray, width: int, height: int) -> np.ndarray:
    """`cube_to_equirect` of a smooth cube, via an intermediate of 2-4 pixels per cube texel.

    An equirect much finer than the (blurred, coarse) cube is made at the
    smallest halving of (width, height) with at least 2 pixels per cube texel
    along the equator, then enlarged bilinearly, which is cheaper than sampling
    the cube at every output pixel.
    """
    n = faces.shape[1]
    w, h = width, height
    while h % 2 == 0 and w // 2 >= 8 * n:
        w, h = w // 2, h // 2
    small = cube_to_equirect(faces, w, h)
    return small if w == width else upsample_equirect(small, width, height)


def _blur_equirect_auto(
    img: np.ndarray,
    alpha: float,
    n: int,
    beyond: bool,
    tolerance: float,
    region: tuple | None,
    progress: ProgressCallback | None,
    return_info: bool,
    threads: int | None = None,
    profile: Profile = UNIFORM,
) -> np.ndarray | tuple[np.ndarray, BlurInfo]:
    """`blur_equirect` with method "auto": plan, blur at the working size, check against the source."""
    start = time.perf_counter()
    height, width = img.shape[:2]
    plan = plan_blur(n, alpha, tolerance, profile)
    if plan.method == "copy":
        info = BlurInfo("copy", alpha, n, n, time.perf_counter() - start, (plan.reason + " The input is returned unchanged.",), plan=plan,
                        profile=profile)
        return (img.copy(), info) if return_info else img.copy()
    # self-check: the continuous cap mean of the source itself at random pixels
    rng = np.random.default_rng(0)
    inside = None if region is None else equirect_region_mask(region, width, height)
    candidates = np.arange(height * width) if inside is None else np.flatnonzero(inside)
    count = min(EQUIRECT_CHECK_PIXELS, candidates.size)
    pick = rng.choice(candidates, size=count, replace=False)
    rows, cols = np.divmod(pick, width)
    check_dirs = equirect_uv_to_directions((cols + 0.5) / width, 1.0 - (rows + 0.5) / height)
    reference = equirect_profile_mean(img, alpha, profile, check_dirs)
    omega = equirect_solid_angles(width, height)[rows]
    notes: list[str] = []
    report(progress, 0.05)
    while True:
        work = _equirect_to_work_cube(img, plan.work_size)
        work_where = None if region is None else _region_work_mask(region, plan.work_size)
        coarse = profile_filter(work, alpha, profile, where=work_where, threads=threads,
                                progress=scaled(progress, 0.1, 0.85))
        out = _cube_to_large_equirect(coarse.astype(np.float32 if img.dtype != np.float64 else np.float64), width, height)
        out = out.astype(img.dtype, copy=False)
        if inside is not None:
            out[~inside] = img[~inside]
        measured = relative_l1(out[rows, cols], reference, omega) if count else 0.0
        finer = refine(plan)
        if finer is None and beyond and plan.work_size < 2 * n:
            # small alpha: the cube at W / 4 texels resamples the source too coarsely
            finer = dataclasses.replace(plan, work_size=2 * plan.work_size, output_size=2 * plan.work_size,
                                        reason=f"refined to N = {2 * plan.work_size}, beyond width / 4, for the tolerance.")
        finer = _next_plan(plan, finer, measured, tolerance, img, alpha, threads, notes)
        if finer is None:
            break
        plan = finer
    if not measured <= tolerance:
        notes.append(f"measured error {measured:.3g} exceeds the tolerance {tolerance:g} even at N = {plan.work_size}.")
    report(progress, 1.0)
    fraction = 1.0 if work_where is None else _mask_fraction(work_where)
    info = BlurInfo("exact", alpha, n, plan.work_size, time.perf_counter() - start, tuple(notes), {}, plan, measured,
                    count, fraction, profile)
    return (out, info) if return_info else out
