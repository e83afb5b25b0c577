"""A blur in a separate process: the add-on's interactive blur, without a Python thread in Blender.

A Python thread computing beside Blender's main thread crashes Blender: some
operator paths (a script's ``bpy.ops.screen.screenshot`` with
``context.temp_override`` among them) run Python on the main thread without
the interpreter lock that the worker thread holds (seen in Blender 3.4.1: 5 of
5 runs segfaulted; tests/test_worker_crash.py). `ProcessBlurJob` runs the
stages in a child interpreter instead (``python -m cubefilt_core.service.worker DIR``),
which also uses every core without the lock. It has `BlurJob`'s interface,
and the parent uses no thread: the input and the results are .npy files in a
temporary folder, the child writes its progress to a small JSON file there
(atomically), and the parent reads both when it polls (from a modal timer).
Given a `source.RawLayout`, the input is the application's own image buffer
(`allocate_input()`, a memory map of the input file the parent fills), and the
child makes the blur's input of it (`source.prepare_pixels`) and tells its
digest (`source`) from a thread beside the stages.
`cancel()` kills the child; nothing it wrote is used. A job starts in a
spare child where one waits (`spare.warm_up`), so a click does not wait for
Python to start (0.25–0.5 s); a job with a raw input hands the spare its
folder as it begins to fill the input, and the spare makes its copy's memory
ready meanwhile. How a child is started: `child_process`. Nothing here imports
bpy.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CubefiltError
from . import spare
from .child_process import child_env, lower_priority, python_interpreter, remove_folder, start_options
from .job import INPUT_CHUNK_BYTES, Stage, touch_chunks
from .request import BlurOptions, pixels_digest
from .source import RawLayout, SourceInfo, copy_shape, prepare_pixels
from .spare import stop_spare, warm_up

__all__ = ["ProcessBlurJob", "WorkerError", "python_interpreter", "remove_folder", "warm_up", "stop_spare", "main"]


class WorkerError(CubefiltError):
    """A `CubefiltError` the child process raised (bad input, not enough memory), with its message."""


def _wait_for_job() -> int:
    """The spare child: lower its priority, import what a blur needs, then wait for a job's folder on stdin, make
    ready the memory of its input's copy (`_copy_buffer`), and run the job when `spare.GO` follows (the end of
    stdin instead, before either line: the parent ended or stopped it; exit)."""
    lower_priority()
    try:
        from .. import auto, blur, thin_lens  # noqa: F401 - imported now, not after the click
    except Exception:  # noqa: BLE001 - the job reports it, as a child started for it would
        pass
    line = sys.stdin.buffer.readline().strip()
    if not line:
        return 0
    folder = os.fsdecode(line)
    with open(os.path.join(folder, "stderr.txt"), "wb") as stderr:  # where a started child's stderr goes
        os.dup2(stderr.fileno(), 2)
    ready = [_copy_buffer(Path(folder))]
    if sys.stdin.buffer.readline().strip() != spare.GO:  # cancelled (killed, as a rule) or the parent ended
        return 0
    return main([folder], ready)


def _copy_buffer(folder: Path) -> np.ndarray | None:
    """While the parent still fills a raw input (a request with a layout): the float32 buffer its copy will go to
    (`source.prepare_pixels`, `source.copy_shape`), every page touched. An 8192 × 4096 sky's took the child 0.55 s after
    the parent's copy; now beside it, on the other core. None for a request without a layout."""
    try:
        layout = _read_json(folder / "request.json")["layout"]
        shape = None if layout is None else copy_shape(RawLayout.from_dict(layout))
        if shape is None:
            return None
        buffer = np.empty(shape, dtype=np.float32)
        buffer.fill(0.0)
        return buffer
    except (OSError, KeyError, TypeError, ValueError, MemoryError, CubefiltError):  # the job reports it
        return None


def _write_json(path: Path, data: dict) -> None:
    """Write JSON atomically (temporary file, then rename): a reader never sees half of it."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data), encoding="utf-8")
    os.replace(tmp, path)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _reserve(handle: Any, offset: int, size: int) -> None:
    """Give the open file `size` bytes at `offset` on the disk (zeros): `os.posix_fallocate` where the system
    has it (no data written: 8K's 537 MB in milliseconds, against 0.2–2 s of plain writes here), else plain
    writes. A full disk raises OSError either way, before the file is mapped."""
    if hasattr(os, "posix_fallocate"):
        try:
            os.posix_fallocate(handle.fileno(), offset, size)
            return
        except OSError as exc:
            if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):  # ENOSPC: the disk is full
                raise
    handle.seek(offset)
    handle.write(bytes(size))


class ProcessBlurJob:
    """Run `Stage`s in a child Python; poll for results; cancel. The interface of `cubefilt_core.service.job.BlurJob`.

    Parameters
    ----------
    pixels : (H, W, C) ndarray of float, or None
        The full-resolution equirect (written once to the job's folder); with `layout`, the raw buffer it
        describes, or None: made by `allocate_input()` and filled before `start()`.
    stages : sequence of Stage
    python : str, optional
        The interpreter (default `python_interpreter()`).
    layout : RawLayout, optional
        `pixels` is a raw image buffer laid out so: the child prepares it (`source.prepare_pixels`).

    Attributes
    ----------
    fraction : float
        Overall progress in [0, 1], as of the last poll.
    stage : str
        The stage running, as of the last poll ("done" at the end).
    error : BaseException or None
        The child's error: a `WorkerError` with its message where the child
        raised a `CubefiltError`, else a `RuntimeError` naming its type (a bug).
    source : SourceInfo or None
        With a `layout`: the prepared input's digest and note, once the child has told them (no stage's
        result is handed out before); None before, and without a layout.
    """

    def __init__(self, pixels: np.ndarray | None, stages: list[Stage], python: str | None = None,
                 layout: RawLayout | None = None) -> None:
        if not stages:
            raise ValueError("a ProcessBlurJob needs at least one stage; got none.")
        if pixels is None and layout is None:
            raise ValueError("a ProcessBlurJob without pixels needs the layout of the buffer to be filled.")
        self._python = python or python_interpreter()
        if self._python is None:
            raise RuntimeError("no Python interpreter with NumPy found to run the blur in.")
        self._folder = Path(tempfile.mkdtemp(prefix="cubefilt-job-"))
        self._layout = layout
        self._input: np.ndarray | None = None  # the input file's memory map, once `allocate_input` has made it
        self._written: int | None = None  # bytes of the input file written so far (None: not begun)
        self._header = 0
        self._touched = 0  # values of the map touched so far
        self._needs_input = pixels is None
        self._removed = False
        if pixels is not None:
            np.save(self._folder / "input.npy", np.ascontiguousarray(pixels))
        _write_json(self._folder / "request.json",
                    {"stages": [[s.name, s.width, s.options._asdict(), s.exr_path, s.exr_half] for s in stages],
                     "layout": None if layout is None else layout.to_dict()})
        self.source: SourceInfo | None = None
        self._names = [s.name for s in stages]
        self._exr_paths = {s.name: s.exr_path for s in stages}
        self._taken: set[str] = set()
        self._proc: subprocess.Popen | None = None
        self._early: subprocess.Popen | None = None  # the spare handed the folder before `start()` (`allocate_input`)
        self._cancelled = False
        self._closed = False  # `close()`d: nothing more is read
        self.fraction = 0.0
        self.stage = ""
        self.error: BaseException | None = None

    @property
    def stage_names(self) -> tuple[str, ...]:
        return tuple(self._names)

    @property
    def input_fraction(self) -> float:
        """How much of the input `allocate_input` has made: the file written, then its map touched (1 for a job
        made with pixels)."""
        if not self._needs_input:
            return 1.0
        return ((self._written or 0) + 4 * min(self._touched, self._layout.values)) / max(1, 8 * self._layout.values)

    def allocate_input(self, seconds: float = 0.1) -> np.ndarray | None:
        """The input file, made a step at a time (about `seconds` a call, a chunk at least): None until it is
        written in full (zeros) and every page of its memory map touched once, then that map, a writable flat
        float32 array of the layout's values, to fill before `start()`.

        Filling the map is the copy of the image itself: nothing is written a second time, and the child reads
        the same pages. Reserving the file's space first (`_reserve`) makes a full disk an OSError here (a map
        of missing space would kill the process as it is filled); touching the map's pages beforehand keeps
        their faults out of the one call that fills it (8K: 0.6 s of a 0.8 s `foreach_get` otherwise). The
        first call hands the job's folder to the spare child (`spare.take`), which makes ready the memory of
        its copy meanwhile (`_copy_buffer`) and runs nothing before `start()`.
        """
        if not self._needs_input or self._proc is not None:
            raise ValueError("this job has its input already (made with pixels, or started).")
        path = self._folder / "input.npy"
        total = 4 * self._layout.values
        began = time.perf_counter()
        if self._written is None:
            self._early = spare.take(self._python, self._folder, start=False)
            with open(path, "wb") as handle:
                np.lib.format.write_array_header_1_0(
                    handle, {"descr": "<f4", "fortran_order": False, "shape": (self._layout.values,)})
                self._header = handle.tell()
            self._written = 0
        if self._written < total:
            with open(path, "r+b") as handle:
                while self._written < total:
                    size = min(INPUT_CHUNK_BYTES, total - self._written)
                    _reserve(handle, self._header + self._written, size)
                    self._written += size
                    if time.perf_counter() - began >= seconds:
                        return None
        if self._input is None:
            self._input = np.memmap(path, dtype="<f4", mode="r+", offset=self._header, shape=(self._layout.values,))
            self._touched = 0
        self._touched = touch_chunks(self._input, self._touched, max(0.0, seconds - (time.perf_counter() - began)))
        return self._input if self._touched >= self._input.size else None

    def start(self) -> "ProcessBlurJob":
        """Run the stages: in the spare child (`warm_up`) where one waits, else in a child started now."""
        self._input = None  # unmapped (not synced to the disk: the child reads the pages the parent wrote)
        early, self._early = self._early, None
        if early is not None and early.poll() is not None:  # died since: a child of its own, as without a spare
            spare.end(early)
            early = None
        self._proc = spare.go(early) if early is not None else spare.take(self._python, self._folder)
        if self._proc is None:
            with open(self._folder / "stderr.txt", "wb") as stderr:  # the child keeps its own copy of the handle
                self._proc = subprocess.Popen([self._python, "-m", "cubefilt_core.service.worker", str(self._folder)],
                                              env=child_env(), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                              stderr=stderr, **start_options())
        return self

    def cancel(self) -> None:
        """Kill the child; its results are never read, and its folder is removed."""
        self._cancelled = True
        self._stop()

    def close(self) -> None:
        """The caller is done with the job (its results wired in, or it failed): the child killed if it still
        runs, its folder removed. The last result can be read before the child has exited, and no later
        `take_results` call would then remove the folder (the input alone is 537 MB for an 8K sky)."""
        self._closed = True
        if not self._removed:
            self._stop()

    def _stop(self) -> None:
        """The child (or the spare handed the folder) killed if it still runs; the folder removed."""
        self._input = None  # unmapped first: a mapped file cannot be removed on Windows
        early, self._early = self._early, None
        if early is not None:
            spare.end(early)
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self._remove()

    def _remove(self) -> None:
        """The job is over (done, failed or cancelled): its folder removed, and the next spare child started where
        spares are wanted (`warm_up`)."""
        if not self._removed:
            self._removed = True
            remove_folder(self._folder)
            spare.restart(self._python)

    @property
    def cancelled(self) -> bool:
        return self._cancelled

    @property
    def finished(self) -> bool:
        """True once the child has exited (all stages done, an error, or killed)."""
        return self._proc is not None and self._proc.poll() is not None

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the child exits (or `timeout` seconds); returns `finished`."""
        if self._proc is not None:
            try:
                self._proc.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
        return self.finished

    def take_results(self) -> list[tuple[str, Any]]:
        """The (stage name, (pixels, BlurInfo)) pairs finished since the last call; also updates progress and error.

        A stage with an `exr_path` gives pixels None: its result is that file (not copied through memory).
        """
        from ..blur import BlurInfo

        if self._cancelled or self._closed:
            return []
        status = _read_json(self._folder / "status.json")
        if status:
            self.fraction, self.stage = float(status["fraction"]), str(status["stage"])
        if self._layout is not None and self.source is None:
            told = _read_json(self._folder / "source.json")
            self.source = None if told is None else SourceInfo.from_dict(told)
        ready = []
        for name in (self._names if self._layout is None or self.source is not None else ()):
            info = _read_json(self._folder / f"{name}.json")
            if name in self._taken or info is None:
                continue
            pixels = None if self._exr_paths[name] else np.load(self._folder / f"{name}.npy")
            self._taken.add(name)
            ready.append((name, (pixels, BlurInfo.from_dict(info))))
        if self.finished and self.error is None:
            failure = _read_json(self._folder / "error.json")
            if failure is not None:
                self.error = (WorkerError(failure["message"]) if failure.get("expected")
                              else RuntimeError(f"{failure['type']}: {failure['message']}"))
            elif self._proc.returncode != 0:
                try:
                    tail = (self._folder / "stderr.txt").read_text(errors="replace")[-2000:]
                except OSError:  # a spare child that died before it was handed the folder
                    tail = ""
                self.error = RuntimeError(f"the blur process stopped (exit code {self._proc.returncode}): {tail}")
        if self.finished and len(self._taken) == len(self._names):
            self.stage, self.fraction = "done", 1.0
            self._remove()
        elif self.finished and self.error is not None:  # failed: its input (537 MB for 8K) is not left behind
            self._remove()
        return ready


def _tell_source(folder: Path, pixels: np.ndarray, note: str | None) -> None:
    """DIR/source.json: the prepared input's digest and note (`SourceInfo`)."""
    _write_json(folder / "source.json", SourceInfo(pixels_digest(pixels), note).to_dict())


def main(argv: list[str] | None = None, ready: list[np.ndarray | None] | None = None) -> int:
    """The child: run the stages of DIR/request.json on DIR/input.npy (prepared first where the request has a
    layout, into the buffer `ready` holds where given, which is taken from it: DIR/source.json); results,
    progress and errors into DIR. With ``--wait`` instead of DIR: a spare child (`warm_up`), DIR read from
    stdin."""
    args = argv if argv is not None else sys.argv[1:]
    if args == ["--wait"]:
        return _wait_for_job()
    folder = Path(args[0])
    if argv is None:  # the child process (not a test calling this in its own)
        lower_priority()
    request = _read_json(folder / "request.json")
    stages = [Stage(name, width, BlurOptions.from_json(options), exr_path, exr_half)
              for name, width, options, exr_path, exr_half in request["stages"]]
    last = [0.0]

    def progress_of(index: int):
        def progress(fraction: float) -> None:
            now = time.monotonic()
            if now - last[0] >= 0.05 or fraction >= 1.0:
                last[0] = now
                _write_json(folder / "status.json", {"stage": stages[index].name,
                                                     "fraction": (index + fraction) / len(stages)})
        return progress

    told = None  # the digest's future: what it raises is the job's error
    teller = ThreadPoolExecutor(max_workers=1)
    try:
        pixels = np.load(folder / "input.npy", mmap_mode="r")
        if request.get("layout") is not None:
            # taken out of `ready`: a full-size buffer the image is then reduced from is not kept for the stages
            copy = ready.pop() if ready else None
            pixels, note = prepare_pixels(pixels, RawLayout.from_dict(request["layout"]), copy)
            del copy
            # beside the blur (blake2b releases the GIL): 0.5 s of an 8K sky's wait otherwise
            told = teller.submit(_tell_source, folder, pixels, note)
        for index, stage in enumerate(stages):
            out, info = stage.run(pixels, progress_of(index))
            stage.finish(out)
            if stage.exr_path is None:  # else the file holds the result: no second copy to hand over
                np.save(folder / f"{stage.name}.npy.tmp.npy", out)
                os.replace(folder / f"{stage.name}.npy.tmp.npy", folder / f"{stage.name}.npy")
            _write_json(folder / f"{stage.name}.json", info.to_dict())
        if told is not None:
            told.result()  # the parent hands out no result before it knows the source
    except Exception as exc:  # handed to the parent, which reports it
        _write_json(folder / "error.json", {"type": type(exc).__name__, "message": str(exc),
                                            "expected": isinstance(exc, CubefiltError)})
        return 1
    finally:
        teller.shutdown(wait=False)
    _write_json(folder / "status.json", {"stage": "done", "fraction": 1.0})
    return 0


if __name__ == "__main__":
    sys.exit(main())
