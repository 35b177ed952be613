"""Kernel invariants: colourings are proper (also after flips), incidence is exact, the
internal spatial renumbering is invisible."""

from __future__ import annotations

import numpy as np
from conftest import paper_square
from test_flips import bad_triangulation

import odtmesh
from odtmesh import flips, topology
from odtmesh.geometry import spatial_order


def proper(col, cells, free):
    for t in cells:
        c = [col[v] for v in t if free[v]]
        if len(c) != len(set(c)):
            return False
    return bool(np.all((col >= 0) == free))


def test_incidence_is_exact():
    pts, cells = paper_square(1, per_side=8, interior=40)
    ptr, inc_t, inc_k = topology.incidence(cells.astype(np.int64), len(pts))
    for v in range(len(pts)):
        got = sorted(zip(inc_t[ptr[v] : ptr[v + 1]].tolist(), inc_k[ptr[v] : ptr[v + 1]].tolist()))
        want = sorted((t, k) for t in range(len(cells)) for k in range(3) if cells[t, k] == v)
        assert got == want


def test_colouring_proper_and_repaired_after_flips():
    pts, cells = bad_triangulation(2)
    m = odtmesh.Mesh(pts, cells)
    free = np.ascontiguousarray(~m.fixed)
    c = np.array(m.cells, dtype=np.int64)
    ptr, inc_t, _ = topology.incidence(c, len(pts))
    col = topology.greedy_colouring(c, free, ptr, inc_t)
    assert proper(col, c, free)
    nbr = np.array(m.neighbours, dtype=np.int64)
    n, made = flips.lawson(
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
