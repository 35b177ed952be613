"""The sweep loop: colour classes -> targets -> feasibility -> flips -> SweepRecord.

Gauss-Seidel as the paper means it, vectorised: the free vertices are coloured so that
no two of one colour share a cell; the classes move one after another, each class at
once. A vertex's move only changes the cells of its own star, so within a class the
exact error decreases of the moves add up, and odt1 never raises the error.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import flips, topology
from .errors import OdtmeshError
from .geometry import angle_range, volume_gradients
from .mesh import Mesh
from .metrics import Metric, iso
from .smoothers import Patch, Smoother, get

#: a move may shrink a cell of the star to this fraction of the star's mean cell volume
#: and no further: targets that would invert or flatten a cell are pulled back
MIN_VOLUME_FRACTION = 1e-3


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
    out = Mesh._trusted(mesh, state.points, state.cells)
    return Result(out, records, stop, state.info(sm))


class _State:
    """Mutable working copy of a mesh during smoothing."""

    def __init__(self, mesh: Mesh, metric: Metric) -> None:
        self.metric = metric
        self.points = np.array(mesh.points)
        self.cells = np.array(mesh.cells)
        self.nbr = np.array(mesh.neighbours)
        self.cons = np.array(mesh.constrained_facets)
        self.free = ~mesh.fixed
        n = len(self.points)
        self.colours = topology.colour_vertices(n, topology.edges(self.cells), self.free)

    def info(self, sm: Smoother) -> dict[str, Any]:
        return {
            "smoother": sm.name,
            "equation": sm.equation,
            "metric": self.metric.description,
            "flip_rule": self.metric.flip_rule,
            "free_vertices": int(self.free.sum()),
            "colours": int(self.colours.max() + 1) if self.free.any() else 0,
        }

    def error(self) -> float:
        return float(np.sum(self.metric.cell_errors(self.points, self.cells)))

    def record(self, sweep: int, moved: int, nflips: int, seconds: float) -> SweepRecord:
        lo, hi = angle_range(self.points, self.cells)
        return SweepRecord(sweep, self.error(), moved, nflips, lo, hi, seconds)

    def sweep(self, sm: Smoother) -> int:
        cells, pts = self.cells, self.points
        c = cells.shape[1]
        col = self.colours[cells].ravel()
        entries = np.flatnonzero(col >= 0)
        entries = entries[np.argsort(col[entries], kind="stable")]
        classes = topology.colour_classes(self.colours)
        counts = np.bincount(col[entries], minlength=len(classes))
        groups = np.split(entries, np.cumsum(counts)[:-1])
        ring = _ring_by_class(cells, self.colours, len(classes)) if sm.needs_ring else None
        slot = np.empty(len(pts), dtype=np.intp)
        moved = 0
        for ci, (verts, ent) in enumerate(zip(classes, groups)):
            if verts.size == 0:
                continue
            t, k = ent // c, ent % c
            slot[verts] = np.arange(len(verts))
            owner = slot[cells[t, k]]
            x = pts[verts]
            facet = pts[cells[t[:, None], (k[:, None] + np.arange(1, c)) % c]]
            vol, grad = volume_gradients(x[owner], facet)
            patch = Patch(x, owner, facet, vol, grad, self.metric.hessians(x))
            if ring is not None:
                ro, rn = ring[ci]
                patch.ring_owner, patch.ring = slot[ro], pts[rn]
            new = feasible_moves(patch, sm.targets(patch))
            go = np.any(new != x, axis=1)
            pts[verts[go]] = new[go]
            moved += int(go.sum())
        return moved

    def flip(self) -> int:
        n, new_edges = flips.lawson(
            self.points, self.cells, self.nbr, self.cons, self.metric.cell_errors
        )
        if n:
            a, b = new_edges[:, 0], new_edges[:, 1]
            clash = self.free[a] & self.free[b] & (self.colours[a] == self.colours[b])
            if np.any(clash):
                col = self.colours.copy()
                col[np.maximum(a[clash], b[clash])] = -1
                self.colours = topology.colour_vertices(
                    len(self.points), topology.edges(self.cells), self.free, col
                )
        return n


def _limits(patch: Patch, base: np.ndarray, disp: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Per incident cell, the largest s with |tau|(base + s disp) >= floor (inf if none).

    |tau| is affine in the free vertex: |tau|(y) = |tau| + grad . (y - x), so each limit
    is exact.
    """
    vol = patch.vol + np.einsum("pi,pi->p", patch.grad, base[patch.owner] - patch.x[patch.owner])
    rate = np.einsum("pi,pi->p", patch.grad, disp[patch.owner])
    with np.errstate(divide="ignore", invalid="ignore"):
        lim = np.where(rate < 0, (vol - floor) / -rate, np.inf)
    return np.maximum(lim, 0.0)


def _argmin_per_owner(patch: Patch, values: np.ndarray, best: np.ndarray) -> np.ndarray:
    """For each star, one incident cell whose value equals the star's minimum ``best``."""
    hit = np.flatnonzero(values == best[patch.owner])
    arg = np.full(len(patch.x), -1, dtype=np.intp)
    arg[patch.owner[hit[::-1]]] = hit[::-1]
    return arg


def feasible_moves(patch: Patch, target: np.ndarray, slides: int = 3) -> np.ndarray:
    """The new positions: the target, or the best feasible point if it is not feasible.

    A target that would invert or flatten a cell of the star (below MIN_VOLUME_FRACTION
    of the star's mean cell volume) is replaced by a feasible point closer to it in the
    metric H, i.e. an approximation of the projection (18) onto the feasible set: first
    the point where the segment to the target leaves the set, then up to ``slides``
    steps along the blocking cell's constraint towards the target's projection onto it,
    each again stopped at the set's border. For odt1 the local error is
    E(x) = const + c ||x - x*||_H^2 (c > 0) with the connectivity fixed, so every step
    lowers it and the error never rises. Non-finite targets do not move.
    """
    v = len(patch.x)
    x = patch.x
    disp = target - x
    ok = np.all(np.isfinite(disp), axis=1)
    disp[~ok] = 0.0
    target = x + disp
    count = np.bincount(patch.owner, minlength=v)
    floor = (MIN_VOLUME_FRACTION * patch.patch_volume / np.maximum(count, 1))[patch.owner]
    lim = _limits(patch, x, disp, floor)
    step = np.ones(v)
    np.minimum.at(step, patch.owner, lim)
    pos = x + step[:, None] * disp
    blocked = step < 1
    if not np.any(blocked):
        return pos
    hinv = np.linalg.inv(patch.hessian[blocked])
    active = _argmin_per_owner(patch, lim, step)
    sub = np.flatnonzero(blocked)
    for _ in range(slides):
        p = active[sub]
        g = patch.grad[p]
        # the constraint's hyperplane {y : g . y = b}, |tau| = floor on it
        b = np.einsum("ij,ij->i", g, x[sub]) - patch.vol[p] + floor[p]
        hg = np.einsum("ijk,ik->ij", hinv, g)
        z = (
            target[sub]
            - hg
            * ((np.einsum("ij,ij->i", g, target[sub]) - b) / np.einsum("ij,ij->i", g, hg))[:, None]
        )
        d2 = np.zeros_like(pos)
        d2[sub] = z - pos[sub]
        lim = _limits(patch, pos, d2, floor)
        lim[p] = np.inf  # moving along its own hyperplane
        s2 = np.ones(v)
        np.minimum.at(s2, patch.owner, lim)
        pos[sub] += s2[sub, None] * d2[sub]
        active = _argmin_per_owner(patch, lim, s2)
        keep = s2[sub] < 1
        sub, hinv = sub[keep], hinv[keep]
        if sub.size == 0:
            break
    return pos


def _ring_by_class(
    cells: np.ndarray, colours: np.ndarray, ncol: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each colour class, (vertex, neighbour) pairs of the ring of each vertex."""
    e = topology.unique_edges(cells)
    u = np.concatenate([e[:, 0], e[:, 1]])
    v = np.concatenate([e[:, 1], e[:, 0]])
    cu = colours[u]
    keep = cu >= 0
    u, v, cu = u[keep], v[keep], cu[keep]
    order = np.argsort(cu, kind="stable")
    u, v, cu = u[order], v[order], cu[order]
    cut = np.cumsum(np.bincount(cu, minlength=ncol))[:-1]
    return list(zip(np.split(u, cut), np.split(v, cut)))
