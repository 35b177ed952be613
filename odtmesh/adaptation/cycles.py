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
take.

How the constants below were chosen, with the benchmark runs behind them, is in
benchmarks/README.md ("Adaptation constants: history").

The adaptation stops when the vertex count (or the error) is on target and a cycle
splits and collapses little (QUIET) or leaves the error where it was (STALL), else after
``cycles`` cycles.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np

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
    usable,
)
from odtmesh.model import build as build_model
from odtmesh.remesh import refine
from odtmesh.remesh.curved import Placement
from odtmesh.remesh.working import WorkingMesh
from odtmesh.smoothers import Smoother, get
from odtmesh.smoothing import extensions
from odtmesh.smoothing.driver import Run
from odtmesh.smoothing.slivers import flat_cells
from odtmesh.smoothing.surface import array_constraints

#: a metric as the steps take it: graded ones carry their field's interface
AnyMetric = Metric | GradedMetric

if TYPE_CHECKING:
    from odtmesh.fields.transfer import Located
    from odtmesh.io.highorder import HighOrder

# One line each on what a constant means; how the values were chosen (the benchmark
# runs behind them) is in benchmarks/README.md, "Adaptation constants: history".

#: an edge longer than LONG in the target metric is split, one shorter than SHORT
#: collapsed ([1/sqrt 2, sqrt 2]: what a split and a collapse cannot leave behind, MMG's)
LONG = math.sqrt(2.0)
SHORT = 1.0 / math.sqrt(2.0)
#: the longest edge a collapse may make, by dimension
COLLAPSE_LONG = {2: LONG, 3: 3.0}
#: the band the summary counts edges in
BAND = (0.7, 1.4)
#: vertices of a unit mesh per unit of integral sqrt(det M) (2D: two triangles of area
#: sqrt(3)/4 per vertex; 3D: about six regular tetrahedra of volume sqrt(2)/12)
KAPPA = {2: 2.0 / math.sqrt(3.0), 3: 12.0 / (6.0 * math.sqrt(2.0))}
#: passes of splits and of collapses within one cycle, at most
SPLIT_PASSES = 30
COLLAPSE_PASSES = 6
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
#: flips and moves never make a cell's smallest angle (triangles: in the metric of f;
#: tetrahedra: dihedral) smaller than min(this, the angle before, in degrees), nor
#: smaller than the input's worst where that is larger (the driver's angle guard)
ANGLE_FLOOR = 30.0
FLOOR_SIN = math.sin(math.radians(ANGLE_FLOOR))
#: a collapse (and a tetrahedral flip) never makes a cell's shape in the target metric
#: worse than min(this, the worst of what it replaces): triangles the sine of the
#: smallest angle (ANGLE_FLOOR), tetrahedra the mean ratio (``shape.tet_mean_ratio``,
#: 1 for the regular one)
SHAPE_FLOOR = {2: FLOOR_SIN, 3: 0.3}
#: tetrahedra: the flips that raise the worst mean ratio (``_flip_shapes``) may raise the
#: error of f by this fraction of it per pass
SHAPE_BUDGET = 0.01
#: tetrahedra: the shortest edge of a cell whose mean ratio in the metric is below this
#: is a collapse candidate, however long (the collapse then must improve the worst cell)
BAD_SHAPE = 0.1
#: tetrahedra: passes of edge removal (``_remove_edges``) on the edges of the cells whose
#: mean ratio in the target metric is below REMOVE_BELOW
REMOVE_PASSES = 3
REMOVE_BELOW = 0.5
#: tetrahedra: the closing clean-up (``_clean``) works on the cells with a dihedral
#: angle below CLEAN_ANGLE (degrees) and a mean ratio below CLEAN_SHAPE in the target
#: metric, in at most CLEAN_ROUNDS rounds
CLEAN_ANGLE = 5.0
CLEAN_SHAPE = 0.5
CLEAN_ROUNDS = 3
#: ... then, while such cells are left, at most CLEAN_STAGES sliver stages on them and on
#: every cell with a dihedral angle below CLEAN_HARD (degrees), each raising the error of
#: f by at most CLEAN_TOLERANCE of it
CLEAN_STAGES = 3
CLEAN_TOLERANCE = 0.003
CLEAN_HARD = 2.5
#: a move may shrink a cell to this fraction of its star's mean and no further (the
#: smoothing's own floor is 1%: over many cycles that lets clusters of cells shrink)
MOVE_VOLUME_FRACTION = 0.1
#: the error-target mode asks for at most this factor more (or fewer) vertices per cycle
MAX_GROWTH = 8.0
#: with f known, a cycle also splits the longest edge of every cell whose interpolation
#: error is above this many times the mean cell's (``_outliers``)
OUTLIER = 5.0
#: the splits of a cycle stop at this many times the vertex goal (the longest edges first)
OVERSHOOT = {2: 2.0, 3: 1.5}
#: a graded metric (``GradedMetric``) is graded at the scale of the target, which depends
#: on the graded tensors: at most this many rounds of grading and rescaling, until the
#: scale moves by less than GRADE_SCALE_TOLERANCE
GRADE_ROUNDS = 4
GRADE_SCALE_TOLERANCE = 0.01


@dataclass(frozen=True)
class CycleRecord:
    """One row of the adaptation log. Cycle 0 is the input."""

    cycle: int
    vertices: int
    cells: int
    split: int
    collapsed: int
    flips: int
    moved: int
    #: the error of f (its kind is in the result's info: exact for quadratic f, else
    #: quadrature)
    error: float
    #: smallest angle (3D: dihedral angle), degrees
    min_angle: float
    #: edge lengths in the cycle's target metric
    max_length: float
    mean_length: float
    #: fraction of the edges with length in BAND
    in_band: float
    seconds: float
    #: "input", "cycle" or "final" (the smoothing, and for tetrahedra the sliver stage,
    #: after the last cycle)
    stage: str = "cycle"

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class AdaptInfo:
    """What a run of ``adapt`` used and how long it took."""

    smoother: str
    #: the paper's equation of the smoother
    equation: str
    #: the function f, as ``Metric.description`` says it, and how its error is computed
    metric: str
    error_kind: str
    #: the L^p norm of the target metric
    p: float
    #: "N vertices" or "error E"
    target: str
    dimension: int
    #: the vertices no adaptation removes (corners, boundary and interface vertices
    #: where the geometric model allows no collapse, pinned)
    fixed_vertices: int
    seconds: float
    #: 2D: the largest distance of the output's boundary and interface vertices from the
    #: geometric model of the input's (``odtmesh.model``; 0 on polygons), None in 3D
    boundary_distance: float | None = None
    #: the output's area (3D: volume) minus the input's, and that over the input's
    area_change: float = 0.0
    relative_area_change: float = 0.0


@dataclass
class AdaptResult:
    """What ``adapt`` returns: the mesh, one record per cycle (0 = input), why it stopped."""

    mesh: Mesh
    records: list[CycleRecord]
    #: "converged" (on target, little changing or the error flat), "cycles" (the limit
    #: reached: the target is named in ``stop_detail``), "callback"
    stop_reason: str
    stop_detail: str = ""
    info: AdaptInfo | None = None
    input: Mesh | None = None

    #: (M,) the cell of ``input`` each adapted cell comes from (its labels, cell data;
    #: ``mesh.origin`` goes on back to the file that was read)
    cell_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: (N,) the vertex of ``input`` each adapted vertex is, -1 for a new one
    vertex_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def _source(self) -> Mesh:
        """The input mesh, which ``adapt`` always records (a result made without one has
        nothing to locate in or transfer from)."""
        if self.input is None:
            raise OdtmeshError("this AdaptResult has no input mesh to transfer from")
        return self.input

    def locate(self) -> Located:
        """Where every adapted vertex lies in the input: ``odtmesh.fields.transfer.Located``
        (the input cell holding it, its barycentric coordinates there)."""
        from odtmesh.fields.transfer import locate

        src = self._source()
        return locate(src.points, src.cells, self.mesh.points, self.mesh.cells,
                      self.cell_parents, np.arange(len(self.mesh.points)))  # fmt: skip

    def transfer(self, values: np.ndarray) -> np.ndarray:
        """Vertex values of the input (N_in, ...) at the adapted vertices: exact at input
        vertices that did not move, linear interpolation at new and moved ones (integer
        values: a new vertex takes its nearest input vertex's)."""
        from odtmesh.fields.transfer import PointTransfer

        src = self._source()
        t = PointTransfer(src.points, src.cells, self.mesh.points,
                          self.mesh.cells, self.cell_parents, self.vertex_parents)  # fmt: skip
        return t.values(values)

    def transfer_cells(self, values: np.ndarray) -> np.ndarray:
        """Cell values of the input (M_in, ...) on the adapted cells: each its parent's."""
        out: np.ndarray = np.asarray(values)[self.cell_parents]
        return out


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
        self.target = _Target(metric, hessian_floor, p)
        self.known_f = isinstance(metric, Expression)
        self.line_search = sm.minimises_known_f and self.known_f
        self.h = self.target.tensors(wm.points)
        self.density = _unit_count(wm.points, wm.cells, self.h)
        self.kappa = KAPPA[dim]
        n_now = len(wm.points)
        self.goal: float = vertices if vertices is not None else n_now
        err0, self.cell_err = _errors(wm, metric)
        if error is not None:
            self.goal = _count_for_error(n_now, err0, error, dim)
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
            self.target = _Target(self.metric, self.target.floor, self.p)
            self.h = self.target.tensors(self.wm.points)
            self.density = _unit_count(self.wm.points, self.wm.cells, self.h)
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
        self.h, fd, n_split, n_flip = _split_passes(
            wm, target, metric, self.scale, self.h, fd, most, LONG, _outliers(self.cell_err)
        )
        n_coll = _collapse_passes(wm, self.scale * self.h, None, SHORT)
        fd, more, flips, fewer, forced = self._make_up_count(fd)
        n_split, n_flip, n_coll = n_split + more, n_flip + flips, n_coll + fewer
        alive = wm.alive.copy()
        wm.drop_removed()
        self.h = self.h[alive][wm.reorder()]
        run = _smoothing(wm, metric, self.line_search, [], self.scale * self.h)
        fd = metric.flip_data(wm.points, wm.cells, wm.vertex_origin)
        n_flip += run.flip(fd)
        if dim == 3:  # flips move no vertex: the same flip data
            n_flip += _flip_shapes(wm, fd, self.scale * self.h, self.records[-1].error)
            n_flip += _remove_edges(wm, self.scale * self.h)
        moved, nflips = _sweeps(run, self.sm, self.sweeps)
        nflips += n_flip
        self.h = target.tensors(wm.points)
        if dim == 3:  # the moves leave cells poor in the metric behind (no vertex moves)
            nflips += _remove_edges(wm, self.scale * self.h)
        self.density = _unit_count(wm.points, wm.cells, self.h)
        err, self.cell_err = _errors(wm, metric)
        rec = _record(wm, metric, cycle, self.scale * self.h, n_split, n_coll, nflips, moved,
                      time.perf_counter() - t0, "cycle", err)  # fmt: skip
        self.records.append(rec)
        return rec, forced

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
                    self.h, fd, more, flips = _split_passes(
                        wm, self.target, self.metric, self.scale, self.h, fd, off, 1.0, None
                    )
                else:
                    fewer = _collapse_passes(wm, self.scale * self.h, -off, 1.0)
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
            self.goal = _count_for_error(n_now, err, error, dim)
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
        removal and the clean-up of flat cells (module docstring). Returns its record."""
        wm, metric, dim, target = self.wm, self.metric, self.dim, self.target
        t0 = time.perf_counter()
        slivers = extensions.SliverStage() if dim == 3 else None
        closing, closing_search = self.sm, self.line_search
        if dim == 3 and self.known_f:  # the closing sweeps by the true local error (odt2)
            closing = get("odt2")
            closing_search = closing.minimises_known_f
        run = _smoothing(wm, metric, closing_search, [slivers] if slivers else [],
                         self.scale * self.h)  # fmt: skip
        moved, nflips = _sweeps(run, closing, max(self.sweeps, FINAL_SWEEPS))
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
        self.h = target.tensors(wm.points)
        err = metric.error(wm.points, wm.cells, wm.vertex_origin)
        self.records.append(_record(wm, metric, self.records[-1].cycle, self.scale * self.h, 0,
                                    n_coll, nflips, moved, time.perf_counter() - t0, "final",
                                    err))  # fmt: skip
        return self.records[-1]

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
        elif (
            stop == "converged"
            and error is None
            and abs(last.vertices - goal) > (COUNT_TOLERANCE * goal)
        ):
            detail = f"{last.vertices} vertices after the closing stage (target {vertices})"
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


def _smoothing(
    wm: WorkingMesh,
    metric: AnyMetric,
    line_search: bool,
    exts: list[extensions.Extension],
    mets: np.ndarray | None = None,
) -> Run:
    """The driver's run on the working mesh as it now is, its angle guard at ANGLE_FLOOR;
    tetrahedral flips guarded by the mean ratio in ``mets`` (the target metric)."""
    # a GradedMetric stands in for its field (it forwards every attribute to it)
    run = Run(wm, cast(Metric, metric), None, line_search, exts, guard=True)
    run.floor_cos = min(run.floor_cos, math.cos(math.radians(ANGLE_FLOOR)))
    run.frac = MOVE_VOLUME_FRACTION
    if wm.dim == 3 and mets is not None:
        run.flip_shape = (np.ascontiguousarray(mets, dtype=np.float64), 1.0 - SHAPE_FLOOR[3])
    return run


def _sweeps(run: Run, sm: Smoother, n: int) -> tuple[int, int]:
    """``n`` sweeps of ``sm``, each followed by flips: (vertices moved, flips)."""
    moved = flips = 0
    for _ in range(n):
        moved += run.sweep(sm)
        flips += run.flip()
    return moved, flips


class _Target:
    """The unscaled target tensors H_p at points (eq. (3), with the Hessian floor)."""

    def __init__(self, metric: AnyMetric, floor: float, p: float) -> None:
        self.metric, self.floor, self.p = metric, floor, p

    def tensors(self, points: np.ndarray) -> np.ndarray:
        m = self.metric
        n, d = points.shape
        if isinstance(m, Quadratic):
            one = usable(m.hessian[None], self.floor, self.p)
            every: np.ndarray = np.broadcast_to(one, (n, d, d)).copy()
            return every
        if isinstance(m, Expression):
            return usable(m.fn.hessians(points), self.floor, self.p)
        if isinstance(m, Field):  # the background's tensors are already usable H_p
            return np.asarray(m.vertex_tensors(points, None), dtype=np.float64)
        raise OdtmeshError(f"adaptation cannot use the metric {m!r}")


def _unit_count(points: np.ndarray, cells: np.ndarray, h: np.ndarray) -> float:
    """The integral of sqrt(det H) over the mesh (the vertex values averaged per cell)."""
    root = np.sqrt(np.maximum(np.linalg.det(h), 0.0))
    vol = np.abs(signed_volumes(points, cells))
    return float(vol @ root[cells].mean(axis=1))


def _count_for_error(n: int, err: float, target: float, dim: int) -> float:
    """The vertex count at which the error, falling as N^(-2/n), reaches ``target``."""
    if not err > 0:
        return float(n)
    want = n * (err / target) ** (dim / 2.0)
    return float(min(max(want, n / MAX_GROWTH), n * MAX_GROWTH))


def _extend(fd: FlipData, metric: AnyMetric, new_points: np.ndarray) -> FlipData:
    """The flip data with the new vertices' appended (per-vertex data only)."""
    if fd.hessians.shape[0] == 1 and not len(fd.values):
        return fd  # one Hessian everywhere
    more = metric.flip_data(new_points, None, None)
    return FlipData(
        np.concatenate([fd.hessians, more.hessians]),
        np.concatenate([fd.values, more.values]),
        np.concatenate([fd.convex, more.convex]),
    )


def _flip(wm: WorkingMesh, fd: FlipData, mets: np.ndarray) -> int:
    """A pass of flips by the error of f between split passes, guarded in the target
    metric (triangles at ANGLE_FLOOR, tetrahedra by the mean ratio at SHAPE_FLOOR; the
    driver's flips come with the sweeps)."""
    mets = np.ascontiguousarray(mets, dtype=np.float64)
    if wm.dim == 3:
        floor, shape = 1.0 - SHAPE_FLOOR[3], mets
    else:
        floor, shape = math.cos(math.radians(ANGLE_FLOOR)), None
    return wm.flip(
        *fd.arrays(),
        mets,
        floor,
        3 * wm.m,
        shape,
    )


def _flip_shapes(wm: WorkingMesh, fd: FlipData, mets: np.ndarray, error: float) -> int:
    """Tetrahedra: flips that raise the worst mean ratio in the target metric, from the
    cells below SHAPE_FLOOR (the worst first), at the cost of at most SHAPE_BUDGET times
    ``error`` in the error of f."""
    mets = np.ascontiguousarray(mets, dtype=np.float64)
    q = mean_ratios(wm.points, mets, wm.cells)
    bad = np.flatnonzero(q < SHAPE_FLOOR[3])
    if not len(bad):
        return 0
    return wm.flip_shapes(
        *fd.arrays(),
        mets,
        bad[np.argsort(q[bad], kind="stable")],
        SHAPE_BUDGET * error,
        3 * wm.m,
    )


def _remove_edges(wm: WorkingMesh, mets: np.ndarray) -> int:
    """Tetrahedra: passes (at most REMOVE_PASSES) over the edges of the cells below
    REMOVE_BELOW in the target metric, the worst cells first, each edge removed where a
    fan of its ring raises the worst mean ratio of its shell (``odtmesh.remesh.shells``).
    Returns the number of edges removed."""
    mets = np.ascontiguousarray(mets, dtype=np.float64)
    done = 0
    for _ in range(REMOVE_PASSES):
        q = mean_ratios(wm.points, mets, wm.cells)
        bad = np.flatnonzero(q < REMOVE_BELOW)
        if not len(bad):
            break
        n = wm.remove_edges(mets, bad[np.argsort(q[bad], kind="stable")])
        done += n
        if not n:
            break
    return done


def _clean(wm: WorkingMesh, mets: np.ndarray) -> tuple[int, int]:
    """Tetrahedra, after the last sweeps: rounds (at most CLEAN_ROUNDS) of edge removal
    and collapses on the cells with a dihedral angle below CLEAN_ANGLE and a mean ratio
    below CLEAN_SHAPE in the target metric ``mets`` (a cell flat in Euclidean terms but
    good in the metric is what an anisotropic f asks for), the worst first, judged by the
    Euclidean mean ratio (a removal's best fan must raise the shell's worst; a collapse
    must not lower its star's worst below min(SHAPE_FLOOR, that worst), its edges in any
    length): the operations driven by the metric leave these behind (module docstring).
    Returns (edges removed, vertices removed)."""
    eye = np.eye(3)[None]  # Euclidean
    shape = (mets, CLEAN_SHAPE, 0.0)
    removed = collapsed = 0
    for _ in range(CLEAN_ROUNDS):
        bad = flat_cells(wm.points, wm.cells, CLEAN_ANGLE, shape)
        n = wm.remove_edges(eye, bad) if len(bad) else 0
        bad = flat_cells(wm.points, wm.cells, CLEAN_ANGLE, shape)
        k = 0
        if len(bad):
            e = wm.edges_of(bad)
            e = e[np.argsort(edge_lengths(wm.points, eye, e), kind="stable")]
            k = wm.collapse_edges(_both_ways(e), eye, math.inf, SHAPE_FLOOR[3])
        removed, collapsed = removed + n, collapsed + k
        if not n + k:
            break
    return removed, collapsed


#: a cell flatter than this (volume over its longest edge to the power d) is not split
FLAT_CELL = 1e-4


def _errors(wm: WorkingMesh, metric: AnyMetric) -> tuple[float, np.ndarray | None]:
    """The error of f as the log gives it and, with f known (``expr:``), the cells'
    errors that it sums (else None)."""
    if isinstance(metric, Expression):
        cell = metric.cell_errors(wm.points, wm.cells)
        return float(cell.sum()), cell
    return metric.error(wm.points, wm.cells, wm.vertex_origin), None


def _outliers(cell_err: np.ndarray | None) -> np.ndarray | None:
    """The cells whose interpolation error (``_errors``: f known) is above OUTLIER times
    the mean cell's. The target metric is sampled at the vertices, so a cell that a thin
    layer crosses between its vertices looks small in it."""
    if cell_err is None:
        return None
    out: np.ndarray = cell_err > OUTLIER * cell_err.mean()
    return out


def _split_passes(
    wm: WorkingMesh,
    target: _Target,
    metric: AnyMetric,
    scale: float,
    h: np.ndarray,
    fd: FlipData,
    most: int,
    longer: float,
    outliers: np.ndarray | None,
) -> tuple[np.ndarray, FlipData, int, int]:
    """Passes of splits (``_long_edges``), each followed by flips, until none is left or
    ``most`` vertices are new: (the tensors and flip data with the new vertices', the
    vertices made, the flips)."""
    made = flips = 0
    mets = scale * h
    for _ in range(SPLIT_PASSES):
        picked = _long_edges(wm, mets, most - made, outliers, longer)
        outliers = None
        if not len(picked):
            break
        new = wm.split_edges(picked)
        h = np.concatenate([h, target.tensors(wm.points[new])])
        mets = scale * h
        made += len(new)
        fd = _extend(fd, metric, wm.points[new])
        flips += _flip(wm, fd, mets)
    return h, fd, made, flips


def _collapse_passes(wm: WorkingMesh, mets: np.ndarray, most: int | None, shorter: float) -> int:
    """Passes of collapses of the edges shorter than ``shorter`` (``_short_edges``), at
    most ``most`` (None: all that pass); the number of vertices removed."""
    removed = 0
    dim = wm.dim
    for _ in range(COLLAPSE_PASSES):
        cand = _short_edges(wm, mets, shorter)
        if most is not None:
            cand = cand[: 2 * (most - removed)]  # both directions of each edge
        done = (wm.collapse_edges(cand, mets, COLLAPSE_LONG[dim], SHAPE_FLOOR[dim])
                if len(cand) else 0)  # fmt: skip
        removed += done
        if not done:
            break
    return removed


def _long_edges(
    wm: WorkingMesh,
    mets: np.ndarray,
    most: int,
    outliers: np.ndarray | None = None,
    longer: float = LONG,
) -> np.ndarray:
    """The edges of one pass of conforming bisection: those longer than ``longer`` that
    are the longest long edge of every cell holding them (and of no nearly flat cell),
    the longest edge of each ``outliers`` cell counted as longer than all; of these the
    ``most`` longest."""
    if most <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    edges, ce = wm.edges_any_order()
    length = edge_lengths(wm.points, mets, edges)
    none = np.zeros(0, dtype=bool)
    long = length > longer
    if wm.placement is not None:  # chords too far from a curved boundary or interface
        long |= wm.placement.far_edges(wm, edges)
    ok = refine.bisection_votes(
        wm.points, wm.cells, ce, length, long, signed_volumes(wm.points, wm.cells),
        FLAT_CELL, none if outliers is None else outliers,
    )  # fmt: skip
    picked = _in_key_order(edges, np.flatnonzero(ok))
    if len(picked) > most:
        picked = _in_key_order(edges, picked[np.argsort(-length[picked], kind="stable")[:most]])
    out: np.ndarray = edges[picked]
    return out


def _in_key_order(edges: np.ndarray, which: np.ndarray) -> np.ndarray:
    """``which`` (indices into ``edges``) sorted by their edges (a, then b): what the
    passes pick and in which order does not depend on how the edges are numbered."""
    e = edges[which]
    return which[np.lexsort((e[:, 1], e[:, 0]))]


def _short_edges(wm: WorkingMesh, mets: np.ndarray, shorter: float = SHORT) -> np.ndarray:
    """Collapse candidates (b, a), shortest edge first, both directions of each: the
    edges shorter than ``shorter`` and, for tetrahedra, the shortest edge of each cell
    whose mean ratio in the metric is below BAD_SHAPE."""
    edges, ce = wm.edges_any_order()
    length = edge_lengths(wm.points, mets, edges)
    pick = length < shorter
    if wm.dim == 3 and BAD_SHAPE > 0:
        bad = mean_ratios(wm.points, mets, wm.cells) < BAD_SHAPE
        rows = ce[bad]
        pick[rows[np.arange(len(rows)), np.argmin(length[rows], axis=1)]] = True
    short = _in_key_order(edges, np.flatnonzero(pick))
    short = short[np.argsort(length[short], kind="stable")]
    return _both_ways(edges[short])


def _both_ways(e: np.ndarray) -> np.ndarray:
    """Collapse candidates (b, a) of the edges e (K, 2): (e0, e1), (e1, e0) for each, in
    the edges' order."""
    return np.stack([e, e[:, ::-1]], axis=1).reshape(-1, 2)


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
    edges, _ = wm.edges_any_order()
    length = edge_lengths(wm.points, np.ascontiguousarray(mets), edges)
    in_band = float(np.mean((length >= BAND[0]) & (length <= BAND[1])))
    return CycleRecord(
        cycle, int(len(wm.points)), int(wm.m), int(split), int(collapsed), int(flips),
        int(moved), float(err), float(lo), float(length.max()), float(length.mean()),
        in_band, float(seconds), stage,
    )  # fmt: skip


def _high_order(mesh: Mesh) -> HighOrder | None:
    """The higher-order nodes of the mesh's source (``odtmesh.io.highorder``), or None:
    adaptation changes the first-order skeleton, and the writer gives each new cell
    nodes of its source cell's order."""
    ho: HighOrder | None = getattr(mesh.source, "high_order", None)
    return ho


def _skeleton(mesh: Mesh) -> Mesh:
    """A higher-order mesh without its cells' other nodes (the first-order skeleton
    adaptation works on; ``point_origin`` keeps the source's numbering), else ``mesh``."""
    ho = _high_order(mesh)
    if ho is None or mesh.point_origin is not None:  # an adapted mesh is its skeleton
        return mesh
    keep = np.ones(len(mesh.points), dtype=bool)
    keep[ho.nodes[ho.used]] = False
    keep[np.asarray(mesh.cells).ravel()] = True
    idx = np.flatnonzero(keep)
    new = np.full(len(mesh.points), -1, dtype=np.int64)
    new[idx] = np.arange(len(idx))
    cons = lines = None
    if mesh.constrained is not None:
        cons = (new[np.asarray(mesh.constrained)], np.arange(len(mesh.constrained)))
    if mesh.line_elements is not None:
        lines = (new[np.asarray(mesh.line_elements)], np.arange(len(mesh.line_elements)))
    return Mesh._trusted(mesh, np.asarray(mesh.points)[idx], new[np.asarray(mesh.cells)],
                         constrained=cons, point_origin=idx, lines=lines)  # fmt: skip


def _output(mesh: Mesh, wm: WorkingMesh) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """The adapted mesh in the input's frame: surviving input vertices first (in their
    order), then the new ones; each cell with its input cell. Also each cell's and each
    vertex's parent in ``mesh`` (the mesh's own origins go on back to the file)."""
    wm.release()
    points, cells, origin, vorigin, new_id = wm.compact()
    facets = (new_id[wm.facets], wm.facet_origin) if wm.facets_edited else None
    lines = (new_id[wm.lines], wm.line_origin) if wm.lines_edited else None
    out = Mesh._trusted(mesh, points, cells, origin, facets, point_origin=vorigin, lines=lines)
    return out, np.asarray(origin, dtype=np.int64), np.asarray(vorigin, dtype=np.int64)
