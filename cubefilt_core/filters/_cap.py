"""Where a spherical cap meets a cube face: conservative texel ranges.

Used by the filters to visit, per output texel (or tile of texels), only the
part of each input face the cap can reach.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import FACE_FRAMES
from ._exact_geometry import axis_extent

#: A texel centre is in the cone when ``t . d >= cos(theta) - INCLUSION_TOLERANCE``.
#: Centres exactly on the cone's edge occur (at alpha = 90 or 180 degrees texel
#: centres with rational face coordinates can sit exactly at the angle theta);
#: they belong to the closed cone, and the tolerance keeps rounding of t . d
#: from splitting such ties differently in different filters. Dot products of
#: distinct texel directions that are not tied differ from cos(theta) by far more.
INCLUSION_TOLERANCE = 1e-12

#: Half-angle of the cone from a face's normal through its corners: a face lies
#: within acos(1/sqrt(3)) of its normal.
_FACE_HALF_ANGLE = math.acos(1.0 / math.sqrt(3.0))


def _axis_range(cn: np.ndarray, ca: np.ndarray, sin_phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range of the face coordinate along one axis over a cap, clipped to [-1, 1].

    The directions with face coordinate s form the plane through the origin
    with normal ``a - s n``; the cap (centre c, half-angle phi) meets it iff
    ``(c.a - s c.n)^2 <= sin^2(phi) (1 + s^2)``, a quadratic in s
    (`axis_extent`). When the cap lies in front of the face (c.n > sin phi)
    the solutions are the interval between the roots; otherwise the cap
    reaches the face's horizon and the range is conservatively the whole face.

    Parameters
    ----------
    cn, ca : (M,) ndarray
        c.n and c.a for each cap.
    sin_phi : (M,) ndarray
        Sine of each cap's half-angle, 1 for caps of half-angle >= 90 degrees.

    Returns
    -------
    lo, hi : (M,) ndarray of float64 in [-1, 1]; lo > hi where no s qualifies.
    """
    s2 = sin_phi * sin_phi
    front = (cn * cn - s2 > 0) & (cn > 0)
    lo, hi = axis_extent(cn, ca, s2)
    lo = np.where(front, lo, -1.0)
    hi = np.where(front, hi, 1.0)
    return np.maximum(lo, -1.0), np.minimum(hi, 1.0)


def cap_texel_ranges(
    centres: np.ndarray, half_angles: np.ndarray, face: int, n: int, margin: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Texel index ranges of a face whose centres may lie in each cap.

    Parameters
    ----------
    centres : (M, 3) ndarray of float64
        Unit cap centres.
    half_angles : (M,) ndarray or float
        Cap half-angles in radians, in [0, pi]; a cap wider than a hemisphere
        gets the whole range of every face it can reach.
    face : int
        Input face index (`Face`).
    n : int
        Face size.
    margin : float
        Widening of the range in face units, so rounding never drops a texel.

    Returns
    -------
    touches : (M,) bool
        False where the cap certainly misses the face.
    col0, col1, row0, row1 : (M,) int64
        Inclusive column and row ranges (valid where `touches`).
    """
    normal, axis_s, axis_t = FACE_FRAMES[face]
    half_angles = np.broadcast_to(np.asarray(half_angles, dtype=np.float64), centres.shape[:1])
    cn = centres @ normal
    sin_phi = np.sin(np.minimum(half_angles, np.pi / 2))
    s_lo, s_hi = _axis_range(cn, centres @ axis_s, sin_phi)
    t_lo, t_hi = _axis_range(cn, centres @ axis_t, sin_phi)
    reach = np.cos(np.minimum(half_angles + _FACE_HALF_ANGLE, np.pi))
    touches = (cn > reach - margin) & (s_lo <= s_hi + margin) & (t_lo <= t_hi + margin)
    # texel i has its centre at 2 (i + 0.5) / n - 1
    col0 = np.ceil((s_lo - margin + 1.0) * 0.5 * n - 0.5)
    col1 = np.floor((s_hi + margin + 1.0) * 0.5 * n - 0.5)
    row0 = np.ceil((t_lo - margin + 1.0) * 0.5 * n - 0.5)
    row1 = np.floor((t_hi + margin + 1.0) * 0.5 * n - 0.5)
    col0 = np.clip(col0, 0, n - 1).astype(np.int64)
    col1 = np.clip(col1, 0, n - 1).astype(np.int64)
    row0 = np.clip(row0, 0, n - 1).astype(np.int64)
    row1 = np.clip(row1, 0, n - 1).astype(np.int64)
    touches &= (col0 <= col1) & (row0 <= row1)
    return touches, col0, col1, row0, row1
