"""Simplex geometry, compiled: volumes, their gradients, Lemma 1 and its edge sums.

One place for each formula the kernels share: the face normal, the signed area of a
triangle (``tri_area``), the signed volume of a tetrahedron (``tet_volume``, from the face
normal; ``volume_of``, by the cofactor expansion ``det3``) and of every cell
(``signed_volumes``; ``tet_volumes`` on numpy arrays), the volume of a star cell and its
gradient in the free vertex (``star_cell``); the quadratic forms e^T M e of a symmetric M
(``form2``, ``form3``), the cell tensor from vertex tensors (``cell_tensor_entry``,
``tri_metric``), Lemma 1's sum over a cell's edges (``edge_sum``; ``edge_sums`` on
numpy arrays) and Lemma 1 (``lemma1``), the exact interpolation error of a quadratic on a
simplex, whose Python form (``lemma1_value``) numpy callers use on arrays.

The two volume formulas and the two forms of an edge sum (term by term, or the compact
symmetric form) round differently: each kernel keeps the one it was written with, so
that its results stay the same to the bit.
"""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.compiled import FAST, kernel, njit, prange
from odtmesh.kernels.topology import after, after4, opposite_local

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


def tet_volumes(x: np.ndarray) -> np.ndarray:
    """Signed volumes (M,) of tetrahedra given as vertex coordinates (M, 4, 3):
    (x1 - x0) . ((x2 - x0) x (x3 - x0)) / 6, on numpy arrays."""
    a = x[:, 1] - x[:, 0]
    return np.einsum("ij,ij->i", a, np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 0])) / 6


def edge_sums(edges, h: np.ndarray) -> np.ndarray:
    """Lemma 1's sum over edges on numpy arrays: sum over ``edges`` (each (P, d), one row
    per cell, in the cells' edge order) of e^T H e, with one H (d, d) or one per row
    (P, d, d), the terms added in the order of ``edges``."""
    sub = "pi,ij,pj->p" if h.ndim == 2 else "pi,pij,pj->p"
    terms = [np.einsum(sub, e, h, e) for e in edges]
    s = terms[0]
    for t in terms[1:]:
        s = s + t
    return s


@njit(cache=True, inline="always")
def form2(m00, m01, m11, e0, e1):
    """e^T M e for a symmetric 2 x 2 M, in its compact form."""
    return m00 * e0 * e0 + 2.0 * m01 * e0 * e1 + m11 * e1 * e1


@njit(cache=True, inline="always")
def form3(m00, m01, m02, m11, m12, m22, e0, e1, e2):
    """e^T M e for a symmetric 3 x 3 M, in its compact form."""
    return (m00 * e0 * e0 + m11 * e1 * e1 + m22 * e2 * e2
            + 2.0 * (m01 * e0 * e1 + m02 * e0 * e2 + m12 * e1 * e2))  # fmt: skip


@njit(cache=True, inline="always")
def det3(u0, u1, u2, v0, v1, v2, w0, w1, w2):
    """det[u, v, w] (rows u, v, w), by the cofactor expansion along u."""
    return u0 * (v1 * w2 - v2 * w1) - u1 * (v0 * w2 - v2 * w0) + u2 * (v0 * w1 - v1 * w0)


@njit(cache=True, inline="always")
def det3_sized(u0, u1, u2, v0, v1, v2, w0, w1, w2):
    """det[u, v, w] as the sum of its six products, and the sum of their sizes (a bound
    of its rounding, in units of the rounding of one product)."""
    p = (u0 * v1 * w2, u1 * v2 * w0, u2 * v0 * w1, u2 * v1 * w0, u0 * v2 * w1, u1 * v0 * w2)
    size = abs(p[0]) + abs(p[1]) + abs(p[2]) + abs(p[3]) + abs(p[4]) + abs(p[5])
    return p[0] + p[1] + p[2] - p[3] - p[4] - p[5], size


@njit(cache=True)
def tri_area(p, a, b, c):
    """Signed area of the triangle (a, b, c): (x_b - x_a) x (x_c - x_a) / 2."""
    return 0.5 * (
        (p[b, 0] - p[a, 0]) * (p[c, 1] - p[a, 1]) - (p[b, 1] - p[a, 1]) * (p[c, 0] - p[a, 0])
    )


@njit(cache=True, fastmath=FAST)
def volume_of(points, v):
    """Signed volume of the simplex with vertex ids v (3 or 4 of them): ``tri_area``, or
    det[x1 - x0, x2 - x0, x3 - x0] / 6 by ``det3``."""
    if len(v) == 3:
        return tri_area(points, v[0], v[1], v[2])
    a = v[0]
    u = points[v[1]] - points[a]
    w = points[v[2]] - points[a]
    z = points[v[3]] - points[a]
    return det3(u[0], u[1], u[2], w[0], w[1], w[2], z[0], z[1], z[2]) / 6.0


@njit(cache=True, inline="always")
def cell_tensor_entry(h, vs, r, q):
    """Entry (r, q) of a cell's tensor from its vertices' tensors h (N, d, d): their
    mean over the vertex ids ``vs`` (3 or 4), summed in the order of ``vs``."""
    s = h[vs[0], r, q]
    for i in range(1, len(vs)):
        s += h[vs[i], r, q]
    return 0.25 * s if len(vs) == 4 else s / 3.0


@njit(cache=True, fastmath=FAST, inline="always")
def tri_metric(h, a, b, c):
    """The metric (m00, m01, m11) of triangle (a, b, c): the one Hessian h (1, 2, 2), or
    the mean of its vertices' (h of shape (N, 2, 2), ``cell_tensor_entry``)."""
    if h.shape[0] == 1:
        return h[0, 0, 0], h[0, 0, 1], h[0, 1, 1]
    vs = (a, b, c)
    return (
        cell_tensor_entry(h, vs, 0, 0),
        cell_tensor_entry(h, vs, 0, 1),
        cell_tensor_entry(h, vs, 1, 1),
    )


@njit(cache=True, inline="always")
def tri_lemma1(p, h00, h01, h11, a, b, c):
    """Lemma 1 of the triangle (a, b, c) for f = x^T H x / 2, H symmetric, with its edge
    sum in the compact form (``form2``); its signed area, i.e. Q(tau, f, 1) for a
    counter-clockwise triangle."""
    s = (form2(h00, h01, h11, p[a, 0] - p[b, 0], p[a, 1] - p[b, 1])
         + form2(h00, h01, h11, p[b, 0] - p[c, 0], p[b, 1] - p[c, 1])
         + form2(h00, h01, h11, p[c, 0] - p[a, 0], p[c, 1] - p[a, 1]))  # fmt: skip
    return lemma1(tri_area(p, a, b, c), s, np.int64(2))


@njit(cache=True, inline="always")
def edge_sum(p, h, hi, vs):
    """Lemma 1's sum over the edges (i < j, e = x_vs[i] - x_vs[j]) of the simplex with
    vertex ids ``vs`` (a tuple of d + 1) of e^T H e, term by term (e_r H_rq e_q, r then
    q), H = h[hi], or for hi < 0 the mean of the vertices' h (``cell_tensor_entry``)."""
    n = len(vs)
    s = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            x = vs[i]
            y = vs[j]
            for r in range(n - 1):
                er = p[x, r] - p[y, r]
                for q in range(n - 1):
                    eq = p[x, q] - p[y, q]
                    if hi >= 0:
                        hq = h[hi, r, q]
                    else:
                        hq = cell_tensor_entry(h, vs, r, q)
                    s += er * hq * eq
    return s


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
            other = cells[u, opposite_local(cells, t, k, u)]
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
    edges e of e^T H e (``edge_sum``), times its volume."""
    c = cells.shape[1]
    d = c - 1
    if d == 2:
        s = edge_sum(points, h, ht, (cells[t, 0], cells[t, 1], cells[t, 2]))
    else:
        s = edge_sum(points, h, ht, (cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3]))
    v0 = cells[t, 0]
    vol, g0, g1, g2 = star_cell(
        points, cells, t, ZERO, points[v0, 0], points[v0, 1], points[v0, 2] if d == 3 else 0.0
    )
    return lemma1(vol, s, d)
