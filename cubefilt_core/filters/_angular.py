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

from ..geometry import face_directions, texel_solid_angles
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

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float64
        Validated input cube.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180].
    where : (6, N, N) ndarray of bool, optional
        Output texels to compute; the others keep the input's value.
    progress : callable, optional
        See `cubefilt_core.progress`.

    Returns
    -------
    (6, N, N, C) ndarray of float64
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
