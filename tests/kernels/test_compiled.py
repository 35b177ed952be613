"""The two builds of a kernel (odtmesh.kernels.compiled): serial below PARALLEL_FROM rows,
parallel=True above, the same Python function, so the same results."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest
from conftest import SAMPLES, paper_square, write_sol
from numba import prange
from scipy.spatial import Delaunay

import odtmesh
from odtmesh.adaptation.cycles import COUNT_TOLERANCE
from odtmesh.kernels import compiled, stats
from odtmesh.kernels.compiled import kernel


@kernel(size=1)
def _weighted_sum(weights, values):
    """A test kernel: a prange reduction and a per-row write."""
    out = np.empty(values.shape[0])
    total = 0.0
    for i in prange(values.shape[0]):
        out[i] = weights[0] * values[i]
        total += out[i]
    return total, out


def test_the_size_argument_chooses_the_build(monkeypatch):
    w, v = np.array([2.0]), np.arange(10.0)
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 11)
    assert _weighted_sum(w, v)[0] == 90.0
    assert len(_weighted_sum.serial.signatures) == 1
    assert not _weighted_sum.parallel.signatures
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 10)
    total, out = _weighted_sum(w, v)
    assert total == 90.0 and np.array_equal(out, 2.0 * v)
    assert len(_weighted_sum.parallel.signatures) == 1
    assert _weighted_sum.__doc__.startswith("A test kernel")


@kernel(size=(1, 0))
def _sized_by_a_tuple(weights, pair):
    """A test kernel sized by element 0 of its tuple argument."""
    rows, values = pair
    total = 0.0
    for i in prange(values.shape[0]):
        total += weights[0] * values[i] * rows[i % rows.shape[0]]
    return total


def test_a_tuple_element_can_size_a_kernel(monkeypatch):
    """``size=(1, 0)``: the rows of the first element of argument 1 choose the build,
    not the other element's."""
    w, rows, values = np.array([2.0]), np.ones(5), np.arange(10.0)
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 6)
    assert _sized_by_a_tuple(w, (rows, values)) == 90.0
    assert _sized_by_a_tuple.serial.signatures and not _sized_by_a_tuple.parallel.signatures
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 5)
    assert _sized_by_a_tuple(w, (rows, values)) == 90.0
    assert _sized_by_a_tuple.parallel.signatures


@pytest.mark.parametrize("dim", [2, 3])
def test_a_smoothing_run_chooses_every_build_by_the_cells(monkeypatch, dim):
    """The whole-mesh kernels of a run (sweeps, flip candidates, statistics) take their
    parallel builds from PARALLEL_FROM cells, whatever the vertex count: with the
    threshold above the vertices and at the cells, every one of them asks for its
    parallel build; one above the cells, none does. (The parallel builds are replaced by
    the serial ones here, so nothing is compiled.)"""
    asked: list[str] = []

    def parallel(self):
        asked.append(self.name)
        return lambda *args: compiled.Compiled.__call__(self, *args)

    monkeypatch.setattr(compiled.Kernel, "parallel", property(parallel))
    pts, cells = _small_mesh(dim)
    assert len(pts) < len(cells)
    monkeypatch.setattr(compiled, "PARALLEL_FROM", len(cells))
    odtmesh.smooth(odtmesh.Mesh(pts, cells), smoother="odt1", sweeps=2)
    sweep = "odtmesh.smoothers.odt:odt_sweep"
    flips = "odtmesh.remesh.flips:_candidates" if dim == 2 else "odtmesh.remesh.flips3d:_candidates"
    assert {sweep, flips, "odtmesh.kernels.stats:quadratic_error"} <= set(asked)
    asked.clear()
    monkeypatch.setattr(compiled, "PARALLEL_FROM", len(cells) + 1)
    odtmesh.smooth(odtmesh.Mesh(pts, cells), smoother="odt1", sweeps=2)
    assert asked == []


def _small_mesh(dim: int):
    if dim == 2:
        return paper_square(11)
    rng = np.random.default_rng(5)
    g = np.array([0.0, 1.0])
    corners = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    pts = np.vstack([corners, rng.uniform(0.05, 0.95, (150, 3))])
    return pts, Delaunay(pts).simplices


def _smoothed(dim: int):
    mesh = odtmesh.Mesh(*_small_mesh(dim))
    return odtmesh.smooth(mesh, smoother="odt1", sweeps=3)


def test_the_odt_target_is_inlined_into_the_serial_build_only():
    """The cost model that odt_target gives numba: inline it where the caller is a
    kernel's serial build, call it from the parallel build (named by Kernel.parallel)."""
    from types import SimpleNamespace

    from odtmesh.smoothers.odt import odt_sweep, odt_target

    def ir_of(fn):
        return SimpleNamespace(func_id=SimpleNamespace(func_qualname=fn.__qualname__))

    model = odt_target.targetoptions["inline"]
    assert model is compiled.into_serial_builds
    assert model(None, ir_of(odt_sweep.py_func), None)
    assert not model(None, ir_of(odt_sweep.parallel.py_func), None)  # no compilation


@pytest.mark.parametrize("dim", [2, 3])
def test_serial_and_parallel_smoothing_agree(monkeypatch, dim):
    """Every kernel of a smoothing run (sweeps, flip candidates, statistics) in its
    serial and in its parallel build: the same mesh; the errors, sums in another order,
    to rounding."""
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 10**12)
    serial = _smoothed(dim)
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 0)
    parallel = _smoothed(dim)
    assert np.array_equal(serial.mesh.points, parallel.mesh.points)
    assert np.array_equal(serial.mesh.cells, parallel.mesh.cells)
    for a, b in zip(serial.records, parallel.records, strict=True):
        assert a.error == pytest.approx(b.error, rel=1e-12)
        assert a.flips == b.flips


def test_a_quadratic_error_against_its_formula():
    """stats.quadratic_error (Lemma 1 summed in a loop) against numpy on the same cells:
    |tau| / 24 * sum over edges of e^T H e for triangles, H the Hessian of f (for
    f = |x|^2, H = 2I: the classic |tau| / 12 * sum |e|^2)."""
    pts, cells = paper_square(3)
    h = np.array([[[2.0, 0.3], [0.3, 1.0]]])
    e = [pts[cells[:, i]] - pts[cells[:, j]] for i, j in ((0, 1), (1, 2), (2, 0))]
    s = sum(np.einsum("ij,jk,ik->i", x, h[0], x) for x in e)
    u, v = e[0], -e[2]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    assert stats.quadratic_error(pts, cells.astype(np.int64), h) == pytest.approx(
        float(np.sum(area * s / 24.0)), rel=1e-12
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_a_quadratic_error_with_one_hessian_per_cell_against_its_formula(dim):
    """Lemma 1 with each cell's own H (M, d, d): |tau| / (2 (d+1)(d+2)) * sum over the
    edges of e^T H_tau e, by numpy, for the serial and the parallel build."""
    rng = np.random.default_rng(dim)
    pts = rng.uniform(0.0, 1.0, (60, dim))
    cells = Delaunay(pts).simplices.astype(np.int64)
    a = rng.normal(size=(len(cells), dim, dim))
    h = np.ascontiguousarray(a @ a.transpose(0, 2, 1) + np.eye(dim))
    edges = [(i, j) for i in range(dim + 1) for j in range(i + 1, dim + 1)]
    s = sum(
        np.einsum("ti,tij,tj->t", pts[cells[:, i]] - pts[cells[:, j]], h,
                  pts[cells[:, i]] - pts[cells[:, j]])
        for i, j in edges
    )  # fmt: skip
    vol = np.abs(np.linalg.det(pts[cells[:, 1:]] - pts[cells[:, :1]])) / math.factorial(dim)
    want = float(np.sum(vol * s) / (2 * (dim + 1) * (dim + 2)))
    for build in (stats.quadratic_error.serial, stats.quadratic_error.parallel):
        assert build(pts, cells, h) == pytest.approx(want, rel=1e-12)


@kernel
def _cached_kernel(points):
    """A test kernel (never run)."""
    total = 0.0
    for i in prange(points.shape[0]):
        total += points[i]
    return total


def test_the_first_run_note_asks_the_build_the_mesh_will_use(monkeypatch, tmp_path):
    """The CLI's "compiling the kernels" note looks at the cache index of the build that
    a mesh of that size runs (here pointed at files under tmp_path)."""
    from types import SimpleNamespace

    from odtmesh.cli import checks

    monkeypatch.setitem(checks.REGISTRY, "fake", SimpleNamespace(sweep=_cached_kernel))
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 100)
    serial, parallel = tmp_path / "serial.nbi", tmp_path / "parallel.nbi"
    monkeypatch.setattr(_cached_kernel.serial._cache._cache_file, "_index_path", str(serial))
    monkeypatch.setattr(_cached_kernel.parallel._cache._cache_file, "_index_path", str(parallel))
    assert not checks.kernels_compiled("fake", 10)
    serial.write_bytes(b"")
    assert checks.kernels_compiled("fake", 10)
    assert not checks.kernels_compiled("fake", 1000)
    parallel.write_bytes(b"")
    assert checks.kernels_compiled("fake", 1000)


# -- compiled ahead of time, or on first use -------------------------------------------


def _arrays():
    """Arguments that numba types apart: dtypes, dimensions, layouts, read-only views,
    scalars of Python and numpy, tuples."""
    a = np.zeros((4, 3))
    ro = a.copy()
    ro.flags.writeable = False
    return [a, a.T, a[:, ::2], a[:, 0], a[:, 0].copy(), a.astype(np.int64),
            a.astype(np.int32), a.astype(np.bool_), ro, np.zeros((2, 1)), 1, 1.0, True,
            np.int64(1), np.float64(1.0), np.bool_(True), np.int32(1), None,
            (a, a.astype(np.int64)), (a, a), (1, 2.0), ()]  # fmt: skip


def test_the_argument_key_separates_what_numba_types_apart():
    """Two arguments get the same key exactly when numba gives them the same type, so
    an ahead-of-time build is only called with the types it was compiled for."""
    from numba import typeof

    args = _arrays()
    for x in args:
        for y in args:
            same_type = typeof(x) == typeof(y)
            assert (compiled.type_key((x,)) == compiled.type_key((y,))) == same_type, (x, y)
    with pytest.raises(TypeError):
        compiled.type_key(([1.0],))


def _reset_table(monkeypatch):
    monkeypatch.setattr(compiled, "_table", None)
    monkeypatch.setattr(compiled, "_status", "")
    monkeypatch.setattr(stats.quadratic_error, "_aot", None)


def test_an_ahead_of_time_build_is_used_only_if_built_from_these_sources(monkeypatch):
    """A stand-in ``odtmesh._aot``: its functions serve the calls whose key it was listed
    with while its stamp matches the sources; a stamp of other sources, or
    ODTMESH_AOT=0, sends every call to numba."""
    from types import SimpleNamespace

    files, entries = compiled.read_signatures()
    (export, _name, key, _sig), *_ = [e for e in entries if e[1] == stats.quadratic_error.name]
    pts, cells = paper_square(3)
    args = (pts, cells.astype(np.int64), np.array([2.0 * np.eye(2)]))
    assert compiled.type_key(args) == key
    assert compiled.aot_module(stats.quadratic_error.name) == "_aot1"
    fake = SimpleNamespace(stamp=lambda: compiled.source_stamp(files), **{export: lambda *a: -1.0})
    other = SimpleNamespace(stamp=lambda: compiled.source_stamp(files))
    for name, module in (("_aot1", fake), ("_aot2", other)):
        monkeypatch.setitem(sys.modules, f"odtmesh.{name}", module)
        monkeypatch.setattr(odtmesh, name, module, raising=False)
    _reset_table(monkeypatch)
    assert stats.quadratic_error(*args) == -1.0
    assert compiled.aot_status() == "ok"
    exact = stats.quadratic_error.dispatcher(*args)
    assert exact > 0.0
    # another key (a read-only array) is not listed: numba's build runs
    ro = args[0].copy()
    ro.flags.writeable = False
    assert stats.quadratic_error(ro, *args[1:]) == exact
    fake.stamp = lambda: compiled.source_stamp(files) + 1  # other sources
    _reset_table(monkeypatch)
    assert stats.quadratic_error(*args) == exact
    assert compiled.aot_status() == "stale"
    # the other module out of date: this one still serves its calls
    fake.stamp = lambda: compiled.source_stamp(files)
    other.stamp = lambda: compiled.source_stamp(files) + 1
    _reset_table(monkeypatch)
    assert stats.quadratic_error(*args) == -1.0
    assert compiled.aot_status() == "stale"
    other.stamp = lambda: compiled.source_stamp(files)
    monkeypatch.setenv("ODTMESH_AOT", "0")
    _reset_table(monkeypatch)
    assert stats.quadratic_error(*args) == exact
    assert compiled.aot_status() == "off"


def test_the_install_builds_every_ahead_of_time_module():
    """setup.py declares the modules that odtmesh.kernels.compiled loads, and each listed
    function is in one of them; the tetrahedral kernels are built beside the rest."""
    import ast

    text = (Path(__file__).resolve().parents[2] / "setup.py").read_text()
    declared = next(
        node.value for node in ast.parse(text).body
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "MODULES"
    )  # fmt: skip
    assert ast.literal_eval(declared) == compiled.AOT_MODULES
    _files, entries = compiled.read_signatures()
    parts = {compiled.aot_module(name) for _e, name, _k, _s in entries}
    assert parts == set(compiled.AOT_MODULES)
    assert compiled.aot_module("odtmesh.remesh.flips3d:_flip") == "_aot2"
    assert compiled.aot_module("odtmesh.remesh.flips:_lawson") == "_aot1"


def test_the_signature_list_names_compiled_functions():
    """Every listed export is a compiled function of odtmesh with a key of as many
    arguments as the function has, from one of the listed source files."""
    import importlib
    import inspect

    files, entries = compiled.read_signatures()
    assert entries and len({e[0] for e in entries}) == len(entries)
    for _export, name, key, sig in entries:
        module, qualname = name.split(":")
        fn = getattr(importlib.import_module(module), qualname)
        assert isinstance(fn, compiled.Compiled)
        assert len(inspect.signature(fn.py_func).parameters) == len(key), name
        assert module.removeprefix("odtmesh.").replace(".", "/") + ".py" in files
        assert sig.count("(") >= 1


def _python(*args: str, **env: str) -> str:
    """The last line that ``python ARGS`` prints, with these environment variables."""
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True,
                          env=dict(os.environ, **env), check=True)  # fmt: skip
    return done.stdout.strip().splitlines()[-1]


def test_importing_the_kernels_does_not_import_numba():
    """numba (half a second to import, and a second of set-up for its first function) is
    imported only when a function must be compiled."""
    modules = (
        "odtmesh.smoothers, odtmesh.remesh.flips3d, odtmesh.smoothing.slivers, "
        "odtmesh.fields.recovery"
    )
    code = f"import sys, {modules}; print('numba' in sys.modules)"
    assert _python("-c", code) == "False"


def _cc_available() -> bool:
    return any(shutil.which(c) for c in ("cc", "gcc", "clang"))


def test_the_install_byte_compiled_the_package():
    """An editable install leaves a .pyc beside every module, so that a run does not
    compile odtmesh's sources where Python may not write them (PYTHONDONTWRITEBYTECODE)."""
    import importlib.util

    package = Path(odtmesh.__file__).parent
    sources = sorted(package.rglob("*.py"))
    missing = [
        str(p.relative_to(package))
        for p in sources
        if not Path(importlib.util.cache_from_source(str(p))).exists()
    ]
    assert len(sources) > 30 and not missing, f"no byte code for {missing}"


def _require_aot() -> None:
    """Skip where the sources were edited since the install (a developer's checkout);
    fail where the install did not build the ahead-of-time modules."""
    status = compiled.aot_status()
    if status == "stale":
        pytest.skip("odtmesh._aot is older than the sources: pip install -e . rebuilds it")
    assert status == "ok", f"odtmesh._aot {status}: the install did not build it"


@pytest.mark.skipif(not _cc_available(), reason="no C compiler: nothing is built ahead of time")
def test_the_install_built_the_sample_run_ahead_of_time(tmp_path):
    """Where the install could compile (a C compiler), the module is there (and current,
    unless the sources were edited since), and the Quick start's command runs on it
    alone: numba is never imported, and the result is the one numba's own builds give;
    with a field of tensors (``field:f``: a Hessian per vertex) within 1e-12 of the
    unit square (the ahead-of-time module rounds a few operations of the sweep
    otherwise: 6e-17 after one sweep, 7e-15 after ten), with the same cells.
    A small tetrahedral mesh (flips and the sliver stage) and an adaptation of the sample
    (splits, collapses, flips, sweeps) run without numba too; their results against
    numba's serial builds are left out (a minute and a half of compilation on a cold
    cache; test_serial_and_parallel_smoothing_agree holds the ahead-of-time builds of a
    tetrahedral run to numba's parallel builds)."""
    _require_aot()
    rng = np.random.default_rng(3)
    g = np.array([0.0, 1.0])
    corners = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    pts = np.vstack([corners, rng.uniform(0.05, 0.95, (300, 3))])
    cube = tmp_path / "cube.vtu"
    odtmesh.write(odtmesh.Mesh(pts, Delaunay(pts).simplices), cube)
    sample = meshio.read(SAMPLES / "square.vtu")
    x, y = sample.points[:, 0], sample.points[:, 1]
    sample.point_data["f"] = np.exp(-(((x - 0.4) / 0.1) ** 2)) + y**2
    fielded = tmp_path / "fielded.vtu"
    sample.write(fielded)
    code = (
        "import sys; from odtmesh.cli import main\n"
        "for cmd, inp, out in zip(sys.argv[1::3], sys.argv[2::3], sys.argv[3::3]):\n"
        "    opts = ['-n', '10'] if cmd == 'smooth' else ['-N', '1500']\n"
        "    opts += ['--metric', 'field:f'] if 'fielded' in inp else []\n"
        "    try: main([cmd, inp, *opts, '-o', out])\n"
        "    except SystemExit as e: assert not e.code\n"
        "print('numba' in sys.modules)"
    )
    inputs = [
        ("smooth", SAMPLES / "square.vtu"),
        ("smooth", fielded),
        ("smooth", cube),
        ("adapt", SAMPLES / "square.vtu"),
    ]
    runs = {}
    for aot in ("1", "0"):
        which = inputs if aot == "1" else inputs[:2]
        outs = [tmp_path / f"{cmd}-{p.stem}-{aot}.vtu" for cmd, p in which]
        args = [str(x) for (cmd, p), out in zip(which, outs) for x in (cmd, p, out)]
        runs[aot] = (_python("-c", code, *args, ODTMESH_AOT=aot), outs)
    assert runs["1"][0] == "False" and runs["0"][0] == "True"
    # adapted: -N 1500 within the adapter's count tolerance, a conforming triangulation
    # of the unit square (no cell inverted, the area kept, Euler's T = 2V - B - 2)
    adapted = meshio.read(runs["1"][1][3])
    pts, tri = adapted.points[:, :2], adapted.cells_dict["triangle"]
    assert [c.type for c in adapted.cells] == ["triangle"]
    assert abs(len(pts) - 1500) <= COUNT_TOLERANCE * 1500
    x = pts[tri]
    area = 0.5 * ((x[:, 1, 0] - x[:, 0, 0]) * (x[:, 2, 1] - x[:, 0, 1])
                  - (x[:, 1, 1] - x[:, 0, 1]) * (x[:, 2, 0] - x[:, 0, 0]))  # fmt: skip
    assert area.min() > 0 and area.sum() == pytest.approx(1.0, rel=1e-12)
    edges, uses = np.unique(np.sort(tri[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1),
                            axis=0, return_counts=True)  # fmt: skip
    assert set(uses.tolist()) == {1, 2}
    outer = np.unique(edges[uses == 1])
    assert len(tri) == 2 * len(pts) - (uses == 1).sum() - 2
    assert np.all(np.any((pts[outer] == 0) | (pts[outer] == 1), axis=1))
    for corner in ([0, 0], [1, 0], [0, 1], [1, 1]):
        assert np.all(pts == corner, axis=1).sum() == 1
    for a, b in zip(runs["1"][1][:2], runs["0"][1], strict=True):
        ma, mb = odtmesh.read(a), odtmesh.read(b)
        if "fielded" in a.name:
            assert np.abs(ma.points - mb.points).max() < 1e-12, a.name
        else:
            assert np.array_equal(ma.points, mb.points), a.name
        assert np.array_equal(ma.cells, mb.cells), a.name


@pytest.mark.skipif(not _cc_available(), reason="no C compiler: nothing is built ahead of time")
def test_the_field_metrics_run_ahead_of_time(tmp_path):
    """The field: metrics' first runs (f sampled at the vertices, its Hessians recovered;
    MMG sizes from a .sol file; smooth, quality and adapt, triangles and tetrahedra)
    import no numba: their kernels were built at install, not compiled on first use
    (about 9 s for the recovery)."""
    import json

    _require_aot()
    pts3, cells3 = _small_mesh(3)
    meshes = [meshio.read(SAMPLES / "square.vtu"), meshio.Mesh(pts3, [("tetra", cells3)])]
    commands = []
    for d, mesh in zip((2, 3), meshes):
        x = mesh.points
        mesh.point_data = {"f": np.sin(3 * x[:, 0]) * x[:, 1]}
        sampled = tmp_path / f"f{d}.vtu"
        meshio.write(sampled, mesh)
        sol = tmp_path / f"sizes{d}.sol"
        write_sol(sol, len(x), d, 1, 0.1 + 0.1 * x[:, 0])
        out = str(tmp_path / f"out{d}.vtu")
        commands += [
            ["smooth", str(sampled), "-n", "2", "--metric", "field:f", "-o", out, "-q"],
            ["quality", str(sampled), "--metric", "field:f"],
            ["adapt", str(sampled), "-N", str(2 * len(x)), "--metric", "field:f", "-o", out, "-q"],
            ["smooth", str(sampled), "-n", "2", "--metric", f"field:{sol}", "-o", out, "-q"],
        ]
    code = (
        "import json, sys; from odtmesh.cli import main\n"
        "for args in json.loads(sys.argv[1]):\n"
        "    try: main(args)\n"
        "    except SystemExit as e: assert not e.code, args\n"
        "print('numba' in sys.modules)"
    )
    assert _python("-c", code, json.dumps(commands), ODTMESH_AOT="1") == "False"


_INLINING = r"""
import copy, hashlib, json, re, sys
import numba
import numpy as np
from numba.core import ir
from odtmesh.kernels import _inline_copy

installed = _inline_copy.install() if sys.argv[1] == "shared" else False
copies = [0]


def counted(scope, memo):  # numba's Scope has no __deepcopy__: the default, counted
    copies[0] += 1
    new = object.__new__(type(scope))
    memo[id(scope)] = new
    new.__dict__.update(copy.deepcopy(scope.__dict__, memo))
    return new


ir.Scope.__deepcopy__ = counted


@numba.njit(inline="always")
def helper(a, i):
    s = 0.0
    for k in range(a.shape[0]):
        if a[k] > i:
            s += a[k] * 2.0
        elif a[k] < -i:
            s -= a[k]
        else:
            s += 1.0
    return s if s > 0 else -s


@numba.njit
def caller(a):
    return helper(a, 1.0) + helper(a, 2.0)


value = caller(np.arange(-5.0, 5.0))
asm = next(iter(caller.inspect_asm().values()))
asm = re.sub(r"_ZN[0-9A-Za-z_$]+", "SYM", asm)
asm = "\n".join(line for line in asm.splitlines() if "Environment" not in line)
print(json.dumps([installed, copies[0], value, hashlib.sha1(asm.encode()).hexdigest()]))
"""


def test_the_inliner_copies_a_scope_once_per_copy_and_compiles_the_same_code():
    """numba inlines a helper by copying its IR twice (a working copy and the one it
    returns), block by block, each block copying the function's scope (and the scope's
    parent) again: here 96 scope copies for two inlined calls. With odtmesh's shared memo
    each IR copy copies them once: 2 calls x 2 copies x 2 scopes. The machine code is
    the same (symbol names aside), and so is the result."""
    import json

    own = json.loads(_python("-c", _INLINING, "own"))
    shared = json.loads(_python("-c", _INLINING, "shared"))
    assert shared[0] is True and own[0] is False
    assert shared[1] == 2 * 2 * 2 and own[1] >= 3 * shared[1]
    assert shared[2] == own[2] == 35.0 + 31.0
    assert shared[3] == own[3]
