"""Freed boundary vertices of tetrahedral meshes (--free-boundary in 3D).

A boundary vertex whose boundary faces all lie in one plane slides within that plane; a
vertex on a straight feature edge, where exactly two planar patches meet, slides along
the edge's line. Everything else on the boundary stays fixed: corners, vertices of curved
(non-planar) surface pieces, vertices on material interfaces or other constrained faces,
pinned vertices. Planar means the unit normals of the vertex's boundary faces agree to
``PLANAR`` (a few 1e-10 for faces made in one plane).

The move is the smoother's target projected onto the vertex's plane or line in the metric
of its feasibility rule (for odt1, the H-orthogonal projection: the exact minimiser of the
star's error on the plane or line, since with the star's region fixed that error is a
quadratic in the position), then pulled back along the segment until every cell keeps the
volume floor. Moving within the plane (line) and keeping every cell positive keeps the
vertex inside its boundary patch, so the domain is exactly the input's.
"""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.feasibility import FIXED, INTERIOR, LINE, PLANE
from odtmesh.mesh import Mesh

#: tolerance on the unit normals of one planar patch (and on collinear feature edges)
PLANAR = 1e-9


def constraints(mesh: Mesh, pinned: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(kind (N,), direction (N, 3)): INTERIOR for free interior vertices, PLANE with the
    plane's unit normal, LINE with the line's unit direction, FIXED otherwise."""
    return array_constraints(
        np.asarray(mesh.points), np.asarray(mesh.cells), np.asarray(mesh.neighbours),
        np.asarray(mesh.constrained_facets), np.asarray(mesh.fixed), pinned,
    )  # fmt: skip


def array_constraints(
    pts: np.ndarray,
    cells: np.ndarray,
    nbr: np.ndarray,
    cf: np.ndarray,
    fixed: np.ndarray,
    pinned: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``constraints`` of the tetrahedra ``cells`` with neighbours ``nbr`` (-1 across the
    boundary), constrained facets ``cf`` (M, 4) and the vertices that do not move
    otherwise, ``fixed`` (the boundary's among them)."""
    n = len(pts)
    kind = np.where(fixed, FIXED, INTERIOR).astype(np.int64)
    direction = np.zeros((n, 3))
    # boundary faces (outward unit normals); vertices on other constrained faces stay put
    t, k = np.nonzero(nbr < 0)
    faces = np.stack([cells[t, (k + j) % 4] for j in (1, 2, 3)], axis=1)
    x = pts[faces]
    nrm = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    opp = pts[cells[t, k]]
    nrm *= np.where(np.einsum("ij,ij->i", nrm, opp - x[:, 0]) > 0, -1.0, 1.0)[:, None]
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    t2, k2 = np.nonzero(cf & (nbr >= 0))
    inner = np.unique(np.stack([cells[t2, (k2 + j) % 4] for j in (1, 2, 3)]).ravel())
    on_boundary = np.unique(faces.ravel())
    candidates = on_boundary[(kind[on_boundary] == FIXED)]
    if pinned is not None:
        candidates = candidates[~np.asarray(pinned)[candidates]]
    candidates = np.setdiff1d(candidates, inner)
    # faces of each vertex, grouped
    fv = faces.ravel()
    fid = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(fv, kind="stable")
    fv, fid = fv[order], fid[order]
    start = np.searchsorted(fv, np.arange(n + 1))
    for v in candidates:
        f = fid[start[v] : start[v + 1]]
        normals = nrm[f]
        groups = _groups(normals)
        if len(groups) == 1:
            kind[v] = PLANE
            direction[v] = normals[groups[0]].mean(axis=0)
            direction[v] /= np.linalg.norm(direction[v])
            # snap a normal that is an axis to the axis (exact moves in axis planes)
            direction[v] = _snap(direction[v])
        elif len(groups) == 2:
            e = np.cross(normals[groups[0][0]], normals[groups[1][0]])
            if np.linalg.norm(e) <= PLANAR:  # opposite patches (the boundary touches itself)
                continue
            e /= np.linalg.norm(e)
            # the feature edges at v: edges of faces of both groups; they must be two and
            # lie on the line through v along e
            verts = [set(faces[f[g]].ravel().tolist()) for g in groups]
            shared = (verts[0] & verts[1]) - {int(v)}
            if len(shared) != 2:
                continue
            d = pts[list(shared)] - pts[v]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            if np.all(np.abs(np.abs(d @ e) - 1) <= PLANAR):
                kind[v] = LINE
                direction[v] = _snap(e)
    return kind, direction


def _groups(normals: np.ndarray) -> list[np.ndarray]:
    """Indices of the normals grouped by equality (to PLANAR)."""
    left = np.arange(len(normals))
    out = []
    while left.size:
        same = np.linalg.norm(normals[left] - normals[left[0]], axis=1) <= PLANAR
        out.append(left[same])
        left = left[~same]
    return out


def _snap(u: np.ndarray) -> np.ndarray:
    a = np.abs(u)
    j = int(np.argmax(a))
    if abs(a[j] - 1) <= PLANAR:
        out = np.zeros(3)
        out[j] = 1.0
        return out
    return u
