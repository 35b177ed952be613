"""Lawson flips: the result is the (metric) Delaunay triangulation, the maintained
neighbour arrays stay exact, constrained edges and material interfaces never flip, and
cell labels stay with their cells."""

from __future__ import annotations

import numpy as np
import pytest
import reference
from conftest import facet_neighbours, is_delaunay
from scipy.spatial import Delaunay

import odtmesh
from odtmesh.metrics.tensors import Quadratic, iso
from odtmesh.remesh import flips


def bad_triangulation(seed, n=12):
    """A perturbed grid triangulated with all diagonals one way (far from Delaunay)."""
    rng = np.random.default_rng(seed)
    g = np.linspace(0, 1, n)
    x, y = np.meshgrid(g, g)
    pts = np.c_[x.ravel(), y.ravel()]
    inner = (pts > 0).all(1) & (pts < 1).all(1)
    pts[inner] += rng.uniform(-0.35, 0.35, (inner.sum(), 2)) / (n - 1)
    cells = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            cells += [[a, b, d], [a, d, c]]
    return pts, np.array(cells)


def run(points, cells, metric, labels=None, constrained=None):
    m = odtmesh.Mesh(points, cells, labels=labels, constrained=constrained)
    c = np.array(m.cells, dtype=np.int64)
    nbr = np.array(m.neighbours, dtype=np.int64)
    cons = np.array(m.constrained_facets)
    n, _, _ = flips.lawson(
        np.array(m.points),
        (c, nbr, cons),
        (metric.hessian[None], np.zeros(0), np.zeros(0, dtype=bool)),
        metric.hessian[None],
        1.0,  # no angle guard: Lawson's algorithm alone
        10**9,
    )
    return m, c, nbr, cons, n


def triangles(cells):
    return {frozenset(t) for t in cells.tolist()}


@pytest.mark.parametrize("seed", range(4))
def test_lawson_gives_the_delaunay_triangulation(seed):
    pts, cells = bad_triangulation(seed)
    m, c, nbr, cons, n = run(pts, cells, iso(2))
    assert n > 0
    assert np.array_equal(nbr, facet_neighbours(c, len(pts)))
    assert np.all(reference.signed_volumes(pts, c) > 0)
    assert triangles(c) == triangles(Delaunay(pts).simplices)


@pytest.mark.parametrize("seed", range(3))
def test_lawson_in_a_metric_is_delaunay_of_mapped_points(seed):
    h = np.array([[20.0, 3.0], [3.0, 2.0]])
    pts, cells = bad_triangulation(seed, n=10)
    _, c, nbr, _, _ = run(pts, cells, Quadratic(h, "quad:20,3,2"))
    assert np.array_equal(nbr, facet_neighbours(c, len(pts)))
    assert is_delaunay(pts, c, h)


def test_interfaces_and_constrained_edges_never_flip():
    pts, cells = bad_triangulation(1)
    centroid = pts[cells].mean(axis=1)
    labels = (centroid[:, 0] > 0.5).astype(int)
    cons = np.array([[cells[10, 0], cells[10, 1]]])
    m, c, nbr, consf, n = run(pts, cells, iso(2), labels=labels, constrained=cons)
    assert n > 0
    # labels stay in their slot: each cell's centroid is still on its label's side...
    new_centroid = pts[c].mean(axis=1)
    assert np.all((new_centroid[:, 0] > 0.5) == (labels == 1))

    # ...and the interface edges and the constrained edge are still edges
    def edge_set(cc):
        return {
            frozenset(e) for t in cc.tolist() for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))
        }

    old_edges = edge_set(m.cells)
    kept = {frozenset(e) for e in cons.tolist()}
    for t in range(len(cells)):
        for k in range(3):
            u = m.neighbours[t, k]
            if u >= 0 and labels[u] != labels[t]:
                kept.add(frozenset(np.delete(m.cells[t], k).tolist()))
    assert kept <= old_edges and kept <= edge_set(c)
    assert np.array_equal(consf, odtmesh.mesh.constrained_facets(c, nbr, labels, cons))


def test_cocircular_quads_do_not_cycle():
    # a regular grid: every quad is cocircular, nothing must flip
    g = np.linspace(0, 1, 6)
    x, y = np.meshgrid(g, g)
    pts = np.c_[x.ravel(), y.ravel()]
    _, cells = bad_triangulation(0, n=6)
    _, _, _, _, n = run(pts, cells, iso(2))
    assert n == 0


@pytest.mark.parametrize(
    "h",
    [[[2.0, 0.0], [0.0, 2.0]], [[20.0, 3.0], [3.0, 2.0]], [[1e4, 0.0], [0.0, 1.0]]],
    ids=["iso", "quad", "stretched"],
)
@pytest.mark.parametrize("grid", [False, True], ids=["random", "cocircular"])
def test_candidate_flags_are_the_error_tests(h, grid):
    """The parallel candidate pass (which settles most edges by the empty-circle
    determinant first) flags exactly the edges whose flip ``_gain`` finds lowers the
    error, on a random triangulation and on a grid of cocircular quads."""
    if grid:
        g = np.linspace(0, 1, 9)
        x, y = np.meshgrid(g, g)
        pts = np.c_[x.ravel(), y.ravel()]
        cells = Delaunay(pts).simplices
    else:
        pts, cells = bad_triangulation(2, n=14)
    m = odtmesh.Mesh(pts, cells)
    c = np.array(m.cells, dtype=np.int64)
    nbr = np.array(m.neighbours, dtype=np.int64)
    cons = np.array(m.constrained_facets)
    hh = np.array(h)[None]
    args = (np.array(m.points), c, nbr, cons, hh, np.zeros(0), np.zeros(0, dtype=bool), hh, 1.0)
    flag = flips._candidates(*args)
    want = np.zeros_like(flag)
    for t in range(len(c)):
        for k in range(3):
            if nbr[t, k] > t and not cons[t, k]:
                want[t, k] = flips._gain(*args[:2], nbr, hh, *args[5:], t, k)[0] > 0.0
    np.testing.assert_array_equal(flag, want)
    assert grid or want.sum() > 10


def test_the_triangle_mean_ratio_in_a_metric_against_values_by_hand():
    from odtmesh.kernels.shape import mean_ratios, tri_mean_ratio

    eq = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, np.sqrt(3.0) / 2]])
    assert tri_mean_ratio(eq, np.eye(2)[None], 0, 1, 2) == pytest.approx(1.0, rel=1e-14)
    right = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # 4 sqrt 3 (1/2) / 4
    assert tri_mean_ratio(right, np.eye(2)[None], 0, 1, 2) == pytest.approx(np.sqrt(3) / 2)
    # equilateral once x is stretched twice: regular in diag(4, 1), not in the identity
    squeezed = eq * [0.5, 1.0]
    assert tri_mean_ratio(squeezed, np.diag([4.0, 1.0])[None], 0, 1, 2) == pytest.approx(1.0)
    assert tri_mean_ratio(squeezed, np.eye(2)[None], 0, 1, 2) < 0.9
    flat = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert tri_mean_ratio(flat, np.eye(2)[None], 0, 1, 2) == 0.0
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = rng.random((3, 2))
        a = rng.random((3, 2, 2))
        per_vertex = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(2)
        got = mean_ratios(x, per_vertex, np.array([[0, 1, 2]]))[0]
        ref = reference.mean_ratios_by_mapping(x, np.array([[0, 1, 2]]), per_vertex)[0]
        assert got == pytest.approx(ref, rel=1e-10)
        # invariant under scaling the metric and under the order of the vertices
        assert mean_ratios(x, 3.0 * per_vertex, np.array([[2, 0, 1]]))[0] == pytest.approx(got)


def cap_pair(constrained):
    """Two triangles on the edge (0, 1): (2, 0, 1) a cap, its apex 2 just above the edge,
    and (3, 1, 0) below; the edge constrained or not."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.45, 0.02], [0.5, -0.9]])
    cells = np.array([[2, 0, 1], [3, 1, 0]])
    nbr = facet_neighbours(cells, 4)
    cons = nbr < 0
    if constrained:
        cons[0, 0] = cons[1, 0] = True
    return pts, cells, nbr, cons


@pytest.mark.parametrize("constrained", [False, True])
def test_shape_flips_raise_the_worst_mean_ratio_and_never_flip_a_constrained_edge(constrained):
    from odtmesh.kernels.shape import mean_ratios

    pts, cells, nbr, cons = cap_pair(constrained)
    eye = np.eye(2)[None]
    before = mean_ratios(pts, eye, cells).min()
    n, made, changed = flips.shape_flips(pts, (cells, nbr, cons), eye, np.array([0]), 0.3, 10)
    if constrained:
        assert n == 0 and not changed.any()
        return
    assert n == 1 and sorted(made[0]) == [2, 3] and changed.all()
    assert mean_ratios(pts, eye, cells).min() > 3 * before
    assert np.array_equal(nbr, facet_neighbours(cells, 4))
    assert np.all(reference.signed_volumes(pts, cells) > 0)
    # a pair at or above the floor is left as it is, even where a flip would raise it
    pts2, cells2, nbr2, cons2 = cap_pair(False)
    n, _, _ = flips.shape_flips(pts2, (cells2, nbr2, cons2), eye, np.array([0]), before, 10)
    assert n == 0
