"""Make docs/profiles.png: point lights on a dark sky blurred with each lens profile.

A cube of face size 256 holds a dark blue sky (0.002) and five one-texel
lights (radiance 3000) near the centre of the +Z face; each profile's exact
blur (alpha = 16 degrees) is computed only on the middle 128 x 128 texels of
that face (``where=``), which, the face being a gnomonic projection, is
shown as a perspective view. One exposure for all panels, Reinhard
tonemapping, sRGB. The last panel is the blur of one light along a line
through its centre against the angle from it: the rings' weights.

Run: ``.venv/bin/python docs/make_profiles_figure.py`` (a few seconds).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import cubefilt_core as cf

N = 256
ALPHA = 16.0
CROP = slice(N // 2 - 64, N // 2 + 64)
LIGHTS = [(128, 128), (100, 96), (104, 118), (150, 160), (160, 100)]  # (row, col) on +Z
PROFILES = ("uniform", "bright_rim", "bright_center")


def _srgb(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 0.0031308), 1 / 2.4) - 0.055)


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    faces = np.empty((6, N, N, 3))
    faces[:] = (0.0010, 0.0015, 0.0030)
    for row, col in LIGHTS:
        faces[4, row, col] = (3000.0, 2800.0, 2400.0)
    where = np.zeros((6, N, N), bool)
    where[4, CROP, CROP] = True
    panels = {}
    for name in PROFILES:
        out = cf.blur_cube(faces, ALPHA, "exact", profile=name, where=where, threads=2)
        panels[name] = out[4, CROP, CROP]
    exposure = 0.6 / float(panels["uniform"][64 - 1, 64 - 1].mean())  # a lit disk ~0.6 before tonemapping
    fig, axes = plt.subplots(1, 4, figsize=(13.2, 3.6), gridspec_kw={"width_ratios": [1, 1, 1, 1.25]})
    for ax, name in zip(axes, PROFILES):
        x = panels[name] * exposure
        ax.imshow(np.clip(_srgb(x / (1.0 + x)), 0.0, 1.0), interpolation="nearest")
        ax.set_title(f'profile="{name}"', fontsize=10)
        ax.set_axis_off()
    # a cut through the centre light (row 128 of +Z, output texels to its right)
    cols = np.arange(128, 128 + 23)
    d = cf.face_directions(N)
    angle = np.degrees(np.arccos(np.clip(d[4, 128, cols] @ d[4, 128, 128], -1.0, 1.0)))
    ax = axes[3]
    for name in PROFILES:
        cut = panels[name][128 - CROP.start, cols - CROP.start, 1]
        ax.plot(angle, cut / panels["uniform"][128 - CROP.start, 128 - CROP.start, 1], drawstyle="steps-mid",
                label=name)
    ax.axvline(ALPHA / 2, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("angle from the light (degrees)")
    ax.set_ylabel("blur / uniform blur at the centre")
    ax.set_title(f"one light, alpha = {ALPHA:g} deg", fontsize=10)
    ax.legend(fontsize=8, frameon=False)
    fig.tight_layout()
    path = Path(__file__).with_name("profiles.png")
    fig.savefig(path, dpi=90)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
