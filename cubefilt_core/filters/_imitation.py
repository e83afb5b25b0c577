"""ИР, blur imitation (paper section on ИР): a stationary per-face blur, blended.

Each face, padded from its neighbours so the blur sees across the seams, is
convolved with one fixed disk; the result is blended with the source per texel,

    r = c * blurred + (1 - c) * source,
    c(x, y) = (1 / sqrt(3)) * sqrt(0.5^2 + (x - 0.5)^2 + (y - 0.5)^2),

x, y in [0, 1] across the face (texel centres), so c runs from 0.289 at a face
centre to 0.5 at the corners, as the paper writes it.

The paper does not give the disk's radius. We use the disk the cone subtends at
the face centre, ``r = (N / 2) tan(alpha / 2)`` texels, capped at 2 N (beyond
that the stationary approximation is meaningless anyway; at alpha = 180 the
cone subtends the whole plane). The disk kernel is anti-aliased (the coverage of
each kernel texel by the disk, 8 x 8 sub-samples) and normalised to sum 1, so a
constant stays a constant, and it is symmetric under the cube's 90-degree
rotations and flips.
"""

from __future__ import annotations

import math

import numpy as np

from .._resampling import pad_faces
from ..progress import ProgressCallback, report

_KERNEL_SUBSAMPLES = 8


def imitation_radius(n: int, alpha_deg: float) -> float:
    """Disk radius in texels: (N / 2) tan(alpha / 2), capped at 2 N."""
    theta = math.radians(alpha_deg) / 2.0
    if theta >= math.pi / 2:
        return 2.0 * n
    return min(n / 2.0 * math.tan(theta), 2.0 * n)


def disk_kernel(radius: float) -> np.ndarray:
    """Normalised anti-aliased disk of the given radius in texels.

    Returns
    -------
    (2 R + 1, 2 R + 1) ndarray of float64, R = ceil(radius - 0.5), summing to 1.
    """
    half = max(0, math.ceil(radius - 0.5))
    sub = (np.arange(_KERNEL_SUBSAMPLES) + 0.5) / _KERNEL_SUBSAMPLES - 0.5
    offsets = (np.arange(-half, half + 1)[:, None] + sub[None, :]).reshape(-1)
    inside = (offsets[:, None] ** 2 + offsets[None, :] ** 2) <= max(radius, 0.5) ** 2
    m = 2 * half + 1
    coverage = inside.reshape(m, _KERNEL_SUBSAMPLES, m, _KERNEL_SUBSAMPLES).mean(axis=(1, 3))
    return coverage / coverage.sum()


def blend_weights(n: int) -> np.ndarray:
    """The paper's per-texel blend factor c(x, y) for a face of size n.

    Returns
    -------
    (n, n) ndarray of float64, 0.289 near the centre to 0.5 at the corners.
    """
    x = (np.arange(n, dtype=np.float64) + 0.5) / n - 0.5
    return np.sqrt(0.25 + x[:, None] ** 2 + x[None, :] ** 2) / math.sqrt(3.0)


def _convolve_valid(padded: np.ndarray, kernel: np.ndarray, n: int) -> np.ndarray:
    """Convolve a padded (M, M, C) face with a (K, K) kernel, keep the centre (n, n, C)."""
    m = padded.shape[0]
    k = kernel.shape[0]
    size = m + k - 1
    spectrum = np.fft.rfft2(padded, s=(size, size), axes=(0, 1))
    spectrum *= np.fft.rfft2(kernel, s=(size, size))[:, :, None]
    full = np.fft.irfft2(spectrum, s=(size, size), axes=(0, 1))
    start = (size - n) // 2
    return full[start : start + n, start : start + n]


def imitation_filter(
    faces: np.ndarray,
    alpha_deg: float,
    *,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
) -> np.ndarray:
    """Blur-imitation (ИР) filter of a cube map.

    The cube filter interface of `cubefilt_core.filters` (faces, alpha_deg,
    where, progress; a new float64 cube): `where` selects the texels kept
    from the convolution, which runs over whole faces.
    """
    n = faces.shape[1]
    kernel = disk_kernel(imitation_radius(n, alpha_deg))
    half = kernel.shape[0] // 2
    padded = pad_faces(faces, half)
    c = blend_weights(n)[:, :, None]
    out = np.empty_like(faces)
    for f in range(6):
        blurred = _convolve_valid(padded[f], kernel, n)
        out[f] = c * blurred + (1.0 - c) * faces[f]
        report(progress, (f + 1) / 6)
    # an FFT convolution can leave rounding-level negatives around zero pixels
    out = np.where(faces.min() >= 0, np.maximum(out, 0.0), out)
    if where is not None:
        out = np.where(where[..., None], out, faces)
    return out


def peak_bytes(n: int, channels: int, alpha_deg: float) -> float:
    """Peak bytes `imitation_filter` allocates on top of its float64 input, face size n.

    The output, the padded faces and the FFT buffers of the disk convolution.
    """
    f64 = 8.0 * channels * 6 * n * n
    half = max(0, math.ceil(imitation_radius(n, alpha_deg) - 0.5))  # the disk kernel's half-width
    padded = 6.0 * (n + 2 * half) ** 2 * channels * 8
    size = n + 4 * half
    fft = float(size) ** 2 * channels * 8
    return 2 * f64 + 3.5 * (padded + fft)
