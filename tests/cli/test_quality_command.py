"""odtmesh quality: errors against independent evaluations, geometry and counts exact."""

from __future__ import annotations

import json

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES, paper_square
from scipy.optimize import minimize

from odtmesh.assessment.report import assess
from odtmesh.cli.group import cli
from odtmesh.metrics.expr import Function
from odtmesh.metrics.tensors import parse_metric

LAYER = "exp(-((sqrt((x+0.1)**2+(y+0.1)**2)-0.5)/0.05)**2)+0.5*((x+0.1)**2+(y+0.1)**2)"


def run_json(*args):
    r = CliRunner().invoke(cli, ["quality", *map(str, args), "--json"])
    assert r.exit_code == 0, r.stderr
    return json.loads(r.stdout)


def fine_reference(points, cells, f, p, levels=6):
    """An independent composite rule: the centroid rule on 4**levels subtriangles."""
    # the subdivision is affine: the centroids' barycentric coordinates are the same in
    # every triangle (those of the reference triangle's subtriangles)
    sub = np.eye(3)[None]
    for _ in range(levels):
        a, b, c = sub[:, 0], sub[:, 1], sub[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        sub = np.concatenate([np.stack(t, axis=1) for t in
                              ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])  # fmt: skip
    lam = sub.mean(axis=1)  # (4**levels, 3)
    tri = points[cells]
    u, v = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    cen = np.einsum("qk,mkd->mqd", lam, tri)
    fi = f(points)[cells] @ lam.T  # f_I at the centroids
    fx = f(cen.reshape(-1, 2)).reshape(fi.shape)
    total = np.sum(area / len(lam) * np.sum(np.abs(fx - fi) ** p, axis=1))
    return total ** (1 / p)


def test_quadratic_errors_exact(tmp_path):
    pts, cells = paper_square(2, per_side=6, interior=25)
    h = np.array([[20.0, 3.0], [3.0, 2.0]])
    f = lambda x: 0.5 * np.einsum("pi,ij,pj->p", x, h, x)  # noqa: E731
    rep = assess(pts, cells, parse_metric("quad:20,3,2", 2), [1, 2, np.inf]).as_dict()
    # p = 1: Theorem 2 with the exact integral of f over the unit square
    integral = (20 / 3 + 2 * 3 / 4 + 2 / 3) / 2
    u, v = pts[cells[:, 1]] - pts[cells[:, 0]], pts[cells[:, 2]] - pts[cells[:, 0]]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    t2 = np.sum(area * f(pts)[cells].sum(axis=1)) / 3 - integral
    assert abs(rep["error"]["1"] - t2) < 1e-9 * t2
    # p = 2 against an independent fine rule (the integrand is smooth: converges fast)
    ref2 = fine_reference(pts, cells, f, 2, levels=5)
    assert abs(rep["error"]["2"] / ref2 - 1) < 1e-3
    # inf: the sampled maximum never exceeds the exact one, and comes close
    rng = np.random.default_rng(0)
    best = 0.0
    for tri in pts[cells]:
        lam = rng.dirichlet([1, 1, 1], 4000)
        x = lam @ tri
        best = max(best, np.max(lam @ f(tri) - f(x)))
    assert best <= rep["error"]["inf"] * (1 + 1e-12) and best > 0.99 * rep["error"]["inf"]


def test_layer_errors_within_one_percent_of_fine_quadrature(tmp_path):
    pts, cells = paper_square(4, per_side=8, interior=60)
    fn = Function(LAYER, 2)
    rep = assess(pts, cells, parse_metric("expr:" + LAYER, 2), [1, 2, np.inf]).as_dict()
    for p in (1, 2):
        ref = fine_reference(pts, cells, fn.values, p)
        assert abs(rep["error"][str(p)] / ref - 1) < 0.01, p

    # inf: the true max of |f - f_I|, by hand (f written out, not odtmesh.metrics.expr): 3000
    # random points per cell, then a local maximisation (scipy, barycentric coordinates)
    # from the best point of each of the 20 best cells
    def f(x):
        r = np.sqrt((x[..., 0] + 0.1) ** 2 + (x[..., 1] + 0.1) ** 2)
        return np.exp(-(((r - 0.5) / 0.05) ** 2)) + 0.5 * r * r

    rng = np.random.default_rng(1)
    lam = rng.dirichlet([1, 1, 1], (len(cells), 3000))
    tri = pts[cells]
    err = np.abs(np.einsum("mqk,mk->mq", lam, f(tri)) - f(np.einsum("mqk,mkd->mqd", lam, tri)))
    top, where = err.max(), int(err.max(axis=1).argmax())

    def minus_error(st, x):  # at barycentric (1 - s - t, s, t) of the triangle x
        b = np.array([1 - st[0] - st[1], st[0], st[1]])
        return -abs(b @ f(x) - f(b @ x))

    inside = [{"type": "ineq", "fun": lambda st: 1 - st[0] - st[1]}]
    for c in np.argsort(-err.max(axis=1))[:20]:
        start = lam[c, err[c].argmax(), 1:]
        res = minimize(minus_error, start, (tri[c],), "SLSQP", bounds=[(0, 1)] * 2,
                       constraints=inside)  # fmt: skip
        if -res.fun > top:
            top, where = -res.fun, int(c)
    # odtmesh takes the max over the order-24 lattice of each cell (as error_method says):
    # never above the true max, and below it by at most what the lattice misses. The max
    # point x* lies in the cell `where` (longest edge L): if inside it, where the error
    # is stationary, within L / (24 sqrt 3) of a lattice point (the covering radius of
    # the 24^2 subtriangles); if on an edge, along which it is stationary, within L / 48
    # of one. So the lattice misses at most ||Hessian of f|| (L / (24 sqrt 3))^2 / 2, with
    # ||Hessian of f|| <= 2 / w^2 + 1: |g''| <= 2 / w^2 for the layer g (w = 0.05), its
    # g' / r far smaller on the unit square (r > 0.14), and 1 for the r^2 / 2 part.
    assert "order-24" in rep["error_method"]["inf"]
    x = tri[where]
    longest = max(np.linalg.norm(x[i] - x[j]) for i, j in ((0, 1), (1, 2), (2, 0)))
    missed = (2 / 0.05**2 + 1) * (longest / (24 * np.sqrt(3))) ** 2 / 2
    assert top - missed <= rep["error"]["inf"] <= top * (1 + 1e-12)
    assert missed < 0.01 * top  # the bound is tight


def test_angles_counts_and_inverted_exact(tmp_path):
    pts, cells = paper_square(5, per_side=6, interior=30)
    cells = cells.copy()
    cells[:7] = cells[:7, ::-1]  # seven cells stored the other way round
    path = tmp_path / "m.vtu"
    meshio.write(path, meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)]))
    rep = run_json(path)
    x = pts[cells]
    angles = []
    for k in range(3):
        a = np.linalg.norm(x[:, (k + 1) % 3] - x[:, (k + 2) % 3], axis=1)
        b = np.linalg.norm(x[:, k] - x[:, (k + 1) % 3], axis=1)
        c = np.linalg.norm(x[:, k] - x[:, (k + 2) % 3], axis=1)
        angles.append(np.degrees(np.arccos((b**2 + c**2 - a**2) / (2 * b * c))))
    angles = np.array(angles)
    assert (
        abs(rep["min_angle"] - angles.min()) < 1e-9 and abs(rep["max_angle"] - angles.max()) < 1e-9
    )
    assert rep["small_angles"] == int((angles.min(axis=0) < 10).sum())
    assert rep["inverted"] == 7 and rep["degenerate"] == 0
    assert rep["vertices"] == len(pts) and rep["cells"] == len(cells) and rep["dimension"] == 2
    assert set(rep["error"]) == {"1", "2", "inf"}
    assert rep["bound_ratio"] > 1


def test_bound_ratio_is_one_for_equilateral_mesh(tmp_path):
    # a patch of equilateral triangles: Q(T, |x|^2, 1) equals the bound
    s = np.sqrt(3) / 2
    pts = np.array([[0, 0], [1, 0], [0.5, s], [1.5, s], [2, 0]])
    cells = np.array([[0, 1, 2], [1, 3, 2], [1, 4, 3]])
    rep = assess(pts.astype(float), cells, parse_metric("iso", 2), [1]).as_dict()
    assert abs(rep["bound_ratio"] - 1) < 1e-12


def test_quality_bad_input(tmp_path):
    sq = SAMPLES / "square.vtu"
    for bad in (["-p", "0.5"], ["-p", "abc"]):
        r = CliRunner().invoke(cli, ["quality", str(sq), *bad])
        assert r.exit_code == 2
    r = CliRunner().invoke(cli, ["quality", str(sq), "--metric", "quad:1,0,1,0,0,1"])
    assert r.exit_code == 1 and r.stderr.startswith("odtmesh: error:")
    r = CliRunner().invoke(cli, ["quality", str(tmp_path / "missing.vtu")])
    assert r.exit_code == 1 and "no such file" in r.stderr


def test_quality_human_output_has_histograms():
    r = CliRunner().invoke(cli, ["quality", str(SAMPLES / "square.vtu")])
    assert r.exit_code == 0
    assert (
        "angles (degrees)" in r.stdout and "radius ratio" in r.stdout and "Q(T, f, 1)" in r.stdout
    )
    assert r.stderr == ""


@pytest.mark.parametrize("spec", ["iso", "quad:20,0,2", "expr:" + LAYER])
def test_smooth_log_error_matches_quality(tmp_path, spec):
    out, log = tmp_path / "o.vtu", tmp_path / "l.jsonl"
    r = CliRunner().invoke(
        cli,
        [
            "smooth",
            str(SAMPLES / "square.vtu"),
            "-o",
            str(out),
            "-n",
            "3",
            "--metric",
            spec,
            "--log",
            str(log),
            "-q",
        ],
    )
    assert r.exit_code == 0, r.stderr
    last = json.loads(log.read_text().splitlines()[-1])
    rep = run_json(out, "--metric", spec, "-p", "1")
    assert abs(last["error"] / rep["error"]["1"] - 1) < 1e-9
