"""Compiled mesh topology: incidence, adjacency, neighbours across facets, colouring.

The star of vertex i is given by a CSR incidence: cells ``inc_t[ptr[i]:ptr[i+1]]`` with
i at local index ``inc_k[...]`` (``incidence``). Nothing here reads a coordinate.
"""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.compiled import njit

#: "no vertex, cell or neighbour", as the kernels pass it on: a numpy integer, because
#: numba compiles a function once more for each plain literal (-1, 0, ...) it is given
NONE = np.int64(-1)


@njit(cache=True, inline="always")
def after(k, j, c):
    """(k + j) % c, the local index j places after k in a cell of c vertices, for
    0 <= k < c and 0 <= j < c: a compare instead of the floor division that numba
    compiles a signed % to, in the loops that take the facet opposite a star's vertex
    (a 2D odt1 sweep 2%, laplace 6% fewer instructions; where c is only known at run
    time, or the loop over k is unrolled, % compiles as well or better and is kept).
    The same integers, so the same cells and results."""
    s = k + j
    return s - c if s >= c else s


@njit(cache=True, inline="always")
def after4(k, j):
    """``after`` in a tetrahedron: (k + j) % 4 as a mask, for 0 <= k, j < 4."""
    return (k + j) & 3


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
def _incidence(cells, n, local):
    """``incidence``; with ``local`` False, inc_k is empty (not filled)."""
    m, c = cells.shape
    count = np.zeros(n + 1, dtype=np.int64)
    for t in range(m):
        for k in range(c):
            count[cells[t, k] + 1] += 1
    for i in range(n):
        count[i + 1] += count[i]
    ptr = count.copy()
    pos = count[:-1]  # count is not needed after the copy: it becomes the fill positions
    inc_t = np.empty(m * c, dtype=np.int64)
    inc_k = np.empty(m * c if local else 0, dtype=np.int64)
    for t in range(m):
        for k in range(c):
            v = cells[t, k]
            inc_t[pos[v]] = t
            if local:
                inc_k[pos[v]] = k
            pos[v] += 1
    return ptr, inc_t, inc_k


@njit(cache=True)
def incidence(cells, n):
    """Vertex -> (cell, local index) incidence in CSR form: ptr (n+1,), inc_t, inc_k; the
    cells of each vertex in increasing order."""
    return _incidence(cells, n, True)


@njit(cache=True)
def patch_incidence(ptr, inc_t, inc_k, cells, hit):
    """``incidence`` after the cells where ``hit`` (M,) is true were given other
    vertices, the number of cells and the union of the changed cells' vertices staying
    the same (2D edge flips): the arrays are updated in place and equal what a rebuild
    gives. The stars of the changed cells' vertices are made afresh; the entries of the
    vertices between them move by the change of the total degree before them, each run
    of such vertices in one copy (runs that move left from the left, runs that move
    right from the right: they never overlap one another's sources)."""
    c = cells.shape[1]
    n = ptr.shape[0] - 1
    rows = np.flatnonzero(hit)  # each changed cell once, in increasing order
    slot = np.full(n, -1, dtype=np.int64)  # an affected vertex's place in av
    na = 0
    for t in rows:
        for k in range(c):
            v = cells[t, k]
            if slot[v] < 0:
                slot[v] = 0
                na += 1
    av = np.empty(na, dtype=np.int64)
    j = 0
    for t in rows:
        for k in range(c):
            v = cells[t, k]
            if slot[v] == 0:
                av[j] = v
                slot[v] = -2  # listed
                j += 1
    av.sort()
    for j in range(na):
        slot[av[j]] = j
    # the changed cells' entries, grouped by vertex, each group by cell
    gptr = np.zeros(na + 1, dtype=np.int64)
    for t in rows:
        for k in range(c):
            gptr[slot[cells[t, k]] + 1] += 1
    for j in range(na):
        gptr[j + 1] += gptr[j]
    fill = gptr[:-1].copy()
    g_t = np.empty(gptr[na], dtype=np.int64)
    g_k = np.empty(gptr[na], dtype=np.int64)
    for t in rows:
        for k in range(c):
            j = slot[cells[t, k]]
            g_t[fill[j]] = t
            g_k[fill[j]] = k
            fill[j] += 1
    # each affected vertex's new star: its entries of unchanged cells merged with the group
    size = gptr[na]
    for j in range(na):
        v = av[j]
        for e in range(ptr[v], ptr[v + 1]):
            if not hit[inc_t[e]]:
                size += 1
    b_t = np.empty(size, dtype=np.int64)
    b_k = np.empty(size, dtype=np.int64)
    bptr = np.zeros(na + 1, dtype=np.int64)
    q = 0
    for j in range(na):
        v = av[j]
        g = gptr[j]
        for e in range(ptr[v], ptr[v + 1]):
            t = inc_t[e]
            if hit[t]:
                continue
            while g < gptr[j + 1] and g_t[g] < t:
                b_t[q], b_k[q] = g_t[g], g_k[g]
                q += 1
                g += 1
            b_t[q], b_k[q] = t, inc_k[e]
            q += 1
        while g < gptr[j + 1]:
            b_t[q], b_k[q] = g_t[g], g_k[g]
            q += 1
            g += 1
        bptr[j + 1] = q
    # the runs of vertices between affected ones and their shifts
    shift = np.zeros(na + 1, dtype=np.int64)  # shift[j + 1]: of the vertices after av[j]
    for j in range(na):
        v = av[j]
        shift[j + 1] = shift[j] + (bptr[j + 1] - bptr[j]) - (ptr[v + 1] - ptr[v])
    if shift[na] != 0:
        raise AssertionError("patch_incidence: the number of entries changed")
    for j in range(na):  # runs moving left, from the left
        s = shift[j + 1]
        if s < 0:
            _move(inc_t, inc_k, ptr[av[j] + 1], ptr[av[j + 1]] if j + 1 < na else ptr[n], s)
    for j in range(na - 1, -1, -1):  # runs moving right, from the right
        s = shift[j + 1]
        if s > 0:
            _move(inc_t, inc_k, ptr[av[j] + 1], ptr[av[j + 1]] if j + 1 < na else ptr[n], s)
    for j in range(na):  # the affected stars, and every start from the first on
        v = av[j]
        start = ptr[v] + shift[j]
        for q in range(bptr[j], bptr[j + 1]):
            inc_t[start + q - bptr[j]] = b_t[q]
            inc_k[start + q - bptr[j]] = b_k[q]
        ptr[v] = start
        s = shift[j + 1]
        if s != 0:
            for w in range(v + 1, av[j + 1] if j + 1 < na else n):
                ptr[w] += s


@njit(cache=True)
def _move(inc_t, inc_k, lo, hi, s):
    """Entries lo .. hi-1 of both arrays moved by s places (the copy's direction safe for
    an overlap with their old places)."""
    if s < 0:
        for e in range(lo, hi):
            inc_t[e + s] = inc_t[e]
        for e in range(lo, hi):
            inc_k[e + s] = inc_k[e]
    else:
        for e in range(hi - 1, lo - 1, -1):
            inc_t[e + s] = inc_t[e]
        for e in range(hi - 1, lo - 1, -1):
            inc_k[e + s] = inc_k[e]


@njit(cache=True)
def vertex_cells(cells, n):
    """Vertex -> cell incidence in CSR form (``incidence`` without the local indices, for
    passes that only walk the cells around a vertex): ptr (n+1,), inc_t."""
    ptr, inc_t, _ = _incidence(cells, n, False)
    return ptr, inc_t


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
def opposite_local(cells, t, k, u):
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


@njit(cache=True, inline="always")
def _holds_facet(cells, t, k, s):
    """Whether cell s holds every vertex of the facet k of cell t (inlined by numba: a
    call in the region search's inner loop costs a quarter of its time)."""
    c = cells.shape[1]
    for j in range(c):
        if j == k:
            continue
        w = cells[t, j]
        hit = False
        for q in range(c):
            if cells[s, q] == w:
                hit = True
        if not hit:
            return False
    return True


@njit(cache=True)
def facet_neighbours(cells, n):
    """Neighbour across each local facet (M, d+1), -1 on the boundary.

    Returns (nbr, bad_t, bad_k): (bad_t, bad_k) is a facet shared by three or more
    cells (non-manifold), or (-1, -1).
    """
    m, c = cells.shape
    ptr, inc_t = vertex_cells(cells, n)
    nbr = np.full((m, c), -1, dtype=np.int64)
    for t in range(m):
        for k in range(c):
            if nbr[t, k] >= 0:
                continue
            # the facet: v0 and the c - 2 others w1 (and w2 for a tetrahedron)
            v0 = cells[t, (k + 1) % c]
            w1 = cells[t, (k + 2) % c]
            w2 = cells[t, (k + 3) % c] if c == 4 else NONE
            found = 0
            other = NONE
            other_k = 0
            # only the cells after t: one before it that held the facet would have
            # matched it already, or, with a third holder, seen both and stopped here
            # (the cells of a vertex are in increasing order)
            for e in range(ptr[v0 + 1] - 1, ptr[v0] - 1, -1):
                s = inc_t[e]
                if s <= t:
                    break
                hits = 0  # the facet's vertices in s, counted without a branch each
                for q in range(c):
                    u = cells[s, q]
                    hits += (u == w1) + (u == w2)
                if hits == c - 2:
                    found += 1
                    other = s
                    for q in range(c):  # the local index of the vertex of s off the facet
                        u = cells[s, q]
                        if u != v0 and u != w1 and u != w2:
                            other_k = q
            if found > 1:
                return nbr, t, k
            if found == 1:
                nbr[t, k] = other
                nbr[other, other_k] = t  # the same facet seen from the other cell
    return nbr, -1, -1


@njit(cache=True)
def patch_neighbours(cells, nbr, region, n):
    """``facet_neighbours`` for the cells ``region`` alone, in place in ``nbr``: after an
    operation changed some cells, ``region`` must hold them and their neighbours before
    the change (then every facet of a changed cell is matched within the region, or is
    a facet its old cell had, with the neighbour across it). A facet of a region cell
    that no other region cell holds keeps its neighbour when that one lies outside the
    region and holds the facet, else it is on the boundary (-1). Cost proportional to
    the region, plus a pass over the n vertices and the cells.

    Returns (bad_t, bad_k): a facet three or more region cells hold, or (-1, -1)."""
    m, c = cells.shape
    r = region.shape[0]
    inside = np.zeros(m, dtype=np.bool_)
    for i in range(r):
        inside[region[i]] = True
    # the region's incidence: a list per vertex through head and nxt (entry i * c + k)
    head = np.full(n, -1, dtype=np.int64)
    nxt = np.empty(r * c, dtype=np.int64)
    for i in range(r):
        for k in range(c):
            v = cells[region[i], k]
            nxt[i * c + k] = head[v]
            head[v] = i * c + k
    new = np.full((r, c), -2, dtype=np.int64)  # -2: not yet decided
    for i in range(r):
        t = region[i]
        for k in range(c):
            if new[i, k] != -2:
                continue
            found = 0
            other = NONE
            at = NONE
            e = head[cells[t, (k + 1) % c]]
            while e >= 0:
                j = e // c
                s = region[j]
                if s != t and _holds_facet(cells, t, k, s):
                    found += 1
                    other = s
                    at = j
                e = nxt[e]
            if found > 1:
                return t, k
            if found == 1:
                new[i, k] = other
                new[at, opposite_local(cells, t, k, other)] = t
            else:
                u = nbr[t, k]
                keep = u >= 0 and u < m and not inside[u] and _holds_facet(cells, t, k, u)
                new[i, k] = u if keep else NONE
    for i in range(r):
        for k in range(c):
            nbr[region[i], k] = new[i, k]
    return NONE, NONE


@njit(cache=True)
def edge_list(cells, ptr, inc_t, n):
    """The edges (E, 2) of the cells, a < b, sorted (by a, then b), and each cell's edges'
    indices (M, P) in the order of its local vertex pairs (0, 1), (0, 2), ..., from the
    incidence (``incidence``): the same as sorting the cells' vertex pairs, without the
    sort; and False if the incidence is not that of these cells."""
    m, c = cells.shape
    # each vertex's neighbours (``adjacency``, in no order); its edges go to the higher ones
    aptr, adj = adjacency(cells, n, ptr, inc_t)
    eptr = np.zeros(n + 1, dtype=np.int64)
    for v in range(n):
        count = 0
        for x in range(aptr[v], aptr[v + 1]):
            if adj[x] > v:
                count += 1
        eptr[v + 1] = eptr[v] + count
    edges = np.empty((eptr[n], 2), dtype=np.int64)
    for v in range(n):
        top = eptr[v]
        for y in range(aptr[v], aptr[v + 1]):
            w = adj[y]
            if w > v:
                # insertion keeps the group sorted (a handful of entries)
                edges[top, 0] = v
                x = top
                while x > eptr[v] and edges[x - 1, 1] > w:
                    edges[x, 1] = edges[x - 1, 1]
                    x -= 1
                edges[x, 1] = w
                top += 1
    pairs = c * (c - 1) // 2
    ce = np.empty((m, pairs), dtype=np.int64)
    for t in range(m):
        p = 0
        for i in range(c):
            for j in range(i + 1, c):
                a = min(cells[t, i], cells[t, j])
                b = max(cells[t, i], cells[t, j])
                x = eptr[a]
                while x < eptr[a + 1] and edges[x, 1] != b:
                    x += 1
                if x == eptr[a + 1]:  # the incidence is not these cells'
                    return edges, ce, False
                ce[t, p] = x
                p += 1
    return edges, ce, True


@njit(cache=True)
def edge_cells(cells, ptr, inc_t, edges):
    """The cells holding each edge (a, b) of ``edges`` (K, 2), found in a's star
    (``incidence``): (cell, edge index) pairs in cell order, and whether some cell holds
    two of the edges (then the pairs are empty)."""
    m, c = cells.shape
    hit = np.full(m, -1, dtype=np.int64)
    count = 0
    for e in range(edges.shape[0]):
        a, b = edges[e, 0], edges[e, 1]
        for x in range(ptr[a], ptr[a + 1]):
            t = inc_t[x]
            for q in range(c):
                if cells[t, q] == b:
                    if hit[t] >= 0:
                        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), True
                    hit[t] = e
                    count += 1
    out_t = np.empty(count, dtype=np.int64)
    out_e = np.empty(count, dtype=np.int64)
    j = 0
    for t in range(m):
        if hit[t] >= 0:
            out_t[j] = t
            out_e[j] = hit[t]
            j += 1
    return out_t, out_e, False


@njit(cache=True)
def facet_edges(cells, nbr):
    """Triangles: ``edge_list`` from the neighbours instead of the incidence, in another
    order: an edge is numbered with the lower-numbered of its cells, in cell order. Each
    cell's edges (M, 3) in the order of its local vertex pairs (0, 1), (0, 2), (1, 2)."""
    m = cells.shape[0]
    count = 0
    for t in range(m):
        for k in range(3):
            if nbr[t, k] < 0 or nbr[t, k] > t:
                count += 1
    edges = np.empty((count, 2), dtype=np.int64)
    fid = np.empty((m, 3), dtype=np.int64)
    count = 0
    for t in range(m):
        for k in range(3):
            u = nbr[t, k]
            if u < 0 or u > t:
                a, b = cells[t, (k + 1) % 3], cells[t, (k + 2) % 3]
                edges[count, 0] = min(a, b)
                edges[count, 1] = max(a, b)
                fid[t, k] = count
                count += 1
            else:  # the lower-numbered neighbour numbered it: its facet facing t
                for j in range(3):
                    if nbr[u, j] == t:
                        fid[t, k] = fid[u, j]
    ce = np.empty((m, 3), dtype=np.int64)
    for t in range(m):
        # the pair (i, j) is the facet opposite the third vertex, 3 - i - j
        ce[t, 0] = fid[t, 2]
        ce[t, 1] = fid[t, 1]
        ce[t, 2] = fid[t, 0]
    return edges, ce


@njit(cache=True)
def drop_cells(cells, nbr, cons, origin, m, dead):
    """Remove the cells ``dead`` (m,) bool from the first m rows of the cell arrays, in
    place, the others moving up in their order, their neighbours renumbered (-1 where
    the neighbour went). Returns the new count and the renumbering (m,), -1 for a dead
    cell."""
    c = cells.shape[1]
    renumber = np.empty(m, dtype=np.int64)
    j = 0
    for t in range(m):
        if dead[t]:
            renumber[t] = NONE
        else:
            renumber[t] = j
            j += 1
    for t in range(m):
        r = renumber[t]
        if r < 0:
            continue
        for k in range(c):
            cells[r, k] = cells[t, k]
            cons[r, k] = cons[t, k]
            u = nbr[t, k]
            nbr[r, k] = renumber[u] if u >= 0 else NONE
        origin[r] = origin[t]
    return j, renumber
