"""--free-boundary: sliding on the geometric model's curves (the input's polyline on
straight pieces), corners, interfaces, pins."""

from __future__ import annotations

import shutil

import meshio
import numpy as np
import pytest
import reference
from click.testing import CliRunner
from conftest import SAMPLES, midpoint_error, paper_square

import odtmesh
from odtmesh.cli.group import cli
from odtmesh.model import build as build_model
from odtmesh.smoothing.boundary import AREA_TOLERANCE, curves, feature_edges


def on_polyline(points, segments, tol=1e-9):
    """Distance of each point to the nearest input segment (a, b) is at most tol."""
    a, b = segments[:, 0], segments[:, 1]
    ab = b - a
    out = []
    for p in points:
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        out.append(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))
    return np.array(out) <= tol


#: how far a curve vertex may be from the model after sliding: it is put on the model's
#: cubic itself, so this is rounding (and the 16 digits of a mesh file)
ON_MODEL = 1e-9


def off_model(model, points, hints):
    """The distance of each point from the model: from its closest point on the curve of
    its hint (a vertex's own input curve, ``model.vertex_hint``: it must not have left
    it), or from the nearest piece for a hint of -1 (a vertex that joined the boundary)."""
    points, hints = np.asarray(points, dtype=float), np.asarray(hints)
    q, _ = model.project(points, hints)
    d = np.linalg.norm(q - points, axis=1)
    lost = hints < 0
    d[lost] = model.distances(points[lost])
    return d


def on_sides(points, lo, hi):
    """Whether each point is exactly (not within a tolerance) on a side of the box."""
    p = np.asarray(points)
    return np.any((p == np.asarray(lo)) | (p == np.asarray(hi)), axis=1)


def boundary_vertices(mesh):
    c, nb = np.asarray(mesh.cells), np.asarray(mesh.neighbours)
    t, k = np.nonzero(nb < 0)
    return np.unique(np.r_[c[t, (k + 1) % 3], c[t, (k + 2) % 3]])


def test_square_anisotropic_free_boundary():
    """The paper's second example (Figure 7): f = 10x^2 + y^2, 20 sweeps, boundary freed."""
    pts, cells = paper_square(12)
    m = odtmesh.Mesh(pts, cells)
    fixed = odtmesh.smooth(m, "odt1", "quad:20,0,2", sweeps=20)
    free = odtmesh.smooth(m, "odt1", "quad:20,0,2", sweeps=20, free_boundary=True)
    out = odtmesh.Mesh(free.mesh.points, free.mesh.cells)  # a valid mesh
    p = np.asarray(out.points)
    corners = np.flatnonzero(np.all(np.isin(pts, [0.0, 1.0]), axis=1))
    assert len(corners) == 4 and np.array_equal(p[corners], pts[corners])
    bnd = boundary_vertices(out)
    assert np.all((p[bnd, 0] == 0) | (p[bnd, 0] == 1) | (p[bnd, 1] == 0) | (p[bnd, 1] == 1))
    assert abs(out.volumes.sum() - 1.0) < 1e-12
    assert np.all(out.volumes > 0)

    def vertical(points, b):
        return int(np.sum(points[b, 0] == 0)), int(np.sum(points[b, 0] == 1))

    before, after = vertical(pts, boundary_vertices(m)), vertical(p, bnd)
    assert after[0] < before[0] and after[1] < before[1]
    assert sum(r.boundary_moved for r in free.records) > 0
    assert sum(r.left_boundary for r in free.records) > 0
    assert free.records[-1].error < fixed.records[-1].error
    e = [r.error for r in free.records]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(e, e[1:]))
    # without transitions the vertices stay on their sides
    kept = odtmesh.smooth(
        m,
        "odt1",
        "quad:20,0,2",
        sweeps=5,
        free_boundary=True,
        options=odtmesh.SmoothOptions(transitions=False),
    )
    assert vertical(np.asarray(kept.mesh.points), boundary_vertices(m)) == before


def test_transition_odt_point_minimises_the_star_error():
    """The point a transition moves a vertex to (``_odt_point``, eq. (16) on a closed
    fan) against an independent value: the minimiser, by scipy, of the fan's
    interpolation error of f = (y - x)^T h (y - x) / 2 computed here by the edge-midpoint
    rule (exact for quadratics), and the fan's area by the shoelace formula."""
    from scipy.optimize import minimize

    from odtmesh.smoothing.transitions import _odt_point

    h = np.diag([20.0, 2.0])
    rng = np.random.default_rng(0)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 7))
    ring = np.c_[np.cos(ang), np.sin(ang)] * rng.uniform(0.8, 1.2, (7, 1))
    p, q = ring, np.roll(ring, -1, axis=0)
    x = np.array([0.05, -0.02])

    def f(z):
        d = z - x
        return 0.5 * np.einsum("...i,ij,...j->...", d, h, d)

    def fan_error(y):
        pts = np.vstack([y, ring])
        cells = np.c_[np.zeros(7, int), np.arange(1, 8), np.roll(np.arange(1, 8), -1)]
        return midpoint_error(pts, cells, f).sum()

    best = minimize(fan_error, x, method="Nelder-Mead",
                    options={"xatol": 1e-12, "fatol": 1e-16, "maxiter": 4000}).x  # fmt: skip
    y, area, _ = _odt_point(x, p, q, h)
    assert np.linalg.norm(y - best) < 1e-7
    shoelace = 0.5 * np.sum(
        ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1]
    )
    assert area == pytest.approx(shoelace, rel=1e-13)


def test_two_materials_stay_on_their_curves(tmp_path):
    """The square's sides stay exactly on their lines; the circular interface's vertices
    slide on the model's curve (not the input's 24-gon), the corners stay, each
    material's area within the budget, the tags and line blocks kept."""
    src = tmp_path / "two.msh"
    shutil.copy(SAMPLES / "two_materials.msh", src)
    m = odtmesh.read(src)
    model = build_model(m)
    out = tmp_path / "out.msh"
    r = CliRunner().invoke(cli, ["smooth", str(src), "-o", str(out), "--free-boundary", "-q"])
    assert r.exit_code == 0, r.stderr
    a, b = meshio.read(src), meshio.read(out)
    moved = np.linalg.norm(a.points - b.points, axis=1) > 0
    cv = curves(m)
    assert moved[cv.sliders].any()
    assert np.array_equal(b.points[cv.corners], a.points[cv.corners])
    # the sliders: on their own curve of the model; the interface's off the 24-gon
    hint = model.vertex_hint[cv.sliders]
    assert off_model(model, b.points[cv.sliders, :2], hint).max() <= ON_MODEL
    iface = cv.sliders[~on_sides(a.points[cv.sliders, :2], 0.0, 1.0)]
    segs = np.asarray(m.points)[feature_edges(m)]
    assert len(iface) and (~on_polyline(b.points[iface, :2], segs)).sum() >= len(iface) // 2

    def area(mesh, tag):
        tot = 0.0
        for blk, phys in zip(mesh.cells, mesh.cell_data["gmsh:physical"]):
            if blk.type == "triangle":
                x = mesh.points[blk.data[phys == tag], :2]
                u, v = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
                tot += 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]).sum()
        return tot

    for tag in (1, 2):  # the promised bound
        assert abs(area(b, tag) / area(a, tag) - 1) <= AREA_TOLERANCE
    # every output triangle has the tag of the input material its centroid lies in
    ta = np.concatenate([blk.data for blk in a.cells if blk.type == "triangle"])
    pa = np.concatenate(
        [p for blk, p in zip(a.cells, a.cell_data["gmsh:physical"]) if blk.type == "triangle"]
    )
    tb = np.concatenate([blk.data for blk in b.cells if blk.type == "triangle"])
    pb = np.concatenate(
        [p for blk, p in zip(b.cells, b.cell_data["gmsh:physical"]) if blk.type == "triangle"]
    )
    x = a.points[ta, :2]
    for tri, tag in zip(tb, pb):
        c = b.points[tri, :2].mean(axis=0)
        u, v, w = x[:, 0], x[:, 1], x[:, 2]
        det = (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])
        l1 = ((c[0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (c[1] - u[:, 1]) * (w[:, 0] - u[:, 0])) / det
        l2 = ((v[:, 0] - u[:, 0]) * (c[1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (c[0] - u[:, 0])) / det
        inside = (l1 >= -1e-12) & (l2 >= -1e-12) & (l1 + l2 <= 1 + 1e-12)
        assert inside.any() and set(pa[inside].tolist()) == {tag}
    # the boundary and interface vertices of the output lie on the model (the outer
    # boundary's exactly on the square's sides)
    om = odtmesh.read(out)
    bv = np.unique(feature_edges(om))
    op = np.asarray(om.points)
    assert off_model(model, op[bv], model.vertex_hint[bv]).max() <= ON_MODEL
    assert np.all(on_sides(op[boundary_vertices(om)], 0.0, 1.0))
    # the line blocks (boundary 10, interface 20) are still edges of the triangulation
    tri = np.concatenate([blk.data for blk in b.cells if blk.type == "triangle"])
    edges = {frozenset(e) for t in tri.tolist() for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    for blk in b.cells:
        if blk.type == "line":
            assert all(frozenset(e) in edges for e in blk.data.tolist())


def test_slide_is_the_exact_minimiser_on_a_straight_side():
    # one slider on the bottom side, moved by slide() alone; brute force along the side
    from odtmesh.kernels import topology
    from odtmesh.kernels.interpolation import quadratic_cell_errors
    from odtmesh.smoothing.boundary import slide

    pts, cells = paper_square(3, per_side=6, interior=12)
    m = odtmesh.Mesh(pts, cells)
    cv = curves(m)
    bottom = np.flatnonzero(pts[cv.sliders, 1] == 0.0)
    i = int(bottom[np.argmin(pts[cv.sliders[bottom], 0])])
    v = int(cv.sliders[i])
    h = np.array([[3.0, 1.0], [1.0, 2.0]])
    p = np.array(m.points)
    c = np.array(m.cells, dtype=np.int64)
    ptr, inc_t, inc_k = topology.incidence(c, len(p))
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
        vol = reference.signed_volumes(q, c[star])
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
        if tag == "nope":  # the groups the user can name, not meshio's gmsh: entries
            assert "(there is: boundary, disc, interface, outer)" in r.stderr, r.stderr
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


def test_transitions_edit_the_boundary_line_elements(tmp_path):
    """gmsh line elements on the boundary follow the vertices that leave or join it:
    afterwards the lines are exactly the boundary edges, with their physical tag."""
    pts, cells = paper_square(12)
    m = odtmesh.Mesh(pts, cells)
    c, nb = np.asarray(m.cells), np.asarray(m.neighbours)
    t, k = np.nonzero(nb < 0)
    lines = np.c_[c[t, (k + 1) % 3], c[t, (k + 2) % 3]]
    src = tmp_path / "sq.msh"
    tags = [np.ones(len(cells), dtype=int), np.full(len(lines), 7)]
    meshio.write(
        src,
        meshio.Mesh(
            np.c_[pts, np.zeros(len(pts))],
            [("triangle", cells), ("line", lines)],
            cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags},
        ),
        file_format="gmsh22",
        binary=False,
    )
    out = tmp_path / "out.msh"
    args = ["smooth", str(src), "-o", str(out), "--free-boundary", "--metric", "quad:20,0,2"]
    r = CliRunner().invoke(cli, [*args, "-n", "20", "--log", str(tmp_path / "l.csv"), "-q"])
    assert r.exit_code == 0, r.stderr
    log = (tmp_path / "l.csv").read_text().splitlines()
    head = log[0].split(",")
    moved = [
        int(row.split(",")[head.index("left_boundary")])
        + int(row.split(",")[head.index("joined_boundary")])
        for row in log[1:]
    ]
    assert sum(moved) > 0
    b = meshio.read(out)
    om = odtmesh.read(out)
    c, nb = np.asarray(om.cells), np.asarray(om.neighbours)
    t, k = np.nonzero(nb < 0)
    boundary = {frozenset(e) for e in np.c_[c[t, (k + 1) % 3], c[t, (k + 2) % 3]].tolist()}
    assert {frozenset(e) for e in b.cells_dict["line"].tolist()} == boundary
    assert np.all(b.cell_data_dict["gmsh:physical"]["line"] == 7)
    assert abs(np.abs(om.volumes).sum() - 1.0) < 1e-12


def test_line_search_with_free_boundary():
    pts, cells = paper_square(10)
    m = odtmesh.Mesh(pts, cells)
    spec = "expr:exp(-((sqrt((x+0.1)**2+(y+0.1)**2)-0.5)/0.1)**2)+0.5*((x+0.1)**2+(y+0.1)**2)"
    r = odtmesh.smooth(
        m,
        "odt2",
        spec,
        sweeps=3,
        free_boundary=True,
        options=odtmesh.SmoothOptions(line_search=True),
    )
    out = odtmesh.Mesh(r.mesh.points, r.mesh.cells)
    p = np.asarray(out.points)
    bnd = boundary_vertices(out)
    assert np.all((p[bnd, 0] == 0) | (p[bnd, 0] == 1) | (p[bnd, 1] == 0) | (p[bnd, 1] == 1))
    assert abs(out.volumes.sum() - 1.0) < 1e-12
    assert sum(x.boundary_moved for x in r.records) > 0
    assert r.records[-1].error < r.records[0].error


def coarse_disc_mesh(path, size):
    """A gmsh mesh of an ellipse (about 20 edges) inside a rectangle, two materials."""
    import gmsh

    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        occ = gmsh.model.occ
        box, disc = occ.addRectangle(0, 0, 0, 2, 1.5), occ.addDisk(0.9, 0.7, 0, 0.35, 0.25)
        occ.fragment([(2, box)], [(2, disc)])
        occ.synchronize()
        surfs = sorted((occ.getMass(2, t), t) for _, t in gmsh.model.getEntities(2))
        gmsh.model.addPhysicalGroup(2, [surfs[0][1]], 1)
        gmsh.model.addPhysicalGroup(2, [surfs[1][1]], 2)
        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def material_areas(m):
    x = np.asarray(m.points)[np.asarray(m.cells)]
    u, v = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    a = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    return {int(g): a[np.asarray(m.labels) == g].sum() for g in np.unique(m.labels)}


@pytest.mark.parametrize("metric", ["iso", "quad:10,0,1", "expr:exp(3*x)*y**2"])
def test_sliding_on_curves_keeps_each_material_area(tmp_path, monkeypatch, metric):
    """On a curved interface a vertex slides on the model's curve, off the input's
    polyline: each material's area may change by at most AREA_TOLERANCE. On the model
    the change is far smaller than across the polyline's bends was, so the budget's
    effect is shown with a tight one as well (AREA_TOLERANCE / 50): the change keeps
    within it, while the same run without the budget changes the area by far more (the
    case is not trivially met). The rectangle's sides stay exactly on their lines, the
    corners fixed, every curve vertex on its own curve of the model."""
    from odtmesh.smoothing import boundary

    src = tmp_path / "disc.msh"
    coarse_disc_mesh(src, 0.09)
    m = odtmesh.read(src)
    before = material_areas(m)
    model = build_model(m)
    cv = curves(m)
    p0 = np.asarray(m.points)
    tolerance = boundary.AREA_TOLERANCE
    tight = tolerance / 50
    change = {}
    for tol in (tolerance, tight, 1.0):
        monkeypatch.setattr(boundary, "AREA_TOLERANCE", tol)
        r = odtmesh.smooth(m, "odt1", metric=metric, sweeps=20, free_boundary=True)
        out = r.mesh
        p = np.asarray(out.points)
        bv = np.unique(feature_edges(out))
        assert off_model(model, p[bv], model.vertex_hint[bv]).max() <= ON_MODEL
        assert np.all(on_sides(p[boundary_vertices(out)], 0.0, [2.0, 1.5]))
        assert np.array_equal(p[cv.corners], p0[cv.corners])
        after = material_areas(out)
        change[tol] = max(abs(after[g] / before[g] - 1) for g in before)
        assert abs(sum(after.values()) - sum(before.values())) < 1e-12
    assert 0 < change[tolerance] <= tolerance + 1e-12
    assert 0 < change[tight] <= tight + 1e-12
    assert change[1.0] > 1.4 * tight
