"""odtmesh benchmarks: run by hand, never part of the test suite.

    python benchmarks/run.py                    # all sizes, writes benchmarks/README.md
    python benchmarks/run.py --sizes 1e3,1e4 --no-write
    python benchmarks/run.py --against REV      # REV and this tree side by side

``--against REV`` runs the same measurements on commit REV (checked out once into a
worktree under $TMPDIR/odtmesh-worktrees, shared with tools/regression.py) and on this
working tree, one size after the other, alternating the two at each size so that the
machine's drift affects both alike, and prints each figure of both with the ratio
new / old.

For random Delaunay meshes of the unit square (equally spaced boundary nodes, uniformly
random interior nodes) at each size it measures, as medians over repeats:

- the floor: one plain numpy Jacobi Laplacian sweep on the same mesh (no checks), and
  for reference the same sweep as one scipy sparse matrix product;
- seconds per sweep of each smoother with swaps (the library, sweeps 2..6), and the
  ratio to the floor;
- the swap pass alone (Lawson flips after one odt1 sweep without swaps);
- read and write times (.vtu);
- the whole CLI: (time for 6 sweeps - time for 1) / 5, and its peak memory (VmHWM of
  the process) per vertex;
- where the gmsh module is installed, gmsh's optimize("Laplace2D") for one iteration;
- the paper's 437-vertex mesh, 10 sweeps through the CLI, start-up included;
- a tetrahedral mesh of the unit cube (about 10^5 vertices by default, ``--tetra``):
  seconds per odt1 sweep with reconnection (2-3/3-2 flips), the flip pass alone, the
  sliver stage, a numpy Jacobi sweep on its edges, and the cost per vertex against the
  2D odt1 sweep's at the largest 2D size of the same run.
"""

from __future__ import annotations

import argparse
import inspect
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import meshio
import numpy as np
from scipy.spatial import Delaunay

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _code_dir() -> Path:
    """The odtmesh to measure: ``--code DIR`` (a checkout of another commit), else ROOT."""
    if "--code" in sys.argv:
        return Path(sys.argv[sys.argv.index("--code") + 1]).resolve()
    return ROOT


CODE = _code_dir()
sys.path.insert(0, str(CODE))

import odtmesh  # noqa: E402
from odtmesh.kernels.geometry import spatial_order  # noqa: E402
from odtmesh.remesh import flips  # noqa: E402

try:
    from odtmesh.kernels.feasibility import cells_max_cos  # noqa: E402
except ImportError:  # commits before the kernels were grouped by family
    from odtmesh.kernels import cells_max_cos  # noqa: E402

SMOOTHERS = ["laplace", "cvt1", "cvt2", "odt1"]


def lawson(points, cells, nbr, cons, h, fv, convex, gh, floor_cos, max_flips):
    """``flips.lawson`` of the commit measured (its arguments were grouped in tuples)."""
    if "mesh" in inspect.signature(getattr(flips.lawson, "py_func", flips.lawson)).parameters:
        return flips.lawson(points, (cells, nbr, cons), (h, fv, convex), gh, floor_cos,
                            max_flips)  # fmt: skip
    return flips.lawson(points, cells, nbr, cons, h, fv, convex, gh, floor_cos, max_flips)


def flip3d(points, cells, nbr, cons, origin, m, h, fv, convex, crit, floor_cos, budget, start,
           max_flips):  # fmt: skip
    """``flips3d.flip`` of the commit measured (its arguments were grouped in tuples)."""
    from odtmesh.remesh import flips3d

    if "mesh" in inspect.signature(getattr(flips3d.flip, "py_func", flips3d.flip)).parameters:
        return flips3d.flip(points, (cells, nbr, cons, origin), m, (h, fv, convex), crit,
                            floor_cos, budget, start, max_flips)  # fmt: skip
    return flips3d.flip(points, cells, nbr, cons, origin, m, h, fv, convex, crit, floor_cos,
                        budget, start, max_flips)  # fmt: skip


def square_mesh(n: int, seed: int = 0):
    """Random Delaunay mesh of the unit square, numbered along a Morton curve as mesh
    generators number their output (spatially coherent), so that the numpy floor is
    measured on a realistic numbering."""
    k = max(int(np.sqrt(n) / 2), 4)
    s = np.linspace(0.0, 1.0, k)
    b = np.unique(
        np.concatenate(
            [np.c_[s, 0 * s], np.c_[s, 0 * s + 1], np.c_[0 * s, s], np.c_[0 * s + 1, s]]
        ),
        axis=0,
    )
    rng = np.random.default_rng(seed)
    pts = np.vstack([b, rng.uniform(0.0, 1.0, (n - len(b), 2))])
    pts = pts[spatial_order(pts)]
    cells = Delaunay(pts).simplices
    return pts, cells[np.argsort(cells.min(axis=1), kind="stable")]


def jacobi_floor(points, cells, repeats):
    """One vectorised Jacobi Laplacian sweep (edge arrays prepared beforehand)."""
    e = np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]])
    u, v = e[:, 0], e[:, 1]
    n = len(points)
    deg = np.bincount(u, minlength=n) + np.bincount(v, minlength=n)

    def once():
        x = points[:, 0]
        y = points[:, 1]
        sx = np.bincount(u, x[v], n) + np.bincount(v, x[u], n)
        sy = np.bincount(u, y[v], n) + np.bincount(v, y[u], n)
        return np.c_[sx, sy] / deg[:, None]

    return median_time(once, repeats)


def csr_floor(points, cells, repeats):
    """The same Jacobi sweep as one scipy sparse matrix product (compiled, for reference)."""
    import scipy.sparse as sp

    e = np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]])
    n = len(points)
    u, v = np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]]
    a = sp.csr_matrix((np.ones(len(u)), (u, v)), shape=(n, n))
    deg = np.asarray(a.sum(axis=1)).ravel()
    return median_time(lambda: (a @ points) / deg[:, None], repeats)


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def run_cli(args):
    """Wall time and peak resident memory (bytes) of one `odtmesh ...` process."""
    cmd = [sys.executable, str(HERE / "_peak.py"), *args]
    env = dict(os.environ, PYTHONPATH=str(CODE))
    t = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                       env=env)  # fmt: skip
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {p.stderr}")
    peak = int(p.stderr.strip().splitlines()[-1].split()[1]) * 1024
    return wall, peak


def gmsh_laplace(path, repeats):
    try:
        import gmsh
    except ImportError:
        return None
    ts = []
    for _ in range(repeats):
        gmsh.initialize()
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.open(str(path))
            t = time.perf_counter()
            gmsh.model.mesh.optimize("Laplace2D", niter=1)
            ts.append(time.perf_counter() - t)
        finally:
            gmsh.finalize()
    return statistics.median(ts)


def machine():
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        mem = float("nan")
    import numba
    import scipy

    return (
        f"{cpu}, {os.cpu_count()} cores, {mem:.0f} GiB; {platform.system()} {platform.release()}; "
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"numba {numba.__version__}, odtmesh {odtmesh.__version__}"
    )


def bench_size(n, repeats, tmp, log):
    pts, cells = square_mesh(n)
    mesh = odtmesh.Mesh(pts, cells)
    nv = len(pts)
    row = {"vertices": nv, "cells": len(mesh.cells)}
    row["floor"] = jacobi_floor(np.asarray(mesh.points), np.asarray(mesh.cells), max(repeats, 5))
    row["csr"] = csr_floor(np.asarray(mesh.points), np.asarray(mesh.cells), max(repeats, 5))
    log(f"  {nv} vertices: numpy Jacobi sweep {row['floor'] * 1e3:.2f} ms")
    for s in SMOOTHERS:
        res = odtmesh.smooth(mesh, s, sweeps=6)
        row[s] = statistics.median(r.seconds for r in res.records[2:])
        log(f"    {s}: {row[s] * 1e3:.2f} ms/sweep ({row[s] / row['floor']:.1f}x)")
    moved = odtmesh.smooth(mesh, "odt1", sweeps=1, swap=False).mesh
    m2 = odtmesh.Mesh(moved.points, moved.cells)

    h_iso = 2 * np.eye(2)[None]
    floor = float(cells_max_cos(np.array(mesh.points), np.array(mesh.cells), h_iso).max())

    def swaps():
        c = np.array(m2.cells, dtype=np.int64)
        nb = np.array(m2.neighbours, dtype=np.int64)
        cf = np.array(m2.constrained_facets)
        t = time.perf_counter()
        lawson(
            np.array(m2.points),
            c,
            nb,
            cf,
            2 * np.eye(2)[None],
            np.zeros(0),
            np.zeros(0, dtype=bool),
            2 * np.eye(2)[None],
            floor,  # the angle guard, as in a run
            10**9,
        )
        return time.perf_counter() - t

    row["swap"] = statistics.median(swaps() for _ in range(repeats))
    src = tmp / f"sq{nv}.vtu"
    meshio.write(src, meshio.Mesh(np.c_[pts, np.zeros(nv)], [("triangle", cells)]))
    row["read"] = median_time(lambda: odtmesh.read(src), repeats)
    loaded = odtmesh.read(src)
    row["write"] = median_time(lambda: odtmesh.write(loaded, tmp / "w.vtu"), repeats)
    out = tmp / "o.vtu"
    t1 = [run_cli(["smooth", str(src), "-o", str(out), "-n", "1", "-q"]) for _ in range(repeats)]
    t6 = [run_cli(["smooth", str(src), "-o", str(out), "-n", "6", "-q"]) for _ in range(repeats)]
    row["cli_sweep"] = (
        statistics.median(t[0] for t in t6) - statistics.median(t[0] for t in t1)
    ) / 5
    row["cli_1"] = statistics.median(t[0] for t in t1)
    row["rss_per_vertex"] = max(t[1] for t in t6) / nv
    log(
        f"    CLI: {row['cli_sweep'] * 1e3:.1f} ms/sweep, {row['rss_per_vertex']:.0f} B/vertex peak"
    )
    msh = tmp / f"sq{nv}.msh"
    odtmesh.write(loaded, msh)
    row["gmsh"] = gmsh_laplace(msh, 1 if nv > 2e5 else repeats)
    return row


def cube_mesh(n: int, seed: int = 0):
    """Random Delaunay mesh of the unit cube: a jittered grid on the faces (kept in their
    planes) and uniformly random interior points, Morton-numbered; flat cells dropped."""
    rng = np.random.default_rng(seed)
    k = max(int(round(n ** (1 / 3) / 1.5)), 3)
    g = np.linspace(0.0, 1.0, k)
    grid = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    b = grid[(grid == 0).any(axis=1) | (grid == 1).any(axis=1)]
    jitter = rng.uniform(-0.3, 0.3, b.shape) / k
    b = b + np.where((b == 0) | (b == 1), 0.0, jitter)
    pts = np.vstack([b, rng.uniform(0.0, 1.0, (n - len(b), 3))])
    pts = pts[spatial_order(pts)]
    cells = Delaunay(pts).simplices
    x = pts[cells]
    vol = np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])
    cells = cells[np.abs(vol) > 1e-13]
    return pts, cells[np.argsort(cells.min(axis=1), kind="stable")]


def jacobi_floor_3d(points, cells, repeats):
    """One vectorised Jacobi Laplacian sweep over the unique edges of a tetrahedral mesh."""
    e = np.concatenate([cells[:, [i, j]] for i in range(4) for j in range(i + 1, 4)])
    e = np.unique(np.sort(e, axis=1), axis=0)
    u, v = e[:, 0], e[:, 1]
    n = len(points)
    deg = np.bincount(u, minlength=n) + np.bincount(v, minlength=n)

    def once():
        cols = [np.bincount(u, points[v, j], n) + np.bincount(v, points[u, j], n) for j in range(3)]
        return np.stack(cols, axis=1) / deg[:, None]

    return median_time(once, repeats)


def bench_tetra(n, repeats, log):
    from odtmesh.remesh import flips3d

    pts, cells = cube_mesh(n)
    mesh = odtmesh.Mesh(pts, cells)
    nv = len(pts)
    row = {"vertices": nv, "cells": len(mesh.cells)}
    row["floor"] = jacobi_floor_3d(np.asarray(mesh.points), np.asarray(mesh.cells), max(repeats, 5))
    res = odtmesh.smooth(mesh, "odt1", sweeps=6)
    sweeps = [r for r in res.records if r.stage == "sweep"]
    row["odt1"] = statistics.median(r.seconds for r in sweeps[1:])
    row["slivers"] = res.records[-1].seconds
    row["sliver_row"] = res.records[-1]
    row["before"] = res.records[0]
    row["last_sweep"] = sweeps[-1]
    if hasattr(odtmesh, "SmoothOptions"):
        no_slivers = {"options": odtmesh.SmoothOptions(slivers=False)}
    else:  # --against a commit from before the options were grouped
        no_slivers = {"slivers": False}
    moved = odtmesh.smooth(mesh, "odt1", sweeps=1, swap=False, **no_slivers).mesh
    m2 = odtmesh.Mesh(moved.points, moved.cells)

    def flip_pass():
        c = len(m2.cells)
        cap = [np.zeros((c + c // 4, 4), dtype=np.int64) for _ in range(2)]
        cap[0][:c], cap[1][:c] = m2.cells, m2.neighbours
        cons = np.ones((len(cap[0]), 4), dtype=bool)
        cons[:c] = m2.constrained_facets
        t = time.perf_counter()
        flip3d(
            np.array(m2.points),
            cap[0],
            cap[1],
            cons,
            np.arange(len(cap[0]), dtype=np.int64),
            c,
            2 * np.eye(3)[None],
            np.zeros(0),
            np.zeros(0, dtype=bool),
            flips3d.ERROR,
            1.0,
            0.0,
            np.zeros(0, dtype=np.int64),
            10**9,
        )
        return time.perf_counter() - t

    row["swap"] = statistics.median(flip_pass() for _ in range(repeats))
    log(
        f"  tetra {nv} vertices: odt1 {row['odt1'] * 1e3:.0f} ms/sweep, flips "
        f"{row['swap'] * 1e3:.0f} ms, slivers {row['slivers'] * 1e3:.0f} ms, numpy Jacobi "
        f"{row['floor'] * 1e3:.1f} ms"
    )
    return row


def tetra_table(t, rows):
    per_3d = t["odt1"] / t["vertices"]
    big = max(rows, key=lambda r: r["vertices"]) if rows else None
    ratio = f"{per_3d / (big['odt1'] / big['vertices']):.1f}x" if big else "n/a"
    b, s, a = t["before"], t["last_sweep"], t["sliver_row"]
    lines = [
        "| tetra vertices | cells | numpy Jacobi (ms) | odt1 + flips (ms/sweep) | odt1 / Jacobi "
        "| flip pass (ms) | sliver stage (ms) | us/vertex | vs 2D per vertex |",
        "|" + "---|" * 9,
        f"| {t['vertices']:,} | {t['cells']:,} | {fmt_ms(t['floor'])} | {fmt_ms(t['odt1'])} "
        f"| {t['odt1'] / t['floor']:.1f}x | {fmt_ms(t['swap'])} | {fmt_ms(t['slivers'])} "
        f"| {per_3d * 1e6:.2f} | {ratio} |",
        "",
        f"Tetrahedra, 6 sweeps then the sliver stage: error {b.error:.6g} -> {s.error:.6g} "
        f"(sweeps) -> {a.error:.6g} (slivers); min dihedral angle {b.min_angle:.3f} -> "
        f"{s.min_angle:.3f} -> {a.min_angle:.3f} deg; cells with a dihedral angle < 10 deg "
        f"{b.small_angles} -> {s.small_angles} -> {a.small_angles}. The 2D reference for the "
        f"per-vertex ratio is the odt1 sweep at {big['vertices']:,} vertices"
        if big
        else "",
    ]
    return "\n".join(lines)


def fmt_ms(x):
    return "n/a" if x is None else f"{x * 1e3:.2f}"


def table(rows, small):
    head = (
        "| vertices | numpy Jacobi (ms) | scipy CSR Jacobi (ms) | laplace | cvt1 | cvt2 | odt1 "
        "| odt1 / Jacobi "
        "| swap pass (ms) | read (ms) | write (ms) | CLI s/sweep (ms) | CLI 1 sweep (s) "
        "| peak RSS (B/vertex) | gmsh Laplace2D (ms) |"
    )
    lines = [head, "|" + "---|" * 15]
    for r in rows:
        lines.append(
            f"| {r['vertices']:,} | {fmt_ms(r['floor'])} | {fmt_ms(r['csr'])} | "
            + " | ".join(fmt_ms(r[s]) for s in SMOOTHERS)
            + f" | {r['odt1'] / r['floor']:.1f}x | {fmt_ms(r['swap'])} | {fmt_ms(r['read'])} "
            f"| {fmt_ms(r['write'])} | {fmt_ms(r['cli_sweep'])} | {r['cli_1']:.2f} "
            f"| {r['rss_per_vertex']:.0f} | {fmt_ms(r['gmsh'])} |"
        )
    lines.append("")
    lines.append(
        f"The paper's 437-vertex mesh (`sample_meshes/square.vtu`), `odtmesh smooth -n 10` "
        f"through the CLI, start-up included: median {small:.2f} s wall."
    )
    return "\n".join(lines)


#: the figures compared by --against: (row key, label)
COMPARED = [("floor", "numpy Jacobi"), ("csr", "scipy CSR Jacobi"), ("laplace", "laplace"),
            ("cvt1", "cvt1"), ("cvt2", "cvt2"), ("odt1", "odt1"), ("swap", "swap pass"),
            ("read", "read"), ("write", "write"), ("cli_1", "CLI 1 sweep"),
            ("rss_per_vertex", "peak RSS / vertex")]  # fmt: skip
COMPARED_3D = [("floor", "numpy Jacobi"), ("odt1", "odt1 + flips"), ("swap", "flip pass"),
               ("slivers", "sliver stage")]  # fmt: skip


def _worktree(rev: str) -> tuple[Path, str]:
    """A worktree of ``rev`` (made once) and the short commit id."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                         check=True, capture_output=True, text=True).stdout.strip()  # fmt: skip
    tree = Path(tempfile.gettempdir()) / "odtmesh-worktrees" / sha[:12]
    if not (tree / "odtmesh").is_dir():
        tree.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), sha],
                       check=True, capture_output=True)  # fmt: skip
    return tree, sha[:12]


def _child(code: Path, args: list[str], out: Path) -> dict:
    """Run this script on the odtmesh at ``code`` with ``args``; its rows as JSON."""
    import json

    cmd = [sys.executable, str(HERE / "run.py"), "--code", str(code), "--no-write",
           "--json", str(out), *args]  # fmt: skip
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())


def _fastest(runs: list):
    """Per figure, the smallest value over rounds (time noise only ever adds)."""
    first = runs[0]
    if isinstance(first, dict):
        return {k: _fastest([r[k] for r in runs]) for k in first}
    if isinstance(first, list):
        return [_fastest([r[i] for r in runs]) for i in range(len(first))]
    if isinstance(first, (int, float)) and not isinstance(first, bool):
        return min(runs)
    return first


def against(rev: str, sizes: list[int], repeats: int, tetra: int, rounds: int, log) -> str:
    """Both commits side by side (see the module docstring): a markdown table of the
    fastest of ``rounds`` alternating rounds (old first in odd rounds, new first in even
    ones) of each figure."""
    old_code, old_id = _worktree(rev)
    res: dict[str, dict[str, list]] = {"old": {}, "new": {}}
    jobs = [(f"{n}", ["--sizes", str(n), "--tetra", "0", "--repeats", str(repeats)])
            for n in sizes]  # fmt: skip
    if tetra:
        jobs.append(("tetra", ["--sizes", "", "--tetra", str(tetra), "--repeats",
                               str(repeats)]))  # fmt: skip
    with tempfile.TemporaryDirectory() as d:
        for r in range(rounds):
            for key, args in jobs:
                sides = [("old", old_code), ("new", ROOT)]
                for side, code in sides if r % 2 == 0 else sides[::-1]:
                    log(f"  round {r + 1}, {key}: {side}")
                    got = _child(code, args, Path(d) / f"{side}{key}.json")
                    res[side].setdefault(key, []).append(got)
    lines = [f"| figure | old ({old_id}) | new | new / old |", "|---|---|---|---|"]
    worst = 0.0
    for key, _ in jobs:
        o, nw = _fastest(res["old"][key]), _fastest(res["new"][key])
        if key == "tetra":
            pairs = [(f"3D {o['tetra']['vertices']:,}: {label}", o["tetra"][k], nw["tetra"][k])
                     for k, label in COMPARED_3D]  # fmt: skip
        else:
            ro, rn = o["rows"][0], nw["rows"][0]
            pairs = [(f"{ro['vertices']:,}: {label}", ro[k], rn[k]) for k, label in COMPARED]
        if key == jobs[0][0]:
            pairs.append(("437-vertex CLI run (s)", o["small"], nw["small"]))
        for label, a, b in pairs:
            ratio = b / a if a else float("nan")
            worst = max(worst, abs(ratio - 1))
            unit = "" if "RSS" in label or "(s)" in label else " ms"
            scale = 1 if unit == "" else 1e3
            lines.append(f"| {label} | {a * scale:.4g}{unit} | {b * scale:.4g}{unit} | "
                         f"{ratio:.3f} |")  # fmt: skip
    lines.append(f"\nFastest of {rounds} round(s) each. Largest difference: {worst * 100:.1f}%.")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--sizes", default="1e3,1e4,1e5,1e6", help="comma-separated vertex counts")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--tetra", default="1e5", help="vertices of the tetrahedral cube (0: leave it out)"
    )
    ap.add_argument(
        "--no-write", action="store_true", help="print the table, leave README.md alone"
    )
    ap.add_argument("--against", metavar="REV", help="also measure commit REV, side by side")
    ap.add_argument("--rounds", type=int, default=1, help="with --against: alternating rounds")
    ap.add_argument("--code", metavar="DIR", help="measure the odtmesh checked out in DIR")
    ap.add_argument("--json", metavar="FILE", type=Path, help="also write the figures as JSON")
    a = ap.parse_args()
    sizes = [int(float(s)) for s in a.sizes.split(",") if s]
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    log(machine())
    if a.against:
        print(against(a.against, sizes, a.repeats, int(float(a.tetra)), a.rounds, log))
        return
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        out = tmp / "s.vtu"
        run_cli(
            ["smooth", str(ROOT / "sample_meshes" / "square.vtu"), "-o", str(out), "-q"]
        )  # warm cache
        small = statistics.median(
            run_cli(
                [
                    "smooth",
                    str(ROOT / "sample_meshes" / "square.vtu"),
                    "-o",
                    str(out),
                    "-n",
                    "10",
                    "-q",
                ]
            )[0]
            for _ in range(5)
        )
        rows = [bench_size(n, a.repeats, tmp, log) for n in sizes]
    text = table(rows, small) if rows else ""
    tet = bench_tetra(int(float(a.tetra)), a.repeats, log) if int(float(a.tetra)) else None
    if tet is not None and rows:
        text += "\n\n" + tetra_table(tet, rows)
    print(text)
    if a.json:
        import json

        plain = {k: v for k, v in (tet or {}).items() if isinstance(v, (int, float))}
        a.json.write_text(json.dumps({"rows": rows, "small": small, "tetra": plain}))
    if not a.no_write:
        readme = HERE / "README.md"
        body = readme.read_text() if readme.exists() else ""
        start, end = "<!-- results -->", "<!-- /results -->"
        block = (
            f"{start}\nMachine: {machine()}.\n\nCommand: `python benchmarks/run.py "
            f"--sizes {a.sizes} --repeats {a.repeats} --tetra {a.tetra}` "
            f"({time.strftime('%Y-%m-%d')})."
            f"\n\n{text}\n{end}"
        )
        if start in body and end in body:
            body = body[: body.index(start)] + block + body[body.index(end) + len(end) :]
        else:
            body = body.rstrip() + "\n\n" + block + "\n"
        readme.write_text(body)


if __name__ == "__main__":
    main()
