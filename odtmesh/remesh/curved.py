"""Adaptation on the geometric model (2D): where edge splits put new boundary and
interface vertices, and which curve vertices collapses may remove.

``Placement.attach(wm, mesh)`` builds ``odtmesh.model`` of the working mesh's input and
gives the working mesh, per vertex, the model element it is on (``model_hint``, -1
inside) and whether it must stay (``model_fixed``: the model's corners and frozen
vertices); both follow the vertices through splits, collapses and renumbering. Then:

- a split of a feature edge (boundary, interface, constrained edge) on a *curved*
  segment puts its vertex at ``Model.edge_point`` (the midpoint projected onto the
  curve the edge's hint is on) and the new vertex takes the element it landed on as its
  hint; ``WorkingMesh.split_edges`` keeps the chord's midpoint instead where the curved
  point would leave a cell below EDIT_VOLUME_FRACTION of its volume (never an invalid
  mesh). On straight segments the point is the chord's midpoint, as without a model;
- a feature edge on a curved segment whose midpoint is farther than ``deviation`` from
  the model is split (``far_edges``: the adaptation counts it as long), so the chords
  keep within ``deviation`` of the model (MMG's Hausdorff parameter in meaning);
- a curve vertex b (not a corner, two feature edges p-b-q of one curve) may collapse into
  p or q when the new edge pq keeps within ``deviation`` of the model (sampled at four
  points of the chord, b's foot among them): the collapse kernel
  (``odtmesh.remesh.refine``) takes these targets where the straight-line rule refuses.

A mesh whose model has no curved segment (every boundary and interface a polygon) gets
no placement: adaptation is then exactly what it is without a model.
"""

from __future__ import annotations

import numpy as np

from odtmesh.kernels.geometry import edge_keys
from odtmesh.mesh import Mesh
from odtmesh.model import CORNER, FROZEN, Model, build

#: a segment whose inner control points are within this fraction of its chord's length
#: from the chord is straight (its splits at the chord's midpoint, as without a model)
STRAIGHT = 1e-9
#: the largest distance from the model a collapse may leave an edge at, as a fraction of
#: the bounding box's diagonal (the default of ``deviation``)
DEVIATION = 1e-4
#: chord parameters where a collapse's new edge is compared with the model (with the
#: foot of the removed vertex)
_SAMPLES = np.array([0.25, 0.5, 0.75])


class Placement:
    """The model of a working mesh's input and the per-segment straightness (module
    docstring)."""

    def __init__(self, model: Model, deviation: float) -> None:
        self.model = model
        self.deviation = float(deviation)
        c = model.segment_ctrl
        chord = c[:, 3] - c[:, 0]
        length = np.maximum(np.linalg.norm(chord, axis=1), 1e-300)
        off = np.zeros(len(c))
        for j in (1, 2):
            q = c[:, j] - c[:, 0]
            off = np.maximum(off, np.abs(chord[:, 0] * q[:, 1] - chord[:, 1] * q[:, 0]) / length)
        #: (S,) whether each segment is curved (else the chord itself)
        self.curved = off > STRAIGHT * length

    @classmethod
    def attach(
        cls, wm, mesh: Mesh, model: Model | None = None, deviation: float | None = None
    ) -> Placement | None:
        """Attach ``model`` (built here if None) of ``mesh`` (the working mesh's input) to
        ``wm``; None (nothing attached) in 3D or where no segment is curved."""
        if mesh.dim != 2:
            return None
        model = build(mesh) if model is None else model
        if not len(model.segments):
            return None
        if deviation is None:
            pts = np.asarray(mesh.points)
            deviation = DEVIATION * float(np.linalg.norm(np.ptp(pts, axis=0)))
        place = cls(model, deviation)
        if not place.curved.any():
            return None
        vo = wm.vertex_origin
        wm.model_hint = model.vertex_hint[vo].astype(np.int64)
        wm.model_fixed = np.isin(model.kind[vo], (CORNER, FROZEN))
        wm.placement = place
        return place

    # -- the feature edges of the working mesh ----------------------------------------
    @staticmethod
    def feature_edges(wm) -> np.ndarray:
        """(E, 2) the constrained edges of the working mesh, each once, a < b."""
        t, k = np.nonzero(wm.cons)
        c = wm.cells
        a, b = c[t, (k + 1) % 3], c[t, (k + 2) % 3]
        e = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
        return np.unique(e, axis=0)

    def edge_hints(self, wm, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The model element of the feature edges ab: the hint of an end that is no
        corner, else that of the input edge they are (-1: none)."""
        ha, hb = wm.model_hint[a], wm.model_hint[b]
        fa, fb = wm.model_fixed[a], wm.model_fixed[b]
        h = np.where(~fa & (ha >= 0), ha, np.where(~fb & (hb >= 0), hb, -1))
        both = np.flatnonzero(h < 0)
        if both.size:
            ia, ib = wm.vertex_origin[a[both]], wm.vertex_origin[b[both]]
            ok = (ia >= 0) & (ib >= 0)
            if ok.any():
                h[both[ok]] = self.model.hints_of(np.stack([ia[ok], ib[ok]], axis=1))
        return h

    # -- splits ---------------------------------------------------------------------
    def split_points(self, wm, edges: np.ndarray, chord: np.ndarray):
        """Positions (K, d) of the new vertices of ``edges`` (their chord points
        ``chord`` where they are no feature edge or on a straight segment) and their hints
        (K,)."""
        at = chord.copy()
        hints = np.full(len(edges), -1, dtype=np.int64)
        n = len(wm.points)
        fe = self.feature_edges(wm)
        if not len(fe):
            return at, hints
        fk = edge_keys(fe[:, 0], fe[:, 1], n)
        idx = np.flatnonzero(np.isin(edge_keys(edges[:, 0], edges[:, 1], n), fk))
        if not idx.size:
            return at, hints
        h = self.edge_hints(wm, edges[idx, 0], edges[idx, 1])
        ok = h >= 0
        idx, h = idx[ok], h[ok]
        if not idx.size:
            return at, hints
        x, hn = self.model.project(chord[idx], h)
        bent = self.curved[h] | self.curved[hn]
        at[idx[bent]] = x[bent]
        hints[idx] = np.where(bent, hn, h)
        return at, hints

    def far_edges(self, wm, edges: np.ndarray) -> np.ndarray:
        """(E,) whether each of ``edges`` is a feature edge whose midpoint is farther
        than ``deviation`` from the model (a split must bring it closer)."""
        out = np.zeros(len(edges), dtype=bool)
        n = len(wm.points)
        fe = self.feature_edges(wm)
        if not len(fe) or not len(edges):
            return out
        fk = edge_keys(fe[:, 0], fe[:, 1], n)
        idx = np.flatnonzero(np.isin(edge_keys(edges[:, 0], edges[:, 1], n), fk))
        h = self.edge_hints(wm, edges[idx, 0], edges[idx, 1])
        ok = h >= 0
        idx, h = idx[ok], h[ok]
        if not idx.size:
            return out
        bent = self.curved[h]
        idx, h = idx[bent], h[bent]
        mid = 0.5 * (wm.points[edges[idx, 0]] + wm.points[edges[idx, 1]])
        z, _ = self.model.project(mid, h)
        out[idx] = np.linalg.norm(z - mid, axis=1) > self.deviation
        return out

    # -- collapses ------------------------------------------------------------------
    def collapse_targets(self, wm, among: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) for each curve vertex b that may go (of ``among``, None: all): its two
        curve neighbours p, q (the new edge pq within ``deviation`` of the model); -1
        elsewhere."""
        n = len(wm.points)
        out = np.full((n, 2), -1, dtype=np.int64)
        fe = self.feature_edges(wm)
        if not len(fe):
            return out
        deg = np.bincount(fe.ravel(), minlength=n)
        d = np.concatenate([fe, fe[:, ::-1]])
        d = d[np.argsort(d[:, 0], kind="stable")]
        start = np.searchsorted(d[:, 0], np.arange(n + 1))
        may = (deg == 2) & ~wm.model_fixed & (wm.model_hint >= 0) & ~wm.pinned
        if among is not None:
            asked = np.zeros(n, dtype=bool)
            asked[among] = True
            may &= asked
        b = np.flatnonzero(may)
        if not b.size:
            return out
        p, q = d[start[b], 1], d[start[b] + 1, 1]
        pts = wm.points
        xp, xq, xb = pts[p], pts[q], pts[b]
        pq = xq - xp
        den = np.maximum(np.einsum("ij,ij->i", pq, pq), 1e-300)
        tb = np.clip(np.einsum("ij,ij->i", xb - xp, pq) / den, 0.0, 1.0)
        tt = np.concatenate([np.full(len(b), t) for t in _SAMPLES] + [tb])
        y = np.tile(xp, (len(_SAMPLES) + 1, 1)) + tt[:, None] * np.tile(pq, (len(_SAMPLES) + 1, 1))
        z, _ = self.model.project(y, np.tile(wm.model_hint[b], len(_SAMPLES) + 1))
        worst = np.linalg.norm(z - y, axis=1).reshape(-1, len(b)).max(axis=0)
        ok = worst <= self.deviation
        out[b[ok], 0], out[b[ok], 1] = p[ok], q[ok]
        return out

    # -- what the summary reports -----------------------------------------------------
    def boundary_distance(self, points: np.ndarray, hints: np.ndarray) -> float:
        """The largest distance of the hinted points (hint >= 0) from their model piece."""
        on = hints >= 0
        if not on.any():
            return 0.0
        z, _ = self.model.project(points[on], hints[on])
        return float(np.linalg.norm(z - points[on], axis=1).max())
