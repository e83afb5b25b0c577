"""The planner behind ``method="auto"``: the cheapest plan expected to meet a tolerance.

It decides, from the face size, the cone angle and the tolerance alone (it
never touches pixels), at what face size the blur is computed and with which
method. A blur by a cone of half-angle theta cannot show detail much finer than
theta, so it is computed at the smallest face size (the input halved k times)
that keeps at least `texels_per_radius` texels across the cap radius at a face
centre, ``r = (M / 2) tan(theta)``, with the "exact" filter, and then upsampled
bilinearly. The texel count needed for a tolerance was measured (see
`texels_per_radius`); the blur then checks itself against the full-resolution
exact filter on a sample of texels and asks the planner to `refine` when the
check fails.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

from . import _validate
from .geometry import smallest_texel_angle
from .profiles import Profile, ProfileLike, check_profile

__all__ = [
    "DEFAULT_TOLERANCE",
    "Plan",
    "effective_tan",
    "pixels_per_radius",
    "plan_blur",
    "plan_equirect_blur",
    "refine",
    "texels_per_radius",
]

#: Default accuracy target of ``method="auto"``: relative L1 error 0.5 %.
DEFAULT_TOLERANCE = 0.005

#: Smallest working face size the planner uses (below it the resampling
#: overhead is not worth saving).
MIN_WORK_SIZE = 16

#: Smallest working equirect height (rows) the planner uses.
MIN_WORK_HEIGHT = 16


@dataclasses.dataclass(frozen=True)
class Plan:
    """How a blur will be computed.

    Attributes
    ----------
    method : str
        "copy" (alpha below a texel: nothing to do) or a filter name.
    work_size : int
        Face size the filter runs at (input resampled to it); for an equirect
        (`plan_equirect_blur`), the working image's width.
    output_size : int
        Face size (equirect: width) of the result, the input's.
    tolerance : float
        Relative L1 error the plan is meant to meet.
    reason : str
        One sentence saying why.
    grid : str
        "cube" (sizes are face sizes) or "equirect" (sizes are widths).
    """

    method: str
    work_size: int
    output_size: int
    tolerance: float
    reason: str
    grid: str = "cube"

    @property
    def downsampled(self) -> bool:
        """True when the filter runs below the output resolution."""
        return self.work_size < self.output_size

    def size_text(self, size: int) -> str:
        """A working size as the notes say it: "N = 64" (a cube), "512 x 256" (an equirect)."""
        return f"N = {size}" if self.grid == "cube" else f"{size} x {size // 2}"


def texels_per_radius(tolerance: float) -> float:
    """Texels across the cap radius the working resolution needs for `tolerance`.

    Measured (relative L1 of exact at face size M, upsampled bilinearly to
    256, against exact at 256; studio HDRIs, r = (M / 2) tan(alpha / 2)):

        r (texels)    2.8     5.6     11.3    23.3
        courtyard     0.020   0.0055  0.0014  0.0007
        forest        0.027   0.0095  0.0027  0.0013
        city          0.041   0.018   0.0063  0.0034
        interior      0.075   0.034   0.012   0.0059

    The error falls like r^-1.3 to r^-1.5 and depends on the sky: about 12
    texels meet 0.5 % for half the measured skies; the self-check refines for
    the rest.
    """
    return 12.0 * (DEFAULT_TOLERANCE / tolerance) ** (1.0 / ERROR_EXPONENT)


#: The measured error law of `texels_per_radius`: error ~ r ** -ERROR_EXPONENT.
ERROR_EXPONENT = 1.3


def effective_tan(alpha_deg: float, profile: ProfileLike = "uniform") -> float:
    """tan of the half-angle of the uniform disk as hard to resolve as `profile` at `alpha_deg`.

    A profile is ``sum_j c_j S_j / sum_j c_j Omega_j`` over its nested disks
    (`cubefilt_core.profiles`; c_j = u_j - u_{j+1} from `Profile.disks`,
    Omega_j = 2 pi (1 - cos theta_j)). If disk j's mean has the relative error
    e(r_j) ~ r_j ** -ERROR_EXPONENT of `texels_per_radius` (r_j = (M / 2)
    tan theta_j texels), the triangle inequality bounds the profile's by
    ``sum_j a_j e(r_j)`` with ``a_j = |c_j| Omega_j / sum_i c_i Omega_i``; that
    equals e at ``tan_eff = (sum_j a_j tan(theta_j) ** -p) ** (-1 / p)``, p =
    ERROR_EXPONENT. The innermost disks count by their weight: a profile
    lit only in its inner ring is planned as the small disk it is.

    Parameters
    ----------
    alpha_deg : float
        Full cone angle in degrees, in (0, 180] (179 is used for 180, as in `plan_blur`).
    profile : str, Profile or sequence of float
        See `cubefilt_core.profiles.check_profile`.

    Returns
    -------
    float
        tan(theta_eff); tan(alpha / 2) for the uniform profile.
    """
    prof = check_profile(profile)
    alpha = min(float(alpha_deg), 179.0)
    if prof.is_uniform:
        return math.tan(math.radians(alpha) / 2.0)
    alphas, band = prof.disks(alpha)
    theta = [math.radians(a) / 2.0 for a in alphas]
    coef = [band[j] - (band[j + 1] if j + 1 < len(band) else 0.0) for j in range(len(band))]
    omega = [2.0 * math.pi * (1.0 - math.cos(t)) for t in theta]
    total = sum(c * o for c, o in zip(coef, omega))
    p = ERROR_EXPONENT
    mix = sum(abs(c) * o / total * math.tan(t) ** -p for c, o, t in zip(coef, omega, theta))
    return mix ** (-1.0 / p)


def _check_tolerance(tolerance: object) -> float:
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)):
        raise TypeError(f"tolerance must be a number in (0, 1); got {type(tolerance).__name__}.")
    value = float(tolerance)
    if not 0.0 < value < 1.0:
        raise _validate.InvalidCubeError(f"tolerance must be in (0, 1) (relative L1 error); got {tolerance}.")
    return value


def plan_blur(face_size: int, alpha_deg: float, tolerance: float = DEFAULT_TOLERANCE,
              profile: ProfileLike = "uniform") -> Plan:
    """The cheapest plan expected to blur a face-size-N cube by alpha within tolerance.

    Parameters
    ----------
    face_size : int
        Face size N of the input (and output).
    alpha_deg : float
        Full cone angle in degrees, in (0, 180].
    tolerance : float
        Target relative L1 error (solid-angle weighted), in (0, 1).
    profile : str, Profile or sequence of float
        Lens profile (`cubefilt_core.profiles`); the working size keeps
        `texels_per_radius` texels across its effective radius (`effective_tan`).

    Returns
    -------
    Plan
    """
    n = _validate.check_size("face_size", face_size)
    alpha = _validate.check_alpha(alpha_deg)
    tol = _check_tolerance(tolerance)
    prof = check_profile(profile)
    texel_deg = math.degrees(smallest_texel_angle(n))
    if alpha <= texel_deg:
        return Plan("copy", n, n, tol,
                    f"alpha = {alpha:g} deg is within the smallest texel ({texel_deg:.3g} deg at N = {n}): "
                    "every cap lies inside its own texel, so the blur is the input.")
    tan_r = effective_tan(alpha, prof)
    need = texels_per_radius(tol)
    # a face of size m keeps m / 2 tan(r) texels across the radius at its centre
    work = _halved_while(n, lambda m: m >= MIN_WORK_SIZE and m / 2.0 * tan_r >= need)
    return _exact_plan(work, n, tol, prof, work / 2 * tan_r, lambda m: f"face size {m}", "cube")


def pixels_per_radius(tolerance: float) -> float:
    """Pixels of latitude across the cap radius an equirect working resolution needs for `tolerance`.

    Measured for the equirect exact engine: relative L1 of exact on the
    equirect halved k times and enlarged bilinearly, against exact at full
    resolution, whole images, the eight studio HDRIs at alpha 8, 15, 30, 60
    (``docs/equirect_measure.py auto``; docs/equirect.md), by the cap radius
    r = theta / (pi / h) in working pixels:

        r (pixels)   2.8     5.3     10.7    21.3    42.7
        median       0.068   0.036   0.014   0.0067  0.0026
        worst        0.20    0.11    0.042   0.015   0.0064

    The error falls like r^-1.3; the median meets 0.5 % at about 26 pixels,
    the skies with a small bright sun need about twice that, and the
    self-check (`cubefilt_core.auto`) refines for those.
    """
    return EQUIRECT_PIXELS_PER_RADIUS * (DEFAULT_TOLERANCE / tolerance) ** (1.0 / EQUIRECT_ERROR_EXPONENT)


#: `pixels_per_radius` at `DEFAULT_TOLERANCE`, and its error law r ** -EQUIRECT_ERROR_EXPONENT.
EQUIRECT_PIXELS_PER_RADIUS = 26.0
EQUIRECT_ERROR_EXPONENT = 1.3


def plan_equirect_blur(width: int, alpha_deg: float, tolerance: float = DEFAULT_TOLERANCE,
                       profile: ProfileLike = "uniform") -> Plan:
    """The cheapest plan expected to blur a `width` x `width / 2` equirect by alpha within tolerance.

    The equirect exact engine (`cubefilt_core.filters._equirect`) runs on the
    image halved k times (exact 2 x 2 solid-angle means), the smallest that
    keeps `pixels_per_radius` rows across the (effective, `effective_tan`) cap
    radius, and is enlarged bilinearly. ``work_size`` and ``output_size`` are widths.

    Parameters
    ----------
    width : int
        Width W of the input (height W / 2).
    alpha_deg : float
        Full cone angle in degrees, in (0, 180].
    tolerance : float
        Target relative L1 error (solid-angle weighted), in (0, 1).
    profile : str, Profile or sequence of float
        Lens profile (`cubefilt_core.profiles`).

    Returns
    -------
    Plan
        Method "copy" when alpha is at most one pixel at the equator
        (360 / W degrees): nothing to blur.
    """
    w = _validate.check_size("width", width)
    alpha = _validate.check_alpha(alpha_deg)
    tol = _check_tolerance(tolerance)
    prof = check_profile(profile)
    pixel_deg = 360.0 / w
    if alpha <= pixel_deg:
        return Plan("copy", w, w, tol, f"alpha = {alpha:g} deg is at most one pixel of this {w}-pixel-wide image "
                    f"({pixel_deg:.3g} deg): nothing to blur.", "equirect")
    theta = math.atan(effective_tan(alpha, prof))
    need = pixels_per_radius(tol)
    # an equirect m wide keeps theta / (pi / (m / 2)) rows across the radius
    work = _halved_while(
        w, lambda m: m % 2 == 0 and m // 2 >= MIN_WORK_HEIGHT and theta / (math.pi / (m // 2)) >= need
    )
    return _exact_plan(work, w, tol, prof, theta / (math.pi / (work // 2)), lambda m: f"size {m} x {m // 2}",
                       "equirect")


def _exact_plan(work: int, full: int, tol: float, prof: Profile, span: float, size: Callable[[int], str],
                grid: str) -> Plan:
    """The plan "exact" at `work` for an output of `full`, with its reason; `span` is the radius in working texels."""
    if work < full:
        radius = "the cap radius" if prof.is_uniform else f"the {prof} profile's effective radius"
        reason = (f"{radius} spans {span:.1f} texels at {size(work)}, enough for a relative L1 of {tol:g}; "
                  f"computed there and upsampled to {size(full)}.")
    else:
        reason = f"computed at the full {size(full)}."
    return Plan("exact", work, full, tol, reason, grid)


def _halved_while(size: int, enough: Callable[[int], bool]) -> int:
    """`size` halved as long as it is even and `enough` holds for the half (sizes are face sizes or widths)."""
    while size % 2 == 0 and enough(size // 2):
        size //= 2
    return size


def refine(plan: Plan) -> Plan | None:
    """The next finer plan (working size doubled), on either grid, or None at full resolution."""
    if plan.method == "copy" or plan.work_size >= plan.output_size:
        return None
    work = min(plan.output_size, plan.work_size * 2)
    reason = f"refined to {plan.size_text(work)} after the self-check missed the tolerance."
    return dataclasses.replace(plan, work_size=work, reason=reason)
