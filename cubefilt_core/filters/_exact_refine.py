"""Adaptive refinement: redo the lines where the first pass's midpoint rule is poor.

After the first pass (`_exact_scan`) the texels' values are known, and each
candidate line has a bound on its midpoint rule's error from the jumps of W
over the columns an interval end sweeps within the line. Lines whose bound
exceeds ``chord_tol`` of the texel's value are redone, and the difference to
the first pass is added to the texel:

- steep whole lines (`RowRedo`) with the chord rule, `chord_corrections`: the
  line is cut into `_CHORDS` slices across, and in each the mean of F along a
  straight end is ``(G(b) - G(a)) / (b - a)`` (G the second-order prefix sum,
  exact however many columns the end crosses) plus a parabola correction;
- partial lines (`EndRedo`) with a fine substituted midpoint rule (a sample
  every `_END_FINE` column of sweep), `fine_end_corrections`.

For natural HDRIs this touches few lines (0.1 per texel at N = 512 on
sunrise.exr) but fixes the bright, small texels (suns) that the cap's edge
cuts where it is nearly parallel to the lines: there plain point sampling in
v is as bad as texel-centre inclusion.
"""

from __future__ import annotations

import numpy as np

from ._exact_geometry import CapAngle, IntervalShape, line_interval
from ._exact_quadrature import LineSampling, QuadratureRules, segment_nodes
from ._exact_scan import EndRedo, RowRedo
from ._exact_tables import PrefixTables, add_line_sums, chord_terms

__all__ = ["apply_refinements", "rows_over_limit", "chord_corrections", "chord_sums", "fine_end_corrections"]

#: Slices per line in the chord rule ...
_CHORDS = 2
#: ... and the least move of an interval end (texels) integrated by G's
#: difference quotient.
_CHORD_MIN = 1.0 / 64.0

#: Partial lines redone with the fine rule get samples every this many
#: columns the boundary moves, at most `_END_MAX`.
_END_FINE = 1.0 / 16.0
_END_MAX = 256


def apply_refinements(redos: list[RowRedo | EndRedo], sums: np.ndarray, *, angle: CapAngle,
                      sampling: LineSampling, channels: int, nonnegative: bool) -> None:
    """Redo the candidate lines whose error bound exceeds ``sampling.chord_tol``
    of their texel's value.

    The corrections are added to `sums` ((C + 1, K): C channels, then the
    solid angle; in place) in the order of `redos`, then `sums` is clamped at
    0 for non-negative input.
    """
    count = sums.shape[1]
    chord_tol = sampling.chord_tol
    total = sums[:channels].sum(axis=0)
    for redo in redos:
        if isinstance(redo, EndRedo):
            lines = np.flatnonzero(redo.error_bound > chord_tol * np.abs(total[redo.texel]))
            if lines.size == 0:
                continue
            rows = fine_end_corrections(redo, lines, angle=angle, rules=sampling.rules)
        else:
            lines = rows_over_limit(redo, chord_tol * np.abs(total[redo.texel]))
            if lines.size == 0:
                continue
            rows = chord_corrections(redo.take(lines), angle=angle)
        texel = redo.texel[lines]
        for c in range(redo.tables.planes):
            sums[c] += np.bincount(texel, weights=rows[c], minlength=count)
    if nonnegative:
        np.maximum(sums, 0.0, out=sums)


def rows_over_limit(redo: RowRedo, limit: np.ndarray) -> np.ndarray:
    """Indices of the steep lines whose midpoint-rule error bound exceeds `limit` ((R,)).

    First the cheap bound from the line's largest jump
    (`PrefixTables.jump_max`), then, for the lines it does not clear, the sum
    of the jumps over the columns each end sweeps.
    """
    tables = redo.tables
    n = tables.n
    half_sweep = redo.half_sweep
    line = redo.line_start // (n + 1)
    upper = (0.5 * len(redo.end_x)) * half_sweep * (2.0 * half_sweep + 2.0) * np.take(tables.jump_max, line)
    maybe = np.flatnonzero(upper > limit)
    if maybe.size == 0:
        return maybe
    h = half_sweep[maybe]
    start = redo.line_start[maybe]
    bound = np.zeros(maybe.size)
    for x in redo.end_x:
        x_maybe = x[maybe]
        col_a = np.maximum(x_maybe - h, 0.0).astype(np.int64)
        col_b = np.minimum(np.minimum(x_maybe + h, float(n)).astype(np.int64), n - 1)
        col_a += start
        col_b += start + 1
        bound += np.take(tables.jump_prefix, col_b, mode="clip")
        bound -= np.take(tables.jump_prefix, col_a, mode="clip")
    bound *= 0.5 * h
    return maybe[bound > limit[maybe]]


def chord_corrections(redo: RowRedo, *, angle: CapAngle) -> np.ndarray:
    """Chord-rule sums minus first-pass (midpoint-rule) sums, (C + 1, R), of the lines of `redo`.

    The line is split into `_CHORDS` slices across, each integrated by
    `chord_sums` from the interval at its two edges and its centre.
    """
    tables = redo.tables
    n = tables.n
    shape = redo.shape
    h = 1.0 / n
    v_centre = (redo.first_line[redo.group] + redo.line_offset + 0.5) * (2.0 * h) - 1.0
    footprints = redo.footprints.take(redo.group)
    mid = line_interval(shape, v_centre.copy(), footprints.copy(), n=n, angle=angle)
    # the unclipped interval at the slices' edges and centres, j / half_slices of the way across the line
    half_slices = 2 * _CHORDS
    at = [line_interval(shape, v_centre + (2.0 * j / half_slices - 1.0) * h, footprints.copy(), n=n, angle=angle,
                        clip=False)
          for j in range(half_slices + 1)]
    rows = chord_sums(tables, shape, lo_edge=at[0], centre=at[1], hi_edge=at[2], line_start=redo.line_start)
    for j in range(2, half_slices, 2):
        rows += chord_sums(tables, shape, lo_edge=at[j], centre=at[j + 1], hi_edge=at[j + 2],
                           line_start=redo.line_start)
    rows *= 1.0 / _CHORDS
    m = redo.line_start.size
    first_pass = np.zeros((tables.planes, m))
    add_line_sums(tables, mid[0], mid[1], line_start=redo.line_start, weight=None, starts=np.arange(m),
                  segment_texel=np.arange(m), sums=first_pass, curvature=redo.curvature)
    rows -= first_pass
    return rows


def chord_sums(
    tables: PrefixTables,
    shape: IntervalShape,
    *,
    lo_edge: tuple[np.ndarray, np.ndarray],
    centre: tuple[np.ndarray, np.ndarray],
    hi_edge: tuple[np.ndarray, np.ndarray],
    line_start: np.ndarray,
) -> np.ndarray:
    """Sums (C + 1, R) of line slices integrated with the interval's ends moving across the slice.

    lo_edge, centre, hi_edge: the unclipped (x0, x1) (texels, (R,) each) at the
    slice's lower edge, centre and upper edge. The slice's sum is
    ``mean_v F(x1(v)) - mean_v F(x0(v))`` (F the line's prefix sum,
    interpolated, constant beyond the face). For an end moving from a to b the
    mean over the chord is ``(G(b) - G(a)) / (b - a)``, ``G = int F`` (from Q,
    P, W, `chord_terms`), exact for a straight boundary however many columns it
    crosses; the boundary's curvature adds ``-(2/3) delta F'`` with
    ``delta = (a + b) / 2 - x(centre)`` (Simpson's rule: the parabola through
    the three points), F' taken as ``(F(b) - F(a)) / (b - a)``. Ends that move
    less than `_CHORD_MIN` texels use the trapezoid ``(F(a) + F(b)) / 2`` with
    the same correction, F' = W(b) (G's differences lose ~ eps n P / (b - a)
    to cancellation).
    """
    n = tables.n
    m = line_start.size
    acc = np.zeros((tables.planes, m))
    if not shape.upper_end_moves:  # x1 = n: mean F = P[n]
        acc += np.take(tables.prefix, line_start + n, axis=1, mode="clip")
    coef = np.empty((3, 1, m))
    for end in reversed(shape.moving_ends):  # the upper end first
        sign = 1.0 if end == 1 else -1.0
        a = lo_edge[end]
        b = hi_edge[end]
        d = b - a
        big = np.abs(d) >= _CHORD_MIN
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.divide(sign, d)
        inv[~big] = 0.0
        delta = a + b
        delta *= 0.5
        delta -= centre[end]
        kappa = (-2.0 / 3.0) * delta * inv  # curvature, on F(b) - F(a)
        trapezoid = np.where(big, 0.0, 0.5 * sign)
        for x, side in ((b, 1.0), (a, -1.0)):
            xc = np.clip(x, 0.0, n)
            i = np.minimum(xc.astype(np.int64), n - 1)
            f = xc - i
            beyond = np.subtract(x, xc, out=xc)
            coef_g = inv if side > 0 else -inv  # coefficient of G(x)
            coef_f = kappa + trapezoid if side > 0 else trapezoid - kappa  # coefficient of F(x)
            # G(x) = Q + (f + e) P + (f^2 / 2 + e f) W;  F(x) = P + f W  (e: beyond the face)
            coef[0, 0] = coef_g
            np.multiply(coef_g, f + beyond, out=coef[1, 0])
            coef[1, 0] += coef_f
            t = 0.5 * f
            t += beyond
            t *= coef_g
            t += coef_f
            np.multiply(t, f, out=coef[2, 0])
            if side > 0:
                coef[2, 0] -= (2.0 / 3.0) * sign * np.where(big, 0.0, delta)
            i += line_start
            g = chord_terms(tables, i)
            g *= coef
            acc += g[0]
            acc += g[1]
            acc += g[2]
    if tables.nonnegative:
        np.maximum(acc, 0.0, out=acc)  # mathematically >= 0; rounding of G
    return acc


def fine_end_corrections(redo: EndRedo, lines: np.ndarray, *, angle: CapAngle, rules: QuadratureRules) -> np.ndarray:
    """Fine-rule sums minus first-pass sums, (C + 1, len(lines)), of the partial lines `lines` of `redo`.

    `rules` are the first pass's (`segment_nodes` with ``fine=False``).
    """
    tables = redo.tables
    n = tables.n
    partial = redo.partial
    group = partial.group[lines]
    start = partial.start[lines]
    length = partial.length[lines]
    tangent = partial.tangent[lines]
    line_offset = partial.line_offset[lines]
    samples = partial.samples[lines]
    fine = np.clip(np.ceil(partial.sweep[lines] / _END_FINE), samples, _END_MAX).astype(np.int64)
    n_segments = group.size
    store = np.zeros((tables.planes, n_segments))
    for rule_fine, counts, sign in ((True, fine, 1.0), (False, samples, -1.0)):
        per_segment, v, w = segment_nodes(start, length, tangent, counts, n=n, rules=rules, fine=rule_fine)
        sample_group = np.repeat(group, per_segment)
        x0, x1 = line_interval(redo.shape, v, redo.footprints.take(sample_group), n=n, angle=angle)
        sample_line = np.take(redo.footprints.line_start, sample_group) + np.repeat(line_offset, per_segment) * (n + 1)
        part = np.zeros((tables.planes, n_segments))
        add_line_sums(tables, x0, x1, line_start=sample_line, weight=w, starts=np.cumsum(per_segment) - per_segment,
                      segment_texel=np.arange(n_segments), sums=part)
        if sign > 0:
            store += part
        else:
            store -= part
    return store
