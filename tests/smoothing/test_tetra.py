"""Tetrahedra: every smoother moves the lone vertex of an octahedral star where its formula
puts it in 3D (the ring on a sphere, and stretched off it); reading and writing keep the
surface triangles."""

from __future__ import annotations

from itertools import combinations

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib import colormaps
from matplotlib.image import imread

import odtmesh
from odtmesh.cli.group import cli

RING = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
CELLS = np.array([[0, sx, sy, sz] for sx in (1, 2) for sy in (3, 4) for sz in (5, 6)])


def star(ring, x0):
    return np.vstack([x0, ring]), CELLS


def tet_volume(x):
    return abs(np.linalg.det(np.stack([x[1] - x[0], x[2] - x[0], x[3] - x[0]]))) / 6


def lemma1(x, h):
    s = sum((x[i] - x[j]) @ h @ (x[i] - x[j]) for i, j in combinations(range(4), 2))
    return tet_volume(x) * s / 40


def brute_odt(ring, x0, h):
    """Exact minimiser of the star's error: quadratic fit of sum Lemma 1 around x0."""
    rng = np.random.default_rng(0)
    offs = rng.uniform(-0.05, 0.05, (60, 3))
    q = []
    for o in offs:
        p, c = star(ring, x0 + o)
        q.append(sum(lemma1(p[t], h) for t in c))
    x, y, z = offs.T
    a = np.c_[np.ones_like(x), x, y, z, x * x, y * y, z * z, x * y, x * z, y * z]
    k = np.linalg.lstsq(a, np.array(q), rcond=None)[0]
    hess = np.array([[2 * k[4], k[7], k[8]], [k[7], 2 * k[5], k[9]], [k[8], k[9], 2 * k[6]]])
    return x0 + np.linalg.solve(hess, -k[1:4])


def move(ring, x0, smoother, metric="iso"):
    p, c = star(ring, x0)
    r = odtmesh.smooth(odtmesh.Mesh(p, c), smoother, metric, sweeps=1, swap=False)
    assert np.array_equal(r.mesh.points[1:], p[1:])
    return r.mesh.points[0]


def rel(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300)


STRETCH = [np.ones(3), np.array([1.3, 0.8, 1.1])]
X0 = np.array([0.08, -0.05, 0.06])


@pytest.mark.parametrize("scale", STRETCH)
def test_laplace_cvt1_cvt2_in_3d(scale):
    ring = RING * scale + [0.2, -0.1, 0.3]
    x0 = X0 + [0.2, -0.1, 0.3]
    assert rel(move(ring, x0, "laplace"), ring.mean(axis=0)) < 1e-12
    p, c = star(ring, x0)
    vols = np.array([tet_volume(p[t]) for t in c])
    cents = np.array([p[t].mean(axis=0) for t in c])
    assert rel(move(ring, x0, "cvt1"), (cents * vols[:, None]).sum(0) / vols.sum()) < 1e-12
    w = vols ** (1 - 3 / 2)  # eq. (14) with n = 3: no 2D shortcut
    assert rel(move(ring, x0, "cvt2"), (cents * w[:, None]).sum(0) / w.sum()) < 1e-12


def test_odt1_on_a_sphere_goes_to_the_centre():
    c = np.array([0.2, -0.1, 0.3])
    assert rel(move(RING * 2.0 + c, X0 + c, "odt1"), c) < 1e-12


@pytest.mark.parametrize("scale", STRETCH)
@pytest.mark.parametrize("spec", ["iso", "quad:4,0.5,3,0.2,0.1,2"])
def test_odt1_minimises_the_exact_error_in_3d(scale, spec):
    h = 2 * np.eye(3)
    if spec != "iso":
        h = np.array([[4, 0.5, 0.2], [0.5, 3, 0.1], [0.2, 0.1, 2.0]])
    c = np.array([0.2, -0.1, 0.3])
    ring = RING * scale + c
    assert rel(move(ring, X0 + c, "odt1", spec), brute_odt(ring, X0 + c, h)) < 1e-8


def test_tetra_file_roundtrip_keeps_surface(tmp_path):
    pts, cells = star(RING * [1.3, 0.8, 1.1], X0)
    surf = np.array([[t[1], t[2], t[3]] for t in CELLS])
    path = tmp_path / "t.vtu"
    meshio.write(
        path,
        meshio.Mesh(
            pts,
            [("triangle", surf), ("tetra", cells)],
            cell_data={"tag": [np.full(8, 7), np.full(8, 3)]},
        ),
    )
    out = tmp_path / "o.msh"
    r = CliRunner().invoke(cli, ["smooth", str(path), "-o", str(out), "--no-swap", "-n", "2", "-q"])
    assert r.exit_code == 0, r.stderr
    b = meshio.read(out)
    assert [c.type for c in b.cells] == ["triangle", "tetra"]
    vtu = tmp_path / "o.vtu"
    r = CliRunner().invoke(cli, ["smooth", str(path), "-o", str(vtu), "--no-swap", "-n", "2", "-q"])
    assert r.exit_code == 0 and np.array_equal(meshio.read(vtu).cell_data["tag"][1], np.full(8, 3))
    assert np.array_equal(b.cells[0].data, surf) and np.array_equal(b.points[1:], pts[1:])
    assert np.linalg.norm(b.points[0] - pts[0]) > 1e-3
    # with flips and the sliver stage (the defaults): the summary reports the dihedral
    # angles and the stage
    r = CliRunner().invoke(cli, ["smooth", str(path), "-o", str(tmp_path / "x.vtu")])
    assert r.exit_code == 0, r.stderr
    assert "min dihedral angle" in r.stderr and "sliver stage" in r.stderr
    assert "cells with" in r.stderr and "2-3, 3-2 and 4-4" in r.stderr
    r = CliRunner().invoke(
        cli, ["smooth", str(path), "-o", str(tmp_path / "x.vtu"), "--metric", "quad:1,0,1"]
    )
    assert r.exit_code == 1 and "6 numbers" in r.stderr and "H33" in r.stderr
    rho = tmp_path / "rho.vtu"
    meshio.write(rho, meshio.Mesh(pts, [("tetra", cells)], point_data={"rho": np.ones(len(pts))}))
    r = CliRunner().invoke(
        cli, ["smooth", str(rho), "-o", str(tmp_path / "y.vtu"), "--free-boundary"]
    )
    # --free-boundary: the octahedron's vertices are all corners, they stay
    assert r.exit_code == 0, r.stderr
    assert np.array_equal(meshio.read(tmp_path / "y.vtu").points[1:], pts[1:])


def theorem2_sum(points, cells, f):
    """Theorem 2 (eq. 6) without its integral: (1/4) sum |tau| sum_{k in tau} f(x_k). For
    a convex f this is Q(T, f, 1) + the integral of f over the domain, which moving an
    interior vertex does not change: differences of it are differences of the error."""
    return sum(tet_volume(points[t]) * f(points[t]).sum() for t in cells) / 4


def test_3d_expression_metric_and_density_field_move_the_vertex(tmp_path):
    """A skewed octahedral star, one sweep, no flips, no guard (each formula alone):
    a 3D expr: metric and a --density field move the lone vertex where their formulas
    put it, computed here independently."""
    rng = np.random.default_rng(3)
    ring = RING * [1.3, 0.8, 1.1] + rng.normal(0, 0.15, RING.shape)
    pts, cells = star(ring, X0)
    src, out = tmp_path / "star.vtu", tmp_path / "o.vtu"
    rho = 2.0 + pts[:, 0]  # a density rising with x
    meshio.write(src, meshio.Mesh(pts, [("tetra", cells)], point_data={"rho": rho}))

    def vertex(*args):
        base = ["smooth", str(src), "-o", str(out), "-q", "-n", "1", "--no-swap", "--no-guard"]
        r = CliRunner().invoke(cli, [*base, *args])
        assert r.exit_code == 0, r.stderr
        p = meshio.read(out).points
        assert np.array_equal(p[1:], pts[1:])
        return p[0]

    # a constant Hessian in x, y and z: the same as its quad: spec, at the exact minimiser
    # of the star's error (Lemma 1 by brute force), away from the isotropic one
    h = np.array([[2, 0, 0], [0, 2, 1], [0, 1, 6.0]])
    x = vertex("--metric", "expr:x**2+y**2+3*z**2+y*z")
    assert rel(x, vertex("--metric", "quad:2,0,2,0,1,6")) < 1e-12
    assert rel(x, brute_odt(ring, X0, h)) < 1e-8
    assert np.linalg.norm(x - brute_odt(ring, X0, 2 * np.eye(3))) > 5e-3
    err = lambda p: sum(lemma1(p[t], h) for t in cells)  # noqa: E731
    assert err(np.vstack([x, ring])) < err(pts)
    # a varying one: the ODT point of the cells' Hessians by hand, diag(exp(x), exp(y),
    # exp(z)) at the centroids, area-averaged over the star (odtmesh.metrics; the floor
    # 1e-3 of the largest eigenvalue does not bind); the error falls (f is convex)
    x = vertex("--metric", "expr:exp(x)+exp(y)+exp(z)")
    vols = np.array([tet_volume(pts[t]) for t in cells])
    cents = pts[cells].mean(axis=1)
    havg = sum(v * np.diag(np.exp(c)) for v, c in zip(vols, cents)) / vols.sum()
    assert rel(x, brute_odt(ring, X0, havg)) < 1e-8
    f = lambda y: np.exp(y).sum(axis=-1)  # noqa: E731
    assert theorem2_sum(np.vstack([x, ring]), cells, f) < theorem2_sum(pts, cells, f) - 1e-3
    # cvt2 with a density field: eq. (13), x* = sum rho_tau |tau| c_tau / sum rho_tau |tau|
    # with rho_tau the mean of rho at the cell's vertices; rho is linear, so the same as
    # the expr: density (taken at the centroid); and the vertex goes to higher density
    # (larger x) than cvt1's volume-weighted mean of the centroids
    x = vertex("-s", "cvt2", "--density", "field:rho")
    wts = vols * rho[cells].mean(axis=1)
    assert rel(x, (cents * wts[:, None]).sum(0) / wts.sum()) < 1e-12
    assert rel(x, vertex("-s", "cvt2", "--density", "expr:2+x")) < 1e-12
    cvt1 = vertex("-s", "cvt1")
    assert rel(cvt1, (cents * vols[:, None]).sum(0) / vols.sum()) < 1e-12
    assert x[0] > cvt1[0] + 0.05


def test_dihedral_angles_by_hand():
    from odtmesh.kernels.geometry import dihedral_angles

    t = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    a = np.sort(dihedral_angles(t, np.array([[0, 1, 2, 3]]))[0])
    assert np.allclose(a, [np.degrees(np.arccos(1 / np.sqrt(3)))] * 3 + [90] * 3, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_star_smallest_angle_from_any_cell_and_stopped_at_a_bound(seed):
    """The star's smallest dihedral angle (its largest cosine) is the same whichever cell
    is measured first, with the position of the cell that gave it; with a bound below it
    the value returned reaches the bound, with one above it is the whole star's."""
    from scipy.spatial import Delaunay

    from odtmesh.kernels import feasibility, topology
    from odtmesh.kernels.geometry import dihedral_angles

    rng = np.random.default_rng(seed)
    pts = rng.random((80, 3))
    cells = np.ascontiguousarray(Delaunay(pts).simplices, dtype=np.int64)
    ptr, inc_t, _ = topology.incidence(cells, len(pts))
    h = np.eye(3)[None]
    for i in range(0, len(pts), 7):
        star = inc_t[ptr[i] : ptr[i + 1]]
        worst = np.cos(np.radians(dihedral_angles(pts, cells[star]))).max(axis=1)
        want = worst.max()
        assert feasibility.star_max_cos(i, pts, cells, ptr, inc_t, h) == pytest.approx(want)
        for first in range(len(star)):
            c, at = feasibility.star_max_cos_below(i, pts, cells, ptr, inc_t, h, 2.0, first)
            assert c == feasibility.star_max_cos(i, pts, cells, ptr, inc_t, h)
            assert worst[at] == pytest.approx(want)
            stop = float(np.median(worst))
            c, at = feasibility.star_max_cos_below(i, pts, cells, ptr, inc_t, h, stop, first)
            assert c >= stop and worst[at] == pytest.approx(c)


def test_quality_and_plot_of_a_tetrahedral_mesh(tmp_path):
    import json

    from odtmesh.kernels.shape import tetra_shape

    pts, cells = star(RING * [1.3, 0.8, 1.1], X0)
    cells = cells.copy()
    cells[:3] = cells[:3, [1, 0, 2, 3]]  # three stored the other way round
    path = tmp_path / "t.vtu"
    meshio.write(path, meshio.Mesh(pts, [("tetra", cells)]))
    r = CliRunner().invoke(cli, ["quality", str(path), "--json"])
    assert r.exit_code == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["dimension"] == 3 and rep["cells"] == 8 and rep["inverted"] == 3
    assert abs(rep["error"]["1"] - sum(lemma1(pts[t], 2 * np.eye(3)) for t in cells)) < 1e-12
    # dihedral angles, independently: pi minus the angle of two outward face normals
    angles = []
    for t in cells:
        x = pts[t]
        normals = []
        for k in range(4):
            f = np.delete(x, k, axis=0)
            n = np.cross(f[1] - f[0], f[2] - f[0])
            n = n if n @ (f[0] - x[k]) > 0 else -n
            normals.append(n / np.linalg.norm(n))
        angles += [
            180 - np.degrees(np.arccos(normals[i] @ normals[j]))
            for i, j in combinations(range(4), 2)
        ]
    assert (
        abs(rep["min_angle"] - min(angles)) < 1e-9 and abs(rep["max_dihedral"] - max(angles)) < 1e-9
    )
    reg = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.0]])
    right = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    one = np.array([[0, 1, 2, 3]])
    assert abs(tetra_shape(reg, one)[0][0] - 1) < 1e-12
    assert abs(tetra_shape(right, one)[0][0] - (np.sqrt(3) - 1)) < 1e-12
    r = CliRunner().invoke(cli, ["quality", str(path), "-p", "2"])
    assert r.exit_code == 1 and "-p 1" in r.stderr

    # the picture: the boundary faces, each in the viridis colour of its cell's radius
    # ratio 3r/R (r = 3V / surface, R from the circumcentre: computed here); a face
    # covers thousands of pixels, the colour bar's colours a few rows each
    def dominant_colours(pts, cells, name):
        path = tmp_path / f"{name}.vtu"
        meshio.write(path, meshio.Mesh(pts, [("tetra", cells)]))
        png = tmp_path / f"{name}.png"
        r = CliRunner().invoke(cli, ["plot", str(path), "-o", str(png)])
        assert r.exit_code == 0, r.stderr
        img = imread(png)
        assert img.shape == (600, 660, 4)  # 5.5 x 5 inches at 120 dpi, RGBA
        rgb = np.round(img[:, :, :3] * 255).astype(int).reshape(-1, 3)
        colours, counts = np.unique(rgb, axis=0, return_counts=True)
        grey = np.ptp(colours, axis=1) <= 2  # background, panes, grid, edges, text
        return colours[~grey & (counts > 0.005 * len(rgb))]

    def radius_ratios(pts, cells):
        out = []
        for t in cells:
            x = pts[t]
            faces = [np.delete(x, k, axis=0) for k in range(4)]
            surface = sum(np.linalg.norm(np.cross(f[1] - f[0], f[2] - f[0])) / 2 for f in faces)
            centre = np.linalg.solve(2 * (x[1:] - x[0]), (x[1:] ** 2).sum(1) - (x[0] ** 2).sum())
            out.append(3 * (3 * tet_volume(x) / surface) / np.linalg.norm(centre - x[0]))
        return np.array(out)

    viridis = lambda v: np.round(np.asarray(colormaps["viridis"](v))[..., :3] * 255)  # noqa: E731
    want = viridis(radius_ratios(pts, cells))
    got = dominant_colours(pts, cells, "stretched")
    # each dominant colour is a cell's, and the stretched star shows cells of different
    # ratios
    assert len(got) >= 2 and all(np.abs(want - g).max(axis=1).min() <= 1 for g in got)
    # the regular star: eight congruent cells with three unit legs at right angles,
    # 3r/R = sqrt(3) - 1: a single colour, that one
    got = dominant_colours(*star(RING, np.zeros(3)), "regular")
    assert len(got) == 1 and np.abs(got[0] - viridis(np.sqrt(3) - 1)).max() <= 1


def test_bad_tetrahedral_input(tmp_path):
    """Inverted tetrahedra are reoriented (a documented repair); zero-volume ones, a
    tetrahedron with 2D points and a wrong-sized 3D metric are one-line errors."""
    pts, cells = star(RING, X0)
    flipped = cells.copy()
    flipped[:3, :2] = flipped[:3, 1::-1]  # three inverted cells
    path = tmp_path / "inv.vtu"
    meshio.write(path, meshio.Mesh(pts, [("tetra", flipped)]))
    r = CliRunner().invoke(cli, ["smooth", str(path), "-o", str(tmp_path / "o.vtu"), "-q"])
    assert r.exit_code == 0, r.stderr
    out = odtmesh.read(tmp_path / "o.vtu")
    assert np.all(out.volumes > 0)

    def fails(mesh, *args):
        p = tmp_path / "bad.vtu"
        meshio.write(p, mesh)
        res = CliRunner().invoke(cli, ["smooth", str(p), "-o", str(tmp_path / "x.vtu"), *args])
        lines = res.stderr.strip().splitlines()
        assert res.exit_code == 1 and len(lines) == 1, res.stderr
        assert lines[0].startswith("odtmesh: error: ") and not (tmp_path / "x.vtu").exists()
        return lines[0]

    two = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0.0]])
    # the second cell's four vertices lie in the plane z = 0
    assert "zero volume" in fails(
        meshio.Mesh(two, [("tetra", np.array([[0, 1, 2, 3], [0, 1, 2, 4]]))])
    )
    assert "6 numbers" in fails(meshio.Mesh(pts, [("tetra", cells)]), "--metric", "quad:1,0,1")
    mixed = meshio.Mesh(pts, [("tetra", cells)], point_data={"h": np.ones((len(pts), 3))})
    assert "H33" in fails(mixed, "--metric", "field:h")


def test_no_swap_on_a_skewed_star_is_the_formula_alone(tmp_path):
    """A stretched, skewed octahedral star whose cells are thin enough for the sliver
    stage: `--no-swap` leaves the lone vertex where each formula puts it (the stage is
    off), and `--no-swap --slivers` runs the stage."""
    rng = np.random.default_rng(1)
    for _ in range(4):  # the fourth draw of this generator is such a star
        scale = rng.uniform(0.2, 3, 3)
        ring = RING * scale + rng.normal(0, 0.15, RING.shape) * scale
        x0 = rng.uniform(-0.2, 0.2, 3) * scale
    p, c = star(ring, x0)
    src = tmp_path / "star.vtu"
    meshio.write(src, meshio.Mesh(p, [("tetra", c)]))
    vols = np.array([tet_volume(p[t]) for t in c])
    cents = np.array([p[t].mean(axis=0) for t in c])
    want = {
        "laplace": ring.mean(axis=0),
        "cvt1": (cents * vols[:, None]).sum(0) / vols.sum(),
        "odt1": brute_odt(ring, x0, 2 * np.eye(3)),
    }
    for smoother, x in want.items():
        out, log = tmp_path / f"{smoother}.vtu", tmp_path / f"{smoother}.csv"
        args = ["smooth", str(src), "-o", str(out), "-s", smoother, "-n", "1", "--no-swap"]
        r = CliRunner().invoke(cli, [*args, "-q", "--log", str(log)])
        assert r.exit_code == 0, r.stderr
        assert rel(meshio.read(out).points[0], x) < 1e-8, smoother
        assert "slivers" not in log.read_text()
        r = CliRunner().invoke(cli, [*args, "-q", "--slivers", "--log", str(log)])
        assert r.exit_code == 0, r.stderr
        assert "slivers" in log.read_text()
        moved = rel(meshio.read(out).points[0], x)
        assert moved > 1e-3, smoother  # the stage perturbed the vertex: the case is real
