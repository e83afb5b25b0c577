"""BlurJob: stages on a worker thread, results in order, cancellation, errors."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.job import BlurJob


def test_stages_run_in_order_and_match_the_direct_call():
    img = np.random.default_rng(0).uniform(size=(16, 32, 3)).astype(np.float32)
    job = BlurJob([
        ("preview", lambda p: cf.blur_equirect(img[::2, ::2], 30.0, "exact", progress=p)),
        ("final", lambda p: cf.blur_equirect(img, 30.0, "exact", progress=p)),
    ]).start()
    assert job.wait(60)
    results = job.take_results()
    assert [name for name, _ in results] == ["preview", "final"]
    np.testing.assert_array_equal(results[1][1], cf.blur_equirect(img, 30.0, "exact"))
    assert job.fraction == 1.0 and job.stage == "done" and job.error is None
    assert job.take_results() == []


def test_cancel_stops_within_a_progress_step():
    started, release = threading.Event(), threading.Event()
    steps = []

    def slow(progress):
        for i in range(1000):
            steps.append(i)
            if progress(i / 1000) is False:
                raise cf.Cancelled("stop")
            started.set()
            release.wait(0.01)
        return "never"

    job = BlurJob([("final", slow)]).start()
    assert started.wait(10)
    job.cancel()
    assert job.wait(10) and job.cancelled
    assert job.take_results() == [] and job.error is None
    assert len(steps) < 1000


def test_errors_reach_the_caller():
    def broken(progress):
        raise ValueError("bad pixels")

    job = BlurJob([("final", broken)]).start()
    job.wait(10)
    assert isinstance(job.error, ValueError) and job.take_results() == []
    with pytest.raises(ValueError, match="at least one stage"):
        BlurJob([])
