"""Compiled feasibility of a vertex move: the volume floor with the projection (18), the
move within a boundary plane or line, and the angle guard.

Conventions as in ``odtmesh/__init__.py``; ``d`` is the dimension (2 or 3). The star of
vertex i is the CSR incidence of ``odtmesh.kernels.topology.incidence``.
"""

from __future__ import annotations

import math

import numpy as np

from odtmesh.kernels.angles import (
    FAST,
    GUARD_TOL,
    max_cos,
    tet_clear_of,
    tri_exceeds_at,
    tri_max_cos,
)
from odtmesh.kernels.compiled import kernel, njit, prange
from odtmesh.kernels.simplex import star_cell

#: how a boundary vertex may move in 3D (``on_surface``): not at all, freely (an interior
#: vertex), within its plane, along its line
FIXED, INTERIOR, PLANE, LINE = -1, 0, 1, 2


@njit(cache=True, fastmath=FAST)
def hidx(h, i):
    return 0 if h.shape[0] == 1 else i


@njit(cache=True, fastmath=FAST, inline="always")
def feasible(i, points, cells, ptr, inc_t, inc_k, t0, t1, t2, hinv, frac, slides, total, gh,
             floor_cos):  # fmt: skip
    """The new position of vertex i: its target t, or the best feasible point towards it,
    and whether the angle guard is already settled (below).

    Feasible: no cell of the star falls below ``frac`` of the star's mean cell volume (so
    none is inverted or flattened). An infeasible target is replaced by an approximation
    of the projection (18) onto the feasible set in the metric ``hinv``^-1: first the
    point where the segment x -> t leaves the set, then up to ``slides`` steps along the
    blocking cell's constraint towards the projection of t onto it, each again stopped
    at the set's border (``_slide``). For odt1 the local error is E(y) = const +
    c ||y - t||_H^2 (c > 0) with the connectivity fixed, so every step lowers it and the
    error never rises. A non-finite target does not move the vertex. ``total``: the
    star's volume if the caller knows it (else -1).

    Inlined into each sweep (the walk along the segment is most of a move's cost after
    the target); the slides, needed only where the target is infeasible, are a call.

    Triangles with the guard on (``floor_cos`` < 1, metric ``gh``): the walk also takes
    the guard's first test (``angle_guard``'s whole step, ``star_exceeds`` at y = x +
    1 (t - x) against the floor) in the same loop over the star, on the chance that t is
    feasible, as it mostly is. When it is and the test holds, y is returned with
    ``settled`` True, which is what ``angle_guard`` would return: the same test on the
    same cells; otherwise ``settled`` is False and the caller runs the guard.
    """
    x0 = points[i, 0]
    x1 = points[i, 1]
    x2 = points[i, 2] if points.shape[1] == 3 else 0.0
    d0 = t0 - x0
    d1 = t1 - x1
    d2 = t2 - x2
    if not (math.isfinite(d0) and math.isfinite(d1) and math.isfinite(d2)):
        return x0, x1, x2, False
    # the guard's first point if the whole step is feasible (angle_guard's y at s = 1)
    clear = floor_cos < 1.0 and cells.shape[1] == 3  # until a cell clips or fails
    y0 = x0 + 1.0 * ((x0 + d0) - x0)
    y1 = x1 + 1.0 * ((x1 + d1) - x1)
    if total < 0.0:
        total = 0.0
        for e in range(ptr[i], ptr[i + 1]):
            vol, g0, g1, g2 = star_cell(points, cells, inc_t[e], inc_k[e], x0, x1, x2)
            total += vol
    floor = frac * total / max(ptr[i + 1] - ptr[i], 1)
    s = 1.0
    act = -1
    for e in range(ptr[i], ptr[i + 1]):
        t = inc_t[e]
        vol, g0, g1, g2 = star_cell(points, cells, t, inc_k[e], x0, x1, x2)
        rate = g0 * d0 + g1 * d1 + g2 * d2
        if rate < 0.0:
            lim = max((vol - floor) / -rate, 0.0)
            if lim < s:
                s = lim
                act = e
                clear = False
        if clear and tri_exceeds_at(points, gh, cells[t, 0], cells[t, 1], cells[t, 2], i, y0,
                                    y1, floor_cos):  # fmt: skip
            clear = False
    if clear:
        return y0, y1, 0.0, True
    p0 = x0 + s * d0
    p1 = x1 + s * d1
    p2 = x2 + s * d2
    if act < 0 or slides <= 0:
        return p0, p1, p2, False
    p0, p1, p2 = _slide(i, points, cells, ptr, inc_t, inc_k, t0, t1, t2, hinv, floor, slides,
                        act, p0, p1, p2)  # fmt: skip
    return p0, p1, p2, False


@njit(cache=True, fastmath=FAST)
def _slide(i, points, cells, ptr, inc_t, inc_k, t0, t1, t2, hinv, floor, slides, act, p0, p1,
           p2):  # fmt: skip
    """``feasible``'s steps along the blocking cell ``act``'s constraint, from the point p
    where the segment x -> t left the feasible set; p itself where a slide would be
    unsafe."""
    x0 = points[i, 0]
    x1 = points[i, 1]
    x2 = points[i, 2] if points.shape[1] == 3 else 0.0
    q0, q1, q2 = p0, p1, p2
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
    if p0 != q0 or p1 != q1 or p2 != q2:
        # a far target (a nearly flat star) makes the slide directions differences of
        # large numbers: keep the slides only where every cell really stayed above the
        # floor, else the point where the segment x -> t left the set
        for e in range(ptr[i], ptr[i + 1]):
            vol, g0, g1, g2 = star_cell(points, cells, inc_t[e], inc_k[e], x0, x1, x2)
            vpos = vol + g0 * (p0 - x0) + g1 * (p1 - x1) + g2 * (p2 - x2)
            if vpos < 0.5 * min(floor, vol):
                return q0, q1, q2
    return p0, p1, p2


@njit(cache=True, fastmath=FAST)
def on_surface(i, points, t0, t1, t2, ckind, cdir, minv, m):
    """The target t of boundary vertex i projected onto its plane (ckind PLANE, unit normal
    cdir[i]) or line (ckind LINE, unit direction cdir[i]), orthogonally in the metric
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
    if ckind == PLANE:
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


@kernel(size=1)
def cells_max_cos(points, cells, h):
    """``cell_max_cos`` of every cell (M,)."""
    out = np.empty(cells.shape[0])
    for t in prange(cells.shape[0]):
        out[t] = cell_max_cos(points, cells, t, h)
    return out


@njit(cache=True, fastmath=FAST)
def star_max_cos(i, points, cells, ptr, inc_t, h):
    """Cosine of the smallest angle (``cell_max_cos``) in the star of vertex i."""
    return star_max_cos_below(i, points, cells, ptr, inc_t, h, 2.0, 0)[0]


@njit(cache=True, fastmath=FAST)
def star_max_cos_below(i, points, cells, ptr, inc_t, h, stop, first):
    """``star_max_cos``, its cells measured from the star's ``first`` (0 .. size - 1) on,
    round, and the star position of the cell that gave it; once it reaches ``stop`` the
    rest of the star is not measured (the value is then only known to be >= stop)."""
    lo = ptr[i]
    n = ptr[i + 1] - lo
    worst = -1.0
    at = first
    p = first
    for _ in range(n):
        c = cell_max_cos(points, cells, inc_t[lo + p], h)
        if c > worst:
            at = p
        worst = max(worst, c)
        if worst >= stop:
            break
        p = p + 1 if p + 1 < n else 0
    return worst, at


@kernel(size=5)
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


@njit(cache=True, fastmath=FAST, inline="always")
def star_exceeds(i, points, cells, ptr, inc_t, h, y0, y1, y2, lim):
    """Whether, with vertex i at y, some cell of its star has ``cell_max_cos`` above
    ``lim``. Triangles: by ``angles.tri_exceeds_at`` (no roots, ``points`` only read);
    tetrahedra: cells that ``angles.tet_clear_of`` clears are skipped, the others
    measured by ``max_cos``, with points[i] set to y for the test and put back."""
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
        a, b, c, d = cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3]
        if lim >= 0.0 and tet_clear_of(points, a, b, c, d, lim):
            continue
        if max_cos(points, a, b, c, d) > lim:
            out = True
            break
    points[i, 0], points[i, 1], points[i, 2] = x0, x1, x2
    return out


@njit(cache=True, fastmath=FAST, inline="always")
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
