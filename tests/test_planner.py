"""The planner and method="auto": cheapest plan, self-check, region of interest."""

import math

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.metrics import relative_l1, sample_texels
from cubefilt_core.planner import plan_blur, refine, texels_per_radius
from cubefilt_core.tools.brute_force import continuous_cap_mean, equirect_cap_mean


def test_plan_blur_copies_below_one_texel():
    from cubefilt_core.geometry import smallest_texel_angle

    smallest = math.degrees(smallest_texel_angle(64))
    plan = plan_blur(64, 0.99 * smallest)
    assert plan.method == "copy" and "within the smallest texel" in plan.reason
    assert plan_blur(64, 1.01 * smallest).method == "exact"


def test_plan_blur_works_below_full_resolution_for_wide_cones():
    plan = plan_blur(1024, 40.0)
    assert plan.method == "exact" and plan.downsampled
    radius = plan.work_size / 2 * math.tan(math.radians(20.0))
    # the cheapest size keeping the needed texels per radius: half of it would not
    assert radius >= texels_per_radius(plan.tolerance)
    assert radius / 2 < texels_per_radius(plan.tolerance)
    assert 1024 % plan.work_size == 0


def test_plan_blur_tighter_tolerance_never_cheaper():
    sizes = [plan_blur(512, 20.0, tol).work_size for tol in (0.05, 0.01, 0.005, 0.001)]
    assert sizes == sorted(sizes)


def test_refine_doubles_up_to_full_size():
    plan = plan_blur(256, 60.0)
    seen = [plan.work_size]
    while (plan := refine(plan)) is not None:
        seen.append(plan.work_size)
    assert seen[-1] == 256 and all(b == 2 * a for a, b in zip(seen, seen[1:]))


def test_plan_is_frozen():
    plan = plan_blur(64, 20.0)
    with pytest.raises(AttributeError):
        plan.work_size = 1  # type: ignore[misc]


@pytest.mark.parametrize("tolerance", [0, 1, -0.1, float("nan")])
def test_plan_blur_tolerance_invalid(tolerance):
    with pytest.raises(ValueError, match=r"tolerance must be in \(0, 1\)"):
        plan_blur(64, 20.0, tolerance)


def test_relative_l1_closed_form():
    ref = np.array([[1.0], [2.0], [4.0]])
    res = np.array([[1.5], [2.0], [3.0]])
    w = np.array([2.0, 1.0, 1.0])
    assert relative_l1(res, ref, w) == pytest.approx((2 * 0.5 + 0 + 1.0) / (2 + 2 + 4))


def test_sample_texels_respects_where_and_count():
    where = np.zeros((6, 8, 8), bool)
    where[2, :3] = True
    mask = sample_texels(8, 10, where=where)
    assert mask.sum() == 10 and not (mask & ~where).any()
    assert sample_texels(8, 1000, where=where).sum() == where.sum()


def hdri_cube(studio_hdri_dir, name, n):
    import os

    from cubefilt_core.imageio import read_image

    img, _ = read_image(os.path.join(studio_hdri_dir, name + ".exr"))
    return cf.equirect_to_cube(np.maximum(img, 0), n).astype(np.float64)


@pytest.mark.slow
@pytest.mark.parametrize("name, alpha", [("forest", 30.0), ("interior", 40.0)])
def test_auto_meets_its_tolerance_against_the_continuous_integral(studio_hdri_dir, name, alpha):
    faces = hdri_cube(studio_hdri_dir, name, 64)
    out, info = cf.blur_cube(faces, alpha, "auto", return_info=True)
    assert info.method == "exact" and info.measured_error is not None
    assert info.measured_error <= info.plan.tolerance or "exceeds the tolerance" in " ".join(info.notes)
    # independent: the brute-force continuous integral on other random texels
    check = sample_texels(64, 150, seed=7)
    ref = continuous_cap_mean(faces, alpha, cf.face_directions(64)[check], subsamples=16)
    omega = np.broadcast_to(cf.texel_solid_angles(64), (6, 64, 64))[check]
    assert relative_l1(out[check], ref, omega) < 2 * info.plan.tolerance


def test_auto_never_hides_a_missed_tolerance(monkeypatch):
    # suns on a dark sky: the halved image misses 1e-6, and no memory for a refinement: the result must say so
    from cubefilt_core import free_memory, memory

    rng = np.random.default_rng(0)
    img = np.full((64, 128, 3), 1e-3, np.float32)
    img[rng.integers(0, 64, 30), rng.integers(0, 128, 30)] = 1e4
    first = memory.estimate_peak_bytes(img.shape, "auto", 120.0, tolerance=0.02, work_size=64)
    monkeypatch.setattr(free_memory, "available_bytes", lambda: first)
    _, info = cf.blur_equirect(img, 120.0, "auto", tolerance=0.02, return_info=True)
    assert info.work_size == 64 and info.measured_error > 0.02
    assert any("exceeds the tolerance" in note for note in info.notes)


def test_equirect_auto_at_full_resolution_is_exact_and_needs_no_check():
    img = np.random.default_rng(1).random((32, 64, 3)).astype(np.float32)
    out, info = cf.blur_equirect(img, 12.0, "auto", return_info=True)
    assert info.work_size == 64 and info.measured_error == 0.0 and info.check_texels == 0
    np.testing.assert_array_equal(out, cf.blur_equirect(img, 12.0, "exact"))


def test_auto_at_full_resolution_matches_exact():
    faces = np.random.default_rng(3).random((6, 16, 16, 2))
    out, info = cf.blur_cube(faces, 30.0, "auto", tolerance=1e-4, return_info=True)
    assert not info.plan.downsampled and info.measured_error == 0.0
    np.testing.assert_array_equal(out, cf.blur_cube(faces, 30.0, "exact"))


@pytest.mark.slow
def test_auto_where_cone_computes_only_the_cone(studio_hdri_dir):
    faces = hdri_cube(studio_hdri_dir, "forest", 64)
    axis, half = (0.2, 1.0, 0.3), 35.0
    out = cf.blur_cube(faces, 20.0, "auto", where=(axis, half))
    inside = cf.face_directions(64) @ (np.array(axis) / np.linalg.norm(axis)) >= math.cos(math.radians(half))
    np.testing.assert_array_equal(out[~inside], faces[~inside])
    full = cf.blur_cube(faces, 20.0, "auto")
    assert relative_l1(out[inside], full[inside], np.ones(inside.sum())) < 0.005


def test_where_cone_invalid():
    faces = np.ones((6, 8, 8, 3))
    with pytest.raises(ValueError, match="cone.s axis must be a non-zero finite 3-vector"):
        cf.blur_cube(faces, 20.0, "exact", where=((0, 0, 0), 10.0))
    with pytest.raises(ValueError, match=r"half-angle must be in \[0, 180\]"):
        cf.blur_cube(faces, 20.0, "exact", where=((0, 0, 1), 200.0))


def test_blur_equirect_auto_checks_against_the_source(studio_hdri_dir):
    import os

    from cubefilt_core.imageio import read_image

    img, _ = read_image(os.path.join(studio_hdri_dir, "courtyard.exr"))
    img = np.maximum(img[::2, ::2], 0)  # 512 x 256
    out, info = cf.blur_equirect(img, 30.0, return_info=True)
    assert out.shape == img.shape and out.dtype == img.dtype
    assert info.measured_error <= 0.005
    # independent pixels, against the continuous cap mean of the source
    rng = np.random.default_rng(5)
    rows, cols = rng.integers(0, 256, 100), rng.integers(0, 512, 100)
    dirs = cf.equirect_directions(512, 256)[rows, cols]
    ref = equirect_cap_mean(img, 30.0, dirs)
    assert relative_l1(out[rows, cols], ref, cf.equirect_solid_angles(512, 256)[rows]) < 0.01


def test_blur_equirect_auto_copies_below_a_pixel():
    img = np.random.default_rng(0).random((64, 128, 3)).astype(np.float32)
    out, info = cf.blur_equirect(img, 0.5, return_info=True)
    assert info.method == "copy"
    np.testing.assert_array_equal(out, img)


def test_equirect_cap_mean_matches_cube_reference():
    # the same continuous integral over two discretisations of a smooth field
    k = np.array([0.3, 0.4, 0.86])
    k /= np.linalg.norm(k)
    img = 2.0 + (cf.equirect_directions(512, 256) @ k)[..., None]
    faces = 2.0 + (cf.face_directions(128) @ k)[..., None]
    dirs = np.random.default_rng(1).normal(size=(20, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    theta = math.radians(15.0)
    # closed form: a linear field's cap mean is 2 + (t.k) (1 + cos theta) / 2
    exact = 2.0 + (dirs @ k)[:, None] * (1 + math.cos(theta)) / 2
    np.testing.assert_allclose(equirect_cap_mean(img, 30.0, dirs), exact, rtol=2e-4)
    np.testing.assert_allclose(continuous_cap_mean(faces, 30.0, dirs), exact, rtol=2e-4)


def test_auto_where_mask_matches_the_full_run_across_seams():
    # a sparse mask: every masked texel must get the value the full run gives,
    # including texels next to seams, whose bilinear upsampling reads padding
    faces = np.random.default_rng(8).random((6, 64, 64, 1))
    faces[1, 27, 63] = 100.0
    where = np.random.default_rng(9).random((6, 64, 64)) < 0.05
    where[:, :, [0, -1]] = True
    full, info_full = cf.blur_cube(faces, 60.0, "auto", tolerance=0.05, return_info=True)
    part, info_part = cf.blur_cube(faces, 60.0, "auto", tolerance=0.05, where=where, return_info=True)
    assert info_full.plan.downsampled and info_part.plan.work_size == info_full.plan.work_size
    np.testing.assert_allclose(part[where], full[where], rtol=1e-10)
    np.testing.assert_array_equal(part[~where], faces[~where])
