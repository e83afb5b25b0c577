"""The "exact" cap filter: the continuous cap mean, in O(lines) per output texel.

For every output texel direction t it computes ``B(t) = (1/|cap|) int_cap L``
(`cubefilt_core.geometry`) over the cap of half-angle alpha / 2, L piecewise
constant over the input texels. Each face the cap reaches is cut into lines of
texels (rows or columns, `_exact_geometry.face_footprints`); the cap meets a
line in one interval, the root of a quadratic (`_exact_geometry.line_interval`);
across the lines the integral is a quadrature (`_exact_quadrature`), refined
where a bright texel is cut (`_exact_refine`). The result is normalised by the
solid angle actually summed, so a constant input is kept to rounding.

The inner loop is `_exact_tables.add_line_sums`: for each line sample it reads
the prefix sums P and texel weights W at the interval's two fractional ends,
forms ``(P[i1] - P[i0 + 1]) + W[i1] f1 + W[i0] (1 - f0)``, and adds the lines
of each (texel, face) footprint to the texel. Tiles of output texels
(`_chunks`) run on a thread pool; the result is bit-identical for any thread
count and with or without ``where``. Measurements: docs/exact.md.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .._validate import thread_count
from ..geometry import face_directions
from ..progress import ProgressCallback, report
from ._exact_geometry import cap_angle, face_footprints
from ._exact_quadrature import LineSampling, quadrature_rules
from ._exact_refine import apply_refinements
from ._exact_scan import scan_footprints
from ._exact_tables import prefix_tables

__all__ = ["exact_filter", "exact_multi_filter", "DEFAULT_SUBROWS", "peak_bytes"]

#: Least number of samples in a partial line at an end of a cap's footprint on
#: a face (the lines wholly inside take one, at the centre).
DEFAULT_SUBROWS = 2

#: Target number of (output texel, line sample) pairs per tile (22 x 22
#: texels at N = 512, alpha = 24; measured, docs/exact.md). Smaller tiles
#: spend more in NumPy's per-call overhead (~0.4 ms per tile, under the GIL),
#: larger ones fall out of the cache.
_CHUNK_ELEMENTS = 1 << 17

#: End rows take enough samples that the boundary moves at most this many
#: columns between samples (at least `subrows`).
_END_SWEEP = 2.0

#: Interior rows whose interval ends move more than this many columns per row
#: are candidates for the chord rule ...
_STEEP = 0.5

#: ... which is applied where the midpoint rule's error bound exceeds this
#: fraction of the texel's value.
_CHORD_TOL = 1e-3

#: Most samples per row (steep rows near a tangent, or the end rows).
_MAX_SAMPLES = 32

#: The exact filter's per-thread tile working memory: at most ~30 MB
#: (`_CHUNK_ELEMENTS` line samples), less for tiny cubes.
_EXACT_TILE_BYTES = 32 << 20
_EXACT_TILE_BYTES_PER_TEXEL = 4000


def exact_filter(
    faces: np.ndarray,
    alpha_deg: float,
    *,
    subrows: int = DEFAULT_SUBROWS,
    threads: int | None = None,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
    _interior_subrows: int = 1,
    _end_rule: str = "gauss",
    _sweep: float | None = _END_SWEEP,
    _steep: float | None = _STEEP,
    _tol: float = _CHORD_TOL,
) -> np.ndarray:
    """Blur a cube map with the continuous uniform cap filter (the "exact" method).

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float64
        Validated input cube (the caller validates and casts); not modified.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180]; the cap's half-angle
        is alpha / 2 (180 is the hemisphere).
    subrows : int, optional
        Least number of samples in a partial line at the ends of a cap's
        footprint (more are taken where the boundary sweeps several texels);
        default `DEFAULT_SUBROWS`.
    threads : int, optional
        Worker threads; None means ``os.cpu_count()``. The result does not
        depend on it.
    where : (6, N, N) ndarray of bool, optional
        Output texels to compute; the others keep the input's value.
    progress : callable, optional
        Called with the fraction done between tiles (`cubefilt_core.progress`);
        returning False raises `Cancelled`.

    Returns
    -------
    (6, N, N, C) ndarray of float64
        ``B(t) = (1/|cap|) int_cap L`` for every (selected) texel direction t.

    Raises
    ------
    Cancelled
        If `progress` asks to stop. The arguments are not checked here:
        `cubefilt_core.blur_cube` validates them.

    Other parameters
    ----------------
    _interior_subrows, _end_rule, _sweep, _steep, _tol
        Quadrature knobs for measurements (`LineSampling`; the variants of
        docs/exact.md).

    Notes
    -----
    Conventions: `cubefilt_core.geometry`. Accuracy and cost: docs/exact.md.
    """
    threads = _thread_count(threads)
    n = faces.shape[1]
    out, texels = _start(faces, where, progress)
    if texels.size == 0:
        return out
    filt = _Filter(out, float(alpha_deg), end_subrows=subrows, interior_subrows=_interior_subrows,
                   end_rule=_end_rule, end_sweep=_sweep, steep=_steep, chord_tol=_tol)
    chunks = _chunks(texels, n, float(alpha_deg), subrows)
    _run_tiles(filt.run_chunk, chunks, out.reshape(6 * n * n, faces.shape[3]), threads, progress)
    return out


def exact_multi_filter(
    faces: np.ndarray,
    alphas_deg: Sequence[float],
    combine: Callable[[np.ndarray], np.ndarray],
    *,
    subrows: int = DEFAULT_SUBROWS,
    threads: int | None = None,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Several caps around every output texel in one pass, combined per texel.

    The prefix-sum tables, quadrature rules and texel directions are built
    once and shared by all the angles (`_Filter.with_angle`); each tile of
    output texels is evaluated for every angle in turn, and `combine` turns
    the caps' integrals into the output values. For the lens profiles
    (`cubefilt_core.profiles`), several nested disks.

    Parameters
    ----------
    faces : (6, N, N, C) ndarray of float64
        Validated input cube; not modified.
    alphas_deg : sequence of float
        Full cone opening angles in degrees, each in (0, 180].
    combine : callable
        ``combine(sums) -> values``: sums is a (K, C + 1, M) float64 array
        for K = len(alphas_deg) caps and M output texels, rows 0 .. C - 1 the
        integral of L over the cap (radiance x steradian) and row C the cap's
        solid angle as summed (steradian), both exactly as `exact_filter`
        forms them (its result is ``sums[k, :C] / sums[k, C]``); values is
        (M, C). It is called from worker threads, once per tile.
    subrows, threads, where, progress
        As in `exact_filter`; the tiles are sized for the largest angle, and
        the result does not depend on the thread count.

    Returns
    -------
    (6, N, N, C) ndarray of float64
        ``combine`` of every (selected) texel; the others keep the input's value.

    Raises
    ------
    Cancelled
        If `progress` asks to stop. The arguments are not checked here.
    """
    alphas = [float(a) for a in alphas_deg]
    threads = _thread_count(threads)
    n = faces.shape[1]
    out, texels = _start(faces, where, progress)
    if texels.size == 0:
        return out
    first = _Filter(out, alphas[0], end_subrows=subrows, interior_subrows=1, end_rule="gauss",
                    end_sweep=_END_SWEEP, steep=_STEEP, chord_tol=_CHORD_TOL)
    filters = [first] + [first.with_angle(a) for a in alphas[1:]]

    def run(texels_chunk: np.ndarray) -> np.ndarray:
        return combine(np.stack([f.chunk_sums(texels_chunk) for f in filters]))

    chunks = _chunks(texels, n, max(alphas), subrows)
    _run_tiles(run, chunks, out.reshape(6 * n * n, faces.shape[3]), threads, progress)
    return out


def peak_bytes(n: int, channels: int, threads: int, computed: int) -> float:
    """Peak working memory (bytes) of `exact_filter` on a face-size-n cube computing `computed` output texels.

    The sum of the float64 output copy, the prefix tables of both
    orientations, their construction's temporaries, 56 bytes per texel
    (directions and index arrays) and one tile's working memory per thread;
    per-element costs measured with ``tracemalloc`` and rounded up (the model
    `cubefilt_core.memory` adds up, with its margin, for an upper bound
    within about 2x). `channels` is C, `threads` the worker threads.
    """
    texels = 6 * n * n
    lines = 6.0 * n * (n + 1)
    tables = 2 * (2 * 8.0 * (channels + 1) * lines + 8.0 * lines)  # prefix sums and weights, both orientations
    build = 8.0 * (channels + 1) * texels + 3 * 8.0 * channels * lines  # x, the jump temporaries
    tile = min(_EXACT_TILE_BYTES, _EXACT_TILE_BYTES_PER_TEXEL * computed) * max(1, threads)
    return 8.0 * channels * texels + tables + build + 56.0 * texels + tile


# --------------------------------------------------------------------------
# one call's state: the tables, and the caps evaluated on a tile
# --------------------------------------------------------------------------


class _Filter:
    """One `exact_filter` call's state, read-only once built and shared by the
    threads that run `run_chunk` on the tiles: the prefix tables of both
    orientations, the line sampling, the cap's angle and the output texel
    directions (``dirs``, (6 N N, 3))."""

    def __init__(self, faces: np.ndarray, alpha_deg: float, end_subrows: int, interior_subrows: int,
                 end_rule: str, end_sweep: float | None, steep: float | None, chord_tol: float = 0.0) -> None:
        """`faces` (6, N, N, C) float64; `alpha_deg` the full opening angle, degrees;
        the rest as `LineSampling` (``end_rule`` "gauss" or "midpoint", `end_rules`)."""
        self.channels = faces.shape[3]
        self.angle = cap_angle(alpha_deg)
        end_subrows = int(end_subrows)
        interior_subrows = int(interior_subrows)
        self.sampling = LineSampling(
            end_subrows=end_subrows,
            interior_subrows=interior_subrows,
            end_sweep=None if end_sweep is None else float(end_sweep),
            steep=None if steep is None else float(steep),
            chord_tol=float(chord_tol),
            rules=quadrature_rules(max(_MAX_SAMPLES, end_subrows, interior_subrows), end_rule),
        )
        self.tables = prefix_tables(faces)
        self.dirs = face_directions(faces.shape[1]).reshape(-1, 3)

    def with_angle(self, alpha_deg: float) -> _Filter:
        """The same filter for another cap angle (degrees), sharing the prefix-sum
        tables, the quadrature rules and the texel directions (a shallow copy)."""
        other = copy.copy(self)
        other.angle = cap_angle(alpha_deg)
        return other

    def run_chunk(self, texels: np.ndarray) -> np.ndarray:
        """Filtered values (K, C) of the output texels with flat indices `texels` ((K,) int64)."""
        sums = self.chunk_sums(texels)
        return (sums[: self.channels] / sums[self.channels]).T

    def chunk_sums(self, texels: np.ndarray) -> np.ndarray:
        """Cap integrals (C + 1, K) of the output texels with flat indices `texels`:
        rows 0 .. C - 1 the integral of L over the cap (radiance x steradian),
        row C the cap's solid angle as summed (steradian; clamped to >= 0 for
        non-negative input)."""
        sums = np.zeros((self.channels + 1, texels.shape[0]))
        redos = []
        for scan in face_footprints(self.dirs[texels], self.angle):
            scan_footprints(self.tables[scan.orientation], scan, angle=self.angle, sampling=self.sampling,
                            sums=sums, redos=redos)
        if redos:
            apply_refinements(redos, sums, angle=self.angle, sampling=self.sampling, channels=self.channels,
                              nonnegative=self.tables[0].nonnegative)
        return sums


# --------------------------------------------------------------------------
# tiles and threads
# --------------------------------------------------------------------------


def _chunks(texels: np.ndarray, n: int, alpha_deg: float, subrows: int) -> list[np.ndarray]:
    """Split the output texels (sorted flat indices) into square tiles of a face.

    The tile edge depends on (N, alpha, subrows) only, never on the thread
    count, so the result is the same however the tiles are scheduled. Square
    tiles keep the rows that one chunk reads few and its reads along each row
    close together (the caps of neighbouring texels overlap).
    """
    theta = math.radians(alpha_deg) / 2.0
    # A rough count of the line samples per output texel (heuristic): the
    # lines its cap crosses, plus the partial lines' samples.
    rows = n * min(1.5 * math.tan(min(theta, 1.5)) + 0.02, 5.0)
    per_texel = rows + 6.0 * subrows + 4.0
    edge = int(min(max(math.sqrt(_CHUNK_ELEMENTS / per_texel), 1.0), n))
    nt = -(-n // edge)
    face = texels // (n * n)
    row = (texels // n) % n
    col = texels % n
    tile = (face * nt + row // edge) * nt + col // edge
    order = np.argsort(tile, kind="stable")
    tile = tile[order]
    cuts = np.flatnonzero(np.diff(tile)) + 1
    return np.split(texels[order], cuts)


def _start(faces: np.ndarray, where: np.ndarray | None,
           progress: ProgressCallback | None) -> tuple[np.ndarray, np.ndarray]:
    """The output (a float64 C-order copy of `faces`) and the selected texels; reports 0 (and 1 if none)."""
    # C order: the tiles are written through out.reshape(...), which must be a view
    out = np.array(faces, dtype=np.float64, copy=True, order="C")
    texels = _selected(where, faces.shape[1])
    report(progress, 0.0)
    if texels.size == 0:
        report(progress, 1.0)
    return out, texels


def _thread_count(threads: int | None) -> int:
    """The thread count: `threads`, or all cores for None (validated by the caller, `cubefilt_core.blur`)."""
    return thread_count(threads)


def _selected(where: np.ndarray | None, n: int) -> np.ndarray:
    """Sorted flat indices of the output texels to compute (all, or those of `where`)."""
    if where is None:
        return np.arange(6 * n * n, dtype=np.int64)
    return np.flatnonzero(where)


def _run_tiles(
    work: Callable[[np.ndarray], np.ndarray],
    chunks: list[np.ndarray],
    flat: np.ndarray,
    threads: int,
    progress: ProgressCallback | None,
) -> None:
    """Write ``work(chunk)`` into the rows `chunk` of `flat` for every tile, on `threads` threads."""
    total = len(chunks)
    if threads == 1 or total == 1:
        for i, ch in enumerate(chunks):
            flat[ch] = work(ch)
            report(progress, (i + 1) / total)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futures = [pool.submit(work, ch) for ch in chunks]
        try:
            for i, (ch, fut) in enumerate(zip(chunks, futures)):
                flat[ch] = fut.result()
                report(progress, (i + 1) / total)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
