"""Meshes of simple OCC shapes made through the gmsh Python API, for the model's tests:
the exact geometry is known (circles, spheres, planes, cylinders), so the reference
values (distances to it) are computed from the shape, independently of odtmesh.

Each function returns a dict: points, cells, labels (materials: the physical group of
each cell), constrained (boundary lines in 2D, boundary triangles in 3D, one per
element of a physical curve/surface) and tags (the physical tag of each constrained row),
and entity (the OCC entity of each constrained row)."""

from __future__ import annotations

import numpy as np


def _start():
    import gmsh

    gmsh.initialize(readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("shape")
    return gmsh


def _collect(gmsh, dim: int) -> dict:
    tags, xyz, _ = gmsh.model.mesh.getNodes()
    order = np.argsort(tags)
    tags, xyz = tags[order], xyz.reshape(-1, 3)[order]
    index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index[tags] = np.arange(len(tags))
    cell_type = 2 if dim == 2 else 4
    facet_type = 1 if dim == 2 else 2
    cells, labels, facets, ftags, fent = [], [], [], [], []
    for d, phys in gmsh.model.getPhysicalGroups():
        for ent in gmsh.model.getEntitiesForPhysicalGroup(d, phys):
            types, _, nodes = gmsh.model.mesh.getElements(d, ent)
            for t, nd in zip(types, nodes):
                if d == dim and t == cell_type:
                    c = index[np.asarray(nd, dtype=np.int64).reshape(-1, dim + 1)]
                    cells.append(c)
                    labels.append(np.full(len(c), phys))
                elif d == dim - 1 and t == facet_type:
                    f = index[np.asarray(nd, dtype=np.int64).reshape(-1, dim)]
                    facets.append(f)
                    ftags.append(np.full(len(f), phys))
                    fent.append(np.full(len(f), ent))
    cells = np.concatenate(cells)
    used = np.unique(cells)
    remap = np.full(len(xyz), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    out = {
        "points": xyz[used, :dim].copy(),
        "cells": remap[cells],
        "labels": np.concatenate(labels),
        "constrained": remap[np.concatenate(facets)] if facets else None,
        "tags": np.concatenate(ftags) if ftags else None,
        "entity": np.concatenate(fent) if fent else None,
    }
    gmsh.finalize()
    return out


def disk(h: float = 0.2) -> dict:
    gmsh = _start()
    s = gmsh.model.occ.addDisk(0, 0, 0, 1, 1)
    gmsh.model.occ.synchronize()
    gmsh.model.addPhysicalGroup(2, [s], 1)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    gmsh.model.mesh.generate(2)
    return _collect(gmsh, 2)


def inclusion(h: float = 0.1, r: float = 0.3) -> dict:
    """A disk of radius r (material 2) inside the square [-1, 1]^2 (material 1)."""
    gmsh = _start()
    sq = gmsh.model.occ.addRectangle(-1, -1, 0, 2, 2)
    d = gmsh.model.occ.addDisk(0, 0, 0, r, r)
    out, _ = gmsh.model.occ.fragment([(2, sq)], [(2, d)])
    gmsh.model.occ.synchronize()
    surfs = [t for dd, t in out if dd == 2]
    inner = [t for t in surfs if abs(gmsh.model.occ.getMass(2, t) - np.pi * r * r) < 1e-6]
    outer = [t for t in surfs if t not in inner]
    gmsh.model.addPhysicalGroup(2, outer, 1)
    gmsh.model.addPhysicalGroup(2, inner, 2)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    gmsh.model.mesh.generate(2)
    return _collect(gmsh, 2)


def polygon(h: float = 0.15) -> dict:
    """An L-shaped hexagon with a slanted side."""
    gmsh = _start()
    xy = [(0, 0), (2, 0), (2, 1), (1, 1.4), (0.6, 2), (0, 2)]
    p = [gmsh.model.occ.addPoint(x, y, 0) for x, y in xy]
    lines = [gmsh.model.occ.addLine(p[i], p[(i + 1) % len(p)]) for i in range(len(p))]
    loop = gmsh.model.occ.addCurveLoop(lines)
    s = gmsh.model.occ.addPlaneSurface([loop])
    gmsh.model.occ.synchronize()
    gmsh.model.addPhysicalGroup(2, [s], 1)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    gmsh.model.mesh.generate(2)
    out = _collect(gmsh, 2)
    out["vertices"] = np.array(xy, dtype=float)
    return out


def ball(h: float = 0.3) -> dict:
    gmsh = _start()
    v = gmsh.model.occ.addSphere(0, 0, 0, 1)
    gmsh.model.occ.synchronize()
    gmsh.model.addPhysicalGroup(3, [v], 1)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    gmsh.model.mesh.generate(3)
    return _collect(gmsh, 3)


#: the part: the box [0, 2] x [0, 1] x [0, 1], a hole of radius HOLE_R along z through
#: (HOLE_X, HOLE_Y), the edge x = 2, y = 1 filleted with radius FILLET_R
HOLE_X, HOLE_Y, HOLE_R, FILLET_R = 0.7, 0.5, 0.25, 0.3


def part(h: float = 0.12) -> dict:
    """The box with a cylindrical hole and a filleted edge, one physical surface per
    face; ``kind`` maps each physical tag to ("plane", normal, offset),
    ("cylinder", axis point, axis direction, radius)."""
    gmsh = _start()
    occ = gmsh.model.occ
    box = occ.addBox(0, 0, 0, 2, 1, 1)
    cyl = occ.addCylinder(HOLE_X, HOLE_Y, 0, 0, 0, 1, HOLE_R)
    cut, _ = occ.cut([(3, box)], [(3, cyl)])
    occ.synchronize()
    vol = cut[0][1]
    # the edge along z at x = 2, y = 1
    edge = []
    for _, t in gmsh.model.getEntities(1):
        x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, t)
        if min(x0, x1) > 2 - 1e-4 and min(y0, y1) > 1 - 1e-4:
            edge.append(t)
    fil = occ.fillet([vol], edge, [FILLET_R])
    occ.synchronize()
    vol = fil[0][1]
    kind = {}
    surfaces = [t for _, t in gmsh.model.getBoundary([(3, vol)], oriented=False)]
    for i, s in enumerate(surfaces):
        gmsh.model.addPhysicalGroup(2, [s], 10 + i)
        typ = gmsh.model.getType(2, s)
        if typ == "Plane":
            c = occ.getCenterOfMass(2, s)
            n = gmsh.model.getNormal(s, [0.5, 0.5])
            kind[10 + i] = ("plane", np.array(n), float(np.dot(n, c)))
        else:
            x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(2, s)
            if x1 - x0 < 1.2 and x1 > 1.9:  # the fillet: axis x = 2 - R, y = 1 - R
                kind[10 + i] = (
                    "cylinder",
                    np.array([2 - FILLET_R, 1 - FILLET_R, 0.0]),
                    np.array([0, 0, 1.0]),
                    FILLET_R,
                )
            else:
                kind[10 + i] = (
                    "cylinder",
                    np.array([HOLE_X, HOLE_Y, 0.0]),
                    np.array([0, 0, 1.0]),
                    HOLE_R,
                )
    gmsh.model.addPhysicalGroup(3, [vol], 1)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    gmsh.model.mesh.generate(3)
    out = _collect(gmsh, 3)
    out["kind"] = kind
    return out


def surface_distance(kind: tuple, x: np.ndarray) -> np.ndarray:
    """Distance of points x from the (unbounded) plane or cylinder ``kind``."""
    if kind[0] == "plane":
        return np.abs(x @ kind[1] - kind[2])
    _, c, a, r = kind
    d = x - c
    d = d - np.outer(d @ a, a)
    return np.abs(np.linalg.norm(d, axis=1) - r)
