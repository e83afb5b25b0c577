"""Regions of the sphere as unions of cones: the sky a camera can see.

A region is a tuple of cones ``(axis, half_angle_deg)``: `axis` a unit
3-vector in world coordinates (Blender's: +Z up), `half_angle_deg` in degrees
in [0, 180]. `blur_cube` and `blur_equirect` take one as ``where=``: only the
texels inside are computed, the rest are copied.

With the world visible to camera rays only (the add-on's scope
"BACKGROUND"), the blurred image is only ever looked up in the directions the
camera's pixels see. Each computed texel integrates the whole sharp input, so
those directions need no widening by alpha / 2; the margin covers the pixel
filter, texture interpolation and the renderer's own depth of field if it is
left on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .errors import InvalidCubeError
from .geometry import (
    FACE_FRAMES,
    directions_to_face_st,
    equirect_solid_angles,
    face_directions,
    texel_centres,
    texel_solid_angles,
)

__all__ = [
    "Cone",
    "check_region",
    "frustum_cone",
    "camera_region",
    "camera_margin_deg",
    "region_contains",
    "region_covers",
    "region_fraction",
    "rotate_region",
    "region_to_list",
    "region_from_list",
    "cube_region_mask",
    "upsampling_support_mask",
    "equirect_region_mask",
    "check_cube_where",
    "cube_mask_fraction",
    "equirect_mask_fraction",
]

#: A cone: (unit axis (3,), half-angle in degrees).
Cone = tuple[np.ndarray, float]


def _check_cone(cone: object) -> Cone:
    if not (isinstance(cone, (tuple, list)) and len(cone) == 2):
        raise InvalidCubeError(f"a region cone must be a pair (axis, half_angle_deg); got {cone!r}.")
    try:
        axis = np.asarray(cone[0], dtype=np.float64)
        half = float(cone[1])
    except (TypeError, ValueError):
        raise InvalidCubeError(f"a region cone must be (3-vector, degrees); got {cone!r}.") from None
    if axis.shape != (3,) or not np.isfinite(axis).all() or not np.linalg.norm(axis) > 0:
        raise InvalidCubeError(f"a region cone's axis must be a non-zero finite 3-vector; got {cone[0]!r}.")
    if not 0.0 <= half <= 180.0:
        raise InvalidCubeError(f"a region cone's half-angle must be in [0, 180] degrees; got {cone[1]!r}.")
    return axis / np.linalg.norm(axis), half


def _is_angle(value: object) -> bool:
    """A plain real number (a cone's half-angle), not a cone or a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def check_region(region: object) -> tuple[Cone, ...]:
    """Validate a region: one cone ``(axis, half_deg)`` or a non-empty sequence of cones.

    Returns
    -------
    tuple of cones with unit axes.
    """
    if isinstance(region, tuple) and len(region) == 2 and _is_angle(region[1]):
        return (_check_cone(region),)
    if isinstance(region, Sequence) and not isinstance(region, str) and len(region) > 0:
        return tuple(_check_cone(c) for c in region)
    raise InvalidCubeError(
        f"a region must be a cone (axis, half_angle_deg) or a non-empty list of cones; got {region!r}."
    )


def region_contains(region: object, directions: np.ndarray) -> np.ndarray:
    """Which directions lie in the region (closed cones).

    Parameters
    ----------
    region : cone or sequence of cones
    directions : (..., 3) ndarray of unit vectors

    Returns
    -------
    (...) ndarray of bool
    """
    cones = check_region(region)
    d = np.asarray(directions, dtype=np.float64)
    inside = np.zeros(d.shape[:-1], dtype=bool)
    for axis, half in cones:
        inside |= d @ axis >= math.cos(math.radians(half)) - 1e-12
    return inside


def cube_region_mask(region: object, n: int) -> np.ndarray:
    """(6, n, n) bool mask of the cube texels whose centre lies in the region."""
    return region_contains(region, face_directions(n))


def equirect_region_mask(region: object, width: int, height: int, rows_per_chunk: int = 256) -> np.ndarray:
    """(height, width) bool mask of the equirect pixels whose centre lies in the region.

    `region_contains` of the pixel centres (`equirect_uv_to_directions`), with
    the direction's cosines and sines taken once per row and per column (the
    trigonometry of every pixel was most of an 8K mask's time); computed in
    chunks of rows, so an 8K equirect needs no (H, W, 3) float64 array.
    """
    cones = check_region(region)
    mask = np.empty((height, width), dtype=bool)
    phi = (0.5 - (np.arange(width) + 0.5) / width) * (2.0 * np.pi)  # as equirect_uv_to_directions
    cos_phi, sin_phi = np.cos(phi), np.sin(phi)
    for r0 in range(0, height, rows_per_chunk):
        r1 = min(height, r0 + rows_per_chunk)
        lat = ((1.0 - (np.arange(r0, r1) + 0.5) / height) - 0.5) * np.pi
        cl, sl = np.cos(lat)[:, None], np.sin(lat)[:, None]
        x, y = cl * cos_phi, cl * sin_phi
        inside = np.zeros((r1 - r0, width), dtype=bool)
        for axis, half in cones:
            inside |= x * axis[0] + y * axis[1] + sl * axis[2] >= math.cos(math.radians(half)) - 1e-12
        mask[r0:r1] = inside
    return mask


def region_fraction(region: object, n: int = 64) -> float:
    """Share of the sphere's solid angle inside the region, in [0, 1].

    Measured on a face-size-`n` cube (exact texel solid angles, texel-centre
    inclusion): accurate to about a texel's width along the region's edge.
    """
    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n))
    return float(omega[cube_region_mask(region, n)].sum() / (4.0 * math.pi))


def frustum_cone(corner_directions: np.ndarray) -> Cone:
    """A cone holding a camera's whole view pyramid.

    Parameters
    ----------
    corner_directions : (4, 3) ndarray
        Directions (world space, any length) through the four corners of the
        camera's frame.

    Returns
    -------
    (axis, half_angle_deg): axis the normalised mean of the unit corners; the
    half-angle is the largest angle to a corner, which bounds the whole view:
    the pyramid is a convex spherical quadrilateral, and the angle from a point
    inside it to its boundary is largest at a vertex.
    """
    c = np.asarray(corner_directions, dtype=np.float64)
    if c.shape != (4, 3) or not np.isfinite(c).all():
        raise InvalidCubeError(f"corner_directions must be a finite (4, 3) array; got shape {c.shape}.")
    norms = np.linalg.norm(c, axis=1, keepdims=True)
    if not (norms > 0).all():
        raise InvalidCubeError("corner_directions must be non-zero vectors.")
    c = c / norms
    axis = c.mean(axis=0)
    length = np.linalg.norm(axis)
    if length < 1e-9:
        raise InvalidCubeError("the camera's frame corners do not bound a view of under 180 degrees.")
    axis /= length
    half = math.degrees(max(math.acos(min(1.0, float(axis @ corner))) for corner in c))
    return axis, half


def camera_region(frames_corner_directions: Sequence[np.ndarray], margin_deg: float) -> tuple[Cone, ...]:
    """The region a camera sees over several frames, widened by `margin_deg`.

    Parameters
    ----------
    frames_corner_directions : sequence of (4, 3) arrays
        The frame-corner directions of each distinct camera pose (and lens).
    margin_deg : float
        Degrees added to every cone's half-angle (>= 0).

    Returns
    -------
    tuple of cones, one per distinct pose, half-angles capped at 180.
    """
    if not margin_deg >= 0.0:
        raise InvalidCubeError(f"margin_deg must be >= 0; got {margin_deg!r}.")
    cones: list[Cone] = []
    for corners in frames_corner_directions:
        axis, half = frustum_cone(corners)
        cone = (axis, min(180.0, half + margin_deg))
        # drop a pose inside one already kept (a static camera: one cone)
        if not any(region_covers((kept,), cone) for kept in cones):
            cones = [k for k in cones if not region_covers((cone,), k)] + [cone]
    if not cones:
        raise InvalidCubeError("camera_region needs at least one camera pose.")
    return tuple(cones)


def region_covers(region: object, cone: object) -> bool:
    """Whether a cone lies inside some single cone of the region.

    Cone B lies in cone A when angle(a, b) + half_b <= half_A. A cone spread over
    several of the region's cones is reported as not covered (conservative:
    the add-on then warns that the camera may see sky outside the region).
    """
    b_axis, b_half = _check_cone(cone)
    for axis, half in check_region(region):
        between = math.degrees(math.acos(max(-1.0, min(1.0, float(axis @ b_axis)))))
        if between + b_half <= half + 1e-9:
            return True
    return False


def camera_margin_deg(equirect_width: int, renderer_coc_deg: float = 0.0) -> float:
    """Degrees to widen the camera's view by before computing only that region.

    Four equirect pixels (at least 1 degree) cover the pixel filter, the
    texture's bilinear lookup and the working cube's interpolation; half the
    renderer's own depth-of-field diameter covers camera rays that a lens left
    on spreads beyond the frame.
    """
    return max(1.0, 4.0 * 360.0 / equirect_width) + 0.5 * max(0.0, float(renderer_coc_deg))


def rotate_region(region: object, matrix: np.ndarray) -> tuple[Cone, ...]:
    """The region with every axis multiplied by a (3, 3) rotation (world -> texture directions)."""
    m = np.asarray(matrix, dtype=np.float64)
    return tuple((m @ axis / np.linalg.norm(m @ axis), half) for axis, half in check_region(region))


def region_to_list(region: object) -> list[list[float]]:
    """A region as JSON-able [[x, y, z, half_deg], ...] (for storing and for request keys)."""
    return [[float(a) for a in axis] + [float(half)] for axis, half in check_region(region)]


def region_from_list(values: Sequence[Sequence[float]]) -> tuple[Cone, ...]:
    """Inverse of `region_to_list`."""
    return check_region([(np.asarray(v[:3], dtype=np.float64), float(v[3])) for v in values])


def upsampling_support_mask(where: np.ndarray, size: int) -> np.ndarray:
    """Texels of a face-size-`size` cube that bilinear upsampling of `where` reads.

    Marks the coarse texels containing each masked fine texel's direction
    offset by up to two coarse texels along both face axes, so the texels a
    bilinear sample needs are all computed, across seams too (where the
    padding it reads is itself interpolated).
    """
    n = where.shape[1]
    f, j, i = np.nonzero(where)
    c = texel_centres(n)
    mask = np.zeros((6, size, size), dtype=bool)
    step = 2.0 / size
    # a bilinear sample next to a seam reads padding, itself a bilinear read one
    # texel further into the neighbour face: two coarse texels either way
    offsets = tuple(k * step for k in (-2, -1, 0, 1, 2))
    for ds in offsets:
        for dt in offsets:
            frames = FACE_FRAMES[f]
            d = frames[:, 0] + (c[i] + ds)[:, None] * frames[:, 1] + (c[j] + dt)[:, None] * frames[:, 2]
            face, s, t = directions_to_face_st(d)
            col = np.clip(np.floor((s + 1.0) * 0.5 * size), 0, size - 1).astype(np.int64)
            row = np.clip(np.floor((t + 1.0) * 0.5 * size), 0, size - 1).astype(np.int64)
            mask[face, row, col] = True
    return mask


def check_cube_where(where: object, n: int) -> np.ndarray | None:
    """Validate `where`: a (6, n, n) bool mask, or a region (a cone (axis, half-angle in degrees) or a list of
    cones)."""
    if where is None:
        return None
    if isinstance(where, (tuple, list)):
        return cube_region_mask(where, n)
    if not isinstance(where, np.ndarray) or where.dtype != np.bool_:
        raise TypeError(
            f"where must be a bool ndarray of shape (6, {n}, {n}), a cone (axis, half_angle_deg), a list of cones "
            "or None; got "
            + (f"an ndarray of dtype {where.dtype}" if isinstance(where, np.ndarray) else type(where).__name__)
            + "."
        )
    if where.shape != (6, n, n):
        raise InvalidCubeError(f"where must have shape (6, {n}, {n}); got {where.shape}.")
    return where


def cube_mask_fraction(where: np.ndarray) -> float:
    """Share of the sphere's solid angle in a (6, n, n) texel mask."""
    omega = np.broadcast_to(texel_solid_angles(where.shape[1]), where.shape)
    return float(omega[where].sum() / (4.0 * math.pi))


def equirect_mask_fraction(mask: np.ndarray) -> float:
    """Share of the sphere's solid angle in a (H, W) pixel mask of an equirect."""
    height, width = mask.shape
    return float(equirect_solid_angles(width, height) @ mask.sum(axis=1) / (4.0 * math.pi))
