"""The thin lens's background by quadrature over the aperture: the camera path's accuracy reference.

Written from the model alone (SPEC.md, "The camera's own lens"), sharing no code with
`cubefilt_core.thin_lens` or `cubefilt_core.aperture`: a pixel whose chief ray meets the window
plane z = 1 of camera space at p sees the directions (p - u R / F, 1) for u uniform over the
unit aperture, drawn here by Cycles' own samplers (``concentric_sample_disk`` and
``regular_polygon_sample``, ``kernel/sample/mapping.h``, x divided by the ratio after), on a
stratified n x n grid of their random numbers; each direction is read bilinearly from the source
(`sample_equirect`, the renderer's Linear) and the background is their mean. Slow (n^2 reads a
point), for a few hundred points.
"""

from __future__ import annotations

import math

import numpy as np

from ..camera import Camera
from ..resample import sample_equirect

__all__ = ["aperture_samples", "thin_lens_background"]


def aperture_samples(camera: Camera, n: int = 400) -> np.ndarray:
    """(n * n, 2) stratified aperture points on the window plane, u R / F, by Cycles' samplers."""
    g = (np.arange(n) + 0.5) / n
    u, v = (a.ravel() for a in np.meshgrid(g, g))
    if camera.blades < 3:
        a, b = 2 * u - 1, 2 * v - 1  # concentric_sample_disk
        first = a * a > b * b
        r = np.where(first, a, b)
        phi = np.where(first, math.pi / 4 * b / np.where(a == 0, 1, a),
                       math.pi / 2 - math.pi / 4 * a / np.where(b == 0, 1, b))
        x, y = r * np.cos(phi), r * np.sin(phi)
    else:
        blades = camera.blades  # regular_polygon_sample: a corner's triangle, a uniform point in it, turned
        corner = np.floor(u * blades)
        s = np.sqrt(u * blades - corner)
        t = v * s
        s = 1 - s
        half = math.pi / blades
        px, py = (s + t) * math.cos(half), (s - t) * math.sin(half)
        turn = math.radians(camera.blade_rotation_deg) + corner * 2 * half
        x, y = np.cos(turn) * px - np.sin(turn) * py, np.sin(turn) * px + np.cos(turn) * py
    radius = camera.lens_mm * 1e-3 / (2.0 * camera.fstop) / camera.focus_distance
    return np.stack([x / camera.ratio, y], axis=1) * radius


def thin_lens_background(img: np.ndarray, camera: Camera, points: np.ndarray, n: int = 400) -> np.ndarray:
    """The background at window-plane points (K, 2) of a perspective `camera`: (K, C) float64."""
    right, up, forward = camera.rotation[:, 0], camera.rotation[:, 1], -camera.rotation[:, 2]
    lens = aperture_samples(camera, n)
    return np.array([sample_equirect(img, (px - lens[:, :1]) * right + (py - lens[:, 1:]) * up + forward).mean(axis=0)
                     for px, py in np.asarray(points, dtype=np.float64)])
