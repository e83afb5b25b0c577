"""The self-check of ``method="auto"``: how many texels it compares, and for an equirect where to look.

On a cube, auto compares `CHECK_TEXELS` uniformly drawn texels with the
full-resolution exact filter. On an equirect, auto blurs the image halved k
times and enlarges the result; its error lives
where the blurred image changes fast at the working resolution: along the rim
of each bright source's bokeh disk (a uniform disk kernel has a sharp edge),
which bilinear enlargement softens over a working pixel. That rim is a thin
band, a few thousandths of the sphere, so uniformly random pixels mostly miss
it and a sun's error goes unseen. The check therefore draws its pixels from a
mixture: half uniformly over the pixels, half in proportion to the working
result's local variation (times the pixel's solid angle), and weights each by
its solid angle over its probability (a Horvitz-Thompson estimate of the
solid-angle-weighted relative L1). The reference values at those pixels are
the exact continuous cap mean of the full-resolution source
(`cubefilt_core.filters.equirect_exact_values`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .geometry import equirect_solid_angles

__all__ = ["CHECK_TEXELS", "EQUIRECT_CHECK_PIXELS", "CheckSample", "equirect_check_sample", "weighted_relative_l1"]

#: Texels the cube ``auto`` self-check evaluates with the full-resolution exact filter.
CHECK_TEXELS = 300

#: Pixels the equirect ``auto`` self-check evaluates against the source.
EQUIRECT_CHECK_PIXELS = 400


class CheckSample(NamedTuple):
    """Pixels of a full-resolution equirect the self-check compares, with their estimator weights.

    Attributes
    ----------
    rows, cols : (M,) ndarray of int64
        Pixels, sorted by row (repeats possible: drawn with replacement).
    weights : (M,) ndarray of float64
        Each pixel's solid angle divided by its probability of being drawn.
    """

    rows: np.ndarray
    cols: np.ndarray
    weights: np.ndarray


def _variation(coarse: np.ndarray) -> np.ndarray:
    """(h, w) float64: the largest change to any of the 8 neighbours, summed over channels (longitude wraps)."""
    x = coarse.astype(np.float64)
    padded = np.concatenate([x[:, -1:], x, x[:, :1]], axis=1)
    padded = np.concatenate([padded[:1], padded, padded[-1:]], axis=0)  # rows beyond the poles: clamped
    h, w = x.shape[:2]
    most = np.zeros((h, w))
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            if dy != 1 or dx != 1:
                np.maximum(most, np.abs(padded[dy : dy + h, dx : dx + w] - x).sum(axis=2), out=most)
    return most


def equirect_check_sample(coarse: np.ndarray, width: int, height: int, count: int,
                          inside: np.ndarray | None = None, seed: int = 0) -> CheckSample:
    """Draw the self-check's pixels of a `width` x `height` result enlarged from the working `coarse`.

    Parameters
    ----------
    coarse : (h, w, C) ndarray
        The blurred working image (h divides `height`).
    width, height : int
        The full resolution.
    count : int
        Pixels to draw (with replacement).
    inside : (height, width) ndarray of bool, optional
        Only these pixels (a region); others are never drawn.
    seed : int
        Of the random generator (fixed: the same request draws the same pixels).

    Returns
    -------
    CheckSample
        Empty when `inside` holds no pixel.
    """
    h, w = coarse.shape[:2]
    factor = height // h
    omega = np.repeat(equirect_solid_angles(w, h), w).reshape(h, w)  # a coarse pixel's solid angle
    if inside is None:
        allowed = np.full((h, w), factor * factor, dtype=np.int64)
    else:
        allowed = inside.reshape(h, factor, w, factor).sum(axis=(1, 3))
    risk = _variation(coarse) * omega * (allowed > 0)
    fine = allowed.sum()
    if fine == 0 or count == 0:
        empty = np.zeros(0, dtype=np.int64)
        return CheckSample(empty, empty, np.zeros(0))
    # a coarse pixel is drawn with probability q, then one of its allowed fine pixels uniformly
    q = 0.5 * allowed / fine + (0.5 * risk / risk.sum() if risk.sum() > 0 else 0.5 * allowed / fine)
    rng = np.random.default_rng(seed)
    cells = rng.choice(q.size, size=count, p=q.reshape(-1) / q.sum())
    cy, cx = np.divmod(cells, w)
    rows, cols = np.empty(count, dtype=np.int64), np.empty(count, dtype=np.int64)
    for n, (y, x) in enumerate(zip(cy.tolist(), cx.tolist())):
        if inside is None:
            k = int(rng.integers(factor * factor))
        else:
            k = int(rng.choice(np.flatnonzero(inside[y * factor : (y + 1) * factor, x * factor : (x + 1) * factor])))
        rows[n], cols[n] = y * factor + k // factor, x * factor + k % factor
    probability = q.reshape(-1)[cells] / q.sum() / allowed.reshape(-1)[cells]
    weights = equirect_solid_angles(width, height)[rows] / probability
    order = np.argsort(rows, kind="stable")
    return CheckSample(rows[order], cols[order], weights[order])


def weighted_relative_l1(values: np.ndarray, reference: np.ndarray, weights: np.ndarray) -> float:
    """``sum w |values - reference| / sum w |reference|`` over the sample (0 for an empty one).

    With `CheckSample` weights, an estimate of the solid-angle weighted
    relative L1 of the whole (region of the) image (the error measure of `cubefilt_core.geometry`).
    """
    if weights.size == 0:
        return 0.0
    w = weights[:, None]
    num = float((w * np.abs(np.asarray(values, np.float64) - reference)).sum())
    den = float((w * np.abs(reference)).sum())
    return num / den if den > 0 else (0.0 if num == 0 else float("inf"))
