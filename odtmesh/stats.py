"""Compiled statistics over a whole mesh: the quadratic error and the angle ranges."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .angles import cos_range
from .simplex import cell_quadratic_error


@njit(cache=True, parallel=True)
def quadratic_error(points, cells, h):
    """Sum over cells of Lemma 1: |tau| / (2(n+1)(n+2)) sum_{i<j} e_ij^T H e_ij, with one
    H (1, d, d) or one per cell (M, d, d)."""
    m = cells.shape[0]
    last = h.shape[0] - 1
    q = np.empty(m)
    for t in prange(m):
        q[t] = cell_quadratic_error(points, cells, t, h[min(np.int64(t), last)])
    return q.sum()


@njit(cache=True, parallel=True)
def triangle_angle_range(points, cells, small_cos):
    """(min, max) interior angle of the triangles in degrees, and the number of triangles
    with an angle below the angle of cosine ``small_cos``."""
    m = cells.shape[0]
    cmax = np.full(m, -1.0)
    cmin = np.full(m, 1.0)
    for t in prange(m):
        hi = -1.0
        lo = 1.0
        for k in range(3):
            a = cells[t, k]
            b = cells[t, (k + 1) % 3]
            c = cells[t, (k + 2) % 3]
            u0 = points[b, 0] - points[a, 0]
            u1 = points[b, 1] - points[a, 1]
            v0 = points[c, 0] - points[a, 0]
            v1 = points[c, 1] - points[a, 1]
            cs = (u0 * v0 + u1 * v1) / math.sqrt((u0 * u0 + u1 * u1) * (v0 * v0 + v1 * v1))
            hi = max(hi, cs)
            lo = min(lo, cs)
        cmax[t] = hi
        cmin[t] = lo
    return (
        math.degrees(math.acos(min(cmax.max(), 1.0))),
        math.degrees(math.acos(max(cmin.min(), -1.0))),
        int((cmax > small_cos).sum()),
    )


@njit(cache=True, parallel=True)
def dihedral_stats(points, cells, small_cos):
    """(min, max) dihedral angle in degrees and the number of tetrahedra whose smallest
    dihedral angle is below the angle of cosine ``small_cos``."""
    m = cells.shape[0]
    his = np.empty(m)
    los = np.empty(m)
    for t in prange(m):
        his[t], los[t] = cos_range(points, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3])
    return (
        math.degrees(math.acos(his.max())),
        math.degrees(math.acos(los.min())),
        int((his > small_cos).sum()),
    )


@njit(cache=True, parallel=True)
def min_dihedral_cos(points, cells):
    """max_cos of every tetrahedron (M,)."""
    m = cells.shape[0]
    out = np.empty(m)
    for t in prange(m):
        out[t] = cos_range(points, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3])[0]
    return out
