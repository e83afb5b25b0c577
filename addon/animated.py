"""An animated lens in Blender: read every frame's camera, bake one image per distinct blur into a sequence.

With Lens = Animated, Blur bakes the frame range: `prepare_bake` reads each
frame's lens and view (`frame_lenses`), and `cubefilt_core.service.animation` groups
the frames by alpha and gives each group its region. With Scope Background
each frame is blurred by its camera's own lens (`frame_cameras`,
`cubefilt_core.thin_lens`), so only frames with equal cameras share an image
(`group_cameras`: a focus pull or a pan is an image per frame). Each group's image is
computed once (`compute_group`: blocking from scripts, in the worker process
from the UI, `InteractiveBake`) and written as the EXR of each of its frames
(`write_group`: one file, the other frames hard links to it) into a new
folder ``cubefilt/<world>/<key>.part`` beside the saved .blend. With its
own lens each group also gets its camera plate first (`plate_stage`, 16-bit
floats where they fit; the group's blur reuses its grid), written beside
its frames the same way (`write_plate`; a blank 1 x 1 file for frames that
read none, `begin`). Only when every frame is written is the folder renamed
into place and wired in (`finish`): an image sequence (``source='SEQUENCE'``)
on the node that shows the result, its image user playing frame f's file on
frame f, and the plates as a second sequence on the plate lookup, each
frame's geometry keyframed on its sockets (`world_nodes.PLATE_WINDOWS`). The .blend
then renders correctly anywhere, a render farm's nodes included, with no
add-on installed there: the blur is files, not a handler. Esc or an error
removes the part folder; the world is untouched until `finish`.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import time

import bpy
import numpy as np

from cubefilt_core import region as cf_region
from cubefilt_core.camera import Camera
from cubefilt_core.errors import CubefiltError
from cubefilt_core.exr import FAST_LEVEL, write_exr
from cubefilt_core.service import animation as cf_animation
from cubefilt_core.service import request as cf_request
from cubefilt_core.service import worker as cf_worker
from cubefilt_core.service.job import BlurJob, Stage
from cubefilt_core.service.record import BlurRecord

from . import blurring, camera_view, image_pixels, world_nodes
from .interactive import InteractiveJob
from .scene_request import SceneRequest
from .storage import IMAGE_KEY, PLATE_SUFFIX, storage_error
from .world_record import RECORD_KEY, apply

#: A bake's camera plates are the files <stem>_plate_0001.exr ... beside its frames' (`plate_paths`).
PLATE_STEM = "_plate"


class BakeError(CubefiltError):
    """The shot cannot be baked as it is; the message says why and what to do."""


@dataclasses.dataclass(frozen=True, eq=False)
class Bake:
    """An animated blur, prepared: the source, the frames' groups, each group's request, where the files go."""

    req: SceneRequest  # the source and the first group's request (what the record keeps)
    frames: tuple[int, ...]
    groups: tuple[cf_animation.FrameGroup, ...]
    requests: tuple[cf_request.BlurRequest, ...]  # one per group
    key: str  # the whole bake's request key
    folder: str  # absolute: cubefilt/<world>/<key[:8]>
    stem: str  # file names: <stem>_0001.exr ...
    alpha_range: tuple[float, float]  # degrees: the smallest and largest of the frames' blurs
    own_lens: bool = False  # each frame blurred by its camera's own lens (Scope Background), not the disk


def frame_lenses(scene: bpy.types.Scene, frames: list[int]) -> list[cf_animation.FrameLens]:
    """Each frame's lens and view (frame-corner directions), read with the scene at that frame; restored after."""
    current, subframe = scene.frame_current, scene.frame_subframe
    lenses = []
    try:
        for frame in frames:
            scene.frame_set(frame)
            camera = scene.camera  # a marker may switch it
            if camera is None:
                raise BakeError(f"frame {frame} has no camera: an animated blur follows the scene camera.")
            if camera.data.type != "PERSP":
                raise BakeError(f"frame {frame}: the camera is {camera.data.type.lower()}; an animated blur "
                                "needs a perspective camera (its lens gives the blur).")
            lenses.append(cf_animation.FrameLens(frame, camera.data.lens, camera.data.dof.aperture_fstop,
                                                 camera_view.focus_distance(scene),
                                                 camera_view.frame_corners(scene, camera)))
    finally:
        scene.frame_set(current, subframe=subframe)
    return lenses


def frame_cameras(scene: bpy.types.Scene, frames: list[int], rotation) -> dict[int, Camera]:
    """Each frame's scene camera in the texture's directions (`camera_view.scene_camera`); the frame restored after."""
    current, subframe = scene.frame_current, scene.frame_subframe
    try:
        cameras = {}
        for frame in frames:
            scene.frame_set(frame)
            cameras[frame] = camera_view.scene_camera(scene, np.array(rotation))
    finally:
        scene.frame_set(current, subframe=subframe)
    return cameras


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_") or "world"


def prepare_bake(context: bpy.types.Context, frames: list[int] | None = None, *, invalid_as_black: bool = False,
                 **settings) -> Bake:
    """Read the shot and decide the bake; raises CubefiltError (BakeError, NothingToDo) with a message.

    `settings`: `cubefilt_core.service.request.prepare_request`'s keywords but
    alpha_deg and from_lens (profile, method, tolerance, scope, resolution).
    `frames`: default the scene's frame range. `invalid_as_black`: as `blurring.gather`.
    """
    scene = context.scene
    if not bpy.data.filepath:
        raise BakeError(blurring.UNSAVED_FOR_BAKE)
    frames = list(range(scene.frame_start, scene.frame_end + 1)) if frames is None else sorted(set(frames))
    if not frames or frames[0] < 0:
        raise BakeError(f"the frames to bake must be 0 or more; got {frames[:3]}.")
    lenses = frame_lenses(scene, frames)
    alphas = cf_animation.frame_alphas(lenses)
    req = blurring.gather(context, alpha_deg=max(alphas.values()), from_lens=True, invalid_as_black=invalid_as_black,
                          own_lens=False, **settings)
    width = req.blur.width
    margin = cf_region.camera_margin_deg(width, camera_view.renderer_dof_deg(scene))
    rotation = world_nodes.texture_rotation(req.env_node)
    own_lens = req.blur.scope == "BACKGROUND" and rotation is not None
    cameras = frame_cameras(scene, frames, rotation) if own_lens else {}
    groups = (cf_animation.group_cameras(cameras, smallest_deg=360.0 / width) if own_lens else
              cf_animation.group_frames(alphas, req.blur.tolerance, smallest_deg=360.0 / width))
    interpolation = cf_request.renderer_interpolation(req.env_node.interpolation)
    digest = cf_request.pixels_digest(req.pixels)
    requests = []
    for group in groups:
        region = camera = None
        if own_lens and group.alpha_deg > 0:
            camera = cameras[group.frames[0]]
        elif req.blur.scope == "BACKGROUND" and rotation is not None:
            region = cf_animation.group_region(group, lenses, margin)
            region = None if region is None else cf_region.rotate_region(region, np.array(rotation))
        alpha = group.alpha_deg if group.alpha_deg > 0 else max(alphas.values())  # a sharp group: not blurred
        requests.append(cf_request.prepare_request(alpha, from_lens=True, **settings, source_name=req.source.name,
                                                   source_size=tuple(req.source.size), source_digest=digest,
                                                   region=region, camera=camera, interpolation=interpolation))
    key = cf_request.request_key(digest, animated=[[g.alpha_deg, list(g.frames)] for g in groups],
                                 groups=[r.key for r in requests])
    stem = _safe(re.sub(r"\.[A-Za-z]+$", "", req.source.name)) + "_blur"
    folder = os.path.join(os.path.dirname(os.path.abspath(bpy.path.abspath(bpy.data.filepath))), "cubefilt",
                          _safe(req.world.name), key[:8])
    return Bake(dataclasses.replace(req, blur=requests[0]), tuple(frames), tuple(groups), tuple(requests), key,
                folder, stem, (min(alphas.values()), max(alphas.values())), own_lens)


def group_pixels_are_source(bake: Bake, index: int) -> bool:
    """Whether group `index` is the frames whose blur is within a pixel: its image is the sharp source."""
    return bake.groups[index].alpha_deg == 0.0


def _which_frames(frames: tuple[int, ...]) -> str:
    """A group's frames in the status bar's words: "frame 3", "frames 2-5", "4 frames, 2 to 9"."""
    return f"frame {frames[0]}" if len(frames) == 1 else (
        f"frames {frames[0]}-{frames[-1]}" if len(frames) == frames[-1] - frames[0] + 1
        else f"{len(frames)} frames, {frames[0]} to {frames[-1]}")


def group_stage(bake: Bake, index: int) -> Stage:
    """The blur of group `index` as a job stage (its own frames' request; nothing outside its region)."""
    request = bake.requests[index]
    return Stage(f"blur {index + 1} of {len(bake.groups)} ({_which_frames(bake.groups[index].frames)})",
                 request.width, request.options()._replace(outside="source"), group_paths(bake, index)[0])


def plate_stage(bake: Bake, index: int) -> Stage | None:
    """Group `index`'s camera plate as a job stage (`window_grid.WindowPlate`: what its frames' camera rays
    read), or None where the frames read none: blurred within a pixel, or by the round cap (a lens too far out
    of focus). Run before `group_stage`, which then reuses its grid."""
    options = bake.requests[index].plate_options() if bake.own_lens else None
    if options is None:
        return None
    return Stage(f"plate {index + 1} of {len(bake.groups)} ({_which_frames(bake.groups[index].frames)})",
                 bake.requests[index].width, options, plate_paths(bake, index)[0], exr_half=True)


def group_paths(bake: Bake, index: int) -> list[str]:
    """The files of group `index`'s frames in the part folder; the first is the EXR, the others link to it."""
    return [cf_animation.sequence_path(bake.folder + ".part", bake.stem, f) for f in bake.groups[index].frames]


def plate_paths(bake: Bake, index: int) -> list[str]:
    """The camera plates of group `index`'s frames in the part folder, as `group_paths`."""
    return [cf_animation.sequence_path(bake.folder + ".part", bake.stem + PLATE_STEM, f)
            for f in bake.groups[index].frames]


def plated_groups(bake: Bake) -> list[int]:
    """The groups whose frames read a camera plate (`plate_stage`)."""
    return [i for i in range(len(bake.groups)) if plate_stage(bake, i) is not None]


def compute_group(bake: Bake, index: int, progress=None) -> np.ndarray:
    """Group `index`'s blurred pixels (H, W, 3), on this thread."""
    if group_pixels_are_source(bake, index):
        return bake.req.pixels
    pixels, _ = group_stage(bake, index).run(bake.req.pixels, progress)
    return pixels


def write_group(bake: Bake, index: int, pixels: np.ndarray | None) -> int:
    """Group `index`'s frames in the part folder: one EXR (written from `pixels` here unless the worker wrote it
    already: `group_stage`), the other frames links to it. Returns the bytes written."""
    paths = group_paths(bake, index)
    if not os.path.isfile(paths[0]):
        write_exr(paths[0], pixels, level=FAST_LEVEL)
    return os.path.getsize(paths[0]) + cf_animation.place_frames(paths[0], paths[1:])


def write_plate(bake: Bake, index: int, pixels: np.ndarray | None) -> int:
    """Group `index`'s frames' camera plates in the part folder, as `write_group` (`pixels` the plate's, or None
    where the worker wrote its file). Returns the bytes written."""
    paths = plate_paths(bake, index)
    if not os.path.isfile(paths[0]):
        plate_stage(bake, index).finish(pixels)
    return os.path.getsize(paths[0]) + cf_animation.place_frames(paths[0], paths[1:])


def begin(bake: Bake) -> int:
    """An empty part folder for the bake (an earlier interrupted one is removed), with a blank 1 x 1 plate for
    each frame that reads none while other frames do (an image sequence needs a file on every frame; the
    nodes do not read it: `world_nodes.PLATE_WINDOWS`). Returns the bytes written."""
    part = bake.folder + ".part"
    shutil.rmtree(part, ignore_errors=True)
    os.makedirs(part)
    plated = plated_groups(bake)
    paths = [p for i in range(len(bake.groups)) if i not in plated for p in plate_paths(bake, i)]
    if not plated or not paths:
        return 0
    write_exr(paths[0], np.zeros((1, 1, 3), np.float32), level=FAST_LEVEL, half=True)
    return os.path.getsize(paths[0]) + cf_animation.place_frames(paths[0], paths[1:])


def abandon(bake: Bake) -> None:
    """Cancelled or failed: remove what was written; the world and any earlier bake stay as they were."""
    shutil.rmtree(bake.folder + ".part", ignore_errors=True)


def _load_sequence(bake: Bake, stem: str, name: str, key: str) -> bpy.types.Image:
    """The bake's frames of `stem` in its folder as an image sequence, tagged with `key`."""
    first = cf_animation.sequence_path(bake.folder, stem, bake.frames[0])
    image = bpy.data.images.load(first, check_existing=False)
    image.source = "SEQUENCE"
    image.name = name[:63]
    image.colorspace_settings.name = image_pixels.linear_colorspace()
    image.filepath = bpy.path.relpath(first)
    image[IMAGE_KEY] = key
    return image


def _plate_sequence(bake: Bake, windows: dict[int, tuple[float, ...]]) -> bpy.types.Image:
    """The bake's camera plates as an image sequence, with each frame's geometry (`world_nodes.PLATE_WINDOWS`;
    `windows`: each plated group's `WindowPlate.window`)."""
    image = _load_sequence(bake, bake.stem + PLATE_STEM, f"Blurred {bake.req.source.name.rsplit('.', 1)[0]}, "
                           "animated plate", bake.key + PLATE_SUFFIX)
    shown = {f: list(windows[i]) for i, group in enumerate(bake.groups) if i in windows for f in group.frames}
    image[world_nodes.PLATE_WINDOW] = shown[min(shown)]
    image[world_nodes.PLATE_WINDOWS] = {str(f): shown.get(f, [0.0]) for f in bake.frames}
    return image


def _baked_images(bake: Bake, key: str, stem: str) -> list[bpy.types.Image]:
    """The image sequences in the file tagged `key` that play this bake's folder (`stem`'s frames)."""
    first = cf_animation.sequence_path(bake.folder, stem, bake.frames[0])
    return [image for image in bpy.data.images if image.get(IMAGE_KEY) == key and image.source == "SEQUENCE"
            and image.filepath and os.path.abspath(bpy.path.abspath(image.filepath)) == first]


def _sequence_image(bake: Bake) -> bpy.types.Image | None:
    """The bake's image sequence already in the file with its files on disk (an unchanged request), or None."""
    found = _baked_images(bake, bake.key, bake.stem)
    first = cf_animation.sequence_path(bake.folder, bake.stem, bake.frames[0])
    return found[0] if found and os.path.isfile(first) else None


def _plate_image(bake: Bake) -> bpy.types.Image | None:
    """The bake's plate sequence already in the file with its files on disk, or None (`_sequence_image`)."""
    found = [i for i in _baked_images(bake, bake.key + PLATE_SUFFIX, bake.stem + PLATE_STEM)
             if world_nodes.PLATE_WINDOWS in i]
    first = cf_animation.sequence_path(bake.folder, bake.stem + PLATE_STEM, bake.frames[0])
    return found[0] if found and os.path.isfile(first) else None


def already_baked(bake: Bake) -> bool:
    """Whether this bake's image sequence is in the file with its frames on disk, and its plate sequence where
    its frames read plates: nothing to compute again."""
    return _sequence_image(bake) is not None and (not plated_groups(bake) or _plate_image(bake) is not None)


def finish(bake: Bake, seconds: float, disk_bytes: int,
           windows: dict[int, tuple[float, ...]] | None = None) -> BlurRecord:
    """Move the written frames into place and wire the sequence into the world; returns the world's record.

    `windows`: each plated group's plate geometry (`plate_stage`'s `BlurInfo.plate_window`), by group index."""
    earlier: list[bpy.types.Image] = []
    if not already_baked(bake):
        # images of this folder from before (the same request baked without plates, an orphan of an older
        # bake of it): replaced by the new ones, and removed once nothing uses them
        earlier = _baked_images(bake, bake.key, bake.stem) + _baked_images(bake, bake.key + PLATE_SUFFIX,
                                                                            bake.stem + PLATE_STEM)
        if os.path.isdir(bake.folder):
            shutil.rmtree(bake.folder)
        os.replace(bake.folder + ".part", bake.folder)
        image = _load_sequence(bake, bake.stem, f"Blurred {bake.req.source.name.rsplit('.', 1)[0]}, animated",
                               bake.key)
        plate = _plate_sequence(bake, windows) if windows else None
    else:
        abandon(bake)
        image, plate = _sequence_image(bake), _plate_image(bake)
    record = apply(bake.req, image, plate=plate)
    tree = bake.req.tree
    node = world_nodes.result_node(tree, record)
    before = world_nodes.image_user_settings(node) if record.scope == "ALL" else None
    first, last = bake.frames[0], bake.frames[-1]
    # image number = clamp(frame - first + 1, 0, count) + first - 1: frame f plays the file of frame f
    world_nodes.set_image_user(node, first, last - first + 1, first - 1, True)
    where = os.path.relpath(bake.folder, os.path.dirname(os.path.abspath(bpy.data.filepath)))
    written = f"{disk_bytes / 1e6:.1f} MB written to {where}." if disk_bytes else f"The frames are in {where}."
    record = dataclasses.replace(record, key=bake.key, sequence=(first, last, len(bake.groups)),
                                 image_user_before=before, seconds=round(seconds, 3),
                                 method="camera" if bake.own_lens else "exact",
                                 grid="equirect", notes=record.notes + (written,), alpha_range=bake.alpha_range)
    bake.req.world[RECORD_KEY] = record.to_json()
    for old in earlier:
        if old.users == 0 and not old.use_fake_user:
            bpy.data.images.remove(old)
    _drop_older_bakes(bake)
    return record


def _drop_older_bakes(bake: Bake) -> None:
    """Remove this world's other bake folders that no image in the file plays any more."""
    parent = os.path.dirname(bake.folder)
    used = {os.path.dirname(os.path.abspath(bpy.path.abspath(i.filepath))) for i in bpy.data.images
            if i.source == "SEQUENCE" and i.filepath and i.users > 0}
    for name in os.listdir(parent):
        path = os.path.join(parent, name)
        if path != bake.folder and os.path.isdir(path) and path not in used and re.fullmatch(r"[0-9a-f]{8}", name):
            shutil.rmtree(path, ignore_errors=True)


def bake_blocking(bake: Bake, progress=None) -> BlurRecord:
    """Compute and write every group on this thread, then wire the sequence in (scripts, batch, background)."""
    start = time.perf_counter()
    if already_baked(bake):
        return finish(bake, 0.0, 0)
    windows, written = {}, 0
    try:
        try:
            written = begin(bake)
        except (OSError, RuntimeError) as exc:
            raise storage_error(exc) from exc
        for index in range(len(bake.groups)):
            if progress is not None:
                progress(index / len(bake.groups))
            stage = plate_stage(bake, index)
            plate = None
            if stage is not None:  # first: the group's blur reuses its grid
                plate, info = stage.run(bake.req.pixels)
                windows[index] = info.plate_window
            pixels = compute_group(bake, index)
            try:
                written += write_group(bake, index, pixels)
                if plate is not None:
                    written += write_plate(bake, index, plate)
            except (OSError, RuntimeError) as exc:
                raise storage_error(exc) from exc
    except BaseException:
        abandon(bake)
        raise
    return finish(bake, time.perf_counter() - start, written, windows)


class InteractiveBake(InteractiveJob):
    """A bake for the UI, with the interface of `interactive.InteractiveBlur` (start, poll, cancel, job).

    The groups are the stages of one worker job (a child process where a
    Python with NumPy is found, else a thread); `poll()` writes each group's
    frames as its result arrives and wires the sequence in at the end.
    """

    def __init__(self, bake: Bake) -> None:
        self.bake = bake
        self._written = 0
        self._done: set[int] = set()
        self._start = 0.0
        todo = [i for i in range(len(bake.groups)) if not group_pixels_are_source(bake, i)]
        self._sharp = [i for i in range(len(bake.groups)) if i not in todo]
        self._windows: dict[int, tuple[float, ...]] = {}
        self._plate_group = {}  # a plate stage's name: its group
        stages = []
        for i in todo:
            plate = plate_stage(bake, i)
            if plate is not None:  # first: the group's blur reuses its grid
                stages.append(plate)
                self._plate_group[plate.name] = i
            stages.append(group_stage(bake, i))
        self._stage_group = {group_stage(bake, i).name: i for i in todo}
        self.job = (cf_worker.ProcessBlurJob if cf_worker.python_interpreter() is not None else BlurJob)(
            bake.req.pixels, stages) if stages else None

    def _starting(self) -> None:
        self._start = time.perf_counter()
        try:
            self._written = begin(self.bake)
            for index in self._sharp:
                self._written += write_group(self.bake, index, self.bake.req.pixels)
        except (OSError, RuntimeError) as exc:
            abandon(self.bake)
            raise storage_error(exc) from exc

    def _poll(self) -> str:
        finished = self.job.finished
        try:
            for stage, (pixels, info) in self.job.take_results():
                if stage in self._plate_group:
                    index = self._plate_group[stage]
                    self._written += write_plate(self.bake, index, pixels)
                    self._windows[index] = info.plate_window
                elif stage in self._stage_group:
                    index = self._stage_group[stage]
                    self._written += write_group(self.bake, index, pixels)
                    self._done.add(index)
            if len(self._done) == len(self._stage_group) and len(self._windows) == len(self._plate_group):
                self.record = finish(self.bake, time.perf_counter() - self._start, self._written, self._windows)
                return "done"
        except (OSError, RuntimeError, MemoryError) as exc:
            self.job.error = storage_error(exc) if not isinstance(exc, MemoryError) else exc
            abandon(self.bake)
            return "failed"
        if finished:
            abandon(self.bake)
            return "failed"
        return "running"

    def _undo(self) -> None:
        abandon(self.bake)
