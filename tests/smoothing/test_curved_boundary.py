"""``--free-boundary`` in 2D on the geometric model: sliders on curved pieces move on the
model's cubic (a gmsh OCC disk), polygons slide on their sides exactly as before."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gmsh")
import gmsh_shapes  # noqa: E402

import odtmesh  # noqa: E402
from odtmesh.kernels.simplex import signed_volumes  # noqa: E402
from odtmesh.smoothing.boundary import AREA_TOLERANCE, curves  # noqa: E402
from odtmesh.smoothing.driver import smooth  # noqa: E402


def _boundary(cells):
    e = np.sort(np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
    u, c = np.unique(e, axis=0, return_counts=True)
    return np.unique(u[c == 1])


def test_disk_sliders_stay_on_the_circle_and_do_better():
    d = gmsh_shapes.disk(0.2)
    mesh = odtmesh.Mesh(d["points"], d["cells"])
    free = smooth(mesh, free_boundary=True)
    fixed = smooth(mesh)
    pts = np.asarray(free.mesh.points)
    b = _boundary(np.asarray(mesh.cells))
    moved = np.linalg.norm(pts[b] - np.asarray(mesh.points)[b], axis=1) > 1e-9
    assert moved.sum() >= len(b) // 2
    assert np.abs(np.hypot(*pts[b].T) - 1).max() < 1e-8  # the model's accuracy (1e-9)
    assert free.records[-1].error <= fixed.records[-1].error
    assert free.records[-1].min_angle >= fixed.records[-1].min_angle
    area_in = signed_volumes(np.asarray(mesh.points), np.asarray(mesh.cells)).sum()
    area = signed_volumes(pts, np.asarray(free.mesh.cells))
    assert (area > 0).all()
    assert abs(area.sum() - area_in) <= AREA_TOLERANCE * area_in


def test_polygon_curves_have_no_model_cubics():
    d = gmsh_shapes.polygon()
    cv = curves(odtmesh.Mesh(d["points"], d["cells"]))
    assert cv.knot_ctrl is None and cv.knot_curved is None  # the polyline, as before
    cv = curves(odtmesh.Mesh(*(gmsh_shapes.disk(0.2)[k] for k in ("points", "cells"))))
    assert cv.knot_curved is not None and cv.knot_curved.all()
    # the cubic of each knot interval starts and ends at its knots
    assert np.allclose(cv.knot_ctrl[:, 0], cv.knot_xy[:-1])
    assert np.allclose(cv.knot_ctrl[:, 3], cv.knot_xy[1:])
