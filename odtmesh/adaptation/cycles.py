"""Adaptation: refinement, coarsening, flips and ODT smoothing towards a target metric.

The target is the L^p-optimal metric of f (eq. (3) of the paper): at each vertex
H_p = det(|H|)^(-1/(2p+n)) |H|, |H| the Hessian with absolute eigenvalues floored at
``hessian_floor`` of the largest (``metrics.usable``), times a constant c. A mesh whose
edges all have unit length in c H_p equidistributes the L^p error of f; c sets how many
vertices it has. The number of vertices of a unit mesh is about kappa * integral of
sqrt(det(c H_p)) = kappa c^(n/2) I (kappa = 2/sqrt(3) in 2D, from the area of the unit
equilateral triangle and two triangles per vertex); each cycle measures kappa on the
mesh it made (triangles once it is near a unit mesh, tetrahedra every cycle, damped:
KAPPA_BAND, KAPPA_GAIN) and sets c so that the next lands on the requested count, or,
for an error target, on the count the error's rate N^(-2/n) asks for.

Each cycle:

1. **split** the edges longer than LONG in c H_p (the mean of its ends' tensors) and,
   with f known, the longest edge of each cell whose error is far above the mean cell's
   (OUTLIER: the metric, sampled at the vertices, misses a layer that crosses a cell
   between them), in passes of conforming bisection at the midpoint: each cell takes
   part in at most one split per pass, that of its longest long edge, and an edge is
   split when it is the longest of all its cells (so every cell holding it is bisected
   and the mesh stays conforming); the passes stop at OVERSHOOT times the vertex goal,
   longest edges first. A midpoint of a boundary or interface edge lies on that edge,
   which is a piece of the input's boundary or interface polyline (surface): collapses
   never move those, so their edges always are;
2. **collapse** the edges shorter than SHORT (for tetrahedra also the shortest edge of
   each cell whose mean ratio in the metric is below BAD_SHAPE), shortest first
   (``WorkingMesh.collapse_edges``: no cell inverted or flattened, no new edge longer
   than COLLAPSE_LONG, no cell's shape in the metric worse than min(SHAPE_FLOOR, the
   worst of the star before), constrained vertices only along one straight line or
   plane between the same two materials, pinned vertices never);
   then, for a vertex count, once the mesh is near a unit mesh (KAPPA_BAND) but its
   count is off the goal by more than half of COUNT_TOLERANCE, the longest edges longer
   than 1 are split (the shortest shorter than 1 collapsed) to make up the difference: a
   new scale of the metric moves few edges out of [SHORT, LONG], and without this the
   count crept towards the goal by a fraction of a percent a cycle (kappa is measured on
   the count before these, so the next scale makes the count by itself);
3. **flips** by the interpolation error of f and ``sweeps`` ODT sweeps, each followed by
   flips (``odtmesh.smoothing.driver``), moving the vertices to where the error of f is smallest.
   Tetrahedral flips are guarded by the mean ratio in the target metric (SHAPE_FLOOR)
   instead of the Euclidean dihedral angle: a tetrahedron that is regular in the metric
   of an anisotropic layer is flat in Euclidean terms, and the error criterion alone
   favours cells of small volume, slivers in the metric included. Before the sweeps,
   flips that raise the worst mean ratio start from the cells below SHAPE_FLOOR
   (``_flip_shapes``, at a small cost in error: SHAPE_BUDGET); before and after the
   sweeps, and after the last cycle's smoothing, the edges of the cells below
   REMOVE_BELOW are removed where the best fan of the edge's ring raises the worst
   mean ratio of its cells (``odtmesh.remesh.shells``: the 3 to 7 cells around an edge become
   2(n - 2); counted with the flips in the log).

After the last cycle: closing sweeps (for tetrahedra with f known, an ``expr:``, by odt2
with the true local error whatever the cycles' smoother) and, for tetrahedra, the sliver
stage, edge
removal in the metric, and a clean-up of the cells with a dihedral angle below
CLEAN_ANGLE that are poor in the metric (``_clean``: removal and collapses judged by the
Euclidean shape; then, while such cells are left, up to CLEAN_STAGES times the sliver
stage on them and on the cells below CLEAN_HARD, each at most CLEAN_TOLERANCE dearer in
error, vertices on a planar piece of the boundary (a straight feature edge) moving within
it, and ``_clean`` again): the metric-driven operations leave nearly flat cells where
the Hessian of f changes sign, which the removals and collapses in the metric do not
take. Those collapses cost vertices (a tenth of a coarse mesh of a thin layer): for a
vertex count, while the count is off by more than half of COUNT_TOLERANCE, at most
CLOSE_ROUNDS rounds of splits of the longest edges longer than 1 (too many vertices:
collapses of the shortest shorter than 1) make up the difference, each followed by the
closing stage again with ``sweeps`` sweeps.

How the constants below were chosen, with the benchmark runs behind them, is in
benchmarks/README.md ("Adaptation constants: history").

The adaptation stops when the vertex count (or the error) is on target and a cycle
splits and collapses little (QUIET) or leaves the error where it was (STALL), else after
``cycles`` cycles; it says it converged only when the target still holds after the
closing stage (else "off target", with the count or error).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from odtmesh.adaptation.passes import (
    CLEAN_ANGLE,
    CLEAN_SHAPE,
    LONG,
    SHORT,
    AnyMetric,
    Target,
    _clean,
    _errors,
    _extend,
    _flip_shapes,
    _outliers,
    _remove_edges,
    _smoothing,
    _sweeps,
    collapse_passes,
    count_for_error,
    remove_caps,
    split_passes,
    unit_count,
)
from odtmesh.adaptation.result import (
    AdaptInfo,
    AdaptResult,
    CycleRecord,
    _high_order,
    _output,
    _skeleton,
)
from odtmesh.errors import OdtmeshError
from odtmesh.kernels.geometry import angle_stats
from odtmesh.kernels.shape import edge_lengths, mean_ratios
from odtmesh.kernels.simplex import signed_volumes
from odtmesh.mesh import Mesh
from odtmesh.metrics.gradation import GradedMetric, check_hgrad
from odtmesh.metrics.tensors import (
    HESSIAN_FLOOR,
    Expression,
    Field,
    FlipData,
    Metric,
    Quadratic,
    parse_metric,
)
from odtmesh.model import build as build_model
from odtmesh.remesh.curved import Placement
from odtmesh.remesh.working import WorkingMesh
from odtmesh.smoothers import Smoother, get
from odtmesh.smoothing import extensions
from odtmesh.smoothing.slivers import flat_cells
from odtmesh.smoothing.surface import array_constraints

#: the band the summary counts edges in
BAND = (0.7, 1.4)


#: vertices of a unit mesh per unit of integral sqrt(det M) (2D: two triangles of area
#: sqrt(3)/4 per vertex; 3D: about six regular tetrahedra of volume sqrt(2)/12)
KAPPA = {2: 2.0 / math.sqrt(3.0), 3: 12.0 / (6.0 * math.sqrt(2.0))}


#: the closing sweeps (with flips) after the last cycle, at least
FINAL_SWEEPS = 6


#: kappa is measured on meshes with at least this fraction of their edges in BAND ...
KAPPA_BAND = 0.9


#: ... or, where a gain is given, follows every cycle's measure (a geometric mean
#: weighted by the gain)
KAPPA_GAIN = {2: 0.0, 3: 0.5}


#: a vertex count within this fraction of the target is on target
COUNT_TOLERANCE = 0.015


#: a cycle that splits and collapses at most this fraction of the vertices changes little
QUIET = 0.05


#: ... as does one whose error moved by at most this fraction of the cycle's before
STALL = 0.01


#: ... then, while such cells are left, at most CLEAN_STAGES sliver stages on them and on
#: every cell with a dihedral angle below CLEAN_HARD (degrees), each raising the error of
#: f by at most CLEAN_TOLERANCE of it
CLEAN_STAGES = 3


CLEAN_TOLERANCE = 0.003


CLEAN_HARD = 2.5


#: tetrahedra, a vertex count: at most this many rounds of splits, each followed by the
#: closing stage again, make up the vertices the closing clean-up collapsed (``close``)
CLOSE_ROUNDS = 3


#: the splits of a cycle stop at this many times the vertex goal (the longest edges first)
OVERSHOOT = {2: 2.0, 3: 1.5}


#: a graded metric (``GradedMetric``) is graded at the scale of the target, which depends
#: on the graded tensors: at most this many rounds of grading and rescaling, until the
#: scale moves by less than GRADE_SCALE_TOLERANCE
GRADE_ROUNDS = 4


GRADE_SCALE_TOLERANCE = 0.01


def adapt(
    mesh: Mesh,
    metric: Metric | GradedMetric | str = "iso",
    vertices: int | None = None,
    error: float | None = None,
    p: float = 1.0,
    cycles: int = 20,
    smoother: str = "odt1",
    sweeps: int = 2,
    hessian_floor: float = HESSIAN_FLOOR,
    callback: Callable[[CycleRecord], bool | None] | None = None,
) -> AdaptResult:
    """Adapt ``mesh`` to the L^p-optimal metric of f: ``vertices`` vertices (within
    COUNT_TOLERANCE when it converges) or the error ``error`` (Q(T, f, p) as the log
    measures it), by cycles of splits, collapses, flips and ``sweeps`` sweeps of
    ``smoother`` (``odt1``, or ``odt2``: with an ``expr:`` f each step by the true
    local error, several times slower; tetrahedra with an ``expr:`` f close with odt2
    sweeps either way); see the module docstring.

    ``metric``: the function f as for ``smooth`` (a spec string: ``iso``, ``quad:``,
    ``expr:``, ``field:NAME`` read from ``mesh`` as the background mesh). Material
    labels, cell data and cell sets follow each cell's input cell (a new cell carries its
    parent's); line/face elements are split with their edge and joined by collapses;
    point data is interpolated at new vertices when written (``odtmesh.write``).
    ``callback(record)`` after cycle 0 and each cycle; False stops.

    A ``GradedMetric`` (``metrics.from_values(..., gradation=G)``, ``with_gradation``)
    is graded at the scale of the target, each time that scale changes
    (``odtmesh.metrics.gradation``).
    """
    _check_targets(mesh, vertices, error, p, cycles)
    sm = get(smoother)
    if sm.name not in ("odt1", "odt2"):
        raise OdtmeshError(f"adaptation smooths by odt1 or odt2, not {sm.name}")
    if isinstance(metric, str):
        metric = parse_metric(metric, mesh.dim, mesh, hessian_floor, p)
    if metric.dim != mesh.dim:
        raise OdtmeshError(f"the metric is {metric.dim}D but the mesh is {mesh.dim}D")

    run = _Adaptation(mesh, metric, vertices, error, p, sm, sweeps, hessian_floor)
    stop = "cycles"
    if callback is not None and callback(run.records[0]) is False:
        stop = "callback"
    for cycle in range(1, cycles + 1 if stop != "callback" else 1):
        rec, forced = run.cycle(cycle)
        if callback is not None and callback(rec) is False:
            stop = "callback"
            break
        if run.rescale(rec, forced):
            stop = "converged"
            break
    if stop != "callback":
        rec = run.close()
        if callback is not None:
            callback(rec)
    return run.result(stop)


def with_gradation(metric: Metric | GradedMetric, gradation: float) -> Metric | GradedMetric:
    """``metric`` graded with the factor ``gradation`` > 1 (MMG's ``-hgrad``) when
    ``adapt`` scales it: a ``GradedMetric`` of a ``Field`` (tensors at the vertices of its
    background mesh); a constant metric as it is (graded already); an ``expr:`` metric
    refused (it has no tensors at vertices to grade)."""
    if isinstance(metric, GradedMetric):
        return GradedMetric(metric.field, gradation)
    if isinstance(metric, Field):
        return GradedMetric(metric, gradation)
    check_hgrad(gradation)
    if isinstance(metric, Quadratic):  # the same tensor everywhere: graded already
        return metric
    raise OdtmeshError(
        f"a gradation needs the metric's tensors at the input's vertices (a field: metric "
        f"or metrics.from_values), not {metric.spec!r}"
    )


def _check_targets(
    mesh: Mesh, vertices: int | None, error: float | None, p: float, cycles: int
) -> None:
    """The targets and limits of ``adapt``, each a clear error when unusable."""
    if (vertices is None) == (error is None):
        raise OdtmeshError("give exactly one target: a vertex count or an error")
    if vertices is not None:
        if isinstance(vertices, bool) or not isinstance(vertices, (int, np.integer)):
            raise OdtmeshError(f"the vertex count must be a whole number, got {vertices!r}")
        if vertices <= 0:
            raise OdtmeshError(f"the vertex count must be positive, got {vertices}")
    if error is not None and not (isinstance(error, (int, float)) and 0 < error < math.inf):
        raise OdtmeshError(f"the error target must be a positive number, got {error!r}")
    if not (isinstance(p, (int, float)) and 1 <= p < math.inf):
        raise OdtmeshError(f"p must be a number >= 1, got {p!r}")
    if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
        raise OdtmeshError(f"cycles must be a whole number >= 1, got {cycles!r}")
    if mesh.keep_topology and _high_order(mesh) is None:
        raise OdtmeshError(f"adaptation changes the cells, which this mesh cannot: "
                           f"{mesh.keep_topology}")  # fmt: skip


class _Adaptation:
    """One run of ``adapt``, step by step: the working mesh and its target (made here),
    the cycles (``cycle``, then ``rescale`` for the next), the closing stage (``close``)
    and the adapted mesh in the input's frame (``result``)."""

    def __init__(self, mesh: Mesh, metric: Metric | GradedMetric, vertices: int | None,
                 error: float | None, p: float, sm: Smoother, sweeps: int,
                 hessian_floor: float) -> None:  # fmt: skip
        self.t_start = time.perf_counter()
        #: a graded metric: ``metric`` is then its field graded at the current scale
        self.graded = metric if isinstance(metric, GradedMetric) else None
        if isinstance(metric, GradedMetric):
            metric = metric.field
        self.metric, self.vertices, self.error, self.p = metric, vertices, error, p
        self.sm, self.sweeps = sm, sweeps
        self.dim = dim = mesh.dim
        self.given, self.mesh = mesh, _skeleton(mesh)
        self.wm = wm = WorkingMesh(self.mesh)
        #: 2D: the geometric model of the boundaries and interfaces; with curved ones new
        #: vertices on it (``odtmesh.remesh.curved``)
        self.model = build_model(self.mesh) if dim == 2 else None
        self.placement = Placement.attach(wm, self.mesh, self.model) if dim == 2 else None
        self.area_in = float(np.abs(signed_volumes(wm.points, wm.cells)).sum())
        alive = np.bincount(wm.cells.ravel(), minlength=len(wm.points)) > 0
        self.fixed = int((~wm.removable() & alive).sum())
        if vertices is not None and vertices < self.fixed:
            raise OdtmeshError(
                f"--vertices {vertices} is below the {self.fixed} vertices no adaptation "
                "removes (corners, curved boundary and interface vertices, pinned vertices)"
            )
        self.target = Target(metric, hessian_floor, p)
        self.known_f = isinstance(metric, Expression)
        self.line_search = sm.minimises_known_f and self.known_f
        self.h = self.target.tensors(wm.points)
        self.density = unit_count(wm.points, wm.cells, self.h)
        self.kappa = KAPPA[dim]
        n_now = len(wm.points)
        self.goal: float = vertices if vertices is not None else n_now
        err0, self.cell_err = _errors(wm, metric)
        if error is not None:
            self.goal = count_for_error(n_now, err0, error, dim)
        self.scale = (self.goal / (self.kappa * self.density)) ** (2.0 / dim)
        if self._grade():
            err0, self.cell_err = _errors(wm, self.metric)
        self.records = [_record(wm, self.metric, 0, self.scale * self.h, 0, 0, 0, 0, 0.0,
                                "input", err0)]  # fmt: skip

    def _grade(self) -> bool:
        """A graded metric graded at the target's scale, which then follows the graded
        tensors' integral (GRADE_ROUNDS): the metric, target, tensors at the vertices and
        density for it. Whether there is a gradation."""
        if self.graded is None:
            return False
        for _ in range(GRADE_ROUNDS):
            self.metric = self.graded.at_scale(self.scale)
            self.target = Target(self.metric, self.target.floor, self.p)
            self.h = self.target.tensors(self.wm.points)
            self.density = unit_count(self.wm.points, self.wm.cells, self.h)
            scale = (self.goal / (self.kappa * self.density)) ** (2.0 / self.dim)
            if abs(scale / self.scale - 1.0) <= GRADE_SCALE_TOLERANCE:
                break
            self.scale = scale
        return True

    def cycle(self, cycle: int) -> tuple[CycleRecord, int]:
        """One cycle: splits, collapses, the count made up, flips and sweeps. Returns its
        record and the vertices the making up added (negative: removed)."""
        wm, metric, target, dim = self.wm, self.metric, self.target, self.dim
        t0 = time.perf_counter()
        fd = metric.flip_data(wm.points, wm.cells, wm.vertex_origin)
        most = int(OVERSHOOT[dim] * self.goal) - len(wm.points)
        self.h, fd, n_split, n_flip = split_passes(
            wm, target, metric, self.scale, self.h, fd, most, LONG, _outliers(self.cell_err)
        )
        n_coll = collapse_passes(wm, self.scale * self.h, None, SHORT)
        if dim == 2:
            fd, caps, fewer = self._remove_caps(fd)
            n_split, n_coll = n_split + caps, n_coll + fewer
        fd, more, flips, fewer, forced = self._make_up_count(fd)
        n_split, n_flip, n_coll = n_split + more, n_flip + flips, n_coll + fewer
        alive = wm.alive.copy()
        wm.drop_removed()
        self.h = self.h[alive][wm.reorder()]
        run = _smoothing(wm, metric, self.line_search, [], self.scale * self.h)
        fd = metric.flip_data(wm.points, wm.cells, wm.vertex_origin)
        n_flip += run.flip(fd)
        # flips move no vertex: the same flip data
        n_flip += _flip_shapes(wm, fd, self.scale * self.h, self.records[-1].error)
        if dim == 3:
            n_flip += _remove_edges(wm, self.scale * self.h)
        moved, nflips = _sweeps(run, self.sm, self.sweeps)
        nflips += n_flip
        self.h = target.tensors(wm.points)
        if dim == 3:  # the moves leave cells poor in the metric behind (no vertex moves)
            nflips += _remove_edges(wm, self.scale * self.h)
        self.density = unit_count(wm.points, wm.cells, self.h)
        err, self.cell_err = _errors(wm, metric)
        rec = _record(wm, metric, cycle, self.scale * self.h, n_split, n_coll, nflips, moved,
                      time.perf_counter() - t0, "cycle", err)  # fmt: skip
        self.records.append(rec)
        return rec, forced

    def _remove_caps(self, fd: FlipData) -> tuple[FlipData, int, int]:
        """Triangles: the caps poor in the target metric removed (``remove_caps``).
        Returns the flip data with the new vertices', the vertices added and removed."""
        wm = self.wm

        def mets(new: np.ndarray) -> np.ndarray:
            if len(new):
                self.h = np.concatenate([self.h, self.target.tensors(wm.points[new])])
            scaled: np.ndarray = self.scale * self.h
            return scaled

        n = len(wm.points)
        made, gone = remove_caps(wm, mets)
        if made:
            fd = _extend(fd, self.metric, wm.points[n:])
        return fd, made, gone

    def _make_up_count(self, fd: FlipData) -> tuple[FlipData, int, int, int, int]:
        """A mesh near its unit mesh but off the count: the metric's new scale moves few
        edges out of [SHORT, LONG], so the count would creep; the longest (shortest)
        edges within it make up the difference (what kappa measures in ``rescale`` is
        the count before them: the scale then makes the next cycle's count of itself).
        Returns the flip data, the vertices split, the flips, the vertices collapsed
        and the change of the count."""
        wm, error, goal = self.wm, self.error, self.goal
        more = flips = fewer = forced = 0
        short = error is None or self.records[-1].error > error  # an error target not yet met
        if short and self.records[-1].in_band >= KAPPA_BAND:
            n_alive = int(wm.alive.sum())
            off = int(round(goal)) - n_alive
            if abs(off) > COUNT_TOLERANCE / 2 * goal:
                if off > 0:
                    self.h, fd, more, flips = split_passes(
                        wm, self.target, self.metric, self.scale, self.h, fd, off, 1.0, None
                    )
                else:
                    fewer = collapse_passes(wm, self.scale * self.h, -off, 1.0)
                forced = int(wm.alive.sum()) - n_alive
        return fd, more, flips, fewer, forced

    def rescale(self, rec: CycleRecord, forced: int) -> bool:
        """After a cycle: kappa measured on it, the goal and the scale of the target for
        the next; whether the adaptation has converged."""
        dim, error = self.dim, self.error
        n_now = rec.vertices
        # the unit mesh's count per unit of integral, as this cycle made it (once the
        # mesh is near a unit mesh: during the first refinements it is not)
        measured = (n_now - forced) / (self.scale ** (dim / 2.0) * self.density)
        gain = KAPPA_GAIN[dim]
        if gain:
            self.kappa = self.kappa ** (1.0 - gain) * measured**gain
        elif rec.in_band >= KAPPA_BAND:
            self.kappa = measured
        err = rec.error
        if error is not None:
            self.goal = count_for_error(n_now, err, error, dim)
            if err > error:  # aim past the target, or a mesh near it stalls above it
                self.goal *= 1.0 + COUNT_TOLERANCE
            on_target = err <= error
        else:
            on_target = abs(n_now - self.goal) <= COUNT_TOLERANCE * self.goal
        self.scale = (self.goal / (self.kappa * self.density)) ** (2.0 / dim)
        self._grade()
        before = self.records[-2].error
        stalled = abs(err - before) <= STALL * before
        return on_target and (rec.split + rec.collapsed <= QUIET * n_now or stalled)

    def close(self) -> CycleRecord:
        """The closing stage after the last cycle: sweeps (for tetrahedra with f known by
        odt2 with the true local error) and, for tetrahedra, the sliver stage, edge
        removal and the clean-up of flat cells (module docstring); for tetrahedra and a
        vertex count, then at most CLOSE_ROUNDS rounds, while the count is off by more
        than half of COUNT_TOLERANCE, of splits that make up the vertices the clean-up
        collapsed (the longest edges longer than 1 in the target metric, the longest
        first; too many: collapses of the shortest shorter than 1) and the same stage
        again with ``sweeps`` sweeps. Returns its record."""
        wm, metric, dim, target = self.wm, self.metric, self.dim, self.target
        t0 = time.perf_counter()
        closing, closing_search = self.sm, self.line_search
        if dim == 3 and self.known_f:  # the closing sweeps by the true local error (odt2)
            closing = get("odt2")
            closing_search = closing.minimises_known_f
        moved = nflips = n_coll = n_split = 0
        sweeps = max(self.sweeps, FINAL_SWEEPS)
        rounds = CLOSE_ROUNDS if dim == 3 and self.vertices is not None else 0
        for r in range(rounds + 1):
            if r:
                off = int(round(self.goal)) - len(wm.points)
                if abs(off) <= COUNT_TOLERANCE / 2 * self.goal:
                    break
                more = flips = fewer = 0
                if off > 0:
                    fd = metric.flip_data(wm.points, wm.cells, wm.vertex_origin)
                    self.h, fd, more, flips = split_passes(wm, target, metric, self.scale,
                                                           self.h, fd, off, 1.0, None)  # fmt: skip
                else:
                    fewer = collapse_passes(wm, self.scale * self.h, -off, 1.0)
                if not more + fewer:
                    break
                n_split, nflips, n_coll = n_split + more, nflips + flips, n_coll + fewer
                sweeps = self.sweeps
            m, f, c = self._close_round(closing, closing_search, sweeps)
            moved, nflips, n_coll = moved + m, nflips + f, n_coll + c
            self.h = target.tensors(wm.points)
        err = metric.error(wm.points, wm.cells, wm.vertex_origin)
        self.records.append(_record(wm, metric, self.records[-1].cycle, self.scale * self.h,
                                    n_split, n_coll, nflips, moved, time.perf_counter() - t0,
                                    "final", err))  # fmt: skip
        return self.records[-1]

    def _close_round(self, closing: Smoother, search: bool, sweeps: int) -> tuple[int, int, int]:
        """``sweeps`` closing sweeps of ``closing`` and, for tetrahedra, the sliver stage,
        edge removal and the clean-up of flat cells: (vertices moved, flips and removals,
        vertices collapsed)."""
        wm, metric, target = self.wm, self.metric, self.target
        slivers = extensions.SliverStage() if self.dim == 3 else None
        run = _smoothing(wm, metric, search, [slivers] if slivers else [],
                         self.scale * self.h)  # fmt: skip
        moved, nflips = _sweeps(run, closing, sweeps)
        n_coll = 0
        if slivers is not None:
            stages = [slivers.finish(run, 0.01)]
            mets = np.ascontiguousarray(self.scale * target.tensors(wm.points))
            nflips += _remove_edges(wm, mets)
            # the cells flat in Euclidean terms and poor in the metric that the operations
            # driven by the metric leave: by their Euclidean shape
            removed, n_coll = _clean(wm, mets)
            shape = (mets, CLEAN_SHAPE, CLEAN_HARD)
            slide = None  # the planes and lines: collapses along them keep them
            for _ in range(CLEAN_STAGES):
                if not len(flat_cells(wm.points, wm.cells, CLEAN_ANGLE, shape)):
                    break
                if slide is None:
                    slide = array_constraints(wm.points, wm.cells, wm.nbr, wm.cons,
                                              wm.fixed(), wm.pinned)  # fmt: skip
                stages.append(slivers.finish(run, CLEAN_TOLERANCE, CLEAN_ANGLE, shape, slide))
                more_removed, more = _clean(wm, mets)
                removed, n_coll = removed + more_removed, n_coll + more
            wm.drop_removed()
            moved += sum(s[0] for s in stages)
            nflips += sum(s[1] for s in stages) + removed
        return moved, nflips, n_coll

    def _boundary_distance(self) -> float | None:
        """The largest distance of the boundary and interface vertices from the model:
        on their hinted piece with a placement, else from the nearest piece (2D)."""
        if self.model is None:
            return None
        wm = self.wm
        v = _feature_vertices(wm)
        if not len(v):
            return 0.0
        if self.placement is not None and wm.model_hint is not None:
            hint = wm.model_hint[v]
            far = self.placement.boundary_distance(wm.points[v], hint)
            lost = v[hint < 0]
            return max(far, self.model.distance(wm.points[lost]))
        return self.model.distance(wm.points[v])

    def result(self, stop: str) -> AdaptResult:
        """The AdaptResult: the adapted mesh in the input's frame, why it stopped."""
        sm, error, vertices, goal = self.sm, self.error, self.vertices, self.goal
        detail = ""
        last = self.records[-1]  # after the closing stage, whose clean-up may remove vertices
        if stop == "cycles":
            if error is not None:
                detail = f"error {last.error:.4g} (target {error:.4g})"
            else:
                detail = f"{last.vertices} vertices (target {vertices})"
        elif stop == "converged" and error is None:
            if abs(last.vertices - goal) > COUNT_TOLERANCE * goal:  # the closing stage's doing
                stop = "off target"
                detail = f"{last.vertices} vertices after the closing stage (target {vertices})"
        elif stop == "converged" and error is not None and last.error > error:
            stop = "off target"
            detail = f"error {last.error:.4g} after the closing stage (target {error:.4g})"
        mesh, given = self.mesh, self.given
        distance = self._boundary_distance()
        area = float(np.abs(signed_volumes(self.wm.points, self.wm.cells)).sum())
        out, cell_parents, vertex_parents = _output(mesh, self.wm)
        if mesh is not given:  # the skeleton's vertices are some of the given mesh's
            skeleton = np.asarray(mesh.point_origin)
            vertex_parents = np.where(vertex_parents >= 0,
                                      skeleton[np.maximum(vertex_parents, 0)], -1)  # fmt: skip
        info = AdaptInfo(
            smoother=sm.name,
            equation=sm.equation,
            metric=(self.graded or self.metric).description,
            error_kind=self.metric.error_kind,
            p=self.p,
            target=f"{vertices} vertices" if vertices is not None else f"error {error:g}",
            dimension=self.dim,
            fixed_vertices=self.fixed,
            seconds=time.perf_counter() - self.t_start,
            boundary_distance=distance,
            area_change=area - self.area_in,
            relative_area_change=(area - self.area_in) / self.area_in if self.area_in else 0.0,
        )
        return AdaptResult(out, self.records, stop, detail, info, given, cell_parents,
                           vertex_parents)  # fmt: skip


def _feature_vertices(wm: WorkingMesh) -> np.ndarray:
    """The vertices on constrained edges (2D: boundary, interfaces, line elements)."""
    t, k = np.nonzero(wm.cons)
    c = wm.cells
    return np.unique(np.concatenate([c[t, (k + 1) % 3], c[t, (k + 2) % 3]]))


def _record(
    wm: WorkingMesh,
    metric: AnyMetric,
    cycle: int,
    mets: np.ndarray,
    split: int,
    collapsed: int,
    flips: int,
    moved: int,
    seconds: float,
    stage: str,
    err: float,
) -> CycleRecord:
    lo, _, _ = angle_stats(wm.points, wm.cells)
    mets = np.ascontiguousarray(mets)
    edges, _ = wm.edges_any_order()
    length = edge_lengths(wm.points, mets, edges)
    in_band = float(np.mean((length >= BAND[0]) & (length <= BAND[1])))
    shape = float(mean_ratios(wm.points, mets, wm.cells).min())
    return CycleRecord(
        cycle, int(len(wm.points)), int(wm.m), int(split), int(collapsed), int(flips),
        int(moved), float(err), float(lo), shape, float(length.max()), float(length.mean()),
        in_band, float(seconds), stage,
    )  # fmt: skip
