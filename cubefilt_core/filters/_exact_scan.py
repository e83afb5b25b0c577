"""One pass over the lines of a tile's footprints: sample, sum, flag for refinement.

For each (texel, face) footprint of one orientation (`FaceScan`), grouped by
`IntervalShape`, `line_samples` places the samples across the lines
(`_exact_quadrature`), `line_interval` gives each sample's interval along its
line and `add_line_sums` adds the line's sum to the texel. Whole lines also get
the curvature term ``F'(x) x'' / 24`` (x'' from the neighbouring lines) in
`add_whole_lines`.

The first pass also records where its midpoint rule may be poor: whole lines
whose interval ends move more than ``steep`` columns per line (`RowRedo`), and
every partial line with its error bound (`EndRedo`). The bound comes from the
jumps of W over the columns an end sweeps within the line
(`PrefixTables.jump_prefix`); `_exact_refine` redoes the lines whose bound is
not small next to the texel's value.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

import numpy as np

from ._exact_geometry import (
    CapAngle,
    FaceScan,
    Footprints,
    IntervalShape,
    LineRange,
    interval_shapes,
    line_interval,
    line_range,
    tangent_sweep,
)
from ._exact_quadrature import LineSampling, segment_nodes
from ._exact_tables import PrefixTables, add_line_sums

__all__ = [
    "PartialLines",
    "LineSamples",
    "RowRedo",
    "EndRedo",
    "line_samples",
    "scan_footprints",
    "add_whole_lines",
]


class PartialLines(NamedTuple):
    """The partial lines at the ends of the footprints' ranges, one entry per segment."""

    group: np.ndarray  #: (S,) int64 footprint of each segment
    start: np.ndarray  #: (S,) y_a, texels across
    length: np.ndarray  #: (S,) y_b - y_a, texels (<= 1)
    tangent: np.ndarray  #: (S,) int64 `EndTangent`
    line_offset: np.ndarray  #: (S,) int64 line - first_line
    samples: np.ndarray  #: (S,) int64 samples of the first pass
    sweep: np.ndarray  #: (S,) columns the interval's ends move across the segment
    tangent_x: np.ndarray  #: (S,) along coordinate of the tangent point, texels


class LineSamples(NamedTuple):
    """Line samples of a set of footprints, in footprint order."""

    count: np.ndarray  #: (G,) int64 samples per footprint
    group: np.ndarray | None  #: (M,) int64 footprint of each sample; None: ``np.repeat`` by count
    line_offset: np.ndarray  #: (M,) int64 line - first_line
    v: np.ndarray  #: (M,) across coordinate, face units
    weight: np.ndarray | None  #: (M,) quadrature weight, in lines; None: 1
    partial: PartialLines | None  #: the segments, for partial lines


class RowRedo(NamedTuple):
    """Steep whole lines that the chord rule may redo (`_exact_refine.chord_corrections`)."""

    tables: PrefixTables
    shape: IntervalShape
    texel: np.ndarray  #: (R,) int64 output texel (in the tile) of each line
    end_x: tuple[np.ndarray, ...]  #: the moving ends' positions x, texels: one or two (R,) arrays
    half_sweep: np.ndarray  #: (R,) half the columns an end moves per line
    line_start: np.ndarray  #: (R,) int64 flat table index of each line
    group: np.ndarray  #: (R,) int64 footprint of each line, in `footprints`
    line_offset: np.ndarray  #: (R,) int64 line - first_line
    curvature: tuple[np.ndarray | None, np.ndarray | None]  #: the first pass's curvature terms, (R,) each
    footprints: Footprints  #: of the shape's footprints
    first_line: np.ndarray  #: (G,) int64 of the shape's footprints

    def take(self, sel: np.ndarray) -> RowRedo:
        """The lines `sel` (indices)."""
        return self._replace(
            texel=self.texel[sel], end_x=tuple(x[sel] for x in self.end_x), half_sweep=self.half_sweep[sel],
            line_start=self.line_start[sel], group=self.group[sel], line_offset=self.line_offset[sel],
            curvature=tuple(None if c is None else c[sel] for c in self.curvature),
        )


class EndRedo(NamedTuple):
    """Partial lines that the fine rule may redo (`_exact_refine.fine_end_corrections`)."""

    tables: PrefixTables
    shape: IntervalShape
    error_bound: np.ndarray  #: (S,) bound on the first pass's error, radiance x steradian
    texel: np.ndarray  #: (S,) int64 output texel (in the tile) of each segment
    partial: PartialLines
    footprints: Footprints  #: of the shape's footprints


def line_samples(ranges: LineRange, n: int, sampling: LineSampling) -> Iterator[LineSamples]:
    """Line samples of a set of footprints: the whole lines, then the partial ones.

    The lines wholly in the range [y_low, y_high] get one sample at the
    centre (or ``interior_subrows`` at sub-line centres); the partial lines at
    the range's ends, [y_low, ceil(y_low)] and [floor(y_high), y_high] (or
    [y_low, y_high] within one line), where the cap's boundary is tangent to
    the lines, get the `QuadratureRules` nodes, at least ``end_subrows`` and
    enough that near the tangent the boundary moves at most ``end_sweep``
    texels between samples. Yields up to two `LineSamples`, each in footprint
    order.
    """
    subrows = sampling.interior_subrows
    first_line = ranges.first_line
    y_low = ranges.y_low
    y_high = ranges.y_high
    n_groups = first_line.size
    scale = 2.0 / n
    first_whole = np.ceil(y_low).astype(np.int64)
    end_whole = np.floor(y_high).astype(np.int64)  # one past the last whole line
    # -- whole lines
    count = np.maximum(end_whole - first_whole, 0) * subrows
    total = int(count.sum())
    if total:
        # np.take rather than np.repeat for the per-line values: it
        # releases the GIL (numpy 1.26's repeat does not).
        group = np.repeat(np.arange(n_groups), count)
        start = np.cumsum(count) - count
        m = np.arange(total, dtype=np.int64)
        m -= np.take(start, group)
        first = first_whole - first_line
        if subrows == 1:
            offset = m
            offset += np.take(first, group)
            v = np.take(first_line.astype(np.float64) + 0.5, group)
            v += offset
            v *= scale
            v -= 1.0
            yield LineSamples(count, group, offset, v, None, None)
        else:
            offset = m // subrows
            v = (m - offset * subrows + 0.5) / subrows
            offset += np.take(first, group)
            v += offset
            v += np.take(first_line.astype(np.float64), group)
            v *= scale
            v -= 1.0
            yield LineSamples(count, group, offset, v, np.full(total, 1.0 / subrows), None)
    # -- partial lines
    low = y_low < first_whole  # [y_low, min(first_whole, y_high)] in first_line
    up = (y_high > end_whole) & (end_whole >= first_whole)  # [end_whole, y_high] in line end_whole
    n_segments = low.astype(np.int64) + up
    group = np.repeat(np.arange(n_groups), n_segments)
    if group.size == 0:
        return
    is_up = np.zeros(group.size, dtype=bool)
    is_up[np.cumsum(n_segments)[up] - 1] = True
    seg_a = np.where(is_up, end_whole[group].astype(np.float64), y_low[group])
    seg_b = np.where(is_up, y_high[group], np.minimum(first_whole[group], y_high[group]))
    seg_offset = np.where(is_up, end_whole[group] - first_line[group], 0)
    at_lo = ~is_up
    at_hi = is_up | (y_high[group] <= first_whole[group])
    seg_len = seg_b - seg_a
    # EndTangent: LOW + HIGH
    tangent = (at_lo & ranges.low.on_face[group]).astype(np.int64) + 2 * (at_hi & ranges.high.on_face[group])
    rho = np.maximum(np.where(at_lo, ranges.low.rho[group], 0.0), np.where(at_hi, ranges.high.rho[group], 0.0))
    tangent_x = np.where(at_lo & (ranges.low.rho[group] >= rho), ranges.low.x[group], ranges.high.x[group])
    sweep = np.sqrt(2.0 * rho * seg_len)  # columns the ends move across the segment
    if sampling.end_sweep is not None:
        samples = np.clip(np.ceil(sweep / sampling.end_sweep), sampling.end_subrows,
                          sampling.rules.max_samples).astype(np.int64)
    else:
        samples = np.full(group.size, sampling.end_subrows, np.int64)
    per_segment, v, w = segment_nodes(seg_a, seg_len, tangent, samples, n=n, rules=sampling.rules, fine=False)
    count = np.bincount(group, weights=per_segment, minlength=n_groups).astype(np.int64)
    partial = PartialLines(group, seg_a, seg_len, tangent, seg_offset, samples, sweep, tangent_x)
    yield LineSamples(count, None, np.repeat(seg_offset, per_segment), v, w, partial)


def scan_footprints(
    tables: PrefixTables,
    scan: FaceScan,
    *,
    angle: CapAngle,
    sampling: LineSampling,
    sums: np.ndarray,
    redos: list[RowRedo | EndRedo],
) -> None:
    """Add the footprints of `scan` to `sums` ((C + 1, K), texels of the tile) and
    append the lines to check for refinement to `redos`.

    `tables` are those of the scan's orientation.
    """
    n = tables.n
    texel = scan.groups // 6
    face = scan.groups - 6 * texel
    leading = scan.t_along * scan.t_along - angle.cos2
    ranges = line_range(scan, leading, n, angle)
    line_start = (face * n + ranges.first_line) * (n + 1)
    refine = sampling.steep is not None
    for shape, mask in interval_shapes(scan.t_along, leading, angle.hemisphere):
        sel = np.flatnonzero(mask)
        if sel.size == 0:
            continue
        footprints = Footprints(scan.t_normal[sel], scan.t_along[sel], scan.t_across[sel], leading[sel],
                                line_start[sel])
        texel_g = texel[sel]
        ranges_g = ranges.take(sel)
        for samples in line_samples(ranges_g, n, sampling):
            if samples.group is None:
                per_sample = footprints.repeat(samples.count)
            else:
                per_sample = footprints.take(samples.group)
            sample_line = per_sample.line_start
            sample_line += samples.line_offset * (n + 1)  # in place: each sample's own line
            nonempty = samples.count > 0
            starts = np.cumsum(samples.count) - samples.count
            if samples.partial is None and samples.weight is None and refine:
                redo = add_whole_lines(tables, shape, samples=samples, per_sample=per_sample, starts=starts,
                                       texel=texel_g, footprints=footprints, ranges=ranges_g, angle=angle,
                                       steep=sampling.steep, sums=sums)
                if redo is not None:
                    redos.append(redo)
                continue
            x0, x1 = line_interval(shape, samples.v, per_sample, n=n, angle=angle)
            # Samples come grouped by footprint, in texel order.
            add_line_sums(tables, x0, x1, line_start=per_sample.line_start, weight=samples.weight,
                          starts=starts[nonempty], segment_texel=texel_g[nonempty], sums=sums)
            if samples.partial is not None and refine:
                bound = _end_error_bound(tables, samples.partial, footprints.line_start)
                redos.append(EndRedo(tables, shape, bound, texel_g[samples.partial.group], samples.partial, footprints))


def _end_error_bound(tables: PrefixTables, partial: PartialLines, first_line_start: np.ndarray) -> np.ndarray:
    """Error bound (S,) of the partial lines' point samples.

    The ends move ``sweep / samples`` columns per sample across the jumps of W
    over the columns the boundary crosses near the tangent; the midpoint
    rule's error is at most a quarter of that step times those jumps.
    """
    n = tables.n
    reach = partial.sweep + 1.0
    start = np.take(first_line_start, partial.group) + partial.line_offset * (n + 1)
    col_a = np.clip(partial.tangent_x - reach, 0.0, n - 1).astype(np.int64) + start
    col_b = np.clip(partial.tangent_x + reach, 0.0, n - 1).astype(np.int64) + start + 1
    bound = np.take(tables.jump_prefix, col_b, mode="clip") - np.take(tables.jump_prefix, col_a, mode="clip")
    bound *= partial.length * partial.sweep / (4.0 * partial.samples)
    return bound


def add_whole_lines(
    tables: PrefixTables,
    shape: IntervalShape,
    *,
    samples: LineSamples,
    per_sample: Footprints,
    starts: np.ndarray,
    texel: np.ndarray,
    footprints: Footprints,
    ranges: LineRange,
    angle: CapAngle,
    steep: float,
    sums: np.ndarray,
) -> RowRedo | None:
    """Add whole lines, sampled at their centres; return the steep ones to check, or None.

    A line is steep where its interval's ends move by more than `steep`
    columns per line (central difference of the neighbouring lines of the
    same footprint; next to a tangent end at least the sweep of the boundary's
    osculating parabola, `tangent_sweep`). For those the midpoint rule's error
    is bounded by (b - a) / 4 times the jumps of W over the columns [a, b] an
    end sweeps; once the texels' values are known, the lines where that bound
    is not small are redone (`_exact_refine`).

    `samples` are the whole lines of `footprints` (one per line, no weight),
    `per_sample` their footprints' values, `starts` where each footprint's
    samples begin, `texel` each footprint's output texel, `ranges` their lines.
    """
    n = tables.n
    x0, x1 = line_interval(shape, samples.v, per_sample, n=n, angle=angle)
    m = x0.size
    nonempty = samples.count > 0
    first = starts[nonempty]
    last = first + samples.count[nonempty] - 1
    moving = shape.moving_ends
    xs = (x0, x1)
    # twice the columns an end moves per line
    sweep2 = np.zeros(m)
    # The boundary's curvature within a line: the midpoint rule misses
    # F' x'' / 24 (the F' x'' part of its error term f'' / 24 for one line,
    # f = F(x(y)); x'' from the neighbouring lines, 0 at a footprint's ends).
    curvature = [None, None]
    if m > 2:
        inner = sweep2[1:-1]
        for end in moving:
            x = xs[end]
            x_change = np.subtract(x[2:], x[:-2])
            np.abs(x_change, out=x_change)
            np.maximum(inner, x_change, out=inner)
            shift = np.empty(m)
            shift_inner = shift[1:-1]
            np.add(x[2:], x[:-2], out=shift_inner)
            shift_inner -= x[1:-1]
            shift_inner -= x[1:-1]
            shift_inner *= 1.0 / 24.0
            shift[0] = shift[-1] = 0.0
            shift[first] = 0.0
            shift[last] = 0.0
            curvature[end] = shift
    # one-sided at each footprint's first and last line
    several = first < last
    first_s = first[several]
    last_s = last[several]
    sweep_first = np.zeros(first_s.size)
    sweep_last = np.zeros(first_s.size)
    for end in moving:
        x = xs[end]
        np.maximum(sweep_first, np.abs(x[first_s + 1] - x[first_s]), out=sweep_first)
        np.maximum(sweep_last, np.abs(x[last_s] - x[last_s - 1]), out=sweep_last)
    # Next to a tangent end the sweep changes fastest (x ~ sqrt(2 rho d) at
    # distance d from the tangent): take at least the model's value there,
    # and only it for a footprint's single whole line.
    groups_nz = np.flatnonzero(nonempty)
    y_low = ranges.y_low[groups_nz]
    y_high = ranges.y_high[groups_nz]
    y_first = ranges.first_line[groups_nz] + samples.line_offset[first] + 0.5
    y_last = ranges.first_line[groups_nz] + samples.line_offset[last] + 0.5
    model_first = np.maximum(tangent_sweep(ranges.low.rho[groups_nz], y_first - y_low),
                             tangent_sweep(ranges.high.rho[groups_nz], y_high - y_first))
    model_last = np.maximum(tangent_sweep(ranges.low.rho[groups_nz], y_last - y_low),
                            tangent_sweep(ranges.high.rho[groups_nz], y_high - y_last))
    sweep2[first[~several]] = 2.0 * model_first[~several]
    sweep2[first_s] = 2.0 * np.maximum(sweep_first, model_first[several])
    sweep2[last_s] = 2.0 * np.maximum(sweep_last, model_last[several])
    steep_lines = np.flatnonzero(sweep2 > 2.0 * steep)
    if steep_lines.size == 0:
        add_line_sums(tables, x0, x1, line_start=per_sample.line_start, weight=None, starts=first,
                      segment_texel=texel[nonempty], sums=sums, curvature=curvature)
        return None
    end_x = tuple(xs[end][steep_lines] for end in moving)  # before add_line_sums overwrites x0, x1
    half_sweep = 0.25 * sweep2[steep_lines]
    line_start = per_sample.line_start[steep_lines]
    curv_steep = tuple(None if c is None else c[steep_lines] for c in curvature)
    add_line_sums(tables, x0, x1, line_start=per_sample.line_start, weight=None, starts=first,
                  segment_texel=texel[nonempty], sums=sums, curvature=curvature)
    group = groups_nz[np.searchsorted(first, steep_lines, side="right") - 1]
    return RowRedo(
        tables=tables, shape=shape, texel=texel[group], end_x=end_x, half_sweep=half_sweep,
        line_start=line_start, group=group, line_offset=samples.line_offset[steep_lines],
        curvature=curv_steep, footprints=footprints, first_line=ranges.first_line,
    )
