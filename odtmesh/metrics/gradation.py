"""Metric gradation: the sizes a metric asks for may grow by at most a factor ``hgrad``
per unit of metric length between neighbours (MMG's ``-hgrad``).

Borouchaki, Hecht and Frey, "Mesh gradation control", Int. J. Numer. Meth. Engng 43
(1998) 1143-1165, the H-correction: along an edge pq of length l = sqrt(e^T M_p e) in the
metric of p (e = q - p), the metric of p spreads to q as

    M_p->q = eta(l)^2 M_p,   eta(l) = 1 / (1 + l ln(hgrad)),

(every size of M_p grown by the factor 1 + l ln(hgrad)), and M_q is replaced by the
intersection M_q ∩ M_p->q: by simultaneous reduction, in the basis P that makes both
diagonal (P^T M_q P = I, P^T M_p->q P = diag(mu)), the larger of the two eigenvalues in
each direction, M_q ∩ M = P^-T diag(max(1, mu)) P^-1 (the largest ellipse's metric inside
both unit balls' intersection that this basis gives). This is repeated over the edges
until no tensor changes by more than ``tol`` (a work list: the neighbours of each changed
vertex are looked at again; linear work per pass).

For isotropic metrics M = h^-2 I it is exactly MMG's isotropic gradation
(``MMG5_gradsiz_iso``, MMG storing ln(hgrad)): h_q <= h_p + ln(hgrad) |pq| along every
edge, so the graded sizes are h_q = min over p of (h_p + ln(hgrad) d(p, q)), d the
shortest path along the edges: sizes grow at most linearly with the distance from a small
one, at the rate dh/ds = ln(hgrad), i.e. by a factor hgrad per unit of metric length
(dh / h = ln(hgrad) ds / h). MMG's anisotropic routine differs in detail (it works on
each edge's pair of metrics in its own way); for isotropic tensors the two coincide.

Gradation is not invariant under a constant scale of the metric (l grows with it): it
means what it says for the metric a mesh is made to, at its final scale. ``adapt``
applies a ``GradedMetric`` at the scale it adapts to (``at_scale``), as MMG applies
``-hgrad`` to the metric it remeshes with.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from odtmesh.errors import MetricError
from odtmesh.fields.recovery import Background
from odtmesh.kernels.compiled import njit

#: a tensor that grows by less than this relative amount in every direction is unchanged
TOLERANCE = 1e-6
#: MMG's default -hgrad
MMG_HGRAD = 1.3


def check_hgrad(hgrad: float) -> float:
    """``hgrad`` as a float, or a MetricError unless it is a number above 1."""
    if isinstance(hgrad, bool) or not isinstance(hgrad, (int, float, np.floating)):
        raise MetricError(f"the gradation must be a number above 1, got {hgrad!r}")
    if not (1.0 < float(hgrad) < math.inf):
        raise MetricError(f"the gradation must be a number above 1, got {hgrad}")
    return float(hgrad)


def edges_of(cells: np.ndarray) -> np.ndarray:
    """The unique edges (E, 2) of simplices ``cells`` (M, k); (E, 2) edges come back
    sorted and unique."""
    cells = np.asarray(cells, dtype=np.int64)
    k = cells.shape[1]
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    e = np.concatenate([cells[:, [i, j]] for i, j in pairs]) if pairs else cells
    e = np.sort(e, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    return np.unique(e, axis=0)


def intersection(m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    """The metric intersection M1 ∩ M2 by simultaneous reduction, for (..., d, d)
    symmetric positive definite stacks: with M1 = L L^T and L^-1 M2 L^-T = U diag(mu) U^T,
    L U diag(max(1, mu)) U^T L^T (= P^-T diag(max(lambda_i, mu_i)) P^-1 with P = L^-T U,
    lambda_i = P_i^T M1 P_i = 1, mu_i = P_i^T M2 P_i)."""
    m1 = np.asarray(m1, dtype=float)
    m2 = np.asarray(m2, dtype=float)
    low = np.linalg.cholesky(m1)
    inv = np.linalg.inv(low)
    a = inv @ m2 @ np.swapaxes(inv, -1, -2)
    mu, u = np.linalg.eigh(0.5 * (a + np.swapaxes(a, -1, -2)))
    b = low @ u
    out = (b * np.maximum(mu, 1.0)[..., None, :]) @ np.swapaxes(b, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


@njit(cache=True)
def _grade(points, ptr, nbr, m, log_grad, tol, most):
    """The H-correction in place on ``m`` (N, d, d) over the graph (ptr, nbr), by a work
    list of the vertices whose tensor changed. Returns the number of updates."""
    n, d = points.shape
    queue = np.empty(n, dtype=np.int64)
    queued = np.ones(n, dtype=np.bool_)
    for i in range(n):
        queue[i] = i
    head = 0
    size = n
    updates = 0
    e = np.empty(d)
    while size > 0 and updates < most:
        p = queue[head]
        head = (head + 1) % n
        size -= 1
        queued[p] = False
        mp = m[p]
        for k in range(ptr[p], ptr[p + 1]):
            q = nbr[k]
            for j in range(d):
                e[j] = points[q, j] - points[p, j]
            l2 = 0.0
            for i in range(d):
                for j in range(d):
                    l2 += e[i] * mp[i, j] * e[j]
            eta = 1.0 / (1.0 + math.sqrt(max(l2, 0.0)) * log_grad)
            t = (eta * eta) * mp
            low = np.linalg.cholesky(m[q])
            inv = np.linalg.inv(low)
            a = inv @ t @ inv.T
            a = 0.5 * (a + a.T)
            mu, u = np.linalg.eigh(a)
            if mu[d - 1] <= 1.0 + tol:
                continue
            b = low @ u
            for i in range(d):
                for j in range(d):
                    s = 0.0
                    for c in range(d):
                        s += b[i, c] * max(mu[c], 1.0) * b[j, c]
                    m[q, i, j] = s
            for i in range(d):
                for j in range(i + 1, d):
                    s = 0.5 * (m[q, i, j] + m[q, j, i])
                    m[q, i, j] = s
                    m[q, j, i] = s
            updates += 1
            if not queued[q]:
                queue[(head + size) % n] = q
                size += 1
                queued[q] = True
    return updates


def graded(
    points: np.ndarray, edges: np.ndarray, tensors: np.ndarray, hgrad: float,
    tol: float = TOLERANCE,
) -> np.ndarray:  # fmt: skip
    """The metric ``tensors`` (N, d, d) at ``points`` (N, d) graded along ``edges`` (E, 2)
    or the edges of ``cells`` (M, k > 2) with the factor ``hgrad`` > 1 (the module
    docstring: Borouchaki, Hecht and Frey 1998, M_q <- M_q ∩ (1 + l ln hgrad)^-2 M_p along
    every edge, until nothing changes by more than ``tol``). Every tensor only grows
    (in the Loewner order): sizes only shrink. A new array; the input is not changed."""
    hgrad = check_hgrad(hgrad)
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.ndim == 1:
        points = points[:, None]
    n, d = points.shape
    m = np.array(tensors, dtype=np.float64, order="C").reshape(n, d, d)
    e = np.asarray(edges, dtype=np.int64)
    e = edges_of(e) if e.shape[1] > 2 else e
    if not len(e) or n < 2:
        return m
    both = np.concatenate([e, e[:, ::-1]])
    both = both[np.lexsort((both[:, 1], both[:, 0]))]
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(both[:, 0], minlength=n), out=ptr[1:])
    nbr = np.ascontiguousarray(both[:, 1])
    _grade(points, ptr, nbr, m, math.log(hgrad), float(tol), 200 * len(both))
    return m


class GradedMetric:
    """A metric of tensors at the vertices of a background mesh (a ``Field``: what
    ``metrics.from_values`` and ``field:`` make) with a gradation ``hgrad``: ``adapt``
    scales it to its target and grades the scaled tensors on the background mesh
    (``at_scale``). Everything else (``vertex_tensors`` included: the tensors before the
    gradation) is the field's."""

    def __init__(self, field, hgrad: float) -> None:
        self.field = field
        self.hgrad = check_hgrad(hgrad)
        self._cache: tuple[float, object] | None = None

    def __getattr__(self, name: str):
        if name == "field":  # not yet set (copy, pickling): no recursion
            raise AttributeError(name)
        return getattr(self.field, name)

    @property
    def description(self) -> str:
        return f"{self.field.description}, graded (hgrad {self.hgrad:g}, at the target's scale)"

    def graded_tensors(self, scale: float) -> np.ndarray:
        """The background's tensors times ``scale``, graded, divided by ``scale``."""
        bg = self.field.background
        return graded(bg.points, bg.cells, scale * bg.data, self.hgrad) / scale

    def at_scale(self, scale: float):
        """The field with its background's tensors graded at ``scale`` (then unscaled:
        the same scale the adaptation multiplies every field by)."""
        if self._cache is not None and self._cache[0] == scale:
            return self._cache[1]
        bg = self.field.background
        out = copy.copy(self.field)
        out.background = Background(bg.points, bg.cells, bg.nbr, self.graded_tensors(scale))
        self._cache = (scale, out)
        return out
