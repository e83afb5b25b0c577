"""Cube-map and equirect geometry: the conventions every module relies on.

Conventions (fixed: every module and test relies on them)
---------------------------------------------------------
Cube faces are stored as ``faces[f, row, col, channel]``, shape (6, N, N, C),
in OpenGL order +X, -X, +Y, -Y, +Z, -Z (`Face`). Texel (row j, col i) has its
centre at face coordinates

    s = 2 (i + 0.5) / N - 1,    t = 2 (j + 0.5) / N - 1,     s, t in (-1, 1),

and its unnormalised direction is ``normal + s * axis_s + t * axis_t`` with the
frames in `FACE_FRAMES`:

    +X ( 1, -t, -s)    -X (-1, -t,  s)    +Y ( s,  1,  t)
    -Y ( s, -1, -t)    +Z ( s, -t,  1)    -Z (-s, -t, -1)

Directions are right-handed world vectors, world Z up (Blender). The texel
solid angle is exact: with ``A(x, y) = atan2(x y, sqrt(x^2 + y^2 + 1))`` the
texel [x0, x1] x [y0, y1] subtends ``A(x0,y0) - A(x0,y1) - A(x1,y0) + A(x1,y1)``
steradians; the six faces sum to 4 pi.

Equirect images are ``img[row, col, channel]``, shape (H, W, C), row 0 at the
top. Blender's world mapping (Cycles' ``direction_to_equirectangular``):

    u = 0.5 - atan2(y, x) / (2 pi),     v = 0.5 + asin(z) / pi,

with pixel centres at ``u = (col + 0.5) / W`` and ``v = 1 - (row + 0.5) / H``;
W = 2 H. Row r spans the latitudes [pi/2 - (r+1) pi/H, pi/2 - r pi/H], so each
of its pixels subtends ``(2 pi / W) (sin(lat_top) - sin(lat_bottom))``
(`equirect_solid_angles`).

What a blur computes
--------------------
A blur by the cone of full opening angle alpha (half-angle theta = alpha / 2)
gives, at every output texel or pixel centre t, the mean of the radiance L over
the spherical cap around t,

    B(t) = (1 / |cap|) integral over {w : w . t >= cos theta} of L(w) dw,

with L piecewise constant over the input's texels or pixels (the continuous cap
mean: "exact" computes it; the paper's methods approximate it). Errors are the
solid-angle weighted relative L1, ``sum omega |B - B_ref| / sum omega |B_ref|``
over the channels (`cubefilt_core.metrics.relative_l1`).

Angles are radians unless a name ends in ``_deg``; alpha is always the full
opening angle in degrees.
"""

from __future__ import annotations

import enum

import numpy as np

__all__ = [
    "Face",
    "FACE_FRAMES",
    "FACE_SUFFIXES",
    "texel_centres",
    "texel_edges",
    "face_directions",
    "face_st_to_directions",
    "directions_to_face_st",
    "texel_solid_angles",
    "face_rectangle_solid_angle",
    "cube_pixel_angle",
    "smallest_texel_angle",
    "equirect_directions",
    "equirect_uv_to_directions",
    "directions_to_equirect_uv",
    "equirect_solid_angles",
]


class Face(enum.IntEnum):
    """Cube faces in OpenGL order; the value is the index along axis 0."""

    PX = 0
    NX = 1
    PY = 2
    NY = 3
    PZ = 4
    NZ = 5


#: File-name suffixes of the six faces, in `Face` order.
FACE_SUFFIXES: tuple[str, ...] = ("px", "nx", "py", "ny", "pz", "nz")

#: (6, 3, 3) float64: for each face the rows (normal, axis_s, axis_t), so that
#: the direction of face point (s, t) is ``normal + s * axis_s + t * axis_t``.
FACE_FRAMES: np.ndarray = np.array(
    [
        [[1, 0, 0], [0, 0, -1], [0, -1, 0]],  # +X ( 1, -t, -s)
        [[-1, 0, 0], [0, 0, 1], [0, -1, 0]],  # -X (-1, -t,  s)
        [[0, 1, 0], [1, 0, 0], [0, 0, 1]],  # +Y ( s,  1,  t)
        [[0, -1, 0], [1, 0, 0], [0, 0, -1]],  # -Y ( s, -1, -t)
        [[0, 0, 1], [1, 0, 0], [0, -1, 0]],  # +Z ( s, -t,  1)
        [[0, 0, -1], [-1, 0, 0], [0, -1, 0]],  # -Z (-s, -t, -1)
    ],
    dtype=np.float64,
)
FACE_FRAMES.setflags(write=False)


def texel_centres(n: int) -> np.ndarray:
    """Face coordinates of the texel centres along one axis.

    Returns
    -------
    (n,) ndarray of float64
        ``2 (i + 0.5) / n - 1`` for i = 0 .. n-1 (the s of column i, the t of row i).
    """
    return (2.0 * (np.arange(n, dtype=np.float64) + 0.5)) / n - 1.0


def texel_edges(n: int) -> np.ndarray:
    """Face coordinates of the n + 1 texel edges along one axis, from -1 to 1."""
    return (2.0 * np.arange(n + 1, dtype=np.float64)) / n - 1.0


def face_st_to_directions(face: int | np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Unnormalised directions of face points (s, t).

    Parameters
    ----------
    face : int or ndarray of int
        Face index (`Face`), broadcast against s and t.
    s, t : ndarray of float
        Face coordinates (any range: points beyond +-1 lie on the face plane's
        extension, which is what seam padding needs).

    Returns
    -------
    (..., 3) ndarray of float64
        ``normal + s * axis_s + t * axis_t`` (not normalised).

    This is the inverse of `directions_to_face_st` for |s|, |t| <= 1.
    """
    frames = FACE_FRAMES[np.asarray(face)]
    s = np.asarray(s, dtype=np.float64)[..., None]
    t = np.asarray(t, dtype=np.float64)[..., None]
    return frames[..., 0, :] + s * frames[..., 1, :] + t * frames[..., 2, :]


def face_directions(n: int) -> np.ndarray:
    """Unit directions of all texel centres of a cube of face size n.

    Returns
    -------
    (6, n, n, 3) ndarray of float64
        ``dirs[f, row, col]`` is the unit vector of texel (row, col) of face f.
    """
    c = texel_centres(n)
    t, s = np.meshgrid(c, c, indexing="ij")
    faces = np.arange(6)[:, None, None]
    d = face_st_to_directions(faces, s[None], t[None])
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def directions_to_face_st(dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Face and face coordinates of directions.

    Parameters
    ----------
    dirs : (..., 3) ndarray
        Directions, need not be unit length; must not be zero.

    Returns
    -------
    face : (...) ndarray of int64
        Face index (`Face`): the axis of largest absolute component, ties going
        to the earlier axis (x before y before z).
    s, t : (...) ndarray of float64
        Face coordinates in [-1, 1].

    This is the inverse of `face_st_to_directions`.
    """
    d = np.asarray(dirs, dtype=np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    major = np.where((ax >= ay) & (ax >= az), 0, np.where(ay >= az, 1, 2))
    comp = np.choose(major, (x, y, z))
    face = 2 * major + (comp < 0)
    frames = FACE_FRAMES[face]
    m = np.abs(comp)
    s = np.einsum("...k,...k->...", d, frames[..., 1, :]) / m
    t = np.einsum("...k,...k->...", d, frames[..., 2, :]) / m
    return face.astype(np.int64), np.clip(s, -1.0, 1.0), np.clip(t, -1.0, 1.0)


def face_rectangle_solid_angle(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Solid angle of the rectangle [0, x] x [0, y] of a face plane at distance 1 (signed; broadcasts).

    ``atan2(x y, sqrt(x^2 + y^2 + 1))``; a rectangle [x0, x1] x [y0, y1] subtends
    ``A(x0, y0) - A(x0, y1) - A(x1, y0) + A(x1, y1)``.
    """
    return np.arctan2(x * y, np.sqrt(x * x + y * y + 1.0))


def texel_solid_angles(n: int) -> np.ndarray:
    """Exact solid angle of every texel of a face (the same for all six faces).

    Returns
    -------
    (n, n) ndarray of float64
        Steradians; ``6 * texel_solid_angles(n).sum() == 4 pi`` to rounding.
    """
    e = texel_edges(n)
    a = face_rectangle_solid_angle(e[:, None], e[None, :])  # a[j, i] = A(e_j, e_i), symmetric
    return a[:-1, :-1] - a[:-1, 1:] - a[1:, :-1] + a[1:, 1:]


def cube_pixel_angle(n: int) -> float:
    """Angular size (radians) of a texel at a face centre: 2 atan(1/n)."""
    return 2.0 * float(np.arctan(1.0 / n))


def smallest_texel_angle(n: int) -> float:
    """Twice the least angle from any texel's centre direction to its texel's edge (radians).

    A cap of this diameter centred on any texel centre lies within that
    texel. A texel edge lies on the great circle through its end points; the
    centre's angle to it is ``asin(|c . m|)`` with m that circle's unit normal
    (a lower bound on the angle to the edge segment). About ``sqrt(2) / 3`` of
    `cube_pixel_angle` for large n (the corner texels).

    The least is always at the four corner texels (texels shrink towards the
    corners; checked against every texel for n <= 512 by
    tests/stress/test_numerics.py), so only those are evaluated, with the
    same arithmetic as for all: O(1) instead of O(n^2) arrays, which at
    n = 8192 took a minute and ~10 GB every time `planner.plan_blur` ran.
    """
    pick = np.unique([0, n - 1])  # the first and last texel along each axis
    c = texel_centres(n)[pick]
    e = texel_edges(n)
    t, s = np.meshgrid(c, c, indexing="ij")
    centre = np.stack([np.ones_like(s), s, t], axis=-1)
    centre /= np.linalg.norm(centre, axis=-1, keepdims=True)
    lo_s, hi_s = e[:-1][pick][None, :], e[1:][pick][None, :]
    lo_t, hi_t = e[:-1][pick][:, None], e[1:][pick][:, None]
    corners = {
        (k, m): np.stack(np.broadcast_arrays(1.0, sv, tv), axis=-1)
        for k, sv in (("lo", lo_s), ("hi", hi_s))
        for m, tv in (("lo", lo_t), ("hi", hi_t))
    }
    least = np.full(s.shape, np.inf)
    for a, b in (
        (("lo", "lo"), ("hi", "lo")),
        (("hi", "lo"), ("hi", "hi")),
        (("hi", "hi"), ("lo", "hi")),
        (("lo", "hi"), ("lo", "lo")),
    ):
        normal = np.cross(corners[a], corners[b])
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        least = np.minimum(least, np.arcsin(np.abs((centre * normal).sum(axis=-1))))
    return 2.0 * float(least.min())


def equirect_uv_to_directions(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit directions of equirect coordinates (u, v) in Blender's mapping.

    Returns
    -------
    (..., 3) ndarray of float64

    This is the inverse of `directions_to_equirect_uv`.
    """
    phi = (0.5 - np.asarray(u, dtype=np.float64)) * (2.0 * np.pi)
    lat = (np.asarray(v, dtype=np.float64) - 0.5) * np.pi
    phi, lat = np.broadcast_arrays(phi, lat)
    cl = np.cos(lat)
    return np.stack([cl * np.cos(phi), cl * np.sin(phi), np.sin(lat)], axis=-1)


def directions_to_equirect_uv(dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blender's equirect coordinates of directions.

    Returns
    -------
    u : (...) ndarray of float64 in [0, 1], ``0.5 - atan2(y, x) / (2 pi)``
    v : (...) ndarray of float64 in [0, 1], ``0.5 + asin(z) / pi`` (z of the unit vector)
    """
    d = np.asarray(dirs, dtype=np.float64)
    norm = np.linalg.norm(d, axis=-1)
    u = 0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2.0 * np.pi)
    v = 0.5 + np.arcsin(np.clip(d[..., 2] / norm, -1.0, 1.0)) / np.pi
    return u, v


def equirect_directions(width: int, height: int) -> np.ndarray:
    """Unit directions of all pixel centres of a width x height equirect image.

    Returns
    -------
    (height, width, 3) ndarray of float64, row 0 at the top (+Z).
    """
    u = (np.arange(width, dtype=np.float64) + 0.5) / width
    v = 1.0 - (np.arange(height, dtype=np.float64) + 0.5) / height
    return equirect_uv_to_directions(u[None, :], v[:, None])


def equirect_solid_angles(width: int, height: int) -> np.ndarray:
    """Exact solid angle of one pixel in each row of an equirect image.

    Returns
    -------
    (height,) ndarray of float64
        ``(2 pi / width) * (sin(lat_top) - sin(lat_bottom))``; the whole image
        sums to 4 pi.
    """
    lat_edges = np.pi / 2 - np.pi * np.arange(height + 1, dtype=np.float64) / height
    return (2.0 * np.pi / width) * (np.sin(lat_edges[:-1]) - np.sin(lat_edges[1:]))
