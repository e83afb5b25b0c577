"""Slow, obviously-correct float64 reference implementations for cross-checks.

Written from ``/work/shared/SPEC.md`` alone: nothing here imports or reads
``cubefilt_core``, so a convention bug in the library (face order, texel
orientation, solid angles, equirect mapping) shows up as a test failure
instead of cancelling out.

Conventions (SPEC.md, restated so this file can be checked by eye):

* ``faces[f, row, col, channel]``, shape ``(6, N, N, C)``, faces in OpenGL
  order +X, -X, +Y, -Y, +Z, -Z.
* texel (row j, col i): ``s = 2(i+0.5)/N - 1``, ``t = 2(j+0.5)/N - 1``;
  unnormalised directions

  ====  ===============
  face  direction
  ====  ===============
  +X    ( 1, -t, -s)
  -X    (-1, -t,  s)
  +Y    ( s,  1,  t)
  -Y    ( s, -1, -t)
  +Z    ( s, -t,  1)
  -Z    (-s, -t, -1)
  ====  ===============

* texel solid angle: ``A(x, y) = atan2(x*y, sqrt(x^2 + y^2 + 1))``; texel
  ``[x0,x1]x[y0,y1]`` has ``A(x0,y0) - A(x0,y1) - A(x1,y0) + A(x1,y1)``,
  with x along s (columns) and y along t (rows).
* equirect: ``u = 0.5 - atan2(y, x)/(2 pi)``, ``v = 0.5 + asin(z)/pi``, row 0
  at the top, ``v = 1 - (row + 0.5)/H`` (so ``u = (col + 0.5)/W``).
* the cone has FULL opening angle ``alpha_deg``; half-angle ``theta = alpha/2``.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

__all__ = [
    "ref_face_point",
    "ref_face_directions",
    "ref_face_directions_unnormalised",
    "ref_solid_angles",
    "ref_texel_radii",
    "ref_angular",
    "ref_angular_tie_candidates",
    "ref_continuous",
    "ref_rotations",
    "ref_rotate_cube",
    "ref_equirect_to_cube",
    "ref_hdri_path",
    "ref_load_hdri_cube",
    "ref_weighted_rel_l1",
]


# --------------------------------------------------------------------------
# geometry
# --------------------------------------------------------------------------

def _dir_unnorm(face, s, t):
    """Unnormalised direction of face ``face`` at face coords (s, t); SPEC table."""
    s = np.asarray(s, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    one = np.ones(np.broadcast(s, t).shape)
    s = np.broadcast_to(s, one.shape)
    t = np.broadcast_to(t, one.shape)
    if face == 0:   # +X
        comps = (one, -t, -s)
    elif face == 1:  # -X
        comps = (-one, -t, s)
    elif face == 2:  # +Y
        comps = (s, one, t)
    elif face == 3:  # -Y
        comps = (s, -one, -t)
    elif face == 4:  # +Z
        comps = (s, -t, one)
    elif face == 5:  # -Z
        comps = (-s, -t, -one)
    else:
        raise ValueError(f"face must be 0..5; got {face}")
    return np.stack(comps, axis=-1)


def ref_face_point(face, s, t):
    """The point (s, t) of face ``face`` on the unit cube, as SPEC's direction table gives it (unnormalised)."""
    return _dir_unnorm(face, s, t)


def _dir_to_face_st(e):
    """Inverse of the SPEC table for directions ``e`` (..., 3), any length.

    Returns (face, s, t): face from the largest |component| and its sign,
    then e is scaled so that component is +-1 and s, t are read back.
    """
    e = np.asarray(e, dtype=np.float64)
    ax = np.argmax(np.abs(e), axis=-1)
    major = np.take_along_axis(e, ax[..., None], axis=-1)[..., 0]
    face = 2 * ax + (major < 0)
    q = e / np.abs(major)[..., None]
    x, y, z = q[..., 0], q[..., 1], q[..., 2]
    s = np.empty(face.shape)
    t = np.empty(face.shape)
    table = {
        0: (-z, -y),   # +X: ( 1, -t, -s)
        1: (z, -y),    # -X: (-1, -t,  s)
        2: (x, z),     # +Y: ( s,  1,  t)
        3: (x, -z),    # -Y: ( s, -1, -t)
        4: (x, -y),    # +Z: ( s, -t,  1)
        5: (-x, -y),   # -Z: (-s, -t, -1)
    }
    for f, (sf, tf) in table.items():
        m = face == f
        s[m] = sf[m]
        t[m] = tf[m]
    return face, s, t


def _texel_st(N):
    c = 2.0 * (np.arange(N) + 0.5) / N - 1.0
    t, s = np.meshgrid(c, c, indexing="ij")   # t varies with row j, s with col i
    return s, t


def ref_face_directions_unnormalised(N):
    """(6, N, N, 3) float64 unnormalised texel-centre directions (SPEC table)."""
    s, t = _texel_st(N)
    return np.stack([_dir_unnorm(f, s, t) for f in range(6)])


def ref_face_directions(N):
    """(6, N, N, 3) float64 unit texel-centre directions (SPEC table)."""
    d = ref_face_directions_unnormalised(N)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _A(x, y):
    return np.arctan2(x * y, np.sqrt(x * x + y * y + 1.0))


def _rect_solid_angle(x0, x1, y0, y1):
    """Exact solid angle of the face rectangle [x0,x1]x[y0,y1] (broadcasts)."""
    return _A(x0, y0) - _A(x0, y1) - _A(x1, y0) + _A(x1, y1)


def ref_solid_angles(N):
    """(N, N) float64 exact texel solid angles, [row j, col i] (same on every face)."""
    e = 2.0 * np.arange(N + 1) / N - 1.0
    x0, x1 = e[None, :-1], e[None, 1:]    # along s: columns
    y0, y1 = e[:-1, None], e[1:, None]    # along t: rows
    return _rect_solid_angle(x0, x1, y0, y1)


def ref_texel_radii(N):
    """(N, N) largest angle (rad) from each texel's centre to its 4 corners.

    The texel is a geodesic quadrilateral (its edges lie on great circles), so
    it lies inside the cap of this radius around its centre.
    """
    e = 2.0 * np.arange(N + 1) / N - 1.0
    s, t = _texel_st(N)
    c = _dir_unnorm(4, s, t)
    c = c / np.linalg.norm(c, axis=-1, keepdims=True)
    r = np.zeros((N, N))
    for ds, dt in itertools.product((0, 1), repeat=2):
        sc = e[None, ds:N + ds] * np.ones((N, 1))
        tc = e[dt:N + dt, None] * np.ones((1, N))
        k = _dir_unnorm(4, sc, tc)
        k = k / np.linalg.norm(k, axis=-1, keepdims=True)
        ang = np.arccos(np.clip(np.sum(c * k, axis=-1), -1.0, 1.0))
        r = np.maximum(r, ang)
    return r


def _flat(faces):
    faces = np.asarray(faces)
    if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2]:
        raise ValueError(f"faces must have shape (6, N, N, C); got {faces.shape}")
    N, C = faces.shape[1], faces.shape[3]
    return N, C, faces.astype(np.float64).reshape(6 * N * N, C)


# --------------------------------------------------------------------------
# ФУМ: discrete texel-centre inclusion
# --------------------------------------------------------------------------

def ref_angular(faces, alpha_deg, *, chunk=1024, return_ties=False, tie_eps=1e-12):
    """Brute-force ФУМ (angular extent filter), float64.

    Every output texel o is ``sum_i w_i L_i / sum_i w_i`` over ALL 6N^2 input
    texels i, ``w_i = Omega_i * [dot(t_o, t_i) >= cos(theta)]``.

    With ``return_ties=True`` also returns a (6, N, N) bool mask of output
    texels for which some input centre has ``|dot - cos(theta)| <= tie_eps``
    (inclusion there depends on float rounding, so two correct
    implementations may differ), and the ``(ties_in, ties_out)`` variants in
    which all such tied inputs are included resp. excluded.
    """
    N, C, L = _flat(faces)
    d = ref_face_directions(N).reshape(-1, 3)
    w = np.tile(ref_solid_angles(N).ravel(), 6)
    cos_t = np.cos(np.radians(alpha_deg) / 2.0)
    out = np.empty_like(L)
    ties = np.zeros(len(d), dtype=bool)
    alt_in = np.empty_like(L)
    alt_out = np.empty_like(L)
    for a in range(0, len(d), chunk):
        D = d[a:a + chunk] @ d.T
        W = np.where(D >= cos_t, w, 0.0)
        out[a:a + chunk] = (W @ L) / W.sum(axis=1, keepdims=True)
        if return_ties:
            T = np.abs(D - cos_t) <= tie_eps
            ties[a:a + chunk] = T.any(axis=1)
            Wi = np.where((D >= cos_t) | T, w, 0.0)
            Wo = np.where((D >= cos_t) & ~T, w, 0.0)
            alt_in[a:a + chunk] = (Wi @ L) / Wi.sum(axis=1, keepdims=True)
            alt_out[a:a + chunk] = (Wo @ L) / Wo.sum(axis=1, keepdims=True)
    out = out.reshape(6, N, N, C)
    if return_ties:
        return (out, ties.reshape(6, N, N),
                alt_in.reshape(6, N, N, C), alt_out.reshape(6, N, N, C))
    return out


# --------------------------------------------------------------------------
# continuous cap integral (ground truth of SPEC "The filter being approximated")
# --------------------------------------------------------------------------

def _subtexels(face, rows, cols, N, S):
    """Sub-texel unit centres (n, S*S, 3) and exact solid angles (n, S*S)."""
    h = 2.0 / N
    k = np.arange(S + 1) / S
    # edges of sub-cells, per texel: (n, S+1)
    xe = -1.0 + h * (cols[:, None] + k[None, :])
    ye = -1.0 + h * (rows[:, None] + k[None, :])
    om = _rect_solid_angle(xe[:, None, :-1], xe[:, None, 1:],
                           ye[:, :-1, None], ye[:, 1:, None])  # (n, S[t], S[s])
    xc = 0.5 * (xe[:, :-1] + xe[:, 1:])
    yc = 0.5 * (ye[:, :-1] + ye[:, 1:])
    sc = np.broadcast_to(xc[:, None, :], om.shape)
    tc = np.broadcast_to(yc[:, :, None], om.shape)
    dd = _dir_unnorm(face, sc, tc)
    dd = dd / np.linalg.norm(dd, axis=-1, keepdims=True)
    n = len(rows)
    return dd.reshape(n, S * S, 3), om.reshape(n, S * S)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _angle(a, b):
    """Angle between unit vectors (broadcast), accurate also for tiny angles."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def _cells_geometry(face, x0, y0, h):
    """Unit centres and corner radii of square face cells [x0,x0+h]x[y0,y0+h]."""
    cen = np.empty((len(x0), 3))
    rad = np.zeros(len(x0))
    for f in np.unique(face):
        m = face == f
        c = _unit(_dir_unnorm(int(f), x0[m] + 0.5 * h[m], y0[m] + 0.5 * h[m]))
        r = np.zeros(m.sum())
        for ds, dt in itertools.product((0.0, 1.0), repeat=2):
            k = _unit(_dir_unnorm(int(f), x0[m] + ds * h[m], y0[m] + dt * h[m]))
            r = np.maximum(r, _angle(c, k))
        cen[m] = c
        rad[m] = r
    return cen, rad


def _boundary_cover_tree(face, tex, N, S, tv, theta, cos_t):
    """Covered area per boundary texel, equal to the flat S x S centre test.

    Quadtree: a sub-cell wholly inside/outside (triangle inequality with its
    corner radius) contributes all/none of its sub-texels, exactly what the
    flat S x S centre test would give for it, so the result is the same as
    ``_boundary_cover_flat`` (to rounding) at a cost proportional to the
    boundary length. S must be a power of two.
    """
    n = len(tex)
    cover = np.zeros(n)
    h0 = 2.0 / N
    row, col = tex // N % N, tex % N
    owner = np.arange(n)
    fc = face.copy()
    x0 = -1.0 + h0 * col
    y0 = -1.0 + h0 * row
    h = np.full(n, h0)
    size = S  # sub-texels per side of the current cells
    while len(owner) and size > 1:
        # split every cell into 2 x 2
        half = 0.5 * h
        owner = np.repeat(owner, 4)
        fc = np.repeat(fc, 4)
        ox = np.tile([0.0, 1.0, 0.0, 1.0], len(x0))
        oy = np.tile([0.0, 0.0, 1.0, 1.0], len(x0))
        x0 = np.repeat(x0, 4) + ox * np.repeat(half, 4)
        y0 = np.repeat(y0, 4) + oy * np.repeat(half, 4)
        h = np.repeat(half, 4)
        size //= 2
        if size == 1:
            break
        cen, rad = _cells_geometry(fc, x0, y0, h)
        ang = _angle(cen, tv[None, :])
        rad = rad + 1e-12
        inside = ang + rad <= theta
        keep = ~inside & (ang - rad < theta)
        if inside.any():
            area = _rect_solid_angle(x0[inside], x0[inside] + h[inside],
                                     y0[inside], y0[inside] + h[inside])
            np.add.at(cover, owner[inside], area)
        owner, fc, x0, y0, h = owner[keep], fc[keep], x0[keep], y0[keep], h[keep]
    if len(owner):
        # finest level: sub-texels, counted by their centres
        cen = np.empty((len(x0), 3))
        for f in np.unique(fc):
            m = fc == f
            cen[m] = _unit(_dir_unnorm(int(f), x0[m] + 0.5 * h[m], y0[m] + 0.5 * h[m]))
        hit = cen @ tv >= cos_t
        area = _rect_solid_angle(x0[hit], x0[hit] + h[hit], y0[hit], y0[hit] + h[hit])
        np.add.at(cover, owner[hit], area)
    return cover


def _boundary_cover_flat(face, tex, N, S, tv, cos_t):
    """Covered area per boundary texel: S x S sub-texels, each by its centre."""
    cover = np.zeros(len(tex))
    row, col = tex // N % N, tex % N
    for f in np.unique(face):
        m = np.nonzero(face == f)[0]
        sd, so = _subtexels(int(f), row[m], col[m], N, S)
        cover[m] = np.where(sd @ tv >= cos_t, so, 0.0).sum(axis=1)
    return cover


def ref_continuous(faces, alpha_deg, dirs, subsamples=16, *, tree=None):
    """Continuous cap mean ``B(t) = (1/|cap|) * integral_cap L dw`` for (M, 3) dirs.

    The input is piecewise constant per texel. A texel whose centre is at
    angle ``a`` from t and whose corners are at most ``r`` from its centre is
    taken whole when ``a + r <= theta`` (fully inside; triangle inequality on
    the sphere), skipped when ``a - r >= theta`` (fully outside), and
    otherwise split into ``subsamples x subsamples`` sub-texels with their
    own exact solid angles (atan2 formula on the sub-texel edges), each
    counted by its centre. ``|cap|`` is the area actually summed, so a
    constant input gives the constant exactly. A cap holding no sub-texel
    centre at all (theta below ~a sub-texel) takes the value of the texel
    containing t. Returns (M, C) float64.

    When ``subsamples`` is a power of two the sub-texels are visited by a
    quadtree (same result, cost ~ boundary length), so 256 is affordable;
    ``tree=False`` forces the flat subdivision (used to cross-check).
    """
    faces = np.asarray(faces)
    N, C, L = _flat(faces)
    dirs = _unit(np.asarray(dirs, dtype=np.float64).reshape(-1, 3))
    theta = np.radians(alpha_deg) / 2.0
    cos_t = np.cos(theta)
    S = int(subsamples)
    pow2 = S >= 1 and (S & (S - 1)) == 0
    if tree is None:
        tree = pow2
    if tree and not pow2:
        raise ValueError(f"subsamples must be a power of two for tree=True; got {S}")
    cen = ref_face_directions(N).reshape(-1, 3)
    om = np.tile(ref_solid_angles(N).ravel(), 6)
    rad = np.tile(ref_texel_radii(N).ravel(), 6) + 1e-12
    fidx = np.arange(6 * N * N) // (N * N)
    out = np.empty((len(dirs), C))
    for m, tv in enumerate(dirs):
        ang = _angle(cen, tv[None, :])
        inside = ang + rad <= theta
        bnd = ~inside & (ang - rad < theta)
        num = om[inside] @ L[inside]
        den = om[inside].sum()
        bi = np.nonzero(bnd)[0]
        if len(bi):
            if tree:
                cover = _boundary_cover_tree(fidx[bi], bi, N, S, tv, theta, cos_t)
            else:
                cover = _boundary_cover_flat(fidx[bi], bi, N, S, tv, cos_t)
            num = num + cover @ L[bi]
            den = den + cover.sum()
        if den > 0:
            out[m] = num / den
        else:
            # cap smaller than a sub-texel and holding no sub-texel centre:
            # it lies (essentially) in the texel containing t.
            f, s, t = _dir_to_face_st(tv)
            col = min(int((s + 1.0) * N / 2.0), N - 1)
            row = min(int((t + 1.0) * N / 2.0), N - 1)
            out[m] = L[(int(f) * N + row) * N + col]
    return out


# --------------------------------------------------------------------------
# cube symmetries
# --------------------------------------------------------------------------

def ref_rotations():
    """The 24 rotations of the cube: signed permutation matrices with det +1."""
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            R = np.zeros((3, 3), dtype=np.int64)
            for r, (c, sg) in enumerate(zip(perm, signs)):
                R[r, c] = sg
            if round(np.linalg.det(R)) == 1:
                mats.append(R)
    assert len(mats) == 24
    return mats


def ref_rotate_cube(faces, R):
    """Cube whose radiance in direction d is ``faces``' radiance in ``R^T d``.

    R permutes texel centres exactly, so this is a pure gather: for each
    output texel, map its (exact, unnormalised) direction by R^T, find the
    face from the largest |component| and invert the SPEC table for (s, t),
    hence (row, col).
    """
    faces = np.asarray(faces)
    N = faces.shape[1]
    R = np.asarray(R)
    d = ref_face_directions_unnormalised(N)             # (6,N,N,3)
    e = d @ R                                           # row-vector form of R^T d
    face, s, t = _dir_to_face_st(e)
    col = np.rint((s + 1.0) * N / 2.0 - 0.5).astype(np.int64)
    row = np.rint((t + 1.0) * N / 2.0 - 0.5).astype(np.int64)
    assert np.allclose((s + 1.0) * N / 2.0 - 0.5, col, atol=1e-9)
    assert np.allclose((t + 1.0) * N / 2.0 - 0.5, row, atol=1e-9)
    return faces[face, row, col]


# --------------------------------------------------------------------------
# equirect -> cube, real HDRIs
# --------------------------------------------------------------------------

def ref_equirect_to_cube(img, N, ss=4):
    """Box-filtered (ss x ss nearest samples per texel) equirect -> (6, N, N, C) float64."""
    img = np.asarray(img, dtype=np.float64)
    H, W, C = img.shape
    k = (np.arange(ss) + 0.5) / ss
    pos = 2.0 * (np.arange(N)[:, None] + k[None, :]).ravel() / N - 1.0   # N*ss
    tt, sg = np.meshgrid(pos, pos, indexing="ij")
    out = np.empty((6, N, N, C))
    for f in range(6):
        d = _dir_unnorm(f, sg, tt)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        u = 0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2.0 * np.pi)
        v = 0.5 + np.arcsin(np.clip(d[..., 2], -1.0, 1.0)) / np.pi
        col = np.floor(u * W).astype(np.int64) % W
        row = np.clip(np.floor((1.0 - v) * H).astype(np.int64), 0, H - 1)
        smp = img[row, col]                                   # (N*ss, N*ss, C)
        out[f] = smp.reshape(N, ss, N, ss, C).mean(axis=(1, 3))
    return out


def ref_hdri_path(name):
    """Path of Blender's CC0 studio-light world ``name``.exr (where the core's data module finds it; no numerics)."""
    from cubefilt_core.data import studio_hdri

    path = studio_hdri(name)
    if path is None:
        raise FileNotFoundError(f"no studio HDRI {name!r}: install the bpy wheel (requirements.txt)")
    return str(path)


@functools.lru_cache(maxsize=None)
def _load_equirect(name):
    import OpenImageIO as oiio
    buf = oiio.ImageBuf(ref_hdri_path(name))
    px = buf.get_pixels(oiio.FLOAT)
    if px is None or px.size == 0:
        raise OSError(f"could not read {name}: {buf.geterror()}")
    px = np.asarray(px, dtype=np.float32)
    px.setflags(write=False)
    return px


def ref_load_hdri_cube(name, N, *, clip_min=0.0, ss=4):
    """(6, N, N, 3) float64 cube of a Blender studio-light world.

    The files contain tiny negative values from DWAB compression; values are
    clipped to ``>= clip_min`` (None: no clipping).
    """
    img = _load_equirect(name)
    cube = ref_equirect_to_cube(img, N, ss=ss)
    if clip_min is not None:
        cube = np.maximum(cube, clip_min)
    return cube


# --------------------------------------------------------------------------
# error measure (SPEC "Error measure")
# --------------------------------------------------------------------------

def ref_weighted_rel_l1(B, B_ref, omega):
    """``sum dOmega |B - B_ref| / sum dOmega |B_ref|``; omega broadcasts over B's leading axes."""
    B = np.asarray(B, dtype=np.float64)
    B_ref = np.asarray(B_ref, dtype=np.float64)
    w = np.asarray(omega, dtype=np.float64)
    while w.ndim < B.ndim:
        w = w[..., None]
    return float(np.sum(w * np.abs(B - B_ref)) / np.sum(w * np.abs(B_ref)))


def ref_angular_tie_candidates(faces, alpha_deg, out_index, *, tie_eps=1e-12, max_ties=12):
    """All ФУМ values output texel ``out_index`` (flat, or (f, j, i)) can take
    when the input centres exactly on the cone boundary
    (``|dot - cos(theta)| <= tie_eps``) are resolved either way.

    Returns (2^k, C) float64, k = number of tied inputs (k = 0: one row,
    the plain ФУМ value).
    """
    N, C, L = _flat(faces)
    if not np.isscalar(out_index) and np.ndim(out_index) == 1:
        out_index = np.ravel_multi_index(tuple(out_index), (6, N, N))
    d = ref_face_directions(N).reshape(-1, 3)
    w = np.tile(ref_solid_angles(N).ravel(), 6)
    cos_t = np.cos(np.radians(alpha_deg) / 2.0)
    D = d @ d[int(out_index)]
    tie = np.abs(D - cos_t) <= tie_eps
    base = (D >= cos_t) & ~tie
    k = int(tie.sum())
    if k > max_ties:
        raise ValueError(f"too many ties ({k}) at output {out_index}")
    num0 = w[base] @ L[base]
    den0 = w[base].sum()
    ti = np.nonzero(tie)[0]
    sel = np.array(list(itertools.product((0.0, 1.0), repeat=k))).reshape(-1, k)
    num = num0[None, :] + (sel * w[ti]) @ L[ti]
    den = den0 + sel @ w[ti]
    return num / den[:, None]


# --------------------------------------------------------------------------
# continuous cap mean of an equirect image (SPEC "Equirect inputs")
# --------------------------------------------------------------------------

#: Gauss-Legendre nodes and weights on [0, 1] for `ref_equirect_cap_mean`.
_GL_T, _GL_W = np.polynomial.legendre.leggauss(20)
_GL_T, _GL_W = 0.5 * (_GL_T + 1.0), 0.5 * _GL_W


def _ring_half_width(s, sin_c, cos_c, cos_t):
    """Half-width in longitude of the cap on the circle of latitude asin(s) (SPEC's cos Delta formula).

    Returns Delta in [0, pi] (pi: the whole circle is inside; 0: none of it,
    or a single point).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (cos_t - sin_c * s) / (cos_c * np.sqrt(np.maximum(1.0 - s * s, 0.0)))
    # 0 / 0 at a pole the cap's edge passes through: the numerator vanishes like (1 -+ s), the
    # denominator like sqrt(1 -+ s), so c -> 0 (near the pole the cap holds half of each small ring)
    c = np.where(np.isnan(c), 0.0, c)
    return np.arccos(np.clip(c, -1.0, 1.0))


def _overlap(lo, hi, half):
    """Length of [lo, hi] (relative longitudes, hi - lo <= 2 pi) inside [-half, half] modulo 2 pi."""
    total = np.zeros(np.broadcast(lo, hi, half).shape)
    for shift in (-2.0 * np.pi, 0.0, 2.0 * np.pi):
        a = np.maximum(lo + shift, -half)
        b = np.minimum(hi + shift, half)
        total += np.maximum(b - a, 0.0)
    return total


def ref_equirect_cap_mean(img, alpha_deg, rows, cols):
    """Continuous cap mean of an equirect image at the centres of pixels (rows, cols).

    Written from SPEC alone: pixel (r, c) covers longitudes
    ``[(0.5 - (c+1)/W) 2 pi, (0.5 - c/W) 2 pi]`` and latitudes
    ``[pi/2 - (r+1) pi/H, pi/2 - r pi/H]``; with ``s = sin(latitude)``,
    ``d omega = ds d lambda``. On the circle at s the cap covers the longitudes
    within ``Delta(s)`` of its centre (SPEC's formula), so a pixel's covered
    solid angle is ``integral ds |[lambda0, lambda1] cap [lambda_c - Delta(s),
    lambda_c + Delta(s)]|``. That integrand is smooth in s between the points
    where ``lambda_c +- Delta(s)`` crosses a column edge (found by bisection
    between the samples of a grid of 65 in each row, plus the s where Delta
    peaks) and where the ring's
    coverage starts, ends or becomes whole; each piece is integrated by
    20-point Gauss-Legendre after the substitution
    ``s = a + (b - a)(1 - cos(pi u))/2``, which removes the square-root
    behaviour of Delta at the cap's top and bottom. Accurate to about 1e-9
    relative; slow (milliseconds per covered row). Returns (M, C) float64,
    normalised by the covered solid angle actually summed.
    """
    img = np.asarray(img, dtype=np.float64)
    H, W, C = img.shape
    theta = np.radians(alpha_deg) / 2.0
    cos_t = np.cos(theta)
    rows = np.asarray(rows).reshape(-1)
    cols = np.asarray(cols).reshape(-1)
    lat_edges = np.pi / 2.0 - np.pi * np.arange(H + 1) / H
    lon_edges = (0.5 - np.arange(W + 1) / W) * 2.0 * np.pi   # col c spans [lon_edges[c+1], lon_edges[c]]
    out = np.empty((rows.size, C))
    for m, (r_out, c_out) in enumerate(zip(rows, cols)):
        lat_c = np.pi / 2.0 - (r_out + 0.5) * np.pi / H
        lon_c = (0.5 - (c_out + 0.5) / W) * 2.0 * np.pi
        sin_c, cos_c = np.sin(lat_c), np.cos(lat_c)
        lat_top = min(np.pi / 2.0, lat_c + theta)
        lat_bottom = max(-np.pi / 2.0, lat_c - theta)
        # relative longitudes of the column edges, in (-pi, pi]
        rel_lo = np.angle(np.exp(1j * (lon_edges[1:] - lon_c)))
        rel_hi = rel_lo + 2.0 * np.pi / W
        # the cap's widest longitude extent: the meridians tangent to it, asin(sin theta / cos lat_c), or the
        # whole circle when it holds a pole
        holds_pole = np.pi / 2.0 - abs(lat_c) <= theta
        max_half = np.pi if holds_pole else np.arcsin(min(1.0, np.sin(theta) / cos_c))
        num = np.zeros(C)
        den = 0.0
        for r in range(H):
            lat_a, lat_b = max(lat_edges[r + 1], lat_bottom), min(lat_edges[r], lat_top)
            if lat_b <= lat_a:
                continue
            s_a, s_b = np.sin(lat_a), np.sin(lat_b)
            # Delta(s) rises to its largest at s* = sin(lat_c) / cos(theta) (where d/ds of SPEC's formula
            # vanishes) and falls after: with s* on the grid, a level is crossed at most once between samples
            peak = sin_c / cos_t
            grid = np.unique(np.concatenate([np.linspace(s_a, s_b, 65), [peak] if s_a < peak < s_b else []]))
            half = _ring_half_width(grid, sin_c, cos_c, cos_t)
            near = np.minimum(np.abs(rel_lo), np.abs(rel_hi)) <= max_half + 1e-12
            near |= (rel_lo < 0) & (rel_hi > 0)
            columns = np.flatnonzero(near)
            # where Delta(s) crosses a column-edge offset e (or 0 / pi): vectorised bisection between grid samples
            levels = np.concatenate([np.abs(rel_lo[columns]), np.abs(rel_hi[columns]), [1e-300, np.pi - 1e-15]])
            f = half[None, :] - levels[:, None]
            which, at = np.nonzero(np.sign(f[:, :-1]) * np.sign(f[:, 1:]) < 0)
            lo, hi, f_lo = grid[at], grid[at + 1], f[which, at]
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                f_mid = _ring_half_width(mid, sin_c, cos_c, cos_t) - levels[which]
                same = np.sign(f_mid) == np.sign(f_lo)
                lo, f_lo, hi = np.where(same, mid, lo), np.where(same, f_mid, f_lo), np.where(same, hi, mid)
            breaks = np.unique(np.concatenate([[s_a, s_b], 0.5 * (lo + hi)]))
            a, b = breaks[:-1, None], breaks[1:, None]
            s = a + (b - a) * 0.5 * (1.0 - np.cos(np.pi * _GL_T))                      # (P, Q)
            ds_du = (b - a) * 0.5 * np.pi * np.sin(np.pi * _GL_T)
            hw = _ring_half_width(s, sin_c, cos_c, cos_t)                                 # (P, Q)
            cover = _overlap(rel_lo[columns], rel_hi[columns], hw[..., None])             # (P, Q, columns)
            weight = np.einsum("pq,pqc->c", _GL_W * ds_du, cover)
            num += weight @ img[r, columns]
            den += weight.sum()
        out[m] = num / den
    return out


def ref_equirect_solid_angles(H, W):
    """(H,) solid angle of one pixel of each row: ``(2 pi / W) (sin lat_top - sin lat_bottom)``."""
    lat = np.pi / 2.0 - np.pi * np.arange(H + 1) / H
    return (2.0 * np.pi / W) * (np.sin(lat[:-1]) - np.sin(lat[1:]))
