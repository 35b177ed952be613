"""Laplacian smoothing, eq. (10)."""

from __future__ import annotations

from numba import njit

from ..kernels import LAPLACE


@njit(cache=True)
def laplace_target(i, points, aptr, adj):
    """Eq. (10): the mean of the ring neighbours."""
    d = points.shape[1]
    s0 = s1 = s2 = 0.0
    for e in range(aptr[i], aptr[i + 1]):
        w = adj[e]
        s0 += points[w, 0]
        s1 += points[w, 1]
        if d == 3:
            s2 += points[w, 2]
    k = aptr[i + 1] - aptr[i]
    return s0 / k, s1 / k, s2 / k


class Laplace:
    """x* = (1/k) sum of the k ring neighbours x_j of x_i (eq. 10)."""

    name = "laplace"
    equation = "(10)"
    summary = "mean of the ring neighbours"
    kind = LAPLACE
    needs_ring = True
    monotone = False
