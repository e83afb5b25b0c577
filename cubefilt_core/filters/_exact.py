"""The "exact" cap filter: continuous coverage in O(lines) per output texel.

B(t) = (1/|cap|) int_cap L (SPEC.md) over the piecewise-constant input texels,
each texel's weight ``w = Omega L`` spread evenly over its (s, t) extent
(partial coverage along a line is exact for that model; the model differs
from the true partial solid angle at first order in the texel size: at N = 32
the two references differ by ~3e-4 relative L1 on the studio HDRIs, at
N = 1 .. 3 by up to 14 %).

Method
------
For an output direction t and a face with frame (n, a, b) (`FACE_FRAMES`),
the cap ``t.w >= cos(theta)`` meets the face plane ``P = n + s a + v b`` in
``t.P >= cos(theta) |P|, t.P > 0``: for the line at v, with ``k = t.n + v t.b``,
``A s^2 + 2 B s + C >= 0`` with ``A = (t.a)^2 - cos^2``, ``B = k t.a``,
``C = k^2 - cos^2 (1 + v^2)`` and ``B^2 - A C = cos^2 (k^2 + A (1 + v^2))``,
solved with the stable formula (q = -(B + sign(B) sqrt(disc)), roots q/A and
C/q). The interval is a ray towards +s or -s (A > 0; A == 0, a cone edge
parallel to the lines, is the limit and also needs k > 0), or bounded (A < 0;
empty if the discriminant is negative or k <= 0, the other nappe); alpha = 180
is the half-space k + s t.a >= 0. The lines' range is exact (`_axis_extent`:
the planes through the origin containing a line that touch the cone), so only
the faces and lines the cap reaches are visited; each (texel, face) footprint
is scanned along rows or along columns, whichever crosses fewer lines (-23 %
lines at alpha = 24; the columns use transposed tables).

Each line's sum is ``F(x1) - F(x0)`` with F the line's float64 prefix sum of
(w, Omega) interpolated at the fractional texel coordinate x = (s + 1) N / 2,
computed as ``(P[i1] - P[i0 + 1]) + W[i1] f1 + W[i0] (1 - f0)`` (or
``W (f1 - f0)`` within one texel): every term is >= 0 for non-negative input,
and a far-field texel next to a 1e5 sun on a 1e-3 sky comes out at 1e-3 within
1.4e-7 relative (the cancellation is bounded by the line's own sum). The result is
normalised by the Omega actually summed: a constant input gives the constant
to rounding (1e-16).

Across the lines (v) the integral is a quadrature:

- lines wholly inside the range: the midpoint rule, plus the curvature term
  ``F'(x) x'' / 24`` (x'' from the neighbouring lines);
- partial lines at the range's ends, where the boundary is tangent to the
  lines and the interval's length goes like sqrt: Gauss-Jacobi nodes for the
  weight sqrt(y - y_t) (Gauss-Chebyshev U when both ends are tangent), at
  least `subrows` of them and one per `_END_SWEEP` = 2 columns the boundary
  moves (from its radius of curvature rho at the tangent, sqrt(2 rho dy));
- adaptive refinement, after the first pass, with a bound on the midpoint
  rule's error from the jumps of W over the columns an interval end sweeps
  within the line (a prefix table of |W[c+1] - W[c]|): lines sweeping more
  than `_STEEP` = 0.5 column whose bound exceeds `_CHORD_TOL` = 1e-3 of the
  texel's value are redone with the chord rule (the interval at the line's
  edges; the mean of F along a straight end is (G(b) - G(a)) / (b - a), G the
  second-order prefix sum, exact however many columns it crosses, plus a
  parabola correction, in `_CHORDS` = 2 slices); partial lines likewise with
  a fine substituted midpoint rule (a sample every 1/16 column of sweep).
  For natural HDRIs this touches few lines (0.1 per texel at N = 512 on
  sunrise.exr) but fixes the bright, small texels (suns) that the cap's edge
  cuts where it is nearly parallel to the lines: there plain point sampling
  in v is as bad as texel-centre inclusion.

Output texels are processed in square tiles of a face (fixed by N, alpha and
`subrows`, never by the thread count; each tile's texels are summed in a
fixed order), vectorised over (texel, face, line) with NumPy, the tiles in a
``ThreadPoolExecutor``: the result is bit-identical for any thread count and
with or without ``where``.

Measured accuracy and cost
--------------------------
Relative L1 error (solid-angle weighted, SPEC.md) against the continuous
integral (brute force, 32 x 32 sub-texels at the cap's edge), mean / worst
of the eight studio HDRIs of Blender (equirect -> cube N = 64 by 4 x 4
nearest-neighbour samples, 100 random texels each); the worst abs error on
the zonal closed form (P_l, l in {1, 4, 8}, alpha in {10, 40}, N = 64); and
the CPU time for sunrise.exr at N = 256, alpha = 24, one thread (seconds, on
a machine shared with other work: repeat runs of the same variant differed by
up to 1.6x, so compare within a column only roughly):

================================  ===============  ===============  ===============  ========  ======
variant                           alpha = 10       alpha = 24       alpha = 40       Legendre  N=256
================================  ===============  ===============  ===============  ========  ======
angular filter (centre inclusion) 2.8e-2 / 7.6e-2  1.5e-2 / 4.3e-2  1.2e-2 / 4.5e-2
midpoint, subrows 1 at the ends   9.8e-3 / 5.7e-2  1.6e-3 / 4.8e-3  4.7e-3 / 1.9e-2  2.3e-3    2.8
midpoint, subrows 2 at the ends   8.1e-3 / 5.6e-2  1.2e-3 / 3.7e-3  4.5e-3 / 1.9e-2  2.3e-3    2.7
midpoint, subrows 4 at the ends   8.2e-3 / 5.6e-2  1.1e-3 / 3.4e-3  4.4e-3 / 1.9e-2  2.3e-3    2.9
midpoint, subrows 8 at the ends   8.2e-3 / 5.6e-2  1.1e-3 / 3.3e-3  4.4e-3 / 1.9e-2  2.3e-3    3.1
midpoint, subrows 2 everywhere    1.3e-3 / 4.4e-3  5.2e-4 / 1.9e-3  5.8e-4 / 1.4e-3  2.1e-3    6.4
midpoint, subrows 4 everywhere    6.2e-4 / 2.7e-3  3.2e-4 / 1.2e-3  3.4e-4 / 1.0e-3  2.1e-3    9.2-15
midpoint, subrows 8 everywhere    4.7e-4 / 2.3e-3  2.5e-4 / 8.7e-4  2.0e-4 / 4.7e-4  2.1e-3    23-35
adaptive, subrows 1               5.2e-4 / 1.7e-3  4.1e-4 / 1.3e-3  3.6e-4 / 7.3e-4  2.1e-3    5.1
adaptive, subrows 2 (default)     5.2e-4 / 1.7e-3  4.1e-4 / 1.3e-3  3.6e-4 / 7.3e-4  2.1e-3    5.0
adaptive, subrows 4               5.2e-4 / 1.7e-3  4.1e-4 / 1.3e-3  3.6e-4 / 7.3e-4  2.1e-3    4.5
================================  ===============  ===============  ===============  ========  ======

("midpoint": one sample per line at its centre, `subrows` in the partial
lines at the ends or in every line, no refinement and no curvature term.)
Sub-rows only at the ends do not help: the error comes from bright texels
that the edge cuts in lines where it is nearly parallel to them, anywhere
along the footprint. The adaptive scheme is about as accurate as "subrows 4
everywhere" at about half its cost or less, and 32 to 55 times better than
the angular filter (worst image: 34 to 62 times). `subrows` (the least
number of samples in a partial line) hardly matters with it; 2 is kept for
the degenerate tangents (A == 0) that have no radius of curvature to size
the sampling.

Speed, sunrise.exr, alpha = 24, wall seconds on this project's 2-core
machine (shared with other work; ranges over repeated runs):

======  =========  =================
N       1 thread   2 threads
======  =========  =================
128     1.1 - 1.3  1.2 - 1.4
256     5.2 - 6.1  5.2 - 6.1
512     30.7-34.4  26.5 - 32.1
======  =========  =================

(cmft, the C++ filter, takes 82 s at N = 512.) Two threads gain little:
they contend for the memory bus and for the GIL between NumPy's many calls,
and the worker threads' malloc arenas are trimmed and faulted in again after
every tile (0.7 - 1.3 million page faults, ~5 s of kernel time at 512; with
glibc's MALLOC_TRIM_THRESHOLD_ / MALLOC_MMAP_THRESHOLD_ raised in the
environment, 67 thousand and 28.6 s). Peak memory at N = 512: 0.5 GB (the
prefix tables, both orientations: 0.23 GB). Profile at N = 512 (one thread,
19.5 us per output texel, ~177 line samples each): gathering and summing the
prefix tables 8.2 us, the refinement's bookkeeping (sweeps, curvature,
candidates) 3.8 us, solving the quadratics 2.4 us, generating the lines 1.4
us, per-group geometry 1.4 us, error bounds 1.0 us, chord and fine rules 0.3
us, the rest 0.8 us.

Several cap angles in one call (`exact_multi_filter`, for the lens profiles of
`cubefilt_core.profiles`) share the prefix tables, the quadrature rules and the
texel directions, and evaluate every angle on each tile in turn. The tables are
cheap next to the per-line work, so this saves little: 8 nested disks of the
forest HDRI, one thread, 1-3 % at N = 64 (alpha up to 20; 3.4 s shared against
3.4-4.1 s as 8 calls) and 6-13 % at N = 128 (alpha up to 30; 22-23 s against
24-27 s); a small disk costs a good part of a large one (N = 64: alpha 2.5 took
0.23 s, alpha 20 0.60 s). Command: ``docs/profile_timing.py``.
"""

from __future__ import annotations

import copy
import math
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence

import numpy as np

from ..errors import InvalidCubeError
from ..geometry import FACE_FRAMES, face_directions, texel_solid_angles
from ..progress import ProgressCallback, report

__all__ = ["exact_filter", "exact_multi_filter", "DEFAULT_SUBROWS"]

#: Least number of samples in a partial line at an end of a cap's footprint on
#: a face (the lines wholly inside take one, at the centre).
DEFAULT_SUBROWS = 2

#: Target number of (output texel, line sample) pairs per tile (22 x 22
#: texels at N = 512, alpha = 24). Measured there (sunrise.exr, wall s, one /
#: two threads): 1 << 16: 33.5 / 34.5, 1 << 17: 31.9 / 26.1, 1 << 18:
#: 36.8 / 25.8, 1 << 19: 47.1 / 26.2. Smaller tiles spend more in NumPy's
#: per-call overhead (~0.4 ms per tile, under the GIL), larger ones fall out
#: of the cache.
_CHUNK_ELEMENTS = 1 << 17

#: End rows take enough samples that the boundary moves at most this many
#: columns between samples (at least `subrows`).
_END_SWEEP = 2.0

#: Interior rows whose interval ends move more than this many columns per row
#: are candidates for the chord rule ...
_STEEP = 0.5

#: ... which is applied where the midpoint rule's error bound exceeds this
#: fraction of the texel's value.
_CHORD_TOL = 1e-3

#: Slices per row in the chord rule, and the least move of an interval end
#: (texels) integrated by G's difference quotient.
_CHORDS = 2
_CHORD_MIN = 1.0 / 64.0

#: Partial lines redone with the fine rule get samples every this many
#: columns the boundary moves, at most `_END_MAX`.
_END_FINE = 1.0 / 16.0
_END_MAX = 256

#: Most samples per row (steep rows near a tangent, or the end rows).
_MAX_SAMPLES = 32

_FRAMES_T = np.ascontiguousarray(FACE_FRAMES.reshape(18, 3).T)  # (3, 18)


# --------------------------------------------------------------------------
# quadrature of the end rows
# --------------------------------------------------------------------------


def _gauss_jacobi(n: int, alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Jacobi nodes and weights on [-1, 1] for (1-x)^alpha (1+x)^beta (Golub-Welsch)."""
    ab = alpha + beta
    k = np.arange(n, dtype=np.float64)
    diag = np.empty(n)
    diag[0] = (beta - alpha) / (ab + 2.0)
    if n > 1:
        kk = k[1:]
        diag[1:] = (beta * beta - alpha * alpha) / ((2 * kk + ab) * (2 * kk + ab + 2))
    kk = k[1:]
    off = np.sqrt(
        4 * kk * (kk + alpha) * (kk + beta) * (kk + ab)
        / ((2 * kk + ab) ** 2 * (2 * kk + ab + 1) * (2 * kk + ab - 1))
    )
    jac = np.diag(diag) + np.diag(off, 1) + np.diag(off, -1)
    nodes, vecs = np.linalg.eigh(jac)
    mu0 = 2.0 ** (ab + 1) * math.gamma(alpha + 1) * math.gamma(beta + 1) / math.gamma(ab + 2)
    return nodes, mu0 * vecs[0] ** 2


def _end_rules(n: int, rule: str) -> np.ndarray:
    """Nodes and weights on [0, 1] for the four kinds of end segment.

    Returns a (4, 2, n) array: ``[mode, 0]`` the nodes tau, ``[mode, 1]`` the
    weights, for ``sum_k w_k I(tau_k) ~ int_0^1 I(tau) d tau``. Modes: 0 no
    tangent (midpoint rule), 1 the cap's boundary is tangent to the row at
    tau = 0 (I ~ sqrt(tau): Gauss-Jacobi for the weight sqrt(tau), divided by
    it), 2 tangent at tau = 1 (mirror of 1), 3 tangent at both ends (I ~
    sqrt(tau (1 - tau)): Gauss-Chebyshev of the second kind). With
    ``rule="midpoint"`` all four are the midpoint rule.
    """
    tau = (np.arange(n) + 0.5) / n
    mid = np.stack([tau, np.full(n, 1.0 / n)])
    out = np.empty((4, 2, n))
    out[:] = mid
    if rule == "midpoint":
        return out
    x, w = _gauss_jacobi(n, 0.0, 0.5)
    t1 = (1.0 + x) / 2.0
    w1 = w * 2.0 ** -1.5 / np.sqrt(t1)
    out[1] = np.stack([t1, w1])
    out[2] = np.stack([1.0 - t1, w1])
    ang = np.arange(1, n + 1) * math.pi / (n + 1)
    out[3] = np.stack([(1.0 - np.cos(ang)) / 2.0, math.pi / (2 * (n + 1)) * np.sin(ang)])
    return out


# --------------------------------------------------------------------------
# geometry of the cap on a face plane
# --------------------------------------------------------------------------


def _axis_extent(dn: np.ndarray, p: np.ndarray, s2: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact range of one face coordinate over the cap's section of a face plane.

    The plane through the origin that contains the face line ``coord = x``
    (x along the axis whose cap-centre component is p, the other axis free)
    has normal ``e - x n`` (|.|^2 = 1 + x^2); it meets the double cone iff
    ``(p - x dn)^2 <= sin^2(theta) (1 + x^2)``, i.e.
    ``(dn^2 - s2) x^2 - 2 p dn x + p^2 - s2 <= 0``. Ellipse (dn^2 > s2, the
    cap wholly in front of the plane): the interval between the roots.
    Parabola / hyperbola (dn^2 <= s2): the solutions are two rays, one per
    nappe, or all x; the cap's own branch is unbounded in the direction of
    the in-plane projection of the centre, so it is the ray on the side of
    sign(p) (all x when p == 0 or the discriminant is negative). Only valid for
    faces with ``dn > -sin(theta)`` (the cap reaches the face's half-space).

    Returns unclipped (lo, hi); +-inf for unbounded ends.
    """
    av = dn * dn - s2
    bv = -p * dn
    cv = p * p - s2
    dv = s2 * (dn * dn + p * p - s2)
    sq = np.sqrt(np.maximum(dv, 0.0))
    q = -(bv + np.copysign(sq, bv))
    with np.errstate(divide="ignore", invalid="ignore"):
        r_near = cv / q
        # av == 0 (parabola) is the limit av -> 0- of the hyperbola branch.
        r_far = np.where(av != 0.0, q / np.where(av != 0.0, av, 1.0), -np.copysign(np.inf, q))
    lo = np.fmin(r_near, r_far)
    hi = np.fmax(r_near, r_far)
    ell = av > 0.0
    whole = ~ell & ((dv < 0.0) | (p == 0.0))
    pos = p > 0.0
    vlo = np.where(ell, lo, np.where(pos, hi, -np.inf))
    vhi = np.where(ell, hi, np.where(pos, np.inf, lo))
    vlo[whole] = -np.inf
    vhi[whole] = np.inf
    return vlo, vhi


def _tangent_sweep(rho: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Columns an interval end moves across the line whose centre is `dist`
    lines from a tangent of radius of curvature rho (texels): the end is at
    sqrt(2 rho d) from the tangent point at distance d."""
    d = np.maximum(dist, 0.0)
    return np.sqrt(2.0 * rho) * (np.sqrt(d + 0.5) - np.sqrt(np.maximum(d - 0.5, 0.0)))


# --------------------------------------------------------------------------
# the per-chunk work
# --------------------------------------------------------------------------


class _Tables:
    """Prefix-sum tables of the lines of one orientation (read-only).

    For w = (Omega L_0, ..., Omega L_{C-1}, Omega) on each line of texels,
    channel-planar, index (f n + j) (n + 1) + i for line j, i = 0 .. n:

    - P[i] = sum_{i' < i} w[i'], the prefix sum;
    - W[i] = P[i + 1] - P[i], the texel's weight (0 at i = n), re-derived from
      P so that P[i] - P[i] == 0 and P[j] - P[i + 1] >= 0 for j > i hold
      exactly (cumsums of non-negative numbers are monotone);
    - U[i] = sum_{c < i} u[c] with u[c] = |W[c] - W[c-1]| + |W[c+1] - W[c]|
      summed over the colour channels (W[-1] = W[n] = 0): U[cb + 1] - U[ca]
      bounds the jumps of F's slope over the texels ca .. cb; umax, the
      largest u[c] of each line.
    """

    def __init__(self, x: np.ndarray, nch: int) -> None:
        c1, _, n, _ = x.shape
        self.n = n
        tab = np.zeros((2, c1, 6, n, n + 1))
        np.cumsum(x, axis=3, out=tab[0, ..., 1:])
        np.subtract(tab[0, ..., 1:], tab[0, ..., :-1], out=tab[1, ..., :-1])
        self.tp = tab[0].reshape(c1, -1)
        self.tw = tab[1].reshape(c1, -1)
        jump = np.abs(np.diff(tab[1, :nch, :, :, :n], axis=3, prepend=0.0, append=0.0)).sum(axis=0)
        u = jump[..., :-1] + jump[..., 1:]
        tu = np.zeros((6, n, n + 1))
        np.cumsum(u, axis=2, out=tu[..., 1:])
        self.tu = tu.reshape(-1)
        self.umax = u.max(axis=2).reshape(-1)  # per line, index f n + j

    def gather_qpw(self, idx: np.ndarray) -> np.ndarray:
        """(3, C + 1, len(idx)): Q, P and W at the table indices idx.

        Q[i] = sum_{i' < i} (P[i'] + W[i'] / 2) = int_0^i F (F the prefix sum
        linearly interpolated at fractional i) is only needed for the few
        lines the chord rule redoes, so it is built for their lines here
        rather than stored.
        """
        n1 = self.n + 1
        line, inv = np.unique(idx // n1, return_inverse=True)
        cells = (line[:, None] * n1 + np.arange(n1)).reshape(-1)
        p = np.take(self.tp, cells, axis=1).reshape(-1, line.size, n1)
        w = np.take(self.tw, cells, axis=1).reshape(-1, line.size, n1)
        q = np.zeros_like(p)
        np.cumsum(p[..., :-1] + 0.5 * w[..., :-1], axis=2, out=q[..., 1:])
        local = inv.reshape(-1) * n1 + idx % n1
        out = np.empty((3, p.shape[0], idx.size))
        out[0] = q.reshape(p.shape[0], -1)[:, local]
        out[1] = np.take(self.tp, idx, axis=1)
        out[2] = np.take(self.tw, idx, axis=1)
        return out


class _Filter:
    """One `exact_filter` call: its tables and settings, read-only once built,
    shared by the threads that run `run_chunk` on the tiles."""

    def __init__(self, faces: np.ndarray, alpha_deg: float, end_subrows: int,
                 interior_subrows: int, end_rule: str, sweep: float | None,
                 steep: float | None, tol: float = 0.0) -> None:
        n = faces.shape[1]
        nch = faces.shape[3]
        self.n = n
        self.nch = nch
        self.c1 = c1 = nch + 1
        self._set_angle(alpha_deg)
        self.se = int(end_subrows)
        self.si = int(interior_subrows)
        self.tau = None if sweep is None else float(sweep)
        self.steep = None if steep is None else float(steep)
        self.smax = max(_MAX_SAMPLES, self.se, self.si)
        # Quadrature rules for 1 .. smax samples, flattened: rule S occupies
        # [rule_off[S], rule_off[S] + S) of rule_tau[mode] and rule_w[mode].
        sizes = np.arange(1, self.smax + 1)
        self.rule_off = np.zeros(self.smax + 1, np.int64)
        self.rule_off[1:] = np.cumsum(sizes) - sizes
        rules = [_end_rules(s, end_rule) for s in range(1, self.smax + 1)]
        self.rule_tau = np.concatenate([r[:, 0] for r in rules], axis=1)
        self.rule_w = np.concatenate([r[:, 1] for r in rules], axis=1)
        # w = (Omega L_0, ..., Omega L_{C-1}, Omega), channel first (`_Tables`).
        omega = texel_solid_angles(n)
        x = np.empty((c1, 6, n, n))
        np.multiply(np.moveaxis(faces, 3, 0), omega, out=x[:nch])
        x[nch] = omega
        self.nonneg = bool(np.all(faces >= 0.0))
        self.tol = float(tol)
        # tables[0] along rows (lines of constant t, coordinate s), tables[1]
        # along columns (the faces transposed: lines of constant s, coordinate t).
        self.tables = (_Tables(x, nch), _Tables(np.swapaxes(x, 2, 3), nch))
        self.dirs = face_directions(n).reshape(-1, 3)

    def _set_angle(self, alpha_deg: float) -> None:
        """Set the cap's full opening angle (degrees); the only angle-dependent state."""
        theta = math.radians(alpha_deg) / 2.0
        self.alpha_deg = float(alpha_deg)
        self.hemisphere = alpha_deg >= 180.0
        if self.hemisphere:
            self.c2 = 0.0
            self.s2 = 1.0
            self.sin_t = 1.0
        else:
            self.c2 = math.cos(theta) ** 2
            self.s2 = math.sin(theta) ** 2
            self.sin_t = math.sin(theta)

    def with_angle(self, alpha_deg: float) -> "_Filter":
        """The same filter for another cap angle, sharing the prefix-sum tables,
        the quadrature rules and the texel directions (a shallow copy)."""
        other = copy.copy(self)
        other._set_angle(alpha_deg)
        return other

    # ----------------------------------------------------------------
    def run_chunk(self, texels: np.ndarray) -> np.ndarray:
        """Filtered values (K, C) of the output texels with flat indices `texels`."""
        sums = self.chunk_sums(texels)
        return (sums[: self.nch] / sums[self.nch]).T

    def chunk_sums(self, texels: np.ndarray) -> np.ndarray:
        """Cap integrals (C + 1, K) of the output texels with flat indices `texels`:
        rows 0 .. C - 1 the integral of L over the cap, row C the cap's solid
        angle as summed (clamped to >= 0 for non-negative input)."""
        kt = texels.shape[0]
        d = self.dirs[texels]
        proj = (d @ _FRAMES_T).reshape(kt * 6, 3)
        dn = proj[:, 0]
        da = proj[:, 1]
        db = proj[:, 2]
        front = dn > -self.sin_t
        vlo, vhi = _axis_extent(dn, db, self.s2)
        slo, shi = _axis_extent(dn, da, self.s2)
        keep = front & (np.minimum(vhi, 1.0) > np.maximum(vlo, -1.0))
        keep &= np.minimum(shi, 1.0) > np.maximum(slo, -1.0)
        g = np.flatnonzero(keep)
        # Scan each (texel, face) footprint along rows or along columns,
        # whichever crosses fewer lines (the footprint is stretched towards the
        # face's edges); the columns use the transposed tables, with the face's
        # axes a and b swapped.
        nv = np.minimum(vhi[g], 1.0) - np.maximum(vlo[g], -1.0)
        ns = np.minimum(shi[g], 1.0) - np.maximum(slo[g], -1.0)
        cols = ns < nv
        sums = np.zeros((self.c1, kt))
        cands = []
        for orient in (0, 1):
            go = g[cols] if orient else g[~cols]
            if go.size == 0:
                continue
            if orient:
                self._scan(self.tables[1], go, dn, db, da, slo, shi, sums, cands)
            else:
                self._scan(self.tables[0], go, dn, da, db, vlo, vhi, sums, cands)
        if cands:
            # Steep rows whose midpoint-rule error bound exceeds `tol` of the
            # texel's (midpoint) value are redone with the chord rule.
            total = sums[: self.nch].sum(axis=0)
            for cand in cands:
                if cand[1] == "ends":
                    tb, _, kind, est, tex_r, segs, par = cand
                    redo = np.flatnonzero(est > self.tol * np.abs(total[tex_r]))
                    if redo.size == 0:
                        continue
                    rows = self._redo_ends(tb, kind, segs, redo, par)
                else:
                    tb, kind, tex_r, xe, hw, rbase, grp, jrel, cs, par, jlo_g = cand
                    redo = self._check_rows(tb, xe, hw, rbase, self.tol * np.abs(total[tex_r]))
                    if redo.size == 0:
                        continue
                    cr = tuple(None if c is None else c[redo] for c in cs)
                    rows = self._redo_rows(tb, kind, grp[redo], jrel[redo], rbase[redo], cr, par, jlo_g)
                t_r = tex_r[redo]
                for c in range(self.c1):
                    sums[c] += np.bincount(t_r, weights=rows[c], minlength=kt)
            if self.nonneg:
                np.maximum(sums, 0.0, out=sums)
        return sums

    # ----------------------------------------------------------------
    def _scan(self, tb, g, dn, da, db, vlo, vhi, sums, cands):
        """Add the footprints of the (texel, face) groups g (k = 6 texel + face),
        scanned along lines of the orientation of `tb`: da is the cap centre's
        component along the lines, db across them, (vlo, vhi) the exact range
        of the across coordinate."""
        n = self.n
        dn = dn[g]
        da = da[g]
        db = db[g]
        vlo = vlo[g]
        vhi = vhi[g]
        tex = g // 6
        face = g - 6 * tex
        a_coef = da * da - self.c2

        # Lines, in texel units y = (v + 1) n / 2.
        half = 0.5 * n
        yl = (np.maximum(vlo, -1.0) + 1.0) * half
        yh = (np.minimum(vhi, 1.0) + 1.0) * half
        jlo = np.minimum(yl.astype(np.int64), n - 1)
        # At an unclipped end of the row range the cap's boundary is tangent to
        # the row; near it the boundary is y - y_t ~ (x - x_t)^2 / (2 rho), so
        # in the end row the interval's ends sweep sqrt(2 rho dy) columns (rho:
        # the boundary's radius of curvature there, in texels).
        ends = []
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_a = np.where(a_coef != 0.0, 1.0 / np.where(a_coef != 0.0, a_coef, 1.0), 0.0)
            for vt, open_end in ((vlo, vlo > -1.0), (vhi, vhi < 1.0)):
                vt = np.where(open_end, vt, 0.0)
                k_t = dn + vt * db
                s_t = -k_t * da * inv_a
                rho = np.abs(((k_t + s_t * da) * db - self.c2 * vt) * inv_a) * half
                ok = open_end & (a_coef != 0.0) & np.isfinite(rho)
                if self.hemisphere:
                    ok[:] = False
                tangent = ok & (np.abs(s_t) < 1.0)  # the tangent point lies on the face
                x_t = np.where(ok, (s_t + 1.0) * half, 0.0)
                ends.append((np.where(ok, rho, 0.0), tangent, x_t))
        groups = {
            "jlo": jlo, "yl": yl, "yh": yh,
            "rho_lo": ends[0][0], "tan_lo": ends[0][1], "xt_lo": ends[0][2],
            "rho_hi": ends[1][0], "tan_hi": ends[1][1], "xt_hi": ends[1][2],
        }

        # Group kinds: the row interval is a ray towards +s (0), towards -s (1),
        # bounded (2); 3 and 4 are 0 and 1 on a parabola (A == 0), which also
        # need k > 0. The half-space (alpha = 180) has its own three kinds.
        if self.hemisphere:
            kinds = (da > 0.0, da < 0.0, da == 0.0)
        else:
            kinds = (
                (a_coef > 0.0) & (da > 0.0),
                (a_coef > 0.0) & (da < 0.0),
                a_coef < 0.0,
                (a_coef == 0.0) & (da > 0.0),
                (a_coef == 0.0) & (da < 0.0),
            )
        base = (face * n + jlo) * (n + 1)
        for kind, sel in enumerate(kinds):
            gs = np.flatnonzero(sel)
            if gs.size == 0:
                continue
            par = (dn[gs], da[gs], db[gs], a_coef[gs], base[gs])
            tex_g = tex[gs]
            sub = {key: val[gs] for key, val in groups.items()}
            for cnt, loc, jrel, v, wt, segs in self._elements(sub):
                if loc is None:
                    e_par = [np.repeat(p, cnt) for p in par]
                else:
                    e_par = [np.take(p, loc) for p in par]
                e_base = e_par[4]
                e_base += jrel * (n + 1)
                nz = cnt > 0
                starts = np.cumsum(cnt) - cnt
                if segs is None and wt is None and self.steep is not None:
                    cand = self._plain_rows(tb, kind, v, jrel, e_par, cnt, starts, tex_g, par, sub, sums)
                    if cand is not None:
                        cands.append((tb,) + cand)
                    continue
                x0, x1 = self._interval(kind, v, *e_par[:4])
                # Elements come grouped by (texel, face), in texel order.
                self._accumulate(tb, x0, x1, e_base, wt, starts[nz], tex_g[nz], sums)
                if segs is not None and self.steep is not None:
                    # Error bound of the partial lines' point samples: the ends
                    # move sweep / ss columns per sample across the jumps of W
                    # over the columns the boundary crosses near the tangent.
                    xt = segs["xt"]
                    reach = segs["sweep"] + 1.0
                    b_ = np.take(par[4], segs["loc"]) + segs["jrel"] * (n + 1)
                    ca = np.clip(xt - reach, 0.0, n - 1).astype(np.int64) + b_
                    cb = np.clip(xt + reach, 0.0, n - 1).astype(np.int64) + b_ + 1
                    est = np.take(tb.tu, cb, mode="clip") - np.take(tb.tu, ca, mode="clip")
                    est *= segs["len"] * segs["sweep"] / (4.0 * segs["ss"])
                    cands.append((tb, "ends", kind, est, tex_g[segs["loc"]], segs, par))

    # ----------------------------------------------------------------
    def _plain_rows(self, tb, kind, v, jrel, e_par, cnt, starts, tex_g, par, gr, sums):
        """Whole lines at their centre; returns the steep lines to check, or None.

        A line is steep where its interval's ends move by more than `steep`
        columns per line (central difference of the neighbouring lines of the
        same group; next to a tangent end at least the sweep of the boundary's
        osculating parabola). For those the midpoint rule's error is bounded by
        (b - a) / 4 times the jumps of W over the columns [a, b] an end sweeps;
        once the texels' values are known, the lines where that bound is not
        small are redone (`_check_rows`, `_redo_rows`).
        """
        e_dn, e_da, e_db, e_a, e_base = e_par
        x0, x1 = self._interval(kind, v, e_dn, e_da, e_db, e_a)
        m = x0.size
        nz = cnt > 0
        first = starts[nz]
        last = first + cnt[nz] - 1
        moving = (0, 1) if kind == 2 else ((0,) if kind in (0, 3) else (1,))
        xs = (x0, x1)
        # sweep2: twice the columns an end moves per line
        sweep2 = np.zeros(m)
        # The boundary's curvature within a line: the midpoint rule misses
        # F' x'' / 24 (x'' from the neighbouring lines, 0 at a group's ends).
        curv = [None, None]
        if m > 2:
            inner = sweep2[1:-1]
            for end in moving:
                x = xs[end]
                dx = np.subtract(x[2:], x[:-2])
                np.abs(dx, out=dx)
                np.maximum(inner, dx, out=inner)
                dd = np.empty(m)
                dm = dd[1:-1]
                np.add(x[2:], x[:-2], out=dm)
                dm -= x[1:-1]
                dm -= x[1:-1]
                dm *= 1.0 / 24.0
                dd[0] = dd[-1] = 0.0
                dd[first] = 0.0
                dd[last] = 0.0
                curv[end] = dd
        # one-sided at each group's first and last line
        one = first < last
        fo = first[one]
        lo_ = last[one]
        sf = np.zeros(fo.size)
        sl = np.zeros(fo.size)
        for end in moving:
            x = xs[end]
            np.maximum(sf, np.abs(x[fo + 1] - x[fo]), out=sf)
            np.maximum(sl, np.abs(x[lo_] - x[lo_ - 1]), out=sl)
        # Next to a tangent end the sweep changes fastest (x ~ sqrt(2 rho d) at
        # distance d from the tangent): take at least the model's value there,
        # and only it for a group's single whole line.
        gz = np.flatnonzero(nz)
        yl = gr["yl"][gz]
        yh = gr["yh"][gz]
        y_first = gr["jlo"][gz] + jrel[first] + 0.5
        y_last = gr["jlo"][gz] + jrel[last] + 0.5
        m_first = np.maximum(_tangent_sweep(gr["rho_lo"][gz], y_first - yl),
                             _tangent_sweep(gr["rho_hi"][gz], yh - y_first))
        m_last = np.maximum(_tangent_sweep(gr["rho_lo"][gz], y_last - yl),
                            _tangent_sweep(gr["rho_hi"][gz], yh - y_last))
        sweep2[first[~one]] = 2.0 * m_first[~one]
        sweep2[fo] = 2.0 * np.maximum(sf, m_first[one])
        sweep2[lo_] = 2.0 * np.maximum(sl, m_last[one])
        steep = np.flatnonzero(sweep2 > 2.0 * self.steep)
        if steep.size == 0:
            self._accumulate(tb, x0, x1, e_base, None, first, tex_g[nz], sums, curv)
            return None
        xe = tuple(xs[end][steep] for end in moving)
        hw = 0.25 * sweep2[steep]
        b_ = e_base[steep]
        cs = tuple(None if c is None else c[steep] for c in curv)
        self._accumulate(tb, x0, x1, e_base, None, first, tex_g[nz], sums, curv)
        grp = gz[np.searchsorted(first, steep, side="right") - 1]
        return kind, tex_g[grp], xe, hw, b_, grp, jrel[steep], cs, par, gr["jlo"]

    # ----------------------------------------------------------------
    def _check_rows(self, tb, xe, hw, base, limit):
        """Indices of the steep lines whose midpoint-rule error bound exceeds `limit`.

        First the cheap bound from the line's largest jump (`_Tables.umax`),
        then, for the lines it does not clear, the sum of the jumps over the
        columns each end sweeps.
        """
        n = self.n
        line = base // (n + 1)
        upper = (0.5 * len(xe)) * hw * (2.0 * hw + 2.0) * np.take(tb.umax, line)
        maybe = np.flatnonzero(upper > limit)
        if maybe.size == 0:
            return maybe
        h = hw[maybe]
        b_ = base[maybe]
        est = np.zeros(maybe.size)
        for x in xe:
            xm = x[maybe]
            ca = np.maximum(xm - h, 0.0).astype(np.int64)
            cb = np.minimum(np.minimum(xm + h, float(n)).astype(np.int64), n - 1)
            ca += b_
            cb += b_ + 1
            est += np.take(tb.tu, cb, mode="clip")
            est -= np.take(tb.tu, ca, mode="clip")
        est *= 0.5 * h
        return maybe[est > limit[maybe]]

    # ----------------------------------------------------------------
    def _redo_rows(self, tb, kind, grp, jrel, base, curv, par, jlo_g):
        """Chord-rule sums minus midpoint-rule sums, (C + 1, rows), of the given rows.

        The row is split into `_CHORDS` slices across, each integrated by
        `_chord` from the interval at its two edges and its centre.
        """
        n = self.n
        h = 1.0 / n
        vc = (jlo_g[grp] + jrel + 0.5) * (2.0 * h) - 1.0
        sp = [np.take(p, grp) for p in par[:4]]
        mid = self._interval(kind, vc.copy(), *[p.copy() for p in sp])
        k2 = 2 * _CHORDS
        pts = [self._interval(kind, vc + (2.0 * j / k2 - 1.0) * h, *[p.copy() for p in sp], clip=False)
               for j in range(k2 + 1)]
        rows = self._chord(tb, kind, pts[0], pts[1], pts[2], base)
        for j in range(2, k2, 2):
            rows += self._chord(tb, kind, pts[j], pts[j + 1], pts[j + 2], base)
        rows *= 1.0 / _CHORDS
        m = base.size
        store = np.zeros((self.c1, m))
        self._accumulate(tb, mid[0], mid[1], base, None, np.arange(m), np.arange(m), store, curv)
        rows -= store
        return rows

    # ----------------------------------------------------------------
    def _elements(self, gr):
        """Line samples of a set of groups.

        Yields (count per group, group per sample or None, line - jlo, v,
        weight or None, segments or None) for two lists, each in group order: the lines that lie wholly in
        the range [yl, yh] (one sample at the centre, or `si` at sub-line
        centres) and the partial lines at the range's ends, [yl, ceil(yl)] and
        [floor(yh), yh] (or [yl, yh] within one line), where the cap's
        boundary is tangent to the lines; those get quadrature nodes from
        `rules`, at least `se` and enough that near the tangent the boundary
        moves at most `tau` texels between samples. `segments` describes the
        partial lines (for `_redo_ends`).
        """
        n = self.n
        si = self.si
        jlo = gr["jlo"]
        yl = gr["yl"]
        yh = gr["yh"]
        ng = jlo.size
        scale = 2.0 / n
        jf = np.ceil(yl).astype(np.int64)  # first whole line
        jl = np.floor(yh).astype(np.int64)  # one past the last whole line
        # -- whole lines
        cnt = np.maximum(jl - jf, 0) * si
        tot = int(cnt.sum())
        if tot:
            # np.take rather than np.repeat for the per-line values: it
            # releases the GIL (numpy 1.26's repeat does not).
            loc = np.repeat(np.arange(ng), cnt)
            start = np.cumsum(cnt) - cnt
            m = np.arange(tot, dtype=np.int64)
            m -= np.take(start, loc)
            first = jf - jlo
            if si == 1:
                jrel = m
                jrel += np.take(first, loc)
                v = np.take(jlo.astype(np.float64) + 0.5, loc)
                v += jrel
                v *= scale
                v -= 1.0
                yield cnt, loc, jrel, v, None, None
            else:
                jrel = m // si
                v = (m - jrel * si + 0.5) / si
                jrel += np.take(first, loc)
                v += jrel
                v += np.take(jlo.astype(np.float64), loc)
                v *= scale
                v -= 1.0
                yield cnt, loc, jrel, v, np.full(tot, 1.0 / si), None
        # -- partial lines
        low = yl < jf  # [yl, min(jf, yh)] in line jlo
        up = (yh > jl) & (jl >= jf)  # [jl, yh] in line jl
        nseg = low.astype(np.int64) + up
        loc = np.repeat(np.arange(ng), nseg)
        if loc.size == 0:
            return
        is_up = np.zeros(loc.size, dtype=bool)
        is_up[np.cumsum(nseg)[up] - 1] = True
        seg_a = np.where(is_up, jl[loc].astype(np.float64), yl[loc])
        seg_b = np.where(is_up, yh[loc], np.minimum(jf[loc], yh[loc]))
        seg_jrel = np.where(is_up, jl[loc] - jlo[loc], 0)
        at_lo = ~is_up
        at_hi = is_up | (yh[loc] <= jf[loc])
        seg_len = seg_b - seg_a
        mode = (at_lo & gr["tan_lo"][loc]).astype(np.int64) + 2 * (at_hi & gr["tan_hi"][loc])
        rho = np.maximum(np.where(at_lo, gr["rho_lo"][loc], 0.0), np.where(at_hi, gr["rho_hi"][loc], 0.0))
        xt = np.where(at_lo & (gr["rho_lo"][loc] >= rho), gr["xt_lo"][loc], gr["xt_hi"][loc])
        sweep = np.sqrt(2.0 * rho * seg_len)  # columns the ends move across the segment
        if self.tau is not None:
            ss = np.clip(np.ceil(sweep / self.tau), self.se, self.smax).astype(np.int64)
        else:
            ss = np.full(loc.size, self.se, np.int64)
        e_cnt, v, w = self._segment_nodes(seg_a, seg_len, mode, ss, fine=False)
        cnt = np.bincount(loc, weights=e_cnt, minlength=ng).astype(np.int64)
        segs = dict(loc=loc, a=seg_a, len=seg_len, mode=mode, jrel=seg_jrel, ss=ss, sweep=sweep, xt=xt)
        yield cnt, None, np.repeat(seg_jrel, e_cnt), v, w, segs

    # ----------------------------------------------------------------
    def _segment_nodes(self, seg_a, seg_len, mode, ss, fine):
        """Quadrature nodes (v) and weights (in lines) of partial-line segments.

        ``fine=False``: the rules of `_end_rules` (Gauss-Jacobi near a tangent).
        ``fine=True``: the midpoint rule after the substitution y - y_t ~ u^2
        at each tangent end (u (1 - u) ~ 1 - cos at both), which spaces the
        samples evenly in how far the boundary has moved across the line.
        Returns (samples per segment, v, w).
        """
        n = self.n
        ne = int(ss.sum())
        m = np.arange(ne, dtype=np.int64) - np.repeat(np.cumsum(ss) - ss, ss)
        mode_e = np.repeat(mode, ss)
        len_e = np.repeat(seg_len, ss)
        if fine:
            s_e = np.repeat(ss.astype(np.float64), ss)
            u = (m + 0.5) / s_e
            tau = u.copy()
            w = 1.0 / s_e
            for md, t_fn, w_fn in (
                (1, lambda u: u * u, lambda u: 2.0 * u),
                (2, lambda u: 1.0 - (1.0 - u) ** 2, lambda u: 2.0 * (1.0 - u)),
                (3, lambda u: 0.5 * (1.0 - np.cos(np.pi * u)), lambda u: 0.5 * np.pi * np.sin(np.pi * u)),
            ):
                sel = mode_e == md
                tau[sel] = t_fn(u[sel])
                w[sel] = w[sel] * w_fn(u[sel])
        else:
            ridx = np.repeat(self.rule_off[ss], ss) + m
            tau = self.rule_tau[mode_e, ridx]
            w = self.rule_w[mode_e, ridx]
        v = np.repeat(seg_a, ss) + len_e * tau
        v *= 2.0 / n
        v -= 1.0
        w *= len_e
        return ss, v, w

    # ----------------------------------------------------------------
    def _redo_ends(self, tb, kind, segs, redo, par):
        """Fine-rule sums minus first-pass sums, (C + 1, segments), of the partial lines `redo`."""
        loc = segs["loc"][redo]
        a = segs["a"][redo]
        ln = segs["len"][redo]
        mode = segs["mode"][redo]
        jrel = segs["jrel"][redo]
        ss = segs["ss"][redo]
        fine = np.clip(np.ceil(segs["sweep"][redo] / _END_FINE), ss, _END_MAX).astype(np.int64)
        nseg = loc.size
        store = np.zeros((self.c1, nseg))
        for rule_fine, counts, sign in ((True, fine, 1.0), (False, ss, -1.0)):
            e_cnt, v, w = self._segment_nodes(a, ln, mode, counts, fine=rule_fine)
            e_loc = np.repeat(loc, e_cnt)
            x0, x1 = self._interval(kind, v, *[np.take(p, e_loc) for p in par[:4]])
            base = np.take(par[4], e_loc) + np.repeat(jrel, e_cnt) * (self.n + 1)
            part = np.zeros((self.c1, nseg))
            self._accumulate(tb, x0, x1, base, w, np.cumsum(e_cnt) - e_cnt, np.arange(nseg), part)
            if sign > 0:
                store += part
            else:
                store -= part
        return store

    # ----------------------------------------------------------------
    def _interval(self, kind, v, dn, da, db, a, clip=True):
        """Texel coordinates x0 <= x1 of the cap's interval on lines at v.

        Clipped to the face, [0, n], or with ``clip=False`` to [-2 n, 3 n]
        (the unclipped ends, for the chord rule; an end at infinity is n or 0).
        The arrays v, dn, da, db are overwritten.
        """
        n = float(self.n)
        half = 0.5 * n
        lo_lim, hi_lim = (0.0, n) if clip else (-2.0 * n, 3.0 * n)
        k = db
        k *= v
        k += dn
        if self.hemisphere:
            # Half-space t.P >= 0: k + s da >= 0.
            if kind == 2:
                x1 = np.greater(k, 0.0).astype(np.float64)
                x1 *= n
                return np.zeros(k.shape), x1
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.divide(k, da, out=da)
            np.negative(r, out=r)
            r += 1.0
            r *= half
            x = np.fmin(np.fmax(r, lo_lim, out=r), hi_lim, out=r)
            if kind == 0:
                return x, np.full(k.shape, n)
            return np.zeros(k.shape), x
        c2 = self.c2
        u = np.multiply(v, v, out=v)
        u += 1.0
        kk = k * k
        cq = np.multiply(u, c2)
        np.subtract(kk, cq, out=cq)  # C = k^2 - c^2 (1 + v^2)
        u *= a
        u += kk
        u *= c2  # B^2 - A C = c^2 (k^2 + A (1 + v^2))
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.sqrt(u, out=u)  # NaN where the line misses the cone (bounded kind)
            b = np.multiply(k, da, out=da)
            np.copysign(q, b, out=q)
            q += b
            np.negative(q, out=q)
            r1 = np.divide(cq, q, out=cq)
            r2 = np.divide(q, a, out=q)
        if kind == 2:
            lo = np.fmin(r1, r2, out=kk)
            hi = np.fmax(r1, r2, out=r1)
        elif kind in (0, 3):
            lo = np.fmax(r1, r2, out=r1)
        else:
            hi = np.fmin(r1, r2, out=r1)
        if kind != 1 and kind != 4:
            lo += 1.0
            lo *= half
            x0 = np.fmin(np.fmax(lo, lo_lim, out=lo), hi_lim, out=lo)
        if kind != 0 and kind != 3:
            hi += 1.0
            hi *= half
            x1 = np.fmin(np.fmax(hi, lo_lim, out=hi), hi_lim, out=hi)
        if kind == 2:
            bad = k <= 0.0  # the other nappe's interval
            x1[bad] = x0[bad]
            np.maximum(x1, x0, out=x1)
        elif kind in (0, 3):
            if kind == 3:
                x0[k <= 0.0] = n
            x1 = np.full(x0.shape, n)
        else:
            if kind == 4:
                x1[k <= 0.0] = 0.0
            x0 = np.zeros(x1.shape)
        return x0, x1

    # ----------------------------------------------------------------
    def _accumulate(self, tb, x0, x1, base, wt, starts, seg_tex, sums, curv=(None, None)):
        """Add the lines' (weighted) sums over [x0, x1] to sums.

        Segment s of the lines (from starts[s] to starts[s + 1]) goes to texel
        seg_tex[s]. x0 and x1 are overwritten. curv: optional shifts (texels)
        of the two ends' fractional positions in the texels' weight terms
        (the curvature correction).
        """
        n = self.n
        i0 = x0.astype(np.int64)
        np.minimum(i0, n - 1, out=i0)
        i1 = x1.astype(np.int64)
        np.minimum(i1, n - 1, out=i1)
        f0 = np.subtract(x0, i0, out=x0)
        f1 = np.subtract(x1, i1, out=x1)
        i0 += base
        i1 += base
        # sum = (P[i1] - P[i0 + diff]) + W[i1] a1 + W[i0] a0 with diff = [i1 > i0],
        # a1 = f1, a0 = 1 - f0 if diff, else a1 = f1 - f0, a0 = 0: every term is
        # >= 0 for non-negative input (P is monotone along a line).
        diff = np.greater(i1, i0)
        same = ~diff
        a0 = np.subtract(1.0, f0)
        a0 *= diff
        f0 *= same
        f1 -= f0
        i0s = i0 + diff
        if curv[0] is not None:
            a0 -= curv[0]
        if curv[1] is not None:
            f1 += curv[1]
        if wt is not None:
            a0 *= wt
            f1 *= wt
        p1 = np.take(tb.tp, i1, axis=1, mode="clip")
        p1 -= np.take(tb.tp, i0s, axis=1, mode="clip")
        if wt is not None:
            p1 *= wt
        w = np.take(tb.tw, i1, axis=1, mode="clip")
        w *= f1
        p1 += w
        np.take(tb.tw, i0, axis=1, out=w, mode="clip")
        w *= a0
        p1 += w
        if (curv[0] is not None or curv[1] is not None) and self.nonneg:
            np.maximum(p1, 0.0, out=p1)  # a corrected sliver of a line
        seg = np.add.reduceat(p1, starts, axis=1)
        kt = sums.shape[1]
        for c in range(self.c1):
            sums[c] += np.bincount(seg_tex, weights=seg[c], minlength=kt)

    # ----------------------------------------------------------------
    def _chord(self, tb, kind, lo_edge, centre, hi_edge, base):
        """Sums (C + 1, rows) of rows integrated with the interval's ends moving across the row.

        lo_edge, centre, hi_edge: the unclipped (x0, x1) at the row's lower
        edge, centre and upper edge. The row's sum is mean_v F(x1(v)) -
        mean_v F(x0(v)) (F the row's prefix sum, interpolated, constant beyond
        the face). For an end moving from a to b the mean over the chord is
        (G(b) - G(a)) / (b - a), G = int F (from Q, P, W), exact for
        a straight boundary however many columns it crosses; the boundary's
        curvature adds -(2/3) delta F' with delta = (a + b) / 2 - x(centre)
        (the parabola through the three points), F' taken as
        (F(b) - F(a)) / (b - a). Ends that move less than `_CHORD_MIN` texels
        use the trapezoid (F(a) + F(b)) / 2 with the same correction, F' = W(b)
        (G's differences lose ~ eps n P / (b - a) to cancellation).
        """
        n = self.n
        c1 = self.c1
        m = base.size
        acc = np.zeros((c1, m))
        moving = []
        if kind in (0, 3):  # x1 = n: mean F = P[n]
            acc += np.take(tb.tp, base + n, axis=1, mode="clip")
            moving.append((0, -1.0))
        elif kind in (1, 4):  # x0 = 0: mean F = 0
            moving.append((1, 1.0))
        else:
            moving = [(1, 1.0), (0, -1.0)]
        coef = np.empty((3, 1, m))
        for end, sign in moving:
            a = lo_edge[end]
            b = hi_edge[end]
            d = b - a
            big = np.abs(d) >= _CHORD_MIN
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.divide(sign, d)
            inv[~big] = 0.0
            delta = a + b
            delta *= 0.5
            delta -= centre[end]
            kappa = (-2.0 / 3.0) * delta * inv  # curvature, on F(b) - F(a)
            half = np.where(big, 0.0, 0.5 * sign)
            for x, s_g in ((b, 1.0), (a, -1.0)):
                xc = np.clip(x, 0.0, n)
                i = np.minimum(xc.astype(np.int64), n - 1)
                f = xc - i
                e = np.subtract(x, xc, out=xc)
                cg = inv if s_g > 0 else -inv  # coefficient of G(x)
                cf = kappa + half if s_g > 0 else half - kappa  # coefficient of F(x)
                # G(x) = Q + (f + e) P + (f^2 / 2 + e f) W;  F(x) = P + f W
                coef[0, 0] = cg
                np.multiply(cg, f + e, out=coef[1, 0])
                coef[1, 0] += cf
                t = 0.5 * f
                t += e
                t *= cg
                t += cf
                np.multiply(t, f, out=coef[2, 0])
                if s_g > 0:
                    coef[2, 0] -= (2.0 / 3.0) * sign * np.where(big, 0.0, delta)
                i += base
                g = tb.gather_qpw(i)
                g *= coef
                acc += g[0]
                acc += g[1]
                acc += g[2]
        if self.nonneg:
            np.maximum(acc, 0.0, out=acc)  # mathematically >= 0; rounding of G
        return acc


# --------------------------------------------------------------------------
# public entry point
# --------------------------------------------------------------------------


def _start(faces: np.ndarray, where: np.ndarray | None, progress: ProgressCallback | None) -> tuple[np.ndarray, np.ndarray]:
    """The output (a float64 C-order copy of `faces`) and the selected texels; reports 0 (and 1 if none)."""
    # C order: the tiles are written through out.reshape(...), which must be a view
    out = np.array(faces, dtype=np.float64, copy=True, order="C")
    texels = _selected(where, faces.shape[1])
    report(progress, 0.0)
    if texels.size == 0:
        report(progress, 1.0)
    return out, texels


def _chunks(texels: np.ndarray, n: int, alpha_deg: float, subrows: int) -> list[np.ndarray]:
    """Split the output texels (sorted flat indices) into square tiles of a face.

    The tile edge depends on (N, alpha, subrows) only, never on the thread
    count, so the result is the same however the tiles are scheduled. Square
    tiles keep the rows that one chunk reads few and its reads along each row
    close together (the caps of neighbouring texels overlap).
    """
    theta = math.radians(alpha_deg) / 2.0
    rows = n * min(1.5 * math.tan(min(theta, 1.5)) + 0.02, 5.0)
    per_texel = rows + 6.0 * subrows + 4.0
    edge = int(min(max(math.sqrt(_CHUNK_ELEMENTS / per_texel), 1.0), n))
    nt = -(-n // edge)
    face = texels // (n * n)
    row = (texels // n) % n
    col = texels % n
    tile = (face * nt + row // edge) * nt + col // edge
    order = np.argsort(tile, kind="stable")
    tile = tile[order]
    cuts = np.flatnonzero(np.diff(tile)) + 1
    return np.split(texels[order], cuts)


def exact_filter(
    faces: np.ndarray,
    alpha_deg: float,
    *,
    subrows: int = DEFAULT_SUBROWS,
    threads: int | None = None,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
    _interior_subrows: int = 1,
    _end_rule: str = "gauss",
    _sweep: float | None = _END_SWEEP,
    _steep: float | None = _STEEP,
    _tol: float = _CHORD_TOL,
) -> np.ndarray:
    """Blur a cube map with the continuous uniform cap filter (the "exact" method).

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float64
        Validated input cube (the caller validates and casts); not modified.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180]; the cap's half-angle
        is alpha / 2 (180 is the hemisphere).
    subrows : int, optional
        Least number of samples in a partial line at the ends of a cap's
        footprint (more are taken where the boundary sweeps several texels);
        default `DEFAULT_SUBROWS`.
    threads : int, optional
        Worker threads; None means ``os.cpu_count()``. The result does not
        depend on it.
    where : (6, N, N) ndarray of bool, optional
        Output texels to compute; the others keep the input's value.
    progress : callable, optional
        Called with the fraction done between tiles (`cubefilt_core.progress`);
        returning False raises `Cancelled`.

    Returns
    -------
    (6, N, N, C) ndarray of float64
        ``B(t) = (1/|cap|) int_cap L`` for every (selected) texel direction t.

    Raises
    ------
    InvalidCubeError
        If alpha_deg, subrows, threads or where is out of range.
    Cancelled
        If `progress` asks to stop.

    Other parameters
    ----------------
    _interior_subrows, _end_rule, _sweep, _steep, _tol
        Quadrature knobs for measurements (see the module's docstring).

    Notes
    -----
    Conventions: `cubefilt_core.geometry`. Accuracy and cost: this module's
    docstring.
    """
    if not (0.0 < alpha_deg <= 180.0):
        raise InvalidCubeError(f"alpha_deg must be in (0, 180]; got {alpha_deg}.")
    threads = _check_threads(subrows, threads)
    n = faces.shape[1]
    out, texels = _start(faces, where, progress)
    if texels.size == 0:
        return out
    filt = _Filter(out, float(alpha_deg), subrows, _interior_subrows, _end_rule, _sweep, _steep, _tol)
    chunks = _chunks(texels, n, float(alpha_deg), subrows)
    _run_tiles(filt.run_chunk, chunks, out.reshape(6 * n * n, faces.shape[3]), threads, progress)
    return out


def exact_multi_filter(
    faces: np.ndarray,
    alphas_deg: Sequence[float],
    combine: Callable[[np.ndarray], np.ndarray],
    *,
    subrows: int = DEFAULT_SUBROWS,
    threads: int | None = None,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Several caps around every output texel in one pass, combined per texel.

    The prefix-sum tables, quadrature rules and texel directions are built
    once and shared by all the angles (`_Filter.with_angle`); each tile of
    output texels is evaluated for every angle in turn, and `combine` turns
    the caps' integrals into the output values. For the lens profiles
    (`cubefilt_core.profiles`), several nested disks.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float64
        Validated input cube; not modified.
    alphas_deg : sequence of float
        Full cone opening angles in degrees, each in (0, 180].
    combine : callable
        ``combine(sums) -> values``: sums is a (K, C + 1, M) float64 array
        for K = len(alphas_deg) caps and M output texels, rows 0 .. C - 1 the
        integral of L over the cap (radiance x steradian) and row C the cap's
        solid angle as summed (steradian), both exactly as `exact_filter`
        forms them (its result is ``sums[k, :C] / sums[k, C]``); values is
        (M, C). It is called from worker threads, once per tile.
    subrows, threads, where, progress
        As in `exact_filter`; the tiles are sized for the largest angle, and
        the result does not depend on the thread count.

    Returns
    -------
    (6, N, N, C) ndarray of float64
        ``combine`` of every (selected) texel; the others keep the input's value.

    Raises
    ------
    InvalidCubeError
        If an angle, subrows, threads or where is out of range.
    Cancelled
        If `progress` asks to stop.
    """
    alphas = [float(a) for a in alphas_deg]
    if not alphas or not all(0.0 < a <= 180.0 for a in alphas):
        raise InvalidCubeError(f"alphas_deg must be one or more angles in (0, 180]; got {list(alphas_deg)!r}.")
    threads = _check_threads(subrows, threads)
    n = faces.shape[1]
    out, texels = _start(faces, where, progress)
    if texels.size == 0:
        return out
    first = _Filter(out, alphas[0], subrows, 1, "gauss", _END_SWEEP, _STEEP, _CHORD_TOL)
    filters = [first] + [first.with_angle(a) for a in alphas[1:]]

    def run(texels_chunk: np.ndarray) -> np.ndarray:
        return combine(np.stack([f.chunk_sums(texels_chunk) for f in filters]))

    chunks = _chunks(texels, n, max(alphas), subrows)
    _run_tiles(run, chunks, out.reshape(6 * n * n, faces.shape[3]), threads, progress)
    return out


def _check_threads(subrows: object, threads: object) -> int:
    """Validate `subrows` and `threads`; returns the thread count (None: all cores)."""
    if isinstance(subrows, bool) or not isinstance(subrows, (int, np.integer)) or subrows < 1:
        raise InvalidCubeError(f"subrows must be an integer >= 1; got {subrows!r}.")
    if threads is None:
        threads = os.cpu_count() or 1
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InvalidCubeError(f"threads must be None or an integer >= 1; got {threads!r}.")
    return int(threads)


def _selected(where: np.ndarray | None, n: int) -> np.ndarray:
    """Sorted flat indices of the output texels to compute (all, or those of `where`)."""
    if where is None:
        return np.arange(6 * n * n, dtype=np.int64)
    where = np.asarray(where, dtype=bool)
    if where.shape != (6, n, n):
        raise InvalidCubeError(f"where must have shape (6, {n}, {n}); got {where.shape}.")
    return np.flatnonzero(where)


def _run_tiles(
    work: Callable[[np.ndarray], np.ndarray],
    chunks: list[np.ndarray],
    flat: np.ndarray,
    threads: int,
    progress: ProgressCallback | None,
) -> None:
    """Write ``work(chunk)`` into the rows `chunk` of `flat` for every tile, on `threads` threads."""
    total = len(chunks)
    if threads == 1 or total == 1:
        for i, ch in enumerate(chunks):
            flat[ch] = work(ch)
            report(progress, (i + 1) / total)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futures = [pool.submit(work, ch) for ch in chunks]
        try:
            for i, (ch, fut) in enumerate(zip(chunks, futures)):
                flat[ch] = fut.result()
                report(progress, (i + 1) / total)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
