"""Lawson edge swaps in 2D by the interpolation-error criterion (docs/paper.md, flips).

An interior edge is flipped when the other diagonal of its quadrilateral gives a lower
interpolation error of f: Theorem 2 on the two triangles. For f = |x|^2 this is the
empty-circle test, for f = x^T A x the empty-circle test in the metric A. Each flip
strictly lowers the error, so the loop ends; it is the classic stack-based Lawson
algorithm (compiled: it is sequential by nature).

State arrays are updated in place: ``cells`` (M, 3) counter-clockwise, ``nbr`` (M, 3)
neighbour opposite local vertex k, ``cons`` (M, 3) constrained facets (boundary,
material interfaces, constrained edges), never flipped. A cell keeps its slot (its row
index) through a flip, so per-cell data in that slot stays attached to it: the two
triangles of a flip have the same material label because interfaces never flip.
"""

from __future__ import annotations

import math

import numpy as np

from odtmesh.kernels.angles import GUARD_TOL, tri_min_sin
from odtmesh.kernels.compiled import kernel, njit, prange
from odtmesh.kernels.shape import tri_mean_ratio
from odtmesh.kernels.simplex import form2, tri_area, tri_lemma1, tri_metric
from odtmesh.kernels.topology import NONE, after, grown, grown_vector

#: relative decrease of the pair's error a flip must achieve (cocircular quads never cycle)
FLIP_RTOL = 1e-12
#: new triangles must keep at least this fraction of the quadrilateral's area
MIN_AREA = 1e-10


@njit(cache=True)
def push_edge(made, n, a, b):
    """Append the edge (a, b) as row n of the growable (F, 2) array ``made``; returns it
    (reallocated when full) and n + 1."""
    if n == made.shape[0]:
        made = grown(made, 2 * n + 16, NONE)
    made[n, 0] = a
    made[n, 1] = b
    return made, n + 1


@njit(cache=True)
def _lemma1_own(p, h, a, b, c):
    """Lemma 1 in the triangle's own metric, the mean of its vertices' Hessians."""
    h00, h01, h11 = tri_metric(h, a, b, c)
    return tri_lemma1(p, h00, h01, h11, a, b, c)


@njit(cache=True)
def _nodal(p, fv, fmin, a, b, c):
    """Theorem 2's part of the error that depends on the triangulation of a fixed
    quadrilateral: |tau| / 3 * sum f(x_k) (f shifted by a constant, which cancels)."""
    return tri_area(p, a, b, c) * (fv[a] + fv[b] + fv[c] - 3.0 * fmin) / 3.0


@njit(cache=True, inline="always")
def _quad(cells, nbr, t, k):
    """The quadrilateral of edge k of cell t = (c, a, b): (u, j, c, a, b, d), u the cell
    across the edge and d its vertex j, opposite the edge."""
    u = nbr[t, k]
    j = 0
    while nbr[u, j] != t:
        j += 1
    return u, j, cells[t, k], cells[t, (k + 1) % 3], cells[t, (k + 2) % 3], cells[u, j]


@njit(cache=True, inline="always")
def _keeps_area(points, c, a, b, d):
    """Whether both flipped triangles (c, a, d), (d, b, c) keep at least MIN_AREA of the
    quadrilateral's area (the quadrilateral is convex enough to flip)."""
    old_area = tri_area(points, c, a, b) + tri_area(points, d, b, a)
    return (tri_area(points, c, a, d) > MIN_AREA * old_area
            and tri_area(points, d, b, c) > MIN_AREA * old_area)  # fmt: skip


@njit(cache=True, inline="always")
def _gain(points, cells, nbr, h, fv, convex, gh, floor_cos, t, k):
    """Error decrease of flipping edge k of cell t (<= 0: do not flip), and (u, j, d).

    A flip is never made when it would make the pair's smallest angle, measured in the
    metric ``gh`` of f (``angles.tri_min_sin``), smaller than min(floor, before), the
    floor of cosine ``floor_cos`` (1: no guard). For one Hessian the error test is the
    empty-circle test in its metric, which never lowers the pair's smallest angle there.

    One Hessian (h of shape (1, 2, 2)): Lemma 1 in it, i.e. the empty-circle test in that
    metric. One per vertex: Theorem 2 on the nodal values ``fv`` where f is convex at all
    four vertices, else Lemma 1 with each triangle in its own metric (the mean of its
    vertices' Hessians): the sum of these over the mesh is the field metric's error, so
    for a field every flip lowers it and the pass ends.
    """
    u, j, c, a, b, d = _quad(cells, nbr, t, k)
    if not _keeps_area(points, c, a, b, d):
        return 0.0, u, j, d
    if fv.shape[0] > 0 and convex[a] and convex[b] and convex[c] and convex[d]:
        fmin = min(min(fv[a], fv[b]), min(fv[c], fv[d]))
        old = _nodal(points, fv, fmin, c, a, b) + _nodal(points, fv, fmin, d, b, a)
        new = _nodal(points, fv, fmin, c, a, d) + _nodal(points, fv, fmin, d, b, c)
    elif h.shape[0] == 1:
        h00, h01, h11 = h[0, 0, 0], h[0, 0, 1], h[0, 1, 1]
        old = tri_lemma1(points, h00, h01, h11, c, a, b) + tri_lemma1(
            points, h00, h01, h11, d, b, a
        )
        new = tri_lemma1(points, h00, h01, h11, c, a, d) + tri_lemma1(
            points, h00, h01, h11, d, b, c
        )
    else:
        old = _lemma1_own(points, h, c, a, b) + _lemma1_own(points, h, d, b, a)
        new = _lemma1_own(points, h, c, a, d) + _lemma1_own(points, h, d, b, c)
    if not old - new > FLIP_RTOL * abs(old):
        return 0.0, u, j, d
    if floor_cos < 1.0:
        # in sines, which (unlike cosines) tell apart the tiny angles of slivers
        floor_sin = math.sqrt(max(1.0 - floor_cos * floor_cos, 0.0))
        os = min(tri_min_sin(points, gh, c, a, b), tri_min_sin(points, gh, d, b, a))
        ns = min(tri_min_sin(points, gh, c, a, d), tri_min_sin(points, gh, d, b, c))
        if ns < min(floor_sin, os) * (1.0 - GUARD_TOL) - GUARD_TOL * GUARD_TOL:
            return 0.0, u, j, d
    return old - new, u, j, d


#: ``_clearly_kept``'s margin, relative to the largest rounding of its determinant
#: (about 1e-15): far above both roundings, far below any gain a flip is made for
KEEP_MARGIN = 1e-8


@njit(cache=True, inline="always")
def _clearly_kept(points, cells, nbr, h00, h01, h11, t, k):
    """Whether edge k of cell t is kept by the error test with a wide margin, for one
    positive definite Hessian H: the pair's error decrease (``_gain``, Lemma 1) is
    exactly D / 12, D the empty-circle determinant in the metric H,
    D = q(c-d) (a-d)x(b-d) - q(a-d) (c-d)x(b-d) + q(b-d) (c-d)x(a-d) with q(y) = y^T H y
    (Theorem 2: the error of a quadrilateral's split is the volume under the lifted
    points). When D is below -KEEP_MARGIN times the sum of its terms' sizes, the rounded
    decrease is negative too, so the flag is the one ``_gain`` would give."""
    u, j, c, a, b, d = _quad(cells, nbr, t, k)
    x0, x1 = points[d, 0], points[d, 1]
    c0, c1 = points[c, 0] - x0, points[c, 1] - x1
    a0, a1 = points[a, 0] - x0, points[a, 1] - x1
    b0, b1 = points[b, 0] - x0, points[b, 1] - x1
    qc = form2(h00, h01, h11, c0, c1)
    qa = form2(h00, h01, h11, a0, a1)
    qb = form2(h00, h01, h11, b0, b1)
    xab = a0 * b1 - a1 * b0
    xcb = c0 * b1 - c1 * b0
    xca = c0 * a1 - c1 * a0
    det = qc * xab - qa * xcb + qb * xca
    size = qc * abs(xab) + qa * abs(xcb) + qb * abs(xca)
    return det < -KEEP_MARGIN * size


@kernel(size=1)
def _candidates(points, cells, nbr, cons, h, fv, convex, gh, floor_cos):
    """Interior edges (each once) whose flip lowers the error, flagged in parallel. For
    one positive definite Hessian (no nodal values) most edges are settled by the
    cheaper ``_clearly_kept`` first."""
    m = cells.shape[0]
    flag = np.zeros((m, 3), dtype=np.bool_)
    h00, h01, h11 = h[0, 0, 0], h[0, 0, 1], h[0, 1, 1]
    quick = fv.shape[0] == 0 and h.shape[0] == 1 and h00 > 0.0 and h00 * h11 - h01 * h01 > 0.0
    for t in prange(m):
        for k in range(3):
            if nbr[t, k] > t and not cons[t, k]:
                if quick and _clearly_kept(points, cells, nbr, h00, h01, h11, t, k):
                    continue
                g, u, j, d = _gain(points, cells, nbr, h, fv, convex, gh, floor_cos, t, k)
                flag[t, k] = g > 0.0
    return flag


@njit(cache=True, inline="always")
def _apply(cells, nbr, cons, t, k, u, j):
    """Flip edge k of cell t = (c, a, b), u the cell across it and d its vertex j:
    t becomes (c, a, d), u (d, b, c), their neighbours and constraint flags with them
    (each cell keeps its slot). Returns the new edge (c, d)."""
    k1 = after(k, 1, 3)
    k2 = after(k, 2, 3)
    j1 = after(j, 1, 3)
    j2 = after(j, 2, 3)
    c, a, b, d = cells[t, k], cells[t, k1], cells[t, k2], cells[u, j]
    n_tb, n_ta, n_ua, n_ub = nbr[t, k1], nbr[t, k2], nbr[u, j1], nbr[u, j2]
    c_tb, c_ta, c_ua, c_ub = cons[t, k1], cons[t, k2], cons[u, j1], cons[u, j2]
    cells[t, 0], cells[t, 1], cells[t, 2] = c, a, d
    cells[u, 0], cells[u, 1], cells[u, 2] = d, b, c
    nbr[t, 0], nbr[t, 1], nbr[t, 2] = n_ua, u, n_ta
    nbr[u, 0], nbr[u, 1], nbr[u, 2] = n_tb, t, n_ub
    cons[t, 0], cons[t, 1], cons[t, 2] = c_ua, False, c_ta
    cons[u, 0], cons[u, 1], cons[u, 2] = c_tb, False, c_ub
    if n_ua >= 0:
        for s in range(3):
            if nbr[n_ua, s] == u:
                nbr[n_ua, s] = t
    if n_tb >= 0:
        for s in range(3):
            if nbr[n_tb, s] == t:
                nbr[n_tb, s] = u
    return c, d


@njit(cache=True, inline="always")
def _push_outer(st_t, st_k, top, t, u):
    """Push the four outer edges of a flipped pair (t, u) onto the stack (grown if full)."""
    if top + 4 > st_t.shape[0]:
        st_t = grown_vector(st_t, 2 * st_t.shape[0], NONE)
        st_k = grown_vector(st_k, 2 * st_k.shape[0], NONE)
    st_t[top], st_k[top] = t, 0
    st_t[top + 1], st_k[top + 1] = t, 2
    st_t[top + 2], st_k[top + 2] = u, 0
    st_t[top + 3], st_k[top + 3] = u, 2
    return st_t, st_k, top + 4


def lawson(points, mesh, f, gh, floor_cos, max_flips):
    """Flip until no flip lowers the interpolation error of f (see ``_gain``), each flip
    kept by the angle guard (``gh``, ``floor_cos``; see ``_gain``). ``mesh`` = (cells,
    nbr, cons), worked on in place; ``f`` = (h, fv, convex) (``metrics.FlipData``).

    Returns the number of flips, the new edges (F, 2) they made and which cells (rows)
    they changed (M,) bool.
    """
    cells, nbr, cons = mesh
    h, fv, convex = f
    flag = _candidates(points, cells, nbr, cons, h, fv, convex, gh, floor_cos)
    return _lawson(points, mesh, f, gh, floor_cos, max_flips, flag)


@njit(cache=True)
def _lawson(points, mesh, f, gh, floor_cos, max_flips, flag):
    """``lawson`` from the candidate flags ``flag`` (M, 3) of ``_candidates``."""
    cells, nbr, cons = mesh
    h, fv, convex = f
    m = cells.shape[0]
    cap = 64
    for t in range(m):
        for k in range(3):
            if flag[t, k]:
                cap += 1
    cap = 2 * cap
    st_t = np.empty(cap, dtype=np.int64)
    st_k = np.empty(cap, dtype=np.int64)
    top = 0
    for t in range(m):
        for k in range(3):
            if flag[t, k]:
                st_t[top] = t
                st_k[top] = k
                top += 1
    made = np.empty((max(top, 16), 2), dtype=np.int64)
    changed = np.zeros(m, dtype=np.bool_)
    flips = np.int64(0)
    while top > 0 and flips < max_flips:
        top -= 1
        t = st_t[top]
        k = st_k[top]
        if nbr[t, k] < 0 or cons[t, k]:
            continue
        g, u, j, d = _gain(points, cells, nbr, h, fv, convex, gh, floor_cos, t, k)
        if not g > 0.0:
            continue
        c, d = _apply(cells, nbr, cons, t, k, u, j)
        changed[t] = True
        changed[u] = True
        made, flips = push_edge(made, flips, c, d)
        # the four outer edges of the quadrilateral may have become flippable
        st_t, st_k, top = _push_outer(st_t, st_k, top, t, u)
    return flips, made[:flips], changed


@njit(cache=True)
def _pair_shape(points, mets, c, a, b, d):
    """The worst mean ratio in the metric of the pair (c, a, b), (d, b, a), and of the
    flipped pair (c, a, d), (d, b, c) (``shape.tri_mean_ratio``)."""
    old = min(tri_mean_ratio(points, mets, c, a, b), tri_mean_ratio(points, mets, d, b, a))
    new = min(tri_mean_ratio(points, mets, c, a, d), tri_mean_ratio(points, mets, d, b, c))
    return old, new


def shape_flips(points, mesh, mets, start, floor, max_flips):
    """Flips that raise the worst mean ratio in the target metric ``mets`` of a pair whose
    worst is below ``floor``: from the edges of the cells ``start`` (the first cell's
    first), then the outer edges of each flipped pair (stack-based, as ``lawson``). Each
    flip strictly raises its pair's worst, so the loop ends; constrained edges never
    flip. ``mesh`` = (cells, nbr, cons), worked on in place. Returns the number of flips,
    the new edges (F, 2) and which cells (rows) changed (M,) bool."""
    return _shape_flips(points, mesh, mets, np.ascontiguousarray(start, dtype=np.int64),
                        float(floor), int(max_flips))  # fmt: skip


@njit(cache=True)
def _shape_flips(points, mesh, mets, start, floor, max_flips):
    cells, nbr, cons = mesh
    m = cells.shape[0]
    cap = 3 * len(start) + 64
    st_t = np.empty(cap, dtype=np.int64)
    st_k = np.empty(cap, dtype=np.int64)
    top = 0
    for i in range(len(start) - 1, -1, -1):  # the first cell's edges on top
        for k in range(3):
            st_t[top] = start[i]
            st_k[top] = k
            top += 1
    made = np.empty((16, 2), dtype=np.int64)
    changed = np.zeros(m, dtype=np.bool_)
    flips = np.int64(0)
    while top > 0 and flips < max_flips:
        top -= 1
        t = st_t[top]
        k = st_k[top]
        if nbr[t, k] < 0 or cons[t, k]:
            continue
        u, j, c, a, b, d = _quad(cells, nbr, t, k)
        if not _keeps_area(points, c, a, b, d):
            continue
        old, new = _pair_shape(points, mets, c, a, b, d)
        if not (old < floor and new > old * (1.0 + FLIP_RTOL) + FLIP_RTOL):
            continue
        _apply(cells, nbr, cons, t, k, u, j)
        changed[t] = True
        changed[u] = True
        made, flips = push_edge(made, flips, c, d)
        st_t, st_k, top = _push_outer(st_t, st_k, top, t, u)
    return flips, made[:flips], changed
