"""The window grid's 2-D convolution: float64 FFTs, in bands of rows where the grid is large.

`cubefilt_core.window_grid` convolves the source read on its nodes with the
aperture's cell weights ('valid' part only). One FFT of a 960 x 540 frame's
grid (1241 x 2097 nodes) took the camera path's peak to 201 MiB; bands of
about `BAND_NODES` nodes (overlap-save: each band carries the kernel's rows
beyond it) took it to 85 MiB in the same time, and bands on both cores to
101 MiB in three quarters of it (docs/camera.md, "Speed and memory").
"""

from __future__ import annotations

import numpy as np

from ._validate import for_each, thread_count

__all__ = ["BAND_NODES", "BAND_THREADS", "fast_length", "valid_convolution"]

#: Nodes of one band's FFT (2^19: 4 MiB a float64 array). Measured on the 960 x 540 frame above, one thread:
#: 2^20 nodes 113 MiB, 2^19 85 MiB, 2^18 71 MiB and slower (0.8-1.0 s against 0.7 s end to end); two threads
#: of 2^19 take 16 MiB more and 0.1 s less (docs/camera.md).
BAND_NODES = 1 << 19

#: Bands transformed at once, at most: each holds 16-20 MiB of FFTs. A 1300 x 2200 grid took 55 MiB on one
#: thread in 0.55 s, 75 MiB on two in 0.34 s, 116 MiB on four in 0.28 s, 201 MiB on sixteen (more than one FFT
#: of the whole grid) in 0.68 s (a review's `/tmp` script on this 2-core machine).
BAND_THREADS = 2


def fast_length(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n (a length pocketfft transforms fast)."""
    best = 1 << max(n - 1, 1).bit_length()
    p5 = 1
    while p5 < 2 * n:
        p35 = p5
        while p35 < 2 * n:
            length = p35
            while length < n:
                length *= 2
            best = min(best, length)
            p35 *= 3
        p5 *= 5
    return best


def valid_convolution(values: np.ndarray, kernel: np.ndarray, band_nodes: int = BAND_NODES,
                      threads: int | None = None) -> np.ndarray:
    """The 'valid' 2-D convolution of (Y, X, C) `values` with (Ky, Kx) `kernel`, per channel, float64 FFTs.

    Returns (Y - Ky + 1, X - Kx + 1, C) in `values`' dtype, clamped at 0 (the FFT's rounding around a dark
    sky). Each channel is transformed as float64 (NumPy 2 would transform float32 in single precision), in
    bands of output rows whose FFTs hold about `band_nodes` nodes (overlap-save; one band where it fits).
    The channels' bands go to `threads` worker threads (None: every core; pocketfft releases the GIL), at most
    `BAND_THREADS`, each band's FFTs in memory of their own.
    """
    ky, kx = kernel.shape[0] - 1, kernel.shape[1] - 1
    ny, nx = values.shape[0] - ky, values.shape[1] - kx
    fx = fast_length(values.shape[1])
    fy = fast_length(values.shape[0])
    if fy * fx > band_nodes:  # bands: the FFT a band of rows and the kernel's rows beyond it need
        fy = min(fy, fast_length(max(band_nodes // fx, 2 * ky + 1)))
    rows = fy - ky  # output rows a band gives: a circular convolution of length fy is exact past its first ky
    spectrum = np.fft.rfft2(kernel, (fy, fx))
    out = np.empty((ny, nx, values.shape[2]), dtype=values.dtype)

    def band(job: tuple[int, int]) -> None:
        c, r0 = job
        r1 = min(ny, r0 + rows)
        transform = np.fft.rfft2(values[r0:r1 + ky, :, c].astype(np.float64), (fy, fx))
        transform *= spectrum
        full = np.fft.irfft2(transform, (fy, fx))
        del transform
        np.maximum(full[ky:ky + r1 - r0, kx:kx + nx], 0.0, out=out[r0:r1, :, c], casting="same_kind")

    jobs = [(c, r0) for c in range(values.shape[2]) for r0 in range(0, ny, rows)]
    for_each(band, jobs, min(thread_count(threads), BAND_THREADS))
    return out
