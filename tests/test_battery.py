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

import contextlib
import io
import warnings

import meshio
import numpy as np
import pytest
from battery import MESHIO_2D, MESHIO_3D, make
from click.testing import CliRunner
from reference import signed_volumes

import odtmesh
from odtmesh.cli import cli
from odtmesh.geometry import angle_stats
from odtmesh.io import read_raw
from odtmesh.metrics import iso


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    return {c.name: c for c in make(tmp_path_factory.mktemp("battery"))}


def _names():
    """The case names, known before the files are written (checked against ``make``)."""
    return [
        "gmsh41_nophys", "gmsh41b_nophys", "gmsh22_nophys", "gmsh22b_nophys",
        "gmsh41_materials", "gmsh22b_materials", "gmsh41_p2_materials",
        "gmsh41_p3_materials", "gmsh41_p3_incomplete", "gmsh41_partly_recombined",
        "gmsh41_quads_only", "gmsh41_embedded_hole", "gmsh22_embedded_hole",
        "gmsh41_partitioned", "gmsh22_partitioned", "gmsh41_clockwise", "gmsh41_cube",
        "gmsh41b_cube", "gmsh22_cube", "gmsh41_box_minus_sphere",
        "gmsh41_box_minus_sphere_p2", "gmsh41_hexahedra", "gmsh41_sphere_surface",
        "triangle_quality", "triangle_regions_hole", "scipy_jagged", "scipy_cube",
        *("meshio2d" + s for s in MESHIO_2D),
        "meshio2d_uint64", "meshio2d_cell_ids",
        *("meshio3d" + s for s in MESHIO_3D),
    ]  # fmt: skip


def test_the_names_are_the_battery(cases):
    assert sorted(cases) == sorted(_names())


def _meshio(path):
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        return meshio.read(path)


def _counts(m) -> dict[str, int]:
    out: dict[str, int] = {}
    for b in m.cells:
        out[b.type] = out.get(b.type, 0) + len(b.data)
    return out


def _gmsh_counts(path) -> dict[int, int]:
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        return {
            int(t): len(gmsh.model.mesh.getElementsByType(t)[0])
            for t in gmsh.model.mesh.getElementTypes()
        }
    finally:
        gmsh.finalize()


def _quality(path):
    mesh = odtmesh.read(path)
    pts, cells = np.asarray(mesh.points), np.asarray(mesh.cells)
    lo, _, _ = angle_stats(pts, cells)
    return iso(mesh.dim).error(pts, cells), lo, mesh


#: inputs meshio 5.3 itself cannot read (partitioned 4.1, gmsh's triangle9)
MESHIO_CANNOT_READ = {"gmsh41_partitioned", "gmsh41_p3_incomplete"}
MODES = {"defaults": [], "free-boundary": ["--free-boundary"]}
SIMPLEX_PREFIX = ("triangle", "tetra")


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("name", _names())
def test_battery_file(cases, tmp_path, name, mode):
    case = cases[name]
    sfx = case.path.name[len(case.path.name.split(".")[0]) :]
    out = tmp_path / ("out" + sfx)
    r = CliRunner().invoke(cli, ["smooth", str(case.path), "-o", str(out), *MODES[mode]])
    if case.refuse:
        assert r.exit_code == 1
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("odtmesh: error:"), r.stderr
        assert case.refuse in lines[0]
        assert not out.exists()
        return
    assert r.exit_code == 0, r.stderr
    # read back as the user's tools read it
    if name not in MESHIO_CANNOT_READ:
        a, b = _meshio(case.path), _meshio(out)
        assert len(b.points) == len(a.points)
        ca, cb = _counts(a), _counts(b)
        for t, n in ca.items():
            if t.startswith(SIMPLEX_PREFIX) and cb.get(t) != n:
                assert "->" in r.stderr and "note" in r.stderr, (t, n, cb.get(t))
            else:
                assert cb.get(t) == n, (t, n, cb.get(t))
        assert set(b.point_data) == set(a.point_data)
        assert set(b.cell_data) == set(a.cell_data)
    if out.suffix == ".msh":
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
    return [n for n in _names() if n.startswith("gmsh") or n in
            ("meshio2d.vol", "meshio2d.vol.gz", "meshio3d.su2", "meshio2d.mesh")]  # fmt: skip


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
        assert r.exit_code == 1
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("odtmesh: error:"), r.stderr
        if not case.refuse:
            assert f"cannot hold {VTU_CANNOT_HOLD[name]} cells" in lines[0]
        assert not out.exists()
        return
    assert r.exit_code == 0, r.stderr
    b = _meshio(out)
    src = odtmesh.read(case.path).source.meshio_mesh
    assert len(b.points) == len(src.points)
    ca, cb = _counts(src), _counts(b)
    for t, n in ca.items():
        if not (t.startswith(SIMPLEX_PREFIX) and case.dim == 3):
            assert cb.get(t) == n, (t, n, cb.get(t))
    assert set(src.cell_data) <= set(b.cell_data)
    assert set(src.point_data) - {"gmsh:dim_tags"} <= set(b.point_data)
    assert not [k for k in [*b.cell_data, *b.point_data] if "bounding_entities" in k]
    e_in, lo_in, _ = _quality(case.path)
    e_out, lo_out, _ = _quality(out)
    assert e_out <= e_in * (1 + 1e-9) and lo_out >= lo_in - 1e-9


def _check_high_order(src, out):
    """Straight cells' nodes at their lattice positions of the moved cell (1e-12);
    curved cells' nodes and vertices unchanged; connectivity unchanged."""
    from odtmesh import highorder

    if src.stem in MESHIO_CANNOT_READ:
        return
    a, b = _meshio(src), _meshio(out)
    moved = False
    d = 3 if any(c.type.startswith("tetra") for c in a.cells) else 2
    for ba, bb in zip(a.cells, b.cells):
        assert ba.type == bb.type and np.array_equal(ba.data, bb.data)
        if not ba.type.startswith(SIMPLEX_PREFIX[d - 2]) or ba.data.shape[1] == d + 1:
            continue
        pa, pb = a.points[:, :d], b.points[:, :d]
        c = np.asarray(ba.data)
        order = np.full(len(c), highorder.order_of(c.shape[1], d))
        used = np.ones((len(c), c.shape[1] - d - 1), dtype=bool)
        ho = highorder.analyse(pa, c[:, : d + 1], c[:, d + 1 :], used, order)
        straight = ~ho.curved
        if not straight.any():
            continue
        want = np.einsum("mkj,mjd->mkd", ho.bary[straight], pb[c[straight, : d + 1]])
        assert np.abs(pb[c[straight, d + 1 :]] - want).max() < 1e-12
        assert np.array_equal(pb[c[ho.curved]], pa[c[ho.curved]])
        moved |= bool(np.any(pb[c[straight]] != pa[c[straight]]))
    assert moved, "the case is real: some straight cells moved"
