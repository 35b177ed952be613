"""The file battery (tests/battery.py) through ``odtmesh adapt``: every file adapted to
twice its vertex count with ``--metric iso`` and with an ``expr:`` metric (a layer),
then read back as users' tools read it and compared with its input (tests/readback.py).

Checked for each: exit status 0 and no internal error, or a one-line refusal naming what
is out of scope and no output; the output reads back with meshio (and opens in gmsh,
with the input's physical groups and names, for .msh) with the input's cell types, cell
data, point data and cell sets, integer connectivity, twice the vertices within the
promised tolerance when the run converged (else the summary names the count and the
target); linear point data interpolated exactly at the new and the moved vertices; the
boundary and interface elements (lines, and triangles in 3D) are edges or faces of the
adapted cells and cover what the input's covered, length for length and area for area,
for every value of every tag; every simplex keeps its block's stored orientation;
higher-order files no more inverted elements than their input.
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
    element_measure_by_tag,
    faces_of,
    gmsh_open,
    is_gmsh,
    read_meshio,
    signed_measure,
)

from odtmesh.adaptation.cycles import COUNT_TOLERANCE
from odtmesh.cli.group import cli

#: 2D: a curve's new vertices are on the geometric model of it, so a curved piece's
#: length grows from its polyline's towards the curve's, by at most this fraction
CURVED_LENGTH = 0.01

pytestmark = pytest.mark.slow  # pytest -m "not slow" leaves these out

METRICS = {
    "iso": "iso",
    # a layer across the domain: refines along x = 0.4 in 2D and 3D alike
    "expr": "expr:exp(-((x - 0.4) / 0.1)**2) + y**2",
}
SIMPLEX = {"triangle": 2, "tetra": 3}
#: the tetrahedral layer runs this many cycles: what is checked here is the file, its
#: tags and data, not the convergence (tests/adaptation/test_adapt.py), and the 3D
#: layer's cycles are most of the battery's time
LAYER_CYCLES_3D = 6


def _simplex_type(m) -> str:
    return "tetra" if any(b.type.startswith("tetra") for b in m.cells) else "triangle"


#: corners of each cell family (the nodes beyond them are higher-order nodes)
CORNERS = {"vertex": 1, "line": 2, "triangle": 3, "quad": 4, "tetra": 4, "pyramid": 5,
           "wedge": 6, "hexahedron": 8}  # fmt: skip


def _vertices(m) -> int:
    """The vertex count: the points less the higher-order nodes (adaptation's count)."""
    extra = [b.data[:, CORNERS[b.type.rstrip("0123456789")] :] for b in m.cells]
    return len(m.points) - len(np.unique(np.concatenate([e.ravel() for e in extra])))


def _high_order(m) -> bool:
    kind = _simplex_type(m)
    return any(b.type.startswith(kind) and b.type != kind for b in m.cells)


@pytest.fixture
def cases(battery_cases):
    return battery_cases


@pytest.mark.parametrize("metric", list(METRICS))
@pytest.mark.parametrize("name", names())
def test_battery_adapt(cases, tmp_path, monkeypatch, name, metric):
    monkeypatch.delenv("ODTMESH_DEBUG", raising=False)
    case = cases[name]
    sfx = case.path.name[len(case.path.name.split(".")[0]) :]
    out = tmp_path / ("out" + sfx)
    a = None if name in MESHIO_CANNOT_READ else read_meshio(case.path)
    if case.refuse:
        n_in = 100  # no simplices to count
    else:
        n_in = _vertices(a) if a is not None else gmsh_vertices(case.path)
    args = ["adapt", str(case.path), "--metric", METRICS[metric], "-N", str(2 * n_in),
            "-o", str(out)]  # fmt: skip
    if metric == "expr" and case.dim == 3:
        args += ["--cycles", str(LAYER_CYCLES_3D)]
    r = CliRunner().invoke(cli, args)
    assert "internal error" not in r.stderr, r.stderr
    if case.refuse:
        assert_refused(r, case.refuse, out)
        return
    assert r.exit_code == 0, r.stderr
    if is_gmsh(case.path):
        assert is_gmsh(out)
        ga, pa = gmsh_open(case.path)
        gb, pb = gmsh_open(out)
        assert set(gb) == set(ga)
        assert pb == pa
        if case.high_order:  # the new cells no more turned over than the input's
            assert gmsh_inverted(out) <= gmsh_inverted(case.path)
    if a is None:
        return
    b = read_meshio(out)
    assert set(counts(b)) == set(counts(a))
    assert set(b.cell_data) == set(a.cell_data)
    assert set(b.point_data) == set(a.point_data)
    assert set(b.cell_sets) == set(a.cell_sets)
    for blk in b.cells:
        assert np.issubdtype(np.asarray(blk.data).dtype, np.integer), blk.type
    # the count: within COUNT_TOLERANCE when the summary says it converged, else the
    # summary says it stopped after the cycles, with the count and the target
    n_out = _vertices(b)
    said = " ".join(r.stderr.split())
    if "stopped: converged" in said and "after the closing stage" not in said:
        assert abs(n_out - 2 * n_in) <= COUNT_TOLERANCE * 2 * n_in, (n_in, n_out)
    else:
        assert f"{n_out} vertices" in said and f"(target {2 * n_in})" in said, said[-300:]
        assert n_out > 1.5 * n_in, (n_in, n_out)
    _check_point_data(a, b)
    _check_boundary(a, b)
    _check_orientation(a, b)


def _gmsh_model(path):
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.open(str(path))
    return gmsh


def gmsh_vertices(path) -> int:
    """The corner count of the file's triangles or tetrahedra, as gmsh reads them."""
    gmsh = _gmsh_model(path)
    try:
        corners = []
        for t in gmsh.model.mesh.getElementTypes():
            name, dim, _, _, _, primary = gmsh.model.mesh.getElementProperties(t)
            if dim == max(d for d, _ in gmsh.model.getEntities()):
                _, nodes = gmsh.model.mesh.getElementsByType(t)
                n = gmsh.model.mesh.getElementProperties(t)[3]
                corners.append(nodes.reshape(-1, n)[:, :primary])
        return len(np.unique(np.concatenate(corners)))
    finally:
        gmsh.finalize()


def gmsh_inverted(path) -> int:
    """Elements of the top dimension whose smallest scaled Jacobian (gmsh's minSJ) is
    negative."""
    gmsh = _gmsh_model(path)
    try:
        top = max(d for d, _ in gmsh.model.getEntities())
        bad = 0
        for t in gmsh.model.mesh.getElementTypes():
            if gmsh.model.mesh.getElementProperties(t)[1] == top:
                tags, _ = gmsh.model.mesh.getElementsByType(t)
                bad += int((gmsh.model.mesh.getElementQualities(tags, "minSJ") < 0).sum())
        return bad
    finally:
        gmsh.finalize()


def _check_point_data(a, b) -> None:
    """Linear fields exact everywhere (interpolation is linear); others within the
    input's range."""
    d = 3 if _simplex_type(a) == "tetra" else 2
    for name, va in a.point_data.items():
        va, vb = np.asarray(va, dtype=float), np.asarray(b.point_data[name], dtype=float)
        if name.startswith("gmsh:") or va.ndim > 1:
            continue
        assert vb.shape == (len(b.points),)
        coef, *_ = np.linalg.lstsq(np.c_[a.points[:, :d], np.ones(len(va))], va, rcond=None)
        if np.allclose(np.c_[a.points[:, :d], np.ones(len(va))] @ coef, va, atol=1e-12):
            want = np.c_[b.points[:, :d], np.ones(len(vb))] @ coef
            assert np.abs(vb - want).max() < 1e-10, name
        else:
            assert va.min() - 1e-12 <= vb.min() and vb.max() <= va.max() + 1e-12, name


def _check_boundary(a, b) -> None:
    """Boundary and interface elements (lines and, in 3D, triangles): facets or edges of
    the cells, the same measure per tag (first-order elements: a higher-order one
    follows its curve as it is refined)."""
    kind = _simplex_type(a)
    d = SIMPLEX[kind]

    def corners(m, t, c):
        return [blk.data[:, :c] for blk in m.cells if blk.type.startswith(t)]

    # an element that is no facet of the simplices (beside quadrangles) stays as it was
    def others(m, blocks, simplex_faces):
        e = np.sort(np.concatenate(blocks), axis=1)
        off = np.array([tuple(r) not in simplex_faces for r in e.tolist()], dtype=bool)
        return sorted(tuple(np.round(np.sort(m.points[r], axis=0), 12).ravel()) for r in e[off])

    cells_a = np.concatenate(corners(a, kind, d + 1))
    cells_b = np.concatenate(corners(b, kind, d + 1))
    kinds = [("triangle", 3), ("line", 2)] if kind == "tetra" else [("line", 2)]
    for facet, c in kinds:
        fa, fb = corners(a, facet, c), corners(b, facet, c)
        if not fa:
            continue
        faces_a, faces_b = faces_of(cells_a, c), faces_of(cells_b, c)
        assert others(b, fb, faces_b) == others(a, fa, faces_a), f"a {facet} is no facet"
        if _high_order(a):
            continue
        ma, mb = element_measure_by_tag(a, facet), element_measure_by_tag(b, facet)
        assert set(ma) == set(mb)
        scale = 1e-12 * max(1.0, ma[("", 0)])
        for key, v in ma.items():
            if d == 2:  # curves: polygons kept, curved pieces on the model (longer chords)
                assert v - scale <= mb[key] <= v * (1 + CURVED_LENGTH) + scale, (key, v, mb[key])
            else:
                assert abs(mb[key] - v) <= scale, (facet, key, v, mb[key])


def _check_orientation(a, b) -> None:
    """Each simplex block's cells keep the sign they were stored with."""
    kind = _simplex_type(a)
    d = SIMPLEX[kind]
    for ba, bb in zip(a.cells, b.cells):
        if not ba.type.startswith(kind):
            continue
        sa = np.sign(signed_measure(a.points[:, :d], ba.data[:, : d + 1]))
        sb = np.sign(signed_measure(b.points[:, :d], bb.data[:, : d + 1]))
        if len(np.unique(sa)) == 1:
            assert np.all(sb == sa[0]), ba.type
