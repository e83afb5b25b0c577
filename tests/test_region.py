"""Regions (unions of cones): containment, the camera's view, blur_equirect(where=)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core import region as rg
from cubefilt_core.geometry import equirect_directions


def perspective_corners(forward, up, fov_x_deg, aspect):
    """Frame corners of a pinhole camera, written from the pinhole model directly."""
    forward = np.asarray(forward, float) / np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    hx = math.tan(math.radians(fov_x_deg) / 2)
    hy = hx / aspect
    return np.array([forward + sx * hx * right + sy * hy * true_up for sx in (-1, 1) for sy in (-1, 1)])


def test_frustum_cone_holds_every_ray_of_the_frame():
    rng = np.random.default_rng(3)
    for _ in range(20):
        forward = rng.normal(size=3)
        up = rng.normal(size=3)
        fov, aspect = rng.uniform(10, 150), rng.uniform(0.5, 2.5)
        corners = perspective_corners(forward, up, fov, aspect)
        axis, half = rg.frustum_cone(corners)
        # every ray through the frame: bilinear mixes of the corner rays (the image plane)
        a, b = rng.uniform(size=(2, 500, 1))
        rays = (1 - a) * ((1 - b) * corners[0] + b * corners[1]) + a * ((1 - b) * corners[2] + b * corners[3])
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        angles = np.degrees(np.arccos(np.clip(rays @ axis, -1, 1)))
        assert angles.max() <= half + 1e-9
        # and it is tight: the corners reach it
        corner_angles = np.degrees(np.arccos(np.clip(corners @ axis / np.linalg.norm(corners, axis=1), -1, 1)))
        assert corner_angles.max() == pytest.approx(half, abs=1e-9)


def test_symmetric_frustum_closed_form():
    # a 90 x 90 degree frame: the corner is atan(sqrt(2)) from the axis
    axis, half = rg.frustum_cone(perspective_corners((0, 1, 0), (0, 0, 1), 90.0, 1.0))
    np.testing.assert_allclose(axis, [0, 1, 0], atol=1e-12)
    assert half == pytest.approx(math.degrees(math.atan(math.sqrt(2))))


def test_camera_region_merges_poses_and_adds_margin():
    still = perspective_corners((1, 0, 0), (0, 0, 1), 40, 1.5)
    region = rg.camera_region([still, still, still], 2.0)
    assert len(region) == 1 and region[0][1] == pytest.approx(rg.frustum_cone(still)[1] + 2.0)
    pan = [perspective_corners((math.cos(t), math.sin(t), 0), (0, 0, 1), 40, 1.5) for t in np.linspace(0, 1.5, 6)]
    region = rg.camera_region(pan, 1.0)
    assert len(region) == 6
    for corners in pan:
        assert rg.region_covers(region, rg.frustum_cone(corners))


def test_region_fraction_of_a_cap_is_its_solid_angle():
    for half in (10.0, 45.0, 90.0, 150.0):
        expected = (1 - math.cos(math.radians(half))) / 2
        assert rg.region_fraction(((0.3, -0.2, 0.9), half), n=128) == pytest.approx(expected, abs=0.004)
    assert rg.region_fraction(((0, 0, 1), 180.0)) == pytest.approx(1.0)


def test_region_covers():
    big = ((0.0, 0.0, 1.0), 30.0)
    assert rg.region_covers((big,), ((math.sin(math.radians(10)), 0, math.cos(math.radians(10))), 19.9))
    assert not rg.region_covers((big,), ((math.sin(math.radians(10)), 0, math.cos(math.radians(10))), 20.1))


@pytest.mark.parametrize("region, width", [
    ([((1.0, 1.0, 0.2), 25.0), ((0, 0, -1), 10.0)], 64),
    # over the north pole, across the seam (-X is u = 0 and 1), and nearly a hemisphere
    ([((0.1, 0.0, 1.0), 30.0), ((-1.0, 0.01, 0.0), 12.0), ((0.3, -0.5, 0.2), 89.0)], 512),
])
def test_equirect_mask_matches_directions(region, width):
    mask = rg.equirect_region_mask(region, width, width // 2, rows_per_chunk=5)
    d = equirect_directions(width, width // 2)
    expected = rg.region_contains(region, d)
    np.testing.assert_array_equal(mask, expected)


def test_region_round_trip_and_rotation():
    region = [((1.0, 2.0, 2.0), 25.0)]
    again = rg.region_from_list(rg.region_to_list(region))
    np.testing.assert_allclose(again[0][0], np.array([1, 2, 2]) / 3)
    quarter = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])  # 90 degrees about +Z
    (axis, half), = rg.rotate_region(region, quarter)
    np.testing.assert_allclose(axis, np.array([-2, 1, 2]) / 3)
    assert half == 25.0


@pytest.mark.parametrize("bad, message", [
    ((("a", "b", "c"), 10.0), "3-vector"),
    (((0, 0, 0), 10.0), "non-zero"),
    (((0, 0, 1), 200.0), r"\[0, 180\]"),
    ([], "non-empty"),
    ("sky", "cone"),
])
def test_bad_regions(bad, message):
    with pytest.raises(ValueError, match=message):
        rg.check_region(bad)


def test_margin():
    assert rg.camera_margin_deg(1024) == pytest.approx(1.40625)
    assert rg.camera_margin_deg(8192) == 1.0
    assert rg.camera_margin_deg(8192, renderer_coc_deg=4.0) == 3.0


@pytest.mark.parametrize("method", ["auto", "exact", "angular"])
def test_blur_equirect_where_equals_full_inside_and_source_outside(method):
    rng = np.random.default_rng(1)
    img = rng.uniform(0.0, 1.0, size=(32, 64, 3)).astype(np.float32)
    img[10, 20] = 500.0  # a sun near the region's edge
    region = [((1.0, 0.3, 0.1), 35.0)]
    full = cf.blur_equirect(img, 25.0, method)
    part, info = cf.blur_equirect(img, 25.0, method, where=region, return_info=True)
    inside = rg.equirect_region_mask(region, 64, 32)
    assert 0.05 < inside.mean() < 0.5
    np.testing.assert_allclose(part[inside], full[inside], rtol=2e-6, atol=1e-6)
    np.testing.assert_array_equal(part[~inside], img[~inside])
    assert 0.0 < info.computed_fraction < 0.7


def test_a_region_of_exactly_two_cones():
    # a pair of cones must not be mistaken for one cone (axis, half)
    two = (((1.0, 0.0, 0.0), 10.0), ((0.0, 1.0, 0.0), 20.0))
    assert len(rg.check_region(two)) == 2
    pan = [perspective_corners((1, 0, 0), (0, 0, 1), 30, 1.5), perspective_corners((0, 1, 0), (0, 0, 1), 30, 1.5)]
    region = rg.camera_region(pan, 1.0)
    assert len(region) == 2
    again = rg.region_from_list(rg.region_to_list(region))
    assert len(again) == 2 and len(rg.rotate_region(region, np.eye(3))) == 2
    img = np.ones((16, 32, 3), np.float32)
    out = cf.blur_equirect(img, 20.0, "exact", where=region)
    np.testing.assert_allclose(out, 1.0, rtol=1e-6)
    assert rg.region_covers(region, rg.frustum_cone(pan[1]))
