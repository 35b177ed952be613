"""A small P1 finite element Poisson solver for the tests (independent of odtmesh)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def poisson_error(points, cells, u, f, boundary):
    """Solve -lap v = f, v = u on the boundary vertices; return the max nodal error |v - u|
    and the discrete energy-norm error against the interpolant of u."""
    x = points[cells]
    e1, e2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    area = 0.5 * np.abs(det)
    # gradients of the barycentric functions
    inv = np.linalg.inv(np.stack([e1, e2], axis=2))  # rows: grad lambda1, lambda2
    g = np.concatenate([-(inv[:, 0] + inv[:, 1])[:, None], inv], axis=1)
    ke = area[:, None, None] * np.einsum("mik,mjk->mij", g, g)
    n = len(points)
    rows = np.repeat(cells, 3, axis=1).ravel()
    cols = np.tile(cells, (1, 3)).ravel()
    a = sp.csr_matrix((ke.ravel(), (rows, cols)), shape=(n, n))
    # load by the edge-midpoint rule (exact for quadratics)
    b = np.zeros(n)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        mid = 0.5 * (x[:, i] + x[:, j])
        fm = f(mid) * area / 3
        np.add.at(b, cells[:, i], 0.5 * fm)
        np.add.at(b, cells[:, j], 0.5 * fm)
    used = np.unique(cells)
    free = np.setdiff1d(used, np.flatnonzero(boundary))
    v = np.zeros(n)
    v[boundary] = u(points[boundary])
    rhs = b - a @ v
    v[free] = spla.spsolve(a[free][:, free].tocsc(), rhs[free])
    err = v - u(points)
    err[np.setdiff1d(np.arange(n), used)] = 0
    return float(np.max(np.abs(err[used]))), float(np.sqrt(err @ (a @ err)))
