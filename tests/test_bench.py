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
    # both samples take the setup time alone: the slope is lost in it, and the line says "10 s, run it whole";
    # charged per texel, the big sample bounds a 2048 cube at hours, so it is extrapolated instead
    monkeypatch.setattr(bench, "_timed", lambda faces, alpha, method, options, where=None: (None, 10.0))
    predicted, too_slow = bench._predicted_seconds(_cube(2048), 10.0, "angular", {}, budget_s=60.0)
    assert predicted == 10.0 and too_slow
    # a 64 cube with the same samples: bounded by 10 s x 24576 / 9216 texels = 27 s, inside the budget: whole
    assert not bench._predicted_seconds(_cube(64), 10.0, "angular", {}, budget_s=60.0)[1]
