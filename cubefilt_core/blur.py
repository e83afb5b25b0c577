"""The public blur entry points: `blur_cube` and `blur_equirect`.

Each method lives in its own module under `cubefilt_core.filters`; this module
validates, dispatches, and converts back. An equirect's "exact" and "auto" run
on the equirect grid (`filters._equirect`); its cube-face methods go through a
cube.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from . import _resampling, _validate, memory
from .errors import InvalidCubeError
from .filters import FILTERS, equirect_exact_filter, equirect_exact_values, profile_filter
from .geometry import equirect_solid_angles, face_directions, texel_solid_angles
from .metrics import relative_l1, sample_texels
from .planner import DEFAULT_TOLERANCE, Plan, plan_blur, plan_equirect_blur, refine
from .profiles import UNIFORM, Profile, ProfileLike, check_profile
from .progress import ProgressCallback, report, scaled
from .region import check_region, cube_region_mask, equirect_region_mask, upsampling_support_mask
from .selfcheck import CHECK_TEXELS, EQUIRECT_CHECK_PIXELS, equirect_check_sample, weighted_relative_l1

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


@dataclasses.dataclass(frozen=True)
class BlurInfo:
    """What a blur did, returned with ``return_info=True``.

    Attributes
    ----------
    method : str
        The method that ran ("copy" when nothing needed doing).
    alpha_deg : float
        Full cone angle in degrees.
    face_size : int or None
        Face size N of the full-resolution cube (for an equirect through a
        cube: width / 4 unless given); None on the equirect grid.
    work_size : int
        Face size (on the equirect grid: image width) the filter actually ran
        at (smaller with "auto" when the result cannot show more detail).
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
        exact filter (on the equirect grid: the exact continuous cap mean of
        the source), measured on `check_texels` random texels or pixels.
    check_texels : int
        How many texels the self-check measured.
    computed_fraction : float
        Share of the sphere's solid angle that was computed (1.0 without
        ``where``; the rest was copied from the input).
    profile : Profile
        The lens profile of the kernel (`cubefilt_core.profiles`).
    grid : str
        Where the filter ran: "cube" (its faces) or "equirect" (the equirect
        grid itself, `blur_equirect` with "exact" or "auto"; `face_size` is
        then None and `work_size` the working image's width).
    """

    method: str
    alpha_deg: float
    face_size: int | None
    work_size: int
    seconds: float
    notes: tuple[str, ...] = ()
    stats: dict = dataclasses.field(default_factory=dict)
    plan: Plan | None = None
    measured_error: float | None = None
    check_texels: int = 0
    computed_fraction: float = 1.0
    profile: Profile = UNIFORM
    grid: str = "cube"

    def to_dict(self) -> dict:
        """The info as plain JSON-able data (for a blur run in another process); inverse of `from_dict`."""
        data = dataclasses.asdict(self)
        data["notes"] = list(self.notes)
        data["stats"] = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in self.stats.items()}
        data["profile"] = {"name": self.profile.name, "weights": list(self.profile.weights)}
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "BlurInfo":
        """Inverse of `to_dict`."""
        data = dict(data)
        data["notes"] = tuple(data["notes"])
        data["plan"] = None if data["plan"] is None else Plan(**data["plan"])
        profile = data["profile"]
        data["profile"] = Profile(profile["name"], tuple(profile["weights"]))
        return cls(**data)


def _check_where(where: object, n: int) -> np.ndarray | None:
    """Validate `where`: a (6, n, n) bool mask, or a region (a cone (axis, half-angle in degrees) or a list of
    cones)."""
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


def _next_plan(
    plan: Plan, finer: Plan | None, measured: float, tolerance: float, pixels: np.ndarray, alpha: float,
    threads: int | None, notes: list[str], size: str | None = None,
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
    size = f"N = {plan.work_size}" if size is None else size
    notes.append(f"the self-check measured {measured:.3g} at {size} (tolerance {tolerance:g}); refining.")
    return finer


def _blur_auto(
    faces: np.ndarray,
    alpha: float,
    plan: Plan,
    where: np.ndarray | None,
    progress: ProgressCallback | None,
    threads: int | None,
    profile: Profile = UNIFORM,
) -> tuple[np.ndarray, Plan, float, int, list[str]]:
    """Compute `plan` (float64 `faces`), check against full-resolution exact (with the profile) on a sample,
    refine if needed."""

    def exact(cube: np.ndarray, alpha: float, **kw: object) -> np.ndarray:
        return profile_filter(cube, alpha, profile, **kw)

    n = faces.shape[1]
    tolerance = plan.tolerance
    notes: list[str] = []
    check = sample_texels(n, CHECK_TEXELS, where=where)
    reference = exact(faces, alpha, where=check, threads=threads)[check]
    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n))[check]
    done = 0.0
    while True:
        share = 1.0 - done
        sub = scaled(progress, done, done + 0.9 * share if plan.downsampled else 1.0)
        if plan.downsampled:
            work = _resampling.resize_cube(faces, plan.work_size)
            work_where = None if where is None else upsampling_support_mask(where, plan.work_size)
            coarse = exact(work, alpha, where=work_where, threads=threads, progress=sub)
            if where is None:
                out = _resampling.resize_cube(coarse, n)
            else:
                out = faces.copy()
                out[where] = _resampling.sample_cube(coarse, face_directions(n)[where])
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
    stats: dict = {}
    measured = None
    checked = 0
    start = time.perf_counter()
    report(progress, 0.0)
    if plan is not None and plan.method == "copy":
        notes.append(plan.reason + " The input is returned unchanged.")
        out = faces.copy()
        ran = "copy"
    elif plan is not None:
        result, plan, measured, checked, auto_notes = _blur_auto(
            faces.astype(np.float64), alpha, plan, where, progress, options.get("threads"), profile
        )
        notes += auto_notes
        out = result.astype(faces.dtype)
        ran = "exact"
    else:
        ran = method
        if ran == "block":
            options = dict(options, stats=stats)
        if profile.is_uniform:
            result = FILTERS[ran](faces.astype(np.float64), alpha, where=where, progress=progress, **options)
        else:
            result = profile_filter(faces.astype(np.float64), alpha, profile, where=where, progress=progress,
                                    **options)
        out = result.astype(faces.dtype)
    report(progress, 1.0)
    work = plan.work_size if plan is not None else n
    fraction = 1.0 if where is None else _mask_fraction(where)
    info = BlurInfo(ran, alpha, n, work, time.perf_counter() - start, tuple(notes), stats, plan, measured, checked,
                    fraction, profile)
    return out, info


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
            out = _keep_outside(img, out, region)
    if region is not None and outside == "coarse":
        work = _blur_outside(img, out, alpha, region, threads, prof)
        notes.append(f"outside the region: blurred at {work} x {work // 2} (a cheap preview of the rest of the sky).")
    if notes:
        info = dataclasses.replace(info, notes=tuple(notes) + info.notes)
    return (out, info) if return_info else out


#: Values of ``outside=``.
OUTSIDE_POLICIES: tuple[str, ...] = ("source", "coarse")

#: The tolerance the planner sizes ``outside="coarse"`` for (a preview of the sky beyond the region).
OUTSIDE_TOLERANCE = 0.05


def _blur_outside(img: np.ndarray, out: np.ndarray, alpha: float, region: tuple, threads: int | None,
                  profile: Profile) -> int:
    """Fill `out` outside the region with exact at a low resolution, enlarged; returns its width.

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
    np.copyto(out, enlarged, where=~equirect_region_mask(region, width, height)[:, :, None])
    return work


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


def _equirect_mask_fraction(mask: np.ndarray) -> float:
    """Share of the sphere's solid angle in a (H, W) pixel mask of an equirect."""
    height, width = mask.shape
    return float(equirect_solid_angles(width, height) @ mask.sum(axis=1) / (4.0 * math.pi))


def _blur_equirect_exact(
    img: np.ndarray, alpha: float, region: tuple | None, progress: ProgressCallback | None, threads: int | None,
    profile: Profile,
) -> tuple[np.ndarray, BlurInfo]:
    """`blur_equirect` with method "exact": the equirect engine at full resolution."""
    start = time.perf_counter()
    height, width = img.shape[:2]
    mask = None if region is None else equirect_region_mask(region, width, height)
    out = equirect_exact_filter(img, alpha, profile=profile, threads=threads, where=mask, progress=progress)
    fraction = 1.0 if mask is None else _equirect_mask_fraction(mask)
    info = BlurInfo("exact", alpha, None, width, time.perf_counter() - start, computed_fraction=fraction,
                    profile=profile, grid="equirect")
    return out, info


def _work_region_mask(region: tuple, width: int, height: int) -> np.ndarray:
    """Pixels of a `width` x `height` working equirect that enlarging it reads for the region.

    The region's cones widened by three working pixels of latitude: a
    bilinear sample reads the four pixel centres around it, all within
    1.5 pixels' height (and nearer in longitude) of it.
    """
    widen = math.degrees(3.0 * math.pi / height)
    return equirect_region_mask(tuple((axis, min(180.0, half + widen)) for axis, half in region), width, height)


def _blur_equirect_auto(
    img: np.ndarray,
    alpha: float,
    plan: Plan,
    region: tuple | None,
    progress: ProgressCallback | None,
    threads: int | None,
    profile: Profile,
) -> tuple[np.ndarray, BlurInfo]:
    """`blur_equirect` with method "auto" and its `plan`: blur a halved image, enlarge, check against the source,
    refine."""
    start = time.perf_counter()
    height, width = img.shape[:2]
    tolerance = plan.tolerance
    if plan.method == "copy":
        info = BlurInfo("copy", alpha, None, width, time.perf_counter() - start,
                        (plan.reason + " The input is returned unchanged.",), plan=plan, profile=profile,
                        grid="equirect")
        return img.copy(), info
    report(progress, 0.0)
    inside = None if region is None else equirect_region_mask(region, width, height)
    halved = {width: img}  # the image halved, by width: exact 2 x 2 solid-angle means
    notes: list[str] = []
    done = 0.0
    checked = 0
    while True:
        report(progress, done)
        w = width
        while w > plan.work_size:
            halved.setdefault(w // 2, _resampling.downsample_equirect(halved[w]))
            w //= 2
        work = halved[plan.work_size]
        share = 0.85 * (1.0 - done)
        sub = scaled(progress, done, done + share)
        if plan.work_size == width:
            # the exact filter of the source itself: nothing to check against
            out = equirect_exact_filter(img, alpha, profile=profile, threads=threads, where=inside, progress=sub)
            measured = 0.0
            break
        h = work.shape[0]
        work_where = None if region is None else _work_region_mask(region, plan.work_size, h)
        coarse = equirect_exact_filter(work, alpha, profile=profile, threads=threads, where=work_where, progress=sub)
        sample = equirect_check_sample(coarse, width, height, EQUIRECT_CHECK_PIXELS, inside)
        reference = equirect_exact_values(img, alpha, sample.rows, sample.cols, profile=profile)
        out = _resampling.upsample_equirect(coarse, width, height, threads=threads)
        if inside is not None:
            np.copyto(out, img, where=~inside[:, :, None])
        measured = weighted_relative_l1(out[sample.rows, sample.cols], reference, sample.weights)
        checked = int(sample.rows.size)
        work_size = 2 * plan.work_size
        finer = dataclasses.replace(plan, work_size=work_size, reason=(
            f"refined to {work_size} x {work_size // 2} after the self-check missed the tolerance."))
        finer = _next_plan(plan, finer, measured, tolerance, img, alpha, threads, notes,
                           size=f"{plan.work_size} x {plan.work_size // 2}")
        if finer is None:
            break
        plan = finer
        done += share
    if not measured <= tolerance:
        notes.append(f"measured error {measured:.3g} exceeds the tolerance {tolerance:g} even at "
                     f"{plan.work_size} x {plan.work_size // 2}.")
    report(progress, 1.0)
    fraction = 1.0 if inside is None else _equirect_mask_fraction(inside)
    info = BlurInfo("exact", alpha, None, plan.work_size, time.perf_counter() - start, tuple(notes), {}, plan,
                    measured, checked, fraction, profile, grid="equirect")
    return out, info


def _region_work_mask(region: tuple, size: int) -> np.ndarray:
    """Texels of a face-size-`size` cube to compute so that sampling it anywhere in `region` reads only computed texels.

    The texels whose centre is in the region, widened by two texels
    (`upsampling_support_mask`): a pixel near the region's edge samples its neighbours.
    """
    return upsampling_support_mask(cube_region_mask(region, size), size)


def _keep_outside(img: np.ndarray, blurred: np.ndarray, region: tuple) -> np.ndarray:
    """`blurred` inside the region, `img` (bit for bit) outside it."""
    inside = equirect_region_mask(region, img.shape[1], img.shape[0])
    out = img.copy()
    out[inside] = blurred[inside]
    return out
