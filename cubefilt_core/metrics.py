"""Error measures: solid-angle weighted relative L1 (`cubefilt_core.geometry`), texel sampling.

The error of a blur is ``sum dOmega |B - B_ref| / sum dOmega |B_ref|`` over
texels and channels, each texel weighted by its solid angle; B_ref is the
continuous cap integral (or the best available approximation of it).
"""

from __future__ import annotations

import numpy as np

__all__ = ["relative_l1", "sample_texels"]


def relative_l1(result: np.ndarray, reference: np.ndarray, solid_angles: np.ndarray) -> float:
    """Solid-angle weighted relative L1 error of `result` against `reference`.

    Parameters
    ----------
    result, reference : (..., C) ndarray of float
        Same shape: texels along the leading axes, channels last.
    solid_angles : (...) ndarray of float
        Solid angle of each texel (the leading shape of `result`).

    Returns
    -------
    float
        ``sum w |result - reference| / sum w |reference|`` (0 when both are 0).
    """
    w = np.asarray(solid_angles, dtype=np.float64)[..., None]
    diff = np.abs(np.asarray(result, np.float64) - np.asarray(reference, np.float64))
    num = float((w * diff).sum())
    den = float((w * np.abs(np.asarray(reference, np.float64))).sum())
    if den == 0.0:
        return 0.0 if num == 0.0 else float("inf")
    return num / den


def sample_texels(n: int, count: int, *, where: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """A reproducible random sample of texels of a face-size-n cube.

    Texels are drawn uniformly without replacement (from `where` if given);
    weight them by their solid angle in `relative_l1`.

    Returns
    -------
    (6, n, n) ndarray of bool with min(count, candidates) texels set.
    """
    candidates = np.arange(6 * n * n) if where is None else np.flatnonzero(where.reshape(-1))
    mask = np.zeros(6 * n * n, dtype=bool)
    if candidates.size:
        take = min(count, candidates.size)
        mask[np.random.default_rng(seed).choice(candidates, size=take, replace=False)] = True
    return mask.reshape(6, n, n)
