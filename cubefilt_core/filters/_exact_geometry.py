"""Where a spherical cap meets a cube face: the exact engine's geometry.

Notation, for one output direction t (the cap's centre, a unit vector) and one
face with frame (n, a, b) (`cubefilt_core.geometry.FACE_FRAMES`): the face
plane is ``P = n + s a + v b``; the engine scans the face along *lines* (rows,
or columns with a and b swapped), s runs along a line and v across the lines.
``t_normal, t_along, t_across`` are ``t.n, t.a, t.b``. theta = alpha / 2 is
the cap's half-angle (radians; alpha, the full opening angle, in degrees).
Texel coordinates are ``x = (s + 1) N / 2`` along a line and ``y = (v + 1) N / 2``
across the lines (texels, 0 .. N on the face).

The cap ``t.w >= cos(theta)`` meets the face plane in ``t.P >= cos(theta) |P|``,
``t.P > 0``. On the line at v, with ``k = t.n + v t.b``, that is the quadratic
``A s^2 + 2 B s + C >= 0``, ``A = (t.a)^2 - cos^2``, ``B = k t.a``,
``C = k^2 - cos^2 (1 + v^2)``, ``B^2 - A C = cos^2 (k^2 + A (1 + v^2))``
(`line_interval`; the interval's shape is an `IntervalShape`). alpha = 180 is
the half-space ``k + s t.a >= 0``. `axis_extent` gives the exact range of v
over which lines meet the cap, so only the faces and lines it reaches are
visited; `face_footprints` scans each (texel, face) footprint along rows or
along columns, whichever crosses fewer lines (-23 % lines at alpha = 24).
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numpy as np

from ..geometry import FACE_FRAMES

__all__ = [
    "CapAngle",
    "cap_angle",
    "axis_extent",
    "IntervalShape",
    "interval_shapes",
    "line_interval",
    "FaceScan",
    "face_footprints",
    "Footprints",
    "TangentEnd",
    "LineRange",
    "line_range",
    "tangent_sweep",
]

#: The face frames as the columns of one matrix: ``d @ _FRAMES_T`` is
#: (d.n, d.a, d.b) for the six faces in turn, shape (3, 18).
_FRAMES_T = np.ascontiguousarray(FACE_FRAMES.reshape(18, 3).T)


class CapAngle(NamedTuple):
    """The cap's size, from its half-angle theta: all the engine's state that depends on alpha."""

    cos2: float  #: cos^2(theta); 0 for the hemisphere
    sin2: float  #: sin^2(theta); 1 for the hemisphere
    sin_half: float  #: sin(theta); 1 for the hemisphere
    hemisphere: bool  #: alpha >= 180: the half-space t.w >= 0


def cap_angle(alpha_deg: float) -> CapAngle:
    """The `CapAngle` of a cap of full opening angle `alpha_deg` (degrees, in (0, 180])."""
    if alpha_deg >= 180.0:
        return CapAngle(cos2=0.0, sin2=1.0, sin_half=1.0, hemisphere=True)
    theta = math.radians(alpha_deg) / 2.0
    return CapAngle(cos2=math.cos(theta) ** 2, sin2=math.sin(theta) ** 2, sin_half=math.sin(theta), hemisphere=False)


# --------------------------------------------------------------------------
# the range of lines a cap reaches
# --------------------------------------------------------------------------


def axis_extent(t_normal: np.ndarray, t_axis: np.ndarray, sin2: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact range of one face coordinate x over the cap's section of a face plane.

    The plane through the origin that contains the face line ``coord = x``
    (x along the face axis e, the other axis free) has normal ``e - x n``
    (``|.|^2 = 1 + x^2``); it meets the double cone iff
    ``(t.e - x t.n)^2 <= sin^2(theta) (1 + x^2)``, i.e.
    ``(t_normal^2 - sin2) x^2 - 2 t_axis t_normal x + t_axis^2 - sin2 <= 0``,
    solved with the stable quadratic formula (Numerical Recipes, 3rd ed.,
    section 5.6). Ellipse (``t_normal^2 > sin2``, the cap wholly in front of
    the plane): the interval between the roots. Parabola / hyperbola
    (``t_normal^2 <= sin2``): the solutions are two rays, one per nappe, or all
    x; the cap's own branch is unbounded in the direction of the in-plane
    projection of the centre, so it is the ray on the side of sign(t_axis)
    (all x when t_axis == 0 or the discriminant is negative). Only valid for
    faces with ``t_normal > -sin(theta)`` (the cap reaches the face's
    half-space).

    Parameters
    ----------
    t_normal, t_axis : (M,) ndarray of float64
        t.n and t.e for each (cap, face).
    sin2 : float or (M,) ndarray
        sin^2 of the cap's half-angle.

    Returns
    -------
    lo, hi : (M,) ndarray of float64
        Unclipped face coordinates; +-inf for unbounded ends.
    """
    lead = t_normal * t_normal - sin2
    half_linear = -t_axis * t_normal
    constant = t_axis * t_axis - sin2
    disc = sin2 * (t_normal * t_normal + t_axis * t_axis - sin2)
    root_disc = np.sqrt(np.maximum(disc, 0.0))
    q = -(half_linear + np.copysign(root_disc, half_linear))
    with np.errstate(divide="ignore", invalid="ignore"):
        r_near = constant / q
        # lead == 0 (parabola) is the limit lead -> 0- of the hyperbola branch.
        r_far = np.where(lead != 0.0, q / np.where(lead != 0.0, lead, 1.0), -np.copysign(np.inf, q))
    lo = np.fmin(r_near, r_far)
    hi = np.fmax(r_near, r_far)
    ellipse = lead > 0.0
    whole = ~ellipse & ((disc < 0.0) | (t_axis == 0.0))
    positive = t_axis > 0.0
    x_lo = np.where(ellipse, lo, np.where(positive, hi, -np.inf))
    x_hi = np.where(ellipse, hi, np.where(positive, np.inf, lo))
    x_lo[whole] = -np.inf
    x_hi[whole] = np.inf
    return x_lo, x_hi


class FaceScan(NamedTuple):
    """The (texel, face) footprints of a tile scanned in one orientation.

    ``orientation`` 0: along rows (lines of constant t, coordinate s); 1: along
    columns (the face transposed, a and b swapped). The arrays have one entry
    per footprint.
    """

    orientation: int
    groups: np.ndarray  #: (G,) int64: 6 * (index in the tile) + face
    t_normal: np.ndarray  #: (G,) t.n
    t_along: np.ndarray  #: (G,) the centre's component along the lines
    t_across: np.ndarray  #: (G,) the centre's component across the lines
    across_lo: np.ndarray  #: (G,) exact range of the across coordinate, unclipped (`axis_extent`)
    across_hi: np.ndarray


def face_footprints(dirs: np.ndarray, angle: CapAngle) -> list[FaceScan]:
    """The faces each cap reaches, and for each the cheaper scan orientation.

    Parameters
    ----------
    dirs : (K, 3) ndarray of float64
        Unit output directions (cap centres).
    angle : CapAngle

    Returns
    -------
    The rows' `FaceScan` then the columns', each only if it has footprints.
    """
    count = dirs.shape[0]
    proj = (dirs @ _FRAMES_T).reshape(count * 6, 3)
    t_n = proj[:, 0]
    t_a = proj[:, 1]
    t_b = proj[:, 2]
    front = t_n > -angle.sin_half
    v_lo, v_hi = axis_extent(t_n, t_b, angle.sin2)
    s_lo, s_hi = axis_extent(t_n, t_a, angle.sin2)
    keep = front & (np.minimum(v_hi, 1.0) > np.maximum(v_lo, -1.0))
    keep &= np.minimum(s_hi, 1.0) > np.maximum(s_lo, -1.0)
    g = np.flatnonzero(keep)
    # The footprint is stretched towards the face's edges: scan it across
    # whichever coordinate spans less.
    v_span = np.minimum(v_hi[g], 1.0) - np.maximum(v_lo[g], -1.0)
    s_span = np.minimum(s_hi[g], 1.0) - np.maximum(s_lo[g], -1.0)
    cols = s_span < v_span
    scans = []
    rows_g = g[~cols]
    if rows_g.size:
        scans.append(FaceScan(0, rows_g, t_n[rows_g], t_a[rows_g], t_b[rows_g], v_lo[rows_g], v_hi[rows_g]))
    cols_g = g[cols]
    if cols_g.size:
        scans.append(FaceScan(1, cols_g, t_n[cols_g], t_b[cols_g], t_a[cols_g], s_lo[cols_g], s_hi[cols_g]))
    return scans


class Footprints(NamedTuple):
    """Per footprint of one shape, or per line sample (its footprint's values)."""

    t_normal: np.ndarray  #: t.n
    t_along: np.ndarray  #: t.a, the cap centre's component along the lines
    t_across: np.ndarray  #: t.b, across them
    leading: np.ndarray  #: A = (t.a)^2 - cos^2(theta)
    line_start: np.ndarray  #: int64 flat table index of the footprint's first line (per sample: of its line)

    def take(self, idx: np.ndarray) -> Footprints:
        """``np.take`` of every field (new arrays)."""
        return Footprints(*[np.take(field, idx) for field in self])

    def repeat(self, counts: np.ndarray) -> Footprints:
        """``np.repeat`` of every field (new arrays)."""
        return Footprints(*[np.repeat(field, counts) for field in self])

    def copy(self) -> Footprints:
        """A copy for `line_interval`, which overwrites t_along and t_across: those
        two copied, the others shared."""
        return self._replace(t_along=self.t_along.copy(), t_across=self.t_across.copy())


# --------------------------------------------------------------------------
# the cap's interval on one line
# --------------------------------------------------------------------------


class IntervalShape(enum.IntEnum):
    """The shape of the solution set of ``A s^2 + 2 B s + C >= 0`` on the lines of a footprint.

    For alpha = 180 (the half-space ``k + s t.a >= 0``) the first two are the
    rays ``t.a > 0`` and ``t.a < 0`` and `BOUNDED` is ``t.a == 0``: the whole
    line where k > 0, none elsewhere.
    """

    RAY_PLUS = 0  #: A > 0, t.a > 0: a ray towards +s, [root, +inf)
    RAY_MINUS = 1  #: A > 0, t.a < 0: a ray towards -s, (-inf, root]
    BOUNDED = 2  #: A < 0: the interval between the roots (empty where the line misses the cone or k <= 0)
    PARABOLA_PLUS = 3  #: A == 0 (a cone edge parallel to the lines), t.a > 0: RAY_PLUS where k > 0
    PARABOLA_MINUS = 4  #: A == 0, t.a < 0: RAY_MINUS where k > 0

    @property
    def lower_end_moves(self) -> bool:
        """Whether the interval's lower end x0 is a root (not the face's edge)."""
        return self not in (IntervalShape.RAY_MINUS, IntervalShape.PARABOLA_MINUS)

    @property
    def upper_end_moves(self) -> bool:
        """Whether the interval's upper end x1 is a root (not the face's edge)."""
        return self not in (IntervalShape.RAY_PLUS, IntervalShape.PARABOLA_PLUS)

    @property
    def moving_ends(self) -> tuple[int, ...]:
        """The ends that are roots: 0 for x0, 1 for x1, in that order."""
        return (0, 1) if self == IntervalShape.BOUNDED else ((0,) if self.lower_end_moves else (1,))


def interval_shapes(t_along: np.ndarray, leading: np.ndarray,
                    hemisphere: bool) -> list[tuple[IntervalShape, np.ndarray]]:
    """Each footprint's `IntervalShape`, as (shape, (G,) bool mask) pairs in shape order.

    `leading` is A = (t.a)^2 - cos^2(theta) per footprint.
    """
    if hemisphere:
        masks = (t_along > 0.0, t_along < 0.0, t_along == 0.0)
    else:
        masks = (
            (leading > 0.0) & (t_along > 0.0),
            (leading > 0.0) & (t_along < 0.0),
            leading < 0.0,
            (leading == 0.0) & (t_along > 0.0),
            (leading == 0.0) & (t_along < 0.0),
        )
    return [(IntervalShape(i), mask) for i, mask in enumerate(masks)]


def line_interval(
    shape: IntervalShape,
    v: np.ndarray,
    footprints: Footprints,
    *,
    n: int,
    angle: CapAngle,
    clip: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Texel coordinates x0 <= x1 of the cap's interval on the lines at v.

    Roots by the stable quadratic formula (Numerical Recipes, 3rd ed., section
    5.6): ``q = -(B + sign(B) sqrt(B^2 - A C))``, roots ``C / q`` and ``q / A``.

    Parameters
    ----------
    shape : IntervalShape
        Of all the lines given.
    v : (M,) ndarray of float64
        Across coordinate of each line sample (face units, -1 .. 1).
    footprints : Footprints
        Of each sample ((M,) arrays; ``line_start`` is not used).
    n : int
        Face size.
    angle : CapAngle
    clip : bool
        Clip to the face, [0, n]; with False to [-2 n, 3 n] (the unclipped
        ends, for the chord rule; an end at infinity is n or 0).

    Returns
    -------
    x0, x1 : (M,) ndarray of float64, texels. The arrays v,
    ``footprints.t_along`` and ``footprints.t_across`` are overwritten.
    """
    t_normal, t_along, t_across, leading, _ = footprints
    n = float(n)
    half = 0.5 * n
    lo_lim, hi_lim = (0.0, n) if clip else (-2.0 * n, 3.0 * n)
    k = t_across
    k *= v
    k += t_normal
    if angle.hemisphere:
        # Half-space t.P >= 0: k + s t.a >= 0.
        if shape == IntervalShape.BOUNDED:
            x1 = np.greater(k, 0.0).astype(np.float64)
            x1 *= n
            return np.zeros(k.shape), x1
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.divide(k, t_along, out=t_along)
        np.negative(r, out=r)
        r += 1.0
        r *= half
        x = np.fmin(np.fmax(r, lo_lim, out=r), hi_lim, out=r)
        if shape == IntervalShape.RAY_PLUS:
            return x, np.full(k.shape, n)
        return np.zeros(k.shape), x
    cos2 = angle.cos2
    u = np.multiply(v, v, out=v)
    u += 1.0
    k_squared = k * k
    c_coef = np.multiply(u, cos2)
    np.subtract(k_squared, c_coef, out=c_coef)  # C = k^2 - c^2 (1 + v^2)
    u *= leading
    u += k_squared
    u *= cos2  # B^2 - A C = c^2 (k^2 + A (1 + v^2))
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.sqrt(u, out=u)  # NaN where the line misses the cone (bounded shape)
        b = np.multiply(k, t_along, out=t_along)
        np.copysign(q, b, out=q)
        q += b
        np.negative(q, out=q)
        r1 = np.divide(c_coef, q, out=c_coef)
        r2 = np.divide(q, leading, out=q)
    if shape == IntervalShape.BOUNDED:
        lo = np.fmin(r1, r2, out=k_squared)
        hi = np.fmax(r1, r2, out=r1)
    elif shape.upper_end_moves:
        hi = np.fmin(r1, r2, out=r1)
    else:
        lo = np.fmax(r1, r2, out=r1)
    if shape.lower_end_moves:
        lo += 1.0
        lo *= half
        x0 = np.fmin(np.fmax(lo, lo_lim, out=lo), hi_lim, out=lo)
    if shape.upper_end_moves:
        hi += 1.0
        hi *= half
        x1 = np.fmin(np.fmax(hi, lo_lim, out=hi), hi_lim, out=hi)
    if shape == IntervalShape.BOUNDED:
        other_nappe = k <= 0.0
        x1[other_nappe] = x0[other_nappe]
        np.maximum(x1, x0, out=x1)
    elif shape.lower_end_moves:
        if shape == IntervalShape.PARABOLA_PLUS:
            x0[k <= 0.0] = n
        x1 = np.full(x0.shape, n)
    else:
        if shape == IntervalShape.PARABOLA_MINUS:
            x1[k <= 0.0] = 0.0
        x0 = np.zeros(x1.shape)
    return x0, x1


# --------------------------------------------------------------------------
# the ends of a footprint's range of lines
# --------------------------------------------------------------------------


class TangentEnd(NamedTuple):
    """One end of a footprint's line range, where the cap's boundary is tangent to the lines.

    Near the tangent the boundary is ``y - y_t ~ (x - x_t)^2 / (2 rho)``.
    """

    rho: np.ndarray  #: (G,) the boundary's radius of curvature there, texels (0: no tangent)
    on_face: np.ndarray  #: (G,) bool: the tangent point lies on the face
    x: np.ndarray  #: (G,) its along coordinate x_t, texels (0 where rho is 0)

    def take(self, sel: np.ndarray) -> TangentEnd:
        """The ends of the footprints `sel` (indices or mask)."""
        return TangentEnd(self.rho[sel], self.on_face[sel], self.x[sel])


class LineRange(NamedTuple):
    """The lines a footprint crosses, in texel units across (y = (v + 1) N / 2)."""

    first_line: np.ndarray  #: (G,) int64: the line that holds y_low (at most N - 1)
    y_low: np.ndarray  #: (G,) the range, clipped to the face [0, N]
    y_high: np.ndarray
    low: TangentEnd  #: the end at y_low
    high: TangentEnd  #: the end at y_high

    def take(self, sel: np.ndarray) -> LineRange:
        """The ranges of the footprints `sel` (indices or mask)."""
        return LineRange(self.first_line[sel], self.y_low[sel], self.y_high[sel],
                         self.low.take(sel), self.high.take(sel))


def line_range(scan: FaceScan, leading: np.ndarray, n: int, angle: CapAngle) -> LineRange:
    """The lines each footprint of `scan` crosses, and the boundary at their ends.

    At an unclipped end of the range the cap's boundary, the conic
    ``F(s, v) = A s^2 + 2 B s + C = 0``, is tangent to the lines (F_s = 0, at
    ``s_t = -B / A``); its radius of curvature there is ``rho = |F_v / F_ss|``
    (the osculating parabola of an implicit curve), in face units times N / 2.
    `leading` is A per footprint.
    """
    half = 0.5 * n
    y_low = (np.maximum(scan.across_lo, -1.0) + 1.0) * half
    y_high = (np.minimum(scan.across_hi, 1.0) + 1.0) * half
    first_line = np.minimum(y_low.astype(np.int64), n - 1)
    ends = []
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_a = np.where(leading != 0.0, 1.0 / np.where(leading != 0.0, leading, 1.0), 0.0)
        for v_end, open_end in ((scan.across_lo, scan.across_lo > -1.0), (scan.across_hi, scan.across_hi < 1.0)):
            v_end = np.where(open_end, v_end, 0.0)
            k_end = scan.t_normal + v_end * scan.t_across
            s_end = -k_end * scan.t_along * inv_a
            rho = np.abs(((k_end + s_end * scan.t_along) * scan.t_across - angle.cos2 * v_end) * inv_a) * half
            ok = open_end & (leading != 0.0) & np.isfinite(rho)
            if angle.hemisphere:
                ok[:] = False
            on_face = ok & (np.abs(s_end) < 1.0)
            x_end = np.where(ok, (s_end + 1.0) * half, 0.0)
            ends.append(TangentEnd(np.where(ok, rho, 0.0), on_face, x_end))
    return LineRange(first_line, y_low, y_high, ends[0], ends[1])


def tangent_sweep(rho: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Columns an interval end moves across the line whose centre is `dist`
    lines from a tangent of radius of curvature `rho` (texels): the end is at
    ``sqrt(2 rho d)`` from the tangent point at distance d (`TangentEnd`)."""
    d = np.maximum(dist, 0.0)
    return np.sqrt(2.0 * rho) * (np.sqrt(d + 0.5) - np.sqrt(np.maximum(d - 0.5, 0.0)))
