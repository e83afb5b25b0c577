"""БМ, the adaptive block method (paper section on БМ), exact to ФУМ.

Each face carries a quadtree of block sums of ``Omega * L`` and ``Omega``
(blocks of 2^l x 2^l texels, l from `lower` to `upper`). For an output
direction t each block S is classified against the cone D of half-angle theta:

- H0, disjoint: no point of S is within theta of t. Skipped.
- H2, inside: all four corners of S are in D; since D meets the face plane in a
  convex set (theta <= 90 degrees), all of S is, so its block sum is added.
- H1, partial: split into its four children; at the lower level the block's
  texels are tested one by one exactly as in ФУМ.

H2 holds only texels whose centres lie in D, and H0 only texels whose centres
do not, so the result equals `angular_filter` up to float rounding.

The H0 test is exact, not the paper's. The paper projects t onto the block
with the 1-D optimum along each axis from the block centre c,
``u* = (<c,t><c,a> - <a,t>) / (<a,t><c,a> - <c,t>)``, clamped; that point is not
always the block point nearest to t, and about 1 in 1400 blocks near the
kernel's edge it calls H0 still holds texel centres in D (`cubefilt_core.geometry`). Here the
greatest cosine between t and the block is found exactly: the cosine of the
angle between t and a point P of the face plane has, on the plane, its only
maximum at P parallel to t, so over the block it is either 1 (t projects into
the block) or attained on the boundary; on an edge ``P(u) = p0 + u d`` the
derivative of ``t.P / |P|`` vanishes where ``(t.d)|P|^2 = (t.P)(P.d)``, which is
linear in u (the paper's formula, applied to an edge):

    u* = ((t.p0)(p0.d) - (t.d)|p0|^2) / ((t.d)(p0.d) - (t.p0)|d|^2),

so the edge maximum is at the clamped u* or an end point.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidCubeError
from ..geometry import FACE_FRAMES, face_directions, texel_solid_angles
from ..progress import ProgressCallback, report
from ._cap import INCLUSION_TOLERANCE, cap_texel_ranges

#: Lowest block level (blocks of 2^3 = 8 texels): the paper found smaller
#: blocks did not pay, and so did we. Seconds for the whole cube, forest.exr,
#: N = 128, float64, on the 2-core development machine (one run, others busy):
#:
#:     (lower, upper)   (2,2) (2,3) (2,4) (3,3) (3,4) (4,4)
#:     alpha = 15        3.2   4.0   4.8   2.5   3.3   4.5
#:     alpha = 25        8.6   7.2   8.4   5.2   6.2   8.8
DEFAULT_LOWER_LEVEL = 3

_CHUNK = 1024  # output texels classified together


def default_levels(n: int, alpha_deg: float) -> tuple[int, int]:
    """Adaptive (lower, upper) block levels for face size n and angle alpha.

    The upper level is the largest block not wider than the cap radius at a face
    centre, ``r = (n / 2) tan(alpha / 2)`` texels, so top-level blocks start
    mostly H1 or H2 rather than H0; the lower level is 8 x 8 blocks (or the
    upper level if that is smaller).
    """
    top = max(0, math.ceil(math.log2(max(n, 1))))
    radius = n / 2.0 * math.tan(math.radians(min(alpha_deg, 178.0)) / 2.0)
    lower = min(DEFAULT_LOWER_LEVEL, top)
    upper = int(np.clip(math.floor(math.log2(max(radius, 1.0))), lower, top))
    return lower, upper


def block_max_cosine(
    t: np.ndarray, face: np.ndarray, s0: np.ndarray, s1: np.ndarray, v0: np.ndarray, v1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Greatest and least corner cosines, and the exact greatest cosine, t vs block.

    Parameters
    ----------
    t : (P, 3) ndarray of float64
        Unit directions.
    face : (P,) ndarray of int
        Face of each block.
    s0, s1, v0, v1 : (P,) ndarray of float64
        Block extent in face coordinates, s0 < s1, v0 < v1.

    Returns
    -------
    max_cos : (P,) ndarray
        max over the block rectangle of cos(angle(t, P)), exact.
    min_corner_cos : (P,) ndarray
        min over the four corners of cos(angle(t, corner)).
    """
    frames = FACE_FRAMES[face]
    normal, axis_s, axis_t = frames[:, 0], frames[:, 1], frames[:, 2]
    tn = np.einsum("pk,pk->p", t, normal)
    ta = np.einsum("pk,pk->p", t, axis_s)
    tb = np.einsum("pk,pk->p", t, axis_t)
    # all quantities in face coordinates: P = n + s a + v b, |P|^2 = 1 + s^2 + v^2
    corners_s = np.stack([s0, s1, s1, s0], axis=1)
    corners_v = np.stack([v0, v0, v1, v1], axis=1)
    dot = tn[:, None] + corners_s * ta[:, None] + corners_v * tb[:, None]
    norm2 = 1.0 + corners_s**2 + corners_v**2
    corner_cos = dot / np.sqrt(norm2)
    max_cos = corner_cos.max(axis=1)
    # edges k -> k+1: p0 = corner k, d = corner k+1 - corner k
    ds = np.roll(corners_s, -1, axis=1) - corners_s
    dv = np.roll(corners_v, -1, axis=1) - corners_v
    t0 = dot
    td = ds * ta[:, None] + dv * tb[:, None]
    a = norm2
    b = corners_s * ds + corners_v * dv
    c = ds**2 + dv**2
    den = td * b - t0 * c
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.clip(np.where(den != 0, (t0 * b - td * a) / den, 0.0), 0.0, 1.0)
    edge_cos = (t0 + u * td) / np.sqrt(a + 2.0 * u * b + u * u * c)
    max_cos = np.maximum(max_cos, edge_cos.max(axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        ps = ta / tn
        pv = tb / tn
    inside = (tn > 0) & (ps >= s0) & (ps <= s1) & (pv >= v0) & (pv <= v1)
    max_cos = np.where(inside, 1.0, max_cos)
    return max_cos, corner_cos.min(axis=1)


def _expand(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts (M,): the owner index and the rank within the owner of each item."""
    owner = np.repeat(np.arange(counts.size), counts)
    starts = np.cumsum(counts) - counts
    return owner, np.arange(owner.size) - starts[owner]


def block_filter(
    faces: np.ndarray,
    alpha_deg: float,
    *,
    lower: int | None = None,
    upper: int | None = None,
    where: np.ndarray | None = None,
    stats: dict | None = None,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Adaptive block-method (БМ) filter; equals `angular_filter` to rounding.

    The cube filter interface of `cubefilt_core.filters` (faces, alpha_deg,
    where, progress; a new float64 cube), and:

    lower, upper : int, optional
        Lowest and highest quadtree level (block edge 2^level texels); default
        from `default_levels`.
    stats : dict, optional
        Filled with the block counts: ``levels`` (lower, upper), ``h0``, ``h1``,
        ``h2`` (lists, one count per level from upper down) and ``h1_share``,
        the share of classified blocks that were partial (the paper's figure of
        merit).
    """
    n, channels = faces.shape[1], faces.shape[3]
    theta = math.radians(alpha_deg) / 2.0
    cos_theta = math.cos(theta) - INCLUSION_TOLERANCE  # closed cone, see _cap
    d_lower, d_upper = default_levels(n, alpha_deg)
    top_level = max(0, math.ceil(math.log2(n)))
    lower = d_lower if lower is None else int(lower)
    upper = max(lower, d_upper) if upper is None else int(upper)
    if not 0 <= lower <= upper <= top_level:
        raise InvalidCubeError(
            f"block levels must satisfy 0 <= lower <= upper <= {top_level} (ceil(log2 N) for N = {n}); "
            f"got lower={lower}, upper={upper}."
        )
    dirs = face_directions(n)
    omega = texel_solid_angles(n)
    weighted = faces * omega[None, :, :, None]

    # block sums, level 0 padded with zeros to a multiple of the top block
    top = 1 << upper
    padded_n = -(-n // top) * top
    sums_w = np.zeros((6, padded_n, padded_n, channels))
    sums_o = np.zeros((6, padded_n, padded_n))
    sums_w[:, :n, :n] = weighted
    sums_o[:, :n, :n] = omega
    pyramid_w, pyramid_o = {0: sums_w}, {0: sums_o}
    for level in range(1, upper + 1):
        m = padded_n >> level
        pyramid_w[level] = pyramid_w[level - 1].reshape(6, m, 2, m, 2, channels).sum(axis=(2, 4))
        pyramid_o[level] = pyramid_o[level - 1].reshape(6, m, 2, m, 2).sum(axis=(2, 4))

    # texels of each lower-level block, contiguous: (6, m, m, B*B, ...)
    size = 1 << lower
    m = padded_n >> lower
    padded_dirs = np.zeros((6, padded_n, padded_n, 3))
    padded_dirs[:, :n, :n] = dirs

    def by_leaf(a: np.ndarray) -> np.ndarray:
        a = a.reshape((6, m, size, m, size) + a.shape[3:])
        return np.ascontiguousarray(np.moveaxis(a, 3, 2)).reshape((6, m, m, size * size) + a.shape[5:])

    leaf_dirs, leaf_w, leaf_o = by_leaf(padded_dirs), by_leaf(sums_w), by_leaf(sums_o)

    counts = {k: [0] * (upper - lower + 1) for k in ("h0", "h1", "h2")}
    out = faces.copy()
    targets = np.arange(6 * n * n) if where is None else np.flatnonzero(where.reshape(-1))
    all_dirs = dirs.reshape(-1, 3)
    for start in range(0, targets.size, _CHUNK):
        chunk = targets[start : start + _CHUNK]
        t = all_dirs[chunk]
        num = np.zeros((chunk.size, channels))
        den = np.zeros(chunk.size)

        # top-level blocks overlapping each cap's bounding texel range
        q_parts, g_parts, bj_parts, bi_parts = [], [], [], []
        for g in range(6):
            touches, c0, c1, r0, r1 = cap_texel_ranges(t, theta, g, n)
            bc0, bc1, br0, br1 = c0 >> upper, c1 >> upper, r0 >> upper, r1 >> upper
            width = bc1 - bc0 + 1
            per = np.where(touches, width * (br1 - br0 + 1), 0)
            q, k = _expand(per)
            q_parts.append(q)
            g_parts.append(np.full(q.size, g))
            bj_parts.append(br0[q] + k // width[q])
            bi_parts.append(bc0[q] + k % width[q])
        q, g = np.concatenate(q_parts), np.concatenate(g_parts)
        bj, bi = np.concatenate(bj_parts), np.concatenate(bi_parts)

        for depth, level in enumerate(range(upper, lower - 1, -1)):
            size = 1 << level
            i0, j0 = bi * size, bj * size
            s0, s1 = 2.0 * i0 / n - 1.0, 2.0 * np.minimum(i0 + size, n) / n - 1.0
            v0, v1 = 2.0 * j0 / n - 1.0, 2.0 * np.minimum(j0 + size, n) / n - 1.0
            max_cos, min_corner_cos = block_max_cosine(t[q], g, s0, s1, v0, v1)
            h0 = max_cos < cos_theta - 1e-10
            h2 = ~h0 & (min_corner_cos >= cos_theta + 1e-12)
            h1 = ~h0 & ~h2
            counts["h0"][depth] += int(h0.sum())
            counts["h2"][depth] += int(h2.sum())
            counts["h1"][depth] += int(h1.sum())
            if h2.any():
                qq = q[h2]
                den += np.bincount(qq, pyramid_o[level][g[h2], bj[h2], bi[h2]], chunk.size)
                block_w = pyramid_w[level][g[h2], bj[h2], bi[h2]]
                for ch in range(channels):
                    num[:, ch] += np.bincount(qq, block_w[:, ch], chunk.size)
            q, g, bj, bi = q[h1], g[h1], bj[h1], bi[h1]
            if level > lower:  # split partial blocks into their (non-empty) children
                half = size >> 1
                q = np.repeat(q, 4)
                g = np.repeat(g, 4)
                bj = np.repeat(2 * bj, 4) + np.tile([0, 0, 1, 1], bj.size)
                bi = np.repeat(2 * bi, 4) + np.tile([0, 1, 0, 1], bi.size)
                keep = (bj * half < n) & (bi * half < n)
                q, g, bj, bi = q[keep], g[keep], bj[keep], bi[keep]

        # partial blocks at the lower level: texel by texel, as in ФУМ
        if q.size:
            inside = np.einsum("pbk,pk->pb", leaf_dirs[g, bj, bi], t[q]) >= cos_theta
            inside = inside.astype(np.float64)
            den += np.bincount(q, np.einsum("pb,pb->p", inside, leaf_o[g, bj, bi]), chunk.size)
            leaf_sum = np.einsum("pb,pbc->pc", inside, leaf_w[g, bj, bi])
            for ch in range(channels):
                num[:, ch] += np.bincount(q, leaf_sum[:, ch], chunk.size)

        out.reshape(-1, channels)[chunk] = num / den[:, None]
        report(progress, min(1.0, (start + chunk.size) / targets.size))

    if stats is not None:
        total = sum(sum(v) for v in counts.values())
        stats.update(counts)
        stats["levels"] = (lower, upper)
        stats["h1_share"] = sum(counts["h1"]) / total if total else 0.0
    return out


def peak_bytes(n: int, channels: int, alpha_deg: float) -> float:
    """Peak bytes `block_filter` allocates on top of its float64 input, face size n.

    The level tables and prefix sums (~5.4 float64 cubes and 91 bytes a texel,
    measured), the texel directions, and one chunk of `_CHUNK` output texels
    with the partial (H1) leaf blocks of 8 x 8 texels the cap's edge crosses.
    """
    texels = 6 * n * n
    f64 = 8.0 * channels * texels
    directions = 56.0 * texels
    theta = math.radians(alpha_deg) / 2.0
    leaves = min(1.3 * math.pi * n * math.sin(min(theta, math.pi / 2)) / 8.0 + 1.0, 6 * math.ceil(n / 8) ** 2)
    chunk = min(_CHUNK, texels) * leaves * 64 * (56.0 + 8 * channels)
    return 5.4 * f64 + 91.0 * texels + directions + chunk
