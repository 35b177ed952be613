"""ODT I with a weight per cell (docs/paper.md, "Weighted ODT I"), and the adaptation to a
field of tensors, whose sweeps weight each cell by sqrt(det M).

The reference minimises the weighted local error with scipy, from its definition: the
sum over the patch of rho_tau (|tau(x)| sum_{k != i} f(x_k) + |tau| f(x)), the volumes of
the second term at the current position x_i and f(y) = (y - x_i)^T H (y - x_i) / 2 (with
weights, unlike eq. (16), the step depends on the affine part of f).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import odtmesh
from odtmesh import metrics
from odtmesh.adaptation import passes
from odtmesh.kernels.shape import edge_lengths
from odtmesh.kernels.topology import incidence
from odtmesh.smoothers.odt import odt_target


def _star(k: int, seed: int):
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False) + rng.uniform(-0.3, 0.3, k) * 2 / k
    r = rng.uniform(0.8, 1.2, k)
    ring = np.c_[r * np.cos(ang), r * np.sin(ang)] + [0.4, -0.3]
    pts = np.vstack([ring.mean(axis=0) + [0.07, -0.05], ring])
    cells = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)], dtype=np.int64)
    return pts, cells


def _area(a, b, c):
    return 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _reference(pts, cells, h, rho):
    """argmin over x of sum rho_tau (|tau(x)| sum_{k != 0} f(x_k) + |tau| f(x)), f
    relative to the current position."""
    f = lambda y: 0.5 * (y - pts[0]) @ h @ (y - pts[0])  # noqa: E731
    frozen = [_area(*pts[c]) for c in cells]
    ring_f = [sum(f(pts[v]) for v in c[1:]) for c in cells]

    def energy(x):
        return sum(
            r * (_area(x, pts[c[1]], pts[c[2]]) * s + a * f(x))
            for r, c, s, a in zip(rho, cells, ring_f, frozen, strict=True)
        )

    return minimize(energy, pts[0], method="BFGS", options={"gtol": 1e-13}).x


def _target(pts, cells, h, rho):
    ptr, inc_t, inc_k = incidence(cells, len(pts))
    hh = np.ascontiguousarray(h[None])
    moves = (hh, np.linalg.inv(hh), np.ascontiguousarray(rho, dtype=np.float64),
             np.zeros(1, np.int64), np.zeros(0, np.int64))  # fmt: skip
    x0, x1, _, vol = odt_target(0, pts, (cells, ptr, inc_t, inc_k), moves)
    return np.array([x0, x1]), vol


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_weighted_step_is_the_minimiser_of_the_weighted_error(seed):
    pts, cells = _star(7, seed)
    h = np.array([[3.0, 0.8], [0.8, 1.5]])
    rho = np.random.default_rng(seed + 10).uniform(0.2, 5.0, len(cells))
    got, vol = _target(pts, cells, h, rho)
    assert np.allclose(got, _reference(pts, cells, h, rho), atol=1e-7)
    # the patch's volume is returned unweighted (the feasibility rule uses it)
    assert vol == pytest.approx(sum(_area(*pts[c]) for c in cells), rel=1e-12)


def test_constant_weights_are_eq_16():
    pts, cells = _star(6, 4)
    h = np.array([[2.0, 0.3], [0.3, 1.0]])
    plain, _ = _target(pts, cells, h, np.zeros(0))
    assert np.allclose(_target(pts, cells, h, np.full(len(cells), 7.5))[0], plain, atol=1e-14)
    assert np.allclose(plain, _reference(pts, cells, h, np.ones(len(cells))), atol=1e-7)


def test_heavier_cells_pull_the_vertex_towards_them():
    """A vertex between light cells on the left and heavy ones on the right moves right
    of where the unweighted step puts it (the heavy cells become smaller)."""
    pts, cells = _star(8, 3)
    h = 2.0 * np.eye(2)
    right = pts[cells].mean(axis=1)[:, 0] > pts[0, 0]
    rho = np.where(right, 10.0, 1.0)
    plain, _ = _target(pts, cells, h, np.zeros(0))
    weighted, _ = _target(pts, cells, h, rho)
    assert weighted[0] > plain[0] + 1e-3


def _lshape(n: int):
    """The L-shaped domain (-1, 1)^2 without its first quadrant, right triangles of
    side 1/n."""
    g = np.linspace(-1.0, 1.0, 2 * n + 1)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    pts = np.c_[xx.ravel(), yy.ravel()]
    idx = np.arange(len(pts)).reshape(len(g), len(g))
    cells = []
    for i in range(2 * n):
        for j in range(2 * n):
            if g[i] >= 0 and g[j] >= 0:
                continue  # the first quadrant is cut out
            a, b, c, d = idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]
            cells += [[a, b, c], [a, c, d]]
    cells = np.array(cells)
    used = np.unique(cells)
    remap = -np.ones(len(pts), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return pts[used], remap[cells]


def _corner_profile(mesh, metric) -> list[float]:
    """The median edge length in the metric (relative to the whole mesh's) within
    r < 0.05, 0.05 <= r < 0.2 and r >= 0.5 of the re-entrant corner."""
    p, c = np.asarray(mesh.points), np.asarray(mesh.cells)
    h = np.ascontiguousarray(metric.vertex_tensors(np.ascontiguousarray(p)))
    e = np.unique(np.sort(np.r_[c[:, [0, 1]], c[:, [1, 2]], c[:, [2, 0]]], axis=1), axis=0)
    length = edge_lengths(p, h, np.ascontiguousarray(e))
    length = length / np.median(length)
    r = np.hypot(*p[e].mean(axis=1).T)
    return [
        float(np.median(length[(r >= a) & (r < b)])) for a, b in ((0, 0.05), (0.05, 0.2), (0.5, 9))
    ]


def test_an_adaptation_to_a_field_grades_as_the_metric_near_a_singularity(monkeypatch):
    """u = r^(2/3) sin(2 theta / 3) on the L-shape, the metric |H| of its vertex values
    (the H^1 metric of P1): the adapted mesh's edges are about as long in the metric near
    the corner as elsewhere. With the weights off (``SWEEP_WEIGHT`` 0) the sweeps even
    the sizes out and the edges near the corner are far longer."""
    pts, cells = _lshape(20)
    r = np.hypot(pts[:, 0], pts[:, 1])
    theta = np.mod(np.arctan2(pts[:, 1], pts[:, 0]) - np.pi / 2, 2 * np.pi)
    u = r ** (2 / 3) * np.sin(2 / 3 * theta)
    mesh = odtmesh.Mesh(pts, cells)
    metric = metrics.from_values(mesh, u)
    graded = _corner_profile(odtmesh.adapt(mesh, metric, vertices=800).mesh, metric)
    assert max(graded) < 1.12 and min(graded) > 0.88, graded
    monkeypatch.setattr(passes, "SWEEP_WEIGHT", 0.0)
    even = _corner_profile(odtmesh.adapt(mesh, metric, vertices=800).mesh, metric)
    assert even[0] > 1.12 and even[0] > graded[0] + 0.1, (even, graded)
