"""Metric gradation (``odtmesh.metrics.gradation``) against values computed independently:
a chain of isotropic sizes (the graded sizes are min_p h_p + ln(hgrad) |x_q - x_p|), the
same on a 2D mesh by shortest paths, the intersection of two known ellipses, and the
gradation condition on every edge of an anisotropic field."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import Delaunay

import odtmesh
from odtmesh import metrics
from odtmesh.errors import MetricError
from odtmesh.metrics.gradation import GradedMetric, edges_of, graded, intersection


def iso(h, d):
    """Isotropic tensors h^-2 I (N, d, d)."""
    return np.asarray(h, dtype=float)[:, None, None] ** -2 * np.eye(d)


def sizes(m):
    """The sizes of isotropic tensors."""
    return m[:, 0, 0] ** -0.5


def test_chain_of_sizes_by_hand():
    """Sizes 1, 0.01, 1, 1, 1 at x = 0, 1, 2, 3, 4, hgrad e (ln hgrad = 1): h <= 0.01 + |x - 1|."""
    x = np.arange(5.0)[:, None]
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    out = graded(x, edges, iso([1.0, 0.01, 1.0, 1.0, 1.0], 1), math.e)
    assert np.allclose(sizes(out), [1.0, 0.01, 1.0, 1.0, 1.0], rtol=1e-9)
    x = np.linspace(0.0, 1.0, 11)[:, None]
    edges = np.stack([np.arange(10), np.arange(1, 11)], axis=1)
    h = np.full(11, 1.0)
    h[3] = 0.001
    out = graded(x, edges, iso(h, 1), math.e)
    want = np.minimum(1.0, 0.001 + np.abs(x[:, 0] - 0.3))
    assert np.allclose(sizes(out), want, rtol=1e-5)


def test_chain_of_random_sizes_against_brute_force():
    """A random chain (random spacing and sizes, hgrad 1.3): min over p of h_p + ln 1.3 d."""
    rng = np.random.default_rng(4)
    x = np.cumsum(rng.uniform(0.05, 0.2, 60))
    h = 10 ** rng.uniform(-3, 0, 60)
    order = rng.permutation(59)  # the edges in any order
    edges = np.stack([np.arange(59), np.arange(1, 60)], axis=1)[order]
    out = graded(x[:, None], edges, iso(h, 1), 1.3)
    want = (h[None, :] + math.log(1.3) * np.abs(x[:, None] - x[None, :])).min(axis=1)
    assert np.allclose(sizes(out), want, rtol=1e-5)


def test_isotropic_2d_is_shortest_paths():
    """On a Delaunay mesh of random points: h_q = min_p h_p + ln(hgrad) d_G(p, q), d_G the
    shortest path along the edges (scipy's Dijkstra)."""
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 1, (150, 2))
    cells = Delaunay(pts).simplices
    h = 10 ** rng.uniform(-2.5, -0.5, 150)
    e = edges_of(cells)
    w = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1)
    g = coo_matrix((w, (e[:, 0], e[:, 1])), shape=(150, 150))
    dist = dijkstra(g, directed=False)
    for hgrad in (1.3, 2.0):
        want = (h[None, :] + math.log(hgrad) * dist).min(axis=1)
        out = graded(pts, cells, iso(h, 2), hgrad)
        assert np.allclose(sizes(out), want, rtol=1e-5)
        assert np.allclose(out[:, 0, 1], 0.0, atol=1e-9 * out[:, 0, 0].max())


def test_intersection_of_two_known_ellipses():
    """I ∩ diag(4, 1/4) = diag(4, 1); diag(1, 9) ∩ diag(4, 1) = diag(4, 9); the intersection
    is covariant under a linear map F (F^T M1 F ∩ F^T M2 F = F^T (M1 ∩ M2) F), which gives a
    general pair with a known answer; and it is symmetric in its arguments."""
    assert np.allclose(intersection(np.eye(2), np.diag([4.0, 0.25])), np.diag([4.0, 1.0]))
    assert np.allclose(intersection(np.diag([1.0, 9.0]), np.diag([4.0, 1.0])), np.diag([4.0, 9.0]))
    c, s = math.cos(0.3), math.sin(0.3)
    f = np.array([[2.0, 0.5], [0.0, 0.7]]) @ np.array([[c, -s], [s, c]])
    m1, m2 = f.T @ f, f.T @ np.diag([4.0, 0.25]) @ f
    want = f.T @ np.diag([4.0, 1.0]) @ f
    assert np.allclose(intersection(m1, m2), want, rtol=1e-12)
    assert np.allclose(intersection(m2, m1), want, rtol=1e-12)
    # the same in 3D
    f3 = np.array([[1.0, 0.2, 0.0], [0.3, 2.0, 0.1], [0.0, -0.4, 0.5]])
    got = intersection(f3.T @ np.diag([1.0, 5.0, 0.1]) @ f3, f3.T @ np.diag([3.0, 0.2, 0.3]) @ f3)
    assert np.allclose(got, f3.T @ np.diag([3.0, 5.0, 0.3]) @ f3, rtol=1e-12)


def test_two_vertices_by_hand():
    """One edge of length 1 from a point with M_p = diag(100, 1) (the edge along x:
    length 10 in M_p) to one with M_q = I: M_p spread to q is M_p / (1 + 10 ln 2)^2, and M_q
    becomes diag(max(1, 100 / (1 + 10 ln 2)^2), 1)."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    m = np.array([np.diag([100.0, 1.0]), np.eye(2)])
    out = graded(pts, np.array([[0, 1]]), m, 2.0)
    assert np.allclose(out[0], m[0])
    assert np.allclose(out[1], np.diag([100.0 / (1 + 10 * math.log(2.0)) ** 2, 1.0]), rtol=1e-9)


def test_anisotropic_field_satisfies_the_gradation_on_every_edge():
    """A random anisotropic field on a mesh: afterwards M_q >= (1 + l_p ln hgrad)^-2 M_p
    on every edge (both ways, to the tolerance), and every tensor only grew."""
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 1, (200, 2))
    cells = Delaunay(pts).simplices
    a = rng.normal(size=(200, 2, 2))
    m = a @ np.swapaxes(a, 1, 2) * 10 ** rng.uniform(0, 4, 200)[:, None, None] + 1e-2 * np.eye(2)
    out = graded(pts, cells, m, 1.3)
    e = edges_of(cells)
    for p, q in (e.T, e[:, ::-1].T):
        v = pts[q] - pts[p]
        lp = np.sqrt(np.einsum("ei,eij,ej->e", v, out[p], v))
        t = out[p] / (1 + lp * math.log(1.3))[:, None, None] ** 2
        assert np.linalg.eigvalsh(out[q] - t).min() >= -1e-5 * np.abs(out[q]).max()
    assert np.all(np.linalg.eigvalsh(out - m).min(axis=1) >= -1e-9 * np.abs(m).max())
    assert np.any(np.abs(out - m) > 1e-3 * np.abs(m).max())


def test_from_values_with_a_gradation():
    """``from_values(..., gradation=G)``: a GradedMetric whose tensors before the gradation
    are the plain metric's; at a scale its tensors are the graded ones; G <= 1 refused; a
    constant metric (a quadratic f) needs none and comes back as it is."""
    pts = np.array([[x, y] for x in np.linspace(0, 1, 9) for y in np.linspace(0, 1, 9)])
    cells = Delaunay(pts).simplices
    mesh = odtmesh.Mesh(pts, cells)
    u = np.exp(-30 * ((pts[:, 0] - 0.5) ** 2 + (pts[:, 1] - 0.5) ** 2))
    plain = metrics.from_values(mesh, u, lp=2)
    g = metrics.from_values(mesh, u, lp=2, gradation=1.3)
    assert isinstance(g, GradedMetric)
    assert np.array_equal(g.vertex_tensors(pts), plain.vertex_tensors(pts))
    at = g.at_scale(50.0)
    want = graded(pts, cells, 50.0 * plain.vertex_tensors(pts), 1.3) / 50.0
    assert np.allclose(at.vertex_tensors(pts), want, rtol=1e-12)
    assert "graded" in g.description
    for bad in (1.0, 0.5, -1.0):
        with pytest.raises(MetricError, match="above 1"):
            metrics.from_values(mesh, u, gradation=bad)
    q = metrics.from_values(mesh, pts[:, 0] ** 2 + pts[:, 1] ** 2, gradation=1.3)
    assert isinstance(q, metrics.Quadratic)
