"""The passes of an adaptation cycle on the working mesh, each a named step: the target
metric's tensors (``Target``), the splits of long edges and the collapses of short ones
in it, the error flips and the flips that raise the worst cell, the removal of poor
tetrahedral edges, the tetrahedral clean-up (``_clean``), the smoothing sweeps, and the
counts that set the scale of the target (``unit_count``, ``count_for_error``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import cast

import numpy as np

from odtmesh.errors import OdtmeshError
from odtmesh.kernels.shape import edge_lengths, mean_ratios
from odtmesh.kernels.simplex import signed_volumes
from odtmesh.metrics.gradation import GradedMetric
from odtmesh.metrics.tensors import (
    Expression,
    Field,
    FlipData,
    Metric,
    Quadratic,
    unit_density,
    usable,
)
from odtmesh.remesh import refine
from odtmesh.remesh.working import EDIT_VOLUME_FRACTION, WorkingMesh
from odtmesh.smoothers import Smoother
from odtmesh.smoothing import extensions
from odtmesh.smoothing.driver import Run
from odtmesh.smoothing.slivers import flat_cells

#: a metric as the steps take it: graded ones carry their field's interface
AnyMetric = Metric | GradedMetric


#: an edge longer than LONG in the target metric is split, one shorter than SHORT
#: collapsed ([1/sqrt 2, sqrt 2]: what a split and a collapse cannot leave behind, MMG's)
LONG = math.sqrt(2.0)


SHORT = 1.0 / math.sqrt(2.0)


#: the longest edge a collapse may make, by dimension
COLLAPSE_LONG = {2: LONG, 3: 3.0}


#: passes of splits and of collapses within one cycle, at most
SPLIT_PASSES = 30


COLLAPSE_PASSES = 6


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


#: triangles, the shape rule: a cell whose mean ratio in the target metric
#: (``shape.tri_mean_ratio``) is below this is poor. A poor cell is not bisected into a
#: worse one, a cap among them only on its base (``_splits_keep_shapes``); the flips that
#: raise the worst mean ratio start from the poor cells (``_flip_shapes``), and the caps
#: are split at their apex's foot and the apex collapsed (``remove_caps``)
MEAN_RATIO_FLOOR = 0.3


#: triangles: a cell below MEAN_RATIO_FLOOR whose largest angle in the target metric is
#: above this (degrees) is a cap
CAP_ANGLE = 120.0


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


#: a move may shrink a cell to this fraction of its star's mean and no further (the
#: smoothing's own floor is 1%: over many cycles that lets clusters of cells shrink)
MOVE_VOLUME_FRACTION = 0.1


#: with a field of tensors M (f unknown) the sweeps weight each cell by the density of
#: M's unit mesh, sqrt(det M), to this power (docs/paper.md, "Weighted ODT I"). 0 evens
#: the sizes out (the grading of a corner singularity lost), 1 follows M's density most
#: closely; 3/4 is the best of 0, 1/2, 3/4, 1 on the solver-loop examples
#: (benchmarks/README.md, "Weighted sweeps")
SWEEP_WEIGHT = 0.75


#: the error-target mode asks for at most this factor more (or fewer) vertices per cycle
MAX_GROWTH = 8.0


#: with f known, a cycle also splits the longest edge of every cell whose interpolation
#: error is above this many times the mean cell's (``_outliers``)
OUTLIER = 5.0


def _smoothing(
    wm: WorkingMesh,
    metric: AnyMetric,
    line_search: bool,
    exts: list[extensions.Extension],
    mets: np.ndarray | None = None,
) -> Run:
    """The driver's run on the working mesh as it now is, its angle guard at ANGLE_FLOOR;
    tetrahedral flips guarded by the mean ratio in ``mets`` (the target metric). With a
    field of tensors M the sweeps weight each cell by sqrt(det M)^SWEEP_WEIGHT
    (``unit_density``): the ODT step with one tensor per patch alone evens out the sizes
    that the splits and collapses graded."""
    # a GradedMetric stands in for its field (it forwards every attribute to it)
    weights = unit_density(metric, SWEEP_WEIGHT) if isinstance(metric, Field) else None
    run = Run(wm, cast(Metric, metric), weights, line_search, exts, guard=True)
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


class Target:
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


def unit_count(points: np.ndarray, cells: np.ndarray, h: np.ndarray) -> float:
    """The integral of sqrt(det H) over the mesh (the vertex values averaged per cell)."""
    root = np.sqrt(np.maximum(np.linalg.det(h), 0.0))
    vol = np.abs(signed_volumes(points, cells))
    return float(vol @ root[cells].mean(axis=1))


def count_for_error(n: int, err: float, target: float, dim: int) -> float:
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
    """Flips that raise the worst mean ratio in the target metric, from the cells below
    the floor (the worst first): triangles below MEAN_RATIO_FLOOR, each flip raising its
    pair's worst; tetrahedra below SHAPE_FLOOR, at the cost of at most SHAPE_BUDGET times
    ``error`` in the error of f."""
    mets = np.ascontiguousarray(mets, dtype=np.float64)
    q = mean_ratios(wm.points, mets, wm.cells)
    floor = MEAN_RATIO_FLOOR if wm.dim == 2 else SHAPE_FLOOR[3]
    bad = np.flatnonzero(q < floor)
    if not len(bad):
        return 0
    if wm.dim == 2:
        return wm.shape_flips(mets, bad[np.argsort(q[bad], kind="stable")], floor, 3 * wm.m)
    return wm.flip_shapes(
        *fd.arrays(),
        mets,
        bad[np.argsort(q[bad], kind="stable")],
        SHAPE_BUDGET * error,
        3 * wm.m,
    )


def _caps(wm: WorkingMesh, mets: np.ndarray, rows: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Triangles ``rows``, all below MEAN_RATIO_FLOOR in the target metric ``mets``:
    which are caps (a largest angle in the metric above CAP_ANGLE), the local index
    of each one's base (the edge opposite its largest angle, facet k opposite vertex k)
    and the apex's foot on it (the fraction from the base's first end, in the metric:
    each cell in the mean of its vertices' tensors)."""
    cells = wm.cells[rows]
    m = mets[cells].mean(axis=1)
    x = wm.points[cells]
    ev = np.stack([x[:, (k + 2) % 3] - x[:, (k + 1) % 3] for k in range(3)], axis=1)
    sq = np.einsum("cki,cij,ckj->ck", ev, m, ev)
    base = np.argmax(sq, axis=1)  # the largest angle is opposite the longest edge
    i = np.arange(len(rows))
    to_c = x[i, base] - x[i, (base + 1) % 3]
    foot = np.einsum("ci,cij,cj->c", to_c, m, ev[i, base]) / np.maximum(sq[i, base], 1e-300)
    other = np.take_along_axis(sq, np.stack([(base + 1) % 3, (base + 2) % 3], 1), 1)
    cos = (other.sum(axis=1) - sq[i, base]) / (2.0 * np.sqrt(other.prod(axis=1)) + 1e-300)
    return cos < math.cos(math.radians(CAP_ANGLE)), base, foot


def _split_caps(wm: WorkingMesh, mets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles: the caps (``_caps``), the worst first, each split on its base at the
    foot of its apex (kept EDIT_VOLUME_FRACTION from the base's ends): the cap becomes
    two cells with a short edge from its apex, for the apex to collapse into the new
    vertex (``remove_caps``). A flip cannot remove a cap whose base is a boundary or an
    interface, and where several cells lean on one base no flip helps either. No two
    chosen bases share a cell. Returns the new vertices, their caps' apexes and one end
    of each base."""
    none = np.zeros(0, dtype=np.int64)
    mets = np.ascontiguousarray(mets, dtype=np.float64)
    q = mean_ratios(wm.points, mets, wm.cells)
    bad = np.flatnonzero(q < MEAN_RATIO_FLOOR)
    if not len(bad):
        return none, none, none
    bad = bad[np.argsort(q[bad], kind="stable")]
    cap, base, foot = _caps(wm, mets, bad)
    chosen, at, taken = [], [], np.zeros(len(wm.cells), dtype=bool)
    lo = 2.0 * EDIT_VOLUME_FRACTION  # within split_edges' bounds, with a margin
    for i in np.flatnonzero(cap):
        t = bad[i]
        u = wm.nbr[t, base[i]]
        if taken[t] or (u >= 0 and taken[u]):
            continue
        taken[t] = True
        if u >= 0:
            taken[u] = True
        c = wm.cells[t]
        chosen.append((c[(base[i] + 1) % 3], c[(base[i] + 2) % 3], c[base[i]]))
        at.append(min(max(foot[i], lo), 1.0 - lo))
    if not chosen:
        return none, none, none
    abc = np.array(chosen, dtype=np.int64)
    return wm.split_edges(np.ascontiguousarray(abc[:, :2]), np.array(at)), abc[:, 2], abc[:, 0]


def remove_caps(wm: WorkingMesh, mets_of: Callable[[np.ndarray], np.ndarray]) -> tuple[int, int]:
    """Triangles: the caps poor in the target metric removed: each split at its apex's
    foot (``_split_caps``), then the collapse passes (``collapse_passes``: the short
    edges, the apexes' into their feet among them). Where both a new vertex and its
    apex stay, the new vertex goes again into an end of its base where the collapse
    rules allow (so that the split's needle is not left behind). ``mets_of(new)``: the
    target tensors at every vertex, the new vertices' appended. Returns (vertices
    added, vertices removed)."""
    new, apex, end = _split_caps(wm, mets_of(np.zeros(0, dtype=np.int64)))
    if not len(new):
        return 0, 0
    mets = np.ascontiguousarray(mets_of(new), dtype=np.float64)
    gone = collapse_passes(wm, mets, None, SHORT)
    both = wm.alive[new] & wm.alive[apex]
    gone += wm.collapse_edges(np.stack([new[both], end[both]], axis=1), mets,
                              COLLAPSE_LONG[2], SHAPE_FLOOR[2])  # fmt: skip
    return len(new), gone


def _remove_edges(wm: WorkingMesh, mets: np.ndarray) -> int:
    """Tetrahedra: passes (at most REMOVE_PASSES) over the edges of the cells below
    REMOVE_BELOW in the target metric, the worst cells first, each edge removed where a
    fan of its ring raises the worst mean ratio of its shell (``odtmesh.remesh.shells``).
    Returns the number of edges removed."""
    mets = np.ascontiguousarray(mets, dtype=np.float64)
    q = mean_ratios(wm.points, mets, wm.cells)
    bad = np.flatnonzero(q < REMOVE_BELOW)
    if not len(bad):
        return 0
    return wm.remove_edges(mets, bad[np.argsort(q[bad], kind="stable")], REMOVE_BELOW,
                           REMOVE_PASSES)  # fmt: skip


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


def split_passes(
    wm: WorkingMesh,
    target: Target,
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
        picked = _long_edges(wm, mets, most - made, outliers, longer, (target, scale))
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


def collapse_passes(wm: WorkingMesh, mets: np.ndarray, most: int | None, shorter: float) -> int:
    """Passes of collapses of the edges shorter than ``shorter`` (``_short_edges``), at
    most ``most`` (None: all that pass); the number of vertices removed. A candidate its
    vertex's star refused is not offered again while that star stays as it was (it would
    be refused again)."""
    removed = 0
    dim = wm.dim
    n = len(wm.points)
    refused = np.zeros(0, dtype=np.int64)  # keys b * n + a
    for _ in range(COLLAPSE_PASSES):
        cand = _short_edges(wm, mets, shorter)
        if most is not None:
            cand = cand[: 2 * (most - removed)]  # both directions of each edge
        if len(refused):
            cand = cand[~np.isin(cand[:, 0] * n + cand[:, 1], refused)]
        if not len(cand):
            break
        done, no, changed = wm.collapse_edges_detail(cand, mets, COLLAPSE_LONG[dim],
                                                     SHAPE_FLOOR[dim])  # fmt: skip
        removed += done
        if not done:
            break
        refused = np.concatenate([refused, cand[no, 0] * n + cand[no, 1]])
        refused = refused[~changed[refused // n]]  # refused before b's star changed
    return removed


def _long_edges(
    wm: WorkingMesh,
    mets: np.ndarray,
    most: int,
    outliers: np.ndarray | None = None,
    longer: float = LONG,
    target: tuple[Target, float] | None = None,
) -> np.ndarray:
    """The edges of one pass of conforming bisection: those longer than ``longer`` that
    are the longest long edge of every cell holding them (and of no nearly flat cell),
    the longest edge of each ``outliers`` cell counted as longer than all; of these the
    ``most`` longest. With the ``target`` and its scale (for its tensors away from the
    vertices), triangles: boundary and interface edges measured at points inside them
    too (``_sampled_lengths``), and the shape rule (``_splits_keep_shapes``), but for
    the outliers' edges."""
    if most <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    edges, ce = wm.edges_any_order()
    length = edge_lengths(wm.points, mets, edges)
    if target is not None and wm.dim == 2:
        _sampled_lengths(wm, edges, ce, length, *target)
    none = np.zeros(0, dtype=bool)
    long = length > longer
    if wm.placement is not None:  # chords too far from a curved boundary or interface
        long |= wm.placement.far_edges(wm, edges)
    ok = refine.bisection_votes(
        wm.points, wm.cells, ce, length, long, signed_volumes(wm.points, wm.cells),
        FLAT_CELL, none if outliers is None else outliers,
    )  # fmt: skip
    picked = _in_key_order(edges, np.flatnonzero(ok))
    if target is not None and wm.dim == 2 and len(picked):
        keep = _splits_keep_shapes(wm, mets, edges, length, ce, picked, *target)
        if outliers is not None:  # the error's splits go first
            keep |= np.isin(picked, ce[outliers])
        picked = picked[keep]
    if len(picked) > most:
        picked = _in_key_order(edges, picked[np.argsort(-length[picked], kind="stable")[:most]])
    out: np.ndarray = edges[picked]
    return out


#: triangles: the boundary and interface edges' lengths in the target metric are also
#: sampled at this many points inside them (``_sampled_lengths``)
EDGE_SAMPLES = 7


def _sampled_lengths(wm: WorkingMesh, edges: np.ndarray, ce: np.ndarray, length: np.ndarray,
                     target: Target, scale: float) -> None:  # fmt: skip
    """Triangles: the lengths of the boundary and interface edges (constrained facets) in
    the target metric raised, in place, to the largest over EDGE_SAMPLES evenly spaced
    points inside them of the length in the target's tensor there. The mean of the ends'
    tensors misses a layer that crosses an edge between its ends; inside the domain the
    splits of the edges around it find the layer, but only a split of the boundary edge
    itself puts vertices on the boundary in it (else the splits of the edges beside it
    crowd interior vertices against the boundary)."""
    e = np.unique(ce[wm.cons])
    if not len(e):
        return
    a, b = wm.points[edges[e, 0]], wm.points[edges[e, 1]]
    t = np.arange(1, EDGE_SAMPLES + 1) / (EDGE_SAMPLES + 1)
    x = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, a.shape[1])
    h = scale * target.tensors(x)
    v = np.repeat(b - a, EDGE_SAMPLES, axis=0)
    sq = np.einsum("ei,eij,ej->e", v, h, v).reshape(len(e), EDGE_SAMPLES)
    length[e] = np.maximum(length[e], np.sqrt(np.maximum(sq.max(axis=1), 0.0)))


#: triangles: a poor cell may be bisected into a worse one on an edge longer than this
#: in the target metric (``_splits_keep_shapes``)
UNRESOLVED = 2.0


def _splits_keep_shapes(wm: WorkingMesh, mets: np.ndarray, edges: np.ndarray,
                        length: np.ndarray, ce: np.ndarray, picked: np.ndarray,
                        target: Target, scale: float) -> np.ndarray:  # fmt: skip
    """Triangles: which of the ``picked`` edges (indices into ``edges``, ``length`` in the
    target metric) a bisection at the midpoint may split under the shape rule. A cap
    (``_caps``) is split on its base only: bisecting its side makes a flatter cap, and
    again, so that the splits beside a boundary edge crossing a layer its ends do not
    see crowd interior vertices against it (caps go by ``remove_caps``). Another cell
    below MEAN_RATIO_FLOOR is not bisected into a worse one (with the midpoint's own
    tensor) on an edge shorter than UNRESOLVED: where a cell crosses a layer that its
    vertices do not see, its long edges are split whatever the shapes."""
    keep = np.ones(len(picked), dtype=bool)
    sel = np.full(len(edges), -1, dtype=np.int64)
    sel[picked] = np.arange(len(picked))
    rows, ks = np.nonzero(sel[ce] >= 0)
    q = mean_ratios(wm.points, mets, wm.cells)[rows]
    poor = q < MEAN_RATIO_FLOOR
    rows, ks, q = rows[poor], ks[poor], q[poor]
    if not len(rows):
        return keep
    which = sel[ce[rows, ks]]  # the picked edge each poor cell holds
    cap, base, _ = _caps(wm, mets, rows)
    keep[which[cap & (base != ks)]] = False
    cells, n = wm.cells, len(wm.points)
    c, a, b = cells[rows, ks], cells[rows, (ks + 1) % 3], cells[rows, (ks + 2) % 3]
    mid = 0.5 * (wm.points[a] + wm.points[b])
    pts = np.concatenate([wm.points, mid])
    tens = np.concatenate([mets, scale * target.tensors(mid)])
    m = n + np.arange(len(rows))
    child = np.minimum(mean_ratios(pts, tens, np.stack([c, a, m], axis=1)),
                       mean_ratios(pts, tens, np.stack([c, m, b], axis=1)))  # fmt: skip
    keep[which[(child < q) & (length[picked[which]] <= UNRESOLVED)]] = False
    return keep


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
