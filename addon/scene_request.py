"""A blur request gathered from the scene: the data-blocks it changes, the source's pixels, the core's request.

`blurring.gather` makes one on the main thread; `blurring`, `interactive`, `animated` and
`world_record` take it. A module of its own so that none of them imports another for its type.
"""

from __future__ import annotations

import dataclasses
import time

import bpy
import numpy as np

from cubefilt_core.service.request import BlurRequest


@dataclasses.dataclass(frozen=True, eq=False)
class SceneRequest:
    """A blur request gathered from Blender (on the main thread): the data-blocks, the pixels, the core's request."""

    world: bpy.types.World
    tree: bpy.types.NodeTree  # holding env_node: the world's tree or a node group's
    env_node: bpy.types.ShaderNodeTexEnvironment
    source: bpy.types.Image  # the original image
    pixels: np.ndarray  # (H, W, 3) float32 linear, reduced to blur.width
    blur: BlurRequest
    notes: tuple[str, ...]  # for the artist, about what was gathered
    #: When the artist asked (`time.perf_counter`, as gathering began): a result's recorded seconds count from
    #: here, so the artist is told the time they waited, not only the computation's.
    asked_at: float = dataclasses.field(default_factory=time.perf_counter)
