"""Pixels between Blender images and NumPy, and the blurred image's EXR.

Blender's `Image.pixels` are RGBA floats with rows bottom-up; cubefilt's
equirects are (H, W, C) with row 0 at the top (+Z). 8-bit sRGB images come
as sRGB-encoded values and are linearised; float images are scene linear.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import bpy
import numpy as np

from cubefilt_core.atomic_file import write_atomically
from cubefilt_core.exr import FAST_LEVEL, write_exr
from cubefilt_core.service import setup as cf_setup
from cubefilt_core.service.source import RawLayout, SourcePixels, prepare_source

from .world_nodes import WorldSetupError

#: Linear colour space names, newest first (Blender 4.0 renamed "Linear" to "Linear Rec.709").
LINEAR_COLORSPACES = ("Linear Rec.709", "Linear")


def check_pixels(image) -> tuple[int, int]:
    """The image's (width, height), once its pixels are loaded; WorldSetupError when it has none (a missing file)."""
    width, height = image.size[:]
    if width == 0 or height == 0 or not image.has_data and not _load(image):
        raise WorldSetupError(missing_pixels(image))
    return tuple(image.size[:])


def missing_pixels(image) -> str:
    """The message for an image without pixels: its file is missing or unreadable."""
    where = f" (file {bpy.path.abspath(image.filepath)!r})" if image.filepath else ""
    return (f"image {image.name!r} has no pixels{where}: the file is missing or unreadable. "
            "Fix the path in the Image Editor (or File > External Data > Find Missing Files).")


def source_layout(image, *, invalid_as_black: bool = False, output_width: int = 0) -> RawLayout:
    """How the image's `Image.pixels` are laid out, and what the blur's input is made of them.

    Raises WorldSetupError for an image with no pixels (a missing file), one
    that is not 2:1, or an 8-bit sRGB image in a file whose working colour
    space is not Rec.709 (cubefilt linearises sRGB to Rec.709 only).
    """
    width, height = check_pixels(image)
    problem = cf_setup.equirect_size_problem(image.name, width, height)
    if problem:
        raise WorldSetupError(problem)
    srgb = not image.is_float and image.colorspace_settings.name == "sRGB"
    if srgb and linear_colorspace() not in LINEAR_COLORSPACES:
        raise WorldSetupError(
            f"image {image.name!r} is 8-bit sRGB and this file's working colour space is {linear_colorspace()}: "
            "cubefilt linearises sRGB to Rec.709 only. Convert the image to a float EXR first."
        )
    return RawLayout(image.name, width, height, image.channels, bottom_up=True, srgb=srgb,
                     invalid_as_black=invalid_as_black, output_width=output_width)


def read_source(image, layout: RawLayout) -> SourcePixels:
    """The blur's input (`cubefilt_core.service.source.prepare_source`) of the image's pixels, read now."""
    buffer = np.empty(layout.values, dtype=np.float32)
    image.pixels.foreach_get(buffer)
    return prepare_source(buffer, layout)


class ChunkedRead:
    """Copy an image's pixels into a job's input in short steps, so the main thread never stalls long.

    Most of a large copy is the first write to each page of fresh memory
    (an 8192 × 4096 RGBA float buffer: 0.3–0.7 s, the copy itself 0.05–0.2 s):
    `step()` has the job make its input a chunk at a time, about `seconds` a
    call (`allocate_input`), then copies the pixels into it in one `foreach_get`.
    """

    def __init__(self, image, job, seconds: float = 0.1) -> None:
        self.image = image
        self.job = job
        self.seconds = seconds
        self.done = False

    @property
    def fraction(self) -> float:
        return 1.0 if self.done else self.job.input_fraction

    def step(self) -> bool:
        """One step; True once the pixels are in the job's input (it may start)."""
        if not self.done:
            buffer = self.job.allocate_input(self.seconds)
            if buffer is None:
                return False
            self.image.pixels.foreach_get(buffer)
            self.done = True  # the job holds the buffer: nothing here keeps it mapped
        return True


def _load(image) -> bool:
    """Ask Blender to load an image's buffer; True if it has pixels afterwards (the length loads it; reading a
    pixel would copy them all: 0.7 s for 8K)."""
    try:
        len(image.pixels)
    except (IndexError, RuntimeError):
        return False
    return image.has_data and image.size[0] > 0


def linear_colorspace() -> str:
    """The colour space `Image.pixels` of float images are in: the file's working space (Blender 5.0+), else
    linear Rec.709.

    Tagging the result with it means Blender converts nothing a second time.
    """
    working = getattr(getattr(bpy.data, "colorspace", None), "working_space", None)
    if working:
        return working
    items = bpy.types.ColorManagedInputColorspaceSettings.bl_rna.properties["name"].enum_items.keys()
    return next(name for name in LINEAR_COLORSPACES if name in items)


def new_float_image(name: str, pixels: np.ndarray):
    """A new float image holding a (H, W, 3) linear equirect (alpha 1)."""
    height, width = pixels.shape[:2]
    image = bpy.data.images.new(name, width, height, alpha=False, float_buffer=True)
    image.colorspace_settings.name = linear_colorspace()
    rgba = np.ones((height, width, 4), dtype=np.float32)
    rgba[..., :3] = pixels
    image.pixels.foreach_set(np.ascontiguousarray(rgba[::-1]).reshape(-1))
    return image


def store_result(name: str, pixels: np.ndarray | None = None, exr_path: str | None = None, half: bool = False):
    """The blurred image, packed into the .blend: nothing is left on disk (until the .blend is saved).

    The packed data is a 32-bit float EXR (with `half`, 16-bit where every
    value fits: a camera plate), so undo, saving and reloading keep the floats
    exactly: `exr_path` where the worker wrote it already (a stage's
    ``exr_path``: this thread then only loads and packs the file; the caller
    removes it), else the (H, W, 3) `pixels` written to a temporary EXR here
    (`cubefilt_core.exr.write_exr`), removed at once. `write_external` later
    moves it to a file beside the saved .blend when the preferences ask for that.
    """
    folder = None
    if exr_path is None:
        folder = tempfile.mkdtemp(prefix="cubefilt_")
        exr_path = os.path.join(folder, "result.exr")
    try:
        if folder is not None:
            write_exr(exr_path, pixels, level=FAST_LEVEL, half="auto" if half else False)
        image = bpy.data.images.load(exr_path, check_existing=False)
        image.name = name
        image.colorspace_settings.name = linear_colorspace()
        image.pack()
        image.filepath_raw = ""  # not `filepath`: that reloads the image (0.5 s for 8K)
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
    return image


def write_external(image, path: str) -> None:
    """Move a packed result to the EXR file `path` (atomically) and refer to it by a path relative to the .blend."""
    data = image.packed_file.data

    def write(temp: str) -> None:
        with open(temp, "wb") as handle:
            handle.write(data)

    write_atomically(path, write, make_folder=True)
    try:
        image.filepath = bpy.path.relpath(path)
    except ValueError:  # another drive on Windows
        image.filepath = path
    image.unpack(method="REMOVE")  # drop the packed copy: the image now reads the file
    image.reload()
