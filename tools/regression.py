"""Same outputs before and after a change: run a fixed matrix of ``odtmesh smooth`` cases
on two versions of the code and compare the output meshes and logs.

    python tools/regression.py OLD [NEW]

OLD and NEW are commits (anything ``git rev-parse`` takes); NEW defaults to the working
tree this script lives in, uncommitted edits included. Each commit is checked out once
into a worktree under ``$TMPDIR/odtmesh-worktrees`` and kept there, so numba compiles it
only on the first run; inputs and outputs go under ``--work`` (default:
``$TMPDIR/odtmesh-regression``). Each version runs the same inputs,
made here from fixed seeds with numpy and meshio alone (so both see the same bytes).

An output is ``same`` when its bytes are identical, ``1e-12`` when only the point
coordinates differ, by at most 1e-12 relative to the mesh's extent (a formula computed
in a different order; say why in the CHANGELOG), else ``DIFFERENT``. The exit status is 1
if any case is DIFFERENT or failed on one side only.

The matrix: every smoother; every metric kind (iso, quad:, expr:, field: sampled f,
field: Hessian, field:FILE.sol, with --lp); cvt2 with a density; odt2 with the line
search; swaps on and off; the angle guard on and off; the free boundary with and without
transitions; tetrahedra with flips and the sliver stage, without swaps, with a free
boundary; the gmsh two-material sample, fixed and free.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import meshio
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
#: relative tolerance of the "1e-12" verdict, in units of the mesh's extent
TOLERANCE = 1e-12

EXPR = "expr:exp(-((sqrt((x-0.5)**2+(y-0.5)**2)-0.3)/0.1)**2)"
CASES: list[tuple[str, str, list[str]]] = [
    # (name, input, arguments after the input)
    ("laplace", "square.vtu", ["-s", "laplace"]),
    ("cvt1", "square.vtu", ["-s", "cvt1"]),
    ("cvt2", "square.vtu", ["-s", "cvt2"]),
    ("cvt2-density", "square.vtu", ["-s", "cvt2", "--density", "expr:1+4*x"]),
    ("odt1", "square.vtu", ["-s", "odt1"]),
    ("odt2", "square.vtu", ["-s", "odt2"]),
    ("odt1-noswap", "square.vtu", ["--no-swap"]),
    ("odt1-noguard", "square.vtu", ["--no-guard"]),
    ("quad", "square.vtu", ["--metric", "quad:20,0,2"]),
    ("expr", "square.vtu", ["--metric", EXPR]),
    ("expr-lp2", "square.vtu", ["--metric", EXPR, "--lp", "2"]),
    ("odt2-expr", "square.vtu", ["-s", "odt2", "--metric", EXPR]),
    ("odt2-line-search", "square.vtu", ["-s", "odt2", "--metric", EXPR, "--line-search"]),
    ("field-f", "fields.vtu", ["--metric", "field:f"]),
    ("field-hessian", "fields.vtu", ["-s", "odt2", "--metric", "field:hessian"]),
    ("field-sol", "square.vtu", ["--metric", "field:{dir}/square.sol"]),
    ("free", "square.vtu", ["--free-boundary"]),
    ("free-notransitions", "square.vtu", ["--free-boundary", "--no-transitions"]),
    ("free-expr", "square.vtu", ["--free-boundary", "--metric", EXPR]),
    ("materials", "two_materials.msh", []),
    ("materials-free", "two_materials.msh", ["--free-boundary", "-s", "cvt1"]),
    ("tet-odt1", "cube.vtu", []),
    ("tet-noswap", "cube.vtu", ["--no-swap"]),
    ("tet-slivers-only", "cube.vtu", ["--no-swap", "--slivers"]),
    ("tet-laplace", "cube.vtu", ["-s", "laplace", "--no-slivers"]),
    ("tet-cvt2", "cube.vtu", ["-s", "cvt2"]),
    ("tet-quad", "cube.vtu", ["--metric", "quad:4,0,1,0,0,1"]),
    ("tet-free", "cube.vtu", ["--free-boundary"]),
]

#: cases whose meaning changed on purpose: compared with another case of the old commit
#: (its name, and why; the CHANGELOG says so too)
CHANGED = {
    "odt2-expr": ("odt2-line-search", "odt2 with expr: minimises the known f (eq. 19), as "
                  "--line-search did"),
}  # fmt: skip


def make_inputs(where: Path) -> None:
    """The inputs of the matrix, from fixed seeds (numpy, scipy and meshio only)."""
    where.mkdir(parents=True, exist_ok=True)
    sq = meshio.read(ROOT / "sample_meshes" / "square.vtu")
    meshio.write(where / "square.vtu", sq)
    (where / "two_materials.msh").write_bytes(
        (ROOT / "sample_meshes" / "two_materials.msh").read_bytes()
    )
    x, y = sq.points[:, 0], sq.points[:, 1]
    r = np.hypot(x - 0.5, y - 0.5)
    f = np.exp(-(((r - 0.3) / 0.1) ** 2))
    hess = np.c_[1 + 30 * x**2, 2 * x * y, 1 + 10 * y**2]
    meshio.write(
        where / "fields.vtu",
        meshio.Mesh(sq.points, sq.cells, point_data={"f": f, "hessian": hess}),
    )
    size = 0.03 + 0.1 * r
    rows = "\n".join(f"{s:.17g}" for s in size)
    (where / "square.sol").write_text(
        f"MeshVersionFormatted 2\n\nDimension 2\n\nSolAtVertices\n{len(size)}\n1 1\n{rows}\n\nEnd\n"
    )
    # the unit cube: 6^3 boxes of six tetrahedra each (Kuhn), interior vertices jittered
    k = 6
    rng = np.random.default_rng(13)
    g = np.linspace(0.0, 1.0, k + 1)
    grid = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    inner = (grid > 0).all(axis=1) & (grid < 1).all(axis=1)
    grid[inner] += rng.uniform(-0.3, 0.3, (int(inner.sum()), 3)) / k
    idx = np.arange((k + 1) ** 3).reshape(k + 1, k + 1, k + 1)
    tets = []
    for path in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        corners = [np.zeros(3, dtype=int)]
        for axis in path:
            step = corners[-1].copy()
            step[axis] = 1
            corners.append(step)
        tets.append(np.stack([idx[c[0]:k + c[0], c[1]:k + c[1], c[2]:k + c[2]].ravel()
                              for c in corners], axis=1))  # fmt: skip
    tets = np.vstack(tets)
    meshio.write(where / "cube.vtu", meshio.Mesh(grid, [("tetra", tets)]))


def checkout(rev: str) -> tuple[Path, str]:
    """A worktree of ``rev`` (made once, shared with benchmarks/run.py), and its full
    commit id."""
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    tree = Path(tempfile.gettempdir()) / "odtmesh-worktrees" / sha[:12]
    if not (tree / "odtmesh").is_dir():
        tree.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), sha],
            check=True, capture_output=True,
        )  # fmt: skip
    return tree, sha


def run_all(code: Path, inputs: Path, out: Path) -> dict[str, str]:
    """Run every case with the package at ``code``; the error text of each failed case."""
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(code), NUMBA_NUM_THREADS="1")
    failed = {}
    for name, src, args in CASES:
        suffix = Path(src).suffix
        argv = [a.format(dir=inputs) for a in args]
        # relative output names: the log holds the command line
        cmd = [sys.executable, "-m", "odtmesh", "smooth", str(inputs / src), "-n", "5", "-q",
               "-o", f"{name}{suffix}", "--log", f"{name}.csv", "--no-timings", *argv]  # fmt: skip
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=out)
        if p.returncode != 0:
            failed[name] = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else "failed"
    return failed


def compare(a: Path, b: Path) -> str:
    """'same', '1e-12' or 'DIFFERENT' for one output pair (see the module docstring)."""
    if a.read_bytes() == b.read_bytes():
        return "same"
    if a.suffix == ".csv":
        return _compare_logs(a.read_text().splitlines(), b.read_text().splitlines())
    ma, mb = meshio.read(a), meshio.read(b)
    if ma.points.shape != mb.points.shape or len(ma.cells) != len(mb.cells):
        return "DIFFERENT"
    for ca, cb in zip(ma.cells, mb.cells):
        if ca.type != cb.type or not np.array_equal(ca.data, cb.data):
            return "DIFFERENT"
    extent = float(np.ptp(ma.points, axis=0).max())
    if np.abs(ma.points - mb.points).max() <= TOLERANCE * extent:
        return "1e-12"
    return "DIFFERENT"


def _compare_logs(la: list[str], lb: list[str]) -> str:
    """Logs: the same rows, numbers equal to TOLERANCE relative (the command line that
    the first row records is not compared: a CHANGED case has another one)."""
    if len(la) != len(lb):
        return "DIFFERENT"
    for ra, rb in zip(la, lb):
        for x, y in zip(ra.split(","), rb.split(",")):
            if x == y or (x.startswith("odtmesh smooth ") and y.startswith("odtmesh smooth ")):
                continue
            try:
                if not math.isclose(float(x), float(y), rel_tol=TOLERANCE, abs_tol=1e-300):
                    return "DIFFERENT"
            except ValueError:
                return "DIFFERENT"
    return "1e-12"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old", help="the commit before the change")
    ap.add_argument("new", nargs="?", help="the commit after it [default: this working tree]")
    ap.add_argument("--work", type=Path,
                    default=Path(tempfile.gettempdir()) / "odtmesh-regression")  # fmt: skip
    ap.add_argument("--only", nargs="+", metavar="CASE", help="run these cases only")
    a = ap.parse_args()
    if a.only:
        unknown = set(a.only) - {c[0] for c in CASES}
        if unknown:
            ap.error(f"unknown case(s): {', '.join(sorted(unknown))}")
        CASES[:] = [c for c in CASES if c[0] in a.only]
    a.work.mkdir(parents=True, exist_ok=True)
    inputs = a.work / "inputs"
    make_inputs(inputs)
    old, old_sha = checkout(a.old)
    if a.new is None:
        new, new_name = ROOT, "working tree"
    else:
        new, sha = checkout(a.new)
        new_name = sha[:12]
    print(f"old: {old_sha[:12]}   new: {new_name}   ({len(CASES)} cases, 5 sweeps each)")
    fail_old = run_all(old, inputs, a.work / "out-old")
    fail_new = run_all(new, inputs, a.work / "out-new")
    bad = 0
    for name, src, _ in CASES:
        if name in fail_old or name in fail_new:
            same = name in fail_old and name in fail_new
            verdict = "both failed" if same else "FAILED " + ("old" if name in fail_old else "new")
            bad += not same
            print(f"{name:20s} {verdict}: {fail_old.get(name) or fail_new.get(name)}")
            continue
        old_name, why = CHANGED.get(name, (name, ""))
        suffix = Path(src).suffix
        verdicts = [
            compare(
                a.work / "out-old" / f"{old_name}{suffix}", a.work / "out-new" / f"{name}{suffix}"
            ),
            compare(a.work / "out-old" / f"{old_name}.csv", a.work / "out-new" / f"{name}.csv"),
        ]
        worst = max(verdicts, key=("same", "1e-12", "DIFFERENT").index)
        bad += worst == "DIFFERENT"
        note = f"   (against the old {old_name}: {why})" if why else ""
        print(f"{name:20s} mesh {verdicts[0]:9s} log {verdicts[1]}{note}")
    print("all the same" if not bad else f"{bad} case(s) differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
