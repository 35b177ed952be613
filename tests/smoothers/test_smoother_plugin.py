"""A smoother is a plug-in: one definition and one registry entry, no other edit.

The smoother below is defined here, registered, and run through ``smooth`` and the
command line. Its target is Laplace's eq. (10) for triangles written another way (the
mean, over the star's cells, of their two other vertices), so its output must match the
built-in ``laplace``.
"""

from __future__ import annotations

import meshio
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES
from numba import njit

import odtmesh
from odtmesh.cli.group import cli
from odtmesh.kernels.compiled import kernel
from odtmesh.smoothers import REGISTRY, register
from odtmesh.smoothers.sweep import run_classes


@njit
def _pair_mean_target(i, points, star, moves):
    cells, ptr, inc_t, inc_k = star
    s0 = s1 = 0.0
    for e in range(ptr[i], ptr[i + 1]):
        t, k = inc_t[e], inc_k[e]
        for j in (1, 2):
            v = cells[t, (k + j) % 3]
            s0 += 0.5 * points[v, 0]
            s1 += 0.5 * points[v, 1]
    n = ptr[i + 1] - ptr[i]
    return s0 / n, s1 / n, 0.0, -1.0


@kernel(size=(1, 0))  # as docs/architecture.md says: serial or parallel by the cells
def _pair_mean_sweep(points, star, moves, rules, c0, c1, order, class_ptr, apply, out):
    return run_classes(_pair_mean_target, False, points, star, moves, rules, c0, c1, order,
                       class_ptr, apply, out)  # fmt: skip


class PairMean:
    name = "pairmean"
    equation = "(10)"
    summary = "mean of the star cells' other vertices (a test plug-in)"
    sweep = staticmethod(_pair_mean_sweep)
    ring_dims = ()
    uses_density = False
    minimises_known_f = False
    monotone = False


@pytest.fixture
def registered():
    register(PairMean())
    yield
    del REGISTRY["pairmean"]


def test_a_registered_smoother_runs_through_smooth_and_the_cli(registered, tmp_path):
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    ours = odtmesh.smooth(mesh, "pairmean", sweeps=3, swap=False)
    ref = odtmesh.smooth(mesh, "laplace", sweeps=3, swap=False)
    assert ours.info.smoother == "pairmean"
    assert ours.records[-1].moved > 0
    assert np.allclose(ours.mesh.points, ref.mesh.points, rtol=0, atol=1e-12)
    out = tmp_path / "out.vtu"
    r = CliRunner().invoke(cli, ["smooth", str(SAMPLES / "square.vtu"), "-s", "pairmean",
                                 "-n", "3", "--no-swap", "-o", str(out), "-q"])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert np.allclose(meshio.read(out).points[:, :2], ref.mesh.points, rtol=0, atol=1e-12)


def test_an_unregistered_name_is_a_usage_error(tmp_path):
    r = CliRunner().invoke(cli, ["smooth", str(SAMPLES / "square.vtu"), "-s", "pairmean"])
    assert r.exit_code == 2 and "pairmean" in r.output


def test_odt2_equals_odt1_for_a_quadratic_and_differs_for_a_known_f():
    """For a quadratic f the two steps are one (Theorem 2); for a known f odt2 takes its
    own step, and both lower the true L1 error (by an independent quadrature) to under a
    third of the input's. (Over two sweeps odt2 is not always lower than odt1: each of
    its moves minimises the error of one star, not of the mesh.)"""
    from reference import l1_error

    mesh = odtmesh.read(SAMPLES / "square.vtu")
    quad = "quad:20,0,2"
    a = odtmesh.smooth(mesh, "odt1", metric=quad, sweeps=2)
    b = odtmesh.smooth(mesh, "odt2", metric=quad, sweeps=2)
    assert np.array_equal(a.mesh.points, b.mesh.points)
    expr = "expr:exp(-((sqrt((x-0.5)**2+(y-0.5)**2)-0.3)/0.1)**2)"
    c = odtmesh.smooth(mesh, "odt1", metric=expr, sweeps=2)
    d = odtmesh.smooth(mesh, "odt2", metric=expr, sweeps=2)
    e = odtmesh.smooth(
        mesh, "odt2", metric=expr, sweeps=2, options=odtmesh.SmoothOptions(line_search=True)
    )
    assert not np.array_equal(c.mesh.points, d.mesh.points)
    assert np.array_equal(d.mesh.points, e.mesh.points)

    def f(x):
        return np.exp(-(((np.hypot(x[..., 0] - 0.5, x[..., 1] - 0.5) - 0.3) / 0.1) ** 2))

    e0 = l1_error(mesh.points, mesh.cells, f)
    for r in (c, d):
        e1 = l1_error(r.mesh.points, r.mesh.cells, f)
        assert e1 < e0 / 3
        assert r.records[-1].error == pytest.approx(e1, rel=2e-3)  # the tool's own figure
