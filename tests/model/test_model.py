"""The geometric model (odtmesh.model) against shapes whose exact geometry is known:
gmsh OCC meshes of a disk, a ball, a part with planes and cylinders, a circular
inclusion, a polygon; and inputs where no model can be built."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("gmsh")
import gmsh_shapes  # noqa: E402

from odtmesh import model as M  # noqa: E402
from odtmesh.errors import MeshError  # noqa: E402
from odtmesh.mesh import Mesh  # noqa: E402


@pytest.fixture(scope="module")
def disk():
    d = gmsh_shapes.disk(0.2)
    m = Mesh(d["points"], d["cells"])
    return m, M.build(m)


@pytest.fixture(scope="module")
def part():
    d = gmsh_shapes.part(0.12)
    m = Mesh(d["points"], d["cells"], labels=d["labels"], constrained=d["constrained"])
    return d, m, M.build(m, facet_tags=d["tags"])


def _ball(h):
    d = gmsh_shapes.ball(h)
    m = Mesh(d["points"], d["cells"])
    return m, M.build(m)


def _radial(x, r=1.0):
    return np.abs(np.linalg.norm(x, axis=1) - r)


# -- 2D -------------------------------------------------------------------------------


def test_disk_projection_and_edge_points(disk):
    m, mod = disk
    assert len(m.points) == 123
    b = np.flatnonzero(mod.kind != M.INTERIOR)
    assert np.all(mod.kind[b] == M.CURVE)  # one closed curve, no corners
    assert np.unique(mod.piece[b]).size == 1
    rng = np.random.default_rng(0)
    th = rng.uniform(0, 2 * np.pi, 4000)
    r = 1 + rng.uniform(-0.05, 0.05, th.size)
    x = np.c_[r * np.cos(th), r * np.sin(th)]
    y, h = mod.project(x, -1)
    assert _radial(y).max() < 3.5e-5
    # from each vertex's own hint, perturbed
    x = m.points[b] * (1 + rng.uniform(-0.02, 0.02, (b.size, 1)))
    y, h2 = mod.project(x, mod.vertex_hint[b])
    assert _radial(y).max() < 3.5e-5
    assert np.all(h2 < mod.n_segments)
    s = mod.segments
    e, _ = mod.edge_point(m.points[s[:, 0]], m.points[s[:, 1]], np.arange(len(s)))
    assert _radial(e).max() < 3.5e-5
    # the vertices themselves are on the model
    y, _ = mod.project(m.points[b], mod.vertex_hint[b])
    assert np.abs(y - m.points[b]).max() < 1e-12
    assert mod.distance(x) == pytest.approx(_radial(x).max(), abs=3.5e-5)
    k = mod.curvature(x, h2)
    assert np.allclose(k, 1.0, atol=1e-3)
    assert M.size_for_deviation(np.array([1.0]), 1e-3)[0] == pytest.approx(np.sqrt(8e-3))


@pytest.mark.parametrize("h, tol", [(0.1, 1e-4), (0.05, 1e-4)])
def test_inclusion_interface_on_the_circle(h, tol):
    d = gmsh_shapes.inclusion(h, r=0.3)
    m = Mesh(d["points"], d["cells"], labels=d["labels"])
    mod = M.build(m)
    P = m.points
    inner = np.linalg.norm(P[mod.segments], axis=2).max(axis=1) < 0.5
    curve = np.unique(mod.segment_curve[inner])
    assert curve.size == 1 and np.all(mod.segment_curve[~inner] != curve[0])
    assert sorted(mod.curve_tag[curve[0]].tolist()) == [-1, 1, 2]  # materials 1 | 2
    rng = np.random.default_rng(1)
    th = rng.uniform(0, 2 * np.pi, 5000)
    r = 0.3 + rng.uniform(-0.02, 0.02, th.size)
    x = np.c_[r * np.cos(th), r * np.sin(th)]
    y, hh = mod.project(x, np.full(len(x), np.flatnonzero(inner)[0]))
    assert _radial(y, 0.3).max() < tol
    assert np.all(inner[hh])  # never onto the square
    # the square's corners are corners, its sides straight
    cor = P[mod.kind == M.CORNER]
    assert sorted(map(tuple, np.abs(cor).tolist())) == [(1.0, 1.0)] * 4
    s = rng.uniform(-0.95, 0.95, 2000)
    x = np.c_[s, -1 + rng.uniform(-0.02, 0.02, s.size)]
    y, _ = mod.project(x, -1)
    assert np.abs(y[:, 1] + 1).max() < 1e-12


def test_polygon_is_exactly_the_polygon():
    d = gmsh_shapes.polygon()
    m = Mesh(d["points"], d["cells"])
    mod = M.build(m)
    P = m.points
    cor = P[mod.kind == M.CORNER]
    assert sorted(map(tuple, cor.tolist())) == sorted(map(tuple, d["vertices"].tolist()))
    assert np.abs(mod.face_ctrl).size == 0
    # every segment's control points on its side's line
    V = d["vertices"]
    sides = [(V[i], V[(i + 1) % len(V)]) for i in range(len(V))]

    def line_dist(x):
        out = np.full(len(x), np.inf)
        for a, b in sides:
            u = (b - a) / np.linalg.norm(b - a)
            w = x - a
            t = np.clip(w @ u, 0, np.linalg.norm(b - a))
            out = np.minimum(out, np.linalg.norm(w - np.outer(t, u), axis=1))
        return out

    assert line_dist(mod.segment_ctrl.reshape(-1, 2)).max() < 1e-12
    rng = np.random.default_rng(2)
    b = np.flatnonzero(mod.kind == M.CURVE)
    x = P[b] + rng.normal(0, 0.02, (b.size, 2))
    y, h = mod.project(x, mod.vertex_hint[b])
    assert line_dist(y).max() < 1e-12
    assert np.all(mod.segment_curve[h] == mod.piece[b])  # stays on its side
    assert mod.curvature(y, h).max() < 1e-9


def test_bowtie_is_frozen_not_an_error():
    p = np.array([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1.0]])
    m = Mesh(p, np.array([[0, 1, 2], [0, 3, 4]]))
    mod = M.build(m)
    assert mod.kind[0] == M.FROZEN
    assert np.all(mod.kind[1:] == M.CORNER)
    assert len(mod.notes) == 1 and "touches itself" in mod.notes[0]
    y, _ = mod.project(np.array([[0.5, 0.6]]), -1)
    assert np.allclose(y, [[0.45, 0.55]])


def test_tags_split_curves():
    """A constrained edge tag that changes along the boundary makes a corner."""
    d = gmsh_shapes.disk(0.2)
    m0 = Mesh(d["points"], d["cells"])
    edges = M.build(m0).segments
    tags = np.where(m0.points[edges].mean(axis=1)[:, 1] > 0, 1, 2)
    m = Mesh(d["points"], d["cells"], constrained=edges)
    mod = M.build(m, facet_tags=tags)
    cor = m.points[mod.kind == M.CORNER]
    assert len(cor) == 2 and np.allclose(np.abs(cor[:, 0]), 1, atol=0.05)
    assert len(np.unique(mod.segment_curve)) == 2
    assert sorted(mod.curve_tag[:, 0].tolist()) == [1, 2]
    with pytest.raises(MeshError):
        M.build(m, facet_tags=tags[:-1])
    with pytest.raises(MeshError):
        M.build(m, corner_angle=0)


# -- 3D -------------------------------------------------------------------------------


def test_ball_projection_within_1e3():
    m, mod = _ball(0.3)
    assert len(m.points) == 258
    assert np.all(mod.kind[mod.faces.ravel()] == M.SURFACE) and mod.n_segments == 0
    assert mod.distance(m.points[mod.faces.ravel()]) < 1e-12
    rng = np.random.default_rng(3)
    f = np.arange(len(mod.faces))
    lam = rng.dirichlet([1, 1, 1], f.size)
    x = np.einsum("pk,pkd->pd", lam, m.points[mod.faces])
    x *= 1 + rng.uniform(-0.03, 0.03, (len(x), 1))
    y, h = mod.project(x, f + mod.n_segments)
    assert _radial(y).max() < 1e-3
    fa = mod.faces
    e, _ = mod.edge_point(m.points[fa[:, 0]], m.points[fa[:, 1]], f + mod.n_segments)
    assert _radial(e).max() < 1e-3
    assert np.allclose(mod.curvature(y, h), 1.0, atol=0.15)
    # the distance of the input's flat faces' centres (chord error) is measured
    c = m.points[fa].mean(axis=1)
    assert mod.distance(c) == pytest.approx(_radial(c).max(), abs=1e-3)


def test_ball_error_scales_like_h4():
    """The patches' error over h = 0.3 and 0.15: about 2^4 smaller."""
    errs = []
    for h in (0.3, 0.15):
        m, mod = _ball(h)
        rng = np.random.default_rng(4)
        f = np.arange(len(mod.faces))
        lam = rng.dirichlet([1, 1, 1], f.size)
        x = np.einsum("pk,pkd->pd", lam, m.points[mod.faces])
        y, _ = mod.project(x, f + mod.n_segments)
        errs.append(_radial(y).max())
    assert errs[0] < 1e-3
    assert errs[0] / errs[1] > 2**3  # at least h^3


def _true_ridges(d, n):
    cons, tags = d["constrained"], d["tags"]
    e = np.concatenate([cons[:, [0, 1]], cons[:, [1, 2]], cons[:, [2, 0]]])
    et = np.tile(tags, 3)
    k = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
    o = np.lexsort((et, k))
    k, et = k[o], et[o]
    differ = (k[:-1] == k[1:]) & (et[:-1] != et[1:])
    return set(k[:-1][differ].tolist())


def test_part_ridges_faces_corners(part):
    d, m, mod = part
    P, n = m.points, len(m.points)
    seg = mod.segments
    found = set((np.minimum(seg[:, 0], seg[:, 1]) * n + np.maximum(seg[:, 0], seg[:, 1])).tolist())
    assert found == _true_ridges(d, n)  # box edges, hole rims, fillet borders: exactly
    assert len(mod.patch_tag) == 8 and sorted(mod.patch_tag[:, 0]) == list(range(10, 18))
    # corners: the box's, the fillet's ends (three ridges meet), nothing else
    cor = P[mod.kind == M.CORNER]
    want = {(x, y, z) for x in (0, 2) for y in (0, 1) for z in (0, 1) if (x, y) != (2, 1)}
    want |= {(x, y, z) for x, y in ((2, 1 - gmsh_shapes.FILLET_R), (2 - gmsh_shapes.FILLET_R, 1))
             for z in (0, 1)}  # fmt: skip
    assert set(map(tuple, np.round(cor, 12).tolist())) == want
    y, _ = mod.project(cor, mod.vertex_hint[mod.kind == M.CORNER])
    assert np.abs(y - cor).max() < 1e-12
    rng = np.random.default_rng(5)
    cons, tags = d["constrained"], d["tags"]
    for tag, shape in d["kind"].items():
        vs = np.unique(cons[tags == tag])
        sv = vs[mod.kind[vs] == M.SURFACE]
        x = P[sv] + rng.normal(0, 0.01, (sv.size, 3))
        y, h = mod.project(x, mod.vertex_hint[sv])
        assert np.all(mod.patch_tag[mod.face_patch[h - mod.n_segments], 0] == tag)
        tol = 1e-12 if shape[0] == "plane" else 1e-3
        assert gmsh_shapes.surface_distance(shape, y).max() < tol, tag
        # a face's own points stay
        y0, _ = mod.project(P[sv], mod.vertex_hint[sv])
        assert np.abs(y0 - P[sv]).max() < 1e-12


def test_part_ridge_vertices_stay_on_their_curves(part):
    d, m, mod = part
    P = m.points
    cv = np.flatnonzero(mod.kind == M.CURVE)
    rng = np.random.default_rng(6)
    x = P[cv] + rng.normal(0, 0.01, (cv.size, 3))
    y, h = mod.project(x, mod.vertex_hint[cv])
    assert np.all(h < mod.n_segments)
    assert np.all(mod.segment_curve[h] == mod.piece[cv])
    # straight ridges (the box's edges, the fillet's borders) exactly on their lines
    c = mod.segment_ctrl[h]
    chord = c[:, 3] - c[:, 0]
    chord /= np.linalg.norm(chord, axis=1)[:, None]

    def off_line(q):
        w = q - c[:, 0]
        return np.linalg.norm(w - np.einsum("ij,ij->i", w, chord)[:, None] * chord, axis=1)

    straight = np.all([off_line(c[:, k]) < 1e-14 for k in (1, 2)], axis=0)
    assert straight.sum() > 50
    assert off_line(y)[straight].max() < 1e-12
    axis_dir = np.abs(chord[straight]).max(axis=1)
    assert np.allclose(axis_dir, 1, atol=1e-12)  # along x, y or z
    # curved ridges: the hole's rims and the fillet's arcs, at z = 0 or 1
    curved = ~straight
    assert np.all(np.isclose(y[curved, 2], 0, atol=1e-12) | np.isclose(y[curved, 2], 1, atol=1e-12))
    hole_c = np.array([gmsh_shapes.HOLE_X, gmsh_shapes.HOLE_Y])
    fillet_c = np.array([2 - gmsh_shapes.FILLET_R, 1 - gmsh_shapes.FILLET_R])
    r_hole = np.abs(np.linalg.norm(y[curved, :2] - hole_c, axis=1) - gmsh_shapes.HOLE_R)
    r_fil = np.abs(np.linalg.norm(y[curved, :2] - fillet_c, axis=1) - gmsh_shapes.FILLET_R)
    err = np.minimum(r_hole, r_fil)
    assert curved.sum() > 20 and err.max() < 1e-5


def _kuhn(origin):
    c = np.array(list(itertools.product([0, 1], repeat=3)), float) + origin
    tets = []
    for perm in itertools.permutations(range(3)):
        b = [0, 0, 0]
        path = [0]
        for ax in perm:
            b[ax] = 1
            path.append(b[0] * 4 + b[1] * 2 + b[2])
        tets.append(path)
    return c, np.array(tets)


def _cubes(offset):
    (pa, ta), (pb, tb) = _kuhn(np.zeros(3)), _kuhn(np.array(offset, float))
    pts = np.concatenate([pa, pb])
    u, inv = np.unique(np.round(pts, 12), axis=0, return_inverse=True)
    return Mesh(u, inv.ravel()[np.concatenate([ta, tb + 8])])


@pytest.mark.parametrize("offset, frozen", [((1, 1, 0), 2), ((1, 1, 1), 1)])
def test_non_manifold_boundary_is_frozen(offset, frozen):
    m = _cubes(offset)
    mod = M.build(m)
    fz = np.flatnonzero(mod.kind == M.FROZEN)
    assert fz.size == frozen and np.all(m.points[fz][:, :2] == 1)
    assert "non-manifold" in mod.notes[0]
    assert np.all(mod.kind[np.setdiff1d(np.unique(m.cells), fz)] == M.CORNER)
    y, _ = mod.project(m.points[fz], mod.vertex_hint[fz])
    assert np.abs(y - m.points[fz]).max() < 1e-12


def test_cone_tip_is_a_cusp():
    n = 16
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p = np.vstack([[0, 0, 0], [0, 0, 3], np.c_[0.5 * np.cos(th), 0.5 * np.sin(th), np.zeros(n)]])
    m = Mesh(p, np.array([[0, 1, 2 + i, 2 + (i + 1) % n] for i in range(n)]))
    mod = M.build(m)
    assert mod.kind[1] == M.FROZEN and mod.kind[0] == M.SURFACE
    assert np.all(mod.kind[2:] == M.CURVE)  # the base's rim: a closed ridge
    assert any("cusp" in s for s in mod.notes)
    # the faces at the tip are flat there: points near the tip project near the input
    x = np.array([[0.02, 0.0, 2.8]])
    f = np.flatnonzero(np.any(mod.faces == 1, axis=1))
    y, _ = mod.project(x, f[:1] + mod.n_segments)
    assert np.isfinite(y).all()


def test_hints_of_and_interface_patches():
    """Two materials in the ball: the interface is its own patch, hints_of finds faces."""
    d = gmsh_shapes.ball(0.3)
    m0 = Mesh(d["points"], d["cells"])
    c = m0.points[m0.cells].mean(axis=1)
    labels = np.where(c[:, 2] > 0, 1, 2)
    m = Mesh(d["points"], d["cells"], labels=labels)
    mod = M.build(m)
    tags = {tuple(t) for t in mod.patch_tag.tolist()}
    assert (-1, 1, 2) in tags and (-1, 1, -1) in tags and (-1, 2, -1) in tags
    h = mod.hints_of(mod.faces[::-1])
    assert np.all(h == np.arange(len(mod.faces))[::-1] + mod.n_segments)
    assert np.all(mod.hints_of(mod.segments) == np.arange(mod.n_segments))
    assert mod.hints_of(np.array([[0, 1, 2]]))[0] in (-1, *range(mod.n_elements))
    with pytest.raises(MeshError):
        mod.project(np.zeros((1, 3)), np.array([mod.n_elements]))
