"""Write odtmesh/kernels/aot_signatures.txt: the compiled functions that the install builds ahead
of time, with the argument types they are called with.

    python tools/aot_signatures.py          # rewrites the file; then pip install -e .

It runs a set of small ``odtmesh`` commands in this process, with the ahead-of-time
module switched off, and records every call from Python into a compiled function (the
serial build of a kernel: the parallel builds are for large meshes and compile on
first use) with numba's signature of the build the call ran. Run it again after a
kernel's arguments change; a call that the list does not cover is compiled on first use,
as before, so an outdated list costs time, never results.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
from pathlib import Path

os.environ["ODTMESH_AOT"] = "0"

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from odtmesh.kernels import compiled  # noqa: E402

SAMPLE = str(ROOT / "sample_meshes" / "square.vtu")
#: the commands whose calls are recorded: the sample with every smoother, metric kinds,
#: the free boundary, quality, adaptation; two small tetrahedral cubes (below: smooth,
#: quality, adapt); the field: metrics, sampled f and MMG sizes (below, in 2D and 3D)
RUNS_2D = [
    ["smooth", SAMPLE, "-s", s, "-n", "2"] for s in ("laplace", "cvt1", "cvt2", "odt1", "odt2")
] + [
    ["smooth", SAMPLE, "-n", "2", "--metric", "quad:20,0,2"],
    ["smooth", SAMPLE, "-s", "odt2", "-n", "2", "--metric", "expr:exp(-((x-0.5)/0.1)**2)"],
    ["smooth", SAMPLE, "-n", "2", "--free-boundary"],
    ["quality", SAMPLE],
    ["adapt", SAMPLE, "-N", "1500"],
    ["adapt", SAMPLE, "-N", "1500", "-s", "odt2", "--metric", "expr:exp(-((x-0.5)/0.1)**2)"],
]


def _cube_files(tmp: Path) -> list[str]:
    """The start-up benchmark's tetrahedral cube (7^3 vertices, Kuhn cells) and a
    Delaunay cube of random points (slivers: the sliver stage runs)."""
    import meshio
    import numpy as np
    from scipy.spatial import Delaunay
    from startup import kuhn_cube

    pts, cells = kuhn_cube(7)
    kuhn = tmp / "kuhn.vtu"
    meshio.write(kuhn, meshio.Mesh(pts, [("tetra", cells)]))
    rng = np.random.default_rng(1)
    g = np.array([0.0, 1.0])
    corners = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    pts = np.vstack([corners, rng.uniform(0.05, 0.95, (300, 3))])
    rand = tmp / "random.vtu"
    meshio.write(rand, meshio.Mesh(pts, [("tetra", Delaunay(pts).simplices)]))
    return [str(kuhn), str(rand)]


def _field_runs(tmp: Path, mesh: str) -> list[list[str]]:
    """Runs of the field: metrics on ``mesh``: f sampled at the vertices (its Hessians
    recovered), MMG sizes from a .sol file; smooth, quality and adapt."""
    import meshio
    import numpy as np

    m = meshio.read(mesh)
    d = 3 if "tetra" in m.cells_dict else 2
    x = m.points[:, :d]
    m.point_data = {"f": np.exp(-(((x[:, 0] - 0.5) / 0.2) ** 2))}
    sampled = tmp / f"field{d}.vtu"
    meshio.write(sampled, m)
    sol = tmp / f"sizes{d}.sol"
    sizes = "\n".join(f"{0.1 + 0.1 * v:.6g}" for v in x[:, 0])
    sol.write_text(f"MeshVersionFormatted 2\nDimension {d}\nSolAtVertices\n{len(x)}\n1 1\n"
                   f"{sizes}\nEnd\n")  # fmt: skip
    n = str(len(x) * 2)
    return [
        ["smooth", str(sampled), "-n", "2", "--metric", "field:f"],
        ["quality", str(sampled), "--metric", "field:f"],
        ["adapt", str(sampled), "-N", n, "--metric", "field:f"],
        ["smooth", mesh, "-n", "2", "--metric", f"field:{sol}"],
        ["adapt", mesh, "-N", n, "--metric", f"field:{sol}"],
    ]


def main() -> None:
    from numba import typeof

    from odtmesh.cli.group import main as cli

    calls: dict[str, set] = {}
    original = compiled.Compiled.__call__

    def recording(self, *args):
        out = original(self, *args)
        if not (isinstance(self, compiled.Kernel) and self._parallel_call(args)):
            argtypes = tuple(typeof(a) for a in args)
            sig = self.dispatcher.overloads[argtypes].signature
            calls.setdefault(self.name, {})[compiled.type_key(args)] = sig
        return out

    compiled.Compiled.__call__ = recording
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cubes = _cube_files(tmp)
        runs = RUNS_2D + [cmd for c in cubes for cmd in (["smooth", c, "-n", "2"], ["quality", c])]
        runs.append(["adapt", cubes[0], "-N", "600"])
        runs += _field_runs(tmp, SAMPLE) + _field_runs(tmp, cubes[0])
        for args in runs:
            out = ["-o", str(tmp / ("out" + Path(args[1]).suffix))] if args[0] != "quality" else []
            try:
                sink = io.StringIO()
                with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                    cli([*args, *out])
            except SystemExit as e:
                if e.code:
                    raise
    sources = sorted(
        str(Path(m.__file__).resolve().relative_to(compiled.ROOT))
        for name, m in sys.modules.items()
        if name.startswith("odtmesh.") and getattr(m, "__file__", None)
        and any(isinstance(v, compiled.Compiled) and v.__module__ == name
                for v in vars(m).values())
    )  # fmt: skip
    lines = [
        "# written by tools/aot_signatures.py: the compiled functions built ahead of time",
        "# (module:qualname, argument key, numba signature) and the sources they come from",
    ]
    lines += [f"source {s}" for s in sources]
    for name in sorted(calls):
        for key, sig in sorted(calls[name].items(), key=lambda kv: repr(kv[0])):
            text = f"{sig.return_type!r}({', '.join(repr(a) for a in sig.args)})"
            lines.append(f"{name}\t{key!r}\t{text}")
    compiled.SIGNATURES.write_text("\n".join(lines) + "\n")
    print(f"{compiled.SIGNATURES}: {sum(map(len, calls.values()))} signatures of "
          f"{len(calls)} functions from {len(sources)} files")  # fmt: skip


if __name__ == "__main__":
    main()
