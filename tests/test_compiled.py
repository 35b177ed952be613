"""The two builds of a kernel (odtmesh.compiled): serial below PARALLEL_FROM rows,
parallel=True above, the same Python function, so the same results."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import paper_square
from numba import prange
from scipy.spatial import Delaunay

import odtmesh
from odtmesh import compiled, stats
from odtmesh.compiled import kernel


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


def _smoothed(dim: int):
    if dim == 2:
        pts, cells = paper_square(11)
    else:
        rng = np.random.default_rng(5)
        g = np.array([0.0, 1.0])
        corners = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
        pts = np.vstack([corners, rng.uniform(0.05, 0.95, (150, 3))])
        cells = Delaunay(pts).simplices
    mesh = odtmesh.Mesh(pts, cells)
    return odtmesh.smooth(mesh, smoother="odt1", sweeps=3)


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

    from odtmesh import commands

    monkeypatch.setitem(commands.REGISTRY, "fake", SimpleNamespace(sweep=_cached_kernel))
    monkeypatch.setattr(compiled, "PARALLEL_FROM", 100)
    serial, parallel = tmp_path / "serial.nbi", tmp_path / "parallel.nbi"
    monkeypatch.setattr(_cached_kernel.serial._cache._cache_file, "_index_path", str(serial))
    monkeypatch.setattr(_cached_kernel.parallel._cache._cache_file, "_index_path", str(parallel))
    assert not commands._kernels_compiled("fake", 10)
    serial.write_bytes(b"")
    assert commands._kernels_compiled("fake", 10)
    assert not commands._kernels_compiled("fake", 1000)
    parallel.write_bytes(b"")
    assert commands._kernels_compiled("fake", 1000)
