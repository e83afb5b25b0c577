"""Starting a child Python for the blur: which interpreter, with which environment, at which priority; and
removing a folder without waiting for it. Nothing here imports bpy."""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["NICENESS", "child_env", "lower_priority", "package_root", "python_interpreter", "remove_folder",
           "start_options"]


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


def package_root() -> str:
    """The sys.path entry this cubefilt_core is imported from (a folder, or a wheel: both importable).

    This file is ``<entry>/cubefilt_core/service/child_process.py``. The child is started with it on PYTHONPATH, so
    it finds this core wherever Blender was started and however the core is installed (the extension's
    wheel, a legacy add-on's bundled wheel, a folder on sys.path)."""
    return str(Path(__file__).resolve().parents[2])


#: The child's niceness (POSIX; below-normal priority on Windows): the application's own thread is served first,
#: and the child has every core it leaves idle. (At equal priority, Blender under software OpenGL went 1.3–1.6 s
#: without running a timer whenever it redrew while the child computed an 8K sky on both cores.)
NICENESS = 10


def lower_priority() -> None:
    """The child runs at `NICENESS` (POSIX; on Windows its priority class is set when it is started)."""
    if hasattr(os, "nice"):
        try:
            os.nice(NICENESS)
        except OSError:
            pass


def start_options(priority: bool = True) -> dict[str, Any]:
    """Popen's options on Windows: no console window, and (`priority`) below the application's priority (POSIX:
    `lower_priority`, in the child)."""
    flags = getattr(subprocess, "CREATE_NO_WINDOW", 0) | (
        getattr(subprocess, "BELOW_NORMAL_PRIORITY_CLASS", 0) if priority else 0)
    return {"creationflags": flags} if flags else {}


def remove_folder(path: str | os.PathLike) -> None:
    """Remove a folder and everything in it, in a child process where one can be started: the caller waits for
    nothing (removing the files of an 8192 × 4096 blur took Blender's main thread 0.7 s)."""
    python = python_interpreter()
    if python is not None:
        try:
            subprocess.Popen([python, "-c", "import shutil, sys; shutil.rmtree(sys.argv[1], ignore_errors=True)",
                              os.fspath(path)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, **start_options(priority=False))
            return
        except OSError:
            pass
    shutil.rmtree(path, ignore_errors=True)


def child_env() -> dict[str, str]:
    """The child's environment: this core first on its path, no PYTHONHOME (Blender's would break another Python)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([package_root()] + [p for p in [env.get("PYTHONPATH")] if p])
    env.pop("PYTHONHOME", None)
    return env
