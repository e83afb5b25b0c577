"""Resampling against closed-form fields, energy and seam continuity."""

import math
import os

import numpy as np
import pytest
from numpy.polynomial import legendre

import cubefilt_core as cf
from cubefilt_core.resample import pad_faces

AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])


def zonal(dirs: np.ndarray, degree: int = 3) -> np.ndarray:
    """2 + P_degree(d . k): a smooth positive closed-form field, (..., 1)."""
    coef = np.zeros(degree + 1)
    coef[degree] = 1
    return (2.0 + legendre.legval(dirs @ AXIS, coef))[..., None]


@pytest.mark.parametrize("n", [64, 128])
def test_equirect_to_cube_matches_closed_form(n):
    img = zonal(cf.equirect_directions(1024, 512))
    faces = cf.equirect_to_cube(img, n)
    assert faces.shape == (6, n, n, 1)
    # bilinear error of a degree-3 field at 512 rows is ~1e-4; box averaging of
    # the coarse cube texels adds the texel-mean-vs-centre difference
    np.testing.assert_allclose(faces, zonal(cf.face_directions(n)), atol=1e-3)


def test_equirect_to_cube_poles_are_continuous():
    # at the poles every longitude meets: the +Z face centre must be right
    img = zonal(cf.equirect_directions(256, 128), degree=2)
    faces = cf.equirect_to_cube(img, 33)
    exact = zonal(cf.face_directions(33), degree=2)
    for face in (cf.Face.PZ, cf.Face.NZ):
        assert abs(faces[face, 16, 16, 0] - exact[face, 16, 16, 0]) < 2e-3


def footprint_mean(width: int, height: int, k: int = 8) -> np.ndarray:
    """Exact-ish mean of `zonal` over each equirect pixel: k x k sub-pixels, cos-latitude weights."""
    fine = zonal(cf.equirect_directions(width * k, height * k))[..., 0]
    w = cf.equirect_solid_angles(width * k, height * k)[:, None]
    num = (fine * w).reshape(height, k, width, k).sum(axis=(1, 3))
    den = np.broadcast_to(w, fine.shape).reshape(height, k, width, k).sum(axis=(1, 3))
    return (num / den)[..., None]


@pytest.mark.parametrize("height", [32, 64])
def test_cube_to_equirect_coarse_is_footprint_mean(height):
    faces = zonal(cf.face_directions(128))
    img = cf.cube_to_equirect(faces, 2 * height, height)
    assert img.shape == (height, 2 * height, 1)
    # pixels larger than a texel are footprint means of the bilinear field
    np.testing.assert_allclose(img, footprint_mean(2 * height, height), atol=1e-3)


def test_cube_to_equirect_fine_is_bilinear():
    faces = zonal(cf.face_directions(128))
    img = cf.cube_to_equirect(faces, 512, 256)
    # bilinear of a degree-3 field at texel 2/128 rad: error ~3e-4
    np.testing.assert_allclose(img, zonal(cf.equirect_directions(512, 256)), atol=1e-3)


def test_cube_to_equirect_has_no_seams():
    # a field linear in the direction: bilinear across a seam stays smooth, so
    # the largest jump between neighbouring equirect pixels is the field's slope
    n = 32
    faces = (cf.face_directions(n) @ AXIS)[..., None] + 2.0
    img = cf.cube_to_equirect(faces, 512, 256)[..., 0]
    step = np.abs(np.diff(img, axis=1)).max()
    slope = 2 * math.pi / 512  # |grad| <= 1 per radian, one pixel = 2pi/512 rad at the equator
    assert step < 1.5 * slope


def test_pad_faces_continues_the_field_across_seams():
    from cubefilt_core.geometry import face_st_to_directions

    n, width = 16, 3
    faces = zonal(cf.face_directions(n))
    padded = pad_faces(faces, width)
    assert padded.shape == (6, n + 2 * width, n + 2 * width, 1)
    np.testing.assert_array_equal(padded[:, width:-width, width:-width], faces)
    c = (2.0 * (np.arange(n + 2 * width) - width + 0.5)) / n - 1.0
    for f in range(6):
        d = face_st_to_directions(f, c[None, :], c[:, None])
        exact = zonal(d / np.linalg.norm(d, axis=-1, keepdims=True))
        # bilinear within the neighbour face: second-order error, texel 2/16
        np.testing.assert_allclose(padded[f], exact, atol=0.06)


def test_equirect_to_cube_keeps_sun_energy(studio_hdri_dir):
    from cubefilt_core.imageio import read_image

    img, _ = read_image(os.path.join(studio_hdri_dir, "city.exr"))
    img = np.maximum(img, 0)
    assert img.max() > 30000  # a real sun
    energy = (img * cf.equirect_solid_angles(1024, 512)[:, None, None]).sum(axis=(0, 1))
    for n in (8, 16, 32):
        faces = cf.equirect_to_cube(img, n)
        cube_energy = (faces * cf.texel_solid_angles(n)[None, :, :, None]).sum(axis=(0, 1, 2))
        np.testing.assert_allclose(cube_energy, energy, rtol=0.02)


def test_downsample_cube_keeps_energy_and_constants():
    rng = np.random.default_rng(3)
    faces = rng.random((6, 16, 16, 2))
    half = cf.downsample_cube(faces)
    assert half.shape == (6, 8, 8, 2)
    e0 = (faces * cf.texel_solid_angles(16)[None, :, :, None]).sum(axis=(0, 1, 2))
    e1 = (half * cf.texel_solid_angles(8)[None, :, :, None]).sum(axis=(0, 1, 2))
    np.testing.assert_allclose(e1, e0, rtol=1e-12)
    np.testing.assert_allclose(cf.downsample_cube(np.full((6, 4, 4, 1), 7.0)), 7.0, rtol=1e-14)


def test_downsample_cube_odd_size_invalid():
    with pytest.raises(ValueError, match="even face size"):
        cf.downsample_cube(np.zeros((6, 5, 5, 3)))


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
def test_resample_keeps_dtype_and_input(dtype):
    img = np.random.default_rng(0).random((16, 32, 3)).astype(dtype)
    before = img.copy()
    faces = cf.equirect_to_cube(img, 8)
    back = cf.cube_to_equirect(faces, 32, 16)
    assert faces.dtype == dtype and back.dtype == dtype
    np.testing.assert_array_equal(img, before)


def test_equirect_to_cube_invalid():
    with pytest.raises(ValueError, match="width == 2 \\* height"):
        cf.equirect_to_cube(np.zeros((10, 30, 3), np.float32), 8)
    with pytest.raises(TypeError, match="dtype float16, float32 or float64"):
        cf.equirect_to_cube(np.zeros((8, 16, 3), np.uint8), 8)
    with pytest.raises(ValueError, match="size must be an integer >= 1"):
        cf.equirect_to_cube(np.zeros((8, 16, 3), np.float32), 0)
    with pytest.raises(ValueError, match="width must be 2 \\* height"):
        cf.cube_to_equirect(np.zeros((6, 4, 4, 3), np.float32), 30, 10)


@pytest.mark.parametrize("size", [8, 5, 24, 48])
def test_resize_cube_matches_closed_form_and_energy(size):
    from cubefilt_core.resample import resize_cube

    faces = zonal(cf.face_directions(16), degree=1)
    out = resize_cube(faces, size)
    assert out.shape == (6, size, size, 1)
    def energy(f):
        return (f * cf.texel_solid_angles(f.shape[1])[None, :, :, None]).sum()
    assert energy(out) == pytest.approx(energy(faces), rel=2e-3)
    np.testing.assert_allclose(out, zonal(cf.face_directions(size), degree=1), atol=0.03)


def test_downsample_equirect_keeps_energy():
    from cubefilt_core.resample import downsample_equirect

    img = np.random.default_rng(4).random((32, 64, 2))
    half = downsample_equirect(img)
    assert half.shape == (16, 32, 2)
    def e(i):
        return (i * cf.equirect_solid_angles(i.shape[1], i.shape[0])[:, None, None]).sum(axis=(0, 1))
    np.testing.assert_allclose(e(half), e(img), rtol=1e-12)


def test_upsample_equirect_matches_smooth_field():
    from cubefilt_core.resample import upsample_equirect

    small = zonal(cf.equirect_directions(256, 128), degree=2).astype(np.float32)
    big = upsample_equirect(small, 1024, 512)
    assert big.shape == (512, 1024, 1) and big.dtype == np.float32
    exact = zonal(cf.equirect_directions(1024, 512), degree=2)
    # rows beyond the first/last source pixel centre (2 at each pole) are clamped
    np.testing.assert_allclose(big[2:-2], exact[2:-2], atol=1e-3)
    np.testing.assert_allclose(big, exact, atol=0.02)


def test_downsample_equirect_float16_sun_does_not_overflow():
    from cubefilt_core.resample import downsample_equirect

    img = np.full((8, 16, 3), 0.01, np.float16)
    img[3, 5] = 40000.0  # a sum of two such pixels overflows float16
    half = downsample_equirect(img)
    assert half.dtype == np.float16 and np.isfinite(half).all()
