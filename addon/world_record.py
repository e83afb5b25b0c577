"""The world's record of its last blur: wire a result in, revert it, drop a stale one.

The record is a `cubefilt_core.service.record.BlurRecord`, kept as JSON in the ID
property ``world["cubefilt_record"]`` (the .blend carries it). While a world
has one, its original image keeps a fake user, so Revert can restore it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import bpy

from cubefilt_core.service.record import STAMPED_FIGURES, BlurRecord, run_figures

from . import world_nodes
from .scene_request import SceneRequest
from .storage import IMAGE_KEY, drop_unused_results, find_plate

if TYPE_CHECKING:
    from cubefilt_core.blur import BlurInfo

#: ID property holding the JSON record of the last blur on a world.
RECORD_KEY = "cubefilt_record"  # not "cubefilt": before 5.0 that ID property holds World.cubefilt (the settings)


def load_record(world: bpy.types.World | None) -> BlurRecord | None:
    """The world's record of the last blur, or None; raises `RecordError` for a record that cannot be read."""
    text = world.get(RECORD_KEY) if world is not None else None
    return BlurRecord.from_json(text) if isinstance(text, str) and text else None


def record_tree(world: bpy.types.World, record: BlurRecord) -> bpy.types.NodeTree | None:
    """The node tree the record changed: the world's, or its node group (None if the group is gone)."""
    return world.node_tree if not record.group else bpy.data.node_groups.get(record.group)


def apply(req: SceneRequest, image: bpy.types.Image, info: BlurInfo | None = None,
          plate: bpy.types.Image | None = None) -> BlurRecord:
    """Wire `image` into the world for the request's scope (after reverting any earlier blur); record it.

    `info`: the run that made the image; without it (a preview, a reused
    result) the figures stamped on the image are recorded, if any. `plate`:
    the camera's plate (`storage.find_plate`), which camera rays read over the frame.
    """
    previous = load_record(req.world)
    fake_user_before = previous.fake_user_before if previous else req.source.use_fake_user
    unapply(req.world)
    wiring = world_nodes.wire(req.blur.scope, req.tree, req.env_node, req.source, image, plate)
    req.source.use_fake_user = True
    if info is not None:
        figures, notes = run_figures(info), req.notes + tuple(info.notes)
    else:
        figures = {name: image.get("cubefilt_" + name) for name in STAMPED_FIGURES}
        figures, notes = {k: v for k, v in figures.items() if v is not None}, req.notes
    record = BlurRecord.for_request(
        req.blur, wiring, group="" if req.tree == req.world.node_tree else req.tree.name,
        fake_user_before=fake_user_before, result=image.name, notes=notes, figures=figures,
    )
    req.world[RECORD_KEY] = record.to_json()
    return record


def stamp(image: bpy.types.Image, info: BlurInfo) -> None:
    """Keep the run's figures on the result image, so a reuse of it can still show them."""
    figures = run_figures(info)
    for name in STAMPED_FIGURES:
        image["cubefilt_" + name] = figures[name]


def rewire(req: SceneRequest, record: BlurRecord) -> bool:
    """Wire an earlier record's result in again, as it was (a cancelled blur's preview had replaced it).

    Returns False (and changes nothing) when its image is gone.
    """
    image = bpy.data.images.get(record.result)
    if image is None:
        return False
    wiring = world_nodes.wire(record.scope, req.tree, req.env_node, req.source, image, find_plate(record.key))
    if record.sequence is not None:  # an animated bake: frame f plays file f again (`animated.finish`)
        first, last, _ = record.sequence
        world_nodes.set_image_user(world_nodes.result_node(req.tree, record.with_wiring(wiring)), first,
                                   last - first + 1, first - 1, True)
    req.source.use_fake_user = True
    req.world[RECORD_KEY] = record.with_wiring(wiring).to_json()
    return True


def unapply(world: bpy.types.World) -> None:
    """Revert the world's recorded blur (wiring and the original's fake user); no-op without a record."""
    record = load_record(world)
    if record is None:
        return
    tree = record_tree(world, record)
    if tree is None:
        raise world_nodes.WorldSetupError(f"the node group {record.group!r} that cubefilt changed is gone.")
    world_nodes.revert(tree, record)
    _drop_record(world, record)


def revert(world: bpy.types.World) -> None:
    """The artist's Revert (and Renderer DOF): `unapply`, then remove every blurred image nothing uses any more
    (this blur's result, its camera plate or image sequence, and the results earlier re-blurs replaced), so the
    file keeps no orphan. Files beside the .blend (external storage, a bake's frames) stay: an undo of the
    Revert brings the images back and reads them.

    A re-blur replacing a result keeps the old one instead (`unapply` alone), so going back to earlier
    settings reuses it until a Revert or a save.
    """
    record = load_record(world)
    unapply(world)
    if record is None:
        return
    for image in (bpy.data.images.get(record.result), find_plate(record.key)):
        if image is not None and image.source == "SEQUENCE" and IMAGE_KEY in image and image.users == 0 and \
                not image.use_fake_user:
            bpy.data.images.remove(image)  # a bake's image sequences (not among `drop_unused_results`' stills)
    drop_unused_results(files=False)


def forget(world: bpy.types.World, record: BlurRecord) -> None:
    """Drop a stale record: undo the nodes and links it added, leave the image the node shows now."""
    tree = record_tree(world, record)
    if tree is not None and world_nodes.recorded_source_node(tree, record) is not None:
        world_nodes.revert(tree, record, restore_image=False)
    _drop_record(world, record)


def _drop_record(world: bpy.types.World, record: BlurRecord) -> None:
    original = bpy.data.images.get(record.original)
    if original is not None:
        original.use_fake_user = record.fake_user_before
    del world[RECORD_KEY]
