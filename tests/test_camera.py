"""The camera as plain numbers: its frame on the window plane, its axes, its blur, its JSON file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cubefilt_core.camera import Camera, euler_xyz_matrix, load_camera
from cubefilt_core.errors import InvalidCubeError
from cubefilt_core.lens import camera_coc_angle_deg

IDENTITY = np.eye(3)


def test_the_default_frame_spans_the_sensor_width_over_the_lens():
    # Blender's default camera: 50 mm on a 36 mm sensor, 1920 x 1080: a horizontal field of 2 atan(18 / 50)
    cam = Camera(IDENTITY)
    x0, x1, y0, y1 = cam.window()
    assert math.degrees(2 * math.atan(x1)) == pytest.approx(39.5978, abs=1e-4)
    assert (x0, y0) == (-x1, -y1)
    assert (y1 - y0) / (x1 - x0) == pytest.approx(1080 / 1920)
    assert cam.pixel_size() == pytest.approx(0.72 / 1920)


def test_auto_fit_puts_the_sensor_width_on_the_longer_side():
    portrait = Camera(IDENTITY, resolution_x=1080, resolution_y=1920)
    x0, x1, y0, y1 = portrait.window()
    assert y1 - y0 == pytest.approx(36 / 50) and x1 - x0 == pytest.approx(36 / 50 * 1080 / 1920)
    vertical = Camera(IDENTITY, sensor_fit="VERTICAL", sensor_height_mm=24.0)
    x0, x1, y0, y1 = vertical.window()
    assert y1 - y0 == pytest.approx(24 / 50) and x1 - x0 == pytest.approx(24 / 50 * 1920 / 1080)
    # pixel aspect: 2:1 pixels make a 1000 x 1000 render twice as wide as it is tall
    wide = Camera(IDENTITY, resolution_x=1000, resolution_y=1000, pixel_aspect_x=2.0)
    x0, x1, y0, y1 = wide.window()
    assert (x1 - x0) / (y1 - y0) == pytest.approx(2.0)


def test_shift_moves_the_frame_by_the_fitted_sensor_dimension():
    base = Camera(IDENTITY).window()
    shifted = Camera(IDENTITY, shift_x=0.1, shift_y=-0.25).window()
    np.testing.assert_allclose(np.subtract(shifted, base), [0.1 * 0.72, 0.1 * 0.72, -0.25 * 0.72, -0.25 * 0.72])


def test_axes_follow_blender_rotations():
    # rotation (90, 0, 0): the camera looks along +Y with +Z up; then turned 90 degrees about Z: along -X
    right, up, forward = Camera(euler_xyz_matrix((90, 0, 0))).axes
    np.testing.assert_allclose([right, up, forward], [[1, 0, 0], [0, 0, 1], [0, 1, 0]], atol=1e-15)
    right, up, forward = Camera(euler_xyz_matrix((90, 0, 90))).axes
    np.testing.assert_allclose([right, up, forward], [[0, 1, 0], [0, 0, 1], [-1, 0, 0]], atol=1e-15)


def test_the_blur_on_the_axis_is_cycles_coc_angle():
    cam = Camera(IDENTITY, lens_mm=24, fstop=1.4, focus_distance=0.3, blades=6, ratio=1.6)
    assert cam.alpha_deg == pytest.approx(camera_coc_angle_deg(24, 1.4, 0.3), rel=1e-14)
    assert cam.aperture_radius == pytest.approx(0.024 / 2.8)
    assert cam.describe() == "24 mm f/1.4, 6 blades, ratio 1.6"


def test_a_camera_file_reads_back_and_bad_values_are_named(tmp_path):
    cam = Camera(euler_xyz_matrix((80, 5, 200)), lens_mm=100, fstop=2, focus_distance=1, blades=5,
                 blade_rotation_deg=12, shift_x=0.05, sensor_fit="VERTICAL")
    path = tmp_path / "camera.json"
    path.write_text(json.dumps(cam.to_dict()))
    back = load_camera(path)
    np.testing.assert_allclose(back.rotation, cam.rotation, atol=1e-15)
    assert back.window() == pytest.approx(cam.window()) and back.alpha_deg == cam.alpha_deg
    path.write_text(json.dumps({"rotation_euler_deg": [90, 0, 0], "lens_mm": 35}))
    assert load_camera(path).lens_mm == 35.0
    for values, words in [({"rotation_euler_deg": [90, 0, 0], "focal": 35}, "unknown camera value"),
                          ({"lens_mm": 35}, "needs rotation"),
                          ({"rotation_euler_deg": [90, 0]}, "three angles"),
                          ({"rotation_euler_deg": [90, 0, 0], "fstop": 0}, "fstop"),
                          ({"rotation_euler_deg": [90, 0, 0], "sensor_fit": "WIDE"}, "sensor_fit"),
                          ({"rotation_euler_deg": [90, 0, 0], "type": "ORTHO"}, "type"),
                          ({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 0]]}, "singular")]:
        path.write_text(json.dumps(values))
        with pytest.raises(InvalidCubeError, match=words):
            load_camera(path)
    path.write_text("{not json")
    with pytest.raises(InvalidCubeError, match="cannot read the camera file"):
        load_camera(path)
