"""Interpolation error Q(T, f, p) = ||f - f_I||_Lp and its bounds (paper, Section 2)."""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np

from .geometry import signed_volumes


def quadratic_cell_errors(points: np.ndarray, cells: np.ndarray, hessian: np.ndarray) -> np.ndarray:
    """Exact Q(tau, f, 1) per simplex for f(x) = x^T H x / 2 (Lemma 1, corrected).

    Q(tau, f, 1) = |tau| / (2 (n+1)(n+2)) * sum_{i<j} (x_i - x_j)^T H (x_i - x_j).
    ``hessian`` is one (d, d) matrix or one per cell (M, d, d). For positive definite H
    this equals Theorem 2's 1/(n+1) sum |tau| sum f(x_k) - int f, without its cancellation.
    """
    d = points.shape[1]
    x = points[cells]
    s = np.zeros(len(cells))
    for i, j in combinations(range(d + 1), 2):
        e = x[:, i] - x[:, j]
        if hessian.ndim == 2:
            s += np.einsum("pi,ij,pj->p", e, hessian, e)
        else:
            s += np.einsum("pi,pij,pj->p", e, hessian, e)
    return np.abs(signed_volumes(points, cells)) * s / (2 * (d + 1) * (d + 2))


def theorem2_error(
    points: np.ndarray, cells: np.ndarray, f_values: np.ndarray, integral: float
) -> float:
    """Q(T, f, 1) for convex f by Theorem 2, eq. (6): 1/(n+1) sum |tau| sum f(x_k) - int f."""
    d = points.shape[1]
    vol = np.abs(signed_volumes(points, cells))
    return float(np.sum(vol * f_values[cells].sum(axis=1)) / (d + 1) - integral)


def lower_bound_iso(volumes: np.ndarray, n: int) -> float:
    """Floor of Q(T, |x|^2, 1) for these n-simplex volumes: C_n sum |tau|^(1+2/n).

    Equality for equilateral simplices (Lemma 1 on the regular simplex); in 2D
    C_2 = 1/sqrt(3), so Q >= sum |tau|^2 / sqrt(3) (PAPER-NOTES.md).
    """
    vol = np.abs(np.asarray(volumes, dtype=float))
    return float(regular_simplex_constant(n) * np.sum(vol ** (1 + 2 / n)))


def regular_simplex_constant(n: int) -> float:
    """C_n with Q(tau, |x|^2, 1) = C_n |tau|^(1+2/n) for a regular n-simplex."""
    # regular simplex of edge 1: volume sqrt(n+1) / (n! 2^(n/2)); n(n+1)/2 edges of length 1
    vol = math.sqrt(n + 1) / (math.factorial(n) * 2 ** (n / 2))
    q = vol * 2 * (n * (n + 1) / 2) / (2 * (n + 1) * (n + 2))
    return q / vol ** (1 + 2 / n)


#: Dunavant's 6-point rule on the reference triangle (degree 4): barycentric points, weights
_A, _B = 0.445948490915965, 0.091576213509771
_WA, _WB = 0.223381589678011, 0.109951743655322
DUNAVANT6 = (
    np.array(
        [
            [_A, _A, 1 - 2 * _A],
            [_A, 1 - 2 * _A, _A],
            [1 - 2 * _A, _A, _A],
            [_B, _B, 1 - 2 * _B],
            [_B, 1 - 2 * _B, _B],
            [1 - 2 * _B, _B, _B],
        ]
    ),
    np.array([_WA] * 3 + [_WB] * 3),
)


def composite_rule(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric points and weights (summing to 1) of Dunavant's 6-point rule on each
    of the 4**level similar subtriangles of a triangle."""
    tris = [np.eye(3)]
    for _ in range(level):
        nxt = []
        for t in tris:
            m01, m12, m20 = (t[0] + t[1]) / 2, (t[1] + t[2]) / 2, (t[2] + t[0]) / 2
            nxt += [
                np.array(x)
                for x in ([t[0], m01, m20], [m01, t[1], m12], [m20, m12, t[2]], [m01, m12, m20])
            ]
        tris = nxt
    lam, w = DUNAVANT6
    pts = np.concatenate([lam @ t for t in tris])
    return pts, np.tile(w, len(tris)) / len(tris)


#: the rule the log and ``odtmesh quality`` use for non-quadratic f (stated in the README)
ERROR_RULE_LEVEL = 2


def interpolation_errors(
    points: np.ndarray,
    cells: np.ndarray,
    f,
    p: float = 1.0,
    level: int = ERROR_RULE_LEVEL,
    chunk: int = 20000,
) -> np.ndarray:
    """Per triangle ``∫ |f - f_I|^p`` (p finite) by the composite rule of ``level``;
    ``f`` maps (Q, 2) points to (Q,) values. Q(T, f, p) = (sum of these) ** (1/p)."""
    lam, w = composite_rule(level)
    fv = f(points)
    vol = np.abs(signed_volumes(points, cells))
    out = np.empty(len(cells))
    for lo in range(0, len(cells), chunk):
        c = cells[lo : lo + chunk]
        x = np.einsum("qk,mkd->mqd", lam, points[c])
        fi = np.einsum("qk,mk->mq", lam, fv[c])
        fx = f(x.reshape(-1, points.shape[1])).reshape(len(c), -1)
        out[lo : lo + chunk] = vol[lo : lo + chunk] * (np.abs(fx - fi) ** p @ w)
    return out
