"""The solver loop on files and in the examples: ten cycles of the L-shape example on a
gmsh file with physical curves and two materials (every tag, each physical curve's
length and each material's area exactly those of the input, a field carried through all
cycles exact where the vertices survive), and each example's loop for two cycles."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import ROOT

import odtmesh
from odtmesh.fields.transfer import interpolate, locate
from odtmesh.kernels.simplex import signed_volumes

sys.path.insert(0, str(ROOT / "examples"))

import box3d  # noqa: E402
import layer  # noqa: E402
import lshape  # noqa: E402
from solver_loop import COUNT_MATCH  # noqa: E402

#: the L-shape of the example, (-1, 1)^2 without its first quadrant, as two materials:
#: "left" [-1, 0] x [-1, 1] and "right" [0, 1] x [-1, 0]
AREAS = {"left": 2.0, "right": 1.0}
#: physical curves: the two edges at the re-entrant corner, the rest of the boundary,
#: and the interface between the materials
LENGTHS = {"corner": 2.0, "outer": 6.0, "interface": 1.0}


def write_lshape(path, size=0.3) -> None:
    """The L-shape by the gmsh API: two plane surfaces sharing the interface x = 0,
    y in [-1, 0], physical surfaces and curves, written as .msh 4.1."""
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        geo = gmsh.model.geo
        xy = [(-1, -1), (0, -1), (1, -1), (1, 0), (0, 0), (0, 1), (-1, 1)]
        p = [geo.addPoint(x, y, 0, size) for x, y in xy]
        lines = {  # name: (start, end) as indices into xy
            "b1": (0, 1), "b2": (1, 2), "r": (2, 3), "c1": (3, 4), "c2": (4, 5), "t": (5, 6),
            "l": (6, 0), "i": (1, 4),
        }  # fmt: skip
        ln = {k: geo.addLine(p[a], p[b]) for k, (a, b) in lines.items()}
        left = geo.addPlaneSurface([geo.addCurveLoop([ln["b1"], ln["i"], ln["c2"], ln["t"],
                                                      ln["l"]])])  # fmt: skip
        right = geo.addPlaneSurface([geo.addCurveLoop([ln["b2"], ln["r"], ln["c1"], -ln["i"]])])
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [left], 1, "left")
        gmsh.model.addPhysicalGroup(2, [right], 2, "right")
        gmsh.model.addPhysicalGroup(1, [ln["c1"], ln["c2"]], 11, "corner")
        gmsh.model.addPhysicalGroup(1, [ln[k] for k in ("b1", "b2", "r", "t", "l")], 12, "outer")
        gmsh.model.addPhysicalGroup(1, [ln["i"]], 13, "interface")
        gmsh.model.mesh.generate(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def physical_measures(path) -> dict[tuple[int, int, str], float]:
    """Read back with gmsh itself: {(dim, tag, name): total length (curves) or area
    (surfaces)} of every physical group's elements."""
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        tags, coords, _ = gmsh.model.mesh.getNodes()
        xyz = np.zeros((int(tags.max()) + 1, 3))
        xyz[tags.astype(int)] = coords.reshape(-1, 3)
        out = {}
        for dim, tag in gmsh.model.getPhysicalGroups():
            total = 0.0
            for ent in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
                types, _, nodes = gmsh.model.mesh.getElements(dim, ent)
                for t, n in zip(types, nodes):
                    k = gmsh.model.mesh.getElementProperties(t)[3]  # nodes per element
                    x = xyz[n.astype(int).reshape(-1, k)][:, : dim + 1]
                    if dim == 1:
                        total += float(np.linalg.norm(x[:, 1] - x[:, 0], axis=1).sum())
                    else:
                        e1, e2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
                        total += float(
                            0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
                        )
            out[(dim, tag, gmsh.model.getPhysicalName(dim, tag))] = total
        return out
    finally:
        gmsh.finalize()


def test_ten_cycles_on_a_gmsh_file_keep_tags_lengths_areas_and_fields(tmp_path):
    """Ten cycles of the L-shape example's loop (solve, metric of u_h, adapt, alternately
    finer and coarser) on a .msh 4.1 file with two materials and three physical curves,
    each cycle written as .msh and read back by gmsh: the same physical groups (dimension,
    tag, name), each curve's length and material's area those of the input to 1e-12
    (all pieces are straight); the labels' areas in memory too. A field carried through
    the ten transfers is bit for bit the input's at the vertices that survived unmoved,
    a linear field exact everywhere, and the final field interpolated back at the input's
    vertices gives the input's values there."""
    src = tmp_path / "lshape.msh"
    write_lshape(src)
    want = physical_measures(src)
    assert {k[2] for k in want} == {*AREAS, *LENGTHS}
    for (dim, _, name), value in want.items():
        assert value == pytest.approx((AREAS if dim == 2 else LENGTHS)[name], rel=1e-12)
    mesh0 = mesh = odtmesh.read(src)
    p0 = np.asarray(mesh0.points)
    labels0 = np.unique(np.asarray(mesh0.labels))
    field = np.sin(3 * p0[:, 0]) * np.cos(2 * p0[:, 1]) + p0[:, 0] ** 3  # not linear
    linear = 2 * p0[:, 0] - 3 * p0[:, 1] + 0.5
    chain = np.arange(len(p0))  # each vertex's input vertex, -1 once new or moved
    u, _ = lshape.solve(p0, np.asarray(mesh0.cells))
    for cycle in range(1, 11):
        count = 300 if cycle % 2 else 450
        metric = lshape.metric_of(np.asarray(mesh.points), np.asarray(mesh.cells), u)
        res = odtmesh.adapt(mesh, metric, vertices=count)
        assert abs(len(res.mesh.points) - count) <= 0.02 * count
        p_old, p = np.asarray(mesh.points), np.asarray(res.mesh.points)
        parents = res.vertex_parents
        kept = parents >= 0
        same = np.zeros(len(p), dtype=bool)
        same[kept] = np.all(p[kept] == p_old[parents[kept]], axis=1)
        chain = np.where(same, chain[np.maximum(parents, 0)], -1)
        field, linear = res.transfer(field), res.transfer(linear)
        mesh = res.mesh
        out = tmp_path / f"cycle{cycle}.msh"
        odtmesh.write(mesh, out)
        got = physical_measures(out)
        assert set(got) == set(want), f"cycle {cycle}: the physical groups changed"
        for key, value in want.items():
            assert got[key] == pytest.approx(value, rel=1e-12), f"cycle {cycle}: {key}"
        lab = np.asarray(mesh.labels)
        assert np.array_equal(np.unique(lab), labels0)
        vol = np.abs(signed_volumes(p, np.asarray(mesh.cells)))
        assert sorted(vol[lab == t].sum() for t in labels0) == pytest.approx([1.0, 2.0], rel=1e-12)
        u, _ = lshape.solve(p, np.asarray(mesh.cells))
    survived = chain >= 0
    assert survived.sum() >= 7  # at least the L's six corners and the interface's end
    assert np.array_equal(field[survived], (np.sin(3 * p0[:, 0]) * np.cos(2 * p0[:, 1])
                                            + p0[:, 0] ** 3)[chain[survived]])  # fmt: skip
    assert np.abs(linear - (2 * p[:, 0] - 3 * p[:, 1] + 0.5)).max() < 1e-12
    # and back: the final field at the input's vertices
    cells = np.asarray(mesh.cells)
    at = locate(p, cells, p0, np.asarray(mesh0.cells), np.zeros(len(mesh0.cells), dtype=np.int64),
                np.arange(len(p0)))  # fmt: skip
    back = interpolate(field, cells, at)
    there = chain[survived]
    start = np.sin(3 * p0[:, 0]) * np.cos(2 * p0[:, 1]) + p0[:, 0] ** 3
    assert np.abs(back[there] - start[there]).max() <= 1e-14 * np.abs(start).max()
    assert (
        np.abs(interpolate(linear, cells, at) - (2 * p0[:, 0] - 3 * p0[:, 1] + 0.5)).max() < 1e-12
    )


def _check_loops(out: dict, counts) -> None:
    """Each loop made one mesh per cycle, odtmesh on its counts, each MMG loop within
    COUNT_MATCH of odtmesh's count, errors finite and falling from cycle to cycle."""
    odt = out["odtmesh"]
    assert len(odt) == len(counts)
    for row, n in zip(odt, counts):
        assert abs(row.n - n) <= 0.03 * n
    for name, rows in out.items():
        if name in ("uniform", "odtmesh"):
            continue
        assert len(rows) == len(odt)
        for a, b in zip(odt, rows):
            assert abs(b.n - a.n) <= COUNT_MATCH * a.n, name
    for name, rows in out.items():
        e = [r.error for r in rows]
        assert all(np.isfinite(e)) and e[-1] < e[0], name
        if name != "uniform":
            assert all(0 < r.worst <= 1 for r in rows), name


def test_the_lshape_example_two_cycles():
    out = lshape.run(counts=(150, 300), uniform=(2, 3))
    _check_loops(out, (150, 300))
    assert set(out) == {"uniform", "odtmesh", *lshape.MMG}
    text = lshape.report(out, "energy error", 1.0)
    assert "odtmesh against MMG2D, cycle by cycle" in text


def test_the_layer_example_two_cycles():
    out = layer.run(counts=(1000, 2000), uniform=(3, 4))
    _check_loops(out, (1000, 2000))


@pytest.mark.slow
def test_the_3d_example_two_cycles():
    """(About 15 s: tetrahedra, and MMG3D's remeshings to match the counts.)"""
    out = box3d.run(counts=(300, 600), uniform=(0, 1))
    _check_loops(out, (300, 600))
