"""Simplex geometry, compiled: volumes, their gradients, Lemma 1.

One place for each formula the kernels share: the face normal, the signed volume of a
tetrahedron (``tet_volume``) and of every cell (``signed_volumes``), the volume of a star
cell and its gradient in the free vertex (``star_cell``), and Lemma 1 (``lemma1``), the
exact interpolation error of a quadratic on a simplex, whose Python form
(``lemma1_value``) numpy callers use on arrays.
"""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.compiled import kernel, njit, prange
from odtmesh.kernels.topology import _opposite_local, after, after4

#: ``angles.FAST`` (angles imports this module)
FAST = {"contract", "arcp", "afn"}

#: local vertex 0, as a numpy integer (a plain 0 would compile the callee once more)
ZERO = np.int64(0)


def lemma1_value(volume, edge_sum, d):
    """Lemma 1 (docs/paper.md, correction 1): Q(tau, f, 1) for f = x^T H x / 2 on a
    d-simplex of volume |tau| is |tau| / (2 (d+1)(d+2)) * sum_{i<j} e_ij^T H e_ij, with
    ``edge_sum`` the sum over its edges. Works on floats and numpy arrays alike."""
    return volume * edge_sum / (2.0 * (d + 1) * (d + 2))


#: the same formula compiled, for the kernels
lemma1 = njit(cache=True)(lemma1_value)


def signed_volumes(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Signed volume of every simplex (M,): det[x1 - x0, ..., xd - x0] / d! (triangles,
    tetrahedra)."""
    return _signed_volumes(
        np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(cells, dtype=np.int64)
    )


def barycentric(x: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (Q, d+1) of points ``x`` (Q, d) in the simplices
    ``simplices`` (Q, d+1, d), point q in simplex q (any orientation)."""
    a = (simplices[:, 1:] - simplices[:, :1]).transpose(0, 2, 1)  # columns x_j - x_0
    rest = np.linalg.solve(a, (x - simplices[:, 0])[..., None])[..., 0]
    return np.c_[1 - rest.sum(axis=1), rest]


@njit(cache=True)
def face_normal(p, i, j, m):
    """(x_j - x_i) x (x_m - x_i): twice the area of the face ijm times its unit normal."""
    u0 = p[j, 0] - p[i, 0]
    u1 = p[j, 1] - p[i, 1]
    u2 = p[j, 2] - p[i, 2]
    v0 = p[m, 0] - p[i, 0]
    v1 = p[m, 1] - p[i, 1]
    v2 = p[m, 2] - p[i, 2]
    return u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0


@njit(cache=True, fastmath=FAST)
def tet_volume(p, a, b, c, d):
    """Signed volume det[b - a, c - a, d - a] / 6."""
    n0, n1, n2 = face_normal(p, a, b, c)
    return (n0 * (p[d, 0] - p[a, 0]) + n1 * (p[d, 1] - p[a, 1]) + n2 * (p[d, 2] - p[a, 2])) / 6.0


@njit(cache=True, inline="always")
def star_cell(points, cells, t, k, x0, x1, x2):
    """Volume of cell t and its gradient with respect to its local vertex k at x.

    |tau| is affine in the free vertex: |tau|(y) = |tau|(x) + g . (y - x), with g the
    facet opposite k, area-weighted, divided by d and pointing towards x.
    """
    side, g0, g1, g2 = _facet_side(points, cells, t, k, x0, x1, x2)
    if side < 0.0:
        return -side, -g0, -g1, -g2
    return side, g0, g1, g2


@njit(cache=True, inline="always")
def _facet_side(points, cells, t, k, x0, x1, x2):
    """star_cell before orientation: (g . (x - facet[0]), g) with g the area-weighted
    normal over d of the facet opposite local vertex k, in the facet's stored order."""
    d = points.shape[1]
    if d == 2:
        a = cells[t, after(k, 1, 3)]
        b = cells[t, after(k, 2, 3)]
        ax = points[a, 0]
        ay = points[a, 1]
        g0 = -(points[b, 1] - ay) * 0.5
        g1 = (points[b, 0] - ax) * 0.5
        g2 = 0.0
        side = g0 * (x0 - ax) + g1 * (x1 - ay)
    else:
        p = cells[t, after4(k, 1)]
        n0, n1, n2 = face_normal(points, p, cells[t, after4(k, 2)], cells[t, after4(k, 3)])
        g0 = n0 / 6.0
        g1 = n1 / 6.0
        g2 = n2 / 6.0
        side = g0 * (x0 - points[p, 0]) + g1 * (x1 - points[p, 1]) + g2 * (x2 - points[p, 2])
    return side, g0, g1, g2


@kernel(size=1)
def _signed_volumes(points, cells):
    """Signed volume of every simplex (2D: triangles, 3D: tetrahedra), det[x1-x0, ...]/d!."""
    m = cells.shape[0]
    d = points.shape[1]
    # the facet opposite vertex 0 seen from vertex 0: (x1, x2, x0) is an even
    # permutation of the triangle, (x0; x1, x2, x3) read as (facet, x) an odd one
    sign = 1.0 if d == 2 else -1.0
    out = np.empty(m)
    for t in prange(m):
        a = cells[t, 0]
        side, g0, g1, g2 = _facet_side(
            points, cells, t, ZERO, points[a, 0], points[a, 1], points[a, 2] if d == 3 else 0.0
        )
        out[t] = sign * side
    return out


@njit(cache=True)
def first_fold(points, cells, nbr):
    """First pair of neighbouring cells on the same side of their shared facet, or -1.

    Both cells are positively oriented; replacing a cell's vertex opposite the shared
    facet by the other cell's opposite vertex must then flip the volume's sign.
    """
    m, c = cells.shape
    d = c - 1
    for t in range(m):
        for k in range(c):
            u = nbr[t, k]
            if u <= t:
                continue
            other = cells[u, _opposite_local(cells, t, k, u)]
            x0 = points[other, 0]
            x1 = points[other, 1]
            x2 = points[other, 2] if d == 3 else 0.0
            vol, g0, g1, g2 = star_cell(
                points,
                cells,
                t,
                k,
                points[cells[t, k], 0],
                points[cells[t, k], 1],
                points[cells[t, k], 2] if d == 3 else 0.0,
            )
            # volume with the other vertex in place of cells[t, k]
            side = vol + g0 * (x0 - points[cells[t, k], 0]) + g1 * (x1 - points[cells[t, k], 1])
            if d == 3:
                side += g2 * (x2 - points[cells[t, k], 2])
            if side >= 0.0:
                return t, u
    return -1, -1


@njit(cache=True, inline="always")
def cell_quadratic_error(points, cells, t, h, ht):
    """Lemma 1 (``lemma1``) of cell t for f = x^T H x / 2, H = h[ht]: the sum over its
    edges e of e^T H e, term by term (e_p H_pq e_q, p then q), times its volume."""
    c = cells.shape[1]
    d = c - 1
    s = 0.0
    for a in range(c):
        for b in range(a + 1, c):
            va = cells[t, a]
            vb = cells[t, b]
            e0 = points[va, 0] - points[vb, 0]
            e1 = points[va, 1] - points[vb, 1]
            if d == 2:
                s += e0 * h[ht, 0, 0] * e0
                s += e0 * h[ht, 0, 1] * e1
                s += e1 * h[ht, 1, 0] * e0
                s += e1 * h[ht, 1, 1] * e1
            else:
                e2 = points[va, 2] - points[vb, 2]
                s += e0 * h[ht, 0, 0] * e0
                s += e0 * h[ht, 0, 1] * e1
                s += e0 * h[ht, 0, 2] * e2
                s += e1 * h[ht, 1, 0] * e0
                s += e1 * h[ht, 1, 1] * e1
                s += e1 * h[ht, 1, 2] * e2
                s += e2 * h[ht, 2, 0] * e0
                s += e2 * h[ht, 2, 1] * e1
                s += e2 * h[ht, 2, 2] * e2
    v0 = cells[t, 0]
    vol, g0, g1, g2 = star_cell(
        points, cells, t, ZERO, points[v0, 0], points[v0, 1], points[v0, 2] if d == 3 else 0.0
    )
    return lemma1(vol, s, d)
