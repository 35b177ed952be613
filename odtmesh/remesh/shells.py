"""Tetrahedral edge removal: the n cells around an interior edge replaced by 2(n - 2).

The n tetrahedra around an edge ab (its shell) have a ring of n vertices r_0 .. r_(n-1)
in order, cell i being (a, b, r_i, r_(i+1)). Removing the edge triangulates the ring
polygon and joins each of its n - 2 triangles to a and to b. Of the triangulations,
the n fans (every triangle holding one ring vertex r_k) are tried, as MMG's generic
edge swap does; the one whose worst tetrahedron is best replaces the shell if that is
better than the shell's worst. For n = 3 this is the 3-2 flip, for n = 4 one of the 4-4
flips (``odtmesh.remesh.flips3d``); n = 5, 6, 7 reach configurations no sequence of those
flips that improves at every step may reach.

A replacement is valid when a and b lie on opposite sides of every triangle, each new
tetrahedron keeps at least MIN_VOLUME of the shell's volume and the new volumes add up
to the shell's (then the new cells tile the same region). The quality is the mean
ratio in metric tensors (``shape.tet_mean_ratio``). Edges on a constrained face (the
boundary, a material interface) are never removed: the shell's faces through ab must
all be interior and unconstrained, so every new cell keeps the label of the shell.
"""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.compiled import njit
from odtmesh.kernels.shape import tet_mean_ratio
from odtmesh.kernels.simplex import tet_volume
from odtmesh.kernels.topology import NONE, grown, grown_vector
from odtmesh.remesh.flips import push_edge
from odtmesh.remesh.flips3d import MIN_VOLUME
from odtmesh.remesh.slots import (
    fill_holes,
    link,
    local_index,
    outer_faces,
    set_positive,
    slots,
    take_slot,
)

#: the largest shell removed (2(n - 2) new cells, n fans tried)
MAX_RING = 7
#: relative growth of the worst mean ratio a removal must achieve
REMOVAL_RTOL = 1e-9
#: the new volumes must add up to the shell's within this fraction of it
VOLUME_RTOL = 1e-9


@njit(cache=True)
def _shell(cells, nbr, cons, t, a, b, ring, shell):
    """The shell of the edge ab from cell t (which holds both): the number n of its cells
    (``shell[:n]``, cell i holding ring[i] and ring[i + 1], ring[n] = ring[0]), or 0 if a
    face through ab is constrained or on the boundary, or the shell has more than
    ``len(shell)`` cells."""
    c = NONE
    d = NONE
    for j in range(4):
        v = cells[t, j]
        if v != a and v != b:
            if c == NONE:
                c = v
            else:
                d = v
    ring[0] = c
    ring[1] = d
    shell[0] = t
    n = 1
    cur = t
    prev = c
    last = d
    while True:
        k = local_index(cells, cur, prev)  # across the face (a, b, last)
        nxt = nbr[cur, k]
        if nxt < 0 or cons[cur, k]:
            return 0
        if nxt == t:
            break
        if n == shell.shape[0]:
            return 0
        x = NONE
        for j in range(4):
            v = cells[nxt, j]
            if v != a and v != b and v != last:
                x = v
        shell[n] = nxt
        ring[n + 1] = x
        n += 1
        prev = last
        last = x
        cur = nxt
    return n


@njit(cache=True)
def _best_fan(points, mets, a, b, ring, n, vol, worst, quad):
    """The ring vertex whose fan replaces the shell best (see the module text), or -1 if
    none is valid and better than ``worst``."""
    best = worst
    best_k = NONE
    thr = MIN_VOLUME * vol
    for k in range(n):
        rk = ring[k]
        total = 0.0
        q_min = 2.0
        ok = True
        for i in range(n):
            if i == k or (i + 1) % n == k:
                continue
            ri = ring[i]
            rj = ring[(i + 1) % n]
            va = tet_volume(points, rk, ri, rj, a)
            vb = tet_volume(points, rk, ri, rj, b)
            if not (va * vb < 0.0 and abs(va) > thr and abs(vb) > thr):
                ok = False
                break
            total += abs(va) + abs(vb)
            for apex in (a, b):
                quad[0], quad[1], quad[2], quad[3] = rk, ri, rj, apex
                q_min = min(q_min, tet_mean_ratio(points, mets, quad))
            if q_min <= best:
                ok = False
                break
        if ok and abs(total - vol) <= VOLUME_RTOL * vol and q_min - best > REMOVAL_RTOL * best:
            best = q_min
            best_k = k
    return best_k


#: the local edges of a tetrahedron, in the order of ``itertools.combinations``
_PAIRS = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


@njit(cache=True)
def _edge_slot(cells, s, a, b):
    """The local edge index (0 .. 5, ``_PAIRS``) of the edge ab in cell s."""
    i = local_index(cells, s, a)
    j = local_index(cells, s, b)
    if i > j:
        i, j = j, i
    return (5 - (3 - i) * (4 - i) // 2) + j - i if i > 0 else j - 1


@njit(cache=True)
def _settled(cells, shell, n, a, b, stamp, failed):
    """Whether the shell ``shell[:n]`` of ab failed before and none of its cells changed
    since (then it fails again: the same cells, points and tensors)."""
    f = failed[shell[0], _edge_slot(cells, shell[0], a, b)]
    if f == 0:
        return False
    for i in range(n):
        if stamp[shell[i]] > f:
            return False
    return True


@njit(cache=True)
def _poor_rows(q, cells, m, below):
    """The candidates (t, a, b) of the cells of rows 0 .. m - 1 whose mean ratio ``q``
    is below ``below``, the worst first (stable), six edges each."""
    q = q[:m]
    bad = np.flatnonzero(q < below)
    bad = bad[np.argsort(q[bad], kind="mergesort")]
    cand = np.empty((6 * len(bad), 3), dtype=np.int64)
    for r in range(len(bad)):
        t = bad[r]
        for e in range(6):
            cand[6 * r + e, 0] = t
            cand[6 * r + e, 1] = cells[t, _PAIRS[e][0]]
            cand[6 * r + e, 2] = cells[t, _PAIRS[e][1]]
    return cand


@njit(cache=True)
def remove_edges(points, mesh, m, mets, cand, below, passes):
    """Remove the edges ``cand`` (K, 3) rows (t, a, b): the edge ab of cell t, in order,
    where a fan of its ring raises the shell's worst mean ratio in ``mets`` (N, 3, 3) or
    (1, 3, 3); a row whose cell has changed since (it no longer holds a and b) is
    skipped. Then, while a pass removed some, up to ``passes`` - 1 more passes over the
    edges of the cells whose mean ratio is below ``below``, the worst cell first. A shell
    that failed and whose cells have not changed since is not tried again (it would fail
    again). ``mesh`` = (cells, nbr, cons, origin) with spare rows after the m cells, as
    ``flips3d.flip`` takes them. Returns ((cells, nbr, cons, origin), new m, removals,
    new edges (F, 2))."""
    cells, nbr, cons, origin = mesh
    ring = np.empty(MAX_RING + 1, dtype=np.int64)
    shell = np.empty(MAX_RING, dtype=np.int64)
    quad = np.empty(4, dtype=np.int64)
    ov = np.empty((2 * MAX_RING, 3), dtype=np.int64)
    on = np.empty(2 * MAX_RING, dtype=np.int64)
    oc = np.empty(2 * MAX_RING, dtype=np.bool_)
    new = np.empty(2 * (MAX_RING - 2), dtype=np.int64)
    made = np.empty((16, 2), dtype=np.int64)
    nmade = np.int64(0)
    # stamp[s]: the step at which row s last changed; failed[s, e]: the step at which the
    # shell of cell s's local edge e last failed (0: never)
    stamp = np.zeros(cells.shape[0], dtype=np.int64)
    failed = np.zeros((cells.shape[0], 6), dtype=np.int64)
    # q[s]: the mean ratio of row s's cell, kept as rows change
    q = np.empty(cells.shape[0])
    for t in range(m):
        q[t] = tet_mean_ratio(points, mets, cells[t])
    step = np.int64(0)
    done = 0
    for p in range(passes):
        if p > 0:
            cand = _poor_rows(q, cells, m, below)
        alive, free = slots(cells.shape[0], m)
        used = m
        nfree = 0
        before = done
        for r in range(cand.shape[0]):
            step += 1
            t, a, b = cand[r, 0], cand[r, 1], cand[r, 2]
            if not alive[t] or local_index(cells, t, a) == NONE or local_index(cells, t, b) == NONE:
                continue
            n = _shell(cells, nbr, cons, t, a, b, ring, shell)
            if n < 3 or _settled(cells, shell, n, a, b, stamp, failed):
                continue
            vol = 0.0
            worst = 2.0
            for i in range(n):
                s = shell[i]
                vol += abs(tet_volume(points, cells[s, 0], cells[s, 1], cells[s, 2], cells[s, 3]))
                worst = min(worst, q[s])
            k = _best_fan(points, mets, a, b, ring, n, vol, worst, quad)
            if k == NONE:
                for i in range(n):
                    failed[shell[i], _edge_slot(cells, shell[i], a, b)] = step
                continue
            no = outer_faces(cells, nbr, cons, shell, n, ov, on, oc)
            nn = 0
            rk = ring[k]
            for i in range(n):
                if i == k or (i + 1) % n == k:
                    continue
                for apex in (a, b):
                    if nn < n:
                        s = shell[nn]
                    else:
                        s, nfree, used, cells, nbr, cons, origin, alive, free = take_slot(
                            cells, nbr, cons, origin, alive, free, nfree, used
                        )
                        origin[s] = origin[shell[0]]
                        alive[s] = True
                        if cells.shape[0] > stamp.shape[0]:
                            stamp = grown_vector(stamp, cells.shape[0], 0)
                            failed = grown(failed, cells.shape[0], 0)
                            q = grown_vector(q, cells.shape[0], 0.0)
                    set_positive(points, cells, s, rk, ring[i], ring[(i + 1) % n], apex)
                    q[s] = tet_mean_ratio(points, mets, cells[s])
                    stamp[s] = step
                    new[nn] = s
                    nn += 1
            for i in range(nn, n):  # n = 3: one slot fewer
                alive[shell[i]] = False
                stamp[shell[i]] = step
                free[nfree] = shell[i]
                nfree += 1
            link(cells, nbr, cons, new, nn, ov, on, oc, no, shell, n)
            for j in range(n):
                if j != k and (j + 1) % n != k and (k + 1) % n != j:
                    made, nmade = push_edge(made, nmade, rk, ring[j])
            done += 1
        step += 1
        for i in range(nfree):  # the holes get the last rows: changed
            stamp[free[i]] = step
        m = fill_holes(cells, nbr, cons, origin, alive, free, nfree, used)
        for i in range(nfree):
            if free[i] < m:
                q[free[i]] = tet_mean_ratio(points, mets, cells[free[i]])
        if done == before:
            break
    return (cells, nbr, cons, origin), m, done, made[:nmade]
