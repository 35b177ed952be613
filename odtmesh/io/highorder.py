"""Higher-order simplices (triangle6, tetra10, and the other Lagrange types gmsh and meshio
read): smoothed as their first-order skeleton, their other nodes placed afterwards.

Each non-vertex node of a cell is given by its barycentric coordinates in the cell, read
off the input (the node's position in the straight cell, rounded to the order's lattice:
multiples of 1/order). A cell is *curved* when some node lies off that lattice point of
the straight cell (gmsh's nodes on a curved boundary). Curved cells are kept exactly as
they are: their vertices are pinned and their facets constrained, so their nodes, and
the shape of a curved boundary, do not change and their Jacobian stays as positive as it
was. Every other cell is straight, and after smoothing its nodes go to the same
barycentric coordinates in the moved cell: a mid-edge node to the midpoint of its moved
edge. A straight cell's Jacobian is its constant, positive volume factor. The
connectivity is kept (no flips), so the node count and every element block stay.

Adaptation changes the skeleton's cells; ``rebuild`` then gives each new cell the nodes
of its source cell's type: at its own lattice points, or, in a cell whose source cell is
curved, through that source cell's isoparametric map x(lam) = sum_a N_a(lam) x_a
(``lagrange``), which also takes the new vertices of such cells, so a curved boundary
stays on the input's curve as it is refined.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from odtmesh.kernels.geometry import cell_facets
from odtmesh.kernels.simplex import barycentric, signed_volumes

#: a node further than this fraction of its cell's size from its lattice point makes the
#: cell curved
CURVED_TOLERANCE = 1e-8


def order_of(nodes_per_cell: int, dim: int) -> int:
    """The polynomial order of a Lagrange simplex with this many nodes (complete types;
    for the incomplete ones, the order of their edges)."""
    if dim == 2:
        complete = {3 * p + (p - 1) * (p - 2) // 2: p for p in range(1, 12)}
        incomplete = {3 * p: p for p in range(3, 6)}  # triangle9, triangle12, triangle15
    else:
        complete = {(p + 1) * (p + 2) * (p + 3) // 6: p for p in range(1, 9)}
        incomplete = {}
    if nodes_per_cell in complete:
        return complete[nodes_per_cell]
    if nodes_per_cell in incomplete:
        return incomplete[nodes_per_cell]
    raise ValueError(f"no Lagrange simplex of dimension {dim} has {nodes_per_cell} nodes")


@dataclass(frozen=True)
class HighOrder:
    """The non-vertex nodes of the simplex cells, and what the smoothing must keep."""

    #: (M, k) node ids of each cell's non-vertex nodes (k = 0 for first-order blocks is
    #: not stored: a mesh with no such block has no HighOrder)
    nodes: np.ndarray
    #: (M, k, d+1) barycentric coordinates of those nodes in a straight cell (the
    #: type's node table; rows of zeros where unused)
    bary: np.ndarray
    #: (M,) bool: the cell is curved (kept as it is)
    curved: np.ndarray
    #: (M, k) bool: the node slot is used (blocks of several orders pad with False)
    used: np.ndarray


def analyse(points: np.ndarray, cells: np.ndarray, extra: np.ndarray, used: np.ndarray,
            order: np.ndarray) -> HighOrder:  # fmt: skip
    """``cells`` (M, d+1) vertices, ``extra`` (M, k) other nodes (``used`` marks real
    ones), ``order`` (M,) each cell's order; ``points`` (N, d)."""
    x = points[cells]  # (M, d+1, d)
    m, k = extra.shape
    y = points[np.where(used, extra, cells[:, :1])]  # (M, k, d)
    lam = barycentric(y.reshape(m * k, -1), np.repeat(x, k, axis=0)).reshape(m, k, -1)
    p = order[:, None, None].astype(np.float64)
    snapped = np.round(lam * p) / p
    snapped[~used] = 0.0
    at = np.einsum("mkj,mjd->mkd", snapped, x)
    size = np.ptp(x, axis=1).max(axis=1)
    dev = np.linalg.norm(points[extra] - at, axis=2)
    dev[~used] = 0.0
    curved = dev.max(axis=1, initial=0.0) > CURVED_TOLERANCE * size
    # a strongly curved cell's node may round to another lattice point: every cell of a
    # type takes the node table most of its cells have (the type's node order)
    count = used.sum(axis=1)
    for c in np.unique(count):
        group = np.flatnonzero(count == c)
        tables, freq = np.unique(snapped[group].reshape(len(group), -1), axis=0,
                                 return_counts=True)  # fmt: skip
        snapped[group] = tables[np.argmax(freq)].reshape(snapped.shape[1:])
    return HighOrder(extra, snapped, curved, used)


def pins_and_facets(ho: HighOrder, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices of curved cells (to pin) and their facets (to constrain)."""
    c = cells[ho.curved]
    d1 = cells.shape[1]
    facets = cell_facets(c) if len(c) else np.zeros((0, d1 - 1), dtype=np.int64)
    return np.unique(c.ravel()), facets


def place(ho: HighOrder, points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Node positions after smoothing: ``points`` with every node of a straight cell at
    its barycentric coordinates in the moved cell (curved cells' nodes unchanged)."""
    out = np.array(points, copy=True)
    straight = ~ho.curved
    x = points[cells[straight]]
    pos = np.einsum("mkj,mjd->mkd", ho.bary[straight], x)
    sel = ho.used[straight]
    out[ho.nodes[straight][sel]] = pos[sel]
    keep = ho.nodes[ho.curved][ho.used[ho.curved]]
    out[keep] = points[keep]
    return out


@dataclass(frozen=True)
class Rebuilt:
    """The higher-order nodes of an adapted mesh (``rebuild``)."""

    #: (N', d) the skeleton's vertices (new ones of curved cells on the map), then the
    #: other nodes
    points: np.ndarray
    #: (N',) the source point each point is, -1 for a new one
    point_origin: np.ndarray
    #: (M, k) each cell's other nodes
    nodes: np.ndarray
    #: (U, 9) the key of each other node (``_node_keys``), sorted; point = skeleton + row
    keys: np.ndarray
    skeleton: int

    def find(self, vertex_ids: np.ndarray, alphas: np.ndarray, order: int) -> np.ndarray:
        """The points of the nodes at lattice multiplicities ``alphas`` (R, c) of the
        vertices ``vertex_ids`` (R, c) (an element's nodes), -1 where there is none."""
        want = _node_keys(vertex_ids, alphas, np.full(len(vertex_ids), order))
        pos = _rows_in(self.keys, want)
        return np.where(pos >= 0, self.skeleton + pos, -1)


def _rows_in(table: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The index of each of ``rows`` in ``table`` (unique rows), -1 where absent."""
    both = np.concatenate([table, rows])
    _, inv = np.unique(both, axis=0, return_inverse=True)
    inv = inv.ravel()
    at = np.full(len(both), -1, dtype=np.int64)
    at[inv[: len(table)]] = np.arange(len(table))
    return at[inv[len(table) :]]


def lagrange(alpha: np.ndarray, lam: np.ndarray, p: int) -> np.ndarray:
    """The complete order-p Lagrange basis on a simplex at barycentric points ``lam``
    (Q, d+1): N_a(lam) = prod_j prod_{i<a_j} (p lam_j - i) / (i + 1), for each point's
    node multi-indices ``alpha`` (Q, n, d+1), sum_j a_j = p. Returns (Q, n)."""
    out = np.ones(alpha.shape[:2])
    for j in range(alpha.shape[2]):
        for i in range(p):
            factor = (p * lam[:, j : j + 1] - i) / (i + 1)  # (Q, 1)
            out = np.where(alpha[:, :, j] > i, out * factor, out)
    return out


def element_lattice(x: np.ndarray, c: int) -> tuple[np.ndarray, int]:
    """The lattice multiplicities (k, c) of an element's non-vertex nodes and its order,
    from one element's node positions ``x`` (c vertices first): their barycentric
    coordinates in its straight simplex (a segment or triangle, in any dimension),
    rounded to the order's lattice."""
    p = order_of(len(x), 2) if c == 3 else len(x) - 1
    e = (x[1:c] - x[0]).T  # (dim, c-1)
    rest = np.linalg.lstsq(e, (x[c:] - x[0]).T, rcond=None)[0].T  # (k, c-1)
    lam = np.c_[1 - rest.sum(axis=1), rest]
    return np.rint(lam * p).astype(np.int64), int(p)


def rebuild(
    ho: HighOrder, src_points: np.ndarray, src_cells: np.ndarray, points: np.ndarray,
    cells: np.ndarray, origin: np.ndarray, point_origin: np.ndarray,
) -> Rebuilt:  # fmt: skip
    """The nodes of an adapted higher-order mesh: each cell (``cells`` (M, d+1) in their
    stored vertex order, ``origin`` its source cell) gets its source cell's node slots
    (the same type and order) at the lattice points of its own vertices. A node shared
    by neighbours is made once (keyed by its vertices and lattice multiplicities); one
    the source has on the same vertices, not moved, is the source's node. A node of a
    cell whose source cell is curved goes onto that cell's isoparametric map (complete
    Lagrange types, ``lagrange``): at the barycentric coordinates, in the source cell's
    vertices, of its straight position. So do the new vertices of such cells, so a curved
    boundary stays curved as it is refined, unless a cell would turn over.

    ``src_points`` (N_in, d) and ``src_cells`` (M_in, d+1) are the source's, in its
    stored order; ``points`` and ``point_origin`` the adapted skeleton's."""
    d = cells.shape[1] - 1
    m, k = len(cells), ho.nodes.shape[1]
    table, used = ho.bary[origin], ho.used[origin]  # (M, k, d+1), (M, k)
    order = _orders(used, d)
    alpha = np.rint(table * order[:, None, None]).astype(np.int64)
    alpha[~used] = 0
    straight_pts = np.asarray(points, dtype=np.float64)
    pts = straight_pts.copy()
    po = np.asarray(point_origin, dtype=np.int64)
    mapped = ho.curved[origin] & (used.sum(axis=1) + d + 1 == _complete_count(order, d))
    # -- new vertices of curved cells onto the map, unless a cell turns over
    new_v = np.unique(cells[mapped][po[cells[mapped]] < 0])
    if len(new_v):
        at = np.full(len(pts), -1, dtype=np.int64)
        at[new_v] = np.arange(len(new_v))
        q = at[cells[mapped]]  # each mapped cell's new vertices, and its source cell
        par = np.repeat(origin[mapped], d + 1)[q.ravel() >= 0]
        target, good = _on_map(ho, src_points, src_cells, q.ravel()[q.ravel() >= 0], par,
                               pts[new_v], pts[new_v])  # fmt: skip
        trial = pts.copy()
        trial[new_v] = target
        flipped = np.sign(signed_volumes(trial, cells)) != np.sign(signed_volumes(pts, cells))
        bad = np.zeros(len(pts), dtype=bool)
        bad[cells[flipped].ravel()] = True
        moved = new_v[good & ~bad[new_v]]
        pts[moved] = trial[moved]
    # -- one node per key; each from a cell of a curved source where one holds it
    rows = used.ravel()
    cell_of = np.repeat(np.arange(m), k)[rows]
    out_keys = _node_keys(np.repeat(cells, k, axis=0)[rows], alpha.reshape(-1, d + 1)[rows],
                          np.repeat(order, k)[rows])  # fmt: skip
    uniq, inv = np.unique(out_keys, axis=0, return_inverse=True)
    inv = inv.ravel()
    by_pref = np.argsort(~mapped[cell_of], kind="stable")[::-1]
    holder = np.empty(len(uniq), dtype=np.int64)
    holder[inv[by_pref]] = cell_of[by_pref]  # the last write wins: a mapped cell if any
    verts, mult, p_node = uniq[:, 1:5], uniq[:, 5:], uniq[:, 0]
    weights = mult / p_node[:, None]
    pos = np.einsum("nj,njd->nd", weights, pts[np.maximum(verts, 0)])
    # -- the source's node on the same vertices; its position where none of them moved
    node_origin = np.full(len(uniq), -1, dtype=np.int64)
    src_v = np.where(verts >= 0, po[np.maximum(verts, 0)], -1)
    ok = np.all((verts < 0) | (src_v >= 0), axis=1)
    exact = np.zeros(len(uniq), dtype=bool)
    if ok.any():
        s_used = ho.used.ravel()
        s_order = _orders(ho.used, d)
        s_alpha = np.rint(ho.bary * s_order[:, None, None]).astype(np.int64).reshape(-1, d + 1)
        s_keys = _node_keys(np.repeat(src_cells, k, axis=0)[s_used], s_alpha[s_used],
                            np.repeat(s_order, k)[s_used])  # fmt: skip
        s_keys, s_first = np.unique(s_keys, axis=0, return_index=True)
        s_nodes = ho.nodes.ravel()[s_used][s_first]
        pos_in = _rows_in(s_keys, _node_keys(np.where(verts >= 0, src_v, 0), mult, p_node)[ok])
        node_origin[ok] = np.where(pos_in >= 0, s_nodes[np.maximum(pos_in, 0)], -1)
        still = (verts < 0) | np.all(pts[np.maximum(verts, 0)]
                                     == src_points[np.maximum(src_v, 0)], axis=2)  # fmt: skip
        exact = (node_origin >= 0) & np.all(still, axis=1)
        pos[exact] = src_points[node_origin[exact]]
    # -- the other nodes of curved cells on their source cell's map, at their place in
    # the cell before its new vertices went onto the map (inside the straight source)
    sel = np.flatnonzero(mapped[holder] & ~exact)
    before = np.einsum("nj,njd->nd", weights[sel], straight_pts[np.maximum(verts[sel], 0)])
    at = np.full(len(uniq), -1, dtype=np.int64)
    at[sel] = np.arange(len(sel))
    cand = mapped[cell_of] & (at[inv] >= 0)  # every mapped cell holding such a node
    pos[sel], _ = _on_map(ho, src_points, src_cells, at[inv][cand], origin[cell_of[cand]],
                          before, pos[sel])  # fmt: skip
    nodes = np.zeros((m, k), dtype=np.int64)
    nodes[used] = len(pts) + inv
    return Rebuilt(np.vstack([pts, pos]), np.concatenate([po, node_origin]), nodes, uniq,
                   len(pts))  # fmt: skip


def _node_keys(vertex_ids: np.ndarray, alphas: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """A node's key, the same from every element that holds it: (R, 2 d + 3) rows of
    its order, then its (vertex, lattice multiplicity) pairs sorted by vertex, those of
    multiplicity 0 as (-1, 0), padded to 4 pairs."""
    v = np.where(alphas > 0, vertex_ids, -1)
    pad = 4 - v.shape[1]
    v = np.pad(v, ((0, 0), (0, pad)), constant_values=-1)
    a = np.pad(np.where(alphas > 0, alphas, 0), ((0, 0), (0, pad)))
    s = np.argsort(v, axis=1, kind="stable")
    v = np.take_along_axis(v, s, axis=1)
    a = np.take_along_axis(a, s, axis=1)
    return np.concatenate([orders[:, None], v, a], axis=1)


def _complete_count(p, d: int):
    """Nodes of the complete order-p Lagrange simplex of dimension d."""
    return (p + 1) * (p + 2) // 2 if d == 2 else (p + 1) * (p + 2) * (p + 3) // 6


def _on_map(ho: HighOrder, src_points, src_cells, which, parents, x, fallback):
    """Points ``x`` (Q, d) (straight positions) through the isoparametric map of a source
    cell they lie in (barycentric coordinates within [-1e-9, 1 + 1e-9]): the candidates
    are the pairs (``which`` (C,) point, ``parents`` (C,) source cell), the first one
    that holds the point is taken; else ``fallback``. Returns the points and which were
    mapped."""
    d = src_cells.shape[1] - 1
    lam = barycentric(x[which], src_points[src_cells[parents]])
    inside = np.all((lam > -1e-9) & (lam < 1 + 1e-9), axis=1)
    cand = np.flatnonzero(inside)
    cand = cand[np.unique(which[cand], return_index=True)[1]]  # the first per point
    out = np.array(fallback, dtype=np.float64)
    good = np.zeros(len(x), dtype=bool)
    good[which[cand]] = True
    order = _orders(ho.used[parents[cand]], d)
    for p in np.unique(order):
        pick = cand[order == p]
        par = parents[pick]
        table = np.concatenate([np.broadcast_to(np.eye(d + 1), (len(par), d + 1, d + 1)),
                                ho.bary[par]], axis=1)  # fmt: skip
        basis = lagrange(np.rint(table * p).astype(np.int64), lam[pick], int(p))
        basis[:, d + 1 :][~ho.used[par]] = 0.0
        nodes = np.c_[src_cells[par], ho.nodes[par]]
        out[which[pick]] = np.einsum("qn,qnd->qd", basis, src_points[nodes])
    return out, good


def _orders(used: np.ndarray, d: int) -> np.ndarray:
    """The order of each cell from its used node slots (M, k)."""
    count = used.sum(axis=1)
    out = np.ones(len(count), dtype=np.int64)
    for c in np.unique(count):
        out[count == c] = order_of(int(c) + d + 1, d)
    return out
