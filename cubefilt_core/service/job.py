"""A blur running off the caller's thread: a quick preview, then the final result.

Blender's UI must stay responsive while a blur runs, and Esc must stop it. A
job runs its `Stage`s (each a `blur_equirect` of the input reduced to a
width, with its `BlurOptions`) one after the other; the caller polls it from
its own thread (the add-on: a modal operator's timer) and takes each stage's
result when it is ready. `BlurJob` runs them on a worker thread: cancelling
makes the next progress report raise `Cancelled` there, so the stage stops
within one progress step and nothing is returned.
`cubefilt_core.service.worker.ProcessBlurJob` runs the same stages in a
child process, with the same interface.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..errors import Cancelled
from ..exr import FAST_LEVEL, write_exr
from .request import BlurOptions, reduce_to_width
from .source import RawLayout, SourceInfo, prepare_source

__all__ = ["BlurJob", "Stage", "INPUT_CHUNK_BYTES"]

#: Bytes of a job's input made per allocation step (`allocate_input`): 16 MB, about a hundredth of a second (64 MB
#: of plain writes took 0.2–0.4 s in Blender's UI on the project's machine).
INPUT_CHUNK_BYTES = 16 * 1024 * 1024


def touch_chunks(buffer: np.ndarray, done: int, seconds: float) -> int:
    """Write zeros into flat `buffer` from `done` on, `INPUT_CHUNK_BYTES` at a time, for about `seconds` (a chunk
    at least): each page's first write, most of a large copy into fresh memory. Returns how far it got."""
    chunk, began = INPUT_CHUNK_BYTES // buffer.itemsize, time.perf_counter()
    while done < buffer.size:
        buffer[done:done + chunk] = 0
        done += chunk
        if time.perf_counter() - began >= seconds:
            break
    return min(done, buffer.size)


class Stage(NamedTuple):
    """One stage of a blur job: `blur_equirect` of the input reduced to `width`, with `options`.

    Attributes
    ----------
    name : str
        "preview", "final", ...
    width : int
        The input is halved (`reduce_to_width`) to this width first.
    options : BlurOptions
        The blur's arguments.
    exr_path : str or None
        Where the job also writes the result as a float EXR (`cubefilt_core.exr.write_exr`, fast
        compression), before the result is ready: the caller's thread then only loads the file. None: no file.
    exr_half : bool
        Write that EXR in 16-bit floats where every value fits (``write_exr(half="auto")``; else 32-bit):
        half the bytes, a relative rounding of at most 2^-11 (an animated bake's camera plates: docs/camera.md).
    """

    name: str
    width: int
    options: BlurOptions
    exr_path: str | None = None
    exr_half: bool = False

    def run(self, pixels: np.ndarray, progress=None) -> tuple[np.ndarray, Any]:
        """The stage's (result, BlurInfo) for the full-resolution input `pixels` (no file: see `finish`)."""
        return self.options.blur(reduce_to_width(np.asarray(pixels), self.width), progress)

    def finish(self, result: np.ndarray) -> None:
        """What the job does with a result before handing it over: write it to `exr_path`, if any."""
        if self.exr_path is not None:
            write_exr(self.exr_path, result, level=FAST_LEVEL, half="auto" if self.exr_half else False)


class BlurJob:
    """Run `Stage`s on a worker thread; poll for results; cancel.

    Parameters
    ----------
    pixels : (H, W, C) ndarray of float, or None
        The full-resolution equirect; with `layout`, the raw buffer it describes, or None: made by
        `allocate_input()` and filled before `start()`.
    stages : sequence of Stage
        Possibly none: the job is then done as soon as it starts.
    layout : RawLayout, optional
        `pixels` is a raw image buffer laid out so: the worker prepares it first (`source.prepare_source`).

    Attributes
    ----------
    fraction : float
        Overall progress in [0, 1] (stages weighted equally).
    stage : str
        Name of the stage running now ("" before the start, "done" at the end).
    error : BaseException or None
        The exception a stage raised (other than a cancellation).
    source : SourceInfo or None
        With a `layout`: the prepared input's digest and note, once prepared (before any stage's result).
    """

    def __init__(self, pixels: np.ndarray | None, stages: Sequence[Stage], layout: RawLayout | None = None) -> None:
        if pixels is None and layout is None:
            raise ValueError("a BlurJob without pixels needs the layout of the buffer to be filled.")
        self._pixels = pixels
        self._layout = layout
        self._allocated: int | None = None  # values of the input made so far by `allocate_input`, while it makes it
        self.source: SourceInfo | None = None
        self._stages = list(stages)
        self._ready: list[tuple[str, Any]] = []
        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cubefilt-blur", daemon=True)
        self.fraction = 0.0
        self.stage = ""
        self.error: BaseException | None = None

    @property
    def stage_names(self) -> tuple[str, ...]:
        return tuple(stage.name for stage in self._stages)

    @property
    def input_fraction(self) -> float:
        """How much of the input `allocate_input` has made (1 for a job made with its pixels)."""
        return 1.0 if self._pixels is not None and self._allocated is None else (
            (self._allocated or 0) / max(1, self._layout.values))

    def allocate_input(self, seconds: float = 0.1) -> np.ndarray | None:
        """The input buffer (flat float32, the layout's values, to fill before `start()`), made a step at a time:
        None until every page of it has been written once (about `seconds` a call, a chunk at least: most of a
        large copy is the first write to each page of fresh memory), then the buffer. A job made with its pixels
        gives them at once."""
        if self._pixels is None:
            self._pixels, self._allocated = np.empty(self._layout.values, dtype=np.float32), 0
        if self._allocated is None:
            return self._pixels
        self._allocated = touch_chunks(self._pixels, self._allocated, seconds)
        if self._allocated < self._pixels.size:
            return None
        self._allocated = None
        return self._pixels

    def start(self) -> "BlurJob":
        """Start the worker thread; returns self."""
        self._thread.start()
        return self

    def cancel(self) -> None:
        """Ask the worker to stop at its next progress report."""
        self._cancel.set()

    def close(self) -> None:
        """The caller is done with the job: the worker asked to stop if it still runs (nothing to remove)."""
        if not self.finished:
            self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    @property
    def finished(self) -> bool:
        """True once the worker has stopped (all stages done, an error, or cancelled)."""
        return self._thread.ident is not None and not self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the worker stops; returns `finished` (at once when it never started)."""
        if self._thread.ident is not None:
            self._thread.join(timeout)
        return self.finished

    def take_results(self) -> list[tuple[str, Any]]:
        """The (stage name, (pixels, BlurInfo)) pairs finished since the last call, oldest first."""
        with self._lock:
            ready, self._ready = self._ready, []
        return ready

    def _run(self) -> None:
        if self._layout is not None:
            try:
                prepared = prepare_source(self._pixels, self._layout)
            except BaseException as exc:  # handed to the polling thread
                self.error = exc
                return
            self._pixels, self.source = prepared.pixels, prepared.info
        count = len(self._stages)
        for index, stage in enumerate(self._stages):
            self.stage = stage.name

            def progress(fraction: float, index: int = index) -> bool:
                self.fraction = (index + min(max(float(fraction), 0.0), 1.0)) / count
                return not self._cancel.is_set()

            try:
                if self._cancel.is_set():
                    raise Cancelled("cancelled before the stage started.")
                result = stage.run(self._pixels, progress)
                stage.finish(result[0])
            except Cancelled:
                return
            except BaseException as exc:  # handed to the polling thread
                self.error = exc
                return
            with self._lock:
                self._ready.append((stage.name, result))
        self.fraction = 1.0
        self.stage = "done"
