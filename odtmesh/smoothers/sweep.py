"""The sweep core: binds a smoother's target formula to the feasibility rule.

A smoother's file holds its target, ``target(i, points, star, moves) -> (x*, |Omega_i|)``
(|Omega_i| < 0 if it does not compute it), and a compiled ``sweep`` that hands that
target to ``run_classes`` below; numba compiles the two together, so each smoother gets
its own specialised, cached kernel and this file never names a smoother.

Arguments, as the driver builds them (``odtmesh.smoothing.driver``):

- ``star`` = (cells, ptr, inc_t, inc_k): the cells and the vertex -> cell incidence;
- ``moves`` = (h, hinv, dens, aptr, adj): the Hessians (1 or N, d, d) of f and their
  inverses, a density per cell (cvt2's, or the cell weights of odt1 and odt2 in an
  adaptation to a field of tensors; else empty), the ring adjacency in CSR form (when
  the smoother asks for it; else empty);
- ``rules`` = (frac, slides, floor_cos, gh, ckind, cdir, eye): the volume floor and the
  slides of ``feasibility.feasible``, the angle guard's floor and metric
  (``feasibility.angle_guard``), the boundary planes and lines of a 3D free boundary
  (``feasibility.on_surface``; else empty), and the identity matrix (d, d).
"""

from __future__ import annotations

from odtmesh.kernels.compiled import njit, prange
from odtmesh.kernels.feasibility import INTERIOR, angle_guard, feasible, hidx, on_surface


@njit(inline="always")
def run_classes(target, in_metric, points, star, moves, rules, c0, c1, order, class_ptr, apply,
                out):  # fmt: skip
    """Colour classes c0 .. c1-1 of one Gauss-Seidel sweep, one after another, each class
    in parallel (its vertices share no cell). With ``apply`` the vertices move and the
    number moved is returned; otherwise the new positions of class c0's vertices are
    written to ``out`` (V, 3) and nothing moves. The feasible point (18) is found in the
    metric H^-1 when ``in_metric`` (the smoother minimises an error in H), else
    Euclidean. A move never makes the smallest angle of the star (triangles: in the
    metric ``gh`` of f; tetrahedra: dihedral) smaller than min(floor, before), floor_cos
    being the floor's cosine (1: no guard). Boundary vertices of kind PLANE or LINE
    (``ckind``) move within their plane or along their line."""
    cells, ptr, inc_t, inc_k = star
    h, hinv = moves[0], moves[1]
    frac, slides, floor_cos, gh, ckind, cdir, eye = rules
    d = points.shape[1]
    moved = 0
    for c in range(c0, c1):
        for j in prange(class_ptr[c], class_ptr[c + 1]):
            i = order[j]
            hi = hidx(h, i)
            t0, t1, t2, total = target(i, points, star, moves)
            metric = hinv[hi] if in_metric else eye
            nslides = slides
            if ckind.shape[0] > 0 and ckind[i] > INTERIOR:
                m = h[hi] if in_metric else eye
                t0, t1, t2 = on_surface(i, points, t0, t1, t2, ckind[i], cdir, metric, m)
                nslides = 0  # the slides could leave the plane
            p0, p1, p2, settled = feasible(
                i, points, cells, ptr, inc_t, inc_k, t0, t1, t2, metric, frac, nslides, total,
                gh, floor_cos,
            )  # fmt: skip
            if floor_cos < 1.0 and not settled:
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
