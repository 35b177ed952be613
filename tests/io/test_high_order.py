"""Higher-order meshes: smoothed as their skeleton, nodes placed after (odtmesh.io.highorder).

A gmsh setOrder(2) two-material mesh (curved interface) and a tetra10 box minus a
sphere: interior mid-edge nodes at the midpoints of their moved edges, curved nodes
unchanged, gmsh opens the output, and the P2 finite element solution of a Poisson
problem (scikit-fem) is no less accurate on the smoothed mesh than on the input.
"""

from __future__ import annotations

import contextlib
import io

import meshio
import numpy as np
import pytest
import skfem
from battery import gmsh_boxes, gmsh_two_materials
from click.testing import CliRunner
from skfem.helpers import dot, grad

from odtmesh.cli.group import cli
from odtmesh.io import highorder

#: the edges of triangle6 and tetra10 (meshio's order), node k+d+1 on edge k
EDGES = {
    "triangle6": [(0, 1), (1, 2), (2, 0)],
    "tetra10": [(0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)],
}


def _exact(x, d):
    u = np.sin(np.pi * x[0]) * np.cos(np.pi * x[1])
    return u * np.exp(x[2]) if d == 3 else u


def p2_error(path, d: int) -> float:
    """L2 error of the P2 solution of -Laplace u = f, u exact on the boundary, for
    u = sin(pi x) cos(pi y) (times e^z in 3D)."""
    with contextlib.redirect_stdout(io.StringIO()):
        mesh = skfem.Mesh.load(str(path))
    basis = skfem.Basis(mesh, skfem.ElementTriP2() if d == 2 else skfem.ElementTetP2(),
                        intorder=6)  # fmt: skip
    lam = 2 * np.pi**2 - (1.0 if d == 3 else 0.0)  # -Laplace u = lam u

    @skfem.BilinearForm
    def a(u, v, w):
        return dot(grad(u), grad(v))

    @skfem.LinearForm
    def rhs(v, w):
        return lam * _exact(w.x, d) * v

    x = basis.project(lambda x: _exact(x, d))
    u = skfem.solve(*skfem.condense(a.assemble(basis), rhs.assemble(basis), x=x,
                                    D=basis.get_dofs()))  # fmt: skip

    @skfem.Functional
    def err(w):
        return (w["uh"] - _exact(w.x, d)) ** 2

    return float(np.sqrt(err.assemble(basis, uh=basis.interpolate(u))))


def _gmsh_opens(path) -> int:
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        return sum(len(gmsh.model.mesh.getElementsByType(t)[0])
                   for t in gmsh.model.mesh.getElementTypes())  # fmt: skip
    finally:
        gmsh.finalize()


@pytest.mark.parametrize(("gen", "name", "kind"), [
    (gmsh_two_materials, "gmsh41_p2_materials", "triangle6"),
    (gmsh_boxes, "gmsh41_box_minus_sphere_p2", "tetra10"),
])  # fmt: skip
def test_p2_mesh_smoothed_and_no_less_accurate(tmp_path, gen, name, kind):
    case = next(c for c in gen(tmp_path) if c.name == name)
    d = 2 if kind == "triangle6" else 3
    out = tmp_path / f"{name}.smoothed.msh"
    r = CliRunner().invoke(cli, ["smooth", str(case.path), "-o", str(out), "-q"])
    assert r.exit_code == 0, r.stderr
    a, b = meshio.read(case.path), meshio.read(out)
    assert [c.type for c in a.cells] == [c.type for c in b.cells]
    cells = a.cells_dict[kind]
    assert np.array_equal(cells, b.cells_dict[kind])
    pa, pb = a.points[:, :d], b.points[:, :d]
    mids_in = np.stack([(pa[cells[:, i]] + pa[cells[:, j]]) / 2 for i, j in EDGES[kind]], 1)
    mids_out = np.stack([(pb[cells[:, i]] + pb[cells[:, j]]) / 2 for i, j in EDGES[kind]], 1)
    dev_in = np.linalg.norm(pa[cells[:, d + 1 :]] - mids_in, axis=2)
    straight = dev_in.max(axis=1) < 1e-12  # cells whose nodes are at their midpoints
    assert straight.sum() > len(cells) / 2
    # every straight cell's mid-edge nodes at the midpoints of its moved edges
    dev_out = np.linalg.norm(pb[cells[:, d + 1 :]] - mids_out, axis=2)
    assert dev_out[straight].max() < 1e-12
    # curved cells, the curved boundary (interface) with them, unchanged
    assert (~straight).any()
    assert np.array_equal(pb[cells[~straight]], pa[cells[~straight]])
    assert np.any(pb[cells[straight, : d + 1]] != pa[cells[straight, : d + 1]]), "nothing moved"
    # no inverted element: Jacobian at the nodes of the P2 map positive (straight cells
    # have the constant Jacobian of their vertices; curved ones are the input's)
    x = pb[cells[:, : d + 1]]
    jac = np.linalg.det(x[:, 1:] - x[:, :1])
    assert np.all(np.sign(jac[straight]) == np.sign(np.linalg.det(
        pa[cells[straight, 1 : d + 1]] - pa[cells[straight, :1]])))  # fmt: skip
    assert _gmsh_opens(out) == _gmsh_opens(case.path)
    assert p2_error(out, d) <= p2_error(case.path, d) * (1 + 1e-9)


def test_order_of_lagrange_simplices():
    assert [highorder.order_of(n, 2) for n in (3, 6, 10, 15, 21)] == [1, 2, 3, 4, 5]
    assert highorder.order_of(9, 2) == 3  # gmsh's incomplete cubic triangle
    assert [highorder.order_of(n, 3) for n in (4, 10, 20, 35)] == [1, 2, 3, 4]
    with pytest.raises(ValueError):
        highorder.order_of(7, 2)


def test_curved_cell_found_and_kept():
    """A triangle6 with one mid-edge node pushed off its edge is curved; its straight
    neighbour's nodes follow the moved vertices."""
    pts = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, -0.1], [0.5, 0.5], [0, 0.5],
                    [1, 0.5], [0.5, 1]], float)  # fmt: skip
    cells = np.array([[0, 1, 2], [1, 3, 2]])
    extra = np.array([[4, 5, 6], [7, 8, 5]])
    ho = highorder.analyse(pts, cells, extra, np.ones((2, 3), bool), np.array([2, 2]))
    assert ho.curved.tolist() == [True, False]
    assert np.allclose(ho.bary[1], [[0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5]])
    moved = pts.copy()
    moved[3] = [1.2, 1.1]
    out = highorder.place(ho, moved, cells)
    assert np.allclose(out[7], (moved[1] + moved[3]) / 2)
    assert np.allclose(out[8], (moved[3] + moved[2]) / 2)
    assert np.array_equal(out[[4, 5, 6]], pts[[4, 5, 6]])  # the curved cell's nodes


def test_lagrange_basis_is_nodal_and_reproduces_quadratics():
    """The closed-form basis against its definition: N_a at node b is delta_ab (P2 and
    P3 triangles, P2 tetrahedron), the N_a sum to one, and sum_a q(x_a) N_a = q for a
    polynomial q of the order (checked at random points, independently of the nodes'
    order)."""
    rng = np.random.default_rng(0)
    for d, p in ((2, 2), (2, 3), (3, 2)):
        alpha = np.array([a for a in np.ndindex(*(p + 1,) * (d + 1)) if sum(a) == p])
        nodes = alpha / p  # barycentric coordinates of the nodes
        n = len(alpha)
        at_nodes = highorder.lagrange(np.broadcast_to(alpha, (n, n, d + 1)), nodes, p)
        assert np.allclose(at_nodes, np.eye(n), atol=1e-13)
        lam = rng.dirichlet(np.ones(d + 1), 50)
        basis = highorder.lagrange(np.broadcast_to(alpha, (50, n, d + 1)), lam, p)
        assert np.allclose(basis.sum(axis=1), 1.0)

        def q(b, p=p):
            return b[..., 0] ** p + 2.0 * b[..., 1] * b[..., -1] ** (p - 1)

        assert np.allclose(basis @ q(nodes), q(lam), atol=1e-12)


@pytest.mark.parametrize("name", ["gmsh41_p2_materials", "gmsh41_p3_materials"])
def test_adapted_high_order_stays_on_the_curve(battery_cases, tmp_path, name):
    """A gmsh disk-in-square of order 2 and 3 (the interface a circle of radius 0.25,
    gmsh's nodes on it) adapted to about five times its vertices: the output of the
    same order, every node of the interface's line elements within the order's
    interpolation error of the circle (the straight chords of the new edges would be
    off by ~1e-3), gmsh reading it with no element below a scaled Jacobian of 0.5."""
    import gmsh

    case = battery_cases[name]
    out = tmp_path / "out.msh"
    r = CliRunner().invoke(cli, ["adapt", str(case.path), "--metric", "iso", "-N", "1000",
                                 "-o", str(out), "-q"])  # fmt: skip
    assert r.exit_code == 0, r.stderr
    with contextlib.redirect_stdout(io.StringIO()):
        a, b = meshio.read(case.path), meshio.read(out)
    assert {c.type for c in b.cells} == {c.type for c in a.cells}
    lines = np.concatenate([c.data for c in b.cells if c.type.startswith("line")])
    x = b.points[np.unique(lines), :2]
    r_off = np.abs(np.linalg.norm(x - 0.5, axis=1) - 0.25)
    on = r_off < 0.01  # the interface (the outer square's lines are far from it)
    assert on.sum() > 3 * sum(len(c.data) for c in a.cells if c.type.startswith("line"))
    assert r_off[on].max() < 5e-5
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(out))
        for t in gmsh.model.mesh.getElementTypes():
            if gmsh.model.mesh.getElementProperties(t)[1] == 2:
                tags, _ = gmsh.model.mesh.getElementsByType(t)
                assert gmsh.model.mesh.getElementQualities(tags, "minSJ").min() > 0.5
    finally:
        gmsh.finalize()


def test_adapted_p2_solves_as_accurately_per_node(battery_cases, tmp_path):
    """The P2 solution on the adapted P2 disk-in-square (scikit-fem reads it): its L2
    error below the input's, with more nodes (the mesh is finer)."""
    case = battery_cases["gmsh41_p2_materials"]
    out = tmp_path / "out.msh"
    r = CliRunner().invoke(cli, ["adapt", str(case.path), "--metric", "iso", "-N", "800",
                                 "-o", str(out), "-q"])  # fmt: skip
    assert r.exit_code == 0, r.stderr
    assert p2_error(out, 2) < 0.5 * p2_error(case.path, 2)
