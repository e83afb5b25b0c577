"""Brute-force cap means by sub-texel counting: the accuracy reference of the benchmark.

For an output direction t and half-angle theta these compute the continuous
cap mean of `cubefilt_core.geometry`, ``B(t) = (1 / |cap|) * integral over the
cap of L``, with L piecewise constant over the input texels (pixels), in
float64, by the plainest rule: every texel the cap may reach is classified by
the angle from t to its centre and its angular radius (the largest angle from
its centre to a corner; a texel lies within that angle of its centre): wholly
inside counts whole, wholly outside is skipped, and a texel the cap's edge may
cut is split into ``subsamples x subsamples`` sub-texels with exact solid
angles, each counted by its centre. Slow (O(cap area) per direction), for a few
hundred directions; it shares no code with any filter, and nothing in the
blur's runtime path uses it.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import (
    directions_to_face_st,
    face_rectangle_solid_angle,
    face_st_to_directions,
    texel_edges,
    texel_solid_angles,
)

__all__ = ["continuous_cap_mean", "equirect_cap_mean", "equirect_profile_mean"]

#: Angle (radians) added to the band of texels that are split: the angles
#: compared are rounded (arccos near 0), and splitting a texel that needs no
#: split changes nothing.
_CLASSIFY_MARGIN = 1e-9

#: Texels split into sub-texels at once (memory: about 100 bytes per sub-texel).
_SPLIT_TEXELS = 4096


def _unit(d: np.ndarray) -> np.ndarray:
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _rect_centre_and_radius(face: int, s0: np.ndarray, s1: np.ndarray, t0: np.ndarray,
                            t1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit centre direction (..., 3) and angular radius (..., radians) of face rectangles [s0, s1] x [t0, t1].

    The radius is the largest angle from the centre to a corner. For a
    rectangle no larger than a quarter of a face the cone of that half-angle
    around the centre meets the face plane in an ellipse (a convex set), so
    it holds the whole rectangle.
    """
    centre = _unit(face_st_to_directions(face, (s0 + s1) / 2.0, (t0 + t1) / 2.0))
    radius = np.zeros(centre.shape[:-1])
    for s in (s0, s1):
        for t in (t0, t1):
            corner = _unit(face_st_to_directions(face, s, t))
            radius = np.maximum(radius, np.arccos(np.clip(np.sum(corner * centre, axis=-1), -1.0, 1.0)))
    return centre, radius


def continuous_cap_mean(
    faces: np.ndarray, alpha_deg: float, dirs: np.ndarray, subsamples: int = 16
) -> np.ndarray:
    """The continuous cap mean of a cube map in given directions.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float
    alpha_deg : float
        Full cone angle in degrees, in (0, 180].
    dirs : (M, 3) ndarray of float
        Unit output directions.
    subsamples : int
        Sub-texels per axis in texels the cap's edge may cut.

    Returns
    -------
    (M, C) ndarray of float64
    """
    n, channels = faces.shape[1], faces.shape[3]
    theta = math.radians(alpha_deg) / 2.0
    cos_theta = math.cos(theta)
    omega = texel_solid_angles(n)
    edges = texel_edges(n)
    data = faces.astype(np.float64)
    k = subsamples
    sub = (np.arange(k) + 0.5) / k
    # tiles of up to 16 x 16 texels, at most a quarter of a face across (see _rect_centre_and_radius)
    tile = max(1, min(16, n // 4))
    starts = np.arange(0, n, tile)
    stops = np.minimum(starts + tile, n)
    tj, ti = np.meshgrid(np.arange(starts.size), np.arange(starts.size), indexing="ij")
    tiles = [_rect_centre_and_radius(g, edges[starts[ti]], edges[stops[ti]], edges[starts[tj]], edges[stops[tj]])
             for g in range(6)]
    out = np.empty((dirs.shape[0], channels))
    for m, t in enumerate(np.asarray(dirs, dtype=np.float64)):
        num = np.zeros(channels)
        den = 0.0
        for g in range(6):
            tile_centre, tile_radius = tiles[g]
            tile_angle = np.arccos(np.clip(tile_centre @ t, -1.0, 1.0))
            a, b = np.nonzero(tile_angle - tile_radius <= theta + _CLASSIFY_MARGIN)
            offsets = np.arange(tile)
            rows = np.broadcast_to(starts[a][:, None, None] + offsets[None, :, None], (a.size, tile, tile))
            cols = np.broadcast_to(starts[b][:, None, None] + offsets[None, None, :], (a.size, tile, tile))
            keep = (rows < n) & (cols < n)
            rows, cols = rows[keep], cols[keep]
            s0, s1, v0, v1 = edges[cols], edges[cols + 1], edges[rows], edges[rows + 1]
            centre, radius = _rect_centre_and_radius(g, s0, s1, v0, v1)
            angle = np.arccos(np.clip(centre @ t, -1.0, 1.0))
            whole = angle + radius < theta - _CLASSIFY_MARGIN
            cut = ~whole & (angle - radius <= theta + _CLASSIFY_MARGIN)
            num += (omega[rows[whole], cols[whole], None] * data[g, rows[whole], cols[whole]]).sum(axis=0)
            den += omega[rows[whole], cols[whole]].sum()
            for c0 in range(0, int(cut.sum()), _SPLIT_TEXELS):  # bounded temporaries: P x k x k sub-texels
                part = np.flatnonzero(cut)[c0 : c0 + _SPLIT_TEXELS]
                ss = s0[part, None] + (s1 - s0)[part, None] * sub[None, :]  # (P, k) sub-texel centres
                vv = v0[part, None] + (v1 - v0)[part, None] * sub[None, :]
                se = s0[part, None] + (s1 - s0)[part, None] * np.linspace(0, 1, k + 1)[None, :]
                ve = v0[part, None] + (v1 - v0)[part, None] * np.linspace(0, 1, k + 1)[None, :]
                area = face_rectangle_solid_angle(ve[:, :, None], se[:, None, :])  # (P, k+1, k+1)
                sub_omega = area[:, :-1, :-1] - area[:, :-1, 1:] - area[:, 1:, :-1] + area[:, 1:, 1:]
                d = face_st_to_directions(g, ss[:, None, :], vv[:, :, None])
                inside = (d @ t) >= cos_theta * np.linalg.norm(d, axis=-1)
                covered = (sub_omega * inside).sum(axis=(1, 2))
                num += (covered[:, None] * data[g, rows[part], cols[part]]).sum(axis=0)
                den += covered.sum()
        if den > 0:
            out[m] = num / den
        else:  # a cap smaller than a sub-texel: the limit is the texel holding t
            face, s, v = directions_to_face_st(t)
            i = min(int((s + 1.0) * 0.5 * n), n - 1)
            j = min(int((v + 1.0) * 0.5 * n), n - 1)
            out[m] = data[int(face), j, i]
    return out


def equirect_cap_mean(img: np.ndarray, alpha_deg: float, dirs: np.ndarray, subsamples: int = 8) -> np.ndarray:
    """The continuous cap mean of an equirect image in given directions.

    The same ground truth as `continuous_cap_mean`, for an equirect input:
    pixels wholly inside or outside the cap count by their centre; a pixel
    whose centre is within its half-diagonal (at most pi / H) of the cap's edge
    is split into ``subsamples x subsamples`` sub-pixels with exact solid
    angles, each counted by its centre.

    Parameters
    ----------
    img : (H, W, C) ndarray of float, Blender equirect (`cubefilt_core.geometry`)
    alpha_deg : float
        Full cone angle in degrees, in (0, 180].
    dirs : (M, 3) ndarray of float
        Unit output directions.

    Returns
    -------
    (M, C) ndarray of float64
    """
    from ..geometry import directions_to_equirect_uv

    height, width = img.shape[:2]
    theta = math.radians(alpha_deg) / 2.0
    cos_theta = math.cos(theta)
    margin = math.pi / height
    lat_edges = np.pi / 2 - np.pi * np.arange(height + 1) / height
    row_omega = (2 * np.pi / width) * (np.sin(lat_edges[:-1]) - np.sin(lat_edges[1:]))
    k = subsamples
    out = np.empty((dirs.shape[0], img.shape[2]))
    for m, t in enumerate(np.asarray(dirs, dtype=np.float64)):
        lat = math.asin(max(-1.0, min(1.0, t[2])))
        top = max(0, int((math.pi / 2 - (lat + theta + margin)) / math.pi * height))
        bottom = min(height, int(math.ceil((math.pi / 2 - (lat - theta - margin)) / math.pi * height)))
        rows = np.arange(top, bottom)
        # a cap not holding a pole spans asin(sin theta / cos lat) of longitude either side
        reach = math.sin(theta + margin) / max(math.cos(lat), 1e-300)
        if reach < 1.0 and top > 0 and bottom < height:
            u0, _ = directions_to_equirect_uv(t)
            half = (math.asin(reach) + 2.0 * math.pi / width) / (2.0 * math.pi) * width
            cols = np.arange(math.floor(u0 * width - 0.5 - half), math.ceil(u0 * width - 0.5 + half) + 1) % width
        else:
            cols = np.arange(width)
        u = (cols + 0.5) / width
        lon_c = (0.5 - u) * 2.0 * np.pi
        lon_dot = t[0] * np.cos(lon_c) + t[1] * np.sin(lon_c)
        num, den = np.zeros(img.shape[2]), 0.0
        # rows in bands of at most _CAP_MEAN_PIXELS pixels: a cap around a pole of a
        # large image reads every column of hundreds of rows (memory, not time)
        band = max(1, _CAP_MEAN_PIXELS // max(cols.size, 1))
        for b0 in range(0, rows.size, band):
            n_b, d_b = _cap_mean_band(img, t, rows[b0 : b0 + band], cols, lon_dot, row_omega, theta, cos_theta,
                                      margin, k, width, height)
            num += n_b
            den += d_b
        if den > 0:
            out[m] = num / den
        else:  # a cap smaller than a sub-pixel: the limit is the pixel holding t
            u0, v0 = directions_to_equirect_uv(t)
            out[m] = img[min(int((1.0 - v0) * height), height - 1), min(int(u0 * width), width - 1)]
    return out


#: Pixels `equirect_cap_mean` handles at once (a band of rows).
_CAP_MEAN_PIXELS = 1 << 19


def _cap_mean_band(img, t, rows, cols, lon_dot, row_omega, theta, cos_theta, margin, k, width, height):
    """`equirect_cap_mean`'s weighted sum and weight over the pixels (rows x cols) for one direction t."""
    from ..geometry import equirect_uv_to_directions

    v = 1.0 - (rows + 0.5) / height
    lat_r = (v - 0.5) * np.pi
    # t . centre, separably: cos(lat) (t_x cos(lon) + t_y sin(lon)) + t_z sin(lat)
    dot = np.cos(lat_r)[:, None] * lon_dot[None, :]
    dot += t[2] * np.sin(lat_r)[:, None]
    inside = dot >= math.cos(max(theta - margin, 0.0))
    cut = ~inside & (dot > math.cos(min(theta + margin, math.pi)))
    weights = inside * row_omega[rows, None]
    block = img[rows[0] : rows[-1] + 1][:, cols].astype(np.float64)  # (R, W', C)
    num = np.tensordot(weights, block, axes=([0, 1], [0, 1]))
    den = weights.sum()
    rr, cc = np.nonzero(cut)
    cc = cols[cc]
    if rr.size:
        sub = (np.arange(k) + 0.5) / k
        su = (cc[:, None] + sub[None, :]) / width  # (P, k) sub-pixel u
        row = rows[rr]
        sv = 1.0 - (row[:, None] + sub[None, :]) / height  # (P, k) sub-pixel v
        d = equirect_uv_to_directions(su[:, None, :], sv[:, :, None])  # (P, k, k, 3)
        sub_lat = np.pi / 2 - np.pi * (row[:, None] + np.arange(k + 1)[None, :] / k) / height
        sub_omega = (2 * np.pi / width / k) * (np.sin(sub_lat[:, :-1]) - np.sin(sub_lat[:, 1:]))  # (P, k)
        covered = ((d @ t >= cos_theta) * sub_omega[:, :, None]).sum(axis=(1, 2))
        num += (covered[:, None] * img[row, cc].astype(np.float64)).sum(axis=0)
        den += covered.sum()
    return num, den


def equirect_profile_mean(img: np.ndarray, alpha_deg: float, profile, dirs: np.ndarray) -> np.ndarray:
    """The continuous kernel-weighted mean of an equirect image for a lens profile.

    `equirect_cap_mean` of each of the profile's nested disks
    (`cubefilt_core.profiles.Profile.disks`), combined by `ring_mean` with the
    disks' exact solid angles 2 pi (1 - cos theta_j).

    Parameters
    ----------
    img : (H, W, C) ndarray of float, Blender equirect (`cubefilt_core.geometry`)
    alpha_deg : float
        Full cone angle of the kernel's outer edge in degrees, in (0, 180].
    profile : Profile
        A validated profile (`cubefilt_core.profiles.check_profile`).
    dirs : (M, 3) ndarray of float
        Unit output directions.

    Returns
    -------
    (M, C) ndarray of float64
    """
    from ..profiles import ring_mean

    if profile.is_uniform:
        return equirect_cap_mean(img, alpha_deg, dirs)
    alphas, band_weights = profile.disks(alpha_deg)
    sums = np.empty((alphas.size, img.shape[2] + 1, dirs.shape[0]))
    for j, a in enumerate(alphas):
        omega = 2.0 * math.pi * (1.0 - math.cos(math.radians(a) / 2.0))
        sums[j, :-1] = equirect_cap_mean(img, a, dirs).T * omega
        sums[j, -1] = omega
    return ring_mean(sums, band_weights, bool(np.all(img >= 0.0)))
