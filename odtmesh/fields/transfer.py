"""Carrying fields from a mesh to its adapted version: where each new point lies in the
source, and the values there.

A point of the adapted mesh is a source vertex (``Mesh.point_origin`` >= 0) or new; a
cell comes from a source cell (``Mesh.origin``). A point that is new, or a source vertex
that moved, is located in the source mesh by a visibility walk (``fields.locate``) that
starts in the source cell of a cell holding it, so the walk is a few steps; its
barycentric coordinates there interpolate vertex fields linearly (exact for linear
fields). A source vertex that did not move keeps its values exactly, and cell fields go
by parent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from odtmesh.fields.locate import outside, retry, walk


@dataclass(frozen=True)
class Located:
    """Where points of an adapted mesh lie in its source."""

    #: the points located (indices into the adapted mesh's points)
    points: np.ndarray
    #: (Q,) the source cell each lies in, (Q, d+1) its barycentric coordinates there
    #: (clipped to the cell for a point just outside the source, on a curved boundary)
    cells: np.ndarray
    lam: np.ndarray


def locate(
    src_points: np.ndarray,
    src_cells: np.ndarray,
    points: np.ndarray,
    cells: np.ndarray,
    origin: np.ndarray,
    which: np.ndarray,
    hint_nodes: np.ndarray | None = None,
) -> Located:
    """Locate the adapted mesh's points ``which`` in the source mesh.

    ``src_points`` (N_in, d), ``src_cells`` (M_in, d+1): the source; ``points`` (N, d),
    ``cells`` (M, c) and ``origin`` (M,): the adapted mesh and each cell's source cell;
    ``hint_nodes`` (M, k): further points of each cell (higher-order nodes) to start
    their walks from that cell's source cell too."""
    from odtmesh.kernels.topology import facet_neighbours

    src_points = np.ascontiguousarray(src_points, dtype=np.float64)
    src_cells = np.ascontiguousarray(src_cells, dtype=np.int64)
    which = np.asarray(which, dtype=np.int64)
    first = np.zeros(len(points), dtype=np.int64)
    if hint_nodes is not None:
        first[np.asarray(hint_nodes).ravel()] = np.repeat(origin, np.asarray(hint_nodes).shape[1])
    cells = np.asarray(cells)
    first[cells.ravel()] = np.repeat(np.asarray(origin), cells.shape[1])
    hint = first[which].copy()
    nbr, _, _ = facet_neighbours(src_cells, len(src_points))
    query = np.ascontiguousarray(np.asarray(points)[which], dtype=np.float64)
    lam = walk(src_points, src_cells, nbr, query, hint)
    # a walk across a non-convex source (a hole) can stop at its boundary: walk those
    # again from a cell of the nearest source vertex, and search the few left outright
    if np.any(outside(src_points, src_cells, hint, query)):
        from scipy.spatial import cKDTree

        cell_of_vertex = np.zeros(len(src_points), dtype=np.int64)
        cell_of_vertex[src_cells.ravel()] = np.repeat(np.arange(len(src_cells)),
                                                      src_cells.shape[1])  # fmt: skip
        retry(src_points, src_cells, nbr, query, hint, lam, cell_of_vertex, cKDTree(src_points))
    return Located(which, hint, lam)


def interpolate(values: np.ndarray, src_cells: np.ndarray, at: Located) -> np.ndarray:
    """``values`` at the source's vertices (N_in, ...), linearly at the located points."""
    out: np.ndarray = np.einsum("qk,qk...->q...", at.lam, np.asarray(values)[src_cells[at.cells]])
    return out


def nearest_vertex(src_cells: np.ndarray, at: Located) -> np.ndarray:
    """The source vertex of its cell nearest each located point (largest barycentric
    coordinate): where integer data (tags, ids) come from."""
    out: np.ndarray = src_cells[at.cells, np.argmax(at.lam, axis=1)]
    return out


class PointTransfer:
    """Vertex fields of a source mesh on its adapted version: floating-point values are
    interpolated linearly at every point that is new or a moved source vertex; a source
    vertex that did not move keeps its values exactly; integer values (tags, ids) stay
    with the source vertices, and a new point takes the value of the nearest vertex of
    the source cell it lies in (``nearest_vertex``)."""

    def __init__(
        self,
        src_points: np.ndarray,
        src_cells: np.ndarray,
        points: np.ndarray,
        cells: np.ndarray,
        origin: np.ndarray,
        point_origin: np.ndarray,
        hint_nodes: np.ndarray | None = None,
    ) -> None:
        po = np.asarray(point_origin, dtype=np.int64)
        points = np.asarray(points)
        d = points.shape[1]
        src_points = np.asarray(src_points)[:, : points.shape[1]]
        self.src_cells = np.asarray(src_cells, dtype=np.int64)[:, : d + 1]
        self.origin = po
        self.new = np.flatnonzero(po < 0)
        kept = np.flatnonzero(po >= 0)
        moved = kept[np.any(points[kept] != src_points[po[kept]], axis=1)]
        #: the points whose floating-point values are interpolated: the new ones first
        self.at = locate(src_points, self.src_cells, points, cells, origin,
                         np.concatenate([self.new, moved]), hint_nodes)  # fmt: skip

    def values(self, values: np.ndarray) -> np.ndarray:
        """``values`` (N_in, ...) of the source's points at the adapted mesh's points."""
        values = np.asarray(values)
        out = np.empty((len(self.origin), *values.shape[1:]), dtype=values.dtype)
        kept = self.origin >= 0
        out[kept] = values[self.origin[kept]]
        if not len(self.at.points):
            return out
        if np.issubdtype(values.dtype, np.floating) or np.issubdtype(
            values.dtype, np.complexfloating
        ):
            out[self.at.points] = interpolate(values, self.src_cells, self.at)
        elif len(self.new):
            k = len(self.new)
            first = Located(self.at.points[:k], self.at.cells[:k], self.at.lam[:k])
            out[self.new] = values[nearest_vertex(self.src_cells, first)]
        return out
