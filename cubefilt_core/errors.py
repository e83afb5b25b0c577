"""Exception types of cubefilt_core.

Every error the core raises on purpose is a `CubefiltError`, so callers (the
CLI, the Blender add-on) can catch one type and report it once.
"""

from __future__ import annotations

__all__ = ["CubefiltError", "InvalidCubeError", "ImageIOError", "InsufficientMemoryError", "Cancelled"]


class CubefiltError(Exception):
    """Base class of all errors raised deliberately by cubefilt_core."""


class InvalidCubeError(CubefiltError, ValueError):
    """An argument has the right type but a value that is not allowed."""


class ImageIOError(CubefiltError, OSError):
    """An image file could not be read or written."""


class InsufficientMemoryError(CubefiltError, MemoryError):
    """A job would need more memory than is available; refused before it starts.

    Raised by `cubefilt_core.free_memory.check_memory` with the estimate, the
    memory available and what to do instead.
    """


class Cancelled(CubefiltError):
    """The progress callback asked a long computation to stop.

    Nothing has been modified when this is raised: inputs are never written to.
    """
