"""Each smoother moves the lone vertex of a star exactly where its formula puts it.

The references are computed here independently: ring mean, polygon centroid, the lumped
Laplacian identity, circle/ellipse centres, and brute-force minimisation of the exact
interpolation error (evaluated by quadrature, minimised as the quadratic it is).
"""

from __future__ import annotations

import meshio
import numpy as np
import pytest
import reference
from click.testing import CliRunner
from conftest import midpoint_error

import odtmesh
from odtmesh.cli.group import cli


def star(ring: np.ndarray, centre: np.ndarray):
    k = len(ring)
    pts = np.vstack([centre, ring])
    cells = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
    return pts, cells


def ring_points(k, seed, cocircular, radius=1.0, shift=(0.3, -0.2)):
    rng = np.random.default_rng(seed)
    # keep the ring convex: angles spread out, jittered
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False) + rng.uniform(-0.25, 0.25, k) * 2 * np.pi / k
    r = radius * (np.ones(k) if cocircular else rng.uniform(0.85, 1.15, k))
    return np.c_[r * np.cos(ang), r * np.sin(ang)] + np.asarray(shift)


def polygon_centroid(p):
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = cr.sum() / 2
    return np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6 * a)


def brute_force_odt(ring, x0, h):
    """Minimise the exact error Q(star(x), f, 1), f = x^T H x / 2, over x."""
    f = lambda x: 0.5 * np.einsum("pi,ij,pj->p", x, h, x)  # noqa: E731
    rng = np.random.default_rng(5)
    offs = rng.uniform(-0.05, 0.05, (40, 2))
    xs = x0 + offs
    q = []
    for x in xs:
        pts, cells = star(ring, x)
        q.append(midpoint_error(pts, cells, f).sum())
    q = np.array(q)
    dx, dy = offs[:, 0], offs[:, 1]
    a = np.c_[np.ones_like(dx), dx, dy, dx * dx, dx * dy, dy * dy]
    c = np.linalg.lstsq(a, q, rcond=None)[0]
    hess = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])
    return x0 + np.linalg.solve(hess, -c[1:3])


def move(ring, x0, smoother, metric="iso"):
    pts, cells = star(ring, x0)
    # the formula alone: no angle guard (the star is the whole mesh, so the guard would
    # keep its smallest angle from falling at all)
    mesh = odtmesh.Mesh(pts, cells)
    res = odtmesh.smooth(mesh, smoother, metric, sweeps=1, swap=False, guard=False)
    assert np.array_equal(res.mesh.points[1:], pts[1:]), "the ring must not move"
    return res.mesh.points[0]


CASES = [(6, 0, True), (7, 1, False), (9, 2, False), (5, 3, True), (8, 4, False)]


def rel(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300)


@pytest.mark.parametrize(("k", "seed", "cocircular"), CASES)
def test_laplace_is_ring_mean(k, seed, cocircular):
    ring = ring_points(k, seed, cocircular)
    x0 = ring.mean(axis=0) + [0.1, 0.05]
    assert rel(move(ring, x0, "laplace"), ring.mean(axis=0)) < 1e-12


@pytest.mark.parametrize(("k", "seed", "cocircular"), CASES)
def test_cvt1_is_patch_centroid(k, seed, cocircular):
    ring = ring_points(k, seed, cocircular)
    x0 = ring.mean(axis=0) + [0.1, 0.05]
    assert rel(move(ring, x0, "cvt1"), polygon_centroid(ring)) < 1e-12


@pytest.mark.parametrize(("k", "seed", "cocircular"), CASES)
def test_cvt2_default_density_is_lumped_laplacian(k, seed, cocircular):
    ring = ring_points(k, seed, cocircular)
    x0 = ring.mean(axis=0) + [0.1, 0.05]
    want = 2 / 3 * ring.mean(axis=0) + 1 / 3 * x0
    assert rel(move(ring, x0, "cvt2"), want) < 1e-12


@pytest.mark.parametrize(("k", "seed"), [(6, 0), (5, 3), (11, 7)])
def test_odt1_cocircular_ring_goes_to_centre(k, seed):
    ring = ring_points(k, seed, True, shift=(0.3, -0.2))
    x0 = np.array([0.4, -0.1])
    assert rel(move(ring, x0, "odt1"), np.array([0.3, -0.2])) < 1e-12


@pytest.mark.parametrize(("k", "seed", "cocircular"), CASES)
def test_odt1_minimises_exact_error(k, seed, cocircular):
    ring = ring_points(k, seed, cocircular)
    x0 = ring.mean(axis=0) + [0.1, 0.05]
    want = brute_force_odt(ring, x0, 2 * np.eye(2))
    assert feasible_target(ring, want)
    assert rel(move(ring, x0, "odt1"), want) < 1e-9


def feasible_target(ring, x):
    """The test's premise: x keeps every cell above the feasibility floor."""
    from odtmesh.smoothing.driver import MOVE_VOLUME_FRACTION

    p, c = star(ring, x)
    v = reference.signed_volumes(p, c)
    return bool(np.all(v > MOVE_VOLUME_FRACTION * v.mean()))


QUAD_CASES = [(6, 0, True), (7, 1, False), (9, 2, False), (8, 3, True), (8, 4, False)]


@pytest.mark.parametrize(("k", "seed", "cocircular"), QUAD_CASES)
def test_odt1_quad_minimises_exact_error(k, seed, cocircular):
    h = np.array([[20.0, 3.0], [3.0, 2.0]])
    ring = ring_points(k, seed, cocircular, radius=0.5)
    x0 = ring.mean(axis=0) + [0.05, 0.02]
    want = brute_force_odt(ring, x0, h)
    assert feasible_target(ring, want)
    assert rel(move(ring, x0, "odt1", "quad:20,3,2"), want) < 1e-9


def test_odt1_quad_ring_on_ellipse_goes_to_centre():
    # ring on {x : (x - c)^T H (x - c) = 1}: the ODT I point of f = x^T H x / 2 is c
    h = np.array([[4.0, 1.0], [1.0, 2.0]])
    c = np.array([0.2, 0.1])
    ang = np.linspace(0, 2 * np.pi, 8, endpoint=False) + 0.1
    u = np.c_[np.cos(ang), np.sin(ang)]
    ring = c + u @ np.linalg.inv(np.linalg.cholesky(h)).T
    assert rel(move(ring, c + [0.05, -0.03], "odt1", "quad:4,1,2"), c) < 1e-12


def test_quad_scale_does_not_change_odt_target():
    ring = ring_points(7, 1, False)
    x0 = ring.mean(axis=0) + [0.1, 0.05]
    a = move(ring, x0, "odt1", "quad:3,1,2")
    b = move(ring, x0, "odt1", "quad:300,100,200")
    assert rel(a, b) < 1e-13


@pytest.mark.parametrize("smoother", ["laplace", "cvt1", "cvt2", "odt1"])
def test_cli_one_sweep_matches_api(tmp_path, smoother):
    ring = ring_points(7, 1, False)
    x0 = ring.mean(axis=0) + [0.1, 0.05]
    pts, cells = star(ring, x0)
    src = tmp_path / "star.vtu"
    meshio.write(src, meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)]))
    out = tmp_path / "out.vtu"
    r = CliRunner().invoke(
        cli,
        ["smooth", str(src), "-o", str(out), "-s", smoother, "-n", "1", "--no-swap", "--no-guard"]
        + ["-q"],
    )
    assert r.exit_code == 0, r.output
    got = meshio.read(out).points[0, :2]
    assert rel(got, move(ring, x0, smoother)) < 1e-14


def test_infeasible_target_is_pulled_back_and_error_does_not_rise():
    # a non-convex star (found by search) whose ODT point lies outside the patch's kernel
    ring = np.array(
        [
            [0.296, -0.08],
            [0.452, 0.851],
            [-0.048, 0.2],
            [-1.15, 0.049],
            [-0.369, -0.57],
            [0.147, -0.521],
        ]
    )
    x0 = np.zeros(2)
    free = brute_force_odt(ring, x0, 2 * np.eye(2))
    p, c = star(ring, free)
    assert np.any(reference.signed_volumes(p, c) <= 0), "the case must be infeasible"
    pts, cells = star(ring, x0)
    res = odtmesh.smooth(odtmesh.Mesh(pts, cells), "odt1", sweeps=1, swap=False, guard=False)
    assert np.all(res.mesh.volumes > 0)
    assert res.records[1].error < res.records[0].error
    # eq. (18): the best feasible point is the projection of the free minimiser onto the
    # feasible set (cells keep MOVE_VOLUME_FRACTION of the star's mean area), found here
    # by a general constrained optimiser
    from scipy.optimize import minimize

    from odtmesh.smoothing.driver import MOVE_VOLUME_FRACTION

    areas0 = reference.signed_volumes(pts, cells)
    floor = MOVE_VOLUME_FRACTION * areas0.mean()

    def areas(x):
        p = pts.copy()
        p[0] = x
        return reference.signed_volumes(p, cells) - floor

    proj = minimize(
        lambda x: (x - free) @ (x - free),
        x0,
        constraints=[{"type": "ineq", "fun": areas}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 500},
    ).x
    assert np.linalg.norm(res.mesh.points[0] - proj) < 1e-7
