"""Kernel invariants: colourings are proper (also after flips), incidence and facet
neighbours are exact, the internal spatial renumbering is invisible, the angle
statistics are the angles'."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import facet_neighbours, paper_square
from scipy.spatial import Delaunay
from test_flips import bad_triangulation

import odtmesh
from odtmesh.kernels import topology
from odtmesh.kernels.geometry import SMALL_ANGLE, angle_stats, spatial_order
from odtmesh.remesh import flips


def proper(col, cells, free):
    for t in cells:
        c = [col[v] for v in t if free[v]]
        if len(c) != len(set(c)):
            return False
    return bool(np.all((col >= 0) == free))


def test_the_local_index_j_after_k_is_k_plus_j_modulo_the_cell_size():
    # the kernels' replacement for numba's signed %, which must pick the same vertices
    for c in (2, 3, 4):
        for k in range(c):
            for j in range(c):
                assert topology.after.py_func(k, j, c) == (k + j) % c
                if c == 4:
                    assert topology.after4.py_func(k, j) == (k + j) % 4


def test_incidence_is_exact():
    pts, cells = paper_square(1, per_side=8, interior=40)
    ptr, inc_t, inc_k = topology.incidence(cells.astype(np.int64), len(pts))
    for v in range(len(pts)):
        got = sorted(zip(inc_t[ptr[v] : ptr[v + 1]].tolist(), inc_k[ptr[v] : ptr[v + 1]].tolist()))
        want = sorted((t, k) for t in range(len(cells)) for k in range(3) if cells[t, k] == v)
        assert got == want


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", range(3))
def test_facet_neighbours_equal_a_sort_of_the_facets(dim, seed):
    """Against the sorted facet keys (conftest), on Delaunay meshes with the cells in
    random order and each cell's vertices rotated: the search looks only at later cells
    of a vertex's star, so the order is what it relies on."""
    rng = np.random.default_rng(seed)
    pts = rng.random((60 * dim, dim))
    cells = Delaunay(pts).simplices
    cells = cells[rng.permutation(len(cells))]
    cells = np.ascontiguousarray(np.roll(cells, int(rng.integers(dim + 1)), axis=1), np.int64)
    nbr, bt, bk = topology.facet_neighbours(cells, len(pts))
    assert (bt, bk) == (-1, -1)
    assert np.array_equal(nbr, facet_neighbours(cells, len(pts)))
    assert (nbr >= 0).sum() > cells.size // 2  # interior facets matched, not all -1


@pytest.mark.parametrize("order", [[0, 1, 2, 3, 4], [3, 0, 4, 1, 2], [2, 4, 3, 1, 0]])
def test_a_facet_of_three_cells_is_found_wherever_its_cells_stand(order):
    """A face held by three tetrahedra is reported at the first of them, whatever the
    cells' order (the search looks only at later cells), a matched pair among them."""
    cells = np.array(
        [[0, 1, 2, 3], [0, 1, 2, 4], [5, 2, 1, 0], [6, 7, 8, 9], [3, 6, 7, 8]], dtype=np.int64
    )[order]
    nbr, bt, bk = topology.facet_neighbours(cells, 10)
    assert sorted(np.delete(cells[bt], bk).tolist()) == [0, 1, 2]
    assert bt == min(i for i, c in enumerate(cells.tolist()) if {0, 1, 2} <= set(c))
    with pytest.raises(ValueError, match="non-manifold"):
        facet_neighbours(cells, 10)


@pytest.mark.parametrize("seed", range(6))
def test_incidence_patched_after_flips_equals_a_rebuild(seed):
    """After a Lawson pass on a moved mesh (cells in spatial or in random order), the
    incidence patched in place at the flipped cells is the rebuilt one, entry for entry."""
    rng = np.random.default_rng(seed)
    pts, cells = paper_square(seed, per_side=12, interior=int(rng.integers(30, 900)))
    if seed % 2:
        cells = cells[rng.permutation(len(cells))]
    m = odtmesh.Mesh(pts, cells)
    moved = odtmesh.smooth(m, "odt1", sweeps=1 + seed % 3, swap=False).mesh.points
    c = np.array(m.cells, dtype=np.int64)
    ptr, inc_t, inc_k = topology.incidence(c, len(pts))
    h = 2 * np.eye(2)[None]
    n, made, changed = flips.lawson(
        np.array(moved),
        (c, np.array(m.neighbours, dtype=np.int64), np.array(m.constrained_facets)),
        (h, np.zeros(0), np.zeros(0, dtype=bool)),
        h,
        1.0,
        10**9,
    )
    assert n > 0 and changed.shape == (len(c),) and 0 < changed.sum() <= 2 * n
    topology.patch_incidence(ptr, inc_t, inc_k, c, changed)
    want = topology.incidence(c, len(pts))
    for got, ref in zip((ptr, inc_t, inc_k), want):
        np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("right", [False, True])
def test_incidence_patch_moves_the_stars_between_far_apart_vertices(right):
    """One flip whose vertices are numbered at both ends: every star between them moves
    (two places left, or right)."""
    # a strip of squares, each cut by the diagonal a-c of its (a, b, c, d)
    k = 30
    pts = np.array([[i, j] for i in range(k + 1) for j in (0, 1)], dtype=float)
    cells = []
    for i in range(k):
        a, b, c, d = 2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1
        cells += [[a, b, c], [a, c, d]]
    cells = np.array(cells, dtype=np.int64)
    # the flip of square 3's diagonal to b-d: a and c lose a cell, b and d gain one
    a, b, c, d = 6, 8, 9, 7
    first, last = (b, d), (a, c)
    if right:
        first, last = last, first
    n = len(pts)
    rest = [v for v in range(n) if v not in (a, b, c, d)]
    new = np.empty(n, dtype=np.int64)
    new[[*first, *rest, *last]] = np.arange(n)
    cells = new[cells]
    ptr, inc_t, inc_k = topology.incidence(cells, n)
    cells[6], cells[7] = new[[a, b, d]], new[[b, c, d]]
    topology.patch_incidence(ptr, inc_t, inc_k, cells, np.isin(np.arange(len(cells)), [6, 7]))
    for got, ref in zip((ptr, inc_t, inc_k), topology.incidence(cells, n)):
        np.testing.assert_array_equal(got, ref)


def test_colouring_proper_and_repaired_after_flips():
    pts, cells = bad_triangulation(2)
    m = odtmesh.Mesh(pts, cells)
    free = np.ascontiguousarray(~m.fixed)
    c = np.array(m.cells, dtype=np.int64)
    ptr, inc_t, _ = topology.incidence(c, len(pts))
    col = topology.greedy_colouring(c, free, ptr, inc_t)
    assert proper(col, c, free)
    nbr = np.array(m.neighbours, dtype=np.int64)
    n, made, _ = flips.lawson(
        np.array(m.points),
        (c, nbr, np.array(m.constrained_facets)),
        (2 * np.eye(2)[None], np.zeros(0), np.zeros(0, dtype=bool)),
        2 * np.eye(2)[None],
        1.0,
        10**9,
    )
    assert n > 0 and made.shape == (n, 2)
    assert not proper(col, c, free)  # this case does create clashes
    ptr, inc_t, _ = topology.incidence(c, len(pts))
    topology.repair_colouring(col, c, free, ptr, inc_t, made)
    assert proper(col, c, free)
    order, class_ptr = topology.class_order(col)
    assert sorted(order.tolist()) == np.flatnonzero(free).tolist()
    for k in range(len(class_ptr) - 1):
        assert np.all(col[order[class_ptr[k] : class_ptr[k + 1]]] == k)


def test_spatial_order_is_a_permutation_and_invisible():
    pts, cells = paper_square(5, per_side=10, interior=80)
    perm = spatial_order(pts)
    assert sorted(perm.tolist()) == list(range(len(pts)))
    rng = np.random.default_rng(0)
    shuffle = rng.permutation(len(pts))
    inv = np.argsort(shuffle)
    a = odtmesh.smooth(odtmesh.Mesh(pts, cells), "odt1", sweeps=3)
    b = odtmesh.smooth(odtmesh.Mesh(pts[shuffle], inv[cells]), "odt1", sweeps=3)
    # the same mesh given in another numbering gives the same result, in that numbering
    assert np.allclose(b.mesh.points[inv], a.mesh.points, atol=1e-12)
    assert abs(a.records[-1].error - b.records[-1].error) < 1e-12 * a.records[-1].error


def _angles_by_hand(pts, cells):
    """Each cell's angles in degrees, computed plainly: a triangle's three interior
    angles; a tetrahedron's six dihedral angles (the two faces at an edge, seen along
    the edge: the angle between the other two vertices projected across it)."""
    out = []
    for cell in cells:
        x = pts[cell]
        angles = []
        if len(cell) == 3:
            for k in range(3):
                u, v = x[(k + 1) % 3] - x[k], x[(k + 2) % 3] - x[k]
                angles.append(np.arccos(u @ v / np.linalg.norm(u) / np.linalg.norm(v)))
        else:
            for a, b in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)):
                c, d = (k for k in range(4) if k not in (a, b))
                e = (x[b] - x[a]) / np.linalg.norm(x[b] - x[a])
                u = x[c] - x[a] - ((x[c] - x[a]) @ e) * e
                v = x[d] - x[a] - ((x[d] - x[a]) @ e) * e
                angles.append(np.arccos(u @ v / np.linalg.norm(u) / np.linalg.norm(v)))
        out.append(np.degrees(angles))
    return np.array(out)


@pytest.mark.parametrize("dim, n", [(2, 150), (2, 3000), (3, 120), (3, 900)])
def test_angle_statistics_against_the_angles_computed_by_hand(dim, n):
    """Smallest and largest angle and the cells with an angle below 10 degrees, on
    meshes small (serial builds) and large enough for the parallel builds (2,000 cells
    and more)."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(dim * 100 + n)
    pts = rng.uniform(0.0, 1.0, (n, dim))
    cells = Delaunay(pts).simplices.astype(np.int64)
    lo, hi, small = angle_stats(pts, cells)
    ref = _angles_by_hand(pts, cells)
    assert lo == pytest.approx(ref.min(), rel=1e-9, abs=1e-9)
    assert hi == pytest.approx(ref.max(), rel=1e-12)
    assert small == int((ref.min(axis=1) < SMALL_ANGLE).sum())
    assert 0 < small < len(cells)
