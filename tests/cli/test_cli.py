"""The command line: outputs, logs, terminal behaviour, and bad input refused cleanly."""

from __future__ import annotations

import csv
import errno
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES, paper_square

import odtmesh
from odtmesh.cli.group import cli
from odtmesh.parallel import launcher


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture
def square(tmp_path):
    src = tmp_path / "square.vtu"
    shutil.copy(SAMPLES / "square.vtu", src)
    return src


def test_default_output_beside_input_and_summary(square):
    r = invoke("smooth", square)
    assert r.exit_code == 0, r.stderr
    out = square.with_name("square.smoothed.vtu")
    assert out.exists()
    assert r.stdout == ""
    assert "error Q(T, f, 1)" in r.stderr and "sweep 10/10" in r.stderr


def test_quiet_prints_nothing(square, tmp_path):
    r = invoke("smooth", square, "-o", tmp_path / "o.vtu", "--quiet")
    assert r.exit_code == 0 and r.stdout == "" and r.stderr == ""


@pytest.mark.parametrize("suffix", [".csv", ".jsonl"])
def test_log_rows(square, tmp_path, suffix):
    log = tmp_path / f"log{suffix}"
    r = invoke("smooth", square, "-o", tmp_path / "o.vtu", "-n", "4", "--log", log, "-q")
    assert r.exit_code == 0, r.stderr
    if suffix == ".csv":
        with log.open() as fh:
            rows = list(csv.DictReader(fh))
    else:
        rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert [int(x["sweep"]) for x in rows] == [0, 1, 2, 3, 4]
    for key in ("sweep", "error", "moved", "flips", "min_angle", "max_angle", "seconds"):
        assert key in rows[0]
    err = [float(x["error"]) for x in rows]
    assert all(b <= a for a, b in zip(err, err[1:]))
    assert int(rows[0]["moved"]) == 0 and int(rows[1]["moved"]) > 0


@pytest.fixture
def square_with_data(tmp_path):
    """The sample square with a point field u = x + 2y and a (float, so no material)
    cell field w = row + 0.5."""
    m = meshio.read(SAMPLES / "square.vtu")
    tri = m.cells_dict["triangle"]
    src = tmp_path / "data.vtu"
    meshio.write(src, meshio.Mesh(m.points, [("triangle", tri)],
                                  point_data={"u": m.points[:, 0] + 2 * m.points[:, 1]},
                                  cell_data={"w": [np.arange(len(tri)) + 0.5]}))  # fmt: skip
    return src


def _areas(points, tri):
    x = points[tri]
    return 0.5 * ((x[:, 1, 0] - x[:, 0, 0]) * (x[:, 2, 1] - x[:, 0, 1])
                  - (x[:, 1, 1] - x[:, 0, 1]) * (x[:, 2, 0] - x[:, 0, 0]))  # fmt: skip


# which formats hold point and cell data (meshio's writers; .msh: odtmesh's own, below)
HOLDS_DATA = {".vtk": True, ".msh": True, ".mesh": False, ".obj": False, ".off": False}


@pytest.mark.parametrize("suffix", list(HOLDS_DATA))
def test_output_format_follows_suffix(square_with_data, tmp_path, suffix):
    """Each suffix's output, read back by meshio, is the library's smoothing result
    (odtmesh.smooth with the same options): the same points (2D, z = 0), the same
    triangles, the boundary as it was; the input's point and cell data where the format
    holds them, and a warning naming them where it does not."""
    src = square_with_data
    a = meshio.read(src)
    ref = odtmesh.smooth(odtmesh.read(src), sweeps=1)
    out = tmp_path / f"o{suffix}"
    r = invoke("smooth", src, "-o", out, "-n", "1")
    assert r.exit_code == 0, r.stderr
    b = meshio.read(out)
    assert b.points.shape == (437, 3) and np.all(b.points[:, 2] == 0)
    assert np.array_equal(b.points[:, :2], np.asarray(ref.mesh.points))
    assert [c.type for c in b.cells] == ["triangle"]
    assert np.array_equal(b.cells[0].data, np.asarray(ref.mesh.cells))
    # independent of the library: the square's boundary did not move, the rest did, and
    # the triangles tile the unit square, none inverted
    on_boundary = np.any((a.points[:, :2] == 0) | (a.points[:, :2] == 1), axis=1)
    assert np.array_equal(b.points[on_boundary], a.points[on_boundary])
    assert np.any(b.points[~on_boundary] != a.points[~on_boundary], axis=1).sum() > 300
    areas = _areas(b.points, b.cells[0].data)
    assert areas.min() > 0 and areas.sum() == pytest.approx(1.0, rel=1e-12)
    if HOLDS_DATA[suffix]:
        assert np.array_equal(b.point_data["u"], a.point_data["u"])
        # 2D flips keep the cells' rows: each row keeps its own value
        assert len(b.cell_data["w"]) == 1
        assert np.array_equal(b.cell_data["w"][0], a.cell_data["w"][0])
        assert "warning" not in r.stderr
    elif HOLDS_DATA[suffix] is False:
        assert "u" not in b.point_data and "w" not in b.cell_data
        assert (f"odtmesh: warning: {out}: the format cannot hold the point data u; "
                "cell data w: left out") in r.stderr  # fmt: skip


def test_msh_from_another_format_keeps_point_and_cell_data(square_with_data, tmp_path):
    """gmsh's format holds point and cell data ($NodeData, $ElementData; odtmesh reads
    and writes them for a gmsh input): a .vtu's fields reach a .msh output too."""
    out = tmp_path / "o.msh"
    r = invoke("smooth", square_with_data, "-o", out, "-n", "1")
    assert r.exit_code == 0, r.stderr
    a, b = meshio.read(square_with_data), meshio.read(out)
    assert "warning" not in r.stderr
    assert np.array_equal(b.point_data["u"], a.point_data["u"])
    assert np.array_equal(np.concatenate(b.cell_data["w"]), a.cell_data["w"][0])


def test_help_lists_smoothers_and_exit_codes():
    r = invoke("smooth", "--help")
    assert r.exit_code == 0
    for word in ("laplace", "cvt1", "cvt2", "odt1", "(17)", "Exit status", "--metric"):
        assert word in r.stdout
    assert invoke("--version").stdout.startswith("odtmesh, version")


def test_version_answers_before_the_heavy_imports():
    code = (
        "import sys; from odtmesh.__main__ import main; main(['--version']); "
        "print(sorted(m for m in ('numpy', 'numba', 'meshio', 'odtmesh.cli') if m in sys.modules))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    line, loaded = p.stdout.splitlines()
    assert line == invoke("--version").stdout.strip()
    assert loaded == "[]"


def test_a_serial_run_imports_neither_the_mpi_driver_nor_a_progress_bar(square, tmp_path):
    """A smoothing run of one file, not under mpiexec and not on a terminal, never imports
    the parallel driver and its partitioned files, nor rich's progress bar (start-up)."""
    code = (
        "import sys; from odtmesh.__main__ import main\n"
        "try: main(sys.argv[1:])\n"
        "except SystemExit as e: assert not e.code\n"
        "print(sorted(m for m in ('odtmesh.parallel.smooth', 'odtmesh.parallel.partition',"
        " 'rich.progress', 'mpi4py') if m in sys.modules))"
    )
    out = tmp_path / "o.vtu"
    args = ["smooth", str(square), "-o", str(out), "-n", "2"]
    env = {k: v for k, v in os.environ.items() if k not in launcher.LAUNCHER_VARIABLES}
    p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                       check=True, env=env)  # fmt: skip
    assert p.stdout.splitlines()[-1] == "[]"
    assert out.exists()


def test_console_script_runs(square, tmp_path):
    out = tmp_path / "o.vtu"
    p = subprocess.run(
        [sys.executable, "-m", "odtmesh", "smooth", str(square), "-o", str(out), "-n", "2"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert p.returncode == 0, p.stderr
    assert "sweep 2/2" in p.stderr and out.exists()


# -- bad input: one clear line, the right exit status, nothing written, input untouched --


def write_mesh(path, points, cells, **kw):
    meshio.write(path, meshio.Mesh(points, cells, **kw))
    return path


def bad_inputs(tmp_path):
    pts, tri = paper_square(0, per_side=6, interior=15)
    p3 = np.c_[pts, np.zeros(len(pts))]
    cases = {}
    cases["missing"] = tmp_path / "missing.vtu"
    (tmp_path / "empty.vtu").write_bytes(b"")
    cases["empty"] = tmp_path / "empty.vtu"
    (tmp_path / "garbage.vtu").write_bytes(b"\x00\x01 this is not a mesh \xff" * 20)
    cases["garbage"] = tmp_path / "garbage.vtu"
    good = write_mesh(tmp_path / "good.vtu", p3, [("triangle", tri)])
    (tmp_path / "truncated.vtu").write_bytes(good.read_bytes()[:400])
    cases["truncated"] = tmp_path / "truncated.vtu"
    (tmp_path / "x.unknownext").write_bytes(good.read_bytes())
    cases["unknown extension"] = tmp_path / "x.unknownext"
    (tmp_path / "garbage.msh").write_text("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\nbroken\n")
    cases["garbage gmsh"] = tmp_path / "garbage.msh"
    cases["no triangles"] = write_mesh(
        tmp_path / "lines.vtu", p3, [("line", np.array([[0, 1], [1, 2]]))]
    )
    nan = p3.copy()
    nan[20, 0] = np.nan
    cases["nan"] = write_mesh(tmp_path / "nan.vtu", nan, [("triangle", tri)])
    inf = p3.copy()
    inf[21, 1] = np.inf
    cases["inf"] = write_mesh(tmp_path / "inf.vtu", inf, [("triangle", tri)])
    bent = p3.copy()
    bent[22, 2] = 0.1
    cases["non-planar"] = write_mesh(tmp_path / "bent.vtu", bent, [("triangle", tri)])
    dup = np.vstack([p3, p3[22]])
    tri_dup = tri.copy()
    tri_dup[tri_dup == 22] = len(p3)
    tri_dup = (
        np.vstack([tri_dup, tri[tri[:, 0] == 22][:1]])
        if (tri[:, 0] == 22).any()
        else np.vstack([tri_dup, [[22, 0, 1]]])
    )
    cases["duplicate points"] = write_mesh(tmp_path / "dup.vtu", dup, [("triangle", tri_dup)])
    degen = np.vstack([p3, [[2.0, 0.0, 0.0], [3.0, 0.0, 0.0], [4.0, 0.0, 0.0]]])
    n = len(p3)
    cases["degenerate"] = write_mesh(
        tmp_path / "degen.vtu", degen, [("triangle", np.vstack([tri, [[n, n + 1, n + 2]]]))]
    )
    cases["overlapping"] = write_mesh(
        tmp_path / "overlap.vtu",
        np.vstack([p3, [[0.5, 0.05, 0.0]]]),
        [("triangle", np.vstack([tri, [[tri[0, 0], tri[0, 1], n]]]))],
    )
    cases["non-manifold"] = write_mesh(
        tmp_path / "nonman.vtu",
        np.vstack([p3, [[0.5, 0.5, 0], [0.5, -0.5, 0]]]),
        [
            (
                "triangle",
                np.vstack(
                    [tri, [[tri[0, 0], tri[0, 1], len(p3)]], [[tri[0, 1], tri[0, 0], len(p3) + 1]]]
                ),
            )
        ],
    )
    cases["index out of range"] = write_mesh(
        tmp_path / "oob.vtu", p3, [("triangle", np.vstack([tri, [[0, 1, 10**6]]]))]
    )
    return cases


def test_bad_inputs_refused_cleanly(tmp_path):
    cases = bad_inputs(tmp_path)
    for name, path in cases.items():
        before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
        r = invoke("smooth", path, "-o", tmp_path / "out.vtu")
        assert r.exit_code == 1, (name, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("odtmesh: error: "), (name, r.stderr)
        assert "Traceback" not in r.stderr
        after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
        assert after == before, name


@pytest.mark.parametrize(
    "args",
    [
        ["-s", "nope"],
        ["-n", "-1"],
        ["-n", "two"],
        ["--metric", "quad:1,2"],
        ["--metric", "quad:1,x,2"],
        ["--metric", "quad:1,2,1"],
        ["--metric", "quad:-1,0,-1"],
        ["--metric", "__import__('os')"],
        ["--metric", "nope:1"],
        ["-o", "out.unknownext"],
        ["--log", "log.txt"],
        ["--bogus"],
    ],
)
def test_usage_errors_exit_2(square, args, tmp_path):
    digest = hashlib.sha256(square.read_bytes()).hexdigest()
    args = [str(tmp_path / a) if a.startswith(("out.", "log.")) else a for a in args]
    r = invoke("smooth", square, *args)
    assert r.exit_code == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert hashlib.sha256(square.read_bytes()).hexdigest() == digest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["square.vtu"]


def test_output_cannot_overwrite_input(square):
    r = invoke("smooth", square, "-o", square)
    assert r.exit_code == 2 and "overwrite" in r.stderr


def _files(folder):
    """Every entry under ``folder`` (hidden ones too): relative path -> bytes (None for
    a directory)."""
    return {str(f.relative_to(folder)): None if f.is_dir() else f.read_bytes()
            for f in sorted(folder.rglob("*"))}  # fmt: skip


def test_unwritable_output(square, tmp_path, monkeypatch):
    """An output that cannot be written is a data error: exit 1 and one line naming the
    path, the input untouched, and nothing left behind (no partial file, no temporary
    file or directory); an existing file at the output path keeps its bytes. Root
    passes permission checks (these tests may run as root), so the failures checked for
    everyone are ones root meets too: a missing directory, a parent that is a regular
    file, a disk that fills half way through the write; a read-only directory refuses
    only where permissions apply (as root the whole mesh is written there instead)."""

    def refused(out, reason):
        before = _files(tmp_path)
        r = invoke("smooth", square, "-o", out, "-q")
        assert r.exit_code == 1, r.stderr
        assert r.stdout == ""
        assert r.stderr.splitlines() == [f"odtmesh: error: cannot write '{out}': {reason}"]
        assert _files(tmp_path) == before  # the input and everything else as they were

    refused(tmp_path / "no" / "such" / "dir.vtu",
            f"directory '{tmp_path / 'no' / 'such'}' does not exist")  # fmt: skip
    (tmp_path / "plain").write_text("a regular file\n")
    refused(tmp_path / "plain" / "o.vtu", f"directory '{tmp_path / 'plain'}' does not exist")
    # a full disk half way through the writer: the previous output stays whole
    old = tmp_path / "o.vtu"
    old.write_bytes(b"the previous output\n")

    def half_then_full(path, *args, **kwargs):
        Path(path).write_bytes(b"<?xml version")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with monkeypatch.context() as m:
        m.setattr(meshio, "write", half_then_full)
        refused(old, os.strerror(errno.ENOSPC))
    assert old.read_bytes() == b"the previous output\n"

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.geteuid() != 0:
            refused(ro / "o.vtu", "Permission denied")
        else:  # root writes anyway: the whole mesh, under its own name alone
            r = invoke("smooth", square, "-o", ro / "o.vtu", "-q")
            assert r.exit_code == 0, r.stderr
            assert sorted(f.name for f in ro.iterdir()) == ["o.vtu"]
            ref = odtmesh.smooth(odtmesh.read(square))
            assert np.array_equal(meshio.read(ro / "o.vtu").points[:, :2],
                                  np.asarray(ref.mesh.points))  # fmt: skip
    finally:
        ro.chmod(0o700)


def test_an_output_name_near_the_length_limit_is_written(square, tmp_path):
    """A file name of 250 characters is a valid name (NAME_MAX is 255; meshio writes it)."""
    out = tmp_path / ("a" * 246 + ".vtu")
    r = invoke("smooth", square, "-o", out, "-q")
    assert r.exit_code == 0, r.stderr
    assert len(meshio.read(out).points) == 437


def test_metric_dimension_mismatch_is_a_data_error(square):
    r = invoke("smooth", square, "--metric", "quad:1,0,1,0,0,1")
    assert r.exit_code == 1 and "2D" in r.stderr


def test_same_command_twice_gives_identical_mesh(square, tmp_path):
    a, b = tmp_path / "a.vtu", tmp_path / "b.vtu"
    invoke("smooth", square, "-o", a, "-q")
    invoke("smooth", square, "-o", b, "-q")
    assert a.read_bytes() == b.read_bytes()


def test_partition_and_merge_in_this_process(tmp_path):
    """``partition`` then ``merge`` through the command objects (not a console script,
    which may run another checkout): the sample comes back point for point."""
    index, out = tmp_path / "parts.pvtu", tmp_path / "merged.vtu"
    r = CliRunner().invoke(cli, ["partition", str(SAMPLES / "square.vtu"), "-n", "2",
                                 "-o", str(index)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "2 pieces" in r.stderr
    r = CliRunner().invoke(cli, ["merge", str(index), "-o", str(out)])
    assert r.exit_code == 0, r.output
    a, b = meshio.read(SAMPLES / "square.vtu"), meshio.read(out)
    assert np.array_equal(np.asarray(a.points), np.asarray(b.points))
