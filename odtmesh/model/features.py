"""Features of a mesh's boundaries and interfaces: the facets that carry them, curves and
corners in 2D, patches, ridge curves and corners in 3D, and the vertices where no smooth
model can be built (see ``odtmesh.model``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from odtmesh.errors import MeshError
from odtmesh.kernels.geometry import facet_keys
from odtmesh.mesh import Mesh

#: what a vertex is (``Model.kind``)
INTERIOR, SURFACE, CURVE, CORNER, FROZEN = 0, 1, 2, 3, 4
KIND_NAMES = ("interior", "surface", "curve", "corner", "frozen")


@dataclass
class Facets:
    """The boundary, interface and constrained facets, one row each."""

    verts: np.ndarray  # (F, d) vertex ids, oriented: outward of the domain on the
    # boundary, from the lower material to the higher on an interface
    tag: np.ndarray  # (F, 3): constrained facet tag (-1 if none), material on the
    # oriented side's back, material in front (-1 outside the domain)
    outer: np.ndarray  # (F,) bool: on the domain's boundary


def tagged_facets(mesh: Mesh, facet_tags: np.ndarray | None) -> Facets:
    """The facets of ``mesh.constrained_facets``, each once, oriented and tagged."""
    pts = np.asarray(mesh.points)
    cells = np.asarray(mesh.cells)
    nbr = np.asarray(mesh.neighbours)
    d = mesh.dim
    labels = np.zeros(len(cells), np.int64) if mesh.labels is None else np.asarray(mesh.labels)
    t, k = np.nonzero(np.asarray(mesh.constrained_facets))
    n = nbr[t, k]
    lt = labels[t].astype(np.int64)
    ln = np.where(n >= 0, labels[np.maximum(n, 0)], -1).astype(np.int64)
    keep = (n < 0) | (lt < ln) | ((lt == ln) & (t < n))
    t, k, n, lt, ln = t[keep], k[keep], n[keep], lt[keep], ln[keep]
    fac = np.stack([cells[t, (k + j) % (d + 1)] for j in range(1, d + 1)], axis=1)
    x0 = pts[fac[:, 0]]
    opp = pts[cells[t, k]] - x0
    if d == 2:
        e = pts[fac[:, 1]] - x0
        flip = e[:, 0] * opp[:, 1] - e[:, 1] * opp[:, 0] < 0  # the cell on the left
        fac[flip] = fac[flip][:, ::-1]
    else:
        nrm = np.cross(pts[fac[:, 1]] - x0, pts[fac[:, 2]] - x0)
        flip = np.einsum("ij,ij->i", nrm, opp) > 0  # the normal away from the cell
        fac[flip, 1], fac[flip, 2] = fac[flip, 2], fac[flip, 1].copy()
    ctag = np.full(len(fac), -1, dtype=np.int64)
    if facet_tags is not None and mesh.constrained is not None and len(mesh.constrained):
        ft = np.asarray(facet_tags, dtype=np.int64)
        if ft.shape != (len(mesh.constrained),):
            raise MeshError(
                f"facet_tags must have one tag per constrained facet, shape "
                f"({len(mesh.constrained)},), got {ft.shape}"
            )
        ck = facet_keys(np.asarray(mesh.constrained))
        order = np.argsort(ck)
        ck = ck[order]
        fk = facet_keys(fac)
        pos = np.minimum(np.searchsorted(ck, fk), len(ck) - 1)
        hit = ck[pos] == fk
        ctag[hit] = ft[order[pos[hit]]]
    return Facets(fac, np.stack([ctag, lt, ln], axis=1), n < 0)


@dataclass
class Chains:
    """Curves: chains of segments between corners (closed chains have none)."""

    seg: np.ndarray  # (S, 2) vertex ids
    nbr: np.ndarray  # (S, 2) the segment sharing end 0 / end 1, -1 at a corner
    curve: np.ndarray  # (S,) curve id
    tangent: np.ndarray  # (S, 2, d) unit tangents at the ends, both along seg[:, 0] -> 1
    kappa: np.ndarray  # (S, 2) curvature at the ends
    corner: np.ndarray  # (N,) bool, curve vertices that are corners (chain ends)
    straight: np.ndarray  # (S,) bool: no tangent could be estimated, the chord is used


def chains(
    pts: np.ndarray, edges: np.ndarray, tag: np.ndarray | None, fixed: np.ndarray,
    corner_angle: float,
) -> Chains:  # fmt: skip
    """Split the curve edges (E, 2) into chains: corners where other than two edges meet,
    where the curve turns by more than ``corner_angle`` degrees, where the edges' ``tag``
    rows differ, and at the ``fixed`` (N,) vertices (pinned, frozen)."""
    n = len(pts)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    m = len(e)
    deg = np.bincount(e.ravel(), minlength=n)
    ev = e.ravel()
    eid = np.repeat(np.arange(m), 2)
    order = np.argsort(ev, kind="stable")
    ev, eid = ev[order], eid[order]
    start = np.searchsorted(ev, np.arange(n + 1))
    corner = (deg > 0) & ((deg != 2) | fixed)
    two = np.flatnonzero(deg == 2)
    e1, e2 = eid[start[two]], eid[start[two] + 1]
    o1 = np.where(e[e1, 0] == two, e[e1, 1], e[e1, 0])
    o2 = np.where(e[e2, 0] == two, e[e2, 1], e[e2, 0])
    u = pts[two] - pts[o1]
    w = pts[o2] - pts[two]
    cosang = np.einsum("ij,ij->i", u, w) / np.maximum(
        np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-300
    )
    corner[two[cosang < np.cos(np.radians(corner_angle))]] = True
    if tag is not None:
        corner[two[np.any(tag[e1] != tag[e2], axis=1)]] = True
    # the other edge at each end (-1 at corners)
    other = np.full(n, -1, dtype=np.int64)  # for deg-2 vertices: e1 + e2 (sum trick)
    other[two] = e1 + e2
    nb = np.where(corner[e] | (deg[e] != 2), -1, other[e] - np.arange(m)[:, None])
    # curve ids
    s_idx = np.repeat(np.arange(m), 2)
    link = nb.ravel() >= 0
    g = coo_matrix((np.ones(int(link.sum())), (s_idx[link], nb.ravel()[link])), shape=(m, m))
    _, curve = connected_components(g, directed=False)
    # tangents: the circle through a vertex and its two neighbours along the chain;
    # one-sided (the circle through the corner and the next two) at corners
    far = np.full((m, 2), -1, dtype=np.int64)  # the vertex beyond the other end
    for j in (0, 1):
        nxt = nb[:, 1 - j]  # the neighbour at the other end
        ok = nxt >= 0
        shared = e[np.arange(m), 1 - j]
        far[ok, j] = np.where(e[nxt[ok], 0] == shared[ok], e[nxt[ok], 1], e[nxt[ok], 0])
    tangent = np.zeros((m, 2, pts.shape[1]))
    kappa = np.zeros((m, 2))
    chord = pts[e[:, 1]] - pts[e[:, 0]]
    for j in (0, 1):
        v = e[:, j]
        prev_seg = nb[:, j]
        inner = prev_seg >= 0
        # neighbours of v: the other end of this segment, and of the previous one
        a = pts[e[:, 1 - j]] - pts[v]
        p = np.where(
            inner,
            np.where(e[np.maximum(prev_seg, 0), 0] == v, e[np.maximum(prev_seg, 0), 1],
                     e[np.maximum(prev_seg, 0), 0]),
            far[:, j],
        )  # fmt: skip
        has = p >= 0
        b = pts[np.maximum(p, 0)] - pts[v]
        t = np.einsum("ij,ij->i", a, a)[:, None] * b - np.einsum("ij,ij->i", b, b)[:, None] * a
        kap = _circle_curvature(a, b)
        sign = np.sign(np.einsum("ij,ij->i", t, chord))
        t = t * sign[:, None]
        nt = np.linalg.norm(t, axis=1)
        good = has & (nt > 0)
        t = np.where(good[:, None], t / np.maximum(nt, 1e-300)[:, None], 0.0)
        tangent[:, j] = t
        kappa[:, j] = np.where(good, kap, 0.0)
    cl = np.linalg.norm(chord, axis=1)
    unit = chord / np.maximum(cl, 1e-300)[:, None]
    cosa = np.einsum("sjd,sd->sj", tangent, unit)
    straight = np.any(cosa < 0.5, axis=1)  # no tangent, or one far from the chord
    tangent[straight] = unit[straight][:, None, :]
    kappa[straight] = 0.0
    return Chains(e, nb, curve.astype(np.int64), tangent, kappa, corner, straight)


def _circle_curvature(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """1 / radius of the circle through 0, a and b."""
    if a.shape[1] == 2:
        cr = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    else:
        cr = np.linalg.norm(np.cross(a, b), axis=1)
    den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) * np.linalg.norm(a - b, axis=1)
    return 2 * cr / np.maximum(den, 1e-300)


@dataclass
class Surfaces:
    """3D: the facets split into patches by ridges."""

    faces: np.ndarray  # (F, 3) vertex ids, oriented consistently within each patch
    tag: np.ndarray  # (F, 3) as Facets.tag
    patch: np.ndarray  # (F,) patch id
    nbr: np.ndarray  # (F, 3) the face across the edge opposite local vertex k in the
    # same patch, -1 across a ridge
    ridges: np.ndarray  # (R, 2) ridge edges
    edge_of: np.ndarray  # (F, 3) index of that edge in ``ridges``, -1 if no ridge
    frozen: np.ndarray  # (N,) bool: on a non-manifold part of the boundary
    notes: list


def surfaces(
    mesh: Mesh, fac: Facets, ridge_angle: float, frozen: np.ndarray
) -> Surfaces:  # fmt: skip
    """Patches and ridges of the 3D facets ``fac``; ``frozen`` (N,) is updated."""
    pts = np.asarray(mesh.points)
    n = len(pts)
    faces = fac.verts.copy()
    nf = len(faces)
    unit = np.cross(pts[faces[:, 1]] - pts[faces[:, 0]], pts[faces[:, 2]] - pts[faces[:, 0]])
    unit /= np.maximum(np.linalg.norm(unit, axis=1), 1e-300)[:, None]
    # the edge opposite local vertex k, directed as the face goes round
    a = faces[:, [1, 2, 0]].ravel()
    b = faces[:, [2, 0, 1]].ravel()
    key = np.minimum(a, b) * n + np.maximum(a, b)
    uniq, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    he_face = np.repeat(np.arange(nf), 3)
    order = np.argsort(inv, kind="stable")
    first = np.searchsorted(inv[order], np.arange(len(uniq)))
    pair = np.flatnonzero(count == 2)
    h1, h2 = order[first[pair]], order[first[pair] + 1]
    f1, f2 = he_face[h1], he_face[h2]
    consistent = a[h1] == b[h2]
    cosd = np.einsum("ij,ij->i", unit[f1], unit[f2]) * np.where(consistent, 1.0, -1.0)
    smooth = (cosd >= np.cos(np.radians(ridge_angle))) & np.all(fac.tag[f1] == fac.tag[f2], axis=1)
    is_ridge = np.ones(len(uniq), dtype=bool)
    is_ridge[pair[smooth]] = False
    if mesh.line_elements is not None and len(mesh.line_elements):
        le = np.asarray(mesh.line_elements, dtype=np.int64)
        lk = np.minimum(le[:, 0], le[:, 1]) * n + np.maximum(le[:, 0], le[:, 1])
        pos = np.minimum(np.searchsorted(uniq, lk), len(uniq) - 1)
        is_ridge[pos[uniq[pos] == lk]] = True
    sm1, sm2 = f1[smooth], f2[smooth]
    g = coo_matrix((np.ones(sm1.size), (sm1, sm2)), shape=(nf, nf))
    _, patch = connected_components(g, directed=False)
    nbr: np.ndarray = np.full(nf * 3, -1, dtype=np.int64)  # (nf * 3,), then (nf, 3)
    nbr[h1[smooth]] = f2[smooth]
    nbr[h2[smooth]] = f1[smooth]
    nbr = nbr.reshape(nf, 3)
    ridge_ids = np.full(len(uniq), -1, dtype=np.int64)
    ridge_ids[is_ridge] = np.arange(int(is_ridge.sum()))
    edge_of = ridge_ids[inv].reshape(nf, 3)
    # one orientation per patch: flip faces along a breadth-first tree where two smooth
    # neighbours go round their edge the same way (internal constrained surfaces)
    bad = ~consistent[smooth]
    if bad.any():
        flip = np.zeros(nf, dtype=bool)
        agree = coo_matrix(
            (np.r_[bad, bad].astype(float) + 1.0, (np.r_[sm1, sm2], np.r_[sm2, sm1])),
            shape=(nf, nf),
        ).tocsr()
        for p in np.unique(patch[np.r_[sm1[bad], sm2[bad]]]):
            root = int(np.flatnonzero(patch == p)[0])
            bfs, pred = breadth_first_order(agree, root, directed=False)
            for f in bfs[1:]:
                q = pred[f]
                flip[f] = flip[q] ^ (agree[f, q] == 2.0)
        faces[flip] = faces[flip][:, [0, 2, 1]]
        nbr[flip] = nbr[flip][:, [0, 2, 1]]
        edge_of[flip] = edge_of[flip][:, [0, 2, 1]]
    ridges = np.stack([uniq[is_ridge] // n, uniq[is_ridge] % n], axis=1)
    notes = []
    bad_v = _non_manifold_vertices(faces[fac.outer], n)
    if bad_v.size:
        notes.append(
            f"{bad_v.size} vertices on a non-manifold part of the boundary (two "
            "pieces of the domain touching at an edge or a vertex) stay fixed"
        )
        frozen[bad_v] = True
    return Surfaces(faces, fac.tag, patch.astype(np.int64), nbr, ridges, edge_of, frozen, notes)


def _non_manifold_vertices(faces: np.ndarray, n: int) -> np.ndarray:
    """Vertices whose faces (of a closed boundary) form other than one fan: the face
    corners at a vertex are joined across each edge that exactly two faces share."""
    nf = len(faces)
    if not nf:
        return np.zeros(0, dtype=np.int64)
    a = faces[:, [1, 2, 0]].ravel()
    b = faces[:, [2, 0, 1]].ravel()
    key = np.minimum(a, b) * n + np.maximum(a, b)
    uk, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    order = np.argsort(inv, kind="stable")
    first = np.searchsorted(inv[order], np.arange(len(count)))
    pair = np.flatnonzero(count == 2)
    h1, h2 = order[first[pair]], order[first[pair] + 1]
    fa, fb = h1 // 3, h2 // 3
    # corner id = 3 * face + local vertex
    rows, cols = [], []
    for va in (a, b):
        v = va[h1]
        la = np.argmax(faces[fa] == v[:, None], axis=1)
        lb = np.argmax(faces[fb] == v[:, None], axis=1)
        rows.append(3 * fa + la)
        cols.append(3 * fb + lb)
    r, c = np.concatenate(rows), np.concatenate(cols)
    g = coo_matrix((np.ones(r.size), (r, c)), shape=(3 * nf, 3 * nf))
    _, comp = connected_components(g, directed=False)
    fans = np.unique(np.stack([faces.ravel(), comp], axis=1), axis=0)
    many = np.bincount(fans[:, 0], minlength=n) > 1
    many[uk[count > 2] // n] = True
    many[uk[count > 2] % n] = True
    return np.flatnonzero(many)
