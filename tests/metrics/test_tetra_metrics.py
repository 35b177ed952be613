"""3D metrics: expr: in x, y, z, field: with six components or sampled f, the tetrahedral
quadrature of the error, and the 3D background interpolation."""

from __future__ import annotations

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial import Delaunay
from test_tetra import RING, X0, brute_odt, move, rel, star, tet_volume

import odtmesh
from odtmesh.cli.group import cli
from odtmesh.errors import MetricError
from odtmesh.fields.recovery import Background
from odtmesh.kernels.interpolation import (
    composite_rule,
    interpolation_errors,
    quadratic_cell_errors,
)
from odtmesh.metrics.tensors import Field, Quadratic, parse_metric


def cube(n=200, seed=0):
    rng = np.random.default_rng(seed)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    pts = np.vstack([corners, rng.random((n, 3))])
    return odtmesh.Mesh(pts, Delaunay(pts).simplices)


def test_tetrahedral_rule_is_exact_for_quadratics():
    for level in (0, 1, 2):
        lam, w = composite_rule(level, 3)
        assert abs(w.sum() - 1) < 1e-14 and np.all(w > 0)
        assert np.allclose(lam.sum(axis=1), 1) and np.all(lam >= 0)
        # exact moments of the reference tetrahedron: E[l_i^2] = 1/10, E[l_i l_j] = 1/20
        assert abs(w @ lam[:, 0] ** 2 - 0.1) < 1e-14
        assert abs(w @ (lam[:, 0] * lam[:, 1]) - 0.05) < 1e-14
    m = cube()
    h = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 1.0]])

    def f(x):
        return 0.5 * np.einsum("pi,ij,pj->p", x, h, x)

    quad = interpolation_errors(np.asarray(m.points), np.asarray(m.cells), f)
    exact = quadratic_cell_errors(np.asarray(m.points), np.asarray(m.cells), h)
    assert np.allclose(quad, exact, rtol=1e-12, atol=0)


def hess(x):
    """The Hessian of f = exp(x) + y^2 + 2 z^2 + x y / 4."""
    return np.array([[np.exp(x[0]), 0.25, 0.0], [0.25, 2.0, 0.0], [0.0, 0.0, 4.0]])


SPEC = "expr:exp(x) + y**2 + 2*z**2 + x*y/4"


def odt_point(ring, x0):
    """The exact minimiser of the star's Lemma 1 error in the volume-weighted mean of the
    cells' Hessians at their centroids."""
    p, c = star(ring, x0)
    vols = np.array([tet_volume(p[t]) for t in c])
    hs = np.array([hess(p[t].mean(axis=0)) for t in c])
    hbar = (hs * vols[:, None, None]).sum(0) / vols.sum()
    return brute_odt(ring, x0, hbar)


SHIFT = np.array([0.2, -0.1, 0.3])


@pytest.mark.parametrize("scale", [np.ones(3), np.array([1.3, 0.8, 1.1])])
def test_odt1_with_an_expression_in_3d(scale):
    """odt1 puts the lone vertex at the ODT point of the patch-averaged Hessian."""
    ring, x0 = RING * scale + SHIFT, X0 + SHIFT
    assert rel(move(ring, x0, "odt1", SPEC), odt_point(ring, x0)) < 1e-8


def f_true(x):
    return np.exp(x[:, 0]) + x[:, 1] ** 2 + 2 * x[:, 2] ** 2 + x[:, 0] * x[:, 1] / 4


def star_l1_error(ring, x, samples=40000):
    """The true integral of |f - f_I| over the star with the vertex at x, by Monte Carlo
    (uniform points of each tetrahedron, a fixed seed)."""
    rng = np.random.default_rng(5)
    lam = rng.dirichlet(np.ones(4), samples)
    p, c = star(ring, x)
    total = 0.0
    for t in c:
        q = lam @ p[t]
        fi = lam @ f_true(p[t])
        total += tet_volume(p[t]) * np.abs(f_true(q) - fi).mean()
    return total


@pytest.mark.parametrize("scale,moves", [(np.ones(3), True), (np.array([1.3, 0.8, 1.1]), False)])
def test_odt2_minimises_the_true_local_error_of_a_known_f_in_3d(scale, moves):
    """Eq. (19): odt2 puts the vertex at the point of least true local L1 error among the
    steps towards the ODT point (0, 1/8, 1/4, 1/2, 3/4, 1 of the way). In the stretched
    star, staying is best: the ODT point of the averaged Hessian is not the minimiser of
    the true error of f, and odt1 would go there."""
    ring, x0 = RING * scale + SHIFT, X0 + SHIFT
    target = odt_point(ring, x0)
    steps = (0.0, 0.125, 0.25, 0.5, 0.75, 1.0)
    cand = [x0 + s * (target - x0) for s in steps]
    errors = [star_l1_error(ring, y) for y in cand]
    got = move(ring, x0, "odt2", SPEC)
    dist = [np.linalg.norm(got - y) for y in cand]
    j = int(np.argmin(dist))
    assert dist[j] < 1e-6 * np.linalg.norm(target - x0)
    assert errors[j] <= min(errors) * 1.02
    assert (j > 0) == moves
    if not moves:
        assert min(errors[1:]) > errors[0]


def test_expression_metric_smooths_a_cube_and_reports(tmp_path):
    m = cube(150, 1)
    r = odtmesh.smooth(m, "odt2", SPEC, sweeps=4)
    out = odtmesh.Mesh(r.mesh.points, r.mesh.cells)
    assert abs(np.abs(out.volumes).sum() - 1) < 1e-12
    assert r.records[-1].error < r.records[0].error
    assert "tetrahedron" in r.info.error_kind
    path = tmp_path / "c.vtu"
    meshio.write(path, meshio.Mesh(m.points, [("tetra", np.asarray(m.cells))]))
    res = CliRunner().invoke(cli, ["quality", str(path), "--metric", SPEC, "-p", "1", "-p", "2"])
    assert res.exit_code == 0, res.stderr
    res = CliRunner().invoke(cli, ["quality", str(path), "--metric", SPEC, "-p", "inf"])
    assert res.exit_code == 1 and "odtmesh: error:" in res.stderr


def test_background_interpolation_in_3d_is_exact_for_linear_data():
    m = cube(100, 2)
    pts = np.asarray(m.points)
    a = np.array([[1.0, 2.0, -1.0], [0.5, 0.0, 3.0]])
    data = pts @ a.T + [0.3, -2.0]
    bg = Background(pts, np.asarray(m.cells), np.asarray(m.neighbours), data)
    q = np.random.default_rng(3).random((500, 3))
    got = bg.at(q)
    assert np.allclose(got, q @ a.T + [0.3, -2.0], rtol=0, atol=1e-12)
    # with hints per query, twice (the walks start where they ended)
    ids = np.arange(len(q)) % len(pts)
    assert np.allclose(bg.at(q, ids), got, atol=1e-12)
    assert np.allclose(bg.at(q, ids), got, atol=1e-12)


def write_with(tmp_path, m, **point_data):
    path = tmp_path / "f.vtu"
    meshio.write(
        path,
        meshio.Mesh(np.asarray(m.points), [("tetra", np.asarray(m.cells))], point_data=point_data),
    )
    return odtmesh.read(path)


def test_field_metrics_in_3d(tmp_path):
    m = cube(120, 4)
    x = np.asarray(m.points)
    h = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.0], [0.5, 0.0, 2.0]])
    # sampled values of a quadratic: the recovered Hessian is exact, a Quadratic
    mesh = write_with(tmp_path, m, f=0.5 * np.einsum("pi,ij,pj->p", x, h, x))
    met = parse_metric("field:f", 3, mesh)
    assert isinstance(met, Quadratic) and np.allclose(met.hessian, h, atol=1e-9)
    # six components H11 H12 H22 H13 H23 H33 varying in space
    six = np.c_[
        4 + x[:, 0], np.ones(len(x)), 3 + x[:, 1], 0.5 * np.ones(len(x)), 0 * x[:, 0], 2 + x[:, 2]
    ]
    mesh = write_with(tmp_path, m, hessian=six)
    met = parse_metric("field:hessian", 3, mesh)
    assert isinstance(met, Field)
    t = met.vertex_tensors(np.array([[0.5, 0.25, 0.75]]))[0]
    want = np.array([[4.5, 1.0, 0.5], [1.0, 3.25, 0.0], [0.5, 0.0, 2.75]])
    assert np.allclose(t, want, atol=1e-12)
    r = odtmesh.smooth(mesh, "odt2", met, sweeps=3)
    errs = [rec.error for rec in r.records if rec.stage != "slivers"]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(errs, errs[1:]))
    # the wrong number of components: a clear error naming the six
    mesh = write_with(tmp_path, m, bad=six[:, :3])
    with pytest.raises(MetricError, match="6"):
        parse_metric("field:bad", 3, mesh)
    with pytest.raises(MetricError, match="6 numbers"):
        parse_metric("quad:1,0,1", 3)
