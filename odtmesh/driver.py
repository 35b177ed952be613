"""The sweep loop: colour classes -> targets -> feasibility -> flips -> SweepRecord.

Gauss-Seidel as the paper means it: the free vertices are coloured so that no two of one
colour share a cell; the classes move one after another, each class at once (in
parallel, in the compiled sweep kernel). A vertex's move only changes the cells of its
own star, so within a class the exact error decreases of the moves add up, and odt1
never raises the error.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import flips, flips3d, kernels
from .boundary import CORNER_ANGLE, Curves, curves, slide
from .errors import OdtmeshError
from .geometry import angle_stats, spatial_order, volume_gradients
from .mesh import Mesh
from .metrics import HESSIAN_FLOOR, Density, Expression, Metric, iso, parse_density, parse_metric
from .slivers import SLIVER_TOLERANCE, remove_slivers
from .smoothers import Smoother, get
from .smoothers._sweep import sweep as sweep_kernel

#: a move may shrink a cell of the star to this fraction of the star's mean cell volume
#: and no further: targets that would invert or flatten a cell are pulled back
MIN_VOLUME_FRACTION = 0.01
#: steps along blocking constraints towards the projection (18) of an infeasible target
SLIDES = 3
#: cap on the flips of one Lawson pass, per cell. With one quadratic f each flip lowers
#: the error, so the pass ends by itself; with a metric that varies from quadrilateral to
#: quadrilateral there is no such global energy and flips could cycle
MAX_FLIPS_PER_CELL = 3


@dataclass(frozen=True)
class SweepRecord:
    """One row of the log. Sweep 0 is the input mesh."""

    sweep: int
    #: Q(T, f, 1), exact for quadratic f (Lemma 1 = Theorem 2)
    error: float
    #: vertices that moved in this sweep
    moved: int
    #: edge flips made after this sweep's moves
    flips: int
    min_angle: float
    max_angle: float
    #: wall time of the sweep (moves and flips)
    seconds: float
    #: boundary and interface vertices that slid along their curve (--free-boundary)
    boundary_moved: int = 0
    #: cells with an angle (3D: a dihedral angle) below geometry.SMALL_ANGLE (10 degrees)
    small_angles: int = 0
    #: boundary transitions (--free-boundary): vertices that left the boundary into the
    #: domain, and interior vertices that joined the boundary
    left_boundary: int = 0
    joined_boundary: int = 0
    #: "input" (sweep 0), "sweep", or "slivers" (the 3D sliver stage after the last sweep,
    #: in its own row with the last sweep's number; ``moved``: vertices it perturbed)
    stage: str = "sweep"

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class Result:
    """What ``smooth`` returns: the mesh, one record per sweep (0 = input), why it stopped."""

    mesh: Mesh
    records: list[SweepRecord]
    #: "sweeps" (all done), "converged" (nothing moved or flipped), "callback"
    stop_reason: str
    info: dict[str, Any] = field(default_factory=dict)
    #: the mesh that was smoothed
    input: Mesh | None = None


def smooth(
    mesh: Mesh,
    smoother: str | Smoother = "odt1",
    metric: Metric | str | None = None,
    sweeps: int = 10,
    swap: bool = True,
    callback: Callable[[SweepRecord], bool | None] | None = None,
    density: Density | str | None = None,
    hessian_floor: float = HESSIAN_FLOOR,
    lp: float | None = None,
    line_search: bool = False,
    free_boundary: bool = False,
    corner_angle: float = CORNER_ANGLE,
    pin: np.ndarray | None = None,
    slivers: bool | None = None,
    transitions: bool = True,
    sliver_tolerance: float = SLIVER_TOLERANCE,
    guard: bool = True,
) -> Result:
    """Smooth ``mesh`` by ``sweeps`` Gauss-Seidel sweeps of ``smoother``.

    ``smoother``: a registry name (``laplace``, ``cvt1``, ``cvt2``, ``odt1``, ``odt2``) or
    object. ``metric``: the function f (a Metric, a ``--metric`` spec string, or None for
    ``iso``); ``hessian_floor`` and ``lp`` make a variable Hessian usable (see
    ``odtmesh.metrics``). ``density``: rho for ``cvt2`` (a spec string or Density; None:
    |tau|^(-n/2), eq. 14). ``line_search``: for ``odt2`` with an ``expr:`` metric, choose
    each step by the true local L1 error. ``swap``: Lawson flips after every sweep.
    ``callback(record)`` is called for sweep 0 and after every sweep; returning False
    stops early. Boundary and interface vertices, and pinned vertices, do not move,
    unless ``free_boundary``: then curve vertices slide along the input's polyline, all
    but the corners (turning more than ``corner_angle`` degrees, junctions, and the
    vertices marked in the boolean array ``pin``); see ``odtmesh.boundary``. With
    ``transitions`` (and ``free_boundary``) vertices may also leave a straight boundary
    piece into the domain or join it (``odtmesh.transitions``).

    ``guard`` (default on): no move and no flip makes a cell's smallest angle smaller than
    min(the input's smallest angle, the cell's before): for triangles measured in the
    metric of f (the Hessians the moves use), for tetrahedra the dihedral angle; so the
    output's smallest angle is never below the input's. ``guard=False``: each vertex goes
    where its smoother's formula (and the feasibility rule) puts it.

    Tetrahedra: ``swap`` makes 2-3, 3-2 and 4-4 flips (``odtmesh.flips3d``); ``slivers`` (default:
    on in 3D with ``swap``; off with ``swap=False``, which asks for the moves alone) runs
    the sliver stage (``odtmesh.slivers``) after the last sweep, logged
    in its own record with stage "slivers"; its changes raise the error by at most
    ``sliver_tolerance`` (a fraction, default 0.01) of the error before it.
    """
    if isinstance(sweeps, bool) or not isinstance(sweeps, (int, np.integer)) or sweeps < 0:
        raise OdtmeshError(f"sweeps must be a whole number >= 0, got {sweeps!r}")
    sm = get(smoother) if isinstance(smoother, str) else smoother
    d = mesh.dim
    if metric is None:
        metric = iso(d)
    elif isinstance(metric, str):
        metric = parse_metric(metric, d, mesh, hessian_floor, lp)
    if metric.dim != d:
        raise OdtmeshError(f"the metric is {metric.dim}D but the mesh is {d}D")
    if isinstance(density, str):
        density = parse_density(density, mesh)
    if density is not None and sm.kind != kernels.CVT2:
        raise OdtmeshError(f"a density is used by cvt2 only, not by {sm.name}")
    if line_search and not (sm.name == "odt2" and isinstance(metric, Expression)):
        raise OdtmeshError("the line search needs -s odt2 and an expr: metric (a known f)")
    if mesh.keep_topology:  # e.g. higher-order cells: their nodes sit on the edges
        swap = transitions = slivers = False
    if slivers is None:  # the stage perturbs and flips: not for a moves-only run
        slivers = d == 3 and swap
    if slivers and d != 3:
        raise OdtmeshError("the sliver stage is for tetrahedral meshes")
    if not (isinstance(sliver_tolerance, (int, float)) and 0 <= sliver_tolerance < math.inf):
        raise OdtmeshError(f"the sliver tolerance must be >= 0, got {sliver_tolerance!r}")

    cv = surf = None
    if free_boundary:
        pinned = (
            np.zeros(len(mesh.points), dtype=bool) if mesh.pinned is None else np.array(mesh.pinned)
        )
        if pin is not None:
            pinned |= np.asarray(pin, dtype=bool)
        if d == 2:
            cv = curves(mesh, corner_angle, pinned)
        else:
            from .surface import constraints

            surf = constraints(mesh, pinned)
    state = _State(mesh, metric, density, line_search, cv, surf, guard)
    records = [state.record(0, 0, 0, 0.0, stage="input")]
    stop = "sweeps"
    if callback is not None and callback(records[0]) is False:
        return Result(
            mesh, records, "callback", dict(state.info(sm), keep_topology=mesh.keep_topology), mesh
        )
    for s in range(1, sweeps + 1):
        t0 = time.perf_counter()
        moved = state.sweep(sm)
        nflips = state.flip() if swap else 0
        left = joined = 0
        if cv is not None and transitions:
            left, joined = state.transitions()
        rec = state.record(s, moved, nflips, time.perf_counter() - t0, state.slid, left=left,
                           joined=joined)  # fmt: skip
        records.append(rec)
        if callback is not None and callback(rec) is False:
            stop = "callback"
            break
        if moved == 0 and nflips == 0 and left == 0 and joined == 0:
            stop = "converged"
            break
    if slivers and stop != "callback":
        t0 = time.perf_counter()
        moved, nflips = state.remove_slivers(float(sliver_tolerance))
        rec = state.record(
            records[-1].sweep, moved, nflips, time.perf_counter() - t0, stage="slivers"
        )
        records.append(rec)
        if callback is not None:
            callback(rec)
    out = Mesh._trusted(mesh, *state.arrays(), constrained=state.constrained_out())
    info = dict(state.info(sm), keep_topology=mesh.keep_topology)
    return Result(out, records, stop, info, mesh)


class _State:
    """Mutable working copy of a mesh during smoothing.

    Internally vertices are renumbered along a space-filling curve and cells sorted by
    their first vertex, for memory locality; ``arrays()`` maps back, so the caller sees
    the input's numbering and every cell in its own slot.
    """

    def __init__(
        self,
        mesh: Mesh,
        metric: Metric,
        density: Density | None = None,
        line_search: bool = False,
        cv: Curves | None = None,
        surf: tuple[np.ndarray, np.ndarray] | None = None,
        guard: bool = True,
    ) -> None:
        self.metric = metric
        self.slid = 0
        self.density = density
        self.line_search = line_search
        pts = np.asarray(mesh.points, dtype=np.float64)
        n = len(pts)
        self.perm = spatial_order(pts)
        inv = np.empty(n, dtype=np.int64)
        inv[self.perm] = np.arange(n)
        cells = inv[mesh.cells]
        self.cperm = np.argsort(cells.min(axis=1), kind="stable")
        cinv = np.empty(len(cells), dtype=np.int64)
        cinv[self.cperm] = np.arange(len(cells))
        self.points = pts[self.perm]
        self.cells = np.ascontiguousarray(cells[self.cperm])
        #: the input cell (row of mesh.cells) each working cell comes from
        self.origin = self.cperm.astype(np.int64)
        self.ncells = len(cells)
        nb = np.asarray(mesh.neighbours)[self.cperm]
        self.nbr = np.where(nb >= 0, cinv[np.maximum(nb, 0)], -1).astype(np.int64)
        self.cons = np.ascontiguousarray(np.asarray(mesh.constrained_facets)[self.cperm])
        self.free = np.ascontiguousarray(~np.asarray(mesh.fixed)[self.perm])
        self.labels_in = None if mesh.labels is None else np.asarray(mesh.labels)
        self.pinned_w = None if mesh.pinned is None else np.asarray(mesh.pinned)[self.perm]
        # the constrained (line-block) edges, and the input row each one is
        cons_in = mesh.constrained
        self.lines = (
            inv[np.asarray(cons_in, dtype=np.int64)] if cons_in is not None and len(cons_in)
            else np.zeros((0, 2), dtype=np.int64)
        )  # fmt: skip
        self.line_origin = np.arange(len(self.lines))
        self.lines_edited = False
        self.cv = cv.renumbered(inv, self.perm) if cv is not None else None
        self.moving = self.free.copy()
        if self.cv is not None:
            self.moving[self.cv.sliders] = True
        # 3D --free-boundary: boundary vertices moving in their plane or along their line
        self.ckind = np.zeros(0, dtype=np.int64)
        self.cdir = np.zeros((0, 3))
        if surf is not None:
            self.ckind = np.ascontiguousarray(surf[0][self.perm])
            self.cdir = np.ascontiguousarray(surf[1][self.perm])
            self.moving |= self.ckind > 0
        ptr, inc_t, _ = kernels.incidence(self.cells, n)
        self.col = kernels.greedy_colouring(self.cells, self.moving, ptr, inc_t)
        self.pending = np.zeros((0, 2), dtype=np.int64)
        self.colours = int(self.col.max() + 1) if self.free.any() else 0
        # the angle guard: no move or flip makes an angle (triangles: in the metric of f;
        # tetrahedra: a dihedral angle) smaller than the input's smallest (cosine 1: off)
        self.floor_cos = 1.0
        if guard:
            cos = kernels.cells_max_cos(self.points, self.cells, self.guard_metric())
            self.floor_cos = float(cos.max())

    def guard_metric(self) -> np.ndarray:
        """The Hessians (1, d, d) or (N, d, d) in which the angle guard measures triangle
        angles: the ones the moves use."""
        h = self.metric.vertex_hessians(self.points, self.cells, self.perm)
        return np.ascontiguousarray(h, dtype=np.float64)

    @property
    def labels_w(self) -> np.ndarray:
        """The material label of every working cell."""
        if self.labels_in is None:
            return np.zeros(len(self.cells), dtype=np.int64)
        return self.labels_in[self.origin]

    def lines_replace(self, old: list[tuple[int, int]], new: list[tuple[int, int]]) -> None:
        """Replace the constrained edges ``old`` (those that are) by ``new``: the first
        keeps its row (its line element's data), the others are dropped or appended with
        the first one's origin."""
        if not len(self.lines):
            return
        srt = np.sort(self.lines, axis=1)
        rows = [
            int(r[0]) for e in old if (r := np.flatnonzero((srt == sorted(e)).all(axis=1))).size
        ]
        if not rows:
            return
        first = rows[0]
        self.lines[first] = new[0]
        keep = np.ones(len(self.lines), dtype=bool)
        keep[rows[1:]] = False
        org = self.line_origin[first]
        self.lines = np.vstack([self.lines[keep], np.array(new[1:], dtype=np.int64).reshape(-1, 2)])
        self.line_origin = np.concatenate(
            [self.line_origin[keep], np.full(len(new) - 1, org, dtype=np.int64)]
        )
        self.lines_edited = True

    def rebuild_topology(self) -> None:
        """Neighbours, constrained facets, free vertices and colouring after the cells
        changed (boundary transitions)."""
        from .mesh import constrained_facets

        n = len(self.points)
        self.nbr, _, _ = kernels.facet_neighbours(self.cells, n)
        self.cons = np.ascontiguousarray(
            constrained_facets(self.cells, self.nbr, self.labels_w, self.lines)
        )
        fixed = np.ones(n, dtype=bool)
        fixed[self.cells.ravel()] = False
        for k in range(3):
            cf = self.cons[:, k]
            fixed[self.cells[cf, (k + 1) % 3]] = True
            fixed[self.cells[cf, (k + 2) % 3]] = True
        if self.pinned_w is not None:
            fixed |= self.pinned_w
        self.free = ~fixed
        self.moving = self.free.copy()
        if self.cv is not None:
            self.moving[self.cv.sliders] = True
        ptr, inc_t, _ = kernels.incidence(self.cells, n)
        self.col = kernels.greedy_colouring(self.cells, self.moving, ptr, inc_t)
        self.pending = np.zeros((0, 2), dtype=np.int64)

    def transitions(self) -> tuple[int, int]:
        """Boundary transitions (``odtmesh.transitions``): (left, joined)."""
        from . import transitions

        h = self.metric.vertex_hessians(self.points, self.cells, self.perm)
        return transitions.run(self, np.asarray(h, dtype=np.float64), MIN_VOLUME_FRACTION)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Points and cells in the input's numbering and cell order, and the input cell
        each cell comes from (None when the cells are still the input's, one for one)."""
        points = np.empty_like(self.points)
        points[self.perm] = self.points
        order = np.argsort(self.origin, kind="stable")
        cells = self.perm[self.cells[order]]
        origin = self.origin[order]
        if len(origin) == self.ncells and np.array_equal(origin, np.arange(self.ncells)):
            origin = None
        return points, cells, origin

    def constrained_out(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The constrained edges in the input's numbering and their input rows, if
        transitions edited them."""
        if not self.lines_edited:
            return None
        return self.perm[self.lines], self.line_origin

    def info(self, sm: Smoother) -> dict[str, Any]:
        return {
            "smoother": sm.name,
            "equation": sm.equation,
            "metric": self.metric.description,
            "flip_rule": self.metric.flip_rule,
            "error_kind": self.metric.error_kind,
            "density": self.density.spec if self.density is not None else None,
            "free_vertices": int(self.free.sum()),
            "boundary_sliders": int(
                len(self.cv.sliders) if self.cv is not None else (self.ckind > 0).sum()
            ),
            "colours": self.colours,
            "dimension": int(self.points.shape[1]),
            "cells": int(len(self.cells)),
        }

    def record(
        self,
        sweep: int,
        moved: int,
        nflips: int,
        seconds: float,
        slid: int = 0,
        stage: str = "sweep",
        left: int = 0,
        joined: int = 0,
    ) -> SweepRecord:
        lo, hi, small = angle_stats(self.points, self.cells)
        err = self.metric.error(self.points, self.cells, self.perm)
        return SweepRecord(
            sweep, err, moved, nflips, lo, hi, seconds, slid, small, left, joined, stage
        )

    def sweep(self, sm: Smoother) -> int:
        n, d = self.points.shape
        ptr, inc_t, inc_k = kernels.incidence(self.cells, n)
        if len(self.pending):
            kernels.repair_colouring(self.col, self.cells, self.moving, ptr, inc_t, self.pending)
            self.pending = np.zeros((0, 2), dtype=np.int64)
        col = self.col
        if self.cv is not None:
            col = col.copy()
            col[self.cv.sliders] = -1  # the kernel moves interior vertices only
        order, class_ptr = kernels.class_order(col)
        self.colours = max(self.colours, len(class_ptr) - 1)
        if sm.needs_ring and d == 3:
            aptr, adj = kernels.adjacency(self.cells, n, ptr, inc_t)
        else:
            aptr = adj = np.zeros(1, dtype=np.int64)
        h = self.guard_metric()
        hinv = np.linalg.inv(h)
        if self.density is not None:
            dens = self.density.cell_values(self.points, self.cells, self.perm)
        else:
            dens = np.zeros(0)
        args = (self.cells, ptr, inc_t, inc_k, order, class_ptr, sm.kind, h, hinv, np.eye(d),
                dens, aptr, adj, MIN_VOLUME_FRACTION, SLIDES, self.floor_cos, h, self.ckind,
                self.cdir)  # fmt: skip
        ncls = len(class_ptr) - 1
        self.slid = 0
        fn = self.metric.fn if self.line_search else None

        def interior(c: int) -> int:
            """Move colour class c of the interior vertices; return how many moved."""
            if fn is None:
                return int(sweep_kernel(self.points, *args, c, c + 1, True, np.zeros((0, 3))))
            verts = order[class_ptr[c] : class_ptr[c + 1]]
            out = np.empty((len(verts), 3))
            sweep_kernel(self.points, *args, c, c + 1, False, out)
            new = line_search(
                self.points, self.cells, ptr, inc_t, inc_k, verts, out[:, :d], fv, fn.values
            )
            # the guard held at the proposal, not necessarily along the way to it
            bad = ~kernels.guard_holds(self.points, self.cells, ptr, inc_t, h, verts, new,
                                       self.floor_cos)  # fmt: skip
            new[bad] = out[bad, :d]
            go = np.any(new != self.points[verts], axis=1)
            self.points[verts[go]] = new[go]
            fv[verts[go]] = fn.values(new[go])
            return int(go.sum())

        fv = fn.values(self.points) if fn is not None else None
        if self.cv is not None:
            scol = self.col[self.cv.sliders]
            moved = 0
            for c in range(int(self.col.max()) + 1):
                if c < ncls:
                    moved += interior(c)
                idx = np.flatnonzero(scol == c)
                slid = slide(self.points, self.cells, ptr, inc_t, inc_k, self.cv, idx, h,
                             MIN_VOLUME_FRACTION, self.floor_cos)  # fmt: skip
                if slid and fv is not None:
                    sv = self.cv.sliders[idx]
                    fv[sv] = fn.values(self.points[sv])
                self.slid += slid
            return moved + self.slid
        on = np.flatnonzero(self.ckind > 0)
        before = self.points[on].copy()
        if fn is None:
            moved = int(sweep_kernel(self.points, *args, 0, ncls, True, np.zeros((0, 3))))
        else:
            moved = sum(interior(c) for c in range(ncls))
        self.slid = int(np.any(self.points[on] != before, axis=1).sum())
        return moved

    def flip(self) -> int:
        fd = self.metric.flip_data(self.points, self.cells, self.perm)
        if self.cells.shape[1] == 4:
            cap, m = self._capacity()
            *cap, m, n, made, _ = flips3d.flip(
                self.points, *cap, m,
                np.ascontiguousarray(fd.hessians, dtype=np.float64),
                np.ascontiguousarray(fd.values, dtype=np.float64),
                np.ascontiguousarray(fd.convex), flips3d.ERROR, self.floor_cos, 0.0,
                np.zeros(0, dtype=np.int64), MAX_FLIPS_PER_CELL * m,
            )  # fmt: skip
            self._set_capacity(cap, m)
            if n:
                self.pending = np.concatenate([self.pending, made])
            return int(n)
        n, made = flips.lawson(
            self.points,
            self.cells,
            self.nbr,
            self.cons,
            np.ascontiguousarray(fd.hessians, dtype=np.float64),
            np.ascontiguousarray(fd.values, dtype=np.float64),
            np.ascontiguousarray(fd.convex),
            self.guard_metric(),
            self.floor_cos,
            MAX_FLIPS_PER_CELL * len(self.cells),
        )
        if n:
            self.pending = np.concatenate([self.pending, made])
        return int(n)

    def _capacity(self) -> tuple[list[np.ndarray], int]:
        """The 3D cell arrays with spare rows for the flips (made on first use), and the
        number of cells; self.cells and friends are views of their first rows."""
        m = len(self.cells)
        cap = getattr(self, "_cap", None)
        if cap is None or cap[0][:m].base is not self.cells.base or cap[0].shape[0] < m:
            rows = m + m // 4 + 64
            cap = [
                np.empty((rows, 4), dtype=np.int64),
                np.full((rows, 4), -1, dtype=np.int64),
                np.ones((rows, 4), dtype=np.bool_),
                np.full(rows, -1, dtype=np.int64),
            ]
            for a, v in zip(cap, (self.cells, self.nbr, self.cons, self.origin)):
                a[:m] = v
        return cap, m

    def _set_capacity(self, cap: list[np.ndarray], m: int) -> None:
        self._cap = cap
        self.cells, self.nbr, self.cons, self.origin = (a[:m] for a in cap)

    def remove_slivers(self, tolerance: float) -> tuple[int, int]:
        """The 3D sliver stage (``odtmesh.slivers``): (vertices perturbed, flips)."""
        fd = self.metric.flip_data(self.points, self.cells, self.perm)
        err = self.metric.error(self.points, self.cells, self.perm)
        cap, m = self._capacity()
        cap, m, nflips, moved, made, _ = remove_slivers(
            self.points, cap, m, self.free, fd, err, MIN_VOLUME_FRACTION,
            MAX_FLIPS_PER_CELL * m, tolerance,
        )  # fmt: skip
        self._set_capacity(cap, m)
        if len(made):
            self.pending = np.concatenate([self.pending, made])
        return moved, nflips


#: fractions of the step to the feasible ODT point tried by the line search
LINE_SEARCH_STEPS = (0.0, 0.125, 0.25, 0.5, 0.75, 1.0)
#: the quadrature of the line search's local error: composite Dunavant rule of this level
LINE_SEARCH_RULE = 1


def line_search(points, cells, ptr, inc_t, inc_k, verts, proposal, fv, f) -> np.ndarray:
    """For each vertex of a class, the point on the segment to its (feasible) proposal
    with the smallest true local error, the integral of |f - f_I| over its star (by
    quadrature), among LINE_SEARCH_STEPS. For convex f this is E(x) of docs/paper.md
    (correction 3) up to a constant; for other f, E(x) is a signed integral, not the
    error, so the error itself is used. The star's feasible set is convex, so the whole segment is
    feasible; s = 0 keeps the vertex."""
    from .quality import composite_rule

    c = cells.shape[1]
    lam, w = composite_rule(LINE_SEARCH_RULE, c - 1)
    owner, e = kernels.star_entries(ptr, verts)
    t, k = inc_t[e], inc_k[e]
    x = points[verts]
    facet_ids = cells[t[:, None], (k[:, None] + np.arange(1, c)) % c]
    facet = points[facet_ids]
    vol, grad = volume_gradients(x[owner], facet)
    best, best_e = x.copy(), np.full(len(verts), np.inf)
    for s in LINE_SEARCH_STEPS:
        y = x + s * (proposal - x)
        fy = f(y)
        vy = vol + np.einsum("pi,pi->p", grad, y[owner] - x[owner])
        q = lam[:, 0, None, None] * y[owner][None] + np.einsum("qj,pjd->qpd", lam[:, 1:], facet)
        fi = lam[:, 0, None] * fy[owner][None] + lam[:, 1:] @ fv[facet_ids].T
        fq = f(q.reshape(-1, q.shape[-1])).reshape(fi.shape)
        local = np.abs(fq - fi).T @ w * vy
        en = np.bincount(owner, weights=local, minlength=len(verts))
        better = en < best_e
        best[better], best_e[better] = y[better], en[better]
    return best
