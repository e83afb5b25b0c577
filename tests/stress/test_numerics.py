"""Numerical stability of every method: huge dynamic range, extreme angles, degenerate geometry, tiny cubes.

What is asserted for which method:

- all methods: no NaN/Inf, nothing negative, every output inside the input's
  [min, max] (each method is a weighted mean with non-negative weights), and
  the far field (texels further than alpha / 2 plus three texels from the
  sun) equal to the sky to 1e-4 relative.
- imitation (ИР, the paper's approximation) is not a cap mean: its near
  field is only "blurred somewhat" (the blend c is 0.29 - 0.5), so only the
  bounds and the far field are meaningful for it; its far field holds
  because its disk (r = (N/2) tan(alpha/2) texels, the cone at the face
  centre) never reaches further than alpha / 2 in angle.
- auto at a reduced working size: the far field starts three *working*
  texels further out (the result is upsampled bilinearly).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.geometry import FACE_FRAMES, smallest_texel_angle

from ._helpers import EXPLICIT, METHODS, angle_to_texels, blur, sun_on_sky, texel_angle

SUN, SKY = 1e5, 1e-3


def _check_bounds(out: np.ndarray, lo: float, hi: float) -> None:
    assert np.isfinite(out).all(), "NaN or Inf in the output"
    assert (out >= 0).all(), f"negative output {out.min():.3g}"
    assert out.min() >= lo * (1 - 1e-6) and out.max() <= hi * (1 + 1e-6), (out.min(), out.max())


# (face, row, col) of 2 x 2 suns: a face interior, across a face edge, at a cube corner
SUNS = {"interior": [(4, 9, 11)], "edge": [(4, 0, 11)], "corner": [(0, 0, 0)]}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("place", sorted(SUNS))
def test_dynamic_range_1e8_far_field_is_the_sky(method, place):
    n, alpha = 24, 30.0
    faces = sun_on_sky(n, SUN, SKY, SUNS[place])
    before = faces.copy()
    out = blur(faces, alpha, method)
    np.testing.assert_array_equal(faces, before)
    _check_bounds(out, SKY, SUN)
    f, r, c = SUNS[place][0]
    sun_texels = [(f, r + i, c + j) for i in (0, 1) for j in (0, 1)]
    far = angle_to_texels(n, sun_texels) > math.radians(alpha) / 2 + 3 * texel_angle(n)
    assert far.sum() > 2000
    rel = np.abs(out[far] - SKY).max() / SKY
    assert rel <= 1e-4, f"far field off by {rel:.2e} relative"
    # the sun is seen somewhere: its energy did not vanish
    assert out.max() > 10 * SKY


def test_dynamic_range_auto_downsampled_far_field():
    # N = 96, alpha = 90: auto computes at N = 24 and upsamples; the far field
    # is measured three working texels beyond the cap's edge
    n, alpha = 96, 90.0
    faces = sun_on_sky(n, SUN, SKY, [(4, 40, 40)], size=4)
    out, info = cf.blur_cube(faces, alpha, "auto", threads=1, return_info=True)
    assert info.work_size < n
    out = out.astype(np.float64)
    _check_bounds(out, SKY, SUN)
    sun_texels = [(4, 40 + i, 40 + j) for i in range(4) for j in range(4)]
    far = angle_to_texels(n, sun_texels) > math.radians(alpha) / 2 + 3 * texel_angle(info.work_size)
    assert far.sum() > 10000
    assert np.abs(out[far] - SKY).max() / SKY <= 1e-4


def _alphas(n: int) -> list[float]:
    texel = math.degrees(smallest_texel_angle(n))
    return [1e-4, 0.01, texel * (1 - 1e-9), texel, texel * (1 + 1e-9), 89.9, 90.0, 90.1, 179.9, 180.0]


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 3, 8])
@pytest.mark.parametrize("method", METHODS)
def test_extreme_alphas_and_tiny_cubes(method, n):
    rng = np.random.default_rng(n)
    faces = (10.0 ** rng.uniform(-3, 5, (6, n, n, 2))).astype(np.float32)
    const = np.full((6, n, n, 1), 0.7)
    for alpha in _alphas(n):
        out = blur(faces, alpha, method)
        assert out.shape == faces.shape
        _check_bounds(out, float(faces.min()), float(faces.max()))
        np.testing.assert_allclose(blur(const, alpha, method), 0.7, rtol=1e-12, err_msg=f"alpha {alpha}")
        if alpha < 0.01 and method != "imitation":
            # a cap far inside one texel: every method gives the texel itself
            np.testing.assert_allclose(out, faces, rtol=1e-6, err_msg=f"alpha {alpha}")


@pytest.mark.parametrize("alpha", [89.9, 90.0, 90.1, 179.9, 180.0])
def test_block_equals_angular_at_the_tie_angles(alpha):
    # at 90 and 180 degrees texel centres lie exactly on the cone's edge: both
    # methods decide the tie the same way (closed cone, 1e-12 on the cosine)
    faces = np.random.default_rng(3).random((6, 8, 8, 2))
    np.testing.assert_allclose(blur(faces, alpha, "block"), blur(faces, alpha, "angular"), rtol=1e-12)


def _degenerate_alphas(n: int) -> list[tuple[str, float, tuple[int, int, int]]]:
    """Angles at which an output texel's cap is tangent-parallel to a face's lines, or passes a cube corner."""
    dirs = cf.face_directions(n)
    cases = []
    for texel in [(4, 2, 5), (0, 1, 1), (2, n // 2, n // 3)]:
        d = dirs[texel]
        # the parabola case: the cone's edge parallel to face +X's s lines, A = (t.a)^2 - cos^2 = 0
        axis = FACE_FRAMES[0, 1]
        cos_t = abs(float(d @ axis))
        if 0.05 < cos_t < 0.999:
            cases.append(("parabola", 2 * math.degrees(math.acos(cos_t)), texel))
        # the cap's edge through the cube corner nearest to the texel
        corner = np.sign(d) / math.sqrt(3.0)
        cases.append(("corner", 2 * math.degrees(math.acos(float(np.clip(d @ corner, -1, 1)))) + 1e-9, texel))
    return cases


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_parabola_and_corner_caps_are_finite_and_bounded(method):
    n = 12
    faces = np.random.default_rng(7).random((6, n, n, 1)) + 0.5
    for kind, alpha, _ in _degenerate_alphas(n):
        out = blur(faces, alpha, method)
        _check_bounds(out, float(faces.min()), float(faces.max()))


def test_parabola_and_corner_caps_exact_matches_the_continuous_integral():
    import reference

    n = 12
    faces = np.random.default_rng(7).random((6, n, n, 1)) + 0.5
    dirs = cf.face_directions(n)
    for kind, alpha, texel in _degenerate_alphas(n):
        out = blur(faces, alpha, "exact")[texel]
        ref = reference.ref_continuous(faces, alpha, dirs[texel][None], subsamples=64)[0]
        np.testing.assert_allclose(out, ref, rtol=5e-3, err_msg=f"{kind} alpha {alpha}")


@pytest.mark.parametrize("alpha", [1e-4, 0.01, 89.9, 90.0, 90.1, 179.9, 180.0])
def test_exact_output_directions_on_face_edges_and_corners(alpha):
    # white box: the exact filter evaluated at directions exactly on an edge or
    # a corner of the cube (texel centres never are)
    import reference
    from test_exact import filter_directions

    faces = np.random.default_rng(11).random((6, 16, 16, 1)) + 0.5
    dirs = np.array([[1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    out = filter_directions(faces, alpha, dirs)
    assert np.isfinite(out).all() and (out > 0).all()
    ref = reference.ref_continuous(faces, alpha, dirs, subsamples=32)
    # a cap inside one texel sees that texel; on an edge either neighbour is right
    if alpha >= 1.0:
        np.testing.assert_allclose(out, ref, rtol=5e-3)
    else:
        assert (out >= faces.min()).all() and (out <= faces.max()).all()


@pytest.mark.parametrize("method", METHODS)
def test_repeated_runs_are_bit_identical(method):
    faces = sun_on_sky(16, SUN, SKY, [(2, 3, 3)])
    first = blur(faces, 40.0, method)
    np.testing.assert_array_equal(first, blur(faces, 40.0, method))


@pytest.mark.parametrize("method", ["exact", "auto"])
def test_one_and_two_threads_are_bit_identical(method):
    faces = sun_on_sky(32, SUN, SKY, [(0, 14, 14), (5, 0, 30)])
    one = cf.blur_cube(faces, 35.0, method, threads=1)
    two = cf.blur_cube(faces, 35.0, method, threads=2)
    np.testing.assert_array_equal(one, two)
    img = np.full((32, 64, 3), SKY, np.float32)
    img[3:5, 10:12] = SUN
    np.testing.assert_array_equal(cf.blur_equirect(img, 35.0, method, threads=1),
                                  cf.blur_equirect(img, 35.0, method, threads=2))


@pytest.mark.parametrize("method", EXPLICIT)
def test_float16_input_near_its_maximum(method):
    # float16 tops out at 65504: the filters compute in float64 and cast back
    faces = np.full((6, 6, 6, 1), 1.0, np.float16)
    faces[1, 2:4, 2:4] = 60000
    out = cf.blur_cube(faces, 40.0, method)
    assert out.dtype == np.float16 and np.isfinite(out).all() and (out >= 0).all()
    assert float(out.max()) <= 60000


def _smallest_texel_angle_all_texels(n: int) -> float:
    """The definition of `geometry.smallest_texel_angle` evaluated on every texel (the former implementation)."""
    from cubefilt_core.geometry import texel_centres, texel_edges

    c, e = texel_centres(n), texel_edges(n)
    t, s = np.meshgrid(c, c, indexing="ij")
    centre = np.stack([np.ones_like(s), s, t], axis=-1)
    centre /= np.linalg.norm(centre, axis=-1, keepdims=True)
    lo_s, hi_s, lo_t, hi_t = e[:-1][None, :], e[1:][None, :], e[:-1][:, None], e[1:][:, None]
    corners = {(k, m): np.stack(np.broadcast_arrays(1.0, sv, tv), axis=-1)
               for k, sv in (("lo", lo_s), ("hi", hi_s)) for m, tv in (("lo", lo_t), ("hi", hi_t))}
    least = np.full(s.shape, np.inf)
    for a, b in ((("lo", "lo"), ("hi", "lo")), (("hi", "lo"), ("hi", "hi")), (("hi", "hi"), ("lo", "hi")),
                 (("lo", "hi"), ("lo", "lo"))):
        normal = np.cross(corners[a], corners[b])
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        least = np.minimum(least, np.arcsin(np.abs((centre * normal).sum(axis=-1))))
    return 2.0 * float(least.min())


def test_smallest_texel_angle_is_at_the_corner_texels_and_cheap():
    # it used to build (n, n, 3) arrays: a minute and ~10 GB at n = 8192, on every plan_blur
    import time

    for n in list(range(1, 70)) + [127, 128, 255, 256, 511, 512]:
        assert smallest_texel_angle(n) == _smallest_texel_angle_all_texels(n), n
    start = time.perf_counter()
    assert 0 < smallest_texel_angle(16384) < 2e-4
    cf.planner.plan_blur(8192, 15.0)
    assert time.perf_counter() - start < 0.5
