"""Adaptation on the geometric model (2D): new boundary and interface vertices on the
model of the input's curves (gmsh OCC disk and circular inclusion), polygons exactly as
without a model, the summary's figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("gmsh")
import gmsh_shapes  # noqa: E402

import odtmesh  # noqa: E402
from odtmesh.adaptation.cycles import adapt  # noqa: E402
from odtmesh.kernels.simplex import signed_volumes  # noqa: E402
from odtmesh.remesh.curved import Placement  # noqa: E402
from odtmesh.remesh.working import WorkingMesh  # noqa: E402


def _boundary_vertices(cells: np.ndarray) -> np.ndarray:
    e = np.sort(np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
    u, c = np.unique(e, axis=0, return_counts=True)
    return np.unique(u[c == 1])


def test_disk_boundary_on_the_circle_and_area():
    d = gmsh_shapes.disk(0.2)
    assert len(d["points"]) == 123
    res = adapt(odtmesh.Mesh(d["points"], d["cells"]), "iso", vertices=3000)
    pts, cells = np.asarray(res.mesh.points), np.asarray(res.mesh.cells)
    b = _boundary_vertices(cells)
    assert len(b) > 4 * 32  # refined along the circle
    assert np.abs(np.hypot(*pts[b].T) - 1).max() < 3.5e-5
    area = float(signed_volumes(pts, cells).sum())
    assert abs(area - math.pi) < 5e-4
    assert (signed_volumes(pts, cells) > 0).all()
    info = res.info
    assert info.boundary_distance is not None and info.boundary_distance < 1e-9
    area_in = float(signed_volumes(d["points"], d["cells"]).sum())
    assert info.area_change == pytest.approx(area - area_in, abs=1e-12)


def test_inclusion_interface_on_the_circle_materials_kept():
    d = gmsh_shapes.inclusion(0.1, 0.3)
    mesh = odtmesh.Mesh(d["points"], d["cells"], labels=d["labels"])
    res = adapt(mesh, "iso", vertices=3000)
    pts, cells = np.asarray(res.mesh.points), np.asarray(res.mesh.cells)
    lab = np.asarray(res.mesh.labels)
    assert set(np.unique(lab)) == set(np.unique(d["labels"]))
    inner = lab == 2
    on_in = np.zeros(len(pts), dtype=bool)
    on_out = np.zeros(len(pts), dtype=bool)
    on_in[cells[inner].ravel()] = True
    on_out[cells[~inner].ravel()] = True
    itf = np.flatnonzero(on_in & on_out)
    assert len(itf) > 2 * 19
    assert np.abs(np.hypot(*pts[itf].T) - 0.3).max() < 1e-4
    vol = signed_volumes(pts, cells)
    assert abs(vol[inner].sum() - math.pi * 0.09) < 5e-4
    assert abs(vol[~inner].sum() - (4 - math.pi * 0.09)) < 5e-4
    # the square's sides stay straight: its boundary vertices on them exactly
    b = _boundary_vertices(cells)
    assert np.min(np.abs(np.c_[pts[b] - 1, pts[b] + 1]), axis=1).max() < 1e-15


def test_polygon_gets_no_placement():
    d = gmsh_shapes.polygon()
    mesh = odtmesh.Mesh(d["points"], d["cells"])
    assert Placement.attach(WorkingMesh(mesh), mesh) is None  # adapt exactly as before
    res = adapt(mesh, "iso", vertices=600)
    assert res.info.boundary_distance < 1e-12
    assert abs(res.info.area_change) < 1e-12


def test_curved_split_falls_back_to_the_chord():
    """A curved point that would leave a poor cell: the chord's midpoint instead."""
    d = gmsh_shapes.disk(0.2)
    mesh = odtmesh.Mesh(d["points"], d["cells"])
    wm = WorkingMesh(mesh)
    place = Placement.attach(wm, mesh)
    assert place is not None
    fe = place.feature_edges(wm)[:3]
    x = 0.5 * (wm.points[fe[:, 0]] + wm.points[fe[:, 1]])
    at, hints = place.split_points(wm, fe, x)
    assert (hints >= 0).all() and np.abs(np.hypot(*at.T) - 1).max() < 1e-9
    # push the curved points across the opposite vertex: every one must fall back
    inward = x + 50 * (x - at)
    new = wm.split_edges(fe, at=inward)
    assert wm.split_fallbacks == 3
    assert np.allclose(wm.points[new], x)
    wm.check()
