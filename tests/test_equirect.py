"""The exact filter on the equirect grid (`cubefilt_core.filters._equirect`) and `blur_equirect` on it.

The reference is `tests/reference.py`'s `ref_equirect_cap_mean`, written from
SPEC alone (a different parametrisation, bisection and quadrature); the rest
are invariants that need no reference: constants, energy, rotations about the
pole, the mirror about the equator, thread counts and regions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import legendre
from reference import ref_equirect_cap_mean, ref_equirect_solid_angles

import cubefilt_core as cf
from cubefilt_core.filters._equirect import equirect_exact_filter, equirect_exact_values
from cubefilt_core.filters._equirect_kernel import row_kernel, unchanged_rows
from cubefilt_core.metrics import relative_l1
from cubefilt_core.profiles import check_profile


def random_sky(height: int, channels: int = 2, seed: int = 0) -> np.ndarray:
    """A spiky non-negative float64 equirect: many dim pixels, a few bright ones."""
    return np.random.default_rng(seed).random((height, 2 * height, channels)) ** 4


#: Pixels every accuracy test looks at: both pole rows, rows next to them, the seam columns, the equator.
PIXELS = (np.array([0, 0, 1, 7, 15, 16, 24, 30, 31, 31]), np.array([0, 63, 40, 5, 31, 32, 63, 1, 17, 62]))


@pytest.mark.parametrize("alpha", [0.5, 3.0, 10.0, 25.0, 40.0, 90.0, 120.0, 179.0, 180.0])
def test_exact_matches_the_brute_force(alpha):
    img = random_sky(32)
    out = equirect_exact_filter(img, alpha)
    rows, cols = PIXELS
    ref = ref_equirect_cap_mean(img, alpha, rows, cols)
    np.testing.assert_allclose(out[rows, cols], ref, rtol=2e-8, atol=1e-12)


@pytest.mark.parametrize("height, alpha", [
    (18, 10.0),   # row 0's centre is 85 deg: its cap's edge passes through the pole
    (18, 20.0),   # lat +- theta fall on row edges (10-degree rows)
    (18, 40.0),
    (15, 24.0),   # odd height: the middle row is the equator
    (16, 180.0),  # hemispheres
    (12, 90.0),   # cap edges through both poles for the rows next to them
])
def test_exact_degenerate_geometry(height, alpha):
    img = random_sky(height, channels=1, seed=height)
    out = equirect_exact_filter(img, alpha)
    rows = np.arange(height)
    cols = (7 * rows) % (2 * height)
    ref = ref_equirect_cap_mean(img, alpha, rows, cols)
    np.testing.assert_allclose(out[rows, cols], ref, rtol=2e-8, atol=1e-12)


def test_a_cap_holding_the_pole_takes_whole_rings():
    # light in the top row only: any cap that holds the whole of that row sees exactly its solid angle
    height = 24
    img = np.zeros((height, 2 * height, 1))
    img[0] = 1.0
    alpha = 50.0  # theta = 25 deg: rows 0 and 1 (centres 86.25, 78.75 deg) have caps holding all of lat >= 82.5
    theta = math.radians(alpha) / 2
    row_omega = ref_equirect_solid_angles(height, 2 * height)[0] * 2 * height
    out = equirect_exact_filter(img, alpha)
    for i in range(2):
        np.testing.assert_allclose(out[i], row_omega / (2 * math.pi * (1 - math.cos(theta))), rtol=1e-12)
    # row 2's cap reaches over the pole to 83.75 deg on the far side: it holds row 0 only in part
    assert out[2].max() < 0.99 * row_omega / (2 * math.pi * (1 - math.cos(theta)))


@pytest.mark.parametrize("height", [8, 15, 32])
@pytest.mark.parametrize("alpha", [1.0, 12.0, 77.0, 180.0])
def test_constant_in_constant_out(height, alpha):
    img = np.full((height, 2 * height, 3), 0.37)
    np.testing.assert_allclose(equirect_exact_filter(img, alpha), 0.37, rtol=1e-12)


@pytest.mark.parametrize("alpha", [10.0, 40.0])
def test_energy_is_kept(alpha):
    img = random_sky(64, channels=1)
    omega = ref_equirect_solid_angles(64, 128)[:, None, None]
    before, after = (omega * img).sum(), (omega * equirect_exact_filter(img, alpha)).sum()
    # the output is the cap mean at pixel centres; summed by solid angle it is a midpoint rule of the kept energy
    assert after == pytest.approx(before, rel=2e-3)


def test_rotation_about_the_pole_commutes():
    img = random_sky(32)
    out = equirect_exact_filter(img, 21.0)
    for shift in (1, 17, 63):
        np.testing.assert_allclose(equirect_exact_filter(np.roll(img, shift, axis=1), 21.0),
                                   np.roll(out, shift, axis=1), rtol=1e-12, atol=1e-15)


def test_mirror_about_the_equator_commutes():
    img = random_sky(32)
    for alpha in (7.0, 100.0):
        np.testing.assert_allclose(equirect_exact_filter(img[::-1], alpha), equirect_exact_filter(img, alpha)[::-1],
                                   rtol=1e-12, atol=1e-15)


def test_the_seam_is_seamless():
    # a sun on the seam column 0: the blur is symmetric about the seam, column -1 mirroring column 0
    img = np.full((32, 64, 1), 1e-3)
    img[10, 0] = img[10, 63] = 1e4
    out = equirect_exact_filter(img, 30.0)
    np.testing.assert_allclose(out[:, :32], out[:, ::-1][:, :32], rtol=1e-10, atol=1e-11)  # 1e-15 of the sun


def test_zonal_input_matches_the_legendre_closed_form():
    # L = P_l(z) at each pixel's centre, piecewise constant: the cap mean is lambda_l P_l(t.z) up to
    # the pixels' discretisation of L (which falls with the pixel size)
    height, l, alpha = 128, 4, 30.0
    theta = math.radians(alpha) / 2
    lat = np.pi / 2 - (np.arange(height) + 0.5) * np.pi / height
    p = legendre.Legendre.basis(l)
    img = np.repeat(p(np.sin(lat))[:, None, None], 2 * height, axis=1)
    out = equirect_exact_filter(img, alpha)[:, 0, 0]
    ct = math.cos(theta)
    lam = (legendre.Legendre.basis(l - 1)(ct) - legendre.Legendre.basis(l + 1)(ct)) / ((2 * l + 1) * (1 - ct))
    np.testing.assert_allclose(out, lam * p(np.sin(lat)), atol=2e-3)
    # and the rows of a zonal input stay constant along longitude
    assert np.ptp(equirect_exact_filter(img, alpha), axis=1).max() < 1e-12


def test_non_negative_in_is_non_negative_out_and_the_far_sky_is_exact():
    img = np.full((64, 128, 3), 1e-3)
    img[20, 40] = 1e5  # a sun next to a dark sky
    out = equirect_exact_filter(img, 6.0)
    assert (out >= 0).all() and np.isfinite(out).all()
    # pixels whose caps miss the sun's pixel: the sky, to the transforms' rounding
    far = np.ones((64, 128), bool)
    far[8:33, :] = False
    np.testing.assert_allclose(out[far], 1e-3, rtol=1e-6)


def test_below_a_pixel_rows_whose_caps_stay_inside_are_the_input():
    img = random_sky(32)
    alpha = 0.5 * 180.0 / 32  # half a pixel of latitude
    same = unchanged_rows(32, 64, math.radians(alpha) / 2)
    assert same[16] and not same[0]  # the equator is left alone, the narrow pole pixels are not
    out = equirect_exact_filter(img, alpha)
    np.testing.assert_array_equal(out[same], img[same])
    rows = np.flatnonzero(~same)
    np.testing.assert_allclose(out[rows, 3], ref_equirect_cap_mean(img, alpha, rows, np.full(rows.size, 3)),
                               rtol=2e-8)


def test_threads_give_bit_identical_results():
    img = random_sky(64, channels=3)
    one = equirect_exact_filter(img, 33.0, threads=1)
    for threads in (2, 3):
        np.testing.assert_array_equal(equirect_exact_filter(img, 33.0, threads=threads), one)


def test_where_computes_the_mask_and_copies_the_rest_bit_for_bit():
    img = random_sky(64, channels=3).astype(np.float32)
    where = np.zeros((64, 128), bool)
    where[20:23, 100:128] = True  # across the seam
    where[20:23, :5] = True
    where[63, 7] = True
    full = equirect_exact_filter(img, 25.0)
    part = equirect_exact_filter(img, 25.0, where=where)
    np.testing.assert_array_equal(part[where], full[where])
    np.testing.assert_array_equal(part[~where], img[~where])


def test_values_in_the_pixel_domain_match_the_filter():
    img = random_sky(32)
    rows, cols = PIXELS
    for alpha, profile in ((2.0, "uniform"), (44.0, "uniform"), (180.0, "uniform"), (30.0, "bright_rim")):
        prof = check_profile(profile)
        np.testing.assert_allclose(equirect_exact_values(img, alpha, rows, cols, profile=prof),
                                   equirect_exact_filter(img, alpha, profile=prof)[rows, cols], rtol=1e-11)


def test_a_rim_only_profile_stays_non_negative_and_matches_nested_disks():
    img = random_sky(32)
    prof = check_profile([0.0, 0.0, 0.0, 1.0])  # light only in the outer quarter of the radius
    out = equirect_exact_filter(img, 40.0, profile=prof)
    assert (out >= 0).all()
    rows, cols = PIXELS
    outer, inner = (ref_equirect_cap_mean(img, a, rows, cols) * (1 - math.cos(math.radians(a) / 2)) for a in (40, 30))
    ring = (outer - inner) / (math.cos(math.radians(15)) - math.cos(math.radians(20)))
    np.testing.assert_allclose(out[rows, cols], ring, rtol=1e-7)


def test_row_kernel_weights_are_the_cap_area():
    for height, alpha in ((16, 5.0), (16, 60.0), (64, 1.0), (64, 179.5)):
        theta = math.radians(alpha) / 2
        for row in (0, 3, height // 2):
            kern = row_kernel(row, height, 2 * height, theta)
            area = kern.weight(2 * height) * 2 * math.pi / (2 * height)
            assert area == pytest.approx(2 * math.pi * (1 - math.cos(theta)), rel=1e-12)


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
def test_dtype_kept_and_input_untouched(dtype):
    img = (random_sky(16, channels=3) * 100).astype(dtype)
    img.setflags(write=False)
    before = img.copy()
    out = cf.blur_equirect(img, 20.0, "exact")
    assert out.dtype == dtype and out.shape == img.shape
    np.testing.assert_array_equal(img, before)


@pytest.mark.parametrize("method", ["exact", "auto"])
@pytest.mark.parametrize("dtype", [np.float16, np.float32])
def test_computed_in_float64_whatever_the_input_dtype(method, dtype):
    """A float32 image blurs as its float64 copy does, then rounded: no step computes in the input's precision.

    NumPy 2 keeps float32 through the FFT (complex64), NumPy 1 promotes it; the result must not depend on which.
    (The cube methods resample into a cube of the input's dtype first: tests/test_blur.py checks their filters.)
    """
    img = (random_sky(32, channels=3) * 100).astype(dtype)
    out = cf.blur_equirect(img, 20.0, method)
    wide = cf.blur_equirect(img.astype(np.float64), 20.0, method)
    np.testing.assert_array_equal(out, wide.astype(dtype))


def test_fortran_ordered_and_strided_input_give_the_same_result():
    img = random_sky(32, channels=3).astype(np.float32)
    out = cf.blur_equirect(img, 20.0, "exact")
    np.testing.assert_array_equal(cf.blur_equirect(np.asfortranarray(img), 20.0, "exact"), out)
    wide = np.zeros((32, 64, 6), np.float32)
    wide[..., ::2] = img
    np.testing.assert_array_equal(cf.blur_equirect(wide[..., ::2], 20.0, "exact"), out)


def test_blur_equirect_exact_runs_on_the_grid_and_reports_it():
    img = random_sky(32, channels=3).astype(np.float32)
    out, info = cf.blur_equirect(img, 20.0, "exact", return_info=True)
    assert info.grid == "equirect" and info.face_size is None and info.work_size == 64
    np.testing.assert_array_equal(out, equirect_exact_filter(img, 20.0).astype(np.float32))


@pytest.mark.slow
def test_blur_equirect_auto_halves_and_checks_against_the_exact_source():
    img = random_sky(128, channels=3).astype(np.float32)
    out, info = cf.blur_equirect(img, 90.0, tolerance=0.02, return_info=True)
    assert info.grid == "equirect" and info.work_size < 256  # halved
    assert info.measured_error <= info.plan.tolerance
    # independent pixels, against the brute force of the source
    rng = np.random.default_rng(4)
    rows, cols = rng.integers(0, 128, 12), rng.integers(0, 256, 12)
    ref = ref_equirect_cap_mean(img, 90.0, rows, cols)
    omega = ref_equirect_solid_angles(128, 256)[rows][:, None]
    assert (omega * np.abs(out[rows, cols] - ref)).sum() / (omega * ref).sum() < 2 * info.plan.tolerance


def test_blur_equirect_auto_where_keeps_the_outside_and_matches_the_full_run():
    img = random_sky(128, channels=3).astype(np.float32)
    region = ((1.0, 0.2, 0.3), 30.0)
    full, info_full = cf.blur_equirect(img, 90.0, tolerance=0.02, return_info=True)
    part, info_part = cf.blur_equirect(img, 90.0, tolerance=0.02, where=region, return_info=True)
    inside = cf.region.equirect_region_mask(region, 256, 128)
    assert info_part.work_size == info_full.work_size < 256
    np.testing.assert_array_equal(part[~inside], img[~inside])
    np.testing.assert_allclose(part[inside], full[inside], rtol=1e-6)
    assert 0.0 < info_part.computed_fraction < 0.1


def test_outside_coarse_blurs_the_rest_of_the_sky_cheaply():
    img = random_sky(64, channels=3).astype(np.float32)
    region = ((1.0, 0.0, 0.0), 40.0)
    inside = cf.region.equirect_region_mask(region, 128, 64)
    source, info_source = cf.blur_equirect(img, 30.0, "exact", where=region, return_info=True)
    coarse, info = cf.blur_equirect(img, 30.0, "exact", where=region, outside="coarse", return_info=True)
    np.testing.assert_array_equal(coarse[inside], source[inside])  # the region: the full result
    np.testing.assert_array_equal(source[~inside], img[~inside])
    full = equirect_exact_filter(img, 30.0)
    omega = np.broadcast_to(cf.equirect_solid_angles(128, 64)[:, None], (64, 128))[~inside]
    # outside: a blur (not the sharp source), close to the exact one
    assert relative_l1(coarse[~inside], full[~inside], omega) < 0.1 < relative_l1(img[~inside], full[~inside], omega)
    assert info.outside_work_size == 32 and not info.notes and info_source.outside_work_size is None
    with pytest.raises(ValueError, match="outside must be one of 'source', 'coarse'; got 'blur'"):
        cf.blur_equirect(img, 30.0, where=region, outside="blur")
