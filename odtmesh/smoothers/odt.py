"""Optimal Delaunay triangulation smoother I, eqs. (16) and (17)."""

from __future__ import annotations

from odtmesh.kernels.angles import FAST
from odtmesh.kernels.compiled import into_serial_builds, kernel, njit
from odtmesh.kernels.feasibility import hidx
from odtmesh.kernels.simplex import star_cell
from odtmesh.smoothers.sweep import run_classes


@njit(cache=True, fastmath=FAST, inline=into_serial_builds)
def odt_target(i, points, star, moves):
    """Eq. (16) with the factor 1/2 (docs/paper.md, correction 4): for f(x) = x^T H x / 2,
    x* = x_i - H^{-1} / |Omega_i| * sum_tau grad|tau| sum_{k != i} f(x_k - x_i);
    with cell weights rho (``moves[2]``, one per cell, else none) both sums weighted by
    rho_tau (docs/paper.md, "Weighted ODT I"). Returns x* and |Omega_i| (the feasibility
    rule needs it too)."""
    cells, ptr, inc_t, inc_k = star
    hi = hidx(moves[0], i)
    h = moves[0][hi]
    hinv = moves[1][hi]
    d = points.shape[1]
    c = d + 1
    x0 = points[i, 0]
    x1 = points[i, 1]
    x2 = points[i, 2] if d == 3 else 0.0
    r0 = r1 = r2 = tot = 0.0
    dens = moves[2]
    weighted = dens.shape[0] > 0
    wtot = 0.0
    for e in range(ptr[i], ptr[i + 1]):
        t = inc_t[e]
        k = inc_k[e]
        vol, g0, g1, g2 = star_cell(points, cells, t, k, x0, x1, x2)
        sf = 0.0
        for j in range(c):
            if j == k:
                continue
            v = cells[t, j]
            y0 = points[v, 0] - x0
            y1 = points[v, 1] - x1
            if d == 2:
                sf += 0.5 * (h[0, 0] * y0 * y0 + 2.0 * h[0, 1] * y0 * y1 + h[1, 1] * y1 * y1)
            else:
                y2 = points[v, 2] - x2
                sf += 0.5 * (
                    h[0, 0] * y0 * y0
                    + h[1, 1] * y1 * y1
                    + h[2, 2] * y2 * y2
                    + 2.0 * (h[0, 1] * y0 * y1 + h[0, 2] * y0 * y2 + h[1, 2] * y1 * y2)
                )
        if weighted:
            w = dens[t]
            r0 += w * g0 * sf
            r1 += w * g1 * sf
            r2 += w * g2 * sf
            wtot += w * vol
        else:
            r0 += g0 * sf
            r1 += g1 * sf
            r2 += g2 * sf
        tot += vol
    if not weighted:
        wtot = tot
    r0 /= wtot
    r1 /= wtot
    r2 /= wtot
    if d == 2:
        return (
            x0 - (hinv[0, 0] * r0 + hinv[0, 1] * r1),
            x1 - (hinv[1, 0] * r0 + hinv[1, 1] * r1),
            0.0,
            tot,
        )
    return (
        x0 - (hinv[0, 0] * r0 + hinv[0, 1] * r1 + hinv[0, 2] * r2),
        x1 - (hinv[1, 0] * r0 + hinv[1, 1] * r1 + hinv[1, 2] * r2),
        x2 - (hinv[2, 0] * r0 + hinv[2, 1] * r1 + hinv[2, 2] * r2),
        tot,
    )


@kernel(size=(1, 0), fastmath=FAST)
def odt_sweep(points, star, moves, rules, c0, c1, order, class_ptr, apply, out):
    return run_classes(odt_target, True, points, star, moves, rules, c0, c1, order,
                       class_ptr, apply, out)  # fmt: skip


class ODT1:
    """x* = -H^{-1} / |Omega_i| * sum_tau grad|tau| * sum_{k in tau, k != i} f(x_k) (eq. 16).

    With the factor 1/2 of docs/paper.md (correction 4): f(x) = x^T H x / 2, so that for f = |x|^2
    (H = 2I) this is eq. (17). f is evaluated relative to x_i: adding an affine function to
    f changes no interpolation error, and this keeps large coordinates well conditioned.
    x* is the exact minimiser of the local error E(x) with the connectivity fixed.
    """

    name = "odt1"
    equation = "(16)/(17)"
    summary = "minimiser of the local interpolation error of f (ODT smoother I)"
    sweep = staticmethod(odt_sweep)
    ring_dims = ()
    uses_density = False
    minimises_known_f = False
    monotone = True


class ODT2:
    """ODT smoother II (eq. 19): x* minimises the local error E(x) of f over the feasible
    set. Where f itself is known (``expr:``) the step is chosen along the segment to the
    ODT I point of the patch-averaged Hessian H_Omega_i by the true local L1 error
    (``driver.line_search``); where only a Hessian is known (``quad:``, ``field:``,
    ``iso``) that ODT I step is the step: for a quadratic f the two are the same."""

    name = "odt2"
    equation = "(19)"
    summary = (
        "minimiser of the local error of f: a line search on it where f is known (expr:), "
        "else the ODT I step with the patch-averaged Hessian"
    )
    sweep = staticmethod(odt_sweep)
    ring_dims = ()
    uses_density = False
    minimises_known_f = True
    monotone = True
