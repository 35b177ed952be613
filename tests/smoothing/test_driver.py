"""The sweep loop on the paper's first experiment: validity, monotonicity, ranking,
agreement with a sequential reference, boundary kept, Delaunay after swaps."""

from __future__ import annotations

import numpy as np
import pytest
import reference
from conftest import is_delaunay, midpoint_error, paper_square

import odtmesh


def _error_independent(points, cells):
    """Q(T, |x|^2, 1) twice, by hand: Theorem 2 (docs/paper.md, eq. 6),
    1/(n+1) sum_tau |tau| sum_{k in tau} f(x_k) - integral of f over the unit square
    (2/3), and the edge-midpoint rule (exact for quadratics, conftest.midpoint_error);
    the two agree to rounding, and the first is returned."""
    x = points[cells]
    u, v = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    theorem2 = float((area * (x**2).sum(axis=(1, 2))).sum() / 3 - 2 / 3)
    midpoint = float(midpoint_error(points, cells, lambda y: (y**2).sum(axis=-1)).sum())
    assert abs(theorem2 - midpoint) < 1e-12
    return theorem2


@pytest.fixture(scope="module")
def runs():
    pts, cells = paper_square(11)
    mesh = odtmesh.Mesh(pts, cells)
    return (
        pts,
        cells,
        mesh,
        {s: odtmesh.smooth(mesh, s, sweeps=10) for s in ("laplace", "cvt1", "cvt2", "odt1")},
    )


def test_all_points_used(runs):
    pts, cells, *_ = runs
    assert len(np.unique(cells)) == len(pts)


@pytest.mark.parametrize("s", ["laplace", "cvt1", "cvt2", "odt1"])
def test_output_valid_boundary_fixed_delaunay(runs, s):
    pts, cells, mesh, res = runs
    r = res[s]
    out = r.mesh
    assert np.all(out.volumes > 0)
    assert abs(out.volumes.sum() - 1.0) < 1e-12
    fixed = mesh.fixed
    assert np.array_equal(out.points[fixed], pts[fixed])
    assert len(r.records) == 11 and [x.sweep for x in r.records] == list(range(11))
    assert is_delaunay(out.points, out.cells)
    # log errors: the exact error, evaluated independently
    assert abs(r.records[0].error - _error_independent(pts, mesh.cells)) < 1e-9 * r.records[0].error
    assert (
        abs(r.records[-1].error - _error_independent(out.points, out.cells))
        < 1e-9 * r.records[-1].error
    )


def test_odt1_error_never_rises(runs):
    e = [x.error for x in runs[3]["odt1"].records]
    assert all(b <= a * (1 + 1e-14) for a, b in zip(e, e[1:]))


def test_ranking_as_figure_6(runs):
    err = {s: r.records[-1].error for s, r in runs[3].items()}
    assert err["odt1"] < err["cvt1"] < err["laplace"]


@pytest.mark.parametrize("s", ["laplace", "cvt1", "odt1"])
def test_within_3_percent_of_sequential_reference(s):
    pts, cells = paper_square(3, per_side=12, interior=120)
    mesh = odtmesh.Mesh(pts, cells)
    ours = odtmesh.smooth(mesh, s, sweeps=10).records[-1].error
    _, _, errs = reference.smooth(pts, mesh.cells, mesh.fixed, s, 2 * np.eye(2), 10)
    assert abs(ours / errs[-1] - 1) < 0.03


def test_quad_metric_within_3_percent_and_metric_delaunay():
    h = np.array([[20.0, 0.0], [0.0, 2.0]])
    pts, cells = paper_square(4, per_side=12, interior=120)
    mesh = odtmesh.Mesh(pts, cells)
    r = odtmesh.smooth(mesh, "odt1", "quad:20,0,2", sweeps=10)
    _, _, errs = reference.smooth(pts, mesh.cells, mesh.fixed, "odt1", h, 10)
    assert abs(r.records[-1].error / errs[-1] - 1) < 0.03
    assert is_delaunay(r.mesh.points, r.mesh.cells, h)
    e = [x.error for x in r.records]
    assert all(b <= a * (1 + 1e-14) for a, b in zip(e, e[1:]))


def test_no_swap_keeps_connectivity(square):
    pts, cells = square
    mesh = odtmesh.Mesh(pts, cells)
    r = odtmesh.smooth(mesh, "odt1", sweeps=3, swap=False)
    assert np.array_equal(r.mesh.cells, mesh.cells)
    assert all(x.flips == 0 for x in r.records)


def test_callback_can_stop_and_sees_every_sweep(square):
    seen = []
    r = odtmesh.smooth(
        odtmesh.Mesh(*square),
        "odt1",
        sweeps=5,
        callback=lambda rec: seen.append(rec.sweep) or rec.sweep < 2,
    )
    assert seen == [0, 1, 2] and r.stop_reason == "callback" and len(r.records) == 3


def test_zero_sweeps_returns_input(square):
    mesh = odtmesh.Mesh(*square)
    r = odtmesh.smooth(mesh, "cvt1", sweeps=0)
    assert np.array_equal(r.mesh.points, mesh.points) and len(r.records) == 1


def test_converged_stop_when_nothing_moves():
    # a single triangle: nothing is free, nothing flips
    m = odtmesh.Mesh(np.array([[0, 0], [1, 0], [0, 1.0]]), np.array([[0, 1, 2]]))
    r = odtmesh.smooth(m, "odt1", sweeps=5)
    assert r.stop_reason == "converged" and len(r.records) == 2


def test_bad_arguments():
    m = odtmesh.Mesh(np.array([[0, 0], [1, 0], [0, 1.0]]), np.array([[0, 1, 2]]))
    with pytest.raises(odtmesh.OdtmeshError):
        odtmesh.smooth(m, "odt1", sweeps=-1)
    with pytest.raises(KeyError):
        odtmesh.smooth(m, "nope")
    with pytest.raises(odtmesh.MetricError):
        odtmesh.smooth(m, "odt1", "quad:1,0,0,1,0,1")
