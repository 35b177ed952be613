"""Tetrahedral edge removal (``odtmesh.remesh.shells``): a shell of n cells around an edge becomes
2(n - 2) cells, the best fan of its ring, checked against fans enumerated here with the
mean ratio computed independently."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest
from scipy.spatial import Delaunay

import odtmesh
from odtmesh.kernels.simplex import signed_volumes
from odtmesh.remesh.working import WorkingMesh


def mean_ratio(x: np.ndarray) -> float:
    """12 (3 |T|)^(2/3) / sum of the squared edge lengths (identity metric): 1 for the
    regular tetrahedron."""
    vol = abs(np.linalg.det(x[1:] - x[0])) / 6.0
    s = sum(float((x[i] - x[j]) @ (x[i] - x[j])) for i, j in combinations(range(4), 2))
    return 12.0 * (3.0 * vol) ** (2.0 / 3.0) / s


def shell_mesh(n: int, half: float, jitter: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The n cells around the edge (0, 0, -half)-(0, 0, half) with a ring of n points near
    the unit circle in z = 0; points 0, 1 are the edge's ends, 2 .. n + 1 the ring."""
    rng = np.random.default_rng(n)
    ang = 2 * np.pi * np.arange(n) / n + rng.uniform(-jitter, jitter, n)
    ring = np.c_[np.cos(ang), np.sin(ang), rng.uniform(-jitter, jitter, n) * 0.2]
    pts = np.vstack([[0, 0, -half], [0, 0, half], ring])
    cells = np.array([[0, 1, 2 + i, 2 + (i + 1) % n] for i in range(n)])
    vol = signed_volumes(pts, cells)
    cells[vol < 0, :2] = cells[vol < 0, 1::-1]
    return pts, cells


def fan_worst(pts: np.ndarray, n: int, k: int) -> float:
    """The worst mean ratio of the fan of ring vertex k (-1 if a cell is not valid)."""
    a, b = pts[0], pts[1]
    ring = pts[2:]
    worst = 2.0
    for i in range(n):
        if i == k or (i + 1) % n == k:
            continue
        tri = [ring[k], ring[i], ring[(i + 1) % n]]
        sa = np.linalg.det(np.array([tri[1] - tri[0], tri[2] - tri[0], a - tri[0]]))
        sb = np.linalg.det(np.array([tri[1] - tri[0], tri[2] - tri[0], b - tri[0]]))
        if not sa * sb < 0:
            return -1.0
        for apex in (a, b):
            worst = min(worst, mean_ratio(np.array([*tri, apex])))
    return worst


def removed(pts, cells, labels=None, mets=None):
    wm = WorkingMesh(odtmesh.Mesh(pts, cells, labels=labels))
    mets = np.eye(3)[None] if mets is None else mets
    n = wm.remove_edges(mets, np.arange(wm.m))
    return wm, n


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7])
def test_a_long_edge_is_removed_by_the_best_fan_of_its_ring(n):
    pts, cells = shell_mesh(n, half=2.0, jitter=0.2)
    before = min(mean_ratio(pts[c]) for c in cells)
    wm, done = removed(pts, cells)
    assert done >= 1
    wm.check()
    assert wm.m == 2 * (n - 2)
    edges = {tuple(sorted(e)) for c in wm.cells for e in combinations(c, 2)}
    ab = tuple(sorted(np.flatnonzero(np.abs(wm.points[:, 2]) > 1.5)))
    assert ab not in edges
    vol = signed_volumes(wm.points, wm.cells)
    assert (vol > 0).all()
    assert vol.sum() == pytest.approx(signed_volumes(pts, cells).sum(), rel=1e-12)
    after = min(mean_ratio(wm.points[c]) for c in wm.cells)
    best = max(fan_worst(pts, n, k) for k in range(n))
    assert after > before
    assert after == pytest.approx(best, rel=1e-12)


def test_a_short_edge_whose_shell_is_good_stays():
    pts, cells = shell_mesh(5, half=0.4)
    wm, done = removed(pts, cells)
    assert done == 0
    assert wm.m == 5


def test_an_edge_on_a_material_interface_stays():
    pts, cells = shell_mesh(5, half=2.0, jitter=0.2)
    wm, done = removed(pts, cells, labels=np.array([1, 1, 2, 2, 2]))
    assert done == 0
    assert wm.m == 5


def test_removals_on_a_mesh_keep_it_valid_and_its_worst_cell_better():
    """A Delaunay cube, stretched along z in the metric: every removal keeps the mesh
    conforming (neighbours and constraints equal their rebuild), its volume and labels,
    and raises the worst of what it replaced; the mesh's worst cell does not get worse and
    fewer cells are poor."""
    pts = np.random.default_rng(11).uniform(0, 1, (400, 3))
    pts = np.vstack([pts, np.array(np.meshgrid(*[[0.0, 1.0]] * 3)).reshape(3, -1).T])
    cells = Delaunay(pts).simplices
    vol = signed_volumes(pts, cells)
    cells = cells[vol > 1e-9]
    vol = signed_volumes(pts, cells)
    cells[vol < 0, :2] = cells[vol < 0, 1::-1]
    labels = (pts[cells].mean(axis=1)[:, 0] > 0.5).astype(np.int64)
    mets = np.diag([1.0, 1.0, 25.0])[None]
    from odtmesh.kernels.shape import mean_ratios

    wm = WorkingMesh(odtmesh.Mesh(pts, cells, labels=labels))
    q0 = mean_ratios(wm.points, mets, wm.cells)
    vol_of = {lab: signed_volumes(pts, cells)[labels == lab].sum() for lab in (0, 1)}
    bad = np.argsort(q0)[: int((q0 < 0.5).sum())]
    done = wm.remove_edges(mets, bad)
    assert done > 10
    wm.check()
    q1 = mean_ratios(wm.points, mets, wm.cells)
    assert q1.min() >= q0.min()
    assert (q1 < 0.1).sum() < (q0 < 0.1).sum()
    vol1 = signed_volumes(wm.points, wm.cells)
    for lab in (0, 1):
        assert vol1[wm.labels == lab].sum() == pytest.approx(vol_of[lab], rel=1e-12)
