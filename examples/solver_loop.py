"""What the solver-loop examples share: the adaptation step by odtmesh and by MMG (through
mmgpy) from the same metric tensors, the mean ratio of a cell in a metric, convergence
rates, and the table and plot each example writes.

The loop, for either tool: solve on the mesh (scikit-fem, P1), recover the metric of the
solution (``odtmesh.metrics.from_values``: the Hessian of the vertex values by a
least-squares fit, |H| floored, with ``lp`` scaled to the L^p-optimal metric), adapt the
mesh to a vertex count, solve again. odtmesh gets the metric object; MMG gets the same
tensors at the same vertices (its metric input, MMG's other options its defaults), times a
constant that is rescaled, from the same input each time, until MMG's vertex count is
within 2% of odtmesh's at that cycle.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import odtmesh
from odtmesh import metrics
from odtmesh.kernels.geometry import reoriented
from odtmesh.kernels.simplex import signed_volumes

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "examples"
#: vertices of a unit mesh per unit of integral of sqrt(det M) (two equilateral
#: triangles a vertex in 2D, about six regular tetrahedra in 3D): MMG's first scale
KAPPA = {2: 2.0 / math.sqrt(3.0), 3: math.sqrt(2.0)}
#: MMG's count within this fraction of odtmesh's (after at most MMG_TRIES remeshings)
COUNT_MATCH = 0.02
MMG_TRIES = 12
#: the order of a symmetric tensor's components in MMG's metric input
MMG_ORDER = {2: [(0, 0), (0, 1), (1, 1)], 3: [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]}


@dataclass
class Step:
    """One adapted mesh of a loop and what it cost."""

    points: np.ndarray
    cells: np.ndarray
    seconds: float
    tries: int = 1
    #: the metric tensors of the background it was adapted to (unscaled), at its vertices
    tensors: np.ndarray | None = field(default=None, repr=False)


def tensors(metric, points: np.ndarray) -> np.ndarray:
    """The metric's tensors (what ``adapt`` scales to its target) at ``points``."""
    if isinstance(metric, metrics.Quadratic):  # a quadratic solution: one tensor
        h = metrics.usable(metric.hessian[None], metric_floor(metric), None)
        return np.broadcast_to(h, (len(points), *h.shape[1:])).copy()
    return np.asarray(metric.vertex_tensors(np.ascontiguousarray(points)), dtype=float)


def metric_floor(metric) -> float:
    return getattr(metric, "floor", metrics.HESSIAN_FLOOR)


def odt_step(points, cells, metric, count: int, **options) -> Step:
    """odtmesh's adaptation of the mesh to ``metric`` and ``count`` vertices (``options``
    go to ``odtmesh.adapt``)."""
    t0 = time.perf_counter()
    res = odtmesh.adapt(odtmesh.Mesh(points, cells), metric, vertices=count, **options)
    seconds = time.perf_counter() - t0
    p, c = np.asarray(res.mesh.points), np.asarray(res.mesh.cells)
    return Step(p, c, seconds, 1, tensors(metric, p))


def mmg_step(points, cells, h: np.ndarray, count: int, **options) -> Step:
    """MMG's adaptation of the mesh to the tensors ``h`` (at its vertices) times a constant,
    rescaled until the count is within COUNT_MATCH of ``count`` (each remeshing from the
    same input); ``options`` go to MMG (``hgrad=-1``: no gradation)."""
    import mmgpy

    points = np.ascontiguousarray(points, dtype=np.float64)
    cells = reoriented(np.asarray(cells, dtype=np.int64), signed_volumes(points, cells))
    cells32 = np.ascontiguousarray(cells, dtype=np.int32)  # MMG wants positive volumes
    d = points.shape[1]
    vol = np.abs(signed_volumes(points, cells))
    root = np.sqrt(np.maximum(np.linalg.det(h), 0.0))[cells].mean(axis=1)
    scale = (count / (KAPPA[d] * float(vol @ root))) ** (2.0 / d)
    seconds = 0.0
    best, tries, last = None, 0, None
    while tries < MMG_TRIES:
        tries += 1
        m = mmgpy.MmgMesh2D(points, cells32) if d == 2 else mmgpy.MmgMesh3D(points, cells32)
        m.set_field("tensor", np.stack([scale * h[:, i, j] for i, j in MMG_ORDER[d]], axis=1))
        t0 = time.perf_counter()
        m.remesh(verbose=-1, **options)
        seconds += time.perf_counter() - t0
        p = np.asarray(m.get_vertices(), dtype=float)
        c = np.asarray(m.get_triangles() if d == 2 else m.get_tetrahedra(), dtype=np.int64)
        if best is None or abs(len(p) - count) < abs(len(best[0]) - count):
            best = (p, c)
        if abs(len(p) - count) <= COUNT_MATCH * count:
            break
        # the next scale: N ~ scale^(d/2) for a unit mesh; after two tries, the exponent
        # measured between them (secant in log-log, kept within [d/4, d])
        slope = d / 2.0
        if last is not None and last[1] != len(p) and last[0] != scale:
            slope = min(max(math.log(len(p) / last[1]) / math.log(scale / last[0]), d / 4), d)
        last = (scale, len(p))
        scale *= (count / len(p)) ** (1.0 / slope)
    p, c = best
    return Step(p, c, seconds, tries)


def mean_ratios(points: np.ndarray, cells: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Each cell's mean ratio in the metric (the mean of its vertices' tensors ``h``):
    d |K|_M^(2/d) over the sum of its squared edge lengths in M, normalised to 1 for the
    regular simplex (triangles 4 sqrt(3) |K|_M / sum l^2, tetrahedra
    12 (3 |K|_M)^(2/3) / sum l^2); independent of the metric's scale."""
    d = points.shape[1]
    m = h[cells].mean(axis=1)
    x = points[cells]
    e = x[:, 1:] - x[:, :1]
    vol = np.abs(np.linalg.det(e)) / math.factorial(d) * np.sqrt(np.linalg.det(m))
    pairs = [(i, j) for i in range(d + 1) for j in range(i + 1, d + 1)]
    s = sum(np.einsum("mi,mij,mj->m", x[:, j] - x[:, i], m, x[:, j] - x[:, i]) for i, j in pairs)
    if d == 2:
        return 4.0 * math.sqrt(3.0) * vol / s
    return 12.0 * (3.0 * vol) ** (2.0 / 3.0) / s


def rate(n: np.ndarray, err: np.ndarray) -> float:
    """The least-squares slope of log(error) against log(N)."""
    return float(np.polyfit(np.log(n), np.log(err), 1)[0])


def table(columns: list[str], rows: list[list]) -> str:
    """A markdown table."""
    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        out.append("| " + " | ".join(_fmt(v) for v in r) + " |")
    return "\n".join(out) + "\n"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)


def local_rates(n, err) -> list:
    """The rate between each row and the one before ('' for the first)."""
    return [""] + [f"{math.log(err[k] / err[k - 1]) / math.log(n[k] / n[k - 1]):.2f}"
                   for k in range(1, len(n))]  # fmt: skip


def plot(series: dict[str, tuple], path: Path, ylabel: str, title: str, slopes=()) -> None:
    """Error against N, log-log, one line per loop; ``slopes``: (exponent, label) guides."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    for (name, (n, e)), mark in zip(series.items(), "os^dv"):
        ax.loglog(n, e, marker=mark, label=name)
    n_all = np.concatenate([np.asarray(v[0], dtype=float) for v in series.values()])
    e_all = np.concatenate([np.asarray(v[1], dtype=float) for v in series.values()])
    lo, hi = n_all.min(), n_all.max()
    for k, (s, label) in enumerate(slopes):
        e0 = e_all.max() * (0.5 if k else 0.35)
        ax.loglog([lo, hi], [e0, e0 * (hi / lo) ** s], "k--" if k else "k:", lw=0.8, label=label)
    ax.set_xlabel("vertices N")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


@dataclass
class Row:
    """One mesh of a loop: its vertex count, error, the adaptation's seconds, MMG's
    remeshings, and the worst mean ratio in the metric it was adapted to (with the
    fraction of cells below 0.3)."""

    n: int
    error: float
    seconds: float = 0.0
    tries: int = 0
    worst: float = float("nan")
    below: float = float("nan")


def solve_dirichlet(mesh, element, intorder: int, exact, laplace, load, error2):
    """P1 finite elements (scikit-fem) on ``mesh``: the bilinear form ``laplace`` and the
    linear form ``load`` (None: no load) with u = ``exact`` at the boundary vertices;
    u_h at the vertices and the square root of the functional ``error2`` at u_h."""
    import skfem

    basis = skfem.Basis(mesh, element, intorder=intorder)
    a = laplace.assemble(basis)
    d = basis.get_dofs().all()
    x = np.zeros(basis.N)
    x[d] = exact(*mesh.p[:, d])
    b = load.assemble(basis) if load is not None else np.zeros(basis.N)
    u = skfem.solve(*skfem.condense(a, b, x=x, D=d))
    return u, float(np.sqrt(error2.assemble(basis, uh=basis.interpolate(u))))


def uniform_rows(m0, levels, solve) -> list:
    """The error of ``solve`` on the uniform refinements ``levels`` of the skfem mesh m0."""
    meshes = [m0.refined(k) for k in levels]
    return [Row(m.p.shape[1], solve(m.p.T, m.t.T)[1]) for m in meshes]


def loops(initial, solve, metric_of, counts, mmg_variants: dict[str, dict]) -> dict:
    """odtmesh's loop and one MMG loop per entry of ``mmg_variants`` (name: MMG's options),
    from the mesh ``initial`` = (points, cells): {name: [Row, ...]}. ``solve(points,
    cells)`` gives (u at the vertices, error); ``metric_of(points, cells, u)`` the metric.
    Each MMG loop's count is matched to odtmesh's at the same cycle."""
    out = {"odtmesh": []}
    odt = initial
    u, _ = solve(*odt)
    for n in counts:
        met = metric_of(*odt, u)
        step = odt_step(*odt, met, n)
        odt = (step.points, step.cells)
        u, e = solve(*odt)
        out["odtmesh"].append(Row(len(odt[0]), e, step.seconds, 1,
                                  *shape(odt[0], odt[1], step.tensors)))  # fmt: skip
    for name, options in mmg_variants.items():
        out[name] = []
        mesh = initial
        u, _ = solve(*mesh)
        for row in out["odtmesh"]:
            met = metric_of(*mesh, u)
            h = tensors(met, mesh[0])
            step = mmg_step(*mesh, h, row.n, **options)
            mesh = (step.points, step.cells)
            u, e = solve(*mesh)
            out[name].append(Row(len(mesh[0]), e, step.seconds, step.tries,
                                 *shape(mesh[0], mesh[1], tensors(met, mesh[0]))))  # fmt: skip
    return out


def shape(points, cells, h) -> tuple[float, float]:
    """The worst mean ratio in the metric and the fraction of cells below 0.3."""
    q = mean_ratios(points, cells, h)
    return float(q.min()), float((q < 0.3).mean())


def report(out: dict, error: str, seconds: float, cpu: float | None = None) -> str:
    """The markdown tables: each loop's N, error, rate, time, shape in the metric; then
    odtmesh against each MMG loop cycle by cycle."""
    lines = []
    for name, rows in out.items():
        n = np.array([r.n for r in rows], dtype=float)
        e = np.array([r.error for r in rows])
        tail = slice(max(0, len(n) - 4), None)
        lines.append(f"**{name}**: fitted rate over the last {len(n[tail])} meshes "
                     f"N^{rate(n[tail], e[tail]):.3f}\n")  # fmt: skip
        loc = local_rates(n, e)
        if name == "uniform":
            lines.append(table(["N", error, "rate"],
                               [[r.n, r.error, loc[k]] for k, r in enumerate(rows)]))  # fmt: skip
            continue
        cols = ["N", error, "rate", "adapt s", "worst mean ratio in M", "cells < 0.3"]
        data = [[r.n, r.error, loc[k], f"{r.seconds:.2f}", f"{r.worst:.3f}",
                 f"{100 * r.below:.1f}%"] for k, r in enumerate(rows)]  # fmt: skip
        if name != "odtmesh":
            cols.append("MMG remeshings")
            for k, r in enumerate(rows):
                data[k].append(r.tries)
        lines.append(table(cols, data))
    for name in [k for k in out if k not in ("uniform", "odtmesh")]:
        lines.append(f"**odtmesh against {name}, cycle by cycle**\n")
        cols = ["cycle", "N odtmesh", f"N {name}", "N off", "error odtmesh", f"error {name}",
                "ratio"]  # fmt: skip
        data = [[k + 1, a.n, b.n, f"{100 * (b.n / a.n - 1):+.1f}%", a.error, b.error,
                 f"{a.error / b.error:.3f}"]
                for k, (a, b) in enumerate(zip(out["odtmesh"], out[name]))]  # fmt: skip
        lines.append(table(cols, data))
    cpu_text = f" ({cpu:.0f} s of CPU time)" if cpu is not None else ""
    lines.append(f"Whole example: {seconds:.0f} s{cpu_text} on this machine (2 cores).\n")
    return "\n".join(lines)


def series(out: dict) -> dict:
    """{name: (N, errors)} for ``plot``."""
    return {k: ([r.n for r in v], [r.error for r in v]) for k, v in out.items()}
