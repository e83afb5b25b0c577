"""Small shared builders for the stress suite."""

from __future__ import annotations

import math

import numpy as np

import cubefilt_core as cf

#: Every method, and those that blur explicitly (no planner).
METHODS = cf.METHODS
EXPLICIT = tuple(m for m in cf.METHODS if m != "auto")


def sun_on_sky(n: int, sun: float = 1e5, sky: float = 1e-3, where=((4, 0, 0),), size: int = 2,
               dtype=np.float32) -> np.ndarray:
    """A (6, n, n, 3) cube of `sky` with `size` x `size` texel suns of `sun` at (face, row, col) corners."""
    faces = np.full((6, n, n, 3), sky, dtype=dtype)
    for f, r, c in where:
        faces[f, r : r + size, c : c + size] = sun
    return faces


def angle_to_texels(n: int, texels: list[tuple[int, int, int]]) -> np.ndarray:
    """(6, n, n) angle in radians from every texel centre to the nearest of `texels` (face, row, col)."""
    dirs = cf.face_directions(n)
    targets = np.array([dirs[t] for t in texels])
    cos = np.clip(dirs.reshape(-1, 3) @ targets.T, -1.0, 1.0).max(axis=1)
    return np.arccos(cos).reshape(6, n, n)


def texel_angle(n: int) -> float:
    """Angle (radians) across the largest texel (at a face centre) of a face-size-n cube."""
    return 2.0 * math.atan(1.0 / n)


def solid_angles(n: int) -> np.ndarray:
    """(6, n, n, 1) texel solid angles."""
    return np.broadcast_to(cf.texel_solid_angles(n), (6, n, n))[..., None]


def energy(faces: np.ndarray) -> np.ndarray:
    """Per-channel integral of a cube over the sphere (float64)."""
    n = faces.shape[1]
    return (solid_angles(n) * faces.astype(np.float64)).sum(axis=(0, 1, 2))


def blur(faces: np.ndarray, alpha: float, method: str, **kw) -> np.ndarray:
    """`blur_cube` in float64 with one thread for the exact filter (deterministic and cheap)."""
    if method in ("exact", "auto"):
        kw.setdefault("threads", 1)
    return np.asarray(cf.blur_cube(faces, alpha, method, **kw), dtype=np.float64)
