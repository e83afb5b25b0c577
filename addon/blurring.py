"""A blur of the world's HDRI, from the scene to the result: gather, blur or reuse, store, apply.

`gather` collects what Blender holds (the source node and image, its pixels,
the camera's region) and has `cubefilt_core.service.request.prepare_request` decide
the rest; `run_blocking` then reuses a result answering the same request key
or computes one (`compute`), stores it (`store`) and wires it in
(`world_record.apply`). The interactive blur (`interactive`) runs the same
steps with the computation in a worker.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import bpy
import numpy as np

from cubefilt_core import region as cf_region
from cubefilt_core.blur import BlurInfo
from cubefilt_core.camera import Camera
from cubefilt_core.errors import CubefiltError
from cubefilt_core.progress import ProgressCallback
from cubefilt_core.service import estimate as cf_estimate
from cubefilt_core.service import naming as cf_naming
from cubefilt_core.service import request as cf_request
from cubefilt_core.service import setup as cf_setup
from cubefilt_core.service.job import Stage
from cubefilt_core.service.record import BlurRecord, RecordError

from . import camera_view, image_pixels, properties, world_nodes
from .scene_request import SceneRequest
from .storage import IMAGE_KEY, PLATE_SUFFIX, find_plate, storage_error  # IMAGE_KEY: the request key it answers
from .world_record import apply, forget, load_record, record_tree, stamp

#: Lens Animated in a file never saved: the bake's frames are files beside the .blend.
UNSAVED_FOR_BAKE = "save the .blend first: an animated blur is an image sequence in a cubefilt folder beside it."


class NothingToDo(CubefiltError):
    """The request needs no work (the blur is less than a pixel); the world stays as it is."""


def _sentence(text: str) -> str:
    return text[0].upper() + text[1:] + "."


def gather(context: bpy.types.Context, *, invalid_as_black: bool = False, own_lens: bool = True,
           read: bool = True, **settings: Any) -> SceneRequest:
    """Find the source and everything the result depends on; raises CubefiltError with a user message.

    `settings`: the settings keywords of `cubefilt_core.service.request.prepare_request`
    (alpha_deg, from_lens, profile, method, tolerance, scope, resolution).
    `invalid_as_black`: NaN and infinite pixels of the source are blurred as
    black (a note says how many); else they are an error. `own_lens`: with
    the angle from the lens and Scope Background, a static camera's frame is
    blurred by its own lens (`cubefilt_core.thin_lens`: plane of focus,
    blades, ratio); False: by the disk of the angle (the animated bake).
    Raises `NothingToDo` before reading any pixels when the blur is less than one.
    `read`: False leaves the pixels to the interactive blur's worker: the request has their `layout`, no
    pixels and no key yet (`BlurRequest.with_digest` once the worker tells the digest).
    """
    asked_at = time.perf_counter()
    scene = context.scene
    world = scene.world
    notes = []
    env_node, tree, source = _source(world, notes)
    size = image_pixels.check_pixels(source)
    sized = cf_request.prepare_request(**settings, source_name=source.name, source_size=size)
    if sized.nothing_to_blur:
        raise NothingToDo(_sentence(sized.nothing_to_blur))
    layout = image_pixels.source_layout(source, invalid_as_black=invalid_as_black, output_width=sized.width)
    pixels = digest = None
    if read:
        prepared = image_pixels.read_source(source, layout)
        pixels, digest = prepared.pixels, prepared.digest
        if prepared.note:
            notes.append(prepared.note)
    region = camera = None
    visible, why = camera_view.world_visible_to_camera(scene)
    if sized.scope == "BACKGROUND":
        if not visible:
            raise world_nodes.WorldSetupError(_background_hidden(why))
        if scene.camera is None:
            notes.append("the scene has no camera: the whole sky is blurred (what any camera would see).")
        elif settings.get("from_lens") and own_lens:
            camera, note = _lens_camera(scene, env_node)
            if note:
                notes.append(note)
        if scene.camera is not None and camera is None:
            region, note = _camera_region(scene, env_node, sized.width)
            if note:
                notes.append(note)
    elif not visible:
        notes.append(f"{why} Only the lighting changes.")
    blur = cf_request.prepare_request(**settings, source_name=source.name, source_size=size,
                                      source_digest=digest, region=region, camera=camera,
                                      interpolation=cf_request.renderer_interpolation(env_node.interpolation))
    return SceneRequest(world, tree, env_node, source, pixels, blur, tuple(notes), asked_at, layout)


def _source(world: bpy.types.World, notes: list[str]) -> tuple:
    """(env_node, tree, original image) to blur: the recorded ones, or what the world shows now (a note why)."""
    record = load_record(world)
    if record is not None:
        tree = record_tree(world, record)
        env_node = world_nodes.recorded_source_node(tree, record) if tree is not None else None
        source = bpy.data.images.get(record.original)
        if env_node is not None and source is not None and world_nodes.record_is_current(tree, record):
            return env_node, tree, source
        # the user has changed the world since (another image on the node, nodes deleted): drop the old
        # blur's wiring, keep what the world shows now, and blur that
        forget(world, record)
        notes.append("the world had changed since the last blur: blurred what it shows now.")
    env_node, tree = world_nodes.find_environment_texture(world)
    source = env_node.image
    if IMAGE_KEY in source:
        raise world_nodes.WorldSetupError(_result_shown(source))
    return env_node, tree, source


def setup_problem(context: bpy.types.Context) -> str | None:
    """Why Blur would fail with the scene and the panel's settings as they are, or None; for the panel's button.

    What `gather` would refuse before reading a pixel, read without loading
    pixels or changing anything: no world, no Environment Texture reaching its
    output, no image on it or a projection other than equirectangular, a
    missing file, an image that is not 2:1, a result image shown instead of an
    original, the background hidden from the camera with Scope Background, a
    bokeh the method cannot do, Lens Animated in an unsaved file. One sentence,
    capitalised. (NaN pixels are found only once the pixels are read.)
    """
    world = context.scene.world
    settings = getattr(world, "cubefilt", None)
    if settings is None:
        return None
    try:
        source = _current_source(world)
        if source is None:
            env_node, _ = world_nodes.find_environment_texture(world)
            source = env_node.image
            if IMAGE_KEY in source:
                return _sentence(_result_shown(source))
        width, height = source.size[:]
        if width == 0 or height == 0:
            return _sentence(image_pixels.missing_pixels(source))
    except world_nodes.WorldSetupError as exc:
        return _sentence(str(exc).rstrip("."))
    except RecordError:
        return None  # the panel says the record cannot be read
    problem = (cf_setup.equirect_size_problem(source.name, width, height)
               or cf_setup.profile_method_problem(settings.profile, settings.method))
    if problem:
        return _sentence(problem.rstrip("."))
    animated = settings.lens == "ANIMATED"
    if animated and not bpy.data.filepath:
        return _sentence(UNSAVED_FOR_BAKE.rstrip("."))
    if settings.scope == "BACKGROUND":
        visible, why = camera_view.world_visible_to_camera(context.scene)
        if not visible:
            return _sentence(f"{_background_hidden(why)}".rstrip("."))
    return None


def settings_changed(context: bpy.types.Context, record: BlurRecord) -> tuple[str, ...]:
    """The panel's settings that ask for another blur than `record`'s (`BlurRecord.changed_settings`), by name.

    From Camera's angle is left to the panel's own line (the lens "now gives");
    Lens Static against an animated record (or the reverse) is "Lens".
    Empty when the settings cannot make a request (a setup problem says why).
    """
    settings = context.scene.world.cubefilt
    animated = settings.lens == "ANIMATED"
    if animated != (record.sequence is not None):
        return ("Lens",)
    width = properties.source_width(context)
    if not width:
        return ()
    alpha = record.alpha if settings.alpha_from_camera or animated else settings.alpha_deg()
    try:
        request = cf_request.prepare_request(alpha, profile=settings.profile, method=settings.method,
                                             tolerance=settings.tolerance(), scope=settings.scope,
                                             resolution=settings.width(context), source_name=record.original,
                                             source_size=(width, max(1, width // 2)))
    except CubefiltError:
        return ()
    return record.changed_settings(request)


#: The session's blurs against the estimate (`cubefilt_core.service.estimate`): this machine's speed.
SPEED = cf_estimate.SpeedCalibration()

#: The panel shows the estimate from this many seconds (smaller blurs are done before it could be read).
ESTIMATE_FROM_SECONDS = 3.0


def blur_estimate(context: bpy.types.Context,
                  resolution: str | None = None) -> tuple[cf_estimate.BlurEstimate, float] | None:
    """What Blur would cost with the panel's settings (seconds scaled to this machine: `SPEED`), and the error
    the blur would have at half that width (`cf_estimate.half_resolution_error`); or None.

    For the panel once `setup_problem` has found nothing (it is not asked again here). None where the
    settings cannot make a request, for a cube method, or for Lens Animated (a bake is many blurs). From
    Camera is estimated as the disk of its angle. `resolution`: another Resolution choice than the panel's
    ("HALF": what the hint offers).
    """
    settings = context.scene.world.cubefilt
    width = properties.source_width(context)
    if not width or settings.lens == "ANIMATED":
        return None
    alpha = settings.alpha_deg()
    if settings.alpha_from_camera:
        alpha, _ = camera_view.camera_alpha_deg(context.scene)
        if alpha is None:
            return None
    size = (width, max(1, width // 2))
    request = _panel_request(context, alpha, size, resolution)
    if request is None:
        return None
    estimate = cf_estimate.estimate_blur(request, size)
    if estimate is None:
        return None
    return (dataclasses.replace(estimate, seconds=SPEED.scale(estimate.seconds)),
            cf_estimate.half_resolution_error(request))


def bake_estimate(context: bpy.types.Context) -> cf_estimate.BakeEstimate | None:
    """What baking Lens Animated would cost with the panel's settings (seconds scaled to this machine), or None.

    Read at the current frame, without stepping through the shot: one image when nothing animates the
    camera (its object, parents, lens, or a marker), else up to one per frame. Scope Background with a
    perspective camera and a plain texture rotation: the camera's own lens (`estimate_camera_blur`); else
    the disk of the current frame's angle (`estimate_blur`).
    """
    scene = context.scene
    width = properties.source_width(context)
    alpha, _ = camera_view.camera_alpha_deg(scene)
    if not width or alpha is None:
        return None
    size = (width, max(1, width // 2))
    request = _panel_request(context, alpha, size)
    if request is None:
        return None
    frames = max(1, scene.frame_end - scene.frame_start + 1)
    images = 1 if camera_view.camera_is_static(scene) else frames
    env_node = _environment_node(scene.world)
    rotation = None if env_node is None else world_nodes.texture_rotation(env_node)
    camera = None if rotation is None else camera_view.scene_camera(scene, np.array(rotation))
    plate = 0
    if request.scope == "BACKGROUND" and camera is not None and camera.type == "PERSP":
        per_image = cf_estimate.estimate_camera_blur(camera, request.width, size[0] * size[1])
        plate = cf_estimate.camera_plate_pixels(camera, request.width)
    else:
        per_image = cf_estimate.estimate_blur(request, size)
    if per_image is None:
        return None
    estimate = cf_estimate.estimate_bake(images, per_image, request.width, upper_bound=images > 1,
                                         plate_pixels=plate)
    return dataclasses.replace(estimate, seconds=SPEED.scale(estimate.seconds))


def _panel_request(context: bpy.types.Context, alpha: float, size: tuple[int, int],
                   resolution: str | None = None) -> cf_request.BlurRequest | None:
    """The request the panel's settings make at `alpha` for a source of `size`, without its pixels; None where
    they make none or there is nothing to blur. `resolution`: another Resolution choice than the panel's."""
    settings = context.scene.world.cubefilt
    try:
        request = cf_request.prepare_request(
            alpha, profile=settings.profile, method=settings.method, tolerance=settings.tolerance(),
            scope=settings.scope, resolution=properties.choice_width(resolution or settings.resolution, context),
            source_name="estimate", source_size=size)
    except CubefiltError:
        return None
    return None if request.nothing_to_blur else request


def _environment_node(world: bpy.types.World):
    """The world's Environment Texture, or None (the panel's setup check reports why)."""
    try:
        return world_nodes.find_environment_texture(world)[0]
    except CubefiltError:
        return None


def learn_speed(req: SceneRequest, info: BlurInfo) -> None:
    """After a blur of the disk (not the camera's own lens: another engine), compare its wait with the estimate."""
    if req.blur.camera is None:
        estimate = cf_estimate.estimate_blur(req.blur, tuple(req.source.size))
        if estimate is not None:
            SPEED.update(estimate.seconds, info.seconds)


def _current_source(world: bpy.types.World) -> bpy.types.Image | None:
    """The recorded original while the record still matches the world (read only: `_source` repairs), or None."""
    record = load_record(world)
    if record is None:
        return None
    tree = record_tree(world, record)
    env_node = world_nodes.recorded_source_node(tree, record) if tree is not None else None
    source = bpy.data.images.get(record.original)
    if env_node is not None and source is not None and world_nodes.record_is_current(tree, record):
        return source
    return None


def _result_shown(source: bpy.types.Image) -> str:
    return (f"the Environment Texture shows {source.name!r}, itself a cubefilt result, not an original HDRI: "
            "Revert the world that made it (is its node group shared by two worlds?) or open the original.")


def _background_hidden(why: str) -> str:
    return f"the camera cannot see the background: {why} Use Scope All to blur the lighting instead."


def nothing_to_blur(context: bpy.types.Context) -> str | None:
    """Why the panel's settings would blur nothing (less than a pixel), for the panel and the button; or None.

    Reads the HDRI's size only (no pixels) and the camera's lens when From
    Camera is on; the decision is `cubefilt_core.service.request.nothing_to_blur`.
    """
    world = context.scene.world
    settings = getattr(world, "cubefilt", None)
    if settings is None or settings.lens == "ANIMATED":  # a bake decides per frame
        return None
    if settings.alpha_from_camera:
        alpha, _ = camera_view.camera_alpha_deg(context.scene)
        if alpha is None:
            return None  # the panel says why there is no angle
    else:
        alpha = settings.alpha_deg()
    width = properties.source_width(context)
    if not width:
        return None
    width = settings.width(context) or width
    return cf_request.nothing_to_blur(alpha, width, from_lens=settings.alpha_from_camera)


def _lens_camera(scene: bpy.types.Scene, env_node) -> tuple[Camera | None, str]:
    """The scene camera for its own lens (`thin_lens.blur_for_camera`), or None and why the disk of alpha is used."""
    if not camera_view.camera_is_static(scene):
        return None, ("the camera moves or changes over the frame range: the sky it sees is blurred by the disk of "
                      "its lens's angle, not its own lens (Lens Animated bakes a blur per frame).")
    rotation = world_nodes.texture_rotation(env_node)
    if rotation is None:
        return None, ("the Environment Texture's Vector input is not a plain rotation: the sky is blurred by the "
                      "disk of the lens's angle, not its own lens.")
    camera = camera_view.scene_camera(scene, np.array(rotation))
    if camera is not None and camera.type == "PERSP":
        return camera, "reflections and the lighting keep the sharp sky, as through a real lens."
    return camera, ""


def _camera_region(scene: bpy.types.Scene, env_node, width: int) -> tuple[tuple | None, str]:
    """The texture-space region the camera sees over the frame range, or None (compute everything) and why."""
    corners = camera_view.camera_corner_directions(scene)
    if corners is None:
        return None, "the panoramic camera sees the whole sky: all of it is blurred."
    rotation = world_nodes.texture_rotation(env_node)
    if rotation is None:
        return None, "the Environment Texture's Vector input is not a plain rotation: all of the sky is blurred."
    margin = cf_region.camera_margin_deg(width, camera_view.renderer_dof_deg(scene))
    region = cf_region.camera_region(corners, margin)
    return cf_region.rotate_region(region, np.array(rotation)), ""


def compute(req: SceneRequest, progress: ProgressCallback | None = None,
            preview_width: int | None = None) -> tuple[np.ndarray, BlurInfo]:
    """Blur the request's pixels; returns (pixels, BlurInfo).

    With `preview_width`: a quick look, the pixels reduced to (at most) that
    width and blurred by "exact" on the equirect grid, without auto's self-check.
    """
    blur = req.blur
    if preview_width is not None:
        return Stage("preview", blur.preview_width(preview_width), blur.options(preview=True)).run(req.pixels,
                                                                                                   progress)
    return blur.options().blur(req.pixels, progress)


def _has_pixels(image: bpy.types.Image) -> bool:
    """Packed, loaded, or its file still exists (a .blend copied without its cubefilt/ folder has lost it)."""
    if image.packed_file is not None or image.has_data:
        return True
    return bool(image.filepath) and os.path.isfile(bpy.path.abspath(image.filepath))


def find_cached(key: str) -> bpy.types.Image | None:
    """A blurred image already answering this request key (with pixels), or None."""
    for image in bpy.data.images:
        if image.get(IMAGE_KEY) == key and _has_pixels(image):
            return image
    return None


def store(req: SceneRequest, pixels: np.ndarray | None, exr_path: str | None = None) -> bpy.types.Image:
    """The blurred pixels (or the EXR a worker wrote: `image_pixels.store_result`) as a packed image tagged with
    the request key (written to disk only on save: `storage`)."""
    image = image_pixels.store_result(req.blur.result_name, pixels, exr_path)
    image[IMAGE_KEY] = req.blur.key
    return image


def plate_stage(req: SceneRequest, exr_path: str | None = None) -> Stage | None:
    """The stage that computes the camera's plate (the camera's own lens, a perspective camera), or None.

    `exr_path`: where the job writes it (`Stage.exr_path`), in 16-bit floats where they fit (`Stage.exr_half`:
    a sixth of the 32-bit plate's bytes once packed, the same render to 2^-11; docs/camera.md)."""
    options = req.blur.plate_options()
    return None if options is None else Stage("plate", req.blur.width, options, exr_path, exr_half=True)


def store_plate(req: SceneRequest, pixels: np.ndarray | None, info: BlurInfo,
                exr_path: str | None = None) -> bpy.types.Image:
    """The camera plate as a packed image, tagged as its result's plate, with its geometry (`storage.find_plate`)."""
    image = image_pixels.store_result(cf_naming.plate_image_name(req.blur.result_name), pixels, exr_path,
                                      half=True)
    image[IMAGE_KEY] = req.blur.key + PLATE_SUFFIX
    image[world_nodes.PLATE_WINDOW] = list(info.plate_window)
    return image


def waited(req: SceneRequest, info: BlurInfo) -> BlurInfo:
    """The run's figures with its seconds as the artist's wait: from the click (`SceneRequest.asked_at`) to now,
    the result stored (reading the pixels, a preview, the plate and keeping the image included)."""
    return dataclasses.replace(info, seconds=time.perf_counter() - req.asked_at)


def find_reusable(req: SceneRequest) -> tuple[bpy.types.Image, bpy.types.Image | None] | None:
    """(result, plate or None) already answering the request's key, the plate too where the request has one;
    or None."""
    cached = find_cached(req.blur.key)
    stage = plate_stage(req)
    plate = None if stage is None else find_plate(req.blur.key)
    if cached is not None and (stage is None or plate is not None):
        return cached, plate
    return None


def run_blocking(req: SceneRequest) -> tuple[BlurRecord, bool]:
    """Blur (or reuse) and apply; returns (record, reused). The recorded seconds are the wait (`waited`)."""
    reusable = find_reusable(req)
    if reusable is not None:
        return apply(req, reusable[0], plate=reusable[1]), True
    stage = plate_stage(req)
    plate_result = None if stage is None else stage.run(req.pixels)  # first: the final reuses its grid
    pixels, info = compute(req)
    try:
        image = store(req, pixels)
        plate = None if plate_result is None else store_plate(req, *plate_result)
    except (OSError, RuntimeError) as exc:
        raise storage_error(exc) from exc
    info = waited(req, info)
    learn_speed(req, info)
    stamp(image, info)
    return apply(req, image, info, plate), False
