"""blur_cube / blur_equirect: validation, dtypes, options, progress, and method internals."""

import math

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.filters._block import block_max_cosine
from cubefilt_core.filters._cap import cap_texel_ranges
from cubefilt_core.filters._imitation import blend_weights, disk_kernel
from cubefilt_core.geometry import FACE_FRAMES

EXPLICIT = [m for m in cf.METHODS if m != "auto"]


def random_cube(n=8, c=3, dtype=np.float64, seed=0):
    return np.random.default_rng(seed).random((6, n, n, c)).astype(dtype)


@pytest.mark.parametrize("method", cf.METHODS)
@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
def test_blur_cube_keeps_dtype_shape_and_input(method, dtype):
    faces = random_cube(dtype=dtype)
    before = faces.copy()
    out = cf.blur_cube(faces, 30.0, method)
    assert out.shape == faces.shape and out.dtype == faces.dtype
    assert out is not faces
    np.testing.assert_array_equal(faces, before)
    assert np.isfinite(out).all() and (out >= 0).all()


@pytest.mark.parametrize("method", cf.METHODS)
@pytest.mark.parametrize("dtype", [np.float16, np.float32])
def test_blur_cube_computes_in_float64_whatever_the_input_dtype(method, dtype):
    """A float32 cube blurs as its float64 copy does, then rounded: the same under NumPy 1 and NumPy 2."""
    faces = random_cube(n=16, dtype=dtype) * 100
    wide = cf.blur_cube(faces.astype(np.float64), 20.0, method)
    np.testing.assert_array_equal(cf.blur_cube(faces, 20.0, method), wide.astype(dtype))


@pytest.mark.parametrize(
    "alpha, error, match",
    [
        (0.0, ValueError, r"alpha_deg must be in \(0, 180\] degrees .*; got 0.0"),
        (-5, ValueError, r"got -5"),
        (180.5, ValueError, r"got 180.5"),
        (float("nan"), ValueError, r"got nan"),
        ("15", TypeError, r"alpha_deg must be a real number .*; got str"),
        (True, TypeError, r"got bool"),
    ],
)
def test_blur_cube_alpha_invalid(alpha, error, match):
    with pytest.raises(error, match=match):
        cf.blur_cube(random_cube(), alpha)


@pytest.mark.parametrize(
    "faces, error, match",
    [
        (np.zeros((5, 4, 4, 3)), ValueError, r"faces must have shape \(6, N, N, C\); got \(5, 4, 4, 3\)"),
        (np.zeros((6, 4, 5, 3)), ValueError, r"got \(6, 4, 5, 3\)"),
        (np.zeros((6, 4, 4, 5)), ValueError, r"1 to 4 channels .*; got 5"),
        (np.zeros((6, 4, 4)), ValueError, r"shape \(6, N, N, C\)"),
        (np.zeros((6, 4, 4, 3), dtype=np.int32), TypeError, r"dtype float16, float32 or float64; got int32"),
        ([[0.0]], TypeError, r"faces must be a numpy.ndarray; got list"),
    ],
)
def test_blur_cube_faces_invalid(faces, error, match):
    with pytest.raises(error, match=match):
        cf.blur_cube(faces, 10.0)


def test_blur_cube_method_and_options_invalid():
    with pytest.raises(ValueError, match=r"method must be one of 'angular', .*; got 'gauss'"):
        cf.blur_cube(random_cube(), 10.0, "gauss")
    with pytest.raises(TypeError, match=r"method 'angular' takes no option\(s\) lower"):
        cf.blur_cube(random_cube(), 10.0, "angular", lower=2)
    with pytest.raises(ValueError, match=r"where must have shape \(6, 8, 8\)"):
        cf.blur_cube(random_cube(), 10.0, "angular", where=np.ones((6, 4, 4), bool))
    with pytest.raises(TypeError, match="where must be a bool ndarray"):
        cf.blur_cube(random_cube(), 10.0, "angular", where=np.ones((6, 8, 8)))


@pytest.mark.parametrize("method", EXPLICIT)
def test_blur_cube_where_computes_only_the_mask(method):
    faces = random_cube(n=12)
    where = np.zeros((6, 12, 12), bool)
    where[4, 2:9, 3:7] = True
    where[1, 0, :] = True
    full = cf.blur_cube(faces, 40.0, method)
    part = cf.blur_cube(faces, 40.0, method, where=where)
    np.testing.assert_array_equal(part[~where], faces[~where])
    np.testing.assert_allclose(part[where], full[where], rtol=1e-12)


@pytest.mark.parametrize("method", EXPLICIT)
def test_blur_cube_progress_reaches_one_and_cancel_stops(method):
    seen = []
    cf.blur_cube(random_cube(n=16), 30.0, method, progress=seen.append)
    assert seen[0] == 0.0 and seen[-1] == 1.0
    assert all(b >= a for a, b in zip(seen, seen[1:]))
    faces = random_cube(n=16)
    before = faces.copy()
    calls = []

    def stop_after_start(fraction):
        calls.append(fraction)
        return fraction == 0.0 or False

    with pytest.raises(cf.Cancelled):
        cf.blur_cube(faces, 30.0, method, progress=stop_after_start)
    np.testing.assert_array_equal(faces, before)


def test_blur_cube_auto_skips_alpha_within_the_smallest_texel():
    from cubefilt_core.geometry import smallest_texel_angle

    faces = random_cube(n=16)
    alpha = 0.99 * math.degrees(smallest_texel_angle(16))
    out, info = cf.blur_cube(faces, alpha, "auto", return_info=True)
    assert info.method == "copy" and "within the smallest texel" in info.notes[0]
    np.testing.assert_array_equal(out, faces)
    assert out is not faces
    # the skip is right: every such cap lies inside its own texel, so the
    # continuous cap mean (brute force) is the texel's own value
    from cubefilt_core.tools.brute_force import continuous_cap_mean

    dirs = cf.face_directions(16).reshape(-1, 3)[::7]
    np.testing.assert_allclose(continuous_cap_mean(faces, alpha, dirs, 16), faces.reshape(-1, 3)[::7], rtol=1e-12)
    # and just above it, auto does blur
    assert cf.blur_cube(faces, 1.2 * alpha, "auto", return_info=True)[1].method == "exact"


def circle_stays_in_texel(n: int, radius: float) -> bool:
    """Brute force: do circles of this angular radius around every texel centre stay in the texel?"""
    dirs = cf.face_directions(n).reshape(-1, 3)
    helper = np.where(np.abs(dirs[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(dirs, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(dirs, u)
    phi = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    ring = (math.cos(radius) * dirs[:, None] + math.sin(radius)
            * (np.cos(phi)[None, :, None] * u[:, None] + np.sin(phi)[None, :, None] * w[:, None]))
    face, s, t = cf.directions_to_face_st(ring)
    col = np.floor((s + 1) * n / 2).clip(0, n - 1)
    row = np.floor((t + 1) * n / 2).clip(0, n - 1)
    index = (face * n + row) * n + col
    return bool((index == np.arange(6 * n * n)[:, None]).all())


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 5, 16])
def test_smallest_texel_angle_is_the_largest_cap_inside_every_texel(n):
    from cubefilt_core.geometry import smallest_texel_angle

    half = smallest_texel_angle(n) / 2
    assert circle_stays_in_texel(n, 0.999 * half)
    assert not circle_stays_in_texel(n, 1.02 * half)


def test_block_levels_invalid():
    with pytest.raises(ValueError, match=r"0 <= lower <= upper <= 3 .*; got lower=-1"):
        cf.blur_cube(random_cube(), 30.0, "block", lower=-1)
    with pytest.raises(ValueError, match=r"got lower=2, upper=9"):
        cf.blur_cube(random_cube(), 30.0, "block", lower=2, upper=9)


def test_block_stats_report_h1_share():
    _, info = cf.blur_cube(random_cube(n=64), 90.0, "block", return_info=True)
    stats = info.stats
    lower, upper = stats.levels
    assert len(stats.h1) == upper - lower + 1
    total = sum(stats.h0) + sum(stats.h1) + sum(stats.h2)
    assert stats.h1_share == pytest.approx(sum(stats.h1) / total)
    assert 0 < stats.h1_share < 1 and sum(stats.h2) > 0 and stats.most_partial_leaves > 0
    assert cf.BlurInfo.from_dict(info.to_dict()) == info


@pytest.mark.slow
@pytest.mark.parametrize("levels", [(0, 0), (1, 3), (2, 4), (3, 5)])
def test_block_equals_angular_for_any_levels(levels):
    faces = random_cube(n=24, c=2, seed=5)
    ref = cf.blur_cube(faces, 50.0, "angular")
    out = cf.blur_cube(faces, 50.0, "block", lower=levels[0], upper=levels[1])
    np.testing.assert_allclose(out, ref, rtol=1e-12)


@pytest.mark.parametrize("tile, subtile", [(1, 1), (2, 2), (4, 2), (8, 8), (16, 4), (32, 8)])
@pytest.mark.parametrize("alpha", [7.0, 33.0, 90.0, 150.0])
def test_block_equals_angular_for_any_tiles(tile, subtile, alpha):
    """Tiles larger than a face, ragged tiles (N = 20), sub-tiles of one texel: always ФУМ's result."""
    from cubefilt_core.filters import angular_filter, block_filter

    faces = random_cube(n=20, c=2, seed=7) * np.array([1e5, 1e-3])  # a sun beside a dark sky
    where = np.zeros((6, 20, 20), dtype=bool)
    where[:, ::3, 1::4] = True
    where[4] = True
    stats = []
    out = block_filter(faces, alpha, tile=tile, subtile=subtile, where=where, stats=stats)
    ref = angular_filter(faces, alpha, where=where)
    np.testing.assert_allclose(out, ref, rtol=1e-12)
    np.testing.assert_array_equal(out[~where], faces[~where])
    assert stats[0].tile == (tile, subtile)


def test_block_max_cosine_is_exact_against_dense_sampling():
    # the H0 test must never call a block disjoint that holds directions in the cone
    rng = np.random.default_rng(11)
    count = 400
    face = rng.integers(0, 6, count)
    s0, v0 = rng.uniform(-1, 0.9, count), rng.uniform(-1, 0.9, count)
    s1 = np.minimum(1, s0 + rng.uniform(0.01, 1.0, count))
    v1 = np.minimum(1, v0 + rng.uniform(0.01, 1.0, count))
    t = rng.normal(size=(count, 3))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    max_cos, min_corner = block_max_cosine(t, face, s0, s1, v0, v1)
    g = np.linspace(0, 1, 101)
    for p in range(count):
        n, a, b = FACE_FRAMES[face[p]]
        ss = s0[p] + (s1[p] - s0[p]) * g
        vv = v0[p] + (v1[p] - v0[p]) * g
        pts = n + ss[:, None, None] * a + vv[None, :, None] * b
        cos = (pts @ t[p]) / np.linalg.norm(pts, axis=-1)
        assert cos.max() <= max_cos[p] + 1e-12  # an upper bound ...
        assert max_cos[p] <= cos.max() + 2e-3  # ... and a tight one
        assert min_corner[p] == pytest.approx(min(cos[0, 0], cos[0, -1], cos[-1, 0], cos[-1, -1]), abs=1e-12)


def test_cap_texel_ranges_hold_every_texel_in_the_cap():
    n = 16
    dirs = cf.face_directions(n)
    rng = np.random.default_rng(2)
    centres = rng.normal(size=(300, 3))
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    half = rng.uniform(0.01, math.pi, 300)
    for g in range(6):
        touches, c0, c1, r0, r1 = cap_texel_ranges(centres, half, g, n)
        inside = (dirs[g].reshape(-1, 3) @ centres.T) >= np.cos(half)
        rows, cols = np.divmod(np.arange(n * n), n)
        for m in range(300):
            hit = inside[:, m]
            if hit.any():
                assert touches[m]
                assert c0[m] <= cols[hit].min() and cols[hit].max() <= c1[m]
                assert r0[m] <= rows[hit].min() and rows[hit].max() <= r1[m]


def test_imitation_blend_weights_follow_the_paper():
    c = blend_weights(200)
    assert c.min() == pytest.approx(1 / (2 * math.sqrt(3)), abs=1e-4)  # 0.289 at the centre
    assert c.max() == pytest.approx(0.5, abs=5e-3)  # 0.5 at the corners
    assert c[0, 0] == c.max() and c[0, 0] == c[-1, -1]


@pytest.mark.parametrize("radius", [0.3, 1.0, 4.5, 12.0])
def test_imitation_disk_kernel_is_normalised_and_symmetric(radius):
    k = disk_kernel(radius)
    assert k.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_array_equal(k, k.T)
    np.testing.assert_array_equal(k, k[::-1])
    if radius > 2:  # a uniform disk of radius r has mean squared radius r^2 / 2
        h = k.shape[0] // 2
        x = np.arange(-h, h + 1)
        second_moment = (k * (x[:, None] ** 2 + x[None, :] ** 2)).sum()
        assert second_moment == pytest.approx(radius**2 / 2, rel=0.05)


@pytest.mark.parametrize("method", cf.METHODS)
def test_blur_equirect_constant_in_constant_out(method):
    img = np.full((32, 64, 3), 2.5, np.float32)
    out, info = cf.blur_equirect(img, 20.0, method, return_info=True)
    assert out.shape == img.shape and out.dtype == img.dtype
    np.testing.assert_allclose(out, 2.5, rtol=1e-5)
    if method in cf.blur.EQUIRECT_METHODS:  # on the equirect grid: no cube
        assert info.grid == "equirect" and info.face_size is None and info.work_size == 64
    else:
        assert info.grid == "cube" and info.face_size == 16


def test_blur_equirect_invalid():
    with pytest.raises(ValueError, match=r"width == 2 \* height; got 30x10"):
        cf.blur_equirect(np.zeros((10, 30, 3), np.float32), 10.0)
    with pytest.raises(ValueError, match="face_size must be an integer >= 1"):
        cf.blur_equirect(np.zeros((8, 16, 3), np.float32), 10.0, "angular", face_size=0)
    for method in ("exact", "auto"):
        with pytest.raises(ValueError, match=f"face_size is only for the cube methods 'angular', 'block' and "
                                             f"'imitation'; method '{method}' filters the equirect on its own grid"):
            cf.blur_equirect(np.zeros((8, 16, 3), np.float32), 10.0, method, face_size=4)
    with pytest.raises(TypeError, match="method 'exact' takes no option.s. subrows; allowed: threads"):
        cf.blur_equirect(np.zeros((8, 16, 3), np.float32), 10.0, "exact", subrows=2)
