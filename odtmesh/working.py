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
``split_edge``, ``collapse_edge``, ``replace_cells`` (the boundary transitions). Cells
live in rows with spare capacity after them (``cells`` is a view of the first ``m``
rows); each operation keeps ``nbr``, ``cons``, ``origin`` and ``facets`` consistent and
marks what must be recoloured. ``check`` validates everything against a rebuild from
scratch (tests call it after random sequences of operations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import flips, flips3d
from .geometry import facet_keys, spatial_order
from .mesh import Mesh, constrained_facets, fixed_vertices
from .simplex import signed_volumes
from .topology import (
    class_order,
    facet_neighbours,
    greedy_colouring,
    incidence,
    repair_colouring,
)

#: a split or collapse must leave every changed cell at least this fraction of the mean
#: volume of the cells it changes (so none is inverted or flattened)
MIN_VOLUME_FRACTION = 0.01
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


class WorkingMesh:
    """A mutable simplicial mesh in a working numbering (see the module docstring)."""

    def __init__(self, mesh: Mesh) -> None:
        pts = np.asarray(mesh.points, dtype=np.float64)
        n = len(pts)
        perm = spatial_order(pts)
        inv = np.empty(n, dtype=np.int64)
        inv[perm] = np.arange(n)
        cells = inv[mesh.cells]
        cperm = np.argsort(cells.min(axis=1), kind="stable")
        cinv = np.empty(len(cells), dtype=np.int64)
        cinv[cperm] = np.arange(len(cells))
        m = len(cells)
        self.points_in = n
        self.cells_in = m
        self.points = pts[perm]
        self.vertex_origin = perm.astype(np.int64)
        self.alive = np.ones(n, dtype=bool)
        self.labels_in = None if mesh.labels is None else np.asarray(mesh.labels)
        self.pinned = (
            np.zeros(n, dtype=bool) if mesh.pinned is None else np.asarray(mesh.pinned)[perm]
        )
        nb = np.asarray(mesh.neighbours)[cperm]
        rows = m + m // 4 + 64
        c = cells.shape[1]
        self._cells = np.empty((rows, c), dtype=np.int64)
        self._nbr = np.full((rows, c), -1, dtype=np.int64)
        self._cons = np.ones((rows, c), dtype=np.bool_)
        self._origin = np.full(rows, -1, dtype=np.int64)
        self._cells[:m] = cells[cperm]
        self._nbr[:m] = np.where(nb >= 0, cinv[np.maximum(nb, 0)], -1)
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
        #: vertices that may move (set by the driver: the free ones and the sliders)
        self.moving = np.zeros(n, dtype=bool)
        self.col = np.full(n, -1, dtype=np.int64)
        #: vertex pairs joined by new edges since the colouring was last repaired
        self.pending = np.zeros((0, 2), dtype=np.int64)
        self._star: Star | None = None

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

    def _changed(self, pairs: np.ndarray | None = None) -> None:
        """The topology changed: drop the incidence; ``pairs`` are the vertex pairs of new
        edges, whose ends the colouring must keep apart."""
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
        cells = perm[self.cells[order]]
        origin = self.origin[order]
        if len(origin) == self.cells_in and np.array_equal(origin, np.arange(self.cells_in)):
            origin = None
        return points, cells, origin

    def compact(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Points, cells, cell origin and vertex origin (-1: a new vertex) with the
        surviving input vertices first, in the input's order, then the new ones."""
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
    ) -> int:
        """One pass of flips by the interpolation error of f (Lawson edge flips for
        triangles, ``odtmesh.flips``; 2-3, 3-2 and 4-4 flips for tetrahedra,
        ``odtmesh.flips3d``), each kept by the angle guard (``guard_h``, ``floor_cos``).
        Returns the number of flips."""
        f = (hessians, values, convex)
        if self.cells.shape[1] == 3:
            n, made = flips.lawson(self.points, (self.cells, self.nbr, self.cons), f, guard_h,
                                   floor_cos, max_flips)  # fmt: skip
        else:
            arrays, m, n, made, _ = flips3d.flip(
                self.points, self.capacity(), self.m, f, flips3d.ERROR, floor_cos, 0.0,
                np.zeros(0, dtype=np.int64), max_flips,
            )  # fmt: skip
            self._adopt(arrays, int(m))
        if n:
            self._changed(made)
        return int(n)

    def _adopt(self, arrays: tuple[np.ndarray, ...], m: int) -> None:
        """Take the (possibly reallocated) cell arrays a compiled operation returned."""
        self._cells, self._nbr, self._cons, self._origin = arrays
        self.m = m

    def capacity(self) -> tuple[np.ndarray, ...]:
        """(cells, nbr, cons, origin) with their spare rows, for compiled operations that
        add cells (``flips3d.flip``, ``odtmesh.slivers``); their results come back by
        ``adopt``."""
        return (self._cells, self._nbr, self._cons, self._origin)

    def adopt(self, arrays: tuple[np.ndarray, ...], m: int, made: np.ndarray) -> None:
        """The cell arrays after a compiled operation, and the new edges it made."""
        self._adopt(arrays, m)
        if len(made):
            self._changed(made)

    # -- edge split and collapse -----------------------------------------------------
    def edge_cells(self, a: int, b: int) -> np.ndarray:
        """The cells that hold both a and b."""
        st = self.star()
        ta = st.inc_t[st.ptr[a] : st.ptr[a + 1]]
        return ta[(self.cells[ta] == b).any(axis=1)]

    def split_edge(self, a: int, b: int, s: float = 0.5) -> int:
        """Split the edge ab at a + s (b - a): every cell holding ab becomes two, both with
        its input cell (so its label and cell data); a constrained facet on ab becomes
        two, and so does its line/face element. Returns the new vertex, or -1 if ab is no
        edge or s is not within [MIN_VOLUME_FRACTION, 1 - MIN_VOLUME_FRACTION] (a new
        cell would be flat)."""
        ts = self.edge_cells(a, b)
        if not len(ts) or not MIN_VOLUME_FRACTION <= s <= 1.0 - MIN_VOLUME_FRACTION:
            return -1
        v = self._add_vertex(self.points[a] + s * (self.points[b] - self.points[a]))
        m0 = self.m
        if m0 + len(ts) > self._cells.shape[0]:
            self._grow(m0 + len(ts))
        outer = np.setdiff1d(self.nbr[ts].ravel(), ts)
        for j, t in enumerate(ts):
            u = m0 + j
            self._cells[u] = self._cells[t]
            self._cells[u][self._cells[u] == a] = v  # b's half
            self._cells[t][self._cells[t] == b] = v  # a's half
            self._origin[u] = self._origin[t]
        self.m = m0 + len(ts)
        new = np.concatenate([ts, np.arange(m0, self.m)])
        ef = self._element_rows(a, b)
        if len(ef):
            old = [tuple(int(q) for q in f) for f in self.facets[ef]]
            for f in old:
                a_half = tuple(v if q == b else q for q in f)
                b_half = tuple(v if q == a else q for q in f)
                self.replace_facets([f], [a_half, b_half])
        self._relink(new, outer[outer >= 0], removed=np.zeros(0, dtype=np.int64))
        self._changed(np.array([[v, int(q)] for q in np.unique(self.cells[new]) if q != v]))
        return v

    def collapse_edge(self, b: int, a: int) -> bool:
        """Remove vertex b by merging it into its neighbour a: the cells holding ab go, the
        other cells of b's star take a for b. Refused (False, nothing changed) when b is
        pinned or not a neighbour of a; when a cell would be inverted or flatter than
        MIN_VOLUME_FRACTION of the star's mean; when the result would not be a manifold
        (the link condition); and when b lies on constrained facets (boundary, interface,
        line/face elements) unless ab is on them too and they are one straight line (2D)
        or plane (3D) between the same two materials: so no boundary or interface moves,
        and each material's area or volume stays what it was."""
        if a == b or not (self.alive[a] and self.alive[b]) or self.pinned[b]:
            return False
        gone = self.edge_cells(a, b)
        if not len(gone):
            return False
        st = self.star()
        star_b = st.inc_t[st.ptr[b] : st.ptr[b + 1]]
        keep = np.setdiff1d(star_b, gone)
        if not self._collapse_keeps_constraints(a, b, star_b):
            return False
        if not self._link_condition(a, b):
            return False
        trial = self.cells[keep].copy()
        trial[trial == b] = a
        vol_old = signed_volumes(self.points, self.cells[star_b])
        floor = MIN_VOLUME_FRACTION * vol_old.sum() / len(star_b)
        if len(keep) and signed_volumes(self.points, trial).min() <= floor:
            return False
        outer = np.setdiff1d(self.nbr[star_b].ravel(), star_b)
        self._cells[keep] = trial
        # line/face elements: those on ab go, the others of b take a
        if len(self.facets):
            on_ab = self._element_rows(a, b)
            if len(on_ab):
                drop = np.ones(len(self.facets), dtype=bool)
                drop[on_ab] = False
                self.facets, self.facet_origin = self.facets[drop], self.facet_origin[drop]
                self.facets_edited = True
            if (self.facets == b).any():
                self.facets = np.where(self.facets == b, a, self.facets)
                self.facets_edited = True
        self._relink(keep, outer[outer >= 0], removed=gone)
        self._remove_cells(gone)
        self.alive[b] = False
        self.moving[b] = False
        self.col[b] = -1
        near = np.unique(self.cells[self.star_of(a)])
        self._changed(np.array([[a, int(q)] for q in near if q != a]))
        return True

    def star_of(self, v: int) -> np.ndarray:
        """The cells of vertex v."""
        st = self.star()
        return st.inc_t[st.ptr[v] : st.ptr[v + 1]]

    # -- helpers of split and collapse ------------------------------------------------
    def _add_vertex(self, x: np.ndarray) -> int:
        v = len(self.points)
        self.points = np.vstack([self.points, x[None]])
        self.vertex_origin = np.append(self.vertex_origin, -1)
        self.alive = np.append(self.alive, True)
        self.pinned = np.append(self.pinned, False)
        self.moving = np.append(self.moving, False)
        self.col = np.append(self.col, -1)
        return v

    def _element_rows(self, a: int, b: int) -> np.ndarray:
        """Rows of the line/face elements that hold both a and b."""
        if not len(self.facets):
            return np.zeros(0, dtype=np.int64)
        return np.flatnonzero((self.facets == a).any(axis=1) & (self.facets == b).any(axis=1))

    def _relink(self, changed: np.ndarray, outer: np.ndarray, removed: np.ndarray) -> None:
        """Neighbours and constraints of the facets of the ``changed`` cells, and of the
        ``outer`` cells' facets that faced a changed or ``removed`` cell: matched among
        these cells by their vertex sets (every cell that can share such a facet is
        among them)."""
        c = self.cells.shape[1]
        touched = set(changed.tolist()) | set(removed.tolist())
        todo = [(int(t), k) for t in changed for k in range(c)]
        todo += [(int(w), k) for w in outer for k in range(c) if int(self._nbr[w, k]) in touched]
        where: dict[tuple[int, ...], list[tuple[int, int]]] = {}
        for t in np.concatenate([changed, outer]).astype(np.int64):
            for k in range(c):
                key = tuple(sorted(int(q) for j, q in enumerate(self._cells[t]) if j != k))
                where.setdefault(key, []).append((int(t), k))
        elements = set(map(tuple, np.sort(self.facets, axis=1).tolist()))
        labels = self.labels_in
        for t, k in todo:
            key = tuple(sorted(int(q) for j, q in enumerate(self._cells[t]) if j != k))
            other = [e for e in where[key] if e != (t, k)]
            if len(other) > 1:
                raise AssertionError(f"non-manifold facet {key}")
            u = other[0][0] if other else -1
            self._nbr[t, k] = u
            cons = u < 0 or key in elements
            if labels is not None and u >= 0:
                cons |= bool(labels[self._origin[t]] != labels[self._origin[u]])
            self._cons[t, k] = cons
            if other:
                self._nbr[u, other[0][1]] = t
                self._cons[u, other[0][1]] = cons

    def _remove_cells(self, gone: np.ndarray) -> None:
        """Drop the rows ``gone``, filling them with the last rows (whose neighbours are
        told their new row)."""
        for t in sorted((int(g) for g in gone), reverse=True):
            last = self.m - 1
            if t != last:
                for name in ("_cells", "_nbr", "_cons", "_origin"):
                    a = getattr(self, name)
                    a[t] = a[last]
                for w in self._nbr[t]:
                    if w >= 0:
                        self._nbr[w][self._nbr[w] == last] = t
            self.m -= 1
        self._star = None

    def _collapse_keeps_constraints(self, a: int, b: int, star_b: np.ndarray) -> bool:
        """Whether merging b into a moves no constrained facet (see ``collapse_edge``)."""
        c = self.cells.shape[1]
        labels = self.labels
        facets, sides = [], set()
        on_ab = False
        for t in star_b:
            for k in range(c):
                if not self._cons[t, k] or self._cells[t, k] == b:
                    continue
                f = [int(q) for j, q in enumerate(self._cells[t]) if j != k]
                facets.append(f)
                u = self._nbr[t, k]
                la, lb = int(labels[t]), (-1 if u < 0 else int(labels[u]))
                sides.add((min(la, lb), max(la, lb)))
                on_ab |= a in f
        if not facets:
            return True  # b is interior: its star's union is what the fan from a covers
        if not on_ab or len(sides) > 1:
            return False
        pts = self.points[np.unique(np.array(facets))]
        centred = pts - pts.mean(axis=0)
        size = float(np.ptp(pts, axis=0).max())
        sv = np.linalg.svd(centred, compute_uv=False)
        return bool(sv[-1] <= FLAT * size * np.sqrt(len(pts)))

    def _link_condition(self, a: int, b: int) -> bool:
        """lk(a) ∩ lk(b) = lk(ab), boundary facets closed by a virtual vertex: the collapse
        keeps a manifold with the same boundary topology (Dey et al.)."""
        c = self.cells.shape[1]
        omega = -1

        def link(v: int) -> tuple[set, set]:
            verts, edges = set(), set()
            for t in self.star_of(v):
                face = [int(q) for q in self._cells[t] if q != v]
                verts.update(face)
                for i in range(len(face)):
                    for j in range(i + 1, len(face)):
                        edges.add(tuple(sorted((face[i], face[j]))))
                for k in range(c):
                    if self._nbr[t, k] < 0 and self._cells[t, k] != v:  # a boundary facet at v
                        rest = [int(q) for j, q in enumerate(self._cells[t]) if j != k and q != v]
                        verts.add(omega)
                        if c == 4:
                            edges.update((omega, q) for q in rest)
            return verts, edges

        va, ea = link(a)
        vb, eb = link(b)
        vab, eab = set(), set()
        for t in self.edge_cells(a, b):
            rest = [int(q) for q in self._cells[t] if q != a and q != b]
            vab.update(rest)
            if len(rest) == 2:
                eab.add(tuple(sorted(rest)))
            for k in range(c):
                if self._nbr[t, k] < 0 and self._cells[t, k] not in (a, b):
                    vab.add(omega)
                    if c == 4:
                        eab.update((omega, q) for q in rest if q != self._cells[t, k])
        if va & vb != vab:
            return False
        return c == 3 or (ea & eb) == eab

    # -- validation -------------------------------------------------------------------
    def check(self) -> None:
        """Raise AssertionError unless the mesh is valid and every kept structure equals
        its rebuild from scratch: positive volumes; manifold (no facet in three cells);
        neighbours and constraints; the incidence; dead vertices in no cell."""
        cells = self.cells
        n = len(self.points)
        _require((signed_volumes(self.points, cells) > 0).all(), "a cell is not positive")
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
            keys = set()
            c = cells.shape[1]
            for k in range(c):
                keys |= set(facet_keys(np.delete(cells, k, axis=1)).tolist())
            _require(set(facet_keys(self.facets).tolist()) <= keys, "an element is no facet")


def _require(ok: bool, what: str) -> None:
    """``check``'s test (kept under ``python -O``, unlike an assert)."""
    if not ok:
        raise AssertionError(what)
