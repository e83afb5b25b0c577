"""ФУМ, the angular extent filter (Isidoro & Mitchell 2005; paper section on ФУМ).

Every output texel is the solid-angle weighted mean of the input texels whose
centre direction lies in the cone of half-angle theta around the output texel's
direction, across face edges:

    B(t) = sum_j [t . d_j >= cos theta] Omega_j L_j / sum_j [t . d_j >= cos theta] Omega_j

Output texels are processed in square tiles. For each tile and input face only
the texels inside a conservative bounding range of the tile's caps are visited
(`cap_texel_ranges` with the cap widened by the tile's angular radius), and the
inclusion test and weighted sums for the whole tile are one matrix product.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import face_directions, face_st_to_directions, texel_centres, texel_solid_angles
from ..progress import ProgressCallback, report
from ._cap import INCLUSION_TOLERANCE, cap_texel_ranges


def tile_size(n: int, radius_texels: float) -> int:
    """Output tile edge: 16 texels for small caps, 8 for larger ones.

    Larger tiles amortise the per-tile overhead, smaller ones waste less work
    on the tile's widened bounding box; measured at N = 128, 256 (alpha 15, 25).
    """
    return int(min(16 if radius_texels < 12 else 8, n))


def angular_filter(
    faces: np.ndarray,
    alpha_deg: float,
    *,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Discrete angular-extent (ФУМ) filter of a cube map.

    The cube filter interface of `cubefilt_core.filters` (faces, alpha_deg,
    where, progress; a new float64 cube), nothing more.
    """
    n = faces.shape[1]
    theta = math.radians(alpha_deg) / 2.0
    cos_theta = math.cos(theta) - INCLUSION_TOLERANCE  # closed cone, see _cap
    dirs = face_directions(n)
    omega = texel_solid_angles(n)
    weighted = faces * omega[None, :, :, None]
    out = faces.copy()
    radius = n / 2.0 * math.tan(min(theta, math.radians(89.0)))
    tile = tile_size(n, radius)
    tiles = [(f, r, c) for f in range(6) for r in range(0, n, tile) for c in range(0, n, tile)]
    for index, (f, r, c) in enumerate(tiles):
        tdirs = dirs[f, r : r + tile, c : c + tile].reshape(-1, 3)
        if where is not None and not where[f, r : r + tile, c : c + tile].any():
            continue
        centre = tdirs.sum(axis=0)
        centre /= np.linalg.norm(centre)
        spread = math.acos(min(1.0, float((tdirs @ centre).min())))
        num = np.zeros((tdirs.shape[0], faces.shape[3]))
        den = np.zeros(tdirs.shape[0])
        for g in range(6):
            touches, c0, c1, r0, r1 = cap_texel_ranges(
                centre[None], theta + spread, g, n
            )
            if not touches[0]:
                continue
            box = (g, slice(r0[0], r1[0] + 1), slice(c0[0], c1[0] + 1))
            inside = ((tdirs @ dirs[box].reshape(-1, 3).T) >= cos_theta).astype(np.float64)
            num += inside @ weighted[box].reshape(-1, faces.shape[3])
            den += inside @ omega[box[1:]].reshape(-1)
        view = out[f, r : r + tile, c : c + tile]  # a view: written in place
        block = (num / den[:, None]).reshape(view.shape)
        if where is None:
            view[...] = block
        else:
            mask = where[f, r : r + tile, c : c + tile]
            view[mask] = block[mask]
        if index % 16 == 15:
            report(progress, (index + 1) / len(tiles))
    report(progress, 1.0)
    return out


#: Bytes per output texel and tile texel of the per-tile matrices (dot
#: products, inclusion test, its float64 copy): measured 17.
_TILE_BYTES = 17


def _largest_box(n: int, theta: float, tile: int) -> int:
    """Largest bounding texel box (per input face) one output tile visits.

    Evaluated with the filter's own `cap_texel_ranges` on a grid of at most
    33 x 33 tiles of one face, edges and corners included (the other faces
    are the same by symmetry).
    """
    starts = np.arange(0, n, tile)
    if starts.size > 33:
        starts = np.unique(np.concatenate([starts[:2], starts[-2:], starts[:: max(1, starts.size // 29)]]))
    c = texel_centres(n)
    r0, c0 = np.meshgrid(starts, starts, indexing="ij")
    r0, c0 = r0.reshape(-1), c0.reshape(-1)
    r1, c1 = np.minimum(r0 + tile, n) - 1, np.minimum(c0 + tile, n) - 1
    corners = [face_st_to_directions(0, c[cc], c[rr]) for rr in (r0, r1) for cc in (c0, c1)]
    corners = [d / np.linalg.norm(d, axis=-1, keepdims=True) for d in corners]
    centre = sum(corners)
    centre /= np.linalg.norm(centre, axis=-1, keepdims=True)
    spread = np.arccos(np.clip(np.min([np.sum(d * centre, axis=-1) for d in corners], axis=0), -1.0, 1.0))
    largest = 0
    for g in range(6):
        touches, k0, k1, j0, j1 = cap_texel_ranges(centre, theta + spread, g, n)
        area = np.where(touches, (k1 - k0 + 1) * (j1 - j0 + 1), 0)
        largest = max(largest, int(area.max()))
    return largest


def peak_bytes(n: int, channels: int, alpha_deg: float) -> float:
    """Peak bytes `angular_filter` allocates on top of its float64 input, face size n.

    Its output and a float64 copy, the texel directions, and one tile's
    matrices over the largest box of texels a tile's caps reach.
    """
    texels = 6 * n * n
    f64 = 8.0 * channels * texels
    directions = 56.0 * texels  # face_directions: the result and its temporaries
    theta = math.radians(alpha_deg) / 2.0
    radius = n / 2.0 * math.tan(min(theta, math.radians(89.0)))
    tile = tile_size(n, radius)
    box = _largest_box(n, theta, tile)
    return 2 * f64 + directions + _TILE_BYTES * tile * tile * box + box * (32.0 + 8 * channels)
