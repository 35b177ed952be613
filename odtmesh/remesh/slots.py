"""Cell-slot storage of the tetrahedral reconnections (``flips3d``, ``shells``).

The cells of a mesh being changed live in the rows ("slots") of arrays with spare rows
after the m cells: ``cells`` (vertex ids), ``nbr`` (the neighbour across the face
opposite each vertex, -1 on the boundary), ``cons`` (constrained faces) and ``origin``
(the input cell whose data a cell carries). An operation takes a row for each new cell
(``take_slot``: a freed one, else the next unused, the arrays grown when full), frees the
rows of the cells it removes, links the new cells to each other and to the outer faces
of the region they replace (``outer_faces``, ``link``), and at its end moves the last
cells into the freed rows (``fill_holes``), so that rows 0 .. m - 1 are the cells again.
"""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.compiled import FAST, njit
from odtmesh.kernels.simplex import tet_volume
from odtmesh.kernels.topology import NONE, after4, grown, grown_vector


@njit(cache=True, fastmath=FAST)
def holds(cells, t, v):
    """Whether cell t holds vertex v."""
    return cells[t, 0] == v or cells[t, 1] == v or cells[t, 2] == v or cells[t, 3] == v


@njit(cache=True, fastmath=FAST)
def local_index(cells, t, v):
    """The local index of vertex v in cell t, or NONE."""
    for q in range(4):
        if cells[t, q] == v:
            return q
    return NONE


@njit(cache=True)
def link(cells, nbr, cons, new, nn, ov, on, oc, no, old, nold):
    """Neighbours of the new cells ``new[:nn]``: across the region's outer faces (vertex
    triples ``ov[:no]`` with outer neighbour ``on`` and constraint ``oc``), else each
    other; the outer neighbours point back to them."""
    for i in range(nn):
        s = new[i]
        for j in range(4):
            x = cells[s, after4(j, 1)]
            y = cells[s, after4(j, 2)]
            z = cells[s, after4(j, 3)]
            found = False
            for f in range(no):
                hit = 0
                for g in range(3):
                    v = ov[f, g]
                    if v == x or v == y or v == z:
                        hit += 1
                if hit == 3:
                    n = on[f]
                    nbr[s, j] = n
                    cons[s, j] = oc[f]
                    if n >= 0:
                        for q in range(4):
                            w = cells[n, q]
                            if w != x and w != y and w != z:
                                nbr[n, q] = s
                    found = True
                    break
            if found:
                continue
            for i2 in range(nn):
                s2 = new[i2]
                if s2 != s and holds(cells, s2, x) and holds(cells, s2, y) and holds(cells, s2, z):
                    nbr[s, j] = s2
                    cons[s, j] = False
                    found = True
                    break
            if not found:
                nbr[s, j] = -1
                cons[s, j] = True
    return nold


@njit(cache=True)
def outer_faces(cells, nbr, cons, old, nold, ov, on, oc):
    """The faces of the region's cells ``old[:nold]`` that are not shared among them."""
    no = 0
    for i in range(nold):
        t = old[i]
        for k in range(4):
            n = nbr[t, k]
            inner = False
            for i2 in range(nold):
                if n == old[i2]:
                    inner = True
            if inner:
                continue
            ov[no, 0] = cells[t, after4(k, 1)]
            ov[no, 1] = cells[t, after4(k, 2)]
            ov[no, 2] = cells[t, after4(k, 3)]
            on[no] = n
            oc[no] = cons[t, k]
            no += 1
    return no


@njit(cache=True)
def slots(cap, m):
    """The slot state of an operation that adds and removes cells (``take_slot``,
    ``fill_holes``): which of ``cap`` rows hold a cell (the first m), and room for the
    rows it frees."""
    alive = np.zeros(cap, dtype=np.bool_)
    alive[:m] = True
    return alive, np.empty(cap, dtype=np.int64)


@njit(cache=True)
def take_slot(cells, nbr, cons, origin, alive, free, nfree, used):
    """A row for a new cell: the last freed slot, else the next unused row (the arrays
    grown when full). Returns (row, nfree, used, cells, nbr, cons, origin, alive, free)."""
    if nfree > 0:
        nfree -= 1
        return free[nfree], nfree, used, cells, nbr, cons, origin, alive, free
    if used == cells.shape[0]:
        cells, nbr, cons, origin, alive, free = grow(cells, nbr, cons, origin, alive, free)
    return used, nfree, used + 1, cells, nbr, cons, origin, alive, free


@njit(cache=True)
def fill_holes(cells, nbr, cons, origin, alive, free, nfree, used):
    """Fill the slots ``free[:nfree]`` that operations emptied (rows below ``used``)
    with the last live cells, their neighbours pointing to the new rows. Returns the
    number of cells, now rows 0 .. used - nfree - 1."""
    holes = np.sort(free[:nfree])
    last = used - 1
    for hole in holes:
        while last > hole and not alive[last]:
            last -= 1
        if last <= hole:
            break
        for j in range(4):
            cells[hole, j] = cells[last, j]
            nbr[hole, j] = nbr[last, j]
            cons[hole, j] = cons[last, j]
            n = nbr[last, j]
            if n >= 0:
                for q in range(4):
                    if nbr[n, q] == last:
                        nbr[n, q] = hole
        origin[hole] = origin[last]
        alive[hole] = True
        alive[last] = False
        last -= 1
    return used - nfree


@njit(cache=True)
def set_positive(points, cells, s, a, b, c, d):
    """Cell s := (a, b, c, d), or (b, a, c, d) if that is the positive orientation."""
    if tet_volume(points, a, b, c, d) < 0.0:
        a, b = b, a
    cells[s, 0], cells[s, 1], cells[s, 2], cells[s, 3] = a, b, c, d


@njit(cache=True)
def grow(cells, nbr, cons, origin, alive, free):
    """The slot arrays with twice the rows (the new rows empty)."""
    n2 = 2 * cells.shape[0]
    return (
        grown(cells, n2, NONE),
        grown(nbr, n2, NONE),
        grown(cons, n2, True),
        grown_vector(origin, n2, NONE),
        grown_vector(alive, n2, False),
        grown_vector(free, n2, NONE),
    )
