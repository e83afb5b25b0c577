"""Prefix-sum tables of the input's lines, and the sum of a line over an interval.

Each input texel's weight ``w = (Omega L_0, ..., Omega L_{C-1}, Omega)`` (Omega
its solid angle, steradians; L its radiance) is spread evenly over its extent
along the line. A line's sum over ``[x0, x1]`` (texel coordinates) is then
``F(x1) - F(x0)``, F the line's float64 prefix sum interpolated at fractional
x, computed by `add_line_sums` as ``(P[i1] - P[i0 + 1]) + W[i1] f1 + W[i0] (1 - f0)``
(or ``W (f1 - f0)`` within one texel): every term is >= 0 for non-negative
input, so a far-field texel next to a 1e5 sun on a 1e-3 sky comes out at 1e-3
within 1.4e-7 relative (the cancellation is bounded by the line's own sum).
The model differs from the true partial solid angle of a cut texel at first
order in the texel size (at N = 32 the two references differ by ~3e-4
relative L1 on the studio HDRIs, at N = 1 .. 3 by up to 14 %).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..geometry import texel_solid_angles

__all__ = ["PrefixTables", "prefix_tables", "chord_terms", "add_line_sums"]


class PrefixTables(NamedTuple):
    """Prefix-sum tables of the lines of one orientation (read-only).

    Planes ``c = 0 .. C`` hold ``w_c``; a line's entries are at the flat index
    ``(f n + j) (n + 1) + i`` for face f, line j, ``i = 0 .. n`` (its *line
    start* is the index of i = 0):

    - ``prefix[c, i] = P[i] = sum_{i' < i} w[i']``;
    - ``weight[c, i] = W[i] = P[i + 1] - P[i]``, the texel's weight (0 at
      i = n), re-derived from P so that ``P[i] - P[i] == 0`` and
      ``P[j] - P[i + 1] >= 0`` for j > i hold exactly (cumsums of non-negative
      numbers are monotone);
    - ``jump_prefix[i] = U[i] = sum_{c < i} u[c]`` with
      ``u[c] = |W[c] - W[c-1]| + |W[c+1] - W[c]|`` summed over the colour
      channels (``W[-1] = W[n] = 0``): ``U[cb + 1] - U[ca]`` bounds the jumps of
      F's slope over the texels ca .. cb; ``jump_max[f n + j]``, the largest
      u[c] of each line.
    """

    n: int  #: face size
    planes: int  #: C + 1: the colour channels and the solid angle
    nonnegative: bool  #: the input has no negative value (sums are clamped at >= 0)
    prefix: np.ndarray  #: (C + 1, 6 n (n + 1)) float64, radiance x steradian (plane C: steradian)
    weight: np.ndarray  #: (C + 1, 6 n (n + 1)) float64
    jump_prefix: np.ndarray  #: (6 n (n + 1),) float64
    jump_max: np.ndarray  #: (6 n,) float64


def _line_tables(x: np.ndarray, channels: int, nonnegative: bool) -> PrefixTables:
    """`PrefixTables` of the lines ``x[c, f, j, :]`` of x, shape (C + 1, 6, n, n)."""
    planes, _, n, _ = x.shape
    tab = np.zeros((2, planes, 6, n, n + 1))
    np.cumsum(x, axis=3, out=tab[0, ..., 1:])
    np.subtract(tab[0, ..., 1:], tab[0, ..., :-1], out=tab[1, ..., :-1])
    jump = np.abs(np.diff(tab[1, :channels, :, :, :n], axis=3, prepend=0.0, append=0.0)).sum(axis=0)
    u = jump[..., :-1] + jump[..., 1:]
    jump_prefix = np.zeros((6, n, n + 1))
    np.cumsum(u, axis=2, out=jump_prefix[..., 1:])
    return PrefixTables(
        n=n,
        planes=planes,
        nonnegative=nonnegative,
        prefix=tab[0].reshape(planes, -1),
        weight=tab[1].reshape(planes, -1),
        jump_prefix=jump_prefix.reshape(-1),
        jump_max=u.max(axis=2).reshape(-1),
    )


def prefix_tables(faces: np.ndarray) -> tuple[PrefixTables, PrefixTables]:
    """The tables along rows (lines of constant t, coordinate s) and along columns
    (the faces transposed: lines of constant s, coordinate t) of a cube.

    `faces` is (6, N, N, C) float64 radiance; the tables hold
    ``w = (Omega L_0, ..., Omega L_{C-1}, Omega)``, channel first.
    """
    n = faces.shape[1]
    channels = faces.shape[3]
    omega = texel_solid_angles(n)
    x = np.empty((channels + 1, 6, n, n))
    np.multiply(np.moveaxis(faces, 3, 0), omega, out=x[:channels])
    x[channels] = omega
    nonnegative = bool(np.all(faces >= 0.0))
    return (_line_tables(x, channels, nonnegative),
            _line_tables(np.swapaxes(x, 2, 3), channels, nonnegative))


def chord_terms(tables: PrefixTables, idx: np.ndarray) -> np.ndarray:
    """(3, C + 1, len(idx)): Q, P and W at the flat table indices idx.

    ``Q[i] = sum_{i' < i} (P[i'] + W[i'] / 2) = int_0^i F`` (F the prefix sum
    linearly interpolated at fractional i) is only needed for the few lines
    the chord rule redoes, so it is built for their lines here rather than
    stored.
    """
    row_len = tables.n + 1
    line, inv = np.unique(idx // row_len, return_inverse=True)
    cells = (line[:, None] * row_len + np.arange(row_len)).reshape(-1)
    p = np.take(tables.prefix, cells, axis=1).reshape(-1, line.size, row_len)
    w = np.take(tables.weight, cells, axis=1).reshape(-1, line.size, row_len)
    q = np.zeros_like(p)
    np.cumsum(p[..., :-1] + 0.5 * w[..., :-1], axis=2, out=q[..., 1:])
    local = inv.reshape(-1) * row_len + idx % row_len
    out = np.empty((3, p.shape[0], idx.size))
    out[0] = q.reshape(p.shape[0], -1)[:, local]
    out[1] = np.take(tables.prefix, idx, axis=1)
    out[2] = np.take(tables.weight, idx, axis=1)
    return out


def add_line_sums(
    tables: PrefixTables,
    x0: np.ndarray,
    x1: np.ndarray,
    *,
    line_start: np.ndarray,
    weight: np.ndarray | None,
    starts: np.ndarray,
    segment_texel: np.ndarray,
    sums: np.ndarray,
    curvature: tuple[np.ndarray | None, np.ndarray | None] = (None, None),
) -> None:
    """Add the lines' (weighted) sums over [x0, x1] to `sums`: the engine's inner loop.

    Parameters
    ----------
    tables : PrefixTables
    x0, x1 : (M,) ndarray of float64
        Each line sample's interval, texel coordinates in [0, n]; overwritten.
    line_start : (M,) ndarray of int64
        The flat table index of each sample's line (`PrefixTables`).
    weight : (M,) ndarray of float64 or None
        Quadrature weight of each sample (in lines); None: 1.
    starts : (S,) ndarray of int64
        Segment s of the samples runs from ``starts[s]`` to ``starts[s + 1]``
        (the last to the end): they are reduced together, in order, ...
    segment_texel : (S,) ndarray of int64
        ... and added to the texel (column of `sums`) ``segment_texel[s]``.
    sums : (C + 1, K) ndarray of float64
        Accumulated in place.
    curvature : pair of (M,) ndarray or None
        Optional shifts (texels) of the lower and upper end's fractional
        positions in the texels' weight terms (the curvature correction).
    """
    n = tables.n
    i0 = x0.astype(np.int64)
    np.minimum(i0, n - 1, out=i0)
    i1 = x1.astype(np.int64)
    np.minimum(i1, n - 1, out=i1)
    f0 = np.subtract(x0, i0, out=x0)
    f1 = np.subtract(x1, i1, out=x1)
    i0 += line_start
    i1 += line_start
    # sum = (P[i1] - P[i0 + diff]) + W[i1] a1 + W[i0] a0 with diff = [i1 > i0],
    # a1 = f1, a0 = 1 - f0 if diff, else a1 = f1 - f0, a0 = 0: every term is
    # >= 0 for non-negative input (P is monotone along a line).
    diff = np.greater(i1, i0)
    same = ~diff
    a0 = np.subtract(1.0, f0)
    a0 *= diff
    f0 *= same
    f1 -= f0
    i0s = i0 + diff
    if curvature[0] is not None:
        a0 -= curvature[0]
    if curvature[1] is not None:
        f1 += curvature[1]
    if weight is not None:
        a0 *= weight
        f1 *= weight
    p1 = np.take(tables.prefix, i1, axis=1, mode="clip")
    p1 -= np.take(tables.prefix, i0s, axis=1, mode="clip")
    if weight is not None:
        p1 *= weight
    w = np.take(tables.weight, i1, axis=1, mode="clip")
    w *= f1
    p1 += w
    np.take(tables.weight, i0, axis=1, out=w, mode="clip")
    w *= a0
    p1 += w
    if (curvature[0] is not None or curvature[1] is not None) and tables.nonnegative:
        np.maximum(p1, 0.0, out=p1)  # a corrected sliver of a line
    seg = np.add.reduceat(p1, starts, axis=1)
    kt = sums.shape[1]
    for c in range(tables.planes):
        sums[c] += np.bincount(segment_texel, weights=seg[c], minlength=kt)
