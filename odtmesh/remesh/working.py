"""The working mesh: the one mutable mesh that smoothing (and every later operation)
changes, and the only way its topology changes.

It holds the points and cells in a working numbering (vertices along a space-filling
curve, cells by their first vertex, for memory locality), what constrains them, and
what every operation must keep consistent:

- ``origin`` (M,): the input cell each cell comes from (its labels, cell data and cell
  sets follow it);
- ``nbr`` (M, d+1) neighbour across local facet k, -1 on the boundary; ``cons`` (M, d+1)
  whether that facet is constrained (boundary, material interface, line/face element);
- ``facets`` (K, d) the constrained line (2D) or face (3D) elements and ``facet_origin``
  the input row of each;
- ``vertex_origin`` (N,) the input vertex of each vertex (-1: made by a split),
  ``alive`` (N,) False for vertices removed by a collapse, ``pinned`` (N,);
- the colouring ``col`` of the moving vertices, repaired after topology changes.

Topological operations: ``flip`` (a pass of Lawson flips in 2D, 2-3/3-2/4-4 flips in 3D),
``split_edges``, ``collapse_edges`` (both in batches), ``replace_cells`` (the boundary
transitions). Cells
live in rows with spare capacity after them (``cells`` is a view of the first ``m``
rows); each operation keeps ``nbr``, ``cons``, ``origin`` and ``facets`` consistent and
marks what must be recoloured. ``check`` validates everything against a rebuild from
scratch (tests call it after random sequences of operations).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from odtmesh.kernels.geometry import cell_facets, edge_keys, facet_keys, spatial_order
from odtmesh.kernels.simplex import signed_volumes
from odtmesh.kernels.topology import (
    class_order,
    drop_cells,
    edge_cells,
    edge_list,
    facet_edges,
    facet_neighbours,
    greedy_colouring,
    incidence,
    patch_incidence,
    patch_neighbours,
    repair_colouring,
    star_entries,
)
from odtmesh.mesh import Mesh, constrained_facets, fixed_vertices
from odtmesh.remesh import flips, flips3d, refine, shells

#: a split or collapse must leave every changed cell at least this fraction of the mean
#: volume of the cells it changes (so none is inverted or flattened)
EDIT_VOLUME_FRACTION = 0.01
#: 2D flips patch the incidence (``topology.patch_incidence``) when they changed at most
#: 1/PATCH_AT_MOST of the cells, else it is rebuilt: beyond that the patch's buffers near
#: a new incidence's size (on top of the one it patches: a run's peak memory at 10^6
#: vertices) and the patch is no faster than a rebuild (a run's first flip pass changes
#: about a third of the cells, the later ones 0.3-6%)
PATCH_AT_MOST = 32
#: relative distance from the line (2D) or plane (3D) within which the constrained
#: facets around a vertex count as one straight piece (a collapse may slide along it)
FLAT = 1e-9


@dataclass
class Star:
    """Vertex -> (cell, local index) incidence in CSR form: the cells of vertex i are
    ``inc_t[ptr[i]:ptr[i+1]]``, i being their local vertex ``inc_k[...]``."""

    ptr: np.ndarray
    inc_t: np.ndarray
    inc_k: np.ndarray


def _numbering(points: np.ndarray, cells: np.ndarray, nbr: np.ndarray) -> tuple:
    """The working mesh's numbering: vertices along the space-filling curve, cells by
    their lowest vertex. Returns (perm, inv, cperm, cells, nbr): new vertex i is old
    vertex perm[i] (inv the inverse), new cell j old cell cperm[j], and the cells and
    neighbours renumbered and reordered. One index array at a time: at 10^6 vertices a
    whole-array expression held several copies of the cells at once."""
    n, m = len(points), len(cells)
    perm = spatial_order(points)
    inv = np.empty(n, dtype=np.int64)
    inv[perm] = np.arange(n)
    lowest = inv[cells[:, 0]]
    for j in range(1, cells.shape[1]):
        np.minimum(lowest, inv[cells[:, j]], out=lowest)
    cperm = np.argsort(lowest, kind="stable")
    del lowest
    # the new number of each cell, and -1 for "no neighbour" (index -1: the last entry)
    cinv = np.empty(m + 1, dtype=np.int64)
    cinv[cperm] = np.arange(m)
    cinv[m] = -1
    return perm, inv, cperm, inv[cells[cperm]], cinv[nbr[cperm]]


class WorkingMesh:
    """A mutable simplicial mesh in a working numbering (see the module docstring)."""

    def __init__(self, mesh: Mesh, spare: float = 0.25) -> None:
        """The working mesh of ``mesh``, with room for ``spare`` times its cells more
        (refinement and 2-3 flips add cells; the arrays grow when that is not enough)."""
        pts = np.asarray(mesh.points, dtype=np.float64)
        n = len(pts)
        perm, inv, cperm, cells, nbr = _numbering(pts, mesh.cells, np.asarray(mesh.neighbours))
        m, c = cells.shape
        rows = m + int(m * spare) + 64
        # each renumbered array is let go once copied (at 10^6 vertices 48 MB each)
        self._cells = np.empty((rows, c), dtype=np.int64)
        self._cells[:m] = cells
        del cells
        self._nbr = np.full((rows, c), -1, dtype=np.int64)
        self._nbr[:m] = nbr
        del nbr
        self.points_in = n
        self.cells_in = m
        self.points = pts[perm]
        self.vertex_origin = perm.astype(np.int64)
        self.alive = np.ones(n, dtype=bool)
        self.labels_in = None if mesh.labels is None else np.asarray(mesh.labels)
        self.pinned = (
            np.zeros(n, dtype=bool) if mesh.pinned is None else np.asarray(mesh.pinned)[perm]
        )
        self._cons = np.ones((rows, c), dtype=np.bool_)
        self._origin = np.full(rows, -1, dtype=np.int64)
        self._cons[:m] = np.asarray(mesh.constrained_facets)[cperm]
        self._origin[:m] = cperm
        self.m = m
        cons_in = mesh.constrained
        self.facets = (
            inv[np.asarray(cons_in, dtype=np.int64)] if cons_in is not None and len(cons_in)
            else np.zeros((0, c - 1), dtype=np.int64)
        )  # fmt: skip
        self.facet_origin = np.arange(len(self.facets))
        self.facets_edited = False
        #: tetrahedra: the line elements (curves, their vertices pinned) and their rows
        self.lines = (
            inv[np.asarray(mesh.line_elements, dtype=np.int64)]
            if mesh.line_elements is not None and len(mesh.line_elements)
            else np.zeros((0, 2), dtype=np.int64)
        )  # fmt: skip
        self.line_origin = np.arange(len(self.lines))
        self.lines_edited = False
        #: vertices that may move (set by the driver: the free ones and the sliders)
        self.moving = np.zeros(n, dtype=bool)
        self.col = np.full(n, -1, dtype=np.int64)
        #: vertex pairs joined by new edges since the colouring was last repaired
        self.pending = np.zeros((0, 2), dtype=np.int64)
        self._star: Star | None = None
        #: the geometric model's per-vertex data (``odtmesh.remesh.curved``: the model
        #: element each vertex is on, -1 inside; whether it must stay, a corner), or None;
        #: renumbered with the vertices, appended for new ones (-1, False)
        self.model_hint: np.ndarray | None = None
        self.model_fixed: np.ndarray | None = None
        #: ``odtmesh.remesh.curved.Placement`` or None: where splits put boundary vertices
        #: and which curve vertices collapses may remove
        self.placement = None
        #: splits whose curved point would have made a poor cell: made at the chord's point
        self.split_fallbacks = 0

    def _vertex_names(self) -> tuple[str, ...]:
        """The per-vertex arrays that follow the vertices' renumbering."""
        names: tuple[str, ...] = ("points", "vertex_origin", "alive", "pinned", "moving", "col")
        if self.model_hint is not None:
            names += ("model_hint", "model_fixed")
        return names

    # -- views ------------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return int(self.points.shape[1])

    @property
    def cells(self) -> np.ndarray:
        return self._cells[: self.m]

    @property
    def nbr(self) -> np.ndarray:
        return self._nbr[: self.m]

    @property
    def cons(self) -> np.ndarray:
        return self._cons[: self.m]

    @property
    def origin(self) -> np.ndarray:
        return self._origin[: self.m]

    @property
    def labels(self) -> np.ndarray:
        """The material label of every cell."""
        if self.labels_in is None:
            return np.zeros(self.m, dtype=np.int64)
        return self.labels_in[self.origin]

    @property
    def free(self) -> np.ndarray:
        """(N,) vertices on no constrained facet, not pinned, in use."""
        return ~self.fixed()

    def fixed(self) -> np.ndarray:
        """(N,) vertices on a constrained facet, pinned, or in no cell."""
        return fixed_vertices(len(self.points), self.cells, self.cons, self.pinned)

    def star(self) -> Star:
        """The incidence, rebuilt after the topology changed."""
        if self._star is None:
            self._star = Star(*incidence(self.cells, len(self.points)))
        return self._star

    def _changed(self, pairs: np.ndarray | None = None, keep_star: bool = False) -> None:
        """The topology changed: drop the incidence (unless ``keep_star``: the caller
        brought it up to date); ``pairs`` are the vertex pairs of new edges, whose ends
        the colouring must keep apart."""
        if not keep_star:
            self._star = None
        if pairs is not None and len(pairs):
            self.pending = np.concatenate([self.pending, np.asarray(pairs, dtype=np.int64)])

    # -- colouring ----------------------------------------------------------------------
    def colour(self, moving: np.ndarray) -> int:
        """Colour the ``moving`` vertices afresh (no two of one colour share a cell)."""
        self.moving = np.asarray(moving, dtype=bool)
        st = self.star()
        self.col = greedy_colouring(self.cells, self.moving, st.ptr, st.inc_t)
        self.pending = np.zeros((0, 2), dtype=np.int64)
        return int(self.col.max() + 1) if self.moving.any() else 0

    def classes(self, exclude: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The moving vertices by colour (``order``, ``class_ptr``), the colouring first
        repaired where new edges joined two of one colour; ``exclude`` (indices) left out."""
        st = self.star()
        if len(self.pending):
            repair_colouring(self.col, self.cells, self.moving, st.ptr, st.inc_t, self.pending)
            self.pending = np.zeros((0, 2), dtype=np.int64)
        col = self.col
        if exclude is not None:
            col = col.copy()
            col[exclude] = -1
        return class_order(col)

    # -- back to the input's numbering -----------------------------------------------
    def release(self) -> None:
        """Let go of the incidence (rebuilt on demand): a run calls this before the
        output's copies are made, the peak of its memory."""
        self._star = None

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Points and cells in the input's numbering and cell order, and the input cell
        each cell comes from (None when the cells are still the input's, one for one).
        The vertices must be the input's (no split or collapse made): see ``compact``."""
        if len(self.points) != self.points_in or not self.alive.all():
            raise ValueError("vertices were added or removed: use compact()")
        perm = self.vertex_origin
        points = np.empty_like(self.points)
        points[perm] = self.points
        order = np.argsort(self.origin, kind="stable")
        cells = self.cells[order]
        for j in range(cells.shape[1]):  # a column at a time: no second copy of the cells
            cells[:, j] = perm[cells[:, j]]
        origin = self.origin[order]
        kept: np.ndarray | None = origin
        if len(origin) == self.cells_in and np.array_equal(origin, np.arange(self.cells_in)):
            kept = None
        return points, cells, kept

    def compact(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Points, cells, cell origin and vertex origin (-1: a new vertex) with the
        surviving input vertices first, in the input's order, then the new ones; and the
        output number of each working vertex (-1: removed), for the facets."""
        keep = np.flatnonzero(self.alive)
        vo = self.vertex_origin[keep]
        order = keep[np.lexsort((keep, np.where(vo < 0, np.iinfo(np.int64).max, vo)))]
        new_id = np.full(len(self.points), -1, dtype=np.int64)
        new_id[order] = np.arange(len(order))
        corder = np.argsort(self.origin, kind="stable")
        return (
            self.points[order],
            new_id[self.cells[corder]],
            self.origin[corder],
            self.vertex_origin[order],
            new_id,
        )

    def constrained_out(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The constrained facets in the input's numbering and their input rows, if an
        operation edited them."""
        if not self.facets_edited:
            return None
        return self.vertex_origin[self.facets], self.facet_origin

    # -- constrained line/face elements ------------------------------------------------
    def replace_facets(self, old: list[tuple[int, ...]], new: list[tuple[int, ...]]) -> None:
        """Replace the constrained facets ``old`` (those that are elements) by ``new``: the
        first of ``old`` that is an element keeps its row (its element's data) for
        new[0], the others are dropped, and new[1:] are appended with its origin."""
        if not len(self.facets):
            return
        keys = facet_keys(self.facets)
        rows = [r for key in facet_keys(np.array(old, dtype=np.int64))
                for r in np.flatnonzero(keys == key)[:1]]  # fmt: skip
        if not rows:
            return
        first = int(rows[0])
        self.facets[first] = new[0]
        keep = np.ones(len(self.facets), dtype=bool)
        keep[rows[1:]] = False
        extra = np.array(new[1:], dtype=np.int64).reshape(-1, self.facets.shape[1])
        self.facets = np.vstack([self.facets[keep], extra])
        self.facet_origin = np.concatenate(
            [self.facet_origin[keep], np.full(len(extra), self.facet_origin[first])]
        )
        self.facets_edited = True

    # -- rebuilding -------------------------------------------------------------------
    def rebuild(self) -> None:
        """Neighbours and constrained facets from the cells, labels and facet elements."""
        m = self.m
        nbr, bt, _ = facet_neighbours(self.cells, len(self.points))
        if bt >= 0:
            raise AssertionError(f"non-manifold: cell {bt}")
        self._nbr[:m] = nbr
        self._cons[:m] = constrained_facets(self.cells, nbr, self.labels, self.facets)
        self._changed()

    def _patch(self, region: np.ndarray) -> None:
        """``rebuild`` for the cells ``region`` alone: the cells an operation changed and
        their neighbours before it (``topology.patch_neighbours``); the others kept."""
        region = np.unique(region[region >= 0])
        bt, _ = patch_neighbours(self.cells, self.nbr, region, len(self.points))
        if bt >= 0:
            raise AssertionError(f"non-manifold: cell {bt}")
        self._cons[region] = constrained_facets(
            self.cells, self.nbr, self.labels, self.facets, rows=region
        )
        self._changed()

    def replace_cells(self, remove: list[int], add: np.ndarray, add_origin: np.ndarray) -> None:
        """Remove the cells ``remove`` and append ``add`` (positively oriented) with the
        input cells ``add_origin``; then rebuild the neighbours and constraints and
        recolour (the boundary transitions, a handful per pass)."""
        keep = np.ones(self.m, dtype=bool)
        keep[remove] = False
        cells = np.vstack([self.cells[keep], np.asarray(add, dtype=np.int64)])
        origin = np.concatenate([self.origin[keep], np.asarray(add_origin, dtype=np.int64)])
        self._set_cells(cells, origin)
        self.rebuild()

    def _set_cells(self, cells: np.ndarray, origin: np.ndarray) -> None:
        m = len(cells)
        if m > self._cells.shape[0]:
            self._grow(m)
        self._cells[:m] = cells
        self._origin[:m] = origin
        self.m = m

    def _grow(self, need: int) -> None:
        rows = max(need, 2 * self._cells.shape[0])
        for name, fill in (("_cells", 0), ("_nbr", -1), ("_cons", True), ("_origin", -1)):
            a = getattr(self, name)
            b = np.full((rows, *a.shape[1:]), fill, dtype=a.dtype)
            b[: a.shape[0]] = a
            setattr(self, name, b)

    # -- flips --------------------------------------------------------------------------
    def flip(
        self,
        hessians: np.ndarray,
        values: np.ndarray,
        convex: np.ndarray,
        guard_h: np.ndarray,
        floor_cos: float,
        max_flips: int,
        shape: np.ndarray | None = None,
    ) -> int:
        """One pass of flips by the interpolation error of f (Lawson edge flips for
        triangles, ``odtmesh.remesh.flips``; 2-3, 3-2 and 4-4 flips for tetrahedra,
        ``odtmesh.remesh.flips3d``), each kept by the angle guard (``guard_h``, ``floor_cos``;
        tetrahedra: the dihedral angle, or with ``shape`` tensors the mean ratio in them,
        ``floor_cos`` then one minus its floor). Returns the number of flips."""
        f = (hessians, values, convex)
        if self.cells.shape[1] == 3:
            n, made, changed = flips.lawson(self.points, (self.cells, self.nbr, self.cons), f,
                                         guard_h, floor_cos, max_flips)  # fmt: skip
            return self._edge_flipped(int(n), made, changed)
        arrays, m, n, made, _ = flips3d.flip(
            self.points, self.capacity(), self.m, f, flips3d.ERROR, floor_cos, 0.0,
            np.zeros(0, dtype=np.int64), max_flips, shape,
        )  # fmt: skip
        self._adopt(arrays, int(m))
        if n:
            self._changed(made)
        return int(n)

    def _edge_flipped(self, n: int, made: np.ndarray, changed: np.ndarray) -> int:
        """After ``n`` triangle edge flips that made the edges ``made`` and changed the
        cells ``changed``: the incidence patched where few changed, else dropped."""
        if n and self._star is not None and 2 * n * PATCH_AT_MOST <= len(self.cells):
            # an edge flip keeps the number of cells and its quadrilateral's vertices
            st = self._star
            patch_incidence(st.ptr, st.inc_t, st.inc_k, self.cells, changed)
            self._changed(made, keep_star=True)
        elif n:
            self._changed(made)
        return n

    def flip_shapes(
        self,
        hessians: np.ndarray,
        values: np.ndarray,
        convex: np.ndarray,
        shape: np.ndarray | None,
        start: np.ndarray,
        budget: float,
        max_flips: int,
    ) -> int:
        """Tetrahedra: 2-3, 3-2 and 4-4 flips that raise the region's worst mean ratio in
        the tensors ``shape`` (None: its smallest dihedral angle), from the faces of the
        cells ``start`` (the first tried first), while their error increases (by f's
        Hessians and values, as ``flip``) sum to at most ``budget`` (``flips3d.flip``,
        criterion DIHEDRAL). Returns the number of flips."""
        arrays, m, n, made, _ = flips3d.flip(
            self.points, self.capacity(), self.m, (hessians, values, convex),
            flips3d.DIHEDRAL, 1.0, float(budget), np.ascontiguousarray(start, dtype=np.int64),
            max_flips, shape,
        )  # fmt: skip
        self.adopt(arrays, int(m), made)
        return int(n)

    def shape_flips(self, mets: np.ndarray, start: np.ndarray, floor: float,
                    max_flips: int) -> int:  # fmt: skip
        """Triangles: edge flips that raise the worst mean ratio in the tensors ``mets``
        of a pair below ``floor``, from the edges of the cells ``start`` (the first cell's
        first; ``flips.shape_flips``). Returns the number of flips."""
        n, made, changed = flips.shape_flips(self.points, (self.cells, self.nbr, self.cons),
                                             mets, start, floor, max_flips)  # fmt: skip
        return self._edge_flipped(int(n), made, changed)

    def edges_of(self, rows: np.ndarray) -> np.ndarray:
        """The edges (a, b) of the cells ``rows``, cell by cell (three per triangle, six
        per tetrahedron, in the order of ``itertools.combinations``)."""
        i, j = _local_pairs(self._cells.shape[1])
        c = self.cells[np.asarray(rows, dtype=np.int64)]
        return np.stack([c[:, i].ravel(), c[:, j].ravel()], axis=1)

    def remove_edges(
        self, mets: np.ndarray, start: np.ndarray, below: float = 0.0, passes: int = 1
    ) -> int:
        """Tetrahedra: remove the edges of the cells ``start`` (the first cell's first),
        each where a fan of the edge's ring raises the worst mean ratio of its cells in
        the tensors ``mets`` (``odtmesh.remesh.shells``); then, while a pass removes some,
        up to ``passes`` - 1 passes over the edges of the cells below ``below`` in them,
        the worst first. Returns the number of edges removed."""
        start = np.asarray(start, dtype=np.int64)
        e = self.edges_of(start)
        cand = np.c_[np.repeat(start, 6), e]
        arrays, m, n, made = shells.remove_edges(
            self.points, self.capacity(), self.m, np.ascontiguousarray(mets, dtype=np.float64),
            cand, float(below), int(passes),
        )  # fmt: skip
        if n:
            self.adopt(arrays, int(m), made)
        else:
            self._guard_lines(False)
        return int(n)

    def _adopt(self, arrays: tuple[np.ndarray, ...], m: int) -> None:
        """Take the (possibly reallocated) cell arrays a compiled operation returned."""
        self._cells, self._nbr, self._cons, self._origin = arrays
        self.m = m
        self._guard_lines(False)

    def capacity(self) -> tuple[np.ndarray, ...]:
        """(cells, nbr, cons, origin) with their spare rows, for compiled operations that
        add cells (``flips3d.flip``, ``shells``, ``odtmesh.smoothing.slivers``); their results come
        back by ``adopt``. While such an operation runs, the facets around a line
        element's edge count as constrained, so no flip removes the edge."""
        self._guard_lines(True)
        return (self._cells, self._nbr, self._cons, self._origin)

    def _guard_lines(self, on: bool) -> None:
        """Mark (``on``) every facet holding a line element's edge constrained, or give
        the cells holding one their own constraints back."""
        if not len(self.lines) or self.dim != 3:
            return
        n = len(self.points)
        keys = np.unique(edge_keys(self.lines[:, 0], self.lines[:, 1], n))
        on_line = np.zeros(n, dtype=bool)
        on_line[self.lines.ravel()] = True
        # only cells with two vertices on lines can hold a line's edge (their stars: few)
        near = np.flatnonzero(on_line[self.cells].sum(axis=1) >= 2)
        i, j = _local_pairs(4)
        c = self.cells[near]
        k = edge_keys(c[:, i], c[:, j], n)  # (K, 6)
        pos = np.minimum(np.searchsorted(keys, k), len(keys) - 1)
        hit = keys[pos] == k
        rows = near[hit.any(axis=1)]
        hit = hit[hit.any(axis=1)]
        if not on:
            if len(rows):
                self._cons[rows] = constrained_facets(self.cells, self.nbr, self.labels,
                                                      self.facets, rows=rows)  # fmt: skip
            return
        for e in range(6):  # the two facets holding local edge (i, j) omit the others
            others = [v for v in range(4) if v not in (i[e], j[e])]
            at = rows[hit[:, e]]
            self._cons[at[:, None], others] = True

    def adopt(self, arrays: tuple[np.ndarray, ...], m: int, made: np.ndarray) -> None:
        """The cell arrays after a compiled operation, and the new edges it made (none
        after 3-2 flips alone, which still change the cells: the incidence goes)."""
        self._adopt(arrays, m)
        self._changed(made)

    # -- edge split and collapse -----------------------------------------------------
    @staticmethod
    def _edge_hits(rows: np.ndarray, n: int, keys: np.ndarray, order: np.ndarray) -> np.ndarray:
        """For each row (cell or facet) and each of its vertex pairs, the index of the
        given edge it is (sorted ``keys`` = min * n + max, ``order`` back to the caller's
        rows), or -1."""
        i, j = _local_pairs(rows.shape[1])
        k = edge_keys(rows[:, i], rows[:, j], n)
        pos = np.minimum(np.searchsorted(keys, k), len(keys) - 1)
        return np.where(keys[pos] == k, order[pos], -1)

    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """The edges (E, 2) of the mesh, a < b, and for each cell its edges' indices
        (M, 3) for triangles, (M, 6) for tetrahedra."""
        st = self.star()
        edges, ce, ok = edge_list(self.cells, st.ptr, st.inc_t, len(self.points))
        if not ok:
            raise AssertionError("the incidence is stale")
        return edges, ce

    def edges_any_order(self) -> tuple[np.ndarray, np.ndarray]:
        """``edges`` in an order of no meaning: for triangles from the neighbours, which
        costs a fraction of the incidence and the sorted list."""
        if self.dim == 2:
            return facet_edges(self.cells, self.nbr)
        return self.edges()

    def split_edges(
        self, edges: np.ndarray, s: float | np.ndarray = 0.5, at: np.ndarray | None = None
    ) -> np.ndarray:
        """Split each edge ab of ``edges`` (K, 2) at a + s (b - a), all at once: every cell
        holding ab becomes two, both with its input cell (so its label and cell data); a
        line/face element on ab becomes two with its element's row. No cell may hold two
        of the edges, and s must be within [EDIT_VOLUME_FRACTION, 1 - EDIT_VOLUME_FRACTION]
        (a new cell would be flat): else ValueError, nothing changed. Returns the new
        vertices (K,), in the order of ``edges``.

        ``at`` (K, d): the new vertices' positions instead (a boundary edge's point on
        the geometric model), each kept only where both halves of every cell holding its
        edge keep EDIT_VOLUME_FRACTION of that cell's volume, else a + s (b - a) for that
        edge (counted in ``split_fallbacks``). Without a ``placement`` (or where it
        gives none) nothing differs from ``at=None``."""
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        k = len(edges)
        s = np.broadcast_to(np.asarray(s, dtype=np.float64), (k,))
        if not k:
            return np.zeros(0, dtype=np.int64)
        if np.any((s < EDIT_VOLUME_FRACTION) | (s > 1.0 - EDIT_VOLUME_FRACTION)):
            raise ValueError("a split point is too close to an end of its edge")
        n = len(self.points)
        if edges.min() < 0 or edges.max() >= n:
            raise ValueError("an edge to split is no edge of the mesh")
        key = edge_keys(edges[:, 0], edges[:, 1], n)
        order = np.argsort(key, kind="stable")
        skey = key[order]
        if np.any(skey[1:] == skey[:-1]) or np.any(edges[:, 0] == edges[:, 1]):
            raise ValueError("an edge is given twice, or is no edge")
        st = self.star()
        t, e, two = edge_cells(self.cells, st.ptr, st.inc_t, edges)
        if two:
            raise ValueError("a cell holds two of the edges to split")
        if len(np.unique(e)) < k:
            raise ValueError("an edge to split is no edge of the mesh")
        new = n + np.arange(k)
        a, b = edges[:, 0], edges[:, 1]
        x = self.points[a] + s[:, None] * (self.points[b] - self.points[a])
        rows = self.cells[t]
        half_a = np.where(rows == b[e, None], new[e, None], rows)
        half_b = np.where(rows == a[e, None], new[e, None], rows)
        hints = None
        if at is None and self.placement is not None:
            at, hints = self.placement.split_points(self, edges, x)
        if at is not None:
            x = self._valid_split_points(x, np.asarray(at, dtype=np.float64), rows, e,
                                         half_a, half_b)  # fmt: skip
        self._append_vertices(x)
        if hints is not None and self.model_hint is not None:
            self.model_hint[new] = hints
        m, grown = self.m, self.m + len(t)
        region = np.concatenate([t, np.arange(m, grown), self.nbr[t].ravel()])
        origin = self.origin[t]
        if grown > self._cells.shape[0]:
            self._grow(grown)
        self._cells[t] = half_a
        self._cells[m:grown] = half_b
        self._origin[m:grown] = origin
        self.m = grown
        for name in ("facets", "lines"):
            self._split_elements(name, n, skey, order, a, b, new)
        self._patch(region)
        return new

    def _valid_split_points(self, chord, at, rows, e, half_a, half_b) -> np.ndarray:
        """``at`` where every half cell keeps EDIT_VOLUME_FRACTION of its cell's volume,
        ``chord`` elsewhere (``split_edges``)."""
        moved = np.flatnonzero(np.any(at != chord, axis=1))
        if not len(moved):
            return chord
        pts = np.vstack([self.points, at])
        whole = signed_volumes(self.points, rows)
        least = np.minimum(signed_volumes(pts, half_a), signed_volumes(pts, half_b))
        bad = np.zeros(len(at), dtype=bool)
        np.logical_or.at(bad, e, least <= EDIT_VOLUME_FRACTION * whole)
        bad &= np.any(at != chord, axis=1)
        self.split_fallbacks += int(bad.sum())
        return np.where(bad[:, None], chord, at)

    def _split_elements(self, name: str, n: int, skey, order, a, b, new) -> None:
        """``split_edges`` for the elements ``name`` ("facets" or "lines"): each one on a
        split edge ab becomes two, a..new (its row) and new..b (appended, its origin),
        in its stored orientation. A new vertex on a line element is pinned, as the
        line's vertices are."""
        rows_all = getattr(self, name)
        if not len(rows_all):
            return
        fh = self._edge_hits(rows_all, n, skey, order).max(axis=1)
        ft = np.flatnonzero(fh >= 0)
        if not len(ft):
            return
        fe = fh[ft]
        rows = rows_all[ft]
        rows_all[ft] = np.where(rows == b[fe, None], new[fe, None], rows)
        extra = np.where(rows == a[fe, None], new[fe, None], rows)
        origin = getattr(self, name[:-1] + "_origin")
        setattr(self, name, np.vstack([rows_all, extra]))
        setattr(self, name[:-1] + "_origin", np.concatenate([origin, origin[ft]]))
        setattr(self, name + "_edited", True)
        if name == "lines":
            self.pinned[new[fe]] = True

    def collapse_edges(
        self, candidates: np.ndarray, metric: np.ndarray, lmax: float, floor_shape: float = 0.0
    ) -> int:
        """Remove vertex b of each candidate (K, 2) = (b, a), in order, by merging it into
        a, where that is allowed (``odtmesh.remesh.refine``: no cell inverted or flatter than
        EDIT_VOLUME_FRACTION of b's star's mean, no new edge longer than ``lmax`` in
        ``metric`` (N, d, d) or (1, d, d), no cell's shape in it below min(``floor_shape``,
        the star's worst before): triangles the sine of the smallest angle, tetrahedra
        the mean ratio (``shape.tet_mean_ratio``), b not pinned, on constrained facets only
        along one straight line or plane between the same two materials, so no boundary
        or interface moves); the collapses of one call touch disjoint stars. Line/face
        elements on ab go, the others of b take a. Returns the number of vertices
        removed."""
        return self.collapse_edges_detail(candidates, metric, lmax, floor_shape)[0]

    def collapse_edges_detail(
        self, candidates: np.ndarray, metric: np.ndarray, lmax: float, floor_shape: float = 0.0
    ) -> tuple[int, np.ndarray, np.ndarray]:
        """``collapse_edges``, and which candidates b's star itself refused (K,) (they are
        refused again while b's star stays as it is) and which vertices' stars changed
        (N,): (vertices removed, refused, changed)."""
        cand = np.ascontiguousarray(candidates, dtype=np.int64).reshape(-1, 2)
        changed = np.zeros(len(self.points), dtype=bool)
        if not len(cand):
            return 0, np.zeros(0, dtype=bool), changed
        st = self.star()
        mets = np.ascontiguousarray(metric, dtype=np.float64)
        dead, into, refused, changed = refine.collapse_pass(
            self.points, self.cells, self.nbr, self.cons, self.labels, st.ptr, st.inc_t,
            self.pinned, mets, cand, float(lmax), EDIT_VOLUME_FRACTION, FLAT, float(floor_shape),
            self._curved_targets(cand[:, 0]),
        )  # fmt: skip
        gone = np.flatnonzero(into >= 0)
        if not len(gone):
            return 0, refused, changed
        # the cells that held a removed vertex (its star before) and their neighbours
        held = st.inc_t[star_entries(st.ptr, gone)[1]]
        region = np.concatenate([held, self.nbr[held].ravel()])
        for name in ("facets", "lines"):
            f = getattr(self, name)
            if not len(f):
                continue
            on_edge = np.zeros(len(f), dtype=bool)
            for j in range(f.shape[1]):
                to = into[f[:, j]]
                on_edge |= (to >= 0) & (f == to[:, None]).any(axis=1)
            moved = (into[f] >= 0).any(axis=1)
            if moved.any():
                f = np.where(into[f] >= 0, into[f], f)
                origin = getattr(self, name[:-1] + "_origin")
                setattr(self, name, f[~on_edge])
                setattr(self, name[:-1] + "_origin", origin[~on_edge])
                setattr(self, name + "_edited", True)
        m, renumber = drop_cells(self._cells, self._nbr, self._cons, self._origin, self.m, dead)
        self.m = int(m)
        self.alive[gone] = False
        self.moving[gone] = False
        self.col[gone] = -1
        self._patch(renumber[region[region >= 0]])
        return int(len(gone)), refused, changed

    def removable(self) -> np.ndarray:
        """(N,) whether each vertex could be removed by a collapse: in use, not pinned,
        and on no constrained facet or inside one straight or flat piece of them."""
        st = self.star()
        return refine.removable(self.points, self.cells, self.nbr, self.cons, self.labels,
                                st.ptr, st.inc_t, self.pinned, FLAT,
                                self._curved_targets())  # fmt: skip

    def _curved_targets(self, among: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) the curve neighbours each vertex on a curved piece (of ``among``, None:
        all) may collapse into (``placement.collapse_targets``; -1: none), or (0, 2)
        without a placement."""
        if self.placement is None:
            return np.zeros((0, 2), dtype=np.int64)
        out = self.placement.collapse_targets(self, among)
        return np.ascontiguousarray(out, dtype=np.int64)

    def drop_removed(self) -> None:
        """Renumber the vertices without those collapses removed (the working numbering
        otherwise kept; ``vertex_origin`` follows)."""
        keep = np.flatnonzero(self.alive)
        if len(keep) == len(self.points):
            return
        new = np.full(len(self.points), -1, dtype=np.int64)
        new[keep] = np.arange(len(keep))
        for name in self._vertex_names():
            setattr(self, name, getattr(self, name)[keep])
        self._cells[: self.m] = new[self.cells]
        self.facets, self.lines = new[self.facets], new[self.lines]
        self.pending = np.zeros((0, 2), dtype=np.int64)
        self._star = None

    def reorder(self) -> np.ndarray:
        """Renumber the vertices along the space-filling curve and the cells by their
        lowest vertex, as at construction (refinement appends both at the end, away from
        their neighbours in memory); ``vertex_origin``, the cells' origins, neighbours,
        constraints, facets and colours follow. Returns the permutation: new vertex i is
        old vertex perm[i]."""
        m = self.m
        perm, inv, cperm, cells, nbr = _numbering(self.points, self.cells, self.nbr)
        for name in self._vertex_names():
            setattr(self, name, getattr(self, name)[perm])
        self._nbr[:m] = nbr
        self._cons[:m] = self.cons[cperm]
        self._set_cells(cells, self.origin[cperm])
        self.facets, self.lines = inv[self.facets], inv[self.lines]
        self.pending = inv[self.pending]
        self._star = None
        return perm

    def star_of(self, v: int) -> np.ndarray:
        """The cells of vertex v."""
        st = self.star()
        return st.inc_t[st.ptr[v] : st.ptr[v + 1]]

    def _append_vertices(self, x: np.ndarray) -> None:
        k = len(x)
        self.points = np.vstack([self.points, x])
        self.vertex_origin = np.concatenate([self.vertex_origin, np.full(k, -1)])
        self.alive = np.concatenate([self.alive, np.ones(k, dtype=bool)])
        extra = (("model_hint", -1), ("model_fixed", False)) if self.model_hint is not None else ()
        for name, fill in (("pinned", False), ("moving", False), ("col", -1), *extra):
            a = getattr(self, name)
            setattr(self, name, np.concatenate([a, np.full(k, fill, dtype=a.dtype)]))

    # -- validation -------------------------------------------------------------------
    def check(self) -> None:
        """Raise AssertionError unless the mesh is valid and every kept structure equals
        its rebuild from scratch: positive volumes; manifold (no facet in three cells);
        neighbours and constraints; the incidence; dead vertices in no cell."""
        cells = self.cells
        n = len(self.points)
        _require(bool((signed_volumes(self.points, cells) > 0).all()), "a cell is not positive")
        _require(self.alive[cells].all(), "a cell holds a removed vertex")
        nbr, bt, _ = facet_neighbours(cells, n)
        _require(bt < 0, "non-manifold")
        _require(np.array_equal(nbr, self.nbr), "neighbours differ from a rebuild")
        cons = constrained_facets(cells, nbr, self.labels, self.facets)
        _require(np.array_equal(cons, self.cons), "constraints differ from a rebuild")
        if self._star is not None:
            fresh = incidence(cells, n)
            same = all(np.array_equal(x, y) for x, y in zip(fresh, vars(self._star).values()))
            _require(same, "the incidence differs from a rebuild")
        if len(self.facets):
            keys = set(facet_keys(cell_facets(cells)).tolist())
            _require(set(facet_keys(self.facets).tolist()) <= keys, "an element is no facet")
        if len(self.lines):
            edges, _ = self.edges()
            _require(set(facet_keys(self.lines).tolist()) <= set(facet_keys(edges).tolist()),
                     "a line element is no edge")  # fmt: skip


def _local_pairs(c: int) -> tuple[np.ndarray, np.ndarray]:
    """The local vertex pairs (i, j), i < j, of a row of c vertices: its edges."""
    i, j = zip(*itertools.combinations(range(c), 2))
    return np.array(i), np.array(j)


def _require(ok: bool, what: str) -> None:
    """``check``'s test (kept under ``python -O``, unlike an assert)."""
    if not ok:
        raise AssertionError(what)
