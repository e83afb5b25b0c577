"""The cap kernels of the equirect engine: one output row's weights over the input rows, exactly.

Measure longitude in pixels from the output pixel's centre; the cap meets the
circle of latitude asin(s) in ``[-d(s), d(s)]``, ``d = Delta W / 2 pi`` with
``cos Delta = (cos theta - sin(phi_i) s) / (cos(phi_i) sqrt(1 - s^2))`` (the
spherical law of cosines; phi_i the output row's latitude), and pixel m
covers ``[m - 1/2, m + 1/2]``. The DFT
of the overlaps, ``E(d, nu) = sum_m |[m - 1/2, m + 1/2] & [-d, d]| e^{-2 pi i nu m / W}``,
is piecewise linear in d between the knots ``p_0 = 0, p_k = k - 1/2`` with the
value ``T_k = D_{k-1}(nu)`` at knot k (``T_0 = 0``; ``D_n`` is the DFT of the
box |m| <= n, `dirichlet`). As ``d omega = ds dlambda``,
``w^_ir = int_{row r} E(d(s)) ds``: each stretch of s over which d stays
between two knots adds to those knots' coefficients the integrals of their
hat functions, from its length and ``int d ds``. `row_kernel` parametrises the
cap's boundary by its azimuth psi about the centre (which turns the square-root
ends of d(s) into smooth functions), splits it where it crosses a row edge or
a knot, and integrates ``d`` over each piece by 5-point Gauss-Legendre. Where
the whole ring at s lies in the cap (the cap holds a pole), ``E = W delta_nu0``.
Nothing is sampled: the result is the continuous cap mean to about 1e-9
relative (tested against an independent brute force). Measurements:
docs/equirect.md.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..profiles import UNIFORM, Profile

__all__ = ["RowKernel", "dirichlet", "profile_kernel", "row_kernel", "unchanged_rows"]

#: Gauss-Legendre rule for ``int d ds`` on each piece of the cap's boundary (nodes on [-1, 1]).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)

#: The boundary is also split at this many equal steps of its azimuth, so that
#: no piece is long enough for the 5-point rule to lose accuracy.
_AZIMUTH_STEPS = 16


class RowKernel(NamedTuple):
    """The cap kernel of one output row: coefficients on the Dirichlet basis, sparse.

    Attributes
    ----------
    first_row : int
        The first input row the cap reaches.
    rows : (P,) ndarray of int64
        Input row of each coefficient, counted from `first_row`.
    knots : (P,) ndarray of int64
        Knot k >= 1 of each coefficient (it multiplies ``T_k = D_{k-1}``).
    values : (P,) ndarray of float64
        The coefficients (pixels of longitude x sin(latitude)).
    ring : (R,) ndarray of float64
        For each input row from `first_row`, the length in sin(latitude) of
        its part whose whole ring lies in the cap (multiplies ``W delta_nu0``).
    """

    first_row: int
    rows: np.ndarray
    knots: np.ndarray
    values: np.ndarray
    ring: np.ndarray

    @property
    def count(self) -> int:
        """Input rows the kernel spans."""
        return self.ring.size

    def weight(self, width: int) -> float:
        """The kernel's total weight ``sum_r w^_ir(0) = |cap| W / (2 pi)`` (``T_k(0) = 2k - 1``)."""
        return float(self.values @ (2.0 * self.knots - 1.0) + self.ring.sum() * width)

    def mirrored(self, height: int) -> "RowKernel":
        """The kernel of the row mirrored about the equator (output row i -> H - 1 - i)."""
        first = height - self.first_row - self.count
        return RowKernel(first, self.count - 1 - self.rows, self.knots, self.values, self.ring[::-1].copy())


def _coo(rows: np.ndarray, knots: np.ndarray, values: np.ndarray, count: int) -> tuple[np.ndarray, ...]:
    """Sum duplicate (row, knot) entries; drop knot 0 (``T_0 = 0``) and zeros. Sorted by row, then knot."""
    keep = knots > 0
    rows, knots, values = rows[keep], knots[keep], values[keep]
    span = int(knots.max()) + 1 if knots.size else 1
    keys, inverse = np.unique(rows * span + knots, return_inverse=True)
    sums = np.bincount(inverse, weights=values, minlength=keys.size)
    nonzero = sums != 0.0
    keys, sums = keys[nonzero], sums[nonzero]
    return keys // span, keys % span, sums


def _sin_difference(top: np.ndarray | float, bottom: np.ndarray | float) -> np.ndarray:
    """``sin(top) - sin(bottom)`` without cancellation (latitudes in radians)."""
    return 2.0 * np.cos(0.5 * (top + bottom)) * np.sin(0.5 * (top - bottom))


def row_kernel(row: int, height: int, width: int, theta: float) -> RowKernel:
    """The exact cap kernel of output row `row` of an equirect, for half-angle `theta` (radians).

    Parameters
    ----------
    row : int
        Output row, 0 .. height - 1 (latitude ``pi/2 - (row + 1/2) pi / height``).
    height, width : int
        Image size (the filter uses width == 2 height).
    theta : float
        Cap half-angle in radians, in (0, pi / 2] (alpha up to 180 degrees).

    Returns
    -------
    RowKernel
        Coefficients for the input rows the cap reaches (module docstring);
        the pixel weights they stand for are all >= 0.
    """
    lat = math.pi / 2.0 - (row + 0.5) * math.pi / height
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    sin_t, cos_t = math.sin(theta), math.cos(theta)
    one_minus_cos_t = 2.0 * math.sin(0.5 * theta) ** 2
    radius = cos_lat * sin_t  # on the boundary, s = sin_lat cos_t + radius cos(psi)
    step = math.pi / height
    per_radian = width / (2.0 * math.pi)
    north = math.pi / 2.0 - lat <= theta  # the cap holds the pole
    south = math.pi / 2.0 + lat <= theta
    # latitudes of the boundary circle's top and bottom
    top = lat + theta if lat + theta <= math.pi / 2.0 else math.pi - lat - theta
    bottom = lat - theta if lat - theta >= -math.pi / 2.0 else -math.pi - (lat - theta)
    top_row = min(height - 1, int(math.floor((math.pi / 2.0 - top) / step)))

    def azimuth(latitude: np.ndarray) -> np.ndarray:
        # cos(psi) = (sin(latitude) - sin_lat cos_t) / radius, the numerator without cancellation
        num = _sin_difference(latitude, lat) + sin_lat * one_minus_cos_t
        return np.arccos(np.clip(num / radius, -1.0, 1.0))

    def half_width(psi: np.ndarray) -> np.ndarray:
        # longitude of the boundary point at azimuth psi (from north), in [0, pi]
        return np.arctan2(sin_t * np.sin(psi), cos_lat * cos_t - sin_lat * sin_t * np.cos(psi))

    edges = math.pi / 2.0 - np.arange(top_row + 1, height) * step
    edge_psi = azimuth(edges[edges > bottom])  # increasing: the rows' order from the top
    breaks = [np.linspace(0.0, math.pi, _AZIMUTH_STEPS + 1), edge_psi]
    # knots p_k = k - 1/2 below the largest half-width d_max
    d_max = width / 2.0 if north or south else per_radian * math.asin(min(1.0, sin_t / cos_lat))
    knots = int(math.ceil(d_max + 0.5)) - 1
    if knots >= 1:
        lam = (np.arange(1, knots + 1) - 0.5) / per_radian
        # half_width(psi) = lam  <=>  a sin(psi) + b cos(psi) = cos_lat cos_t sin(lam)
        a = sin_t * np.cos(lam)
        b = sin_lat * sin_t * np.sin(lam)
        phase = np.arctan2(b, a)
        with np.errstate(divide="ignore", invalid="ignore"):  # a = b = 0: no crossing (NaN, dropped)
            q = np.arcsin(np.clip(cos_lat * cos_t * np.sin(lam) / np.hypot(a, b), -1.0, 1.0))
        for psi in (q - phase, math.pi - q - phase):
            psi = np.mod(psi, 2.0 * math.pi)
            breaks.append(psi[psi <= math.pi])
    psi = np.unique(np.concatenate(breaks))
    lo, hi = psi[:-1], psi[1:]
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    nodes = mid[:, None] + half[:, None] * _GL_NODES
    # int d ds = per_radian * radius * int half_width(psi) sin(psi) dpsi over the piece
    d_integral = (per_radian * radius) * half * np.einsum("pq,q->p", half_width(nodes) * np.sin(nodes), _GL_WEIGHTS)
    length = (2.0 * radius) * np.sin(mid) * np.sin(half)  # s(lo) - s(hi)
    segment = np.clip(np.floor(per_radian * half_width(mid) + 0.5), 0, width // 2).astype(np.int64)
    p0 = np.maximum(segment - 0.5, 0.0)
    upper = np.clip((d_integral - p0 * length) / (segment + 0.5 - p0), 0.0, length)  # hat of knot k + 1
    piece_rows = np.minimum(top_row + np.searchsorted(edge_psi, mid), height - 1)
    ring_rows: list[int] = []
    ring_lengths: list[float] = []
    if north:
        for r in range(0, top_row + 1):
            ring_rows.append(r)
            ring_lengths.append(
                float(_sin_difference(math.pi / 2.0 - r * step, max(math.pi / 2.0 - (r + 1) * step, top)))
            )
    if south:
        for r in range(max(0, int(math.floor((math.pi / 2.0 - bottom) / step))), height):
            upper_lat, lower_lat = min(math.pi / 2.0 - r * step, bottom), math.pi / 2.0 - (r + 1) * step
            if upper_lat > lower_lat:
                ring_rows.append(r)
                ring_lengths.append(float(_sin_difference(upper_lat, lower_lat)))
    first = int(min(piece_rows.min(), min(ring_rows, default=height)))
    last = int(max(piece_rows.max(), max(ring_rows, default=-1)))
    ring = np.zeros(last - first + 1)
    np.add.at(ring, np.asarray(ring_rows, dtype=np.int64) - first, ring_lengths)
    rel = piece_rows - first
    coo = _coo(np.concatenate([rel, rel]), np.concatenate([segment, segment + 1]),
               np.concatenate([length - upper, upper]), ring.size)
    return RowKernel(first, *coo, ring)


def profile_kernel(row: int, height: int, width: int, alpha_deg: float, profile: Profile = UNIFORM) -> RowKernel:
    """The kernel of output row `row` for a lens profile at full angle `alpha_deg` (degrees).

    The uniform profile is `row_kernel` itself; any other is
    ``sum_j (u_j - u_{j+1}) disk_j`` over its nested disks (`Profile.disks`,
    summation by parts), which weights each pixel by the ring weights times
    its exact solid angle in each ring (>= 0 for weights >= 0).
    """
    if profile.is_uniform:
        return row_kernel(row, height, width, math.radians(alpha_deg) / 2.0)
    alphas, band_weights = profile.disks(alpha_deg)
    disks = [row_kernel(row, height, width, math.radians(a) / 2.0) for a in alphas]
    factors = band_weights - np.append(band_weights[1:], 0.0)
    first = min(k.first_row for k in disks)
    count = max(k.first_row + k.count for k in disks) - first
    ring = np.zeros(count)
    for factor, kern in zip(factors, disks):
        ring[kern.first_row - first : kern.first_row - first + kern.count] += factor * kern.ring
    coo = _coo(np.concatenate([k.rows + (k.first_row - first) for k in disks]),
               np.concatenate([k.knots for k in disks]),
               np.concatenate([f * k.values for f, k in zip(factors, disks)]), count)
    return RowKernel(first, *coo, ring)


def unchanged_rows(height: int, width: int, theta: float) -> np.ndarray:
    """(height,) bool: rows where every output pixel's cap lies inside its own pixel (the blur is the input).

    The cap around a pixel centre stays in the pixel when theta is at most the
    angle to the pixel's nearest edge: half the row's height, or the distance
    ``asin(cos(lat) sin(pi / W))`` to the meridians bounding it.
    """
    lat = np.pi / 2.0 - (np.arange(height) + 0.5) * np.pi / height
    to_meridian = np.arcsin(np.cos(lat) * math.sin(math.pi / width))
    return theta <= np.minimum(0.5 * math.pi / height, to_meridian)


def dirichlet(knots: np.ndarray, width: int) -> np.ndarray:
    """The basis ``T_k(nu) = D_{k-1}(nu)`` at knots k >= 1, for nu = 0 .. width / 2: (len(knots), W/2 + 1).

    ``D_n(nu) = sin((2n + 1) pi nu / W) / sin(pi nu / W)`` is the DFT of the box
    |m| <= n (``2n + 1`` at nu = 0). The numerator is read from ``sin(pi m / W)``
    at ``m = (2n + 1) nu mod 2W``, an exact integer reduction, so large k lose nothing.
    """
    nu = np.arange(width // 2 + 1, dtype=np.int64)
    sines = np.sin(np.pi * np.arange(2 * width) / width)
    inverse = np.zeros(nu.size)
    inverse[1:] = 1.0 / sines[1 : nu.size]
    odd = 2 * np.asarray(knots, dtype=np.int64) - 1
    out = sines[(odd[:, None] * nu[None, :]) % (2 * width)] * inverse
    out[:, 0] = odd
    return out
