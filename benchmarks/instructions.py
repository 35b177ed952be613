"""Instructions per sweep, a commit against this tree: the count that valgrind's callgrind
makes of a run, which repeats to within a few thousand instructions in a few billion
whatever else the machine is doing (time on a shared two-core machine drifts by 20-50%
within minutes).

    python benchmarks/instructions.py --against REV [--size 1e4] [--tetra 5e3] [--sweeps 5]

For each case (odt1 and laplace on run.py's random square, odt1 on its tetrahedral cube)
a child process builds the mesh, smooths it once (loading the kernels), then smooths it
again for S sweeps, under callgrind; the same with 0 sweeps (the run's set-up, its input
row and its result alone); the difference over S is the figure: every instruction of a
sweep (moves, swaps or flips, the log row's error and angles, the Python between them;
not the sliver stage that ends a tetrahedral run).
Serial builds only (callgrind runs threads one at a time), the ahead-of-time ones: a
worktree of REV without them gets them built, and a child that imports numba (so would
count compilation) is an error. REV's worktree is shared with run.py and
tools/regression.py. About 5 minutes with the defaults.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: the kernels' serial builds for every mesh here (see odtmesh/compiled.py), and nothing
#: that makes a count depend on timing or chance: OpenBLAS's idle threads spin (tens of
#: millions of instructions a run), Python's string hashes are salted per process
REPEATABLE = {
    "ODTMESH_PARALLEL_FROM": str(10**12),
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "PYTHONHASHSEED": "0",
}


def child(code: str, case: str, n: int, sweeps: int) -> None:
    """One measured run (inside callgrind): the mesh of ``case``, a sweep to load the
    kernels, then ``sweeps`` sweeps."""
    sys.argv[1:] = ["--code", code]  # run.py imports the odtmesh at ``code``
    sys.path.insert(0, str(HERE))
    import run

    from odtmesh.kernels import compiled

    smoother, dim = case.split("-")
    pts, cells = run.square_mesh(n) if dim == "2d" else run.cube_mesh(n)
    mesh = run.odtmesh.Mesh(pts, cells)
    # no sliver stage: after the sweeps it has more or less to do depending on them
    options = {"slivers": False} if dim == "3d" else {}
    run.odtmesh.smooth(mesh, smoother, sweeps=1, **options)
    run.odtmesh.smooth(mesh, smoother, sweeps=sweeps, **options)
    if "numba" in sys.modules:
        sys.exit(f"{code}: numba was imported (ahead-of-time build: {compiled.aot_status()})")


def count(code: Path, case: str, n: int, sweeps: int) -> int:
    """Instructions of one child run under callgrind."""
    me = str(Path(__file__).resolve())
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable,
           me, "--child", str(code), case, str(n), str(sweeps)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, **REPEATABLE))
    found = re.search(r"Collected\s*:\s*(\d+)", done.stderr)
    if done.returncode != 0 or not found:
        sys.exit(f"{case} at {code}: {done.stderr.strip().splitlines()[-1:]}")
    return int(found.group(1))


def per_sweep(code: Path, case: str, n: int, sweeps: int) -> float:
    return (count(code, case, n, sweeps) - count(code, case, n, 0)) / sweeps


def with_kernels(tree: Path) -> None:
    """Build the ahead-of-time modules into a worktree that has none."""
    if not list((tree / "odtmesh").glob("_aot*.so")):
        subprocess.run([sys.executable, "-m", "odtmesh.kernels._aot_build", str(tree / "odtmesh")],
                       cwd=tree, check=True, capture_output=True)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--against", metavar="REV", required=True, help="the commit to compare")
    ap.add_argument("--size", default="1e4", help="vertices of the square (default 1e4)")
    ap.add_argument("--tetra", default="5e3", help="vertices of the cube (0: leave it out)")
    ap.add_argument("--sweeps", type=int, default=5, help="sweeps counted (default 5)")
    a = ap.parse_args()
    if shutil.which("valgrind") is None:
        sys.exit("benchmarks/instructions.py: error: valgrind is not installed")
    sys.path.insert(0, str(HERE))
    from run import _worktree

    old, old_id = _worktree(a.against)
    with_kernels(old)
    n2, n3 = int(float(a.size)), int(float(a.tetra))
    cases = [("odt1-2d", n2), ("laplace-2d", n2)] + ([("odt1-3d", n3)] if n3 else [])
    print(f"| instructions per sweep | old ({old_id}) | new | new / old |")
    print("|---|---|---|---|")
    for case, n in cases:
        o = per_sweep(old, case, n, a.sweeps)
        w = per_sweep(ROOT, case, n, a.sweeps)
        print(f"| {case}, {n:,} vertices | {o / 1e6:.2f} M | {w / 1e6:.2f} M | {w / o:.3f} |",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
    else:
        main()
