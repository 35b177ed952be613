"""--free-boundary on tetrahedra: vertices slide within planar boundary patches and along
straight feature edges; corners and curved pieces stay fixed; the domain is unchanged."""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

import odtmesh
from odtmesh.smoothing.surface import FIXED, INTERIOR, LINE, PLANE, constraints


def cube_with_edges(seed=0, n_edge=5, n_face=25, n_in=200):
    rng = np.random.default_rng(seed)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    pts = [corners]
    for ax in range(3):
        for a in (0.0, 1.0):
            for b in (0.0, 1.0):
                q = np.zeros((n_edge, 3))
                q[:, ax] = rng.uniform(0.1, 0.9, n_edge)
                others = [j for j in range(3) if j != ax]
                q[:, others[0]], q[:, others[1]] = a, b
                pts.append(q)
        for v in (0.0, 1.0):
            q = rng.uniform(0.1, 0.9, (n_face, 3))
            q[:, ax] = v
            pts.append(q)
    pts.append(rng.uniform(0.05, 0.95, (n_in, 3)))
    pts = np.vstack(pts)
    cells = Delaunay(pts).simplices
    x = pts[cells]
    vol = np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])
    return pts, cells[np.abs(vol) > 1e-12]


def on_faces(p):
    return np.isin(p, [0.0, 1.0]).sum(axis=1)


def test_classification_of_a_cube():
    pts, cells = cube_with_edges()
    m = odtmesh.Mesh(pts, cells)
    kind, d = constraints(m)
    exact = on_faces(pts)
    assert np.all(kind[exact == 3] == FIXED)
    assert np.all(kind[exact == 2] == LINE)
    assert np.all(kind[exact == 1] == PLANE)
    assert np.all(kind[exact == 0] == INTERIOR)
    # the normals and directions are the axes
    for v in np.flatnonzero(exact == 1):
        assert np.array_equal(np.abs(d[v]), np.isin(pts[v], [0.0, 1.0]).astype(float))
    for v in np.flatnonzero(exact == 2):
        assert np.array_equal(np.abs(d[v]), (~np.isin(pts[v], [0.0, 1.0])).astype(float))


def test_free_boundary_keeps_the_cube():
    pts, cells = cube_with_edges(1)
    m = odtmesh.Mesh(pts, cells)
    fixed = odtmesh.smooth(m, "odt1", sweeps=8, options=odtmesh.SmoothOptions(slivers=False))
    free = odtmesh.smooth(
        m, "odt1", sweeps=8, free_boundary=True, options=odtmesh.SmoothOptions(slivers=False)
    )
    p = np.asarray(free.mesh.points)
    out = odtmesh.Mesh(p, free.mesh.cells)
    exact = on_faces(pts)
    # corners fixed; edge vertices keep two coordinates, face vertices one, exactly
    assert np.array_equal(p[exact == 3], pts[exact == 3])
    face_coords = np.isin(pts, [0.0, 1.0])
    assert np.array_equal(p[face_coords], pts[face_coords])
    assert np.all((p >= 0) & (p <= 1))
    moved = np.any(p != pts, axis=1)
    assert moved[exact == 1].any() and moved[exact == 2].any()
    assert abs(np.abs(out.volumes).sum() - 1.0) < 1e-12
    assert sum(r.boundary_moved for r in free.records) > 0
    e = [r.error for r in free.records]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(e, e[1:]))
    assert free.records[-1].error < fixed.records[-1].error


def test_curved_boundary_pieces_stay_fixed():
    pts, cells = cube_with_edges(2)
    top = (pts[:, 2] == 1) & (pts[:, 0] > 0) & (pts[:, 0] < 1)
    pts = pts.copy()
    pts[top, 2] += 0.1 * pts[top, 0] * (1 - pts[top, 0])  # bend the top face
    m = odtmesh.Mesh(pts, cells)
    kind, _ = constraints(m)
    inner = top & (pts[:, 1] > 0) & (pts[:, 1] < 1)
    assert np.all(kind[inner] == FIXED)
    r = odtmesh.smooth(
        m, "odt1", sweeps=3, free_boundary=True, options=odtmesh.SmoothOptions(slivers=False)
    )
    assert np.array_equal(np.asarray(r.mesh.points)[inner], pts[inner])


def test_gmsh_box_with_surface_triangles(tmp_path):
    """A gmsh volume mesh with a physical surface: --free-boundary moves the surface
    vertices within the box's faces and along its edges; the triangles stay the same
    faces of the tetrahedra."""
    import gmsh
    import meshio
    from click.testing import CliRunner

    from odtmesh.cli.group import cli

    path = tmp_path / "box.msh"
    gmsh.initialize(["-v", "0"])
    try:
        gmsh.model.add("box")
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [1], 5)
        gmsh.model.addPhysicalGroup(2, [s for _, s in gmsh.model.getEntities(2)], 9)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.25)
        gmsh.model.mesh.generate(3)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    out = tmp_path / "o.msh"
    r = CliRunner().invoke(cli, ["smooth", str(path), "-o", str(out), "--free-boundary", "-q"])
    assert r.exit_code == 0, r.stderr
    a, b = meshio.read(path), meshio.read(out)
    tri = b.cells_dict["triangle"]
    assert np.array_equal(a.cells_dict["triangle"], tri)
    faces = {frozenset(np.delete(x, j).tolist()) for x in b.cells_dict["tetra"] for j in range(4)}
    assert all(frozenset(f) in faces for f in tri.tolist())
    v = np.unique(tri)
    exact = np.isin(a.points[v], [0.0, 1.0])
    assert np.array_equal(b.points[v][exact], a.points[v][exact])
    assert np.any(b.points[v] != a.points[v])
