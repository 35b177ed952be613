"""A plain sequential 3D ODT (eq. 17: the volume-weighted mean of the circumcentres),
halving each step until the star stays valid, and a Delaunay re-tetrahedralisation
(scipy/qhull) after every sweep: the reference of the ten-sweep tetrahedral test.
Shares no code with odtmesh."""

from __future__ import annotations

from itertools import combinations

import numpy as np
from scipy.spatial import Delaunay


def vol(x):
    return np.linalg.det(np.stack([x[1] - x[0], x[2] - x[0], x[3] - x[0]])) / 6


def circumcentre(x):
    return np.linalg.solve(2 * (x[1:] - x[0]), (x[1:] ** 2).sum(1) - (x[0] ** 2).sum())


def error(points, cells, h=None):
    """Lemma 1 summed: |T| / 40 sum_{i<j} e^T H e (f = x^T H x / 2)."""
    h = 2.0 * np.eye(3) if h is None else h
    q = 0.0
    for t in cells:
        x = points[t]
        s = sum((x[i] - x[j]) @ h @ (x[i] - x[j]) for i, j in combinations(range(4), 2))
        q += abs(vol(x)) * s / 40
    return q


def sweep(points, cells, fixed):
    stars = [[] for _ in points]
    for ti, t in enumerate(cells):
        for v in t:
            stars[v].append(ti)
    for i in range(len(points)):
        if fixed[i] or not stars[i]:
            continue
        x = points[cells[stars[i]]]
        w = np.array([abs(vol(y)) for y in x])
        c = np.array([circumcentre(y) for y in x])
        target = (w[:, None] * c).sum(0) / w.sum()
        old = points[i].copy()
        sign = [np.sign(vol(y)) for y in x]
        s = 1.0
        while s > 1e-3:
            points[i] = old + s * (target - old)
            vs = [vol(points[cells[t]]) for t in stars[i]]
            if all(np.sign(v) == g and abs(v) > 1e-2 * w.mean() for v, g in zip(vs, sign)):
                break
            s /= 2
        else:
            points[i] = old


def run(points, fixed, sweeps):
    points = np.array(points, dtype=float)
    cells = Delaunay(points).simplices
    errors = [error(points, cells)]
    for _ in range(sweeps):
        sweep(points, cells, fixed)
        cells = Delaunay(points).simplices
        errors.append(error(points, cells))
    return points, cells, errors
