"""A blur running off the caller's thread: a quick preview, then the final result.

Blender's UI must stay responsive while a blur runs, and Esc must stop it. A
`BlurJob` runs its stages (callables taking a progress callback) one after
the other on a worker thread; the caller polls it from its own thread (the
add-on: a modal operator's timer) and takes each stage's result when it is
ready. Cancelling makes the next progress report raise `Cancelled` in the
worker, so the stage stops within one progress step and nothing is returned.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

from .errors import Cancelled
from .progress import ProgressCallback

__all__ = ["BlurJob", "Stage"]

#: A stage: (name, callable(progress) -> result).
Stage = tuple[str, Callable[[ProgressCallback], Any]]


class BlurJob:
    """Run stages on a worker thread; poll for results; cancel.

    Parameters
    ----------
    stages : sequence of (name, callable)
        Each callable is called as ``fn(progress)`` where ``progress(fraction)``
        returns False once the job is cancelled; its return value is the
        stage's result.

    Attributes
    ----------
    fraction : float
        Overall progress in [0, 1] (stages weighted equally).
    stage : str
        Name of the stage running now ("" before the start, "done" at the end).
    error : BaseException or None
        The exception a stage raised (other than a cancellation).
    """

    def __init__(self, stages: Sequence[Stage]) -> None:
        if not stages:
            raise ValueError("a BlurJob needs at least one stage; got none.")
        self._stages = list(stages)
        self._ready: list[tuple[str, Any]] = []
        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cubefilt-blur", daemon=True)
        self.fraction = 0.0
        self.stage = ""
        self.error: BaseException | None = None

    def start(self) -> "BlurJob":
        """Start the worker thread; returns self."""
        self._thread.start()
        return self

    def cancel(self) -> None:
        """Ask the worker to stop at its next progress report."""
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    @property
    def finished(self) -> bool:
        """True once the worker has stopped (all stages done, an error, or cancelled)."""
        return self._thread.ident is not None and not self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the worker stops; returns `finished`."""
        self._thread.join(timeout)
        return self.finished

    def take_results(self) -> list[tuple[str, Any]]:
        """The (stage name, result) pairs finished since the last call, oldest first."""
        with self._lock:
            ready, self._ready = self._ready, []
        return ready

    def _run(self) -> None:
        count = len(self._stages)
        for index, (name, fn) in enumerate(self._stages):
            self.stage = name

            def progress(fraction: float, index: int = index) -> bool:
                self.fraction = (index + min(max(float(fraction), 0.0), 1.0)) / count
                return not self._cancel.is_set()

            try:
                if self._cancel.is_set():
                    raise Cancelled("cancelled before the stage started.")
                result = fn(progress)
            except Cancelled:
                return
            except BaseException as exc:  # handed to the polling thread
                self.error = exc
                return
            with self._lock:
                self._ready.append((name, result))
        self.fraction = 1.0
        self.stage = "done"
