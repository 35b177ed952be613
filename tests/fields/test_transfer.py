"""The pieces of a solve-estimate-adapt loop in the library: a metric from a discrete
solution (``metrics.from_values``), the transfer of vertex and cell fields and the
provenance of every adapted vertex and cell (``AdaptResult``), and two cycles of the
loop with scikit-fem as the solver."""

from __future__ import annotations

import numpy as np
import pytest
import skfem
from conftest import SAMPLES
from skfem.helpers import dot, grad

import odtmesh
from odtmesh.adaptation.cycles import COUNT_TOLERANCE
from odtmesh.metrics import tensors as metrics


@pytest.fixture(scope="module")
def adapted():
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    return mesh, odtmesh.adapt(mesh, "iso", vertices=900)


def test_the_recovered_hessian_of_a_quadratic_is_exact():
    """f = 3x^2 + xy + 2y^2 sampled at the vertices: the metric is f's Hessian
    [[6, 1], [1, 4]] (positive definite: |H| = H) everywhere, as a single quadratic."""
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    x, y = np.asarray(mesh.points).T
    m = metrics.from_values(mesh, 3 * x**2 + x * y + 2 * y**2)
    assert isinstance(m, metrics.Quadratic)
    assert np.allclose(m.hessian, [[6.0, 1.0], [1.0, 4.0]], rtol=1e-9)


def test_tensors_given_directly_and_the_floor():
    """Tensors per vertex are |H| as given, floored at the fraction of the largest
    eigenvalue: diag(1, 1e-6) with the default floor 1e-3 becomes diag(1, 1e-3)."""
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    h = np.tile(np.diag([1.0, 1e-6]), (len(mesh.points), 1, 1))
    m = metrics.from_values(mesh, h)
    assert np.allclose(m.hessian, np.diag([1.0, 1e-3]))


def test_vertex_fields_transfer_exactly_when_linear(adapted):
    """A linear field (scalar and vector) is exact at every adapted vertex; at input
    vertices that did not move the values are the input's, bit for bit; integer values
    of a new vertex are those of an input vertex of the cell holding it."""
    mesh, res = adapted
    p_in, p = np.asarray(mesh.points), np.asarray(res.mesh.points)
    u = 2 * p_in[:, 0] - 3 * p_in[:, 1] + 0.5
    got = res.transfer(u)
    assert np.abs(got - (2 * p[:, 0] - 3 * p[:, 1] + 0.5)).max() < 1e-12
    vec = res.transfer(np.c_[p_in, p_in[:, 0] * 0 + 1])
    assert np.abs(vec - np.c_[p, np.ones(len(p))]).max() < 1e-12
    parents = res.vertex_parents
    still = (parents >= 0) & np.all(p == p_in[np.maximum(parents, 0)], axis=1)
    # the corners and most of the boundary keep their place
    assert still.sum() > 30 and np.array_equal(got[still], u[parents[still]])
    ids = res.transfer(np.arange(len(p_in)))
    at = res.locate()
    new = parents < 0
    assert np.all(np.any(np.asarray(mesh.cells)[at.cells[new]] == ids[new, None], axis=1))


def test_provenance_puts_every_vertex_in_its_input_cell(adapted):
    """Each adapted vertex lies in the input cell ``locate`` names (barycentric
    coordinates in [0, 1], reproducing its position); each cell's parent is an input
    cell whose label it carries."""
    mesh, res = adapted
    at = res.locate()
    cells_in, p_in = np.asarray(mesh.cells), np.asarray(mesh.points)
    assert at.lam.min() >= -1e-12 and at.lam.max() <= 1 + 1e-12
    back = np.einsum("qk,qkd->qd", at.lam, p_in[cells_in[at.cells]])
    assert np.abs(back - np.asarray(res.mesh.points)).max() < 1e-12
    parents = res.cell_parents
    assert parents.min() >= 0 and parents.max() < len(cells_in)
    assert np.array_equal(np.asarray(res.mesh.labels), np.asarray(mesh.labels)[parents])
    q = np.arange(len(cells_in), dtype=float)
    assert np.array_equal(res.transfer_cells(q), q[parents])


def _solve(mesh: odtmesh.Mesh) -> tuple[np.ndarray, float]:
    """P1 solution of -Laplace u = 1 on the unit square, u = 0 on the boundary, at the
    vertices, and its energy."""
    m = skfem.MeshTri(np.asarray(mesh.points).T.copy(), np.asarray(mesh.cells).T.copy())
    basis = skfem.Basis(m, skfem.ElementTriP1())

    @skfem.BilinearForm
    def a(u, v, w):
        return dot(grad(u), grad(v))

    @skfem.LinearForm
    def rhs(v, w):
        return 1.0 * v

    A, b = a.assemble(basis), rhs.assemble(basis)
    u = skfem.solve(*skfem.condense(A, b, D=basis.get_dofs()))
    return u, float(u @ (A @ u))


def test_two_cycles_of_the_loop_with_a_solver():
    """solve -> metric from the solution -> adapt -> transfer, twice: each cycle on its
    vertex count, the transferred solution close to the new mesh's own (both P1 of the
    same u), and the discrete energy rising towards the exact one, the integral of the
    torsion function of the unit square, 0.0351442 (a P1 solution's energy is below
    it and grows as the mesh refines)."""
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    energies = []
    for n in (800, 1600):
        u, energy = _solve(mesh)
        energies.append(energy)
        res = odtmesh.adapt(mesh, metrics.from_values(mesh, u), vertices=n)
        assert res.stop_reason == "converged" and not res.stop_detail
        assert abs(len(res.mesh.points) - n) <= COUNT_TOLERANCE * n
        carried = res.transfer(u)
        fresh, _ = _solve(res.mesh)
        assert np.abs(carried - fresh).max() < 0.05 * np.abs(fresh).max()
        mesh = res.mesh
    energies.append(_solve(mesh)[1])
    # the energy of the P1 solution rises to the exact one as the mesh refines
    assert energies[0] < energies[1] < energies[2] < 0.0351443


def test_a_loop_of_adaptations_keeps_its_parents_and_transfers(tmp_path):
    """Adapting an adapted mesh (coarser, then finer): the parents are the given mesh's
    (each cell near its parent, a linear field exact), not the file's."""
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    r1 = odtmesh.adapt(mesh, "iso", vertices=200)
    r2 = odtmesh.adapt(r1.mesh, "iso", vertices=300)
    p_in, p = np.asarray(r2.input.points), np.asarray(r2.mesh.points)
    assert r2.input is r1.mesh
    u = 2 * p_in[:, 0] + p_in[:, 1]
    assert np.abs(r2.transfer(u) - (2 * p[:, 0] + p[:, 1])).max() < 1e-12
    cen_parent = p_in[np.asarray(r1.mesh.cells)[r2.cell_parents]].mean(axis=1)
    cen = p[np.asarray(r2.mesh.cells)].mean(axis=1)
    assert np.median(np.linalg.norm(cen - cen_parent, axis=1)) < 0.05  # an edge or so
    kept = r2.vertex_parents >= 0
    assert r2.vertex_parents.max() < len(p_in) and kept.sum() > 100


@pytest.mark.slow  # a 3D adaptation around a hole: 15-20 s
def test_transfer_around_a_hole_in_3d(tmp_path):
    """A box minus a sphere (gmsh), refined across the hole: every new vertex is found in
    the source cell that holds it, so a linear field is exact (a walk that stopped at
    the hole's boundary would clip it into a wrong cell)."""
    import gmsh

    path = tmp_path / "holed.msh"
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        box = gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        ball = gmsh.model.occ.addSphere(0.5, 0.5, 0.5, 0.25)
        gmsh.model.occ.cut([(3, box)], [(3, ball)])
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.25)
        gmsh.model.mesh.generate(3)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    mesh = odtmesh.read(path)
    n = len(mesh.points)
    res = odtmesh.adapt(mesh, "expr:tanh(10*(x+y+z-1.5))", vertices=4 * n, cycles=4)
    assert len(res.mesh.points) > 2 * n  # refined across the hole
    p_in, p = np.asarray(mesh.points), np.asarray(res.mesh.points)
    w = np.array([1.0, 2.0, 3.0])
    assert np.abs(res.transfer(p_in @ w) - p @ w).max() < 1e-10
    at = res.locate()
    back = np.einsum("qk,qkd->qd", at.lam, p_in[np.asarray(mesh.cells)[at.cells]])
    assert np.abs(back - p).max() < 1e-10


def test_a_field_metric_is_interpolated_in_the_right_cell_of_a_non_convex_mesh():
    """The L-shape: a walk from an arbitrary cell to a point across the re-entrant
    corner stops at the boundary; the metric there is still the interpolation in the
    background cell that holds the point (found here by testing every cell)."""
    from odtmesh.kernels.simplex import barycentric

    m = skfem.MeshTri.init_lshaped().refined(3)
    mesh = odtmesh.Mesh(m.p.T.copy(), m.t.T.copy())
    p, t = np.asarray(mesh.points), np.asarray(mesh.cells)
    x, y = p.T
    metric = metrics.from_values(mesh, np.exp(x - 2 * y) + x**4)
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, (400, 2))
    q = q[~((q[:, 0] > 0) & (q[:, 1] > 0))]  # skfem's L-shape lacks the first quadrant
    lam = barycentric(np.repeat(q, len(t), axis=0), np.tile(p[t], (len(q), 1, 1)))
    holder = lam.reshape(len(q), len(t), 3).min(axis=2).argmax(axis=1)
    lam = barycentric(q, p[t[holder]])
    want = np.einsum("qk,qkij->qij", lam, metric.background.data[t[holder]])
    got = metric.vertex_tensors(q, None)
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
