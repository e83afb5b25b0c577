"""Progress reporting and cooperative cancellation for long computations.

A progress callback is any callable ``progress(fraction: float) -> bool | None``
with ``fraction`` in [0, 1]. Returning ``False`` asks the computation to stop:
it then raises `cubefilt_core.Cancelled` at the next checkpoint, having
modified nothing. Any other return value (``None``, ``True``) continues.
"""

from __future__ import annotations

from typing import Callable, Optional

from .errors import Cancelled

ProgressCallback = Callable[[float], Optional[bool]]

__all__ = ["ProgressCallback", "report", "scaled"]


def report(progress: ProgressCallback | None, fraction: float) -> None:
    """Tell `progress` the fraction done; raise `Cancelled` if it returns False."""
    if progress is None:
        return
    if progress(min(max(float(fraction), 0.0), 1.0)) is False:
        raise Cancelled("cancelled by the progress callback")


def scaled(progress: ProgressCallback | None, start: float, stop: float) -> ProgressCallback | None:
    """A callback mapping [0, 1] of a sub-step onto [start, stop] of `progress`.

    Use it to give each stage of a pipeline its share of the overall bar.
    """
    if progress is None:
        return None

    def sub(fraction: float) -> bool | None:
        return progress(start + (stop - start) * fraction)

    return sub
