"""The compiled program of an ``expr:`` function: its values and exact Hessians against
sympy's own evaluation and against finite differences, the special values numpy gives,
and the whitelist in front of it."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import odtmesh
from odtmesh.kernels import program as pg
from odtmesh.metrics.expr import Function, parse

EXPRESSIONS = [
    ("exp(-((sqrt((x+0.1)**2+(y+0.1)**2)-0.5)/0.01)**2)+0.5*((x+0.1)**2+(y+0.1)**2)", 2),
    ("abs(x - 0.3)*y**3 + atan(5*x*y) - 2**x + x**-2 + pi*e*y**2", 2),
    ("x^2.5*y + (1 + y^2)^(-1.5) + log(1 + x^2) + 3", 2),
    ("sin(3*x)*exp(y*z) + sqrt(1+x^2+z^2) + tanh(y) + cosh(z)*sinh(x) + tan(y/2)", 3),
    ("arctan(x/(1+y^2)) + abs(z)^3 + x**7 - y**(-3)", 3),
]


def sympy_values(text, dim, pts):
    """f and its Hessian by sympy's evaluation of the parsed tree (arbitrary precision,
    substituted point by point), independent of the program."""
    syms = [sp.Symbol(n, real=True) for n in "xyz"[:dim]]
    f = parse(text, dim)
    h = [[sp.diff(f, a, b) for b in syms] for a in syms]
    vals, hess = [], []
    for p in pts:
        at = {s: sp.Float(float(v), 30) for s, v in zip(syms, p)}
        vals.append(float(f.evalf(30, subs=at)))
        hess.append([[float(e.evalf(30, subs=at)) for e in row] for row in h])
    return np.array(vals), np.array(hess)


@pytest.mark.parametrize(("text", "dim"), EXPRESSIONS)
def test_values_and_hessians_match_sympy(text, dim):
    rng = np.random.default_rng(7)
    pts = rng.uniform(0.2, 0.9, (25, dim))  # away from the kinks of abs and the pole
    want_f, want_h = sympy_values(text, dim, pts)
    fn = Function(text, dim)
    got_f, got_h = fn.values(pts), fn.hessians(pts)
    assert got_f.shape == (25,) and got_h.shape == (25, dim, dim)
    assert np.allclose(got_f, want_f, rtol=1e-12, atol=1e-12)
    assert np.allclose(got_h, want_h, rtol=1e-10, atol=1e-9 * np.abs(want_h).max())


@pytest.mark.parametrize(("text", "dim"), EXPRESSIONS)
def test_hessians_match_finite_differences_of_the_values(text, dim):
    rng = np.random.default_rng(8)
    pts = rng.uniform(0.3, 0.8, (20, dim))
    fn = Function(text, dim)
    step = 1e-4
    fd = np.empty((len(pts), dim, dim))
    for a in range(dim):
        for b in range(dim):
            ea, eb = np.eye(dim)[a] * step, np.eye(dim)[b] * step
            fd[:, a, b] = (
                fn.values(pts + ea + eb) - fn.values(pts + ea - eb)
                - fn.values(pts - ea + eb) + fn.values(pts - ea - eb)
            ) / (4 * step * step)  # fmt: skip
    h = fn.hessians(pts)
    assert np.allclose(h, fd, rtol=1e-4, atol=1e-4 * np.abs(h).max())


def test_special_values_are_numpys():
    """At the kinks and outside the domains: what numpy's functions give (NaN, -inf, the
    sign's 0, Heaviside's 1/2), no error, no warning."""
    pts = np.array([[0.0, 0.0], [-1.0, 2.0], [np.nan, 1.0], [2.0, -0.0]])
    x, y = pts[:, 0], pts[:, 1]
    with np.errstate(all="ignore"):
        cases = {
            "sqrt(x)": np.sqrt(x),
            "log(x)": np.log(x),
            "1/x": 1.0 / x,
            "x**-2": 1.0 / x**2,
            "x**1.5": np.power(x, 1.5),
            "x**y": np.power(x, y),
            "abs(x)": np.abs(x),
        }
    for text, want in cases.items():
        got = Function(text, 2).values(pts)
        assert np.array_equal(got, want, equal_nan=True), text
    # d^2/dx^2 |x| = 2 DiracDelta(x): evaluated as 0 everywhere; sign and Heaviside as numpy's
    assert np.array_equal(Function("abs(x)", 2).hessians(pts)[:, 0, 0], np.zeros(4))
    code = np.array([[pg.COORD, 0, 0, -1], [pg.SIGN, 1, 0, -1], [pg.HEAVISIDE, 2, 0, -1]])
    prog = pg.Program(code, np.zeros(3), np.array([1, 2]), 3)
    got = prog(np.array([[0.0], [-0.0], [np.nan], [-3.0], [2.0]]))
    want = np.c_[[0.0, 0.0, np.nan, -1.0, 1.0], [0.5, 0.5, np.nan, 0.0, 1.0]]
    assert np.array_equal(got, want, equal_nan=True)


def test_the_program_reuses_registers_and_shares_subexpressions():
    """Rows for the common subexpressions once; registers reused after their last read:
    the layer's Hessian (four outputs of dozens of rows) in a few registers."""
    fn = Function(EXPRESSIONS[0][0], 2)
    hp = fn.hessian_program
    assert len(hp.outs) == 4 and hp.nreg < len(hp.code) / 2
    assert np.count_nonzero(hp.code[:, 0] == pg.EXP) == 1
    assert hp.code[:, 1].max() < hp.nreg


@pytest.mark.parametrize(
    "text",
    ["__import__('os').system('echo hi')", "x.__class__", "open('f')", "lambda: 1",
     "(x for x in y)", "x if y else 1", "x < y", "x @ y", "exp(x, y)", "sympify('x')"],
)  # fmt: skip
def test_the_whitelist_still_refuses_code(text):
    with pytest.raises(odtmesh.MetricError):
        Function(text, 2)


def test_compiled_cell_errors_are_the_numpy_rules():
    """``interpolation_errors`` of a program (compiled, cell by cell) against the same rule
    with f as a numpy callable: several p at once, 2D and 3D."""
    from scipy.spatial import Delaunay

    from odtmesh.kernels.interpolation import interpolation_errors
    from odtmesh.kernels.simplex import signed_volumes

    rng = np.random.default_rng(3)
    for text, dim in (EXPRESSIONS[0], EXPRESSIONS[3]):
        pts = rng.uniform(0.1, 0.9, (300, dim))
        cells = Delaunay(pts).simplices.astype(np.int64)
        cells = cells[np.abs(signed_volumes(pts, cells)) > 1e-9]
        fn = Function(text, dim)
        for level in (0, 1):
            want = interpolation_errors(pts, cells, fn.values, (1.0, 2.0, 3.5), level=level)
            got = interpolation_errors(pts, cells, fn.value_program, (1.0, 2.0, 3.5),
                                       level=level)  # fmt: skip
            assert got.shape == (3, len(cells))
            assert np.allclose(got, want, rtol=1e-11, atol=1e-14 * np.abs(want).max())
        one = interpolation_errors(pts, cells, fn.value_program)
        assert one.shape == (len(cells),)


def test_the_compiled_line_search_is_the_smallest_star_error():
    """Each vertex's point of ``star_line_search`` is the candidate with the smallest
    error of its star by ``interpolation_errors`` at LINE_SEARCH_RULE (computed here
    candidate by candidate); a vertex whose proposal is itself stays."""
    from conftest import paper_square

    from odtmesh.kernels import topology
    from odtmesh.kernels.interpolation import interpolation_errors
    from odtmesh.smoothing.driver import LINE_SEARCH_RULE, LINE_SEARCH_STEPS, line_search

    pts, cells = paper_square(11, per_side=10, interior=80)
    pts, cells = np.ascontiguousarray(pts, dtype=float), np.ascontiguousarray(cells, np.int64)
    fn = Function("exp(-((sqrt((x+0.1)**2+(y+0.1)**2)-0.5)/0.05)**2)+x*y", 2)
    ptr, inc_t, inc_k = topology.incidence(cells, len(pts))
    rng = np.random.default_rng(4)
    verts = np.array([v for v in range(len(pts)) if np.all(np.abs(pts[v] - 0.5) < 0.4)][:12])
    prop = pts[verts] + rng.uniform(-0.01, 0.01, (len(verts), 2))
    prop[3] = pts[verts[3]]  # no move proposed
    got = line_search(pts, cells, ptr, inc_t, inc_k, verts, prop, fn.values(pts), fn)
    for i, v in enumerate(verts):
        star = cells[np.any(cells == v, axis=1)]
        errs = []
        for s in LINE_SEARCH_STEPS:
            moved = pts.copy()
            moved[v] = pts[v] + s * (prop[i] - pts[v])
            errs.append(interpolation_errors(moved, star, fn.values, level=LINE_SEARCH_RULE).sum())
        want = pts[v] + LINE_SEARCH_STEPS[int(np.argmin(errs))] * (prop[i] - pts[v])
        assert np.allclose(got[i], want, rtol=0, atol=1e-15), (i, errs)
    assert np.array_equal(got[3], pts[verts[3]])
