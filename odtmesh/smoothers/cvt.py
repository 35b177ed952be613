"""Centroidal Voronoi tessellation smoothers, eqs. (12), (13) and (14)."""

from __future__ import annotations

from odtmesh.kernels.angles import FAST
from odtmesh.kernels.compiled import kernel, njit
from odtmesh.kernels.simplex import star_cell
from odtmesh.smoothers.sweep import run_classes


@njit(cache=True, fastmath=FAST)
def centroid_target(i, points, cells, ptr, inc_t, inc_k, weight, dens):
    """sum_tau x_tau w_tau / sum w_tau over the star: eq. (12) with w = |tau|, eq. (13)
    with w = rho_tau |tau| (rho from ``dens`` per cell, or |tau|^(-n/2): eq. (14))."""
    d = points.shape[1]
    c = d + 1
    x0 = points[i, 0]
    x1 = points[i, 1]
    x2 = points[i, 2] if d == 3 else 0.0
    s0 = s1 = s2 = sw = 0.0
    for e in range(ptr[i], ptr[i + 1]):
        t = inc_t[e]
        vol, g0, g1, g2 = star_cell(points, cells, t, inc_k[e], x0, x1, x2)
        if weight == 0:
            w = vol
        elif dens.shape[0] > 0:
            w = dens[t] * vol
        else:
            w = vol ** (1.0 - d / 2.0)
        c0 = c1 = c2 = 0.0
        for j in range(c):
            v = cells[t, j]
            c0 += points[v, 0]
            c1 += points[v, 1]
            if d == 3:
                c2 += points[v, 2]
        s0 += w * c0 / c
        s1 += w * c1 / c
        s2 += w * c2 / c
        sw += w
    return s0 / sw, s1 / sw, s2 / sw, -1.0


@njit(cache=True, fastmath=FAST)
def cvt1_target(i, points, star, moves):
    """Eq. (12)."""
    cells, ptr, inc_t, inc_k = star
    return centroid_target(i, points, cells, ptr, inc_t, inc_k, 0, moves[2])


@njit(cache=True, fastmath=FAST)
def cvt2_target(i, points, star, moves):
    """Eq. (13), or (14) without a density."""
    cells, ptr, inc_t, inc_k = star
    return centroid_target(i, points, cells, ptr, inc_t, inc_k, 1, moves[2])


@kernel(size=(1, 0), fastmath=FAST)
def cvt1_sweep(points, star, moves, rules, c0, c1, order, class_ptr, apply, out):
    return run_classes(cvt1_target, False, points, star, moves, rules, c0, c1, order,
                       class_ptr, apply, out)  # fmt: skip


@kernel(size=(1, 0), fastmath=FAST)
def cvt2_sweep(points, star, moves, rules, c0, c1, order, class_ptr, apply, out):
    return run_classes(cvt2_target, False, points, star, moves, rules, c0, c1, order,
                       class_ptr, apply, out)  # fmt: skip


class CVT1:
    """x* = sum_tau x_tau |tau| / |Omega_i|, x_tau the centroid of tau (eq. 12)."""

    name = "cvt1"
    equation = "(12)"
    summary = "volume-weighted mean of the cell centroids of the patch"
    sweep = staticmethod(cvt1_sweep)
    ring_dims = ()
    uses_density = False
    minimises_known_f = False
    monotone = False


class CVT2:
    """x* = sum x_tau rho_tau |tau| / sum rho_tau |tau| (eq. 13).

    The density rho_tau is the mean of rho over tau; the default rho_tau = |tau|^(-n/2)
    gives eq. (14), in 2D the lumped Laplacian x* = 2/3 mean(ring) + 1/3 x_i.
    """

    name = "cvt2"
    equation = "(13)/(14)"
    summary = "density-weighted centroid; default density |tau|^(-n/2), eq. (14)"
    sweep = staticmethod(cvt2_sweep)
    ring_dims = ()
    uses_density = True
    minimises_known_f = False
    monotone = False
