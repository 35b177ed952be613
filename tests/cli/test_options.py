"""Every option of ``odtmesh smooth`` and ``odtmesh adapt`` does what its help says: each
test checks the effect a user relies on (a count, a fixed vertex, an error, a file), not
only the exit status; and a test that fails when an option has no test at all."""

from __future__ import annotations

import csv
import inspect
import itertools
import json
import re
import shutil
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES, is_delaunay, midpoint_error, write_sol
from scipy.spatial import Delaunay

import odtmesh
from odtmesh.adaptation.cycles import COUNT_TOLERANCE
from odtmesh.cli.group import cli

TESTS = Path(__file__).resolve().parents[1]
SQUARE = SAMPLES / "square.vtu"


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], prog_name="odtmesh")


def ok(*args):
    """Run the command line; it must succeed."""
    r = invoke(*args)
    assert r.exit_code == 0, r.output
    return r


def read2d(path):
    """Points (N, 2) and triangles of a written mesh."""
    m = meshio.read(path)
    return np.asarray(m.points)[:, :2], m.cells_dict["triangle"]


def areas(points, cells):
    x = points[cells]
    u, v = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


def angles(points, cells):
    """The three angles of each triangle, in degrees."""
    x = points[cells]
    out = []
    for i in range(3):
        a, b = x[:, (i + 1) % 3] - x[:, i], x[:, (i + 2) % 3] - x[:, i]
        cos = (a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.array(out).T


def lp_error(points, cells, f, p, k=8):
    """||f - f_I||_Lp by the degree-2 three-point rule on k^2 subtriangles of each cell
    (the tests' own quadrature, not odtmesh's)."""
    x = points[cells]
    fv = f(x.reshape(-1, 2)).reshape(-1, 3)
    area = np.abs(areas(points, cells))
    rule = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
    subs = []
    for i in range(k):
        for j in range(k - i):
            subs.append([(i, j), (i + 1, j), (i, j + 1)])
            if i + j < k - 1:
                subs.append([(i + 1, j), (i + 1, j + 1), (i, j + 1)])
    total = np.zeros(len(cells))
    for s in subs:
        corners = np.array([[i / k, j / k, 1 - (i + j) / k] for i, j in s])
        for q in rule:
            b = q @ corners  # barycentric coordinates of the quadrature point
            y = np.einsum("k,mkd->md", b, x)
            total += np.abs(f(y) - fv @ b) ** p / 3
    return float((total * area / len(subs)).sum() ** (1 / p))


# -- every option has a test ----------------------------------------------------------


def option_names(command: str) -> list[str]:
    """The option names of ``odtmesh COMMAND --help`` (the option column of its lines)."""
    text = ok(command, "--help").stdout
    options = text[text.index("\nOptions:\n") :]
    names = []
    for line in options.splitlines():
        m = re.match(r"^  (-\S.*?)(?:\s{2,}|$)", line)  # deeper lines continue a help text
        if m:
            names += re.findall(r"(?<![\w-])--?[A-Za-z][\w-]*", m.group(1))
    return names


def test_every_long_option_appears_in_the_tests():
    """A new option without a test fails here: each long option name of smooth's and
    adapt's help appears as a word in tests/ (this test itself left out)."""
    me = inspect.getsource(test_every_long_option_appears_in_the_tests)
    text = "\n".join(
        p.read_text().replace(me, "") if p.name == Path(__file__).name else p.read_text()
        for p in sorted(TESTS.rglob("*.py"))
    )
    missing = {}
    for command in ("smooth", "adapt"):
        names = [n for n in option_names(command) if n.startswith("--")]
        assert len(names) >= {"smooth": 25, "adapt": 12}[command], names  # the parse works
        assert {"--corner-angle", "--no-transitions", "--hessian-floor"} & set(names)
        for name in names:
            if not re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", text):
                missing.setdefault(command, []).append(name)
    assert not missing, f"options no test uses: {missing}"


# -- output names -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "smoothed", "adapted"),
    [
        ("in.vtu", "in.smoothed.vtu", "in.adapted.vtu"),
        ("my.case.vtu", "my.case.smoothed.vtu", "my.case.adapted.vtu"),
        ("c.vol.gz", "c.smoothed.vol.gz", "c.adapted.vol.gz"),  # a compound suffix
    ],
)
def test_default_output_is_beside_the_input(tmp_path, monkeypatch, name, smoothed, adapted):
    """Without -o: <stem>.smoothed<suffix> (smooth) and <stem>.adapted<suffix> (adapt)
    in the input's directory, not the working directory; the format is the suffix's."""
    d = tmp_path / "meshes"
    d.mkdir()
    src = d / name
    meshio.write(src, meshio.read(SQUARE))
    data = src.read_bytes()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    ok("smooth", src, "--sweeps", 2, "-q")
    ok("adapt", src, "--vertices", 600, "-q")
    assert sorted(p.name for p in d.iterdir()) == sorted([name, smoothed, adapted])
    assert list(elsewhere.iterdir()) == []
    assert src.read_bytes() == data
    s, a = meshio.read(d / smoothed), meshio.read(d / adapted)
    assert len(s.points) == 437 and not np.array_equal(s.points, meshio.read(src).points)
    assert abs(len(a.points) - 600) <= COUNT_TOLERANCE * 600


# -- adapt -----------------------------------------------------------------------------

#: a layer across the square: its Hessian varies (p matters) and is rank one (the floor
#: decides the anisotropy)
LAYER = "exp(-((x-0.5)/0.1)^2)"


def layer(y):
    return np.exp(-(((y[:, 0] - 0.5) / 0.1) ** 2))


def test_adapt_p_targets_the_lp_norm(tmp_path):
    """-p 2 adapts to the L2-optimal metric: a different mesh on the same count, whose
    L2 error is below the L1 target's (and whose L1 error is above it)."""
    errors = {}
    for p in (1, 2):
        out = tmp_path / f"p{p}.vtu"
        r = ok("adapt", SQUARE, "-N", 800, "--metric", "expr:" + LAYER, "-p", p, "-o", out)
        assert f"p = {p}" in r.stderr
        pts, cells = read2d(out)
        assert abs(len(pts) - 800) <= COUNT_TOLERANCE * 800
        assert areas(pts, cells).min() > 0
        errors[p] = (pts, lp_error(pts, cells, layer, 1), lp_error(pts, cells, layer, 2))
    assert errors[1][0].shape != errors[2][0].shape or not np.allclose(errors[1][0], errors[2][0])
    assert errors[2][2] < errors[1][2]  # L2: the p = 2 mesh is better
    assert errors[1][1] < errors[2][1]  # L1: the p = 1 mesh is better


def test_adapt_hessian_floor_bounds_the_anisotropy(tmp_path):
    """The layer's Hessian has one zero eigenvalue, floored to R times the other: the
    cells' aspect (their y extent over their x extent) is about 1/sqrt(R)."""
    aspect = {}
    for floor in (1e-3, 0.3):
        out = tmp_path / f"f{floor}.vtu"
        ok("adapt", SQUARE, "-N", 800, "--metric", "expr:" + LAYER, "--hessian-floor", floor,
           "-o", out, "-q")  # fmt: skip
        pts, cells = read2d(out)
        assert abs(len(pts) - 800) <= COUNT_TOLERANCE * 800
        x = pts[cells]
        ext = x.max(axis=1) - x.min(axis=1)
        aspect[floor] = float(np.median(ext[:, 1] / ext[:, 0]))
        assert 1 / 1.5 < aspect[floor] * np.sqrt(floor) < 1.5, (floor, aspect)
    assert aspect[1e-3] > 10 * aspect[0.3]


def two_colours(tmp_path: Path) -> tuple[Path, np.ndarray, np.ndarray]:
    """The unit square in two halves with a straight interface x = 0.5 whose vertices are
    irregular (so that smoothing would move them), labelled by the integer cell data
    "colour", a name odtmesh does not take for materials by itself."""
    rng = np.random.default_rng(3)
    s = np.linspace(0, 1, 11)
    b = np.unique(np.concatenate([np.c_[s, 0 * s], np.c_[s, 0 * s + 1], np.c_[0 * s, s],
                                  np.c_[0 * s + 1, s]]), axis=0)  # fmt: skip
    iface = np.c_[0.5 + 0 * s[1:-1], s[1:-1] + rng.uniform(-0.03, 0.03, 9)]
    inner = rng.uniform(0.03, 0.97, (150, 2))
    pts = np.vstack([b, iface, inner[np.abs(inner[:, 0] - 0.5) > 0.03]])
    halves = []
    for side in (pts[:, 0] <= 0.5, pts[:, 0] >= 0.5):  # each half on its own: conforming
        idx = np.flatnonzero(side)
        halves.append(idx[Delaunay(pts[idx]).simplices])
    cells = np.vstack(halves)
    a = areas(pts, cells)
    cells[a < 0] = cells[a < 0][:, ::-1]
    cells = cells[np.abs(a) > 1e-12]  # the flat cells along the halves' straight sides
    assert np.abs(areas(pts, cells)).sum() == pytest.approx(1.0, abs=1e-12)
    colour = np.where(pts[cells].mean(axis=1)[:, 0] < 0.5, 1, 2).astype(np.int32)
    src = tmp_path / "colours.vtu"
    meshio.write(src, meshio.Mesh(np.c_[pts, 0 * pts[:, 0]], [("triangle", cells)],
                                  cell_data={"colour": [colour]}))  # fmt: skip
    on = np.flatnonzero(np.isclose(pts[:, 0], 0.5) & (pts[:, 1] > 0) & (pts[:, 1] < 1))
    return src, pts, on


def colour_areas(path) -> tuple[float, float, np.ndarray, np.ndarray]:
    m = meshio.read(path)
    pts, cells = np.asarray(m.points)[:, :2], m.cells_dict["triangle"]
    colour = np.asarray(m.cell_data["colour"][0])
    a = areas(pts, cells)
    assert a.min() > 0
    # the vertices of edges between the colours
    e = np.sort(np.vstack([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
    c3 = np.tile(colour, 3)
    one, two = {tuple(x) for x in e[c3 == 1].tolist()}, {tuple(x) for x in e[c3 == 2].tolist()}
    iface = np.unique(np.array(sorted(one & two)))
    return a[colour == 1].sum(), a[colour == 2].sum(), pts, iface


@pytest.mark.parametrize("command", ["smooth", "adapt"])
def test_material_names_the_materials(tmp_path, command):
    """--material colour: the colours are materials, their interface x = 0.5 stays (smooth:
    its vertices do not move; adapt: new interface vertices lie on it) and each colour
    keeps its area exactly; without it "colour" is data and the interface moves."""
    src, pts, on = two_colours(tmp_path)
    args = ["--sweeps", 5] if command == "smooth" else ["-N", 500]
    ok(command, src, "-o", tmp_path / "plain.vtu", "-q", *args)
    ok(command, src, "-o", tmp_path / "named.vtu", "-q", "--material", "colour", *args)
    a1, a2, p, iface = colour_areas(tmp_path / "named.vtu")
    assert a1 == pytest.approx(0.5, abs=1e-12) and a2 == pytest.approx(0.5, abs=1e-12)
    assert np.all(p[iface, 0] == 0.5)
    b1, _, q, _ = colour_areas(tmp_path / "plain.vtu")
    assert abs(b1 - 0.5) > 1e-4  # the case is real: as data, the colours follow the cells
    if command == "smooth":
        assert np.array_equal(p[on], pts[on])
        assert np.abs(q[on] - pts[on]).max() > 1e-3
        assert np.abs(p - pts).max() > 1e-3  # the rest was smoothed
        assert len(iface) == len(on) + 2  # the same interface vertices, with its two ends
    else:
        assert abs(len(p) - 500) <= COUNT_TOLERANCE * 500
        assert len(iface) > len(on) + 2  # the interface was refined, on x = 0.5


#: the paper's third example with a wider layer (0.02 instead of 0.001: fewer vertices)
PAPER_LAYER = "exp(-((sqrt((x+0.1)^2+(y+0.1)^2)-0.5)/0.02)^2) + 0.5*((x+0.1)^2+(y+0.1)^2)"


def paper_layer(y):
    r = np.sqrt((y[:, 0] + 0.1) ** 2 + (y[:, 1] + 0.1) ** 2)
    return np.exp(-(((r - 0.5) / 0.02) ** 2)) + 0.5 * r**2


def test_adapt_odt2_in_2d(tmp_path):
    """README's example with -s odt2 (the true local L1 error of a known f): on the
    count, a different mesh from odt1's, and an L1 error no larger than odt1's."""
    err, pts = {}, {}
    for smoother in ("odt1", "odt2"):
        out = tmp_path / f"{smoother}.vtu"
        ok("adapt", SQUARE, "--vertices", 600, "--smoother", smoother, "--metric",
           "expr:" + PAPER_LAYER, "-o", out, "-q")  # fmt: skip
        pts[smoother], cells = read2d(out)
        assert abs(len(pts[smoother]) - 600) <= COUNT_TOLERANCE * 600
        assert areas(pts[smoother], cells).min() > 0
        err[smoother] = lp_error(pts[smoother], cells, paper_layer, 1)
    assert pts["odt1"].shape != pts["odt2"].shape or not np.allclose(pts["odt1"], pts["odt2"])
    assert err["odt2"] <= err["odt1"]


def test_adapt_log_jsonl_sweeps_cycles_timings_quiet(tmp_path, monkeypatch):
    """--log FILE.jsonl: one JSON object a line, cycle 0 the input (with version and
    command), then one per cycle (at most --cycles), then "final" with the output's
    counts and error; --no-timings zeroes the seconds; -n 0 makes no moves in the
    cycles; --quiet prints nothing, without it one line per cycle and the summary."""
    from odtmesh.cli.log import ADAPT_COLUMNS

    for sweeps in (0, 3):
        out, log = tmp_path / f"n{sweeps}.vtu", tmp_path / f"n{sweeps}.jsonl"
        extra = ["--no-timings", "--quiet"] if sweeps else []
        args = ["adapt", str(SQUARE), "-N", "700", "--sweeps", str(sweeps), "--cycles", "4",
                "--output", str(out), "--log", str(log), *extra]  # fmt: skip
        monkeypatch.setattr(sys, "argv", ["/somewhere/bin/odtmesh", *args])  # the command's
        r = ok(*args)
        lines = log.read_text().splitlines()
        rs = [json.loads(x) for x in lines]
        assert len(lines) == len(rs) >= 3
        assert rs[0]["stage"] == "input" and rs[0]["cycle"] == 0 and rs[0]["vertices"] == 437
        assert rs[0]["version"] == odtmesh.__version__
        assert rs[0]["command"] == " ".join(["odtmesh", *args])
        assert all("version" not in x for x in rs[1:])
        cycles = [x for x in rs if x["stage"] == "cycle"]
        assert [x["cycle"] for x in cycles] == list(range(1, len(cycles) + 1))
        assert 1 <= len(cycles) <= 4
        assert rs[-1]["stage"] == "final" and rs[-1]["cycle"] == cycles[-1]["cycle"]
        assert len(rs) == len(cycles) + 2
        for x in rs:
            assert set(ADAPT_COLUMNS) <= set(x), set(ADAPT_COLUMNS) - set(x)
        pts, cells = read2d(out)
        assert rs[-1]["vertices"] == len(pts) and rs[-1]["cells"] == len(cells)
        # f = |x|^2: the error by the midpoint rule (exact for a quadratic)
        e = midpoint_error(pts, cells, lambda y: (y**2).sum(axis=1)).sum()
        assert rs[-1]["error"] == pytest.approx(e, rel=1e-9)
        if sweeps:
            assert r.stdout == "" and r.stderr == ""
            assert all(x["seconds"] == 0 for x in rs)
            assert all(x["moved"] > 0 for x in cycles)
        else:
            assert all(x["moved"] == 0 for x in cycles)
            assert sum(x["seconds"] for x in rs) > 0
            said = [ln for ln in r.stderr.splitlines() if ": cycle " in ln]
            assert len(said) == len(cycles)
            (final,) = [ln for ln in r.stderr.splitlines() if ": final " in ln]
            assert f": final {cycles[-1]['cycle']}: {len(pts)} vertices" in final
            assert "stopped:" in " ".join(r.stderr.split())


def test_adapt_metric_from_an_mmg_sol_file(tmp_path):
    """--metric field:FILE.sol: MMG sizes h at the vertices are the Hessian h^-2 I (and
    a tensor file the same tensors): the result is the one with that Hessian as point
    data, the count lands, and the L1-optimal density (h^-1) puts about twice the
    vertices where h is small."""
    m = meshio.read(SQUARE)
    p = np.asarray(m.points)
    h = 0.02 + 0.06 * p[:, 0]
    hess = np.c_[h**-2, 0 * h, h**-2]
    src = tmp_path / "in.vtu"
    meshio.write(src, meshio.Mesh(p, m.cells, point_data={"hessian": hess}))
    write_sol(tmp_path / "sizes.sol", len(p), 2, 1, h)
    write_sol(tmp_path / "tensors.sol", len(p), 2, 3, hess)
    outs = {}
    for name in ("sizes.sol", "tensors.sol", "hessian"):
        spec = f"field:{tmp_path / name}" if name.endswith(".sol") else "field:hessian"
        ok("adapt", src, "-N", 800, "--metric", spec, "-o", tmp_path / f"{name}.vtu", "-q")
        outs[name] = read2d(tmp_path / f"{name}.vtu")
    ref_pts, ref_cells = outs["hessian"]
    for name in ("sizes.sol", "tensors.sol"):
        assert np.array_equal(outs[name][1], ref_cells)
        assert np.allclose(outs[name][0], ref_pts, rtol=0, atol=1e-12)
    pts = outs["sizes.sol"][0]
    assert abs(len(pts) - 800) <= COUNT_TOLERANCE * 800
    left, right = (pts[:, 0] < 0.5).sum(), (pts[:, 0] > 0.5).sum()
    want = np.log(0.05 / 0.02) / np.log(0.08 / 0.05)  # the integrals of 1/h over the halves
    assert abs(left / right / want - 1) < 0.2, (left, right)


def test_adapt_gradation_grades_a_size_jump(tmp_path):
    """--gradation 1.3 on sizes h that jump from 1e-4 (x < 0.1) to 0.1 (the L1-optimal
    metric's sizes, -p 1, from sqrt(h)): the sizes beside the jump may grow by at most
    ln(1.3) per unit of distance (MMG's -hgrad), so the band 0.15 < x < 0.4 gets more
    than 1.5 times the vertices it gets ungraded (about 205 against 113), at the same
    count; the result is the library's ``adapt(mesh, from_values(..., lp=1,
    gradation=1.3))``; a
    gradation of 1 or less is a usage error, one on an expr: metric a data error."""
    m = meshio.read(SQUARE)
    p = np.asarray(m.points)
    h = np.where(p[:, 0] < 0.1, 1e-4, 0.1)
    src = tmp_path / "in.vtu"
    meshio.write(src, meshio.Mesh(p, m.cells, point_data={"hessian": np.c_[h**-2, 0 * h, h**-2]}))
    band = {}
    for extra in ([], ["--gradation", 1.3]):
        out = tmp_path / f"g{len(extra)}.vtu"
        ok("adapt", src, "-N", 1500, "--metric", "field:hessian", *extra, "-o", out, "-q")
        pts, cells = read2d(out)
        assert abs(len(pts) - 1500) <= COUNT_TOLERANCE * 1500
        assert areas(pts, cells).min() > 0
        band[len(extra)] = int(((pts[:, 0] > 0.15) & (pts[:, 0] < 0.4)).sum())
    assert band[2] > 1.5 * band[0], band
    mesh = odtmesh.read(src)
    met = odtmesh.metrics.from_values(mesh, np.c_[h**-2, 0 * h, h**-2], lp=1, gradation=1.3)
    want = odtmesh.adapt(mesh, met, vertices=1500)
    assert np.allclose(np.asarray(want.mesh.points)[:, :2], read2d(tmp_path / "g2.vtu")[0],
                       rtol=0, atol=1e-12)  # fmt: skip
    for bad in (1, 0.5):
        r = invoke("adapt", src, "-N", 1500, "--metric", "field:hessian", "--gradation", bad,
                   "-o", tmp_path / "bad.vtu")  # fmt: skip
        assert r.exit_code == 2 and "--gradation" in r.output and "above 1" in r.output
    r = invoke("adapt", SQUARE, "-N", 300, "--metric", "expr:" + LAYER, "--gradation", 1.3,
               "-o", tmp_path / "bad.vtu")  # fmt: skip
    assert r.exit_code == 1 and r.stderr.startswith("odtmesh: error: a gradation needs")
    assert not (tmp_path / "bad.vtu").exists()


def test_adapt_error_target(tmp_path):
    """--error TOL: the final error (as the log says, and by an independent rule for
    this quadratic f) is at most TOL; half the tolerance takes about twice the vertices
    (the error falls as 1/N in 2D)."""
    f = lambda y: 10 * y[:, 0] ** 2 + y[:, 1] ** 2  # noqa: E731 - quad:20,0,2
    counts = {}
    for tol in (2e-4, 1e-4):
        out, log = tmp_path / f"e{tol}.vtu", tmp_path / f"e{tol}.csv"
        r = ok("adapt", SQUARE, "--metric", "quad:20,0,2", "--error", tol, "-o", out, "--log", log)
        assert "stopped: converged" in " ".join(r.stderr.split())
        with log.open() as fh:
            last = list(csv.DictReader(fh))[-1]
        pts, cells = read2d(out)
        assert float(last["error"]) <= tol
        assert midpoint_error(pts, cells, f).sum() <= tol * (1 + 1e-9)
        counts[tol] = len(pts)
    assert 1.6 < counts[1e-4] / counts[2e-4] < 2.5, counts


def test_adapt_error_target_is_reached_not_stalled_above(tmp_path):
    """A target just below where the mesh settles is reached (the error by the midpoint
    rule, here) and the run says it converged."""
    out = tmp_path / "e.vtu"
    r = ok("adapt", SQUARE, "--metric", "quad:20,0,2", "--error", 4e-4, "-o", out)
    pts, cells = read2d(out)
    err = midpoint_error(pts, cells, lambda y: 10 * y[:, 0] ** 2 + y[:, 1] ** 2).sum()
    assert err <= 4e-4, (len(pts), err)
    assert "stopped: converged" in " ".join(r.stderr.split())


# -- smooth: the boundary --------------------------------------------------------------


def test_corner_angle_170_frees_the_square_corners(tmp_path):
    """The square's corners turn by 90 degrees: corners by default (fixed), not with
    --corner-angle 170, where all but one (one vertex of a closed curve without corners
    stays) may slide, within the area budget."""
    corners = {(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)}
    p0, c0 = read2d(SQUARE)
    idx = [i for i, x in enumerate(p0.tolist()) if tuple(x) in corners]
    assert len(idx) == 4
    moved = {}
    for extra in ([], ["--corner-angle", 170]):
        out = tmp_path / "o.vtu"
        ok("smooth", SQUARE, "-o", out, "-q", "--free-boundary", "--no-transitions", "-n", 5,
           *extra)  # fmt: skip
        p, c = read2d(out)
        moved[bool(extra)] = int((np.abs(p[idx] - p0[idx]).max(axis=1) > 0).sum())
        b = ~np.all((p > 1e-12) & (p < 1 - 1e-12), axis=1)  # on the square's sides
        assert b.sum() == (~np.all((p0 > 0) & (p0 < 1), axis=1)).sum()
        assert abs(areas(p, c).sum() - 1) <= 0.0025
        if not extra:
            assert areas(p, c).sum() == pytest.approx(1.0, abs=1e-12)
    assert moved == {False: 0, True: 3}


def polygon_mesh(tmp_path: Path):
    """A regular 18-gon (the boundary turns by 20 degrees at each of its vertices), each
    side with two more vertices, and a random interior."""
    k = 18
    t = 2 * np.pi * np.arange(k) / k
    v = np.c_[np.cos(t), np.sin(t)]
    ring = np.array(
        [v[i] + s * (v[(i + 1) % k] - v[i]) for i in range(k) for s in (0, 1 / 3, 2 / 3)]
    )
    bends = np.arange(0, 3 * k, 3)
    rng = np.random.default_rng(0)
    r, th = np.sqrt(rng.uniform(0, 0.85**2, 150)), rng.uniform(0, 2 * np.pi, 150)
    pts = np.vstack([ring, np.c_[r * np.cos(th), r * np.sin(th)]])
    cells = Delaunay(pts).simplices
    cells = cells[np.abs(areas(pts, cells)) > 1e-12]  # the flat hull cells along the sides
    src = tmp_path / "polygon.vtu"
    meshio.write(src, meshio.Mesh(np.c_[pts, 0 * pts[:, 0]], [("triangle", cells)]))
    segments = np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)
    return src, pts, bends, np.setdiff1d(np.arange(len(ring)), bends), segments


def test_corner_angle_10_fixes_gentle_bends(tmp_path):
    """The 18-gon's vertices turn by 20 degrees: below the default 30 they slide (all but
    one) and the geometric model makes the polygon one smooth curve, so the vertices
    beside them slide on its cubics, off the polygon; with --corner-angle 10 they are
    corners of the sliding and of the model alike: they stay, and the vertices of the
    straight sides still slide, on the polygon."""
    from test_boundary import ON_MODEL, off_model, on_polyline

    from odtmesh.model import build as build_model

    src, pts, bends, straight, segments = polygon_mesh(tmp_path)
    ring = np.arange(len(bends) + len(straight))
    m = odtmesh.read(src)
    got = {}
    for extra in ([], ["--corner-angle", 10]):
        out = tmp_path / "o.vtu"
        ok("smooth", src, "-o", out, "-q", "--free-boundary", "--no-transitions", "-n", 5,
           *extra)  # fmt: skip
        p, _ = read2d(out)
        d = np.linalg.norm(p - pts, axis=1)
        got[bool(extra)] = (int((d[bends] > 0).sum()), int((d[straight] > 0).sum()))
        model = build_model(m, 10.0 if extra else 30.0)
        assert off_model(model, p[ring], model.vertex_hint[ring]).max() <= ON_MODEL
        off = int((~on_polyline(p[ring], segments)).sum())
        if extra:  # every piece of the model straight: exactly the polygon
            assert off == 0
        else:
            assert off >= len(bends)
    assert got[False][0] >= len(bends) - 2 and got[True][0] == 0
    assert got[True][1] >= len(straight) // 2


def test_no_transitions_keeps_the_boundary_vertices(tmp_path):
    """The paper's second example (f = 10x^2 + y^2, boundary freed): with transitions
    the vertical sides lose vertices into the domain (the cell count changes, the log
    counts them, the error is lower); --no-transitions keeps every boundary vertex and
    the cell count."""
    p0, c0 = read2d(SQUARE)

    def on_sides(p):
        return int((np.isclose(p[:, 0], 0) | np.isclose(p[:, 0], 1)).sum())

    res = {}
    for flag in ("--transitions", "--no-transitions"):
        out, log = tmp_path / f"{flag}.vtu", tmp_path / f"{flag}.csv"
        ok("smooth", SQUARE, "--metric", "quad:20,0,2", "-n", 10, "--free-boundary", flag,
           "-o", out, "--log", log, "-q")  # fmt: skip
        with log.open() as fh:
            rows = list(csv.DictReader(fh))
        p, c = read2d(out)
        assert areas(p, c).min() > 0 and areas(p, c).sum() == pytest.approx(1.0, abs=1e-12)
        left = sum(int(r["left_boundary"]) for r in rows)
        joined = sum(int(r["joined_boundary"]) for r in rows)
        res[flag] = (len(c), on_sides(p), left, joined, float(rows[-1]["error"]))
    n_with, sides_with, left, joined, err_with = res["--transitions"]
    assert res["--no-transitions"][:4] == (len(c0), on_sides(p0), 0, 0)
    assert left > joined and n_with != len(c0) and sides_with < on_sides(p0) - 5
    assert err_with < res["--no-transitions"][4]


# -- smooth: f and the moves -----------------------------------------------------------


def test_lp_scales_the_hessian_towards_the_unscaled_one(tmp_path):
    """--lp p moves by det(H)^(-1/(2p+n)) H: a different step from the unscaled Hessian,
    closer to it the larger p (one sweep, no flips: the moves alone)."""
    spec = "expr:exp(3*x)+y^2"  # H = diag(9 exp(3x), 2): det varies across the square
    base = tmp_path / "base.vtu"
    ok("smooth", SQUARE, "--metric", spec, "-n", 1, "--no-swap", "-o", base, "-q")
    p_base = read2d(base)[0]
    dist = []
    for p in (1, 2, 4, 16, 256):
        out = tmp_path / f"lp{p}.vtu"
        ok("smooth", SQUARE, "--metric", spec, "-n", 1, "--no-swap", "--lp", p, "-o", out, "-q")
        dist.append(float(np.abs(read2d(out)[0] - p_base).max()))
    assert dist[0] > 1e-4
    assert all(b < a for a, b in zip(dist, dist[1:])), dist
    assert dist[-1] < 1e-2 * dist[0]


def test_hessian_floor_of_smooth_rounds_the_cells(tmp_path):
    """--hessian-floor 0.3 makes the layer's floored Hessian nearly isotropic: the cells
    are far less stretched along the layer than with the default 0.001."""
    aspect = {}
    for extra in ([], ["--hessian-floor", 0.3]):
        out = tmp_path / "o.vtu"
        ok("smooth", SQUARE, "--metric", "expr:" + LAYER, "-n", 10, "-o", out, "-q", *extra)
        pts, cells = read2d(out)
        x = pts[cells]
        ext = x.max(axis=1) - x.min(axis=1)
        aspect[bool(extra)] = float(np.median(ext[:, 1] / ext[:, 0]))
    assert aspect[True] < 0.75 * aspect[False]


def triangle_quality_mesh(tmp_path: Path) -> tuple[Path, float]:
    import triangle

    sq = {"vertices": np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),
          "segments": np.array([[0, 1], [1, 2], [2, 3], [3, 0]])}  # fmt: skip
    t = triangle.triangulate(sq, "pq20a0.004")
    src = tmp_path / "quality.vtu"
    pts = t["vertices"]
    meshio.write(src, meshio.Mesh(np.c_[pts, 0 * pts[:, 0]], [("triangle", t["triangles"])]))
    return src, float(angles(pts, t["triangles"]).min())


def test_guard_keeps_the_smallest_angle(tmp_path):
    """On a Triangle quality mesh (smallest angle above 20 degrees) the guarded run
    (--guard, the default) keeps the input's smallest angle; --no-guard loses it."""
    src, before = triangle_quality_mesh(tmp_path)
    assert before > 20
    got = {}
    for flag in ("--guard", "--no-guard"):
        out = tmp_path / f"{flag}.vtu"
        ok("smooth", src, "-o", out, "-q", flag)
        got[flag] = float(angles(*read2d(out)).min())
    assert got["--guard"] >= before - 1e-9
    assert got["--no-guard"] < before - 1


def test_density_weights_the_centroids(tmp_path):
    """cvt2 --density: a constant density is cvt1 (the weights cancel), a density
    growing with x pulls the vertices towards large x."""
    m = meshio.read(SQUARE)
    p = np.asarray(m.points)
    src = tmp_path / "rho.vtu"
    meshio.write(src, meshio.Mesh(p, m.cells, point_data={"rho": np.full(len(p), 3.0)}))
    out = {}
    for name, extra in (("cvt1", ["-s", "cvt1"]),
                        ("const", ["-s", "cvt2", "--density", "field:rho"]),
                        ("grow", ["-s", "cvt2", "--density", "expr:exp(6*x)"])):  # fmt: skip
        ok("smooth", src, "-o", tmp_path / f"{name}.vtu", "-q", "-n", 5, *extra)
        out[name] = read2d(tmp_path / f"{name}.vtu")[0]
    assert np.allclose(out["const"], out["cvt1"], rtol=0, atol=1e-12)
    assert out["grow"][:, 0].mean() > out["cvt1"][:, 0].mean() + 0.01
    assert (out["grow"][:, 0] > 0.5).sum() > (out["cvt1"][:, 0] > 0.5).sum()


def test_swap_makes_the_mesh_delaunay_and_no_swap_keeps_the_cells(tmp_path):
    p0, c0 = read2d(SQUARE)
    res = {}
    for flag in ("--swap", "--no-swap"):
        out, log = tmp_path / f"{flag}.vtu", tmp_path / f"{flag}.csv"
        ok("smooth", SQUARE, "-o", out, "-q", "--log", log, flag)
        with log.open() as fh:
            flips = sum(int(r["flips"]) for r in csv.DictReader(fh))
        res[flag] = (*read2d(out), flips)
    p, c, flips = res["--swap"]
    assert flips > 0 and is_delaunay(p, c)
    p, c, flips = res["--no-swap"]
    assert flips == 0 and np.array_equal(c, c0) and not np.array_equal(p, p0)
    assert not is_delaunay(p, c)  # the moves alone leave edges to swap


def small_dihedral_cells(points, cells, below=10.0) -> int:
    """Cells with a dihedral angle below ``below`` degrees, from their face normals."""
    x = points[cells]
    low = np.full(len(cells), 180.0)
    for a, b in itertools.combinations(range(4), 2):
        c, d = (k for k in range(4) if k not in (a, b))
        e = x[:, b] - x[:, a]
        n1, n2 = np.cross(e, x[:, c] - x[:, a]), np.cross(e, x[:, d] - x[:, a])
        cos = (n1 * n2).sum(1) / np.linalg.norm(n1, axis=1) / np.linalg.norm(n2, axis=1)
        low = np.minimum(low, np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return int((low < below).sum())


def test_no_slivers_skips_the_sliver_stage(tmp_path):
    """A random Delaunay cube is full of slivers: by default (--slivers for tetrahedra)
    the stage after the sweeps removes some (its log row "slivers"); --no-slivers leaves
    the mesh as the sweeps made it."""
    rng = np.random.default_rng(0)
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=3)))
    pts = np.vstack([corners, rng.uniform(0.05, 0.95, (150, 3))])
    src = tmp_path / "cube.vtu"
    meshio.write(src, meshio.Mesh(pts, [("tetra", Delaunay(pts).simplices)]))
    res = {}
    for flag in ("--slivers", "--no-slivers"):
        out, log = tmp_path / f"{flag}.vtu", tmp_path / f"{flag}.jsonl"
        ok("smooth", src, "-o", out, "-q", "-n", 2, "--log", log, flag)
        rows = [json.loads(x) for x in log.read_text().splitlines()]
        m = meshio.read(out)
        res[flag] = (rows, small_dihedral_cells(np.asarray(m.points), m.cells_dict["tetra"]))
    rows, small = res["--slivers"]
    assert rows[-1]["stage"] == "slivers" and rows[-2]["stage"] == "sweep"
    assert small == rows[-1]["small_angles"] < rows[-2]["small_angles"]
    rows_off, small_off = res["--no-slivers"]
    assert [r["stage"] for r in rows_off] == ["input", "sweep", "sweep"]
    assert small_off == rows_off[-1]["small_angles"] == rows[-2]["small_angles"] > small


#: the paper's layer about the circle, without the quadratic (odt1's moves raise its error)
RING = "exp(-((sqrt((x+0.1)^2+(y+0.1)^2)-0.5)/0.02)^2)"


def test_line_search_never_raises_the_error(tmp_path):
    """-s odt2 --line-search with a known f (a layer of width 0.02): each move lowers its
    star's true error, so without flips the error never rises, where odt1's moves (for
    the patch-averaged Hessian) raise it in some sweep; the flag is what odt2 does with
    an expr: metric anyway, and it is refused where there is no f to search."""
    spec = "expr:" + RING
    errs = {}
    for name, extra in (("odt1", ["-s", "odt1"]), ("search", ["-s", "odt2", "--line-search"]),
                        ("odt2", ["-s", "odt2"])):  # fmt: skip
        out, log = tmp_path / f"{name}.vtu", tmp_path / f"{name}.csv"
        ok("smooth", SQUARE, "--metric", spec, "-n", 10, "--no-swap", "-o", out, "--log", log,
           "-q", *extra)  # fmt: skip
        with log.open() as fh:
            errs[name] = [float(r["error"]) for r in csv.DictReader(fh)]
    e = errs["search"]
    assert all(b <= a for a, b in zip(e, e[1:])), e
    assert any(b > a for a, b in zip(errs["odt1"], errs["odt1"][1:]))  # the case is real
    assert e[-1] < errs["odt1"][-1]
    assert (tmp_path / "search.vtu").read_bytes() == (tmp_path / "odt2.vtu").read_bytes()
    for extra in (["--metric", "quad:1,0,1", "-s", "odt2"], ["--metric", spec, "-s", "odt1"]):
        r = invoke("smooth", SQUARE, "-o", tmp_path / "x.vtu", "--line-search", *extra)
        assert r.exit_code == 1 and "line search needs -s odt2 and an expr:" in r.stderr
    assert not (tmp_path / "x.vtu").exists()


# -- partition and plot ----------------------------------------------------------------


def gmsh_box(path: Path) -> None:
    """A gmsh 4.1 cube: one physical volume, each face its own physical surface."""
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("box")
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [1], 1, "solid")
        for _, s in gmsh.model.getEntities(2):
            gmsh.model.addPhysicalGroup(2, [s], 100 + s, f"face{s}")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.model.mesh.generate(3)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def test_partition_of_a_3d_gmsh_file_keeps_boundary_triangles_and_tags(tmp_path):
    """partition without -o: box.pvtu and box/box_<k>.vtu beside the input; the pieces
    hold every tetrahedron once and every boundary triangle once, with its physical
    tag, in the piece of a tetrahedron it bounds."""
    src = tmp_path / "box.msh"
    gmsh_box(src)
    data = src.read_bytes()
    r = ok("partition", src, "-n", 3)
    assert "3 pieces" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box", "box.msh", "box.pvtu"]
    assert sorted(p.name for p in (tmp_path / "box").iterdir()) == [
        f"box_{k}.vtu" for k in range(3)
    ]
    assert src.read_bytes() == data
    a = meshio.read(src)
    want = {}
    for blk, tag in zip(a.cells, a.cell_data["gmsh:physical"]):
        if blk.type == "triangle":
            want.update({tuple(sorted(t)): int(g) for t, g in zip(blk.data.tolist(), tag)})
    assert len(want) == sum(len(b.data) for b in a.cells if b.type == "triangle")
    assert set(want.values()) == {101, 102, 103, 104, 105, 106}
    got, tets = {}, []
    for k in range(3):
        piece = meshio.read(tmp_path / "box" / f"box_{k}.vtu")
        gid = np.asarray(piece.point_data["GlobalPointIds"])
        assert np.allclose(piece.points, a.points[gid])
        faces = set()
        for blk, tag in zip(piece.cells, piece.cell_data["gmsh:physical"]):
            if blk.type == "tetra":
                tets += [tuple(sorted(t)) for t in gid[blk.data].tolist()]
                for t in gid[blk.data].tolist():
                    faces |= {tuple(sorted(f)) for f in itertools.combinations(t, 3)}
                assert set(np.asarray(tag).tolist()) == {1}
        for blk, tag in zip(piece.cells, piece.cell_data["gmsh:physical"]):
            if blk.type == "triangle":
                for t, g in zip(gid[blk.data].tolist(), np.asarray(tag).tolist()):
                    key = tuple(sorted(t))
                    assert key not in got, "a boundary triangle in two pieces"
                    assert key in faces, "a boundary triangle away from its tetrahedron"
                    got[key] = int(g)
    assert got == want
    a_tets = [tuple(sorted(t)) for b in a.cells if b.type == "tetra" for t in b.data.tolist()]
    assert sorted(tets) == sorted(a_tets)


def spy_on_pictures(monkeypatch) -> list:
    """What each saved figure draws: per axes, its lines (label, x, y), legend, y scale."""
    import matplotlib.figure

    seen = []
    save = matplotlib.figure.Figure.savefig

    def savefig(self, *a, **k):
        axes = []
        for ax in self.axes:
            lines = [(ln.get_label(), list(ln.get_xdata()), list(ln.get_ydata()))
                     for ln in ax.get_lines()]  # fmt: skip
            legend = [t.get_text() for t in ax.get_legend().get_texts()] if ax.get_legend() else []
            axes.append((lines, legend, ax.get_yscale()))
        seen.append(axes)
        return save(self, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return seen


def test_plot_draws_each_log(tmp_path, monkeypatch):
    """plot --log A --log B: one curve per log, labelled by its name, its points the
    logs' (sweep, error) rows, on a log scale; a CSV and a JSON Lines log alike."""
    logs = {"odt1": tmp_path / "odt1.csv", "laplace": tmp_path / "laplace.jsonl"}
    for smoother, log in logs.items():
        ok("smooth", SQUARE, "-s", smoother, "-n", 4, "-o", tmp_path / f"{smoother}.vtu",
           "--log", log, "-q")  # fmt: skip
    seen = spy_on_pictures(monkeypatch)
    png = tmp_path / "p.png"
    ok("plot", tmp_path / "odt1.vtu", "-o", png, "--log", logs["odt1"], "--log", logs["laplace"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (curves,) = [ax for ax in seen[-1] if ax[0]]
    lines, legend, scale = curves
    assert legend == ["odt1", "laplace"] and scale == "log"
    with logs["odt1"].open() as fh:
        rows = {"odt1": [(int(r["sweep"]), float(r["error"])) for r in csv.DictReader(fh)]}
    rows["laplace"] = [(r["sweep"], r["error"]) for r in map(json.loads,
                       logs["laplace"].read_text().splitlines())]  # fmt: skip
    for label, xs, ys in lines:
        assert list(zip(map(int, xs), map(float, ys))) == rows[label]
    assert rows["odt1"][-1][1] < rows["laplace"][-1][1]  # two different curves
    one = tmp_path / "one.png"
    ok("plot", tmp_path / "odt1.vtu", "-o", one, "--log", logs["odt1"])
    assert [ax for ax in seen[-1] if ax[0]][0][1] == ["odt1"]


def test_plot_draws_an_adapt_log(tmp_path):
    """An adapt log (one row per cycle, then the closing stage's) is drawn against the
    cycle: its errors as the log holds them."""
    from odtmesh.cli.plots import read_log

    out, log = tmp_path / "a.vtu", tmp_path / "a.csv"
    ok("adapt", SQUARE, "-N", 600, "-o", out, "--log", log, "-q")
    r = invoke("plot", out, "-o", tmp_path / "a.png", "--log", log)
    assert r.exit_code == 0, r.stderr
    with log.open() as fh:
        rows = list(csv.DictReader(fh))
    got = read_log(log)
    assert [g["step"] for g in got] == [int(r["cycle"]) for r in rows]
    assert [g["error"] for g in got] == [float(r["error"]) for r in rows]
    assert {g["kind"] for g in got} == {"cycle"}


def test_smooth_output_dir_and_long_names(tmp_path):
    """--output-dir DIR with the long option names: each output under the input's
    name in DIR, smoothed by the named smoother and sweep count."""
    src = tmp_path / "in.vtu"
    shutil.copy(SQUARE, src)
    d = tmp_path / "out"
    d.mkdir()
    ok("smooth", src, "--output-dir", d, "--smoother", "laplace", "--sweeps", 1, "--quiet",
       "--log", d / "{stem}.csv", "--no-timings")  # fmt: skip
    assert sorted(p.name for p in d.iterdir()) == ["in.csv", "in.vtu"]
    with (d / "in.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["sweep"] for r in rows] == ["0", "1"] and all(float(r["seconds"]) == 0 for r in rows)
    ref = odtmesh.smooth(odtmesh.read(src), "laplace", sweeps=1).mesh
    assert np.array_equal(read2d(d / "in.vtu")[0], np.asarray(ref.points))
