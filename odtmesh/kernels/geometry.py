"""Vectorised simplex geometry in any dimension d (2 and 3 are used).

Array convention (see ``odtmesh/__init__.py``): points (N, d), cells (M, d+1).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np


def facet_keys(f: np.ndarray) -> np.ndarray:
    """One opaque, order-independent key per row of vertex ids (for matching facets)."""
    f = np.ascontiguousarray(np.sort(np.asarray(f, dtype=np.int64), axis=1))
    return f.view(np.dtype((np.void, 8 * f.shape[1]))).ravel()


def cell_facets(cells: np.ndarray) -> np.ndarray:
    """The facets ((d+1) M, d) of cells (M, d+1): block k holds each cell's facet opposite
    its local vertex k, the other vertices in their order."""
    return np.concatenate([np.delete(cells, k, axis=1) for k in range(cells.shape[1])])


def edge_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """One int64 key per edge (a, b) of a mesh of n vertices, independent of the order of
    its ends: min * n + max (sortable, unlike ``facet_keys``)."""
    return np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)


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


def cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The 2D cross product u_x v_y - u_y v_x over the last axis."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def triangle_angles(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Interior angles (M, 3) in degrees of triangles; angle k at local vertex k."""
    return corner_angles(points[cells])


def corner_angles(x: np.ndarray) -> np.ndarray:
    """Interior angles (M, 3) in degrees of triangles given as vertex coordinates
    (M, 3, d), d = 2 or 3: angle k at vertex k, arctan2(|u x v|, u . v) of its edges."""
    out = np.empty((len(x), 3))
    for k in range(3):
        u = x[:, (k + 1) % 3] - x[:, k]
        v = x[:, (k + 2) % 3] - x[:, k]
        if x.shape[2] == 2:
            cr = np.abs(cross2(u, v))
        else:
            cr = np.linalg.norm(np.cross(u, v), axis=1)
        out[:, k] = np.degrees(np.arctan2(cr, np.einsum("ij,ij->i", u, v)))
    return out


def dihedral_angles(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The six dihedral angles (M, 6) of each tetrahedron, in degrees.

    The angle at the edge shared by faces i and j (opposite vertices i and j) is pi minus
    the angle between the faces' outward normals.
    """
    x = points[cells]
    normals = []
    for k in range(4):
        f = np.delete(x, k, axis=1)
        n = np.cross(f[:, 1] - f[:, 0], f[:, 2] - f[:, 0])
        # point away from the opposite vertex
        flip = np.einsum("ij,ij->i", n, x[:, k] - f[:, 0]) > 0
        n[flip] *= -1
        normals.append(n / np.linalg.norm(n, axis=1, keepdims=True))
    out = np.empty((len(cells), 6))
    for c, (i, j) in enumerate(combinations(range(4), 2)):
        cos = np.clip(np.einsum("ij,ij->i", normals[i], normals[j]), -1.0, 1.0)
        out[:, c] = 180.0 - np.degrees(np.arccos(cos))
    return out


#: "small" angle of the reports, degrees: cells with a (dihedral) angle below it are counted
SMALL_ANGLE = 10.0


def angle_stats(
    points: np.ndarray, cells: np.ndarray, small: float = SMALL_ANGLE
) -> tuple[float, float, int]:
    """(min, max) angle in degrees over the mesh (triangle angles in 2D, dihedral angles
    of tetrahedra in 3D) and the number of cells with an angle below ``small`` degrees."""
    if len(cells) == 0:
        return float("nan"), float("nan"), 0
    pts = np.ascontiguousarray(points, dtype=np.float64)
    cs = float(np.cos(np.radians(small)))
    if cells.shape[1] == 4:
        from odtmesh.kernels.stats import dihedral_stats

        lo, hi, n = dihedral_stats(pts, np.ascontiguousarray(cells, dtype=np.int64), cs)
        return float(lo), float(hi), int(n)
    if cells.shape[1] != 3 or points.shape[1] != 2:
        raise NotImplementedError("angles of simplices other than planar triangles")
    from odtmesh.kernels.stats import triangle_angle_range

    lo, hi, n = triangle_angle_range(pts, cells, cs)
    return float(lo), float(hi), int(n)


def _spread_bits(x: np.ndarray, d: int) -> np.ndarray:
    """Interleave zeros into the bits of x (uint64): one gap (d = 2) or two (d = 3)."""
    u = np.uint64
    if d == 2:
        x = (x | (x << u(16))) & u(0x0000FFFF0000FFFF)
        x = (x | (x << u(8))) & u(0x00FF00FF00FF00FF)
        x = (x | (x << u(4))) & u(0x0F0F0F0F0F0F0F0F)
        x = (x | (x << u(2))) & u(0x3333333333333333)
        return (x | (x << u(1))) & u(0x5555555555555555)
    x = (x | (x << u(32))) & u(0x1F00000000FFFF)
    x = (x | (x << u(16))) & u(0x1F0000FF0000FF)
    x = (x | (x << u(8))) & u(0x100F00F00F00F00F)
    x = (x | (x << u(4))) & u(0x10C30C30C30C30C3)
    return (x | (x << u(2))) & u(0x1249249249249249)


def spatial_order(points: np.ndarray) -> np.ndarray:
    """A permutation listing the points along a Morton (Z-order) curve.

    Working in this order keeps a vertex's neighbours close in memory, which makes the
    sweep and flip kernels about twice as fast on meshes whose points come in random
    order (benchmarks/README.md). Non-finite coordinates (unused points) sort last.
    """
    d = points.shape[1]
    bits = 31 if d == 2 else 21
    p = np.where(np.isfinite(points), points, np.nan)
    lo = np.nanmin(p, axis=0) if np.isfinite(p).any() else np.zeros(d)
    span = np.nanmax(p - lo) if np.isfinite(p).any() else 1.0
    q = np.nan_to_num((p - lo) / (span if span > 0 else 1.0), nan=1.0)
    q = (np.clip(q, 0.0, 1.0) * (2**bits - 1)).astype(np.uint64)
    code = np.zeros(len(points), dtype=np.uint64)
    for j in range(d):
        code |= _spread_bits(q[:, j], d) << np.uint64(j)
    return np.argsort(code, kind="stable")


def reoriented(cells: np.ndarray, vol: np.ndarray) -> np.ndarray:
    """``cells`` with the rows of negative signed volume ``vol`` reoriented (their first
    two vertices swapped); a copy only if one is."""
    neg = vol < 0
    if np.any(neg):
        cells = np.array(cells, copy=True)
        cells[neg, :2] = cells[neg, 1::-1]
    return cells
