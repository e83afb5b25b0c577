"""БМ, the adaptive block method (paper section on БМ), exact to ФУМ, classified tile by tile.

Reading guide
-------------
Each face carries a quadtree of block sums of ``Omega * L`` and ``Omega`` (blocks
of 2^l x 2^l texels, l from `lower` to `upper`). The paper classifies every block
S against the cone D of half-angle theta around one output direction t. Here the
output texels come in square tiles, and a block is classified against a whole
tile at once, through the tile's centre c and angular radius rho (every output
of the tile lies within rho of c):

- H0, disjoint: no point of S lies within theta + rho of c, so no output's cone
  reaches it. Skipped.
- H2, inside: all four corners of S lie within theta - rho of c. The cap of
  that half-angle meets the face plane in a convex set, so all of S does, and S
  lies inside every output's cone: its block sum is added once for the tile.
- H1, partial: split into its four children down to the lower level. There
  the texels of the partial blocks are tested as in ФУМ (`angular_filter`):
  first each texel against the tile's centre with the same two bounds (in
  every cone: summed once; in none: dropped), then the ring between against
  each quadrant of the tile in turn (half the radius, so half the ring), and
  at the sub-tiles each (output, texel) pair exactly as ФУМ tests it, in one
  matrix product, and the included texels summed by a second.

H2 then holds only texels whose centres lie in every output's cone and H0
only texels whose centres lie in none (with margins far above rounding), so
the result equals `angular_filter` up to the order of summation.

`block_filter` is the driver: tiles in batches, `_classify` descends the
quadtree for a whole batch at once (vectorised over every (tile, block)
pair), then per tile `_partial_sums` and `_group_sums` test the partial
blocks' texels. `_quadtree` and `_tiles` lay out the blocks and the tiles
(a tile's outputs in Z order, so every quadrant is a contiguous run).
`block_max_cosine` is the exact nearest point of a block to a direction;
`default_levels` and `tile_size` are the measured defaults (docs/methods.md,
"The block method's levels and tiles").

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
from typing import NamedTuple

import numpy as np

from ..errors import InvalidCubeError
from ..geometry import FACE_FRAMES, face_directions, texel_solid_angles
from ..progress import ProgressCallback, report
from ._cap import INCLUSION_TOLERANCE, cap_texel_ranges

#: Lowest block level: blocks of 2^3 = 8 texels (the paper found smaller blocks did not pay; so did we).
DEFAULT_LOWER_LEVEL = 3

#: Angular margin (radians) of the tile-wide H0 and H2 tests: a block that close to either bound is
#: partial, and its texels are tested one by one. Far above the rounding of the cosines involved.
_MARGIN = 1e-7

#: Tiles classified together (one vectorised quadtree descent), at most.
_BATCH_TILES = 256

#: (tile, block) pairs one descent may hold: a batch that would exceed it is classified in two halves.
_PAIR_BUDGET = 1 << 17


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


def tile_size(n: int) -> tuple[int, int]:
    """(tile, sub-tile) edges in texels for face size n: 16 and 8 (measured: docs/methods.md).

    Both powers of two; a face smaller than 16 texels gets the largest power of two it holds.
    """
    tile = min(16, 1 << (max(n, 1).bit_length() - 1))
    return tile, min(8, tile)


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


class BlockStats(NamedTuple):
    """What the block method classified (`block_filter`'s ``stats``, `BlurInfo.stats`).

    Attributes
    ----------
    levels : (lower, upper)
        The quadtree levels (block edges 2^level texels).
    tile : (tile, subtile)
        The tiles' and sub-tiles' edges in texels.
    h0, h1, h2 : tuple of int
        (tile, block) pairs found disjoint, partial and inside, one count per level from upper down.
    h1_share : float
        The share of classified pairs that were partial (the paper's figure of merit).
    most_partial_leaves : int
        The most lowest blocks one tile tested texel by texel.
    """

    levels: tuple[int, int]
    tile: tuple[int, int]
    h0: tuple[int, ...]
    h1: tuple[int, ...]
    h2: tuple[int, ...]
    h1_share: float
    most_partial_leaves: int


def _expand(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts (M,): the owner index and the rank within the owner of each item."""
    owner = np.repeat(np.arange(counts.size), counts)
    starts = np.cumsum(counts) - counts
    return owner, np.arange(owner.size) - starts[owner]


class _Quadtree(NamedTuple):
    """A cube's block sums and its lowest blocks' texels, laid out for the classification and the products."""

    n: int
    lower: int
    upper: int
    sums: dict[int, np.ndarray]  # level -> (6, m, m, C + 1): sums of Omega L (C channels) and of Omega
    leaf_texels: np.ndarray  # (6 m m, B, 3 + C + 1): each lowest block's texels, B = 4^lower (zeros past N):
    #                          direction, then Omega L and Omega
    leaves_per_row: int  # m at the lowest level


def _quadtree(faces: np.ndarray, dirs: np.ndarray, lower: int, upper: int) -> _Quadtree:
    """The block sums from level 0 (texels) to `upper`, padded with zeros to a multiple of the top block.

    `dirs`: the texel directions (6, N, N, 3).
    """
    n, channels = faces.shape[1], faces.shape[3]
    omega = texel_solid_angles(n)
    padded_n = -(-n // (1 << upper)) * (1 << upper)
    values = np.zeros((6, padded_n, padded_n, channels + 1))
    values[:, :n, :n, :channels] = faces * omega[None, :, :, None]
    values[:, :n, :n, channels] = omega
    padded_dirs = np.zeros((6, padded_n, padded_n, 3))
    padded_dirs[:, :n, :n] = dirs
    sums = {0: values}
    for level in range(1, upper + 1):
        m = padded_n >> level
        sums[level] = sums[level - 1].reshape(6, m, 2, m, 2, channels + 1).sum(axis=(2, 4))
    size, m = 1 << lower, padded_n >> lower

    def by_leaf(a: np.ndarray) -> np.ndarray:
        a = a.reshape(6, m, size, m, size, a.shape[-1])
        return np.ascontiguousarray(a.transpose(0, 1, 3, 2, 4, 5)).reshape(6 * m * m, size * size, a.shape[-1])

    texels = by_leaf(np.concatenate([padded_dirs, values], axis=-1))
    return _Quadtree(n, lower, upper, {lv: sums[lv] for lv in range(lower, upper + 1)}, texels, m)


class _Classified(NamedTuple):
    """A batch of tiles classified: what `block_filter` sums for them."""

    full: np.ndarray  # (P, C + 1): the sums of each tile's H2 blocks
    owner: np.ndarray  # (K,) int: the tile (0 .. P - 1) of each partial lowest block, ascending
    leaves: np.ndarray  # (K,) int: the partial lowest blocks (rows of the quadtree's leaf arrays)
    counts: dict[str, list[int]]  # "h0", "h1", "h2": (tile, block) pairs per level, from upper down


class _Tiles(NamedTuple):
    """Square tiles of output texels, split into quadrants down to the sub-tiles, with the cone bounds of each.

    For a group of outputs with centre c and angular radius rho about it (every output lies within rho of
    c), a point farther than theta + rho from c lies in no output's cone, one within theta - rho in every
    one. A tile's outputs are stored quadrant by quadrant, recursively (Z order), so that each group of
    level k is a contiguous run of (T / 2^k)^2 rows: level 0 is the whole tile, group g of level k has the
    children 4 g .. 4 g + 3 at level k + 1.
    """

    dirs: np.ndarray  # (P, T * T, 3): the outputs of each tile, in Z order
    order: np.ndarray  # (T * T,): row-major position (in the tile) of each output in Z order
    reach: np.ndarray  # (P,): the whole tile's theta + rho + margin (radians)
    centres: list[np.ndarray]  # per level k: (P, 4^k, 3) unit centres of the groups
    cos_outer: list[np.ndarray]  # per level: (P, 4^k) cos of theta + rho + margin
    cos_inner: list[np.ndarray]  # per level: (P, 4^k) cos of theta - rho - margin (2 where not positive)


def _z_order(tile: int, subtile: int) -> np.ndarray:
    """Row-major positions of a tile's outputs, quadrant by quadrant down to `subtile` (row-major within)."""
    grid = np.arange(tile * tile).reshape(tile, tile)

    def walk(block: np.ndarray) -> list[np.ndarray]:
        if block.shape[0] <= subtile:
            return [block.reshape(-1)]
        h = block.shape[0] // 2
        return [part for quad in (block[:h, :h], block[:h, h:], block[h:, :h], block[h:, h:]) for part in walk(quad)]

    return np.concatenate(walk(grid))


def _tiles(dirs: np.ndarray, tile: int, subtile: int, cos_theta: float) -> _Tiles:
    """The tiles of a cube with texel directions `dirs` (6, N, N, 3); `tile` is `subtile` times a power of two.

    A ragged last tile repeats its face's last row and column (outputs computed twice, written once).
    """
    n = dirs.shape[1]
    per_row = -(-n // tile)
    index = np.minimum(np.arange(per_row * tile), n - 1)
    order = _z_order(tile, subtile)
    tiled = dirs[:, index][:, :, index].reshape(6, per_row, tile, per_row, tile, 3).transpose(0, 1, 3, 2, 4, 5)
    tiled = tiled.reshape(6 * per_row * per_row, tile * tile, 3)[:, order]
    theta = math.acos(max(-1.0, min(1.0, cos_theta)))
    centres, cos_outer, cos_inner = [], [], []
    groups = 1
    while True:
        members = tiled.reshape(tiled.shape[0], groups, -1, 3)  # a view: groups are contiguous
        c = members.sum(axis=2)
        c /= np.linalg.norm(c, axis=-1, keepdims=True)
        spread = np.arccos(np.clip(np.einsum("pgkx,pgx->pgk", members, c).min(axis=-1), -1.0, 1.0))
        outer = np.minimum(theta + spread + _MARGIN, math.pi)
        inner = theta - spread - _MARGIN
        centres.append(c)
        cos_outer.append(np.cos(outer))
        cos_inner.append(np.where(inner > 0, np.cos(np.maximum(inner, 0.0)), 2.0))
        if groups == 1:
            reach = outer[:, 0]
        if members.shape[2] <= subtile * subtile:
            break
        groups *= 4
    return _Tiles(tiled, order, reach, centres, cos_outer, cos_inner)


def _classify(tree: _Quadtree, tiles: _Tiles, batch: np.ndarray) -> _Classified | None:
    """The quadtree descent for the tiles `batch` (P indices into `tiles`), all at once.

    None when a level would hold more than `_PAIR_BUDGET` (tile, block) pairs and the batch can be halved.
    """
    n, lower, upper = tree.n, tree.lower, tree.upper
    centres = tiles.centres[0][batch, 0]
    cos_outer, cos_inner = tiles.cos_outer[0][batch, 0], tiles.cos_inner[0][batch, 0]
    # top-level blocks overlapping each tile's widened cap's bounding texel range
    q_parts, g_parts, bj_parts, bi_parts = [], [], [], []
    for g in range(6):
        touches, c0, c1, r0, r1 = cap_texel_ranges(centres, tiles.reach[batch], g, n)
        bc0, bc1, br0, br1 = c0 >> upper, c1 >> upper, r0 >> upper, r1 >> upper
        width = bc1 - bc0 + 1
        q, k = _expand(np.where(touches, width * (br1 - br0 + 1), 0))
        q_parts.append(q)
        g_parts.append(np.full(q.size, g))
        bj_parts.append(br0[q] + k // width[q])
        bi_parts.append(bc0[q] + k % width[q])
    q, g = np.concatenate(q_parts), np.concatenate(g_parts)
    bj, bi = np.concatenate(bj_parts), np.concatenate(bi_parts)
    if q.size > _PAIR_BUDGET and centres.shape[0] > 1:
        return None
    full = np.zeros((centres.shape[0], tree.sums[upper].shape[-1]))
    counts = {k: [0] * (upper - lower + 1) for k in ("h0", "h1", "h2")}
    for depth, level in enumerate(range(upper, lower - 1, -1)):
        size = 1 << level
        i0, j0 = bi * size, bj * size
        s0, s1 = 2.0 * i0 / n - 1.0, 2.0 * np.minimum(i0 + size, n) / n - 1.0
        v0, v1 = 2.0 * j0 / n - 1.0, 2.0 * np.minimum(j0 + size, n) / n - 1.0
        max_cos, min_corner_cos = block_max_cosine(centres[q], g, s0, s1, v0, v1)
        h0 = max_cos < cos_outer[q]
        h2 = ~h0 & (min_corner_cos >= cos_inner[q])
        h1 = ~h0 & ~h2
        counts["h0"][depth] += int(h0.sum())
        counts["h2"][depth] += int(h2.sum())
        counts["h1"][depth] += int(h1.sum())
        if h2.any():
            block = tree.sums[level][g[h2], bj[h2], bi[h2]]
            for column in range(block.shape[1]):
                full[:, column] += np.bincount(q[h2], block[:, column], full.shape[0])
        q, g, bj, bi = q[h1], g[h1], bj[h1], bi[h1]
        if level > lower:  # split partial blocks into their (non-empty) children
            if 4 * q.size > _PAIR_BUDGET and centres.shape[0] > 1:
                return None
            half = size >> 1
            q, g = np.repeat(q, 4), np.repeat(g, 4)
            bj = np.repeat(2 * bj, 4) + np.tile([0, 0, 1, 1], bj.size)
            bi = np.repeat(2 * bi, 4) + np.tile([0, 1, 0, 1], bi.size)
            keep = (bj * half < n) & (bi * half < n)
            q, g, bj, bi = q[keep], g[keep], bj[keep], bi[keep]
    m = tree.leaves_per_row
    order = np.argsort(q, kind="stable")
    return _Classified(full, q[order], ((g * m + bj) * m + bi)[order], counts)


def _partial_sums(tree: _Quadtree, tiles: _Tiles, t: int, leaves: np.ndarray, cos_theta: float) -> np.ndarray:
    """ФУМ over the texels of `leaves` for the outputs of tile `t`: (T * T, C + 1) sums of Omega L and Omega."""
    texels = np.take(tree.leaf_texels, leaves, axis=0)
    sums = np.zeros((tiles.dirs.shape[1], texels.shape[-1] - 3))
    _group_sums(tiles, t, 0, 0, texels.reshape(-1, texels.shape[-1]), cos_theta, sums)
    return sums


def _group_sums(tiles: _Tiles, t: int, level: int, group: int, texels: np.ndarray, cos_theta: float,
                sums: np.ndarray) -> None:
    """Add to `sums` the texels (R, 3 + C + 1: direction, values) in the cones of a group's outputs.

    The texels are told apart by their cosine to the group's centre, as the
    blocks were: those in every output's cone are summed once, those in none
    dropped. The ring between goes on to each of the group's quadrants (half
    its radius, so half the ring), down to the sub-tiles, where it goes
    through the two products: the inclusion test of each (output, texel)
    pair, exactly ФУМ's, and the sum of the included texels.
    """
    size = tiles.dirs.shape[1] >> (2 * level)
    rows = slice(group * size, (group + 1) * size)
    to_centre = texels[:, :3] @ tiles.centres[level][t, group]
    surely = to_centre >= tiles.cos_inner[level][t, group]
    if surely.any():
        sums[rows] += np.compress(surely, texels[:, 3:], axis=0).sum(axis=0)
    texels = np.compress(~surely & (to_centre >= tiles.cos_outer[level][t, group]), texels, axis=0)
    if texels.shape[0] == 0:
        return
    if level + 1 == len(tiles.centres):
        inside = tiles.dirs[t, rows] @ texels[:, :3].T
        np.greater_equal(inside, cos_theta, out=inside, casting="unsafe")  # 1.0 where in the cone, else 0.0
        sums[rows] += inside @ texels[:, 3:]
        return
    for child in range(4 * group, 4 * group + 4):
        _group_sums(tiles, t, level + 1, child, texels, cos_theta, sums)


def block_filter(
    faces: np.ndarray,
    alpha_deg: float,
    *,
    lower: int | None = None,
    upper: int | None = None,
    tile: int | None = None,
    subtile: int | None = None,
    where: np.ndarray | None = None,
    stats: list | None = None,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Adaptive block-method (БМ) filter; equals `angular_filter` to rounding.

    The cube filter interface of `cubefilt_core.filters` (faces, alpha_deg,
    where, progress; a new float64 cube), and:

    lower, upper : int, optional
        Lowest and highest quadtree level (block edge 2^level texels); default
        from `default_levels`.
    tile, subtile : int, optional
        Edges of the square tiles of output texels whose blocks are classified
        together, and of the quadrants their texels are tested for (powers of
        two, subtile <= tile); default `tile_size`.
    stats : list, optional
        Gets the run's `BlockStats` appended.
    """
    n, channels = faces.shape[1], faces.shape[3]
    cos_theta = math.cos(math.radians(alpha_deg) / 2.0) - INCLUSION_TOLERANCE  # closed cone, see _cap
    d_lower, d_upper = default_levels(n, alpha_deg)
    top_level = max(0, math.ceil(math.log2(n)))
    lower = d_lower if lower is None else int(lower)
    upper = max(lower, d_upper) if upper is None else int(upper)
    if not 0 <= lower <= upper <= top_level:
        raise InvalidCubeError(
            f"block levels must satisfy 0 <= lower <= upper <= {top_level} (ceil(log2 N) for N = {n}); "
            f"got lower={lower}, upper={upper}."
        )
    default_tile, default_subtile = tile_size(n)
    tile = default_tile if tile is None else int(tile)
    subtile = min(tile, default_subtile if subtile is None else int(subtile))
    dirs = face_directions(n)
    tree = _quadtree(faces, dirs, lower, upper)
    tiles = _tiles(dirs, tile, subtile, cos_theta)
    del dirs
    per_row = -(-n // tile)
    if where is None:
        todo = np.arange(tiles.dirs.shape[0])
    else:
        index = np.minimum(np.arange(per_row * tile), n - 1)
        picked = where[:, index][:, :, index].reshape(6, per_row, tile, per_row, tile).any(axis=(2, 4))
        todo = np.flatnonzero(picked.reshape(-1))

    counts = {k: [0] * (upper - lower + 1) for k in ("h0", "h1", "h2")}
    most_leaves = 0
    out = faces.copy()
    pending = [todo[start : start + _BATCH_TILES] for start in range(0, todo.size, _BATCH_TILES)][::-1]
    done = 0
    while pending:
        batch = pending.pop()
        found = _classify(tree, tiles, batch)
        if found is None:  # too many pairs at once: the two halves, in order
            pending += [batch[batch.size // 2 :], batch[: batch.size // 2]]
            continue
        for key, per_level in found.counts.items():
            counts[key] = [a + b for a, b in zip(counts[key], per_level)]
        bounds = np.searchsorted(found.owner, np.arange(batch.size + 1))
        most_leaves = max(most_leaves, int(np.diff(bounds).max(initial=0)))
        for slot, t in enumerate(batch.tolist()):
            sums = np.broadcast_to(found.full[slot], (tile * tile, channels + 1))
            if bounds[slot + 1] > bounds[slot]:
                sums = sums + _partial_sums(tree, tiles, t, found.leaves[bounds[slot] : bounds[slot + 1]], cos_theta)
            f, rest = divmod(t, per_row * per_row)
            r0, c0 = (rest // per_row) * tile, (rest % per_row) * tile
            rows, cols = min(tile, n - r0), min(tile, n - c0)
            means = np.empty((tile * tile, channels))
            means[tiles.order] = sums[:, :channels] / sums[:, channels:]
            block = means.reshape(tile, tile, channels)[:rows, :cols]
            view = out[f, r0 : r0 + rows, c0 : c0 + cols]  # a view: written in place
            if where is None:
                view[...] = block
            else:
                mask = where[f, r0 : r0 + rows, c0 : c0 + cols]
                view[mask] = block[mask]
        done += batch.size
        report(progress, done / todo.size)
    report(progress, 1.0)

    if stats is not None:
        total = sum(sum(v) for v in counts.values())
        stats.append(BlockStats((lower, upper), (tile, subtile), tuple(counts["h0"]), tuple(counts["h1"]),
                                tuple(counts["h2"]), sum(counts["h1"]) / total if total else 0.0, most_leaves))
    return out


def peak_bytes(n: int, channels: int, alpha_deg: float) -> float:
    """Peak bytes `block_filter` allocates on top of its float64 input, face size n.

    The output, the level-0 values and their lowest-block copy with the
    texel directions (3 + C + 1 values a texel), the texel and tile
    directions with their copies (96 bytes a texel), one descent's (tile,
    block) pairs (at most `_PAIR_BUDGET`, about 600 bytes each), and one
    tile's partial blocks' texels with the sub-tiles' products. Measured for
    the default tiles at N = 32 to 512, alpha = 5 to 180: at most
    (3.5 sin theta + 0.4) N + 40 pairs a tile at any level and
    (3 sin theta + 0.1) N partial lowest blocks a tile (counted 1.5 times).
    """
    texels = 6.0 * n * n
    tile, subtile = tile_size(n)
    theta = math.radians(alpha_deg) / 2.0
    lower, upper = default_levels(n, alpha_deg)
    padded_n = -(-n // (1 << upper)) * (1 << upper)
    lowest_blocks = 6.0 * (padded_n >> lower) ** 2
    tiles = min(_BATCH_TILES, 6 * (-(-n // tile)) ** 2)
    per_tile = min(lowest_blocks, (3.5 * math.sin(theta) + 0.4) * n + 40.0)
    pairs = max(min(_PAIR_BUDGET, tiles * per_tile), per_tile)
    leaves = min(lowest_blocks, 1.5 * ((3.0 * math.sin(theta) + 0.1) * n + 4.0))
    tested = leaves * (1 << (2 * lower))
    products = tested * (8.0 * (channels + 4) * 3 + subtile * subtile * 8.0)
    return texels * (8.0 * channels + 8.0 * (channels + 1) + 8.0 * (channels + 4) + 96.0) + 600.0 * pairs + products
