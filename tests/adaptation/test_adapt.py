"""Adaptation (``odtmesh adapt``): the target metric, vertex counts, what is kept, the log,
and bad input."""

from __future__ import annotations

import csv
import itertools
import math
import shutil
from pathlib import Path

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from reference import mean_ratios_by_mapping, signed_volumes
from scipy.spatial import Delaunay
from test_working import grid_mesh

import odtmesh
from odtmesh.adaptation.cycles import COUNT_TOLERANCE, adapt
from odtmesh.adaptation.passes import CLEAN_ANGLE, Target, _clean, remove_caps
from odtmesh.cli.group import cli
from odtmesh.kernels.geometry import triangle_angles
from odtmesh.kernels.shape import mean_ratios
from odtmesh.metrics.tensors import parse_metric
from odtmesh.remesh.working import WorkingMesh

ROOT = Path(__file__).resolve().parents[2]
SQUARE = ROOT / "sample_meshes" / "square.vtu"
TWO = ROOT / "sample_meshes" / "two_materials.msh"


def run(*args):
    return CliRunner().invoke(cli, ["adapt", *map(str, args)])


def test_the_target_is_the_lp_optimal_metric_of_eq_3():
    # f = 3x^2 + y^2 + x^2 y^2 / 2 at (1, 2): f_xx = 6 + y^2, f_xy = 2xy, f_yy = 2 + x^2,
    # H = [[10, 4], [4, 3]], positive definite (eigenvalues about 11.8 and 1.2: the floor
    # 1e-3 is not active), det 14; p = 2, n = 2: H_p = 14^(-1/6) H
    met = parse_metric("expr:3*x^2 + y^2 + x^2*y^2/2", 2, None, 1e-3, 2.0)
    got = Target(met, 1e-3, 2.0).tensors(np.array([[1.0, 2.0]]))[0]
    want = 14.0 ** (-1.0 / (2 * 2.0 + 2)) * np.array([[10.0, 4.0], [4.0, 3.0]])
    assert np.allclose(got, want, rtol=1e-12)
    # a constant Hessian: the same tensor everywhere
    iso = Target(parse_metric("iso", 3), 1e-3, 1.0).tensors(np.zeros((4, 3)))
    assert np.allclose(iso, 2.0 ** (1 - 3 / 5) * np.eye(3))


def boundary_ok(points: np.ndarray, cells: np.ndarray) -> bool:
    """Every boundary edge of the result lies on the unit square's boundary."""
    e = np.sort(np.vstack([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
    u, c = np.unique(e, axis=0, return_counts=True)
    b = np.unique(u[c == 1])
    x = points[b]
    on = np.isclose(x[:, 0], 0, atol=1e-14) | np.isclose(x[:, 0], 1, atol=1e-14)
    on |= np.isclose(x[:, 1], 0, atol=1e-14) | np.isclose(x[:, 1], 1, atol=1e-14)
    return bool(on.all())


def test_isotropic_adaptation_lands_on_the_count_with_good_angles(tmp_path):
    mesh = odtmesh.read(SQUARE)
    res = adapt(mesh, "iso", vertices=2500)
    pts, cells = np.asarray(res.mesh.points), np.asarray(res.mesh.cells)
    assert abs(len(pts) - 2500) <= COUNT_TOLERANCE * 2500
    vol = signed_volumes(pts, cells)
    assert vol.min() > 0 and vol.sum() == pytest.approx(1.0, abs=1e-12)
    assert triangle_angles(pts, cells).min() >= 30.0
    assert boundary_ok(pts, cells)
    assert res.stop_reason == "converged" and res.stop_detail == ""  # on the count
    rec = res.records
    assert rec[0].stage == "input" and rec[0].vertices == 437
    assert rec[-1].stage == "final" and rec[-1].vertices == len(pts)
    assert rec[-1].in_band > 0.95 and rec[-1].error < rec[0].error / 5
    # the four corners are kept
    assert {(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)} <= set(map(tuple, pts.tolist()))


def test_an_error_target_is_reached():
    mesh = odtmesh.read(SQUARE)
    res = adapt(mesh, "quad:20,0,2", error=2e-4)
    assert res.records[-1].error <= 2e-4
    assert res.stop_reason == "converged"
    # about the count the rate N^-1 gives: fewer vertices than a tenth of the error needs
    assert res.records[-1].vertices < 3 * res.records[1].vertices


def test_an_anisotropic_layer_gets_its_vertices_in_the_layer():
    mesh = odtmesh.read(SQUARE)
    spec = "expr:exp(-((x-0.5)/0.02)^2) + 0.5*(x^2+y^2)"
    res = adapt(mesh, spec, vertices=1000)
    pts = np.asarray(res.mesh.points)
    assert abs(len(pts) - 1000) <= COUNT_TOLERANCE * 1000
    assert signed_volumes(pts, np.asarray(res.mesh.cells)).min() > 0
    near = np.abs(pts[:, 0] - 0.5) < 0.05  # a tenth of the square's width
    assert near.mean() > 0.3
    # the adapted error is below the input's by far
    assert res.records[-1].error < res.records[0].error / 10


#: the paper's third example: the layer of width 1e-3 about the circle of radius 1/2
#: around (-0.1, -0.1)
PAPER_LAYER = "exp(-((sqrt((x+0.1)^2+(y+0.1)^2)-0.5)/0.001)^2) + 0.5*((x+0.1)^2+(y+0.1)^2)"


def test_the_paper_layer_lands_on_the_count_in_a_few_cycles():
    """Near its unit mesh, a count a few percent off is made up within the cycle instead
    of creeping back over many (it took 20 cycles, ending 0.65% off); then, with the
    splits and collapses balancing at about 9% of the vertices a cycle, a flat error
    stops it."""
    res = adapt(odtmesh.read(SQUARE), "expr:" + PAPER_LAYER, vertices=4000)
    cyc = [r for r in res.records if r.stage == "cycle"]
    assert res.stop_reason == "converged" and len(cyc) <= 8
    assert abs(len(res.mesh.points) - 4000) <= 0.0075 * 4000
    # it stopped on a flat error, not on a quiet cycle
    assert cyc[-1].split + cyc[-1].collapsed > 0.05 * cyc[-1].vertices
    assert abs(cyc[-1].error - cyc[-2].error) <= 0.01 * cyc[-2].error
    assert signed_volumes(np.asarray(res.mesh.points), np.asarray(res.mesh.cells)).min() > 0
    assert res.records[-1].error < res.records[0].error / 20
    # the shape rule: no cell thinner in the target metric than a fraction of its floor
    # (before it, cells crowded where the layer meets the boundary: mean ratio 1e-5)
    q = mean_ratios_by_hand(res.mesh, "expr:" + PAPER_LAYER)
    assert q.min() == pytest.approx(res.records[-1].min_mean_ratio, rel=1e-9)
    assert q.min() > 0.1 and np.mean(q < 0.3) < 0.001


def mean_ratios_by_hand(mesh, spec):
    """Each triangle's mean ratio in the unscaled target metric, by the reference's own
    mapping (``reference.mean_ratios_by_mapping``)."""
    pts, cells = np.asarray(mesh.points), np.asarray(mesh.cells)
    h = Target(parse_metric(spec, 2, None, 1e-3, 1.0), 1e-3, 1.0).tensors(pts)
    return mean_ratios_by_mapping(pts, cells, h)


def test_a_cap_on_a_boundary_edge_goes_by_a_split_at_its_foot():
    """A vertex just above a boundary edge makes a cap that no flip can remove (its base
    is the boundary): the base is split at the apex's foot and the apex collapses into the
    new boundary vertex; the square keeps its area and no cell is left thin."""
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.4, 1e-3]], dtype=float)
    cells = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    wm = WorkingMesh(odtmesh.Mesh(pts, cells))
    before = wm.points.copy()
    apex = int(np.flatnonzero(before[:, 1] == 1e-3)[0])  # the working mesh renumbers

    def metric(new):  # the square's sides 1 long in it, the apex's edge short
        return np.broadcast_to(np.eye(2), (len(wm.points), 2, 2)).copy()

    made, gone = remove_caps(wm, metric)
    assert made == 1 and gone >= 1 and not wm.alive[apex]
    x = wm.points
    assert signed_volumes(x, wm.cells).min() > 0
    assert signed_volumes(x, wm.cells).sum() == pytest.approx(1.0, abs=1e-14)
    assert mean_ratios(x, metric(None), wm.cells).min() > 0.5
    # what is left is on the boundary, the corners where they were
    used = np.unique(wm.cells)
    assert np.all(np.isclose(x[used], 0).any(axis=1) | np.isclose(x[used], 1).any(axis=1))
    corners = np.flatnonzero(np.isin(before, [0.0, 1.0]).all(axis=1))
    assert len(corners) == 4 and np.array_equal(x[corners], before[corners])


def test_tetrahedra_are_adapted_within_the_cube():
    mesh = grid_mesh(3, 4, 5, jitter=0.2)
    flat = odtmesh.Mesh(mesh.points, mesh.cells)  # one material
    res = adapt(flat, "iso", vertices=400, sweeps=1)
    pts, cells = np.asarray(res.mesh.points), np.asarray(res.mesh.cells)
    assert abs(len(pts) - 400) <= COUNT_TOLERANCE * 400
    vol = signed_volumes(pts, cells)
    assert vol.min() > 0 and vol.sum() == pytest.approx(1.0, abs=1e-12)
    assert ((pts >= -1e-15) & (pts <= 1 + 1e-15)).all()


def test_a_tetrahedral_layer_lands_on_the_count_without_running_away():
    # refining a coarse cube that is not aligned with a thin layer splits nearly
    # isotropically: without the bound on the splits one cycle made several times the goal
    mesh = grid_mesh(3, 4, 5, jitter=0.2)
    flat = odtmesh.Mesh(mesh.points, mesh.cells)
    spec = "expr:exp(-((x-0.5)/0.03)^2) + 0.5*(x^2+y^2+z^2)"
    seen = []
    res = adapt(flat, spec, vertices=800, sweeps=1, callback=seen.append)
    assert max(r.vertices for r in seen) <= 2 * 800
    pts, cells = np.asarray(res.mesh.points), np.asarray(res.mesh.cells)
    assert abs(len(pts) - 800) <= COUNT_TOLERANCE * 800
    vol = signed_volumes(pts, cells)
    assert vol.min() > 0 and vol.sum() == pytest.approx(1.0, abs=1e-12)
    # the layer, a fifth of the cube's width, holds twice its share of the vertices
    assert (np.abs(pts[:, 0] - 0.5) < 0.1).mean() > 0.4
    assert res.records[-1].error < res.records[0].error / 4


#: a thin spherical layer around the cube's centre: its closing clean-up collapses a tenth
#: of the vertices of a coarse mesh
SPHERE = ("expr:exp(-((sqrt((x-0.5)^2+(y-0.5)^2+(z-0.5)^2)-0.6)/0.02)^2)"
          "+0.5*((x-0.5)^2+(y-0.5)^2+(z-0.5)^2)")  # fmt: skip


def random_cube(interior: int, seed: int = 2) -> odtmesh.Mesh:
    """A Delaunay cube: a 4^3 grid's boundary points and uniform random interior points
    (scipy's flat cells of coplanar boundary points left out)."""
    g = np.linspace(0.0, 1.0, 4)
    grid = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    pts = np.r_[grid[((grid == 0) | (grid == 1)).any(axis=1)],
                np.random.default_rng(seed).uniform(0.0, 1.0, (interior, 3))]  # fmt: skip
    cells = Delaunay(pts).simplices
    return odtmesh.Mesh(pts, cells[np.abs(signed_volumes(pts, cells)) > 1e-12])


def test_the_closing_stage_keeps_a_tetrahedral_count():
    # the clean-up of flat cells collapses 45 of the 400 vertices the cycles made (11%):
    # the closing stage makes them up (splits, then the stage again), and says converged
    # only when the count holds
    res = adapt(random_cube(60), SPHERE, vertices=400)
    last = res.records[-1]
    assert last.stage == "final" and last.split > 0 and last.collapsed > 0
    assert abs(last.vertices - 400) <= 0.02 * 400 and len(res.mesh.points) == last.vertices
    if res.stop_reason == "converged":
        assert abs(last.vertices - 400) <= COUNT_TOLERANCE * 400
    vol = signed_volumes(np.asarray(res.mesh.points), np.asarray(res.mesh.cells))
    assert vol.min() > 0 and vol.sum() == pytest.approx(1.0, abs=1e-12)
    assert last.min_angle >= res.records[0].min_angle  # no cell flatter than the input's


def test_converged_is_not_said_when_the_closing_stage_leaves_the_count(monkeypatch):
    from odtmesh.adaptation import cycles as adaptation

    real = adaptation._Adaptation.rescale

    def converged_at_3(self, rec, forced):  # the cycles say converged at cycle 3
        return bool(real(self, rec, forced)) or rec.cycle == 3

    monkeypatch.setattr(adaptation._Adaptation, "rescale", converged_at_3)
    monkeypatch.setattr(adaptation, "CLOSE_ROUNDS", 0)  # and nothing makes up the count
    res = adapt(random_cube(60), SPHERE, vertices=400)
    n = res.records[-1].vertices
    assert len(res.records) == 5 and abs(n - 400) > COUNT_TOLERANCE * 400
    assert res.stop_reason == "off target"
    assert res.stop_detail == f"{n} vertices after the closing stage (target 400)"


def smallest_dihedrals(pts: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Each tetrahedron's smallest dihedral angle in degrees, from its face normals."""
    x = pts[cells]
    out = np.full(len(cells), 180.0)
    for a, b in itertools.combinations(range(4), 2):
        c, d = (k for k in range(4) if k not in (a, b))
        e = x[:, b] - x[:, a]
        n1 = np.cross(e, x[:, c] - x[:, a])
        n2 = np.cross(e, x[:, d] - x[:, a])
        cos = (n1 * n2).sum(1) / np.linalg.norm(n1, axis=1) / np.linalg.norm(n2, axis=1)
        out = np.minimum(out, np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return out


@pytest.mark.parametrize("seed", range(3))
def test_the_closing_clean_up_removes_flat_tetrahedra(seed):
    # a Delaunay cube of random points is full of slivers and caps
    rng = np.random.default_rng(seed)
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=3)))
    pts = np.vstack([corners, rng.uniform(0.05, 0.95, (400, 3))])
    wm = WorkingMesh(odtmesh.Mesh(pts, Delaunay(pts).simplices))
    before = smallest_dihedrals(wm.points, wm.cells)
    removed, collapsed = _clean(wm, np.eye(3)[None])  # the metric: Euclidean
    wm.drop_removed()
    wm.check()  # conforming, neighbours and constraints consistent
    after = smallest_dihedrals(wm.points, wm.cells)
    assert removed > 0 and collapsed > 0 and len(wm.points) == len(pts) - collapsed
    vol = signed_volumes(wm.points, wm.cells)
    assert vol.min() > 0 and vol.sum() == pytest.approx(1.0, abs=1e-12)
    assert (wm.points[:, None] == corners).all(axis=2).any(axis=0).all()  # corners stay
    assert after.min() > 2 * before.min()
    assert (after < CLEAN_ANGLE).sum() < 0.35 * (before < CLEAN_ANGLE).sum()


def test_the_clean_up_leaves_cells_flat_only_in_euclidean_terms():
    # a Kuhn cube squashed 50 times along z: every cell is flat, and regular enough in
    # the metric that undoes the squash, which is what an anisotropic f asks for
    grid = grid_mesh(3, 4, 0, jitter=0.0)
    pts = np.asarray(grid.points) * [1.0, 1.0, 0.02]
    cells = np.asarray(grid.cells)
    assert smallest_dihedrals(pts, cells).max() < CLEAN_ANGLE
    squash = np.diag([1.0, 1.0, 2500.0])[None]
    wm = WorkingMesh(odtmesh.Mesh(pts, cells))
    assert _clean(wm, squash) == (0, 0)
    # one vertex pushed most of the way to its neighbour: its cells are poor in the
    # metric too, and only those change
    v = int(np.argmin(np.linalg.norm(pts - [0.5, 0.5, 0.01], axis=1)))
    pts[v] += [0.2, 0.0, 0.0]
    wm = WorkingMesh(odtmesh.Mesh(pts, cells))
    removed, collapsed = _clean(wm, squash)
    assert removed + collapsed > 0
    vol = signed_volumes(wm.points, wm.cells)
    assert vol.min() > 0 and vol.sum() == pytest.approx(0.02, rel=1e-12)
    near = np.linalg.norm((pts - pts[v]) / [1, 1, 0.02], axis=1) < 0.6
    now = wm.vertex_origin[wm.cells]  # in the input's numbering
    kept = {tuple(sorted(c)) for c in cells[~near[cells].any(axis=1)]}
    assert {tuple(sorted(c)) for c in now[~near[now].any(axis=1)]} == kept


def test_a_cell_with_a_bump_between_its_vertices_is_split():
    # the target metric is sampled at the vertices: a bump inside one cell is invisible
    # to it, but not to the cell's interpolation error
    from odtmesh.adaptation.passes import _errors, _long_edges, _outliers
    from odtmesh.remesh.working import WorkingMesh

    wm = WorkingMesh(odtmesh.read(SQUARE))
    k = int(np.argmax(np.abs(signed_volumes(wm.points, wm.cells))))  # the largest cell
    cx, cy = (float(v) for v in wm.points[wm.cells[k]].mean(axis=0))
    spec = f"expr:exp(-((x-{cx!r})^2+(y-{cy!r})^2)/0.01^2)"
    metric = parse_metric(spec, 2)
    h = Target(metric, 1e-3, 1.0).tensors(wm.points)
    assert not len(_long_edges(wm, h, 10**6))  # no edge is long in this metric
    out = _outliers(_errors(wm, metric)[1])
    # that cell, and only cells next to the bump (its tail reaches their vertices)
    assert out[k]
    near = np.linalg.norm(wm.points[wm.cells[out]].mean(axis=1) - [cx, cy], axis=1)
    assert near.max() < 0.1
    picked = _long_edges(wm, h, 10**6, out)
    assert 0 < len(picked) <= out.sum()
    assert any(set(e) <= set(wm.cells[k].tolist()) for e in picked.tolist())


def test_an_outlier_is_split_even_beside_a_nearly_flat_cell():
    # the outlier's longest edge is also that of a sliver of a cell below it: conforming
    # bisection splits both (the sliver alone would not be split)
    from odtmesh.adaptation.passes import FLAT_CELL, _errors, _long_edges, _outliers
    from odtmesh.remesh.working import WorkingMesh

    # a grid of 4 x 4 squares on [0, 1] x [0.6, 1.6] (vertices 0-24, row by row), below
    # it the cell (a, b, top middle) and the sliver (b, a, s)
    g = np.linspace(0, 1, 5)
    grid = np.array([(x, 0.6 + y) for y in g for x in g])
    a, b, s = 25, 26, 27
    pts = np.vstack([grid, [[0.0, 0.0], [1.0, 0.0], [0.5, -1e-5]]])
    cells = [[a, b, 2], [b, a, s], [b, 4, 3], [b, 3, 2], [a, 2, 1], [a, 1, 0]]
    for j in range(4):
        for i in range(4):
            v = 5 * j + i
            cells += [[v, v + 1, v + 6], [v, v + 6, v + 5]]
    cells = np.array(cells)
    wm = WorkingMesh(odtmesh.Mesh(pts, cells))
    area = signed_volumes(pts, cells)
    assert (area > 0).all() and area[1] < FLAT_CELL  # the sliver is "flat"
    metric = parse_metric("expr:exp(-((x-0.5)^2+(y-0.2)^2)/0.05^2)", 2)
    h = Target(metric, 1e-3, 1.0).tensors(wm.points)
    out = _outliers(_errors(wm, metric)[1])
    assert np.flatnonzero(out).tolist() == [0]
    assert not len(_long_edges(wm, h, 10**6))  # the vertices see no bump
    picked = _long_edges(wm, h, 10**6, out)
    assert len(picked) == 1
    assert sorted(map(tuple, wm.points[picked[0]].tolist())) == [(0.0, 0.0), (1.0, 0.0)]
    new = wm.split_edges(picked)
    assert np.allclose(wm.points[new], [[0.5, 0.0]])
    assert wm.m == len(cells) + 2 and (signed_volumes(wm.points, wm.cells) > 0).all()


def test_materials_interfaces_and_tags_are_kept(tmp_path):
    src = tmp_path / "two.msh"
    shutil.copy(TWO, src)
    before = src.read_bytes()
    out = tmp_path / "out.msh"
    # a layer across the curved interface (the disc of radius 0.3 at (0.5, 0.5))
    r = run(src, "-N", 2500, "--metric", "expr:exp(-((x-0.5)/0.05)^2)+0.5*(x^2+y^2)",
            "-s", "odt1", "-o", out, "-q")  # fmt: skip
    assert r.exit_code == 0, r.stderr
    assert src.read_bytes() == before
    a, b = odtmesh.read(src), odtmesh.read(out)
    assert abs(len(b.points) - 2500) <= COUNT_TOLERANCE * 2500
    # the interface is the circle of radius 0.3 about (0.5, 0.5): new interface vertices
    # on the geometric model of it, so each material's area nears the exact one
    exact = {0: 1 - np.pi * 0.09, 1: np.pi * 0.09}
    for lab in np.unique(a.labels):
        va = signed_volumes(a.points, a.cells)[a.labels == lab].sum()
        vb = signed_volumes(b.points, b.cells)[b.labels == lab].sum()
        assert abs(vb - exact[lab]) < min(5e-4, abs(va - exact[lab]))
    # interface vertices lie on the circle, outer boundary vertices on the square
    m_in = meshio.read(src)
    m_out = meshio.read(out)

    def lines(m, tag):
        phys = m.cell_data_dict["gmsh:physical"]["line"]
        return m.cells_dict["line"][phys == tag]

    verts = np.asarray(m_out.points)[np.unique(lines(m_out, 20))][:, :2]
    assert np.abs(np.hypot(*(verts - 0.5).T) - 0.3).max() < 1e-4
    outer = np.asarray(m_out.points)[np.unique(lines(m_out, 10))][:, :2]
    assert np.min(np.abs(np.c_[outer, 1 - outer]), axis=1).max() < 1e-15
    # the physical curves were split with their tags: more lines, the same two tags
    assert len(lines(m_out, 20)) > len(lines(m_in, 20))
    assert len(lines(m_out, 10)) > len(lines(m_in, 10))
    import gmsh

    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(out))
        assert len(gmsh.model.mesh.getNodes()[0]) == len(m_out.points)
        assert {t for _, t in gmsh.model.getPhysicalGroups()} == {1, 2, 10, 20}
    finally:
        gmsh.finalize()


def test_point_and_cell_data_follow(tmp_path):
    m = meshio.read(SQUARE)
    pts = np.asarray(m.points)
    tri = m.cells_dict["triangle"]
    cen = pts[tri].mean(axis=1)
    m = meshio.Mesh(
        pts,
        [("triangle", tri)],
        point_data={"u": 2 * pts[:, 0] + 3 * pts[:, 1], "id": np.arange(len(pts))},
        cell_data={
            "region": [np.where(cen[:, 0] < 0.5, 1, 2)],
            "heat": [cen[:, 1].copy()],
        },  # fmt: skip
    )
    src = tmp_path / "in.vtu"
    meshio.write(src, m)
    out = tmp_path / "out.vtu"
    r = run(src, "-N", 1200, "-o", out, "-q", "--log", tmp_path / "log.csv")
    assert r.exit_code == 0, r.stderr
    back = meshio.read(out)
    p = np.asarray(back.points)
    assert len(p) > 1000
    # the same adaptation through the library tells which points are new (the output
    # keeps its order: surviving input points first, then the new ones)
    res = adapt(odtmesh.read(src), "iso", vertices=1200)
    assert np.array_equal(np.asarray(res.mesh.points), p[:, :2])
    po = np.asarray(res.mesh.point_origin)
    new, kept = po < 0, po >= 0
    assert new.sum() > 500 and np.all(np.diff(np.flatnonzero(kept)) == 1)
    u = back.point_data["u"]
    # floating-point data interpolated at every new or moved point: a linear field exact
    assert np.allclose(u, 2 * p[:, 0] + 3 * p[:, 1], atol=1e-12)
    still = kept & np.all(p[:, :2] == pts[np.maximum(po, 0), :2], axis=1)
    assert still.sum() > 50  # the boundary's, the corners'
    assert np.array_equal(u[still], (2 * pts[:, 0] + 3 * pts[:, 1])[po[still]])  # as stored
    ids = back.point_data["id"]
    assert np.array_equal(ids[kept], po[kept])
    assert np.isin(ids[new], np.arange(len(pts))).all()  # integer data: a source vertex's
    # region: cells keep their parent's (a label): the interface x = 0.5 is not straight
    # in the input, but every cell lies on its material's side of the input's interface:
    # its centroid in an input cell of its region (located by matplotlib's trifinder)
    from matplotlib.tri import Triangulation

    region = back.cell_data["region"][0]
    assert set(np.unique(region)) == {1, 2}
    cen_out = p[back.cells_dict["triangle"]][:, :, :2].mean(axis=1)
    finder = Triangulation(pts[:, 0], pts[:, 1], tri).get_trifinder()
    inside = finder(cen_out[:, 0], cen_out[:, 1])
    assert (inside >= 0).all()
    assert np.array_equal(np.where(cen[:, 0] < 0.5, 1, 2)[inside], region)
    rows = list(csv.DictReader((tmp_path / "log.csv").read_text().splitlines()))
    assert rows[0]["cycle"] == "0" and rows[0]["stage"] == "input"
    assert rows[-1]["stage"] == "final" and int(rows[-1]["vertices"]) == len(p)
    assert {"split", "collapsed", "flips", "moved", "error", "min_angle", "min_mean_ratio",
            "max_length", "mean_length", "in_band", "seconds"} <= set(rows[0])  # fmt: skip
    # the worst cell's mean ratio in the target metric: in (0, 1], as the record says
    assert 0 < float(rows[-1]["min_mean_ratio"]) <= 1


def test_the_cycle_limit_is_not_an_error(tmp_path):
    out = tmp_path / "out.vtu"
    r = run(SQUARE, "-N", 5000, "--cycles", 1, "-o", out)
    assert r.exit_code == 0, r.stderr
    assert out.exists()
    assert "stopped: cycles" in " ".join(r.stderr.split())
    assert "min mean ratio" in r.stderr  # the summary's row


@pytest.mark.parametrize(
    "args,code,text",
    [
        (["-N", 100, "--error", 1e-3], 2, "exactly one"),
        ([], 2, "exactly one"),
        (["-N", 0], 2, "positive"),
        (["-N", -5], 2, "positive"),
        (["--error", 0], 2, "positive"),
        (["--error", -1], 2, "positive"),
        (["-N", 3], 1, "below the 4 vertices"),
        (["-N", 100, "--metric", "expr:log(x-2)"], 1, "not finite"),
        (["-N", 100, "--metric", "field:nothing"], 1, "nothing"),
    ],
)
def test_bad_input_is_refused_and_nothing_written(tmp_path, args, code, text):
    src = tmp_path / "in.vtu"
    shutil.copy(SQUARE, src)
    r = run(src, *args, "-o", tmp_path / "out.vtu")
    assert r.exit_code == code, r.output
    assert text in r.stderr
    if code == 1:
        assert r.stderr.startswith("odtmesh: error:") and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out.vtu").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.vtu"]


def test_library_arguments_are_checked():
    mesh = odtmesh.read(SQUARE)
    for kw in ({"vertices": 10, "error": 1.0}, {}, {"vertices": 1.5}, {"error": math.inf},
               {"vertices": 100, "p": 0.5}, {"vertices": 100, "cycles": 0},
               {"vertices": 100, "smoother": "laplace"}):  # fmt: skip
        with pytest.raises(odtmesh.OdtmeshError):
            adapt(mesh, "iso", **kw)


def test_tetrahedra_with_a_known_f_close_with_odt2(monkeypatch):
    from odtmesh.adaptation import cycles as adaptation

    used = []
    real = adaptation._sweeps

    def spy(run, sm, n):
        used.append(sm.name)
        return real(run, sm, n)

    monkeypatch.setattr(adaptation, "_sweeps", spy)
    mesh = grid_mesh(3, 3, 5, jitter=0.2)
    flat = odtmesh.Mesh(mesh.points, mesh.cells)
    adapt(flat, "expr:exp(-((x-0.5)/0.1)^2)", vertices=200, sweeps=1, cycles=2)
    k = used.index("odt2")  # the closing stage's sweeps (more than one round: each odt2)
    assert set(used[:k]) == {"odt1"} and set(used[k:]) == {"odt2"}
    used.clear()
    adapt(flat, "iso", vertices=200, sweeps=1, cycles=2)  # f not known: odt1 throughout
    assert set(used) == {"odt1"}


def test_the_first_run_note_looks_at_the_target_size(monkeypatch, tmp_path):
    """`adapt` says "compiling the kernels" when the sweep build for the run's largest
    mesh (the target count's cells, about two per vertex for triangles) is not compiled;
    with it compiled, nothing."""
    from odtmesh.cli import checks

    asked = []

    def compiled_for(smoother, cells):
        asked.append((smoother, cells))
        return cells < 3000

    monkeypatch.setattr(checks, "kernels_compiled", compiled_for)
    for n, noted in ((1000, False), (2000, True)):
        r = run(SQUARE, "-N", n, "-n", "0", "--cycles", "1", "-o", tmp_path / "out.vtu")
        assert r.exit_code == 0, r.output
        assert ("compiling the kernels" in r.output) == noted
        assert asked[-1] == ("odt1", 2 * n)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"vertices": True}, "vertex count must be a whole number"),
        ({"vertices": 2.5}, "vertex count must be a whole number"),
        ({"vertices": 0}, "vertex count must be positive"),
        ({"vertices": 100, "error": 1e-3}, "exactly one target"),
        ({"error": -1.0}, "error target must be a positive number"),
        ({"vertices": 100, "p": 0.5}, "p must be a number >= 1"),
        ({"vertices": 100, "cycles": True}, "cycles must be a whole number"),
    ],
)
def test_bad_targets_are_refused_by_name(kwargs, words):
    """The library's own checks of its arguments (a bool is no count)."""
    mesh = odtmesh.read(SQUARE)
    with pytest.raises(odtmesh.OdtmeshError, match=words):
        adapt(mesh, "iso", **kwargs)


def test_cycles_bounds_the_cycles_exactly():
    """``cycles=K`` on a target the mesh cannot reach in K cycles: exactly K cycle
    records between the input's and the closing stage's, and the summary names the
    final count and the target."""
    mesh = odtmesh.read(SQUARE)
    res = adapt(mesh, "expr:exp(-((x-0.5)/0.01)^2)", vertices=3000, cycles=2)
    assert res.stop_reason == "cycles"
    assert [r.stage for r in res.records] == ["input", "cycle", "cycle", "final"]
    assert [r.cycle for r in res.records] == [0, 1, 2, 2]
    assert res.stop_detail == f"{len(res.mesh.points)} vertices (target 3000)"
