"""The file battery (tests/battery.py): every file smoothed with the defaults and with
--free-boundary, then read back and compared with its input.

Checked for each: exit status 0; the output reads back with meshio (and opens in gmsh,
for .msh) with the same points, every other cell block with the same cells, the same
point and cell data names; a change in the number of simplices is named on stderr; the
error Q(T, |x|^2, 1) is no higher and the smallest angle (dihedral angle in 3D) no lower
than the input's; 2D cells keep their stored orientation; higher-order nodes of straight
cells sit at their barycentric positions and curved cells are unchanged. The refused
files give one `odtmesh: error:` line naming what they hold.
"""

from __future__ import annotations

import numpy as np
import pytest
from battery import names
from click.testing import CliRunner
from readback import (
    MESHIO_CANNOT_READ,
    assert_refused,
    counts,
    gmsh_open,
    is_gmsh,
    read_meshio,
    vtk_read,
)
from reference import signed_volumes

import odtmesh
from odtmesh.cli.group import cli
from odtmesh.io.reading import read_raw
from odtmesh.kernels.geometry import angle_stats
from odtmesh.metrics.tensors import iso

pytestmark = pytest.mark.slow  # pytest -m "not slow" leaves these out


@pytest.fixture
def cases(battery_cases):
    return battery_cases


def test_the_names_are_the_battery(cases):
    assert sorted(cases) == sorted(names())


def _gmsh_counts(path) -> dict[int, int]:
    return gmsh_open(path)[0]


def _quality(path):
    mesh = odtmesh.read(path)
    pts, cells = np.asarray(mesh.points), np.asarray(mesh.cells)
    lo, _, _ = angle_stats(pts, cells)
    return iso(mesh.dim).error(pts, cells), lo, mesh


MODES = {"defaults": [], "free-boundary": ["--free-boundary"]}
SIMPLEX_PREFIX = ("triangle", "tetra")


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("name", names())
def test_battery_file(cases, tmp_path, name, mode):
    case = cases[name]
    sfx = case.path.name[len(case.path.name.split(".")[0]) :]
    out = tmp_path / ("out" + sfx)
    r = CliRunner().invoke(cli, ["smooth", str(case.path), "-o", str(out), *MODES[mode]])
    if case.refuse:
        assert_refused(r, case.refuse, out)
        return
    assert r.exit_code == 0, r.stderr
    # read back as the user's tools read it
    if name not in MESHIO_CANNOT_READ:
        a, b = read_meshio(case.path), read_meshio(out)
        assert len(b.points) == len(a.points)
        ca, cb = counts(a), counts(b)
        for t, n in ca.items():
            if t.startswith(SIMPLEX_PREFIX) and cb.get(t) != n:
                assert "->" in r.stderr and "note" in r.stderr, (t, n, cb.get(t))
            else:
                assert cb.get(t) == n, (t, n, cb.get(t))
        assert set(b.point_data) == set(a.point_data)
        assert set(b.cell_data) == set(a.cell_data)
    if out.suffix == ".msh":  # gmsh stays gmsh, ANSYS stays ANSYS
        assert is_gmsh(out) == is_gmsh(case.path)
    if is_gmsh(out):
        ga, gb = _gmsh_counts(case.path), _gmsh_counts(out)
        assert set(ga) == set(gb)
        for t, n in ga.items():
            if t not in (2, 4) or not (case.dim == 3 or mode == "free-boundary"):
                assert gb[t] == n, (t, n, gb[t])
    # never worse: error and smallest angle (iso metric: Euclidean angles)
    e_in, lo_in, m_in = _quality(case.path)
    e_out, lo_out, m_out = _quality(out)
    assert e_out <= e_in * (1 + 1e-9)
    assert lo_out >= lo_in - 1e-9
    # and it did its job: vertices moved and the error fell (a smoother that returns
    # its input fails here)
    pa, pb = np.asarray(m_in.points), np.asarray(m_out.points)
    assert np.abs(pb - pa).max() > 1e-6 * np.ptp(pa, axis=0).max()
    assert e_out < e_in * (1 - 1e-6)
    if name not in MESHIO_CANNOT_READ:  # data at the vertices is kept as it was
        for k, v in a.point_data.items():
            assert np.array_equal(np.asarray(b.point_data[k]), np.asarray(v)), k
    # the stored orientation of each 2D cell is kept
    if case.dim == 2 and len(m_out.cells) == len(m_in.cells):
        pa, ta = read_raw(case.path)
        pb, tb = read_raw(out)
        assert np.array_equal(np.sign(signed_volumes(pa, ta)), np.sign(signed_volumes(pb, tb)))
    if case.high_order:
        _check_high_order(case.path, out)


#: inputs also written to another format (-o out.vtu): every gmsh file, and the formats
#: whose data meshio hands over in other shapes (netgen's lists, SU2, Medit)
def _cross_format():
    return [n for n in names() if n.startswith(("gmsh", "pygmsh", "conv")) or n in
            ("meshio2d.vol", "meshio2d.vol.gz", "meshio3d.su2", "meshio2d.mesh",
             "meshio2d.med", "meshio3d.med", "meshio2d_uint64")]  # fmt: skip


#: cubic triangles meshio's VTU writer has no VTK type for
VTU_CANNOT_HOLD = {"gmsh41_p3_incomplete": "triangle9", "gmsh41_p3_materials": "triangle10"}


@pytest.mark.parametrize("name", _cross_format())
def test_battery_file_to_vtu(cases, tmp_path, name):
    """A gmsh (or other) input written as .vtu: the same points and cells, gmsh's tags as
    cell data, no meshio reader artefacts (gmsh:bounding_entities)."""
    case = cases[name]
    out = tmp_path / "out.vtu"
    r = CliRunner().invoke(cli, ["smooth", str(case.path), "-o", str(out), "-q"])
    if case.refuse or name in VTU_CANNOT_HOLD:
        words = None if case.refuse else f"cannot hold {VTU_CANNOT_HOLD[name]} cells"
        assert_refused(r, words, out)
        return
    assert r.exit_code == 0, r.stderr
    b = read_meshio(out)
    src = odtmesh.read(case.path).source.meshio_mesh
    assert len(b.points) == len(src.points)
    n_points, n_cells, connectivity = vtk_read(out)  # as ParaView reads it
    assert (n_points, n_cells) == (len(b.points), sum(counts(b).values()))
    assert connectivity.startswith(("Int", "UInt")), connectivity
    ca, cb = counts(src), counts(b)
    for t, n in ca.items():
        if not (t.startswith(SIMPLEX_PREFIX) and case.dim == 3):
            assert cb.get(t) == n, (t, n, cb.get(t))
    assert set(src.cell_data) <= set(b.cell_data)
    assert set(src.point_data) - {"gmsh:dim_tags"} <= set(b.point_data)
    assert not [k for k in [*b.cell_data, *b.point_data] if "bounding_entities" in k]
    e_in, lo_in, _ = _quality(case.path)
    e_out, lo_out, _ = _quality(out)
    assert e_out <= e_in * (1 + 1e-9) and lo_out >= lo_in - 1e-9


@pytest.mark.parametrize(
    "name",
    [n for n in _cross_format() if "_p2" not in n and "_p3" not in n]
    + ["meshio2d.vtu", "meshio3d.vtu", "triangle_regions_hole"],
)
def test_battery_file_to_su2(cases, tmp_path, name):
    """Smoothed into SU2: meshio reads it back with its points and simplices (a 2D mesh
    as NDIME= 2: in 3D its triangles would be boundary markers)."""
    case = cases[name]
    out = tmp_path / "out.su2"  # the moves alone: the cells as they were
    r = CliRunner().invoke(cli, ["smooth", str(case.path), "--no-swap", "-o", str(out), "-q"])
    if case.refuse:
        assert_refused(r, None, out)
        return
    assert r.exit_code == 0, r.stderr
    src = odtmesh.read(case.path)
    b = read_meshio(out)
    assert len(b.points) == len(src.points)
    kind = SIMPLEX_PREFIX[src.dim - 2]
    assert sum(len(c.data) for c in b.cells if c.type.startswith(kind)) == len(src.cells)


def _high_order_blocks(path) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
    """Node coordinates and each element block's nodes, as gmsh itself reads a .msh
    (gmsh's node order), or as meshio reads another file."""
    if not is_gmsh(path):
        m = read_meshio(path)
        return np.asarray(m.points), [(c.type, np.asarray(c.data)) for c in m.cells]
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        tags, x, _ = gmsh.model.mesh.getNodes()
        pts = np.zeros((int(tags.max()) + 1, 3))
        pts[tags.astype(np.int64)] = x.reshape(-1, 3)
        blocks = []
        for t in gmsh.model.mesh.getElementTypes():
            name, _, _, n, _, _ = gmsh.model.mesh.getElementProperties(t)
            _, nodes = gmsh.model.mesh.getElementsByType(t)
            blocks.append((name, nodes.astype(np.int64).reshape(-1, n)))
        return pts, blocks
    finally:
        gmsh.finalize()


def _order(nodes: int, d: int) -> int:
    """The order of a Lagrange simplex by its node count (complete, or gmsh's incomplete
    triangles of 3p nodes)."""
    for p in range(1, 6):
        complete = (p + 1) * (p + 2) // 2 if d == 2 else (p + 1) * (p + 2) * (p + 3) // 6
        if nodes in (complete, 3 * p if d == 2 and p >= 3 else -1):
            return p
    raise AssertionError(f"no Lagrange simplex of {nodes} nodes")


def _check_high_order(src, out):
    """Straight cells' nodes at their lattice positions of the moved cell (1e-12);
    curved cells' nodes and vertices unchanged; connectivity unchanged. The lattice is
    read off the input here (each node's barycentric coordinates in its straight cell,
    rounded to the order's lattice, the type's most common table); a cell is straight
    when all its nodes sit at their lattice points (1e-8 of its size)."""
    pa, blocks_a = _high_order_blocks(src)
    pb, blocks_b = _high_order_blocks(out)
    d = 3 if any(n.lower().startswith("tetra") for n, _ in blocks_a) else 2
    pa, pb = pa[:, :d], pb[:, :d]
    moved = False
    for (name, c), (name_b, cb) in zip(blocks_a, blocks_b):
        assert name == name_b and np.array_equal(c, cb)
        if c.shape[1] <= d + 1 or not name.lower().startswith("tetra" if d == 3 else "tri"):
            continue
        x = pa[c[:, : d + 1]]
        e = (x[:, 1:] - x[:, :1]).transpose(0, 2, 1)  # columns x_j - x_0
        y = pa[c[:, d + 1 :]] - x[:, :1]
        rest = np.linalg.solve(e[:, None], y[..., None])[..., 0]
        lam = np.concatenate([1 - rest.sum(axis=2, keepdims=True), rest], axis=2)
        p = _order(c.shape[1], d)
        snapped = np.round(lam * p) / p
        tables, count = np.unique(snapped.reshape(len(c), -1), axis=0, return_counts=True)
        table = tables[np.argmax(count)].reshape(snapped.shape[1:])
        size = np.ptp(x, axis=1).max(axis=1)
        dev = np.linalg.norm(pa[c[:, d + 1 :]] - np.einsum("kj,mjd->mkd", table, x), axis=2)
        curved = dev.max(axis=1) > 1e-8 * size
        straight = ~curved
        assert straight.any()
        want = np.einsum("kj,mjd->mkd", table, pb[c[straight, : d + 1]])
        assert np.abs(pb[c[straight, d + 1 :]] - want).max() < 1e-12
        assert np.array_equal(pb[c[curved]], pa[c[curved]])
        moved |= bool(np.any(pb[c[straight]] != pa[c[straight]]))
    assert moved, "the case is real: some straight cells moved"
