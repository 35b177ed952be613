"""The sliver stage for tetrahedral meshes: raise the smallest dihedral angles after the
sweeps, at a bounded cost in interpolation error.

ODT minimises the interpolation error, and a sliver (four nearly coplanar vertices
spread around a circle) has a small error but ruins finite element conditioning. The
stage works on the tetrahedra whose smallest dihedral angle is below ``SLIVER_ANGLE``,
in up to ``SLIVER_ROUNDS`` rounds of

1. flips driven by the dihedral angle (``odtmesh.remesh.flips3d``, criterion DIHEDRAL): a 2-3 or
   3-2 flip is made when the smallest dihedral angle of its region grows;
2. vertex perturbation (in the spirit of CGAL's sliver perturber): each free interior
   vertex of a sliver tries ``TRIES`` random positions at a few fractions of its
   shortest edge and takes the one that most raises the smallest dihedral angle of its
   star (keeping every cell above the volume floor of the sweeps).

Every change raises the smallest dihedral angle of the cells it replaces, so the mesh's
minimum dihedral angle never drops. The error may grow: the stage accepts a change only
while the sum of the error increases stays within ``SLIVER_TOLERANCE`` of the error
before the stage (decreases are not banked). The increases are measured with the flips'
error (Theorem 2's nodal form or Lemma 1) and, for moves, Lemma 1 in the vertices'
Hessians (exact for a quadratic f, the vertices' Hessians frozen for a variable one).
"""

from __future__ import annotations

import math

import numpy as np

from odtmesh.kernels import feasibility, stats, topology
from odtmesh.kernels.compiled import njit
from odtmesh.kernels.feasibility import LINE, PLANE
from odtmesh.kernels.shape import mean_ratios
from odtmesh.kernels.simplex import tet_volume
from odtmesh.remesh import flips3d
from odtmesh.remesh.flips3d import MEAN_HESSIAN, ONE_HESSIAN, tet_error

#: tetrahedra with a dihedral angle below this (degrees) are the stage's slivers
SLIVER_ANGLE = 15.0
#: the stage may raise the error by at most this fraction
SLIVER_TOLERANCE = 0.01
#: rounds of flips and perturbation
SLIVER_ROUNDS = 5
#: random positions each sliver vertex tries per round
TRIES = 24
#: seed of the random directions (the stage is deterministic)
SEED = 2004
#: the perturbation radii, as fractions of the vertex's shortest edge
RADII = (0.05, 0.1, 0.2)


@njit(cache=True)
def _star_error(points, cells, inc_t, lo, hi, h, empty, mode):
    e = 0.0
    for j in range(lo, hi):
        t = inc_t[j]
        e += tet_error(
            points, h, empty, mode, 0.0, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3]
        )
    return e


@njit(cache=True)
def perturb(points, cells, ptr, inc_t, verts, h, budget, frac, dirs, radii):
    """Move each vertex verts[j] (in that order) to the best of the positions along the
    directions dirs[j] (T, 3), at the radii (fractions of its shortest edge) in turn: the
    one that most raises the smallest dihedral angle of its star among those whose error
    increase fits in what is left of ``budget``. Returns (moved, error increase)."""
    mode = ONE_HESSIAN if h.shape[0] == 1 else MEAN_HESSIAN
    empty = np.zeros(0)
    spent = 0.0
    moved = 0
    for j in range(verts.shape[0]):
        i = verts[j]
        lo = ptr[i]
        hi = ptr[i + 1]
        if hi == lo:
            continue
        # lead: the star position of the cell to measure first, the one that gave the
        # smallest angle or stopped the last try (most tries fail there)
        old_c, lead = feasibility.star_max_cos_below(i, points, cells, ptr, inc_t, h, 2.0, 0)
        old_e = _star_error(points, cells, inc_t, lo, hi, h, empty, mode)
        total = 0.0
        lmin = np.inf
        old_v = np.empty(hi - lo)
        for e in range(lo, hi):
            t = inc_t[e]
            old_v[e - lo] = tet_volume(points, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3])
            total += old_v[e - lo]
            for q in range(4):
                v = cells[t, q]
                if v != i:
                    ln = math.sqrt(
                        (points[v, 0] - points[i, 0]) ** 2
                        + (points[v, 1] - points[i, 1]) ** 2
                        + (points[v, 2] - points[i, 2]) ** 2
                    )
                    lmin = min(lmin, ln)
        floor = frac * total / (hi - lo)
        x0, x1, x2 = points[i, 0], points[i, 1], points[i, 2]
        best = old_c
        best_de = 0.0
        b0, b1, b2 = x0, x1, x2
        for k in range(dirs.shape[1]):
            r = lmin * radii[k % len(radii)]
            g0 = dirs[j, k, 0]
            g1 = dirs[j, k, 1]
            g2 = dirs[j, k, 2]
            gn = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            if gn == 0.0:
                continue
            points[i, 0] = x0 + r * g0 / gn
            points[i, 1] = x1 + r * g1 / gn
            points[i, 2] = x2 + r * g2 / gn
            # a try whose star reaches the best angle so far is rejected: the star is not
            # measured whole (the angles first: most tries fail there, at the lead cell)
            c, lead = feasibility.star_max_cos_below(i, points, cells, ptr, inc_t, h, best,
                                                     lead)  # fmt: skip
            if not c < best:
                continue
            # every cell stays above the volume floor, or at least as big as it was
            ok = True
            for e in range(lo, hi):
                t = inc_t[e]
                v = tet_volume(points, cells[t, 0], cells[t, 1], cells[t, 2], cells[t, 3])
                if v <= min(floor, old_v[e - lo]):
                    ok = False
                    break
            if ok:
                de = _star_error(points, cells, inc_t, lo, hi, h, empty, mode) - old_e
                if de <= 0.0 or spent + de <= budget:
                    best = c
                    best_de = de
                    b0, b1, b2 = points[i, 0], points[i, 1], points[i, 2]
        points[i, 0], points[i, 1], points[i, 2] = b0, b1, b2
        if best < old_c:
            spent += max(best_de, 0.0)
            moved += 1
    return moved, spent


def _in_place(dirs: np.ndarray, kind: np.ndarray, direction: np.ndarray) -> None:
    """Project the directions dirs (V, T, 3) of plane vertices onto their plane (normal
    ``direction``) and of line vertices onto their line, in place."""
    plane, line = kind == PLANE, kind == LINE
    n = direction[plane][:, None, :]
    dirs[plane] -= (dirs[plane] * n).sum(axis=2, keepdims=True) * n
    e = direction[line][:, None, :]
    dirs[line] = (dirs[line] * e).sum(axis=2, keepdims=True) * e


def flat_cells(
    points: np.ndarray, cells: np.ndarray, angle: float, shape: tuple | None = None
) -> np.ndarray:
    """The tetrahedra with a dihedral angle below ``angle`` (degrees), the flattest first;
    with ``shape`` = (mets, below, hard) only those whose mean ratio in the tensors mets
    (N, 3, 3) or (1, 3, 3) is below ``below`` too (``shape.mean_ratios``) or whose
    dihedral angle is below ``hard`` degrees."""
    mc = stats.min_dihedral_cos(points, cells)
    bad = np.flatnonzero(mc > math.cos(math.radians(angle)))
    if shape is not None and len(bad):
        mets, below, hard = shape
        poor = mean_ratios(points, mets, cells[bad]) < below
        bad = bad[poor | (mc[bad] > math.cos(math.radians(hard)))]
    return bad[np.argsort(-mc[bad], kind="stable")]


def remove_slivers(
    points,
    cap,
    m,
    free,
    flip_data,
    error,
    frac,
    max_flips,
    tolerance=SLIVER_TOLERANCE,
    angle=SLIVER_ANGLE,
    shape=None,
    slide=None,
):
    """The stage on the working arrays (points moved in place; ``cap``: cells, nbr,
    cons, origin with spare rows, m cells, as ``flips3d.flip`` takes them) for the cells
    ``flat_cells(points, cells, angle, shape)``, its error increases summing to at most
    ``tolerance`` times ``error``: returns (cap, m, flips, moved, new edges, error
    increase bound). With ``slide`` = (kind, direction) (``odtmesh.smoothing.surface``), vertices
    on a boundary plane (line) try positions within it too: the domain stays the same."""
    budget = tolerance * error
    h = np.ascontiguousarray(flip_data.hessians, dtype=np.float64)
    fv = np.ascontiguousarray(flip_data.values, dtype=np.float64)
    convex = np.ascontiguousarray(flip_data.convex)
    spent = 0.0
    nflips = moved = 0
    made = [np.zeros((0, 2), dtype=np.int64)]
    rng = np.random.default_rng(SEED)
    movable = free if slide is None else free | (slide[0] == PLANE) | (slide[0] == LINE)
    for _ in range(SLIVER_ROUNDS):
        cells = cap[0][:m]
        ptr, inc_t, _ = topology.incidence(cells, len(points))
        bad = flat_cells(points, cells, angle, shape)
        if not bad.size:
            break
        worst_first = cells[bad].ravel()
        _, first = np.unique(worst_first, return_index=True)
        verts = worst_first[np.sort(first)]
        verts = verts[movable[verts]]
        dirs = rng.standard_normal((len(verts), TRIES, 3))
        if slide is not None:
            _in_place(dirs, *(a[verts] for a in slide))
        mv, dm = perturb(points, cells, ptr, inc_t, verts, h, budget - spent, frac, dirs,
                        np.array(RADII))  # fmt: skip
        spent += dm
        bad = flat_cells(points, cells, angle, shape)
        cap, m, n, new_edges, de = flips3d.flip(
            points, cap, m, (h, fv, convex), flips3d.DIHEDRAL, 1.0, budget - spent, bad,
            max_flips,
        )  # fmt: skip
        spent += de
        made.append(new_edges)
        nflips += int(n)
        moved += int(mv)
        if n == 0 and mv == 0:
            break
    return cap, m, nflips, moved, np.concatenate(made), spent
