"""Shared fixtures and independent reference helpers for the tests."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import Delaunay

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_meshes"
# the helpers here and in tests/ (battery, readback, reference, ...) and the meshes some
# test modules build for others (test_working.grid_mesh, ...) import by their names from
# every family's folder
for _folder in [
    Path(__file__).resolve().parent,
    *sorted(Path(__file__).resolve().parent.glob("*/")),
]:
    if _folder.name != "__pycache__" and str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))


def paper_square(seed: int, per_side: int = 20, interior: int = 361):
    """The paper's first example, built here independently of sample_meshes/."""
    s = np.linspace(0.0, 1.0, per_side)
    b = np.unique(
        np.concatenate(
            [np.c_[s, 0 * s], np.c_[s, 0 * s + 1], np.c_[0 * s, s], np.c_[0 * s + 1, s]]
        ),
        axis=0,
    )
    rng = np.random.default_rng(seed)
    pts = np.vstack([b, rng.uniform(0.02, 0.98, (interior, 2))])
    return pts, Delaunay(pts).simplices


@pytest.fixture(scope="session")
def battery_cases(tmp_path_factory):
    """The file battery (tests/battery.py), written once per session: name -> Case."""
    from battery import make

    return {c.name: c for c in make(tmp_path_factory.mktemp("battery"))}


@pytest.fixture
def square():
    return paper_square(7)


def write_sol(path, n, dim, kind, rows) -> None:
    """An MMG metric file (ASCII .sol) of n solutions at the vertices: kind 1 (a size
    per row) or 3 (a tensor per row, MMG's order)."""
    body = "\n".join(" ".join(f"{v:.17g}" for v in np.atleast_1d(r)) for r in rows)
    path.write_text(f"MeshVersionFormatted 2\nDimension {dim}\nSolAtVertices\n{n}\n1 {kind}\n"
                    f"{body}\nEnd\n")  # fmt: skip


def midpoint_error(points, cells, f):
    """||f - f_I||_L1 for convex quadratic f, by the edge-midpoint rule (exact for
    quadratics): integral of f_I - f over each triangle."""
    x = points[cells]
    area = 0.5 * np.abs(
        (x[:, 1, 0] - x[:, 0, 0]) * (x[:, 2, 1] - x[:, 0, 1])
        - (x[:, 1, 1] - x[:, 0, 1]) * (x[:, 2, 0] - x[:, 0, 0])
    )
    total = np.zeros(len(cells))
    for i, j in ((0, 1), (1, 2), (2, 0)):
        mid = 0.5 * (x[:, i] + x[:, j])
        fi = 0.5 * (f(x[:, i]) + f(x[:, j]))  # f_I at the midpoint
        total += fi - f(mid)
    return area / 3 * total


# An independent, sort-based facet-neighbour computation (the library uses a kernel).
def _facet_keys(cells: np.ndarray, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Sorted facet vertex tuples (M*(d+1), d) and a sort order grouping equal facets."""
    m, c = cells.shape
    facets = np.stack([np.delete(cells, k, axis=1) for k in range(c)], axis=1)
    facets = np.sort(facets.reshape(m * c, c - 1), axis=1).astype(np.int64)
    d = c - 1
    if float(n_points) ** d < 2.0**62:
        key = np.zeros(len(facets), dtype=np.int64)
        for j in range(d):
            key = key * n_points + facets[:, j]
        order = np.argsort(key, kind="stable")
        same = key[order][1:] == key[order][:-1]
    else:  # too many points for an int64 key: sort the columns lexicographically
        order = np.lexsort(facets.T[::-1])
        fs = facets[order]
        same = np.all(fs[1:] == fs[:-1], axis=1)
    return order, same


def facet_neighbours(cells: np.ndarray, n_points: int) -> np.ndarray:
    """Neighbour across each local facet, (M, d+1), -1 on the boundary.

    Raises MeshError if a facet is shared by more than two cells (non-manifold).
    """
    m, c = cells.shape
    order, same = _facet_keys(cells, n_points)
    if np.any(same[1:] & same[:-1]):
        i = int(np.flatnonzero(same[1:] & same[:-1])[0])
        verts = np.delete(cells[order[i] // c], order[i] % c)
        raise ValueError(
            f"non-manifold mesh: the {'edge' if c == 3 else 'face'} "
            f"{tuple(int(v) for v in verts)} is shared by three or more cells"
        )
    first = np.flatnonzero(same)
    a, b = order[first], order[first + 1]
    nbr = np.full(m * c, -1, dtype=np.intp)
    nbr[a] = b // c
    nbr[b] = a // c
    return nbr.reshape(m, c)


def is_delaunay(points, cells, metric=None):
    """Every interior edge passes the empty-circle test (in the metric, if given)."""
    p = points if metric is None else points @ np.linalg.cholesky(metric)
    nbr = facet_neighbours(cells, len(points))
    for t in range(len(cells)):
        for k in range(3):
            u = nbr[t, k]
            if u < 0:
                continue
            d = [v for v in cells[u] if v not in cells[t]][0]
            a, b, c = (p[v] for v in cells[t])
            q = p[d]
            m = np.array(
                [
                    [a[0] - q[0], a[1] - q[1], (a - q) @ (a - q)],
                    [b[0] - q[0], b[1] - q[1], (b - q) @ (b - q)],
                    [c[0] - q[0], c[1] - q[1], (c - q) @ (c - q)],
                ]
            )
            orient = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
            scale = np.abs(m).max() ** 2 * 3
            if np.linalg.det(m) * np.sign(orient) > 1e-10 * scale:
                return False
    return True


# hypothesis keeps no example database: tests write only under tmp_path
from hypothesis import settings as _settings  # noqa: E402

_settings.register_profile("odtmesh", database=None)
_settings.load_profile("odtmesh")


@pytest.hookimpl(trylast=True)
def pytest_configure(config):
    """Hypothesis's own files (its home directory) go under pytest's temporary base."""
    from hypothesis.configuration import set_hypothesis_home_dir

    set_hypothesis_home_dir(str(config._tmp_path_factory.getbasetemp() / "hypothesis"))
