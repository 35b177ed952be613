"""Tetrahedral reconnection: 2-3, 3-2 and 4-4 flips by the interpolation-error criterion, and
by the dihedral angle for the sliver stage.

The 3D counterpart of ``odtmesh.remesh.flips`` (docs/paper.md, flips): a flip replaces the
tetrahedra of a small convex region by another tetrahedralisation of the same region.

- 2-3: two tetrahedra (a, b, c, d) and (a, b, c, e) sharing the face abc, when the
  segment de pierces that face, become (a, b, e, d), (b, c, e, d), (c, a, e, d);
- 3-2: the three tetrahedra around an interior edge pq with ring c, d, e, when pq
  pierces the triangle cde, become (c, d, e, p) and (c, d, e, q);
- 4-4: where the segment de of a 2-3 passes through an edge pq of the face (p, q, d, e
  coplanar) and pq has four cells (ring r, d, f, e), they become the four around de.

With the error criterion a flip is made when it lowers the error of the region, as in
2D: Theorem 2's nodal form |T| / 4 sum f(x_k) where f is convex at every vertex of the
region (for f = |x|^2 this is the empty-sphere test: the Delaunay flips), else Lemma 1 in
the one Hessian, or with each tetrahedron in the mean of its vertices' Hessians. Each flip
strictly lowers a sum over the mesh, so the stack-based loop ends. A flip must also keep
the region's smallest dihedral angle at least min(floor, its smallest before): with the
floor at the input's smallest angle, no flip makes the mesh's minimum dihedral worse than
the input's. The sliver criterion flips when the region's smallest dihedral angle grows
and the error grows by no more than what is left of a budget. Given metric tensors
(``flip``'s ``shape``: the adapter's target metric), both measure a tetrahedron by its
mean ratio in them instead of its dihedral angle.

Flips never cross a constrained face (boundary, material interface). Cells live in slots
with an ``origin`` (the input cell whose data they carry); a 2-3 flip takes a new slot
with the origin of the pair (both have the same label, interfaces never flip), a 3-2
frees one; ``flip`` returns the compacted arrays.
"""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.angles import FAST, max_cos
from odtmesh.kernels.compiled import kernel, njit, prange
from odtmesh.kernels.shape import tet_mean_ratio
from odtmesh.kernels.simplex import det3, det3_sized, edge_sum, form3, lemma1, tet_volume
from odtmesh.kernels.topology import NONE, after4, grown_vector
from odtmesh.remesh.flips import FLIP_RTOL, push_edge
from odtmesh.remesh.slots import (
    fill_holes,
    holds,
    link,
    local_index,
    outer_faces,
    set_positive,
    slots,
    take_slot,
)

#: each new tetrahedron must keep at least this fraction of the region's volume
MIN_VOLUME = 1e-9
# The constants that the kernels pass on are numpy integers (``topology.NONE``): numba
# compiles a function once more for every plain literal it is called with.
#: cell counts 0 .. 4 as numpy integers
COUNT = tuple(np.int64(n) for n in range(5))
#: criteria of ``flip``
ERROR, DIHEDRAL = np.int64(0), np.int64(1)
#: the flips ``evaluate`` finds (NO_FLIP: none wanted)
NO_FLIP, FLIP23, FLIP32, FLIP44 = np.int64(0), np.int64(1), np.int64(2), np.int64(3)
#: how ``tet_error`` measures a tetrahedron (see there)
NODAL, ONE_HESSIAN, MEAN_HESSIAN, NODAL_CENTRED = (np.int64(0), np.int64(1), np.int64(2),
                                                   np.int64(3))  # fmt: skip
#: relative growth of the region's smallest dihedral angle's cosine margin a sliver flip
#: must achieve
ANGLE_RTOL = 1e-9


#: ``shape`` of ``flip`` when none is given: the Euclidean dihedral angle
_NO_SHAPE = np.zeros((0, 3, 3))


@njit(cache=True, fastmath=FAST)
def _bad(points, g, a, b, c, d):
    """How bad the tetrahedron's shape is, the measure of the guard and of the DIHEDRAL
    criterion: with no tensors g (0, 3, 3), the cosine of its smallest dihedral angle;
    else one minus its mean ratio in the metric g (``shape.tet_mean_ratio``). 1 when
    flat, smaller is better."""
    if g.shape[0] == 0:
        return max_cos(points, a, b, c, d)
    return 1.0 - tet_mean_ratio(points, g, (a, b, c, d))


@njit(cache=True, fastmath=FAST)
def tet_error(p, h, fv, mode, shift, a, b, c, d):
    """The triangulation-dependent part of one tetrahedron's error.

    NODAL: Theorem 2's nodal form |T| (f(a) + f(b) + f(c) + f(d) - 4 shift) / 4 (for
    convex f, the error up to the integral of f, which does not depend on the
    triangulation of a fixed region); ONE_HESSIAN: Lemma 1 (``simplex.lemma1``) in the
    one Hessian h[0]; MEAN_HESSIAN: Lemma 1 in the mean of the vertices' h;
    NODAL_CENTRED: the nodal form for f = (x - x_o)^T H (x - x_o) / 2 with o = ``shift``,
    H = h[0]: it differs from ONE_HESSIAN by |T| times an affine function's mean minus
    its integral, so over a fixed region the two give the same differences, and it costs
    four quadratic forms instead of six, with no cancellation (values ~ h^2).
    """
    v = abs(tet_volume(p, a, b, c, d))
    if mode == NODAL:
        return v * (fv[a] + fv[b] + fv[c] + fv[d] - 4.0 * shift) / 4.0
    if mode == NODAL_CENTRED:
        o = np.int64(shift)
        return v * (_fc(p, h, o, a) + _fc(p, h, o, b) + _fc(p, h, o, c) + _fc(p, h, o, d)) / 4.0
    hi = np.int64(0) if mode == ONE_HESSIAN else NONE
    return lemma1(v, edge_sum(p, h, hi, (a, b, c, d)), np.int64(3))


@njit(cache=True, fastmath=FAST)
def _nodal(p, h, fv, mode, o, v):
    """The nodal value of the region's f at vertex v: fv[v] - fv[o] (mode 0) or f centred
    at vertex o (mode 3); constants and affine parts cancel over a fixed region."""
    if mode == NODAL:
        return fv[v] - fv[o]
    return _fc(p, h, o, v)


@njit(cache=True, fastmath=FAST)
def _fc(p, h, o, v):
    """f(x_v) for f = (x - x_o)^T H (x - x_o) / 2, H = h[0]."""
    e0 = p[v, 0] - p[o, 0]
    e1 = p[v, 1] - p[o, 1]
    e2 = p[v, 2] - p[o, 2]
    return 0.5 * form3(h[0, 0, 0], h[0, 0, 1], h[0, 0, 2], h[0, 1, 1], h[0, 1, 2], h[0, 2, 2],
                       e0, e1, e2)  # fmt: skip


@njit(cache=True, fastmath=FAST)
def _mode(fv, convex, h, vs):
    if fv.shape[0] > 0:
        ok = True
        for v in vs:
            if not convex[v]:
                ok = False
        if ok:
            return NODAL
    return NODAL_CENTRED if h.shape[0] == 1 else MEAN_HESSIAN


@njit(cache=True, fastmath=FAST)
def evaluate(points, cells, nbr, cons, h, fv, convex, g, crit, floor_cos, t, k):
    """The flip face k of cell t admits: (kind, gain, error change, u, w, a, b, c, d, e).

    kind NO_FLIP: none wanted; FLIP23: 2-3 on the face abc between t = (a, b, c, d) and u
    (apex e); FLIP32: 3-2 removing the edge ab, whose three cells are t, u and w (ring c,
    d, e); FLIP44 (see ``_evaluate44``). The gain is the error decrease (crit ERROR) or
    the decrease of the region's largest max_cos, i.e. the growth of its smallest
    dihedral angle (crit DIHEDRAL).
    """
    none = (NO_FLIP, 0.0, 0.0, NONE, NONE, NONE, NONE, NONE, NONE, NONE, NONE, NONE)
    u = nbr[t, k]
    if u < 0 or cons[t, k]:
        return none
    d = cells[t, k]
    a = cells[t, after4(k, 1)]
    b = cells[t, after4(k, 2)]
    c = cells[t, after4(k, 3)]
    if tet_volume(points, a, b, c, d) < 0.0:
        a, b = b, a
    e = NONE
    for q in range(4):
        if not (cells[u, q] == a or cells[u, q] == b or cells[u, q] == c):
            e = cells[u, q]
    vt = tet_volume(points, a, b, c, d)
    vu = -tet_volume(points, a, b, c, e)
    thr = MIN_VOLUME * (vt + vu)
    n1 = tet_volume(points, a, b, e, d)
    n2 = tet_volume(points, b, c, e, d)
    n3 = tet_volume(points, c, a, e, d)
    if n1 > thr and n2 > thr and n3 > thr:
        m = _mode(fv, convex, h, (a, b, c, d, e))
        if m == 0 or m == 3:
            # nodal forms: the values once, the volumes already known
            fa = _nodal(points, h, fv, m, a, a)
            fb = _nodal(points, h, fv, m, a, b)
            fc = _nodal(points, h, fv, m, a, c)
            fd = _nodal(points, h, fv, m, a, d)
            fe = _nodal(points, h, fv, m, a, e)
            old = 0.25 * (vt * (fa + fb + fc + fd) + vu * (fa + fb + fc + fe))
            new = 0.25 * (
                n1 * (fa + fb + fe + fd) + n2 * (fb + fc + fe + fd) + n3 * (fc + fa + fe + fd)
            )
        else:
            old = tet_error(points, h, fv, m, 0.0, a, b, c, d) + tet_error(
                points, h, fv, m, 0.0, a, c, b, e
            )
            new = (
                tet_error(points, h, fv, m, 0.0, a, b, e, d)
                + tet_error(points, h, fv, m, 0.0, b, c, e, d)
                + tet_error(points, h, fv, m, 0.0, c, a, e, d)
            )
        if crit == ERROR and not old - new > FLIP_RTOL * abs(old):
            return none
        nc = max(
            max(_bad(points, g, a, b, e, d), _bad(points, g, b, c, e, d)),
            _bad(points, g, c, a, e, d),
        )
        if crit == ERROR and nc <= floor_cos:
            oc = 1.0  # allowed whatever the angles before
        else:
            oc = max(_bad(points, g, a, b, c, d), _bad(points, g, a, c, b, e))
        return _decide(crit, old, new, oc, nc, floor_cos, FLIP23, u, NONE, a, b, c, d, e, NONE,
                       NONE)  # fmt: skip
    # one new cell not positive: the segment de passes beside an edge of abc; with that
    # edge of degree three, the 3-2 flip removes it
    bad = (1 if n1 <= thr else 0) + (1 if n2 <= thr else 0) + (1 if n3 <= thr else 0)
    if bad != 1:
        return none
    if n1 <= thr:
        p, q, r = a, b, c
    elif n2 <= thr:
        p, q, r = b, c, a
    else:
        p, q, r = c, a, b
    kt = local_index(cells, t, r)
    w = nbr[t, kt]
    if w < 0 or cons[t, kt]:
        return none
    if not holds(cells, w, e):
        nd = tet_volume(points, p, q, e, d)
        if abs(nd) <= thr:  # p, q, d, e coplanar: the edge pq may have degree four
            return _evaluate44(
                points, cells, nbr, cons, h, fv, convex, g, crit, floor_cos, t, u, w, p, q, r,
                d, e, vt, vu,
            )  # fmt: skip
        return none
    ku = local_index(cells, u, r)
    if nbr[u, ku] != w or cons[u, ku]:
        return none
    v1 = tet_volume(points, r, d, e, p)
    v2 = tet_volume(points, r, d, e, q)
    vw = abs(tet_volume(points, p, q, d, e))
    thr = MIN_VOLUME * (vt + vu + vw)
    if v1 > thr and v2 < -thr:
        n_p = (r, d, e, p)
        n_q = (r, e, d, q)
    elif v1 < -thr and v2 > thr:
        n_p = (r, e, d, p)
        n_q = (r, d, e, q)
    else:
        return none
    m = _mode(fv, convex, h, (p, q, r, d, e))
    if m == 0 or m == 3:
        fp = _nodal(points, h, fv, m, p, p)
        fq = _nodal(points, h, fv, m, p, q)
        fr = _nodal(points, h, fv, m, p, r)
        fd = _nodal(points, h, fv, m, p, d)
        fe = _nodal(points, h, fv, m, p, e)
        fabc = fp + fq + fr
        old = 0.25 * (vt * (fabc + fd) + vu * (fabc + fe) + vw * (fp + fq + fd + fe))
        new = 0.25 * (abs(v1) * (fr + fd + fe + fp) + abs(v2) * (fr + fd + fe + fq))
    else:
        old = (
            tet_error(points, h, fv, m, 0.0, a, b, c, d)
            + tet_error(points, h, fv, m, 0.0, a, c, b, e)
            + tet_error(points, h, fv, m, 0.0, p, q, d, e)
        )
        new = tet_error(points, h, fv, m, 0.0, n_p[0], n_p[1], n_p[2], n_p[3]) + tet_error(
            points, h, fv, m, 0.0, n_q[0], n_q[1], n_q[2], n_q[3]
        )
    if crit == ERROR and not old - new > FLIP_RTOL * abs(old):
        return none
    nc = max(
        _bad(points, g, n_p[0], n_p[1], n_p[2], n_p[3]),
        _bad(points, g, n_q[0], n_q[1], n_q[2], n_q[3]),
    )
    if crit == ERROR and nc <= floor_cos:
        oc = 1.0  # allowed whatever the angles before
    else:
        oc = max(
            max(_bad(points, g, a, b, c, d), _bad(points, g, a, c, b, e)),
            _bad(points, g, p, q, d, e),
        )
    return _decide(crit, old, new, oc, nc, floor_cos, FLIP32, u, w, p, q, r, d, e, NONE, NONE)


@njit(cache=True, fastmath=FAST)
def _evaluate44(points, cells, nbr, cons, h, fv, convex, g, crit, floor_cos, t, u, w1, p, q, r, d,
                e, vt, vu):  # fmt: skip
    """The 4-4 flip: the four cells t, u, w1, w2 around the edge pq (ring r, d, f, e), with
    p, q, d, e coplanar, become the four around de: (d, e, p, r), (d, e, r, q), (d, e, q, f),
    (d, e, f, p). This is the flip a 2-3 needs when de passes through the edge pq."""
    none = (NO_FLIP, 0.0, 0.0, NONE, NONE, NONE, NONE, NONE, NONE, NONE, NONE, NONE)
    ku = local_index(cells, u, r)
    w2 = nbr[u, ku]
    if w2 < 0 or cons[u, ku] or w2 == w1:
        return none
    f = NONE
    for j in range(4):
        v = cells[w1, j]
        if v != p and v != q and v != d:
            f = v
    if f < 0 or not holds(cells, w2, f):
        return none
    kd = local_index(cells, w1, d)
    if nbr[w1, kd] != w2 or cons[w1, kd]:
        return none
    v1 = abs(tet_volume(points, p, q, d, f))
    v2 = abs(tet_volume(points, p, q, e, f))
    total = vt + vu + v1 + v2
    thr = MIN_VOLUME * total
    n1 = tet_volume(points, d, e, p, r)
    n2 = tet_volume(points, d, e, r, q)
    n3 = tet_volume(points, d, e, q, f)
    n4 = tet_volume(points, d, e, f, p)
    # the four new cells must have one orientation and fill the same region
    if n1 < 0.0:
        n1, n2, n3, n4 = -n1, -n2, -n3, -n4
    if not (n1 > thr and n2 > thr and n3 > thr and n4 > thr):
        return none
    if abs(n1 + n2 + n3 + n4 - total) > 1e-9 * total:
        return none
    m = _mode(fv, convex, h, (p, q, r, d, e))
    if m == 0 and not convex[f]:
        m = 1 if h.shape[0] == 1 else 2
    if m == 0 or m == 3:
        fp = _nodal(points, h, fv, m, p, p)
        fq = _nodal(points, h, fv, m, p, q)
        fr = _nodal(points, h, fv, m, p, r)
        fd = _nodal(points, h, fv, m, p, d)
        fe = _nodal(points, h, fv, m, p, e)
        ff = _nodal(points, h, fv, m, p, f)
        old = 0.25 * (
            vt * (fp + fq + fr + fd) + vu * (fp + fq + fr + fe) + v1 * (fp + fq + fd + ff)
            + v2 * (fp + fq + fe + ff)
        )  # fmt: skip
        new = 0.25 * (
            n1 * (fd + fe + fp + fr) + n2 * (fd + fe + fr + fq) + n3 * (fd + fe + fq + ff)
            + n4 * (fd + fe + ff + fp)
        )  # fmt: skip
    else:
        old = (
            tet_error(points, h, fv, m, 0.0, p, q, r, d)
            + tet_error(points, h, fv, m, 0.0, p, q, r, e)
            + tet_error(points, h, fv, m, 0.0, p, q, d, f)
            + tet_error(points, h, fv, m, 0.0, p, q, e, f)
        )
        new = (
            tet_error(points, h, fv, m, 0.0, d, e, p, r)
            + tet_error(points, h, fv, m, 0.0, d, e, r, q)
            + tet_error(points, h, fv, m, 0.0, d, e, q, f)
            + tet_error(points, h, fv, m, 0.0, d, e, f, p)
        )
    if crit == ERROR and not old - new > FLIP_RTOL * abs(old):
        return none
    nc = max(
        max(_bad(points, g, d, e, p, r), _bad(points, g, d, e, r, q)),
        max(_bad(points, g, d, e, q, f), _bad(points, g, d, e, f, p)),
    )
    if crit == ERROR and nc <= floor_cos:
        oc = 1.0
    else:
        oc = max(
            max(_bad(points, g, p, q, r, d), _bad(points, g, p, q, r, e)),
            max(_bad(points, g, p, q, d, f), _bad(points, g, p, q, e, f)),
        )
    return _decide(crit, old, new, oc, nc, floor_cos, FLIP44, u, w1, p, q, r, d, e, w2, f)


@njit(cache=True, fastmath=FAST)
def _decide(crit, old, new, oc, nc, floor_cos, kind, u, w, a, b, c, d, e, w2, f):
    """(kind, gain, error increase, u, w, a, b, c, d, e, w2, f) if the flip is wanted,
    else kind NO_FLIP."""
    if crit == ERROR:
        ok = old - new > FLIP_RTOL * abs(old) and nc <= max(floor_cos, oc)
        gain = old - new
    else:
        ok = oc - nc > ANGLE_RTOL * (1.0 - oc + 1e-300)
        gain = oc - nc
    if not ok:
        return (NO_FLIP, 0.0, 0.0, NONE, NONE, NONE, NONE, NONE, NONE, NONE, NONE, NONE)
    return (kind, gain, new - old, u, w, a, b, c, d, e, w2, f)


#: ``_clearly_kept``'s margin, relative to a bound of its determinants' rounding (about
#: 1e-15 of the same bound): far above the rounding, and wider than in 2D for the 4-4
#: flip, whose four vertices need be coplanar only to within MIN_VOLUME
KEEP_MARGIN = 1e-6


@njit(cache=True, fastmath=FAST)
def _quick(h, fv, crit):
    """Whether ``_clearly_kept`` may settle faces: the error criterion with one positive
    definite Hessian and no nodal values (``_mode`` is then NODAL_CENTRED everywhere)."""
    if crit != ERROR or fv.shape[0] > 0 or h.shape[0] != 1:
        return False
    m2 = h[0, 0, 0] * h[0, 1, 1] - h[0, 0, 1] * h[0, 1, 0]
    m3 = det3(h[0, 0, 0], h[0, 0, 1], h[0, 0, 2], h[0, 1, 0], h[0, 1, 1], h[0, 1, 2],
              h[0, 2, 0], h[0, 2, 1], h[0, 2, 2])  # fmt: skip
    return h[0, 0, 0] > 0.0 and m2 > 0.0 and m3 > 0.0


@njit(cache=True, inline="always")
def _lifted(points, h, v, x0, x1, x2):
    """y = x_v - x0 and q(y) = y^T H y, H = h[0]."""
    y0 = points[v, 0] - x0
    y1 = points[v, 1] - x1
    y2 = points[v, 2] - x2
    q = form3(h[0, 0, 0], h[0, 0, 1], h[0, 0, 2], h[0, 1, 1], h[0, 1, 2], h[0, 2, 2], y0, y1, y2)
    return y0, y1, y2, q


@njit(cache=True, inline="always")
def _clearly_kept(points, cells, nbr, h, t, k):
    """Whether face k of cell t is kept by the error test with a wide margin, for one
    positive definite Hessian H (``_quick``), e being the neighbour's vertex across it.

    Each flip ``evaluate`` may find there (2-3, 3-2, 4-4) retriangulates a region whose
    vertices are those of t and e (and, for 4-4, one more, with four of them coplanar).
    By Theorem 2 the error of a triangulation of a fixed region is, up to a constant,
    the volume under its lifted points (x, f(x)), f = x^T H x / 2, and no flip of the
    region lowers it exactly when the cells on both sides of the face are on the lower
    hull: when f(e) is above the affine interpolant L of f on t's vertices, at e. With
    y = x - x_e and q(y) = y^T H y, the rows (y_i, q(y_i)) of t's vertices have the
    determinant D = 2 (L(x_e) - f(x_e)) W, W = det[y_i, 1] (six times t's signed volume,
    up to sign; D W does not depend on the order of the rows). The face is kept when
    D W < 0, and clearly kept when D and W are farther from zero than KEEP_MARGIN times
    the sums of their terms' sizes: the decrease ``evaluate`` computes (the nodal values
    in H, none negative) is then negative, rounding included.
    """
    u = nbr[t, k]
    if u < 0:
        return False
    j = 0
    while nbr[u, j] != t:
        j += 1
    e = cells[u, j]
    x0, x1, x2 = points[e, 0], points[e, 1], points[e, 2]
    a0, a1, a2, qa = _lifted(points, h, cells[t, 0], x0, x1, x2)
    b0, b1, b2, qb = _lifted(points, h, cells[t, 1], x0, x1, x2)
    c0, c1, c2, qc = _lifted(points, h, cells[t, 2], x0, x1, x2)
    d0, d1, d2, qd = _lifted(points, h, cells[t, 3], x0, x1, x2)
    # the expansion along the last column: minor i leaves out row i
    ma, sa = det3_sized(b0, b1, b2, c0, c1, c2, d0, d1, d2)
    mb, sb = det3_sized(a0, a1, a2, c0, c1, c2, d0, d1, d2)
    mc, sc = det3_sized(a0, a1, a2, b0, b1, b2, d0, d1, d2)
    md, sd = det3_sized(a0, a1, a2, b0, b1, b2, c0, c1, c2)
    dsum = -qa * ma + qb * mb - qc * mc + qd * md
    dsize = qa * sa + qb * sb + qc * sc + qd * sd
    wsum = -ma + mb - mc + md
    wsize = sa + sb + sc + sd
    if abs(wsum) <= KEEP_MARGIN * wsize:
        return False
    return (dsum < -KEEP_MARGIN * dsize) if wsum > 0.0 else (dsum > KEEP_MARGIN * dsize)


@kernel(size=1, fastmath=FAST)
def _candidates(points, cells, nbr, cons, h, fv, convex, g, crit, floor_cos, start):
    """Faces whose flip is wanted, flagged in parallel: every interior face once, or the
    faces of the cells ``start`` (row j of the flags for cell start[j]). For the error
    criterion in one positive definite Hessian most faces are settled by the cheaper
    ``_clearly_kept`` first."""
    m = cells.shape[0] if start.shape[0] == 0 else start.shape[0]
    flag = np.zeros((m, 4), dtype=np.bool_)
    quick = _quick(h, fv, crit)
    for j in prange(m):
        t = np.int64(j)
        if start.shape[0] > 0:
            t = np.int64(start[j])
        for k in range(4):
            u = nbr[t, k]
            if u >= 0 and (u > t or start.shape[0] > 0) and not cons[t, k]:
                if quick and _clearly_kept(points, cells, nbr, h, t, k):
                    continue
                r = evaluate(points, cells, nbr, cons, h, fv, convex, g, crit, floor_cos, t, k)
                flag[j, k] = r[0] > 0
    return flag


def flip(points, mesh, m, f, crit, floor_cos, budget, start, max_flips, shape=None):
    """Flip until no face admits a wanted flip (see ``evaluate``), at most ``max_flips``.

    ``mesh`` = (cells, nbr, cons, origin), the cell arrays with spare rows after the m
    cells; ``f`` = (h, fv, convex), the Hessians, nodal values and convexity of f
    (``metrics.FlipData``).

    crit ERROR: flips that lower the error and keep the region's smallest dihedral angle
    at least min(floor, before), with floor_cos the floor's cosine. crit DIHEDRAL: flips
    that raise the region's smallest dihedral angle, starting from the faces of the cells
    ``start`` (the first ones are tried first), while the sum of their error increases
    stays within ``budget``. With ``shape`` (N, 3, 3) or (1, 3, 3) tensors, both measure
    a tetrahedron by its mean ratio in them instead of its dihedral angle (``_bad``:
    floor_cos is then one minus the floor's mean ratio).

    The arrays are worked on in place: rows 0 .. m-1 are the cells, the rows after them
    spare capacity (grown, and then returned anew, when a 2-3 flip needs more). Returns
    ((cells, nbr, cons, origin), new m, flips, new edges (F, 2), error change): rows 0 ..
    new m - 1 are the cells afterwards, the slots freed by 3-2 flips filled with the
    last cells.
    """
    cells, nbr, cons, origin = mesh
    h, fv, convex = f
    g = _NO_SHAPE if shape is None else np.ascontiguousarray(shape, dtype=np.float64)
    flag = _candidates(points, cells[:m], nbr[:m], cons[:m], h, fv, convex, g, crit, floor_cos,
                       start)  # fmt: skip
    return _flip(points, mesh, m, f, g, crit, floor_cos, budget, start, max_flips, flag)


@njit(cache=True)
def _flip(points, mesh, m, f, g, crit, floor_cos, budget, start, max_flips, flag):
    """``flip`` from the candidate flags ``flag`` of ``_candidates``."""
    cells, nbr, cons, origin = mesh
    h, fv, convex = f
    alive, free = slots(cells.shape[0], m)
    used = m
    nfree = 0
    top = 0
    nf = flag.shape[0]
    for j in range(nf):
        for k in range(4):
            if flag[j, k]:
                top += 1
    st_t = np.empty(2 * top + 64, dtype=np.int64)
    st_k = np.empty(2 * top + 64, dtype=np.int64)
    top = 0
    for j in range(nf - 1, -1, -1):  # a stack: the first cells are popped first
        t = j if start.shape[0] == 0 else start[j]
        for k in range(4):
            if flag[j, k]:
                st_t[top] = t
                st_k[top] = k
                top += 1
    made = np.empty((16, 2), dtype=np.int64)
    ov = np.empty((8, 3), dtype=np.int64)
    on = np.empty(8, dtype=np.int64)
    oc = np.empty(8, dtype=np.bool_)
    old = np.empty(4, dtype=np.int64)
    new = np.empty(4, dtype=np.int64)
    nflips = 0
    nmade = np.int64(0)
    derr_total = 0.0
    quick = _quick(h, fv, crit)
    while top > 0 and nflips < max_flips:
        top -= 1
        t = st_t[top]
        k = st_k[top]
        if not alive[t] or (quick and _clearly_kept(points, cells, nbr, h, t, k)):
            continue
        kind, gain, derr, u, w, a, b, c, d, e, w2, f4 = evaluate(
            points, cells, nbr, cons, h, fv, convex, g, crit, floor_cos, t, k
        )
        if kind == NO_FLIP:
            continue
        if crit == DIHEDRAL:
            if derr > 0.0 and derr_total + derr > budget:
                continue
            derr_total += max(derr, 0.0)
        else:
            derr_total += derr
        if kind == FLIP23:
            old[0], old[1] = t, u
            no = outer_faces(cells, nbr, cons, old, COUNT[2], ov, on, oc)
            s, nfree, used, cells, nbr, cons, origin, alive, free = take_slot(
                cells, nbr, cons, origin, alive, free, nfree, used
            )
            cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3] = a, b, e, d
            cells[u, 0], cells[u, 1], cells[u, 2], cells[u, 3] = b, c, e, d
            cells[s, 0], cells[s, 1], cells[s, 2], cells[s, 3] = c, a, e, d
            origin[s] = origin[t]
            alive[s] = True
            new[0], new[1], new[2] = t, u, s
            link(cells, nbr, cons, new, COUNT[3], ov, on, oc, no, old, COUNT[2])
            nn = 3
            made, nmade = push_edge(made, nmade, d, e)
        elif kind == FLIP32:
            # a, b: the removed edge; c, d, e: the ring
            old[0], old[1], old[2] = t, u, w
            no = outer_faces(cells, nbr, cons, old, COUNT[3], ov, on, oc)
            if tet_volume(points, c, d, e, a) > 0.0:
                cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3] = c, d, e, a
                cells[u, 0], cells[u, 1], cells[u, 2], cells[u, 3] = c, e, d, b
            else:
                cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3] = c, e, d, a
                cells[u, 0], cells[u, 1], cells[u, 2], cells[u, 3] = c, d, e, b
            alive[w] = False
            free[nfree] = w
            nfree += 1
            new[0], new[1] = t, u
            link(cells, nbr, cons, new, COUNT[2], ov, on, oc, no, old, COUNT[3])
            nn = 2
        else:
            # 4-4: the edge ab (ring c, d, f, e) becomes de
            old[0], old[1], old[2], old[3] = t, u, w, w2
            no = outer_faces(cells, nbr, cons, old, COUNT[4], ov, on, oc)
            set_positive(points, cells, t, d, e, a, c)
            set_positive(points, cells, u, d, e, c, b)
            set_positive(points, cells, w, d, e, b, f4)
            set_positive(points, cells, w2, d, e, f4, a)
            new[0], new[1], new[2], new[3] = t, u, w, w2
            link(cells, nbr, cons, new, COUNT[4], ov, on, oc, no, old, COUNT[4])
            nn = 4
            made, nmade = push_edge(made, nmade, d, e)
        nflips += 1
        if top + 4 * nn > st_t.shape[0]:
            st_t = grown_vector(st_t, 2 * st_t.shape[0] + 4 * nn, NONE)
            st_k = grown_vector(st_k, 2 * st_k.shape[0] + 4 * nn, NONE)
        # the region's outer faces may have become flippable (its inner faces cannot:
        # flipping them would undo this flip or make an existing edge again)
        for i in range(nn):
            for j in range(4):
                n = nbr[new[i], j]
                inner = False
                for i2 in range(nn):
                    if n == new[i2]:
                        inner = True
                if not inner:
                    st_t[top] = new[i]
                    st_k[top] = j
                    top += 1
    m_new = fill_holes(cells, nbr, cons, origin, alive, free, nfree, used)
    return (cells, nbr, cons, origin), m_new, nflips, made[:nmade], derr_total
