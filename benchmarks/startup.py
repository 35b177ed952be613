"""Start-up of the command line: first run (empty numba cache), warm runs, --version, --help.

    python benchmarks/startup.py                 # measures, rewrites its block of README.md
    python benchmarks/startup.py --repeats 1 --no-write
    python benchmarks/startup.py --code DIR --no-write   # the odtmesh of checkout DIR

Every figure is the wall time of a whole `odtmesh` process, the median over repeats:

- cold 2D: `odtmesh smooth sample_meshes/square.vtu -s odt1 -n 10` (the Quick start's
  first command without its pip install; its output to a temporary file) with a new,
  empty numba cache directory (NUMBA_CACHE_DIR), as in a fresh clone, container or CI
  job;
- cold 3D after 2D: then the first tetrahedral run (a 7x7x7-vertex cube cut into 1,296
  tetrahedra, odt1, 10 sweeps with flips) in that same cache, what a user who has run the
  2D command waits for next;
- cold 3D alone: that tetrahedral run with an empty cache;
- warm 2D: the 2D command again with the cache filled;
- `odtmesh --version` and `odtmesh --help`;
- cold 2D, numba only: the cold 2D run with the ahead-of-time module switched off
  (ODTMESH_AOT=0), what an install without a C compiler gets;
- AOT build: what the install spends compiling the kernels ahead of time
  (`python -m odtmesh.kernels._aot_build DIR`, once).

Python writes its bytecode caches as usual (PYTHONDONTWRITEBYTECODE is unset).
The outputs go to a temporary directory; the numba caches are thrown away afterwards.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SAMPLE = ROOT / "sample_meshes" / "square.vtu"
ODTMESH = [sys.executable, "-m", "odtmesh"]


def _run(args: list[str], cache: Path, code: Path | None, **extra: str) -> float:
    """Wall time of ``odtmesh ARGS`` with numba's cache in ``cache``, running the odtmesh
    of checkout ``code`` (None: the installed one), with ``extra`` environment."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), **extra)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if code is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(code), env.get("PYTHONPATH", "")])
    t0 = time.perf_counter()
    # python -m puts the working directory first on sys.path: run in the code measured
    subprocess.run([*ODTMESH, *args], check=True, env=env, stdout=subprocess.DEVNULL,
                   cwd=code or ROOT)  # fmt: skip
    return time.perf_counter() - t0


def kuhn_cube(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The unit cube with n^3 vertices, each small cube cut into the 6 Kuhn tetrahedra."""
    g = np.linspace(0.0, 1.0, n)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    points = np.column_stack([x.ravel(), y.ravel(), z.ravel()])

    def idx(i, j, k):
        return (i * n + j) * n + k

    i, j, k = (a.ravel() for a in np.meshgrid(*(np.arange(n - 1),) * 3, indexing="ij"))
    corner = [idx(i + (b >> 2 & 1), j + (b >> 1 & 1), k + (b & 1)) for b in range(8)]
    paths = [(4, 6), (4, 5), (2, 6), (2, 3), (1, 5), (1, 3)]  # 0 -> a -> b -> 7
    cells = np.concatenate([np.column_stack([corner[0], corner[a], corner[b], corner[7]])
                            for a, b in paths])  # fmt: skip
    return points, cells


def measure(repeats: int, code: Path | None = None) -> dict[str, float]:
    import meshio

    work = Path(tempfile.mkdtemp(prefix="odtmesh-startup-"))
    try:
        pts, cells = kuhn_cube(7)
        cube = work / "cube.vtu"
        meshio.write(cube, meshio.Mesh(pts, [("tetra", cells)]))
        two_d = ["smooth", str(SAMPLE), "-s", "odt1", "-n", "10", "-o", str(work / "sq.vtu")]
        three_d = ["smooth", str(cube), "-s", "odt1", "-n", "10", "-o", str(work / "c.vtu")]
        cold2, cold3_after, cold3 = [], [], []
        for r in range(repeats):
            cache = work / f"cache2d-{r}"
            cold2.append(_run(two_d, cache, code))
            cold3_after.append(_run(three_d, cache, code))
            cold3.append(_run(three_d, work / f"cache3d-{r}", code))
            print(f"round {r + 1}: cold 2D {cold2[-1]:.1f} s, 3D after it {cold3_after[-1]:.1f} s,"
                  f" 3D alone {cold3[-1]:.1f} s", file=sys.stderr)  # fmt: skip
        warm_cache = work / "cache2d-0"
        warm = [_run(two_d, warm_cache, code) for _ in range(max(5, repeats))]
        version = [_run(["--version"], warm_cache, code) for _ in range(max(5, repeats))]
        helps = [_run(["--help"], warm_cache, code) for _ in range(max(5, repeats))]
        jit = [_run(two_d, work / f"jit-{r}", code, ODTMESH_AOT="0") for r in range(repeats)]
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "odtmesh.kernels._aot_build", str(work)], check=True,
                       cwd=code or ROOT, stdout=subprocess.DEVNULL,
                       env=dict(os.environ, NUMBA_CACHE_DIR=str(work / "build-cache")))  # fmt: skip
        build = time.perf_counter() - t0
    finally:
        shutil.rmtree(work, ignore_errors=True)
    med = statistics.median
    return {
        "cold 2D (s)": med(cold2),
        "cold 3D after 2D (s)": med(cold3_after),
        "cold 3D alone (s)": med(cold3),
        "warm 2D (s)": med(warm),
        "--version (s)": med(version),
        "--help (s)": med(helps),
        "cold 2D, numba only (s)": med(jit),
        "AOT build (s)": build,
    }


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = re.search(r"model name\s*:\s*(.*)", fh.read()).group(1)
    except (OSError, AttributeError):
        pass
    import numba

    return (f"{cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, "
            f"numpy {np.__version__}, numba {numba.__version__}")  # fmt: skip


def table(figures: dict[str, float], repeats: int) -> str:
    cmd = " ".join(["python benchmarks/startup.py", *sys.argv[1:]])
    head = "| " + " | ".join(figures) + " |"
    rule = "|" + "---|" * len(figures)
    row = "| " + " | ".join(f"{v:.2f}" for v in figures.values()) + " |"
    return (f"Machine: {machine()}.\n\nCommand: `{cmd}` ({time.strftime('%Y-%m-%d')}; cold "
            f"figures the median of {repeats} run(s), warm ones of {max(5, repeats)}; the AOT "
            "build once).\n\n"
            f"{head}\n{rule}\n{row}\n")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="cold runs of each kind")
    ap.add_argument("--no-write", action="store_true", help="print, leave README.md alone")
    ap.add_argument("--code", type=Path, help="run the odtmesh of this checkout instead")
    args = ap.parse_args()
    code = args.code.resolve() if args.code else None
    text = table(measure(args.repeats, code), args.repeats)
    print(text)
    if args.no_write:
        return
    readme = HERE / "README.md"
    old = readme.read_text()
    start, end = "<!-- startup -->\n", "<!-- /startup -->\n"
    if start in old:
        before, rest = old.split(start, 1)
        new = before + start + text + end + rest.split(end, 1)[1]
    else:
        new = old.rstrip("\n") + "\n\n## Start-up\n\n" + start + text + end
    readme.write_text(new)


if __name__ == "__main__":
    main()
