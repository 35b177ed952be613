"""Point location in a simplicial mesh: the compiled visibility walk (``walk``) and, where
a walk across a non-convex mesh (a hole, a re-entrant corner) stops at the boundary in a
wrong cell, the walk again from a cell of the nearest vertex and, for the few still
outside, a search of every cell (``retry``)."""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.compiled import kernel, njit, prange
from odtmesh.kernels.simplex import barycentric, det3

#: at most this many points lost by both walks are searched for among all cells
SEARCH_AT_MOST = 32


@njit(cache=True)
def _bary2(points, cells, t, x0, x1, lam):
    a, b, c = cells[t, 0], cells[t, 1], cells[t, 2]
    det = (points[b, 0] - points[a, 0]) * (points[c, 1] - points[a, 1]) - (
        points[b, 1] - points[a, 1]
    ) * (points[c, 0] - points[a, 0])
    lam[1] = (
        (x0 - points[a, 0]) * (points[c, 1] - points[a, 1])
        - (x1 - points[a, 1]) * (points[c, 0] - points[a, 0])
    ) / det
    lam[2] = (
        (points[b, 0] - points[a, 0]) * (x1 - points[a, 1])
        - (points[b, 1] - points[a, 1]) * (x0 - points[a, 0])
    ) / det
    lam[0] = 1.0 - lam[1] - lam[2]


@njit(cache=True)
def _bary3(points, cells, t, x0, x1, x2, lam):
    """Barycentric coordinates of x in tetrahedron t (Cramer's rule)."""
    a = cells[t, 0]
    e = np.empty((3, 3))
    for j in range(3):
        v = cells[t, j + 1]
        for r in range(3):
            e[j, r] = points[v, r] - points[a, r]
    y0 = x0 - points[a, 0]
    y1 = x1 - points[a, 1]
    y2 = x2 - points[a, 2]
    det = det3(e[0, 0], e[0, 1], e[0, 2], e[1, 0], e[1, 1], e[1, 2], e[2, 0], e[2, 1], e[2, 2])
    lam[1] = det3(y0, y1, y2, e[1, 0], e[1, 1], e[1, 2], e[2, 0], e[2, 1], e[2, 2]) / det
    lam[2] = det3(e[0, 0], e[0, 1], e[0, 2], y0, y1, y2, e[2, 0], e[2, 1], e[2, 2]) / det
    lam[3] = det3(e[0, 0], e[0, 1], e[0, 2], e[1, 0], e[1, 1], e[1, 2], y0, y1, y2) / det
    lam[0] = 1.0 - lam[1] - lam[2] - lam[3]


@kernel(size=3)
def walk(bg_points, bg_cells, bg_nbr, query, hint):
    """Cell of the background (triangles or tetrahedra) containing each query point, by a
    visibility walk from ``hint`` (updated in place): across the facet of the most
    negative barycentric coordinate. Returns barycentric coordinates (Q, d+1), clipped to
    the cell and renormalised for a point outside the background mesh."""
    q = query.shape[0]
    c = bg_cells.shape[1]
    lam_out = np.empty((q, c))
    for i in prange(q):
        lam = np.empty(c)
        t = hint[i]
        for _ in range(10000):
            if c == 3:
                _bary2(bg_points, bg_cells, t, query[i, 0], query[i, 1], lam)
            else:
                _bary3(bg_points, bg_cells, t, query[i, 0], query[i, 1], query[i, 2], lam)
            k = 0
            for j in range(1, c):
                if lam[j] < lam[k]:
                    k = j
            if lam[k] >= -1e-12 or bg_nbr[t, k] < 0:
                break
            t = bg_nbr[t, k]
        hint[i] = t
        s = 0.0
        for j in range(c):
            lam[j] = max(lam[j], 0.0)
            s += lam[j]
        for j in range(c):
            lam_out[i, j] = lam[j] / s
    return lam_out


def outside(
    points: np.ndarray, cells: np.ndarray, which: np.ndarray, query: np.ndarray, tol: float = 1e-9
) -> np.ndarray:
    """Whether each query lies outside its cell (a barycentric coordinate below -tol)."""
    return barycentric(query, points[cells[which]]).min(axis=1) < -tol


def search(points: np.ndarray, cells: np.ndarray, q: np.ndarray, tol: float = 1e-9) -> int:
    """The cell holding q by testing every cell, -1 if none (q outside)."""
    lam = barycentric(np.broadcast_to(q, (len(cells), len(q))), points[cells])
    inside = np.flatnonzero(lam.min(axis=1) >= -tol)
    return int(inside[0]) if len(inside) else -1


def retry(
    points: np.ndarray,
    cells: np.ndarray,
    nbr: np.ndarray,
    query: np.ndarray,
    hint: np.ndarray,
    lam: np.ndarray,
    vertex_cell: np.ndarray,
    tree,
) -> None:
    """Correct, in place, the cells ``hint`` and coordinates ``lam`` that ``walk`` found
    for ``query`` where the point lies outside its cell: walked again from
    ``vertex_cell`` of the nearest vertex (``tree``: a cKDTree of ``points``), then, for at
    most SEARCH_AT_MOST points, every cell searched. A point outside the mesh (the nodes
    of a curved boundary beyond its straight cells) keeps its clipped coordinates."""
    lost = np.flatnonzero(outside(points, cells, hint, query))
    if not len(lost):
        return
    again = vertex_cell[tree.query(query[lost])[1]]
    lam[lost] = walk(points, cells, nbr, query[lost], again)
    hint[lost] = again
    still = lost[outside(points, cells, again, query[lost])]
    for i in still if len(still) <= SEARCH_AT_MOST else ():
        t = search(points, cells, query[i])
        if t >= 0:
            hint[i] = t
            lam[i] = barycentric(query[i][None], points[cells[t]][None])[0]
