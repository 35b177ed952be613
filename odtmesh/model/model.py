"""The geometric model: ``build`` (features, then the smooth pieces) and ``Model``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree

from odtmesh.errors import MeshError
from odtmesh.kernels.geometry import facet_keys
from odtmesh.mesh import Mesh
from odtmesh.model import bezier
from odtmesh.model.features import (
    CORNER,
    CURVE,
    FROZEN,
    INTERIOR,
    SURFACE,
    chains,
    surfaces,
    tagged_facets,
)

#: default corner angle (degrees): a curve (ridge) turning by more than this at a vertex
CORNER_ANGLE = 30.0
#: default ridge angle (degrees): faces meeting at a larger dihedral deviation, as MMG
RIDGE_ANGLE = 45.0
#: a surface vertex whose normal makes more than arccos(CUSP_COS) with one of its faces'
#: normals is a cusp (a cone's tip): no tangent plane, it stays fixed
CUSP_COS = 0.25


@dataclass(eq=False)
class Model:
    """A smooth model of a mesh's boundaries and interfaces (see ``odtmesh.model``).

    Elements and hints: the model's pieces are made of *segments* (cubic curves: the 2D
    feature curves, the 3D ridge curves) numbered 0 .. S-1 and, in 3D, *faces* (cubic
    Bezier triangles, one per input boundary/interface triangle) numbered S .. S+F-1
    in one integer space; a hint is such a number and says which piece a point belongs
    to (the chain of segments or the patch of faces that element is on).
    """

    dim: int
    #: (N,) what each input vertex is: INTERIOR, SURFACE, CURVE, CORNER or FROZEN
    kind: np.ndarray
    #: (N,) the patch of a SURFACE vertex, the curve of a CURVE vertex, else -1
    piece: np.ndarray
    #: (N,) an element hint of every boundary vertex (a face of its patch, a segment of
    #: its curve; for corners and frozen vertices any element they are on), -1 inside
    vertex_hint: np.ndarray
    segments: np.ndarray  # (S, 2) vertex ids
    segment_curve: np.ndarray  # (S,) curve id
    segment_nbr: np.ndarray  # (S, 2) the segment across end 0 / end 1, -1 at a corner
    segment_ctrl: np.ndarray  # (S, 4, d) cubic Bezier control points
    segment_kappa: np.ndarray  # (S, 2) curvature at the two ends
    faces: np.ndarray  # (F, 3) vertex ids (3D; (0, 3) in 2D)
    face_patch: np.ndarray  # (F,) patch id
    face_nbr: np.ndarray  # (F, 3) the face across the edge opposite local vertex k, in
    # the same patch; -1 across a ridge
    face_ctrl: np.ndarray  # (F, 10, 3) Bezier triangle control points (bezier.TRI_INDEX)
    face_kappa: np.ndarray  # (F, 3) largest principal curvature at the three corners
    #: (P, 3) of each patch: constrained facet tag (-1: none), materials behind and in
    #: front of its oriented faces (-1: outside the domain)
    patch_tag: np.ndarray
    #: (C, 3) of each 2D curve the same tags; in 3D, (C, 0)
    curve_tag: np.ndarray
    #: what could not be modelled, one line each (the vertices are FROZEN)
    notes: tuple[str, ...] = ()
    _tree: object = field(default=None, repr=False)
    #: per element width (2: segments, 3: faces) their sorted facet keys and ids
    _keys: dict[int, tuple[np.ndarray, np.ndarray]] | None = field(default=None, repr=False)

    # -- elements -------------------------------------------------------------------
    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def n_elements(self) -> int:
        return len(self.segments) + len(self.faces)

    def hints_of(self, elements: np.ndarray) -> np.ndarray:
        """The hints (K,) of input edges (K, 2) or, in 3D, faces (K, 3) given by vertex
        ids: the segment or face they are, -1 for one not in the model (an edge of a
        patch that is no ridge has no segment: give one of its faces)."""
        el = np.asarray(elements, dtype=np.int64)
        if self._keys is None:
            out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
            for arr, offset in ((self.segments, 0), (self.faces, self.n_segments)):
                k = facet_keys(arr)
                o = np.argsort(k)
                out[arr.shape[1]] = (k[o], o + offset)
            self._keys = out
        keys, ids = self._keys[el.shape[1]]
        if not len(keys):
            return np.full(len(el), -1, dtype=np.int64)
        k = facet_keys(el)
        pos = np.minimum(np.searchsorted(keys, k), len(keys) - 1)
        return np.where(keys[pos] == k, ids[pos], -1)

    # -- projection -----------------------------------------------------------------
    def project(self, points: np.ndarray, hint: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The closest points (P, d) to ``points`` on the pieces of ``hint`` (P,), and
        the elements they are on (the new hints).

        A point hinted with a segment stays on that segment's curve (between its corners),
        one hinted with a face on that face's patch (its border is the ridge curves). A
        hint of -1 takes the nearest piece of the whole model. Corners are not special
        here: do not move CORNER and FROZEN vertices (``kind``)."""
        x, h, _ = self._locate(np.asarray(points, dtype=float), hint)
        return x, h

    def edge_point(
        self, a: np.ndarray, b: np.ndarray, hint: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The model point between boundary points a and b (P, d) of one piece, for an
        edge split: the midpoint projected onto the piece of ``hint`` (the element the
        edge lies on: its segment on a curve, one of its faces on a patch)."""
        mid = 0.5 * (np.asarray(a, dtype=float) + np.asarray(b, dtype=float))
        return self.project(mid, hint)

    def curvature(self, points: np.ndarray, hint: np.ndarray) -> np.ndarray:
        """The curvature (P,) of the model at the closest points of ``points`` on the
        pieces of ``hint``: the curve's on a segment, the largest principal curvature's
        magnitude on a face; interpolated from the element's vertices. With a deviation
        D, edges of length about ``size_for_deviation(kappa, D)`` keep within D."""
        _, h, par = self._locate(np.asarray(points, dtype=float), hint)
        s = self.n_segments
        out = np.empty(len(h))
        on_seg = h < s
        t = par[on_seg, 0]
        k = self.segment_kappa[h[on_seg]]
        out[on_seg] = (1 - t) * k[:, 0] + t * k[:, 1]
        f = h[~on_seg] - s
        out[~on_seg] = np.einsum("pk,pk->p", par[~on_seg], self.face_kappa[f])
        return out

    def distances(self, points: np.ndarray) -> np.ndarray:
        """The distance (P,) of each point from the model (its nearest piece)."""
        x = np.asarray(points, dtype=float)
        if not self.n_elements or not len(x):
            return np.full(len(x), np.inf)
        tree, owner = self._samples()
        k = min(6, len(owner))
        _, idx = tree.query(x, k=k)
        idx = idx.reshape(len(x), k)
        best = np.full(len(x), np.inf)
        for j in range(k):
            y, _, _ = self._locate(x, owner[idx[:, j]])
            best = np.minimum(best, np.linalg.norm(y - x, axis=1))
        return best

    def distance(self, points: np.ndarray) -> float:
        """The largest distance of ``points`` from the model (0 for none)."""
        d = self.distances(points)
        return float(d.max()) if d.size else 0.0

    # -- internals --------------------------------------------------------------------
    def _samples(self):
        if self._tree is None:
            s = self.n_segments
            pts, owner = [], []
            if s:
                t = np.array([0.0, 0.5, 1.0])
                for tv in t:
                    pts.append(bezier.curve_eval(self.segment_ctrl, np.full(s, tv)))
                    owner.append(np.arange(s))
            if len(self.faces):
                nf = len(self.faces)
                lams = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1 / 3, 1 / 3, 1 / 3],
                                 [0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5]])  # fmt: skip
                for lam in lams:
                    pts.append(bezier.tri_eval(self.face_ctrl, np.tile(lam, (nf, 1))))
                    owner.append(np.arange(nf) + s)
            self._tree = (cKDTree(np.concatenate(pts)), np.concatenate(owner))
        return self._tree

    def _locate(self, x: np.ndarray, hint: np.ndarray):
        """(closest points, hints, parameters (P, 3): t on a segment, barycentric
        coordinates on a face)."""
        h = np.array(np.broadcast_to(np.asarray(hint, dtype=np.int64), (len(x),)))
        if np.any(h >= self.n_elements):
            raise MeshError(f"hints must be below {self.n_elements}, got {int(h.max())}")
        lost = np.flatnonzero(h < 0)
        if lost.size:
            tree, owner = self._samples()
            _, idx = tree.query(x[lost])
            h[lost] = owner[idx]
        s = self.n_segments
        out = np.empty_like(x)
        par = np.zeros((len(x), 3))
        seg = np.flatnonzero(h < s)
        if seg.size:
            y, hs, t = bezier.curve_closest(
                self.segment_ctrl, self.segment_nbr, self.segments, x[seg], h[seg]
            )
            out[seg], h[seg], par[seg, 0] = y, hs, t
        fc = np.flatnonzero(h >= s)
        if fc.size:
            y, hf, lam = bezier.tri_closest(self.face_ctrl, self.face_nbr, x[fc], h[fc] - s)
            out[fc], h[fc], par[fc] = y, hf + s, lam
        return out, h, par


def size_for_deviation(kappa: np.ndarray, deviation: float) -> np.ndarray:
    """The edge length whose chord deviates by ``deviation`` from an arc of curvature
    kappa: sqrt(8 D / kappa) (infinite where kappa is 0)."""
    k = np.asarray(kappa, dtype=float)
    with np.errstate(divide="ignore"):
        return np.sqrt(8.0 * deviation / k)


def build(
    mesh: Mesh,
    corner_angle: float = CORNER_ANGLE,
    ridge_angle: float = RIDGE_ANGLE,
    *,
    facet_tags: np.ndarray | None = None,
    pinned: np.ndarray | None = None,
) -> Model:
    """The model of ``mesh``'s boundaries and interfaces (see ``odtmesh.model``).

    ``facet_tags`` (K,): a tag per row of ``mesh.constrained`` (gmsh physical curves or
    surfaces, Medit refs); pieces split where the tags change. ``pinned`` (N,) bool:
    vertices that are corners (None: ``mesh.pinned``)."""
    if not 0 < corner_angle < 180:
        raise MeshError(f"the corner angle must be between 0 and 180 degrees, got {corner_angle}")
    if not 0 < ridge_angle < 180:
        raise MeshError(f"the ridge angle must be between 0 and 180 degrees, got {ridge_angle}")
    pts = np.asarray(mesh.points)
    n, d = pts.shape
    pin = np.zeros(n, dtype=bool)
    given = mesh.pinned if pinned is None else pinned
    if given is not None:
        pin |= np.asarray(given, dtype=bool)
    fac = tagged_facets(mesh, facet_tags)
    frozen = np.zeros(n, dtype=bool)
    notes: list[str] = []
    kind = np.zeros(n, dtype=np.int8)
    piece = np.full(n, -1, dtype=np.int64)
    hint = np.full(n, -1, dtype=np.int64)
    if d == 2:
        edges = fac.verts
        odeg = np.bincount(edges[fac.outer].ravel(), minlength=n)
        if np.any(odeg > 2):
            frozen |= odeg > 2
            notes.append(f"{int((odeg > 2).sum())} vertices where the domain touches itself "
                         "stay fixed")  # fmt: skip
        ch = chains(pts, edges, fac.tag, pin | frozen, corner_angle)
        ctrl = _curve_ctrl(pts, ch)
        nc = int(ch.curve.max()) + 1 if len(ch.curve) else 0
        curve_tag = np.zeros((nc, 3), dtype=np.int64)
        curve_tag[ch.curve] = fac.tag
        faces = np.zeros((0, 3), dtype=np.int64)
        face_patch = np.zeros(0, dtype=np.int64)
        face_nbr = np.zeros((0, 3), dtype=np.int64)
        face_ctrl = np.zeros((0, 10, 3))
        face_kappa = np.zeros((0, 3))
        patch_tag = np.zeros((0, 3), dtype=np.int64)
    else:
        sf = surfaces(mesh, fac, ridge_angle, frozen)
        notes += sf.notes
        nodes = _normals(pts, sf, frozen, notes)
        on_ridge = np.zeros(n, dtype=bool)
        on_ridge[sf.ridges.ravel()] = True
        # a vertex off the ridges on two patches (patches touching at a vertex)
        node_v = nodes["v"]
        many = np.bincount(node_v, minlength=n) > 1
        touching = many & ~on_ridge
        if touching.any():
            frozen |= touching
            notes.append(f"{int(touching.sum())} vertices where surface pieces touch stay fixed")
        ch = chains(pts, sf.ridges, None, pin | frozen, corner_angle)
        ctrl = _curve_ctrl(pts, ch)
        faces, face_patch, face_nbr = sf.faces, sf.patch, sf.nbr
        face_ctrl, face_kappa = _face_ctrl(pts, sf, nodes, ctrl, ch, frozen)
        np_ = int(face_patch.max()) + 1 if len(face_patch) else 0
        patch_tag = np.zeros((np_, 3), dtype=np.int64)
        patch_tag[face_patch] = sf.tag
        curve_tag = np.zeros((int(ch.curve.max()) + 1 if len(ch.curve) else 0, 0), np.int64)
        fv = faces.ravel()
        kind[fv] = SURFACE
        piece[fv] = np.repeat(face_patch, 3)
        hint[fv] = np.repeat(np.arange(len(faces)), 3) + len(ch.seg)
        surf = kind == SURFACE
        kind[surf & pin & ~on_ridge] = CORNER
    sv = ch.seg.ravel()
    kind[sv] = CURVE
    piece[sv] = np.repeat(ch.curve, 2)
    hint[sv] = np.repeat(np.arange(len(ch.seg)), 2)
    kind[ch.corner] = CORNER
    piece[ch.corner] = -1
    boundary = kind != INTERIOR
    kind[frozen & boundary] = FROZEN
    piece[frozen & boundary] = -1
    piece[kind == CORNER] = -1
    return Model(
        dim=d, kind=kind, piece=piece, vertex_hint=hint,
        segments=ch.seg, segment_curve=ch.curve, segment_nbr=ch.nbr, segment_ctrl=ctrl,
        segment_kappa=ch.kappa, faces=faces, face_patch=face_patch, face_nbr=face_nbr,
        face_ctrl=face_ctrl, face_kappa=face_kappa, patch_tag=patch_tag,
        curve_tag=curve_tag, notes=tuple(notes),
    )  # fmt: skip


def _handle(chord_len: np.ndarray, cos_a: np.ndarray) -> np.ndarray:
    """Length of a Bezier handle along a tangent at angle a to the chord: that of the
    circular arc with these end tangents, (4/3) tan(theta/4) r = L / (3 cos^2(a/2))."""
    return chord_len / (1.5 * (1.0 + cos_a))


def _curve_ctrl(pts: np.ndarray, ch) -> np.ndarray:
    p0, p1 = pts[ch.seg[:, 0]], pts[ch.seg[:, 1]]
    chord = p1 - p0
    L = np.linalg.norm(chord, axis=1)
    unit = chord / np.maximum(L, 1e-300)[:, None]
    t0, t1 = ch.tangent[:, 0], ch.tangent[:, 1]
    c0 = np.einsum("ij,ij->i", t0, unit)
    c1 = np.einsum("ij,ij->i", t1, unit)
    ctrl = np.stack(
        [p0, p0 + _handle(L, c0)[:, None] * t0, p1 - _handle(L, c1)[:, None] * t1, p1], axis=1
    )
    return ctrl


def _normals(pts: np.ndarray, sf, frozen: np.ndarray, notes: list) -> dict:
    """Normals and curvatures per (vertex, patch) node: a least-squares quadric
    w = a u^2 + b uv + c v^2 + d u + e v over the node's two rings within its patch, in
    the frame of the angle-weighted face normal (exact for planes: every w is 0)."""
    faces, patch = sf.faces, sf.patch
    nf = len(faces)
    npatch = int(patch.max()) + 1 if nf else 1
    x = pts[faces]
    cr = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    unit = cr / np.maximum(np.linalg.norm(cr, axis=1), 1e-300)[:, None]
    ang = np.empty((nf, 3))
    for k in range(3):
        u = x[:, (k + 1) % 3] - x[:, k]
        w = x[:, (k + 2) % 3] - x[:, k]
        ang[:, k] = np.arctan2(np.linalg.norm(np.cross(u, w), axis=1),
                               np.einsum("ij,ij->i", u, w))  # fmt: skip
    key = faces.ravel() * npatch + np.repeat(patch, 3)
    nodes, corner_node = np.unique(key, return_inverse=True)
    nn = len(nodes)
    node_v = nodes // npatch
    cf = np.repeat(np.arange(nf), 3)
    wn = np.zeros((nn, 3))
    for j in range(3):
        wn[:, j] = np.bincount(corner_node, weights=ang.ravel() * unit[cf, j], minlength=nn)
    n0 = wn / np.maximum(np.linalg.norm(wn, axis=1), 1e-300)[:, None]
    # two rings within the patch
    cn = corner_node.reshape(nf, 3)
    r = np.concatenate([cn[:, 0], cn[:, 1], cn[:, 2], cn[:, 1], cn[:, 2], cn[:, 0]])
    c = np.concatenate([cn[:, 1], cn[:, 2], cn[:, 0], cn[:, 0], cn[:, 1], cn[:, 2]])
    a = coo_matrix((np.ones(r.size), (r, c)), shape=(nn, nn)).tocsr()
    a.data[:] = 1.0
    a2 = (a + a @ a).tocoo()
    keep = a2.row != a2.col
    i, j = a2.row[keep], a2.col[keep]
    q = pts[node_v[j]] - pts[node_v[i]]
    # a frame per node
    ref = np.where(np.abs(n0[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    e1 = np.cross(n0, ref)
    e1 /= np.maximum(np.linalg.norm(e1, axis=1), 1e-300)[:, None]
    e2 = np.cross(n0, e1)
    scale = np.sqrt(np.bincount(i, weights=np.einsum("ij,ij->i", q, q), minlength=nn)
                    / np.maximum(np.bincount(i, minlength=nn), 1))  # fmt: skip
    scale = np.maximum(scale, 1e-300)
    u = np.einsum("ij,ij->i", q, e1[i]) / scale[i]
    v = np.einsum("ij,ij->i", q, e2[i]) / scale[i]
    w = np.einsum("ij,ij->i", q, n0[i]) / scale[i]
    feat = np.stack([u * u, u * v, v * v, u, v], axis=1)
    mat = np.zeros((nn, 5, 5))
    rhs = np.zeros((nn, 5))
    for p in range(5):
        rhs[:, p] = np.bincount(i, weights=feat[:, p] * w, minlength=nn)
        for s in range(p, 5):
            mat[:, p, s] = mat[:, s, p] = np.bincount(i, weights=feat[:, p] * feat[:, s],
                                                      minlength=nn)  # fmt: skip
    count = np.bincount(i, minlength=nn)
    ok = count >= 6
    ok &= np.linalg.cond(mat) < 1e8 if nn else ok
    coef = np.zeros((nn, 5))
    if ok.any():
        coef[ok] = np.linalg.solve(mat[ok], rhs[ok][:, :, None])[:, :, 0]
    ca, cb, cc, cd, ce = coef.T
    ca, cb, cc = ca / scale, cb / scale, cc / scale
    nrm = -cd[:, None] * e1 - ce[:, None] * e2 + n0
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    g2 = cd * cd + ce * ce
    # shape operator of the graph at the node: I^-1 II, I = Id + g g^T, II = H / |(g, 1)|
    hm = np.stack([np.stack([2 * ca, cb], 1), np.stack([cb, 2 * cc], 1)], 1)
    gg = np.stack([cd, ce], 1)
    first = np.eye(2)[None] + gg[:, :, None] * gg[:, None, :]
    shape = np.linalg.solve(first, hm / np.sqrt(1 + g2)[:, None, None])
    tr = shape[:, 0, 0] + shape[:, 1, 1]
    det = shape[:, 0, 0] * shape[:, 1, 1] - shape[:, 0, 1] * shape[:, 1, 0]
    disc = np.sqrt(np.maximum(tr * tr / 4 - det, 0))
    kappa = np.maximum(np.abs(tr / 2 + disc), np.abs(tr / 2 - disc))
    # where no fit: the weighted normal, and the curvature of the circles along the edges
    edge_k = np.zeros(nn)
    qq = np.einsum("ij,ij->i", q, q)
    np.maximum.at(edge_k, i, 2 * np.abs(np.einsum("ij,ij->i", q, n0[i])) / np.maximum(qq, 1e-300))
    ok &= np.einsum("ij,ij->i", nrm, n0) > 0.9  # a fit far from the faces: not used
    nrm[~ok] = n0[~ok]
    kappa[~ok] = edge_k[~ok]
    # cusps: a face at more than arccos(CUSP_COS) from the normal
    least = np.full(nn, np.inf)
    np.minimum.at(least, corner_node, np.einsum("ij,ij->i", nrm[corner_node], unit[cf]))
    cusp = (least < CUSP_COS) | (np.linalg.norm(wn, axis=1) < 1e-12)
    bad = np.unique(node_v[cusp])
    bad = bad[~frozen[bad]]
    if bad.size:
        frozen[bad] = True
        notes.append(f"{bad.size} vertices at a cusp (no tangent plane) stay fixed")
    return {"v": node_v, "corner_node": cn, "normal": nrm, "kappa": kappa}


def _face_ctrl(pts, sf, nodes, seg_ctrl, ch, frozen):
    """PN triangles (Vlachos et al.): the edge control points on the vertices' tangent
    planes (with the circle's handle length), the ridge curves' own control points on
    ridge edges, the centre point E + (E - V) / 2."""
    faces = sf.faces
    nf = len(faces)
    cn = nodes["corner_node"]
    nrm = nodes["normal"]
    ctrl = np.zeros((nf, 10, 3))
    p = pts[faces]
    ctrl[:, :3] = p
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        idx = bezier.TRI_EDGE[k]
        for a, b, slot in ((i, j, idx[1]), (j, i, idx[2])):
            chord = p[:, b] - p[:, a]
            L = np.linalg.norm(chord, axis=1)
            nv = nrm[cn[:, a]]
            t = chord - np.einsum("ij,ij->i", chord, nv)[:, None] * nv
            tl = np.linalg.norm(t, axis=1)
            cos_a = tl / np.maximum(L, 1e-300)
            handle = _handle(L, cos_a) / np.maximum(tl, 1e-300)
            pt = p[:, a] + handle[:, None] * t
            flat = (cos_a < 0.5) | frozen[faces[:, a]]
            pt[flat] = p[flat, a] + chord[flat] / 3
            ctrl[:, slot] = pt
        # ridge edges: the ridge curve's control points
        s = sf.edge_of[:, k]
        r = np.flatnonzero(s >= 0)
        if r.size:
            sc = seg_ctrl[s[r]]
            fwd = ch.seg[s[r], 0] == faces[r, i]
            ctrl[r, idx[1]] = np.where(fwd[:, None], sc[:, 1], sc[:, 2])
            ctrl[r, idx[2]] = np.where(fwd[:, None], sc[:, 2], sc[:, 1])
    e = ctrl[:, 3:9].mean(axis=1)
    v = ctrl[:, :3].mean(axis=1)
    ctrl[:, 9] = e + (e - v) / 2
    kappa = nodes["kappa"][cn]
    return ctrl, kappa
