"""Tests of the "exact" cap filter (`cubefilt_core.filters._exact`).

The references here are independent of the filter: the zonal closed form
(SPEC.md), and a brute-force continuous integral written in this file from
SPEC.md's conventions (every input texel near the cap's edge split into
sub-texels with exact solid angles, sub-texel centre inclusion).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from numpy.polynomial import legendre
from reference import ref_face_point

import cubefilt_core as cf
from cubefilt_core.errors import Cancelled, InvalidCubeError
from cubefilt_core.filters import _exact
from cubefilt_core.filters._exact import exact_filter

# --------------------------------------------------------------------------
# independent references (SPEC.md conventions, restated)
# --------------------------------------------------------------------------

# rows (normal, axis_s, axis_t): direction of face point (s, t) = n + s a + t b, read off SPEC's direction
# table (tests/reference.py) at (0, 0), (1, 0) and (0, 1)
_FRAMES = np.array([[ref_face_point(f, 0.0, 0.0), ref_face_point(f, 1.0, 0.0) - ref_face_point(f, 0.0, 0.0),
                     ref_face_point(f, 0.0, 1.0) - ref_face_point(f, 0.0, 0.0)] for f in range(6)])


def _area(x, y):
    return np.arctan2(x * y, np.sqrt(x * x + y * y + 1.0))


def _points(face, s, t):
    fr = _FRAMES[face]
    return fr[..., 0, :] + s[..., None] * fr[..., 1, :] + t[..., None] * fr[..., 2, :]


def _texels(n):
    """Unit centre directions (6 n n, 3) and solid angles (6 n n,) of all texels."""
    c = (2.0 * (np.arange(n) + 0.5)) / n - 1.0
    e = (2.0 * np.arange(n + 1)) / n - 1.0
    t, s = np.meshgrid(c, c, indexing="ij")
    d = _points(np.arange(6)[:, None, None], s[None], t[None]).reshape(-1, 3)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a = _area(e[None, :], e[:, None])  # a[j, i] = A(s = e_i, t = e_j)
    om = a[1:, 1:] - a[1:, :-1] - a[:-1, 1:] + a[:-1, :-1]
    return d, np.tile(om.ravel(), 6)


def continuous_reference(faces, alpha_deg, dirs, sub=16, density="solid angle"):
    """(1/|cap|) int_cap L: sub-texel centre inclusion near the cap's edge.

    Texels whose centre is farther than their angular radius from the cap's
    edge count fully (or not at all); the others are split into sub x sub
    sub-texels with exact solid angles (the atan2 formula). |cap| is the
    solid angle counted the same way. ``density="uniform"`` gives each
    sub-texel the same share of its texel's solid angle instead: the texel's
    weight spread evenly over its (s, t) extent, the model the exact filter
    implements (it differs from the true partial coverage at first order in
    the texel size, which matters only for very small N).
    """
    n = faces.shape[1]
    c = faces.shape[3]
    lum = faces.reshape(-1, c)
    cdir, om = _texels(n)
    theta = math.radians(alpha_deg) / 2.0
    cos_t = math.cos(theta)
    rad = math.atan(math.sqrt(2.0) / n) * 1.01  # texel half-diagonal, at the face centre (largest)
    e = (2.0 * np.arange(n + 1)) / n - 1.0
    idx = np.arange(6 * n * n)
    f_all, j_all, i_all = idx // (n * n), (idx // n) % n, idx % n
    u = np.linspace(0.0, 1.0, sub + 1)
    out = np.empty((len(dirs), c))
    for q, t in enumerate(np.asarray(dirs, dtype=np.float64)):
        t = t / np.linalg.norm(t)
        ang = np.arccos(np.clip(cdir @ t, -1.0, 1.0))
        full = ang < theta - rad
        num = (om * full) @ lum
        den = float((om * full).sum())
        edge = np.flatnonzero(np.abs(ang - theta) <= rad)
        if edge.size:
            f, j, i = f_all[edge], j_all[edge], i_all[edge]
            se = e[i][:, None] + (e[i + 1] - e[i])[:, None] * u
            te = e[j][:, None] + (e[j + 1] - e[j])[:, None] * u
            if density == "uniform":
                sub_om = np.broadcast_to((om[edge] / (sub * sub))[:, None, None], (edge.size, sub, sub))
            else:
                a = _area(se[:, None, :], te[:, :, None])
                sub_om = a[:, 1:, 1:] - a[:, 1:, :-1] - a[:, :-1, 1:] + a[:, :-1, :-1]
            sc = 0.5 * (se[:, 1:] + se[:, :-1])
            tc = 0.5 * (te[:, 1:] + te[:, :-1])
            ss, tt = np.broadcast_arrays(sc[:, None, :], tc[:, :, None])
            p = _points(f[:, None, None], ss, tt)
            inside = (p @ t) >= cos_t * np.linalg.norm(p, axis=-1)
            cov = (sub_om * inside).sum(axis=(1, 2))
            num = num + cov @ lum[edge]
            den += float(cov.sum())
        out[q] = num / den
    return out


def angular_reference(faces, alpha_deg, dirs):
    """The discrete angular-extent filter: texel-centre inclusion."""
    cdir, om = _texels(faces.shape[1])
    cos_t = math.cos(math.radians(alpha_deg) / 2.0)
    lum = faces.reshape(-1, faces.shape[3])
    w = om[None, :] * ((np.asarray(dirs) @ cdir.T) >= cos_t)
    return (w @ lum) / w.sum(axis=1, keepdims=True)


def equirect_to_cube_nearest(img, n, ss=2):
    """Cube from an equirect image: mean of ss x ss nearest-neighbour samples per texel."""
    h, w, c = img.shape
    out = np.zeros((6, n, n, c))
    for a in range(ss):
        for b in range(ss):
            ct = (2.0 * (np.arange(n) + (a + 0.5) / ss)) / n - 1.0
            cs = (2.0 * (np.arange(n) + (b + 0.5) / ss)) / n - 1.0
            t, s = np.meshgrid(ct, cs, indexing="ij")
            d = _points(np.arange(6)[:, None, None], s[None], t[None])
            d /= np.linalg.norm(d, axis=-1, keepdims=True)
            u = 0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2.0 * np.pi)
            v = 0.5 + np.arcsin(np.clip(d[..., 2], -1.0, 1.0)) / np.pi
            col = np.clip((u * w).astype(int), 0, w - 1)
            row = np.clip(((1.0 - v) * h).astype(int), 0, h - 1)
            out += img[row, col]
    return out / (ss * ss)


def weighted_rel_l1(b, ref, om):
    return float((om[:, None] * np.abs(b - ref)).sum() / (om[:, None] * np.abs(ref)).sum())


def filter_directions(faces, alpha_deg, dirs):
    """The filter evaluated at arbitrary output directions (white box: the tables' chunk routine)."""
    filt = _exact._Filter(
        np.asarray(faces, dtype=np.float64), alpha_deg, _exact.DEFAULT_SUBROWS, 1, "gauss",
        _exact._END_SWEEP, _exact._STEEP, _exact._CHORD_TOL,
    )
    filt.dirs = np.asarray(dirs, dtype=np.float64)
    return filt.run_chunk(np.arange(len(dirs)))


def _legendre(l, x):
    return legendre.legval(x, [0.0] * l + [1.0])


@pytest.fixture(scope="module")
def hdri_cubes(studio_hdri_dir):
    import OpenImageIO as oiio

    cubes = {}
    for name in ("sunrise", "night", "city"):
        buf = oiio.ImageBuf(os.path.join(studio_hdri_dir, f"{name}.exr"))
        img = np.asarray(buf.get_pixels(oiio.FLOAT), dtype=np.float64)[..., :3]
        cubes[name] = equirect_to_cube_nearest(img, 32)
    return cubes


# --------------------------------------------------------------------------
# accuracy
# --------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [10.0, 40.0])
def test_exact_filter_legendre_closed_form(alpha):
    # L = P_l(w.k) sampled at texel centres; B = lambda_l P_l(t.k) exactly for
    # the continuous input (the error includes the texels' sampling of P_l).
    # Measured max abs error (N = 48): 2.8e-3 (l = 8, alpha = 10).
    n = 48
    k = np.array([0.3, -0.5, 0.8])
    k /= np.linalg.norm(k)
    d, _ = _texels(n)
    mu = (d @ k).reshape(6, n, n)
    c = math.cos(math.radians(alpha) / 2.0)
    for l in (1, 4, 8):
        out = exact_filter(_legendre(l, mu)[..., None], alpha, threads=2)[..., 0]
        lam = (_legendre(l - 1, c) - _legendre(l + 1, c)) / ((2 * l + 1) * (1.0 - c))
        assert np.abs(out - lam * _legendre(l, mu)).max() < 6e-3


def test_exact_filter_legendre_hemisphere():
    # alpha = 180: measured max abs error 4.1e-4 (N = 24).
    n = 24
    k = np.array([0.6, 0.0, 0.8])
    d, _ = _texels(n)
    mu = (d @ k).reshape(6, n, n)
    for l in (1, 2, 3):
        out = exact_filter(_legendre(l, mu)[..., None], 180.0, threads=1)[..., 0]
        lam = (_legendre(l - 1, 0.0) - _legendre(l + 1, 0.0)) / (2 * l + 1)
        assert np.abs(out - lam * _legendre(l, mu)).max() < 3e-3


@pytest.mark.parametrize("name", ["sunrise", "night", "city"])
def test_exact_filter_matches_continuous_reference_hdri(hdri_cubes, name):
    # Measured (N = 32, alpha = 24, 96 texels), relative L1: exact 3.3e-4
    # (sunrise, city) .. 6.0e-4 (night); angular 8.3e-3 .. 2.7e-2.
    faces = hdri_cubes[name]
    n = faces.shape[1]
    alpha = 24.0
    rng = np.random.default_rng(7)
    idx = rng.choice(6 * n * n, 96, replace=False)
    d, om = _texels(n)
    ref = continuous_reference(faces, alpha, d[idx])
    out = exact_filter(faces, alpha, threads=2).reshape(-1, 3)[idx]
    ang = angular_reference(faces, alpha, d[idx])
    err = weighted_rel_l1(out, ref, om[idx])
    err_ang = weighted_rel_l1(ang, ref, om[idx])
    assert err < 2e-3
    assert err * 5.0 < err_ang


def test_exact_filter_sun_on_boundary():
    # A single bright texel cut by the cap's edge where the edge is nearly
    # parallel to the rows: the chord rule gets its partial coverage right.
    n = 32
    faces = np.full((6, n, n, 1), 1e-3)
    faces[4, 20, 15] = 1e4
    d, _ = _texels(n)
    sun = d[4 * n * n + 20 * n + 15]
    alpha = 30.0
    # directions whose cap edge passes through the sun texel, on all sides
    ring = []
    for phi in np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False):
        e1 = np.cross(sun, [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(sun, e1)
        th = math.radians(alpha) / 2.0
        ring.append(math.cos(th) * sun + math.sin(th) * (math.cos(phi) * e1 + math.sin(phi) * e2))
    ring = np.array(ring)
    ref = continuous_reference(faces, alpha, ring, sub=64)
    out = filter_directions(faces, alpha, ring)
    np.testing.assert_allclose(out, ref, rtol=2e-2)


# --------------------------------------------------------------------------
# invariants
# --------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.01, 3.0, 24.0, 90.0, 137.0, 180.0])
@pytest.mark.parametrize("n", [1, 2, 3, 16])
def test_exact_filter_constant_gives_constant(alpha, n):
    faces = np.full((6, n, n, 2), 0.37)
    faces[..., 1] = 2.5e4
    out = exact_filter(faces, alpha, threads=1)
    np.testing.assert_allclose(out, faces, rtol=1e-12)


def test_exact_filter_energy_conservation():
    # int B = int L for the continuous kernel; measured |rel| <= 1.2e-5 (N = 32).
    n = 32
    rng = np.random.default_rng(3)
    faces = rng.random((6, n, n, 1)) ** 4
    _, om = _texels(n)
    e_in = float(om @ faces.reshape(-1))
    for alpha in (20.0, 60.0):
        out = exact_filter(faces, alpha, threads=2)
        assert abs(float(om @ out.reshape(-1)) / e_in - 1.0) < 1e-4


@pytest.mark.slow
def test_exact_filter_thread_count_bit_identical():
    n = 40
    rng = np.random.default_rng(5)
    faces = rng.random((6, n, n, 3)) * 10.0
    faces[2, 5, 7] = 5e4
    assert len(_exact._chunks(np.arange(6 * n * n), n, 33.0, _exact.DEFAULT_SUBROWS)) > 2
    one = exact_filter(faces, 33.0, threads=1)
    two = exact_filter(faces, 33.0, threads=2)
    three = exact_filter(faces, 33.0, threads=3)
    assert np.array_equal(one, two)
    assert np.array_equal(one, three)


def test_exact_filter_hdr_far_field():
    n = 32
    faces = np.full((6, n, n, 3), 1e-3)
    faces[0, 10:12, 20:22] = 1e5  # a sun of four texels on +X
    alpha = 20.0
    out = exact_filter(faces, alpha, threads=2)
    assert np.isfinite(out).all()
    assert (out >= 0.0).all()
    d, _ = _texels(n)
    sun_dirs = d[[j * n + i for j in (10, 11) for i in (20, 21)]]
    # angle from the sun's texels, minus their angular radius
    gap = np.arccos(np.clip(d @ sun_dirs.T, -1.0, 1.0)).min(axis=1) - math.atan(math.sqrt(2.0) / n)
    far = gap > math.radians(alpha) / 2.0 + 1e-9
    assert far.sum() > 5000
    np.testing.assert_allclose(out.reshape(-1, 3)[far], 1e-3, rtol=1e-4)
    near = ~far
    assert (out.reshape(-1, 3)[near] > 1e-3 * (1 - 1e-9)).all()


def test_exact_filter_tiny_alpha_is_identity():
    n = 8
    rng = np.random.default_rng(1)
    faces = rng.random((6, n, n, 3))
    out = exact_filter(faces, 0.01, threads=1)
    np.testing.assert_allclose(out, faces, rtol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 3])
def test_exact_filter_small_faces_match_reference(n):
    # Against the filter's own model of a texel (weight uniform over its
    # (s, t) extent) the error is small: measured <= 4.4e-3. Against the true
    # partial solid angles it is the model's, up to 14% at N = 2 (alpha = 40)
    # and falling as 1/N.
    rng = np.random.default_rng(n)
    faces = rng.random((6, n, n, 1)) + 0.1
    d, _ = _texels(n)
    for alpha in (10.0, 40.0, 120.0, 180.0):
        out = exact_filter(faces, alpha, threads=1).reshape(-1, 1)
        assert np.isfinite(out).all()
        model = continuous_reference(faces, alpha, d, sub=64, density="uniform")
        np.testing.assert_allclose(out, model, rtol=1e-2)
        true = continuous_reference(faces, alpha, d, sub=64)
        np.testing.assert_allclose(out, true, rtol=0.2)


# --------------------------------------------------------------------------
# degenerate geometry (white box: arbitrary output directions)
# --------------------------------------------------------------------------


def _degenerate_cube(n=16):
    rng = np.random.default_rng(11)
    return rng.random((6, n, n, 1)) + 0.5


@pytest.mark.parametrize(
    "direction",
    [
        [1.0, 1.0, 0.0],  # on the +X / +Y edge
        [1.0, 0.0, -1.0],  # on the +X / -Z edge
        [1.0, 1.0, 1.0],  # a corner
        [-1.0, 1.0, -1.0],  # another corner
        [0.0, 0.0, 1.0],  # a face centre
    ],
)
@pytest.mark.parametrize("alpha", [12.0, 60.0, 180.0])
def test_exact_filter_direction_on_edge_or_corner(direction, alpha):
    faces = _degenerate_cube()
    t = np.array([direction]) / np.linalg.norm(direction)
    out = filter_directions(faces, alpha, t)
    ref = continuous_reference(faces, alpha, t, sub=32)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out, ref, rtol=5e-3)


@pytest.mark.parametrize("alpha", [60.0, 90.0, 120.0])
def test_exact_filter_cone_edge_parallel_to_face_axis(alpha):
    # t.a == cos(theta) exactly for +X's axis_s = (0, 0, -1): A = (t.a)^2 -
    # cos^2(theta) is exactly 0, the cap meets +X's plane in a parabola.
    c = math.cos(math.radians(alpha) / 2.0)
    r = math.sqrt(1.0 - c * c)
    dirs = np.array([[r * 0.6, r * 0.8, -c], [r, 0.0, -c], [0.0, r, -c]])
    a_axis = np.array([0.0, 0.0, -1.0])
    assert np.all(dirs @ a_axis == c)
    assert np.all((dirs @ a_axis) ** 2 - math.cos(math.radians(alpha) / 2.0) ** 2 == 0.0)
    faces = _degenerate_cube()
    out = filter_directions(faces, alpha, dirs)
    ref = continuous_reference(faces, alpha, dirs, sub=32)
    np.testing.assert_allclose(out, ref, rtol=5e-3)


def test_exact_filter_cap_through_face_corner():
    # The cap around +X whose edge passes through the corner (1, 1, 1) / sqrt(3).
    alpha = 2.0 * math.degrees(math.acos(1.0 / math.sqrt(3.0)))
    faces = _degenerate_cube()
    dirs = np.array([[1.0, 0.0, 0.0], [1.0, 1e-3, 0.0], [0.0, 0.0, -1.0]])
    out = filter_directions(faces, alpha, dirs)
    ref = continuous_reference(faces, alpha, dirs, sub=32)
    np.testing.assert_allclose(out, ref, rtol=5e-3)


# --------------------------------------------------------------------------
# options and arguments
# --------------------------------------------------------------------------


def test_exact_filter_where_computes_only_masked():
    n = 16
    rng = np.random.default_rng(2)
    faces = rng.random((6, n, n, 3))
    where = rng.random((6, n, n)) < 0.2
    full = exact_filter(faces, 30.0, threads=1)
    part = exact_filter(faces, 30.0, threads=2, where=where)
    np.testing.assert_array_equal(part[~where], faces[~where])
    np.testing.assert_array_equal(part[where], full[where])  # per-texel sums do not depend on the chunk
    assert not np.allclose(part[where], faces[where])
    empty = exact_filter(faces, 30.0, where=np.zeros((6, n, n), bool))
    np.testing.assert_array_equal(empty, faces)


def test_exact_filter_input_not_modified():
    faces = np.random.default_rng(4).random((6, 8, 8, 3))
    copy = faces.copy()
    exact_filter(faces, 45.0, threads=2)
    np.testing.assert_array_equal(faces, copy)


def test_exact_filter_progress_and_cancel():
    faces = np.random.default_rng(6).random((6, 24, 24, 1))
    seen = []
    exact_filter(faces, 20.0, threads=2, progress=seen.append)
    assert seen[0] == 0.0 and seen[-1] == 1.0
    assert all(b >= a for a, b in zip(seen, seen[1:]))
    with pytest.raises(Cancelled):
        exact_filter(faces, 20.0, threads=2, progress=lambda f: f < 0.3)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(alpha_deg=0.0), "alpha_deg must be in (0, 180]"),
        (dict(alpha_deg=181.0), "alpha_deg must be in (0, 180]"),
        (dict(alpha_deg=10.0, subrows=0), "subrows must be an integer >= 1"),
        (dict(alpha_deg=10.0, threads=0), "threads must be None or an integer >= 1"),
        (dict(alpha_deg=10.0, where=np.ones((6, 3, 3), bool)), "where must have shape (6, 4, 4)"),
    ],
)
def test_exact_filter_invalid(kwargs, message):
    """The exact filter's arguments, refused where they enter: `blur_cube` (the filter itself checks nothing)."""
    faces = np.ones((6, 4, 4, 1))
    with pytest.raises(InvalidCubeError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        cf.blur_cube(faces, method="exact", **kwargs)
