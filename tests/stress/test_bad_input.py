"""Hostile arguments and data: a clear error naming what is wrong, and the input never touched.

Every call here gets a read-only input (``setflags(write=False)``): writing
to it would raise, and its bytes are compared afterwards.
"""

from __future__ import annotations

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.errors import InvalidCubeError

from ._helpers import METHODS


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _cube(n=6, c=3, dtype=np.float32):
    return _frozen(np.random.default_rng(0).random((6, n, n, c)).astype(dtype) + 0.1)


def _equirect(h=8, dtype=np.float32):
    return _frozen(np.random.default_rng(0).random((h, 2 * h, 3)).astype(dtype) + 0.1)


# --------------------------------------------------------------------------- NaN / Inf


@pytest.mark.parametrize("method", METHODS)
def test_nonfinite_cube_is_an_error_naming_count_and_first_location(method):
    faces = np.array(_cube())
    faces[2, 3, 4, 1] = np.nan
    faces[5, 0, 1, 0] = np.inf
    faces[5, 5, 5, 2] = -np.inf
    faces = _frozen(faces)
    before = faces.tobytes()
    with pytest.raises(InvalidCubeError, match=r"faces must hold finite values only; got 3 NaN/Inf values, "
                       r"the first \(nan\) at face 2 \(\+Y\), row 3, col 4, channel 1\. .*nonfinite='zero'"):
        cf.blur_cube(faces, 20.0, method)
    assert faces.tobytes() == before


@pytest.mark.parametrize("method", METHODS)
def test_nonfinite_equirect_is_an_error_naming_row_and_col(method):
    img = np.array(_equirect())
    img[7, 15, 2] = np.inf
    img = _frozen(img)
    with pytest.raises(InvalidCubeError, match=r"img must hold finite values only; got 1 NaN/Inf value, "
                       r"the first \(inf\) at row 7, col 15, channel 2"):
        cf.blur_equirect(img, 20.0, method)


@pytest.mark.parametrize("method", METHODS)
def test_nonfinite_zero_blurs_them_as_zero_and_says_so(method):
    faces = np.array(_cube())
    faces[0, 1, 1] = np.nan
    faces[3, 2, 2, 0] = -np.inf
    frozen = _frozen(faces)
    out, info = cf.blur_cube(frozen, 20.0, method, nonfinite="zero", return_info=True)
    zeroed = np.where(np.isfinite(faces), faces, 0.0).astype(np.float32)
    np.testing.assert_array_equal(out, cf.blur_cube(zeroed, 20.0, method))
    assert any("4 NaN/Inf values of the input were replaced by 0" in n for n in info.notes)
    assert np.isnan(frozen).sum() == 3  # the input still holds them
    img = np.array(_equirect())
    img[0, 0, 0] = np.nan
    out, info = cf.blur_equirect(_frozen(img), 20.0, method, nonfinite="zero", return_info=True)
    assert np.isfinite(out).all() and "1 NaN/Inf value of the input was replaced by 0" in info.notes[0]


def test_nonfinite_invalid_policy():
    with pytest.raises(InvalidCubeError, match=r"nonfinite must be one of 'error', 'zero'; got 'clamp'"):
        cf.blur_cube(_cube(), 20.0, nonfinite="clamp")


def test_nonfinite_check_on_a_huge_float64_sum_is_not_fooled():
    # values whose float64 sum overflows are finite: no error
    faces = np.full((6, 2, 2, 1), 1e307)
    assert np.isfinite(cf.blur_cube(faces, 90.0, "angular")).all()


# --------------------------------------------------------------------------- negative values


@pytest.mark.parametrize("method", METHODS)
def test_negative_pixels_are_allowed_and_never_made_from_non_negative_input(method):
    faces = np.array(_cube())
    faces[1, 2, 2] = -1e3
    out = cf.blur_cube(_frozen(faces), 40.0, method)
    assert np.isfinite(out).all() and out.min() < 0  # filtered linearly, not clamped
    faces[faces < 0] = 0.0
    faces[0] = 0.0  # exact zeros next to bright texels: rounding must not dip below 0
    faces[4, 2:4, 2:4] = 1e6
    assert cf.blur_cube(_frozen(faces), 40.0, method).min() >= 0.0


# --------------------------------------------------------------------------- shapes, dtypes, angles


@pytest.mark.parametrize(
    "faces, error, match",
    [
        (np.zeros((6, 0, 0, 3), np.float32), InvalidCubeError, r"faces must have N >= 1; got shape \(6, 0, 0, 3\)"),
        (np.zeros((6, 4, 4, 0), np.float32), InvalidCubeError, r"1 to 4 channels .*; got 0"),
        (np.zeros((0,), np.float32), InvalidCubeError, r"faces must have shape \(6, N, N, C\); got \(0,\)"),
        (np.zeros((6, 4, 4, 3), np.complex64), TypeError, r"dtype float16, float32 or float64; got complex64"),
        (np.zeros((6, 4, 4, 3), bool), TypeError, r"got bool"),
        (np.zeros((6, 4, 4, 3), object), TypeError, r"got object"),
        (np.zeros((6, 4, 4, 3), np.longdouble), TypeError, r"got float128"),
        (np.ma.masked_array(np.zeros((6, 4, 4, 3))), TypeError, r"not a masked array; got MaskedArray"),
        (np.float32(1.0), TypeError, r"faces must be a numpy.ndarray; got float32"),
        ("sky.exr", TypeError, r"got str"),
    ],
)
def test_blur_cube_bad_arrays(faces, error, match):
    if isinstance(faces, np.ndarray):
        faces.setflags(write=False)
    with pytest.raises(error, match=match):
        cf.blur_cube(faces, 20.0)


@pytest.mark.parametrize(
    "img, match",
    [
        (np.zeros((0, 0, 3), np.float32), r"width == 2 \* height; got 0x0"),
        (np.zeros((8, 24, 3), np.float32), r"width == 2 \* height; got 24x8"),
        (np.zeros((8, 8, 3), np.float32), r"got 8x8"),
        (np.zeros((8, 16), np.float32), r"must have shape \(H, W, C\); got \(8, 16\)"),
        (np.zeros((8, 16, 5), np.float32), r"1 to 4 channels .*; got 5"),
    ],
)
def test_blur_equirect_bad_arrays(img, match):
    img.setflags(write=False)
    with pytest.raises(InvalidCubeError, match=match):
        cf.blur_equirect(img, 20.0)


@pytest.mark.parametrize(
    "alpha, error, match",
    [
        (0.0, InvalidCubeError, r"alpha_deg must be in \(0, 180\] degrees .*; got 0.0"),
        (-1e-300, InvalidCubeError, r"got -1e-300"),
        (180.0000001, InvalidCubeError, r"got 180.0000001"),
        (float("nan"), InvalidCubeError, r"got nan"),
        (float("inf"), InvalidCubeError, r"got inf"),
        ("15", TypeError, r"alpha_deg must be a real number of degrees in \(0, 180\]; got str"),
        (None, TypeError, r"got NoneType"),
        (np.array(15.0), TypeError, r"got ndarray"),
        (15 + 0j, TypeError, r"got complex"),
        (True, TypeError, r"got bool"),
    ],
)
@pytest.mark.parametrize("entry", ["cube", "equirect"])
def test_bad_alpha(alpha, error, match, entry):
    with pytest.raises(error, match=match):
        if entry == "cube":
            cf.blur_cube(_cube(), alpha)
        else:
            cf.blur_equirect(_equirect(), alpha)


def test_numpy_scalar_alphas_are_fine():
    for alpha in (np.float32(20.0), np.int64(20), np.float64(20.0)):
        assert cf.blur_cube(_cube(), alpha, "angular").shape == (6, 6, 6, 3)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"method": "EXACT"}, InvalidCubeError, r"method must be one of 'angular', .*; got 'EXACT'"),
        ({"method": None}, InvalidCubeError, r"got None"),
        ({"method": "exact", "threads": 0}, InvalidCubeError, r"threads must be None or an integer >= 1; got 0"),
        ({"method": "exact", "threads": "2"}, (TypeError, ValueError), r"threads must be"),
        ({"method": "exact", "subrows": 0}, InvalidCubeError, r"subrows must be an integer >= 1; got 0"),
        ({"method": "auto", "tolerance": float("nan")}, InvalidCubeError, r"tolerance must be in \(0, 1\)"),
        ({"method": "auto", "tolerance": "0.1"}, TypeError, r"tolerance must be a number"),
        ({"method": "angular", "threads": 2}, TypeError, r"method 'angular' takes no option\(s\) threads"),
        ({"method": "block", "lower": 9}, InvalidCubeError, r"0 <= lower <= upper"),
        ({"method": "angular", "where": np.ones((6, 5, 5), bool)}, InvalidCubeError, r"where must have shape"),
    ],
)
def test_bad_options(kwargs, error, match):
    faces = _cube()
    before = faces.tobytes()
    with pytest.raises(error, match=match):
        cf.blur_cube(faces, 20.0, **kwargs)
    assert faces.tobytes() == before


@pytest.mark.parametrize("method", METHODS)
def test_odd_memory_layouts_are_read_not_written(method):
    base = np.random.default_rng(2).random((6, 8, 8, 3)) + 0.1
    expected = cf.blur_cube(base, 30.0, method)
    for view in (np.asfortranarray(base), base[:, ::-1, ::-1][:, ::-1, ::-1], base.astype(">f8")):
        view = _frozen(view) if view.flags.owndata else view
        view.setflags(write=False)
        out = cf.blur_cube(view, 30.0, method)
        np.testing.assert_allclose(out, expected, rtol=1e-12)
    # a zero-strided (broadcast) constant: read-only by construction
    const = np.broadcast_to(np.float32(2.0), (6, 8, 8, 3))
    np.testing.assert_allclose(cf.blur_cube(const, 30.0, method), 2.0, rtol=1e-6)


def test_bad_face_size_and_where_for_equirect():
    img = _equirect()
    with pytest.raises(TypeError, match=r"face_size must be an integer; got float"):
        cf.blur_equirect(img, 20.0, "angular", face_size=4.0)
    with pytest.raises(InvalidCubeError, match=r"face_size must be an integer >= 1; got -2"):
        cf.blur_equirect(img, 20.0, "angular", face_size=-2)
    with pytest.raises((TypeError, ValueError)):
        cf.blur_equirect(img, 20.0, "angular", where=((float("nan"), 0, 1), 10.0))
