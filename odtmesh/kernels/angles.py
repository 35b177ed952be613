"""Triangle angles in the metric of f, compiled: what the 2D angle guard measures.

An angle in the metric H is the angle after the map x -> H^(1/2) x: its cosine at
vertex p is (u^T H v) / sqrt(u^T H u v^T H v), u and v the edges from p. The guard
compares cosines: the largest cosine of a triangle is its smallest angle.
"""

from __future__ import annotations

import math

from odtmesh.kernels.compiled import FAST, njit
from odtmesh.kernels.simplex import face_normal, form2, tet_volume, tri_metric

#: rounding allowed in the angle guard's cosines (cocircular quadrilaterals)
GUARD_TOL = 1e-12


@njit(cache=True, inline="always")
def corner_cos(points, a, b, c):
    """Cosine of the triangle (a, b, c)'s angle at a, Euclidean (NaN when degenerate)."""
    u0 = points[b, 0] - points[a, 0]
    u1 = points[b, 1] - points[a, 1]
    v0 = points[c, 0] - points[a, 0]
    v1 = points[c, 1] - points[a, 1]
    return (u0 * v0 + u1 * v1) / math.sqrt((u0 * u0 + u1 * u1) * (v0 * v0 + v1 * v1))


@njit(cache=True, fastmath=FAST)
def _corner_cos(points, m00, m01, m11, p, q, r):
    """Cosine of the triangle's angle at p, in the metric m."""
    u0 = points[q, 0] - points[p, 0]
    u1 = points[q, 1] - points[p, 1]
    v0 = points[r, 0] - points[p, 0]
    v1 = points[r, 1] - points[p, 1]
    uv = m00 * u0 * v0 + m01 * (u0 * v1 + u1 * v0) + m11 * u1 * v1
    uu = form2(m00, m01, m11, u0, u1)
    vv = form2(m00, m01, m11, v0, v1)
    if not uu * vv > 0.0:
        return 1.0
    return uv / math.sqrt(uu * vv)


@njit(cache=True, fastmath=FAST)
def tri_max_cos(points, h, a, b, c):
    """Cosine of the smallest angle of triangle (a, b, c) measured in the metric of f: the
    one Hessian h (1, 2, 2), or the mean of its vertices' (h of shape (N, 2, 2))."""
    m00, m01, m11 = tri_metric(h, a, b, c)
    return max(
        _corner_cos(points, m00, m01, m11, a, b, c),
        max(
            _corner_cos(points, m00, m01, m11, b, c, a), _corner_cos(points, m00, m01, m11, c, a, b)
        ),
    )


@njit(cache=True, fastmath=FAST)
def tri_min_sin(points, h, a, b, c):
    """Sine of the smallest angle of triangle (a, b, c) in the metric of f (as
    ``tri_max_cos``), from 4 |tau|^2 = det(m) cross^2 and sin = 2 |tau| / (product of the
    two longer edges): unlike the cosine it tells tiny angles apart."""
    m00, m01, m11 = tri_metric(h, a, b, c)
    u0, u1 = points[b, 0] - points[a, 0], points[b, 1] - points[a, 1]
    v0, v1 = points[c, 0] - points[a, 0], points[c, 1] - points[a, 1]
    w0, w1 = points[c, 0] - points[b, 0], points[c, 1] - points[b, 1]
    uu = form2(m00, m01, m11, u0, u1)
    vv = form2(m00, m01, m11, v0, v1)
    ww = form2(m00, m01, m11, w0, w1)
    cross = u0 * v1 - u1 * v0
    prod = uu * vv * ww
    if not prod > 0.0:
        return 0.0
    s2 = (m00 * m11 - m01 * m01) * cross * cross * min(uu, min(vv, ww)) / prod
    return math.sqrt(min(max(s2, 0.0), 1.0))


@njit(cache=True, fastmath=FAST, inline="always")
def tri_exceeds_at(points, h, a, b, c, i, y0, y1, lim):
    """Whether ``tri_max_cos`` of triangle (a, b, c), with its vertex i (one of a, b, c)
    placed at y, is above lim, i.e. whether its smallest angle (metric of f) is below
    t = arccos(lim). No roots and no writes: the smallest angle is opposite the shortest
    edge, and for angles up to 90 degrees it is below t iff its sine is, where
    sin = 2 |tau| / (product of the two longer edges): 4 |tau|^2 = det(m) cross^2."""
    if lim < 0.0:
        return True  # t > 90 degrees: every triangle has an angle of at most 60
    m00, m01, m11 = tri_metric(h, a, b, c)
    ax, ay = (y0, y1) if a == i else (points[a, 0], points[a, 1])
    bx, by = (y0, y1) if b == i else (points[b, 0], points[b, 1])
    cx, cy = (y0, y1) if c == i else (points[c, 0], points[c, 1])
    u0, u1 = bx - ax, by - ay
    v0, v1 = cx - ax, cy - ay
    w0, w1 = cx - bx, cy - by
    uu = form2(m00, m01, m11, u0, u1)
    vv = form2(m00, m01, m11, v0, v1)
    ww = form2(m00, m01, m11, w0, w1)
    cross = u0 * v1 - u1 * v0
    shortest = min(uu, min(vv, ww))
    longer = uu * vv * ww / shortest if shortest > 0.0 else 0.0
    return (m00 * m11 - m01 * m01) * cross * cross <= (1.0 - lim * lim) * longer


@njit(cache=True, fastmath=FAST)
def _outward(p, i, j, m, o):
    """Unit normal of the face ijm pointing away from vertex o; (0, 0, 0) if degenerate."""
    n0, n1, n2 = face_normal(p, i, j, m)
    side = n0 * (p[o, 0] - p[i, 0]) + n1 * (p[o, 1] - p[i, 1]) + n2 * (p[o, 2] - p[i, 2])
    ln = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if ln == 0.0 or side == 0.0:
        return 0.0, 0.0, 0.0
    sg = -1.0 / ln if side > 0.0 else 1.0 / ln
    return n0 * sg, n1 * sg, n2 * sg


@njit(cache=True, fastmath=FAST)
def cos_range(p, a, b, c, d):
    """Cosines of the smallest and of the largest dihedral angle of the tetrahedron
    (1 and 1 when it is flat). The dihedral angle at the edge of two faces is pi minus
    the angle between their outward normals."""
    x0, x1, x2 = _outward(p, b, c, d, a)
    y0, y1, y2 = _outward(p, a, c, d, b)
    z0, z1, z2 = _outward(p, a, b, d, c)
    w0, w1, w2 = _outward(p, a, b, c, d)
    if (
        (x0 == 0.0 and x1 == 0.0 and x2 == 0.0)
        or (y0 == 0.0 and y1 == 0.0 and y2 == 0.0)
        or (z0 == 0.0 and z1 == 0.0 and z2 == 0.0)
        or (w0 == 0.0 and w1 == 0.0 and w2 == 0.0)
    ):
        return 1.0, 1.0
    c1 = -(x0 * y0 + x1 * y1 + x2 * y2)
    c2 = -(x0 * z0 + x1 * z1 + x2 * z2)
    c3 = -(x0 * w0 + x1 * w1 + x2 * w2)
    c4 = -(y0 * z0 + y1 * z1 + y2 * z2)
    c5 = -(y0 * w0 + y1 * w1 + y2 * w2)
    c6 = -(z0 * w0 + z1 * w1 + z2 * w2)
    hi = max(max(max(c1, c2), max(c3, c4)), max(c5, c6))
    lo = min(min(min(c1, c2), min(c3, c4)), min(c5, c6))
    return min(hi, 1.0), max(lo, -1.0)


#: ``tet_clear_of``'s margins: relative, for the rounding of its own products, and
#: absolute on a sine squared, far above the rounding of ``max_cos`` (about 1e-16 near 1)
CLEAR_RTOL = 1e-12
CLEAR_ATOL = 1e-12


@njit(cache=True, inline="always")
def tet_clear_of(p, a, b, c, d, lim):
    """Whether the tetrahedron's smallest dihedral angle is surely at least arccos(lim)
    (0 <= lim <= 1), i.e. ``max_cos`` at most lim, by a bound without roots: every
    dihedral angle's sine is 3 |T| |e| / (2 A_1 A_2) (A_1, A_2 the areas of the faces at
    the edge e), each A_i at most |e| L / 2 with L the longest edge, so every sine is at
    least b = 6 |T| / L^3, and max_cos at most sqrt(1 - b^2). False means only that the
    bound does not tell."""
    l2 = 0.0
    vs = (a, b, c, d)
    for i in range(4):
        for j in range(i + 1, 4):
            x = vs[i]
            y = vs[j]
            e0 = p[x, 0] - p[y, 0]
            e1 = p[x, 1] - p[y, 1]
            e2 = p[x, 2] - p[y, 2]
            l2 = max(l2, e0 * e0 + e1 * e1 + e2 * e2)
    v6 = 6.0 * tet_volume(p, a, b, c, d)
    return v6 * v6 * (1.0 - CLEAR_RTOL) > (1.0 - lim * lim + CLEAR_ATOL) * l2 * l2 * l2


@njit(cache=True, fastmath=FAST)
def max_cos(p, a, b, c, d):
    """Cosine of the smallest dihedral angle of the tetrahedron (1 when flat)."""
    return cos_range(p, a, b, c, d)[0]
