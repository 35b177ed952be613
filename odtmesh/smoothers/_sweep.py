"""The sweep kernel: binds the smoothers' target formulas to the feasibility rule.

The only place where smoother kinds are dispatched; the driver passes ``Smoother.kind``.
"""

from __future__ import annotations

from numba import njit, prange

from ..kernels import (
    CVT1,
    CVT2,
    FAST,
    LAPLACE,
    ODT1,
    angle_guard,
    feasible,
    hidx,
    on_surface,
)
from .cvt import centroid_target
from .laplace import laplace_target, laplace_target_2d
from .odt import odt_target


@njit(cache=True, parallel=True, fastmath=FAST)
def sweep(
    points,
    cells,
    ptr,
    inc_t,
    inc_k,
    order,
    class_ptr,
    kind,
    h,
    hinv,
    eye,
    dens,
    aptr,
    adj,
    frac,
    slides,
    floor_cos,
    gh,
    ckind,
    cdir,
    c0,
    c1,
    apply,
    out,
):
    """Colour classes c0 .. c1-1 of one Gauss-Seidel sweep, one after another, each class
    in parallel (its vertices share no cell). With ``apply`` the vertices move and the
    number moved is returned; otherwise the new positions of class c0's vertices are
    written to ``out`` (V, 3) and nothing moves. A move never makes the smallest angle of
    the star (triangles: in the metric ``gh`` of f, see ``kernels.tri_max_cos``;
    tetrahedra: dihedral) smaller than min(floor, before), floor_cos being the floor's
    cosine (1: no guard). ``ckind``/``cdir`` (3D --free-boundary, else empty):
    boundary vertices of kind 1 move within the plane of normal cdir[i], of kind 2 along
    the line of direction cdir[i] (``odtmesh.surface``)."""
    d = points.shape[1]
    moved = 0
    for c in range(c0, c1):
        for j in prange(class_ptr[c], class_ptr[c + 1]):
            i = order[j]
            hi = hidx(h, i)
            total = -1.0
            if kind == LAPLACE and d == 2:
                t0, t1, t2 = laplace_target_2d(i, points, cells, ptr, inc_t, inc_k)
            elif kind == LAPLACE:
                t0, t1, t2 = laplace_target(i, points, aptr, adj)
            elif kind == CVT1:
                t0, t1, t2 = centroid_target(i, points, cells, ptr, inc_t, inc_k, 0, dens)
            elif kind == CVT2:
                t0, t1, t2 = centroid_target(i, points, cells, ptr, inc_t, inc_k, 1, dens)
            else:
                t0, t1, t2, total = odt_target(i, points, cells, ptr, inc_t, inc_k, h[hi], hinv[hi])
            metric = hinv[hi] if kind == ODT1 else eye
            nslides = slides
            if ckind.shape[0] > 0 and ckind[i] > 0:
                t0, t1, t2 = on_surface(
                    i, points, t0, t1, t2, ckind[i], cdir, metric, h[hi] if kind == ODT1 else eye
                )
                nslides = 0  # the slides could leave the plane
            p0, p1, p2 = feasible(
                i, points, cells, ptr, inc_t, inc_k, t0, t1, t2, metric, frac, nslides, total
            )
            if floor_cos < 1.0:
                p0, p1, p2 = angle_guard(i, points, cells, ptr, inc_t, gh, p0, p1, p2, floor_cos)
            if not apply:
                out[j - class_ptr[c0], 0] = p0
                out[j - class_ptr[c0], 1] = p1
                out[j - class_ptr[c0], 2] = p2
            elif p0 != points[i, 0] or p1 != points[i, 1] or (d == 3 and p2 != points[i, 2]):
                points[i, 0] = p0
                points[i, 1] = p1
                if d == 3:
                    points[i, 2] = p2
                moved += 1
    return moved
