"""An interior layer: uniform refinement, odtmesh's loop and MMG2D's loop, L2 error.

    python examples/layer.py             # writes docs/examples/layer.md and layer.png

-Laplace u = f on the unit square with the manufactured solution
u = tanh((r - 1/2) / eps), r the distance to (-0.1, -0.1), eps = 0.01 (the paper's layer
geometry, a tanh profile): a curved layer of width about 2 eps across which u jumps by 2.
u on the boundary; P1 elements (scikit-fem); the error is ||u - u_h||_L2. The loop adapts
to the L2-optimal metric of u_h (``from_values(..., lp=2)``: det(|H|)^(-1/6) |H|), which
is strongly anisotropic in the layer: the optimal rate is N^(-1), as for uniform
refinement once it resolves the layer, but with a constant many times smaller.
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

import odtmesh  # noqa: E402
from odtmesh import metrics  # noqa: E402

EPS = 0.01
CENTRE = (-0.1, -0.1)
COUNTS = (500, 1000, 2000, 4000, 8000, 16000)
#: uniform refinements of the unit square's 4-triangle mesh: 145 ... 131073 vertices
UNIFORM = (3, 4, 5, 6, 7, 8)
#: the initial mesh of the loops: 545 vertices
START = 4
LP = 2.0
MMG = {"MMG2D": {}, "MMG2D, hgrad off": {"hgrad": -1}}


def exact(x, y):
    r = np.hypot(x - CENTRE[0], y - CENTRE[1])
    return np.tanh((r - 0.5) / EPS)


def source(x, y):
    """f = -Laplace u = -(u_rr + u_r / r)."""
    r = np.hypot(x - CENTRE[0], y - CENTRE[1])
    t = np.tanh((r - 0.5) / EPS)
    s2 = 1.0 - t**2
    return -(-2.0 * t * s2 / EPS**2 + s2 / (EPS * r))


@skfem.BilinearForm
def laplace(u, v, w):
    return dot(grad(u), grad(v))


@skfem.LinearForm
def load(v, w):
    return source(w.x[0], w.x[1]) * v


@skfem.Functional
def l2_error2(w):
    return (w["uh"] - exact(w.x[0], w.x[1])) ** 2


def initial_mesh():
    m = skfem.MeshTri.init_sqsymmetric().refined(START)
    return m.p.T.copy(), m.t.T.copy()


def solve(points, cells):
    """u_h at the vertices and its L2 error."""
    m = skfem.MeshTri(np.ascontiguousarray(points.T), np.ascontiguousarray(cells.T))
    return solve_dirichlet(m, skfem.ElementTriP1(), 6, exact, laplace, load, l2_error2)


def metric_of(points, cells, u):
    return metrics.from_values(odtmesh.Mesh(points, cells), u, lp=LP)


def run(counts=COUNTS, uniform=UNIFORM, mmg=None) -> dict:
    """Uniform refinement, odtmesh's loop and the MMG loops: {name: [Row, ...]}."""
    m0 = skfem.MeshTri.init_sqsymmetric()
    out = {"uniform": uniform_rows(m0, uniform, solve)}
    out.update(loops(initial_mesh(), solve, metric_of, counts, MMG if mmg is None else mmg))
    return out


def main() -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    out = run()
    text = report(out, "L2 error", time.perf_counter() - t0, time.process_time() - c0)
    DOCS.mkdir(parents=True, exist_ok=True)
    (DOCS / "layer.md").write_text(text)
    plot(series(out), DOCS / "layer.png", "L2 error ||u - u_h||",
         f"Interior layer, u = tanh((r - 1/2)/{EPS:g})", [(-1.0, "N^(-1)")])  # fmt: skip
    print(text)


if __name__ == "__main__":
    main()
