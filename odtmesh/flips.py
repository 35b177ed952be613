"""Lawson edge swaps in 2D by the interpolation-error criterion (PAPER-NOTES.md, last fact).

An interior edge is flipped when the other diagonal of its quadrilateral gives a lower
interpolation error of f (Theorem 2 on the two triangles; for f = |x|^2 this is the
empty-circle test, for f = x^T A x the empty-circle test in the metric A). Rounds apply
an independent set of improving flips at once (no triangle in two flips) until no flip
improves; each round only re-examines the edges around the last round's flips.

State arrays are updated in place: ``cells`` (M, 3) counter-clockwise, ``nbr`` (M, 3)
neighbour opposite local vertex k, ``cons`` (M, 3) constrained facets (boundary,
material interfaces, constrained edges), never flipped. A cell keeps its slot (its row
index) through a flip, so per-cell data in that slot stays attached to it: the two
triangles of a flip have the same material label because interfaces never flip.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .geometry import signed_volumes

#: relative decrease of the pair's error a flip must achieve (cocircular quads never cycle)
RTOL = 1e-12
#: new triangles must keep at least this fraction of the quadrilateral's area
MIN_AREA = 1e-10

CellEnergy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _candidates_all(nbr: np.ndarray, cons: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t, k = np.nonzero((nbr > np.arange(len(nbr))[:, None]) & ~cons)
    return t, k


def _canonical(nbr: np.ndarray, t: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Represent each edge by the slot of its smaller cell, without repeats."""
    u = nbr[t, k]
    swap = u < t
    j = np.argmax(nbr[u[swap]] == t[swap, None], axis=1)
    t = t.copy()
    k = k.copy()
    t[swap], k[swap] = u[swap], j
    key = np.unique(t.astype(np.int64) * 3 + k)
    return (key // 3).astype(np.intp), (key % 3).astype(np.intp)


def lawson(
    points: np.ndarray,
    cells: np.ndarray,
    nbr: np.ndarray,
    cons: np.ndarray,
    energy: CellEnergy,
    max_rounds: int = 100_000,
) -> tuple[int, np.ndarray]:
    """Flip until no flip lowers the error; returns (number of flips, new edges (F, 2))."""
    t, k = _candidates_all(nbr, cons)
    total = 0
    new_edges = []
    for _ in range(max_rounds):
        if t.size == 0:
            break
        u = nbr[t, k]
        a, b, c = cells[t, (k + 1) % 3], cells[t, (k + 2) % 3], cells[t, k]
        j = np.argmax(nbr[u] == t[:, None], axis=1)
        d = cells[u, j]
        old = np.stack([cells[t], cells[u]], axis=1)
        new = np.stack([np.stack([c, a, d], 1), np.stack([d, b, c], 1)], axis=1)
        e_old = energy(points, old.reshape(-1, 3)).reshape(-1, 2).sum(axis=1)
        e_new = energy(points, new.reshape(-1, 3)).reshape(-1, 2).sum(axis=1)
        area_new = signed_volumes(points, new.reshape(-1, 3)).reshape(-1, 2)
        area_old = signed_volumes(points, old.reshape(-1, 3)).reshape(-1, 2).sum(axis=1)
        ok = np.all(area_new > MIN_AREA * area_old[:, None], axis=1)
        gain = e_old - e_new
        ok &= gain > RTOL * e_old
        if not np.any(ok):
            break
        t, k, u, j, a, b, c, d, gain = (x[ok] for x in (t, k, u, j, a, b, c, d, gain))
        # an independent set: each flip must be the best-ranked candidate at both its cells
        rank = np.empty(len(t), dtype=np.int64)
        rank[np.lexsort((t, -gain))] = np.arange(len(t))
        best = np.full(len(cells), len(t), dtype=np.int64)
        np.minimum.at(best, t, rank)
        np.minimum.at(best, u, rank)
        sel = (best[t] == rank) & (best[u] == rank)
        rest_t, rest_k = t[~sel], k[~sel]
        t, k, u, j, a, b, c, d = (x[sel] for x in (t, k, u, j, a, b, c, d))
        _apply(cells, nbr, cons, t, k, u, j, a, b, c, d)
        total += len(t)
        new_edges.append(np.stack([c, d], axis=1))
        # re-examine the edges of the flipped cells and the improving edges left out
        tt = np.concatenate([np.repeat(t, 3), np.repeat(u, 3), rest_t])
        kk = np.concatenate([np.tile([0, 1, 2], 2 * len(t)), rest_k])
        keep = (nbr[tt, kk] >= 0) & ~cons[tt, kk]
        t, k = _canonical(nbr, tt[keep], kk[keep])
    edges = np.concatenate(new_edges) if new_edges else np.empty((0, 2), dtype=np.intp)
    return total, edges


def _apply(cells, nbr, cons, t, k, u, j, a, b, c, d) -> None:
    """Rewrite the selected quadrilaterals (t: c,a,b -> c,a,d; u: d,b,a -> d,b,c)."""
    k1, k2, j1, j2 = (k + 1) % 3, (k + 2) % 3, (j + 1) % 3, (j + 2) % 3
    n_tb, n_ta, n_ua, n_ub = nbr[t, k1], nbr[t, k2], nbr[u, j1], nbr[u, j2]
    c_tb, c_ta, c_ua, c_ub = cons[t, k1], cons[t, k2], cons[u, j1], cons[u, j2]
    no = np.zeros(len(t), dtype=bool)
    cells[t] = np.stack([c, a, d], axis=1)
    cells[u] = np.stack([d, b, c], axis=1)
    nbr[t] = np.stack([n_ua, u, n_ta], axis=1)
    nbr[u] = np.stack([n_tb, t, n_ub], axis=1)
    cons[t] = np.stack([c_ua, no, c_ta], axis=1)
    cons[u] = np.stack([c_tb, no, c_ub], axis=1)
    # the outer cells across (a, d) and (b, c) now face t and u respectively
    m = len(cells)
    flipped = np.zeros(m, dtype=bool)
    flipped[t] = flipped[u] = True
    for outer, old, new in ((n_ua, u, t), (n_tb, t, u)):
        ok = (outer >= 0) & ~flipped[np.maximum(outer, 0)]
        o, old, new = outer[ok], old[ok], new[ok]
        slot = np.argmax(nbr[o] == old[:, None], axis=1)
        nbr[o, slot] = new
    # where two flipped quadrilaterals touch, the shared edge may now belong to the other
    # cell of the neighbouring pair: point to whichever of the two holds it
    partner = np.full(m, -1, dtype=np.intp)
    partner[t], partner[u] = u, t
    x = np.repeat(np.concatenate([t, u]), 3)
    sl = np.tile([0, 1, 2], 2 * len(t))
    y = nbr[x, sl]
    ok = (y >= 0) & flipped[np.maximum(y, 0)] & (y != partner[x])
    x, sl, y = x[ok], sl[ok], y[ok]
    v1, v2 = cells[x, (sl + 1) % 3], cells[x, (sl + 2) % 3]
    has = np.any(cells[y] == v1[:, None], axis=1) & np.any(cells[y] == v2[:, None], axis=1)
    nbr[x[~has], sl[~has]] = partner[y[~has]]
