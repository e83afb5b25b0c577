"""The benchmark's choice between a whole run and an extrapolation (`bench._predicted_seconds`), on fake timings."""

from __future__ import annotations

import numpy as np

from cubefilt_core import bench


def _cube(n: int) -> np.ndarray:
    """A (6, n, n, 3) cube that takes no memory: the prediction reads only its shape."""
    return np.broadcast_to(np.zeros(1, dtype=np.float32), (6, n, n, 3))


def test_a_per_texel_cost_is_extrapolated_linearly(monkeypatch):
    # 1 ms of setup plus 1 microsecond per texel: the prediction is the line through the two samples
    monkeypatch.setattr(bench, "_timed", lambda faces, alpha, method, options, where=None:
                        (None, 1e-3 + 1e-6 * int(where.sum())))
    predicted, too_slow = bench._predicted_seconds(_cube(64), 15.0, "exact", {}, budget_s=60.0)
    assert np.isclose(predicted, 1e-3 + 1e-6 * 6 * 64 * 64) and not too_slow
    predicted, too_slow = bench._predicted_seconds(_cube(4096), 15.0, "exact", {}, budget_s=60.0)
    assert np.isclose(predicted, 1e-3 + 1e-6 * 6 * 4096 * 4096) and too_slow  # 100 s


def test_a_setup_dominated_sample_does_not_send_a_huge_cube_whole(monkeypatch):
    # every sample takes the setup time alone: the slope is lost in it, and the line says "10 s, run it whole";
    # charged per texel, the big sample bounds a 2048 cube at hours, so it is extrapolated instead
    monkeypatch.setattr(bench, "_timed", lambda faces, alpha, method, options, where=None: (None, 10.0))
    predicted, too_slow = bench._predicted_seconds(_cube(2048), 10.0, "angular", {}, budget_s=60.0)
    assert predicted == 10.0 and too_slow
    # a 64 cube with the same samples (the larger one is the whole cube): 10 s, inside the budget: whole
    assert not bench._predicted_seconds(_cube(64), 10.0, "angular", {}, budget_s=60.0)[1]


def test_a_slope_lost_in_the_setup_is_measured_on_a_larger_sample(monkeypatch):
    # 30 s of setup with noise that makes the 36-block sample no slower than the 4-block one; 1e-4 s per texel
    times = []

    def timed(faces, alpha, method, options, where=None):
        texels = int(where.sum())
        times.append(texels)
        return None, 30.0 + (1e-4 * texels if texels > 36 * 256 else 0.0)

    monkeypatch.setattr(bench, "_timed", timed)
    predicted, too_slow = bench._predicted_seconds(_cube(2048), 10.0, "angular", {}, budget_s=60.0)
    assert times == [4 * 256, 36 * 256, 324 * 256]
    per_texel = 1e-4 * 324 * 256 / (324 * 256 - 4 * 256)
    assert np.isclose(predicted, 30.0 + per_texel * (6 * 2048 * 2048 - 4 * 256)) and too_slow
