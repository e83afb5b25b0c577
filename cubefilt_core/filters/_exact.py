"""The "exact" cap filter: continuous coverage, O(rows) per output texel.

Placeholder docstring, replaced below once measured.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..errors import InvalidCubeError
from ..geometry import FACE_FRAMES, face_directions, texel_solid_angles
from ..progress import ProgressCallback, report

__all__ = ["exact_filter", "DEFAULT_SUBROWS"]

#: Samples per end row (the first and last texel row of the cap's footprint on
#: each face); interior rows take one sample at the row centre.
DEFAULT_SUBROWS = 2

#: Target number of (output texel, row sample) pairs per chunk: large enough to
#: amortise NumPy's per-call overhead, small enough to stay in cache-sized
#: temporaries (about 300 bytes live per pair, so ~40 MB per chunk).
_CHUNK_ELEMENTS = 1 << 16

_FRAMES_T = np.ascontiguousarray(FACE_FRAMES.reshape(18, 3).T)  # (3, 18)


# --------------------------------------------------------------------------
# quadrature of the end rows
# --------------------------------------------------------------------------


def _gauss_jacobi(n: int, alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Jacobi nodes and weights on [-1, 1] for (1-x)^alpha (1+x)^beta (Golub-Welsch)."""
    ab = alpha + beta
    k = np.arange(n, dtype=np.float64)
    diag = np.empty(n)
    diag[0] = (beta - alpha) / (ab + 2.0)
    if n > 1:
        kk = k[1:]
        diag[1:] = (beta * beta - alpha * alpha) / ((2 * kk + ab) * (2 * kk + ab + 2))
    kk = k[1:]
    off = np.sqrt(
        4 * kk * (kk + alpha) * (kk + beta) * (kk + ab)
        / ((2 * kk + ab) ** 2 * (2 * kk + ab + 1) * (2 * kk + ab - 1))
    )
    jac = np.diag(diag) + np.diag(off, 1) + np.diag(off, -1)
    nodes, vecs = np.linalg.eigh(jac)
    mu0 = 2.0 ** (ab + 1) * math.gamma(alpha + 1) * math.gamma(beta + 1) / math.gamma(ab + 2)
    return nodes, mu0 * vecs[0] ** 2


def _end_rules(n: int, rule: str) -> np.ndarray:
    """Nodes and weights on [0, 1] for the four kinds of end segment.

    Returns a (4, 2, n) array: ``[mode, 0]`` the nodes tau, ``[mode, 1]`` the
    weights, for ``sum_k w_k I(tau_k) ~ int_0^1 I(tau) d tau``. Modes: 0 no
    tangent (midpoint rule), 1 the cap's boundary is tangent to the row at
    tau = 0 (I ~ sqrt(tau): Gauss-Jacobi for the weight sqrt(tau), divided by
    it), 2 tangent at tau = 1 (mirror of 1), 3 tangent at both ends (I ~
    sqrt(tau (1 - tau)): Gauss-Chebyshev of the second kind). With
    ``rule="midpoint"`` all four are the midpoint rule.
    """
    tau = (np.arange(n) + 0.5) / n
    mid = np.stack([tau, np.full(n, 1.0 / n)])
    out = np.empty((4, 2, n))
    out[:] = mid
    if rule == "midpoint":
        return out
    x, w = _gauss_jacobi(n, 0.0, 0.5)
    t1 = (1.0 + x) / 2.0
    w1 = w * 2.0 ** -1.5 / np.sqrt(t1)
    out[1] = np.stack([t1, w1])
    out[2] = np.stack([1.0 - t1, w1])
    ang = np.arange(1, n + 1) * math.pi / (n + 1)
    out[3] = np.stack([(1.0 - np.cos(ang)) / 2.0, math.pi / (2 * (n + 1)) * np.sin(ang)])
    return out


# --------------------------------------------------------------------------
# geometry of the cap on a face plane
# --------------------------------------------------------------------------


def _axis_extent(dn: np.ndarray, p: np.ndarray, s2: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact range of one face coordinate over the cap's section of a face plane.

    The plane through the origin that contains the face line ``coord = x``
    (x along the axis whose cap-centre component is p, the other axis free)
    has normal ``e - x n`` (|.|^2 = 1 + x^2); it meets the double cone iff
    ``(p - x dn)^2 <= sin^2(theta) (1 + x^2)``, i.e.
    ``(dn^2 - s2) x^2 - 2 p dn x + p^2 - s2 <= 0``. Ellipse (dn^2 > s2, the
    cap wholly in front of the plane): the interval between the roots.
    Parabola / hyperbola (dn^2 <= s2): the solutions are two rays, one per
    nappe, or all x; the cap's own branch is unbounded in the direction of
    the in-plane projection of the centre, so it is the ray on the side of
    sign(p) (all x when p == 0 or the discriminant is negative). Only valid for
    faces with ``dn > -sin(theta)`` (the cap reaches the face's half-space).

    Returns unclipped (lo, hi); +-inf for unbounded ends.
    """
    av = dn * dn - s2
    bv = -p * dn
    cv = p * p - s2
    dv = s2 * (dn * dn + p * p - s2)
    sq = np.sqrt(np.maximum(dv, 0.0))
    q = -(bv + np.copysign(sq, bv))
    with np.errstate(divide="ignore", invalid="ignore"):
        r_near = cv / q
        # av == 0 (parabola) is the limit av -> 0- of the hyperbola branch.
        r_far = np.where(av != 0.0, q / np.where(av != 0.0, av, 1.0), -np.copysign(np.inf, q))
    lo = np.fmin(r_near, r_far)
    hi = np.fmax(r_near, r_far)
    ell = av > 0.0
    whole = ~ell & ((dv < 0.0) | (p == 0.0))
    pos = p > 0.0
    vlo = np.where(ell, lo, np.where(pos, hi, -np.inf))
    vhi = np.where(ell, hi, np.where(pos, np.inf, lo))
    vlo[whole] = -np.inf
    vhi[whole] = np.inf
    return vlo, vhi


# --------------------------------------------------------------------------
# the per-chunk work
# --------------------------------------------------------------------------


class _Filter:
    """Tables shared by all chunks of one `exact_filter` call (read-only)."""

    def __init__(self, faces: np.ndarray, alpha_deg: float, end_subrows: int,
                 interior_subrows: int, end_rule: str) -> None:
        n = faces.shape[1]
        nch = faces.shape[3]
        self.n = n
        self.nch = nch
        self.c1 = nch + 1
        theta = math.radians(alpha_deg) / 2.0
        self.hemisphere = alpha_deg >= 180.0
        if self.hemisphere:
            self.c2 = 0.0
            self.s2 = 1.0
            self.sin_t = 1.0
        else:
            self.c2 = math.cos(theta) ** 2
            self.s2 = math.sin(theta) ** 2
            self.sin_t = math.sin(theta)
        self.se = int(end_subrows)
        self.si = int(interior_subrows)
        self.rules = _end_rules(self.se, end_rule)
        # Channel-planar row prefix sums of (Omega L_0, ..., Omega L_{C-1}, Omega):
        # TP[c, (f n + j) (n + 1) + i] = sum_{i' < i} w[c, f, j, i'] for i = 0 .. n,
        # TW[c, ...] = TP[c, ... + 1] - TP[c, ...] (the texel's own weight, 0 at i = n).
        omega = texel_solid_angles(n)
        x = np.zeros((self.c1, 6, n, n + 1))
        np.multiply(np.moveaxis(faces, 3, 0), omega, out=x[:nch, :, :, :n])
        x[nch, :, :, :n] = omega
        tp = np.zeros((self.c1, 6, n, n + 1))
        np.cumsum(x[..., :n], axis=3, out=tp[..., 1:])
        tw = np.zeros_like(tp)
        # Re-derived from TP, so that P[i] - P[i] == 0 and P[j] - P[i+1] >= 0 for
        # j > i hold exactly (cumsums of non-negative numbers are monotone).
        np.subtract(tp[..., 1:], tp[..., :-1], out=tw[..., :-1])
        self.tp = tp.reshape(self.c1, -1)
        self.tw = tw.reshape(self.c1, -1)
        self.dirs = face_directions(n).reshape(-1, 3)

    # ----------------------------------------------------------------
    def run_chunk(self, texels: np.ndarray) -> np.ndarray:
        """Filtered values (K, C) of the output texels with flat indices `texels`."""
        n = self.n
        kt = texels.shape[0]
        d = self.dirs[texels]
        proj = (d @ _FRAMES_T).reshape(kt * 6, 3)
        dn = proj[:, 0]
        da = proj[:, 1]
        db = proj[:, 2]
        front = dn > -self.sin_t
        vlo, vhi = _axis_extent(dn, db, self.s2)
        slo, shi = _axis_extent(dn, da, self.s2)
        keep = front & (np.minimum(vhi, 1.0) > np.maximum(vlo, -1.0))
        keep &= np.minimum(shi, 1.0) > np.maximum(slo, -1.0)
        g = np.flatnonzero(keep)
        dn = dn[g]
        da = da[g]
        db = db[g]
        vlo = vlo[g]
        vhi = vhi[g]
        tex = g // 6
        face = g - 6 * tex
        a_coef = da * da - self.c2

        # Rows, in texel-row units y = (v + 1) n / 2.
        half = 0.5 * n
        yl = (np.maximum(vlo, -1.0) + 1.0) * half
        yh = (np.minimum(vhi, 1.0) + 1.0) * half
        jlo = np.minimum(yl.astype(np.int64), n - 1)
        jhi = np.minimum(np.ceil(yh).astype(np.int64) - 1, n - 1)
        jhi = np.maximum(jhi, jlo)
        nrows = jhi - jlo + 1
        # Is the range's end a tangent of the cap's boundary inside the face?
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_a = np.where(a_coef != 0.0, 1.0 / np.where(a_coef != 0.0, a_coef, 1.0), 0.0)
            st_lo = -(dn + vlo * db) * da * inv_a
            st_hi = -(dn + vhi * db) * da * inv_a
        tan_lo = (vlo > -1.0) & (np.abs(st_lo) < 1.0) & (a_coef != 0.0)
        tan_hi = (vhi < 1.0) & (np.abs(st_hi) < 1.0) & (a_coef != 0.0)
        if self.hemisphere:
            tan_lo[:] = False
            tan_hi[:] = False

        # Group kinds: the row interval is a ray towards +s (0), towards -s (1),
        # bounded (2); 3 and 4 are 0 and 1 on a parabola (A == 0), which also
        # need k > 0. The half-space (alpha = 180) has its own three kinds.
        if self.hemisphere:
            kinds = (da > 0.0, da < 0.0, da == 0.0)
        else:
            kinds = (
                (a_coef > 0.0) & (da > 0.0),
                (a_coef > 0.0) & (da < 0.0),
                a_coef < 0.0,
                (a_coef == 0.0) & (da > 0.0),
                (a_coef == 0.0) & (da < 0.0),
            )
        base = (face * n + jlo) * (n + 1)
        sums = np.zeros((self.c1, kt))
        for kind, sel in enumerate(kinds):
            gs = np.flatnonzero(sel)
            if gs.size == 0:
                continue
            par = (dn[gs], da[gs], db[gs], a_coef[gs], base[gs])
            tex_g = tex[gs]
            for cnt, loc, jrel, v, wt in self._elements(gs, jlo, jhi, nrows, yl, yh, tan_lo, tan_hi):
                if cnt is not None:
                    e_dn, e_da, e_db, e_a, e_base = (np.repeat(p, cnt) for p in par)
                    seg = cnt
                else:
                    e_dn, e_da, e_db, e_a, e_base = (np.take(p, loc) for p in par)
                    seg = np.bincount(loc, minlength=gs.size)
                x0, x1 = self._interval(kind, v, e_dn, e_da, e_db, e_a)
                e_base += jrel * (n + 1)
                # Elements come grouped by (texel, face), in texel order.
                nz = seg > 0
                starts = np.cumsum(seg) - seg
                self._accumulate(x0, x1, e_base, wt, starts[nz], tex_g[nz], sums)
        return (sums[: self.nch] / sums[self.nch]).T

    # ----------------------------------------------------------------
    def _elements(self, gs, jlo, jhi, nrows, yl, yh, tan_lo, tan_hi):
        """Row samples of the groups gs, as (counts or None, group, row - jlo, v, weight or None)."""
        se = self.se
        si = self.si
        n = self.n
        jlo_g = jlo[gs]
        nr_g = nrows[gs]
        out = []
        # Interior rows jlo+1 .. jhi-1, si samples each at sub-row centres.
        ni = np.maximum(nr_g - 2, 0)
        tot = int(ni.sum())
        if tot:
            start = np.cumsum(ni) - ni
            jrel = np.arange(1, tot + 1, dtype=np.int64)
            jrel -= np.repeat(start, ni)
            y = np.repeat(jlo_g.astype(np.float64), ni)
            y += jrel
            if si == 1:
                y *= 2.0 / n
                y += 1.0 / n - 1.0
                out.append((ni, None, jrel, y, None))
            else:
                cnt = ni * si
                jrel = np.repeat(jrel, si)
                y = np.repeat(y, si) + np.tile((np.arange(si) + 0.5) / si, tot)
                y *= 2.0 / n
                y -= 1.0
                out.append((cnt, None, jrel, y, np.full(y.shape, 1.0 / si)))
        # End segments: the first row [yl, min(jlo+1, yh)] and, if there are
        # two or more rows, the last [jhi, yh]; se samples each.
        two = nr_g >= 2
        nseg = 1 + two
        seg_loc = np.repeat(np.arange(gs.size), nseg)
        last = np.zeros(seg_loc.size, dtype=bool)
        last[np.cumsum(nseg)[two] - 1] = True
        first = ~last
        jlo_s = jlo_g[seg_loc]
        jhi_s = jhi[gs][seg_loc]
        yl_s = yl[gs][seg_loc]
        yh_s = yh[gs][seg_loc]
        two_s = two[seg_loc]
        tlo_s = tan_lo[gs][seg_loc]
        thi_s = tan_hi[gs][seg_loc]
        seg_jrel = np.where(last, jhi_s - jlo_s, 0)
        seg_a = np.where(last, jhi_s.astype(np.float64), yl_s)
        seg_b = np.where(first & two_s, jlo_s + 1.0, yh_s)
        seg_len = seg_b - seg_a
        seg_mode = (first & tlo_s).astype(np.int64) + 2 * ((last | ~two_s) & thi_s)
        rule = self.rules[seg_mode]  # (nseg, 2, se)
        y = seg_a[:, None] + seg_len[:, None] * rule[:, 0]
        y *= 2.0 / n
        y -= 1.0
        w = seg_len[:, None] * rule[:, 1]
        out.append((None, np.repeat(seg_loc, se), np.repeat(seg_jrel, se), y.ravel(), w.ravel()))
        return out

    # ----------------------------------------------------------------
    def _interval(self, kind, v, dn, da, db, a):
        """Texel coordinates x0 <= x1 in [0, n] of the cap's interval on rows at v."""
        n = float(self.n)
        half = 0.5 * n
        k = db
        k *= v
        k += dn
        if self.hemisphere:
            # Half-space t.P >= 0: k + s da >= 0.
            if kind == 2:
                x1 = np.greater(k, 0.0).astype(np.float64)
                x1 *= n
                return np.zeros(k.shape), x1
            r = np.divide(k, da, out=da)
            np.negative(r, out=r)
            r += 1.0
            r *= half
            x = np.fmin(np.fmax(r, 0.0, out=r), n, out=r)
            if kind == 0:
                return x, np.full(k.shape, n)
            return np.zeros(k.shape), x
        c2 = self.c2
        u = np.multiply(v, v, out=v)
        u += 1.0
        kk = k * k
        cq = np.multiply(u, c2)
        np.subtract(kk, cq, out=cq)  # C = k^2 - c^2 (1 + v^2)
        u *= a
        u += kk
        u *= c2  # B^2 - A C = c^2 (k^2 + A (1 + v^2))
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.sqrt(u, out=u)  # NaN where the row misses the cone (bounded kind)
            b = np.multiply(k, da, out=da)
            np.copysign(q, b, out=q)
            q += b
            np.negative(q, out=q)
            r1 = np.divide(cq, q, out=cq)
            r2 = np.divide(q, a, out=q)
        if kind == 2:
            lo = np.fmin(r1, r2, out=kk)
            hi = np.fmax(r1, r2, out=r1)
        elif kind in (0, 3):
            lo = np.fmax(r1, r2, out=r1)
        else:
            hi = np.fmin(r1, r2, out=r1)
        if kind != 1 and kind != 4:
            lo += 1.0
            lo *= half
            x0 = np.fmin(np.fmax(lo, 0.0, out=lo), n, out=lo)
        if kind != 0 and kind != 3:
            hi += 1.0
            hi *= half
            x1 = np.fmin(np.fmax(hi, 0.0, out=hi), n, out=hi)
        if kind == 2:
            x1 *= k > 0.0  # the other nappe's interval
            np.maximum(x1, x0, out=x1)
        elif kind in (0, 3):
            if kind == 3:
                x0[k <= 0.0] = n
            x1 = np.full(x0.shape, n)
        else:
            if kind == 4:
                x1[k <= 0.0] = 0.0
            x0 = np.zeros(x1.shape)
        return x0, x1

    # ----------------------------------------------------------------
    def _accumulate(self, x0, x1, base, wt, starts, seg_tex, sums):
        """Add the rows' weighted sums over [x0, x1] to sums: segment s (from starts[s]) to texel seg_tex[s]."""
        n = self.n
        i0 = x0.astype(np.int64)
        np.minimum(i0, n - 1, out=i0)
        i1 = x1.astype(np.int64)
        np.minimum(i1, n - 1, out=i1)
        f0 = np.subtract(x0, i0, out=x0)
        f1 = np.subtract(x1, i1, out=x1)
        i0 += base
        i1 += base
        # sum = (P[i1] - P[i0 + diff]) + W[i1] f1 + W[i0] (diff - f0), diff = [i1 > i0]:
        # every term is >= 0 for non-negative input (P is monotone along a row;
        # when i1 == i0 it is W f1 - W f0 with f1 >= f0).
        diff = np.greater(i1, i0)
        a0 = np.subtract(diff, f0, out=f0)
        i0s = i0 + diff
        if wt is not None:
            a0 *= wt
            f1 *= wt
        p1 = np.take(self.tp, i1, axis=1, mode="clip")
        p1 -= np.take(self.tp, i0s, axis=1, mode="clip")
        if wt is not None:
            p1 *= wt
        w = np.take(self.tw, i1, axis=1, mode="clip")
        w *= f1
        p1 += w
        np.take(self.tw, i0, axis=1, out=w, mode="clip")
        w *= a0
        p1 += w
        seg = np.add.reduceat(p1, starts, axis=1)
        kt = sums.shape[1]
        for c in range(self.c1):
            sums[c] += np.bincount(seg_tex, weights=seg[c], minlength=kt)


# --------------------------------------------------------------------------
# public entry point
# --------------------------------------------------------------------------


def _chunks(texels: np.ndarray, n: int, alpha_deg: float, subrows: int) -> list[np.ndarray]:
    """Split the output texels into chunks fixed by (N, alpha, subrows) only."""
    theta = math.radians(alpha_deg) / 2.0
    rows = n * min(1.5 * math.tan(min(theta, 1.5)) + 0.02, 5.0)
    per_texel = rows + 6.0 * subrows + 4.0
    size = int(min(max(_CHUNK_ELEMENTS // per_texel, 8), 1 << 16))
    return [texels[i : i + size] for i in range(0, texels.size, size)]


def exact_filter(
    faces: np.ndarray,
    alpha_deg: float,
    *,
    subrows: int = DEFAULT_SUBROWS,
    threads: int | None = None,
    where: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
    _interior_subrows: int = 1,
    _end_rule: str = "gauss",
) -> np.ndarray:
    """Placeholder."""
    if not (0.0 < alpha_deg <= 180.0):
        raise InvalidCubeError(f"alpha_deg must be in (0, 180]; got {alpha_deg}.")
    if isinstance(subrows, bool) or not isinstance(subrows, (int, np.integer)) or subrows < 1:
        raise InvalidCubeError(f"subrows must be an integer >= 1; got {subrows!r}.")
    if threads is None:
        threads = os.cpu_count() or 1
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InvalidCubeError(f"threads must be None or an integer >= 1; got {threads!r}.")
    n = faces.shape[1]
    out = np.array(faces, dtype=np.float64, copy=True)
    if where is None:
        texels = np.arange(6 * n * n, dtype=np.int64)
    else:
        where = np.asarray(where, dtype=bool)
        if where.shape != (6, n, n):
            raise InvalidCubeError(f"where must have shape (6, {n}, {n}); got {where.shape}.")
        texels = np.flatnonzero(where)
    report(progress, 0.0)
    if texels.size == 0:
        report(progress, 1.0)
        return out
    filt = _Filter(out, float(alpha_deg), subrows, _interior_subrows, _end_rule)
    chunks = _chunks(texels, n, float(alpha_deg), subrows)
    flat = out.reshape(6 * n * n, faces.shape[3])
    total = len(chunks)
    if threads == 1 or total == 1:
        for i, ch in enumerate(chunks):
            flat[ch] = filt.run_chunk(ch)
            report(progress, (i + 1) / total)
        return out
    with ThreadPoolExecutor(max_workers=int(threads)) as pool:
        futures = [pool.submit(filt.run_chunk, ch) for ch in chunks]
        try:
            for i, (ch, fut) in enumerate(zip(chunks, futures)):
                flat[ch] = fut.result()
                report(progress, (i + 1) / total)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
    return out
