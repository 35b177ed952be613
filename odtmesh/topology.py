"""Pure functions of the connectivity: facets, neighbours, edges, vertex colouring.

Local facet k of a cell is the one opposite local vertex k; -1 means "no neighbour".
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from .errors import MeshError


def _facet_keys(cells: np.ndarray, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Sorted facet vertex tuples (M*(d+1), d) and a sort order grouping equal facets."""
    m, c = cells.shape
    facets = np.stack([np.delete(cells, k, axis=1) for k in range(c)], axis=1)
    facets = np.sort(facets.reshape(m * c, c - 1), axis=1).astype(np.int64)
    d = c - 1
    if float(n_points) ** d < 2.0**62:
        key = np.zeros(len(facets), dtype=np.int64)
        for j in range(d):
            key = key * n_points + facets[:, j]
        order = np.argsort(key, kind="stable")
        same = key[order][1:] == key[order][:-1]
    else:  # too many points for an int64 key: sort the columns lexicographically
        order = np.lexsort(facets.T[::-1])
        fs = facets[order]
        same = np.all(fs[1:] == fs[:-1], axis=1)
    return order, same


def facet_neighbours(cells: np.ndarray, n_points: int) -> np.ndarray:
    """Neighbour across each local facet, (M, d+1), -1 on the boundary.

    Raises MeshError if a facet is shared by more than two cells (non-manifold).
    """
    m, c = cells.shape
    order, same = _facet_keys(cells, n_points)
    if np.any(same[1:] & same[:-1]):
        i = int(np.flatnonzero(same[1:] & same[:-1])[0])
        verts = np.delete(cells[order[i] // c], order[i] % c)
        raise MeshError(
            f"non-manifold mesh: the {'edge' if c == 3 else 'face'} "
            f"{tuple(int(v) for v in verts)} is shared by three or more cells"
        )
    first = np.flatnonzero(same)
    a, b = order[first], order[first + 1]
    nbr = np.full(m * c, -1, dtype=np.intp)
    nbr[a] = b // c
    nbr[b] = a // c
    return nbr.reshape(m, c)


def edges(cells: np.ndarray) -> np.ndarray:
    """Vertex pairs (E, 2) of every cell edge, with repetitions (one per cell containing it)."""
    c = cells.shape[1]
    return np.concatenate([cells[:, [i, j]] for i, j in combinations(range(c), 2)])


def unique_edges(cells: np.ndarray) -> np.ndarray:
    """Unique undirected edges (E, 2), each with the smaller index first."""
    e = np.sort(edges(cells), axis=1)
    return np.unique(e, axis=0)


def _priority(n: int) -> np.ndarray:
    """A fixed pseudo-random priority per vertex (a 64-bit mix of the index), reproducible."""
    z = np.arange(n, dtype=np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def colour_vertices(
    n: int, pairs: np.ndarray, active: np.ndarray, colours: np.ndarray | None = None
) -> np.ndarray:
    """Colour the active vertices so that no pair (edge) joins two of one colour.

    Jones-Plassmann rounds, vectorised: each round, the uncoloured vertices whose priority
    beats every uncoloured neighbour take the smallest colour none of their neighbours has.
    Vertices already coloured in ``colours`` keep their colour (used to repair a colouring
    after flips). Inactive vertices get -1 and are ignored.
    """
    col = np.full(n, -1, dtype=np.int64) if colours is None else colours.astype(np.int64)
    col[~active] = -1
    keep = active[pairs[:, 0]] & active[pairs[:, 1]] & (pairs[:, 0] != pairs[:, 1])
    u = np.concatenate([pairs[keep, 0], pairs[keep, 1]])
    v = np.concatenate([pairs[keep, 1], pairs[keep, 0]])
    prio = _priority(n)
    todo = active & (col < 0)
    # only the edges touching uncoloured vertices ever matter
    sel = todo[u]
    u, v = u[sel], v[sel]
    while u.size or np.any(todo):
        both = todo[v]
        loser = u[both & (prio[u] < prio[v])]
        cand = todo.copy()
        cand[loser] = False
        ci = np.flatnonzero(cand)
        # smallest colour absent among each candidate's coloured neighbours
        e = cand[u] & (col[v] >= 0)
        w, c = u[e], col[v[e]]
        newc = np.zeros(n, dtype=np.int64)
        if w.size:
            span = int(c.max()) + 2
            key = np.unique(w * span + c)
            w, c = key // span, key % span
            start = np.r_[0, np.flatnonzero(w[1:] != w[:-1]) + 1]
            size = np.diff(np.r_[start, len(w)])
            rank = np.arange(len(w)) - np.repeat(start, size)
            newc[w[start]] = size
            mism = c != rank
            np.minimum.at(newc, w[mism], rank[mism])
        col[ci] = newc[ci]
        todo[ci] = False
        sel = todo[u]
        u, v = u[sel], v[sel]
    return col


def colour_classes(colours: np.ndarray) -> list[np.ndarray]:
    """Vertex indices of each colour 0 .. max (possibly empty); colour -1 is left out."""
    ok = np.flatnonzero(colours >= 0)
    if ok.size == 0:
        return []
    order = ok[np.argsort(colours[ok], kind="stable")]
    counts = np.bincount(colours[ok])
    return np.split(order, np.cumsum(counts)[:-1])
