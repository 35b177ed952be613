"""The sweep loop: colour classes -> targets -> feasibility -> flips -> SweepRecord.

Gauss-Seidel as the paper means it: the free vertices are coloured so that no two of one
colour share a cell; the classes move one after another, each class at once (in
parallel, in the compiled sweep kernel). A vertex's move only changes the cells of its
own star, so within a class the exact error decreases of the moves add up, and odt1
never raises the error.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import flips, kernels
from .errors import OdtmeshError
from .geometry import angle_range, spatial_order
from .mesh import Mesh
from .metrics import Metric, iso
from .smoothers import Smoother, get
from .smoothers._sweep import sweep as sweep_kernel

#: a move may shrink a cell of the star to this fraction of the star's mean cell volume
#: and no further: targets that would invert or flatten a cell are pulled back
MIN_VOLUME_FRACTION = 1e-3
#: steps along blocking constraints towards the projection (18) of an infeasible target
SLIDES = 3
#: safety cap on the flips of one Lawson pass (each flip lowers the error, so it ends)
MAX_FLIPS = 10**9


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


def smooth(
    mesh: Mesh,
    smoother: str | Smoother = "odt1",
    metric: Metric | str | None = None,
    sweeps: int = 10,
    swap: bool = True,
    callback: Callable[[SweepRecord], bool | None] | None = None,
) -> Result:
    """Smooth ``mesh`` by ``sweeps`` Gauss-Seidel sweeps of ``smoother``.

    ``smoother``: a registry name (``laplace``, ``cvt1``, ``cvt2``, ``odt1``) or object.
    ``metric``: the function f (a Metric, a ``--metric`` spec string, or None for
    ``iso``). ``swap``: Lawson flips after every sweep. ``callback(record)`` is called for
    sweep 0 and after every sweep; returning False stops early. Boundary and interface
    vertices, and pinned vertices, do not move.
    """
    from .metrics import parse_metric

    if isinstance(sweeps, bool) or not isinstance(sweeps, (int, np.integer)) or sweeps < 0:
        raise OdtmeshError(f"sweeps must be a whole number >= 0, got {sweeps!r}")
    sm = get(smoother) if isinstance(smoother, str) else smoother
    d = mesh.dim
    if metric is None:
        metric = iso(d)
    elif isinstance(metric, str):
        metric = parse_metric(metric, d)
    if metric.dim != d:
        raise OdtmeshError(f"the metric is {metric.dim}D but the mesh is {d}D")
    if swap and d != 2:
        raise OdtmeshError("edge swaps are implemented for triangle meshes only; use --no-swap")

    state = _State(mesh, metric)
    records = [state.record(0, 0, 0, 0.0)]
    stop = "sweeps"
    if callback is not None and callback(records[0]) is False:
        return Result(mesh, records, "callback", state.info(sm))
    for s in range(1, sweeps + 1):
        t0 = time.perf_counter()
        moved = state.sweep(sm)
        nflips = state.flip() if swap else 0
        rec = state.record(s, moved, nflips, time.perf_counter() - t0)
        records.append(rec)
        if callback is not None and callback(rec) is False:
            stop = "callback"
            break
        if moved == 0 and nflips == 0:
            stop = "converged"
            break
    out = Mesh._trusted(mesh, *state.arrays())
    return Result(out, records, stop, state.info(sm))


class _State:
    """Mutable working copy of a mesh during smoothing.

    Internally vertices are renumbered along a space-filling curve and cells sorted by
    their first vertex, for memory locality; ``arrays()`` maps back, so the caller sees
    the input's numbering and every cell in its own slot.
    """

    def __init__(self, mesh: Mesh, metric: Metric) -> None:
        self.metric = metric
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
        nb = np.asarray(mesh.neighbours)[self.cperm]
        self.nbr = np.where(nb >= 0, cinv[np.maximum(nb, 0)], -1).astype(np.int64)
        self.cons = np.ascontiguousarray(np.asarray(mesh.constrained_facets)[self.cperm])
        self.free = np.ascontiguousarray(~np.asarray(mesh.fixed)[self.perm])
        ptr, inc_t, _ = kernels.incidence(self.cells, n)
        self.col = kernels.greedy_colouring(self.cells, self.free, ptr, inc_t)
        self.pending = np.zeros((0, 2), dtype=np.int64)
        self.colours = int(self.col.max() + 1) if self.free.any() else 0

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Points and cells in the input's numbering and cell order."""
        points = np.empty_like(self.points)
        points[self.perm] = self.points
        cells = np.empty_like(self.cells)
        cells[self.cperm] = self.perm[self.cells]
        return points, cells

    def info(self, sm: Smoother) -> dict[str, Any]:
        return {
            "smoother": sm.name,
            "equation": sm.equation,
            "metric": self.metric.description,
            "flip_rule": self.metric.flip_rule,
            "free_vertices": int(self.free.sum()),
            "colours": self.colours,
        }

    def record(self, sweep: int, moved: int, nflips: int, seconds: float) -> SweepRecord:
        lo, hi = angle_range(self.points, self.cells)
        err = self.metric.error(self.points, self.cells)
        return SweepRecord(sweep, err, moved, nflips, lo, hi, seconds)

    def sweep(self, sm: Smoother) -> int:
        n, d = self.points.shape
        ptr, inc_t, inc_k = kernels.incidence(self.cells, n)
        if len(self.pending):
            kernels.repair_colouring(self.col, self.cells, self.free, ptr, inc_t, self.pending)
            self.pending = np.zeros((0, 2), dtype=np.int64)
        order, class_ptr = kernels.class_order(self.col)
        self.colours = max(self.colours, len(class_ptr) - 1)
        if sm.needs_ring:
            aptr, adj = kernels.adjacency(self.cells, n, ptr, inc_t)
        else:
            aptr = adj = np.zeros(1, dtype=np.int64)
        h = np.ascontiguousarray(self.metric.vertex_hessians(self.points), dtype=np.float64)
        hinv = np.linalg.inv(h)
        return int(
            sweep_kernel(
                self.points,
                self.cells,
                ptr,
                inc_t,
                inc_k,
                order,
                class_ptr,
                sm.kind,
                h,
                hinv,
                np.eye(d),
                np.zeros(0),
                aptr,
                adj,
                MIN_VOLUME_FRACTION,
                SLIDES,
            )
        )

    def flip(self) -> int:
        h = np.ascontiguousarray(self.metric.vertex_hessians(self.points)[0], dtype=np.float64)
        n, made = flips.lawson(self.points, self.cells, self.nbr, self.cons, h, MAX_FLIPS)
        if n:
            self.pending = np.concatenate([self.pending, made])
        return int(n)
