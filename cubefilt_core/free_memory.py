"""How much memory a new job can use now, and refusing one that needs more, before it starts.

`available_bytes` reads the system (MemAvailable, the cgroup's limit) or the
environment variable `MEMORY_LIMIT_ENV`; `check_memory` compares an estimate
with it and raises `InsufficientMemoryError` saying what to do instead. The
estimates themselves are `cubefilt_core.memory`'s (a blur's) and
`cubefilt_core.imageio`'s (a file's pixels).
"""

from __future__ import annotations

import os

from .errors import InsufficientMemoryError, InvalidCubeError

__all__ = ["MEMORY_LIMIT_ENV", "available_bytes", "check_memory", "format_bytes"]

#: Environment variable overriding `available_bytes`: a size ("8G", "512M",
#: "1000000") to pretend that much is available, or "off" to switch the check off.
MEMORY_LIMIT_ENV = "CUBEFILT_MEMORY_LIMIT"

def format_bytes(count: float) -> str:
    """A byte count for people: '1.5 GB', '320 MB' (powers of 1000)."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if count >= scale:
            return f"{count / scale:.3g} {unit}"
    return f"{int(count)} B"


def _parse_size(text: str) -> int | None:
    """Bytes from "8G", "512M", "64k", "1000000"; None for "off"/"0"/"none"."""
    text = text.strip().lower()
    if text in ("off", "none", "0", ""):
        return None
    scale = {"k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}
    factor = 1
    if text[-1:] in scale:
        factor, text = scale[text[-1]], text[:-1]
    elif text.endswith("b"):
        text = text[:-1]
    try:
        value = float(text)
    except ValueError:
        raise InvalidCubeError(
            f"{MEMORY_LIMIT_ENV} must be a size such as 8G, 512M or 1000000, or 'off'; got {text!r}."
        ) from None
    return int(value * factor)


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_available() -> int | None:
    """memory.max - memory.current of this process's cgroup (v2), if limited."""
    try:
        with open("/proc/self/cgroup", encoding="ascii") as handle:
            path = next((line.strip().split("::", 1)[1] for line in handle if line.startswith("0::")), None)
        if path is None:
            return None
        folder = os.path.join("/sys/fs/cgroup", path.lstrip("/"))
        with open(os.path.join(folder, "memory.max"), encoding="ascii") as handle:
            limit = handle.read().strip()
        if limit == "max":
            return None
        with open(os.path.join(folder, "memory.current"), encoding="ascii") as handle:
            current = int(handle.read().strip())
        return max(0, int(limit) - current)
    except (OSError, ValueError, StopIteration):
        return None


def available_bytes() -> int | None:
    """Memory a new job can use now, in bytes, or None if unknown (no check then).

    The smallest of: ``MemAvailable`` of /proc/meminfo, the room left under
    this process's cgroup (v2) memory limit, and (where neither exists)
    ``os.sysconf`` available pages. The environment variable
    `MEMORY_LIMIT_ENV` overrides it: a size ("8G", "512M") is used instead,
    "off" disables the check (returns None).
    """
    override = os.environ.get(MEMORY_LIMIT_ENV)
    if override is not None:
        return _parse_size(override)
    known = [v for v in (_meminfo_available(), _cgroup_available()) if v is not None]
    if not known:
        try:
            known.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            return None
    return min(known)


def check_memory(needed: int, what: str, suggestion: str) -> None:
    """Raise `InsufficientMemoryError` if `needed` bytes exceed `available_bytes`.

    Parameters
    ----------
    needed : int
        Estimated peak in bytes.
    what : str
        The job, for the message ("blur_equirect of a 32768x16384 image with 'exact'").
    suggestion : str
        What to do instead, for the message.
    """
    available = available_bytes()
    if available is None or needed <= available:
        return
    raise InsufficientMemoryError(
        f"{what} needs about {format_bytes(needed)} of memory (estimated), but only "
        f"{format_bytes(available)} {'is' if available else 'are'} available; {suggestion} "
        f"(set {MEMORY_LIMIT_ENV}=off to skip this check)."
    )
