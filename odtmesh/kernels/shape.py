"""Shape measures of cells and edges, in a metric: edge lengths, the mean ratio of
triangles and tetrahedra (compiled, for the adaptation's shape rule, the flips and the
shell removals), and the radius and edge ratios of triangles and tetrahedra (numpy, for
the reports and plots)."""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.compiled import FAST, njit
from odtmesh.kernels.simplex import (
    cell_tensor_entry,
    det3,
    form2,
    form3,
    tet_volumes,
    tri_area,
    tri_metric,
    volume_of,
)


@njit(cache=True)
def metric_length(points, mets, a, b):
    """Length of edge ab in the metric: sqrt(e^T M e), M the mean of its ends' tensors
    (``mets`` (N, d, d), or (1, d, d) for one tensor everywhere)."""
    d = points.shape[1]
    s = 0.0
    one = mets.shape[0] == 1
    for i in range(d):
        ei = points[b, i] - points[a, i]
        for j in range(d):
            ej = points[b, j] - points[a, j]
            if one:
                m = mets[0, i, j]
            else:
                m = 0.5 * (mets[a, i, j] + mets[b, i, j])
            s += ei * m * ej
    return np.sqrt(max(s, 0.0))


@njit(cache=True, fastmath=FAST)
def tet_mean_ratio(points, mets, v):
    """Mean ratio of the tetrahedron with vertex ids v in the metric M, the mean of its
    vertices' tensors (``mets`` (N, 3, 3), or (1, 3, 3) for one): 12 (3 |T|_M)^(2/3)
    over the sum of its six squared edge lengths in M, |T|_M = |T| sqrt(det M). 1 for
    the regular tetrahedron (in M), 0 for a flat one; invariant under scaling M."""
    if mets.shape[0] == 1:
        m00, m01, m02 = mets[0, 0, 0], mets[0, 0, 1], mets[0, 0, 2]
        m11, m12, m22 = mets[0, 1, 1], mets[0, 1, 2], mets[0, 2, 2]
    else:
        vs = (v[0], v[1], v[2], v[3])
        m00 = cell_tensor_entry(mets, vs, 0, 0)
        m01 = cell_tensor_entry(mets, vs, 0, 1)
        m02 = cell_tensor_entry(mets, vs, 0, 2)
        m11 = cell_tensor_entry(mets, vs, 1, 1)
        m12 = cell_tensor_entry(mets, vs, 1, 2)
        m22 = cell_tensor_entry(mets, vs, 2, 2)
    s = 0.0
    for i in range(4):
        for j in range(i + 1, 4):
            a = v[i]
            b = v[j]
            s += form3(m00, m01, m02, m11, m12, m22, points[b, 0] - points[a, 0],
                       points[b, 1] - points[a, 1], points[b, 2] - points[a, 2])  # fmt: skip
    det = det3(m00, m01, m02, m01, m11, m12, m02, m12, m22)
    vol = abs(volume_of(points, v)) * np.sqrt(max(det, 0.0))
    if not s > 0.0:
        return 0.0
    return 12.0 * (3.0 * vol) ** (2.0 / 3.0) / s


@njit(cache=True, fastmath=FAST)
def tri_mean_ratio(points, mets, a, b, c):
    """Mean ratio of the triangle (a, b, c) in the metric M, the mean of its vertices'
    tensors (``mets`` (N, 2, 2), or (1, 2, 2) for one; ``simplex.tri_metric``): 4 sqrt(3)
    |T|_M over the sum of its three squared edge lengths in M, |T|_M = |T| sqrt(det M).
    1 for the equilateral triangle (in M), 0 for a flat one; invariant under scaling M."""
    m00, m01, m11 = tri_metric(mets, a, b, c)
    s = form2(m00, m01, m11, points[b, 0] - points[a, 0], points[b, 1] - points[a, 1])
    s += form2(m00, m01, m11, points[c, 0] - points[b, 0], points[c, 1] - points[b, 1])
    s += form2(m00, m01, m11, points[a, 0] - points[c, 0], points[a, 1] - points[c, 1])
    if not s > 0.0:
        return 0.0
    area = abs(tri_area(points, a, b, c)) * np.sqrt(max(m00 * m11 - m01 * m01, 0.0))
    return 4.0 * np.sqrt(3.0) * area / s


@njit(cache=True)
def mean_ratios(points, mets, cells):
    """The mean ratio in the metric of every cell (M, 3) or (M, 4): ``tri_mean_ratio``,
    ``tet_mean_ratio``."""
    out = np.empty(len(cells))
    if cells.shape[1] == 3:
        for t in range(len(cells)):
            out[t] = tri_mean_ratio(points, mets, cells[t, 0], cells[t, 1], cells[t, 2])
    else:
        for t in range(len(cells)):
            out[t] = tet_mean_ratio(points, mets, cells[t])
    return out


@njit(cache=True)
def edge_lengths(points, mets, edges):
    """``metric_length`` of every edge (E, 2)."""
    out = np.empty(len(edges))
    for e in range(len(edges)):
        out[e] = metric_length(points, mets, edges[e, 0], edges[e, 1])
    return out


def triangle_shape(points: np.ndarray, cells: np.ndarray, h: np.ndarray | None = None):
    """Per triangle: radius ratio 2r/R (1 for equilateral) and the ratio of the longest to
    the shortest edge measured in the metric h (Euclidean when None)."""
    x = points[cells]
    e = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 1], x[:, 0] - x[:, 2]], axis=1)
    lengths = np.linalg.norm(e, axis=2)
    area = 0.5 * np.abs(e[:, 0, 0] * e[:, 1, 1] - e[:, 0, 1] * e[:, 1, 0])
    a, b, c = lengths.T
    s = (a + b + c) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        r = area / s
        big_r = a * b * c / (4 * area)
        rr = np.where(area > 0, 2 * r / big_r, 0.0)
        hm = np.eye(points.shape[1]) if h is None else h
        lm = np.sqrt(np.einsum("mki,ij,mkj->mk", e, hm, e))
        ratio = lm.max(axis=1) / lm.min(axis=1)
    return rr, ratio


def tetra_shape(points: np.ndarray, cells: np.ndarray, h: np.ndarray | None = None):
    """Per tetrahedron: radius ratio 3r/R (1 for the regular one) and the ratio of the
    longest to the shortest edge in the metric h (Euclidean when None)."""
    x = points[cells]
    vol = np.abs(tet_volumes(x))
    area = np.zeros(len(cells))
    for k in range(4):
        f = np.delete(x, k, axis=1)
        area += 0.5 * np.linalg.norm(np.cross(f[:, 1] - f[:, 0], f[:, 2] - f[:, 0]), axis=1)
    # circumradius: |a|^2 (b x c) + |b|^2 (c x a) + |c|^2 (a x b) over 12 V, edges from x0
    a, b, c = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]
    num = (
        (a * a).sum(1)[:, None] * np.cross(b, c)
        + (b * b).sum(1)[:, None] * np.cross(c, a)
        + (c * c).sum(1)[:, None] * np.cross(a, b)
    )
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    e = np.stack([x[:, j] - x[:, i] for i, j in pairs], axis=1)
    hm = np.eye(3) if h is None else h
    with np.errstate(divide="ignore", invalid="ignore"):
        r_in = 3 * vol / area
        r_out = np.linalg.norm(num, axis=1) / (12 * vol)
        rr = np.where(vol > 0, 3 * r_in / r_out, 0.0)
        lm = np.sqrt(np.einsum("mki,ij,mkj->mk", e, hm, e))
        ratio = lm.max(axis=1) / lm.min(axis=1)
    return rr, ratio
