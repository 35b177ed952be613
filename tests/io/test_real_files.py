"""What real files need beyond the battery: gmsh sections kept byte for byte, partitions,
formats of several files, compound suffixes, the formats extra, materials, MMG metric
files, and the angle guard measured in the metric of f."""

from __future__ import annotations

import json
import math
import shutil

import meshio
import numpy as np
import pytest
import reference
from battery import gmsh_partitioned, gmsh_square, gmsh_two_materials, scipy_meshes
from click.testing import CliRunner
from conftest import write_sol

import odtmesh
from odtmesh.cli.group import cli
from odtmesh.io import msh
from odtmesh.kernels.angles import tri_max_cos
from odtmesh.kernels.geometry import triangle_angles


def smooth(*args):
    return CliRunner().invoke(cli, ["smooth", *map(str, args)])


def sections(path):
    return dict(msh._sections(path.read_bytes())[1:])


@pytest.mark.parametrize("which", ["gmsh41_materials", "gmsh22b_materials"])
def test_gmsh_sections_kept_and_zero_sweeps_is_identity(tmp_path, which):
    src = next(c for c in gmsh_two_materials(tmp_path) if c.name == which).path
    out = tmp_path / "out.msh"
    r = smooth(src, "-o", out, "-n", "0", "-q")
    assert r.exit_code == 0, r.stderr
    ga, gb = msh.read(src), msh.read(out)  # the same nodes and elements, as numbers
    assert np.array_equal(ga.points, gb.points) and np.array_equal(ga.node_tags, gb.node_tags)
    for x, y in zip(ga.blocks, gb.blocks, strict=True):
        assert (x.dim, x.entity, x.gtype) == (y.dim, y.entity, y.gtype)
        assert np.array_equal(x.tags, y.tags) and np.array_equal(x.nodes, y.nodes)
    r = smooth(src, "-o", out, "-q")
    assert r.exit_code == 0, r.stderr
    a, b = sections(src), sections(out)
    assert list(a) == list(b)
    for name in a:
        if name not in ("Nodes", "Elements"):
            assert a[name] == b[name], name
    ga, gb = msh.read(src), msh.read(out)
    assert ga.version == gb.version and ga.binary == gb.binary
    assert np.array_equal(ga.node_tags, gb.node_tags)
    assert [(x.dim, x.entity, x.gtype, len(x.tags)) for x in ga.blocks] == [
        (x.dim, x.entity, x.gtype, len(x.tags)) for x in gb.blocks
    ]
    assert np.any(ga.points != gb.points)


def test_partitioned_gmsh_keeps_partitions_and_their_interfaces(tmp_path):
    for case in gmsh_partitioned(tmp_path):
        out = tmp_path / f"out_{case.name}.msh"
        r = smooth(case.path, "-o", out, "-q")
        assert r.exit_code == 0, r.stderr
        a, b = msh.read(case.path), msh.read(out)
        assert a.partitioned == b.partitioned
        assert [len(x.tags) for x in a.blocks] == [len(x.tags) for x in b.blocks]
        if a.version == "2.2":  # partition ids per element
            assert all(np.array_equal(x.extra, y.extra) for x, y in zip(a.blocks, b.blocks))
        # the vertices between two partitions did not move; others did
        tri = [x for x in a.blocks if x.gtype == 2]
        part = np.concatenate([np.full(len(x.tags), i) for i, x in enumerate(tri)])
        if a.version == "2.2":
            part = np.concatenate([x.extra[:, 3] for x in tri])
        nodes = np.concatenate([x.nodes for x in tri])
        owner = np.full(len(a.points), -1)
        shared = np.zeros(len(a.points), bool)
        for p, row in zip(part, nodes):
            shared[row[(owner[row] >= 0) & (owner[row] != p)]] = True
            owner[row] = p
        moved = np.any(a.points != b.points, axis=1)
        assert shared.any() and not moved[shared].any() and moved.any()


def test_gmsh_output_from_another_format_opens_in_gmsh(tmp_path):
    import gmsh

    src = next(c for c in scipy_meshes(tmp_path) if c.name == "scipy_jagged").path
    out = tmp_path / "out.msh"
    r = smooth(src, "-o", out)
    assert r.exit_code == 0, r.stderr
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(out))
        n = len(gmsh.model.mesh.getElementsByType(2)[0])
    finally:
        gmsh.finalize()
    assert n == len(meshio.read(src).cells_dict["triangle"])


def _entries(folder):
    return {f.name for f in folder.iterdir()}


def _smoothed_as(ref, back, dim):
    """``back`` (a mesh read back by meshio) holds ``ref``'s points and simplices: the
    same rows, each simplex the same vertices (triangles in the same order; a
    tetrahedron in the orientation its source cell was stored in, so compared as a set)."""
    kind = {2: "triangle", 3: "tetra"}[dim]
    assert [c.type for c in back.cells] == [kind]
    assert np.array_equal(back.points[:, :dim], np.asarray(ref.mesh.points))
    assert np.all(back.points[:, dim:] == 0)
    got, want = back.cells[0].data, np.asarray(ref.mesh.cells)
    if dim == 3:
        got, want = np.sort(got, axis=1), np.sort(want, axis=1)
    assert np.array_equal(got, want)


def test_compound_suffix_default_name_and_multi_file_formats(tmp_path):
    """Each format's output holds what odtmesh.smooth makes of the same file (points,
    triangles; the hull did not move) and the input's data it can hold; a compound
    suffix gives <stem>.smoothed.<suffixes>; XDMF writes its .xdmf and the .h5 it names;
    each run writes its output files and nothing else."""
    from scipy.spatial import Delaunay

    pts = np.random.default_rng(0).random((40, 2))
    tri = Delaunay(pts).simplices
    hull = np.unique(Delaunay(pts).convex_hull)
    m = meshio.Mesh(np.c_[pts, 0 * pts[:, 0]], [("triangle", tri)],
                    point_data={"u": pts[:, 0]})  # fmt: skip

    def run(src, *args, written):
        ref = odtmesh.smooth(odtmesh.read(src))
        assert np.array_equal(np.asarray(ref.mesh.points)[hull], pts[hull])
        assert np.any(np.asarray(ref.mesh.points) != pts, axis=1).sum() > 10
        before = _entries(tmp_path)
        r = smooth(src, *args, "-q")
        assert r.exit_code == 0, r.stderr
        assert _entries(tmp_path) - before == set(written)
        assert before <= _entries(tmp_path)
        return ref

    for name, data in (("a.vol.gz", "netgen:index"), ("a.dato.gz", None)):
        meshio.write(tmp_path / name, m)
        stem, rest = name.split(".", 1)
        out = tmp_path / f"{stem}.smoothed.{rest}"
        ref = run(tmp_path / name, written=[out.name])
        a, b = meshio.read(tmp_path / name), meshio.read(out)
        _smoothed_as(ref, b, 2)
        assert sorted(b.cell_data) == sorted(a.cell_data) == ([data] if data else [])
        for name_ in b.cell_data:
            assert np.array_equal(b.cell_data[name_][0], a.cell_data[name_][0])
    # XDMF and its HDF5 file: the .xdmf names the .h5 beside it, not a temporary one
    meshio.write(tmp_path / "a.xdmf", m)
    ref = run(tmp_path / "a.xdmf", "-o", tmp_path / "b.xdmf", written=["b.xdmf", "b.h5"])
    text = (tmp_path / "b.xdmf").read_text()
    assert "b.h5" in text and ".tmp" not in text
    shutil.move(tmp_path / "b.xdmf", tmp_path / "moved.xdmf")  # the .h5 is found by name
    b = meshio.read(tmp_path / "moved.xdmf")
    _smoothed_as(ref, b, 2)
    assert np.array_equal(b.point_data["u"], pts[:, 0])
    # Medit binary: the points, triangles and Medit references
    meshio.write(tmp_path / "a.meshb", m)
    ref = run(tmp_path / "a.meshb", "-o", tmp_path / "b.meshb", written=["b.meshb"])
    a, b = meshio.read(tmp_path / "a.meshb"), meshio.read(tmp_path / "b.meshb")
    _smoothed_as(ref, b, 2)
    assert np.array_equal(b.point_data["medit:ref"], a.point_data["medit:ref"])
    assert np.array_equal(b.cell_data["medit:ref"][0], a.cell_data["medit:ref"][0])
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_tetgen_pair_written_together(tmp_path):
    """A TetGen input (a.node with a.ele) gives the pair a.smoothed.node and
    a.smoothed.ele, and nothing else: together they hold odtmesh.smooth's tetrahedra
    (the cube's corners where they were, the unit volume filled)."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(1)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    pts = np.r_[corners, rng.uniform(0.1, 0.9, (30, 3))]
    cells = Delaunay(pts).simplices
    meshio.write(tmp_path / "a.node", meshio.Mesh(pts, [("tetra", cells)]))
    assert _entries(tmp_path) == {"a.node", "a.ele"}
    ref = odtmesh.smooth(odtmesh.read(tmp_path / "a.node"))
    r = smooth(tmp_path / "a.node", "-q")
    assert r.exit_code == 0, r.stderr
    assert _entries(tmp_path) == {"a.node", "a.ele", "a.smoothed.node", "a.smoothed.ele"}
    b = meshio.read(tmp_path / "a.smoothed.node")  # reads a.smoothed.ele beside it
    _smoothed_as(ref, b, 3)
    assert np.array_equal(b.points[:8], corners)
    assert np.any(b.points[8:] != pts[8:], axis=1).sum() > 20
    x = b.points[b.cells[0].data]
    vol = np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])
    assert np.abs(vol).min() > 0 and np.abs(vol).sum() / 6 == pytest.approx(1.0, rel=1e-12)


def test_missing_hdf5_names_the_extra(tmp_path, monkeypatch):
    def no_h5py(*a, **k):
        raise ModuleNotFoundError("No module named 'h5py'", name="h5py")

    p = tmp_path / "a.xdmf"
    p.write_text("<Xdmf/>")
    monkeypatch.setattr(meshio, "read", no_h5py)
    r = smooth(p)
    assert r.exit_code == 1
    assert r.stderr.strip().startswith("odtmesh: error:")
    assert "pip install 'odtmesh[formats]'" in r.stderr


def _mesh_with(tmp_path, cell_data):
    g = np.linspace(0, 1, 9)
    pts = np.array([[x, y] for x in g for y in g])
    pts[(pts > 0) & (pts < 1)] += np.random.default_rng(2).normal(
        0, 0.02, pts[(pts > 0) & (pts < 1)].shape
    )
    from scipy.spatial import Delaunay

    tri = Delaunay(pts).simplices
    cd = {k: [v(pts[tri].mean(axis=1), len(tri))] for k, v in cell_data.items()}
    p = tmp_path / "m.vtu"
    meshio.write(p, meshio.Mesh(np.c_[pts, 0 * pts[:, 0]], [("triangle", tri)], cell_data=cd))
    return p


def test_cell_ids_are_not_materials_and_material_names_one(tmp_path):
    p = _mesh_with(tmp_path, {
        "vtkOriginalCellIds": lambda c, n: np.arange(n),
        "cell_ids": lambda c, n: np.arange(n) + 7,
        "zone_flag": lambda c, n: (c[:, 0] > 0.5).astype(np.int32),
    })  # fmt: skip
    mesh = odtmesh.read(p)
    assert mesh.source.materials == ("zone_flag",)
    assert len(np.unique(mesh.labels)) == 2
    assert np.array_equal(odtmesh.read(p, material="cell_ids").labels,
                          np.arange(len(mesh.cells)))  # fmt: skip
    r = smooth(p, "-o", tmp_path / "o.vtu", "--material", "nope")
    assert r.exit_code == 1 and "no cell data 'nope'" in r.stderr
    # an id array that is the only integer data: every interior vertex still moves
    q = _mesh_with(tmp_path, {"GlobalCellIds": lambda c, n: np.arange(n)})
    res = odtmesh.smooth(odtmesh.read(q), sweeps=1)
    assert res.records[1].moved == int((~np.asarray(res.input.fixed)).sum()) > 0


def test_mmg_sol_sizes_and_tensors(tmp_path):
    from odtmesh.io.sol import read_sol

    h = np.array([0.5, 0.25])
    write_sol(tmp_path / "s.sol", 2, 2, 1, h)
    assert np.allclose(read_sol(tmp_path / "s.sol", 2, 2), [np.eye(2) * 4, np.eye(2) * 16])
    # MMG's 3D order: m11 m12 m13 m22 m23 m33
    write_sol(tmp_path / "t.sol", 1, 3, 3, [[1, 2, 3, 4, 5, 6]])
    assert np.array_equal(read_sol(tmp_path / "t.sol", 1, 3)[0], [[1, 2, 3], [2, 4, 5], [3, 5, 6]])
    with pytest.raises(odtmesh.MeshError, match="holds 2 values for a mesh of 3"):
        read_sol(tmp_path / "s.sol", 3, 2)
    # through the CLI: a constant tensor is exactly quad:, sizes h give h^-2 I
    p = _mesh_with(tmp_path, {})
    n = len(meshio.read(p).points)
    write_sol(tmp_path / "m.sol", n, 2, 3, np.tile([20.0, 0.0, 2.0], (n, 1)))
    a, b = tmp_path / "a.vtu", tmp_path / "b.vtu"
    assert smooth(p, "-o", a, "--metric", "field:" + str(tmp_path / "m.sol"), "-q").exit_code == 0
    assert smooth(p, "-o", b, "--metric", "quad:20,0,2", "-q").exit_code == 0
    assert np.array_equal(meshio.read(a).points, meshio.read(b).points)
    r = CliRunner().invoke(cli, ["quality", str(p), "--metric", "field:" + str(tmp_path / "m.sol"),
                                 "--json"])  # fmt: skip
    assert r.exit_code == 0, r.stderr
    q = CliRunner().invoke(cli, ["quality", str(p), "--metric", "quad:20,0,2", "--json"])
    got, want = json.loads(r.stdout)["error"], json.loads(q.stdout)["error"]
    assert got["1"] == pytest.approx(want["1"], rel=1e-12)


def test_quality_with_a_field_metric_uses_p1_by_default(tmp_path):
    p = _mesh_with(tmp_path, {})
    m = meshio.read(p)
    m.point_data["f"] = m.points[:, 0] ** 2 + 3 * m.points[:, 1] ** 2
    meshio.write(p, m)
    r = CliRunner().invoke(cli, ["quality", str(p), "--metric", "field:f", "--json"])
    assert r.exit_code == 0, r.stderr
    report = json.loads(r.stdout)
    assert set(report["error"]) == {"1"}  # p = 1 only: the recovered f is piecewise linear
    # f is quadratic: its recovered Hessian diag(2, 6) is exact, and so is Lemma 1's error
    want = reference.error(m.points[:, :2], m.cells_dict["triangle"], np.diag([2.0, 6.0]))
    assert report["error"]["1"] == pytest.approx(want, rel=1e-9)


def test_tri_max_cos_is_the_angle_in_the_metric():
    """Reference: map by H^(1/2) (Cholesky), then Euclidean angles."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        pts = rng.random((3, 2))
        a = rng.normal(size=(2, 2))
        h = a @ a.T + 0.1 * np.eye(2)
        lt = np.linalg.cholesky(h).T
        ang = triangle_angles(pts @ lt.T, np.array([[0, 1, 2]]))[0]
        got = tri_max_cos(pts, h[None], 0, 1, 2)
        assert math.isclose(got, math.cos(math.radians(ang.min())), abs_tol=1e-12)
        # per-vertex Hessians: the triangle's mean
        hv = np.stack([h, 2 * h, 3 * h])
        assert math.isclose(tri_max_cos(pts, hv, 0, 1, 2), got, abs_tol=1e-12)


def test_guard_keeps_the_smallest_angle_in_the_metric(tmp_path):
    """Anisotropic f = 10x^2 + y^2 on a Triangle quality mesh: the guard holds the
    smallest angle measured in the metric diag(20, 2), not the Euclidean one, so the
    cells may become thin (anisotropic), and a quality mesh stays above its input."""
    import triangle

    sq = {"vertices": np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),
          "segments": np.array([[0, 1], [1, 2], [2, 3], [3, 0]])}  # fmt: skip
    t = triangle.triangulate(sq, "pqa0.004")
    mesh = odtmesh.Mesh(t["vertices"], t["triangles"])
    h = np.diag([20.0, 2.0])
    lt = np.linalg.cholesky(h).T

    def metric_min(m):
        return triangle_angles(np.asarray(m.points) @ lt.T, np.asarray(m.cells)).min()

    for fb in (False, True):
        res = odtmesh.smooth(mesh, metric="quad:20,0,2", free_boundary=fb)
        assert metric_min(res.mesh) >= metric_min(mesh) - 1e-9
        assert res.records[-1].error < res.records[0].error
    loose = odtmesh.smooth(mesh, metric="quad:20,0,2", guard=False)
    assert metric_min(loose.mesh) < metric_min(mesh)  # the case is real
    # iso: the Triangle mesh keeps its 20-something degrees (the default run gave 0.14)
    for fb in (False, True):
        res = odtmesh.smooth(mesh, free_boundary=fb)
        assert res.records[-1].min_angle >= res.records[0].min_angle - 1e-9
    assert odtmesh.smooth(mesh, guard=False).records[-1].min_angle < res.records[0].min_angle


def test_clockwise_input_stays_clockwise(tmp_path):
    src = next(c for c in gmsh_square(tmp_path) if c.name == "gmsh41_nophys").path
    m = meshio.read(src)
    tri = m.cells_dict["triangle"]
    m2 = meshio.Mesh(m.points, [("triangle", tri[:, ::-1])])
    p = tmp_path / "cw.vtu"
    meshio.write(p, m2)
    r = smooth(p, "-o", tmp_path / "o.vtu", "-q")
    assert r.exit_code == 0, r.stderr
    from reference import signed_volumes

    b = meshio.read(tmp_path / "o.vtu")
    assert np.all(signed_volumes(b.points[:, :2], b.cells_dict["triangle"]) < 0)


def test_guard_holds_through_the_line_search():
    """odt2 with --line-search picks a point on the segment to the guarded proposal:
    the guard is checked again there."""
    import triangle

    sq = {"vertices": np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),
          "segments": np.array([[0, 1], [1, 2], [2, 3], [3, 0]])}  # fmt: skip
    t = triangle.triangulate(sq, "pqa0.004")
    mesh = odtmesh.Mesh(t["vertices"], t["triangles"])
    lt = np.linalg.cholesky(np.diag([20.0, 2.0])).T

    def metric_min(m):
        return triangle_angles(np.asarray(m.points) @ lt.T, np.asarray(m.cells)).min()

    spec = "expr:10*x**2+y**2+1e-12*x**3"  # not quadratic, so the line search runs
    res = odtmesh.smooth(
        mesh, "odt2", spec, sweeps=4, options=odtmesh.SmoothOptions(line_search=True)
    )
    assert metric_min(res.mesh) >= metric_min(mesh) - 1e-6
    loose = odtmesh.smooth(
        mesh, "odt2", spec, sweeps=4, guard=False, options=odtmesh.SmoothOptions(line_search=True)
    )
    assert metric_min(loose.mesh) < metric_min(mesh)  # the case is real


def test_medit_corners_and_required_vertices_kept(tmp_path):
    """MMG's Corners and RequiredVertices (which meshio skips) stay fixed and are written
    back into a Medit output."""
    p = _mesh_with(tmp_path, {})
    m = meshio.read(p)
    src = tmp_path / "m.mesh"
    meshio.write(src, meshio.Mesh(m.points[:, :2], m.cells))
    inner = np.flatnonzero(np.all((m.points[:, :2] > 0.2) & (m.points[:, :2] < 0.8), axis=1))
    req_v = inner[:3] + 1
    text = src.read_text()
    extra = "\nCorners\n2\n1\n2\n\nRequiredVertices\n3\n" + "".join(f"{i}\n" for i in req_v)
    end = text.rstrip().rfind("End")
    src.write_text(text[:end] + extra + "\n" + text[end:])
    out = tmp_path / "o.mesh"
    r = smooth(src, "-o", out, "-q")
    assert r.exit_code == 0, r.stderr
    a, b = meshio.read(src), meshio.read(out)
    assert np.array_equal(a.points[req_v - 1], b.points[req_v - 1])
    assert np.any(a.points != b.points)

    from odtmesh.io.extract import medit_sections

    assert {k: v.tolist() for k, v in medit_sections(out).items()} == {
        "Corners": [1, 2], "RequiredVertices": req_v.tolist()}  # fmt: skip


def _gmsh_with_views(path, binary: bool, version: float):
    """A gmsh square with a node field u = x + 2y and an element field material (7 on
    the left half, 9 on the right), written by gmsh itself: the mesh (also copied to
    <stem>_plain.msh), then its views appended ($NodeData, $ElementData)."""
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("views")
        gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.15)
        gmsh.model.mesh.generate(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", version)
        gmsh.option.setNumber("Mesh.Binary", int(binary))
        gmsh.option.setNumber("PostProcessing.SaveMesh", 0)
        gmsh.write(str(path))
        shutil.copy(path, path.with_name(path.stem + "_plain.msh"))  # the mesh alone
        tags, x, _ = gmsh.model.mesh.getNodes()
        x = x.reshape(-1, 3)
        u = gmsh.view.add("u")
        gmsh.view.addModelData(u, 0, "views", "NodeData", tags, (x[:, 0] + 2 * x[:, 1])[:, None])
        etypes, etags, enodes = gmsh.model.mesh.getElements(2)
        et = etags[0]
        order = np.argsort(tags)
        cen = x[order[np.searchsorted(tags[order], enodes[0])].reshape(-1, 3)].mean(axis=1)
        mat = gmsh.view.add("material")
        gmsh.view.addModelData(mat, 0, "views", "ElementData", et,
                               np.where(cen[:, 0] < 0.5, 7.0, 9.0)[:, None])  # fmt: skip
        gmsh.view.write(u, str(path), append=True)
        gmsh.view.write(mat, str(path), append=True)
    finally:
        gmsh.finalize()


@pytest.mark.parametrize(("binary", "version"), [(False, 4.1), (True, 4.1), (False, 2.2),
                                                  (True, 2.2)])  # fmt: skip
def test_gmsh_node_and_element_data_reach_every_output(tmp_path, binary, version):
    """gmsh's $NodeData and $ElementData: as point and cell data in a .vtu (their
    values at their nodes and elements); through adapt, a .msh whose fields gmsh reads
    at the new nodes (u exact: it is linear) and elements (each its parent's value)."""
    import gmsh

    src = tmp_path / "views.msh"
    _gmsh_with_views(src, binary, version)
    vtu = tmp_path / "out.vtu"
    r = CliRunner().invoke(cli, ["smooth", str(src), "-n", "0", "-o", str(vtu), "-q"])
    assert r.exit_code == 0, r.stderr
    m = meshio.read(vtu)
    assert np.allclose(m.point_data["u"], m.points[:, 0] + 2 * m.points[:, 1], atol=1e-12)
    tri = [i for i, b in enumerate(m.cells) if b.type == "triangle"]
    for i in tri:
        cen = m.points[m.cells[i].data].mean(axis=1)
        assert np.array_equal(m.cell_data["material"][i], np.where(cen[:, 0] < 0.5, 7.0, 9.0))
    out = tmp_path / "adapted.msh"
    r = CliRunner().invoke(cli, ["adapt", str(src), "--metric", "iso", "-N", "300", "-o",
                                 str(out), "-q"])  # fmt: skip
    assert r.exit_code == 0, r.stderr
    assert "left out" not in r.stderr
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(out))
        views = {gmsh.view.getName(v) if hasattr(gmsh.view, "getName") else
                 gmsh.option.getString(f"View[{gmsh.view.getIndex(v)}].Name"): v
                 for v in gmsh.view.getTags()}  # fmt: skip
        assert set(views) == {"u", "material"}
        kind, tags, data, _, _ = gmsh.view.getModelData(views["u"], 0)
        assert kind == "NodeData"
        ntags, x, _ = gmsh.model.mesh.getNodes()
        assert len(tags) == len(ntags) > 250
        order = np.argsort(ntags)
        x = x.reshape(-1, 3)[order[np.searchsorted(ntags[order], tags)]]
        assert np.allclose(np.concatenate(data), x[:, 0] + 2 * x[:, 1], atol=1e-12)
        kind, etags, edata, _, _ = gmsh.view.getModelData(views["material"], 0)
        assert kind == "ElementData"
        assert set(np.unique(np.concatenate(edata))) == {7.0, 9.0}
        types, all_tags, _ = gmsh.model.mesh.getElements(2)
        assert sorted(etags) == sorted(all_tags[0])  # every triangle, none else
    finally:
        gmsh.finalize()


def test_gmsh_element_data_is_no_material(tmp_path):
    """An $ElementData field (here named "material", with integer values) is a field,
    not a material labelling: the file smooths exactly as the mesh without it; named by
    --material it is one (its interface x = 0.5 then stays)."""
    src = tmp_path / "views.msh"
    _gmsh_with_views(src, False, 4.1)
    plain = tmp_path / "views_plain.msh"
    outs = {}
    for name, path, extra in (("with", src, []), ("plain", plain, []),
                              ("material", src, ["--material", "material"])):  # fmt: skip
        out = tmp_path / f"{name}.msh"
        r = CliRunner().invoke(cli, ["smooth", str(path), "-o", str(out), "-q", *extra])
        assert r.exit_code == 0, r.stderr
        outs[name] = odtmesh.read(out)
    assert np.array_equal(np.asarray(outs["with"].points), np.asarray(outs["plain"].points))
    assert not np.array_equal(np.asarray(outs["material"].points),
                              np.asarray(outs["plain"].points))  # fmt: skip
