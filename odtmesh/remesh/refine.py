"""Compiled kernels of edge collapse (``WorkingMesh.collapse_edges``) and of the choice
of the edges a bisection pass splits (``bisection_votes``).

A pass takes candidate edges, shortest first, and removes vertex b of each into its
neighbour a when that keeps a valid mesh and the shape of what the mesh must keep:

- every cell of b's star that does not hold a becomes the cell with a for b; each must
  keep at least ``frac`` of the mean volume of b's star (none inverted or flattened) and
  no new edge may be longer than ``lmax`` in the target metric. With all these cells
  positive, they tile b's former star exactly (the winding number of the fan from a is
  that of the star's boundary), so the mesh stays conforming without a separate link
  condition;
- a vertex on constrained facets (boundary, material interface, line/face elements) goes
  only along one of them, and only where they are one straight line (2D: exactly two of
  them) or one plane (3D) between the same two materials: no boundary or interface moves
  and each material keeps its area or volume exactly;
- no new cell's shape in the target metric may be worse than min(``floor_shape``, the
  worst of b's star before): triangles by the sine of the smallest angle (as the
  smoothing's angle guard), tetrahedra by the mean ratio (``tet_mean_ratio``);
- a pinned vertex never goes;
- a vertex on a curved piece of the boundary or an interface goes only into one of the
  two curve neighbours ``curved`` (N, 2) lists for it (``odtmesh.remesh.curved``: where
  the new edge keeps within the geometric model's tolerance), else not at all.

Collapses in one pass touch disjoint stars: once b goes, every vertex of its former
star is locked for the rest of the pass, so each decision is made on cells no earlier
decision changed.
"""

from __future__ import annotations

import math

import numpy as np

from odtmesh.kernels.angles import tri_min_sin
from odtmesh.kernels.compiled import njit
from odtmesh.kernels.shape import metric_length, tet_mean_ratio
from odtmesh.kernels.simplex import volume_of


@njit(cache=True)
def _shape(points, mets, v):
    """The shape the collapses keep (see ``collapse_pass``): triangles the sine of the
    smallest angle in the metric, tetrahedra the mean ratio in it."""
    if len(v) == 3:
        return tri_min_sin(points, mets, v[0], v[1], v[2])
    return tet_mean_ratio(points, mets, v)


@njit(cache=True)
def _moved(cells, t, b, a, trial):
    """Cell t with b moved to a, into ``trial``; False if t holds a (it goes)."""
    for j in range(cells.shape[1]):
        trial[j] = cells[t, j]
        if trial[j] == a:
            return False
        if trial[j] == b:
            trial[j] = a
    return True


@njit(cache=True)
def on_flat_piece(b, a, points, cells, nbr, cons, labels, ptr, inc_t, flat):
    """Whether b may go along ba: b is on no constrained facet, or its constrained facets
    are one straight line (2D: two facets) or plane (3D) between one pair of materials
    and a is on one of them (a = -1: whether b could go along any of them)."""
    c = cells.shape[1]
    d = c - 1
    count = 0
    lo = hi = -2
    on_a = a < 0
    flat_ok = True
    size = 0.0
    # a reference direction (2D) or normal (3D) from the first facet
    r0 = r1 = r2 = 0.0
    have_ref = False
    for e in range(ptr[b], ptr[b + 1]):
        t = inc_t[e]
        for k in range(c):
            if not cons[t, k] or cells[t, k] == b:
                continue
            u = nbr[t, k]
            if u >= 0 and u < t:  # an interface facet: count it from one side
                continue
            count += 1
            la = labels[t]
            lb = -1 if u < 0 else labels[u]
            p, q = min(la, lb), max(la, lb)
            if lo == -2:
                lo, hi = p, q
            elif p != lo or q != hi:
                return False
            # the facet's other vertices
            others = np.empty(d - 1, dtype=np.int64)
            j = 0
            for i in range(c):
                if i != k and cells[t, i] != b:
                    others[j] = cells[t, i]
                    j += 1
            for i in range(d - 1):
                if others[i] == a:
                    on_a = True
            if d == 2:
                x0 = points[others[0], 0] - points[b, 0]
                x1 = points[others[0], 1] - points[b, 1]
                ln = np.sqrt(x0 * x0 + x1 * x1)
                size = max(size, ln)
                if not have_ref:
                    r0, r1, have_ref = x0 / ln, x1 / ln, True
                elif abs(r0 * x1 - r1 * x0) > flat * ln:
                    flat_ok = False
            else:
                u0 = points[others[0]] - points[b]
                u1 = points[others[1]] - points[b]
                n0 = u0[1] * u1[2] - u0[2] * u1[1]
                n1 = u0[2] * u1[0] - u0[0] * u1[2]
                n2 = u0[0] * u1[1] - u0[1] * u1[0]
                nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
                if not have_ref:
                    r0, r1, r2, have_ref = n0 / nn, n1 / nn, n2 / nn, True
                for w in (u0, u1):
                    ln = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
                    if abs(r0 * w[0] + r1 * w[1] + r2 * w[2]) > flat * ln:
                        flat_ok = False
    if count == 0:
        return True
    if d == 2 and count != 2:
        return False
    return flat_ok and on_a


@njit(cache=True)
def removable(points, cells, nbr, cons, labels, ptr, inc_t, pinned, flat, curved):
    """(N,) whether each vertex in use could ever be collapsed (not pinned, on no
    constrained facet or inside a flat piece of them, or with a ``curved`` target): the
    others are the vertices no adaptation removes."""
    n = len(points)
    out = np.zeros(n, dtype=np.bool_)
    for b in range(n):
        if ptr[b + 1] > ptr[b] and not pinned[b]:
            out[b] = on_flat_piece(b, -1, points, cells, nbr, cons, labels, ptr, inc_t, flat)
            if not out[b] and curved.shape[0]:
                out[b] = curved[b, 0] >= 0 or curved[b, 1] >= 0
    return out


@njit(cache=True)
def collapse_pass(points, cells, nbr, cons, labels, ptr, inc_t, pinned, mets, cand, lmax,
                  frac, flat, floor_shape, curved):  # fmt: skip
    """Collapse the candidates ``cand`` (K, 2) = (b, a), in order, where allowed (see the
    module docstring). Changes ``cells`` in place. Returns (dead (M,) cells that went,
    into (N,) the vertex each removed vertex went into, -1 for the others, rejected (K,)
    the candidates refused by b's star itself (the same star refuses them again),
    locked (N,) the vertices whose star changed)."""
    n = len(points)
    m, c = cells.shape
    locked = np.zeros(n, dtype=np.bool_)
    dead = np.zeros(m, dtype=np.bool_)
    into = np.full(n, -1, dtype=np.int64)
    trial = np.empty(c, dtype=np.int64)
    rejected = np.zeros(len(cand), dtype=np.bool_)
    for i in range(len(cand)):
        b, a = cand[i, 0], cand[i, 1]
        if locked[a] or locked[b] or into[a] >= 0 or into[b] >= 0:
            continue
        rejected[i] = True  # until it passes every test
        s0, s1 = ptr[b], ptr[b + 1]
        if a == b or pinned[b] or s1 == s0:
            continue
        total = 0.0
        shared = False
        for e in range(s0, s1):
            t = inc_t[e]
            total += volume_of(points, cells[t])
            for j in range(c):
                if cells[t, j] == a:
                    shared = True
        if not shared:
            continue
        if not on_flat_piece(b, a, points, cells, nbr, cons, labels, ptr, inc_t, flat):
            if not curved.shape[0] or (curved[b, 0] != a and curved[b, 1] != a):
                continue
        floor = frac * total / (s1 - s0)
        # the volumes and lengths first, the dearer shapes only if those pass
        ok = True
        for e in range(s0, s1):
            if not _moved(cells, inc_t[e], b, a, trial):
                continue
            if volume_of(points, trial) <= floor:
                ok = False
                break
            for j in range(c):
                q = trial[j]
                if q != a and metric_length(points, mets, a, q) > lmax:
                    ok = False
            if not ok:
                break
        if not ok:
            continue
        if floor_shape > 0.0:
            worst = floor_shape
            for e in range(s0, s1):
                worst = min(worst, _shape(points, mets, cells[inc_t[e]]))
            for e in range(s0, s1):
                if _moved(cells, inc_t[e], b, a, trial):
                    if _shape(points, mets, trial) < worst:
                        ok = False
                        break
            if not ok:
                continue
        for e in range(s0, s1):
            t = inc_t[e]
            holds_a = False
            for j in range(c):
                locked[cells[t, j]] = True
                if cells[t, j] == a:
                    holds_a = True
            if holds_a:
                dead[t] = True
            else:
                for j in range(c):
                    if cells[t, j] == b:
                        cells[t, j] = a
        into[b] = a
        rejected[i] = False
    return dead, into, rejected, locked


@njit(cache=True)
def bisection_votes(points, cells, ce, length, long, vol, flat_cell, outliers):
    """The edges one pass of conforming bisection may split (``adaptation._long_edges``):
    (E,) bool, the ``long`` edges (E,) that are the longest long edge of every cell
    holding them (``ce`` (M, P): each cell's edges; the first of equal lengths in a
    cell). Before the votes, in place: no edge of a nearly flat cell (``vol`` (M,) at most
    ``flat_cell`` times its longest edge to the power d) is long, and the longest edge
    of each ``outliers`` cell (M,) bool, or none given (empty)) is long and counts as
    infinitely long (``length`` set to inf), even beside a flat cell."""
    m, c = cells.shape
    d = c - 1
    p = ce.shape[1]
    for t in range(m):
        s = 0.0
        for i in range(c):
            for j in range(i + 1, c):
                q = 0.0
                for x in range(d):
                    q += (points[cells[t, i], x] - points[cells[t, j], x]) ** 2
                s = max(s, q)
        if vol[t] <= flat_cell * math.sqrt(s) ** d:
            for x in range(p):
                long[ce[t, x]] = False
    if outliers.shape[0]:
        top = np.full(m, -1, dtype=np.int64)
        for t in range(m):
            if outliers[t]:
                top[t] = ce[t, 0]
                for x in range(1, p):
                    if length[ce[t, x]] > length[top[t]]:
                        top[t] = ce[t, x]
        for t in range(m):
            if top[t] >= 0:
                length[top[t]] = np.inf
                long[top[t]] = True
    votes = np.zeros(length.shape[0], dtype=np.int64)
    holders = np.zeros(length.shape[0], dtype=np.int64)
    for t in range(m):
        best = -1.0
        pick = -1
        for x in range(p):
            e = ce[t, x]
            holders[e] += 1
            v = length[e] if long[e] else -1.0
            if v > best:
                best = v
                pick = e
        if best > 0.0:
            votes[pick] += 1
    return long & (votes == holders)
