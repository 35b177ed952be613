"""The Mesh value: points, positively oriented simplices, and what constrains them."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from odtmesh.errors import MeshError
from odtmesh.kernels import simplex, topology
from odtmesh.kernels.geometry import edge_keys, facet_keys, reoriented


def _frozen(a: np.ndarray) -> np.ndarray:
    """A read-only view of a private copy of ``a``."""
    return _read_only(np.array(a, copy=True))


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (``_readable`` gives ``a`` back)."""
    view: np.ndarray = a.view()
    view.flags.writeable = False
    return view


def _readable(a: np.ndarray) -> np.ndarray:
    """The writable array behind a ``_frozen`` view, for kernels that only read it: the
    compiled kernels are built for writable arrays, and a read-only argument would
    compile a second copy of each of them (seconds on a first run)."""
    base = a.base
    if isinstance(base, np.ndarray) and base.flags.writeable and base.shape == a.shape:
        return base
    return a


@dataclass(frozen=True, eq=False)
class Mesh:
    """A simplicial mesh: ``points`` (N, d) float64 and ``cells`` (M, d+1) indices.

    Construction validates and normalises: cells are reoriented to positive volume;
    degenerate (zero-volume) cells, duplicate vertices, non-finite coordinates, indices
    out of range, non-manifold and folded (overlapping) meshes are refused with a
    MeshError. Arrays are read-only; updates return new meshes (``with_points``,
    ``with_cells``).

    ``labels`` (M,) integer material label per cell: a facet between cells of different
    labels is a material interface. ``pinned`` (N,) marks vertices that must not move
    (for example vertices of other cell blocks). ``constrained`` (K, 2) lists edges that
    must never be flipped away; for tetrahedra (K, 3) faces. ``source`` is what
    ``odtmesh.write`` needs to write the mesh back with everything it did not touch;
    None for meshes built from arrays.
    ``origin`` (M,), when the cells are no longer the source's one for one (tetrahedral
    flips add and remove cells): the source cell whose data each cell carries.
    ``constrained_origin`` (K,), when boundary transitions edited the constrained edges:
    the row of the source's constrained edges whose line element each one is.
    ``keep_topology``: a reason why smoothing must not flip (None: it may).
    ``point_origin`` (N,), when adaptation changed the vertices: the source point each
    point is (-1 for a new one, whose point data ``odtmesh.write`` interpolates).
    ``line_elements`` (L, 2), for tetrahedra: the line elements (curves) of the source,
    whose vertices are pinned; adaptation splits them with their edge, and
    ``line_elements_origin`` (L,) is then the source's row of each.
    """

    points: np.ndarray
    cells: np.ndarray
    labels: np.ndarray | None = None
    pinned: np.ndarray | None = None
    constrained: np.ndarray | None = None
    #: where the mesh was read from (``odtmesh.io.core.Source``, which the writer needs to
    #: put it back), or None; typed Any so that the value does not depend on the reader
    source: Any = field(default=None, repr=False)
    origin: np.ndarray | None = field(default=None, repr=False)
    constrained_origin: np.ndarray | None = field(default=None, repr=False)
    #: why flips and boundary transitions must keep the connectivity (higher-order
    #: cells, whose other nodes sit on the edges), or None
    keep_topology: str | None = field(default=None, repr=False)
    point_origin: np.ndarray | None = field(default=None, repr=False)
    line_elements: np.ndarray | None = field(default=None, repr=False)
    line_elements_origin: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        cells = np.asarray(self.cells)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise MeshError(f"points must be an (N, 2) or (N, 3) array, got shape {pts.shape}")
        d = pts.shape[1]
        if cells.ndim != 2 or cells.shape[1] != d + 1:
            raise MeshError(
                f"cells must be an (M, {d + 1}) array for {d}D points, got shape {cells.shape}"
            )
        if len(cells) == 0:
            raise MeshError("the mesh has no cells")
        if not np.issubdtype(cells.dtype, np.integer):
            raise MeshError(f"cell indices must be integers, got {cells.dtype}")
        lo, hi = int(cells.min()), int(cells.max())
        if lo < 0 or hi >= len(pts):
            bad = lo if lo < 0 else hi
            raise MeshError(f"cell refers to point {bad}, but there are {len(pts)} points")
        srt = np.sort(cells, axis=1)
        rep = np.flatnonzero(np.any(srt[:, 1:] == srt[:, :-1], axis=1))
        if rep.size:
            raise MeshError(
                f"{rep.size} cell(s) repeat a vertex, e.g. cell {rep[0]}: {cells[rep[0]].tolist()}"
            )
        used = np.flatnonzero(np.bincount(cells.ravel(), minlength=len(pts)))
        bad = used[~np.all(np.isfinite(pts[used]), axis=1)]
        if bad.size:
            raise MeshError(
                f"{bad.size} point(s) have NaN or infinite coordinates, e.g. point {bad[0]}"
            )
        _check_duplicates(pts, used)
        # the mesh's own copies, made once (at 10^6 vertices each copy of the cells is
        # 48 MB), then read-only views of them
        pts = np.array(pts, dtype=np.float64, order="C")
        cells = np.array(cells, dtype=np.int64, order="C")
        vol = simplex.signed_volumes(pts, cells)
        extent = float(np.ptp(pts[used], axis=0).max())
        tiny = np.abs(vol) <= 1e-14 * max(extent, np.finfo(float).tiny) ** d
        if np.any(tiny):
            i = np.flatnonzero(tiny)
            raise MeshError(
                f"{i.size} degenerate cell(s) with zero {'area' if d == 2 else 'volume'}, "
                f"e.g. cell {i[0]}: {cells[i[0]].tolist()}"
            )
        cells = reoriented(cells, vol)  # a copy only where some cell is reversed
        del vol
        for name in ("labels", "pinned", "constrained", "origin", "line_elements"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _frozen(v))
        if self.labels is not None and self.labels.shape != (len(cells),):
            raise MeshError(f"labels must have shape ({len(cells)},), got {self.labels.shape}")
        if self.origin is not None and self.origin.shape != (len(cells),):
            raise MeshError(f"origin must have shape ({len(cells)},), got {self.origin.shape}")
        if self.pinned is not None and self.pinned.shape != (len(pts),):
            raise MeshError(f"pinned must have shape ({len(pts)},), got {self.pinned.shape}")
        object.__setattr__(self, "points", _read_only(pts))
        object.__setattr__(self, "cells", _read_only(cells))
        _check_folds(_readable(self.points), _readable(self.cells), _readable(self.neighbours))

    @classmethod
    def _trusted(
        cls,
        template: Mesh,
        points: np.ndarray,
        cells: np.ndarray,
        origin: np.ndarray | None = None,
        constrained: tuple[np.ndarray, np.ndarray] | None = None,
        point_origin: np.ndarray | None = None,
        lines: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Mesh:
        """A mesh like ``template`` with new arrays known to be valid (no checks).

        ``origin``: the template's cell each new cell comes from (None: one for one).
        ``constrained``: new constrained edges and the template's row each comes from.
        ``point_origin``: the template's point each point is, -1 for new points (None:
        the template's points, one for one). ``lines``: new line elements and the
        template's row each comes from."""
        m = object.__new__(cls)
        for name in ("pinned", "constrained", "source", "constrained_origin", "keep_topology",
                     "point_origin", "line_elements", "line_elements_origin"):  # fmt: skip
            object.__setattr__(m, name, getattr(template, name))
        if point_origin is not None:
            po = np.asarray(point_origin, dtype=np.int64)
            if template.point_origin is not None:
                po = np.where(po >= 0, np.asarray(template.point_origin)[np.maximum(po, 0)], -1)
            if template.pinned is not None:
                pin = np.asarray(template.pinned)[np.maximum(point_origin, 0)] & (point_origin >= 0)
                object.__setattr__(m, "pinned", _frozen(pin))
            object.__setattr__(m, "point_origin", _frozen(po))
        for name, given in (("constrained", constrained), ("line_elements", lines)):
            if given is not None:  # new elements, the template's row each comes from
                edges, rows = given
                before = getattr(template, name + "_origin")
                if before is not None:
                    rows = np.asarray(before)[rows]
                object.__setattr__(m, name, _frozen(edges))
                object.__setattr__(m, name + "_origin", _frozen(rows))
        labels = template.labels
        if origin is not None:
            origin = np.asarray(origin)
            if labels is not None:
                labels = _frozen(np.asarray(labels)[origin])
            if template.origin is not None:
                origin = np.asarray(template.origin)[origin]
            origin = _frozen(origin)
        else:
            origin = template.origin
        object.__setattr__(m, "labels", labels)
        object.__setattr__(m, "origin", origin)
        object.__setattr__(m, "points", _frozen(points))
        object.__setattr__(m, "cells", _frozen(cells))
        return m

    def with_pinned(self, pinned: np.ndarray) -> Mesh:
        """The same mesh (sharing its arrays) with the vertices ``pinned`` (N,) bool
        also pinned."""
        m = object.__new__(Mesh)
        m.__dict__.update(self.__dict__)  # the fields and the cached neighbours
        pin = np.asarray(pinned, dtype=bool)
        if self.pinned is not None:
            pin = pin | np.asarray(self.pinned)
        object.__setattr__(m, "pinned", _frozen(pin))
        return m

    @property
    def dim(self) -> int:
        return int(self.points.shape[1])

    def with_points(self, points: np.ndarray) -> Mesh:
        """The same mesh with new point coordinates (validated)."""
        return replace(self, points=points)

    def with_cells(self, cells: np.ndarray) -> Mesh:
        """The same points with new cells (validated); labels and origin must still fit."""
        return replace(self, cells=cells)

    #: what the mesh derives from its arrays and keeps once asked for (cached)
    DERIVED = ("volumes", "neighbours", "constrained_facets", "fixed")

    def forget_derived(self) -> None:
        """Let go of the derived arrays (``DERIVED``), computed again when next asked
        for: a run that has its own copies of them frees their memory (at 10^6 vertices
        the neighbours alone are 48 MB in 2D). The mesh itself does not change."""
        for name in self.DERIVED:
            self.__dict__.pop(name, None)

    @cached_property
    def volumes(self) -> np.ndarray:
        v = simplex.signed_volumes(_readable(self.points), _readable(self.cells))
        return _read_only(v)

    @cached_property
    def neighbours(self) -> np.ndarray:
        """(M, d+1) neighbour across local facet k (opposite local vertex k), -1 if none."""
        n, bt, bk = topology.facet_neighbours(_readable(self.cells), len(self.points))
        if bt >= 0:
            verts = tuple(int(v) for j, v in enumerate(self.cells[bt]) if j != bk)
            what = "edge" if self.cells.shape[1] == 3 else "face"
            raise MeshError(
                f"non-manifold mesh: the {what} {verts} is shared by three or more cells"
            )
        return _read_only(n)

    @cached_property
    def constrained_facets(self) -> np.ndarray:
        """(M, d+1) bool: facet is on the boundary, a material interface or a constrained edge."""
        return constrained_facets(self.cells, self.neighbours, self.labels, self.constrained)

    @cached_property
    def fixed(self) -> np.ndarray:
        """(N,) bool: vertices that do not move (boundary, interfaces, pinned, unused)."""
        fixed = fixed_vertices(len(self.points), self.cells, self.constrained_facets, self.pinned)
        return _read_only(fixed)


def fixed_vertices(
    n: int, cells: np.ndarray, cons: np.ndarray, pinned: np.ndarray | None
) -> np.ndarray:
    """(n,) bool: the vertices of a constrained facet (``cons`` (M, d+1), facet k opposite
    local vertex k), the ``pinned`` ones, and those in no cell."""
    fixed = np.ones(n, dtype=bool)
    fixed[cells.ravel()] = False
    c = cells.shape[1]
    for k in range(c):
        for j in range(c):
            if j != k:
                fixed[cells[cons[:, k], j]] = True
    if pinned is not None:
        fixed |= pinned
    return fixed


def constrained_facets(
    cells: np.ndarray,
    nbr: np.ndarray,
    labels: np.ndarray | None,
    constrained: np.ndarray | None,
    rows: np.ndarray | None = None,
) -> np.ndarray:
    """Facets that are on the boundary, on a material interface, or constrained edges;
    with ``rows`` (cell indices) those of these cells only, one row each."""
    own = labels
    if rows is not None:
        cells, nbr = cells[rows], nbr[rows]
        own = labels[rows] if labels is not None else None
    cf = nbr < 0
    if labels is not None and len(labels) and labels.min() != labels.max():
        # a column at a time: (M, d+1) index arrays are several times the labels' size
        for k in range(nbr.shape[1]):
            nk = nbr[:, k]
            cf[:, k] |= (nk >= 0) & (labels[np.maximum(nk, 0)] != own)
    if constrained is not None and len(constrained) and cells.shape[1] == 3:
        n = int(max(cells.max(), constrained.max())) + 1
        ce = np.asarray(constrained, dtype=np.int64)
        ckey = np.unique(edge_keys(ce[:, 0], ce[:, 1], n))
        for k in range(3):
            cf[:, k] |= np.isin(edge_keys(cells[:, (k + 1) % 3], cells[:, (k + 2) % 3], n), ckey)
    if constrained is not None and len(constrained) and cells.shape[1] == 4:
        ckey = facet_keys(constrained)
        for k in range(4):
            cf[:, k] |= np.isin(facet_keys(np.delete(cells, k, axis=1)), ckey)
    return cf


def _check_duplicates(pts: np.ndarray, used: np.ndarray) -> None:
    p = pts[used]
    order = np.lexsort(p.T[::-1])
    same = np.all(p[order][1:] == p[order][:-1], axis=1)
    if np.any(same):
        i = int(np.flatnonzero(same)[0])
        a, b = sorted((int(used[order[i]]), int(used[order[i + 1]])))
        raise MeshError(
            f"{int(same.sum())} duplicate point(s) used by cells, e.g. points {a} and {b} "
            f"at {p[order[i]].tolist()}; merge them first"
        )


def _check_folds(points: np.ndarray, cells: np.ndarray, nbr: np.ndarray) -> None:
    """Two positively oriented cells sharing a facet must lie on opposite sides of it."""
    t, u = simplex.first_fold(points, cells, nbr)
    if t >= 0:
        what = "edge" if cells.shape[1] == 3 else "face"
        raise MeshError(
            f"the mesh folds over itself: cells {t} and {u} overlap across a shared {what}"
        )
