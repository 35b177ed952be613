"""--free-boundary: sliding along the input's polyline, corners, interfaces, pins."""

from __future__ import annotations

import shutil

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES, paper_square

import odtmesh
from odtmesh.boundary import curves, feature_edges
from odtmesh.cli import cli


def on_polyline(points, segments, tol=1e-9):
    """Distance of each point to the nearest input segment (a, b) is at most tol."""
    a, b = segments[:, 0], segments[:, 1]
    ab = b - a
    out = []
    for p in points:
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        out.append(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))
    return np.array(out) <= tol


def test_square_anisotropic_free_boundary():
    pts, cells = paper_square(12)
    m = odtmesh.Mesh(pts, cells)
    fixed = odtmesh.smooth(m, "odt1", "quad:20,0,2", sweeps=20)
    free = odtmesh.smooth(m, "odt1", "quad:20,0,2", sweeps=20, free_boundary=True)
    p = np.asarray(free.mesh.points)
    corners = np.flatnonzero(np.all(np.isin(pts, [0.0, 1.0]), axis=1))
    assert len(corners) == 4 and np.array_equal(p[corners], pts[corners])
    bnd = m.fixed
    on_side = (p[:, 0] == 0) | (p[:, 0] == 1) | (p[:, 1] == 0) | (p[:, 1] == 1)
    assert np.all(on_side[bnd])
    assert abs(free.mesh.volumes.sum() - 1.0) < 1e-12
    assert np.all(free.mesh.volumes > 0)
    assert sum(r.boundary_moved for r in free.records) > 0
    assert free.records[-1].error < fixed.records[-1].error
    e = [r.error for r in free.records]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(e, e[1:]))


def test_two_materials_stay_on_their_polylines(tmp_path):
    src = tmp_path / "two.msh"
    shutil.copy(SAMPLES / "two_materials.msh", src)
    m = odtmesh.read(src)
    segs = np.asarray(m.points)[feature_edges(m)]
    out = tmp_path / "out.msh"
    r = CliRunner().invoke(cli, ["smooth", str(src), "-o", str(out), "--free-boundary", "-q"])
    assert r.exit_code == 0, r.stderr
    a, b = meshio.read(src), meshio.read(out)
    moved = np.linalg.norm(a.points - b.points, axis=1) > 0
    cv = curves(m)
    assert moved[cv.sliders].any()
    assert np.all(on_polyline(b.points[cv.sliders, :2], segs))

    def area(mesh, tag):
        tot = 0.0
        for blk, phys in zip(mesh.cells, mesh.cell_data["gmsh:physical"]):
            if blk.type == "triangle":
                x = mesh.points[blk.data[phys == tag], :2]
                u, v = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
                tot += 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]).sum()
        return tot

    for tag in (1, 2):
        assert abs(area(b, tag) / area(a, tag) - 1) < 0.005
    for pa, pb in zip(a.cell_data["gmsh:physical"], b.cell_data["gmsh:physical"]):
        assert np.array_equal(pa, pb)
    # the line blocks (boundary 10, interface 20) are still edges of the triangulation
    tri = np.concatenate([blk.data for blk in b.cells if blk.type == "triangle"])
    edges = {frozenset(e) for t in tri.tolist() for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    for blk in b.cells:
        if blk.type == "line":
            assert all(frozenset(e) in edges for e in blk.data.tolist())


def test_slide_is_the_exact_minimiser_on_a_straight_side():
    # one slider on the bottom side, moved by slide() alone; brute force along the side
    from odtmesh import kernels
    from odtmesh.boundary import slide
    from odtmesh.quality import quadratic_cell_errors

    pts, cells = paper_square(3, per_side=6, interior=12)
    m = odtmesh.Mesh(pts, cells)
    cv = curves(m)
    bottom = np.flatnonzero(pts[cv.sliders, 1] == 0.0)
    i = int(bottom[np.argmin(pts[cv.sliders[bottom], 0])])
    v = int(cv.sliders[i])
    h = np.array([[3.0, 1.0], [1.0, 2.0]])
    p = np.array(m.points)
    c = np.array(m.cells, dtype=np.int64)
    ptr, inc_t, inc_k = kernels.incidence(c, len(p))
    n = slide(p, c, ptr, inc_t, inc_k, cv, np.array([i]), h[None], 0.01)
    got = p[v]
    assert n == 1 and got[1] == 0.0
    star = np.flatnonzero((c == v).any(axis=1))
    lo, hi = pts[cv.prev[i], 0], pts[cv.next[i], 0]
    lo, hi = min(lo, hi), max(lo, hi)
    best, bx = np.inf, None
    for x in np.linspace(lo, hi, 20001)[1:-1]:
        q = pts.copy()
        q[v] = [x, 0.0]
        vol = odtmesh.geometry.signed_volumes(q, c[star])
        if np.any(vol < 0.01 * vol.mean()):
            continue
        err = quadratic_cell_errors(q, c[star], h).sum()
        if err < best:
            best, bx = err, x
    assert abs(got[0] - bx) <= (hi - lo) / 20000 * 1.5
    # the arclength the slider now has names the same point
    assert np.allclose(cv.position(np.array([cv.s[v]]))[0], got, atol=1e-14)


def test_boundary_bad_input(tmp_path):
    sq = str(SAMPLES / "square.vtu")
    two = str(SAMPLES / "two_materials.msh")
    o = str(tmp_path / "o.vtu")
    for args in (
        ["--free-boundary", "--corner-angle", "0"],
        ["--free-boundary", "--corner-angle", "180"],
        ["--fix-tag", "gmsh:physical=10"],
    ):
        r = CliRunner().invoke(cli, ["smooth", sq, "-o", o, *args])
        assert r.exit_code == 2, args
    for tag, word in (
        ("nope", "no physical group"),
        ("gmsh:physical=99", "names no vertex"),
        ("gmsh:physical=x", "not an integer"),
        ("zz=1", "no cell or point data"),
    ):
        r = CliRunner().invoke(
            cli, ["smooth", two, "-o", str(tmp_path / "o.msh"), "--free-boundary", "--fix-tag", tag]
        )
        assert r.exit_code == 1 and word in r.stderr and r.stderr.startswith("odtmesh: error:"), (
            tag,
            r.stderr,
        )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("tag", ["interface", "gmsh:physical=20"])
def test_fix_tag_pins_a_physical_group(tmp_path, tag):
    out = tmp_path / "o.msh"
    r = CliRunner().invoke(
        cli,
        [
            "smooth",
            str(SAMPLES / "two_materials.msh"),
            "-o",
            str(out),
            "-q",
            "--free-boundary",
            "--fix-tag",
            tag,
        ],
    )
    assert r.exit_code == 0, r.stderr
    a, b = meshio.read(SAMPLES / "two_materials.msh"), meshio.read(out)
    iface = np.concatenate(
        [
            blk.data
            for blk, p in zip(a.cells, a.cell_data["gmsh:physical"])
            if blk.type == "line" and (p == 20).all()
        ]
    ).ravel()
    assert np.array_equal(a.points[iface], b.points[iface])
    outer = np.concatenate(
        [
            blk.data
            for blk, p in zip(a.cells, a.cell_data["gmsh:physical"])
            if blk.type == "line" and (p == 10).all()
        ]
    ).ravel()
    assert np.any(a.points[outer] != b.points[outer])


def test_boundary_touching_itself_keeps_the_pinch_vertex():
    # two squares of random interior points sharing one corner: the boundary is not a
    # manifold curve there; that vertex is kept, the rest slides
    a_pts, a_cells = paper_square(1, per_side=5, interior=12)
    b_pts = a_pts + 1.0
    pinch_a = int(np.flatnonzero(np.all(a_pts == 1.0, axis=1))[0])
    pinch_b = int(np.flatnonzero(np.all(b_pts == 1.0, axis=1))[0])
    keep = np.arange(len(b_pts)) != pinch_b
    remap = np.cumsum(keep) - 1 + len(a_pts)
    remap[pinch_b] = pinch_a
    pts = np.vstack([a_pts, b_pts[keep]])
    cells = np.vstack([a_cells, remap[a_cells]])
    m = odtmesh.Mesh(pts, cells)
    cv = curves(m)
    assert pinch_a in cv.corners
    r = odtmesh.smooth(m, "odt1", "quad:20,0,2", sweeps=5, free_boundary=True)
    assert np.array_equal(r.mesh.points[pinch_a], pts[pinch_a])
    assert np.all(r.mesh.volumes > 0) and abs(r.mesh.volumes.sum() - 2.0) < 1e-12
