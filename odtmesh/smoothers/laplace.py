"""Laplacian smoothing, eq. (10)."""

from __future__ import annotations

from odtmesh.kernels.angles import FAST
from odtmesh.kernels.compiled import kernel, njit
from odtmesh.kernels.topology import after
from odtmesh.smoothers.sweep import run_classes


@njit(cache=True, fastmath=FAST)
def laplace_target(i, points, star, moves):
    """Eq. (10): the mean of the ring neighbours. Triangles: an interior vertex's star is
    a closed fan, so every ring neighbour is one of the two other vertices of exactly two
    star cells; tetrahedra: the ring adjacency ``moves`` carries."""
    cells, ptr, inc_t, inc_k = star
    if points.shape[1] == 2:
        s0 = s1 = 0.0
        for e in range(ptr[i], ptr[i + 1]):
            t = inc_t[e]
            k = inc_k[e]
            a = cells[t, after(k, 1, 3)]
            b = cells[t, after(k, 2, 3)]
            s0 += points[a, 0] + points[b, 0]
            s1 += points[a, 1] + points[b, 1]
        k2 = 2 * (ptr[i + 1] - ptr[i])
        return s0 / k2, s1 / k2, 0.0, -1.0
    aptr, adj = moves[3], moves[4]
    s0 = s1 = s2 = 0.0
    for e in range(aptr[i], aptr[i + 1]):
        w = adj[e]
        s0 += points[w, 0]
        s1 += points[w, 1]
        s2 += points[w, 2]
    k = aptr[i + 1] - aptr[i]
    return s0 / k, s1 / k, s2 / k, -1.0


@kernel(size=(1, 0), fastmath=FAST)
def laplace_sweep(points, star, moves, rules, c0, c1, order, class_ptr, apply, out):
    return run_classes(laplace_target, False, points, star, moves, rules, c0, c1, order,
                       class_ptr, apply, out)  # fmt: skip


class Laplace:
    """x* = (1/k) sum of the k ring neighbours x_j of x_i (eq. 10)."""

    name = "laplace"
    equation = "(10)"
    summary = "mean of the ring neighbours"
    sweep = staticmethod(laplace_sweep)
    #: the ring (unique neighbours) is built for tetrahedra; in 2D the star gives it
    ring_dims = (3,)
    uses_density = False
    minimises_known_f = False
    monotone = False
