"""Where blurred images live: packed in the .blend (default), or EXR files beside it, written on save.

Nothing is written to disk before the .blend is saved: a result is created
packed (`image_pixels.store_result`). With the preference "Files beside the
.blend", saving moves each result the file uses to ``//cubefilt/`` and
refers to it there. Results no longer used (a re-blur replaced them) are
not saved into the .blend by Blender (no users), and their files are
removed on save, so nothing is left behind.
"""

from __future__ import annotations

import os

import bpy
from bpy.app.handlers import persistent

from cubefilt_core.errors import CubefiltError
from cubefilt_core.service import naming as cf_naming

from . import image_pixels
from .world_nodes import PLATE_WINDOW

#: ID property on a blurred image: the request key it answers (`blurring`).
IMAGE_KEY = "cubefilt_key"
#: A camera plate's IMAGE_KEY is its result's key plus this (kept, written and dropped like a result).
PLATE_SUFFIX = ":plate"


def find_plate(key: str) -> bpy.types.Image | None:
    """The camera plate made with the result answering `key`, or None."""
    for image in bpy.data.images:
        if image.get(IMAGE_KEY) == key + PLATE_SUFFIX and PLATE_WINDOW in image:
            return image
    return None


class StorageError(CubefiltError, OSError):
    """Keeping a blurred image failed: the disk is full, or Blender could not write, load or pack the file."""


def storage_error(exc: BaseException) -> StorageError:
    """The `StorageError` for an OSError or a RuntimeError (Blender's) raised while keeping a result."""
    error = StorageError(f"the blurred image could not be kept: {exc}")
    error.__cause__ = exc
    return error

STORAGE_ITEMS = [
    ("PACKED", "Packed in the .blend", "Blurred images are saved inside the .blend file"),
    ("EXTERNAL", "Files beside the .blend", "Blurred images are written on save as EXR files into a cubefilt "
                                            "folder beside the .blend (relative paths)"),
]


class CUBEFILT_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    storage: bpy.props.EnumProperty(name="Blurred Images", description="Where blurred images are kept when the "
                                    ".blend is saved (nothing is written before)", items=STORAGE_ITEMS,
                                    default="PACKED")

    def draw(self, context):
        self.layout.prop(self, "storage")


def storage_mode() -> str:
    """The preference: "PACKED" or "EXTERNAL" ("PACKED" when the add-on runs without its preferences)."""
    addon = bpy.context.preferences.addons.get(__package__)
    return addon.preferences.storage if addon is not None else "PACKED"


def _results():
    """The blurred still images (an animated bake's image sequence is files already: `animated`)."""
    return [image for image in bpy.data.images if IMAGE_KEY in image and image.source != "SEQUENCE"]


def externalise_results(blend_path: str, gather: bool = False) -> list[str]:
    """Write every packed result the file uses to ``cubefilt/`` beside `blend_path`; returns the files written.

    With `gather`, a used result already in a file elsewhere (a reused result
    of another .blend) is copied there too, so the folder holds all of them.
    """
    written = []
    for image in _results():
        if image.users == 0:
            continue
        path = cf_naming.result_file_path(blend_path, image.name, image[IMAGE_KEY])
        if image.packed_file is None and gather and os.path.abspath(bpy.path.abspath(image.filepath)) != path:
            image.pack()
        if image.packed_file is not None:
            image_pixels.write_external(image, path)
            written.append(path)
    return written


def drop_unused_results(files: bool = True) -> list[str]:
    """Remove results no longer used (a re-blur replaced them) and, with `files`, the files only they referred to.

    Returns the files removed."""
    removed = []
    used = {bpy.path.abspath(image.filepath) for image in bpy.data.images
            if image.filepath and (image.users > 0 or IMAGE_KEY not in image)}
    for image in _results():
        if image.users > 0 or image.use_fake_user:
            continue
        path = bpy.path.abspath(image.filepath) if image.filepath else ""
        bpy.data.images.remove(image)
        if (files and path and path not in used and os.path.basename(os.path.dirname(path)) == "cubefilt"
                and os.path.isfile(path)):
            os.remove(path)
            removed.append(path)
    return removed


@persistent
def _save_pre(*args) -> None:
    blend_path = args[0] if args and isinstance(args[0], str) and args[0] else bpy.data.filepath
    drop_unused_results()
    if blend_path and storage_mode() == "EXTERNAL":
        externalise_results(blend_path)


def register() -> None:
    bpy.utils.register_class(CUBEFILT_AP_preferences)
    bpy.app.handlers.save_pre.append(_save_pre)


def unregister() -> None:
    if _save_pre in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(_save_pre)
    bpy.utils.unregister_class(CUBEFILT_AP_preferences)
