"""Partitioned meshes (.pvtu), partition/merge, and smoothing under mpiexec."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np
import pytest
from scipy.spatial import Delaunay

from odtmesh.errors import OutputError
from odtmesh.io import pvtu
from odtmesh.parallel import launcher, partition
from odtmesh.parallel import smooth as parallel
from odtmesh.smoothing.driver import SweepRecord

pytestmark = pytest.mark.slow  # pytest -m "not slow" leaves these out

SAMPLES = Path(__file__).resolve().parents[2] / "sample_meshes"
MPIEXEC = str(Path(sys.executable).with_name("mpiexec"))


def odtmesh(*args: str, ranks: int | None = None, **kw) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "odtmesh", *args]
    if ranks is not None:
        cmd = [MPIEXEC, "-n", str(ranks), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kw)


def random_square(n: int, seed: int = 1) -> meshio.Mesh:
    """A random Delaunay mesh of the unit square (boundary points on a grid), with a
    point data and a cell data array to follow through."""
    rng = np.random.default_rng(seed)
    k = int(np.sqrt(n) / 2)
    s = np.linspace(0, 1, k)
    b = np.unique(
        np.concatenate(
            [np.c_[s, 0 * s], np.c_[s, 0 * s + 1], np.c_[0 * s, s], np.c_[0 * s + 1, s]]
        ),
        axis=0,
    )
    pts = np.vstack([b, rng.uniform(0.02, 0.98, (n - len(b), 2))])
    cells = positive(pts, Delaunay(pts).simplices)
    return meshio.Mesh(
        pts,
        [("triangle", cells)],
        point_data={"temperature": pts[:, 0] * 2 + pts[:, 1]},
        cell_data={"weight": [np.linspace(0.0, 1.0, len(cells))]},
    )


def random_cube(n: int, seed: int = 2) -> meshio.Mesh:
    rng = np.random.default_rng(seed)
    g = np.linspace(0, 1, 6)
    grid = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    b = grid[(grid == 0).any(axis=1) | (grid == 1).any(axis=1)]
    pts = np.vstack([b, rng.uniform(0.05, 0.95, (n - len(b), 3))])
    cells = Delaunay(pts).simplices
    x = pts[cells]
    vol = np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])
    cells = positive(pts, cells[np.abs(vol) > 1e-12])
    return meshio.Mesh(
        pts, [("tetra", cells)], cell_data={"weight": [np.sqrt(np.arange(len(cells)))]}
    )


def positive(pts: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The cells, reoriented to positive volume (as mesh generators write them)."""
    cells = cells.copy()
    neg = volumes(pts, cells) < 0
    cells[neg, :2] = cells[neg, 1::-1]
    return cells


def simplices(m: meshio.Mesh) -> np.ndarray:
    fam = partition.top_family(m)
    return np.concatenate([b.data for b in m.cells if b.type.startswith(fam)]).astype(np.int64)


def volumes(pts: np.ndarray, cells: np.ndarray) -> np.ndarray:
    x = pts[cells]
    if cells.shape[1] == 3:
        a, b = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
        return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return (
        np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0]) / 6
    )


def facets(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sorted facets, the cell of each and the vertex opposite it."""
    c = cells.shape[1]
    f = np.concatenate([np.delete(cells, k, axis=1) for k in range(c)])
    return np.sort(f, axis=1), np.tile(np.arange(len(cells)), c), cells.T.ravel()


def boundary_vertices(cells: np.ndarray) -> np.ndarray:
    f, _, _ = facets(cells)
    u, cnt = np.unique(f, axis=0, return_counts=True)
    assert cnt.max() <= 2, "a facet in three or more cells"
    return np.unique(u[cnt == 1])


def non_delaunay(pts: np.ndarray, cells: np.ndarray) -> int:
    """Interior edges of a triangle mesh whose opposite vertex lies inside the other
    triangle's circumcircle (relative tolerance 1e-9)."""
    f, t, opp = facets(cells)
    key = f[:, 0] * len(pts) + f[:, 1]
    o = np.argsort(key, kind="stable")
    pair = np.flatnonzero(key[o][1:] == key[o][:-1])
    t1, v2 = t[o[pair]], opp[o[pair + 1]]
    a, b, c = (pts[cells[t1, k]] for k in range(3))
    d = pts[v2]
    rows = [np.c_[p - d, ((p - d) ** 2).sum(axis=1)] for p in (a, b, c)]
    det = np.linalg.det(np.stack(rows, axis=1))
    scale = np.max(np.abs(np.stack(rows, axis=1)), axis=(1, 2)) ** 3
    return int((det > 1e-9 * scale).sum())


def quadratic_error(pts: np.ndarray, cells: np.ndarray) -> float:
    """Q(T, |x|^2, 1) by Lemma 1: sum |tau| (sum of squared edge lengths) / ((d+1)(d+2))."""
    c = cells.shape[1]
    s = sum(
        ((pts[cells[:, i]] - pts[cells[:, j]]) ** 2).sum(axis=1)
        for i in range(c)
        for j in range(i + 1, c)
    )
    return float((np.abs(volumes(pts, cells)) * s).sum() / (c * (c + 1)))


# --- pieces, partition, merge ----------------------------------------------------------


@pytest.mark.parametrize(
    "name, parts, cli",
    [
        ("two_materials.msh", 3, True),
        ("two_materials.msh", 1, False),
        ("square.vtu", 3, False),
        ("cube", 4, False),
    ],
)
def test_partition_merge_round_trip(tmp_path, name, parts, cli):
    if name == "cube":
        src = tmp_path / "cube.vtu"
        random_cube(300).write(src)
    else:
        src = tmp_path / name
        shutil.copy(SAMPLES / name, src)
    before = src.read_bytes()
    index = tmp_path / "parts.pvtu"
    out = tmp_path / ("merged" + src.suffix)
    if cli:
        r = odtmesh("partition", str(src), "-n", str(parts), "-o", str(index))
        assert r.returncode == 0, r.stderr
        assert f"{parts} pieces" in r.stderr
        r = odtmesh("merge", str(index), "-o", str(out))
        assert r.returncode == 0, r.stderr
    else:  # the commands' own calls, in this process
        from odtmesh import io

        m = io.read(src).source.meshio_mesh
        pvtu.write_pvtu(partition.split(m, parts), index, dict(m.field_data))
        mesh = io.read(index)
        io.write(mesh, out)
    assert src.read_bytes() == before
    assert len(sorted((tmp_path / "parts").glob("parts_*.vtu"))) == parts
    a, b = meshio.read(src), meshio.read(out)
    assert np.array_equal(np.asarray(a.points), np.asarray(b.points))  # bit for bit
    for t in {c.type for c in a.cells}:
        ca = np.concatenate([c.data for c in a.cells if c.type == t])
        cb = np.concatenate([c.data for c in b.cells if c.type == t])
        assert sorted(map(tuple, ca.tolist())) == sorted(map(tuple, cb.tolist())), t
    for key in a.cell_data:
        if key == "gmsh:geometrical" and parts > 1:
            continue  # gmsh's entities are rebuilt per physical group on writing
        va = {
            tuple(c): v
            for blk, vals in zip(a.cells, a.cell_data[key])
            for c, v in zip(blk.data.tolist(), np.asarray(vals).tolist())
        }
        vb = {
            tuple(c): v
            for blk, vals in zip(b.cells, b.cell_data[key])
            for c, v in zip(blk.data.tolist(), np.asarray(vals).tolist())
        }
        assert va == vb, key
    for key in a.point_data:
        if not key.startswith("gmsh:"):
            assert np.array_equal(a.point_data[key], b.point_data[key])
    assert a.field_data.keys() == b.field_data.keys()


def test_pvtu_read_by_vtk_and_by_meshio_per_piece(tmp_path):
    import vtk

    m = random_square(500)
    pieces = partition.split(m, 3)
    index = tmp_path / "sq.pvtu"
    pvtu.write_pvtu(pieces, index)
    reader = vtk.vtkXMLPUnstructuredGridReader()
    reader.SetFileName(str(index))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfCells() == len(m.cells[0].data)
    names = {
        grid.GetPointData().GetArrayName(i) for i in range(grid.GetPointData().GetNumberOfArrays())
    }
    assert {"GlobalPointIds", "PointOwner", "temperature"} <= names
    assert grid.GetCellData().GetArray("weight") is not None
    gids = set()
    for k in range(3):
        piece = meshio.read(tmp_path / "sq" / f"sq_{k}.vtu")
        owner = np.asarray(piece.point_data["PointOwner"])
        gid = np.asarray(piece.point_data["GlobalPointIds"])
        assert owner.min() >= 0 and owner.max() <= k  # the lowest piece holding the point
        gids |= set(gid[owner == k].tolist())
        assert np.array_equal(np.asarray(piece.points)[:, :2], m.points[gid])
    assert gids == set(range(len(m.points)))  # every point owned exactly once


def reference_join(pieces, minimum=()):
    """``pvtu.join`` by plain loops over points and cells: (points by global id,
    point data by name and global id, cells by type as global id rows with their cell
    data, in global cell order)."""
    points, pdata = {}, {}
    names = set.intersection(*[set(p.point_data) for p in pieces])
    cnames = set.intersection(*[set(p.cell_data) for p in pieces])
    for p in pieces:
        gid = p.point_data["GlobalPointIds"]
        for j, g in enumerate(gid.tolist()):
            row = list(p.points[j]) + [0.0] * (3 - len(p.points[j]))
            points.setdefault(g, row)
            for name in names:
                v = p.point_data[name][j]
                old = pdata.setdefault(name, {}).get(g)
                if old is None or (name in minimum and v < old):
                    pdata[name][g] = v
    cells = {}
    for p in pieces:
        gid = p.point_data["GlobalPointIds"]
        for i, b in enumerate(p.cells):
            cells.setdefault(b.type, [])  # blocks in the order they first come
            for r, c in enumerate(b.data.tolist()):
                data = {n: p.cell_data[n][i][r] for n in cnames}
                cells.setdefault(b.type, []).append(([int(gid[v]) for v in c], data))
    for rows in cells.values():
        rows.sort(key=lambda x: x[1]["GlobalCellIds"])
    return points, pdata, cells


def test_join_takes_shared_points_from_the_first_piece_and_cells_in_global_order():
    rng = np.random.default_rng(4)
    pieces = []
    for k in range(4):
        n = int(rng.integers(5, 30))
        gid = rng.choice(40, n, replace=False)
        blocks = [
            ("triangle", rng.integers(0, n, (int(rng.integers(0, 9)), 3)).astype(np.int32)),
            ("line", rng.integers(0, n, (int(rng.integers(1, 6)), 2))),
        ]
        sizes = [len(b[1]) for b in blocks]
        pieces.append(
            meshio.Mesh(
                rng.random((n, 2 if k % 2 else 3)),  # shared points differ between pieces
                blocks,
                point_data={
                    "GlobalPointIds": gid,
                    "dist": rng.integers(0, 5, n),
                    "v": rng.random((n, 2)),
                },
                cell_data={
                    "GlobalCellIds": [rng.permutation(100)[:s] + 100 * k for s in sizes],
                    "tag": [rng.integers(0, 3, s) for s in sizes],
                },
            )
        )
    m = pvtu.join(pieces, minimum=("dist",))
    points, pdata, cells = reference_join(pieces, minimum=("dist",))
    gids = sorted(points)
    assert np.array_equal(m.point_data["GlobalPointIds"], gids)
    assert np.array_equal(m.points, [points[g] for g in gids])
    for name in ("dist", "v"):
        assert np.array_equal(m.point_data[name], [pdata[name][g] for g in gids])
    assert [b.type for b in m.cells] == list(cells)
    for i, b in enumerate(m.cells):
        rows = cells[b.type]
        assert b.data.dtype == np.int64
        assert np.array_equal(np.asarray(gids)[b.data], [r[0] for r in rows])
        for name in ("GlobalCellIds", "tag"):
            assert np.array_equal(m.cell_data[name][i], [r[1][name] for r in rows])


def test_join_costs_little_more_than_its_result():
    import tracemalloc

    rng = np.random.default_rng(0)
    n = 50_000
    pieces = [
        meshio.Mesh(
            rng.random((n, 3)),
            [("triangle", rng.integers(0, n, (2 * n, 3)))],
            point_data={"GlobalPointIds": np.arange(n) + k * n // 2},  # half shared
            cell_data={"GlobalCellIds": [rng.permutation(2 * n) + 2 * n * k]},
        )
        for k in range(2)
    ]
    tracemalloc.start()
    m = pvtu.join(pieces)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    result = (
        m.points.nbytes
        + m.cells[0].data.nbytes
        + sum(v.nbytes for v in m.point_data.values())
        + m.cell_data["GlobalCellIds"][0].nbytes
    )
    assert peak < 1.6 * result  # concatenating the pieces' arrays first took 3.1 times


def test_partition_is_balanced_and_keeps_lines_with_their_cells(tmp_path):
    m = meshio.read(SAMPLES / "two_materials.msh")
    pieces = partition.split(m, 4)
    sizes = [len(simplices(p)) for p in pieces]
    assert sum(sizes) == len(simplices(m))
    assert max(sizes) <= 1.1 * np.mean(sizes)
    for p in pieces:
        tris = {
            frozenset(e)
            for c in simplices(p).tolist()
            for e in ((c[0], c[1]), (c[1], c[2]), (c[2], c[0]))
        }
        for b in p.cells:
            if b.type == "line":
                assert all(frozenset(e) in tris for e in b.data.tolist())


def test_partition_and_merge_bad_input(tmp_path):
    r = odtmesh("partition", str(tmp_path / "missing.msh"), "-n", "2")
    assert r.returncode == 1 and r.stderr.startswith("odtmesh: error:")
    assert len(r.stderr.strip().splitlines()) == 1
    r = odtmesh("partition", str(SAMPLES / "square.vtu"), "-n", "0", "-o", str(tmp_path / "a.pvtu"))
    assert r.returncode == 2
    r = odtmesh("partition", str(SAMPLES / "square.vtu"), "-n", "2", "-o", str(tmp_path / "a.vtu"))
    assert r.returncode == 2 and not (tmp_path / "a.vtu").exists()
    r = odtmesh("merge", str(SAMPLES / "square.vtu"), "-o", str(tmp_path / "b.vtu"))
    assert r.returncode == 2
    index = tmp_path / "p.pvtu"
    pvtu.write_pvtu(partition.split(random_square(300), 2), index)
    (tmp_path / "p" / "p_1.vtu").write_text("not a piece")
    r = odtmesh("merge", str(index), "-o", str(tmp_path / "c.vtu"))
    assert r.returncode == 1 and "piece 2 of 2" in r.stderr
    assert not (tmp_path / "c.vtu").exists()
    assert list(tmp_path.glob(".*")) == []  # no temporary left


def test_a_failed_write_leaves_no_pieces(tmp_path):
    index = tmp_path / "q.pvtu"
    (tmp_path / "q").write_text("a file where the pieces' folder goes")
    with pytest.raises(OutputError):
        pvtu.write_pvtu(partition.split(random_square(300), 2), index)
    assert not index.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["q"]


# --- the pieces of the log -------------------------------------------------------------


def _rec(sweep, error, moved, stage="sweep", lo=20.0, hi=120.0, seconds=1.0):
    return SweepRecord(sweep, error, moved, 1, lo, hi, seconds, stage=stage)


def test_combine_sums_errors_and_takes_the_last_state_of_a_rank_that_stopped():
    a = [_rec(0, 1.0, 0, "input", 10.0), _rec(1, 0.8, 5), _rec(2, 0.7, 4)]
    b = [_rec(0, 2.0, 0, "input", 5.0, 150.0), _rec(1, 1.5, 3, seconds=2.0)]  # converged
    rows = parallel.combine(
        [
            [parallel.Stage("parts", a, parallel._NOTHING, 0.0, {})],
            [parallel.Stage("parts", b, parallel._NOTHING, 0.0, {})],
        ]
    )
    assert [r.sweep for r in rows] == [0, 1, 2]
    assert [r.error for r in rows] == [3.0, 2.3, 2.2]
    assert [r.moved for r in rows] == [0, 8, 4]
    assert rows[0].min_angle == 5.0 and rows[0].max_angle == 150.0
    assert rows[1].seconds == 2.0 and rows[2].seconds == 1.0
    # a band stage: the rest's error and angles count with the band's
    band = [_rec(0, 0.5, 0, "input"), _rec(1, 0.4, 2, lo=30.0)]
    rows = parallel.combine(
        [
            [parallel.Stage("interfaces", band, (1.0, 25.0, 100.0, 0), 0.5, {})],
            [parallel.Stage("interfaces", [], (2.0, 28.0, 90.0, 1), 0.2, {})],
        ]
    )
    assert len(rows) == 1
    assert rows[0].error == pytest.approx(3.4)
    assert rows[0].min_angle == 25.0 and rows[0].small_angles == 1
    assert rows[0].stage == "interfaces" and rows[0].comm_seconds == 0.5


def test_rendezvous_on_one_rank():
    comm = parallel._Single()
    count, lowest, total = parallel.shared(comm, np.array([5, 3, 9]))
    assert count.tolist() == [1, 1, 1] and lowest.tolist() == [0, 0, 0]
    assert total.tolist() == [0, 0, 0]


def test_band_owner_shares_interfaces_between_their_two_ranks():
    count = np.array([2, 2, 2, 3, 2])
    lowest = np.array([0, 1, 0, 0, 2])
    total = np.array([1, 3, 2, 3, 5])  # pairs (0, 1), (1, 2), (0, 2); a junction; (2, 3)
    assert parallel.band_owner(count, lowest, total).tolist() == [1, 2, 0, 0, 3]


def _rings_over_every_cell(cells, n, seeds, labels, ranks):
    """The band groups by spreading ring distances and seed labels over every cell of
    the part, RINGS times (the plain definition)."""
    dist = np.full(n, parallel.NEVER)
    lab = np.full(n, parallel.NEVER)
    dist[seeds], lab[seeds] = 0, labels
    for _ in range(parallel.RINGS):
        cd, cl = dist[cells].min(axis=1), lab[cells].min(axis=1)
        for k in range(cells.shape[1]):
            np.minimum.at(dist, cells[:, k], np.where(cd < parallel.NEVER, cd + 1, cd))
            np.minimum.at(lab, cells[:, k], cl)
    target = lab[cells].min(axis=1)
    group = np.where(target < parallel.NEVER, target, ranks)
    gmin, gmax = np.full(n, parallel.NEVER), np.full(n, -1)
    for k in range(cells.shape[1]):
        np.minimum.at(gmin, cells[:, k], group)
        np.maximum.at(gmax, cells[:, k], group)
    return group, dist, gmin, gmax


@pytest.mark.parametrize("dim", [2, 3])
def test_band_groups_visit_the_band_only_and_match_spreading_over_every_cell(dim):
    m = random_square(3000, seed=4) if dim == 2 else random_cube(2000, seed=5)
    cells = simplices(m)
    n = len(m.points) + 3  # three points in no cell
    points = np.vstack([m.points, np.full((3, m.points.shape[1]), 0.5)])
    gid = np.arange(n, dtype=np.int64) * 7 + 11  # global ids are not local indices
    piece = meshio.Mesh(points, [(m.cells[0].type, cells)])
    piece.point_data[pvtu.GLOBAL_POINT] = gid
    part = parallel.Part(piece, {})
    rng = np.random.default_rng(6)
    # seeds with labels 0..3 along two lines (2D) or near a corner (3D: six rings from a
    # plane would reach every cell of this cube), and one held by another rank only
    x = np.asarray(points)[: n - 3]
    if dim == 2:
        seeds = np.flatnonzero((np.abs(x[:, 0] - 0.3) < 0.02) | (np.abs(x[:, 1] - 0.7) < 0.02))
    else:
        seeds = np.flatnonzero(np.linalg.norm(x - 0.1, axis=1) < 0.12)
    labels = rng.integers(0, 4, len(seeds))
    seeds_gid = np.append(gid[seeds], 5)  # 5 is no id here
    seed_label = np.append(labels, 0)
    got = parallel._band_groups(part, seeds_gid, seed_label, 4)
    want = _rings_over_every_cell(cells, n, seeds, labels, 4)
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    assert 0 < (got[0] < 4).sum() < len(cells)  # some cells join a band, not all


# --- smoothing under mpiexec -----------------------------------------------------------


def _serial_and_parallel(tmp_path, mesh: meshio.Mesh, ranks: list[int], extra=()):
    src = tmp_path / "in.vtu"
    mesh.write(src)
    ser = tmp_path / "serial.vtu"
    r = odtmesh("smooth", str(src), "-o", str(ser), "-q", *extra)
    assert r.returncode == 0, r.stderr
    outs = {}
    for p in ranks:  # partition and merge in this process (their commands: tests above)
        index = tmp_path / f"in{p}.pvtu"
        pvtu.write_pvtu(partition.split(meshio.read(src), p), index)
        out = tmp_path / f"out{p}.pvtu"
        log = tmp_path / f"out{p}.csv"
        r = odtmesh("smooth", str(index), "-o", str(out), "--log", str(log), *extra, ranks=p)
        assert r.returncode == 0, r.stderr
        assert len(list((tmp_path / f"out{p}").glob("*.vtu"))) == p
        merged = pvtu.without_bookkeeping(pvtu.read_pvtu(out)[0])
        outs[p] = (merged, log, r)
    return meshio.read(ser), outs


def _check_valid(before: meshio.Mesh, after: meshio.Mesh, dim: int) -> None:
    pi = np.asarray(before.points)[:, :dim]
    pa = np.asarray(after.points)[:, :dim]
    ci, ca = simplices(before), simplices(after)
    assert len(pa) == len(pi)
    assert len(np.unique(pa, axis=0)) == len(pa)  # no duplicated vertex
    vol = volumes(pa, ca)
    assert vol.min() > 0  # no inverted or flat cell
    assert vol.sum() == pytest.approx(np.abs(volumes(pi, ci)).sum(), rel=1e-12)
    bnd = boundary_vertices(ci)
    assert np.array_equal(boundary_vertices(ca), bnd)  # conforming, same boundary
    assert np.array_equal(pa[bnd], pi[bnd])
    for key in before.point_data:
        assert np.array_equal(before.point_data[key], after.point_data[key])
    for key in before.cell_data:
        assert key in after.cell_data
        assert set(np.concatenate(after.cell_data[key]).tolist()) <= set(
            np.concatenate(before.cell_data[key]).tolist()
        )


def test_mpi_triangles_match_the_serial_run(tmp_path):
    mesh = random_square(4000)
    ser, outs = _serial_and_parallel(tmp_path, mesh, [1, 3, 4])
    pts0 = np.asarray(mesh.points)
    ps = np.asarray(ser.points)[:, :2]
    e_ser = quadratic_error(ps, simplices(ser))
    moved_ser = np.any(ps != pts0, axis=1)
    assert moved_ser.sum() > 0.9 * (len(ps) - len(boundary_vertices(simplices(mesh))))
    assert non_delaunay(ps, simplices(ser)) == 0
    for p, (m, log, _) in outs.items():
        _check_valid(mesh, m, 2)
        pp = np.asarray(m.points)[:, :2]
        cells = simplices(m)
        assert non_delaunay(pp, cells) == 0, p
        assert abs(quadratic_error(pp, cells) / e_ser - 1) <= 0.005, p
        moved = np.any(pp != pts0, axis=1)
        assert not np.any(moved_ser & ~moved), p  # every vertex the serial run moves moves
        if p == 1:  # one rank: the serial run (to the last bits numba's compilation sets)
            assert np.allclose(pp, ps, rtol=0, atol=1e-12)
            assert sorted(map(tuple, np.sort(cells, axis=1).tolist())) == sorted(
                map(tuple, np.sort(simplices(ser), axis=1).tolist())
            )
        text = log.read_text().splitlines()
        assert text[0].split(",")[:13][-1] == "comm_seconds"
        stages = {row.split(",")[11] for row in text[1:]}
        assert stages == (
            {"input", "sweep"}
            if p == 1
            else {"input", "sweep", "interfaces"} | (stages & {"junctions"})
        )


def test_mpi_an_interface_vertex_in_two_other_ranks_bands_still_moves(tmp_path):
    """Near the junction of four parts, an interface vertex of two ranks can have its
    cells taken by the bands of two other ranks: pinned in both, it must go on to the
    junction stage although neither band's rank shares it (this mesh and partition have
    one such vertex, which never moved before)."""
    mesh = random_square(8000, seed=3)
    ser, outs = _serial_and_parallel(tmp_path, mesh, [4])
    pts0 = np.asarray(mesh.points)
    moved_ser = np.any(np.asarray(ser.points)[:, :2] != pts0, axis=1)
    m = outs[4][0]
    _check_valid(mesh, m, 2)
    moved = np.any(np.asarray(m.points)[:, :2] != pts0, axis=1)
    assert np.flatnonzero(moved_ser & ~moved).tolist() == []


def test_a_band_hands_on_every_interface_vertex_it_did_not_move(monkeypatch):
    """The seeds a band passes to the junction stage: every interface vertex in it (0
    rings from the interfaces, whichever rank it came from) that is pinned there or,
    free, stayed where it was (the angle guard held it); not a vertex of the mesh's
    boundary, which never moves, nor one that moved."""
    m = random_square(400)
    n = len(m.points)
    gid = np.arange(n, dtype=np.int64) * 3 + 1
    rng = np.random.default_rng(8)
    dist = rng.integers(0, 3, n)
    free = (rng.random(n) < 0.8).astype(np.int8)
    band = meshio.Mesh(
        m.points,
        m.cells,
        point_data={
            pvtu.GLOBAL_POINT: gid,
            parallel._DIST: dist,
            parallel._FREE: free,
        },
    )
    moves = rng.random(n) < 0.5  # what the band's smoothing moves (of the free ones)

    def fake_run(mesh, metric, pinned, options, floor, callback):
        pts = np.array(band.points, dtype=np.float64)
        go = moves & ~pinned & ~np.asarray(mesh.fixed)
        pts[go, :2] += 1e-9
        out = meshio.Mesh(pts, band.cells, point_data=dict(band.point_data))
        return out, parallel.Result(mesh, [], "sweeps", {}, mesh)

    monkeypatch.setattr(parallel, "_run", fake_run)
    part = parallel.Part(pvtu.empty_like(band), {})
    options = {"metric": "iso", "hessian_floor": parallel.HESSIAN_FLOOR, "lp": None}
    _, got_pinned, got_held = parallel._band_smooth(
        part, [band], None, "interfaces", options, None, None, 0.0, np.zeros(0, np.int64)
    )
    boundary = np.zeros(n, dtype=bool)
    boundary[boundary_vertices(simplices(m))] = True
    pinned = (dist > parallel.MOVING) | (free == 0)
    held = ~boundary & ~pinned & ~moves
    assert sorted(got_pinned.tolist()) == sorted(gid[(dist == 0) & pinned].tolist())
    assert sorted(got_held.tolist()) == sorted(gid[(dist == 0) & held].tolist())
    assert np.sum((dist == 0) & held) > 5 and np.sum((dist == 0) & pinned) > 5


def test_mpi_tetrahedra_match_the_serial_run(tmp_path):
    mesh = random_cube(1500)
    ser, outs = _serial_and_parallel(tmp_path, mesh, [3])
    ps = np.asarray(ser.points)
    e_ser = quadratic_error(ps, simplices(ser))
    moved_ser = np.any(ps != mesh.points, axis=1)
    assert moved_ser.sum() > 0.9 * (len(ps) - len(boundary_vertices(simplices(mesh))))
    for p, (m, _, _) in outs.items():
        _check_valid(mesh, m, 3)
        pp = np.asarray(m.points)
        assert abs(quadratic_error(pp, simplices(m)) / e_ser - 1) <= 0.01, p
        assert not np.any(moved_ser & ~np.any(pp != mesh.points, axis=1)), p


def test_mpi_two_materials_keep_interfaces_and_tags(tmp_path):
    import gmsh

    src = tmp_path / "two.msh"
    shutil.copy(SAMPLES / "two_materials.msh", src)
    out = tmp_path / "two.smoothed.msh"
    r = odtmesh(
        "smooth",
        str(src),
        "-o",
        str(out),
        "-s",
        "odt1",
        "--metric",
        "expr:exp(-((x - 0.3)/0.2)**2)",
        "-q",
        ranks=3,
    )
    assert r.returncode == 0, r.stderr
    a, b = meshio.read(src), meshio.read(out)
    assert np.any(a.points != b.points)

    def by_tag(m, t):
        return sorted(
            (int(tag), tuple(sorted(c)))
            for blk, tags in zip(m.cells, m.cell_data["gmsh:physical"])
            if blk.type == t
            for c, tag in zip(blk.data.tolist(), np.asarray(tags).tolist())
        )

    assert by_tag(a, "line") == by_tag(b, "line")  # lines and their tags, on fixed vertices
    lines = np.unique(np.concatenate([blk.data for blk in a.cells if blk.type == "line"]))
    assert np.array_equal(a.points[lines], b.points[lines])

    def area(m, tag):
        return sum(
            np.abs(volumes(m.points[:, :2], blk.data[np.asarray(t) == tag])).sum()
            for blk, t in zip(m.cells, m.cell_data["gmsh:physical"])
            if blk.type == "triangle"
        )

    for tag in (1, 2):  # each material keeps its area (its interface vertices are fixed)
        assert area(b, tag) == pytest.approx(area(a, tag), rel=1e-12)
    gmsh.initialize(["-v", "0"])
    try:
        gmsh.open(str(out))
        assert len(gmsh.model.getPhysicalGroups()) == len(a.field_data)
    finally:
        gmsh.finalize()


def test_mpi_options_free_boundary_expr_and_single_file(tmp_path):
    mesh = random_square(1500, seed=4)
    src = tmp_path / "in.vtu"
    mesh.write(src)
    out = tmp_path / "out.vtu"
    r = odtmesh(
        "smooth",
        str(src),
        "-o",
        str(out),
        "-s",
        "odt2",
        "--free-boundary",
        "--metric",
        "expr:x**2 + 3*y**2 + x*y",
        "-n",
        "5",
        ranks=2,
    )
    assert r.returncode == 0, r.stderr
    assert "interfaces" in r.stderr  # progress from rank 0
    assert r.stderr.count("read on 2 ranks") == 1
    m = meshio.read(out)
    vol = volumes(np.asarray(m.points)[:, :2], simplices(m))
    assert vol.min() > 0 and vol.sum() == pytest.approx(1.0, rel=1e-12)


def _one_error_line(r: subprocess.CompletedProcess) -> str:
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    errors = [x for x in lines if x.startswith("odtmesh: error:")]
    assert len(errors) == 1, r.stderr
    return errors[0]


def test_mpi_faults(tmp_path):
    index = tmp_path / "p.pvtu"
    pvtu.write_pvtu(partition.split(random_square(800), 2), index)
    out = tmp_path / "out.pvtu"
    r = odtmesh("smooth", str(index), "-o", str(out), ranks=3)  # fewer pieces than ranks
    assert r.returncode == 1 and "fewer than the 3 ranks" in _one_error_line(r)
    shutil.copy(tmp_path / "p" / "p_1.vtu", tmp_path / "keep.vtu")
    (tmp_path / "p" / "p_1.vtu").unlink()
    r = odtmesh("smooth", str(index), "-o", str(out), ranks=2)  # a missing piece
    assert r.returncode == 1 and "piece 2 of 2" in _one_error_line(r)
    (tmp_path / "p" / "p_1.vtu").write_bytes(b"<VTKFile")  # a corrupt piece
    r = odtmesh("smooth", str(index), "-o", str(out), ranks=2)
    assert r.returncode == 1 and "cannot be read" in _one_error_line(r)
    whole = (tmp_path / "keep.vtu").read_bytes()
    (tmp_path / "p" / "p_1.vtu").write_bytes(whole[: len(whole) * 2 // 3])  # cut short
    r = odtmesh("smooth", str(index), "-o", str(out), ranks=2)
    assert r.returncode == 1 and "cut short" in _one_error_line(r)
    bad = meshio.read(tmp_path / "keep.vtu")
    c = bad.cells[0].data
    c[0, 0] = c[0, 1]  # a degenerate cell: a data error on one rank only
    meshio.write(tmp_path / "p" / "p_1.vtu", bad)
    r = odtmesh("smooth", str(index), "-o", str(out), ranks=2)
    assert r.returncode == 1, r.stderr
    _one_error_line(r)
    assert not out.exists() and not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.glob(".*")] == []


def test_mpi_ctrl_c_leaves_no_output(tmp_path):
    index = tmp_path / "p.pvtu"
    pvtu.write_pvtu(partition.split(random_square(30000), 2), index)
    out = tmp_path / "out.pvtu"
    proc = subprocess.Popen(
        [
            MPIEXEC,
            "-n",
            "2",
            sys.executable,
            "-m",
            "odtmesh",
            "smooth",
            str(index),
            "-o",
            str(out),
            "-n",
            "200",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert "read on 2 ranks" in proc.stderr.readline()  # the sweeps have started
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert not out.exists() and not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.glob(".*")] == []
    assert "Traceback" not in err


def test_launcher_detection(monkeypatch):
    for v in launcher.LAUNCHER_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    assert not launcher.under_launcher()
    assert isinstance(parallel.world(), parallel._Single)
    monkeypatch.setenv("PMI_SIZE", "2")
    assert launcher.under_launcher()


def test_a_rank_with_one_core_runs_the_serial_builds(monkeypatch):
    """Ranks sharing a node: with one core each, every kernel runs its serial build (no
    one-thread parallel build, no numba import for it); alone on the node with its cores,
    nothing changes."""
    from odtmesh.kernels import compiled

    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 2_000)
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    parallel._share_cores(1)
    assert compiled.PARALLEL_FROM == 2_000
    parallel._share_cores(2)
    assert compiled.PARALLEL_FROM > 10**15
    # alone on the node but confined to one core (taskset): the serial builds too
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 2_000)
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: {1}, raising=False)
    parallel._share_cores(1)
    assert compiled.PARALLEL_FROM > 10**15
    # NUMBA_NUM_THREADS is the user's choice
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 2_000)
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    parallel._share_cores(4)
    assert compiled.PARALLEL_FROM == 2_000


def test_ranks_sharing_a_node_get_their_share_of_threads_without_importing_numba():
    """Two ranks on a four-core node: two threads each, through NUMBA_NUM_THREADS when
    numba is not imported yet (it is not imported for this)."""
    code = (
        "import os, sys\n"
        "os.sched_getaffinity = lambda pid: {0, 1, 2, 3}\n"
        "from odtmesh.parallel import smooth as parallel\n"
        "parallel._share_cores(2)\n"
        "print('numba' in sys.modules, os.environ.get('NUMBA_NUM_THREADS'))\n"
        "import numba\n"
        "print(numba.config.NUMBA_NUM_THREADS)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_NUM_THREADS"}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert done.stdout.split() == ["False", "2", "2"]


def test_a_parts_smoothing_lets_the_input_meshs_derived_arrays_go():
    """The rank holds its input Mesh while its part is smoothed; the pinned copy that is
    smoothed shares the Mesh's derived arrays (neighbours, volumes...), and the smoothing
    lets go of the copy's only, so the input Mesh must let go of its own (at 2x10^6 cells
    the neighbours alone are 48 MB)."""
    import odtmesh
    from odtmesh.metrics.tensors import parse_metric

    rng = np.random.default_rng(0)
    pts = np.vstack([[[0, 0], [1, 0], [0, 1], [1, 1]], rng.uniform(0.1, 0.9, (40, 2))])
    mesh = odtmesh.Mesh(pts, Delaunay(pts).simplices)
    assert "neighbours" in mesh.__dict__  # computed by the checks, kept
    pinned = np.zeros(len(pts), dtype=bool)
    out, res = parallel._run(
        mesh, parse_metric("iso", 2), pinned, {"smoother": "odt1", "sweeps": 1}, None, None
    )
    assert res.records[-1].moved > 0 and len(out.points) == len(pts)
    assert not any(name in mesh.__dict__ for name in mesh.DERIVED)
    assert mesh.neighbours.shape == (len(mesh.cells), 3)  # computed again when asked
