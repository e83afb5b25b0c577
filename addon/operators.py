"""World > Blur, World > Revert and the depth-of-field setups: the operators, nothing else.

`bpy.ops.world.cubefilt_blur` gathers the request (`blurring.gather`), reuses
or computes the blur and wires the result into the world, recording the
change on it (`world_record`), so `bpy.ops.world.cubefilt_revert` restores
the node tree exactly. Run from a script or in background mode the blur is
synchronous (`blurring.run_blocking`); from the UI it is modal: an
`interactive.InteractiveBlur` computes in a worker, shows a quick preview
first, and Esc cancels with the scene unchanged.
"""

from __future__ import annotations

import math
import time
import traceback

import bpy

from cubefilt_core.errors import CubefiltError
from cubefilt_core.service.animation import parse_frames
from cubefilt_core.service.request import ACCURACY_TOLERANCES

from . import animated, camera_view, interactive
from .blurring import NothingToDo, gather, nothing_to_blur, run_blocking, setup_problem
from .interactive import InteractiveBlur, blur_running
from .properties import BlurOperatorSettings, choice_width
from .scene_request import SceneRequest
from .world_record import RECORD_KEY, revert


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


def say(operator: bpy.types.Operator, level: str, text: str) -> None:
    """Report `text` as a sentence ("cubefilt: The original world is restored."): the core's messages begin in
    lower case, to be read after a colon."""
    text = text.strip()
    if text and text[-1] not in ".!?":
        text += "."
    operator.report({level}, f"cubefilt: {text[:1].upper()}{text[1:]}")


def report_failure(operator: bpy.types.Operator, exc: BaseException) -> None:
    """Report a failed blur: a `CubefiltError` (or running out of memory) is the artist's to act on, said as it
    is; anything else is a bug in cubefilt, said so, with the traceback in the console."""
    if isinstance(exc, (CubefiltError, MemoryError)):
        say(operator, "ERROR", str(exc))
        return
    traceback.print_exception(type(exc), exc, exc.__traceback__)
    say(operator, "ERROR", f"internal error, a bug ({type(exc).__name__}: {exc}); the details are in the "
                           "system console.")


#: Seconds between the modal blur's timer ticks: while the source is copied in steps (each about 0.1 s, the UI
#: served in between), and afterwards, while the worker computes.
READING_TICK, TICK = 0.02, 0.1

#: Seconds between the status bar's progress updates, the first this long after the click: a redraw of the
#: window each (under software GL, updating it on every change of a 1024-px blur's progress made the wait
#: 1.26-1.35 s instead of 0.79-0.98 s); the greyed Blur button says at once that a blur runs.
STATUS_SECONDS = 0.5


class WORLD_OT_cubefilt_blur(BlurOperatorSettings, bpy.types.Operator):
    """Blur the world's HDRI by the lens's circle of confusion, a disk on the sphere"""

    bl_idname = "world.cubefilt_blur"
    bl_label = "Blur"
    bl_options = {"REGISTER", "UNDO"}

    # its properties: `properties.BlurOperatorSettings`

    _blur: InteractiveBlur | animated.InteractiveBake | None = None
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
            reason = setup_problem(context) or nothing_to_blur(context)
            if reason:
                cls.poll_message_set(reason[0].upper() + reason[1:])
                return False
        return True

    def draw(self, context):  # the Adjust Last Operation panel: the panel's settings, by the panel's names
        layout = self.layout
        layout.use_property_split = True
        layout.row().prop(self, "lens", expand=True)
        for name in ("angle", "alpha_from_camera", "profile", "method"):
            layout.prop(self, name)
        # a script's tolerance or width where it set one, else the choices the panel shows
        layout.prop(self, "tolerance" if self.properties.is_property_set("tolerance") else "accuracy")
        layout.row().prop(self, "scope", expand=True)
        layout.prop(self, "resolution" if self.properties.is_property_set("resolution") else "size")
        layout.prop(self, "invalid_as_black")

    def _tolerance(self) -> float:
        """Auto's tolerance: a script's `tolerance` where set, else what Accuracy means."""
        if self.properties.is_property_set("tolerance"):
            return self.tolerance
        return ACCURACY_TOLERANCES[self.accuracy]

    def _width(self, context) -> int:
        """The output width: a script's `resolution` (pixels) where set, else what the Resolution choice means."""
        if self.properties.is_property_set("resolution"):
            return self.resolution
        return choice_width(self.size, context)

    def _alpha_deg(self) -> float:
        """The angle asked for: `angle` (radians, from the panel) when set, else `alpha` (degrees, scripts)."""
        if self.properties.is_property_set("angle"):
            return math.degrees(self.angle)
        self.angle = math.radians(self.alpha)  # the Adjust Last Operation panel shows it
        return self.alpha

    def _gather(self, context, read: bool = True) -> SceneRequest | None:
        """The request (`blurring.gather`); `read` False leaves the pixels to the interactive blur's worker."""
        type(self).last_reason = None
        alpha = self._alpha_deg()
        if self.alpha_from_camera:
            alpha, why = camera_view.camera_alpha_deg(context.scene)
            if alpha is None:
                say(self, "ERROR", f"no blur angle from the camera: {why}")
                return None
        try:
            return gather(context, alpha_deg=alpha, from_lens=self.alpha_from_camera, profile=self.profile,
                          method=self.method, tolerance=self._tolerance(), scope=self.scope,
                          resolution=self._width(context), invalid_as_black=self.invalid_as_black, read=read)
        except NothingToDo as exc:  # an expected outcome: the status bar, not a popup over the buttons
            type(self).last_reason = str(exc)  # for scripts (blend_examples/batch_blur.py says it)
            say(self, "INFO", str(exc))
            return None
        except Exception as exc:  # noqa: BLE001 - a CubefiltError for the artist, else a bug (report_failure)
            report_failure(self, exc)
            return None

    def _prepare_bake(self, context) -> animated.Bake | None:
        """Lens Animated: the shot read and the bake decided, or None (reported)."""
        type(self).last_reason = None
        try:
            frames = parse_frames(self.frames) if self.frames.strip() else None
            return animated.prepare_bake(context, frames, profile=self.profile, method=self.method,
                                         tolerance=self._tolerance(), scope=self.scope,
                                         resolution=self._width(context),
                                         invalid_as_black=self.invalid_as_black)
        except NothingToDo as exc:
            type(self).last_reason = str(exc)
            say(self, "INFO", str(exc))
            return None
        except Exception as exc:  # noqa: BLE001 - see report_failure
            report_failure(self, exc)
            return None

    def _execute_bake(self, context, bake: animated.Bake | None = None):
        bake = bake or self._prepare_bake(context)
        if bake is None:
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            record = animated.bake_blocking(bake, lambda fraction: wm.progress_update(int(100 * fraction)))
        except Exception as exc:  # noqa: BLE001 - see report_failure
            report_failure(self, exc)
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        for note in record.notes:
            say(self, "INFO", note)
        return {"FINISHED"}

    def _busy(self) -> bool:
        if blur_running():
            say(self, "INFO", "a blur is running: wait for it, or press Esc to cancel it.")
            return True
        return False

    def execute(self, context):
        if self._busy():
            return {"CANCELLED"}
        if self.lens == "ANIMATED":
            return self._execute_bake(context)
        req = self._gather(context)
        if req is None:
            return {"CANCELLED"}
        try:
            record, reused = run_blocking(req)
        except Exception as exc:  # noqa: BLE001 - see report_failure
            report_failure(self, exc)
            return {"CANCELLED"}
        for note in record.notes:
            say(self, "INFO", note)
        say(self, "INFO", f"{record.summary(reused)}.")
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        if self._busy():
            return {"CANCELLED"}
        if self.lens == "ANIMATED":
            bake = self._prepare_bake(context)
            if bake is None:
                return {"CANCELLED"}
            if animated.already_baked(bake):  # an unchanged request: rewire the sequence, compute nothing
                return self._execute_bake(context, bake)
            try:
                self._blur = animated.InteractiveBake(bake).start()
            except Exception as exc:  # noqa: BLE001 - see report_failure
                report_failure(self, exc)
                return {"CANCELLED"}
        else:
            req = self._gather(context, read=False)  # the worker reads the pixels and finds a reusable result
            if req is None:
                return {"CANCELLED"}
            try:
                self._blur = InteractiveBlur(req, preview=interactive.world_shown(context)).start()
            except Exception as exc:  # noqa: BLE001 - see report_failure
                report_failure(self, exc)
                return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(READING_TICK if self._blur.reading else TICK, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        self._preview_drawn = False
        self._status, self._status_due = None, time.monotonic() + STATUS_SECONDS
        redraw_panels()  # the Blur button greys out
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        blur = self._blur
        if blur.cancelled_by is not None:  # an undo or redo cancelled it (`interactive.cancel_for_undo`)
            self._finish(context)
            say(self, "INFO", f"The blur was cancelled by the {blur.cancelled_by}, before it changed the world.")
            return {"CANCELLED"}
        if event.type == "ESC":
            blur.cancel()
            self._finish(context)
            say(self, "INFO", "Cancelled; the world is unchanged.")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}  # Ctrl Z too: the undo handler cancels the blur before the undo loads
        try:
            reading = blur.reading
            state = blur.poll()
            if reading and not blur.reading:  # the source is copied: the worker's progress needs fewer ticks
                wm = context.window_manager
                wm.event_timer_remove(self._timer)
                self._timer = wm.event_timer_add(TICK, window=context.window)
        except (ReferenceError, KeyError, RuntimeError) as exc:  # the scene changed under the blur (file loaded...)
            blur.stop_worker()
            self._finish(context)
            say(self, "ERROR", f"the scene changed while blurring; cancelled ({exc}).")
            return {"CANCELLED"}
        status = f"cubefilt: {blur.status} (Esc to cancel)"
        if status != self._status and time.monotonic() >= self._status_due:  # a redraw (`STATUS_SECONDS`)
            self._status, self._status_due = status, time.monotonic() + STATUS_SECONDS
            context.window_manager.progress_update(int(blur.job.fraction * 100))
            context.workspace.status_text_set(status)
        if state == "running":
            if blur.preview is not None and not self._preview_drawn:  # the panel's summary shows the preview now
                self._preview_drawn = True
                redraw_panels()
            return {"RUNNING_MODAL"}
        self._finish(context)
        if state == "done":
            extra = f" ({blur.record.notes[-1].rstrip('.')})" if blur.record.sequence is not None else ""
            say(self, "INFO", f"{blur.record.summary(getattr(blur, 'reused', False))}{extra}.")
            return {"FINISHED"}
        report_failure(self, blur.job.error or RuntimeError("the blur stopped without a result"))
        return {"CANCELLED"}

    def cancel(self, context):
        """Blender ends the modal (a file is loaded, the window closes): stop the worker, touch no scene data."""
        if self._blur is not None:
            self._blur.stop_worker()
        self._finish(context)

    def _finish(self, context) -> None:
        if self._blur is not None:
            self._blur.end()
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        redraw_panels()  # the summary shows the result, Revert is enabled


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
            revert(context.scene.world)
        except CubefiltError as exc:
            say(self, "ERROR", str(exc))
            return {"CANCELLED"}
        say(self, "INFO", "the original world is restored.")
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
                revert(context.scene.world)
            except CubefiltError as exc:
                say(self, "ERROR", str(exc))
                return {"CANCELLED"}
            dof.use_dof = True
        return {"FINISHED"}


CLASSES = (WORLD_OT_cubefilt_blur, WORLD_OT_cubefilt_revert, WORLD_OT_cubefilt_dof_setup)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(CLASSES)


def register() -> None:
    _register_classes()
    interactive.register()


def unregister() -> None:
    interactive.unregister()
    _unregister_classes()


__all__ = ["WORLD_OT_cubefilt_blur", "WORLD_OT_cubefilt_revert", "WORLD_OT_cubefilt_dof_setup"]
