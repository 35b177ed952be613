"""Pure functions of the connectivity: facets and facet neighbours.

Local facet k of a cell is the one opposite local vertex k; -1 means "no neighbour".
"""

from __future__ import annotations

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
