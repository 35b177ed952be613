"""Boundary transitions with --free-boundary (2D; the paper's Figure 4 discussion).

On a straight piece of the outer boundary, between its curve neighbours a and b:

- *leave*: a sliding boundary vertex i whose optimal position lies inside the domain
  moves in: the boundary edges ai and ib are replaced by ab, and the new triangle
  (i, b, a) closes its star, which then has the polygon of its old link as its kernel
  region. The position is the ODT point of the closed star (eq. 16 with the vertex's
  Hessian), pulled back towards the boundary until every cell keeps the sweeps' volume
  floor;
- *join*: an interior vertex i with a boundary triangle (i, a, b) whose optimal position
  falls on the boundary moves onto the segment ab, to the exact minimiser of its star's
  error along it, and the triangle (i, a, b) is removed: ai and ib become boundary edges.

Both change the number of cells by one, keep the domain exactly (the union of the star
is the same polygon), and are made only when the error of the star (Lemma 1 with the
vertex's Hessian, as the sliding moves use) drops and the star's smallest angle in the
vertex's metric stays at least min(MIN_ANGLE, before). Curved pieces, material interfaces,
corners and vertices on a constrained (line-block) edge other than the boundary's own do
not take part. Line-block edges along the boundary follow: ai + ib -> ab, ab -> ai + ib,
the new line taking the data of the one it splits.

Transitions of one pass have disjoint stars and are applied together, through the working
mesh (``WorkingMesh.replace_cells``), which rebuilds its neighbours and constraints; the
curves are updated here and the run recolours.
"""

from __future__ import annotations

import math

import numpy as np

from odtmesh.kernels.geometry import corner_angles, cross2
from odtmesh.kernels.simplex import edge_sums, lemma1_value
from odtmesh.remesh.working import WorkingMesh
from odtmesh.smoothing.boundary import Curves

#: relative tolerance for "straight": the knots between a and b are within this of the line
STRAIGHT = 1e-10
#: relative error decrease a transition must achieve
TRANSITION_RTOL = 1e-9
#: a transition must keep the star's smallest angle, measured in the vertex's metric, at
#: least min(this, the smallest before) in degrees: the error alone would take vertices
#: off the boundary into flat triangles for a gain of a fraction of a percent
MIN_ANGLE = 20.0
#: fractions of the way to the ODT point tried for a vertex leaving the boundary
LEAVE_STEPS = (1.0, 0.5, 0.25)


def _lemma1(x, p, q, h):
    """Lemma 1 of the triangles (x, p_k, q_k) in one Hessian h; signed area."""
    area = 0.5 * cross2(p - x, q - x)
    return area, lemma1_value(area, edge_sums((p - x, q - x, p - q), h), 2)


def _angles(x, p, q, h):
    """The angles (degrees, (K, 3)) of the triangles (x, p_k, q_k) in the metric h."""
    lt = np.linalg.cholesky(h).T  # |L^T u| = sqrt(u^T h u)
    x, p, q = x @ lt.T, p @ lt.T, q @ lt.T
    return corner_angles(np.stack([np.broadcast_to(x, p.shape), p, q], axis=1))


def _odt_point(x, p, q, h):
    """The minimiser of the star error sum_k |(y, p_k, q_k)| (f(y) + f(p_k) + f(q_k)) / 3
    over y, f = (y - x)^T h (y - x) / 2: the ODT point (16) of the closed fan (p_k, q_k),
    and the fan's area A and G = sum_k grad|tau_k| (f(p_k) + f(q_k))."""
    w = p - q
    g = 0.5 * np.stack([w[:, 1], -w[:, 0]], axis=1)
    fp = 0.5 * np.einsum("ki,ij,kj->k", p - x, h, p - x)
    fq = 0.5 * np.einsum("ki,ij,kj->k", q - x, h, q - x)
    big = (g * (fp + fq)[:, None]).sum(axis=0)
    area = 0.5 * cross2(p - x, q - x).sum()
    return x - np.linalg.solve(h, big) / area, area, big


class Pass:
    """One pass of transitions on a working mesh (see the module docstring): ``cv`` its
    curves, ``floor_cos`` the run's angle-guard floor."""

    def __init__(self, wm: WorkingMesh, cv: Curves, floor_cos: float) -> None:
        self.st = wm
        self.cv = cv
        n = len(wm.points)
        star = wm.star()
        self.ptr, self.inc_t, self.inc_k = star.ptr, star.inc_t, star.inc_k
        self.slider_of = np.full(n, -1, dtype=np.int64)
        self.slider_of[self.cv.sliders] = np.arange(len(self.cv.sliders))
        self.corner = np.zeros(n, dtype=bool)
        self.corner[self.cv.corners] = True
        self.touched = np.zeros(n, dtype=bool)
        self.labels = wm.labels
        # the angle a transition keeps: MIN_ANGLE, and the driver's guard floor (the
        # input's smallest angle) where that is larger
        floor = math.degrees(math.acos(min(max(floor_cos, -1.0), 1.0)))
        self.min_angle = max(MIN_ANGLE, floor)
        self.add: list[tuple[int, int, int, int]] = []  # new cells (a, b, c, origin)
        self.remove: list[int] = []
        self.leave: list[tuple[int, int, int]] = []  # (i, a, b)
        self.join: list[tuple[int, int, int, float]] = []  # (i, a, b, t)

    # -- geometry of the curves ---------------------------------------------------
    def _straight(self, a: int, b: int, sa: float, sb: float) -> bool:
        """Is the input polyline between arclengths sa (at vertex a) and sb (b) straight?"""
        cv = self.cv
        if not np.isfinite(sa) or not np.isfinite(sb):
            return False
        lo, hi = min(sa, sb), max(sa, sb)
        if cv.curved_between(lo, hi):  # on the model's curve: no transitions there
            return False
        inner = cv.knot_xy[(cv.knots > lo) & (cv.knots < hi)]
        pa, pb = self.st.points[a], self.st.points[b]
        d = pb - pa
        ln = float(np.hypot(*d))
        if ln == 0 or not inner.size:
            return ln > 0
        dist = np.abs(cross2(d, inner - pa)) / ln
        return bool(dist.max() <= STRAIGHT * ln)

    def _arc(self, a: int, b: int) -> tuple[float, float]:
        """Arclengths of the consecutive curve vertices a (before) and b (after) on their
        chain; nan if they are not consecutive."""
        cv = self.cv
        ja, jb = self.slider_of[a], self.slider_of[b]
        if ja >= 0 and cv.next[ja] == b:
            sa = cv.s[a]
            sb = cv.s[b] if jb >= 0 else cv.hi_fix[ja]
            return float(sa), float(sb)
        if jb >= 0 and cv.prev[jb] == a:
            sa = cv.s[a] if ja >= 0 else cv.lo_fix[jb]
            return float(sa), float(cv.s[b])
        return float("nan"), float("nan")

    def _star(self, i: int):
        """Cells of i's star and their other two vertices in counter-clockwise order."""
        e = np.arange(self.ptr[i], self.ptr[i + 1])
        t, k = self.inc_t[e], self.inc_k[e]
        cells = self.st.cells
        return t, cells[t, (k + 1) % 3], cells[t, (k + 2) % 3], k

    def _free_star(self, t) -> bool:
        verts = np.unique(self.st.cells[t])
        return not self.touched[verts].any() and len(np.unique(self.labels[t])) == 1

    # -- the two transitions ------------------------------------------------------
    def try_leave(self, j: int, h: np.ndarray, frac: float) -> bool:
        st, cv = self.st, self.cv
        i = int(cv.sliders[j])
        a, b = int(cv.prev[j]), int(cv.next[j])
        t, p, q, k = self._star(i)
        if len(t) < 2 or not self._free_star(t):
            return False
        # i must touch the boundary by ai and ib only, both true boundary edges
        nb_i = st.nbr[t, (k + 1) % 3], st.nbr[t, (k + 2) % 3]
        cons_i = st.cons[t, (k + 1) % 3], st.cons[t, (k + 2) % 3]
        if int(cons_i[0].sum() + cons_i[1].sum()) != 2:
            return False
        if int((nb_i[0] < 0).sum() + (nb_i[1] < 0).sum()) != 2:
            return False
        sa = cv.s[a] if self.slider_of[a] >= 0 else cv.lo_fix[j]
        sb = cv.s[b] if self.slider_of[b] >= 0 else cv.hi_fix[j]
        if not self._straight(a, b, float(sa), float(sb)):
            return False
        # the link from one of a, b around to the other
        first = set(p.tolist()) - set(q.tolist())
        last = set(q.tolist()) - set(p.tolist())
        if first | last != {a, b}:
            return False
        v0, vm = first.pop(), last.pop()
        pts = st.points
        x = pts[i]
        pa = np.vstack([pts[p], pts[vm]])
        qa = np.vstack([pts[q], pts[v0]])
        old = _lemma1(x, pts[p], pts[q], h)[1].sum()
        angle = min(self.min_angle, _angles(x, pts[p], pts[q], h).min())
        y_star, _, _ = _odt_point(x, pa, qa, h)
        if not np.all(np.isfinite(y_star)):
            return False
        for s in LEAVE_STEPS:
            y = x + s * (y_star - x)
            area, err = _lemma1(y, pa, qa, h)
            if area.min() <= frac * area.sum() / len(area):
                continue
            if err.sum() < old * (1 - TRANSITION_RTOL) and _angles(y, pa, qa, h).min() >= angle:
                st.points[i] = y
                self.add.append((i, vm, v0, int(st.origin[t[0]])))
                self.leave.append((i, a, b))
                self.touched[np.unique(st.cells[t])] = True
                return True
        return False

    def try_join(self, i: int, h: np.ndarray, frac: float) -> bool:
        st = self.st
        t, p, q, k = self._star(i)
        bnd = st.nbr[t, k] < 0
        if bnd.sum() != 1 or st.cons[t, k].sum() != 1 or not self._free_star(t):
            return False
        r = int(np.flatnonzero(bnd)[0])
        u, v = int(p[r]), int(q[r])  # the boundary edge, counter-clockwise seen from i
        on = lambda w: self.slider_of[w] >= 0 or self.corner[w]  # noqa: E731
        if not (on(u) and on(v)):
            return False
        if np.isfinite(self._arc(u, v)[0]):
            a, b = u, v
        elif np.isfinite(self._arc(v, u)[0]):
            a, b = v, u
        else:
            return False
        if not self._straight(a, b, *self._arc(a, b)):
            return False
        pts = st.points
        x = pts[i]
        keep = np.arange(len(t)) != r
        old = _lemma1(x, pts[p], pts[q], h)[1].sum()
        _, area, big = _odt_point(x, pts[p[keep]], pts[q[keep]], h)
        pa, pb = pts[a], pts[b]
        d = pb - pa
        den = area * (d @ h @ d)
        if not den > 0:
            return False
        tt = float(np.clip(-(area * (d @ h @ (pa - x)) + d @ big) / den, 0.02, 0.98))
        y = pa + tt * d
        ar, err = _lemma1(y, pts[p[keep]], pts[q[keep]], h)
        if ar.min() <= frac * ar.sum() / len(ar) or not err.sum() < old * (1 - TRANSITION_RTOL):
            return False
        if _angles(y, pts[p[keep]], pts[q[keep]], h).min() < min(
            self.min_angle, _angles(x, pts[p], pts[q], h).min()
        ):
            return False
        st.points[i] = y
        self.remove.append(int(t[r]))
        self.join.append((i, a, b, tt))
        self.touched[np.unique(st.cells[t])] = True
        return True

    # -- applying a pass -----------------------------------------------------------
    def apply(self) -> None:
        st, cv = self.st, self.cv
        for i, a, b in self.leave:
            st.replace_facets([(a, i), (i, b)], [(a, b)])
            _drop_slider(cv, i, a, b)
        for i, a, b, tt in self.join:
            st.replace_facets([(a, b)], [(a, i), (i, b)])
            sa, sb = self._arc_after(a, b)
            _add_slider(cv, i, a, b, sa + tt * (sb - sa))
        new = np.array([c[:3] for c in self.add], dtype=np.int64).reshape(-1, 3)
        st.replace_cells(self.remove, new, np.array([c[3] for c in self.add], dtype=np.int64))

    def _arc_after(self, a: int, b: int) -> tuple[float, float]:
        self.slider_of = np.full(len(self.st.points), -1, dtype=np.int64)
        self.slider_of[self.cv.sliders] = np.arange(len(self.cv.sliders))
        return self._arc(a, b)


def _drop_slider(cv, i: int, a: int, b: int) -> None:
    j = int(np.flatnonzero(cv.sliders == i)[0])
    ja = np.flatnonzero(cv.sliders == a)
    jb = np.flatnonzero(cv.sliders == b)
    if ja.size:
        cv.next[ja[0]] = b
        if not jb.size:
            cv.hi_fix[ja[0]] = cv.hi_fix[j]
    if jb.size:
        cv.prev[jb[0]] = a
        if not ja.size:
            cv.lo_fix[jb[0]] = cv.lo_fix[j]
    cv.s[i] = np.nan
    keep = np.arange(len(cv.sliders)) != j
    for name in ("sliders", "prev", "next", "lo_fix", "hi_fix"):
        setattr(cv, name, getattr(cv, name)[keep])


def _add_slider(cv, i: int, a: int, b: int, s: float) -> None:
    ja = np.flatnonzero(cv.sliders == a)
    jb = np.flatnonzero(cv.sliders == b)
    lo = hi = np.nan
    if ja.size:
        cv.next[ja[0]] = i
    if jb.size:
        cv.prev[jb[0]] = i
    if not ja.size:  # a is a corner: i inherits b's (or a's chain's) fixed end
        lo = cv.lo_fix[jb[0]] if jb.size else np.nan
        if jb.size:
            cv.lo_fix[jb[0]] = np.nan
    if not jb.size:
        hi = cv.hi_fix[ja[0]] if ja.size else np.nan
        if ja.size:
            cv.hi_fix[ja[0]] = np.nan
    cv.sliders = np.append(cv.sliders, i)
    cv.prev = np.append(cv.prev, a)
    cv.next = np.append(cv.next, b)
    cv.lo_fix = np.append(cv.lo_fix, lo)
    cv.hi_fix = np.append(cv.hi_fix, hi)
    cv.s[i] = s


def run(run, cv: Curves, h: np.ndarray) -> tuple[int, int]:
    """One pass over the candidates of a smoothing run (``driver.Run``) on the curves
    ``cv``: (vertices that left the boundary, that joined it); ``h`` the Hessians the
    moves use."""
    wm, frac = run.wm, run.frac
    p = Pass(wm, cv, run.floor_cos)
    hv = lambda i: h[0] if h.shape[0] == 1 else h[i]  # noqa: E731
    for j in range(len(p.cv.sliders)):
        p.try_leave(j, hv(int(p.cv.sliders[j])), frac)
    # interior vertices with a boundary triangle
    bt = np.flatnonzero((wm.nbr < 0).any(axis=1))
    cand = np.unique(wm.cells[bt])
    cand = cand[run.free[cand] & (p.slider_of[cand] < 0) & ~p.corner[cand]]
    for i in cand:
        p.try_join(int(i), hv(int(i)), frac)
    if p.leave or p.join:
        p.apply()
        run.topology_changed()
    return len(p.leave), len(p.join)
