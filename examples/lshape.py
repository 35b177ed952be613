"""Poisson on the L-shaped domain: uniform refinement, odtmesh's loop and MMG2D's loop.

    python examples/lshape.py            # writes docs/examples/lshape.md and lshape.png

-Laplace u = 0 on (-1, 1)^2 without its first quadrant, u = r^(2/3) sin(2 theta / 3) on
the boundary (theta from the positive y axis, so u = 0 on both edges at the re-entrant
corner): the exact solution, singular at the corner. P1 elements (scikit-fem); the error
is the energy error |u - u_h|_H1. Uniform refinement converges as N^(-1/3); a mesh graded
towards the corner recovers the optimal N^(-1/2).

The loop (for odtmesh and for MMG2D alike, from the same initial mesh): solve, recover
the metric of u_h (``odtmesh.metrics.from_values``, M = |H| floored: the metric whose
unit meshes equidistribute the H^1-seminorm error of P1 interpolation in 2D), adapt to the
next vertex count, solve again. MMG gets the same tensors (see solver_loop.py). odtmesh
grades its metric with ``gradation=1.3`` (MMG's default hgrad); MMG gets the tensors
before the gradation and grades them itself.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import skfem
from skfem.helpers import dot, grad

sys.path.insert(0, str(Path(__file__).resolve().parent))
from solver_loop import DOCS, loops, plot, report, series, solve_dirichlet, uniform_rows  # noqa: E402

from odtmesh import metrics  # noqa: E402

#: the vertex counts of the adaptive loops (each cycle adapts to the next one)
COUNTS = (200, 400, 800, 1600, 3200, 6400, 12800)
#: uniform refinements of the initial mesh (8 vertices): 65 ... 49665 vertices
UNIFORM = (2, 3, 4, 5, 6, 7)
#: None: M = |H| (the H^1-seminorm metric in 2D); a number p: the L^p-optimal metric
LP = None
#: odtmesh's metric gradation (``from_values(..., gradation=...)``): MMG's default hgrad,
#: so that both loops grade alike; MMG gets the tensors before the gradation and grades
#: them itself
GRADATION = 1.3


def angle(x, y):
    """theta in [0, 3 pi / 2] from the positive y axis, counter-clockwise."""
    return np.mod(np.arctan2(y, x) - np.pi / 2, 2 * np.pi)


def exact(x, y):
    return np.hypot(x, y) ** (2 / 3) * np.sin(2 / 3 * angle(x, y))


def exact_grad(x, y):
    r = np.maximum(np.hypot(x, y), 1e-300)
    a, th = np.arctan2(y, x), angle(x, y)
    ur = 2 / 3 * r ** (-1 / 3) * np.sin(2 / 3 * th)
    ut = 2 / 3 * r ** (-1 / 3) * np.cos(2 / 3 * th)  # (1/r) du/dtheta
    return ur * np.cos(a) - ut * np.sin(a), ur * np.sin(a) + ut * np.cos(a)


@skfem.BilinearForm
def laplace(u, v, w):
    return dot(grad(u), grad(v))


@skfem.Functional
def energy_error2(w):
    gx, gy = exact_grad(w.x[0], w.x[1])
    return (w["uh"].grad[0] - gx) ** 2 + (w["uh"].grad[1] - gy) ** 2


def initial_mesh() -> tuple[np.ndarray, np.ndarray]:
    m = skfem.MeshTri.init_lshaped().refined(UNIFORM[0])
    return m.p.T.copy(), m.t.T.copy()


def solve(points, cells) -> tuple[np.ndarray, float]:
    """u_h at the vertices and its energy error."""
    m = skfem.MeshTri(np.ascontiguousarray(points.T), np.ascontiguousarray(cells.T))
    return solve_dirichlet(m, skfem.ElementTriP1(), 4, exact, laplace, None, energy_error2)


def metric_of(points, cells, u):
    import odtmesh

    return metrics.from_values(odtmesh.Mesh(points, cells), u, lp=LP, gradation=GRADATION)


#: the MMG2D loops: its defaults (metric gradation hgrad 1.3) and with the gradation off
#: (then it adapts to exactly the metric odtmesh gets)
MMG = {"MMG2D": {}, "MMG2D, hgrad off": {"hgrad": -1}}


def run(counts=COUNTS, uniform=UNIFORM, mmg=None) -> dict:
    """Uniform refinement, odtmesh's loop and the MMG loops: {name: [Row, ...]}."""
    m0 = skfem.MeshTri.init_lshaped()
    out = {"uniform": uniform_rows(m0, uniform, solve)}
    out.update(loops(initial_mesh(), solve, metric_of, counts, MMG if mmg is None else mmg))
    return out


def main() -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    out = run()
    text = report(out, "energy error", time.perf_counter() - t0, time.process_time() - c0)
    DOCS.mkdir(parents=True, exist_ok=True)
    (DOCS / "lshape.md").write_text(text)
    plot(series(out), DOCS / "lshape.png", "energy error |u - u_h|_H1",
         "Poisson on the L-shape, u = r^(2/3) sin(2 theta/3)",
         [(-1 / 3, "N^(-1/3)"), (-1 / 2, "N^(-1/2)")])  # fmt: skip
    print(text)


if __name__ == "__main__":
    main()
