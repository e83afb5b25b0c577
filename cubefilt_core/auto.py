"""``method="auto"``: the planner's plan computed, checked against the exact blur, refined while it misses.

Reading guide
-------------
The planner (`cubefilt_core.planner`) picks the smallest working size whose
blur can still meet the tolerance. `blur_cube_auto` and `blur_equirect_auto`
compute that plan with the exact filter at the working size and enlarge the
result, then **check it**: against the full-resolution exact filter on
`CHECK_TEXELS` random texels (a cube), or against the exact continuous cap
mean of the source at `EQUIRECT_CHECK_PIXELS` pixels drawn where its error
lives (an equirect: `equirect_check_sample`). When the measured error exceeds
the tolerance the plan is refined (`planner.refine`: the working size
doubled) and computed again, as long as the refinement fits in memory (the
caller's `fits`, from `cubefilt_core.memory`); the notes say why it refined
or stopped short. `cube_peak_bytes` and `equirect_peak_bytes` are the
pipelines' memory models, beside the code they model.

The equirect self-check's sample: auto's error on an equirect lives where
the blurred image changes fast at the working resolution, along the rim of
each bright source's bokeh disk (a uniform disk kernel has a sharp edge),
which bilinear enlargement softens over a working pixel. That rim is a thin
band, a few thousandths of the sphere, so uniformly random pixels mostly
miss it and a sun's error goes unseen. The check therefore draws its pixels
from a mixture: half uniformly over the pixels, half in proportion to the
working result's local variation (times the pixel's solid angle), and
weights each by its solid angle over its probability (a Horvitz-Thompson
estimate of the solid-angle-weighted relative L1, `metrics.relative_l1`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from . import _resampling
from .filters import equirect_exact_filter, equirect_exact_values, exact_peak_bytes, profile_filter
from .filters import equirect_peak_bytes as equirect_filter_peak_bytes
from .geometry import equirect_solid_angles, face_directions, texel_solid_angles
from .metrics import relative_l1, sample_texels
from .planner import Plan, refine
from .profiles import Profile
from .progress import ProgressCallback, report, scaled
from .region import equirect_region_mask, upsampling_support_mask

__all__ = [
    "CHECK_TEXELS",
    "EQUIRECT_CHECK_PIXELS",
    "AutoResult",
    "CheckSample",
    "blur_cube_auto",
    "blur_equirect_auto",
    "cube_peak_bytes",
    "equirect_check_sample",
    "equirect_peak_bytes",
]

#: Texels the cube ``auto`` self-check evaluates with the full-resolution exact filter.
CHECK_TEXELS = 300

#: Pixels the equirect ``auto`` self-check evaluates against the source.
EQUIRECT_CHECK_PIXELS = 400

#: Whether a refinement to a plan fits in memory: (fits, the note saying why not).
Fits = Callable[[Plan], tuple[bool, str]]


class AutoResult(NamedTuple):
    """What auto computed: the result, the plan it ended with, its measured error, texels checked, notes."""

    out: np.ndarray
    plan: Plan
    measured: float
    checked: int
    notes: tuple[str, ...]


def _refined(plan: Plan, measured: float, fits: Fits, notes: list[str]) -> Plan | None:
    """The plan auto tries next, or None to stop: the check passed, nothing is finer, or it would not fit.

    NaN (from a non-finite input) never passes the check. The reason to refine
    or to stop short is appended to `notes`.
    """
    finer = refine(plan)
    if measured <= plan.tolerance or finer is None:
        return None
    ok, why = fits(finer)
    if not ok:
        notes.append(why)
        return None
    notes.append(f"the self-check measured {measured:.3g} at {plan.size_text(plan.work_size)} "
                 f"(tolerance {plan.tolerance:g}); refining.")
    return finer


def _missed(plan: Plan, measured: float, checked: str) -> str:
    """The note of a tolerance missed even by the last plan."""
    return (f"measured error {measured:.3g} exceeds the tolerance {plan.tolerance:g} even at "
            f"{plan.size_text(plan.work_size)}{checked}.")


def blur_cube_auto(faces: np.ndarray, alpha: float, plan: Plan, where: np.ndarray | None,
                   progress: ProgressCallback | None, threads: int | None, profile: Profile, fits: Fits) -> AutoResult:
    """Compute `plan` on the float64 cube `faces` (6, N, N, C); check against exact at N on a sample; refine."""

    def exact(cube: np.ndarray, **kw: object) -> np.ndarray:
        return profile_filter(cube, alpha, profile, threads=threads, **kw)

    n = faces.shape[1]
    notes: list[str] = []
    check = sample_texels(n, CHECK_TEXELS, where=where)
    reference = exact(faces, where=check)[check]
    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n))[check]
    done = 0.0
    while True:
        share = 1.0 - done
        sub = scaled(progress, done, done + 0.9 * share if plan.downsampled else 1.0)
        if plan.downsampled:
            work = _resampling.resize_cube(faces, plan.work_size)
            work_where = None if where is None else upsampling_support_mask(where, plan.work_size)
            coarse = exact(work, where=work_where, progress=sub)
            if where is None:
                out = _resampling.resize_cube(coarse, n)
            else:
                out = faces.copy()
                out[where] = _resampling.sample_cube(coarse, face_directions(n)[where])
        else:
            out = exact(faces, where=where, progress=sub)
        measured = relative_l1(out[check], reference, omega)
        finer = _refined(plan, measured, fits, notes)
        if finer is None:
            break
        plan = finer
        done += 0.9 * share
    checked = int(check.sum())
    if not measured <= plan.tolerance:
        notes.append(_missed(plan, measured, f" (the check compares with exact at N = {n} on {checked} texels)"))
    return AutoResult(out, plan, measured, checked, tuple(notes))


def _work_region_mask(region: tuple, width: int, height: int) -> np.ndarray:
    """Pixels of a `width` x `height` working equirect that enlarging it reads for the region.

    The region's cones widened by three working pixels of latitude: a
    bilinear sample reads the four pixel centres around it, all within
    1.5 pixels' height (and nearer in longitude) of it.
    """
    widen = math.degrees(3.0 * math.pi / height)
    return equirect_region_mask(tuple((axis, min(180.0, half + widen)) for axis, half in region), width, height)


def blur_equirect_auto(img: np.ndarray, alpha: float, plan: Plan, region: tuple | None, inside: np.ndarray | None,
                       progress: ProgressCallback | None, threads: int | None, profile: Profile,
                       fits: Fits) -> AutoResult:
    """Compute `plan` (not "copy") on the equirect `img` (H, W, C): blur it halved, enlarge, check against the
    source, refine. `inside`: the region's (H, W) pixel mask. The image is halved once per call: every
    working size reads the same halvings."""
    height, width = img.shape[:2]
    report(progress, 0.0)
    halved = {width: img}  # the image halved, by width: exact 2 x 2 solid-angle means
    notes: list[str] = []
    done = 0.0
    checked = 0
    while True:
        report(progress, done)
        w = width
        while w > plan.work_size:
            if w // 2 not in halved:
                halved[w // 2] = _resampling.downsample_equirect(halved[w])
            w //= 2
        work = halved[plan.work_size]
        share = 0.85 * (1.0 - done)
        sub = scaled(progress, done, done + share)
        if plan.work_size == width:
            # the exact filter of the source itself: nothing to check against
            out = equirect_exact_filter(img, alpha, profile=profile, threads=threads, where=inside, progress=sub)
            measured = 0.0
            break
        h = work.shape[0]
        work_where = None if region is None else _work_region_mask(region, plan.work_size, h)
        coarse = equirect_exact_filter(work, alpha, profile=profile, threads=threads, where=work_where, progress=sub)
        sample = equirect_check_sample(coarse, width, height, EQUIRECT_CHECK_PIXELS, inside)
        reference = equirect_exact_values(img, alpha, sample.rows, sample.cols, profile=profile)
        out = _resampling.upsample_equirect(coarse, width, height, threads=threads)
        if inside is not None:  # the source beyond the region, bit for bit: the region's pixels into its copy
            kept = img.copy()
            kept[inside] = out[inside]
            out = kept
        measured = relative_l1(out[sample.rows, sample.cols], reference, sample.weights)
        checked = int(sample.rows.size)
        finer = _refined(plan, measured, fits, notes)
        if finer is None:
            break
        plan = finer
        done += share
    if not measured <= plan.tolerance:
        notes.append(_missed(plan, measured, ""))
    report(progress, 1.0)
    return AutoResult(out, plan, measured, checked, tuple(notes))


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


def cube_peak_bytes(n: int, channels: int, threads: int, work: int) -> float:
    """Peak bytes of `blur_cube_auto` on a float64 cube of face size n at working size `work`.

    The self-check (full-size tables, few texels), or exact at `work` with
    the resampling both ways.
    """
    texels = 6 * n * n
    check = exact_peak_bytes(n, channels, threads, min(texels, CHECK_TEXELS))
    if work == n:
        return max(check, exact_peak_bytes(n, channels, threads, texels))
    small = 6.0 * work * work * channels * 8
    return max(check, 2 * small + exact_peak_bytes(work, channels, threads, 6 * work * work)
               + 3 * 8.0 * channels * texels)


def equirect_peak_bytes(height: int, width: int, channels: int, itemsize: int, work: int, alpha: float,
                        threads: int) -> float:
    """Peak bytes of `blur_equirect_auto` with working width `work`.

    The larger of: the halvings (all kept, `equirect_halvings_bytes`), the
    exact engine on the working image, and the enlargement (the filtered
    working image, the output and the region's mask), each with what is
    alive beside it.
    """
    if work >= width:
        return equirect_filter_peak_bytes(height, width, channels, alpha, itemsize, threads)
    image = float(height) * width * channels * itemsize
    levels, largest_temporary = _resampling.equirect_halvings_bytes(width, work, channels, itemsize)
    filt = levels + equirect_filter_peak_bytes(work // 2, work, channels, alpha, itemsize, threads)
    coarse = float(work // 2) * work * channels * itemsize  # the filtered working image
    enlarge = levels + coarse + image + float(height) * width
    return max(levels + largest_temporary, filt, enlarge)
