"""3D: a layer across the unit cube, odtmesh's loop against MMG3D's, three cycles.

    python examples/box3d.py             # writes docs/examples/box3d.md and box3d.png
    python examples/box3d.py --hgrad-off # and MMG3D's loop without its gradation

-Laplace u = f in the unit cube with the manufactured solution
u = tanh((x + y + z - 3/2) / (sqrt(3) eps)), eps = 0.05: a planar layer across the
cube's diagonal, not aligned with any face. u on the boundary; P1 tetrahedra
(scikit-fem); the error is ||u - u_h||_L2; the metric is the L2-optimal metric of u_h
(``from_values(..., lp=2)``), the same tensors for MMG3D (see solver_loop.py).
"""

from __future__ import annotations

import math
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

EPS = 0.05
COUNTS = (600, 1200, 2400)
#: uniform refinements of the 5^3-vertex cube: 729 and 4913 vertices
UNIFORM = (1, 2)
#: the loops start from the cube with 9 vertices a side (729)
START = 9
LP = 2.0
#: MMG3D's loop: its defaults (metric gradation hgrad 1.3) but hmax = 1, the cube's side
#: (without a bound MMG3D fails on the sizes far from the layer, where the Hessian is
#: nearly zero: "Remeshing failed in MMG3D_mmg3dlib"); ``--hgrad-off`` adds the loop
#: with the gradation off (about 20 s more)
MMG = {"MMG3D": {"hmax": 1.0}}
HGRAD_OFF = {"MMG3D, hgrad off": {"hgrad": -1, "hmax": 1.0}}


def exact(x, y, z):
    return np.tanh((x + y + z - 1.5) / (math.sqrt(3.0) * EPS))


def source(x, y, z):
    """f = -Laplace u = 2 t (1 - t^2) / eps^2, t = u."""
    t = exact(x, y, z)
    return 2.0 * t * (1.0 - t**2) / EPS**2


@skfem.BilinearForm
def laplace(u, v, w):
    return dot(grad(u), grad(v))


@skfem.LinearForm
def load(v, w):
    return source(*w.x) * v


@skfem.Functional
def l2_error2(w):
    return (w["uh"] - exact(*w.x)) ** 2


def initial_mesh():
    g = np.linspace(0.0, 1.0, START)
    m = skfem.MeshTet.init_tensor(g, g, g)
    return m.p.T.copy(), m.t.T.copy()


def solve(points, cells):
    """u_h at the vertices and its L2 error."""
    m = skfem.MeshTet(np.ascontiguousarray(points.T), np.ascontiguousarray(cells.T))
    return solve_dirichlet(m, skfem.ElementTetP1(), 4, exact, laplace, load, l2_error2)


def metric_of(points, cells, u):
    return metrics.from_values(odtmesh.Mesh(points, cells), u, lp=LP)


def run(counts=COUNTS, uniform=UNIFORM, mmg=None) -> dict:
    """Uniform refinement, odtmesh's loop and the MMG3D loops: {name: [Row, ...]}."""
    g = np.linspace(0.0, 1.0, 5)
    m0 = skfem.MeshTet.init_tensor(g, g, g)
    out = {"uniform": uniform_rows(m0, uniform, solve)}
    out.update(loops(initial_mesh(), solve, metric_of, counts, MMG if mmg is None else mmg))
    return out


def main() -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    out = run(mmg={**MMG, **HGRAD_OFF} if "--hgrad-off" in sys.argv else MMG)
    text = report(out, "L2 error", time.perf_counter() - t0, time.process_time() - c0)
    DOCS.mkdir(parents=True, exist_ok=True)
    (DOCS / "box3d.md").write_text(text)
    plot(series(out), DOCS / "box3d.png", "L2 error ||u - u_h||",
         f"3D layer, u = tanh((x+y+z-3/2)/(sqrt(3) {EPS:g}))", [(-2 / 3, "N^(-2/3)")])  # fmt: skip
    print(text)


if __name__ == "__main__":
    main()
