"""Independent cross-check of ``cf.blur_cube`` methods against ``tests/reference.py``.

The reference is written from SPEC.md alone (it does not import
``cubefilt_core``), so a wrong face order, texel orientation, solid angle or
cone angle convention in the library shows up here as a failure.

Methods: "angular" (ФУМ), "block" (БМ, must equal ФУМ to rounding),
"imitation" (ИР, approximate), and "exact" (continuous cap integral) whose
tests run only once ``"exact" in cf.METHODS``.

Note on exact boundary ties. At alpha = 120 and 180 deg (cos(theta) = 1/2, 0)
some texel-centre pairs lie EXACTLY on the cone boundary (the centres have
rational coordinates), so ФУМ's inclusion there is decided by float rounding:
two correct implementations can differ by up to ~1.5% (N=8) at those output
texels. The comparisons with the brute force accept, at such output texels
only, any of the 2^k values obtained by resolving the k tied inputs either
way; everywhere else they are strict. Rotation/delta tests use angles
without exact ties.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from numpy.polynomial import legendre as npleg
from reference import (
    ref_angular,
    ref_angular_tie_candidates,
    ref_continuous,
    ref_face_directions,
    ref_load_hdri_cube,
    ref_rotate_cube,
    ref_rotations,
    ref_solid_angles,
    ref_texel_radii,
    ref_weighted_rel_l1,
)

import cubefilt_core as cf

_METHODS = tuple(getattr(cf, "METHODS", ()))
HAS_EXACT = "exact" in _METHODS
needs_exact = pytest.mark.skipif(not HAS_EXACT, reason='"exact" not in cf.METHODS yet')

EXACT = pytest.param("exact", marks=needs_exact)
ALL_METHODS = ["angular", "block", "imitation", EXACT]
DISCRETE = ["angular", "block"]          # ФУМ and its exact re-implementation
SHARP = ["angular", "block", EXACT]       # no approximation beyond rounding
ALPHAS = [10, 25, 60, 120, 180]
DTYPES = [np.float32, np.float64]


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

def blur(faces, alpha, method):
    return cf.blur_cube(faces, alpha, method=method)


def random_cube(N, C, dtype, seed=0, low=0.05):
    """Positive random radiance (values in [low, 1 + low))."""
    rng = np.random.default_rng(seed + 1000 * N + 10 * C)
    return (rng.random((6, N, N, C)) + low).astype(dtype)


@functools.lru_cache(maxsize=None)
def _hdri(name, N):
    cube = ref_load_hdri_cube(name, N)        # float64, clipped >= 0
    cube.setflags(write=False)
    return cube


def hdri_cube(name, N, dtype):
    return np.array(_hdri(name, N), dtype=dtype)


def omega_cube(N):
    """(6, N, N, 1) texel solid angles."""
    return np.broadcast_to(ref_solid_angles(N)[None, :, :, None], (6, N, N, 1))


def max_rel(a, b):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return float(np.max(np.abs(a - b) / np.abs(b)))


_REF_CACHE = {}


def ref_angular_with_ties(faces, alpha):
    """Cached ``ref_angular(..., return_ties=True)`` (several tests share inputs)."""
    f64 = np.asarray(faces, dtype=np.float64)
    key = (f64.shape, hash(f64.tobytes()), float(alpha))
    if key not in _REF_CACHE:
        _REF_CACHE[key] = ref_angular(f64, alpha, return_ties=True)
    return _REF_CACHE[key]


def assert_matches_ref_angular(out, faces, alpha, rtol):
    """Strict per-texel relative check against brute-force ФУМ.

    At output texels with exact boundary ties (alpha 120/180), the value
    must equal one of the tie resolutions to rtol instead.
    """
    ref, ties, _, _ = ref_angular_with_ties(faces, alpha)
    out = np.asarray(out, dtype=np.float64)
    rel = np.abs(out - ref) / np.abs(ref)                  # (6,N,N,C)
    strict = rel[~ties]
    worst = float(strict.max()) if strict.size else 0.0
    bad_ties = []
    for idx in zip(*np.nonzero(ties)):
        cand = ref_angular_tie_candidates(np.asarray(faces, np.float64), alpha, idx)
        r = np.max(np.abs(out[idx][None, :] - cand) / np.abs(cand), axis=1)
        if r.min() > rtol:
            bad_ties.append((idx, float(r.min())))
    assert worst <= rtol, (
        f"max rel diff vs ref_angular {worst:.3e} > {rtol:g} at {int((strict > rtol).sum())} of "
        f"{strict.size} (texel, channel) values without boundary ties; worst at "
        f"{np.unravel_index(np.argmax(np.where(ties[..., None], 0, rel)), rel.shape)}"
    )
    assert not bad_ties, (
        f"{len(bad_ties)} of {int(ties.sum())} tie texels match no tie resolution; "
        f"first: {bad_ties[:3]}"
    )


def _tie_free(N, alpha, eps=1e-9):
    d = ref_face_directions(N).reshape(-1, 3)
    return not np.any(np.abs(d @ d.T - np.cos(np.radians(alpha) / 2)) <= eps)


# --------------------------------------------------------------------------
# public geometry (diagnostic: a blur failure with these failing too points
# at the convention, not the filter)
# --------------------------------------------------------------------------

@pytest.mark.parametrize("N", [1, 4, 7, 16])
def test_face_directions_matches_reference(N):
    d = np.asarray(cf.face_directions(N), dtype=np.float64)
    assert d.shape == (6, N, N, 3)
    np.testing.assert_allclose(d, ref_face_directions(N), rtol=0, atol=1e-6)


@pytest.mark.parametrize("N", [1, 4, 7, 16])
def test_texel_solid_angles_matches_reference(N):
    om = np.asarray(cf.texel_solid_angles(N), dtype=np.float64)
    assert om.shape == (N, N)
    np.testing.assert_allclose(om, ref_solid_angles(N), rtol=1e-6)


# --------------------------------------------------------------------------
# ФУМ and БМ against the brute force
# --------------------------------------------------------------------------

# (N, C, dtype) combinations: every alpha for each row.
_RANDOM_CASES = [
    (8, 3, np.float64),
    (8, 1, np.float32),
    (12, 4, np.float64),
    (12, 3, np.float32),
    (16, 3, np.float64),
    (16, 1, np.float32),
]


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("N,C,dtype", _RANDOM_CASES)
@pytest.mark.parametrize("method", DISCRETE)
def test_blur_cube_matches_ref_angular_random(method, N, C, dtype, alpha):
    faces = random_cube(N, C, dtype)
    out = blur(faces, alpha, method)
    assert_matches_ref_angular(out, faces, alpha, rtol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("N,dtype", [(16, np.float32), (24, np.float64)])
@pytest.mark.parametrize("method", DISCRETE)
def test_blur_cube_matches_ref_angular_hdri(method, N, dtype, alpha):
    # "city" is strictly positive (min 0.0054, max 35456: a sun 7e6 times the
    # darkest sky), a realistic dynamic range for accumulation errors.
    faces = hdri_cube("city", N, dtype)
    out = blur(faces, alpha, method)
    assert_matches_ref_angular(out, faces, alpha, rtol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [10, 25, 60])
@pytest.mark.parametrize("data", ["random", "hdri"])
def test_blur_cube_block_matches_ref_angular_n32(data, alpha):
    # N=32: enough texels for a quadtree with several levels of >= 8x8
    # blocks, so the H0/H1/H2 classification is exercised (the SPEC warns
    # the paper's projection can misclassify ~1/1400 blocks as H0).
    N = 32
    faces = random_cube(N, 3, np.float64) if data == "random" else hdri_cube("sunrise", N, np.float64)
    faces = np.maximum(faces, 1e-6)   # relative measure needs > 0
    out = blur(faces, alpha, "block")
    assert_matches_ref_angular(out, faces, alpha, rtol=1e-5)


_BLOCK_CASES = [(8, 3, np.float64), (16, 3, np.float32), (24, 4, np.float64), (32, 1, np.float32)]


@pytest.mark.slow
@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("N,C,dtype", _BLOCK_CASES)
def test_blur_cube_block_equals_angular(N, C, dtype, alpha):
    faces = random_cube(N, C, dtype, seed=7)
    a = blur(faces, alpha, "angular")
    b = blur(faces, alpha, "block")
    r = max_rel(b, a)
    assert r <= 1e-5, f"block vs angular max rel diff {r:.3e} (N={N}, alpha={alpha})"


# --------------------------------------------------------------------------
# properties every method must have
# --------------------------------------------------------------------------

@pytest.mark.parametrize("alpha", [1e-3, 0.5, 5, 30, 90, 150, 179.9, 180])
@pytest.mark.parametrize("N,C,dtype", [(8, 3, np.float64), (16, 1, np.float32), (12, 4, np.float32)])
@pytest.mark.parametrize("method", ALL_METHODS)
def test_blur_cube_constant_in_constant_out(method, N, C, dtype, alpha):
    value = np.array([0.7, 3.25, 1e-3, 12.0][:C])
    faces = np.broadcast_to(value, (6, N, N, C)).astype(dtype)
    out = blur(faces, alpha, method)
    expect = np.broadcast_to(value.astype(dtype), out.shape)
    r = max_rel(out, expect)
    assert r <= 1e-6, f"constant -> max rel deviation {r:.3e}"


@pytest.mark.parametrize("N", [8, 16])
@pytest.mark.parametrize("method", ALL_METHODS)
def test_blur_cube_tiny_alpha_identity(method, N):
    # theta = 5e-4 deg is far below half a texel: the cone around a texel
    # centre holds only that centre (ФУМ) / lies inside that texel (exact).
    faces = random_cube(N, 3, np.float64, seed=3)
    out = blur(faces, 1e-3, method)
    r = max_rel(out, faces)
    assert r <= 1e-6, f"alpha=1e-3 deg: max rel deviation from input {r:.3e}"


_ENERGY_ALPHAS = [20, 40, 60, 120, 180]


def _energy_errors(method, alpha, N=16):
    om = omega_cube(N)
    errs = {}
    for name, faces in [("random", random_cube(N, 3, np.float64, seed=11)),
                        ("city", hdri_cube("city", N, np.float64)),
                        ("sunrise", hdri_cube("sunrise", N, np.float64))]:
        out = np.asarray(blur(faces, alpha, method), dtype=np.float64)
        e = (om * out).sum(axis=(0, 1, 2)) / (om * faces).sum(axis=(0, 1, 2)) - 1.0
        errs[name] = float(np.max(np.abs(e)))
    return errs


@pytest.mark.parametrize("alpha", _ENERGY_ALPHAS)
@pytest.mark.parametrize("method", DISCRETE)
def test_blur_cube_energy_discrete(method, alpha):
    # ФУМ: sum_o W_o B_o = sum_i W_i L_i g_i with g_i = sum_o W_o K_oi / D_o,
    # D_o = sum_i W_i K_oi the cap area as actually summed; sum_i W_i g_i = 4 pi
    # exactly (so constants are kept) but g_i itself fluctuates with the
    # texel-centre discretisation of the cap: at N=16, max |g_i - 1| is 12%
    # (alpha 20), 4.5% (60), 2% (120), 0.1% (180), measured with the
    # reference. So there is no 2% guarantee for arbitrary inputs (a delta can
    # be off by 12%); for inputs whose energy is spread over many texels the
    # fluctuations average out. Measured with the reference (N=16): random
    # <= 0.08%, city <= 0.25%, sunrise (a sun in few texels) <= 0.7% for
    # alpha >= 20. Hence 2%.
    errs = _energy_errors(method, alpha)
    print(f"energy {method} alpha={alpha}: {errs}")
    assert max(errs.values()) <= 0.02, f"energy relative error {errs}"


@needs_exact
@pytest.mark.parametrize("alpha", _ENERGY_ALPHAS)
def test_blur_cube_energy_exact(alpha):
    # The continuous cap mean keeps integral B = integral L exactly; what is
    # left is the midpoint quadrature of B at the texel centres. Measured
    # with ref_continuous (subsamples 32) at N=16: random <= 1e-4, city
    # <= 3.6e-4, sunrise 1.16e-3 at alpha=20 (its sun covers a few texels,
    # so B has sharp features the midpoint rule sees), <= 6.3e-4 at alpha
    # >= 40. The 1e-3 bound is therefore applied to random and city at all
    # alpha, and to sunrise from alpha 40 on.
    errs = _energy_errors("exact", alpha)
    print(f"energy exact alpha={alpha}: {errs}")
    if alpha < 40:
        errs.pop("sunrise")
    assert max(errs.values()) <= 1e-3, f"energy relative error {errs}"


@pytest.mark.parametrize("alpha", _ENERGY_ALPHAS)
def test_blur_cube_energy_imitation(alpha):
    # ИР blurs each face separately with a stationary disk and blends with
    # c(x, y) in [0.289, 0.5]: nothing in it keeps energy; only a loose 10%.
    errs = _energy_errors("imitation", alpha)
    print(f"energy imitation alpha={alpha}: {errs}")
    assert max(errs.values()) <= 0.10, f"energy relative error {errs}"


@pytest.mark.slow
@pytest.mark.parametrize("N,alpha", [(8, 40), (8, 75), (12, 37)])
@pytest.mark.parametrize("method", ALL_METHODS)
def test_blur_cube_commutes_with_cube_rotations(method, N, alpha):
    assert _tie_free(N, alpha)            # no rounding-decided inclusion
    tol = 1e-5 if method == "imitation" else 1e-6
    if method == "exact":
        # exact integrates along lines of texels and by quadrature across them;
        # a rotation can turn rows into columns, so it commutes to the
        # quadrature's accuracy, not to rounding (measured worst 2.2e-3 per
        # texel at these tiny N = 8, 12, where a texel spans 11 degrees).
        tol = 5e-3
    faces = random_cube(N, 3, np.float64, seed=5)
    base = np.asarray(blur(faces, alpha, method), dtype=np.float64)
    worst = []
    for k, R in enumerate(ref_rotations()):
        lhs = np.asarray(blur(ref_rotate_cube(faces, R), alpha, method), dtype=np.float64)
        rhs = ref_rotate_cube(base, R)
        worst.append((max_rel(lhs, rhs), k, R.tolist()))
    bad = [w for w in worst if w[0] > tol]
    assert not bad, (f"{len(bad)} of 24 rotations break commutation (> {tol:g}); "
                     f"worst {max(worst)}")


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("method", ALL_METHODS)
def test_blur_cube_linear(method, dtype):
    N, C, alpha = 12, 3, 33
    L1 = random_cube(N, C, dtype, seed=21)
    L2 = random_cube(N, C, dtype, seed=22)
    a, b = 2.5, 0.75
    mix = (a * L1.astype(np.float64) + b * L2.astype(np.float64)).astype(dtype)
    lhs = np.asarray(blur(mix, alpha, method), dtype=np.float64)
    rhs = a * np.asarray(blur(L1, alpha, method), np.float64) + b * np.asarray(blur(L2, alpha, method), np.float64)
    tol = 2e-5 if dtype == np.float32 else 1e-9
    if method == "exact":
        # exact refines its quadrature where the data has bright edges (an
        # adaptive rule, chosen per input): linear to the quadrature's own
        # accuracy, not to rounding. Measured 1.8e-5 here; its error against
        # the continuous integral is ~4e-4.
        tol = max(tol, 1e-4)
    r = max_rel(lhs, rhs)
    assert r <= tol, f"linearity max rel diff {r:.3e} > {tol:g}"


# delta positions (face, row, col): face interior, face edge, cube corner, other faces
_DELTAS = [(4, 7, 9), (0, 0, 5), (2, 15, 15), (5, 3, 0), (1, 15, 8), (3, 0, 0)]


@pytest.mark.parametrize("delta", _DELTAS)
@pytest.mark.parametrize("method", DISCRETE)
def test_blur_cube_delta_support_discrete(method, delta):
    N, alpha = 16, 37
    assert _tie_free(N, alpha)
    faces = np.zeros((6, N, N, 1))
    faces[delta] = 1000.0
    out = np.asarray(blur(faces, alpha, method))[..., 0]
    d = ref_face_directions(N)
    expect = (d @ d[delta]) >= np.cos(np.radians(alpha) / 2)
    got = out != 0
    assert np.all(out >= 0)
    missing, extra = int((expect & ~got).sum()), int((got & ~expect).sum())
    assert missing == 0 and extra == 0, (
        f"support: {expect.sum()} expected texels, {missing} missing, {extra} extra")


@needs_exact
@pytest.mark.parametrize("delta", _DELTAS)
def test_blur_cube_delta_support_exact(delta):
    # The exact cap mean is nonzero at t iff the cap meets the delta texel:
    # certainly where the texel centre is inside the cone, never where
    # angle(t, centre) - r >= theta (r: the texel's corner radius).
    N, alpha = 16, 37
    theta = np.radians(alpha) / 2
    faces = np.zeros((6, N, N, 1))
    faces[delta] = 1000.0
    out = np.asarray(blur(faces, alpha, "exact"))[..., 0]
    d = ref_face_directions(N)
    ang = np.arccos(np.clip(d @ d[delta], -1, 1))
    r = ref_texel_radii(N)[delta[1], delta[2]]
    must = ang < theta - 1e-9
    never = ang - r >= theta + 1e-9
    assert np.all(out >= -1e-12)
    assert np.all(out[must] > 0), f"{int((out[must] <= 0).sum())} texels with centre in cone are 0"
    # rounding of prefix-sum differences may leave ~1e-14 where the cap
    # cannot reach (measured 2.5e-14 against ~10 inside): far below anything real
    assert np.all(out[never] <= 1e-12 * out.max()), (
        f"{int((out[never] > 1e-12 * out.max()).sum())} texels out of reach are nonzero"
    )


# --------------------------------------------------------------------------
# exact: continuous ground truth and closed form
# --------------------------------------------------------------------------

@pytest.mark.slow
@needs_exact
@pytest.mark.parametrize("alpha", [10, 25, 40])
def test_blur_cube_exact_matches_ref_continuous(alpha):
    # 50 random texels of a real HDRI at N=32. ref_continuous with 128
    # sub-samples per side is itself converged to < 1e-4 here (measured vs
    # 1024: 2.6e-5 at 256, 4.6e-4 at 64, alpha=10), well below 2e-3.
    N = 32
    faces = hdri_cube("city", N, np.float64)
    out = np.asarray(blur(faces, alpha, "exact"), dtype=np.float64)
    rng = np.random.default_rng(alpha)
    idx = rng.choice(6 * N * N, 50, replace=False)
    dirs = ref_face_directions(N).reshape(-1, 3)[idx]
    ref = ref_continuous(faces, alpha, dirs, subsamples=128)
    w = np.tile(ref_solid_angles(N).ravel(), 6)[idx]
    err = ref_weighted_rel_l1(out.reshape(-1, 3)[idx], ref, w)
    assert err <= 2e-3, f"exact vs continuous reference: relative L1 {err:.3e}"


def _zonal(N, seed=0):
    rng = np.random.default_rng(seed)
    k = rng.normal(size=3)
    k /= np.linalg.norm(k)
    x = ref_face_directions(N) @ k                              # (6,N,N)
    L = np.stack([npleg.legval(x, [0] * l + [1]) for l in range(1, 9)], axis=-1)
    return L                                                   # l = 1..8


def _zonal_lambda(alpha):
    c = np.cos(np.radians(alpha) / 2)
    P = lambda l: npleg.legval(c, [0] * l + [1])  # noqa: E731
    return np.array([(P(l - 1) - P(l + 1)) / ((2 * l + 1) * (1 - c)) for l in range(1, 9)])


def _zonal_error(method, alpha, N=64):
    L = _zonal(N)
    out = np.concatenate([np.asarray(blur(np.ascontiguousarray(L[..., a:a + 4]), alpha, method),
                                     dtype=np.float64) for a in (0, 4)], axis=-1)
    return np.abs(out - _zonal_lambda(alpha) * L).reshape(-1, 8).max(axis=0)   # per l


@pytest.mark.slow
@needs_exact
@pytest.mark.parametrize("alpha", [10, 25, 40])
def test_blur_cube_exact_zonal_closed_form(alpha):
    # Texel values are P_l at the centres (piecewise-constant input).
    # ref_continuous on 150 sampled texels (N=64) is within 2.2e-3 (l=8, alpha 10).
    err = _zonal_error("exact", alpha)
    assert np.all(err < 6e-3), f"max abs error per l=1..8: {np.round(err, 5).tolist()}"


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [10, 25, 40])
def test_blur_cube_angular_zonal_closed_form(alpha):
    # ФУМ's binary texel-centre inclusion is coarser: brute force ref_angular
    # at N=64 (all 24576 texels) gives a max abs error of 0.0057 (l=1) to
    # 0.0211 (l=8) at alpha 10, 0.0164 at 20, 0.0084 at 30, 0.0076 at 40.
    # Bound 0.03 (1.4x the worst measured).
    err = _zonal_error("angular", alpha)
    assert np.all(err < 0.03), f"max abs error per l=1..8: {np.round(err, 5).tolist()}"


# --------------------------------------------------------------------------
# array handling
# --------------------------------------------------------------------------

@pytest.mark.parametrize("C", [1, 3, 4])
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("method", ALL_METHODS)
def test_blur_cube_shape_dtype_input_untouched(method, dtype, C):
    faces = random_cube(8, C, dtype, seed=31)
    keep = faces.copy()
    out = blur(faces, 45, method)
    assert np.array_equal(faces, keep), "input was modified"
    assert isinstance(out, np.ndarray)
    assert out.shape == faces.shape
    assert out.dtype == faces.dtype
    assert not np.shares_memory(out, faces)
    assert np.all(np.isfinite(out))


# --------------------------------------------------------------------------
# self-checks of the reference (independent of the library)
# --------------------------------------------------------------------------

@pytest.mark.parametrize("N", [1, 3, 8])
def test_reference_geometry(N):
    om = ref_solid_angles(N)
    assert abs(6 * om.sum() - 4 * np.pi) < 1e-12
    d = ref_face_directions(N)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1)
    ax = np.argmax(np.abs(d), axis=-1)
    sign = np.take_along_axis(d, ax[..., None], -1)[..., 0] < 0
    assert np.array_equal(2 * ax + sign, np.broadcast_to(np.arange(6)[:, None, None], ax.shape))


def test_reference_rotations_group():
    Rs = ref_rotations()
    keys = {tuple(R.ravel()) for R in Rs}
    assert len(keys) == 24
    assert all(tuple((A @ B).ravel()) in keys for A in Rs for B in Rs)
    d = ref_face_directions(6)
    for R in Rs:   # radiance at d is the input's at R^T d
        assert np.allclose(ref_rotate_cube(d, R), d @ R)


def test_reference_continuous_self_consistent():
    N = 8
    faces = random_cube(N, 2, np.float64, seed=41)
    dirs = np.random.default_rng(0).normal(size=(12, 3))
    tree = ref_continuous(faces, 50, dirs, subsamples=16)
    flat = ref_continuous(faces, 50, dirs, subsamples=16, tree=False)
    assert np.allclose(tree, flat, rtol=1e-12)
    const = ref_continuous(np.full((6, N, N, 1), 0.3), 50, dirs, subsamples=8)
    assert np.allclose(const, 0.3, rtol=1e-13)
    # a cap far below a sub-texel: the value of the texel holding t
    d0 = ref_face_directions(N).reshape(-1, 3)[:5]
    tiny = ref_continuous(faces, 1e-4, d0, subsamples=4)
    assert np.allclose(tiny, faces.reshape(-1, 2)[:5])
    # the whole sphere: the solid-angle-weighted mean
    full = ref_continuous(faces, 360, dirs[:2], subsamples=4)
    om = omega_cube(N)
    assert np.allclose(full, (om * faces).sum((0, 1, 2)) / (4 * np.pi))
