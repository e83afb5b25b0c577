"""BlurJob: `Stage`s on a worker thread, results in order, cancellation, errors."""

from __future__ import annotations

import time

import numpy as np

import cubefilt_core as cf
from cubefilt_core.service.job import BlurJob, Stage
from cubefilt_core.service.request import BlurOptions, reduce_to_width


def sky() -> np.ndarray:
    return np.random.default_rng(0).uniform(size=(16, 32, 3)).astype(np.float32)


def test_stages_run_in_order_and_match_the_direct_call():
    img = sky()
    exact = BlurOptions(30.0, "exact")
    job = BlurJob(img, [Stage("preview", 16, exact), Stage("final", 32, exact._replace(method="auto"))]).start()
    assert job.wait(60)
    results = job.take_results()
    assert [name for name, _ in results] == ["preview", "final"]
    np.testing.assert_array_equal(results[0][1][0], cf.blur_equirect(reduce_to_width(img, 16), 30.0, "exact"))
    np.testing.assert_array_equal(results[1][1][0], cf.blur_equirect(img, 30.0, "auto"))
    assert results[1][1][1].grid == "equirect"
    assert job.fraction == 1.0 and job.stage == "done" and job.error is None
    assert job.take_results() == []


def test_cancel_stops_within_a_progress_step():
    img = np.tile(sky(), (32, 32, 1))  # 512 x 1024 through a cube by ФУМ: seconds of work
    job = BlurJob(img, [Stage("final", 1024, BlurOptions(30.0, "angular"))]).start()
    time.sleep(0.3)
    start = time.perf_counter()
    job.cancel()
    assert job.wait(10) and job.cancelled
    assert time.perf_counter() - start < 5.0
    assert job.take_results() == [] and job.error is None


def test_errors_reach_the_caller():
    job = BlurJob(sky(), [Stage("final", 32, BlurOptions(200.0, "exact"))]).start()
    job.wait(10)
    assert isinstance(job.error, cf.InvalidCubeError) and job.take_results() == []
    assert "alpha_deg must be in (0, 180]" in str(job.error)


def test_a_job_without_stages_is_done_when_it_starts():
    job = BlurJob(sky(), []).start()
    assert job.wait(10) and job.stage == "done" and job.fraction == 1.0 and job.take_results() == []
