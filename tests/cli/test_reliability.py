"""Pipelines: many files in one call, interruption, reproducible output, fuzzed input."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import odtmesh
from odtmesh.cli.group import cli


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_many_files_one_failing(tmp_path):
    a = tmp_path / "a.vtu"
    shutil.copy(SAMPLES / "square.vtu", a)
    b = tmp_path / "b.msh"
    shutil.copy(SAMPLES / "two_materials.msh", b)
    bad = tmp_path / "c.vtu"
    bad.write_text("not a mesh")
    out = tmp_path / "out"
    out.mkdir()
    r = invoke("smooth", a, bad, b, "--output-dir", out, "-n", "2", "--log", out / "{stem}.csv")
    assert r.exit_code == 1
    assert sorted(p.name for p in out.iterdir()) == ["a.csv", "a.vtu", "b.csv", "b.msh"]
    err = r.stderr.splitlines()
    assert sum(line.startswith("odtmesh: error:") for line in err) == 1
    assert any(line.startswith(f"{a} -> ") for line in err)
    assert err[-1] == "3 files: 2 smoothed, 1 failed"
    assert bad.read_text() == "not a mesh"


def test_many_files_usage_errors(tmp_path):
    a = tmp_path / "a.vtu"
    shutil.copy(SAMPLES / "square.vtu", a)
    assert invoke("smooth", a, a, "-o", tmp_path / "x.vtu").exit_code == 2
    assert invoke("smooth", a, a, "--output-dir", tmp_path / "missing").exit_code == 2
    assert invoke("smooth", a, a, "--log", tmp_path / "x.csv").exit_code == 2
    # the output dir is the input's: it would overwrite the input
    assert invoke("smooth", a, "--output-dir", tmp_path).exit_code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.vtu"]


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_swallowed_signal_is_not_lost(monkeypatch, sig, code):
    """numba catches a Ctrl-C while it compiles and raises a RuntimeError instead, or
    carries on: the signal is remembered, so the command still ends with its status."""
    from odtmesh import _signals
    from odtmesh.cli.group import Interrupted, handle_errors

    monkeypatch.setattr(_signals, "_received", [])
    old = {s: signal.getsignal(s) for s in _signals.EXIT}
    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)  # restored afterwards
    _signals.install()
    try:
        try:
            os.kill(os.getpid(), sig)
            time.sleep(1)  # the handler runs here
        except (KeyboardInterrupt, _signals.Stopped):
            pass  # what a library might do
        assert _signals.pending() == (code, _signals.EXIT[sig][1])
        with pytest.raises(BaseException) as info:
            _signals.check()
        assert isinstance(info.value, _signals.Stopped)

        @handle_errors
        def mangled():
            raise RuntimeError("no compiled object yet")

        with pytest.raises(Interrupted) as info:
            mangled()
        assert info.value.exit_code == code
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_while_click_parses_is_ours_not_clicks(monkeypatch, capsys, sig, code):
    """click catches a KeyboardInterrupt raised while it parses the arguments and ends
    with "Aborted!" and status 1; our signals pass through it to our own line."""
    import click

    from odtmesh import _signals
    from odtmesh.cli.group import main

    monkeypatch.setattr(_signals, "_received", [])
    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)
    old = {s: signal.getsignal(s) for s in _signals.EXIT}
    parse = click.Command.make_context

    def make_context(self, *a, **k):
        os.kill(os.getpid(), sig)
        time.sleep(1)
        return parse(self, *a, **k)

    monkeypatch.setattr(click.Command, "make_context", make_context)
    try:
        with pytest.raises(SystemExit) as info:
            main(["smooth", str(SAMPLES / "square.vtu"), "-n", "1"])
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    assert info.value.code == code
    assert capsys.readouterr().err.strip() == f"odtmesh: {_signals.EXIT[sig][1]}"


#: a child that runs odtmesh's entry point as the console script does, and sends itself
#: SIG the moment the module MODULE starts to load (written to MARKER first): a signal
#: while the command's modules load, at a point that does not depend on timing
SIGNAL_ON_IMPORT = """
import importlib.abc, os, signal, sys
module, sig, marker = sys.argv[1], int(sys.argv[2]), sys.argv[3]

class Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == module:
            sys.meta_path.remove(self)
            open(marker, "w").close()
            os.kill(os.getpid(), sig)
        return None

sys.meta_path.insert(0, Hook())
from odtmesh.__main__ import main
main(sys.argv[4:])
"""


@pytest.mark.parametrize(
    ("module", "sig"),
    [
        ("click", signal.SIGINT),  # odtmesh.cli, after the handlers are in
        ("odtmesh.cli.smooth", signal.SIGINT),  # click chose the command
        ("numpy", signal.SIGINT),
        ("meshio", signal.SIGTERM),
        ("odtmesh.smoothing.driver", signal.SIGINT),
    ],
)
def test_interrupt_while_starting_is_one_line(tmp_path, module, sig):
    """A Ctrl-C (or SIGTERM) while the command's modules load: one line, the signal's
    status, no output and the input untouched. The signal is sent from inside the child
    when it starts importing MODULE, so it surely comes while it starts (the run, a
    million sweeps, cannot have ended before)."""
    src = tmp_path / "s.vtu"
    shutil.copy(SAMPLES / "square.vtu", src)
    data = src.read_bytes()
    marker = tmp_path / "fired"
    out = tmp_path / "o.vtu"
    child = [sys.executable, "-c", SIGNAL_ON_IMPORT, module, str(int(sig)), str(marker)]
    p = subprocess.run(
        [*child, "smooth", str(src), "-o", str(out), "-n", "1000000"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert marker.exists(), f"{module} was imported before odtmesh's main(): {p.stderr}"
    code, word = {signal.SIGINT: (130, "interrupted"), signal.SIGTERM: (143, "terminated")}[sig]
    assert p.returncode == code, p.stderr
    assert p.stderr == f"odtmesh: {word}\n", p.stderr
    assert p.stdout == ""
    assert src.read_bytes() == data
    assert sorted(x.name for x in tmp_path.iterdir()) == ["fired", "s.vtu"]


def test_same_command_same_bytes_and_log_records_version(tmp_path):
    src = tmp_path / "s.msh"
    shutil.copy(SAMPLES / "two_materials.msh", src)
    outs = []
    for k in range(2):
        o, lg = tmp_path / f"o{k}.msh", tmp_path / f"l{k}.jsonl"
        r = invoke("smooth", src, "-o", o, "--log", lg, "--no-timings", "-q")
        assert r.exit_code == 0, r.stderr
        outs.append((o.read_bytes(), lg.read_text()))
    assert outs[0][0] == outs[1][0]
    first = json.loads(outs[0][1].splitlines()[0])
    assert first["version"] == odtmesh.__version__ and "odtmesh" in first["command"]
    assert all(json.loads(x)["seconds"] == 0 for x in outs[0][1].splitlines())
    lg = tmp_path / "l.csv"
    invoke("smooth", src, "-o", tmp_path / "o.msh", "--log", lg, "-q")
    with lg.open() as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["version"] == odtmesh.__version__ and rows[1]["version"] == ""


@pytest.mark.parametrize(
    ("sig", "code", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
)
def test_interrupt_keeps_old_output_and_leaves_no_temp(tmp_path, sig, code, word):
    """The signal is sent once the first sweep has been reported (the run is in its
    sweeps, which a million of cannot end first): the old output stays, no temporary
    file is left, the input is untouched."""
    src = tmp_path / "s.vtu"
    shutil.copy(SAMPLES / "square.vtu", src)
    data = src.read_bytes()
    out = tmp_path / "o.vtu"
    out.write_text("old output")
    lines: list[str] = []
    started = threading.Event()
    with subprocess.Popen(
        [sys.executable, "-m", "odtmesh", "smooth", str(src), "-o", str(out), "-n", "1000000"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    ) as p:

        def read_stderr():  # all of it, so that the child never blocks on a full pipe
            for line in p.stderr:
                lines.append(line)
                if "sweep 1/1000000" in line:
                    started.set()

        reader = threading.Thread(target=read_stderr, daemon=True)
        reader.start()
        try:
            assert started.wait(120), "".join(lines)
            assert p.poll() is None  # still sweeping
            p.send_signal(sig)
            p.wait(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
            reader.join(timeout=30)
    err = "".join(lines)
    assert p.returncode == code, err[-2000:]
    assert err.strip().splitlines()[-1] == f"odtmesh: {word}"
    assert "Traceback" not in err
    assert out.read_text() == "old output"
    assert src.read_bytes() == data
    assert sorted(x.name for x in tmp_path.iterdir()) == ["o.vtu", "s.vtu"]


def test_interrupt_during_write_removes_temp(tmp_path, monkeypatch):
    mesh = odtmesh.read(SAMPLES / "square.vtu")

    def interrupted(path, *a, **k):
        with open(path, "w") as fh:
            fh.write("partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(meshio, "write", interrupted)
    with pytest.raises(KeyboardInterrupt):
        odtmesh.write(mesh, tmp_path / "o.vtu")
    assert list(tmp_path.iterdir()) == []


# -- fuzzing: random valid and invalid meshes and specs -----------------------------


#: the damages that make a mesh invalid (the others: "none", "flip", "shuffle" keep it
#: valid: a cell's orientation is its own, the cells' order is free)
INVALID = ("nan", "index", "repeat", "dup")


@st.composite
def meshes(draw):
    """Random point sets triangulated (valid), then sometimes damaged (invalid): the
    points, the cells and the damage's name."""
    n = draw(st.integers(4, 40))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1, 1, (n, 2)) * draw(st.sampled_from([1e-3, 1.0, 1e4]))
    from scipy.spatial import Delaunay

    cells = Delaunay(pts).simplices.copy()  # random points are never all collinear
    damage = draw(st.sampled_from(["none", "flip", *INVALID, "shuffle"]))
    if damage == "flip":
        cells[: len(cells) // 2] = cells[: len(cells) // 2, ::-1]
    elif damage == "nan":  # a point that a cell uses (an unused one may be anything)
        pts[cells[draw(st.integers(0, len(cells) - 1)), 0]] = np.nan
    elif damage == "index":
        cells[0, 0] = n + draw(st.integers(0, 10**9))
    elif damage == "repeat":
        cells[0, 1] = cells[0, 0]
    elif damage == "dup":
        pts = np.vstack([pts, pts[cells[0, 0]]])
        cells = np.vstack([cells, [[len(pts) - 1, cells[0, 1], cells[0, 2]]]])
    elif damage == "shuffle":
        cells = cells[rng.permutation(len(cells))]
    return pts, cells, damage


def one_error_line(stderr: str) -> None:
    """What exit status 1 prints: one line ``odtmesh: error: ...``, no traceback."""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("odtmesh: error: "), stderr
    assert "Traceback" not in stderr


def usage_error(stderr: str) -> None:
    """What exit status 2 prints: click's usage message (documented in odtmesh.cli: "2 a
    usage error (click's message)"), with exactly one ``Error:`` line, no traceback."""
    lines = stderr.strip().splitlines()
    assert lines[0].startswith(("Usage: odtmesh smooth", "Error: ")), stderr
    assert sum(line.startswith("Error: ") for line in lines) == 1, stderr
    assert lines[-1].startswith("Error: "), stderr
    assert "Traceback" not in stderr and "odtmesh: error:" not in stderr


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    meshes(),
    st.sampled_from(["laplace", "cvt1", "cvt2", "odt1"]),
    st.sampled_from(["iso", "quad:5,1,1"]),
)
def test_fuzz_library_entry_points(tmp_path, mesh, smoother, metric):
    pts, cells, damage = mesh
    before = (pts.copy(), cells.copy())
    if damage in INVALID:
        # refused by the library with a one-line MeshError, and by the command line with
        # one "odtmesh: error:" line and status 1, nothing written
        with pytest.raises(odtmesh.MeshError) as info:
            odtmesh.Mesh(pts, cells)
        assert str(info.value) and "\n" not in str(info.value)
        assert np.array_equal(pts, before[0], equal_nan=True) and np.array_equal(cells, before[1])
        d = Path(tempfile.mkdtemp(dir=tmp_path))
        src = d / "in.vtu"
        meshio.write(src, meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)]))
        r = CliRunner().invoke(cli, ["smooth", str(src), "-o", str(d / "out.vtu"), "-n", "1"])
        assert r.exit_code == 1, r.output
        one_error_line(r.stderr)
        assert sorted(x.name for x in d.iterdir()) == ["in.vtu"]
        return
    m = odtmesh.Mesh(pts, cells)  # a valid mesh is accepted
    assert np.array_equal(pts, before[0]) and np.array_equal(cells, before[1])
    r = odtmesh.smooth(m, smoother, metric, sweeps=3)
    assert np.all(r.mesh.volumes > 0)
    assert np.array_equal(r.mesh.points[m.fixed], m.points[m.fixed])
    if smoother == "odt1":
        e = [x.error for x in r.records]
        assert all(b <= a * (1 + 1e-12) + 1e-300 for a, b in zip(e, e[1:]))


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    meshes(),
    st.lists(
        st.sampled_from(
            [
                "-s",
                "odt1",
                "-n",
                "3",
                "-5",
                "--metric",
                "quad:1,0,1",
                "quad:0,0,0",
                "quad:a,b,c",
                "__import__('os').system('touch PWNED')",
                "--no-swap",
                "--log",
                "x.txt",
                "l.csv",
                "-q",
            ]
        ),
        max_size=5,
    ),
)
def test_fuzz_cli(tmp_path, mesh, extra):
    pts, cells, damage = mesh
    d = Path(tempfile.mkdtemp(dir=tmp_path))
    src = d / "in.vtu"
    meshio.write(src, meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)]))
    data = src.read_bytes()
    cwd = os.getcwd()
    os.chdir(d)
    try:
        args = ["smooth", str(src), "-o", str(d / "out.vtu"), *extra]
        r = CliRunner().invoke(cli, args, prog_name="odtmesh")
    finally:
        os.chdir(cwd)
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    assert r.exit_code in (0, 1, 2), r.stderr
    assert "Traceback" not in r.stderr
    if r.exit_code == 1:
        one_error_line(r.stderr)
    elif r.exit_code == 2:
        usage_error(r.stderr)
    elif damage in INVALID:
        pytest.fail(f"an invalid mesh ({damage}) was smoothed: {r.stderr}")
    assert src.read_bytes() == data
    assert not (d / "PWNED").exists()
    names = {p.name for p in d.iterdir()}
    assert not any(n.endswith(".tmp") for n in names)
    if r.exit_code == 0:
        assert "out.vtu" in names
        out = odtmesh.read(d / "out.vtu")
        assert np.all(out.volumes > 0)
        assert np.array_equal(np.asarray(out.cells).shape, np.asarray(cells).shape)
    else:
        assert "out.vtu" not in names
        assert "l.csv" not in names


@st.composite
def tet_meshes(draw):
    """Random point sets in 3D, tetrahedralised (flat cells dropped), with a random
    two-material split, sometimes on a coarse lattice (coplanar and cospherical sets)."""
    from scipy.spatial import Delaunay

    n = draw(st.integers(8, 60))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    pts = rng.uniform(0, 1, (n, 3))
    if draw(st.booleans()):
        pts = np.unique(np.round(pts * 3) / 3, axis=0)
    more = np.vstack([np.eye(3), np.zeros((1, 3)), np.ones((1, 3))])  # not coplanar
    if len(pts) < 5 or np.linalg.matrix_rank(pts[1:] - pts[0]) < 3:  # Qhull needs 3D
        pts = np.unique(np.vstack([pts, more]), axis=0)

    def solid(pts):
        cells = Delaunay(pts).simplices
        x = pts[cells]
        e = x[:, 1:] - x[:, :1]
        return cells[np.abs(np.einsum("ij,ij->i", np.cross(e[:, 0], e[:, 1]), e[:, 2])) > 1e-9]

    cells = solid(pts)
    if not len(cells):  # every cell flat: the corners make some solid ones
        pts = np.unique(np.vstack([pts, more]), axis=0)
        cells = solid(pts)
    labels = (pts[cells].mean(axis=1)[:, 0] > draw(st.floats(0.2, 1.2))).astype(np.int64)
    return pts, cells, labels


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    tet_meshes(),
    st.sampled_from(["laplace", "cvt1", "cvt2", "odt1", "odt2"]),
    st.sampled_from(["iso", "quad:5,1,1,0.5,0,2", "expr:exp(x)+y**2+z**4"]),
    st.booleans(),
)
def test_fuzz_tetrahedra(mesh, smoother, metric, free_boundary):
    """Every 3D path (flips, guard, sliver stage, surface sliding) on random meshes: a
    valid mesh of the same volume per material, fixed vertices put, the minimum dihedral
    angle never below the input's, odt1's sweeps never raising the error."""
    pts, cells, labels = mesh
    assert len(cells)  # the strategy always makes a solid mesh (an empty one: below)
    m = odtmesh.Mesh(pts, cells, labels=labels)
    r = odtmesh.smooth(m, smoother, metric, sweeps=3, free_boundary=free_boundary)
    out = odtmesh.Mesh(r.mesh.points, r.mesh.cells, labels=r.mesh.labels)
    assert np.all(out.volumes > 0)
    for k in (0, 1):
        assert abs(out.volumes[out.labels == k].sum() - m.volumes[m.labels == k].sum()) < 1e-12
    if not free_boundary:
        assert np.array_equal(out.points[m.fixed], m.points[m.fixed])
    assert r.records[-1].min_angle >= r.records[0].min_angle - 1e-9
    if smoother == "odt1" and metric != "expr:exp(x)+y**2+z**4":
        e = [x.error for x in r.records if x.stage != "slivers"]
        assert all(b <= a * (1 + 1e-12) + 1e-300 for a, b in zip(e, e[1:]))


@pytest.mark.parametrize("kind", ["triangle", "tetra"])
def test_a_mesh_without_cells_is_refused(tmp_path, kind):
    """What the fuzzers' strategies never make: points and no triangle or tetrahedron.
    The library raises MeshError; the command says so in one line, status 1."""
    dim = 2 if kind == "triangle" else 3
    pts = np.random.default_rng(0).uniform(0, 1, (10, 3))
    with pytest.raises(odtmesh.MeshError, match="no cells"):
        odtmesh.Mesh(pts[:, :dim], np.zeros((0, dim + 1), dtype=np.int64))
    src = tmp_path / "empty.vtu"
    meshio.write(src, meshio.Mesh(pts, [(kind, np.zeros((0, dim + 1), dtype=np.int64))]))
    for cmd in (["smooth"], ["adapt", "-N", "20"]):
        r = CliRunner().invoke(cli, [*cmd, str(src), "-o", str(tmp_path / "o.vtu")])
        assert r.exit_code == 1, r.output
        one_error_line(r.stderr)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["empty.vtu"]


@st.composite
def curved_two_material_meshes(draw):
    """A disc of random centre, radius and resolution inside a square: Delaunay of a
    jittered circle polygon, the square's sides and random fill; cells whose centroid
    is inside the circle are material 1, so the interface is a curved (and sometimes
    jagged) polyline."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    k = draw(st.integers(8, 40))
    r = draw(st.floats(0.15, 0.35))
    c = np.array([draw(st.floats(0.4, 0.6)), draw(st.floats(0.4, 0.6))])
    a = 2 * np.pi * (np.arange(k) + rng.uniform(-0.3, 0.3, k)) / k
    ring = c + r * np.c_[np.cos(a), np.sin(a)]
    side = np.linspace(0, 1, draw(st.integers(4, 15)), endpoint=False)
    box = np.vstack([np.c_[side, 0 * side], np.c_[1 + 0 * side, side],
                     np.c_[1 - side, 1 + 0 * side], np.c_[0 * side, 1 - side]])  # fmt: skip
    inner = c + rng.uniform(-1, 1, (int(0.7 * k), 2)) * r * 0.5
    outer = rng.uniform(0.02, 0.98, (3 * k, 2))
    outer = outer[np.linalg.norm(outer - c, axis=1) > r * 1.25]
    pts = np.vstack([ring, box, inner, outer])
    cells = Delaunay(pts).simplices
    cen = pts[cells].mean(axis=1) - c
    labels = (np.linalg.norm(cen, axis=1) < r * np.cos(np.pi / k) * 0.999).astype(np.int64)
    return pts, cells, labels


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    curved_two_material_meshes(),
    st.sampled_from(["laplace", "cvt1", "odt1", "odt2"]),
    st.sampled_from(["iso", "quad:10,0,1", "expr:exp(2*x)*y^2+x^2"]),
)
def test_fuzz_free_boundary(mesh, smoother, metric):
    """Sliding on curved interfaces and straight sides, with transitions: a valid mesh
    (never an inverted cell) of the same total area whose curve vertices lie on their own
    curves of the geometric model (the jittered circle's gentle bends are curved there,
    its sharp ones corners), the square's sides exactly on their lines, the corners
    fixed, each material's area within the budget, odt1's error never rising."""
    from test_boundary import ON_MODEL, boundary_vertices, material_areas, off_model, on_sides

    from odtmesh.model import build as build_model
    from odtmesh.smoothing.boundary import AREA_TOLERANCE, curves, feature_edges

    pts, cells, labels = mesh
    m = odtmesh.Mesh(pts, cells, labels=labels)
    model, cv = build_model(m), curves(m)
    r = odtmesh.smooth(m, smoother, metric, sweeps=4, free_boundary=True)
    out = r.mesh
    assert np.all(np.asarray(out.volumes) > 0)
    before, after = material_areas(m), material_areas(out)
    assert abs(sum(after.values()) - sum(before.values())) < 1e-12
    for g in before:
        assert abs(after[g] / before[g] - 1) <= AREA_TOLERANCE + 1e-12
    p = np.asarray(out.points)
    curve = np.unique(feature_edges(out))
    # on its own input curve, or on the piece it joined: a transition may take a vertex
    # off the boundary and a later one put it on another piece (never past a corner: the
    # corners stay, checked below); a vertex off every piece fails
    off = off_model(model, p[curve], model.vertex_hint[curve])
    assert np.minimum(off, model.distances(p[curve])).max() <= ON_MODEL
    assert np.all(on_sides(p[boundary_vertices(out)], 0.0, 1.0))
    assert np.array_equal(p[cv.corners], pts[cv.corners])
    if smoother == "odt1" and metric == "iso":
        e = [x.error for x in r.records]
        assert all(b <= a * (1 + 1e-12) + 1e-300 for a, b in zip(e, e[1:]))
