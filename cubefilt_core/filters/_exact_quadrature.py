"""Quadrature across the lines: where the exact engine samples the v coordinate.

Across the lines the cap's integral is a quadrature in v (texel units y across):

- lines wholly inside a footprint's range: the midpoint rule (one sample at
  the line's centre, or ``interior_subrows`` at sub-line centres);
- partial lines at the range's ends, where the cap's boundary is tangent to
  the lines and the interval's length goes like sqrt(y - y_t): Gauss-Jacobi
  nodes for the weight sqrt(y - y_t) (Gauss-Chebyshev of the second kind when
  both ends are tangent), at least ``end_subrows`` of them and enough that the
  boundary moves at most ``end_sweep`` columns between samples (from its radius
  of curvature rho at the tangent: sqrt(2 rho dy) columns);
- the refinement's fine rule for partial lines (`segment_nodes` with
  ``fine=True``): the midpoint rule after the substitution y - y_t ~ u^2.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "EndTangent",
    "gauss_jacobi",
    "end_rules",
    "QuadratureRules",
    "quadrature_rules",
    "LineSampling",
    "segment_nodes",
]


class EndTangent(enum.IntEnum):
    """Where the cap's boundary is tangent to a partial line segment [y_a, y_b].

    An int code, ``LOW + HIGH == BOTH``, used as an index into the rule tables.
    """

    NONE = 0  #: no tangent: the midpoint rule
    LOW = 1  #: tangent at y_a: the integrand goes like sqrt(y - y_a)
    HIGH = 2  #: tangent at y_b: like sqrt(y_b - y)
    BOTH = 3  #: tangent at both ends: like sqrt((y - y_a) (y_b - y))


def gauss_jacobi(n: int, alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Jacobi nodes and weights on [-1, 1] for the weight (1 - x)^alpha (1 + x)^beta.

    alpha and beta are the Jacobi exponents (not the cap angle). The
    Golub-Welsch algorithm (Golub & Welsch, Math. Comp. 23, 1969): the nodes
    are the eigenvalues of the Jacobi matrix of the recurrence, the weights
    ``mu0 v_0^2`` from the eigenvectors' first components. Returns two (n,)
    arrays.
    """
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


def end_rules(n: int, rule: str) -> np.ndarray:
    """Nodes and weights on [0, 1] for the four kinds of end segment (`EndTangent`).

    Returns a (4, 2, n) array: ``[tangent, 0]`` the nodes tau, ``[tangent, 1]``
    the weights, for ``sum_k w_k I(tau_k) ~ int_0^1 I(tau) d tau``. NONE: the
    midpoint rule; LOW (I ~ sqrt(tau)): Gauss-Jacobi for the weight sqrt(tau),
    divided by it; HIGH: its mirror; BOTH (I ~ sqrt(tau (1 - tau))):
    Gauss-Chebyshev of the second kind (nodes cos(k pi / (n + 1))). With
    ``rule="midpoint"`` all four are the midpoint rule.
    """
    tau = (np.arange(n) + 0.5) / n
    mid = np.stack([tau, np.full(n, 1.0 / n)])
    out = np.empty((4, 2, n))
    out[:] = mid
    if rule == "midpoint":
        return out
    x, w = gauss_jacobi(n, 0.0, 0.5)
    t1 = (1.0 + x) / 2.0
    w1 = w * 2.0 ** -1.5 / np.sqrt(t1)
    out[EndTangent.LOW] = np.stack([t1, w1])
    out[EndTangent.HIGH] = np.stack([1.0 - t1, w1])
    ang = np.arange(1, n + 1) * math.pi / (n + 1)
    out[EndTangent.BOTH] = np.stack([(1.0 - np.cos(ang)) / 2.0, math.pi / (2 * (n + 1)) * np.sin(ang)])
    return out


class QuadratureRules(NamedTuple):
    """The `end_rules` for 1 .. max_samples samples, flattened.

    The rule of S samples occupies ``[offset[S], offset[S] + S)`` of
    ``nodes[tangent]`` and ``weights[tangent]`` (tangent an `EndTangent`).
    """

    max_samples: int
    offset: np.ndarray  #: (max_samples + 1,) int64
    nodes: np.ndarray  #: (4, max_samples (max_samples + 1) / 2) float64, in [0, 1]
    weights: np.ndarray  #: same shape; each rule's weights sum to ~1


def quadrature_rules(max_samples: int, rule: str) -> QuadratureRules:
    """The `QuadratureRules` of `end_rules` (``rule`` "gauss" or "midpoint")."""
    sizes = np.arange(1, max_samples + 1)
    offset = np.zeros(max_samples + 1, np.int64)
    offset[1:] = np.cumsum(sizes) - sizes
    rules = [end_rules(s, rule) for s in range(1, max_samples + 1)]
    nodes = np.concatenate([r[:, 0] for r in rules], axis=1)
    weights = np.concatenate([r[:, 1] for r in rules], axis=1)
    return QuadratureRules(max_samples, offset, nodes, weights)


class LineSampling(NamedTuple):
    """How many samples each line gets (one `exact_filter` call's settings)."""

    end_subrows: int  #: least samples in a partial line at a range's end
    interior_subrows: int  #: samples in a whole line (1: its centre)
    #: most columns the boundary moves between a partial line's samples (None: always end_subrows)
    end_sweep: float | None
    #: whole lines whose ends move more columns per line are refinement candidates (None: no refinement)
    steep: float | None
    chord_tol: float  #: ... redone where their error bound exceeds this fraction of the texel's value
    rules: QuadratureRules


def segment_nodes(
    seg_start: np.ndarray,
    seg_length: np.ndarray,
    tangent: np.ndarray,
    samples: np.ndarray,
    *,
    n: int,
    rules: QuadratureRules,
    fine: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quadrature nodes (v) and weights (in lines) of partial-line segments.

    Parameters
    ----------
    seg_start, seg_length : (S,) ndarray of float64
        Each segment [y_a, y_a + length] across the lines, texels.
    tangent : (S,) ndarray of int64
        Its `EndTangent`.
    samples : (S,) ndarray of int64
        Samples per segment.
    n : int
        Face size.
    rules : QuadratureRules
        Used when not `fine`.
    fine : bool
        False: the rules of `end_rules` (Gauss-Jacobi near a tangent). True: the
        midpoint rule after the substitution y - y_t ~ u^2 at each tangent end
        (u (1 - u) ~ 1 - cos at both), which spaces the samples evenly in how
        far the boundary has moved across the line.

    Returns
    -------
    samples : (S,) the samples per segment (as given); v : (sum samples,)
    across coordinates, face units; w : (sum samples,) weights, in lines.
    """
    total = int(samples.sum())
    m = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(samples) - samples, samples)
    tangent_e = np.repeat(tangent, samples)
    length_e = np.repeat(seg_length, samples)
    if fine:
        samples_e = np.repeat(samples.astype(np.float64), samples)
        u = (m + 0.5) / samples_e
        tau = u.copy()
        w = 1.0 / samples_e
        for which, node_of, weight_of in (
            (EndTangent.LOW, lambda u: u * u, lambda u: 2.0 * u),
            (EndTangent.HIGH, lambda u: 1.0 - (1.0 - u) ** 2, lambda u: 2.0 * (1.0 - u)),
            (EndTangent.BOTH, lambda u: 0.5 * (1.0 - np.cos(np.pi * u)), lambda u: 0.5 * np.pi * np.sin(np.pi * u)),
        ):
            sel = tangent_e == which
            tau[sel] = node_of(u[sel])
            w[sel] = w[sel] * weight_of(u[sel])
    else:
        rule_index = np.repeat(rules.offset[samples], samples) + m
        tau = rules.nodes[tangent_e, rule_index]
        w = rules.weights[tangent_e, rule_index]
    v = np.repeat(seg_start, samples) + length_e * tau
    v *= 2.0 / n
    v -= 1.0
    w *= length_e
    return samples, v, w
