"""Point-data fields on a background mesh: Hessian recovery and interpolation.

A ``field:`` metric describes f on the input mesh. As vertices move, the metric at a new
position is interpolated (linearly, by barycentric coordinates) on the input mesh, the
background mesh, which never moves; it is never dragged along with the vertex.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from odtmesh.fields.locate import outside, retry, walk
from odtmesh.kernels import topology
from odtmesh.kernels.compiled import njit


@njit(cache=True)
def _ring(v, mark, cells, ptr, inc_t, stamp, out, count):
    """Append to ``out`` the vertices of v's cells not yet stamped with ``mark``."""
    c = cells.shape[1]
    for e in range(ptr[v], ptr[v + 1]):
        t = inc_t[e]
        for j in range(c):
            w = cells[t, j]
            if stamp[w] != mark:
                stamp[w] = mark
                out[count] = w
                count += 1
    return count


@njit(cache=True)
def recover_hessians(points, cells, values):
    """Hessian at each vertex by a least-squares quadratic fit to the nodal values.

    The fit f(y) ~ c + g . (y - x) + (y - x)^T H (y - x) / 2 uses the vertex, its ring of
    neighbours and, where the ring has fewer than twice the unknowns, the next ring too;
    it reproduces every quadratic exactly. Returns (N, d, d); vertices used by no cell
    get zeros.
    """
    n, d = points.shape
    nq = 6 if d == 2 else 10
    ptr, inc_t, inc_k = topology.incidence(cells, n)
    stamp = np.full(n, -1, dtype=np.int64)
    buf = np.empty(n, dtype=np.int64)
    out = np.zeros((n, d, d))
    for v in range(n):
        if ptr[v + 1] == ptr[v]:
            continue
        count = _ring(v, v, cells, ptr, inc_t, stamp, buf, 0)
        if count < 2 * nq:
            first = count
            for q in range(first):
                count = _ring(buf[q], v, cells, ptr, inc_t, stamp, buf, count)
        a = np.zeros((nq, nq))
        rhs = np.zeros(nq)
        row = np.empty(nq)
        scale = 0.0
        for q in range(count):
            w = buf[q]
            for j in range(d):
                scale = max(scale, abs(points[w, j] - points[v, j]))
        if scale == 0.0:
            continue
        for q in range(count):
            w = buf[q]
            r0 = (points[w, 0] - points[v, 0]) / scale
            r1 = (points[w, 1] - points[v, 1]) / scale
            row[0] = 1.0
            row[1] = r0
            row[2] = r1
            if d == 2:
                row[3] = 0.5 * r0 * r0
                row[4] = r0 * r1
                row[5] = 0.5 * r1 * r1
            else:
                r2 = (points[w, 2] - points[v, 2]) / scale
                row[3] = r2
                row[4] = 0.5 * r0 * r0
                row[5] = r0 * r1
                row[6] = 0.5 * r1 * r1
                row[7] = r0 * r2
                row[8] = r1 * r2
                row[9] = 0.5 * r2 * r2
            for i in range(nq):
                rhs[i] += row[i] * values[w]
                for j in range(nq):
                    a[i, j] += row[i] * row[j]
        sol = np.linalg.lstsq(a, rhs)[0] / (scale * scale)
        if d == 2:
            out[v, 0, 0] = sol[3]
            out[v, 0, 1] = out[v, 1, 0] = sol[4]
            out[v, 1, 1] = sol[5]
        else:
            out[v, 0, 0] = sol[4]
            out[v, 0, 1] = out[v, 1, 0] = sol[5]
            out[v, 1, 1] = sol[6]
            out[v, 0, 2] = out[v, 2, 0] = sol[7]
            out[v, 1, 2] = out[v, 2, 1] = sol[8]
            out[v, 2, 2] = sol[9]
    return out


class Background:
    """The input mesh as a fixed background carrying one value per vertex (any shape)."""

    def __init__(self, points: np.ndarray, cells: np.ndarray, nbr: np.ndarray, data: np.ndarray):
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        self.cells = np.ascontiguousarray(cells, dtype=np.int64)
        self.nbr = np.ascontiguousarray(nbr, dtype=np.int64)
        self.data = np.asarray(data, dtype=np.float64)
        #: where each vertex's last walk ended (made on the first query with ``ids``)
        self._hint: np.ndarray | None = None
        #: scipy's cKDTree of the points, made when a walk first stops outside
        self._tree: Any = None
        # a starting cell for every vertex: one of its own cells
        first = np.zeros(len(points), dtype=np.int64)
        first[self.cells[::-1].ravel()] = np.repeat(np.arange(len(cells))[::-1], cells.shape[1])
        self.vertex_cell = first

    def at(self, query: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """The data interpolated at ``query`` points; ``ids`` (vertex numbers of the
        queries) lets each walk start where the previous one for that vertex ended."""
        if ids is None:
            hint = np.zeros(len(query), dtype=np.int64)
        else:
            if self._hint is None:
                self._hint = self.vertex_cell.copy()
            hint = self._hint[ids]
        query = np.ascontiguousarray(query, dtype=np.float64)
        lam = walk(self.points, self.cells, self.nbr, query, hint)
        # a walk across a non-convex background (the re-entrant corner of an L-shape, a
        # hole) can stop at its boundary in a wrong cell: walked again (``locate.retry``)
        if self._tree is None and np.any(outside(self.points, self.cells, hint, query)):
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.points)
        if self._tree is not None:
            retry(self.points, self.cells, self.nbr, query, hint, lam, self.vertex_cell,
                  self._tree)  # fmt: skip
        if ids is not None:
            assert self._hint is not None  # made above for every query with ids
            self._hint[ids] = hint
        vals = self.data[self.cells[hint]]
        return np.einsum("qk,qk...->q...", lam, vals)
