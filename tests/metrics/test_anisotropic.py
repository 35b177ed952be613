"""Anisotropic smoothing: expr:, field:, odt2, densities (the paper's Section 4 and the
second and third examples of Section 5)."""

from __future__ import annotations

import math

import meshio
import numpy as np
import pytest
import reference
from click.testing import CliRunner
from conftest import is_delaunay, paper_square

import odtmesh
from odtmesh.cli.group import cli
from odtmesh.fields.recovery import Background, recover_hessians
from odtmesh.kernels.interpolation import interpolation_errors
from odtmesh.metrics import tensors as metrics
from odtmesh.metrics.expr import Function, parse
from odtmesh.smoothing.driver import LINE_SEARCH_STEPS

LAYER = "exp(-((sqrt((x+0.1)**2+(y+0.1)**2)-0.5)/{w})**2)+0.5*((x+0.1)**2+(y+0.1)**2)"


def mesh_with_data(tmp_path, pts, cells, **point_data):
    tmp_path.mkdir(exist_ok=True)
    path = tmp_path / "m.vtu"
    meshio.write(
        path,
        meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)], point_data=point_data),
    )
    return odtmesh.read(path)


def test_quad_expr_and_tensor_field_give_the_same_mesh(tmp_path):
    pts, cells = paper_square(21, per_side=12, interior=150)
    h = np.tile([20.0, 0.0, 2.0], (len(pts), 1))
    m = mesh_with_data(tmp_path, pts, cells, H=h)
    a = odtmesh.smooth(m, "odt1", "quad:20,0,2", sweeps=10)
    b = odtmesh.smooth(m, "odt1", "expr:10*x**2+y**2", sweeps=10)
    c = odtmesh.smooth(m, "odt1", "field:H", sweeps=10)
    vtk = np.tile([20.0, 0, 0, 0, 2.0, 0, 0, 0, 0], (len(pts), 1))  # VTK tensors: 9 components
    m9 = mesh_with_data(tmp_path / "t9", pts, cells, T=vtk)
    d9 = odtmesh.smooth(m9, "odt1", "field:T", sweeps=10)
    for r in (b, c, d9):
        assert np.array_equal(r.mesh.cells, a.mesh.cells)
        assert np.max(np.abs(r.mesh.points - a.mesh.points)) < 1e-9
    hm = np.diag([20.0, 2.0])
    assert is_delaunay(a.mesh.points, a.mesh.cells, hm)
    e = [x.error for x in a.records]
    assert all(y <= x * (1 + 1e-14) for x, y in zip(e, e[1:]))
    _, _, ref = reference.smooth(pts, m.cells, m.fixed, "odt1", hm, 10)
    assert abs(e[-1] / ref[-1] - 1) < 0.03


def test_expression_hessian_is_exact():
    f = Function("exp(-((sqrt(x**2+y**2)-0.5)/0.001)**2) + sin(3*x)*y**3", 2)
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (20, 2))
    p[:, 0] += 0.49 * np.sign(p[:, 0])
    x, y = p[:, 0], p[:, 1]
    # by hand for the second term: f_xx = -9 sin(3x) y^3, f_xy = 9 cos(3x) y^2, f_yy = 6 sin(3x) y
    g = Function("sin(3*x)*y**3", 2).hessians(p)
    assert np.allclose(g[:, 0, 0], -9 * np.sin(3 * x) * y**3, rtol=1e-13, atol=1e-13)
    assert np.allclose(g[:, 0, 1], 9 * np.cos(3 * x) * y**2, rtol=1e-13, atol=1e-13)
    assert np.allclose(g[:, 1, 1], 6 * np.sin(3 * x) * y, rtol=1e-13, atol=1e-13)
    # the layer's Hessian against central differences of its exact gradient's formula,
    # at points on the layer (width 1e-3) where finite differences of f itself fail
    r = np.sqrt(x**2 + y**2)
    q = f.hessians(p) - g
    e = (r - 0.5) / 0.001
    phi = np.exp(-(e**2))
    dphi_dr = -2 * e / 0.001 * phi
    d2phi_dr2 = (4 * e**2 - 2) / 0.001**2 * phi
    hxx = d2phi_dr2 * x**2 / r**2 + dphi_dr * y**2 / r**3
    assert np.allclose(q[:, 0, 0], hxx, rtol=1e-9, atol=1e-6 * np.abs(hxx).max())


def test_caret_is_a_power_with_the_power_precedence():
    """x^2+1 is (x**2)+1, not Python's x xor 3; 2^3^2 is 2^(3^2) = 512."""
    p = np.array([[0.3, -1.7], [2.0, 0.5]])
    x, y = p[:, 0], p[:, 1]
    assert np.allclose(Function("x^2+1 + 2^3^2*y^2", 2).hessians(p)[:, 1, 1], 2 * 512)
    got, want = Function("-x^2*y^3", 2).hessians(p), Function("-(x**2)*y**3", 2).hessians(p)
    assert np.array_equal(got, want) and np.allclose(got[:, 0, 1], -6 * x * y**2)


@pytest.mark.parametrize(
    ("text", "word"),
    [
        ("__import__('os').system('echo hi')", "not allowed"),
        ("x.__class__", "attribute"),
        ("open('f')", "unknown function"),
        ("exp(x, y)", "one argument"),
        ("x +* y", "syntax"),
        ("t + 1", "unknown name"),
        ("[x for x in y]", "not allowed"),
        ("'abc'", "not a number"),
        ("10**10**10", "finite"),
        ("x ** 100000", "too large"),
        ("(" * 500 + "x" + ")" * 500, "nested"),
        ("", "empty"),
    ],
)
def test_expression_refusals_name_the_part(text, word):
    with pytest.raises(odtmesh.MetricError, match=word):
        parse(text, 2)


def test_expression_code_never_runs(tmp_path):
    mesh = tmp_path / "m.vtu"
    import shutil

    from conftest import SAMPLES

    shutil.copy(SAMPLES / "square.vtu", mesh)
    flag = tmp_path / "PWNED"
    for spec in (
        f"expr:__import__('os').system('touch {flag}')",
        f'expr:exec(\'open("{flag}","w")\')',
    ):
        r = CliRunner().invoke(cli, ["smooth", str(mesh), "--metric", spec])
        assert r.exit_code == 2 and "Traceback" not in r.stderr
    assert not flag.exists()


def test_hessian_recovery_exact_on_quadratics():
    pts, cells = paper_square(8, per_side=10, interior=120)
    rng = np.random.default_rng(3)
    a = rng.normal(size=(2, 2))
    h = a + a.T
    g, c = rng.normal(size=2), rng.normal()
    f = c + pts @ g + 0.5 * np.einsum("pi,ij,pj->p", pts, h, pts)
    rec = recover_hessians(pts, cells.astype(np.int64), f)
    assert np.max(np.abs(rec - h)) < 1e-8 * np.abs(h).max()


def test_background_interpolation_is_linear_and_located():
    pts, cells = paper_square(9, per_side=8, interior=60)
    m = odtmesh.Mesh(pts, cells)
    data = np.c_[pts @ [2.0, -1.0] + 3.0]
    bg = Background(np.asarray(m.points), np.asarray(m.cells), np.asarray(m.neighbours), data)
    rng = np.random.default_rng(1)
    q = rng.uniform(0, 1, (200, 2))
    got = bg.at(q)[:, 0]
    assert np.allclose(got, q @ [2.0, -1.0] + 3.0, atol=1e-12)
    # outside the domain: clipped to the nearest boundary cell, still finite
    assert np.all(np.isfinite(bg.at(np.array([[1.5, 0.5], [-0.2, -0.3]]))))


def test_usable_hessian_floor_and_lp():
    h = np.array([[[4.0, 0.0], [0.0, -1e-9]]])
    u = metrics.usable(h, 1e-3)
    assert np.allclose(np.linalg.eigvalsh(u[0]), [4e-3, 4.0])
    v = metrics.usable(np.array([[[4.0, 0.0], [0.0, 1.0]]]), 0.0, lp=1.0)
    # det = 4, scale 4^(-1/4) (p = 1, n = 2)
    assert np.allclose(v[0], np.diag([4.0, 1.0]) * 4 ** (-0.25))


def test_usable_is_the_same_in_blocks_and_takes_a_singular_hessian_as_the_finest(monkeypatch):
    """The blocks of ``usable`` (its memory bound) leave every value as one pass gives it
    (the floor 1e-12 of the largest over all H included); an H that is not finite (f
    singular at that point) becomes the largest eigenvalue over all H times I."""
    rng = np.random.default_rng(5)
    h = rng.normal(size=(1001, 2, 2))
    h[7] *= 1e-14  # below 1e-12 of the largest over all: the overall floor decides
    whole = metrics.usable(h, 1e-3, 1.0)
    monkeypatch.setattr(metrics, "BLOCK", 64)
    assert np.array_equal(metrics.usable(h, 1e-3, 1.0), whole)
    top = np.abs(np.linalg.eigvalsh(0.5 * (h + np.swapaxes(h, 1, 2)))).max()
    assert np.allclose(np.linalg.eigvalsh(metrics.usable(h, 1e-3)[7]), 1e-12 * top, rtol=1e-9)
    bad = h.copy()
    bad[3, 0, 1] = bad[3, 1, 0] = np.inf
    bad[900, 1, 1] = np.nan
    got = metrics.usable(bad, 1e-3)
    assert np.allclose(got[[3, 900]], top * np.eye(2))
    keep = np.setdiff1d(np.arange(len(h)), [3, 900])
    assert np.array_equal(got[keep], metrics.usable(h, 1e-3)[keep])
    with pytest.raises(metrics.MetricError, match="not finite"):
        metrics.usable(np.full((4, 2, 2), np.nan), 1e-3)


def test_an_expression_gives_each_point_its_own_values():
    """f and its Hessian are evaluated by chunks of points (the program's registers hold
    one chunk): a point's values do not depend on which or how many points are evaluated
    with it, constants and 3D included."""
    rng = np.random.default_rng(2)
    cases = [("exp(-((sqrt(x^2+y^2)-0.5)/0.01)^2) + x*y^3", 2), ("x^2 + 3", 2),
             ("sin(3*x)*exp(y*z) + sqrt(1+x^2+z^2)", 3)]  # fmt: skip
    for text, dim in cases:
        f = Function(text, dim)
        pts = rng.uniform(-1.0, 1.0, (5003, dim))
        whole = f.values(pts), f.hessians(pts)
        for lo, hi in ((0, 1), (17, 18), (100, 357), (4000, 5003)):
            assert np.array_equal(f.values(pts[lo:hi]), whole[0][lo:hi]), text
            assert np.array_equal(f.hessians(pts[lo:hi]), whole[1][lo:hi]), text
        assert np.array_equal(f.values(pts[::-1]), whole[0][::-1]), text
        assert f.values(pts[:0]).shape == (0,) and f.hessians(pts[:0]).shape == (0, dim, dim)


def test_a_new_vertex_where_the_hessian_is_singular_gets_the_finest_metric():
    """f = |x - c| (a cone: its Hessian is infinite at the apex c). At an input vertex
    such an f is refused upfront; a vertex that a split puts on c (a midpoint: it
    happens) gets the finest tensor of the others, and the flips take f as not convex
    there, instead of the eigensolver failing."""
    from odtmesh.adaptation.passes import Target

    cone = "expr:sqrt((x-0.375)^2+(y-0.375)^2)"
    metric = metrics.parse_metric(cone, 2)
    pts = np.array([[0.375, 0.375], [0.1, 0.2], [0.9, 0.4], [0.5, 0.5]])
    h = Target(metric, metrics.HESSIAN_FLOOR, 1.0).tensors(pts)
    assert np.isfinite(h).all()
    # top I, top the largest |eigenvalue| of the others' Hessians, then eq. (3) with p = 1,
    # n = 2: det(top I)^(-1/4) top I = sqrt(top) I
    top = np.abs(np.linalg.eigvalsh(metric.fn.hessians(pts[1:]))).max()
    assert np.allclose(h[0], np.sqrt(top) * np.eye(2), rtol=1e-12)
    fd = metric.flip_data(pts, None)
    assert not fd.convex[0] and np.isfinite(fd.hessians).all()
    with pytest.raises(metrics.MetricError, match="not finite at vertex"):
        metrics.parse_metric(cone, 2, odtmesh.Mesh(pts[[0, 1, 2]], np.array([[0, 1, 2]])))


def layer_case(width, n_interior=1424):
    pts, cells = paper_square(30, per_side=20, interior=n_interior)
    return pts, cells, LAYER.format(w=width)


def fine_errors(mesh, f):
    p, c = np.asarray(mesh.points), mesh.cells
    e1, e2 = interpolation_errors(p, c, f.values, (1.0, 2.0), level=4).sum(axis=1)
    return [e1, math.sqrt(e2)]


def layer_values(x, w):
    """LAYER with width w, written out: g(r) + r^2 / 2, g(r) = exp(-((r - 0.5) / w)^2),
    r = |x - (-0.1, -0.1)|."""
    u, v = x[..., 0] + 0.1, x[..., 1] + 0.1
    r = np.sqrt(u * u + v * v)
    return np.exp(-(((r - 0.5) / w) ** 2)) + 0.5 * r * r


def layer_hessians(x, w):
    """LAYER's Hessian by hand (not by odtmesh.metrics.expr): for a radial g(r),
    H = g''(r) n n^T + g'(r) / r (I - n n^T), n = (x - c) / r; plus I for r^2 / 2."""
    u, v = x[:, 0] + 0.1, x[:, 1] + 0.1
    r = np.sqrt(u * u + v * v)
    e = (r - 0.5) / w
    g = np.exp(-(e**2))
    g1, g2 = -2 * e / w * g, (4 * e**2 - 2) / w**2 * g
    n = np.stack([u / r, v / r], axis=1)
    nn = n[:, :, None] * n[:, None, :]
    return g2[:, None, None] * nn + (g1 / r)[:, None, None] * (np.eye(2) - nn) + np.eye(2)


def test_odt2_layer_beats_isotropic_and_matches_reference():
    pts, cells, layer = layer_case(0.05)
    m = odtmesh.Mesh(pts, cells)
    f = Function(layer, 2)
    iso = fine_errors(odtmesh.smooth(m, "odt1", sweeps=10).mesh, f)
    r = odtmesh.smooth(m, "odt2", "expr:" + layer, sweeps=10)
    got = fine_errors(r.mesh, f)
    assert got[0] <= 0.6 * iso[0] and got[1] <= 0.6 * iso[1]
    assert np.all(r.mesh.volumes > 0)
    # --line-search is what odt2 with an expression does: the flag changes nothing
    ls = odtmesh.smooth(
        m, "odt2", "expr:" + layer, sweeps=2, options=odtmesh.SmoothOptions(line_search=True)
    ).mesh
    two = odtmesh.smooth(m, "odt2", "expr:" + layer, sweeps=2).mesh
    assert np.array_equal(np.asarray(ls.points), np.asarray(two.points))


def vertex_at(points, i, x):
    """A copy of the points with vertex i at x."""
    p = np.array(points, dtype=float)
    p[i] = x
    return p


def smallest_share(points, star, signed):
    """The smallest triangle of a star, in the orientation of the input (its signed
    areas ``signed``), over the input's mean area."""
    now = np.array([reference.area(*points[t]) for t in star]) * np.sign(signed)
    return float(now.min() / np.abs(signed).mean())


TIE = 0.02


def test_odt2_reference_small():
    """One sweep of odt2 on the layer against an independent per-vertex computation.

    The free vertices are an independent set (no two share a triangle; the others are
    pinned) and there are no flips, so each vertex's move depends on its own star only
    and the sweep order does not matter: the reference can be exact. For each vertex,
    by hand: LAYER's Hessian (layer_hessians, not odtmesh.metrics.expr) at the triangles'
    centroids, |H| floored at 1e-3 of its largest eigenvalue (the default
    --hessian-floor), area-averaged over the star (the patch average of
    odtmesh.metrics); the ODT point of that metric by circumcentres (not by eq. 16, as
    odtmesh computes it); then the line search of eq. (19): the fraction of the step
    with the smallest error of the star, by the independent rule reference.l1_error."""
    w = 0.1
    pts, cells = paper_square(31, per_side=12, interior=300)
    free = ~np.asarray(odtmesh.Mesh(pts, cells).fixed)
    chosen = np.zeros(len(pts), dtype=bool)
    blocked = np.zeros(len(pts), dtype=bool)
    for i in np.flatnonzero(free):  # a greedy maximal independent set
        if not blocked[i]:
            chosen[i] = True
            blocked[np.unique(cells[np.any(cells == i, axis=1)])] = True
    m = odtmesh.Mesh(pts, cells, pinned=~chosen)
    r = odtmesh.smooth(m, "odt2", "expr:" + LAYER.format(w=w), sweeps=1, swap=False, guard=False)
    out = np.asarray(r.mesh.points)
    assert np.array_equal(r.mesh.cells, m.cells)
    assert np.array_equal(out[~chosen], pts[~chosen])
    f = lambda x: layer_values(x, w)  # noqa: E731
    exact = clear = 0
    before = after = picked = optimal = 0.0
    for i in np.flatnonzero(chosen):
        star = cells[np.any(cells == i, axis=1)]
        signed = np.array([reference.area(*pts[t]) for t in star])
        hs = reference.abs_hessian(layer_hessians(pts[star].mean(axis=1), w), 1e-3)
        h = (hs * np.abs(signed)[:, None, None]).sum(0) / np.abs(signed).sum()
        target = reference.metric_odt_point(pts, star, h)
        cands = [pts[i] + s * (target - pts[i]) for s in LINE_SEARCH_STEPS]
        errs = np.array([reference.l1_error(vertex_at(pts, i, y), star, f, k=32) for y in cands])
        e_out = reference.l1_error(out, star, f, k=32)
        before, after = before + errs[0], after + e_out
        # odtmesh compares the candidates by a coarser rule (LINE_SEARCH_RULE: Dunavant's
        # on 4 subtriangles): on these stars its ratios err[s] / min err differ from
        # reference.l1_error's by up to 1.1% (those of k = 32 from k = 128 by 4e-4), so
        # a candidate is "as good" within TIE = 2%. The error never rises (s = 0 is one).
        assert e_out <= errs[0] * (1 + TIE), i
        if smallest_share(vertex_at(pts, i, target), star, signed) < 0.02:
            # the ODT point leaves (or nearly leaves) the star's kernel: odtmesh limits the
            # move by its own feasibility rule, every triangle kept above 1% of the mean
            assert smallest_share(out, star, signed) >= 0.01 * (1 - 1e-9), i
            continue
        exact += 1
        dist = [np.abs(out[i] - y).max() for y in cands]
        k = int(np.argmin(dist))
        # on the segment to the ODT point: eq. (16) in odtmesh and the circumcentres here
        # are two formulas for the same point, equal up to rounding
        assert dist[k] < 1e-12, i
        best = int(np.argmin(errs))
        if np.sort(errs)[1] > errs[best] * (1 + TIE):  # a clear choice: the same fraction
            assert k == best, (i, k, best, errs)
            clear += 1
        else:  # a near tie: either is right within the rules' disagreement
            assert errs[k] <= errs[best] * (1 + TIE), (i, errs)
        picked, optimal = picked + errs[k], optimal + errs[best]
    assert exact >= 60 and clear >= 25  # of the 81 stars
    # over the stars checked exactly, the fractions odtmesh chose are the best ones but
    # for rounding (today all the same; near ties could cost a fraction of TIE each)
    assert picked <= optimal * (1 + 1e-3)
    assert after < 0.9 * before


def test_scalar_field_of_the_layer(tmp_path):
    pts, cells, layer = layer_case(0.05)
    f = Function(layer, 2)
    m = mesh_with_data(tmp_path, pts, cells, f=f.values(pts))
    iso = fine_errors(odtmesh.smooth(m, "odt1", sweeps=10).mesh, f)
    r = odtmesh.smooth(m, "odt2", "field:f", sweeps=10)
    assert fine_errors(r.mesh, f)[0] <= 0.8 * iso[0]
    assert "recovered" in r.info.metric


def test_line_search_on_quadratic_takes_the_full_odt_step():
    pts, cells = paper_square(5, per_side=8, interior=40)
    m = odtmesh.Mesh(pts, cells)
    # an expression whose Hessian is not constant-detected: add a tiny cubic; odt1 takes
    # the ODT step, odt2 searches along it and takes all of it
    a = odtmesh.smooth(m, "odt1", "expr:x**2+y**2+1e-12*x**3", sweeps=2, swap=False)
    b = odtmesh.smooth(
        m,
        "odt2",
        "expr:x**2+y**2+1e-12*x**3",
        sweeps=2,
        swap=False,
        options=odtmesh.SmoothOptions(line_search=True),
    )
    assert np.max(np.abs(a.mesh.points - b.mesh.points)) < 1e-9
    e = [x.error for x in b.records]
    assert all(y <= x * (1 + 1e-9) for x, y in zip(e, e[1:]))


def test_constant_density_cvt2_is_cvt1(tmp_path):
    pts, cells = paper_square(6, per_side=8, interior=50)
    m = mesh_with_data(tmp_path, pts, cells, rho=np.full(len(pts), 3.0))
    a = odtmesh.smooth(m, "cvt1", sweeps=3)
    for spec in ("expr:2.5", "field:rho"):
        b = odtmesh.smooth(m, "cvt2", sweeps=3, options=odtmesh.SmoothOptions(density=spec))
        assert np.max(np.abs(a.mesh.points - b.mesh.points)) < 1e-12


def test_density_refusals(tmp_path):
    pts, cells = paper_square(6, per_side=8, interior=50)
    m = mesh_with_data(tmp_path, pts, cells, rho=np.where(pts[:, 0] > 0.5, 1.0, -1.0))
    for spec, word in (
        ("expr:x-0.5", "positive"),
        ("field:rho", "positive"),
        ("field:nope", "no point data"),
        ("expr:log(x-2)", "not finite"),
    ):
        with pytest.raises(odtmesh.MetricError, match=word):
            odtmesh.smooth(m, "cvt2", sweeps=1, options=odtmesh.SmoothOptions(density=spec))
    with pytest.raises(odtmesh.OdtmeshError, match="cvt2"):
        odtmesh.smooth(m, "odt1", sweeps=1, options=odtmesh.SmoothOptions(density="expr:1"))


def test_field_refusals(tmp_path):
    pts, cells = paper_square(6, per_side=8, interior=50)
    bad = np.ones(len(pts))
    bad[5] = np.nan
    m = mesh_with_data(tmp_path, pts, cells, two=np.ones((len(pts), 2)), nan=bad)
    for spec, word in (
        ("field:two", "expected 1 component"),
        ("field:nan", "NaN"),
        ("field:zz", "no point data"),
    ):
        with pytest.raises(odtmesh.MetricError, match=word):
            odtmesh.smooth(m, "odt1", spec, sweeps=1)
    r = CliRunner().invoke(
        cli, ["smooth", str(m.source.path), "--metric", "field:zz", "-o", str(tmp_path / "o.vtu")]
    )
    assert r.exit_code == 1 and r.stderr.startswith("odtmesh: error: field:zz")
    assert not (tmp_path / "o.vtu").exists()


def test_cli_expr_and_options(tmp_path):
    """--hessian-floor, --lp and --line-search, each by its effect on the lone free
    vertex of a star (one sweep, no flips, no guard: the formula alone), against the
    metric written out (reference.abs_hessian: |H| floored, H_p = det(|H|)^(-1/(2p+n)) |H|)
    of f = exp(3x) + y^2 (Hessian diag(9 exp(3x), 2) by hand, at the triangles'
    centroids, area-averaged over the star), and its ODT point by circumcentres."""
    rng = np.random.default_rng(3)
    ang = 2 * np.pi * np.arange(7) / 7 + rng.uniform(-0.3, 0.3, 7)
    ring = np.c_[0.6 * np.cos(ang), 0.4 * np.sin(ang)] + rng.normal(0, 0.03, (7, 2))
    x0 = np.array([0.12, -0.07])
    pts = np.vstack([x0, ring])
    cells = np.array([[0, 1 + k, 1 + (k + 1) % 7] for k in range(7)])
    src, out = tmp_path / "star.vtu", tmp_path / "o.vtu"
    meshio.write(src, meshio.Mesh(np.c_[pts, np.zeros(len(pts))], [("triangle", cells)]))
    f = lambda x: np.exp(3 * x[..., 0]) + x[..., 1] ** 2  # noqa: E731
    cen = pts[cells].mean(axis=1)
    hess = np.zeros((len(cells), 2, 2))
    hess[:, 0, 0], hess[:, 1, 1] = 9 * np.exp(3 * cen[:, 0]), 2.0
    areas = np.array([abs(reference.area(*pts[t])) for t in cells])

    def want(floor=1e-3, lp=None):  # 1e-3: the documented default --hessian-floor
        h = reference.abs_hessian(hess, floor, lp)
        h = (h * areas[:, None, None]).sum(0) / areas.sum()
        return reference.metric_odt_point(pts, cells, h)

    def got(*args):
        if out.exists():
            out.unlink()
        base = ["smooth", str(src), "-o", str(out), "-q", "-n", "1", "--no-swap", "--no-guard"]
        r = CliRunner().invoke(cli, [*base, "--metric", "expr:exp(3*x)+y^2", *args])
        assert r.exit_code == 0, r.stderr
        p = meshio.read(out).points[:, :2]
        assert np.array_equal(p[1:], pts[1:])
        return p[0]

    plain = got()
    assert np.abs(plain - want()).max() < 1e-12
    cases = [(["--hessian-floor", "0.3"], {"floor": 0.3}), (["--lp", "2"], {"lp": 2.0}),
             (["--lp", "1", "--hessian-floor", "0.5"], {"floor": 0.5, "lp": 1.0})]  # fmt: skip
    for args, kw in cases:
        x = got(*args)
        # the option's own formula, and a different point from the default's
        assert np.abs(x - want(**kw)).max() < 1e-12, args
        assert np.abs(x - plain).max() > 1e-3, args
    # the line search: odt2 (with or without --line-search: the same) takes, of the
    # fractions of the step to that ODT point, the one with the smallest error of the
    # star (by reference.l1_error): here 3/4, below the input's and odt1's whole step's
    line = got("-s", "odt2", "--line-search")
    assert np.array_equal(line, got("-s", "odt2"))
    errs = []
    for s in LINE_SEARCH_STEPS:
        p = pts.copy()
        p[0] = x0 + s * (plain - x0)
        errs.append(reference.l1_error(p, cells, f, k=32))
    best = int(np.argmin(errs))
    # the smallest error is clear of the next (0.67% relative; f is smooth and convex,
    # the rule's error is 1e-3 relative and nearly the same at every fraction): any
    # accurate rule picks this fraction
    assert LINE_SEARCH_STEPS[best] == 0.75 and sorted(errs)[1] > errs[best] * (1 + 3e-3)
    assert np.abs(line - (x0 + 0.75 * (plain - x0))).max() < 1e-12
    assert errs[best] < min(errs[0], errs[-1])
    # refused: out of range is a usage error (exit 2, click's message); --line-search
    # without odt2 and an expr: metric is a data error (exit 1, one line); no output
    out.unlink()
    for bad, msg in (
        (["--lp", "0.5"], "Error: Invalid value for '--lp': 0.5 is not in the range x>=1."),
        (["--lp", "abc"], "Error: Invalid value for '--lp': 'abc' is not a valid float range."),
        (["--hessian-floor", "1"],
         "Error: Invalid value for '--hessian-floor': 1.0 is not in the range 0<=x<1."),
        (["--hessian-floor", "-0.1"],
         "Error: Invalid value for '--hessian-floor': -0.1 is not in the range 0<=x<1."),
    ):  # fmt: skip
        r = CliRunner().invoke(cli, ["smooth", str(src), "-o", str(out), *bad])
        lines = r.stderr.splitlines()
        assert r.exit_code == 2 and lines[0].startswith("Usage: ") and lines[-1] == msg, r.stderr
        assert not out.exists()
    for bad in (["--line-search"], ["--line-search", "-s", "odt2"],
                ["--line-search", "--metric", "expr:exp(3*x)+y^2"]):  # fmt: skip
        r = CliRunner().invoke(cli, ["smooth", str(src), "-o", str(out), *bad])
        assert r.exit_code == 1 and r.stderr == (
            "odtmesh: error: the line search needs -s odt2 and an expr: metric (a known f)\n"
        ), r.stderr
        assert not out.exists()
