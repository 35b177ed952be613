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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
    #: (M, k, d+1) barycentric coordinates of those nodes (rows of zeros where unused)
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
    a = (x[:, 1:] - x[:, :1]).transpose(0, 2, 1)  # (M, d, d): columns x_j - x_0
    y = points[np.where(used, extra, cells[:, :1])] - x[:, :1]  # (M, k, d)
    lam_rest = np.linalg.solve(a[:, None], y[..., None])[..., 0]  # (M, k, d)
    lam = np.concatenate([1 - lam_rest.sum(axis=2, keepdims=True), lam_rest], axis=2)
    p = order[:, None, None].astype(np.float64)
    snapped = np.round(lam * p) / p
    snapped[~used] = 0.0
    at = np.einsum("mkj,mjd->mkd", snapped, x)
    size = np.ptp(x, axis=1).max(axis=1)
    dev = np.linalg.norm(points[extra] - at, axis=2)
    dev[~used] = 0.0
    curved = dev.max(axis=1, initial=0.0) > CURVED_TOLERANCE * size
    return HighOrder(extra, snapped, curved, used)


def pins_and_facets(ho: HighOrder, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices of curved cells (to pin) and their facets (to constrain)."""
    c = cells[ho.curved]
    d1 = cells.shape[1]
    facets = np.concatenate([np.delete(c, k, axis=1) for k in range(d1)]) if len(c) else (
        np.zeros((0, d1 - 1), dtype=np.int64))  # fmt: skip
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
