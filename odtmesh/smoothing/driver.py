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
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from odtmesh.errors import MetricError, OdtmeshError
from odtmesh.kernels import feasibility, topology
from odtmesh.kernels.geometry import angle_stats
from odtmesh.mesh import Mesh
from odtmesh.metrics.tensors import (
    HESSIAN_FLOOR,
    Density,
    Expression,
    FlipData,
    Metric,
    iso,
    parse_density,
    parse_metric,
)
from odtmesh.remesh.working import WorkingMesh
from odtmesh.smoothers import Smoother, get
from odtmesh.smoothing import extensions
from odtmesh.smoothing.boundary import CORNER_ANGLE
from odtmesh.smoothing.slivers import SLIVER_TOLERANCE

if TYPE_CHECKING:
    from odtmesh.metrics.expr import Function

#: a move may shrink a cell of the star to this fraction of the star's mean cell volume
#: and no further: targets that would invert or flatten a cell are pulled back
MOVE_VOLUME_FRACTION = 0.01
#: steps along blocking constraints towards the projection (18) of an infeasible target
SLIDES = 3
#: cap on the flips of one Lawson pass, per cell. With one quadratic f each flip lowers
#: the error, so the pass ends by itself; with a metric that varies from quadrilateral to
#: quadrilateral there is no such global energy and flips could cycle
MAX_FLIPS_PER_CELL = 3
#: the working mesh's spare rows, as a fraction of the cells: smoothing adds cells only
#: by 2-3 flips (tetrahedra) and boundary transitions (a few per pass)
SPARE = {2: 1 / 32, 3: 0.25}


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
class SmoothInfo:
    """What a run of ``smooth`` used: the smoother, the function f, the mesh's parts."""

    smoother: str
    #: the paper's equation of the smoother
    equation: str
    #: the function f, as ``Metric.description`` says it
    metric: str
    #: what the flips minimise, and how the error of the log is computed
    flip_rule: str
    error_kind: str
    #: the density of cvt2 (its spec), or None
    density: str | None
    free_vertices: int
    #: boundary and interface vertices that may slide (``free_boundary``)
    boundary_sliders: int
    #: colour classes of the Gauss-Seidel sweeps
    colours: int
    dimension: int
    cells: int
    #: why the cells could not change (e.g. higher-order cells), or None
    keep_topology: str | None = None


@dataclass(frozen=True)
class Result:
    """What ``smooth`` returns: the mesh, one record per sweep (0 = input), why it stopped."""

    mesh: Mesh
    records: list[SweepRecord]
    #: "sweeps" (all done), "converged" (nothing moved or flipped), "callback"
    stop_reason: str
    info: SmoothInfo
    #: the mesh that was smoothed
    input: Mesh | None = None


def _number(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


@dataclass(frozen=True)
class SmoothOptions:
    """The less common settings of ``smooth`` (each checked when the options are made).

    ``density``: rho for ``cvt2`` (a spec string ``expr:EXPR`` or ``field:NAME``, or a
    Density; None: |tau|^(-n/2), eq. 14). ``hessian_floor`` and ``lp`` make a variable
    Hessian usable when the metric is given as a spec string (see ``odtmesh.metrics``).
    ``line_search``: odt2 with an ``expr:`` metric chooses each step by the true local L1
    error (eq. 19) anyway; this asks for it explicitly (an error where it cannot be had).
    With ``free_boundary``: ``corner_angle`` (degrees) makes a curve vertex that turns
    more a corner; ``transitions`` lets vertices leave a straight boundary piece into the
    domain or join it (``odtmesh.smoothing.transitions``). Tetrahedra: ``slivers`` (None:
    on with ``swap``, off without) runs the sliver stage (``odtmesh.smoothing.slivers``)
    after the last sweep, its changes raising the error by at most ``sliver_tolerance``
    (a fraction) of the error before it.
    """

    density: Density | str | None = None
    hessian_floor: float = HESSIAN_FLOOR
    lp: float | None = None
    line_search: bool = False
    corner_angle: float = CORNER_ANGLE
    transitions: bool = True
    slivers: bool | None = None
    sliver_tolerance: float = SLIVER_TOLERANCE

    def __post_init__(self) -> None:
        if not (self.density is None or isinstance(self.density, (str, Density))):
            raise MetricError(
                f"the density must be a spec string or a Density, got {self.density!r}"
            )
        if not (_number(self.hessian_floor) and 0 <= self.hessian_floor < 1):
            raise MetricError(f"the Hessian floor must be in [0, 1), got {self.hessian_floor!r}")
        if self.lp is not None and not (_number(self.lp) and self.lp >= 1):
            raise MetricError(f"the L^p exponent must be at least 1, got {self.lp!r}")
        for name in ("line_search", "transitions"):
            if not isinstance(getattr(self, name), bool):
                raise OdtmeshError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if not (self.slivers is None or isinstance(self.slivers, bool)):
            raise OdtmeshError(f"slivers must be True, False or None, got {self.slivers!r}")
        if not (_number(self.corner_angle) and 0 < self.corner_angle < 180):
            raise OdtmeshError(
                f"the corner angle must be between 0 and 180 degrees, got {self.corner_angle!r}"
            )
        if not (_number(self.sliver_tolerance) and 0 <= self.sliver_tolerance < math.inf):
            raise OdtmeshError(f"the sliver tolerance must be >= 0, got {self.sliver_tolerance!r}")


#: the settings of ``smooth`` given as keyword parameters (the others: SmoothOptions)
SMOOTH_KEYWORDS = ("smoother", "metric", "sweeps", "swap", "free_boundary", "pin", "guard")


def smooth_arguments(settings: dict[str, Any]) -> dict[str, Any]:
    """``smooth``'s keyword arguments from one flat mapping of its settings (the command
    line's, a parallel run's): the fields of SmoothOptions grouped into ``options``. A
    name that is neither is an error."""
    fields = SmoothOptions.__dataclass_fields__
    unknown = sorted(k for k in settings if k not in fields and k not in SMOOTH_KEYWORDS)
    if unknown:
        raise OdtmeshError(f"smooth has no setting {', '.join(map(repr, unknown))}")
    out = {k: v for k, v in settings.items() if k in SMOOTH_KEYWORDS}
    out["options"] = SmoothOptions(**{k: v for k, v in settings.items() if k in fields})
    return out


def smooth(
    mesh: Mesh,
    smoother: str | Smoother = "odt1",
    metric: Metric | str | None = None,
    sweeps: int = 10,
    swap: bool = True,
    callback: Callable[[SweepRecord], bool | None] | None = None,
    *,
    free_boundary: bool = False,
    pin: np.ndarray | None = None,
    guard: bool = True,
    options: SmoothOptions | None = None,
) -> Result:
    """Smooth ``mesh`` by ``sweeps`` Gauss-Seidel sweeps of ``smoother``.

    ``smoother``: a registry name (``laplace``, ``cvt1``, ``cvt2``, ``odt1``, ``odt2``) or
    object. ``metric``: the function f (a Metric, a ``--metric`` spec string, or None for
    ``iso``). ``swap``: flips after every sweep (tetrahedra: 2-3, 3-2 and 4-4 flips,
    ``odtmesh.remesh.flips3d``). ``callback(record)`` is called for sweep 0 and after
    every sweep; returning False stops early. Boundary and interface vertices, and
    pinned vertices, do not move, unless ``free_boundary``: then curve vertices slide
    along their curve (in 2D on the geometric model where the curve is curved,
    ``odtmesh.model``; on the input's line where it is straight), all but the corners
    (turning more than SmoothOptions' ``corner_angle`` degrees, junctions, and the
    vertices marked in the boolean array ``pin``); see ``odtmesh.smoothing.boundary``.

    ``guard`` (default on): no move and no flip makes a cell's smallest angle smaller than
    min(the input's smallest angle, the cell's before): for triangles measured in the
    metric of f (the Hessians the moves use), for tetrahedra the dihedral angle; so the
    output's smallest angle is never below the input's. ``guard=False``: each vertex goes
    where its smoother's formula (and the feasibility rule) puts it.

    ``options``: the less common settings (``SmoothOptions``: the density of cvt2, the
    Hessian floor and L^p scaling, the line search, corners and transitions of the free
    boundary, the tetrahedral sliver stage).
    """
    return smooth_from_floor(mesh, None, smoother, metric, sweeps, swap, callback,
                             free_boundary, pin, guard, options)  # fmt: skip


def smooth_from_floor(
    mesh: Mesh,
    floor_cos: float | None,
    smoother: str | Smoother = "odt1",
    metric: Metric | str | None = None,
    sweeps: int = 10,
    swap: bool = True,
    callback: Callable[[SweepRecord], bool | None] | None = None,
    free_boundary: bool = False,
    pin: np.ndarray | None = None,
    guard: bool = True,
    options: SmoothOptions | None = None,
) -> Result:
    """``smooth`` with the angle guard's floor ``floor_cos`` (the cosine of the smallest
    angle, None: measured on ``mesh``) given: the stages of a run on several ranks share
    the whole mesh's (``odtmesh.parallel.smooth``)."""
    o = options if options is not None else SmoothOptions()
    if not isinstance(o, SmoothOptions):
        raise OdtmeshError(f"options must be a SmoothOptions, got {type(o).__name__}")
    density, line_search = o.density, o.line_search
    transitions, slivers, sliver_tolerance = o.transitions, o.slivers, o.sliver_tolerance
    if isinstance(sweeps, bool) or not isinstance(sweeps, (int, np.integer)) or sweeps < 0:
        raise OdtmeshError(f"sweeps must be a whole number >= 0, got {sweeps!r}")
    sm = get(smoother) if isinstance(smoother, str) else smoother
    if metric is None:
        metric = iso(mesh.dim)
    elif isinstance(metric, str):
        metric = parse_metric(metric, mesh.dim, mesh, o.hessian_floor, o.lp)
    if metric.dim != mesh.dim:
        raise OdtmeshError(f"the metric is {metric.dim}D but the mesh is {mesh.dim}D")
    if isinstance(density, str):
        density = parse_density(density, mesh)
    if density is not None and not sm.uses_density:
        raise OdtmeshError(f"a density is used by cvt2 only, not by {sm.name}")
    known_f = isinstance(metric, Expression)
    if line_search and not (sm.minimises_known_f and known_f):
        raise OdtmeshError("the line search needs -s odt2 and an expr: metric (a known f)")
    if mesh.keep_topology:  # e.g. higher-order cells: their nodes sit on the edges
        swap = transitions = slivers = False

    wm = WorkingMesh(mesh, spare=SPARE[mesh.dim])
    exts = extensions.build(mesh, wm, free_boundary, o.corner_angle, pin, transitions, slivers,
                            swap)  # fmt: skip
    mesh.forget_derived()  # the working mesh has its own (renumbered) copies
    run = Run(wm, metric, density, sm.minimises_known_f and known_f, exts, guard, floor_cos)
    records = [run.record(0, 0, 0, 0.0, stage="input")]
    stop = "sweeps"
    if callback is not None and callback(records[0]) is False:
        return Result(mesh, records, "callback", run.info(sm, mesh.keep_topology), mesh)
    for s in range(1, sweeps + 1):
        t0 = time.perf_counter()
        moved = run.sweep(sm)
        nflips = run.flip() if swap else 0
        left = joined = 0
        for ext in exts:
            lj = ext.after_flips(run)
            left, joined = left + lj[0], joined + lj[1]
        rec = run.record(s, moved, nflips, time.perf_counter() - t0, run.slid, left=left,
                         joined=joined)  # fmt: skip
        records.append(rec)
        if callback is not None and callback(rec) is False:
            stop = "callback"
            break
        if moved == 0 and nflips == 0 and left == 0 and joined == 0:
            stop = "converged"
            break
    if stop != "callback":
        for ext in exts:
            t0 = time.perf_counter()
            done = ext.finish(run, float(sliver_tolerance))
            if done is None:
                continue
            rec = run.record(
                records[-1].sweep, done[0], done[1], time.perf_counter() - t0, stage=ext.stage
            )
            records.append(rec)
            if callback is not None:
                callback(rec)
    info = run.info(sm, mesh.keep_topology)
    wm.release()
    arrays, constrained = wm.arrays(), wm.constrained_out()
    del run, exts, wm  # the working arrays go before the output's copies are made
    out = Mesh._trusted(mesh, *arrays, constrained=constrained)
    return Result(out, records, stop, info, mesh)


def floor_cos(
    metric: Metric, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None
) -> float:
    """The cosine of the smallest angle of the cells in the angle guard's measure
    (triangles: in the metric of f, at the vertices' Hessians; tetrahedra: dihedral)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    h = np.ascontiguousarray(metric.vertex_hessians(pts, cells, ids), dtype=np.float64)
    return float(feasibility.cells_max_cos(pts, cells, h).max())


class Run:
    """One smoothing run: the working mesh, the function f, the extensions, the guard.

    The working mesh (``odtmesh.remesh.working``) keeps the vertices in a space-filling-curve
    order and maps back at the end, so the caller sees the input's numbering and every
    cell in its own slot.
    """

    def __init__(
        self,
        wm: WorkingMesh,
        metric: Metric,
        density: Density | None,
        line_search: bool,
        exts: list[extensions.Extension],
        guard: bool = True,
        floor_cos: float | None = None,
    ) -> None:
        self.wm = wm
        self.metric = metric
        self.density = density
        self.line_search = line_search
        self.exts = exts
        self.frac = MOVE_VOLUME_FRACTION
        self.max_flips = MAX_FLIPS_PER_CELL
        self.slid = 0
        self.free = wm.free
        ck = [c for c in (e.kernel_constraints() for e in exts) if len(c[0])]
        self.ckind, self.cdir = ck[0] if ck else extensions.NO_CONSTRAINTS
        self.per_class = any(e.per_class for e in exts)
        wm.colour(self.moving_mask())
        self.colours = int(wm.col.max() + 1) if self.free.any() else 0
        # the angle guard: no move or flip makes an angle (triangles: in the metric of f;
        # tetrahedra: a dihedral angle) smaller than the input's smallest (cosine 1: off)
        self.floor_cos = 1.0
        if guard:
            self.floor_cos = floor_cos if floor_cos is not None else self.input_floor_cos()
        # tetrahedral flips may measure shapes by the mean ratio in these tensors instead
        # (``flips3d.flip``'s shape), their floor then one minus a mean ratio
        self.flip_shape: tuple[np.ndarray, float] | None = None

    def input_floor_cos(self) -> float:
        wm = self.wm
        return floor_cos(self.metric, wm.points, wm.cells, wm.vertex_origin)

    @property
    def sliders(self) -> np.ndarray:
        """The vertices the extensions move themselves (boundary transitions change them)."""
        return np.concatenate([e.sliders() for e in self.exts] + [extensions.NONE])

    def moving_mask(self) -> np.ndarray:
        """The vertices that move: the free ones, the sliders, the kernel's boundary ones."""
        moving: np.ndarray = self.free.copy()
        moving[self.sliders] = True
        if len(self.ckind):
            moving |= self.ckind > 0
        return moving

    def topology_changed(self) -> None:
        """After cells were added or removed (boundary transitions): free vertices and
        colouring afresh."""
        self.free = self.wm.free
        self.wm.colour(self.moving_mask())

    def guard_metric(self) -> np.ndarray:
        """The Hessians (1, d, d) or (N, d, d) the moves use, in which the angle guard
        measures triangle angles."""
        wm = self.wm
        h = self.metric.vertex_hessians(wm.points, wm.cells, wm.vertex_origin)
        return np.ascontiguousarray(h, dtype=np.float64)

    def info(self, sm: Smoother, keep_topology: str | None = None) -> SmoothInfo:
        return SmoothInfo(
            smoother=sm.name,
            equation=sm.equation,
            metric=self.metric.description,
            flip_rule=self.metric.flip_rule,
            error_kind=self.metric.error_kind,
            density=self.density.spec if self.density is not None else None,
            free_vertices=int(self.free.sum()),
            boundary_sliders=sum(e.boundary_sliders() for e in self.exts),
            colours=self.colours,
            dimension=self.wm.dim,
            cells=int(self.wm.m),
            keep_topology=keep_topology,
        )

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
        wm = self.wm
        lo, hi, small = angle_stats(wm.points, wm.cells)
        err = self.metric.error(wm.points, wm.cells, wm.vertex_origin)
        return SweepRecord(
            sweep, err, moved, nflips, lo, hi, seconds, slid, small, left, joined, stage
        )

    def sweep(self, sm: Smoother) -> int:
        """One Gauss-Seidel sweep of ``sm``'s moves; the vertices moved."""
        wm = self.wm
        pts = wm.points
        n, d = pts.shape
        st = wm.star()
        order, class_ptr = wm.classes(exclude=self.sliders if self.per_class else None)
        self.colours = max(self.colours, len(class_ptr) - 1)
        if d in sm.ring_dims:
            aptr, adj = topology.adjacency(wm.cells, n, st.ptr, st.inc_t)
        else:
            aptr = adj = np.zeros(1, dtype=np.int64)
        h = self.guard_metric()
        hinv = np.linalg.inv(h)
        if self.density is not None:
            dens = self.density.cell_values(pts, wm.cells, wm.vertex_origin)
        else:
            dens = np.zeros(0)
        star = (wm.cells, st.ptr, st.inc_t, st.inc_k)
        moves = (h, hinv, dens, aptr, adj)
        rules = (self.frac, SLIDES, self.floor_cos, h, self.ckind, self.cdir, np.eye(d))
        ncls = len(class_ptr) - 1
        self.slid = 0
        fn: Function | None = None
        if self.line_search:
            assert isinstance(self.metric, Expression)  # line search only where f is known
            fn = self.metric.fn
        fv = fn.values(pts) if fn is not None else None
        none = np.zeros((0, 3))

        def classes(c0: int, c1: int) -> int:
            """Move colour classes c0 .. c1-1; return how many vertices moved."""
            if fn is None:
                return int(sm.sweep(pts, star, moves, rules, c0, c1, order, class_ptr, True,
                                    none))  # fmt: skip
            assert fv is not None  # with fn
            moved = 0
            for c in range(c0, c1):
                verts = order[class_ptr[c] : class_ptr[c + 1]]
                out = np.empty((len(verts), 3))
                sm.sweep(pts, star, moves, rules, c, c + 1, order, class_ptr, False, out)
                new = line_search(pts, wm.cells, st.ptr, st.inc_t, st.inc_k, verts, out[:, :d],
                                  fv, fn)  # fmt: skip
                # the guard held at the proposal, not necessarily along the way to it
                bad = ~feasibility.guard_holds(pts, wm.cells, st.ptr, st.inc_t, h, verts, new,
                                               self.floor_cos)  # fmt: skip
                new[bad] = out[bad, :d]
                go = np.any(new != pts[verts], axis=1)
                pts[verts[go]] = new[go]
                fv[verts[go]] = fn.values(new[go])
                moved += int(go.sum())
            return moved

        for ext in self.exts:
            ext.before_sweep(self)
        if not self.per_class:
            moved = classes(0, ncls)
        else:
            moved = 0
            for c in range(int(wm.col.max()) + 1):
                if c < ncls:
                    moved += classes(c, c + 1)
                for ext in self.exts:
                    slid = ext.after_class(self, c, h)
                    if slid and fn is not None and fv is not None:
                        sv = ext.sliders()
                        fv[sv] = fn.values(pts[sv])
                    self.slid += slid
        for ext in self.exts:
            self.slid += ext.after_sweep(self)
        return moved + (self.slid if self.per_class else 0)

    def flip(self, fd: FlipData | None = None) -> int:
        """One pass of flips by the error of f (``fd``: its flip data at the vertices as
        they are, if the caller has it); the flips made."""
        wm = self.wm
        if fd is None:
            fd = self.metric.flip_data(wm.points, wm.cells, wm.vertex_origin)
        shape, floor = self.flip_shape if self.flip_shape is not None else (None, self.floor_cos)
        # tetrahedral flips are guarded by the dihedral angle or ``shape``: no Hessians
        guard = self.guard_metric() if wm.dim == 2 else np.eye(3)[None]
        return wm.flip(
            *fd.arrays(),
            guard,
            floor,
            MAX_FLIPS_PER_CELL * wm.m,
            shape,
        )


#: fractions of the step to the feasible ODT point tried by the line search
LINE_SEARCH_STEPS = (0.0, 0.125, 0.25, 0.5, 0.75, 1.0)
#: the quadrature of the line search's local error: composite Dunavant rule of this level
LINE_SEARCH_RULE = 1


def line_search(
    points: np.ndarray,
    cells: np.ndarray,
    ptr: np.ndarray,
    inc_t: np.ndarray,
    inc_k: np.ndarray,
    verts: np.ndarray,
    proposal: np.ndarray,
    fv: np.ndarray,
    f: Function,
) -> np.ndarray:
    """For each vertex of a class, the point on the segment to its (feasible) proposal
    with the smallest true local error, the integral of |f - f_I| over its star (by
    quadrature), among LINE_SEARCH_STEPS. For convex f this is E(x) of docs/paper.md
    (correction 3) up to a constant; for other f, E(x) is a signed integral, not the
    error, so the error itself is used. The star's feasible set is convex, so the whole segment is
    feasible; s = 0 keeps the vertex. Compiled: ``interpolation.star_line_search``."""
    from odtmesh.kernels.interpolation import composite_rule, star_line_search

    lam, w = composite_rule(LINE_SEARCH_RULE, cells.shape[1] - 1)
    best = np.empty((len(verts), points.shape[1]))
    star_line_search(points, cells, ptr, inc_t, inc_k, np.ascontiguousarray(verts, dtype=np.int64),
                     np.ascontiguousarray(proposal, dtype=np.float64), fv, lam, w,
                     np.array(LINE_SEARCH_STEPS), f.value_program.arrays, best)  # fmt: skip
    return best
