"""World > Blur and World > Revert.

`bpy.ops.world.cubefilt_blur` reads the world's HDRI, blurs it with
`cubefilt_core.blur_equirect`, keeps the result packed (`storage` writes it
beside the .blend on save when the preferences say so) and wires it into the world; the original image keeps a
fake user and the change is recorded as JSON in ``world["cubefilt_record"]`` so
`bpy.ops.world.cubefilt_revert` restores the node tree exactly. Run from a
script or in background mode the blur is synchronous; from the UI it runs on
a worker thread (a modal operator polls it), shows a quick preview first, and
Esc cancels with the scene unchanged.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import bpy
import numpy as np

import cubefilt_core as cf
from cubefilt_core import region as cf_region
from cubefilt_core import request as cf_request
from cubefilt_core import worker as cf_worker
from cubefilt_core.errors import CubefiltError
from cubefilt_core.job import BlurJob

from . import camera_view, image_pixels, properties, world_nodes
from .storage import IMAGE_KEY  # the ID property on a blurred image: the request key it answers

#: ID property holding the JSON record of the last blur on a world.
RECORD_KEY = "cubefilt_record"  # not "cubefilt": before 5.0 that ID property holds World.cubefilt (the settings)
#: The interactive preview is computed on an equirect at most this wide.
PREVIEW_WIDTH = 256


def load_record(world) -> dict | None:
    """The world's record of the last blur, or None."""
    text = world.get(RECORD_KEY) if world is not None else None
    return json.loads(text) if isinstance(text, str) and text else None


def _record_tree(world, record: dict):
    return world.node_tree if not record.get("group") else bpy.data.node_groups.get(record["group"])


class NothingToDo(CubefiltError):
    """The request needs no work (the blur is less than a pixel); the world stays as it is."""


@dataclasses.dataclass
class Request:
    """Everything a blur needs, gathered on the main thread."""

    world: object
    tree: object
    env_node: object
    source: object  # the original bpy image
    pixels: np.ndarray  # (H, W, 3) float32 linear, the output's width
    alpha: float
    method: str
    profile: str  # a name of cubefilt_core.profiles.PROFILES
    tolerance: float
    scope: str
    resolution: int
    region: tuple | None
    key: str
    notes: list
    outside: str = "source"  # with a region: "coarse" blurs the rest of the sky cheaply (the viewport around it)


def gather(context, alpha: float, method: str, tolerance: float, scope: str, resolution: int,
           profile: str = "UNIFORM", from_lens: bool = False) -> Request:
    """Find the source and everything the result depends on; raises CubefiltError with a user message.

    `from_lens`: alpha came from the camera (only the wording of "nothing to blur" changes).
    """
    scene = context.scene
    world = scene.world
    # the UI's floats are single precision: round so equal requests have equal keys
    alpha, tolerance = round(float(alpha), 4), round(float(tolerance), 6)
    notes = []
    record = load_record(world)
    if record is not None:
        tree = _record_tree(world, record)
        env_node = world_nodes.recorded_source_node(tree, record) if tree is not None else None
        source = bpy.data.images.get(record["original"])
        if env_node is None or source is None or not world_nodes.record_is_current(tree, record):
            # the user has changed the world since (another image on the node, nodes deleted): drop the old
            # blur's wiring, keep what the world shows now, and blur that
            forget(world, record)
            notes.append("the world had changed since the last blur: blurred what it shows now.")
            record = None
    if record is None:
        env_node, tree = world_nodes.find_environment_texture(world)
        source = env_node.image
        if IMAGE_KEY in source:
            raise world_nodes.WorldSetupError(
                f"the Environment Texture shows {source.name!r}, itself a cubefilt result, not an original HDRI: "
                "Revert the world that made it (is its node group shared by two worlds?) or open the original."
            )
    width, _ = cf_request.output_shape(source.size[0], source.size[1], resolution) if source.size[0] else (0, 0)
    reason = cf_request.nothing_to_blur(alpha, width, from_lens) if width else None
    if reason:
        raise NothingToDo(reason[0].upper() + reason[1:] + ".")
    pixels = image_pixels.read_equirect(source)
    width, _ = cf_request.output_shape(pixels.shape[1], pixels.shape[0], resolution)
    pixels = cf_request.reduce_to_width(pixels, width)
    profile = profile.lower()
    if profile != "uniform" and method not in ("AUTO", "EXACT"):
        raise world_nodes.WorldSetupError(
            f"the {profile.replace('_', ' ')} bokeh needs the Auto or Exact method; got {method.title()}."
        )
    region = None
    visible, why = camera_view.world_visible_to_camera(scene)
    if scope == "BACKGROUND":
        if not visible:
            raise world_nodes.WorldSetupError(
                f"the camera cannot see the background: {why} Use Scope All to blur the lighting instead."
            )
        if scene.camera is None:
            notes.append("the scene has no camera: the whole sky is blurred (what any camera would see).")
        else:
            region, note = _camera_region(scene, env_node, width)
            if note:
                notes.append(note)
    elif not visible:
        notes.append(f"{why} Only the lighting changes.")
    key = cf_request.request_key(
        cf_request.pixels_digest(pixels),
        alpha=alpha, method=method, tolerance=tolerance if method == "AUTO" else None, scope=scope, profile=profile,
        region=None if region is None else np.round(cf_region.region_to_list(region), 6),
    )
    outside = "coarse" if region is not None else "source"
    return Request(world, tree, env_node, source, pixels, alpha, method, profile, tolerance, scope, resolution,
                   region, key, notes, outside)


def nothing_to_blur(context) -> str | None:
    """Why the panel's settings would blur nothing (less than a pixel), for the panel and the button; or None.

    Reads the HDRI's size only (no pixels) and the camera's lens when From
    Camera is on; the decision is `cubefilt_core.request.nothing_to_blur`.
    """
    world = context.scene.world
    settings = getattr(world, "cubefilt", None)
    if settings is None:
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


def _camera_region(scene, env_node, width: int) -> tuple[tuple | None, str]:
    """The texture-space region the camera sees over the frame range, or None (compute everything) and why."""
    corners = camera_view.camera_corner_directions(scene)
    if corners is None:
        return None, "the panoramic camera sees the whole sky: all of it is blurred."
    rotation = world_nodes.texture_rotation(env_node)
    if rotation is None:
        return None, "the Environment Texture's Vector input is not a plain rotation: all of the sky is blurred."
    margin = cf_region.camera_margin_deg(width, camera_view.renderer_dof_deg(scene))
    region = cf_region.camera_region(corners, margin)
    region = cf_region.rotate_region(region, np.array(rotation))
    if any(half >= 180.0 for _, half in region):
        return None, ""
    return region, ""


def compute(req: Request, progress=None, preview_width: int | None = None):
    """Blur the request's pixels; returns (pixels, BlurInfo).

    With `preview_width`: a quick look, the pixels reduced to that width and
    blurred by "exact" on the equirect grid, without auto's self-check.
    """
    if preview_width is not None:
        if req.profile != "uniform":
            preview_width //= 2  # a profile costs several disks
        pixels = cf_request.reduce_to_width(req.pixels, preview_width)
        return cf.blur_equirect(pixels, req.alpha, "exact", profile=req.profile, where=req.region,
                                outside=req.outside, progress=progress, return_info=True)
    return cf.blur_equirect(
        req.pixels, req.alpha, req.method.lower(), profile=req.profile, tolerance=req.tolerance, where=req.region,
        outside=req.outside, progress=progress, return_info=True,
    )


def _has_pixels(image) -> bool:
    """Packed, loaded, or its file still exists (a .blend copied without its cubefilt/ folder has lost it)."""
    if image.packed_file is not None or image.has_data:
        return True
    return bool(image.filepath) and os.path.isfile(bpy.path.abspath(image.filepath))


def find_cached(key: str):
    """A blurred image already answering this request key (with pixels), or None."""
    for image in bpy.data.images:
        if image.get(IMAGE_KEY) == key and _has_pixels(image):
            return image
    return None


def store(req: Request, pixels: np.ndarray):
    """The blurred pixels as a packed image tagged with the request key (written to disk only on save: `storage`)."""
    image = image_pixels.store_result(cf_request.result_image_name(req.source.name, req.alpha, req.profile), pixels)
    image[IMAGE_KEY] = req.key
    return image


def unapply(world) -> None:
    """Revert the world's recorded blur (wiring and the original's fake user); no-op without a record."""
    record = load_record(world)
    if record is None:
        return
    tree = _record_tree(world, record)
    if tree is None:
        raise world_nodes.WorldSetupError(f"the node group {record.get('group')!r} that cubefilt changed is gone.")
    world_nodes.revert(tree, record)
    _drop_record(world, record)


def forget(world, record: dict) -> None:
    """Drop a stale record: undo the nodes and links it added, leave the image the node shows now."""
    tree = _record_tree(world, record)
    if tree is not None and world_nodes.recorded_source_node(tree, record) is not None:
        world_nodes.revert(tree, record, restore_image=False)
    _drop_record(world, record)


def _drop_record(world, record: dict) -> None:
    original = bpy.data.images.get(record["original"])
    if original is not None:
        original.use_fake_user = record.get("fake_user_before", False)
    del world[RECORD_KEY]


def apply(req: Request, image, info=None) -> dict:
    """Wire `image` into the world for the request's scope (after reverting any earlier blur); record it."""
    previous = load_record(req.world)
    fake_user_before = previous["fake_user_before"] if previous else req.source.use_fake_user
    unapply(req.world)
    if req.scope == "ALL":
        record = world_nodes.wire_all(req.env_node, req.source, image)
    else:
        record = world_nodes.wire_background(req.tree, req.env_node, req.source, image)
    req.source.use_fake_user = True
    record.update(
        group="" if req.tree == req.world.node_tree else req.tree.name,
        fake_user_before=fake_user_before,
        key=req.key,
        result=image.name,
        alpha=req.alpha,
        profile=req.profile,
        requested_method=req.method,
        tolerance=req.tolerance,
        width=int(req.pixels.shape[1]),
        region=None if req.region is None else cf_region.region_to_list(req.region),
        notes=list(req.notes),
    )
    if info is not None:
        record.update(
            method=info.method,
            seconds=round(info.seconds, 3),
            work_size=info.work_size,
            grid=info.grid,
            measured_error=info.measured_error,
            computed_fraction=info.computed_fraction,
            plan=info.plan.reason if info.plan is not None else "",
            notes=list(req.notes) + list(info.notes),
        )
    else:
        previous_info = {k: image.get("cubefilt_" + k) for k in ("method", "seconds", "work_size", "grid")}
        record.update({k: v for k, v in previous_info.items() if v is not None})
    req.world[RECORD_KEY] = json.dumps(record)
    return record


def _stamp(image, info) -> None:
    """Keep the figures of the run on the image, so a cache hit can still show them."""
    image["cubefilt_method"] = info.method
    image["cubefilt_seconds"] = round(info.seconds, 3)
    image["cubefilt_work_size"] = info.work_size
    image["cubefilt_grid"] = info.grid


def run_blocking(req: Request) -> tuple[dict, bool]:
    """Blur (or reuse) and apply; returns (record, reused)."""
    cached = find_cached(req.key)
    if cached is not None:
        return apply(req, cached), True
    pixels, info = compute(req)
    image = store(req, pixels)
    _stamp(image, info)
    return apply(req, image, info), False


def _summary(record: dict, reused: bool) -> str:
    return "cubefilt: " + cf_request.blur_summary(record["alpha"], record.get("seconds", 0.0),
                                                    record.get("computed_fraction", 1.0),
                                                    record.get("measured_error"), reused) + "."


def redraw_panels() -> None:
    """Tag every Properties editor for a redraw: the Blur button's enabled state and the summary follow the job.

    Called when a blur starts, when its preview is wired in and when it ends
    (not on every progress tick: the status bar shows the progress, and a
    redraw per tick starves the UI where drawing is slow).
    """
    wm = getattr(bpy.context, "window_manager", None)
    for window in getattr(wm, "windows", ()):
        for area in window.screen.areas:
            if area.type == "PROPERTIES":
                area.tag_redraw()


class WORLD_OT_cubefilt_blur(bpy.types.Operator):
    """Blur the world's HDRI by the lens's circle of confusion, a disk on the sphere"""

    bl_idname = "world.cubefilt_blur"
    bl_label = "Blur"
    bl_options = {"REGISTER", "UNDO"}

    angle: properties.angle_property()
    alpha: properties.alpha_property()
    alpha_from_camera: properties.alpha_from_camera_property()
    profile: properties.profile_property()
    method: properties.method_property()
    tolerance: properties.tolerance_property()
    scope: properties.scope_property()
    resolution: properties.resolution_property()

    _blur = None
    _timer = None
    #: Why the last call did nothing (less than a pixel to blur), or None.
    last_reason: str | None = None

    @classmethod
    def poll(cls, context):
        if context.scene is None or context.scene.world is None:
            return False
        # not disabled while a blur runs (invoke says so instead): Blender keeps the button that started the
        # blur as its active button, with the disabled state it was drawn with, until the mouse leaves it;
        # it would stay greyed after the blur and ignore clicks
        area = getattr(context, "area", None)
        if area is not None and area.type == "PROPERTIES":  # the panel's button: its settings, not a script's
            reason = nothing_to_blur(context)
            if reason:
                cls.poll_message_set(reason[0].upper() + reason[1:])
                return False
        return True

    def draw(self, context):  # the Adjust Last Operation panel
        layout = self.layout
        layout.use_property_split = True
        for name in ("angle", "alpha_from_camera", "profile", "method", "tolerance", "scope", "resolution"):
            layout.prop(self, name)

    def _alpha_deg(self) -> float:
        """The angle asked for: `angle` (radians, from the panel) when set, else `alpha` (degrees, scripts)."""
        if self.properties.is_property_set("angle"):
            return math.degrees(self.angle)
        self.angle = math.radians(self.alpha)  # the Adjust Last Operation panel shows it
        return self.alpha

    def _gather(self, context) -> Request | None:
        type(self).last_reason = None
        alpha = self._alpha_deg()
        if self.alpha_from_camera:
            alpha, why = camera_view.camera_alpha_deg(context.scene)
            if alpha is None:
                self.report({"ERROR"}, f"cubefilt: no blur angle from the camera: {why}")
                return None
        try:
            return gather(context, alpha, self.method, self.tolerance, self.scope, self.resolution, self.profile,
                          from_lens=self.alpha_from_camera)
        except NothingToDo as exc:  # an expected outcome: the status bar, not a popup over the buttons
            type(self).last_reason = str(exc)  # for scripts (blend_examples/batch_blur.py says it)
            self.report({"INFO"}, f"cubefilt: {exc}")
            return None
        except (CubefiltError, ValueError, TypeError) as exc:
            self.report({"ERROR"}, str(exc))
            return None

    def _busy(self) -> bool:
        if blur_running():
            self.report({"INFO"}, "cubefilt: a blur is running: wait for it, or press Esc to cancel it.")
            return True
        return False

    def execute(self, context):
        if self._busy():
            return {"CANCELLED"}
        req = self._gather(context)
        if req is None:
            return {"CANCELLED"}
        try:
            record, reused = run_blocking(req)
        except (CubefiltError, ValueError, OSError, RuntimeError) as exc:
            self.report({"ERROR"}, f"cubefilt: {exc}")
            return {"CANCELLED"}
        for note in record.get("notes", []):
            self.report({"INFO"}, f"cubefilt: {note}")
        self.report({"INFO"}, _summary(record, reused))
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        if self._busy():
            return {"CANCELLED"}
        req = self._gather(context)
        if req is None:
            return {"CANCELLED"}
        if find_cached(req.key) is not None:
            return self.execute(context)
        self._blur = InteractiveBlur(req).start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        self._preview_drawn = False
        redraw_panels()  # the Blur button greys out
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        blur = self._blur
        if event.type == "ESC":
            blur.cancel()
            self._finish(context)
            self.report({"INFO"}, "cubefilt: cancelled; the world is unchanged.")
            return {"CANCELLED"}
        if event.type == "Z" and (event.ctrl or event.oskey):
            # undo would remove the world and images this blur holds: not while it runs
            self.report({"WARNING"}, "cubefilt: undo waits until the blur ends (Esc cancels it).")
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            state = blur.poll()
        except (ReferenceError, KeyError, RuntimeError) as exc:  # the scene changed under the blur (file loaded...)
            blur.job.cancel()
            self._finish(context)
            self.report({"ERROR"}, f"cubefilt: the scene changed while blurring; cancelled ({exc}).")
            return {"CANCELLED"}
        context.window_manager.progress_update(int(blur.job.fraction * 100))
        context.workspace.status_text_set(f"cubefilt: {blur.job.stage} {blur.job.fraction:.0%} (Esc to cancel)")
        if state == "running":
            if blur.preview is not None and not self._preview_drawn:  # the panel's summary shows the preview now
                self._preview_drawn = True
                redraw_panels()
            return {"RUNNING_MODAL"}
        self._finish(context)
        if state == "done":
            self.report({"INFO"}, _summary(blur.record, False))
            return {"FINISHED"}
        self.report({"ERROR"}, f"cubefilt: {blur.job.error}")
        return {"CANCELLED"}

    def cancel(self, context):
        """Blender ends the modal (a file is loaded, the window closes): stop the worker, touch no scene data."""
        if self._blur is not None:
            self._blur.job.cancel()
        self._finish(context)

    def _finish(self, context) -> None:
        if self._blur is not None:
            self._blur.active = False
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        redraw_panels()  # the summary shows the result, Revert is enabled


def _job(req: Request):
    """The interactive blur's job: a preview stage (when the image is wider than it) and the final one.

    In a child process (`cubefilt_core.worker`) wherever a Python with NumPy
    is found to run it: a Python thread computing beside Blender's main thread
    crashes Blender when a script runs certain operators meanwhile. Else, a
    worker thread (`cubefilt_core.job.BlurJob`).
    """
    preview_width = PREVIEW_WIDTH // 2 if req.profile != "uniform" else PREVIEW_WIDTH  # a profile costs more
    has_preview = req.pixels.shape[1] > PREVIEW_WIDTH
    if cf_worker.python_interpreter() is not None:
        where = None if req.region is None else cf_region.region_to_list(req.region)
        common = dict(alpha_deg=req.alpha, profile=req.profile, where=where, outside=req.outside)
        stages = [cf_worker.Stage("final", int(req.pixels.shape[1]),
                                  dict(common, method=req.method.lower(), tolerance=req.tolerance))]
        if has_preview:
            stages.insert(0, cf_worker.Stage("preview", preview_width, dict(common, method="exact")))
        return cf_worker.ProcessBlurJob(req.pixels, stages)
    stages = []
    if has_preview:
        stages.append(("preview", lambda progress: compute(req, progress, PREVIEW_WIDTH)))
    stages.append(("final", lambda progress: compute(req, progress)))
    return BlurJob(stages)


#: The InteractiveBlur running now (one at a time: a second would capture the first's preview as "previous").
_RUNNING = None


def blur_running() -> bool:
    """Whether an interactive blur is running (Blur, Revert and the DOF setups wait for it)."""
    return _RUNNING is not None and _RUNNING.active


class InteractiveBlur:
    """A blur for the UI: worker thread, a quick preview wired in first, then the final result.

    `poll()` (from the main thread, e.g. a modal operator's timer) wires in
    whatever the worker finished and returns "running", "done" or "failed";
    `cancel()` stops the worker and leaves the world as it was.
    """

    def __init__(self, req: Request) -> None:
        self.req = req
        self.job = _job(req)
        self.previous = req.world.get(RECORD_KEY)  # the JSON text, restored as it was on cancel
        self.preview = None
        self.record: dict | None = None
        self.active = False  # started and not yet done, failed or cancelled

    def start(self) -> "InteractiveBlur":
        global _RUNNING
        _RUNNING = self
        self.active = True
        self.job.start()
        return self

    def poll(self) -> str:
        """Wire in what the worker finished; "running", "done" or "failed"."""
        state = self._poll()
        self.active = state == "running"
        return state

    def _poll(self) -> str:
        finished = self.job.finished  # before taking results: a result that lands in between is not lost
        results = self.job.take_results()
        if any(stage == "final" for stage, _ in results):
            results = [r for r in results if r[0] == "final"]  # the final is here already: no preview flicker
        for stage, (pixels, info) in results:
            if stage == "preview":
                self._drop_preview()
                self.preview = image_pixels.new_float_image("cubefilt preview", pixels)
                apply(self.req, self.preview)
                continue
            try:
                image = store(self.req, pixels)  # first: if writing fails, the world is as it was
            except (OSError, RuntimeError, MemoryError) as exc:
                self.job.error = exc
                self._restore()
                return "failed"
            self._drop_preview()
            _stamp(image, info)
            self.record = apply(self.req, image, info)
            return "done"
        if finished:
            self._restore()
            return "failed"
        return "running"

    def cancel(self) -> None:
        """Stop the worker and restore the world at once (the worker touches only NumPy; it ends on its own)."""
        self.active = False
        self.job.cancel()
        self.job.wait(0.2)
        self._restore()

    def _drop_preview(self) -> None:
        if self.preview is not None:
            unapply(self.req.world)
            bpy.data.images.remove(self.preview)
            self.preview = None

    def _restore(self) -> None:
        """Cancelled or failed: the world as it was before (the preview had replaced its earlier blur)."""
        had_preview = self.preview is not None
        self._drop_preview()
        if self.previous is None or not had_preview:
            return
        previous, req = json.loads(self.previous), self.req
        image = bpy.data.images.get(previous["result"])
        if image is None:
            return
        if previous["scope"] == "ALL":
            wired = world_nodes.wire_all(req.env_node, req.source, image)
        else:
            wired = world_nodes.wire_background(req.tree, req.env_node, req.source, image)
        req.source.use_fake_user = True
        req.world[RECORD_KEY] = json.dumps(dict(previous, **wired))


class WORLD_OT_cubefilt_revert(bpy.types.Operator):
    """Restore the world's original, sharp HDRI and node tree"""

    bl_idname = "world.cubefilt_revert"
    bl_label = "Revert"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        world = context.scene.world if context.scene else None
        return world is not None and RECORD_KEY in world and not blur_running()

    def execute(self, context):
        try:
            unapply(context.scene.world)
        except CubefiltError as exc:
            self.report({"ERROR"}, f"cubefilt: {exc}")
            return {"CANCELLED"}
        self.report({"INFO"}, "cubefilt: the original world is restored.")
        return {"FINISHED"}


class WORLD_OT_cubefilt_dof_setup(bpy.types.Operator):
    """Blur the background once, not twice: prefiltered with camera DOF off, or the renderer's DOF alone"""

    bl_idname = "world.cubefilt_dof_setup"
    bl_label = "Depth of Field Setup"
    bl_options = {"REGISTER", "UNDO"}

    mode: bpy.props.EnumProperty(
        name="Setup",
        items=[
            ("PREFILTERED", "Prefiltered, Camera DOF Off",
             "Keep the prefiltered background and switch the camera's depth of field off: noise-free and fast; "
             "objects away from the focus distance stay sharp"),
            ("RENDERER", "Renderer DOF Only",
             "Restore the sharp background and switch the camera's depth of field on: the renderer blurs "
             "everything by depth (noisier, slower)"),
        ],
    )

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.scene.camera is not None and not blur_running()

    def execute(self, context):
        dof = context.scene.camera.data.dof
        if self.mode == "PREFILTERED":
            dof.use_dof = False
        else:
            try:
                unapply(context.scene.world)
            except CubefiltError as exc:
                self.report({"ERROR"}, f"cubefilt: {exc}")
                return {"CANCELLED"}
            dof.use_dof = True
        return {"FINISHED"}


CLASSES = (WORLD_OT_cubefilt_blur, WORLD_OT_cubefilt_revert, WORLD_OT_cubefilt_dof_setup)

register, unregister = bpy.utils.register_classes_factory(CLASSES)


__all__ = ["WORLD_OT_cubefilt_blur", "WORLD_OT_cubefilt_revert", "gather", "run_blocking"]
