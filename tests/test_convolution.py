"""The window grid's FFT convolution (`cubefilt_core._convolution`) against a direct sum, in one band or many."""

from __future__ import annotations

import numpy as np
import pytest

from cubefilt_core._convolution import fast_length, valid_convolution


def direct(values: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """out[i, j] = sum over (a, b) of kernel[a, b] values[i + Ky - 1 - a, j + Kx - 1 - b], in float64."""
    ky, kx = kernel.shape[0] - 1, kernel.shape[1] - 1
    ny, nx = values.shape[0] - ky, values.shape[1] - kx
    out = np.zeros((ny, nx, values.shape[2]))
    for a in range(ky + 1):
        for b in range(kx + 1):
            out += kernel[a, b] * values[ky - a:ky - a + ny, kx - b:kx - b + nx].astype(np.float64)
    return out


@pytest.mark.parametrize("band_nodes", [1 << 19, 1200, 64], ids=["one band", "bands of 24 rows", "bands of 9 rows"])
def test_the_valid_convolution_is_the_direct_sum_in_any_banding(band_nodes):
    rng = np.random.default_rng(3)
    values = rng.random((53, 37, 3)).astype(np.float32) ** 4
    values[20, 11] = (1e5, 1e-3, 0.0)  # a sun beside a night
    kernel = rng.random((7, 5))
    kernel /= kernel.sum()
    out = valid_convolution(values, kernel, band_nodes, threads=1)
    expected = direct(values, kernel)
    assert out.shape == (47, 33, 3) and out.dtype == np.float32 and (out >= 0).all()
    np.testing.assert_allclose(out, expected, rtol=2e-6, atol=1e-10 * 1e5)
    # bands on threads (more than there are bands, for one band): each band the same FFTs, bit for bit
    np.testing.assert_array_equal(valid_convolution(values, kernel, band_nodes, threads=4), out)


def test_fast_lengths_are_5_smooth_and_the_shortest():
    def smooth(n):
        for p in (2, 3, 5):
            while n % p == 0:
                n //= p
        return n == 1

    for n in (1, 2, 7, 97, 1241, 2097):
        length = fast_length(n)
        assert length >= n and smooth(length) and not any(smooth(m) for m in range(n, length))
