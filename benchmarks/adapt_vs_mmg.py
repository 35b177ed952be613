"""odtmesh adapt against MMG (through mmgpy), side by side in one invocation.

    pip install -e ".[bench]"
    python benchmarks/adapt_vs_mmg.py                  # all cases, rewrites the README block
    python benchmarks/adapt_vs_mmg.py --cases iso --no-write
    python benchmarks/adapt_vs_mmg.py --speed 1000000 [--cases iso]  # times, memory

Cases (from sample_meshes/square.vtu unless said otherwise):

- ``layer4000``, ``layer16000``: the paper's third example, f = exp(-((r - 0.5)/eps)^2)
  + 0.5 r^2, r the distance to (-0.1, -0.1), eps = 1e-3, p = 1;
- ``iso``: f = |x|^2, 10000 vertices; MMG2D also as users ask it for a uniform mesh
  (``-hsiz``, its defaults otherwise);
- ``sphere``: the unit cube (8^3 boxes of six tetrahedra, interior jittered), f a spherical layer
  exp(-((r - 0.5)/0.02)^2) + 0.5 r^2 around the cube's centre, 20000 vertices
  (``sphere5000``: 5000; ``sphere-odt2``: 20000, smoothed by odt2).

Progress goes to stderr, one line per odtmesh cycle.

MMG gets the same target as odtmesh: the L^p-optimal metric of f (eq. (3):
det(|H|)^(-1/(2p+n)) |H| with the Hessian floor 1e-3), from the exact Hessian at its
vertices, times a constant. Since MMG sees the metric only at the vertices of the mesh
it is given, it runs the usual loop: remesh, evaluate the metric at the new vertices,
remesh again (``MMG_ROUNDS`` times, more until the count is within 2% of odtmesh's,
at most three times as many), the constant rescaled each round by the vertex count's
ratio. "seconds" is MMG's remeshing time summed over its rounds.

Shapes: "min mean ratio" is the worst cell's mean ratio in the (unscaled) target metric,
each cell in the mean of its vertices' tensors (1 regular, 0 flat), "below 0.3" the
fraction of cells below 0.3.

Errors: ||f - f_I||_L1 and _L2 by a composite rule (Dunavant's 6-point rule on 4^L
subtriangles of each cell, tetrahedra: the 4-point rule on 8^L subtetrahedra), at two
levels; the higher level is reported, the relative change to the lower one shows it
resolves the layer.
"""

from __future__ import annotations

import argparse
import math
import platform
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import odtmesh  # noqa: E402
from odtmesh.adaptation.cycles import KAPPA, adapt  # noqa: E402
from odtmesh.adaptation.passes import Target, unit_count  # noqa: E402
from odtmesh.kernels.geometry import angle_stats, reoriented  # noqa: E402
from odtmesh.kernels.interpolation import (  # noqa: E402
    interpolation_errors,
    lower_bound_iso,
    quadratic_cell_errors,
)
from odtmesh.kernels.shape import mean_ratios  # noqa: E402
from odtmesh.kernels.simplex import signed_volumes  # noqa: E402
from odtmesh.metrics.expr import Function  # noqa: E402
from odtmesh.metrics.tensors import HESSIAN_FLOOR, parse_metric  # noqa: E402

LAYER = "exp(-((sqrt((x+0.1)**2+(y+0.1)**2)-0.5)/0.001)**2)+0.5*((x+0.1)**2+(y+0.1)**2)"
SPHERE = ("exp(-((sqrt((x-0.5)**2+(y-0.5)**2+(z-0.5)**2)-0.5)/0.02)**2)"
          "+0.5*((x-0.5)**2+(y-0.5)**2+(z-0.5)**2)")  # fmt: skip
#: name: (dimension, metric, vertices, odtmesh's smoother: the paper's odt2 for its example)
CASES = {
    "layer4000": (2, "expr:" + LAYER, 4000, "odt2"),
    "layer16000": (2, "expr:" + LAYER, 16000, "odt2"),
    "iso": (2, "iso", 10000, "odt1"),
    "sphere": (3, "expr:" + SPHERE, 20000, "odt1"),
    "sphere5000": (3, "expr:" + SPHERE, 5000, "odt1"),
    "sphere-odt2": (3, "expr:" + SPHERE, 20000, "odt2"),
}
MMG_ROUNDS = 6
#: quadrature levels of the error (2D, 3D)
LEVELS = {2: (4, 5), 3: (1, 2)}


def cube_mesh(k: int = 8) -> odtmesh.Mesh:
    """The unit cube: k^3 boxes, six Kuhn tetrahedra each, interior vertices jittered."""
    import itertools

    rng = np.random.default_rng(3)
    g = np.linspace(0, 1, k + 1)
    pts = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    inner = ((pts > 0) & (pts < 1)).all(axis=1)
    pts[inner] += rng.uniform(-0.15, 0.15, (int(inner.sum()), 3)) / k
    idx = np.arange((k + 1) ** 3).reshape(k + 1, k + 1, k + 1)
    cells = []
    for path in itertools.permutations(range(3)):
        corner = np.zeros(3, dtype=int)
        verts = [corner.copy()]
        for axis in path:
            corner[axis] = 1
            verts.append(corner.copy())
        cells.append(np.stack([idx[tuple(slice(c, k + c) for c in v)].ravel() for v in verts],
                              axis=1))  # fmt: skip
    return odtmesh.Mesh(pts, np.vstack(cells))


def target(spec: str, pts: np.ndarray) -> np.ndarray:
    """The adapter's own unscaled target H_p (p = 1) at the points, for MMG too."""
    d = pts.shape[1]
    return Target(parse_metric(spec, d, None, HESSIAN_FLOOR, 1.0), HESSIAN_FLOOR, 1.0).tensors(pts)


def mmg(mesh: odtmesh.Mesh, spec: str, count: int) -> tuple[np.ndarray, np.ndarray, float]:
    import mmgpy

    # MMG reads C-ordered arrays only (a transposed view gives it other coordinates)
    pts = np.ascontiguousarray(mesh.points, dtype=np.float64)
    cells = np.ascontiguousarray(mesh.cells)
    d = pts.shape[1]
    scale = (count / (KAPPA[d] * unit_count(pts, cells, target(spec, pts)))) ** (2 / d)
    order = [(0, 0), (0, 1), (1, 1)] if d == 2 else [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    seconds = 0.0
    for k in range(3 * MMG_ROUNDS):
        if k >= MMG_ROUNDS and abs(len(pts) - count) <= 0.02 * count:
            break
        m = mmgpy.MmgMesh2D(pts, cells.astype(np.int32)) if d == 2 else mmgpy.MmgMesh3D(
            pts, cells.astype(np.int32))  # fmt: skip
        h = scale * target(spec, pts)
        m.set_field("tensor", np.stack([h[:, i, j] for i, j in order], axis=1))
        t0 = time.perf_counter()
        m.remesh(hgrad=-1, verbose=-1)
        seconds += time.perf_counter() - t0
        pts = np.asarray(m.get_vertices(), dtype=float)
        cells = np.asarray(m.get_triangles() if d == 2 else m.get_tetrahedra(), dtype=np.int64)
        scale *= (count / len(pts)) ** (2 / d)
    return pts, reoriented(cells, signed_volumes(pts, cells)), seconds


def mmg_uniform(mesh: odtmesh.Mesh, count: int) -> tuple[np.ndarray, np.ndarray, float]:
    """MMG2D's uniform adaptation, as a user asks for it (``mmg2d -hsiz h``, MMG's own
    defaults otherwise), h rescaled until the count is within 2% of ``count``."""
    import mmgpy

    pts0 = np.ascontiguousarray(mesh.points, dtype=np.float64)
    cells0 = np.ascontiguousarray(mesh.cells).astype(np.int32)
    area = float(np.abs(signed_volumes(pts0, cells0)).sum())
    h = math.sqrt(2.0 * area / (math.sqrt(3.0) * count))  # two equilateral cells a vertex
    seconds = 0.0
    for _ in range(3 * MMG_ROUNDS):
        m = mmgpy.MmgMesh2D(pts0, cells0)
        t0 = time.perf_counter()
        m.remesh(hsiz=h, verbose=-1)
        seconds += time.perf_counter() - t0
        pts = np.asarray(m.get_vertices(), dtype=float)
        cells = np.asarray(m.get_triangles(), dtype=np.int64)
        if abs(len(pts) - count) <= 0.02 * count:
            break
        h *= math.sqrt(len(pts) / count)
    return pts, reoriented(cells, signed_volumes(pts, cells)), seconds


def errors(spec: str, pts: np.ndarray, cells: np.ndarray) -> dict[str, float]:
    d = pts.shape[1]
    fn = (lambda x: (x * x).sum(axis=1)) if spec == "iso" else Function(spec[5:], d).values
    out = {}
    for lev in LEVELS[d]:
        e1, e2 = interpolation_errors(pts, cells, fn, (1.0, 2.0), level=lev).sum(axis=1)
        out[lev] = (e1, math.sqrt(e2))
    lo, hi = LEVELS[d]
    return {"L1": out[hi][0], "L2": out[hi][1],
            "L1 change": abs(out[hi][0] / out[lo][0] - 1)}  # fmt: skip


def describe(name, spec, pts, cells, seconds) -> dict:
    e = errors(spec, pts, cells)
    lo, hi, _ = angle_stats(pts, cells)
    # each cell's mean ratio in the target metric (the mean of its vertices' tensors)
    q = mean_ratios(pts, np.ascontiguousarray(target(spec, pts)), np.ascontiguousarray(cells))
    row = {"tool": name, "vertices": len(pts), "cells": len(cells), **e,
           "min angle": lo, "min mean ratio": float(q.min()),
           "below 0.3": float(np.mean(q < 0.3)),
           "inverted": int((signed_volumes(pts, cells) <= 0).sum()),
           "seconds": seconds}  # fmt: skip
    if spec == "iso":
        q = float(quadratic_cell_errors(pts, cells, 2.0 * np.eye(pts.shape[1])[None]).sum())
        row["Q/bound"] = q / lower_bound_iso(np.abs(signed_volumes(pts, cells)), pts.shape[1])
    return row


def run_case(name: str) -> list[dict]:
    d, spec, count, smoother = CASES[name]
    mesh = cube_mesh() if d == 3 else odtmesh.read(ROOT / "sample_meshes/square.vtu")
    t0 = time.perf_counter()
    res = adapt(mesh, spec, vertices=count, smoother=smoother, callback=lambda r: print(
        f"{name}: cycle {r.cycle} {r.stage} {r.vertices} vertices {r.seconds:.1f} s",
        file=sys.stderr, flush=True))  # fmt: skip
    t_odt = time.perf_counter() - t0
    pts, cells = np.asarray(res.mesh.points), np.asarray(res.mesh.cells)
    rows = [describe(f"odtmesh adapt -s {smoother}", spec, pts, cells, t_odt)]
    mp, mc, t_mmg = mmg(mesh, spec, len(pts))
    rows.append(describe("MMG" + ("2D" if d == 2 else "3D"), spec, mp, mc, t_mmg))
    if spec == "iso":
        up, uc, t_uni = mmg_uniform(mesh, len(pts))
        rows.append(describe("MMG2D -hsiz", spec, up, uc, t_uni))
    for r in rows:
        r["case"] = name
    return rows


def table(rows: list[dict]) -> str:
    cols = ["case", "tool", "vertices", "L1", "L2", "L1 change", "min angle",
            "min mean ratio", "below 0.3", "inverted", "Q/bound", "seconds"]  # fmt: skip
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        vals = []
        for c in cols:
            v = r.get(c, "")
            if isinstance(v, float):
                v = f"{v:.2f}" if c in ("min angle", "seconds") else f"{v:.4g}"
            vals.append(str(v))
        out.append("| " + " | ".join(vals) + " |")
    return "\n".join(out)


def speed(count: int, names: list[str]) -> str:
    """The sample adapted to ``count`` vertices, iso and the layer, by the command as users
    run it (``odtmesh adapt``, its defaults: odt1) under benchmarks/_peak.py, against MMG2D
    given the same target (iso: ``-hsiz``; the layer: the metric tensor, rounds as above).
    Times only, no errors (the quadrature would take longer than the adaptations)."""
    import csv
    import subprocess
    import tempfile

    sample = ROOT / "sample_meshes/square.vtu"
    mesh = odtmesh.read(sample)
    rows = ["| case | tool | vertices | seconds (adaptation) | seconds (command) "
            "| peak (kB per vertex) |", "|---|---|---|---|---|---|"]  # fmt: skip
    specs = {"iso": "iso", "layer": "expr:" + LAYER}
    for name, spec in ((k, specs[k]) for k in names):
        with tempfile.TemporaryDirectory() as tmp:
            out, log = Path(tmp) / "a.vtu", Path(tmp) / "a.csv"
            cmd = [sys.executable, str(ROOT / "benchmarks/_peak.py"), "adapt", str(sample),
                   "--metric", spec, "--vertices", str(count), "-o", str(out), "-q",
                   "--log", str(log)]  # fmt: skip
            t0 = time.perf_counter()
            done = subprocess.run(cmd, capture_output=True, text=True, check=True)
            wall = time.perf_counter() - t0
            peak = int(re.findall(r"PEAK_KB (\d+)", done.stderr)[-1])
            with open(log) as fh:
                recs = list(csv.DictReader(fh))
            n = int(recs[-1]["vertices"])
            adapt_s = sum(float(r["seconds"]) for r in recs)
        rows.append(f"| {name} | odtmesh adapt | {n} | {adapt_s:.1f} | {wall:.1f} | "
                    f"{peak / n:.2f} |")  # fmt: skip
        print(rows[-1], file=sys.stderr, flush=True)
        if spec == "iso":
            mp, _, t_mmg = mmg_uniform(mesh, n)
            tool = "MMG2D -hsiz"
        else:
            mp, _, t_mmg = mmg(mesh, spec, n)
            tool = "MMG2D"
        rows.append(f"| {name} | {tool} | {len(mp)} | {t_mmg:.1f} | | |")
        print(rows[-1], file=sys.stderr, flush=True)
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", help=f"comma-separated, of: {', '.join(CASES)} [default: all]")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument(
        "--speed",
        type=int,
        metavar="N",
        help="instead: the times of adapting the sample to N vertices (iso, layer)",
    )
    args = ap.parse_args()
    if args.speed:
        names = [c for c in (args.cases or "").split(",") if c in ("iso", "layer")]
        print(speed(args.speed, names or ["iso", "layer"]))
        return
    args.cases = args.cases or ",".join(CASES)
    rows = []
    for name in args.cases.split(","):
        rows += run_case(name)
        print(table(rows), flush=True)
    text = table(rows)
    machine = f"{platform.processor() or platform.machine()}, {platform.python_version()}"
    block = (f"<!-- adapt:begin -->\n{time.strftime('%Y-%m-%d')}, {machine}, "
             f"`python benchmarks/adapt_vs_mmg.py --cases {args.cases}`:\n\n{text}\n"
             "<!-- adapt:end -->")  # fmt: skip
    if not args.no_write:
        readme = ROOT / "benchmarks" / "README.md"
        old = readme.read_text()
        pat = re.compile(r"<!-- adapt:begin -->.*<!-- adapt:end -->", re.S)
        new = pat.sub(block, old) if pat.search(old) else old.rstrip() + "\n\n" + block + "\n"
        readme.write_text(new)


if __name__ == "__main__":
    main()
