"""Geometry conventions against SPEC.md's table and closed forms."""

import math

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core import geometry


def spec_direction(face: int, s: float, t: float) -> np.ndarray:
    """SPEC.md's direction table, written out independently."""
    table = {
        0: (1, -t, -s),
        1: (-1, -t, s),
        2: (s, 1, t),
        3: (s, -1, -t),
        4: (s, -t, 1),
        5: (-s, -t, -1),
    }
    d = np.array(table[face], dtype=float)
    return d / np.linalg.norm(d)


@pytest.mark.parametrize("n", [1, 2, 5, 8])
def test_face_directions_match_spec_table(n):
    dirs = cf.face_directions(n)
    assert dirs.shape == (6, n, n, 3)
    for f in range(6):
        for j in range(n):
            for i in range(n):
                s = 2 * (i + 0.5) / n - 1
                t = 2 * (j + 0.5) / n - 1
                np.testing.assert_allclose(dirs[f, j, i], spec_direction(f, s, t), atol=1e-15)


def test_face_order_is_opengl():
    centres = cf.face_directions(1)[:, 0, 0]
    expected = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    np.testing.assert_allclose(centres, expected, atol=1e-15)
    assert [f.name for f in cf.Face] == ["PX", "NX", "PY", "NY", "PZ", "NZ"]


@pytest.mark.parametrize("n", [1, 3, 16, 255])
def test_texel_solid_angles_sum_to_4pi(n):
    omega = cf.texel_solid_angles(n)
    assert omega.shape == (n, n)
    assert (omega > 0).all()
    assert 6 * omega.sum() == pytest.approx(4 * math.pi, rel=1e-13)


def test_texel_solid_angles_match_numerical_integral():
    # dOmega = ds dt / (1 + s^2 + t^2)^(3/2) on the face plane
    n = 4
    omega = cf.texel_solid_angles(n)
    k = 400
    sub = (np.arange(k) + 0.5) / k
    for j, i in [(0, 0), (1, 2), (3, 3)]:
        s = -1 + 2 * (i + sub) / n
        t = -1 + 2 * (j + sub) / n
        ss, tt = np.meshgrid(s, t)
        integral = ((1 + ss**2 + tt**2) ** -1.5).sum() * (2 / n / k) ** 2
        assert omega[j, i] == pytest.approx(integral, rel=1e-5)


def test_directions_to_face_st_inverts_face_directions():
    n = 7
    dirs = cf.face_directions(n)
    face, s, t = cf.directions_to_face_st(dirs * 3.0)
    c = geometry.texel_centres(n)
    np.testing.assert_array_equal(face, np.broadcast_to(np.arange(6)[:, None, None], (6, n, n)))
    np.testing.assert_allclose(s, np.broadcast_to(c[None, None, :], (6, n, n)), atol=1e-14)
    np.testing.assert_allclose(t, np.broadcast_to(c[None, :, None], (6, n, n)), atol=1e-14)


def test_equirect_mapping_is_blenders():
    # Cycles: u = 0.5 - atan2(y, x) / 2pi, v = 0.5 + asin(z) / pi
    u, v = cf.directions_to_equirect_uv(np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, 0, 0]]))
    np.testing.assert_allclose(u[:3], [0.5, 0.25, 0.5], atol=1e-15)
    np.testing.assert_allclose(v, [0.5, 0.5, 1.0, 0.5], atol=1e-15)
    assert u[3] in (0.0, 1.0)


def test_equirect_directions_row0_is_top():
    d = cf.equirect_directions(8, 4)
    assert d.shape == (4, 8, 3)
    assert (d[0, :, 2] > 0.9).all() and (d[-1, :, 2] < -0.9).all()
    u, v = cf.directions_to_equirect_uv(d)
    np.testing.assert_allclose(u, ((np.arange(8) + 0.5) / 8)[None, :].repeat(4, 0), atol=1e-14)
    np.testing.assert_allclose(v, (1 - (np.arange(4) + 0.5) / 4)[:, None].repeat(8, 1), atol=1e-14)


def test_equirect_solid_angles_sum_to_4pi():
    w, h = 64, 32
    assert cf.equirect_solid_angles(w, h).sum() * w == pytest.approx(4 * math.pi, rel=1e-13)
