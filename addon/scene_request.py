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
from cubefilt_core.service.source import RawLayout, SourceInfo


@dataclasses.dataclass(frozen=True, eq=False)
class SceneRequest:
    """A blur request gathered from Blender (on the main thread): the data-blocks, the pixels, the core's request."""

    world: bpy.types.World
    tree: bpy.types.NodeTree  # holding env_node: the world's tree or a node group's
    env_node: bpy.types.ShaderNodeTexEnvironment
    source: bpy.types.Image  # the original image
    #: (H, W, 3) float32 linear, reduced to blur.width; None when left to the worker (`layout`; blur.key None)
    pixels: np.ndarray | None
    blur: BlurRequest
    notes: tuple[str, ...]  # for the artist, about what was gathered
    #: When the artist asked (`time.perf_counter`, as gathering began): a result's recorded seconds count from
    #: here, so the artist is told the time they waited, not only the computation's.
    asked_at: float = dataclasses.field(default_factory=time.perf_counter)
    #: How the source's `Image.pixels` make the blur's input (`cubefilt_core.service.source`)
    layout: RawLayout | None = None

    def with_source(self, info: SourceInfo) -> SceneRequest:
        """The request once a worker has prepared the pixels: its key from their digest, their note added."""
        notes = self.notes + ((info.note,) if info.note else ())
        return dataclasses.replace(self, blur=self.blur.with_digest(info.digest), notes=notes)
