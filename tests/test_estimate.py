"""The estimate before the click (`cubefilt_core.service.estimate`): what it depends on, not how fast this machine is.

Its seconds are a model fitted to measured runs (docs/blender.md, "Before the click"); timings are not
asserted here (they belong to benchmarks). What is: the cases it refuses, how it grows with the work, the
bound for Scope Background, that its memory includes the core's own estimate, and the calibration.
"""

from __future__ import annotations

import pytest

from cubefilt_core import memory
from cubefilt_core.planner import plan_equirect_blur
from cubefilt_core.service import request as rq
from cubefilt_core.service.estimate import SpeedCalibration, estimate_blur, half_resolution_error


def request(width: int, alpha: float = 4.0, method: str = "AUTO", scope: str = "ALL", resolution: int = 0,
            region=None) -> rq.BlurRequest:
    return rq.prepare_request(alpha, method=method, scope=scope, resolution=resolution, source_name="sky.exr",
                              source_size=(width, width // 2), region=region)


def seconds(width: int, **kwargs) -> float:
    return estimate_blur(request(width, **kwargs), (width, width // 2)).seconds


@pytest.mark.parametrize("method", ["ANGULAR", "BLOCK", "IMITATION"])
def test_the_cube_methods_are_not_estimated(method):
    assert estimate_blur(request(1024, method=method), (1024, 512)) is None


def test_more_pixels_and_a_wider_cap_cost_more():
    for width in (1024, 2048, 4096):
        assert seconds(2 * width, method="EXACT") > 3.5 * seconds(width, method="EXACT")
    for alpha in (2.0, 5.0, 15.0, 40.0):
        assert seconds(2048, alpha=2 * alpha, method="EXACT") > seconds(2048, alpha=alpha, method="EXACT")


def test_half_of_an_8k_image_is_several_times_cheaper():
    full = seconds(8192, alpha=4.0)
    half = seconds(8192, alpha=4.0, resolution=4096)
    assert half < full / 2
    # the source is still read, hashed and handed over at its full size: more than a plain 4K blur
    assert half > seconds(4096, alpha=4.0)


def test_auto_working_below_the_width_costs_less_than_exact():
    assert seconds(4096, alpha=40.0) < seconds(4096, alpha=40.0, method="EXACT") / 3


def test_background_without_the_camera_s_region_is_an_upper_bound():
    whole = estimate_blur(request(4096, scope="BACKGROUND"), (4096, 2048))
    assert whole.upper_bound
    region = (((0.0, 1.0, 0.0), 35.0),)
    seen = estimate_blur(request(4096, scope="BACKGROUND", region=region), (4096, 2048))
    assert not seen.upper_bound and seen.seconds < whole.seconds
    assert not estimate_blur(request(4096, scope="ALL"), (4096, 2048)).upper_bound


def test_its_memory_holds_the_core_s_estimate_and_the_add_on_s_copies():
    for width, alpha in ((1024, 20.0), (8192, 4.0)):
        req = request(width, alpha=alpha)
        core = memory.estimate_peak_bytes((width // 2, width, 3), "auto", alpha, tolerance=req.tolerance)
        total = estimate_blur(req, (width, width // 2)).peak_bytes
        assert total >= core + 2 * width * (width // 2) * 3 * 4


def test_the_error_half_the_width_adds_follows_the_planner_s_law():
    # the planner works at half the width exactly where that error is within the tolerance asked for
    for width in (2048, 8192):
        for alpha in (0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 10.0, 20.0):
            req = request(width, alpha=alpha)
            plan = plan_equirect_blur(width, alpha, req.tolerance)
            error = half_resolution_error(req)
            if abs(error / req.tolerance - 1.0) > 0.02:  # away from the boundary itself
                assert (error <= req.tolerance) == (plan.work_size <= width // 2), (width, alpha, error)
    assert half_resolution_error(request(8192, alpha=10.0)) < half_resolution_error(request(8192, alpha=4.0))
    assert half_resolution_error(request(8192, alpha=0.3)) > 0.02  # 7 pixels across: every pixel counts


def test_calibration_learns_this_machine_s_speed():
    speed = SpeedCalibration()
    assert speed.scale(10.0) == 10.0
    speed.update(estimated_seconds=4.0, measured_seconds=2.0)  # twice as fast as the measured machine
    assert speed.scale(10.0) == pytest.approx(5.0)
    speed.update(4.0, 0.0)  # no measurement: kept
    assert speed.scale(10.0) == pytest.approx(5.0)
    speed.update(1.0, 1e6)
    assert speed.scale(1.0) == 20.0  # clamped


def test_the_camera_s_own_lens_costs_the_grid_its_engine_computes():
    import numpy as np

    from cubefilt_core.camera import Camera, euler_xyz_matrix
    from cubefilt_core.service.estimate import estimate_camera_blur
    from cubefilt_core.thin_lens import blur_for_camera
    from cubefilt_core.window_grid import grid_layout

    wide = Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=24, fstop=1.4, focus_distance=0.3, resolution_x=150,
                  resolution_y=100)
    long = Camera(euler_xyz_matrix((90, 0, 30)), lens_mm=100, fstop=2, focus_distance=1.0, resolution_x=150,
                  resolution_y=100)
    # the layout is the grid the engine computes, read from the camera alone
    sky = np.random.default_rng(0).random((128, 256, 3)).astype(np.float32)
    _, info = blur_for_camera(sky, wide, outside="source", return_info=True)
    layout = grid_layout(wide, 256)
    assert info.grid_shape == (layout.ny, layout.nx) and info.spacing == pytest.approx(layout.spacing)
    # a wider frame and a finer source are more nodes: more time and memory
    costs = [estimate_camera_blur(cam, w, w * w // 2) for cam, w in ((long, 1024), (wide, 1024), (wide, 4096))]
    assert costs[0].seconds < costs[1].seconds < costs[2].seconds
    assert costs[0].peak_bytes < costs[1].peak_bytes < costs[2].peak_bytes


def test_a_bake_costs_its_images():
    from cubefilt_core.service.estimate import BlurEstimate, estimate_bake

    bake = estimate_bake(48, BlurEstimate(1.25, 10**8), 2048, upper_bound=True)
    assert (bake.images, bake.seconds, bake.disk_bytes, bake.upper_bound) == (48, 60.0, 48 * 2048 * 1024 * 12, True)
    # with a camera plate per image: its pixels in 16-bit floats, 6 bytes each
    assert estimate_bake(48, BlurEstimate(1.25, 10**8), 2048, plate_pixels=10**6).disk_bytes == bake.disk_bytes + \
        48 * 6 * 10**6


def test_a_bake_s_plate_is_its_grid_where_the_camera_gets_one():
    import numpy as np

    from cubefilt_core.camera import Camera
    from cubefilt_core.service.estimate import camera_plate_pixels
    from cubefilt_core.thin_lens import blur_for_camera

    near = Camera(np.eye(3), lens_mm=50.0, focus_distance=0.5, fstop=2.0, resolution_x=150, resolution_y=100)
    far_out = Camera(np.eye(3), lens_mm=50.0, focus_distance=0.02, fstop=0.5, resolution_x=150, resolution_y=100)
    sky = np.ones((512, 1024, 3), np.float32)
    plate = blur_for_camera(sky, near, plate=True, return_info=True)[1].plate
    assert camera_plate_pixels(near, 1024) == plate.pixels.shape[0] * plate.pixels.shape[1] > 0
    assert camera_plate_pixels(far_out, 1024) == 0  # the round cap everywhere: no plate
