"""A plain sequential implementation of the paper's algorithm, for comparison only.

Vertex by vertex in index order (Gauss-Seidel), targets from the textbook forms (ring
mean; centroids; circumcentres for ODT, computed in the metric's coordinates), halving
the step until the star stays valid, then Lawson flips by the in-circle test in the
metric, one edge at a time. Written for clarity, not speed; shares no code with odtmesh.
"""

from __future__ import annotations

import numpy as np


def signed_volumes(points, cells):
    """Signed volume of every simplex, det[x1 - x0, ..., xd - x0] / d!, by numpy."""
    x = np.asarray(points)[np.asarray(cells)]
    d = x.shape[2]
    return np.linalg.det(x[:, 1:] - x[:, :1]) / (2.0 if d == 2 else 6.0)


def area(a, b, c):
    return 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def circumcentre(a, b, c):
    d = 2 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    ux = ((a @ a) * (b[1] - c[1]) + (b @ b) * (c[1] - a[1]) + (c @ c) * (a[1] - b[1])) / d
    uy = ((a @ a) * (c[0] - b[0]) + (b @ b) * (a[0] - c[0]) + (c @ c) * (b[0] - a[0])) / d
    return np.array([ux, uy])


def error(points, cells, h):
    q = 0.0
    for t in cells:
        x = points[t]
        s = sum((x[i] - x[j]) @ h @ (x[i] - x[j]) for i, j in ((0, 1), (1, 2), (0, 2)))
        q += abs(area(*x)) * s / 24
    return q


def incircle_violated(a, b, c, d):
    """d strictly inside the circumcircle of the counter-clockwise triangle a, b, c."""
    m = np.array(
        [
            [*(a - d), (a - d) @ (a - d)],
            [*(b - d), (b - d) @ (b - d)],
            [*(c - d), (c - d) @ (c - d)],
        ]
    )
    return np.linalg.det(m) > 1e-12 * max(1.0, np.abs(m).max() ** 2)


def lawson(points, cells, fixed_edges, h):
    """Lawson flips by the in-circle test in the metric h: one (2, 2) matrix, or one per
    vertex (N, 2, 2), then averaged over each quadrilateral."""
    h = np.asarray(h)
    per_vertex = h.ndim == 3
    p = points if per_vertex else points @ np.linalg.cholesky(h)
    cells = [list(t) for t in cells]
    flips = 0
    changed = True
    while changed:
        changed = False
        owner = {}
        for ti, t in enumerate(cells):
            for k in range(3):
                owner.setdefault(frozenset((t[(k + 1) % 3], t[(k + 2) % 3])), []).append((ti, k))
        for e, lst in owner.items():
            if len(lst) != 2 or e in fixed_edges:
                continue
            (t1, k1), (t2, k2) = lst
            c, a, b = cells[t1][k1], cells[t1][(k1 + 1) % 3], cells[t1][(k1 + 2) % 3]
            d = cells[t2][k2]
            if set(cells[t1]) != {a, b, c} or set(cells[t2]) != {a, b, d}:
                continue  # changed by an earlier flip of this pass
            q = {v: p[v] for v in (a, b, c, d)}
            if per_vertex:
                lq = np.linalg.cholesky(h[[a, b, c, d]].mean(axis=0))
                q = {v: points[v] @ lq for v in (a, b, c, d)}
            if not incircle_violated(q[c], q[a], q[b], q[d]):
                continue
            if area(q[c], q[a], q[d]) <= 0 or area(q[d], q[b], q[c]) <= 0:
                continue
            cells[t1] = [c, a, d]
            cells[t2] = [d, b, c]
            flips += 1
            changed = True
    return np.array(cells), flips


def boundary_edges(cells):
    """Edges that belong to one triangle only."""
    boundary = set()
    for t in cells:
        for k in range(3):
            boundary ^= {frozenset((t[(k + 1) % 3], t[(k + 2) % 3]))}
    return boundary


def stars(cells, n):
    """For each vertex, the indices of the triangles that contain it."""
    star = {i: [] for i in range(n)}
    for ti, t in enumerate(cells):
        for v in t:
            star[v].append(ti)
    return star


def smooth(points, cells, fixed, smoother, h, sweeps, swap=True):
    """Returns the points, cells and the error after each sweep (index 0: input)."""
    pts = points.astype(float).copy()
    cells = np.array(cells)
    l_t = np.linalg.cholesky(h).T
    boundary = boundary_edges(cells)
    errs = [error(pts, cells, h)]
    for _ in range(sweeps):
        star = stars(cells, len(pts))
        for i in range(len(pts)):
            if fixed[i]:
                continue
            tris = cells[star[i]]
            x = pts[i].copy()
            areas = np.array([area(*pts[t]) for t in tris])
            if smoother == "laplace":
                ring = sorted({v for t in tris for v in t if v != i})
                target = pts[ring].mean(axis=0)
            elif smoother == "cvt1":
                cents = np.array([pts[t].mean(axis=0) for t in tris])
                target = (cents * areas[:, None]).sum(0) / areas.sum()
            elif smoother == "cvt2":
                cents = np.array([pts[t].mean(axis=0) for t in tris])
                w = areas**0.0
                target = (cents * w[:, None]).sum(0) / w.sum()
            elif smoother == "odt1":
                q = pts @ l_t.T
                cc = np.array([circumcentre(*q[t]) for t in tris])
                target = np.linalg.solve(l_t, (cc * areas[:, None]).sum(0) / areas.sum())
            else:
                raise ValueError(smoother)
            step = 1.0
            mean_area = areas.mean()
            for _ in range(60):
                pts[i] = x + step * (target - x)
                if all(area(*pts[t]) > 1e-3 * mean_area for t in tris):
                    break
                step *= 0.5
            else:
                pts[i] = x
        if swap:
            cells, _ = lawson(pts, cells, boundary, h)
        errs.append(error(pts, cells, h))
    return pts, cells, errs


def l1_error(points, cells, f, k: int = 12) -> float:
    """||f - f_I||_L1 of a function f (vectorised over (..., 2) points) on triangles, by
    the centroid rule on the k^2 congruent sub-triangles of each (exact in the limit,
    independent of odtmesh's quadratures)."""
    x = np.asarray(points, dtype=float)[np.asarray(cells)][:, :, :2]
    lam = []
    for i in range(k):
        for j in range(k - i):
            lam.append(((i + 1 / 3) / k, (j + 1 / 3) / k))
            if i + j < k - 1:
                lam.append(((i + 2 / 3) / k, (j + 2 / 3) / k))
    lam = np.array(lam)
    bary = np.c_[1 - lam.sum(axis=1), lam]
    q = np.einsum("qk,mkd->mqd", bary, x)
    fi = np.einsum("qk,mk->mq", bary, f(x))
    u, v = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    return float((np.abs(fi - f(q)).mean(axis=1) * area).sum())


def abs_hessian(h, floor, lp=None):
    """The metric of a Hessian as docs/paper.md and ``--hessian-floor``/``--lp`` state it,
    written out: |H| (absolute eigenvalues), each eigenvalue raised to at least ``floor``
    times the largest, then, for the L^p norm, H_p = det(|H|)^(-1/(2p+n)) |H| (eq. 3).
    ``h``: (M, n, n)."""
    h = np.asarray(h, dtype=float)
    n = h.shape[-1]
    w, v = np.linalg.eigh(0.5 * (h + np.swapaxes(h, -1, -2)))
    a = np.abs(w)
    a = np.maximum(a, floor * a.max(axis=-1, keepdims=True))
    if lp is not None:
        a = a * np.prod(a, axis=-1, keepdims=True) ** (-1.0 / (2 * lp + n))
    return np.einsum("mij,mj,mkj->mik", v, a, v)


def metric_odt_point(points, star_cells, h):
    """The ODT point of an interior vertex for f = x^T h x / 2 (h constant): the
    area-weighted mean of its triangles' circumcentres computed in the coordinates where
    h is the identity (docs/paper.md, "Circumcentres"), mapped back."""
    pts = np.asarray(points, dtype=float)
    lower = np.linalg.cholesky(h)  # h = L L^T: |e|_h = |e @ L|
    q = pts @ lower
    areas = np.array([abs(area(*pts[t])) for t in star_cells])
    cc = np.array([circumcentre(*q[t]) for t in star_cells])
    return np.linalg.solve(lower.T, (cc * areas[:, None]).sum(0) / areas.sum())


def mean_ratios_by_mapping(points, cells, tensors):
    """Each triangle's mean ratio in the metric of ``tensors`` (one per vertex, (N, 2, 2);
    each cell in the mean of its vertices'), independently of the package: map the cell
    by the square root of its tensor and take 4 sqrt(3) area / sum of squared sides."""
    w, v = np.linalg.eigh(tensors[cells].mean(axis=1))
    root = v @ (np.sqrt(w)[:, :, None] * v.transpose(0, 2, 1))
    y = np.einsum("cij,ckj->cki", root, points[cells])
    e = y[:, [1, 2, 0]] - y
    a, b = y[:, 1] - y[:, 0], y[:, 2] - y[:, 0]
    area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return 4.0 * np.sqrt(3.0) * area / (e * e).sum(axis=(1, 2))
