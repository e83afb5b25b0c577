"""A blur in a separate process: the add-on's interactive blur, without a Python thread in Blender.

A Python thread computing beside Blender's main thread crashes Blender: some
operator paths (a script's ``bpy.ops.screen.screenshot`` with
``context.temp_override`` among them) run Python on the main thread without
the interpreter lock that the worker thread holds (seen in Blender 3.4.1: 5 of
5 runs segfaulted; tests/test_worker_crash.py). `ProcessBlurJob` runs the
stages in a child interpreter instead (``python -m cubefilt_core.service.worker DIR``),
which also uses every core without the lock. It has `BlurJob`'s interface, and
it uses no thread and no pipe: the input and the results are .npy files in a
temporary folder, the child writes its progress to a small JSON file there
(atomically), and the parent reads both when it polls (from a modal timer).
`cancel()` kills the child; nothing it wrote is used. Nothing here imports bpy.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CubefiltError
from .job import Stage
from .request import BlurOptions

__all__ = ["ProcessBlurJob", "WorkerError", "python_interpreter", "main"]


class WorkerError(CubefiltError):
    """A `CubefiltError` the child process raised (bad input, not enough memory), with its message."""


def _probe(executable: str) -> bool:
    """Whether `executable` is a Python of this one's major.minor that imports NumPy."""
    want = f"{sys.version_info[0]}.{sys.version_info[1]}"
    try:
        out = subprocess.run([executable, "-c", "import sys, numpy; print('%d.%d' % sys.version_info[:2])"],
                             capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return False
    return out.returncode == 0 and out.stdout.strip() == want


@functools.lru_cache(maxsize=1)
def python_interpreter() -> str | None:
    """The Python to run the child with, or None if none works here (then blur in-process).

    Blender's ``sys.executable`` is not always its own interpreter (Debian's
    Blender reports the first python3.x on PATH), so the interpreter under
    ``sys.prefix`` is tried first (Blender's bundled Python, Debian's
    /usr/bin/python3.x, a virtual environment's), then ``sys.executable``;
    the first of the same version that imports NumPy wins. Probed once.
    """
    version = f"{sys.version_info[0]}.{sys.version_info[1]}"
    prefix = Path(sys.prefix)
    candidates = [prefix / "bin" / f"python{version}", prefix / "bin" / "python3", prefix / "python.exe",
                  prefix / "bin" / "python.exe", prefix / "Scripts" / "python.exe", Path(sys.executable)]
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK) and _probe(str(path)):
            return str(path)
    return None


def _package_root() -> str:
    """The sys.path entry this cubefilt_core is imported from (a folder, or a wheel: both importable).

    This file is ``<entry>/cubefilt_core/service/worker.py``. The child is started with it on PYTHONPATH, so
    it finds this core wherever Blender was started and however the core is installed (the extension's
    wheel, a legacy add-on's bundled wheel, a folder on sys.path)."""
    return str(Path(__file__).resolve().parents[2])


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


class ProcessBlurJob:
    """Run `Stage`s in a child Python; poll for results; cancel. The interface of `cubefilt_core.service.job.BlurJob`.

    Parameters
    ----------
    pixels : (H, W, C) ndarray of float
        The full-resolution equirect (written once to the job's folder).
    stages : sequence of Stage
    python : str, optional
        The interpreter (default `python_interpreter()`).

    Attributes
    ----------
    fraction : float
        Overall progress in [0, 1], as of the last poll.
    stage : str
        The stage running, as of the last poll ("done" at the end).
    error : BaseException or None
        The child's error: a `WorkerError` with its message where the child
        raised a `CubefiltError`, else a `RuntimeError` naming its type (a bug).
    """

    def __init__(self, pixels: np.ndarray, stages: list[Stage], python: str | None = None) -> None:
        if not stages:
            raise ValueError("a ProcessBlurJob needs at least one stage; got none.")
        self._python = python or python_interpreter()
        if self._python is None:
            raise RuntimeError("no Python interpreter with NumPy found to run the blur in.")
        self._folder = Path(tempfile.mkdtemp(prefix="cubefilt-job-"))
        np.save(self._folder / "input.npy", np.ascontiguousarray(pixels))
        _write_json(self._folder / "request.json",
                    {"stages": [[s.name, s.width, s.options._asdict(), s.exr_path] for s in stages]})
        self._names = [s.name for s in stages]
        self._exr_paths = {s.name: s.exr_path for s in stages}
        self._taken: set[str] = set()
        self._proc: subprocess.Popen | None = None
        self._cancelled = False
        self.fraction = 0.0
        self.stage = ""
        self.error: BaseException | None = None

    def start(self) -> "ProcessBlurJob":
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([_package_root()] + [p for p in [env.get("PYTHONPATH")] if p])
        env.pop("PYTHONHOME", None)
        with open(self._folder / "stderr.txt", "wb") as stderr:  # the child keeps its own copy of the handle
            self._proc = subprocess.Popen([self._python, "-m", "cubefilt_core.service.worker", str(self._folder)],
                                          env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=stderr)
        return self

    def cancel(self) -> None:
        """Kill the child; its results are never read, and its folder is removed."""
        self._cancelled = True
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        shutil.rmtree(self._folder, ignore_errors=True)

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

        if self._cancelled:
            return []
        status = _read_json(self._folder / "status.json")
        if status:
            self.fraction, self.stage = float(status["fraction"]), str(status["stage"])
        ready = []
        for name in self._names:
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
                tail = (self._folder / "stderr.txt").read_text(errors="replace")[-2000:]
                self.error = RuntimeError(f"the blur process stopped (exit code {self._proc.returncode}): {tail}")
        if self.finished and len(self._taken) == len(self._names):
            self.stage, self.fraction = "done", 1.0
            shutil.rmtree(self._folder, ignore_errors=True)
        return ready


def main(argv: list[str] | None = None) -> int:
    """The child: run the stages of DIR/request.json on DIR/input.npy; results, progress and errors into DIR."""
    folder = Path((argv if argv is not None else sys.argv[1:])[0])
    request = _read_json(folder / "request.json")
    pixels = np.load(folder / "input.npy", mmap_mode="r")
    stages = [Stage(name, width, BlurOptions.from_json(options), exr_path)
              for name, width, options, exr_path in request["stages"]]
    last = [0.0]

    def progress_of(index: int):
        def progress(fraction: float) -> None:
            now = time.monotonic()
            if now - last[0] >= 0.05 or fraction >= 1.0:
                last[0] = now
                _write_json(folder / "status.json", {"stage": stages[index].name,
                                                     "fraction": (index + fraction) / len(stages)})
        return progress

    try:
        for index, stage in enumerate(stages):
            out, info = stage.run(pixels, progress_of(index))
            stage.finish(out)
            if stage.exr_path is None:  # else the file holds the result: no second copy to hand over
                np.save(folder / f"{stage.name}.npy.tmp.npy", out)
                os.replace(folder / f"{stage.name}.npy.tmp.npy", folder / f"{stage.name}.npy")
            _write_json(folder / f"{stage.name}.json", info.to_dict())
    except Exception as exc:  # handed to the parent, which reports it
        _write_json(folder / "error.json", {"type": type(exc).__name__, "message": str(exc),
                                            "expected": isinstance(exc, CubefiltError)})
        return 1
    _write_json(folder / "status.json", {"stage": "done", "fraction": 1.0})
    return 0


if __name__ == "__main__":
    sys.exit(main())
