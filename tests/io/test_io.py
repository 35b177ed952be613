"""Reading and writing: what odtmesh does not touch survives; gmsh output opens in gmsh;
writes are atomic; the input is never changed."""

from __future__ import annotations

import hashlib
import shutil

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES, paper_square
from fem import poisson_error

import odtmesh
from odtmesh.cli.group import cli


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def smooth_cli(*args):
    r = CliRunner().invoke(cli, ["smooth", *map(str, args), "-q"])
    assert r.exit_code == 0, (r.stdout, r.stderr)
    return r


@pytest.fixture
def two(tmp_path):
    src = tmp_path / "two.msh"
    shutil.copy(SAMPLES / "two_materials.msh", src)
    return src


def test_gmsh41_two_materials_keeps_tags_and_edges(two, tmp_path):
    before = digest(two)
    out = tmp_path / "out.msh"
    smooth_cli(two, "-o", out)
    assert digest(two) == before
    assert out.read_text().startswith("$MeshFormat\n4.1 0 8\n")
    a, b = meshio.read(two), meshio.read(out)
    assert [c.type for c in a.cells] == [c.type for c in b.cells]
    moved = np.linalg.norm(a.points - b.points, axis=1) > 0
    assert moved.sum() > 50
    for ca, cb, pa, pb in zip(
        a.cells, b.cells, a.cell_data["gmsh:physical"], b.cell_data["gmsh:physical"]
    ):
        assert np.array_equal(pa, pb)
        if ca.type == "line":
            # the outer boundary (10) and the interface (20) keep their edges and points
            assert np.array_equal(ca.data, cb.data)
            assert not moved[ca.data].any()
    tri = [
        (c.data, p) for c, p in zip(b.cells, b.cell_data["gmsh:physical"]) if c.type == "triangle"
    ]
    edges = {
        frozenset(e)
        for data, _ in tri
        for t in data.tolist()
        for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))
    }
    for c in b.cells:
        if c.type == "line":
            assert all(frozenset(e) in edges for e in c.data.tolist())
    # every triangle keeps its tag: disc triangles (tag 2) lie inside the disc
    for data, tags in tri:
        cen = b.points[data, :2].mean(axis=1)
        r = np.linalg.norm(cen - 0.5, axis=1)
        assert np.all((r < 0.3) == (tags == 2))
    assert np.all(b.points[:, 2] == 0)


def test_gmsh_output_opens_in_gmsh(two, tmp_path):
    import gmsh

    out = tmp_path / "out.msh"
    smooth_cli(two, "-o", out)
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(out))
        groups = gmsh.model.getPhysicalGroups()
        types, tags, _ = gmsh.model.mesh.getElements(2)
        n_tri = sum(len(t) for t in tags)
    finally:
        gmsh.finalize()
    assert {(2, 1), (2, 2), (1, 10), (1, 20)} <= set(groups)
    assert n_tri == sum(len(c.data) for c in meshio.read(two).cells if c.type == "triangle")


def _gmsh_groups(path):
    """What gmsh itself reads in ``path``: (dim, tag) -> (name, {element type: count})
    for every physical group."""
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        groups = {}
        for dim, tag in gmsh.model.getPhysicalGroups():
            counts: dict[int, int] = {}
            for entity in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
                types, tags, _ = gmsh.model.mesh.getElements(dim, int(entity))
                for t, tt in zip(types, tags):
                    counts[int(t)] = counts.get(int(t), 0) + len(tt)
            groups[(dim, tag)] = (gmsh.model.getPhysicalName(dim, tag), counts)
        return groups
    finally:
        gmsh.finalize()


def test_gmsh22_and_binary_are_kept(tmp_path):
    """gmsh 2.2 ASCII and 4.1 binary inputs give outputs in their own format whose
    blocks, element counts and physical tags (per cell) are the input's, which gmsh opens
    with the input's physical groups (names and element counts), and whose disc
    triangles (tag 2) still lie in the disc."""
    m = meshio.read(SAMPLES / "two_materials.msh")
    # the sample's groups, from meshio's reading of it: gmsh types 1 (line), 2 (triangle)
    want = {(1, 10): ("boundary", {1: 52}), (1, 20): ("interface", {1: 24}),
            (2, 1): ("outer", {2: 308}), (2, 2): ("disc", {2: 122})}  # fmt: skip
    for (dim, tag), (name, counts) in want.items():
        assert m.field_data[name].tolist() == [tag, dim]
        gtype, n = next(iter(counts.items()))
        kind = {1: "line", 2: "triangle"}[gtype]
        assert n == sum(int((p == tag).sum()) for c, p in
                        zip(m.cells, m.cell_data["gmsh:physical"]) if c.type == kind)  # fmt: skip
    for fmt, binary, head in (
        ("gmsh22", False, b"$MeshFormat\n2.2 0 8"),
        ("gmsh", True, b"$MeshFormat\n4.1 1 8"),
    ):
        src = tmp_path / f"in_{fmt}_{binary}.msh"
        meshio.write(src, m, file_format=fmt, binary=binary)
        out = tmp_path / f"out_{fmt}_{binary}.msh"
        smooth_cli(src, "-o", out)
        assert out.read_bytes().startswith(head)
        a, b = meshio.read(src), meshio.read(out)
        assert len(b.points) == len(m.points)
        assert [(c.type, len(c.data)) for c in b.cells] == [(c.type, len(c.data)) for c in a.cells]
        for pa, pb in zip(a.cell_data["gmsh:physical"], b.cell_data["gmsh:physical"],
                          strict=True):  # fmt: skip
            assert np.array_equal(pa, pb)
        for ca, cb in zip(a.cells, b.cells):
            if ca.type == "line":  # the boundary and the interface as they were
                assert np.array_equal(ca.data, cb.data)
                assert np.array_equal(b.points[ca.data], a.points[ca.data])
        moved = np.any(a.points != b.points, axis=1)
        assert moved.sum() > 50
        for c, tags in zip(b.cells, b.cell_data["gmsh:physical"]):
            if c.type == "triangle":
                r = np.linalg.norm(b.points[c.data, :2].mean(axis=1) - 0.5, axis=1)
                assert np.all((r < 0.3) == (tags == 2))
        assert _gmsh_groups(src) == want
        assert _gmsh_groups(out) == want


def test_vtu_to_msh_is_gmsh_not_ansys(tmp_path):
    out = tmp_path / "sq.msh"
    smooth_cli(SAMPLES / "square.vtu", "-o", out)
    assert out.read_text().startswith("$MeshFormat\n4.1")
    import gmsh

    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(out))
        assert len(gmsh.model.mesh.getNodes()[0]) == 437
    finally:
        gmsh.finalize()


def test_point_data_cell_data_sets_extra_points_and_blocks_survive(tmp_path):
    pts, cells = paper_square(2, per_side=8, interior=40)
    n = len(pts)
    pts3 = np.c_[np.vstack([pts, [[5.0, 5.0]]]), np.full(n + 1, 2.5)]  # an unused point, z = 2.5
    lines = np.array([[0, 1], [1, 2]])
    m = meshio.Mesh(
        pts3,
        [("line", lines), ("triangle", cells), ("vertex", np.array([[3]]))],
        point_data={"temperature": np.arange(n + 1, dtype=float), "vec": np.ones((n + 1, 3))},
        cell_data={"q": [np.array([1.0, 2.0]), np.arange(len(cells)) * 0.5, np.array([7.0])]},
        cell_sets={"left": [np.array([0]), np.array([0, 1, 2]), np.array([], dtype=int)]},
    )
    src = tmp_path / "in.vtu"
    meshio.write(src, m)
    out = tmp_path / "out.vtu"
    smooth_cli(src, "-o", out, "-n", "3")
    b = meshio.read(out)
    assert np.array_equal(b.point_data["temperature"], m.point_data["temperature"])
    assert np.array_equal(b.points[n], [5.0, 5.0, 2.5])
    assert np.all(b.points[:, 2] == 2.5)
    assert [c.type for c in b.cells] == ["line", "triangle", "vertex"]
    assert np.array_equal(b.cells[0].data, lines) and np.array_equal(b.cells[2].data, [[3]])
    assert np.array_equal(b.cell_data["q"][1], m.cell_data["q"][1])
    assert np.array_equal(b.cell_data["q"][0], [1.0, 2.0]) and b.cell_data["q"][2] == [7.0]
    assert np.array_equal(b.point_data["vec"], np.ones((n + 1, 3)))  # a vector field
    # meshio's VTU holds a cell set as cell data (-1 off the set): kept as it was read
    a = meshio.read(src)
    for got, want in zip(b.cell_data["left"], a.cell_data["left"]):
        assert np.array_equal(got, want)
    assert not np.array_equal(b.points[:n, :2], pts)


def test_cell_and_point_sets_survive_where_the_format_holds_them(tmp_path):
    """Abaqus holds element and node sets (ELSET, NSET): both come back as they were,
    and the points of the triangles moved."""
    pts, cells = paper_square(2, per_side=8, interior=40)
    m = meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)],
                    cell_sets={"left": [np.flatnonzero(pts[cells].mean(axis=1)[:, 0] < 0.5)]},
                    point_sets={"corner": np.array([0, 1])})  # fmt: skip
    src = tmp_path / "in.inp"
    meshio.write(src, m)
    out = tmp_path / "out.inp"
    smooth_cli(src, "-o", out)
    a, b = meshio.read(src), meshio.read(out)
    assert np.array_equal(b.cell_sets["left"][0], a.cell_sets["left"][0])
    assert np.array_equal(b.point_sets["corner"], a.point_sets["corner"])
    assert not np.allclose(b.points, a.points)


def test_cell_data_follows_cells_through_flips(tmp_path):
    # a far-from-Delaunay mesh: many flips; per-cell data is the cell's own centroid x
    from test_flips import bad_triangulation

    pts, cells = bad_triangulation(3)
    labels = (pts[cells].mean(axis=1)[:, 0] > 0.5).astype(np.int32)
    m = meshio.Mesh(np.c_[pts, 0 * pts[:, 0]], [("triangle", cells)], cell_data={"mat": [labels]})
    src = tmp_path / "in.vtu"
    meshio.write(src, m)
    out = tmp_path / "out.vtu"
    smooth_cli(src, "-o", out, "-n", "2")
    b = meshio.read(out)
    cen = b.points[b.cells[0].data].mean(axis=1)
    assert np.all((cen[:, 0] > 0.5) == (b.cell_data["mat"][0] == 1))


def test_poisson_more_accurate_after_smoothing():
    m = odtmesh.read(SAMPLES / "square.vtu")
    bnd = np.zeros(len(m.points), bool)
    nb = m.neighbours < 0
    for k in range(3):
        for j in range(3):
            if j != k:
                bnd[m.cells[nb[:, k], j]] = True
    u = lambda p: np.exp(p[:, 0] + p[:, 1])  # noqa: E731
    f = lambda p: -2 * np.exp(p[:, 0] + p[:, 1])  # noqa: E731
    r = odtmesh.smooth(m, "odt1", sweeps=10)
    e0 = poisson_error(np.asarray(m.points), m.cells, u, f, bnd)
    e1 = poisson_error(np.asarray(r.mesh.points), r.mesh.cells, u, f, bnd)
    assert e1[0] < e0[0] and e1[1] < e0[1]


def test_failed_write_leaves_nothing_and_keeps_old_output(tmp_path, monkeypatch):
    out = tmp_path / "out.vtu"
    out.write_text("old content")
    mesh = odtmesh.read(SAMPLES / "square.vtu")

    def broken(path, *a, **k):
        with open(path, "w") as fh:
            fh.write("partial")
        raise RuntimeError("disk full")

    monkeypatch.setattr(meshio, "write", broken)
    with pytest.raises(odtmesh.OutputError, match="disk full"):
        odtmesh.write(mesh, out)
    assert out.read_text() == "old content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.vtu"]


def test_write_errors(tmp_path):
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    with pytest.raises(odtmesh.OutputError, match="does not exist"):
        odtmesh.write(mesh, tmp_path / "nope" / "x.vtu")
    with pytest.raises(odtmesh.OutputError, match="unknown mesh format"):
        odtmesh.write(mesh, tmp_path / "x.abc")


def test_api_roundtrip_from_arrays(tmp_path):
    pts, cells = paper_square(1, per_side=6, interior=20)
    res = odtmesh.smooth(odtmesh.Mesh(pts, cells), sweeps=2)
    odtmesh.write(res.mesh, tmp_path / "a.vtu")
    back = odtmesh.read(tmp_path / "a.vtu")
    assert np.allclose(back.points, res.mesh.points) and np.array_equal(back.cells, res.mesh.cells)


def test_msh_output_from_another_format_keeps_its_data_as_gmsh_fields(tmp_path):
    """A .vtu's point data (a scalar and a vector) and cell data reach a .msh output as
    $NodeData/$ElementData, gmsh reading them as views with the same values; a tensor
    of more than 9 components cannot be a gmsh field and is named as left out."""
    import gmsh

    pts, cells = paper_square(2, per_side=6, interior=20)
    src = tmp_path / "in.vtu"
    n = len(pts)
    meshio.write(
        src,
        meshio.Mesh(
            np.c_[pts, 0 * pts[:, 0]],
            [("triangle", cells)],
            point_data={"T": np.arange(n, dtype=float), "V": np.c_[pts, np.ones(n)],
                        "big": np.zeros((n, 12))},
            cell_data={"k": [np.arange(len(cells)) % 3]},
        ),
    )  # fmt: skip
    out = tmp_path / "o.msh"
    r = CliRunner().invoke(cli, ["smooth", str(src), "-o", str(out), "-n", "1"])
    assert r.exit_code == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("odtmesh: warning:")]
    assert len(warn) == 1 and "point data big" in warn[0] and " T" not in warn[0], r.stderr
    b = meshio.read(out)
    assert np.array_equal(b.point_data["T"], np.arange(n, dtype=float))
    assert np.array_equal(b.point_data["V"], np.c_[pts, np.ones(n)])
    assert np.array_equal(np.concatenate(b.cell_data["k"]), np.arange(len(cells)) % 3)
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(out))
        assert len(gmsh.view.getTags()) == 3  # T, V, k
    finally:
        gmsh.finalize()


def test_cell_sets_follow_the_cells_through_adaptation(tmp_path):
    """An Abaqus element set through ``adapt`` (cells split, collapsed, flipped): the set
    holds the output cells that come from its cells, which are, but for flips across
    the set's edge (it is no material, so they are free), the cells whose centroid lies
    in a cell of the input's set (located by matplotlib's trifinder, independently)."""
    from matplotlib.tri import Triangulation

    pts, cells = paper_square(2, per_side=8, interior=40)
    left = np.flatnonzero(pts[cells].mean(axis=1)[:, 0] < 0.5)
    m = meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)],
                    cell_sets={"left": [left]})  # fmt: skip
    src = tmp_path / "in.inp"
    meshio.write(src, m)
    out = tmp_path / "out.inp"
    r = CliRunner().invoke(cli, ["adapt", str(src), "--metric", "iso", "-N", "300", "-q",
                                 "-o", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.stderr
    b = meshio.read(out)
    tri = b.cells_dict["triangle"]
    assert len(tri) > 2 * len(cells)
    cen = b.points[tri][:, :, :2].mean(axis=1)
    parent = Triangulation(pts[:, 0], pts[:, 1], cells).get_trifinder()(cen[:, 0], cen[:, 1])
    assert (parent >= 0).all()
    in_set = np.isin(parent, left)
    got = np.zeros(len(tri), dtype=bool)
    got[b.cell_sets["left"][0]] = True
    assert np.mean(got == in_set) > 0.97  # the cells along the set's edge may differ
    assert abs(got.sum() - in_set.sum()) <= 0.03 * len(tri)


def test_materials_reach_a_msh_from_another_format_as_physical_groups(tmp_path):
    """A .vtu whose cells carry a "material" (no gmsh tags) written as .msh: the
    materials become gmsh physical groups (gmsh lists them), so reading the .msh back
    gives the same two materials, cell for cell."""
    import gmsh

    pts, cells = paper_square(2, per_side=8, interior=40)
    mat = np.where(pts[cells].mean(axis=1)[:, 0] < 0.5, 3, 7)
    src = tmp_path / "in.vtu"
    meshio.write(src, meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)],
                                  cell_data={"material": [mat]}))  # fmt: skip
    out = tmp_path / "out.msh"
    smooth_cli(src, "-o", out, "-n", "0")
    a, b = odtmesh.read(src), odtmesh.read(out)
    assert len(np.unique(b.labels)) == 2

    def by_cell(m):  # each cell's label, keyed by its vertices' coordinates (-n 0)
        x = np.round(np.sort(np.asarray(m.points)[np.asarray(m.cells)], axis=1), 12)
        return dict(zip(map(tuple, x.reshape(len(x), -1).tolist()), np.asarray(m.labels)))

    assert by_cell(a) == by_cell(b)
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(out))
        assert {t for d, t in gmsh.model.getPhysicalGroups() if d == 2} == {3, 7}
    finally:
        gmsh.finalize()


def test_a_meshio_conversion_of_gmsh_physical_groups_has_their_materials(tmp_path):
    """meshio turns gmsh's bounding-entity cell sets into cell data named after the groups
    (``curves-mat1-mat2-gmsh:bounding_entities``): not a material, so a disk with an
    inclusion (two physical surfaces) converted to .vtu reads as two materials, as the
    .msh does."""
    gmsh = pytest.importorskip("gmsh")
    import meshio

    msh = tmp_path / "disk.msh"
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        outer = gmsh.model.occ.addDisk(0, 0, 0, 1, 1)
        inner = gmsh.model.occ.addDisk(0, 0, 0, 0.4, 0.4)
        gmsh.model.occ.fragment([(2, outer)], [(2, inner)])
        gmsh.model.occ.synchronize()
        for i, (_, s) in enumerate(gmsh.model.getEntities(2)):
            gmsh.model.addPhysicalGroup(2, [s], i + 1, name=f"mat{i + 1}")
        curves = [t for _, t in gmsh.model.getEntities(1)]
        gmsh.model.addPhysicalGroup(1, curves, 10, name="curves")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(msh))
    finally:
        gmsh.finalize()
    vtu = tmp_path / "disk.vtu"
    meshio.write(vtu, meshio.read(msh))
    assert any(k.endswith("gmsh:bounding_entities") for k in meshio.read(vtu).cell_data)
    a, b = odtmesh.read(msh), odtmesh.read(vtu)
    assert len(np.unique(a.labels)) == len(np.unique(b.labels)) == 2
    assert np.array_equal(a.labels == a.labels[0], b.labels == b.labels[0])
