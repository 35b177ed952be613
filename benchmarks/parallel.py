"""Smoothing one mesh on several MPI ranks against one rank and the serial command.

    python benchmarks/parallel.py [--size 1000000] [--sweeps 10] [--repeats 3]

Random Delaunay meshes of the unit square (benchmarks/run.py's) of N and 2N vertices are
split by ``odtmesh partition`` into 1, 2 and 4 pieces; ``mpiexec -n P odtmesh smooth``
runs odt1 with flips on each (wall time of the whole command, the median of the
repeats; each rank's peak resident memory). Printed as Markdown:

- weak scaling: 2 ranks on 2N against 1 rank on N;
- strong scaling: 2 ranks on 2N against 1 rank on 2N;
  both with the single rank on all the cores (its kernels' threads) and, the usual
  measure of scaling, confined to one core as each of the 2 ranks is (``taskset``);
- each rank's peak memory against the serial command's on N, divided by P;
- the error of the result against the serial command's.

Needs ``pip install -e '.[mpi,bench]'``.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import meshio

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from run import square_mesh  # noqa: E402

PEAK = HERE / "_peak.py"


def _mpiexec() -> str:
    exe = Path(sys.executable).with_name("mpiexec")
    return str(exe) if exe.exists() else "mpiexec"


def run(args: list[str], ranks: int | None, one_core: bool = False) -> tuple[float, list[int]]:
    """Wall seconds and each process's peak memory (kB) of one odtmesh command;
    ``one_core``: each rank confined to one core (``taskset``, as ``srun
    --cpus-per-task=1`` would)."""
    cmd = [sys.executable, str(PEAK), *args]
    if one_core:
        cmd = ["taskset", "-c", "0", *cmd]
    if ranks is not None:
        cmd = [_mpiexec(), "-n", str(ranks), *cmd]
    env = dict(os.environ, ODTMESH_NO_COLOR="1")
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    seconds = time.perf_counter() - t0
    if done.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr}")
    peaks = [int(x) for x in re.findall(r"PEAK_KB (\d+)", done.stderr)]
    return seconds, peaks


def last_error(log: Path) -> float:
    with open(log) as fh:
        rows = list(csv.DictReader(fh))
    return float(rows[-1]["error"])


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1_000_000, help="N (vertices)")
    ap.add_argument("--sweeps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    n = args.size
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        files = {}
        for k in (1, 2):
            pts, cells = square_mesh(k * n)
            files[k] = d / f"square{k}.vtu"
            meshio.write(files[k], meshio.Mesh(pts, [("triangle", cells)]))
            for p in (1, 2, 4):
                subprocess.run(
                    [
                        sys.executable,
                        "-m",
                        "odtmesh",
                        "partition",
                        str(files[k]),
                        "-n",
                        str(p),
                        "-o",
                        str(d / f"square{k}_{p}.pvtu"),
                        "-q",
                    ],
                    check=True,
                )
        smooth = ["smooth", "-s", "odt1", "-n", str(args.sweeps), "-q"]

        def timed(
            inp: Path, ranks: int | None, tag: str, one_core: bool = False
        ) -> tuple[float, list[int], float]:
            out = d / (f"{tag}.pvtu" if ranks is not None else f"{tag}.vtu")
            log = d / f"{tag}.csv"
            runs = [
                run([*smooth, str(inp), "-o", str(out), "--log", str(log)], ranks, one_core)
                for _ in range(args.repeats)
            ]
            return statistics.median(r[0] for r in runs), runs[-1][1], last_error(log)

        serial = timed(files[1], None, "serial")
        one = timed(d / "square1_1.pvtu", 1, "one")
        two = timed(d / "square1_2.pvtu", 2, "two")
        four = timed(d / "square1_4.pvtu", 4, "four")
        one_big = timed(d / "square2_1.pvtu", 1, "one_big")
        # the usual measure of scaling: every rank on one core (2 ranks on 2 cores get
        # one each; the single rank is confined to one)
        one_core = timed(d / "square1_1.pvtu", 1, "one_core", one_core=True)
        one_core_big = timed(d / "square2_1.pvtu", 1, "one_core_big", one_core=True)
        two_big = timed(d / "square2_2.pvtu", 2, "two_big")
        serial_big = timed(files[2], None, "serial_big")
    base = serial[1][0]
    print(
        f"Machine: {machine()}; `python benchmarks/parallel.py --size {n} --sweeps "
        f"{args.sweeps} --repeats {args.repeats}`\n"
    )
    print(
        "| run | vertices | ranks | seconds | peak per rank (MB) | peak / (serial / P) "
        "| error vs serial |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, r, verts, ranks, ref in [
        ("serial `odtmesh smooth`", serial, n, 1, serial),
        ("mpiexec, 1 piece", one, n, 1, serial),
        ("mpiexec, 2 pieces", two, n, 2, serial),
        ("mpiexec, 4 pieces", four, n, 4, serial),
        ("serial `odtmesh smooth`", serial_big, 2 * n, 1, serial_big),
        ("mpiexec, 1 piece", one_big, 2 * n, 1, serial_big),
        ("mpiexec, 1 piece, one core", one_core, n, 1, serial),
        ("mpiexec, 1 piece, one core", one_core_big, 2 * n, 1, serial_big),
        ("mpiexec, 2 pieces", two_big, 2 * n, 2, serial_big),
    ]:
        peak = max(r[1]) / 1024
        # against the serial peak on N only (the 2N rows leave the column empty)
        ratio = f"{max(r[1]) / (base / ranks):.2f}" if verts == n else ""
        rel = (r[2] / ref[2] - 1) * 100
        print(f"| {name} | {verts:,} | {ranks} | {r[0]:.2f} | {peak:.0f} | {ratio} | {rel:+.3f}% |")
    for what, base1, base2 in (
        ("1 rank on all cores (threads)", one, one_big),
        ("one core per rank", one_core, one_core_big),
    ):
        print(
            f"\n{what}: weak scaling (2 ranks on 2N / 1 rank on N) {two_big[0] / base1[0]:.2f} "
            f"(target <= 1.3); strong scaling (2 ranks on 2N / 1 rank on 2N) "
            f"{two_big[0] / base2[0]:.2f} (target <= 0.65)"
        )


if __name__ == "__main__":
    main()
