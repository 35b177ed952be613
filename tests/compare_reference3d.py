"""Measure, by hand (not a test): odtmesh's odt1 on random Delaunay cubes against
references that re-tetrahedralise (qhull) after every sweep, as the ten-sweep test does.

    python tests/compare_reference3d.py [--sweeps 10]

References: ``halving`` (tests/reference3d.py: sequential, halving an infeasible step),
``gs-cube`` (sequential, the full step unless the target leaves the cube) and
``jacobi-cube`` (all vertices at once, the same check). Prints odtmesh / reference."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import Delaunay

sys.path.insert(0, str(Path(__file__).parent))
import reference3d as ref  # noqa: E402
from test_tetra_flips import cube_mesh  # noqa: E402

import odtmesh  # noqa: E402


def _volumes(p, c):
    a = p[c] - p[c][:, :1]
    return np.einsum("ij,ij->i", np.cross(a[:, 1], a[:, 2]), a[:, 3]) / 6


def _delaunay(p):
    c = Delaunay(p).simplices
    return c[np.abs(_volumes(p, c)) > 1e-14]


def _targets(p, c):
    """Eq. (17) for every vertex: the volume-weighted mean of its cells' circumcentres."""
    a = p[c]
    lhs = 2 * (a[:, 1:] - a[:, :1])
    rhs = (a[:, 1:] ** 2).sum(2) - (a[:, :1] ** 2).sum(2)
    cc = np.linalg.solve(lhs, rhs[..., None])[..., 0]
    w = np.abs(_volumes(p, c))
    num, den = np.zeros_like(p), np.zeros(len(p))
    for k in range(4):
        np.add.at(num, c[:, k], w[:, None] * cc)
        np.add.at(den, c[:, k], w)
    return num / np.maximum(den, 1e-300)[:, None]


def _inside(x):
    return np.all((x > 0) & (x < 1), axis=-1)


def jacobi_cube(p, fixed, sweeps):
    p = p.copy()
    for _ in range(sweeps):
        t = _targets(p, _delaunay(p))
        move = ~fixed & _inside(t)
        p[move] = t[move]
    return ref.error(p, _delaunay(p))


def gs_cube(p, fixed, sweeps):
    p = p.copy()
    for _ in range(sweeps):
        c = _delaunay(p)
        stars = [[] for _ in p]
        for ti, cell in enumerate(c):
            for v in cell:
                stars[v].append(ti)
        for i in np.flatnonzero(~fixed):
            t = _targets(p, c[stars[i]])[i] if stars[i] else p[i]
            if _inside(t):
                p[i] = t
    return ref.error(p, _delaunay(p))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweeps", type=int, default=10)
    n = ap.parse_args().sweeps
    print(f"{'mesh':>22} {'odtmesh':>10} {'halving':>8} {'gs-cube':>8} {'jacobi-cube':>11}")
    for seed, n_face, n_in in [(5, 30, 200), (1, 30, 300), (2, 0, 300), (3, 50, 500)]:
        pts, cells = cube_mesh(seed, n_face, n_in)
        m = odtmesh.Mesh(pts, cells)
        fixed = np.asarray(m.fixed)
        ours = (
            odtmesh.smooth(m, "odt1", sweeps=n, options=odtmesh.SmoothOptions(slivers=False))
            .records[-1]
            .error
        )
        refs = [ref.run(pts, fixed, n)[2][-1], gs_cube(pts, fixed, n), jacobi_cube(pts, fixed, n)]
        name = f"seed {seed}, {n_face}/face, {n_in} in"
        print(f"{name:>22} {ours:10.4g} " + " ".join(f"{ours / r:8.4f}" for r in refs))


if __name__ == "__main__":
    main()
