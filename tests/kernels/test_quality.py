"""Reference values of the interpolation error (Lemma 1, Theorem 2) and the lower bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import midpoint_error
from scipy import integrate

from odtmesh.kernels.interpolation import (
    interpolation_errors,
    lower_bound_iso,
    quadratic_cell_errors,
    regular_simplex_constant,
    theorem2_error,
)


def test_lemma1_unit_right_triangle_by_hand():
    # f = |x|^2 on (0,0),(1,0),(0,1): |tau| = 1/2, edges^2 = 1 + 1 + 2 = 4 -> 1/2 / 12 * 4
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    q = quadratic_cell_errors(pts, np.array([[0, 1, 2]]), 2 * np.eye(2))
    assert abs(q[0] - 1 / 6) < 1e-15
    # by hand: f_I = x + y, int (x + y - x^2 - y^2) = 1/3 - 1/6 = 1/6
    val, _ = integrate.dblquad(lambda y, x: x + y - x * x - y * y, 0, 1, 0, lambda x: 1 - x)
    assert abs(q[0] - val) < 1e-12


def test_lemma1_matches_quadrature_random_triangles():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(30, 2))
    cells = np.array([[3 * i, 3 * i + 1, 3 * i + 2] for i in range(10)])
    h = np.array([[3.0, 0.7], [0.7, 1.2]])
    f = lambda x: 0.5 * np.einsum("pi,ij,pj->p", x, h, x)  # noqa: E731
    q = quadratic_cell_errors(pts, cells, h)
    ref = midpoint_error(pts, cells, f)
    assert np.allclose(q, ref, rtol=1e-12, atol=0)


def test_theorem2_equals_lemma1_sum():
    rng = np.random.default_rng(1)
    # a triangulated square [0,1]^2: integral of |x|^2 is 2/3
    from scipy.spatial import Delaunay

    pts = np.vstack([[[0, 0], [1, 0], [0, 1], [1, 1]], rng.random((40, 2))])
    cells = Delaunay(pts).simplices
    f = (pts**2).sum(axis=1)
    t2 = theorem2_error(pts, cells, f, 2 / 3)
    lem = quadratic_cell_errors(pts, cells, 2 * np.eye(2)).sum()
    assert abs(t2 - lem) < 1e-13


def test_lower_bound_tight_for_equilateral():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, math.sqrt(3) / 2]])
    cells = np.array([[0, 1, 2]])
    q = quadratic_cell_errors(pts, cells, 2 * np.eye(2))[0]
    area = math.sqrt(3) / 4
    assert abs(regular_simplex_constant(2) - 1 / math.sqrt(3)) < 1e-15
    assert abs(lower_bound_iso(np.array([area]), 2) - q) < 1e-15
    # any other triangle of the same area is above the bound
    pts2 = np.array([[0.0, 0.0], [2.0, 0.0], [0.3, math.sqrt(3) / 4]])
    q2 = quadratic_cell_errors(pts2, cells, 2 * np.eye(2))[0]
    assert q2 > lower_bound_iso(np.array([area]), 2) * 1.01


def test_regular_tetrahedron_constant():
    # regular tetrahedron with edge 1: V = 1/(6 sqrt 2), Q = V/40 * 6 * 2
    v = 1 / (6 * math.sqrt(2))
    q = v / 40 * 12
    assert abs(regular_simplex_constant(3) - q / v ** (5 / 3)) < 1e-14


def test_interpolation_errors_against_scipy_and_several_p_at_once():
    # one triangle, f = exp(x + 2y) (not a polynomial): the integrals of |f - f_I|^p by
    # scipy's adaptive rule; two triangles given, so that the cells stay apart
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    cells = np.array([[0, 1, 2], [1, 3, 2]])

    def f(x):
        return np.exp(x[:, 0] + 2 * x[:, 1])

    fv = f(pts)

    def gap(y, x, q):  # f - f_I on the first triangle, f_I = sum of barycentric * f
        fi = (1 - x - y) * fv[0] + x * fv[1] + y * fv[2]
        return abs(math.exp(x + 2 * y) - fi) ** q

    both = interpolation_errors(pts, cells, f, (1.0, 2.0), level=5)
    assert both.shape == (2, 2)
    for k, q in enumerate((1.0, 2.0)):
        ref, _ = integrate.dblquad(gap, 0, 1, 0, lambda x: 1 - x, args=(q,), epsabs=1e-13)
        assert both[k, 0] == pytest.approx(ref, rel=1e-6)
        one = interpolation_errors(pts, cells, f, q, level=5)
        assert one.shape == (2,) and np.array_equal(one, both[k])
