"""The interactive blur: computed in a worker, a quick preview wired in first, then the final result.

The Blur operator's modal loop (`operators`) drives an `InteractiveBlur`:
`start()`, then `poll()` on each timer tick until it says "done" or
"failed", or `cancel()` on Esc. The computation never runs on Blender's
main thread: a child process (`cubefilt_core.service.worker`) where a Python with
NumPy can be found, else a worker thread (`cubefilt_core.service.job.BlurJob`). Only
`start()`, `poll()` and `cancel()` touch Blender data, from the main thread: the
source's pixels are copied into the worker's input over the first ticks
(`image_pixels.ChunkedRead`), then the worker starts.

One runs at a time (a second would take the first's preview for the world's
earlier blur): `InteractiveJob.current` is the one running (a blur, or an
animated bake: `animated.InteractiveBake`), and `blur_running()` tells the
other operators to wait.

An undo or redo while one runs, however it is asked for (Ctrl Z, the Edit
menu, ``bpy.ops.ed.undo()`` from a script), cancels it first
(`cancel_for_undo`, `cancel_for_redo`: handlers): the undo would free the world
and images the blur holds, and wiring its result into them afterwards would
fail and leave an orphan image.
"""

from __future__ import annotations

import os
import tempfile
from typing import ClassVar

import bpy
from bpy.app.handlers import persistent

from cubefilt_core.errors import CubefiltError
from cubefilt_core.service import worker as cf_worker
from cubefilt_core.service.job import BlurJob, Stage
from cubefilt_core.service.record import BlurRecord

from . import blurring, image_pixels
from .scene_request import SceneRequest
from .storage import storage_error
from .world_record import RECORD_KEY, apply, rewire, stamp, unapply

#: The interactive preview is computed on an equirect at most this wide.
PREVIEW_WIDTH = 256

#: A camera plate and its final are packed in one poll where their EXR files have at most this many bytes
#: together (packing reads the files: the bundled scene's 4.8 MB plate and 6.3 MB final took 15 ms and 9 ms). More
#: (an 8K sky's 400 MB final alone: 0.3 s) takes two polls, so the UI answers in between; under software OpenGL
#: that costs a viewport redraw (0.5-0.8 s) between them, the new plate image being in the file (docs/blender.md).
ONE_POLL_BYTES = 64_000_000

#: The worker behind an interactive blur.
Job = cf_worker.ProcessBlurJob | BlurJob


def blur_running() -> bool:
    """Whether an interactive blur is running (Blur, Revert and the DOF setups wait for it)."""
    return InteractiveJob.current is not None and InteractiveJob.current.active


def world_shown(context: bpy.types.Context) -> bool:
    """Whether a 3D viewport draws the world's shader now (Material Preview or Rendered shading, with the scene's
    world rather than a studio light).

    Only then is a preview worth wiring in: every change of the world's nodes
    has Blender compile its shaders again (for the World tab's preview icon
    too), which under software OpenGL held Blender's main thread for 0.4–1 s
    at a time over 4–5 s while an 8K blur computed.
    """
    for window in getattr(context.window_manager, "windows", ()):
        for area in window.screen.areas:
            shading = area.spaces.active.shading if area.type == "VIEW_3D" else None
            if shading is not None and (shading.type == "MATERIAL" and shading.use_scene_world
                                        or shading.type == "RENDERED" and shading.use_scene_world_render):
                return True
    return False


def _reading_error(source: bpy.types.Image, exc: BaseException) -> CubefiltError:
    """What to tell the artist when the source's pixels could not be handed to the worker."""
    if isinstance(exc, (OSError, MemoryError)):
        error = CubefiltError(f"the HDRI's pixels could not be handed to the blur ({exc}): the temporary folder "
                              f"({tempfile.gettempdir()}) needs room for them, about "
                              f"{4 * len(source.pixels) / 1e6:.0f} MB.")
    else:
        error = CubefiltError(f"the HDRI changed while its pixels were read ({exc}): blur again.")
    return error


def _alive(image: bpy.types.Image) -> bool:
    """Whether the data-block behind this Python object still exists."""
    try:
        image.name
    except ReferenceError:
        return False
    return True


def make_job(req: SceneRequest, folder: str, preview: bool = True) -> Job:
    """The interactive blur's job: a preview stage (`preview`, and the image wider than it), the camera's plate (its
    own lens), and the final one; the plate and the final are written as EXR files into `folder` by the job, so
    Blender's main thread only loads and packs them. A request without pixels (`gather(read=False)`) gives a
    job whose input is the source's raw buffer (`req.layout`), made and filled (`allocate_input()`) before it
    starts: the job makes the blur's input of it and tells its digest (`job.source`).

    In a child process (`cubefilt_core.service.worker`) wherever a Python with NumPy
    is found to run it: a Python thread computing beside Blender's main thread
    crashes Blender when a script runs certain operators meanwhile. Else, a
    worker thread (`cubefilt_core.service.job.BlurJob`). The same stages either way.
    """
    blur = req.blur
    width = blur.width
    stages = [Stage("final", width, blur.options(), os.path.join(folder, "final.exr"))]
    plate = blurring.plate_stage(req, os.path.join(folder, "plate.exr"))
    if plate is not None:  # before the final: with the final, everything is there
        stages.insert(0, plate)
    if preview and width > PREVIEW_WIDTH:
        stages.insert(0, Stage("preview", blur.preview_width(PREVIEW_WIDTH), blur.options(preview=True)))
    runner = cf_worker.ProcessBlurJob if cf_worker.python_interpreter() is not None else BlurJob
    return runner(req.pixels, stages, layout=None if req.pixels is not None else req.layout)


class InteractiveJob:
    """What the Blur operator's modal loop drives: `start()`, `poll()` on each timer tick, `cancel()`.

    One runs at a time: `InteractiveJob.current`. Subclasses give the worker
    (`job`) and `_poll()` (wire in what it finished; "running", "done" or
    "failed"), and may set `preview` and `record`.
    """

    #: The job started last (running while its `active` is true); set by `start`.
    current: ClassVar[InteractiveJob | None] = None

    job: Job
    preview: bpy.types.Image | None = None
    record: BlurRecord | None = None
    active = False
    #: Why it was cancelled from outside its operator (an undo), for the operator to say; None otherwise.
    cancelled_by: str | None = None

    def _starting(self) -> None:
        """Called on the main thread just before the worker starts (`_begin`)."""

    def _begin(self) -> None:
        """Start the worker (or the first step before it)."""
        self._starting()
        self.job.start()

    def start(self) -> InteractiveJob:
        """Start (the worker, or what comes before it: `_begin`); this is now `InteractiveJob.current`. If that
        raises, nothing is left running."""
        InteractiveJob.current = self
        self.active = True
        try:
            self._begin()
        except BaseException:
            self.stop_worker()
            self.end()
            raise
        return self

    def stop_worker(self) -> None:
        """Stop the worker, touching no Blender data (Blender is ending the operator, or the scene changed)."""
        self.job.cancel()

    #: Still copying the source's pixels into the worker's input (the worker not started).
    reading = False

    @property
    def status(self) -> str:
        """What it is doing, for the status bar: the stage and its progress."""
        return f"{self.job.stage} {self.job.fraction:.0%}"

    def end(self) -> None:
        """No longer running (done, failed, cancelled, or its operator ended): others may start; the worker's
        files removed."""
        self.active = False
        if self.job is not None:
            self.job.close()
        if InteractiveJob.current is self:
            InteractiveJob.current = None

    def poll(self) -> str:
        """Wire in what the worker finished; "running", "done" or "failed"."""
        state = self._poll()
        if state != "running":
            self.end()
        return state

    def _poll(self) -> str:
        raise NotImplementedError

    def cancel(self) -> None:
        """Stop the worker and undo at once what it changed (the worker touches only NumPy; it ends on its own)."""
        self.end()
        self.stop_worker()
        self.job.wait(0.2)
        self._undo()

    def _undo(self) -> None:
        """Cancelled: leave the world (and the disk) as they were before `start`."""
        raise NotImplementedError


def _cancel_running(why: str) -> None:
    running = InteractiveJob.current
    if running is not None and running.active:
        running.cancel()
        running.cancelled_by = why


@persistent
def cancel_for_undo(*args) -> None:
    """An undo is about to load another state: cancel the running blur first, the world unchanged by it."""
    _cancel_running("undo")


@persistent
def cancel_for_redo(*args) -> None:
    """A redo is about to load another state: as `cancel_for_undo`."""
    _cancel_running("redo")


#: The handler lists, and what each gets.
_HANDLERS = (("undo_pre", cancel_for_undo), ("redo_pre", cancel_for_redo))

#: Seconds after the add-on is enabled (Blender started) before the first spare worker is started.
WARM_UP_DELAY = 1.0


def _warm_up() -> None:
    """A timer, once: a worker process waits for the first click (`cubefilt_core.service.worker.warm_up`: finding
    its Python, 0.1-0.2 s once, and starting it, 0.25-0.5 s, leave the click); each blur's end starts the next."""
    cf_worker.warm_up()


def register() -> None:
    for name, handler in _HANDLERS:
        getattr(bpy.app.handlers, name).append(handler)
    if not bpy.app.background:  # with a UI: in the background a blur runs in Blender's own process
        # persistent: the file Blender opens at its start (after the add-ons register) would drop it otherwise
        bpy.app.timers.register(_warm_up, first_interval=WARM_UP_DELAY, persistent=True)


def unregister() -> None:
    for name, handler in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if handler in handlers:
            handlers.remove(handler)
    if bpy.app.timers.is_registered(_warm_up):
        bpy.app.timers.unregister(_warm_up)
    cf_worker.stop_spare()  # an updated add-on's next blur runs its own core


class InteractiveBlur(InteractiveJob):
    """A blur for the UI: the worker computes, a quick preview is wired in first, then the final result.

    `poll()` (from the main thread, e.g. a modal operator's timer) wires in
    whatever the worker finished and returns "running", "done" or "failed";
    `cancel()` stops the worker and leaves the world as it was.

    Attributes
    ----------
    req : SceneRequest
    job : ProcessBlurJob or BlurJob
        Its progress (`fraction`, `stage`) and `error` once failed.
    preview : bpy.types.Image or None
        The preview wired in now.
    record : BlurRecord or None
        The world's record once done.
    active : bool
        Started and not yet done, failed or cancelled.
    """

    def __init__(self, req: SceneRequest, preview: bool = True) -> None:
        self.req = req
        self._files = tempfile.mkdtemp(prefix="cubefilt-result-")  # the job's EXR files, removed at the end
        self.job = make_job(req, self._files, preview)
        # without pixels (`gather(read=False)`): the source is copied into the job's input in short steps
        self._reading = None if req.pixels is not None else image_pixels.ChunkedRead(req.source, self.job)
        self.previous = req.world.get(RECORD_KEY)  # the JSON text, restored as it was on cancel
        self.preview: bpy.types.Image | None = None
        self._plate_info = None  # the camera plate's BlurInfo, once its stage is done (its file is in _files)
        self.record: BlurRecord | None = None
        self._plate: bpy.types.Image | None = None  # the plate packed, where that takes a poll before the final's
        self.reused = False  # the worker's digest found a result answering the request: it was wired in
        self._pending: list = []  # results taken from the job, left for the next poll
        self.active = False

    def _begin(self) -> None:
        if self._reading is not None:
            try:
                done = self._reading.step()
            except (OSError, RuntimeError, TypeError, ReferenceError, MemoryError) as exc:  # the disk, the image
                raise _reading_error(self.req.source, exc) from exc
            if not done:
                return
            self._reading = None
        super()._begin()

    @property
    def reading(self) -> bool:
        return self._reading is not None

    @property
    def status(self) -> str:
        if self._reading is not None:
            return f"reading {self.req.source.name} {self._reading.fraction:.0%}"
        return super().status

    def _poll(self) -> str:
        if self._reading is not None:
            try:
                self._begin()
            except Exception as exc:  # noqa: BLE001 - the artist's (`_reading_error`), else a bug: reported
                self.stop_worker()  # its input file removed
                self.job.error = exc
                self._restore()
                return "failed"
            return "running"
        finished = self.job.finished  # before taking results: a result that lands in between is not lost
        results, self._pending = self._pending + self.job.take_results(), []
        if self.req.blur.key is None and self.job.source is not None:
            self.req = self.req.with_source(self.job.source)  # the key: a result answering it may exist
            if self._reuse():
                return "done"
        if any(stage == "final" for stage, _ in results):
            results = [r for r in results if r[0] != "preview"]  # the final is here already: no preview flicker
        for index, (stage, (pixels, info)) in enumerate(results):
            if stage == "plate":
                self._plate_info = info
                continue
            if stage == "preview":
                self._drop_preview()
                self.preview = image_pixels.new_float_image("cubefilt preview", pixels)
                apply(self.req, self.preview)
                continue
            plate_path, final_path = (os.path.join(self._files, f"{name}.exr") for name in ("plate", "final"))
            try:  # first: if keeping it fails, the world is as it was
                if self._plate_info is not None and self._plate is None:
                    # packed only now, so no save before the final finds it unused and removes it; the final in
                    # this poll too where both are small, else in the next (`ONE_POLL_BYTES`; not the images'
                    # sizes: reading those decodes the plate, 0.12 s for the bundled scene's)
                    self._plate = blurring.store_plate(self.req, None, self._plate_info, plate_path)
                    if os.path.getsize(plate_path) + os.path.getsize(final_path) > ONE_POLL_BYTES:
                        self._pending = results[index:]
                        return "running"
                image = blurring.store(self.req, None, final_path)
            except (OSError, RuntimeError, MemoryError) as exc:  # the plate packed here is removed (`_restore`)
                return self._failed(exc)
            self._drop_preview()
            info = blurring.waited(self.req, info)
            blurring.learn_speed(self.req, info)
            stamp(image, info)
            if self._plate is not None and not _alive(self._plate):  # a save between the polls removed it
                self._plate = blurring.store_plate(self.req, None, self._plate_info, plate_path)
            self.record = apply(self.req, image, info, self._plate)
            self._plate = None  # the world's now
            return "done"
        if finished:
            self._restore()
            return "failed"
        return "running"

    def _failed(self, exc: BaseException) -> str:
        """Keeping a result failed (the disk, memory): the world as it was; "failed"."""
        self.job.error = storage_error(exc) if not isinstance(exc, MemoryError) else exc
        self._restore()
        return "failed"

    def _reuse(self) -> bool:
        """Wire in a result (and plate) already answering the request's key, the worker stopped; False if none."""
        reusable = blurring.find_reusable(self.req)
        if reusable is None:
            return False
        self.job.cancel()
        self._drop_preview()
        self.record, self.reused = apply(self.req, reusable[0], plate=reusable[1]), True
        return True

    def stop_worker(self) -> None:
        self._reading = None  # first: its buffer is the job's input file
        super().stop_worker()

    def end(self) -> None:
        super().end()
        self._reading = None
        cf_worker.remove_folder(self._files)

    def _undo(self) -> None:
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
        if self._plate is not None:  # packed before the final was: nothing uses it
            if _alive(self._plate):  # else removed already (a save's clean-up)
                bpy.data.images.remove(self._plate)
            self._plate = None
        if self.previous is not None and had_preview:
            rewire(self.req, BlurRecord.from_json(self.previous))
