"""Smoothing one mesh on several MPI ranks: ``mpiexec -n P odtmesh smooth IN.pvtu``.

Each rank holds one part of the mesh (its pieces of a .pvtu, or its part of a single
file that rank 0 read and partitioned) and never the whole. The run has three stages,
each the serial smoother (``driver.smooth``, every option) on what a rank holds:

1. **Parts.** Every rank smooths its part with the vertices it shares with other parts
   pinned (the partition interfaces are frozen, as in ParMmg). No communication.
2. **Interfaces.** Around the frozen interfaces, the cells within ``RINGS`` rings of an
   interface vertex move to one rank (``band_owner``: one of the two ranks sharing the
   vertex, the lowest where more meet; where two such bands meet, the lower rank's),
   which smooths that band with the vertices more than ``MOVING`` rings away, and every
   vertex some cell of which stayed elsewhere, pinned. The bands' cells stay there: the
   partition moved, and the old interfaces are inside a part.
3. **Junctions.** The interface vertices stage 2 could not move (pinned where bands of
   two ranks met, or held by the angle guard) and their rings go to rank 0, which
   smooths them the same way.

A vertex the serial run moves is free in at least one stage. Stage 1 runs the sweeps
the user asked for on the whole mesh; stages 2 and 3 run as many on their bands (a
band vertex gets more sweeps than in a serial run, where it has converged further).

Errors are collective: whatever a rank meets is gathered, rank 0 prints it, every rank
exits with status 1. Output pieces are written into a temporary directory and moved
into place only when every rank has written its own; the index is written last.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import meshio
import numpy as np

from odtmesh.errors import MeshError, OdtmeshError
from odtmesh.io import pvtu
from odtmesh.io.extract import from_meshio
from odtmesh.io.formats import is_pvtu
from odtmesh.io.pins import fix_tag_pins
from odtmesh.io.pvtu import GLOBAL_POINT, OWNER
from odtmesh.io.reading import read as read_mesh
from odtmesh.io.writing import to_meshio, write
from odtmesh.kernels import compiled, topology
from odtmesh.kernels.geometry import angle_stats, reoriented
from odtmesh.kernels.simplex import signed_volumes
from odtmesh.mesh import Mesh, _readable
from odtmesh.metrics.tensors import HESSIAN_FLOOR, Metric, parse_metric
from odtmesh.parallel import partition
from odtmesh.parallel.launcher import under_launcher
from odtmesh.smoothing.driver import (
    Result,
    SmoothInfo,
    SweepRecord,
    floor_cos,
    smooth_arguments,
    smooth_from_floor,
)

#: the bands of stage 2 and 3: cells within this many rings of an interface vertex
RINGS = 6
#: the vertices of a band that move: within this many rings of an interface vertex
MOVING = 3
_DIST = "odtmesh:rings"
_FREE = "odtmesh:free"
NEVER = np.iinfo(np.int64).max


class Elsewhere(OdtmeshError):
    """An error another rank met; rank 0 reports it, the others exit quietly."""

    def __init__(self) -> None:
        super().__init__("")


class _Single:
    """The communicator of a run without MPI (one rank)."""

    rank = 0
    size = 1

    def allgather(self, x):
        return [x]

    def gather(self, x, root=0):
        return [x]

    def bcast(self, x, root=0):
        return x

    def scatter(self, xs, root=0):
        return xs[0]

    def alltoall(self, xs):
        return list(xs)


def world():
    """MPI's world communicator under a launcher, else a one-rank stand-in."""
    if not under_launcher():
        return _Single()
    try:
        from mpi4py import MPI
    except ImportError:
        raise OdtmeshError(
            "running under mpiexec needs mpi4py: pip install 'odtmesh[mpi]'"
        ) from None
    comm = MPI.COMM_WORLD
    _share_cores(comm.Split_type(MPI.COMM_TYPE_SHARED).size)
    return comm


def _share_cores(local_ranks: int) -> None:
    """Give each rank its share of the node's cores for the compiled kernels' threads
    (numba would start one thread per core on every rank), unless NUMBA_NUM_THREADS
    says otherwise. A rank with one core runs the serial builds of every kernel (the
    ahead-of-time ones where the install built them): a parallel build on one thread
    only costs its compilation, numba's import and its memory. So does a rank alone on
    its node but confined to one core (``taskset``, ``srun --cpus-per-task=1``). numba
    is not imported for this: a rank whose piece is below ``compiled.PARALLEL_FROM``
    cells never imports it."""
    if "NUMBA_NUM_THREADS" in os.environ:
        return
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    share = (cores or 1) // max(local_ranks, 1)
    if share <= 1:
        compiled.PARALLEL_FROM = sys.maxsize
        return
    if local_ranks <= 1:
        return
    if "numba" not in sys.modules:  # numba reads it when a parallel build first needs it
        os.environ["NUMBA_NUM_THREADS"] = str(share)
        return
    import numba

    # numba.config sets its options at import, through globals(): no attribute to type
    numba.set_num_threads(min(numba.config.NUMBA_NUM_THREADS, share))  # type: ignore[attr-defined]


def collective(comm, fn: Callable[[], Any]) -> Any:
    """Run ``fn`` on every rank; if it failed on any, raise there on every rank (rank 0
    the first rank's message, the others ``Elsewhere``)."""
    err = None
    out = None
    try:
        out = fn()
    except OdtmeshError as exc:
        err = str(exc) or "an error on another rank"
    except Exception as exc:  # a bug on one rank must not leave the others waiting
        if os.environ.get("ODTMESH_DEBUG"):
            import traceback

            traceback.print_exc()
        msg = " ".join(str(exc).split())
        err = (
            f"internal error on rank {comm.rank} ({type(exc).__name__}: {msg}); please "
            "report it (set ODTMESH_DEBUG=1 for the traceback)"
        )
    errs = comm.allgather(err)
    first = next((e for e in errs if e), None)
    if first is not None:
        if comm.rank == 0:
            raise OdtmeshError(first)
        raise Elsewhere()
    return out


@dataclass
class Part:
    """What one rank holds: a meshio piece with global ids, and the mesh's field data."""

    piece: meshio.Mesh
    field_data: dict
    #: global ids of this rank's points that other ranks may hold too (a superset: the
    #: first interfaces and every point of a band sent or received)
    maybe_shared: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def local(self, gids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The local indices of those of ``gids`` this rank holds, and which those are."""
        gid = self.gid
        if not len(gid):
            return np.zeros(0, dtype=np.int64), np.zeros(len(gids), dtype=bool)
        order = np.argsort(gid)
        pos = np.minimum(np.searchsorted(gid[order], gids), len(gid) - 1)
        here = gid[order][pos] == gids
        return order[pos[here]], here

    @property
    def gid(self) -> np.ndarray:
        return np.asarray(self.piece.point_data[GLOBAL_POINT], dtype=np.int64)


def read(comm, path: Path, material: str | None) -> Part:
    """This rank's part: its pieces of a .pvtu (pieces k with k mod P = rank), or of a
    single file that rank 0 reads and partitions by METIS."""
    p, r = comm.size, comm.rank
    if is_pvtu(path):

        def mine() -> Part:
            paths, field_data = pvtu.read_index(path)
            if len(paths) < p:
                raise MeshError(
                    f"'{path}' has {len(paths)} pieces, fewer than the {p} ranks: make "
                    f"{p} or more with odtmesh partition -n {p}"
                )
            got = [pvtu.read_piece(paths[k], k, len(paths)) for k in range(r, len(paths), p)]
            return Part(pvtu.join(got) if len(got) > 1 else got[0], field_data)

        return collective(comm, mine)

    def whole():
        if r != 0:
            return None
        mesh = read_mesh(path, material=material)
        m = mesh.source.meshio_mesh
        return partition.split(m, p), dict(m.field_data)

    got = collective(comm, whole)
    pieces, field_data = got if r == 0 else (None, None)
    return Part(comm.scatter(pieces, root=0), comm.bcast(field_data, root=0))


def rendezvous(comm, gids: np.ndarray, columns: list[np.ndarray], ops: list) -> list[np.ndarray]:
    """Reduce values of points held by several ranks: for this rank's points ``gids``
    (global ids) and one value per point in each of ``columns``, the reduction
    (``np.minimum``, ``np.maximum``, ``np.add``) over every rank holding the point. One
    exchange through the rank ``gid mod P``, so no rank learns more than its share."""
    p = comm.size
    gids = np.asarray(gids, dtype=np.int64)
    table = np.stack([gids] + [np.asarray(c, dtype=np.int64) for c in columns])
    dest = gids % p
    recv = comm.alltoall([table[:, dest == q] for q in range(p)])
    src = np.concatenate([np.full(x.shape[1], s, dtype=np.int64) for s, x in enumerate(recv)])
    allt = np.concatenate(recv, axis=1)
    order = np.argsort(allt[0], kind="stable")
    allt, src = allt[:, order], src[order]
    uniq, start = np.unique(allt[0], return_index=True)
    where = np.searchsorted(uniq, allt[0])
    reduced = [
        op.reduceat(allt[1 + c], start)[where] if len(start) else allt[1 + c]
        for c, op in enumerate(ops)
    ]
    back = comm.alltoall(
        [np.stack([allt[0][src == s]] + [r[src == s] for r in reduced]) for s in range(p)]
    )
    got = np.concatenate(back, axis=1)
    o = np.argsort(got[0], kind="stable")
    pos = np.searchsorted(got[0][o], gids)
    return [got[1 + c][o][pos] for c in range(len(ops))]


def shared(comm, gids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For this rank's points ``gids``: how many ranks hold each, the lowest of them,
    and the sum of their numbers."""
    ones = np.ones(len(gids), dtype=np.int64)
    rank = np.full(len(gids), comm.rank, dtype=np.int64)
    count, lowest, total = rendezvous(comm, gids, [ones, rank, rank], [np.add, np.minimum, np.add])
    return count, lowest, total


def band_owner(count: np.ndarray, lowest: np.ndarray, total: np.ndarray) -> np.ndarray:
    """The rank whose band takes an interface vertex: of two ranks a < b, a when a + b is
    even and b when it is odd (so that each rank takes about half of its interfaces);
    the lowest where three or more meet."""
    highest = total - lowest
    return np.where((count == 2) & (total % 2 == 1), highest, lowest)


def _mesh_boundary(mesh) -> np.ndarray:
    """The vertices of a Mesh on its boundary (from the neighbours it computed)."""
    cells = np.asarray(mesh.cells)
    nbr = np.asarray(mesh.neighbours)
    out = [np.delete(cells[nbr[:, k] < 0], k, axis=1).ravel() for k in range(cells.shape[1])]
    return np.unique(np.concatenate(out))


def _mesh(piece: meshio.Mesh, material: str | None):
    return from_meshio(piece, None, None, material, share=True)


@dataclass
class Stage:
    """One rank's records of a stage and what the combined rows need besides them."""

    name: str
    records: list[SweepRecord]
    #: the error, angle range and small-angle count of the cells the stage left alone
    rest: tuple[float, float, float, int]
    comm_seconds: float
    #: what the run used (None: the rank had no cells in the stage)
    info: SmoothInfo | None
    stop_reason: str = ""


def _prepare(piece: meshio.Mesh, options: dict, material: str | None) -> tuple[Mesh, Metric]:
    """The Mesh of a piece and the metric of f on it (``field:`` reads its point data)."""
    mesh = _mesh(piece, material)
    metric = parse_metric(
        options["metric"], mesh.dim, mesh, options["hessian_floor"], options["lp"]
    )
    return mesh, metric


def _run(
    mesh, metric, pinned: np.ndarray, options: dict, floor: float | None, callback
) -> tuple[meshio.Mesh, Result]:
    """Smooth a piece's Mesh with ``pinned`` vertices also fixed; the result as meshio.
    ``mesh`` lets go of its derived arrays (its copy shares them, and the smoothing lets
    go of the copy's): the caller still holds ``mesh``, and its neighbours alone are
    48 MB at 2x10^6 cells."""
    source, mesh = mesh, mesh.with_pinned(pinned)
    source.forget_derived()
    opts = {k: v for k, v in options.items() if k not in ("metric", "hessian_floor", "lp")}
    tags = opts.pop("fix_tags", ())
    if tags:
        opts["pin"] = fix_tag_pins(mesh, list(tags))
    res = smooth_from_floor(mesh, floor, metric=metric, callback=callback,
                            **smooth_arguments(opts))  # fmt: skip
    return to_meshio(res.mesh), res


def _rings(cells: np.ndarray, n: int, seeds: np.ndarray, labels: np.ndarray):
    """Rings from ``seeds`` through the cells: each vertex's distance (in rings, up to
    RINGS; NEVER beyond) and the lowest seed label within RINGS rings (NEVER beyond);
    with them the vertex -> cell incidence (ptr, inc_t) and the cells with a vertex
    within RINGS rings. Only the cells around the seeds are visited, not the part."""
    # incidence, not vertex_cells: the ahead-of-time build exports it (a rank on one
    # core imports no numba), and the local indices are only 8 bytes per entry more
    ptr, inc_t, _ = topology.incidence(cells, n)
    dist = np.full(n, NEVER, dtype=np.int64)
    dist[seeds] = 0
    front = np.unique(seeds)
    seen = np.zeros(len(cells), dtype=bool)
    reached = []  # the cells first met around each ring's vertices, rings 0 to RINGS
    for ring in range(RINGS + 1):
        near = np.unique(inc_t[topology.star_entries(ptr, front)[1]])
        near = near[~seen[near]]
        seen[near] = True
        reached.append(near)
        if ring < RINGS:
            v = cells[near].ravel()
            front = np.unique(v[dist[v] == NEVER])
            dist[front] = ring + 1
    # the lowest label spreads a ring per step through the cells within RINGS - 1 rings:
    # after j < RINGS steps only vertices within j rings carry one, so no other cell can
    inner = cells[np.concatenate(reached[:RINGS])]
    lab = np.full(n, NEVER, dtype=np.int64)
    lab[seeds] = labels
    flat = inner.ravel()
    for _ in range(RINGS):
        np.minimum.at(lab, flat, np.repeat(lab[inner].min(axis=1), inner.shape[1]))
    return dist, lab, (ptr, inc_t), np.concatenate(reached)


def _band_groups(part: Part, seeds_gid: np.ndarray, seed_label: np.ndarray, ranks: int):
    """For a band stage: each simplex's group (the rank whose band it joins; ``ranks``:
    it stays), each point's rings from the seeds, and the lowest and highest group of
    the point's cells on this rank (NEVER and -1 for a point in no cell)."""
    cells = partition.simplices(part.piece)
    n = len(part.gid)
    seeds, here = part.local(seeds_gid)
    dist, lab, (ptr, inc_t), band = _rings(cells, n, seeds, np.asarray(seed_label)[here])
    # a cell joins a band if it has a vertex within RINGS rings: one of ``band``
    group = np.full(len(cells), ranks, dtype=np.int64)
    group[band] = lab[cells[band]].min(axis=1)
    in_cells = ptr[1:] > ptr[:-1]
    gmin = np.where(in_cells, ranks, NEVER)
    gmax = np.where(in_cells, ranks, -1)
    # only the points of band cells can have a cell of a band
    touched = np.unique(cells[band])
    owner, e = topology.star_entries(ptr, touched)
    g = group[inc_t[e]]
    lo = np.full(len(touched), NEVER, dtype=np.int64)
    hi = np.full(len(touched), -1, dtype=np.int64)
    np.minimum.at(lo, owner, g)
    np.maximum.at(hi, owner, g)
    gmin[touched], gmax[touched] = lo, hi
    return group, dist, gmin, gmax


def _band_pieces(part: Part, group, dist, free, ranks: int):
    """The piece of this rank's cells for each rank's band (None for none) and the
    cells the stage leaves alone. The pieces carry each point's rings from the seeds
    and whether every cell of it, on every rank, joins the same band."""
    m = part.piece
    if not len(group):
        return [None] * ranks, None
    piece = meshio.Mesh(m.points, m.cells, point_data=dict(m.point_data), cell_data=m.cell_data)
    piece.point_data[_DIST] = np.minimum(dist, RINGS + 1).astype(np.int64)
    piece.point_data[_FREE] = free.astype(np.int8)
    groups = partition.element_groups(piece, group)
    out = []
    for q in range(ranks + 1):
        rows = [np.flatnonzero(g == q) for g in groups]
        out.append(partition.select(piece, rows) if sum(len(x) for x in rows) else None)
    rest = out.pop()
    if rest is not None:
        for key in (_DIST, _FREE):
            rest.point_data.pop(key)
    return out, rest


def _band_smooth(
    part: Part,
    band_parts: list,
    rest,
    name: str,
    options: dict,
    floor: float | None,
    material: str | None,
    comm_s: float,
    sent: np.ndarray,
):
    """Smooth this rank's band (the pieces sent to it) and keep it with the rest; the
    Stage, and the seeds (global ids) that did not move in the band: those it pinned and
    those it left free (see below)."""
    band_parts = [b for b in band_parts if b is not None]
    part.maybe_shared = np.unique(
        np.concatenate(
            [part.maybe_shared, sent] + [np.asarray(b.point_data[GLOBAL_POINT]) for b in band_parts]
        )
    )
    rest_stats = _stats(rest, options, material) if rest is not None else _NOTHING
    records: list[SweepRecord] = []
    pinned = held = np.zeros(0, dtype=np.int64)
    info: SmoothInfo | None = None
    pieces = [rest] if rest is not None else []
    if band_parts:
        band = pvtu.join(band_parts, minimum=(_DIST, _FREE))
        pin = (np.asarray(band.point_data[_DIST]) > MOVING) | (
            np.asarray(band.point_data[_FREE]) == 0
        )
        mesh, metric = _prepare(band, options, material)
        new, res = _run(mesh, metric, pin, options, floor, _collect(records))
        info = res.info
        bgid = np.asarray(band.point_data[GLOBAL_POINT])
        # the band's seeds that did not move: pinned (their cells split between bands),
        # or free and still where they were (at their target, or held by the angle guard
        # all along: with its neighbours free the next stage may move it). A seed is an
        # interface vertex of any rank (0 rings from its seeds there), not only of this
        # one, since the bands near a junction of parts take the cells of other ranks.
        d = mesh.dim
        stayed = ~np.asarray(mesh.fixed) & np.all(
            np.asarray(new.points)[:, :d] == np.asarray(band.points)[:, :d], axis=1
        )
        seed = np.asarray(band.point_data[_DIST]) == 0
        pinned, held = bgid[seed & pin], bgid[seed & ~pin & stayed]
        for key in (_DIST, _FREE):
            new.point_data.pop(key, None)
        pieces.insert(0, new)
    if pieces:  # else every cell went to other ranks' bands: the part stays empty
        part.piece = pvtu.join(pieces) if len(pieces) > 1 else pieces[0]
    return Stage(name, records, rest_stats, comm_s, info), pinned, held


def band_stage(
    comm,
    part: Part,
    seeds_gid,
    seed_label,
    name: str,
    options: dict,
    floor: float | None,
    material: str | None,
):
    """One band stage on every rank (see the module docstring)."""
    (out, rest), comm_s = _band_cut(comm, part, seeds_gid, seed_label)
    part.piece = pvtu.empty_like(part.piece)  # it is in the pieces now
    mine = out[comm.rank]
    out[comm.rank] = None
    gids = [np.asarray(x.point_data[GLOBAL_POINT]) for x in out if x is not None]
    sent = np.concatenate(gids) if gids else np.zeros(0, dtype=np.int64)
    t0 = time.perf_counter()
    got = comm.alltoall(out)
    got[comm.rank] = mine
    comm_s += time.perf_counter() - t0
    return collective(
        comm,
        lambda: _band_smooth(part, got, rest, name, options, floor, material, comm_s, sent),
    )


def _band_cut(comm, part: Part, seeds_gid, seed_label):
    """This rank's cells cut into the pieces for each rank's band and the rest
    (``_band_pieces``), and the seconds spent communicating; the groups and rings go
    when it returns."""
    p = comm.size
    group, dist, gmin, gmax = collective(comm, lambda: _band_groups(part, seeds_gid, seed_label, p))
    t0 = time.perf_counter()
    bnd = part.local(part.maybe_shared)[0]
    lo, hi = rendezvous(comm, part.gid[bnd], [gmin[bnd], gmax[bnd]], [np.minimum, np.maximum])
    gmin[bnd], gmax[bnd] = lo, hi
    comm_s = time.perf_counter() - t0
    return collective(comm, lambda: _band_pieces(part, group, dist, gmin == gmax, p)), comm_s


_NOTHING = (0.0, float("inf"), float("-inf"), 0)


def _collect(records: list) -> Callable[[SweepRecord], None]:
    """A callback that keeps the records (and passes a Ctrl-C on)."""
    from odtmesh import _signals

    def cb(rec: SweepRecord) -> None:
        _signals.check()
        records.append(rec)

    return cb


def _stats(piece: meshio.Mesh, options: dict, material: str | None):
    """(error, min angle, max angle, small-angle cells) of a piece; zeros if empty."""
    cells = partition.simplices(piece)
    if not len(cells):
        return _NOTHING
    d = cells.shape[1] - 1
    if str(options["metric"]).startswith("field:"):  # the field is the piece's point data
        mesh, metric = _prepare(piece, options, material)
        pts, cells = _readable(mesh.points), _readable(mesh.cells)
    else:
        pts = np.ascontiguousarray(np.asarray(piece.points, dtype=np.float64)[:, :d])
        cells = reoriented(cells, signed_volumes(pts, cells))  # as a Mesh stores them
        metric = parse_metric(options["metric"], d, None, options["hessian_floor"], options["lp"])
    lo, hi, small = angle_stats(pts, cells)
    return (metric.error(pts, cells), lo, hi, small)


@dataclass(frozen=True)
class ParallelRecord(SweepRecord):
    """A row of the log of a run on several ranks: the serial columns for the whole
    mesh, and the seconds the stage spent communicating (on its first row)."""

    comm_seconds: float = 0.0


_ORDER = {"input": 0, "sweep": 1, "slivers": 2}
_STAGE = {v: k for k, v in _ORDER.items()}


def _key(rec: SweepRecord) -> tuple[int, int]:
    """Where a record falls in a stage: input, the sweeps in order, the sliver stage."""
    return (_ORDER[rec.stage], rec.sweep if rec.stage != "slivers" else 0)


def combine(stages_by_rank: list[list[Stage]]) -> list[ParallelRecord]:
    """The log of the whole mesh from every rank's stages. After each sweep of a stage
    the mesh is every rank's cells that the stage left alone and its band (stage 1: its
    part) as the sweep left it, so the error and the small-angle count are sums of the
    two over the ranks, the angles their extremes; moves and flips are sums, seconds
    the slowest rank's. A rank whose band stopped early counts with its last state."""
    rows: list[ParallelRecord] = []
    for i in range(len(stages_by_rank[0])):
        stages = [sr[i] for sr in stages_by_rank]
        name = stages[0].name
        comm_s = max(s.comm_seconds for s in stages)
        keys = sorted({_key(x) for s in stages for x in s.records})
        if name != "parts":
            keys = [k for k in keys if k[0] != 0]  # a band's input is the last row's mesh
        for j, key in enumerate(keys):
            err = 0.0
            lo, hi = float("inf"), float("-inf")
            small = 0
            now: list[SweepRecord] = []
            for s in stages:
                done = [x for x in s.records if _key(x) <= key]
                err += s.rest[0]
                lo, hi, small = min(lo, s.rest[1]), max(hi, s.rest[2]), small + s.rest[3]
                if done:
                    x = done[-1]
                    err += x.error
                    lo, hi, small = (
                        min(lo, x.min_angle),
                        max(hi, x.max_angle),
                        small + x.small_angles,
                    )
                    if _key(x) == key:
                        now.append(x)
            stage = _STAGE[key[0]]
            if name != "parts":
                stage = name if stage == "sweep" else f"{name}-{stage}"
            sweep = max((x.sweep for x in now), default=key[1])
            rows.append(
                ParallelRecord(
                    sweep,
                    err,
                    sum(x.moved for x in now),
                    sum(x.flips for x in now),
                    lo,
                    hi,
                    max((x.seconds for x in now), default=0.0),
                    sum(x.boundary_moved for x in now),
                    small,
                    sum(x.left_boundary for x in now),
                    sum(x.joined_boundary for x in now),
                    stage,
                    comm_s if j == 0 else 0.0,
                )
            )
    return rows


def _max(comm, x: float) -> float:
    return max(comm.allgather(x))


def _owners(comm, part: Part) -> None:
    """Set ``PointOwner``: the lowest rank holding each point."""
    gid = part.gid
    owner = np.full(len(gid), comm.rank, dtype=np.int32)
    bnd = part.local(part.maybe_shared)[0]
    owner[bnd] = shared(comm, gid[bnd])[1]
    part.piece.point_data[OWNER] = owner


@dataclass
class Outcome:
    """What rank 0 reports of a run on several ranks."""

    records: list[ParallelRecord]
    #: the first rank's (with cells) SmoothInfo, the cells, free vertices and colours of all
    info: SmoothInfo | None
    #: why the first rank's (with cells) smoothing of its part stopped
    stop_reason: str
    notes: list[str]
    stuck: int


def run(
    comm,
    inp: Path,
    out: Path,
    options: dict,
    material: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> Outcome | None:
    """Smooth ``inp`` on the ranks of ``comm`` and write ``out`` (a .pvtu: one piece per
    rank; another format: rank 0 joins the pieces). ``options``: ``driver.smooth``'s,
    with the metric as a spec string. Returns the Outcome on rank 0, None elsewhere."""
    p, r = comm.size, comm.rank
    options = dict(options)
    options.setdefault("hessian_floor", HESSIAN_FLOOR)
    options.setdefault("lp", None)
    options.setdefault("metric", "iso")
    metric = str(options["metric"])
    if metric.startswith("field:") and metric.lower().endswith(".sol"):
        raise OdtmeshError(
            f"{metric}: an MMG .sol file numbers the whole mesh's vertices; on several ranks "
            "give the metric as point data of the mesh (field:NAME)"
        )
    say = progress if (progress is not None and r == 0) else (lambda text: None)
    t0 = time.perf_counter()
    part = read(comm, inp, material)
    say(f"{inp}: read on {p} rank{'s' if p > 1 else ''} ({time.perf_counter() - t0:.2f} s)")
    has_cells = collective(
        comm, lambda: any(len(part.piece.cells[i].data) for i in partition.main_blocks(part.piece))
    )
    if p > 1 and options.get("free_boundary"):
        # a boundary transition beside an interface would change the interface
        options["transitions"] = False
    prepared: tuple[Mesh, Metric] | None = collective(
        comm, lambda: _prepare(part.piece, options, material) if has_cells else None
    )
    bnd = _mesh_boundary(prepared[0]) if prepared else np.zeros(0, dtype=np.int64)
    count, lowest, total = shared(comm, part.gid[bnd])
    many = count > 1
    iface, iface_owner = bnd[many], band_owner(count[many], lowest[many], total[many])
    seeds = part.maybe_shared = part.gid[iface]
    pinned = np.zeros(len(part.gid), dtype=bool)
    pinned[iface] = True
    floor = None
    if options.get("guard", True):
        mine = collective(
            comm,
            lambda: (
                floor_cos(prepared[1], _readable(prepared[0].points), _readable(prepared[0].cells))
                if prepared
                else -1.0
            ),
        )
        floor = _max(comm, mine)
    records: list[SweepRecord] = []

    def parts() -> Stage:
        if prepared is None:  # an empty piece
            return Stage("parts", [], _NOTHING, 0.0, None)
        mesh, metric = prepared
        new, res = _run(mesh, metric, pinned, options, floor, _collect(records))
        part.piece = new
        return Stage("parts", records, _NOTHING, 0.0, res.info, res.stop_reason)

    stages = [collective(comm, parts)]
    prepared = None  # the input's Mesh and piece: let them go before the bands and output
    say(f"{inp}: parts smoothed ({time.perf_counter() - t0:.2f} s)")
    stuck_total = 0
    if p > 1:
        st, pinned, held = band_stage(
            comm, part, seeds, iface_owner, "interfaces", options, floor, material
        )
        stages.append(st)
        say(f"{inp}: interfaces smoothed ({time.perf_counter() - t0:.2f} s)")
        left = np.unique(np.concatenate(comm.allgather(np.concatenate([pinned, held]))))
        if len(left):
            st3, pinned3, _ = band_stage(
                comm,
                part,
                left,
                np.zeros(len(left), dtype=np.int64),
                "junctions",
                options,
                floor,
                material,
            )
            stages.append(st3)
            # those still pinned; the free ones that stayed are at their targets, or
            # the guard holds them
            stuck_total = len(np.unique(np.concatenate(comm.allgather(pinned3))))
            say(f"{inp}: {len(left)} junction vertices smoothed ({time.perf_counter() - t0:.2f} s)")
    _owners(comm, part)
    notes = _write(comm, part, out, material)
    say(f"{inp}: written ({time.perf_counter() - t0:.2f} s)")
    all_stages = comm.gather(stages, root=0)
    if r != 0:
        return None
    rows = combine(all_stages)
    firsts = [st[0] for st in all_stages if st[0].info is not None]
    infos = [st.info for st in firsts]
    info = None
    if infos:
        info = dataclasses.replace(
            infos[0],
            cells=sum(i.cells for i in infos),
            free_vertices=sum(i.free_vertices for i in infos),
            colours=max(i.colours for i in infos),
        )
    stop = firsts[0].stop_reason if firsts else ""
    return Outcome(rows, info, stop, notes, stuck_total)


#: temporary directories of this process's output, removed when the job is aborted
_TEMPORARY: list[Path] = []


def abort(comm, code: int, what: str) -> None:
    """End the whole job (every rank) with status ``code`` after a signal on this rank,
    leaving no temporary output: another rank may be waiting in a collective call,
    where a signal cannot reach its Python code."""
    import shutil
    import sys

    for tmp in _TEMPORARY:
        shutil.rmtree(tmp, ignore_errors=True)
    if comm.rank == 0:
        print(f"odtmesh: {what}", file=sys.stderr, flush=True)
    comm.Abort(code)


def _write(comm, part: Part, out: Path, material: str | None) -> list[str]:
    """Write the pieces (a .pvtu: each rank its own, then rank 0 the index) or the
    joined mesh (rank 0); the notes of what the format could not hold."""
    p, r = comm.size, comm.rank
    if is_pvtu(out):
        made = collective(comm, lambda: pvtu.PieceWriter(out, p) if r == 0 else None)
        tmp = comm.bcast(made.tmp if r == 0 else None, root=0)
        _TEMPORARY.append(tmp)
        try:
            collective(comm, lambda: pvtu.PieceWriter(out, p, tmp).write(r, part.piece))
            collective(comm, lambda: made.commit(part.piece, part.field_data) if r == 0 else None)
        finally:
            if r == 0:
                made.discard()
        return []
    pieces = comm.gather(part.piece, root=0)

    def single() -> list[str]:
        if r != 0:
            return []
        whole = pvtu.without_bookkeeping(pvtu.join(pieces))
        whole.field_data = dict(part.field_data)
        mesh = from_meshio(whole, out, None, material)
        return write(mesh, out)

    return collective(comm, single)
