"""The bundled example HDRI, and Blender's studio HDRIs where a bpy wheel is installed.

`EXAMPLE_HDRI` is Blender's CC0 "forest" studio HDRI (1024 x 512, scene-linear
OpenEXR, by Greg Zaal / Poly Haven; see LICENSE-forest.txt beside it): the
input of ``cubefilt demo``, the benchmark and the tests.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

__all__ = ["EXAMPLE_HDRI", "STUDIO_HDRIS_ENV", "studio_hdri"]

#: Path of the bundled example equirect (1024 x 512 OpenEXR).
EXAMPLE_HDRI = Path(__file__).parent / "forest.exr"


#: Environment variable naming a folder that holds the studio HDRIs (``<name>.exr``), searched before the bpy wheel:
#: for a Python that has no bpy wheel (Python 3.10, where PyPI has none) but may read another's files.
STUDIO_HDRIS_ENV = "CUBEFILT_STUDIO_HDRIS"


def studio_hdri(name: str) -> Path | None:
    """Path of one of Blender's CC0 studio HDRIs ("city", "forest", ...) in an installed bpy wheel, or None.

    The bpy wheel keeps them under ``bpy/<version>/datafiles/studiolights/world/<name>.exr``; the folder
    in the environment variable `STUDIO_HDRIS_ENV`, when set, is looked in first.
    """
    folder = os.environ.get(STUDIO_HDRIS_ENV)
    if folder and (Path(folder) / f"{name}.exr").is_file():
        return Path(folder) / f"{name}.exr"
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.origin:
        return None
    for path in Path(spec.origin).parent.glob(f"*/datafiles/studiolights/world/{name}.exr"):
        return path
    return None
