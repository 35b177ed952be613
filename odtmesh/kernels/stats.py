"""Compiled statistics over a whole mesh: the quadratic error and the angle ranges."""

from __future__ import annotations

import math

import numpy as np

from odtmesh.kernels.angles import corner_cos, cos_range
from odtmesh.kernels.compiled import kernel, njit, prange
from odtmesh.kernels.simplex import cell_quadratic_error


@kernel(size=1)
def quadratic_error(points, cells, h):
    """Sum over cells of Lemma 1: |tau| / (2(n+1)(n+2)) sum_{i<j} e_ij^T H e_ij, with one
    H (1, d, d) or one per cell (M, d, d)."""
    m = cells.shape[0]
    step = 0 if h.shape[0] == 1 else 1  # cell t's Hessian: h[t * step]
    total = 0.0
    for t in prange(m):
        total += cell_quadratic_error(points, cells, t, h, t * step)
    return total


@kernel(size=1)
def triangle_angle_range(points, cells, small_cos):
    """(min, max) interior angle of the triangles in degrees, and the number of triangles
    with an angle below the angle of cosine ``small_cos`` (reductions over the cells:
    no array per cell)."""
    m = cells.shape[0]
    top = -1.0
    bottom = 1.0
    n = 0
    for t in prange(m):
        hi = -1.0
        lo = 1.0
        for k in range(3):
            cs = corner_cos(points, cells[t, k], cells[t, (k + 1) % 3], cells[t, (k + 2) % 3])
            hi = max(hi, cs)
            lo = min(lo, cs)
        top = max(top, hi)
        bottom = min(bottom, lo)
        n += 1 if hi > small_cos else 0
    return _degrees(top, bottom, n)


@njit(cache=True)
def _degrees(top, bottom, n):
    """(min, max) angle in degrees from the largest and smallest cosine, and ``n``."""
    return math.degrees(math.acos(min(top, 1.0))), math.degrees(math.acos(max(bottom, -1.0))), n


@kernel(size=1)
def dihedral_stats(points, cells, small_cos):
    """(min, max) dihedral angle in degrees and the number of tetrahedra whose smallest
    dihedral angle is below the angle of cosine ``small_cos`` (reductions over the
    cells: no array per cell)."""
    m = cells.shape[0]
    top = -1.0
    bottom = 1.0
    n = 0
    for t in prange(m):
        hi, lo = cos_range(points, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3])
        top = max(top, hi)
        bottom = min(bottom, lo)
        n += 1 if hi > small_cos else 0
    return _degrees(top, bottom, n)


@kernel(size=1)
def min_dihedral_cos(points, cells):
    """max_cos of every tetrahedron (M,)."""
    m = cells.shape[0]
    out = np.empty(m)
    for t in prange(m):
        out[t] = cos_range(points, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3])[0]
    return out
