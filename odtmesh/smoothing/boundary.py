"""Freed boundary vertices (2D): feature curves, corners, and sliding along the input's
polyline (end of the paper's Section 4; its second example in Section 5).

Feature curves are the boundary, material interfaces and constrained (line-block)
edges. A vertex on them is a *corner* and stays fixed where the curve turns by more
than the corner angle, where other than two curve edges meet (three or more materials
or pieces), where it is pinned, and at one vertex of every closed curve without corners.
Every other curve vertex *slides*: it moves along the input's polyline (so straight
pieces keep their line exactly and curved ones never cut across), between its two curve
neighbours, to the point of least local interpolation error, with its star kept valid.
Vertices leaving or joining the boundary (transitions) are in ``odtmesh.smoothing.transitions``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from odtmesh.errors import MeshError
from odtmesh.kernels import feasibility
from odtmesh.kernels.geometry import cross2, volume_gradients
from odtmesh.kernels.simplex import edge_sums, lemma1_value
from odtmesh.kernels.topology import star_entries
from odtmesh.mesh import Mesh
from odtmesh.model import build as build_model
from odtmesh.model.bezier import curve_eval

#: default corner angle in degrees: a curve vertex turning more than this stays fixed
CORNER_ANGLE = 30.0

#: largest relative change of a material's area that sliding on curved pieces may make
AREA_TOLERANCE = 0.0025
#: a model segment whose inner control points are within this fraction of its chord from
#: the chord is straight: sliders on it stay on the polyline, exactly as without a model
STRAIGHT_MODEL = 1e-9


@dataclass
class Curves:
    """The sliding vertices and the input polylines they slide on.

    Chains are laid end to end on one global arclength axis (with gaps between chains);
    ``knots`` are the arclengths of the input polyline's vertices, ``knot_xy`` their
    positions. For each slider: its current arclength and its two chain neighbours.
    """

    sliders: np.ndarray  # (S,) vertex ids
    prev: np.ndarray  # (S,) neighbour with smaller arclength
    next: np.ndarray  # (S,) neighbour with larger arclength
    s: np.ndarray  # (N,) arclength of every chain vertex (nan elsewhere)
    knots: np.ndarray  # (K,) increasing
    knot_xy: np.ndarray  # (K, 2)
    corners: np.ndarray  # (C,) fixed curve vertices
    lo_fix: np.ndarray  # (S,) arclength of the chain's first knot if prev is a corner, else nan
    hi_fix: np.ndarray  # (S,) the same for next and the chain's last knot
    #: (K,) area budget per unit length of each knot's chain: min over the materials
    #: beside it of AREA_TOLERANCE * area / perimeter (see ``slide``)
    budget: np.ndarray
    #: (K - 1, 4, 2) the geometric model's cubic (``odtmesh.model``) from each knot to the
    #: next, and (K - 1,) whether it is curved (a straight one, and the gap between two
    #: chains, is the chord); None: the polyline (no model)
    knot_ctrl: np.ndarray | None = None
    knot_curved: np.ndarray | None = None

    def renumbered(self, inv: np.ndarray, perm: np.ndarray) -> Curves:
        """The same curves with vertex v called inv[v] (perm = the inverse permutation)."""
        return Curves(
            inv[self.sliders],
            inv[self.prev],
            inv[self.next],
            self.s[perm],
            self.knots,
            self.knot_xy,
            inv[self.corners],
            self.lo_fix,
            self.hi_fix,
            self.budget,
            self.knot_ctrl,
            self.knot_curved,
        )

    def bounds(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Current arclength interval (between the two curve neighbours) of sliders idx."""
        lo = np.where(np.isnan(self.lo_fix[idx]), self.s[self.prev[idx]], self.lo_fix[idx])
        hi = np.where(np.isnan(self.hi_fix[idx]), self.s[self.next[idx]], self.hi_fix[idx])
        return lo, hi

    def position(self, s: np.ndarray) -> np.ndarray:
        """Points of the curves at arclengths s: on the polyline, or on the model's cubic
        of a curved knot interval at the parameter of s's fraction of its chord."""
        j = self._interval(s)
        span = self.knots[j + 1] - self.knots[j]
        t = np.where(span > 0, (s - self.knots[j]) / np.where(span > 0, span, 1), 0.0)
        a, b = self.knot_xy[j], self.knot_xy[j + 1]
        out = a + t[:, None] * (b - a)
        bent = self.curved_at(s)
        if bent.any() and self.knot_ctrl is not None:  # curved intervals have their controls
            out[bent] = curve_eval(self.knot_ctrl[j[bent]], t[bent])
        return out

    def _interval(self, s: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.knots, s, side="right") - 1, 0, len(self.knots) - 2)

    def curved_at(self, s: np.ndarray) -> np.ndarray:
        """(P,) whether arclengths s are on a curved knot interval."""
        if self.knot_curved is None or not len(s):
            return np.zeros(len(s), dtype=bool)
        return self.knot_curved[self._interval(s)]

    def curved_between(self, lo: float, hi: float) -> bool:
        """Whether a curved knot interval meets the arclengths [lo, hi]."""
        if self.knot_curved is None:
            return False
        j0 = int(self._interval(np.array([lo]))[0])
        j1 = int(np.clip(np.searchsorted(self.knots, hi, side="left") - 1, j0, len(self.knots) - 2))
        return bool(self.knot_curved[j0 : j1 + 1].any())


def _facet_edges(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """For every constrained facet of a cell: the cell and the edge (sorted ends)."""
    cells = np.asarray(mesh.cells)
    t, k = np.nonzero(np.asarray(mesh.constrained_facets))
    e = np.stack([cells[t, (k + 1) % 3], cells[t, (k + 2) % 3]], axis=1)
    return t, np.sort(e, axis=1)


def feature_edges(mesh: Mesh) -> np.ndarray:
    """Unique edges (E, 2) on the boundary, on material interfaces or constrained."""
    return np.unique(_facet_edges(mesh)[1], axis=0)


def curves(
    mesh: Mesh,
    corner_angle: float = CORNER_ANGLE,
    pinned: np.ndarray | None = None,
    model: bool = True,
) -> Curves:
    """Find corners and sliders of a 2D mesh (see the module docstring); with ``model``
    the curves between the knots are the geometric model's (``odtmesh.model``)."""
    if mesh.dim != 2:
        raise MeshError("--free-boundary is implemented for triangle meshes")
    if not 0 < corner_angle < 180:
        raise MeshError(f"the corner angle must be between 0 and 180 degrees, got {corner_angle}")
    pts = np.asarray(mesh.points)
    n = len(pts)
    edges = feature_edges(mesh)
    deg = np.bincount(edges.ravel(), minlength=n)
    on_curve = deg > 0
    corner = on_curve & (deg != 2)
    if pinned is not None:
        corner |= on_curve & pinned
    # curve neighbours: directed feature edges grouped by their first vertex
    d = np.concatenate([edges, edges[:, ::-1]])
    d = d[np.argsort(d[:, 0], kind="stable")]
    start = np.searchsorted(d[:, 0], np.arange(n + 1))
    two = np.flatnonzero(on_curve & (deg == 2))
    nb = np.full((n, 2), -1, dtype=np.int64)
    nb[two, 0] = d[start[two], 1]
    nb[two, 1] = d[start[two] + 1, 1]
    u = pts[two] - pts[nb[two, 0]]
    w = pts[nb[two, 1]] - pts[two]
    cosang = np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
    turn = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
    corner[two[turn > corner_angle]] = True
    cv, knot_v = _chains(pts, nb, d[:, 1], start, on_curve, corner, _edge_budget(mesh))
    if model and len(cv.knots) > 1:
        _model_curves(mesh, cv, knot_v, corner_angle, pinned)
    return cv


def _model_curves(mesh, cv: Curves, knot_v: np.ndarray, corner_angle: float, pinned) -> None:
    """The model's cubic of each knot interval (``Curves.knot_ctrl``), oriented from knot
    to knot; left None where every one is straight (the polyline, exactly)."""
    md = build_model(mesh, corner_angle, pinned=pinned)
    ctrl = md.segment_ctrl
    if not len(ctrl):
        return
    c = ctrl
    chord = c[:, 3] - c[:, 0]
    length = np.maximum(np.linalg.norm(chord, axis=1), 1e-300)
    off = np.zeros(len(c))
    for j in (1, 2):
        q = c[:, j] - c[:, 0]
        off = np.maximum(off, np.abs(cross2(chord, q)) / length)
    seg_curved = off > STRAIGHT_MODEL * length
    if not seg_curved.any():
        return
    pairs = np.stack([knot_v[:-1], knot_v[1:]], axis=1)
    h = md.hints_of(pairs)
    k = len(pairs)
    out = np.zeros((k, 4, 2))
    a, b = cv.knot_xy[:-1], cv.knot_xy[1:]
    for i, w in enumerate((0.0, 1 / 3, 2 / 3, 1.0)):
        out[:, i] = a + w * (b - a)
    bent = np.zeros(k, dtype=bool)
    on = h >= 0
    bent[on] = seg_curved[h[on]]
    rows = np.flatnonzero(bent)
    seg = h[rows]
    fwd = md.segments[seg, 0] == pairs[rows, 0]
    sc = ctrl[seg]
    out[rows] = np.where(fwd[:, None, None], sc, sc[:, ::-1])
    cv.knot_ctrl, cv.knot_curved = out, bent


def _edge_budget(mesh: Mesh) -> dict[tuple[int, int], float]:
    """AREA_TOLERANCE * min(area / perimeter) over the materials beside each feature edge:
    deviations bounded by it per unit length add up to at most AREA_TOLERANCE of each
    material's area (the perimeter counts every feature edge of the material)."""
    pts = np.asarray(mesh.points)
    n_cells = len(mesh.cells)
    labels = np.zeros(n_cells, np.int64) if mesh.labels is None else np.asarray(mesh.labels)
    _, lab = np.unique(labels, return_inverse=True)
    area = np.bincount(lab, weights=np.abs(np.asarray(mesh.volumes)))
    t, e = _facet_edges(mesh)
    length = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1)
    perimeter = np.bincount(lab[t], weights=length, minlength=len(area))
    ratio = AREA_TOLERANCE * area[lab[t]] / np.maximum(perimeter[lab[t]], 1e-300)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    least = np.full(len(uniq), np.inf)
    np.minimum.at(least, inv.ravel(), ratio)
    return dict(zip(map(tuple, uniq.tolist()), least.tolist()))


def _chains(pts, nb, targets, start, on_curve, corner, edge_budget) -> tuple[Curves, np.ndarray]:
    """Walk the curves from corner to corner; closed curves get one corner. Also the
    vertex of each knot."""
    n = len(pts)
    seen = np.zeros(n, dtype=bool)
    s = np.full(n, np.nan)
    knots, knot_xy, sliders, prev, nxt, lo_fix, hi_fix = [], [], [], [], [], [], []
    knot_v: list[int] = []
    budget = []
    offset = 0.0
    gap = 1.0 + (float(np.ptp(pts, axis=0).max()) if n else 0.0)

    def walk(first_corner, first):
        nonlocal offset
        chain = [first_corner, first]
        while not corner[chain[-1]]:
            a, b = nb[chain[-1]]
            chain.append(b if a == chain[-2] else a)
        xy = pts[chain]
        arc = offset + np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))]
        knots.extend(arc)
        knot_xy.extend(xy)
        knot_v.extend(chain)
        pairs = zip(chain[:-1], chain[1:])
        budget.extend([min(edge_budget[min(u, v), max(u, v)] for u, v in pairs)] * len(chain))
        inner = chain[1:-1]
        s[inner] = arc[1:-1]
        sliders.extend(inner)
        prev.extend(chain[:-2])
        nxt.extend(chain[2:])
        seen[inner] = True
        m = len(inner)
        lo_fix.extend([arc[0]] + [np.nan] * (m - 1))
        hi_fix.extend([np.nan] * (m - 1) + [arc[-1]])
        offset = arc[-1] + gap

    # one chain per curve piece leaving a corner (a loop over pieces, not vertices)
    for c in np.flatnonzero(corner):
        for first in targets[start[c] : start[c + 1]]:
            if not corner[first] and not seen[first]:
                walk(c, first)
    # what is left are closed curves without corners: fix one vertex of each
    for v in np.flatnonzero(on_curve & ~corner & ~seen):
        if not seen[v]:
            corner[v] = True
            walk(v, nb[v, 0])
    return Curves(
        sliders=np.array(sliders, dtype=np.int64),
        prev=np.array(prev, dtype=np.int64),
        next=np.array(nxt, dtype=np.int64),
        s=s,
        knots=np.array(knots, dtype=float),
        knot_xy=np.array(knot_xy, dtype=float).reshape(-1, 2),
        corners=np.flatnonzero(corner),
        lo_fix=np.array(lo_fix, dtype=float),
        hi_fix=np.array(hi_fix, dtype=float),
        budget=np.array(budget, dtype=float),
    ), np.array(knot_v, dtype=np.int64)


#: barycentric sample of t where the cubic local error is evaluated on a piece
_T = np.array([0.0, 1 / 3, 2 / 3, 1.0])
_VINV = np.linalg.inv(np.vander(_T, 4, increasing=True))


def slide(
    points,
    cells,
    ptr,
    inc_t,
    inc_k,
    cv: Curves,
    idx: np.ndarray,
    h: np.ndarray,
    frac: float,
    floor_cos: float = 1.0,
) -> int:
    """Move the sliders ``cv.sliders[idx]`` (one colour class) along their polylines.

    Each goes to the point of its interval (between its curve neighbours) with the least
    local error sum_tau Q(tau, f, 1) over its star, Lemma 1 with the vertex's Hessian:
    exact for quadratic f, where the error is a cubic in the position along each straight
    piece of the polyline, minimised exactly (endpoints and roots of its derivative).
    Cells keep at least ``frac`` of the star's mean area, and the star's smallest angle
    in the metric of f (``angles.tri_max_cos`` with ``h``) at least min(floor, before),
    the floor of cosine ``floor_cos``: a slide that would break that is not made.
    Returns how many moved.
    """
    if idx.size == 0:
        return 0
    verts = cv.sliders[idx]
    lo, hi = cv.bounds(idx)
    # pieces: the interval split at the polyline's knots inside it
    j0 = np.searchsorted(cv.knots, lo, side="right")
    j1 = np.searchsorted(cv.knots, hi, side="left")
    npieces = np.maximum(j1 - j0, 0) + 1
    owner = np.repeat(np.arange(len(verts)), npieces)
    rank = np.arange(owner.size) - np.repeat(np.cumsum(npieces) - npieces, npieces)
    inner = cv.knots[np.minimum(j0[owner] + rank, len(cv.knots) - 1)]
    a = np.where(
        rank == 0, lo[owner], cv.knots[np.minimum(j0[owner] + rank - 1, len(cv.knots) - 1)]
    )
    b = np.where(rank == npieces[owner] - 1, hi[owner], inner)
    # positions at a and b: inside one straight piece, so the segment between is on it
    A, B = cv.position(a), cv.position(b)
    # the star of each slider, repeated for each of its pieces
    count = ptr[verts + 1] - ptr[verts]
    e_own, e = star_entries(ptr, verts)
    x = points[verts]
    t_cell, k = inc_t[e], inc_k[e]
    other = cells[t_cell[:, None], (k[:, None] + np.arange(1, 3)) % 3]
    vol, grad = volume_gradients(x[e_own], points[other])
    star_area = np.bincount(e_own, weights=vol, minlength=len(verts))
    floor = frac * star_area / count
    # expand (piece, star cell) pairs
    pc = np.repeat(np.arange(owner.size), count[owner])
    e_of = (
        np.arange(pc.size)
        - np.repeat(np.cumsum(count[owner]) - count[owner], count[owner])
        + (np.cumsum(count) - count)[owner[pc]]
    )
    hh = h[0] if h.shape[0] == 1 else None
    q = np.zeros((owner.size, 4))
    area_ab = np.zeros((pc.size, 2))
    for col, tv in enumerate(_T):
        y = A[pc] + tv * (B[pc] - A[pc])
        ar = vol[e_of] + np.einsum("pi,pi->p", grad[e_of], y - x[owner[pc]])
        pa, pb = points[other[e_of, 0]], points[other[e_of, 1]]
        hm = np.broadcast_to(hh, (pc.size, 2, 2)) if hh is not None else h[verts[owner[pc]]]
        s_e = edge_sums((y - pa, y - pb, pa - pb), hm)
        q[:, col] = np.bincount(pc, weights=lemma1_value(ar, s_e, 2), minlength=owner.size)
        if col == 0:
            area_ab[:, 0] = ar
        if col == 3:
            area_ab[:, 1] = ar
    # feasible t per piece: every star cell's area (linear in t) stays above the floor
    fl = floor[owner[pc]]
    da = area_ab[:, 1] - area_ab[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = (fl - area_ab[:, 0]) / da
    tlo = np.zeros(owner.size)
    thi = np.ones(owner.size)
    np.maximum.at(tlo, pc[da > 0], bound[da > 0])
    np.minimum.at(thi, pc[da < 0], bound[da < 0])
    bad = np.zeros(owner.size, dtype=bool)
    np.logical_or.at(bad, pc[(da == 0) & (area_ab[:, 0] < fl)], True)
    _area_budget(cv, idx, owner, a, b, A, B, lo, hi, points, tlo, thi, bad)
    ok = (tlo <= thi) & ~bad
    coef = q @ _VINV.T  # c0 + c1 t + c2 t^2 + c3 t^3
    cands = [tlo, thi]
    c1, c2, c3 = coef[:, 1], 2 * coef[:, 2], 3 * coef[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.sqrt(np.maximum(c2 * c2 - 4 * c3 * c1, 0))
        for r in ((-c2 + disc) / (2 * c3), (-c2 - disc) / (2 * c3), -c1 / c2):
            cands.append(np.where(np.isfinite(r), np.clip(r, tlo, thi), tlo))
    tc = np.stack(cands, axis=1)
    val = coef[:, :1] + tc * coef[:, 1:2] + tc**2 * coef[:, 2:3] + tc**3 * coef[:, 3:4]
    val[~ok] = np.inf
    best = np.argmin(val, axis=1)
    tbest = tc[np.arange(owner.size), best]
    vbest = val[np.arange(owner.size), best]
    # the best piece of each slider, compared with staying put
    here = np.full(len(verts), np.inf)
    np.minimum.at(here, owner, vbest)
    pick = np.flatnonzero(vbest == here[owner])
    pick = pick[np.unique(owner[pick], return_index=True)[1]]
    stay = _local_error(points, cells, other, vol, e_own, h, verts, len(verts))
    go = here[owner[pick]] < stay[owner[pick]] * (1 - 1e-12)
    pick = pick[go]
    v_ids = idx[owner[pick]]
    sv = cv.sliders[v_ids]
    y = A[pick] + tbest[pick, None] * (B[pick] - A[pick])
    s_new = a[pick] + tbest[pick] * (b[pick] - a[pick])
    bent = cv.curved_at(s_new)
    if bent.any():  # on the model's cubic: the area floor and budget again, there
        y[bent] = cv.position(s_new[bent])
        o = owner[pick]
        keep = ~bent
        keep[bent] = _curved_move_holds(cv, idx[o[bent]], y[bent], s_new[bent], points,
                                        o[bent], x, vol, grad, e_own, floor)  # fmt: skip
        pick, sv, y, s_new = pick[keep], sv[keep], y[keep], s_new[keep]
    ok = feasibility.guard_holds(points, cells, ptr, inc_t, h, sv, y, floor_cos)
    points[sv[ok]] = y[ok]
    pick, sv = pick[ok], sv[ok]
    cv.s[sv] = s_new[ok]
    return int(pick.size)


def _curved_move_holds(cv, sl, y, s_new, points, o, x, vol, grad, e_own, floor) -> np.ndarray:
    """Whether moving the sliders ``sl`` to y (on a curved knot interval, at arclengths
    ``s_new``) keeps every cell of their stars above ``floor`` (areas are affine in the
    position: ``vol``, ``grad`` per star entry of owner ``e_own``) and both their curve
    edges within the area budget against the input polyline (``_area_budget``: the
    region between the edge u-x and the polyline from the foot of u to that of x)."""
    ok = np.ones(len(sl), dtype=bool)
    at = np.full((len(x), 2), np.nan)
    row = np.full(len(x), -1)
    at[o], row[o] = y, np.arange(len(sl))
    ent = np.flatnonzero(row[e_own] >= 0)
    ar = vol[ent] + np.einsum("pi,pi->p", grad[ent], at[e_own[ent]] - x[e_own[ent]])
    np.logical_and.at(ok, row[e_own[ent]], ar > floor[e_own[ent]])
    knots, kxy = cv.knots, cv.knot_xy
    last = len(knots) - 1
    ccum = np.r_[0.0, np.cumsum(cross2(kxy[:-1], kxy[1:]))]
    lo, hi = cv.bounds(sl)
    rate = cv.budget[np.clip(np.searchsorted(knots, s_new, side="right") - 1, 0, last)]
    foot_y = _polyline_point(cv, s_new)
    for first in (True, False):
        u = points[cv.prev[sl]] if first else points[cv.next[sl]]
        su = lo if first else hi
        s0, s1 = (su, s_new) if first else (s_new, su)
        start, end = (u, y) if first else (y, u)
        f0, f1 = (_polyline_point(cv, su), foot_y) if first else (foot_y, _polyline_point(cv, su))
        i = np.searchsorted(knots, s0, side="right")
        j = np.searchsorted(knots, s1, side="left") - 1
        has = i <= j
        ki, kj = kxy[np.minimum(i, last)], kxy[np.clip(j, 0, last)]
        inner = np.where(has, ccum[np.clip(j, 0, last)] - ccum[np.minimum(i, last)], 0.0)
        # twice the signed area of start, its foot, the knots between, end's foot, end
        via = np.where(has, cross2(f0, ki) + inner + cross2(kj, f1), cross2(f0, f1))
        area2 = cross2(start, f0) + via + cross2(f1, end) + cross2(end, start)
        ok &= np.abs(area2) <= 2 * rate * np.abs(s1 - s0) * (1 + 1e-9)
    return ok


def _polyline_point(cv: Curves, s: np.ndarray) -> np.ndarray:
    """Points of the input polyline (not the model) at arclengths s."""
    j = cv._interval(s)
    span = cv.knots[j + 1] - cv.knots[j]
    t = np.where(span > 0, (s - cv.knots[j]) / np.where(span > 0, span, 1), 0.0)
    return cv.knot_xy[j] + t[:, None] * (cv.knot_xy[j + 1] - cv.knot_xy[j])


def _area_budget(cv, idx, owner, a, b, A, B, lo, hi, points, tlo, thi, bad) -> None:
    """Narrow each piece's range [tlo, thi] so that the slider's two curve edges stay
    close to the input polyline in area.

    On a curved piece a vertex off the knots cuts across the polyline's bends, and the
    materials beside it gain or lose the area between each edge (u, w) and the polyline
    from u to w. The shoelace formula makes that area affine in the slider's position,
    hence in t: keeping |area| <= budget * (s_w - s_u) for every edge, a condition
    linear in t, bounds each material's change by AREA_TOLERANCE of its area. Straight
    pieces have zero area and are not narrowed."""
    knots, kxy = cv.knots, cv.knot_xy
    ccum = np.r_[0.0, np.cumsum(cross2(kxy[:-1], kxy[1:]))]
    o = idx[owner]
    P, N = points[cv.prev[o]], points[cv.next[o]]
    sp, sn = lo[owner], hi[owner]
    last = len(knots) - 1
    rate = cv.budget[np.clip(np.searchsorted(knots, a, side="right") - 1, 0, last)]
    for u, su, first in ((P, sp, True), (N, sn, False)):
        # the knots strictly between u and the piece, the same for every x on it
        if first:
            i = np.searchsorted(knots, su, side="right")
            j = np.searchsorted(knots, a, side="right") - 1
        else:
            i = np.searchsorted(knots, b, side="left")
            j = np.searchsorted(knots, su, side="left") - 1
        has = i <= j
        ki, kj = kxy[np.minimum(i, last)], kxy[np.clip(j, 0, last)]
        inner = ccum[np.clip(j, 0, last)] - ccum[np.minimum(i, last)]
        g = []
        for x, sx in ((A, a), (B, b)):
            start, end = (u, x) if first else (x, u)
            # twice the signed area of the polygon start, knots i..j, end (shoelace)
            area2 = cross2(start, ki) + inner + cross2(kj, end) + cross2(end, start)
            area2 = np.where(has, area2, 0.0)
            cap = 2 * rate * np.abs(sx - su) * (1 + 1e-9) + 1e-300
            g.append((area2 - cap, -area2 - cap))
        for g0, g1 in zip(*g):
            dg = g1 - g0
            with np.errstate(divide="ignore", invalid="ignore"):
                bound = -g0 / dg
            thi[dg > 0] = np.minimum(thi[dg > 0], bound[dg > 0])
            tlo[dg < 0] = np.maximum(tlo[dg < 0], bound[dg < 0])
            bad |= (dg == 0) & (g0 > 0)


def _local_error(points, cells, other, vol, e_own, h, verts, nv) -> np.ndarray:
    """Lemma 1 over each slider's star at its current position."""
    x = points[verts][e_own]
    pa, pb = points[other[:, 0]], points[other[:, 1]]
    hm = np.broadcast_to(h[0], (len(e_own), 2, 2)) if h.shape[0] == 1 else h[verts[e_own]]
    s_e = edge_sums((x - pa, x - pb, pa - pb), hm)
    return np.bincount(e_own, weights=lemma1_value(vol, s_e, 2), minlength=nv)
