"""Compiled kernels (numba) for the sweep: star geometry, feasibility, colouring, stats.

Why compiled: a sweep is a loop over vertices whose stars have a handful of cells each;
numpy over colour classes spent most of its time on temporaries and measured 60-80x a
plain numpy Jacobi sweep at 10^5 vertices (benchmarks/README.md). These kernels stream
over each star without allocating. ``cache=True`` keeps compilation out of every run
after the first.

Conventions as in ``odtmesh/__init__.py``; ``d`` is the dimension (2 or 3). The star of
vertex i is given by a CSR incidence: cells ``inc_t[ptr[i]:ptr[i+1]]`` with i at local
index ``inc_k[...]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .angles import FAST, GUARD_TOL, tri_exceeds_at, tri_max_cos
from .flips3d import face_normal, max_cos

#: smoother kinds understood by the sweep kernel (the registry binds names to them)
LAPLACE, CVT1, CVT2, ODT1 = 0, 1, 2, 3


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
        a = cells[t, (k + 1) % 3]
        b = cells[t, (k + 2) % 3]
        ax = points[a, 0]
        ay = points[a, 1]
        g0 = -(points[b, 1] - ay) * 0.5
        g1 = (points[b, 0] - ax) * 0.5
        g2 = 0.0
        side = g0 * (x0 - ax) + g1 * (x1 - ay)
    else:
        p = cells[t, (k + 1) % 4]
        n0, n1, n2 = face_normal(points, p, cells[t, (k + 2) % 4], cells[t, (k + 3) % 4])
        g0 = n0 / 6.0
        g1 = n1 / 6.0
        g2 = n2 / 6.0
        side = g0 * (x0 - points[p, 0]) + g1 * (x1 - points[p, 1]) + g2 * (x2 - points[p, 2])
    return side, g0, g1, g2


@njit(cache=True)
def incidence(cells, n):
    """Vertex -> (cell, local index) incidence in CSR form: ptr (n+1,), inc_t, inc_k."""
    m, c = cells.shape
    count = np.zeros(n + 1, dtype=np.int64)
    for t in range(m):
        for k in range(c):
            count[cells[t, k] + 1] += 1
    for i in range(n):
        count[i + 1] += count[i]
    ptr = count.copy()
    pos = count[:-1].copy()
    inc_t = np.empty(m * c, dtype=np.int64)
    inc_k = np.empty(m * c, dtype=np.int64)
    for t in range(m):
        for k in range(c):
            v = cells[t, k]
            inc_t[pos[v]] = t
            inc_k[pos[v]] = k
            pos[v] += 1
    return ptr, inc_t, inc_k


def star_entries(ptr: np.ndarray, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For the stars of ``verts``: the position (0..V-1) of each incident entry's vertex,
    and the entry's index into the incidence arrays (numpy, for a few vertices)."""
    start, count = ptr[verts], ptr[verts + 1] - ptr[verts]
    owner = np.repeat(np.arange(len(verts)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    return owner, np.arange(count.sum()) - first + np.repeat(start, count)


@njit(cache=True)
def adjacency(cells, n, ptr, inc_t):
    """Vertex -> neighbour vertices (unique) in CSR form, from the incidence."""
    c = cells.shape[1]
    stamp = np.full(n, -1, dtype=np.int64)
    aptr = np.zeros(n + 1, dtype=np.int64)
    for v in range(n):
        cnt = 0
        for e in range(ptr[v], ptr[v + 1]):
            t = inc_t[e]
            for j in range(c):
                w = cells[t, j]
                if w != v and stamp[w] != v:
                    stamp[w] = v
                    cnt += 1
        aptr[v + 1] = aptr[v] + cnt
    adj = np.empty(aptr[n], dtype=np.int64)
    stamp[:] = -1
    for v in range(n):
        pos = aptr[v]
        for e in range(ptr[v], ptr[v + 1]):
            t = inc_t[e]
            for j in range(c):
                w = cells[t, j]
                if w != v and stamp[w] != v:
                    stamp[w] = v
                    adj[pos] = w
                    pos += 1
    return aptr, adj


@njit(cache=True)
def greedy_colouring(cells, free, ptr, inc_t):
    """Colour the free vertices (in index order, smallest colour not used by a free
    neighbour) so that no cell holds two free vertices of one colour; -1 if not free."""
    n = free.shape[0]
    c = cells.shape[1]
    col = np.full(n, -1, dtype=np.int64)
    maxdeg = 0
    for v in range(n):
        maxdeg = max(maxdeg, ptr[v + 1] - ptr[v])
    seen = np.full(maxdeg * c + 2, -1, dtype=np.int64)
    for v in range(n):
        if not free[v]:
            continue
        for e in range(ptr[v], ptr[v + 1]):
            t = inc_t[e]
            for j in range(c):
                w = cells[t, j]
                if col[w] >= 0:
                    seen[col[w]] = v
        k = 0
        while seen[k] == v:
            k += 1
        col[v] = k
    return col


@njit(cache=True)
def repair_colouring(col, cells, free, ptr, inc_t, pairs):
    """Recolour one end of each vertex pair (new edges made by flips) that now joins two
    free vertices of one colour; returns how many were recoloured."""
    c = cells.shape[1]
    # each repair adds at most one new colour
    seen = np.full(max(col.max(), 0) + 2 + pairs.shape[0], -1, dtype=np.int64)
    fixed = 0
    for e in range(pairs.shape[0]):
        v = pairs[e, 1]
        w0 = pairs[e, 0]
        if not (free[v] and free[w0]) or col[v] != col[w0]:
            continue
        for q in range(ptr[v], ptr[v + 1]):
            t = inc_t[q]
            for j in range(c):
                w = cells[t, j]
                if w != v and col[w] >= 0:
                    seen[col[w]] = e
        k = 0
        while seen[k] == e:
            k += 1
        col[v] = k
        fixed += 1
    return fixed


@njit(cache=True)
def class_order(col):
    """Free vertices grouped by colour (counting sort): order and class_ptr."""
    ncol = col.max() + 1 if col.shape[0] else 0
    ncol = max(ncol, 0)
    count = np.zeros(ncol + 1, dtype=np.int64)
    for v in range(col.shape[0]):
        if col[v] >= 0:
            count[col[v] + 1] += 1
    for c in range(ncol):
        count[c + 1] += count[c]
    pos = count[:-1].copy()
    order = np.empty(count[ncol], dtype=np.int64)
    for v in range(col.shape[0]):
        if col[v] >= 0:
            order[pos[col[v]]] = v
            pos[col[v]] += 1
    return order, count


@njit(cache=True)
def hidx(h, i):
    return 0 if h.shape[0] == 1 else i


@njit(cache=True, fastmath=FAST)
def feasible(i, points, cells, ptr, inc_t, inc_k, t0, t1, t2, hinv, frac, slides, total=-1.0):
    """The new position of vertex i: its target t, or the best feasible point towards it.

    Feasible: no cell of the star falls below ``frac`` of the star's mean cell volume (so
    none is inverted or flattened). An infeasible target is replaced by an approximation
    of the projection (18) onto the feasible set in the metric ``hinv``^-1: first the
    point where the segment x -> t leaves the set, then up to ``slides`` steps along the
    blocking cell's constraint towards the projection of t onto it, each again stopped
    at the set's border. For odt1 the local error is E(y) = const + c ||y - t||_H^2
    (c > 0) with the connectivity fixed, so every step lowers it and the error never
    rises. A non-finite target does not move the vertex. ``total``: the star's volume
    if the caller knows it (else -1).
    """
    x0 = points[i, 0]
    x1 = points[i, 1]
    x2 = points[i, 2] if points.shape[1] == 3 else 0.0
    d0 = t0 - x0
    d1 = t1 - x1
    d2 = t2 - x2
    if not (math.isfinite(d0) and math.isfinite(d1) and math.isfinite(d2)):
        return x0, x1, x2
    if total < 0.0:
        total = 0.0
        for e in range(ptr[i], ptr[i + 1]):
            vol, g0, g1, g2 = star_cell(points, cells, inc_t[e], inc_k[e], x0, x1, x2)
            total += vol
    floor = frac * total / max(ptr[i + 1] - ptr[i], 1)
    s = 1.0
    act = -1
    for e in range(ptr[i], ptr[i + 1]):
        vol, g0, g1, g2 = star_cell(points, cells, inc_t[e], inc_k[e], x0, x1, x2)
        rate = g0 * d0 + g1 * d1 + g2 * d2
        if rate < 0.0:
            lim = max((vol - floor) / -rate, 0.0)
            if lim < s:
                s = lim
                act = e
    p0 = x0 + s * d0
    p1 = x1 + s * d1
    p2 = x2 + s * d2
    it = 0
    while act >= 0 and it < slides:
        vol, g0, g1, g2 = star_cell(points, cells, inc_t[act], inc_k[act], x0, x1, x2)
        # the blocking cell's hyperplane {y : g . y = b}, on which |tau| = floor
        b = g0 * x0 + g1 * x1 + g2 * x2 - vol + floor
        h0 = hinv[0, 0] * g0 + hinv[0, 1] * g1
        h1 = hinv[1, 0] * g0 + hinv[1, 1] * g1
        h2 = 0.0
        if points.shape[1] == 3:
            h0 += hinv[0, 2] * g2
            h1 += hinv[1, 2] * g2
            h2 = hinv[2, 0] * g0 + hinv[2, 1] * g1 + hinv[2, 2] * g2
        gh = g0 * h0 + g1 * h1 + g2 * h2
        if not gh > 0.0:
            break
        lam = (g0 * t0 + g1 * t1 + g2 * t2 - b) / gh
        e0 = t0 - lam * h0 - p0
        e1 = t1 - lam * h1 - p1
        e2 = t2 - lam * h2 - p2
        s2 = 1.0
        nact = -1
        for e in range(ptr[i], ptr[i + 1]):
            if e == act:
                continue
            vol, g0, g1, g2 = star_cell(points, cells, inc_t[e], inc_k[e], x0, x1, x2)
            vpos = vol + g0 * (p0 - x0) + g1 * (p1 - x1) + g2 * (p2 - x2)
            rate = g0 * e0 + g1 * e1 + g2 * e2
            if rate < 0.0:
                lim = max((vpos - floor) / -rate, 0.0)
                if lim < s2:
                    s2 = lim
                    nact = e
        p0 += s2 * e0
        p1 += s2 * e1
        p2 += s2 * e2
        if nact < 0:
            break
        act = nact
        it += 1
    return p0, p1, p2


@njit(cache=True, fastmath=FAST)
def on_surface(i, points, t0, t1, t2, ckind, cdir, minv, m):
    """The target t of boundary vertex i projected onto its plane (ckind 1, unit normal
    cdir[i]) or line (ckind 2, unit direction cdir[i]), orthogonally in the metric
    ``minv``^-1 = ``m`` (the H of odt1, so the projection is the exact minimiser of the
    star's quadratic error there). The component along the normal (off the line) is then
    removed once more in Euclidean terms, so that a move in an axis plane keeps that
    coordinate exactly."""
    x0 = points[i, 0]
    x1 = points[i, 1]
    x2 = points[i, 2]
    d0 = t0 - x0
    d1 = t1 - x1
    d2 = t2 - x2
    u0 = cdir[i, 0]
    u1 = cdir[i, 1]
    u2 = cdir[i, 2]
    if not (math.isfinite(d0) and math.isfinite(d1) and math.isfinite(d2)):
        return x0, x1, x2
    if ckind == 1:
        q0 = minv[0, 0] * u0 + minv[0, 1] * u1 + minv[0, 2] * u2
        q1 = minv[1, 0] * u0 + minv[1, 1] * u1 + minv[1, 2] * u2
        q2 = minv[2, 0] * u0 + minv[2, 1] * u1 + minv[2, 2] * u2
        lam = (u0 * d0 + u1 * d1 + u2 * d2) / (u0 * q0 + u1 * q1 + u2 * q2)
        d0 -= lam * q0
        d1 -= lam * q1
        d2 -= lam * q2
        off = u0 * d0 + u1 * d1 + u2 * d2
        d0 -= off * u0
        d1 -= off * u1
        d2 -= off * u2
        if u0 == 0.0 and u1 == 0.0:
            d2 = 0.0
        elif u0 == 0.0 and u2 == 0.0:
            d1 = 0.0
        elif u1 == 0.0 and u2 == 0.0:
            d0 = 0.0
        return x0 + d0, x1 + d1, x2 + d2
    q0 = m[0, 0] * u0 + m[0, 1] * u1 + m[0, 2] * u2
    q1 = m[1, 0] * u0 + m[1, 1] * u1 + m[1, 2] * u2
    q2 = m[2, 0] * u0 + m[2, 1] * u1 + m[2, 2] * u2
    s = (q0 * d0 + q1 * d1 + q2 * d2) / (u0 * q0 + u1 * q1 + u2 * q2)
    return x0 + s * u0, x1 + s * u1, x2 + s * u2


@njit(cache=True, fastmath=FAST)
def cell_max_cos(points, cells, t, h):
    """Cosine of the smallest angle of cell t: a triangle's angle in the metric of f (see
    ``tri_max_cos``), a tetrahedron's dihedral angle."""
    if cells.shape[1] == 3:
        return tri_max_cos(points, h, cells[t, 0], cells[t, 1], cells[t, 2])
    return max_cos(points, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3])


@njit(cache=True, parallel=True)
def cells_max_cos(points, cells, h):
    """``cell_max_cos`` of every cell (M,)."""
    out = np.empty(cells.shape[0])
    for t in prange(cells.shape[0]):
        out[t] = cell_max_cos(points, cells, t, h)
    return out


@njit(cache=True, fastmath=FAST)
def star_max_cos(i, points, cells, ptr, inc_t, h):
    """Cosine of the smallest angle (``cell_max_cos``) in the star of vertex i."""
    worst = -1.0
    for e in range(ptr[i], ptr[i + 1]):
        worst = max(worst, cell_max_cos(points, cells, inc_t[e], h))
    return worst


@njit(cache=True, parallel=True)
def stars_max_cos(points, cells, ptr, inc_t, h, verts):
    """``star_max_cos`` of each vertex of ``verts`` (V,)."""
    out = np.empty(verts.shape[0])
    for j in prange(verts.shape[0]):
        out[j] = star_max_cos(verts[j], points, cells, ptr, inc_t, h)
    return out


def guard_holds(points, cells, ptr, inc_t, h, verts, new, floor_cos) -> np.ndarray:
    """For vertices ``verts`` of one colour class (no two share a cell) and their new
    positions ``new`` (V, d): whether each move keeps its star's smallest angle
    (``cell_max_cos``) at least min(floor, before). ``points`` is left as it was."""
    if floor_cos >= 1.0:
        return np.ones(len(verts), dtype=bool)
    before = stars_max_cos(points, cells, ptr, inc_t, h, verts)
    old = points[verts].copy()
    points[verts] = new
    after = stars_max_cos(points, cells, ptr, inc_t, h, verts)
    points[verts] = old
    return after <= np.maximum(floor_cos, before) + GUARD_TOL


#: fractions of a move tried when the whole move would make an angle too small
GUARD_STEPS = (1.0, 0.5, 0.25, 0.125)


@njit(cache=True, fastmath=FAST)
def star_exceeds(i, points, cells, ptr, inc_t, h, y0, y1, y2, lim):
    """Whether, with vertex i at y, some cell of its star has ``cell_max_cos`` above
    ``lim``. Triangles: by ``angles.tri_exceeds_at`` (no roots, ``points`` only read);
    tetrahedra: points[i] is set to y for the test and put back."""
    if cells.shape[1] == 3:
        for e in range(ptr[i], ptr[i + 1]):
            t = inc_t[e]
            if tri_exceeds_at(points, h, cells[t, 0], cells[t, 1], cells[t, 2], i, y0, y1, lim):
                return True
        return False
    x0, x1, x2 = points[i, 0], points[i, 1], points[i, 2]
    points[i, 0], points[i, 1], points[i, 2] = y0, y1, y2
    out = False
    for e in range(ptr[i], ptr[i + 1]):
        t = inc_t[e]
        if max_cos(points, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3]) > lim:
            out = True
            break
    points[i, 0], points[i, 1], points[i, 2] = x0, x1, x2
    return out


@njit(cache=True, fastmath=FAST)
def angle_guard(i, points, cells, ptr, inc_t, h, p0, p1, p2, floor_cos):
    """The move of vertex i to p, shortened if needed so that the smallest angle of its
    star (triangles: in the metric of f; tetrahedra: dihedral) stays at least
    min(floor, before), floor_cos being the floor's cosine (1: no guard).

    The move is a feasible point of a convex set (the star's kernel with the volume
    floor), so every point between x and p is feasible too; for odt1 the local error
    is convex along the segment and lower at p, so it is lower at every step tried.
    """
    x0 = points[i, 0]
    x1 = points[i, 1]
    x2 = points[i, 2] if points.shape[1] == 3 else 0.0
    if p0 == x0 and p1 == x1 and p2 == x2:
        return x0, x1, x2  # no move: nothing to guard
    limit = -2.0  # max(floor_cos, the star's before), computed only when needed
    for s in GUARD_STEPS:
        y0 = x0 + s * (p0 - x0)
        y1 = x1 + s * (p1 - x1)
        y2 = x2 + s * (p2 - x2)
        bad = star_exceeds(i, points, cells, ptr, inc_t, h, y0, y1, y2, floor_cos)
        if bad and limit < -1.0:
            limit = max(floor_cos, star_max_cos(i, points, cells, ptr, inc_t, h))
        if bad and limit > floor_cos:
            bad = star_exceeds(i, points, cells, ptr, inc_t, h, y0, y1, y2, limit)
        if not bad:
            return y0, y1, y2
    return x0, x1, x2


@njit(cache=True)
def _cell_quadratic_error(points, cells, t, hh):
    c = cells.shape[1]
    d = c - 1
    s = 0.0
    for a in range(c):
        for b in range(a + 1, c):
            va = cells[t, a]
            vb = cells[t, b]
            for p in range(d):
                ep = points[va, p] - points[vb, p]
                for q in range(d):
                    s += ep * hh[p, q] * (points[va, q] - points[vb, q])
    v0 = cells[t, 0]
    vol, g0, g1, g2 = star_cell(
        points, cells, t, 0, points[v0, 0], points[v0, 1], points[v0, 2] if d == 3 else 0.0
    )
    return vol * s / (2.0 * (d + 1) * (d + 2))


@njit(cache=True, parallel=True)
def quadratic_error(points, cells, h):
    """Sum over cells of Lemma 1: |tau| / (2(n+1)(n+2)) sum_{i<j} e_ij^T H e_ij, with one
    H (1, d, d) or one per cell (M, d, d)."""
    m = cells.shape[0]
    last = h.shape[0] - 1
    q = np.empty(m)
    for t in prange(m):
        q[t] = _cell_quadratic_error(points, cells, t, h[min(np.int64(t), last)])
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
def signed_volumes(points, cells):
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
            points, cells, t, 0, points[a, 0], points[a, 1], points[a, 2] if d == 3 else 0.0
        )
        out[t] = sign * side
    return out


@njit(cache=True)
def _opposite_local(cells, t, k, u):
    """Local index in cell u of its vertex off the facet k of cell t (u shares it)."""
    c = cells.shape[1]
    for q in range(c):
        w = cells[u, q]
        inside = False
        for j in range(c):
            if j != k and cells[t, j] == w:
                inside = True
        if not inside:
            return q
    return -1


@njit(cache=True)
def facet_neighbours(cells, n):
    """Neighbour across each local facet (M, d+1), -1 on the boundary.

    Returns (nbr, bad_t, bad_k): (bad_t, bad_k) is a facet shared by three or more
    cells (non-manifold), or (-1, -1).
    """
    m, c = cells.shape
    ptr, inc_t, inc_k = incidence(cells, n)
    nbr = np.full((m, c), -1, dtype=np.int64)
    for t in range(m):
        for k in range(c):
            if nbr[t, k] >= 0:
                continue
            v0 = cells[t, (k + 1) % c]
            found = 0
            other = -1
            for e in range(ptr[v0], ptr[v0 + 1]):
                s = inc_t[e]
                if s == t:
                    continue
                # does s hold every vertex of the facet?
                ok = True
                for j in range(c):
                    if j == k:
                        continue
                    w = cells[t, j]
                    hit = False
                    for q in range(c):
                        if cells[s, q] == w:
                            hit = True
                    if not hit:
                        ok = False
                        break
                if ok:
                    found += 1
                    other = s
            if found > 1:
                return nbr, t, k
            if found == 1:
                nbr[t, k] = other
                # the same facet seen from the other cell
                nbr[other, _opposite_local(cells, t, k, other)] = t
    return nbr, -1, -1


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
