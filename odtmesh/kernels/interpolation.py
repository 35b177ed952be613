"""Interpolation error Q(T, f, p) = ||f - f_I||_Lp and its bounds (paper, Section 2)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import combinations

import numpy as np

from odtmesh.kernels.compiled import FAST, kernel, prange
from odtmesh.kernels.program import Program, evaluate
from odtmesh.kernels.simplex import edge_sums, lemma1_value, signed_volumes, star_cell
from odtmesh.kernels.topology import after


def quadratic_cell_errors(points: np.ndarray, cells: np.ndarray, hessian: np.ndarray) -> np.ndarray:
    """Exact Q(tau, f, 1) per simplex for f(x) = x^T H x / 2 (Lemma 1, corrected).

    Q(tau, f, 1) = |tau| / (2 (n+1)(n+2)) * sum_{i<j} (x_i - x_j)^T H (x_i - x_j).
    ``hessian`` is one (d, d) matrix or one per cell (M, d, d). For positive definite H
    this equals Theorem 2's 1/(n+1) sum |tau| sum f(x_k) - int f, without its cancellation.
    """
    d = points.shape[1]
    x = points[cells]
    s = edge_sums([x[:, i] - x[:, j] for i, j in combinations(range(d + 1), 2)], hessian)
    return lemma1_value(np.abs(signed_volumes(points, cells)), s, d)


def theorem2_error(
    points: np.ndarray, cells: np.ndarray, f_values: np.ndarray, integral: float
) -> float:
    """Q(T, f, 1) for convex f by Theorem 2, eq. (6): 1/(n+1) sum |tau| sum f(x_k) - int f."""
    d = points.shape[1]
    vol = np.abs(signed_volumes(points, cells))
    return float(np.sum(vol * f_values[cells].sum(axis=1)) / (d + 1) - integral)


def lower_bound_iso(volumes: np.ndarray, n: int) -> float:
    """Floor of Q(T, |x|^2, 1) for these n-simplex volumes: C_n sum |tau|^(1+2/n).

    Equality for equilateral simplices (Lemma 1 on the regular simplex); in 2D
    C_2 = 1/sqrt(3), so Q >= sum |tau|^2 / sqrt(3) (docs/paper.md, the lower bound).
    """
    vol = np.abs(np.asarray(volumes, dtype=float))
    return float(regular_simplex_constant(n) * np.sum(vol ** (1 + 2 / n)))


def regular_simplex_constant(n: int) -> float:
    """C_n with Q(tau, |x|^2, 1) = C_n |tau|^(1+2/n) for a regular n-simplex."""
    # regular simplex of edge 1: volume sqrt(n+1) / (n! 2^(n/2)); n(n+1)/2 edges of length 1
    vol = math.sqrt(n + 1) / (math.factorial(n) * 2 ** (n / 2))
    q = vol * 2 * (n * (n + 1) / 2) / (2 * (n + 1) * (n + 2))
    return q / vol ** (1 + 2 / n)


#: Dunavant's 6-point rule on the reference triangle (degree 4): barycentric points, weights
_A, _B = 0.445948490915965, 0.091576213509771
_WA, _WB = 0.223381589678011, 0.109951743655322
DUNAVANT6 = (
    np.array(
        [
            [_A, _A, 1 - 2 * _A],
            [_A, 1 - 2 * _A, _A],
            [1 - 2 * _A, _A, _A],
            [_B, _B, 1 - 2 * _B],
            [_B, 1 - 2 * _B, _B],
            [1 - 2 * _B, _B, _B],
        ]
    ),
    np.array([_WA] * 3 + [_WB] * 3),
)


_KA, _KB = 0.5854101966249685, 0.1381966011250105
#: the 4-point rule of degree 2 on a tetrahedron (positive weights; Keast)
KEAST4 = (
    np.full((4, 4), _KB) + np.eye(4) * (_KA - _KB),
    np.full(4, 0.25),
)


def _tet_children(t: np.ndarray) -> list[np.ndarray]:
    """The 8 children of equal volume of a tetrahedron (rows: barycentric vertices): its
    four corners and the octahedron cut along the diagonal m02-m13."""
    m = {(i, j): (t[i] + t[j]) / 2 for i in range(4) for j in range(i + 1, 4)}
    return [
        np.array(x)
        for x in (
            [t[0], m[0, 1], m[0, 2], m[0, 3]],
            [m[0, 1], t[1], m[1, 2], m[1, 3]],
            [m[0, 2], m[1, 2], t[2], m[2, 3]],
            [m[0, 3], m[1, 3], m[2, 3], t[3]],
            [m[0, 1], m[0, 2], m[0, 3], m[1, 3]],
            [m[0, 1], m[0, 2], m[1, 2], m[1, 3]],
            [m[0, 2], m[0, 3], m[1, 3], m[2, 3]],
            [m[0, 2], m[1, 2], m[1, 3], m[2, 3]],
        )
    ]


def composite_rule(level: int, dim: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric points and weights (summing to 1) of Dunavant's 6-point rule on each
    of the 4**level similar subtriangles of a triangle; in 3D, of the 4-point degree-2
    rule on each of the 8**level children of a tetrahedron (exact for quadratics)."""
    if dim == 3:
        tets = [np.eye(4)]
        for _ in range(level):
            tets = [c for t in tets for c in _tet_children(t)]
        lam, w = KEAST4
        return np.concatenate([lam @ t for t in tets]), np.tile(w, len(tets)) / len(tets)
    tris = [np.eye(3)]
    for _ in range(level):
        nxt = []
        for t in tris:
            m01, m12, m20 = (t[0] + t[1]) / 2, (t[1] + t[2]) / 2, (t[2] + t[0]) / 2
            nxt += [
                np.array(x)
                for x in ([t[0], m01, m20], [m01, t[1], m12], [m20, m12, t[2]], [m01, m12, m20])
            ]
        tris = nxt
    lam, w = DUNAVANT6
    pts = np.concatenate([lam @ t for t in tris])
    return pts, np.tile(w, len(tris)) / len(tris)


#: the rule the log and ``odtmesh quality`` use for non-quadratic f (stated in the README)
ERROR_RULE_LEVEL = 2
#: the same for tetrahedra (8 children with 4 points each)
ERROR_RULE_LEVEL_3D = 1


def rule_text(dim: int) -> str:
    """How the error of a non-quadratic f is integrated (for the summary and reports)."""
    if dim == 3:
        return (
            f"the 4-point degree-2 rule on the 8^{ERROR_RULE_LEVEL_3D} children of each tetrahedron"
        )
    return f"Dunavant's 6-point rule on 4^{ERROR_RULE_LEVEL} subtriangles of each cell"


def _pointwise_errors(points, cells, f, lam, chunk):
    """For chunks of cells: (first cell, |f - f_I| at the barycentric points ``lam``)."""
    fv = f(points)
    for lo in range(0, len(cells), chunk):
        c = cells[lo : lo + chunk]
        x = lam @ points[c]  # (cells, quadrature points, d)
        fi = fv[c] @ lam.T
        fx = f(x.reshape(-1, points.shape[1])).reshape(len(c), -1)
        yield lo, np.abs(fx - fi)


def interpolation_errors(
    points: np.ndarray,
    cells: np.ndarray,
    f,
    p: float | Sequence[float] = 1.0,
    level: int | None = None,
    chunk: int = 20000,
) -> np.ndarray:
    """Per cell ``∫ |f - f_I|^p`` (p finite) by the composite rule of ``level`` (default
    ERROR_RULE_LEVEL, ERROR_RULE_LEVEL_3D for tetrahedra); ``f`` maps (Q, d) points to
    (Q,) values, or is an ``expr:`` function's ``Program`` (then compiled, cell by cell:
    ``program_errors``). Q(T, f, p) = (sum of these) ** (1/p). Several p (a sequence)
    share one evaluation of f: then (len(p), M)."""
    dim = cells.shape[1] - 1
    if level is None:
        level = ERROR_RULE_LEVEL_3D if dim == 3 else ERROR_RULE_LEVEL
    lam, w = composite_rule(level, dim)
    vol = np.abs(signed_volumes(points, cells))
    ps = np.atleast_1d(np.asarray(p, dtype=float))
    out = np.empty((len(ps), len(cells)))
    if isinstance(f, Program):
        pts = np.ascontiguousarray(points, dtype=np.float64)
        cl = np.ascontiguousarray(cells, dtype=np.int64)
        program_errors(pts, cl, vol, lam, w, ps, f.arrays, f(pts).reshape(-1), out)
        return out if np.ndim(p) else out[0]
    for lo, err in _pointwise_errors(points, cells, f, lam, chunk):
        for k, q in enumerate(ps):
            out[k, lo : lo + len(err)] = vol[lo : lo + len(err)] * (err**q @ w)
    return out if np.ndim(p) else out[0]


#: cells per call of a program in ``program_errors`` (its points: this times the rule's)
PROGRAM_CELLS = 64


@kernel(size=1)
def program_errors(points, cells, vol, lam, w, ps, program, fv, out):
    """``interpolation_errors`` of a program: out[k, t] = vol[t] sum_q w_q |f - f_I|^ps[k]
    at the rule's points (``lam``, ``w``) of cell t, f the ``program``, ``fv`` its
    values at the vertices."""
    code, consts, outs, nreg = program
    m = cells.shape[0]
    c = cells.shape[1]
    d = points.shape[1]
    nq = w.shape[0]
    nblocks = (m + PROGRAM_CELLS - 1) // PROGRAM_CELLS
    for blk in prange(nblocks):
        lo = blk * PROGRAM_CELLS
        hi = min(m, lo + PROGRAM_CELLS)
        buf = np.empty(((hi - lo) * nq, d))
        fi = np.empty((hi - lo) * nq)
        val = np.empty(((hi - lo) * nq, 1))
        for t in range(lo, hi):
            for q in range(nq):
                r = (t - lo) * nq + q
                fi[r] = 0.0
                for a in range(d):
                    buf[r, a] = 0.0
                for j in range(c):
                    v = cells[t, j]
                    fi[r] += lam[q, j] * fv[v]
                    for a in range(d):
                        buf[r, a] += lam[q, j] * points[v, a]
        evaluate(code, consts, outs, nreg, buf, val)
        for t in range(lo, hi):
            for k in range(ps.shape[0]):
                acc = 0.0
                for q in range(nq):
                    r = (t - lo) * nq + q
                    e = abs(val[r, 0] - fi[r])
                    acc += (e if ps[k] == 1.0 else e ** ps[k]) * w[q]
                out[k, t] = vol[t] * acc


@kernel(size=1, fastmath=FAST)
def star_line_search(points, cells, ptr, inc_t, inc_k, verts, proposal, fv, lam, w, steps,
                     program, best):  # fmt: skip
    """For each vertex ``verts[i]``, the point ``best[i]`` among x + s (proposal[i] - x),
    s in ``steps``, with the smallest true local error: the integral of |f - f_I| over
    its star by the rule (``lam``, ``w``, as ``composite_rule`` gives it) on each cell,
    Q(T, f, 1) of the star's cells with the vertex at that point (Theorem 2's error
    measured, not its formula: f need not be convex). f is the ``program``
    (``odtmesh.kernels.program``), ``fv`` its values at the vertices. The cells' volumes
    are affine in the vertex (``star_cell``); the first of equal errors is kept, a NaN
    error never."""
    code, consts, outs, nreg = program
    d = points.shape[1]
    c = d + 1
    nq = w.shape[0]
    for i in prange(verts.shape[0]):
        v = verts[i]
        e0 = ptr[v]
        ne = ptr[v + 1] - e0
        x = np.zeros(3)
        u = np.zeros(3)
        still = True
        for a in range(d):
            x[a] = points[v, a]
            u[a] = proposal[i, a] - x[a]
            best[i, a] = x[a]
            still = still and u[a] == 0.0
        if still:  # every candidate is x
            continue
        vol = np.empty(ne)
        grad = np.zeros((ne, 3))
        # the parts of the quadrature points and of the interpolant from the facet
        qf = np.empty((ne * nq, d))
        fif = np.empty(ne * nq)
        for j in range(ne):
            t = inc_t[e0 + j]
            k = inc_k[e0 + j]
            vol[j], grad[j, 0], grad[j, 1], grad[j, 2] = star_cell(points, cells, t, k, x[0],
                                                                 x[1], x[2])  # fmt: skip
            for q in range(nq):
                r = j * nq + q
                fif[r] = 0.0
                for a in range(d):
                    qf[r, a] = 0.0
                for m in range(1, c):
                    g = cells[t, after(k, m, c)]
                    fif[r] += lam[q, m] * fv[g]
                    for a in range(d):
                        qf[r, a] += lam[q, m] * points[g, a]
        buf = np.empty((1 + ne * nq, d))
        val = np.empty((1 + ne * nq, 1))
        best_e = np.inf
        for s in steps:
            for a in range(d):
                buf[0, a] = x[a] + s * u[a]
            for r in range(ne * nq):
                q = r % nq
                for a in range(d):
                    buf[1 + r, a] = lam[q, 0] * buf[0, a] + qf[r, a]
            evaluate(code, consts, outs, nreg, buf, val)
            fy = val[0, 0]
            en = 0.0
            for j in range(ne):
                vy = vol[j]
                for a in range(d):
                    vy += grad[j, a] * (buf[0, a] - x[a])
                local = 0.0
                for q in range(nq):
                    r = j * nq + q
                    local += abs(val[1 + r, 0] - (lam[q, 0] * fy + fif[r])) * w[q]
                en += local * vy
            if en < best_e:
                best_e = en
                for a in range(d):
                    best[i, a] = buf[0, a]


def lattice_points(k: int) -> np.ndarray:
    """Barycentric coordinates of the order-k lattice of a triangle ((k+1)(k+2)/2 points)."""
    pts = [(i, j, k - i - j) for i in range(k + 1) for j in range(k + 1 - i)]
    return np.array(pts, dtype=float) / k


#: the sup-norm sample: the barycentric lattice of this order in every triangle
SUP_LATTICE = 24


def sup_errors(
    points: np.ndarray, cells: np.ndarray, f, k: int = SUP_LATTICE, chunk: int = 5000
) -> np.ndarray:
    """Per triangle, max |f - f_I| over the order-k barycentric lattice of the triangle."""
    out = np.empty(len(cells))
    for lo, err in _pointwise_errors(points, cells, f, lattice_points(k), chunk):
        out[lo : lo + len(err)] = err.max(axis=1)
    return out


def quadratic_sup_errors(points: np.ndarray, cells: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Exact max of f_I - f >= 0 per triangle for f = x^T H x / 2 with H positive definite.

    f_I - f is a concave quadratic; its maximum is at the stationary point if that lies
    in the triangle, else on an edge, where it is a concave parabola in the edge
    parameter (maximum 1/8 e^T H e at the edge midpoint, as f_I - f vanishes at both ends).
    """
    x = points[cells]
    # relative to vertex 0: g(y) = f_I(y) - f(y) with f(y) = y^T H y / 2 (shift-invariant)
    e1, e2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    q = lambda a: 0.5 * np.einsum("mi,ij,mj->m", a, h, a)  # noqa: E731
    # in barycentric terms y = s e1 + t e2: g = s q(e1) + t q(e2) - q(s e1 + t e2)
    a11, a22 = 2 * q(e1), 2 * q(e2)
    a12 = np.einsum("mi,ij,mj->m", e1, h, e2)
    det = a11 * a22 - a12**2
    # stationary point: [a11 a12; a12 a22] [s t] = [q(e1) q(e2)]
    b1, b2 = q(e1), q(e2)
    s = (b1 * a22 - b2 * a12) / det
    t = (a11 * b2 - a12 * b1) / det
    inside = (s >= 0) & (t >= 0) & (s + t <= 1)
    interior = s * b1 + t * b2 - 0.5 * (a11 * s * s + 2 * a12 * s * t + a22 * t * t)
    edges = np.stack([q(e1), q(e2), q(x[:, 2] - x[:, 1])], axis=1) / 4
    return np.where(inside, interior, edges.max(axis=1))
