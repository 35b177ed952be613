"""Tetrahedral reconnection (2-3, 3-2 and 4-4 flips by the error), the dihedral guard, the
sliver stage, and cell data through flips that add and remove cells."""

from __future__ import annotations

import csv
from itertools import combinations

import meshio
import numpy as np
import pytest
import reference3d as ref
from click.testing import CliRunner
from scipy.spatial import Delaunay

import odtmesh
from odtmesh.cli.group import cli
from odtmesh.kernels import angles, simplex
from odtmesh.kernels.geometry import dihedral_angles
from odtmesh.metrics.tensors import iso
from odtmesh.remesh import flips3d
from odtmesh.remesh.working import WorkingMesh


def lemma1(x, h=None):
    h = 2.0 * np.eye(3) if h is None else h
    s = sum((x[i] - x[j]) @ h @ (x[i] - x[j]) for i, j in combinations(range(4), 2))
    return abs(ref.vol(x)) * s / 40


def bipyramid(h):
    """An equilateral triangle abc in z = 0 (circumradius 1) and apexes d, e = (0, 0, +-h)."""
    ang = np.radians([90, 210, 330])
    tri = np.c_[np.cos(ang), np.sin(ang), np.zeros(3)]
    return np.vstack([tri, [[0, 0, h], [0, 0, -h]]])


def flipped(points, cells, metric=None):
    """The working mesh after one flip pass by the error of f (no moves, no guard)."""
    wm = WorkingMesh(odtmesh.Mesh(points, cells))
    fd = (metric or iso(3)).flip_data(wm.points, wm.cells, wm.vertex_origin)
    h = np.ascontiguousarray(fd.hessians, dtype=np.float64)
    n = wm.flip(h, np.ascontiguousarray(fd.values, dtype=np.float64),
                np.ascontiguousarray(fd.convex), h, 1.0, 3 * wm.m)  # fmt: skip
    p, c, origin = wm.arrays()
    return n, p, c, origin


def cube_mesh(seed, n_face=30, n_in=250):
    """Random points in the unit cube and on its faces, Delaunay (flat cells dropped)."""
    rng = np.random.default_rng(seed)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    faces = []
    for ax in range(3):
        for v in (0.0, 1.0):
            q = rng.random((n_face, 3))
            q[:, ax] = v
            faces.append(q)
    pts = np.vstack([corners, *faces, rng.random((n_in, 3))])
    cells = Delaunay(pts).simplices
    vol = np.array([ref.vol(pts[t]) for t in cells])
    return pts, cells[np.abs(vol) > 1e-12]


def test_volume_sign_is_the_meshes():
    pts, cells = cube_mesh(0, 5, 20)
    m = odtmesh.Mesh(pts, cells)
    c = np.asarray(m.cells)
    v = np.array([simplex.tet_volume(m.points, *t) for t in c])
    assert np.allclose(v, m.volumes, rtol=1e-12, atol=0) and np.all(v > 0)


def test_tet_error_and_dihedral_kernels_against_formulas():
    rng = np.random.default_rng(1)
    x = rng.random((4, 3))
    h = rng.random((3, 3))
    h = h @ h.T + np.eye(3)
    got = flips3d.tet_error(x, h[None], np.zeros(0), 1, 0.0, 0, 1, 2, 3)
    assert abs(got - lemma1(x, h)) < 1e-12 * lemma1(x, h)
    f = rng.random(4)
    nodal = flips3d.tet_error(x, h[None], f, 0, 0.25, 0, 1, 2, 3)
    assert abs(nodal - abs(ref.vol(x)) * (f.sum() - 1.0) / 4) < 1e-15
    hi, lo = angles.cos_range(x, 0, 1, 2, 3)
    ang = dihedral_angles(x, np.array([[0, 1, 2, 3]]))[0]
    assert abs(np.degrees(np.arccos(hi)) - ang.min()) < 1e-9
    assert abs(np.degrees(np.arccos(lo)) - ang.max()) < 1e-9
    # a regular tetrahedron: every dihedral angle is arccos(1/3)
    reg = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.0]])
    assert np.allclose(angles.cos_range(reg, 0, 1, 2, 3), (1 / 3, 1 / 3), atol=1e-15)


def test_the_guards_root_free_clearance_is_a_sound_bound():
    """``angles.tet_clear_of``: every dihedral sine of a tetrahedron is at least
    6 |T| / L^3 (L its longest edge). A regular one (sine bound 1/sqrt(2), angle bound 45
    degrees, true angle 70.5) is cleared of a 40 degree floor but not of a 50 degree one;
    on random and flat tetrahedra, whatever it clears has no angle below the floor."""
    reg = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.0]])
    lims = np.cos(np.radians([40.0, 44.9, 45.1, 50.0]))
    assert [angles.tet_clear_of(reg, 0, 1, 2, 3, lim) for lim in lims] == [True, True, False,
                                                                            False]  # fmt: skip
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 0.0]])
    assert not angles.tet_clear_of(flat, 0, 1, 2, 3, 1.0)
    rng = np.random.default_rng(5)
    cleared = 0
    for n in range(4000):
        x = rng.random((4, 3))
        if n % 2:  # near-flat: the fourth point close to the others' plane
            x[3] = x[:3].mean(axis=0) + rng.normal(0, 10.0 ** rng.uniform(-6, -1), 3)
        lim = float(np.cos(np.radians(rng.uniform(1e-4, 40.0))))
        if angles.tet_clear_of(x, 0, 1, 2, 3, lim):
            cleared += 1
            assert angles.max_cos(x, 0, 1, 2, 3) <= lim
    assert 150 < cleared < 3850


TWO = np.array([[0, 1, 2, 3], [0, 2, 1, 4]])
THREE = np.array([[0, 1, 4, 3], [1, 2, 4, 3], [2, 0, 4, 3]])


@pytest.mark.parametrize(
    "h, start, want",
    [(0.4, TWO, THREE), (1.6, THREE, TWO)],
    ids=["2-3 flat bipyramid", "3-2 tall bipyramid"],
)
def test_bipyramid_flips(h, start, want):
    """h < 1: e lies inside the circumsphere of abcd, the two cells are not Delaunay and
    the three around de are (2-3); h > 1 the other way round (3-2). The flip is made
    exactly when Lemma 1 says the other tetrahedralisation has the lower error, and it
    fills the same region."""
    p = bipyramid(h)
    assert sum(lemma1(p[t]) for t in want) < sum(lemma1(p[t]) for t in start)
    n, _, c, origin = flipped(p, start)
    assert n == 1 and len(c) == len(want)
    assert {frozenset(t) for t in c} == {frozenset(t) for t in want}
    assert set(origin.tolist()) <= set(range(len(start)))
    out = odtmesh.Mesh(p, c)
    assert out.volumes.min() > 0  # valid, positively oriented
    total = sum(abs(ref.vol(p[t])) for t in start)
    assert abs(np.abs(out.volumes).sum() - total) < 1e-15
    # and the result is stable: no flip back
    assert flipped(p, c)[0] == 0


@pytest.mark.parametrize("height", [1.5, 0.7])
def test_4_4_flip_of_an_octahedron(height):
    """Four cells around the edge pq of an octahedron whose ring vertices d, e are
    coplanar with p and q: the 2-3 flip is blocked (de passes through pq), the 4-4 flip
    replaces pq by de exactly when that lowers the error (Lemma 1, computed here)."""
    p, q = [0, 0, height], [0, 0, -height]
    r, d, f, e = [1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]
    pts = np.array([p, q, r, d, f, e], dtype=float)
    P, Q, R, D, F, E = range(6)
    around_pq = np.array([[P, Q, R, D], [P, Q, D, F], [P, Q, F, E], [P, Q, E, R]])
    around_de = np.array([[D, E, P, R], [D, E, R, Q], [D, E, Q, F], [D, E, F, P]])
    old = sum(lemma1(pts[t]) for t in around_pq)
    new = sum(lemma1(pts[t]) for t in around_de)
    n, _, c, _ = flipped(pts, around_pq)
    if new < old:
        assert n == 1 and {frozenset(t) for t in c} == {frozenset(t) for t in around_de}
    else:
        assert n == 0 and {frozenset(t) for t in c} == {frozenset(t) for t in around_pq}
    out = odtmesh.Mesh(pts, c)
    assert out.volumes.min() > 0
    assert abs(out.volumes.sum() - sum(abs(ref.vol(pts[t])) for t in around_pq)) < 1e-14


def test_anisotropic_flip_follows_the_metric():
    """Stretching space by S maps the criterion for H = S^T S to the isotropic one: the
    same cells flip as for the isotropic test on S-mapped points."""
    p = bipyramid(1.6)
    three = np.array([[0, 1, 4, 3], [1, 2, 4, 3], [2, 0, 4, 3]])
    s = np.diag([1.0, 1.0, 0.3])  # squash z: the bipyramid becomes flat in the metric
    h = 2.0 * s.T @ s
    n, _, c, _ = flipped(p, three, odtmesh.metrics.Quadratic(h, "quad"))
    assert n == 0 and len(c) == 3
    n2, _, c2, _ = flipped(p @ s.T, three)
    assert n2 == 0


def test_flips_reach_the_delaunay_error():
    """Jitter the interior points of a Delaunay mesh (connectivity kept): the flips bring
    the error to that of the Delaunay tetrahedralisation of the moved points."""
    pts, cells = cube_mesh(2)
    m = odtmesh.Mesh(pts, cells)
    free = ~np.asarray(m.fixed)
    rng = np.random.default_rng(3)
    p = pts.copy()
    for i in np.flatnonzero(free):  # small moves that keep every cell positive
        for _ in range(10):
            trial = p.copy()
            trial[i] += rng.normal(0, 0.03, 3)
            if simplex.signed_volumes(trial, np.asarray(m.cells)).min() > 0:
                p = trial
                break
    before = ref.error(p, np.asarray(m.cells))
    n, q, c, origin = flipped(p, np.asarray(m.cells))
    after = ref.error(q, c)
    delaunay = ref.error(p, Delaunay(p).simplices)
    assert n > 0 and after < before
    assert after <= delaunay * (1 + 2e-3)
    out = odtmesh.Mesh(q, c)
    assert abs(np.abs(out.volumes).sum() - 1.0) < 1e-12
    assert np.array_equal(out.fixed, m.fixed)  # same boundary


def test_guard_and_sliver_stage_never_lower_the_minimum_dihedral_angle():
    pts, cells = cube_mesh(4)
    m = odtmesh.Mesh(pts, cells)
    r = odtmesh.smooth(m, "odt1", sweeps=6)
    lo0 = dihedral_angles(pts, np.asarray(m.cells)).min()
    stages = [x.stage for x in r.records]
    assert stages == ["input"] + ["sweep"] * 6 + ["slivers"]
    for x in r.records:
        assert x.min_angle >= lo0 - 1e-9
    errs = [x.error for x in r.records[:-1]]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(errs, errs[1:]))
    last_sweep, stage = r.records[-2], r.records[-1]
    assert stage.error <= last_sweep.error * 1.01 + 1e-15
    assert stage.small_angles <= last_sweep.small_angles
    assert stage.min_angle >= last_sweep.min_angle - 1e-12
    small = (dihedral_angles(r.mesh.points, np.asarray(r.mesh.cells)).min(axis=1) < 10).sum()
    assert stage.small_angles == small
    assert abs(stage.error - ref.error(np.asarray(r.mesh.points), np.asarray(r.mesh.cells))) < 1e-12


def test_sliver_tolerance_bounds_the_stage_error(tmp_path):
    """--sliver-tolerance: 0 admits only changes that do not raise the error; a larger
    budget removes more slivers and stays within it."""
    pts, cells = cube_mesh(5, 50, 500)
    rows = {}
    for tol in (0.0, 0.1):
        r = odtmesh.smooth(
            odtmesh.Mesh(pts, cells),
            "odt1",
            sweeps=3,
            options=odtmesh.SmoothOptions(sliver_tolerance=tol),
        )
        last, stage = r.records[-2], r.records[-1]
        assert stage.stage == "slivers"
        assert stage.error <= last.error * (1 + tol) * (1 + 1e-12)
        rows[tol] = (last, stage)
    assert rows[0.0][1].error <= rows[0.0][0].error * (1 + 1e-12)
    assert rows[0.1][1].small_angles < rows[0.0][1].small_angles
    src, out, log = tmp_path / "c.vtu", tmp_path / "o.vtu", tmp_path / "l.csv"
    meshio.write(src, meshio.Mesh(pts, [("tetra", cells)]))
    args = ["smooth", str(src), "-o", str(out), "-n", "3", "-q", "--log", str(log)]
    res = CliRunner().invoke(cli, [*args, "--sliver-tolerance", "10"])
    assert res.exit_code == 0, res.stderr
    with log.open() as fh:
        stage = list(csv.DictReader(fh))[-1]
    assert stage["stage"] == "slivers"
    assert int(stage["small_angles"]) == rows[0.1][1].small_angles
    with pytest.raises(odtmesh.OdtmeshError, match="tolerance"):
        odtmesh.smooth(
            odtmesh.Mesh(pts, cells),
            "odt1",
            sweeps=1,
            options=odtmesh.SmoothOptions(sliver_tolerance=-0.1),
        )


def test_ten_sweeps_of_odt1_against_a_delaunay_reference():
    """Ten odt1 sweeps with flips on a random cube: valid, boundary fixed, volume exact,
    the sweeps' error never rises, and the final error within 3% of the sequential reference that
    re-tetrahedralises after every sweep. The reference halves an infeasible step where
    odtmesh projects it (18), so odtmesh ends lower, by about 3-4% on such meshes: the
    test bounds it from above by 3% and from below by 10%."""
    pts, cells = cube_mesh(5, 30, 200)
    m = odtmesh.Mesh(pts, cells)
    r = odtmesh.smooth(m, "odt1", sweeps=10, options=odtmesh.SmoothOptions(slivers=False))
    out = odtmesh.Mesh(r.mesh.points, r.mesh.cells)
    fixed = np.asarray(m.fixed)
    assert np.array_equal(out.points[fixed], pts[fixed])
    assert abs(np.abs(out.volumes).sum() - 1.0) < 1e-12
    errs = [x.error for x in r.records]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(errs, errs[1:]))
    _, _, ref_errs = ref.run(pts, fixed, 10)
    assert 0.90 < errs[-1] / ref_errs[-1] < 1.03


def test_cell_data_and_materials_follow_the_flips(tmp_path):
    """A two-material cube in a .vtu with a tag and a per-cell id: cells are added and
    removed by the flips, yet every output cell carries the data of an input cell of
    its own material, each material keeps its volume, and a cell set follows."""
    pts, cells = cube_mesh(6, 20, 150)
    cen = pts[cells].mean(axis=1)
    tag = np.where(cen[:, 0] < 0.5, 1, 2)
    ids = np.arange(len(cells), dtype=float)
    src = tmp_path / "two.vtu"
    meshio.write(src, meshio.Mesh(pts, [("tetra", cells)], cell_data={"tag": [tag], "id": [ids]}))
    out = tmp_path / "out.vtu"
    res = CliRunner().invoke(cli, ["smooth", str(src), "-o", str(out), "-n", "5", "-q"])
    assert res.exit_code == 0, res.stderr
    b = meshio.read(out)
    c = b.cells_dict["tetra"]
    assert len(c) != len(cells)  # flips changed the number of cells
    otag = b.cell_data["tag"][0]
    oid = b.cell_data["id"][0].astype(int)
    assert np.array_equal(otag, tag[oid])
    vol = np.abs([ref.vol(b.points[t]) for t in c])
    vin = np.abs([ref.vol(pts[t]) for t in cells])
    for k in (1, 2):
        assert abs(vol[otag == k].sum() - vin[tag == k].sum()) < 1e-12


def test_gmsh_tetra_with_physical_volumes_and_surfaces(tmp_path):
    import gmsh

    path = tmp_path / "box.msh"
    gmsh.initialize(["-v", "0"])
    try:
        gmsh.model.add("box")
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.addBox(1, 0, 0, 1, 1, 1)
        gmsh.model.occ.fragment([(3, 1)], [(3, 2)])
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [1], 5)
        gmsh.model.addPhysicalGroup(3, [2], 6)
        gmsh.model.addPhysicalGroup(2, [s for _, s in gmsh.model.getEntities(2)], 9)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.model.mesh.generate(3)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    before = meshio.read(path)
    out = tmp_path / "o.msh"
    res = CliRunner().invoke(cli, ["smooth", str(path), "-o", str(out), "-n", "3", "-q"])
    assert res.exit_code == 0, res.stderr
    after = meshio.read(out)
    assert np.array_equal(after.cells_dict["triangle"], before.cells_dict["triangle"])
    vols = {}
    for m in (before, after):
        t = m.cells_dict["tetra"]
        phys = m.cell_data_dict["gmsh:physical"]["tetra"]
        v = np.abs([ref.vol(m.points[x]) for x in t])
        vols[id(m)] = [v[phys == k].sum() for k in (5, 6)]
    assert np.allclose(vols[id(before)], vols[id(after)], rtol=0, atol=1e-12)


def test_embedded_surface_triangles_stay_faces(tmp_path):
    """Triangles of a tetrahedral file that are inner faces (an embedded surface in one
    material) are never flipped away; their vertices stay put."""
    pts, cells = cube_mesh(8, 20, 200)
    m = odtmesh.Mesh(pts, cells)
    nb = np.asarray(m.neighbours)
    c = np.asarray(m.cells)
    t, k = np.nonzero(nb >= 0)
    pick = np.random.default_rng(0).choice(len(t), 40, replace=False)
    tris = np.array([np.delete(c[t[j]], k[j]) for j in pick])
    src = tmp_path / "emb.vtu"
    meshio.write(src, meshio.Mesh(pts, [("tetra", cells), ("triangle", tris)]))
    out = tmp_path / "out.vtu"
    res = CliRunner().invoke(cli, ["smooth", str(src), "-o", str(out), "-n", "4", "-q"])
    assert res.exit_code == 0, res.stderr
    b = meshio.read(out)
    tets = b.cells_dict["tetra"]
    faces = {frozenset(np.delete(x, j).tolist()) for x in tets for j in range(4)}
    assert all(frozenset(f) in faces for f in b.cells_dict["triangle"].tolist())
    assert np.array_equal(b.points[np.unique(tris)], pts[np.unique(tris)])


def kuhn_cube(n):
    """The unit cube's n^3 grid of small cubes, each cut into six tetrahedra (Kuhn)."""
    g = np.linspace(0, 1, n + 1)
    pts = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    cells = []
    perms = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]
    for i in range(n):
        for j in range(n):
            for k in range(n):
                for perm in perms:
                    v = np.array([i, j, k])
                    path = [idx[tuple(v)]]
                    for ax in perm:
                        v = v.copy()
                        v[ax] += 1
                        path.append(idx[tuple(v)])
                    cells.append(path)
    return pts, np.array(cells)


def test_structured_kuhn_mesh_with_coplanar_configurations():
    """A structured mesh (every cube in six tetrahedra: coplanar and cospherical vertex
    sets everywhere) with its interior jittered: odt1 with flips keeps it valid, the
    error never rises and no dihedral angle falls below the input's smallest."""
    pts, cells = kuhn_cube(4)
    inner = np.all((pts > 0) & (pts < 1), axis=1)
    pts = pts.copy()
    pts[inner] += np.random.default_rng(1).uniform(-0.05, 0.05, (inner.sum(), 3))
    m = odtmesh.Mesh(pts, cells)
    r = odtmesh.smooth(m, "odt1", sweeps=6)
    out = odtmesh.Mesh(r.mesh.points, r.mesh.cells)
    assert abs(np.abs(out.volumes).sum() - 1) < 1e-12
    errs = [x.error for x in r.records if x.stage != "slivers"]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(errs, errs[1:]))
    assert errs[-1] < errs[0]
    lo = dihedral_angles(pts, cells).min()
    assert dihedral_angles(np.asarray(out.points), np.asarray(out.cells)).min() >= lo - 1e-9


def mean_ratio_by_jacobian(x, m):
    """3 |det J|^(2/3) / ||J||_F^2, J the map from the regular tetrahedron of unit edges to
    x (after the map m^(1/2)): an independent form of the mean ratio."""
    w, v = np.linalg.eigh(m)
    root = v @ np.diag(np.sqrt(w)) @ v.T
    y = x @ root.T
    reg = np.array([[0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0],
                    [0.5, np.sqrt(3) / 6, np.sqrt(2 / 3)]])  # fmt: skip
    jac = (y[1:] - y[0]).T @ np.linalg.inv((reg[1:] - reg[0]).T)
    return 3 * abs(np.linalg.det(jac)) ** (2 / 3) / (jac**2).sum()


def test_the_mean_ratio_in_a_metric_against_the_jacobian_form():
    from odtmesh.kernels.shape import mean_ratios, tet_mean_ratio

    rng = np.random.default_rng(4)
    for _ in range(20):
        x = rng.random((4, 3))
        a = rng.random((3, 3))
        m = a @ a.T + 0.1 * np.eye(3)
        per_vertex = np.stack([m * s for s in (0.5, 1.0, 1.5, 1.0)])  # mean m
        got = tet_mean_ratio(x, per_vertex, np.arange(4))
        assert got == pytest.approx(mean_ratio_by_jacobian(x, m), rel=1e-10)
        assert tet_mean_ratio(x, 7.0 * m[None], np.arange(4)) == pytest.approx(got, rel=1e-12)
    # regular in the metric: x = m^(-1/2) applied to a regular tetrahedron
    reg = np.array([[0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0],
                    [0.5, np.sqrt(3) / 6, np.sqrt(2 / 3)]])  # fmt: skip
    m = np.diag([1.0, 100.0, 1e4])
    x = reg / np.sqrt(np.diag(m))
    assert tet_mean_ratio(x, m[None], np.arange(4)) == pytest.approx(1.0, rel=1e-12)
    assert tet_mean_ratio(reg, m[None], np.arange(4)) < 0.1  # regular, but not in m
    flat = reg.copy()
    flat[3, 2] = 0.0
    assert tet_mean_ratio(flat, np.eye(3)[None], np.arange(4)) == 0.0
    cells = np.array([[0, 1, 2, 3], [0, 1, 3, 2]])
    assert np.allclose(mean_ratios(x, m[None], cells), 1.0)


def test_shape_flips_raise_the_worst_mean_ratio_in_a_metric():
    # a stretched metric: the Delaunay cube is poor in it; flips by the mean ratio in m
    # raise its worst cell and keep a valid tiling of the same volume
    from odtmesh.kernels.shape import mean_ratios

    pts, cells = cube_mesh(3, 10, 80)
    wm = WorkingMesh(odtmesh.Mesh(pts, cells))
    m = np.diag([1.0, 1.0, 25.0])[None]
    before = mean_ratios(wm.points, m, wm.cells)
    vol = simplex.signed_volumes(wm.points, wm.cells).sum()
    fd = iso(3).flip_data(wm.points, wm.cells, wm.vertex_origin)
    f = [np.ascontiguousarray(a) for a in (fd.hessians, fd.values, fd.convex)]
    worst = np.argsort(before)[:50]
    n = wm.flip_shapes(*f, m, worst, np.inf, 10 * wm.m)
    assert n > 0
    wm.check()
    after = mean_ratios(wm.points, m, wm.cells)
    assert after.min() > before.min()
    assert np.sort(after)[:50].mean() > np.sort(before)[:50].mean()
    assert simplex.signed_volumes(wm.points, wm.cells).sum() == pytest.approx(vol, rel=1e-12)
    assert (simplex.signed_volumes(wm.points, wm.cells) > 0).all()
    # without the metric the criterion is the dihedral angle: other flips
    wm2 = WorkingMesh(odtmesh.Mesh(pts, cells))
    n2 = wm2.flip_shapes(*f, None, worst, np.inf, 10 * wm2.m)
    assert n2 != n or not np.array_equal(wm2.cells, wm.cells)


def test_error_flips_guarded_by_the_mean_ratio_keep_the_worst_cell():
    # the error criterion's flips, guarded by the mean ratio in m with floor q: no flip
    # makes a cell worse than min(q, the worst it replaces), so the mesh's worst mean
    # ratio never falls below min(q, before)
    from odtmesh.kernels.shape import mean_ratios

    pts, cells = cube_mesh(5, 10, 120)
    m = np.diag([1.0, 9.0, 1.0])[None]
    for floor in (0.2, 0.9):
        wm = WorkingMesh(odtmesh.Mesh(pts, cells))
        before = mean_ratios(wm.points, m, wm.cells).min()
        fd = iso(3).flip_data(wm.points, wm.cells, wm.vertex_origin)
        h = np.ascontiguousarray(fd.hessians, dtype=np.float64)
        wm.flip(h, np.ascontiguousarray(fd.values, dtype=np.float64),
                np.ascontiguousarray(fd.convex), h, 1.0 - floor, 3 * wm.m, m)  # fmt: skip
        wm.check()
        assert mean_ratios(wm.points, m, wm.cells).min() >= min(floor, before) - 1e-12


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_boundary_vertices_slide_in_their_planes_in_the_sliver_stage(seed):
    # random points on the cube's faces make flat boundary triangles: only moving their
    # vertices within the faces opens them
    from odtmesh.adaptation.passes import _smoothing
    from odtmesh.smoothing.extensions import SliverStage
    from odtmesh.smoothing.surface import array_constraints

    pts, cells = cube_mesh(seed)
    lows = []
    for slide in (False, True):
        wm = WorkingMesh(odtmesh.Mesh(pts, cells))
        run = _smoothing(wm, iso(3), False, [], None)
        planes = None
        if slide:
            planes = array_constraints(wm.points, wm.cells, wm.nbr, wm.cons, wm.fixed(),
                                       wm.pinned)  # fmt: skip
        SliverStage().finish(run, 1.0, 15.0, None, planes)
        before = pts[wm.vertex_origin]
        on_face = (before == 0.0) | (before == 1.0)
        assert (wm.points[on_face] == before[on_face]).all()  # exactly on their faces
        vol = np.array([ref.vol(wm.points[t]) for t in wm.cells])
        assert vol.min() > 0 and vol.sum() == pytest.approx(1.0, abs=1e-12)
        moved = (wm.points != before).any(axis=1)
        assert slide or not (on_face.any(axis=1) & moved).any()
        lows.append(dihedral_angles(wm.points, wm.cells).min())
    assert lows[1] > 3 * lows[0]


def jittered(pts, cells, seed, scale):
    """pts with each interior vertex moved at random where every cell stays positive
    (the connectivity kept: most faces are no longer Delaunay)."""
    m = odtmesh.Mesh(pts, cells)
    rng = np.random.default_rng(seed)
    p = pts.copy()
    for i in np.flatnonzero(~np.asarray(m.fixed)):
        for _ in range(10):
            trial = p.copy()
            trial[i] += rng.normal(0, scale, 3)
            if simplex.signed_volumes(trial, np.asarray(m.cells)).min() > 0:
                p = trial
                break
    return p


def octahedron(height):
    """The four cells around the edge pq of an octahedron, p, q, d, e coplanar (4-4)."""
    pts = np.array([[0, 0, height], [0, 0, -height], [1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0],
                    [0, -1.0, 0]])  # fmt: skip
    return pts, np.array([[0, 1, 2, 3], [0, 1, 3, 4], [0, 1, 4, 5], [0, 1, 5, 2]])


def meshes_for_the_candidate_test():
    pts, cells = cube_mesh(5)
    yield "random", jittered(pts, cells, 6, 0.03), cells
    kp, kc = kuhn_cube(3)  # cospherical and coplanar vertex sets everywhere
    yield "kuhn", kp, kc
    yield "kuhn jittered", jittered(kp, kc, 7, 0.02), kc
    for height in (1.5, 0.7):
        op, oc = octahedron(height)
        yield f"octahedron {height}", op, oc
    for height in (0.4, 1.6):
        yield f"bipyramid {height}", bipyramid(height), TWO if height < 1 else THREE


@pytest.mark.parametrize(
    "h",
    [
        2.0 * np.eye(3),
        [[20.0, 3.0, 1.0], [3.0, 2.0, 0.5], [1.0, 0.5, 4.0]],
        np.diag([1e4, 1.0, 1.0]),
    ],  # fmt: skip
    ids=["iso", "quad", "stretched"],
)
@pytest.mark.parametrize("floor", [0.0, 15.0], ids=["no guard", "guard"])
def test_candidate_flags_are_the_error_tests(h, floor):
    """The candidate pass (which settles most faces by the lifted determinant of
    ``_clearly_kept`` first, in one positive definite Hessian) flags exactly the faces
    whose flip ``evaluate`` finds lowers the error, on a jittered random mesh, on a
    structured one with cospherical and coplanar vertex sets (4-4 configurations), and
    on the smallest 2-3, 3-2 and 4-4 cases; most faces of a Delaunay mesh are settled
    by the determinant."""
    hh = np.ascontiguousarray(np.array(h, dtype=float)[None])
    floor_cos = np.cos(np.radians(floor)) if floor else 1.0
    flagged = 0
    for name, pts, cells in meshes_for_the_candidate_test():
        m = odtmesh.Mesh(pts, cells)
        c = np.array(m.cells, dtype=np.int64)
        nbr = np.array(m.neighbours, dtype=np.int64)
        cons = np.array(m.constrained_facets)
        p = np.array(m.points)
        args = (p, c, nbr, cons, hh, np.zeros(0), np.zeros(0, dtype=bool), np.zeros((0, 3, 3)),
                flips3d.ERROR, floor_cos)  # fmt: skip
        flag = flips3d._candidates(*args, np.zeros(0, dtype=np.int64))
        want = np.zeros_like(flag)
        for t in range(len(c)):
            for k in range(4):
                if nbr[t, k] > t and not cons[t, k]:
                    want[t, k] = flips3d.evaluate(*args, t, k)[0] > 0
                    if flips3d._clearly_kept(p, c, nbr, hh, t, k):
                        assert not want[t, k], name
        np.testing.assert_array_equal(flag, want, err_msg=name)
        flagged += want.sum()
        if name == "random" and floor == 0.0:
            assert want.sum() > 20
            d = Delaunay(p).simplices  # its own Delaunay mesh: almost every face settled
            dm = odtmesh.Mesh(p, d[np.abs(simplex.signed_volumes(p, d)) > 1e-12])
            dn = np.array(dm.neighbours, dtype=np.int64)
            dc = np.array(dm.cells, dtype=np.int64)
            inner = [(t, k) for t in range(len(dc)) for k in range(4) if dn[t, k] > t]
            quick = sum(flips3d._clearly_kept(p, dc, dn, hh, t, k) for t, k in inner)
            if np.allclose(hh[0], 2.0 * np.eye(3)):
                assert quick > 0.95 * len(inner)
    assert flagged > 20
