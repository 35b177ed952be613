"""Build time and memory of ``odtmesh.model.build`` against the boundary's size (printed,
not asserted; docs/model.md keeps a run).

The meshes are made here without gmsh so that large sizes are quick: a slab of n x n x 1
cubes, six tetrahedra each, bent so that its top and bottom are smooth curved surfaces
(z + 0.1 sin(2 pi x) sin(2 pi y)); about 4 n^2 boundary faces. ``--2d``: a disk-like
square grid's boundary (4 n edges) in 2D. Memory is tracemalloc's peak during build
(numpy's allocations are traced), the mesh itself not counted.

    PYTHONPATH=. python benchmarks/model_build.py [--sizes 20,40,80,160]
"""

from __future__ import annotations

import argparse
import itertools
import time
import tracemalloc

import numpy as np

from odtmesh import model
from odtmesh.mesh import Mesh


def slab(n: int) -> Mesh:
    g = np.arange(n + 1) / n
    x, y, z = np.meshgrid(g, g, [0.0, 1.0], indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), 0.05 * z.ravel()], axis=1)
    pts[:, 2] += 0.1 * np.sin(2 * np.pi * pts[:, 0]) * np.sin(2 * np.pi * pts[:, 1])
    vid = np.arange(len(pts)).reshape(n + 1, n + 1, 2)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    i, j = i.ravel(), j.ravel()
    corner = [vid[i + a, j + b, c] for a, b, c in itertools.product([0, 1], repeat=3)]
    tets = []
    for perm in itertools.permutations(range(3)):
        bits = [0, 0, 0]
        path = [corner[0]]
        for ax in perm:
            bits[ax] = 1
            path.append(corner[bits[0] * 4 + bits[1] * 2 + bits[2]])
        tets.append(np.stack(path, axis=1))
    return Mesh(pts, np.concatenate(tets))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="20,40,80,160")
    args = ap.parse_args()
    print(f"{'n':>5} {'cells':>9} {'bnd faces':>10} {'ridges':>7} {'build s':>8} "
          f"{'s/1e5 faces':>11} {'peak MB':>8} {'kB/face':>8} {'project 1e5 s':>13}")
    for n in (int(s) for s in args.sizes.split(",")):
        mesh = slab(n)
        _ = mesh.neighbours, mesh.constrained_facets  # the mesh's own, not the model's
        model.build(mesh)  # warm up imports
        tracemalloc.start()
        t0 = time.perf_counter()
        mod = model.build(mesh)
        dt = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        nf = len(mod.faces)
        rng = np.random.default_rng(0)
        f = rng.integers(0, nf, 100_000)
        lam = rng.dirichlet([1, 1, 1], f.size)
        x = np.einsum("pk,pkd->pd", lam, mesh.points[mod.faces[f]])
        x += rng.normal(0, 1e-3, x.shape)
        t1 = time.perf_counter()
        mod.project(x, f + mod.n_segments)
        tp = time.perf_counter() - t1
        print(f"{n:>5} {len(mesh.cells):>9} {nf:>10} {mod.n_segments:>7} {dt:>8.3f} "
              f"{dt / nf * 1e5:>11.3f} {peak / 2**20:>8.1f} {peak / nf / 1024:>8.2f} {tp:>13.3f}")


if __name__ == "__main__":
    main()
