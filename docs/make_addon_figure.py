"""Render the example scene before and after the add-on's blur: docs/addon_before_after.jpg.

Run with the bpy module from the repository root::

    .venv/bin/python docs/make_addon_figure.py [--alpha 8] [--samples 64]

Builds `blend_examples/build_scenes.py`'s Suzanne scene, renders it with
Cycles at 480 x 270 (the scene's view transform, as an artist sees it), runs
`bpy.ops.world.cubefilt_blur(alpha, scope='BACKGROUND')`, renders again, and
writes the two renders stacked (top: sharp HDRI, bottom: blurred).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

import bpy  # noqa: F401  (first: build_scenes imports bmesh)
import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [REPO, os.path.join(REPO, "blend_examples")]

import build_scenes  # noqa: E402

import addon  # noqa: E402
from cubefilt_core.imageio import ImageMeta, read_image, write_image  # noqa: E402


def render(scene, path: str) -> np.ndarray:
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    return read_image(path)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--alpha", type=float, default=8.0)
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--out", default=os.path.join(REPO, "docs", "addon_before_after.jpg"))
    args = parser.parse_args()
    scene = build_scenes.build_suzanne_forest()
    addon.register()
    scene.render.resolution_x, scene.render.resolution_y = 480, 270
    scene.cycles.samples = args.samples
    scene.cycles.device = "CPU"
    scene.render.image_settings.file_format = "PNG"
    with tempfile.TemporaryDirectory() as folder:
        before = render(scene, os.path.join(folder, "before.png"))
        bpy.ops.world.cubefilt_blur(alpha=args.alpha, scope="BACKGROUND")
        after = render(scene, os.path.join(folder, "after.png"))
    write_image(args.out, np.concatenate([before[..., :3], after[..., :3]], axis=0),
                ImageMeta(colorspace="srgb", file_format="jpeg", pixel_type="uint8"))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
