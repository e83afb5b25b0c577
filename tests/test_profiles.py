"""Lens profiles (`cubefilt_core.profiles`, `filters._profile`, the multi-angle exact engine).

References are independent of the code under test: the zonal closed form of
SPEC.md combined over rings, the analytic solid angle of rings, a point
source's footprint found by sampling the texel densely, the plain exact
filter (for profiles that are a single disk), and invariants.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import legendre
from reference import ref_equirect_cap_mean

import cubefilt_core as cf
from cubefilt_core.auto import CHECK_TEXELS
from cubefilt_core.cli import main
from cubefilt_core.errors import InvalidCubeError
from cubefilt_core.filters._exact import exact_filter, exact_multi_filter
from cubefilt_core.filters._profile import profile_filter
from cubefilt_core.metrics import relative_l1, sample_texels
from cubefilt_core.planner import effective_tan, plan_blur
from cubefilt_core.profiles import Profile, check_profile
from cubefilt_core.tools.brute_force import equirect_cap_mean, equirect_profile_mean


def _legendre(l, x):
    return legendre.legval(x, [0.0] * l + [1.0])


def _law(centre, rim, k=8):
    """The documented named shapes: w(rho) = centre + (rim - centre) rho^2 at rho = (k - 1/2) / K."""
    rho = (np.arange(k) + 0.5) / k
    return centre + (rim - centre) * rho**2


def _ring_edges(alpha, k):
    """theta_0 .. theta_K (radians): K equal-angle rings between 0 and alpha / 2."""
    return np.arange(k + 1) * math.radians(alpha) / 2.0 / k


def _random_cube(n, channels=3, seed=0):
    return np.random.default_rng(seed).random((6, n, n, channels)) ** 3 * 5.0


# --------------------------------------------------------------------------
# profiles that are a plain disk
# --------------------------------------------------------------------------


def test_profile_uniform_equals_exact_filter():
    faces = _random_cube(12)
    plain = cf.blur_cube(faces, 30.0, "exact")
    assert np.array_equal(cf.blur_cube(faces, 30.0, "exact", profile="uniform"), plain)
    # equal weights are the uniform disk, whatever the ring count
    assert np.array_equal(cf.blur_cube(faces, 30.0, "exact", profile=[3.0, 3.0, 3.0]), plain)


def test_exact_multi_filter_each_angle_equals_exact_filter():
    # the angles share one set of prefix tables; each disk is the plain filter's
    faces = _random_cube(12, channels=2)
    alphas = [12.0, 25.0, 40.0]
    for k, alpha in enumerate(alphas):
        out = exact_multi_filter(faces, alphas, lambda s, k=k: (s[k, :2] / s[k, 2]).T, threads=2)
        assert np.array_equal(out, exact_filter(faces, alpha, threads=1))


def test_profile_inner_ring_only_is_the_small_disk():
    # weights (1, 0, 0, 0): the kernel is the uniform disk of alpha / 4
    faces = _random_cube(12)
    out = profile_filter(faces, 40.0, cf.check_profile([1.0, 0.0, 0.0, 0.0]), threads=2)
    np.testing.assert_allclose(out, exact_filter(faces, 10.0, threads=2), rtol=1e-13)


# --------------------------------------------------------------------------
# invariants
# --------------------------------------------------------------------------


def test_profile_weights_scale_invariant():
    faces = _random_cube(10)
    a = cf.blur_cube(faces, 50.0, "exact", profile=[1.0, 2.0, 3.0, 4.0])
    b = cf.blur_cube(faces, 50.0, "exact", profile=[0.37, 0.74, 1.11, 1.48])
    np.testing.assert_allclose(a, b, rtol=1e-12)
    assert cf.check_profile([2.0, 4.0, 8.0]).weights == (0.25, 0.5, 1.0)


@pytest.mark.parametrize("profile", ["bright_rim", "bright_center", [0.0, 1.0, 0.0, 2.0]])
def test_profile_constant_gives_constant(profile):
    faces = np.full((6, 8, 8, 3), 2.5)
    out = cf.blur_cube(faces, 60.0, "exact", profile=profile)
    np.testing.assert_allclose(out, 2.5, rtol=1e-12)


@pytest.mark.parametrize("profile", ["bright_rim", "bright_center", [1.0, 0.0, 3.0, 0.5]])
@pytest.mark.parametrize("alpha", [20.0, 60.0])
def test_profile_legendre_closed_form(profile, alpha):
    # L = P_l(w.k): each cap mean is lambda_l(theta) P_l(t.k) (SPEC.md), so the
    # ring integral is (Omega lambda_l)(theta_k) - (Omega lambda_l)(theta_{k-1})
    # times P_l(t.k), with Omega lambda_l = 2 pi (P_{l-1}(c) - P_{l+1}(c)) / (2l + 1).
    # The error includes the texels' sampling of P_l; measured max abs error at
    # N = 32 on these 120 texels: 6.7e-3 (plain exact filter there: 5.3e-3).
    n = 32
    w = np.asarray(cf.check_profile(profile).weights)
    c = np.cos(_ring_edges(alpha, w.size))
    k = np.array([0.3, -0.5, 0.8])
    k /= np.linalg.norm(k)
    mu = cf.face_directions(n) @ k
    ls = (1, 4, 8)
    faces = np.stack([_legendre(l, mu) for l in ls], axis=-1)
    sel = sample_texels(n, 120, seed=3)
    out = profile_filter(faces, alpha, cf.check_profile(profile), where=sel, threads=2)[sel]
    ring_omega = 2.0 * np.pi * (c[:-1] - c[1:])
    for ch, l in enumerate(ls):
        om_lam = 2.0 * np.pi * (_legendre(l - 1, c) - _legendre(l + 1, c)) / (2 * l + 1)
        om_lam[0] = 0.0
        lam = (w * np.diff(om_lam)).sum() / (w * ring_omega).sum()
        assert np.abs(out[:, ch] - lam * _legendre(l, mu[sel])).max() < 1e-2


@pytest.mark.parametrize(
    "profile, weights",
    [
        ("bright_rim", _law(0.25, 1.0)),
        ("bright_center", _law(1.0, 0.25)),
        ([1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0], np.array([1.0, 0.0] * 4)),
    ],
)
def test_profile_point_source_shows_the_rings(profile, weights):
    # One bright texel p on a black sky: where the whole texel lies in ring k
    # of the kernel around t, B(t) = w_k L Omega_p / sum_k w_k |ring k| (the
    # kernel is symmetric), with |ring k| = 2 pi (cos theta_{k-1} - cos theta_k).
    n, alpha = 64, 80.0
    kk = weights.size
    faces = np.zeros((6, n, n, 1))
    jc = ic = n // 2
    faces[4, jc, ic] = 1.0
    where = np.zeros((6, n, n), bool)
    where[4, jc, :] = where[4, :, ic] = True  # a radial cross through p
    out = profile_filter(faces, alpha, cf.check_profile(profile), where=where, threads=2)[where][:, 0]
    # the texel's angular extent from each t, from 41 x 41 points of it (+Z: (s, -t, 1))
    e = np.linspace(-1.0, 1.0, n + 1)
    s, t = np.meshgrid(np.linspace(e[ic], e[ic + 1], 41), np.linspace(e[jc], e[jc + 1], 41))
    pts = np.stack([s, -t, np.ones_like(s)], axis=-1).reshape(-1, 3)
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    ang = np.arccos(np.clip(cf.face_directions(n)[where] @ pts.T, -1.0, 1.0))
    th = _ring_edges(alpha, kk)
    lo = np.searchsorted(th, ang.min(axis=1), side="right")
    hi = np.searchsorted(th, ang.max(axis=1), side="left")
    inside = (lo == hi) & (lo >= 1) & (lo <= kk)
    assert set(lo[inside]) == set(range(1, kk + 1))  # every ring is seen
    ring = lo[inside] - 1
    norm = (weights * 2.0 * np.pi * (np.cos(th[:-1]) - np.cos(th[1:]))).sum()
    expected = weights[ring] * cf.texel_solid_angles(n)[jc, ic] / norm
    np.testing.assert_allclose(out[inside], expected, rtol=5e-3, atol=1e-6 * expected.max())
    rim = out[inside][ring == kk - 1].mean()
    centre = out[inside][ring == 0].mean()
    if weights[0] > 0:  # rim-to-centre ratio of the spread-out disk
        assert rim / centre == pytest.approx(weights[-1] / weights[0], rel=5e-3)
    assert (out[ang.min(axis=1) > th[-1]] == 0.0).all()  # wholly outside the kernel


def test_profile_sun_on_dark_sky_non_negative():
    n, alpha = 16, 40.0
    faces = np.full((6, n, n, 3), 1e-3)
    faces[0, 5, 9] = 1e5  # a sun of one texel on +X
    for profile in ("bright_rim", [0.0] * 7 + [1.0]):
        # With the rim ring alone, the plain sum of the disks (no clamp) gives
        # -1.68 next to this sun (measured): the inner disk's quadrature of the
        # sun texel exceeds the outer one's.
        out = profile_filter(faces, alpha, cf.check_profile(profile), threads=2)
        assert np.isfinite(out).all()
        assert (out >= 0.0).all()
        # far from the sun: the sky, exactly
        sun = cf.face_directions(n)[0, 5, 9]
        far = np.arccos(np.clip(cf.face_directions(n) @ sun, -1, 1)) > math.radians(alpha) / 2 + 2.5 / n
        np.testing.assert_allclose(out[far], 1e-3, rtol=1e-6)


# --------------------------------------------------------------------------
# where=, auto and the planner
# --------------------------------------------------------------------------


def test_profile_where_equals_full_run():
    faces = _random_cube(16, seed=2)
    full = cf.blur_cube(faces, 40.0, "exact", profile="bright_rim")
    where = np.zeros((6, 16, 16), bool)
    where[4, 2:9, 3:12] = True
    where[1, 0, :] = True
    part = cf.blur_cube(faces, 40.0, "exact", profile="bright_rim", where=where)
    assert np.array_equal(part[where], full[where])
    assert np.array_equal(part[~where], faces[~where])
    cone = cf.blur_cube(faces, 40.0, "exact", profile="bright_rim", where=((0.0, 0.0, 1.0), 30.0))
    mask = cf.face_directions(16) @ np.array([0.0, 0.0, 1.0]) >= math.cos(math.radians(30.0))
    assert np.array_equal(cone[mask], full[mask])
    assert np.array_equal(cone[~mask], faces[~mask])


@pytest.fixture(scope="module")
def forest32():
    from cubefilt_core.data import EXAMPLE_HDRI
    from cubefilt_core.imageio import read_image

    img = np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0)
    return cf.equirect_to_cube(img, 32).astype(np.float64)


@pytest.mark.slow
def test_profile_auto_meets_tolerance_against_exact_profile(forest32):
    n, alpha, tol = 32, 40.0, 0.05
    profile = cf.check_profile("bright_center")
    out, info = cf.blur_cube(forest32, alpha, profile=profile, tolerance=tol, return_info=True, threads=2)
    assert info.work_size < n  # downsampled: the check has something to catch
    assert info.profile == profile
    full = profile_filter(forest32, alpha, profile, threads=2)
    omega = np.broadcast_to(cf.texel_solid_angles(n), (6, n, n))
    assert relative_l1(out, full, omega) <= tol
    # the self-check compared with the full-resolution exact *profile*
    check = sample_texels(n, CHECK_TEXELS)
    assert info.measured_error == pytest.approx(relative_l1(out[check], full[check], omega[check]), rel=1e-9)
    assert info.measured_error <= tol


def test_plan_blur_sizes_for_the_inner_rings():
    # a profile lit only in its inner ring of four is the disk of alpha / 4
    assert math.isclose(effective_tan(40.0, [1.0, 0.0, 0.0, 0.0]), math.tan(math.radians(5.0)), rel_tol=1e-12)
    assert math.isclose(effective_tan(40.0), math.tan(math.radians(20.0)), rel_tol=1e-15)
    for n, alpha in ((256, 160.0), (128, 120.0), (256, 60.0)):
        uniform = plan_blur(n, alpha).work_size
        assert plan_blur(n, alpha, profile=[1.0, 0.0, 0.0, 0.0]).work_size == plan_blur(n, alpha / 4).work_size
        for name in ("bright_rim", "bright_center"):
            assert plan_blur(n, alpha, profile=name).work_size >= uniform
    assert plan_blur(128, 120.0, profile="bright_rim").work_size > plan_blur(128, 120.0).work_size
    assert plan_blur(256, 160.0, profile=[1.0, 0.0, 0.0, 0.0]).downsampled


def test_equirect_profile_reference():
    img = np.random.default_rng(4).random((24, 48, 2)) + 0.5
    dirs = cf.equirect_directions(48, 24).reshape(-1, 3)[::37]
    one_ring = equirect_profile_mean(img, 60.0, cf.check_profile([1.0, 0.0, 0.0]), dirs)
    np.testing.assert_allclose(one_ring, equirect_cap_mean(img, 20.0, dirs), rtol=1e-12)
    flat = equirect_profile_mean(np.full((24, 48, 1), 0.7), 60.0, cf.check_profile("bright_rim"), dirs)
    np.testing.assert_allclose(flat, 0.7, rtol=1e-12)


def test_blur_equirect_profile_auto_and_exact():
    img = (np.random.default_rng(5).random((16, 32, 3)) ** 4 * 3.0).astype(np.float32)
    out, info = cf.blur_equirect(img, 60.0, profile=[1.0, 3.0], tolerance=0.1, return_info=True, threads=2)
    assert info.profile.weights == (1 / 3, 1.0) and info.measured_error <= 0.1
    exact, info = cf.blur_equirect(img, 60.0, "exact", profile="bright_rim", return_info=True, threads=2)
    assert info.profile.name == "bright_rim" and info.grid == "equirect"
    # independent: the ring-weighted mean of the nested disks' brute-force cap means (SPEC; tests/reference.py)
    rows, cols = np.array([0, 3, 8, 15]), np.array([5, 31, 0, 17])
    alphas, weights = info.profile.disks(60.0)
    omega = 2 * np.pi * (1 - np.cos(np.radians(alphas) / 2))
    disks = np.stack([ref_equirect_cap_mean(img, a, rows, cols) * o for a, o in zip(alphas, omega)])
    bands = np.diff(disks, axis=0, prepend=0.0)
    expected = np.tensordot(weights, bands, 1) / (weights @ np.diff(omega, prepend=0.0))
    np.testing.assert_allclose(exact[rows, cols], expected, rtol=2e-6)


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "profile, error, message",
    [
        ("bokeh", ValueError,
         r"profile must be one of 'uniform', 'bright_rim', 'bright_center' or a sequence of ring weights; got 'bokeh'"),
        ([1.0, -0.5], ValueError, r"profile must have finite ring weights >= 0, not all zero; got \[1.0, -0.5\]"),
        ([1.0, float("nan")], ValueError,
         r"profile must have finite ring weights >= 0, not all zero; got \[1.0, nan\]"),
        ([0.0, 0.0], ValueError, r"profile must have finite ring weights >= 0, not all zero; got \[0.0, 0.0\]"),
        ([], ValueError, r"profile must have 1 to 64 ring weights; got 0"),
        ([1.0] * 65, ValueError, r"profile must have 1 to 64 ring weights; got 65"),
        (np.ones((2, 2)), ValueError,
         r"profile must be a 1-D sequence of ring weights; got an array of shape \(2, 2\)"),
        (3, TypeError, r"profile must be one of .* or a sequence of ring weights; got int"),
        (["a"], TypeError, r"profile must be a sequence of real ring weights; got \['a'\]"),
    ],
)
def test_profile_invalid(profile, error, message):
    with pytest.raises(error, match=message):
        cf.blur_cube(np.ones((6, 4, 4, 1)), 30.0, "exact", profile=profile)


@pytest.mark.parametrize("method", ["angular", "block", "imitation"])
def test_profile_needs_exact_or_auto(method):
    text = rf"method must be 'exact' or 'auto' with a lens profile \(profile 'bright_rim'\); got '{method}'"
    with pytest.raises(ValueError, match=text):
        cf.blur_cube(np.ones((6, 4, 4, 1)), 30.0, method, profile="bright_rim")
    with pytest.raises(ValueError, match=text):
        cf.blur_equirect(np.ones((8, 16, 1), np.float32), 30.0, method, profile="bright_rim")
    cf.blur_cube(np.ones((6, 4, 4, 1)), 30.0, method, profile=[2.0, 2.0])  # equal weights: uniform


# --------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------


def test_cli_blur_profile(tmp_path, capsys):
    from cubefilt_core.imageio import read_image, write_image

    img = (np.random.default_rng(6).random((8, 16, 3)) ** 4 * 4.0).astype(np.float32)
    src = tmp_path / "sky.exr"
    write_image(src, img)
    for arg, profile in (("bright_rim", "bright_rim"), ("1,2,0.5", [1.0, 2.0, 0.5])):
        out = tmp_path / "out.exr"
        assert main(["blur", str(src), str(out), "--alpha", "60", "--method", "exact", "--profile", arg]) == 0
        expected = cf.blur_equirect(img, 60.0, "exact", profile=profile)
        np.testing.assert_allclose(read_image(out)[0], expected, rtol=1e-6)
        assert "profile: " in capsys.readouterr().out
    for arg, text in (("1,-2", "profile must have finite ring weights >= 0"), ("wide", "got 'wide'")):
        with pytest.raises(SystemExit) as exit_info:
            main(["blur", str(src), str(tmp_path / "x.exr"), "--alpha", "60", "--profile", arg])
        assert exit_info.value.code == 2
        assert text in capsys.readouterr().err
    assert main(["blur", str(src), str(tmp_path / "y.exr"), "--alpha", "60", "--method", "angular",
                 "--profile", "bright_center"]) == 1
    assert "with a lens profile" in capsys.readouterr().err


@pytest.mark.parametrize("name, weights", [
    ("custom", (0.5,)),                  # not scaled to a largest of 1
    ("custom", (1.0, -0.25)),            # negative
    ("custom", (1.0, float("nan"))),
    ("custom", ()),
    ("custom", (1,)),                    # not floats
    ("custom", [1.0]),                   # not a tuple: a Profile is hashable
    ("uniform", (1.0, 0.5)),             # a name with other weights than its own
    ("bokeh", (1.0,)),
])
def test_a_profile_is_valid_by_construction(name, weights):
    with pytest.raises(InvalidCubeError, match="Profile"):
        Profile(name, weights)


def test_check_profile_passes_a_profile_through_and_rebuilds_an_equal_one():
    custom = check_profile([1, 3])
    assert check_profile(custom) is custom
    assert check_profile(list(custom.weights)) == custom
    assert check_profile(Profile("bright_rim", check_profile("bright_rim").weights)) == check_profile("bright_rim")
