"""The spare child: a Python started before the click, NumPy and the blur imported, blocked on its stdin until a
job hands it its folder (`worker.ProcessBlurJob`), so the click does not wait 0.25–0.5 s for Python to start.
Nothing here imports bpy."""

from __future__ import annotations

import atexit
import os
import subprocess
import tempfile
from pathlib import Path

from .child_process import child_env, python_interpreter, start_options

__all__ = ["GO", "restart", "stop_spare", "take", "warm_up"]


#: The spare child `warm_up` started: waiting on its stdin for a job's folder (None: none started, or taken), and
#: the environment it was started with (a job takes it only with the same: the same core on its path).
_spare: subprocess.Popen | None = None
_spare_env: dict[str, str] | None = None
#: What a job's `start()` writes to the spare it handed its folder to: run it.
GO = b"go"
#: Whether a spare is wanted: set by `warm_up`, cleared by `stop_spare`; a job's end starts the next one only then.
_wanted = False


def warm_up(python: str | None = None) -> bool:
    """Start a spare child unless one waits already: Python started, NumPy and the blur imported, at `NICENESS`,
    blocked on its stdin until a job hands it its folder (`take`: at the job's `start()`, or as its raw input
    begins to be filled, then `go` at its start). False where no Python can run it.

    The next job starts in it at once, and each job's end starts the next spare, until `stop_spare`. It costs
    an idle process (about 40 MB); it exits when its stdin closes, so it does not outlive the application (a
    process forked from the application without exec would keep the pipe open). The first call finds the
    Python (`python_interpreter`: a probe of 0.1-0.2 s, once).
    """
    global _spare, _spare_env, _wanted
    _wanted = True
    python = python or python_interpreter()
    if python is None:
        return False
    if _spare_fits(python):
        return True
    stop_spare()
    _wanted, env = True, child_env()
    try:
        _spare = subprocess.Popen([python, "-m", "cubefilt_core.service.worker", "--wait"], env=env,
                                  stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  cwd=tempfile.gettempdir(),  # long-lived: it holds no folder of the caller's
                                  **start_options())
    except OSError:
        _spare = None
        return False
    _spare_env = env
    return True


def _spare_fits(python: str) -> bool:
    """Whether the spare child waits, started with `python` and the environment a child would be started with now."""
    return (_spare is not None and _spare.args[0] == python and _spare_env == child_env()
            and _spare.poll() is None)


def take(python: str, folder: Path, start: bool = True) -> subprocess.Popen | None:
    """The spare child of `python`, handed `folder` (then it is the job's), or None where none waits. With `start`
    false it may make ready (`worker._wait_for_job`) but runs nothing before `go`."""
    global _spare
    fits = _spare_fits(python)
    spare, _spare = _spare, None
    if not fits:
        if spare is not None:
            end(spare)
        return None
    try:
        spare.stdin.write(os.fsencode(folder) + b"\n")
        spare.stdin.flush()
    except OSError:  # it died in between
        end(spare)
        return None
    return go(spare) if start else spare


def go(spare: subprocess.Popen) -> subprocess.Popen:
    """Tell a spare handed its folder to run the job (a spare that died meanwhile reports as a failed child)."""
    try:
        spare.stdin.write(GO + b"\n")
        spare.stdin.close()
    except OSError:
        pass
    return spare


def end(proc: subprocess.Popen) -> None:
    """Stop a spare child that runs no job (none handed, or its job's folder handed but not started): killed
    (its results would never be read; waiting for it to exit could hold the caller while it still imports)."""
    try:
        if proc.stdin is not None and not proc.stdin.closed:
            proc.stdin.close()
    except OSError:
        pass
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def restart(python: str) -> None:
    """A job is over: start the next spare, where spares are wanted (`warm_up`, not yet `stop_spare`)."""
    if _wanted:
        warm_up(python)


def stop_spare() -> None:
    """End the spare child, if any, and start no more at jobs' ends (the add-on's unregister; at exit)."""
    global _spare, _wanted
    _wanted = False
    spare, _spare = _spare, None
    if spare is not None:
        end(spare)


atexit.register(stop_spare)
