"""odtmesh adapt on curved 2D domains against MMG2D (through mmgpy), side by side in one
invocation: how far the boundary and interface vertices are from the true curve, and
the area error.

    pip install -e ".[bench]"   # gmsh, mmgpy
    python benchmarks/curved_vs_mmg.py            # prints the table, rewrites the README block
    python benchmarks/curved_vs_mmg.py --no-write

Cases (gmsh OCC, ``Mesh.MeshSizeMax`` as given):

- ``disk``: the unit disk, MeshSizeMax 0.2 (123 vertices), ``--metric iso -N 3000``;
- ``inclusion``: a disk of radius 0.3 (material 2) in the square [-1, 1]^2 (material 1),
  MeshSizeMax 0.1, ``--metric iso -N 3000``: the interface's vertices against the circle,
  each material's area.

MMG2D gets the input with its triangles' references (materials) and the boundary and
interface edges (references 1 and 2), and is asked as users ask for a uniform mesh:
``-hsiz h`` rescaled until its count is within 2% of odtmesh's, with its default
Hausdorff parameter (``-hausd 0.01``) and with ``-hausd`` at odtmesh's deviation (1e-4 of
the bounding box's diagonal). odtmesh's first run compiles its kernels: the timed run is
the second. "off circle" is the largest | |x - c| - r | over the vertices on the circle
(boundary vertices of the disk, the inclusion's interface vertices), "area" the largest
error of a material's area against the exact one.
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
sys.path.insert(0, str(ROOT / "tests"))

import odtmesh  # noqa: E402
from odtmesh.adaptation.cycles import adapt  # noqa: E402
from odtmesh.kernels.geometry import angle_stats, reoriented  # noqa: E402
from odtmesh.kernels.simplex import signed_volumes  # noqa: E402

COUNT = 3000
#: (name, gmsh shape, its MeshSizeMax, radius of the circle, exact area per material)
CASES = {
    "disk": (1.0, {1: math.pi}),
    "inclusion": (0.3, {1: 4 - math.pi * 0.09, 2: math.pi * 0.09}),
}


def shape(name: str) -> dict:
    import gmsh_shapes

    return gmsh_shapes.disk(0.2) if name == "disk" else gmsh_shapes.inclusion(0.1, 0.3)


def measure(name: str, pts: np.ndarray, cells: np.ndarray, labels: np.ndarray) -> dict:
    r, exact = CASES[name]
    area = np.abs(signed_volumes(pts, cells))
    n = len(pts)
    if name == "disk":
        e = np.sort(np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
        u, c = np.unique(e, axis=0, return_counts=True)
        on = np.unique(u[c == 1])
    else:
        inner = np.zeros(n, dtype=bool)
        outer = np.zeros(n, dtype=bool)
        inner[cells[labels == 2].ravel()] = True
        outer[cells[labels != 2].ravel()] = True
        on = np.flatnonzero(inner & outer)
    off = float(np.abs(np.hypot(*pts[on].T) - r).max())
    err = max(abs(area[labels == lab].sum() - a) for lab, a in exact.items())
    lo, _, _ = angle_stats(pts, cells)
    return {"vertices": n, "on circle": len(on), "off circle": off, "area": err, "min angle": lo}


def run_odtmesh(name: str, d: dict) -> tuple[dict, float]:
    mesh = odtmesh.Mesh(d["points"], d["cells"], labels=d["labels"])
    adapt(mesh, "iso", vertices=COUNT)  # compiles
    t0 = time.perf_counter()
    res = adapt(mesh, "iso", vertices=COUNT)
    sec = time.perf_counter() - t0
    m = res.mesh
    out = measure(name, np.asarray(m.points), np.asarray(m.cells), np.asarray(m.labels))
    out["model"] = res.info.boundary_distance
    return out, sec


def _edges(cells: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boundary (ref 1) and interface (ref 2) edges."""
    e = np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]])
    lab = np.tile(labels, 3)
    key = np.sort(e, axis=1)
    u, inv, c = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    lo = np.full(len(u), 10**9)
    hi = np.full(len(u), -1)
    np.minimum.at(lo, inv, lab)
    np.maximum.at(hi, inv, lab)
    bnd = c == 1
    itf = (c == 2) & (lo != hi)
    pick = bnd | itf
    return u[pick], np.where(bnd[pick], 1, 2)


def run_mmg(name: str, d: dict, count: int, hausd: float | None) -> tuple[dict, float]:
    import mmgpy

    pts0 = np.ascontiguousarray(d["points"], dtype=np.float64)
    cells0 = np.ascontiguousarray(d["cells"]).astype(np.int32)
    cells0 = reoriented(cells0.astype(np.int64), signed_volumes(pts0, cells0)).astype(np.int32)
    labels0 = np.asarray(d["labels"], dtype=np.int32)
    edges, refs = _edges(cells0.astype(np.int64), labels0)
    area = float(np.abs(signed_volumes(pts0, cells0)).sum())
    h = math.sqrt(2.0 * area / (math.sqrt(3.0) * count))
    seconds = 0.0
    for _ in range(8):
        m = mmgpy.MmgMesh2D()
        m.set_mesh_size(vertices=len(pts0), triangles=len(cells0), edges=len(edges))
        m.set_vertices(pts0)
        m.set_triangles(cells0, labels0)
        m.set_edges(edges.astype(np.int32), refs.astype(np.int32))
        opts = {"hsiz": h, "verbose": -1}
        if hausd is not None:
            opts["hausd"] = hausd
        t0 = time.perf_counter()
        m.remesh(**opts)
        seconds += time.perf_counter() - t0
        pts = np.asarray(m.get_vertices(), dtype=float)
        tri, tref = m.get_triangles_with_refs()
        cells = np.asarray(tri, dtype=np.int64)
        if abs(len(pts) - count) <= 0.02 * count:
            break
        h *= math.sqrt(len(pts) / count)
    cells = reoriented(cells, signed_volumes(pts, cells))
    out = measure(name, pts, cells, np.asarray(tref, dtype=np.int64))
    out["model"] = None
    return out, seconds


def table(rows: list[tuple[str, str, dict, float]]) -> str:
    head = ("case", "mesher", "vertices", "on circle", "off circle", "area error", "min angle",
            "seconds")  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for case, who, r, sec in rows:
        lines.append(
            f"| {case} | {who} | {r['vertices']} | {r['on circle']} | {r['off circle']:.2g} | "
            f"{r['area']:.2g} | {r['min angle']:.1f} | {sec:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    rows = []
    for name in args.cases:
        d = shape(name)
        inp = measure(name, np.asarray(d["points"]), np.asarray(d["cells"]),
                      np.asarray(d["labels"]))  # fmt: skip
        rows.append((name, "input", inp, 0.0))
        ours, sec = run_odtmesh(name, d)
        rows.append((name, "odtmesh adapt", ours, sec))
        diag = float(np.linalg.norm(np.ptp(d["points"], axis=0)))
        ours_d = 1e-4 * diag
        for hausd, label in ((None, "MMG2D -hsiz"), (ours_d, f"MMG2D -hsiz -hausd {ours_d:.2g}")):
            r, sec = run_mmg(name, d, ours["vertices"], hausd)
            rows.append((name, label, r, sec))
        print(f"{name} done", file=sys.stderr)
    text = table(rows)
    print(text)
    if not args.no_write:
        machine = f"{platform.machine()}, Python {platform.python_version()}"
        block = (f"<!-- curved:begin -->\n{time.strftime('%Y-%m-%d')}, {machine}:\n\n{text}\n"
                 "<!-- curved:end -->")  # fmt: skip
        readme = ROOT / "benchmarks" / "README.md"
        s = readme.read_text()
        pat = re.compile(r"<!-- curved:begin -->.*<!-- curved:end -->", re.S)
        if pat.search(s):
            s = pat.sub(lambda _: block, s)
        else:
            s += "\n## Curved domains (2D): odtmesh adapt against MMG2D\n\n" + block + "\n"
        readme.write_text(s)


if __name__ == "__main__":
    main()
