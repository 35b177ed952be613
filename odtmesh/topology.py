"""Compiled mesh topology: incidence, adjacency, neighbours across facets, colouring.

The star of vertex i is given by a CSR incidence: cells ``inc_t[ptr[i]:ptr[i+1]]`` with
i at local index ``inc_k[...]`` (``incidence``). Nothing here reads a coordinate.
"""

from __future__ import annotations

import numpy as np

from .compiled import njit

#: "no vertex, cell or neighbour", as the kernels pass it on: a numpy integer, because
#: numba compiles a function once more for each plain literal (-1, 0, ...) it is given
NONE = np.int64(-1)


@njit(cache=True)
def grown(a, rows, fill):
    """A copy of the 2D array ``a`` with ``rows`` rows: its own rows, then rows of
    ``fill``. Loops, not a slice assignment: numba compiles a slice assignment's shape
    error message for every array type it meets, seconds on a first run."""
    out = np.empty((rows, a.shape[1]), dtype=a.dtype)
    n = min(rows, a.shape[0])
    for i in range(rows):
        for j in range(a.shape[1]):
            out[i, j] = a[i, j] if i < n else fill
    return out


@njit(cache=True)
def grown_vector(a, size, fill):
    """``grown`` for a 1D array."""
    out = np.empty(size, dtype=a.dtype)
    n = min(size, a.shape[0])
    for i in range(size):
        out[i] = a[i] if i < n else fill
    return out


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
def _largest(col):
    """The largest colour, -1 if none (a loop: numba compiles ``col.max()`` at length)."""
    top = -1
    for v in range(col.shape[0]):
        top = max(top, col[v])
    return top


@njit(cache=True)
def repair_colouring(col, cells, free, ptr, inc_t, pairs):
    """Recolour one end of each vertex pair (new edges made by flips) that now joins two
    free vertices of one colour; returns how many were recoloured."""
    c = cells.shape[1]
    # each repair adds at most one new colour
    seen = np.full(max(_largest(col), 0) + 2 + pairs.shape[0], -1, dtype=np.int64)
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
    ncol = max(_largest(col) + 1, 0)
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
            other = NONE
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
