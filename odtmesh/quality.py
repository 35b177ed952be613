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
