"""The "exact" filter on the equirect grid itself: latitude rings, exact in both directions.

Reading guide
-------------
``B(t) = (1/|cap|) int_cap L`` (`cubefilt_core.geometry`) over the piecewise-constant
pixels of an equirect, at every output pixel centre, with no cube and no resampling.
Caps centred on one latitude are rotations of each other about the pole, so on
the grid they are translates in longitude: output row i is, for each input row
r, a circular convolution along the row with one kernel ``w_ir(m)`` (the solid
angle of the part of pixel m, counted from the output pixel, inside the cap).
Along the row in Fourier terms,

    B_i = irfft( sum_r  w^_ir(nu) rfft(L_r)(nu) ) / sum_r w^_ir(0).

`row_kernel` gives ``w^_ir`` as a few coefficients on a Dirichlet basis, from
the cap's geometry; `_kernel_spectra` turns them into spectra; `_blur_rows` is
the inner loop (one rfft of a chunk's input rows, per output row one
``einsum`` over its input rows, one irfft); `equirect_exact_filter` is the
driver (chunks, threads, ``where``, progress). `equirect_exact_values`
evaluates single pixels in the pixel domain, from the same kernels (the
self-check of ``auto``).

The kernels (`row_kernel`, `profile_kernel`, the Dirichlet basis) are in
`cubefilt_core.filters._equirect_kernel`. Measurements: docs/equirect.md.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import numpy as np

from .._validate import thread_count
from ..profiles import UNIFORM, Profile
from ..progress import ProgressCallback, report
from ._equirect_kernel import RowKernel, dirichlet, profile_kernel, unchanged_rows

__all__ = ["equirect_exact_filter", "equirect_exact_values", "peak_bytes"]

#: Output rows per chunk, at least (more when a cap spans more input rows);
#: fixed by the image and alpha, never by the thread count.
_CHUNK_ROWS = 32

#: An input row whose coefficients run over more knots than this gets its
#: spectrum by an FFT of the coefficients, not by summing Dirichlet kernels.
_LONG_RUN = 24

#: Multiply-adds per BLAS call, at most: below OpenBLAS's threshold for
#: using its own threads (65536 x 4), so a product stays on its caller's thread.
_BLAS_SINGLE = 1 << 17

#: Bytes of kernel spectra `_blur_rows` builds at once (output rows are batched to stay below).
_KERNEL_SPECTRA_BYTES = 32 << 20

#: Bytes of input spectra one chunk may hold: a chunk has fewer rows than a
#: cap spans only where this would be exceeded (images of 16K and more).
_CHUNK_SPECTRA_BYTES = 256 << 20

#: Knots of the Dirichlet kernels kept in a table (each W/2 + 1 values); a row
#: reaching beyond them takes the FFT path.
_TABLE_KNOTS = 1024


def _kernel_spectra(kernels: list[RowKernel], table: np.ndarray, width: int) -> np.ndarray:
    """``w^_ir(nu)`` of several output rows, stacked: (sum of their R, W/2 + 1) float64.

    Each input row's coefficients lie on one run of consecutive knots. Short
    runs are ``coefficients @ table rows``: BLAS products over groups of
    consecutive input rows whose runs share a span of the table (`_dense_groups`),
    cut into column blocks small enough that the BLAS library keeps each on
    the calling thread (its own threads would fight the filter's). Long runs
    (near a cap's top and bottom, or near a pole, where a half-width sweeps
    many pixels within one row) take ``sum_k c_k sin((2k - 1) x)`` as the
    imaginary part of an FFT of length 2W of the coefficients, divided by
    ``sin x`` (x = pi nu / W).
    """
    freqs = width // 2 + 1
    offsets = np.cumsum([0] + [k.count for k in kernels])
    rows = np.concatenate([k.rows + o for k, o in zip(kernels, offsets)])
    knots = np.concatenate([k.knots for k in kernels])
    values = np.concatenate([k.values for k in kernels])
    out = np.zeros((offsets[-1], freqs))
    if rows.size:
        starts = np.flatnonzero(np.diff(rows, prepend=-1))
        ends = np.append(starts[1:], rows.size)
        run_rows, first_knot, last_knot = rows[starts], knots[starts], knots[ends - 1]
        long_run = (last_knot - first_knot + 1 > _LONG_RUN) | (last_knot >= table.shape[0])
        for group in _dense_groups(run_rows, first_knot, last_knot + 1, ~long_run):
            lo, hi = int(first_knot[group].min()), int(last_knot[group].max()) + 1
            # at least two rows: a matrix-vector product would be one that BLAS threads at a far lower size
            block = np.zeros((max(2, group.size), hi - lo))
            for slot, run in enumerate(group.tolist()):
                block[slot, knots[starts[run] : ends[run]] - lo] = values[starts[run] : ends[run]]
            step = max(1, _BLAS_SINGLE // block.size)
            target = np.empty((block.shape[0], freqs))
            for c0 in range(0, freqs, step):
                np.matmul(block, table[lo:hi, c0 : c0 + step], out=target[:, c0 : c0 + step])
            out[run_rows[group]] = target[: group.size]
        which = np.flatnonzero(long_run)
        if which.size:
            series = np.zeros((which.size, 2 * width))
            for slot, run in enumerate(which.tolist()):
                series[slot, 2 * knots[starts[run] : ends[run]] - 1] = values[starts[run] : ends[run]]
            sums = -np.fft.rfft(series, axis=1)[:, :freqs].imag  # sum_k c_k sin((2k - 1) pi nu / W)
            sums[:, 1:] /= np.sin(np.pi * np.arange(1, freqs) / width)
            sums[:, 0] = np.einsum("pm,m->p", series, np.arange(2.0 * width))  # sum_k c_k (2k - 1) = T_k(0)
            out[run_rows[which]] = sums
    out[:, 0] += np.concatenate([k.ring for k in kernels]) * width
    return out


def _dense_groups(rows: np.ndarray, lo: np.ndarray, hi: np.ndarray, keep: np.ndarray) -> list[np.ndarray]:
    """Runs (indices) grouped for dense products: consecutive kept runs whose knot spans overlap enough.

    A run joins the current group while the group's dense block (rows x
    span of knots) grows by no more than the run's own length plus ~8 entries
    (the cost of one more product).
    """
    groups: list[np.ndarray] = []
    current: list[int] = []
    g_lo = g_hi = 0
    lo, hi = lo.tolist(), hi.tolist()  # Python ints: this loop runs once per input row of every kernel
    for run in np.flatnonzero(keep).tolist():
        new_lo, new_hi = (min(g_lo, lo[run]), max(g_hi, hi[run])) if current else (lo[run], hi[run])
        if current and (len(current) + 1) * (new_hi - new_lo) > len(current) * (g_hi - g_lo) + (hi[run] - lo[run]) + 8:
            groups.append(np.asarray(current))
            current, new_lo, new_hi = [], lo[run], hi[run]
        current.append(run)
        g_lo, g_hi = new_lo, new_hi
    if current:
        groups.append(np.asarray(current))
    return groups


def _blur_rows(x: np.ndarray, rows: list[int], kernels: dict[int, RowKernel], table: np.ndarray,
               nonneg: bool) -> np.ndarray:
    """The inner loop: output rows `rows` (ascending) of the equirect `x` (H, W, C), as (len(rows), W, C) float64."""
    width, channels = x.shape[1], x.shape[2]
    freqs = width // 2 + 1
    chosen = [kernels[i] for i in rows]
    first = min(k.first_row for k in chosen)
    last = max(k.first_row + k.count for k in chosen)
    # float64 asked for: NumPy 2's FFT keeps float32 (complex64), NumPy 1 promotes to float64
    spectra = np.ascontiguousarray(np.fft.rfft(x[first:last].astype(np.float64, copy=False), axis=1),
                                   dtype=np.complex128)  # (R, W/2 + 1, C)
    as_real = spectra.view(np.float64)  # (R, W/2 + 1, 2C): re, im of each channel
    out_spectra = np.empty((len(rows), freqs, channels), dtype=np.complex128)
    batch = max(1, _KERNEL_SPECTRA_BYTES // (8 * freqs * max(k.count for k in chosen)))
    for b0 in range(0, len(chosen), batch):
        w_hat = _kernel_spectra(chosen[b0 : b0 + batch], table, width)
        start = 0
        for t, kern in enumerate(chosen[b0 : b0 + batch], start=b0):
            w = w_hat[start : start + kern.count]
            start += kern.count
            r = kern.first_row - first
            acc = np.einsum("rn,rnx->nx", w, as_real[r : r + kern.count])
            out_spectra[t] = acc.view(np.complex128) / w[:, 0].sum()
    out = np.fft.irfft(out_spectra, n=width, axis=1)
    if nonneg:
        np.maximum(out, 0.0, out=out)  # rounding of the transforms, ~1e-16 of the row's brightest pixel
    return out


def _chunk_rows(height: int, width: int, channels: int, theta: float) -> tuple[int, int]:
    """(rows per band of a chunk, input rows a cap spans): fixed by the image and theta only.

    A band has as many rows as a cap spans (so its input transforms are at
    most twice the rows it outputs), at least `_CHUNK_ROWS`, and no more than
    keeps its input spectra under `_CHUNK_SPECTRA_BYTES`.
    """
    span = min(height, int(math.ceil(2.0 * theta / (math.pi / height))) + 2)
    row_bytes = 2 * 16 * (width // 2 + 1) * channels  # complex128 spectra and their contiguous copy
    room = max(1, _CHUNK_SPECTRA_BYTES // row_bytes - span)
    return max(1, min(max(_CHUNK_ROWS, span), max(room, min(_CHUNK_ROWS, span)))), span


def _chunks(rows: np.ndarray, height: int, size: int) -> list[list[int]]:
    """The selected rows in fixed chunks: a band of `size` rows with its mirror image about the equator.

    A chunk's kernels are computed once for both halves; the boundaries
    depend on the image and theta only, never on the thread count.
    """
    selected = set(rows.tolist())
    chunks = []
    for start in range(0, (height + 1) // 2, size):
        north = range(start, min(start + size, (height + 1) // 2))
        south = sorted({height - 1 - i for i in north} - set(north))
        chunk = [i for i in list(north) + south if i in selected]
        if chunk:
            chunks.append(chunk)
    return chunks


def equirect_exact_filter(
    img: np.ndarray,
    alpha_deg: float,
    *,
    profile: Profile = UNIFORM,
    threads: int | None = None,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Blur an equirect with the continuous cap filter on its own grid (the "exact" method).

    Parameters
    ----------
    img : (H, W, C) ndarray of float16, float32 or float64
        Validated Blender-convention equirect (`cubefilt_core.geometry`); not
        modified. Computed in float64.
    alpha_deg : float
        Full cone opening angle in degrees, in (0, 180].
    profile : Profile, optional
        A validated lens profile (`cubefilt_core.profiles.check_profile`),
        applied as one kernel (`profile_kernel`). Default: the uniform disk.
    threads : int, optional
        Worker threads; the result does not depend on it. None: one below
        `_THREADS_FROM_WIDTH` columns, ``os.cpu_count()`` from there.
    where : (H, W) ndarray of bool, optional
        Output pixels to compute; the others keep the input's value, bit for bit.
    progress : callable, optional
        Called with the fraction done between chunks of rows; returning False
        raises `cubefilt_core.Cancelled`.

    Returns
    -------
    (H, W, C) ndarray, dtype of `img`
        ``B(t) = (1/|cap|) int_cap L`` at every (selected) pixel centre t.
        Rows whose caps lie inside their own pixels (`unchanged_rows`) are
        the input. Never negative where `img` is non-negative everywhere.
    """
    height, width = img.shape[:2]
    theta = math.radians(alpha_deg) / 2.0
    threads = _thread_count(threads, width)
    out = np.array(img, copy=True, order="C")
    report(progress, 0.0)
    wanted = np.ones(height, dtype=bool) if where is None else where.any(axis=1)
    rows = np.flatnonzero(wanted & ~unchanged_rows(height, width, theta))
    if rows.size == 0:
        report(progress, 1.0)
        return out
    nonneg = bool((img >= 0).all())
    chunks = _chunks(rows, height, _chunk_rows(height, width, img.shape[2], theta)[0])
    table = dirichlet(np.arange(1, min(_TABLE_KNOTS, width // 2 + 2)), width)
    table = np.concatenate([np.zeros((1, table.shape[1])), table])  # row k holds T_k

    def work(chunk: list[int]) -> np.ndarray:
        kernels: dict[int, RowKernel] = {}
        for i in chunk:
            mirror = height - 1 - i
            kernels[i] = (kernels[mirror].mirrored(height) if mirror in kernels
                          else profile_kernel(i, height, width, alpha_deg, profile))
        # the two bands separately: each reads only the input rows its caps reach
        bands = [sorted(i for i in chunk if 2 * i < height), sorted(i for i in chunk if 2 * i >= height)]
        bands = [band for band in bands if band]
        values = [_blur_rows(img, band, kernels, table, nonneg) for band in bands]
        return np.concatenate(values), [i for band in bands for i in band]

    def store(result: tuple[np.ndarray, list[int]]) -> None:
        values, ordered = result
        if where is None:
            out[ordered] = values
        else:
            out[ordered] = np.where(where[ordered][:, :, None], values, out[ordered])

    _run(work, store, chunks, threads, progress)
    return out


def _run(work: Callable, store: Callable, chunks: list, threads: int, progress: ProgressCallback | None) -> None:
    """``store(work(chunk))`` for every chunk, on `threads` threads, reporting progress after each."""
    total = len(chunks)
    if threads == 1 or total == 1:
        for n, chunk in enumerate(chunks):
            store(work(chunk))
            report(progress, (n + 1) / total)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futures = [pool.submit(work, chunk) for chunk in chunks]
        try:
            for n, fut in enumerate(futures):
                store(fut.result())
                report(progress, (n + 1) / total)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


#: Narrower images run on one thread by default: the kernels are assembled in
#: Python, under the GIL, and below this width a second thread costs more than
#: it saves (measured: docs/equirect.md, "Speed").
_THREADS_FROM_WIDTH = 2048


def _thread_count(threads: int | None, width: int) -> int:
    """The worker threads for an image `width` pixels wide (`threads` validated by the caller; None: the default)."""
    return 1 if threads is None and width < _THREADS_FROM_WIDTH else thread_count(threads)


def equirect_exact_values(
    img: np.ndarray, alpha_deg: float, rows: np.ndarray, cols: np.ndarray, *, profile: Profile = UNIFORM
) -> np.ndarray:
    """The continuous cap mean of an equirect at single pixels, in the pixel domain.

    The kernels of `equirect_exact_filter`, applied through box sums along
    the rows: ``T_k`` is the DFT of the box |m| <= k - 1, so each coefficient
    multiplies ``P[j + k] - P[j - k + 1]`` of its input row's float64 prefix
    sum P (continued periodically), and a whole ring the row's total. The
    cost per pixel is its kernel's coefficient count (no transforms, nothing
    per footprint pixel), so a few hundred pixels are cheap whatever alpha
    (the self-check of ``auto``). Input rows are visited in blocks of
    `_VALUES_ROWS`, each prefix sum computed once.

    Parameters
    ----------
    img : (H, W, C) ndarray of float
    alpha_deg : float
        Full cone angle in degrees, in (0, 180].
    rows, cols : (M,) ndarray of int
        Output pixels.
    profile : Profile, optional
        A lens profile, as in `equirect_exact_filter`.

    Returns
    -------
    (M, C) ndarray of float64
    """
    height, width, channels = img.shape
    theta = math.radians(alpha_deg) / 2.0
    rows = np.asarray(rows, dtype=np.int64).reshape(-1)
    cols = np.asarray(cols, dtype=np.int64).reshape(-1)
    sums = np.zeros((rows.size, channels))
    same = unchanged_rows(height, width, theta)
    kernels = {i: profile_kernel(i, height, width, alpha_deg, profile) for i in np.unique(rows[~same[rows]]).tolist()}
    pixels = {i: np.flatnonzero(rows == i) for i in kernels}
    buffer = np.zeros((min(height, _VALUES_ROWS), width + 1, channels))  # one block's prefix sums, reused
    for start in range(0, height, _VALUES_ROWS):
        stop = min(height, start + _VALUES_ROWS)
        touching = [i for i, k in kernels.items() if k.first_row < stop and k.first_row + k.count > start]
        if not touching:
            continue
        prefix = buffer[: stop - start]
        np.cumsum(img[start:stop], axis=1, dtype=np.float64, out=prefix[:, 1:])
        totals = prefix[:, -1]  # (rows, C)
        for i in touching:
            kern = kernels[i]
            ring = kern.ring[max(0, start - kern.first_row) : stop - kern.first_row]
            whole = ring @ totals[max(0, kern.first_row - start) : max(0, kern.first_row - start) + ring.size]
            absolute = kern.first_row + kern.rows
            pick = (absolute >= start) & (absolute < stop)
            block_rows, knots, values = absolute[pick] - start, kern.knots[pick], kern.values[pick]
            for p in pixels[i].tolist():
                # P continued periodically, P(c + qW) = P(c) + q total; the box |m| <= k - 1 is [j - k + 1, j + k)
                q_hi, c_hi = np.divmod(cols[p] + knots, width)
                q_lo, c_lo = np.divmod(cols[p] - knots + 1, width)
                boxes = (prefix[block_rows, c_hi] - prefix[block_rows, c_lo]
                         + (q_hi - q_lo)[:, None] * totals[block_rows])
                sums[p] += values @ boxes + whole
    out = img[rows, cols].astype(np.float64)
    for i, kern in kernels.items():
        out[pixels[i]] = sums[pixels[i]] / kern.weight(width)
    return out


#: Input rows whose prefix sums `equirect_exact_values` holds at once.
_VALUES_ROWS = 128


def peak_bytes(height: int, width: int, channels: int, alpha_deg: float, itemsize: int, threads: int) -> float:
    """Memory `equirect_exact_filter` allocates on top of its input at its peak, in bytes.

    The output (input dtype), the Dirichlet table, and per worker one chunk
    (`_chunk_rows`): its input rows' spectra (complex128, with their
    contiguous copy), its output rows' spectra, a batch of kernel spectra
    (`_KERNEL_SPECTRA_BYTES`) and its float64 output rows with the merge into
    the output.
    """
    theta = math.radians(alpha_deg) / 2.0
    freqs = width // 2 + 1
    band, span = _chunk_rows(height, width, channels, theta)
    chunk = 2 * band  # a band and its mirror, one after the other
    table = 8.0 * min(_TABLE_KNOTS, width // 2 + 2) * freqs
    per_chunk = (16.0 * 2 * (band + span) * freqs * channels  # one band's input spectra and their copy
                 + 16.0 * chunk * freqs * channels  # output spectra
                 + max(min(_KERNEL_SPECTRA_BYTES, 8.0 * chunk * span * freqs), 8.0 * span * freqs)
                 + 8.0 * chunk * width * channels * 2)  # output rows and the where-merge
    return float(height) * width * channels * itemsize + table + max(1, threads) * per_chunk
