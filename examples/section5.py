"""Reproduce the paper's Section 5 (Figures 5-9 and Table 1) with odtmesh.

    pip install -e ".[plot]" && python examples/section5.py

Writes docs/figure5.png ... docs/figure9.png and docs/table1.md, and refreshes the
"Section 5 reproduced" block of README.md. Uses the shipped sample_meshes/square.vtu
(the paper's first example: 437 vertices).
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import odtmesh  # noqa: E402
from odtmesh.cli.plots import draw_mesh  # noqa: E402
from odtmesh.kernels.interpolation import interpolation_errors  # noqa: E402
from odtmesh.metrics.expr import Function  # noqa: E402

DOCS = ROOT / "docs"
#: the paper's third example: an interior layer of width 1e-3 around r = 0.5
LAYER = "exp(-((sqrt((x+0.1)**2+(y+0.1)**2)-0.5)/0.001)**2)+0.5*((x+0.1)**2+(y+0.1)**2)"
#: the zoom on the layer (a window around the point of the circle on the diagonal)
ZOOM = (-0.1 + 0.5 / 2**0.5 - 0.02, -0.1 + 0.5 / 2**0.5 + 0.02)


def save(fig, name):
    fig.tight_layout()
    fig.savefig(DOCS / name, dpi=80)
    plt.close(fig)


def main() -> None:
    DOCS.mkdir(exist_ok=True)
    mesh = odtmesh.read(ROOT / "sample_meshes" / "square.vtu")
    pts = np.asarray(mesh.points)
    runs = {s: odtmesh.smooth(mesh, s, sweeps=10) for s in ("laplace", "cvt1", "odt1")}

    fig, axes = plt.subplots(2, 2, figsize=(9, 9))
    draw_mesh(axes[0, 0], pts, mesh.cells, "(a) original mesh")
    for ax, (s, r) in zip(axes.ravel()[1:], runs.items()):
        draw_mesh(ax, np.asarray(r.mesh.points), r.mesh.cells, f"{s}, 10 sweeps with swaps")
    save(fig, "figure5.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    for s, r in runs.items():
        ax.plot([x.sweep + 1 for x in r.records], [x.error for x in r.records], "o-", label=s)
    ax.set_xlabel("step (1 = input)")
    ax.set_ylabel("Q(T, |x|^2, 1)")
    ax.legend()
    ax.grid(alpha=0.3)
    save(fig, "figure6.png")

    # Table 1: seconds per sweep of the moves alone (the paper leaves out the swaps)
    rows = []
    times = {}
    for s in runs:
        rep = [odtmesh.smooth(mesh, s, sweeps=10, swap=False).records[1:] for _ in range(5)]
        times[s] = [statistics.median(r[k].seconds for r in rep) * 1e3 for k in range(10)]
    for k in range(10):
        rows.append(f"| {k + 1} | " + " | ".join(f"{times[s][k]:.3f}" for s in runs) + " |")
    table = "| step | laplace (ms) | cvt1 (ms) | odt1 (ms) |\n|---|---|---|---|\n" + "\n".join(rows)
    (DOCS / "table1.md").write_text(table + "\n")

    aniso = {
        n: odtmesh.smooth(mesh, "odt1", "quad:20,0,2", sweeps=n, free_boundary=True)
        for n in (1, 5, 20)
    }
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.5))
    for ax, (n, r) in zip(axes, aniso.items()):
        draw_mesh(
            ax,
            np.asarray(r.mesh.points),
            r.mesh.cells,
            f"f = 10x^2 + y^2, free boundary, {n} sweeps",
        )
    save(fig, "figure7.png")

    def sides(r):
        m = odtmesh.Mesh(r.mesh.points, r.mesh.cells)
        c, nb = np.asarray(m.cells), np.asarray(m.neighbours)
        t, k = np.nonzero(nb < 0)
        b = np.unique(np.r_[c[t, (k + 1) % 3], c[t, (k + 2) % 3]])
        p = np.asarray(m.points)[b]
        return [int(np.sum(p[:, 0] == v)) for v in (0, 1)], [
            int(np.sum(p[:, 1] == v)) for v in (0, 1)
        ]

    vert0, horiz0 = sides(odtmesh.smooth(mesh, "odt1", sweeps=0))
    vert, horiz = sides(aniso[20])
    fixed20 = odtmesh.smooth(mesh, "odt1", "quad:20,0,2", sweeps=20).records[-1].error
    moves = (
        sum(x.left_boundary for x in aniso[20].records),
        sum(x.joined_boundary for x in aniso[20].records),
    )
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([x.sweep for x in aniso[20].records], [x.error for x in aniso[20].records], "o-")
    ax.set_xlabel("sweep")
    ax.set_ylabel("Q(T, f, 1), f = 10x^2 + y^2")
    ax.grid(alpha=0.3)
    save(fig, "figure8.png")

    f = Function(LAYER, 2)
    lay = odtmesh.adapt(mesh, "expr:" + LAYER, vertices=4000, smoother="odt2")
    lp, lc = np.asarray(lay.mesh.points), np.asarray(lay.mesh.cells)
    e_l = interpolation_errors(lp, lc, f.values, level=5).sum()
    e_in = interpolation_errors(np.asarray(mesh.points), mesh.cells, f.values, level=5).sum()
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    draw_mesh(axes[0], lp, lc, f"odtmesh adapt, {len(lp)} vertices: L1 error {e_l:.2e}",
              colour=False)  # fmt: skip
    draw_mesh(axes[1], lp, lc, "zoom on the layer", colour=False)
    for ax in axes[1:]:
        ax.set_xlim(*ZOOM)
        ax.set_ylim(*ZOOM)
    axes[0].add_patch(plt.Rectangle((ZOOM[0], ZOOM[0]), ZOOM[1] - ZOOM[0], ZOOM[1] - ZOOM[0],
                                    fill=False, color="r", linewidth=1))  # fmt: skip
    save(fig, "figure9.png")

    block = f"""<!-- section5 -->
Made by `python examples/section5.py` (437-vertex sample mesh; boundary fixed except in
Figures 7 and 8).

![Figure 5](docs/figure5.png)

Figure 5: the input and the meshes after 10 sweeps of laplace, cvt1 and odt1, cells
coloured by radius ratio. Final errors: laplace {runs["laplace"].records[-1].error:.3e},
cvt1 {runs["cvt1"].records[-1].error:.3e}, odt1 {runs["odt1"].records[-1].error:.3e}.

![Figure 6](docs/figure6.png)

Table 1: milliseconds per sweep of the moves alone (no swaps), median of 5 runs, on the
machine of benchmarks/README.md:

{table}

![Figure 7](docs/figure7.png)
![Figure 8](docs/figure8.png)

Figures 7 and 8: f = 10x^2 + y^2 after 1, 5 and 20 sweeps with `--free-boundary`
(corners fixed), and its error per sweep. Boundary vertices slide along the sides, and
{moves[0]} leave the boundary into the domain while {moves[1]} join it (the transitions of
the paper's Figure 4): the vertical sides go from {vert0[0]} and {vert0[1]} vertices to
{vert[0]} and {vert[1]}, the horizontal ones from {horiz0[0]} and {horiz0[1]} to {horiz[0]}
and {horiz[1]}. Error after 20 sweeps {aniso[20].records[-1].error:.4e}, against
{fixed20:.4e} with the boundary fixed.

![Figure 9](docs/figure9.png)

Figure 9 (the paper's third example): the layer of width 1e-3, adapted from the sample
mesh by `odtmesh adapt --vertices 4000 -s odt2` (refinement, coarsening, edge swaps and odt2;
{len(lp)} vertices, {lay.records[-1].cycle} cycles, stopped: {lay.stop_reason}); right, a
zoom on the layer (the red square). L1 error {e_l:.2e} (Dunavant's rule on 4^5
subtriangles of each cell), from {e_in:.2e} on the input.
<!-- /section5 -->"""
    readme = ROOT / "README.md"
    text = readme.read_text()
    a, b = "<!-- section5 -->", "<!-- /section5 -->"
    if a in text:
        text = text[: text.index(a)] + block + text[text.index(b) + len(b) :]
    else:
        text = text.replace(
            "## Python API", "## Section 5 reproduced\n\n" + block + "\n\n## Python API"
        )
    readme.write_text(text)


if __name__ == "__main__":
    main()
