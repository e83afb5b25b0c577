"""The thin lens's background by quadrature over the aperture: the camera path's accuracy reference.

Written from the model alone (SPEC.md, "The camera's own lens"), sharing no code with
`cubefilt_core.thin_lens` or `cubefilt_core.aperture`: a pixel whose chief ray meets the window
plane z = 1 of camera space at p sees the directions (p - u R / F, 1) for u uniform over the
unit aperture, drawn here by Cycles' own samplers (``concentric_sample_disk`` and
``regular_polygon_sample``, ``kernel/sample/mapping.h``, x divided by the ratio after), on a
stratified n x n grid of their random numbers; each direction is read bilinearly from the source
(`sample_equirect`, the renderer's Linear) or through the cubic B-spline (`cubic_read`, the
renderer's Cubic), and the background is their mean. Slow (n^2 reads a point), for a few hundred
points.
"""

from __future__ import annotations

import math

import numpy as np

from ..camera import Camera
from ..resample import sample_equirect

__all__ = ["aperture_samples", "cubic_read", "thin_lens_background"]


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


def cubic_read(img: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """The source read at directions (P, 3) as Cycles' Cubic reads a texture: (P, C) float64.

    The uniform cubic B-spline, B(t) = (4 - 6 t^2 + 3 |t|^3) / 6 for |t| <= 1 and (2 - |t|)^3 / 6
    for 1 <= |t| <= 2, over the 4 x 4 pixel centres around the point (x = u W - 1/2 in pixels),
    longitude wrapping, and a row past a pole read half a turn away (as `sample_equirect`).
    """
    height, width = img.shape[:2]
    d = np.asarray(dirs, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    x = (0.5 - np.arctan2(d[:, 1], d[:, 0]) / (2 * math.pi)) * width - 0.5
    y = (0.5 - np.arcsin(np.clip(d[:, 2], -1.0, 1.0)) / math.pi) * height - 0.5  # rows from the top

    def spline(t: np.ndarray) -> np.ndarray:
        a = np.abs(t)
        return np.where(a <= 1, (4 - 6 * a**2 + 3 * a**3) / 6, np.where(a <= 2, (2 - a) ** 3 / 6, 0.0))

    out = np.zeros((len(d), img.shape[2]))
    for row in range(-1, 3):
        r = np.floor(y).astype(int) + row
        wy = spline(y - r)
        turned = (r < 0) | (r >= height)
        r_in = np.clip(np.where(r < 0, -1 - r, np.where(r >= height, 2 * height - 1 - r, r)), 0, height - 1)
        for col in range(-1, 3):
            c = np.floor(x).astype(int) + col
            c_in = (c + np.where(turned, width // 2, 0)) % width
            out += (spline(x - c) * wy)[:, None] * img[r_in, c_in]
    return out


def thin_lens_background(img: np.ndarray, camera: Camera, points: np.ndarray, n: int = 400,
                         interpolation: str = "Linear") -> np.ndarray:
    """The background at window-plane points (K, 2) of a perspective `camera`: (K, C) float64.

    `interpolation`: "Linear" (bilinear, `sample_equirect`) or "Cubic" (`cubic_read`).
    """
    right, up, forward = camera.rotation[:, 0], camera.rotation[:, 1], -camera.rotation[:, 2]
    lens = aperture_samples(camera, n)
    read = sample_equirect if interpolation == "Linear" else cubic_read
    return np.array([read(img, (px - lens[:, :1]) * right + (py - lens[:, 1:]) * up + forward).mean(axis=0)
                     for px, py in np.asarray(points, dtype=np.float64)])
