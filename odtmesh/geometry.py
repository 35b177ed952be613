"""Vectorised simplex geometry in any dimension d (2 and 3 are used).

Array convention (see ``odtmesh/__init__.py``): points (N, d), cells (M, d+1).
"""

from __future__ import annotations

import math

import numpy as np


def signed_volumes(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Signed volume of every simplex: det[x1-x0, ..., xd-x0] / d!."""
    x = points[cells]
    e = x[:, 1:, :] - x[:, :1, :]
    d = points.shape[1]
    if d == 2:
        det = e[:, 0, 0] * e[:, 1, 1] - e[:, 0, 1] * e[:, 1, 0]
    elif d == 3:
        det = np.einsum("ij,ij->i", e[:, 0], np.cross(e[:, 1], e[:, 2]))
    else:
        det = np.linalg.det(e)
    return det / math.factorial(d)


def facet_normals(facet: np.ndarray) -> np.ndarray:
    """Area-weighted normals of facets given as (P, d, d) vertex coordinates.

    The magnitude is the facet's (d-1)-volume; the sign is arbitrary (callers orient it).
    """
    d = facet.shape[-1]
    if d == 2:
        e = facet[:, 1] - facet[:, 0]
        return np.stack([-e[:, 1], e[:, 0]], axis=1)
    if d == 3:
        return 0.5 * np.cross(facet[:, 1] - facet[:, 0], facet[:, 2] - facet[:, 0])
    raise NotImplementedError(f"dimension {d}")


def volume_gradients(x: np.ndarray, facet: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Volume and its gradient with respect to the free vertex x of each simplex.

    ``x`` (P, d) is the free vertex, ``facet`` (P, d, d) the opposite facet. The volume of
    the simplex is affine in x: |tau|(y) = g . (y - facet[0]) with the constant gradient
    g = |F| / d * n, n the unit normal of the facet pointing towards x. Returns
    (|tau|, g); |tau| is positive when x lies on the side the normal was oriented to, so
    for a positively oriented mesh g is the gradient used in eqs. (16)/(17).
    """
    d = x.shape[1]
    nrm = facet_normals(facet) / d
    side = np.einsum("ij,ij->i", nrm, x - facet[:, 0])
    g = np.where(side[:, None] < 0, -nrm, nrm)
    return np.abs(side), g


def triangle_angles(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Interior angles (M, 3) in degrees of triangles; angle k at local vertex k."""
    x = points[cells]
    out = np.empty((len(cells), 3))
    for k in range(3):
        u = x[:, (k + 1) % 3] - x[:, k]
        v = x[:, (k + 2) % 3] - x[:, k]
        if x.shape[2] == 2:
            cr = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        else:
            cr = np.linalg.norm(np.cross(u, v), axis=1)
        out[:, k] = np.degrees(np.arctan2(cr, np.einsum("ij,ij->i", u, v)))
    return out


def angle_range(points: np.ndarray, cells: np.ndarray) -> tuple[float, float]:
    """(min, max) angle in degrees over the mesh: triangle angles in 2D."""
    if len(cells) == 0:
        return float("nan"), float("nan")
    if cells.shape[1] != 3 or points.shape[1] != 2:
        raise NotImplementedError("angles of simplices other than planar triangles")
    from .kernels import triangle_angle_range

    lo, hi = triangle_angle_range(np.ascontiguousarray(points, dtype=np.float64), cells)
    return float(lo), float(hi)
