"""Cubic Bezier curves and triangles, vectorised: evaluation and closest points.

Curves: control points (S, 4, d), parameter t in [0, 1]. Triangles: control points
(F, 10, 3) in the order of ``TRI_INDEX`` (the exponents of the barycentric coordinates
l0, l1, l2 of each control point), parameters (l1, l2) with l0 = 1 - l1 - l2.

The closest-point searches walk: a point whose closest point leaves the current segment
(triangle) through an end (edge) with a neighbour goes on on that neighbour, never across
an end without one, so it stays on the chain (patch) it started on.
"""

from __future__ import annotations

from math import factorial
from typing import Literal, overload

import numpy as np

#: exponents (i, j, k) of l0^i l1^j l2^k of each triangle control point
TRI_INDEX = np.array(
    [(3, 0, 0), (0, 3, 0), (0, 0, 3), (2, 1, 0), (1, 2, 0),
     (0, 2, 1), (0, 1, 2), (1, 0, 2), (2, 0, 1), (1, 1, 1)]
)  # fmt: skip
_TRI_COEF = np.array([6 / (factorial(i) * factorial(j) * factorial(k)) for i, j, k in TRI_INDEX])
#: for the edge opposite local vertex k of a triangle: its four control points (from
#: vertex (k + 1) % 3 to vertex (k + 2) % 3)
TRI_EDGE = np.array([[1, 5, 6, 2], [2, 7, 8, 0], [0, 3, 4, 1]])

_NEWTON = 8
_WALK = 40


@overload
def curve_eval(
    ctrl: np.ndarray, t: np.ndarray, derivatives: Literal[False] = False
) -> np.ndarray: ...
@overload
def curve_eval(
    ctrl: np.ndarray, t: np.ndarray, derivatives: Literal[True]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
def curve_eval(
    ctrl: np.ndarray, t: np.ndarray, derivatives: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points of the curves ``ctrl`` (P, 4, d) at t (P,); with ``derivatives`` also the
    first and second derivatives."""
    s = 1.0 - t
    b = np.stack([s**3, 3 * s * s * t, 3 * s * t * t, t**3], axis=1)
    x = np.einsum("pk,pkd->pd", b, ctrl)
    if not derivatives:
        return x
    d1 = np.stack([-3 * s * s, 3 * s * s - 6 * s * t, 6 * s * t - 3 * t * t, 3 * t * t], axis=1)
    d2 = np.stack([6 * s, 6 * t - 12 * s, 6 * s - 12 * t, 6 * t], axis=1)
    return x, np.einsum("pk,pkd->pd", d1, ctrl), np.einsum("pk,pkd->pd", d2, ctrl)


def curve_closest(
    ctrl: np.ndarray,
    nbr: np.ndarray,
    seg_v: np.ndarray,
    x: np.ndarray,
    s: np.ndarray,
    t: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closest points to x (P, d) on the chains of segments s (P,).

    ``ctrl`` (S, 4, d) the segments' control points, ``seg_v`` (S, 2) their end vertices,
    ``nbr`` (S, 2) the segment sharing end 0 / end 1 (-1 at a chain's end). Returns
    (points, segments, t)."""
    s = np.array(s, dtype=np.int64)
    t = _chord_parameter(ctrl[s], x) if t is None else np.array(t, dtype=float)
    came = np.full(len(s), -1, dtype=np.int64)  # the end we entered the segment through
    active = np.arange(len(s))
    for _ in range(_WALK):
        if not active.size:
            break
        si, ti, xi = s[active], t[active], x[active]
        for _ in range(_NEWTON):
            c, d1, d2 = curve_eval(ctrl[si], ti, True)
            r = c - xi
            g = np.einsum("pd,pd->p", d1, r)
            h = np.einsum("pd,pd->p", d2, r) + np.einsum("pd,pd->p", d1, d1)
            h = np.where(h > 1e-12 * np.einsum("pd,pd->p", d1, d1), h,
                         np.einsum("pd,pd->p", d1, d1) + 1e-300)  # fmt: skip
            ti = np.clip(ti - g / h, -0.5, 1.5)
        out = np.where(ti < 0, 0, np.where(ti > 1, 1, -1))
        nxt = np.where(out >= 0, nbr[si, np.maximum(out, 0)], -1)
        back = (out >= 0) & (out == came[active])
        move = (nxt >= 0) & ~back
        t[active] = np.clip(ti, 0.0, 1.0)
        mv = active[move]
        if mv.size:
            shared = seg_v[s[mv], out[move]]
            new = nxt[move]
            end = np.where(seg_v[new, 0] == shared, 0, 1)
            s[mv] = new
            t[mv] = end.astype(float)
            came[mv] = end
        active = mv
    return curve_eval(ctrl[s], t), s, t


def _chord_parameter(ctrl: np.ndarray, x: np.ndarray) -> np.ndarray:
    a, b = ctrl[:, 0], ctrl[:, 3]
    ab = b - a
    den = np.einsum("pd,pd->p", ab, ab)
    return np.clip(np.einsum("pd,pd->p", x - a, ab) / np.maximum(den, 1e-300), 0.0, 1.0)


@overload
def tri_eval(
    ctrl: np.ndarray, lam: np.ndarray, derivatives: Literal[False] = False
) -> np.ndarray: ...
@overload
def tri_eval(
    ctrl: np.ndarray, lam: np.ndarray, derivatives: Literal[True]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
def tri_eval(
    ctrl: np.ndarray, lam: np.ndarray, derivatives: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points of the triangles ``ctrl`` (P, 10, 3) at barycentric coordinates lam (P, 3);
    with ``derivatives`` also d/dl1 and d/dl2 (l0 = 1 - l1 - l2)."""
    e = TRI_INDEX
    pw = [lam[:, m : m + 1] ** e[:, m] for m in range(3)]  # (P, 10) each
    b = _TRI_COEF * pw[0] * pw[1] * pw[2]
    x = np.einsum("pk,pkd->pd", b, ctrl)
    if not derivatives:
        return x
    dm = []
    for m in range(3):
        em = e[:, m]
        dp = em * lam[:, m : m + 1] ** np.maximum(em - 1, 0)
        others = [pw[j] for j in range(3) if j != m]
        dm.append(_TRI_COEF * dp * others[0] * others[1])
    du = np.einsum("pk,pkd->pd", dm[1] - dm[0], ctrl)
    dv = np.einsum("pk,pkd->pd", dm[2] - dm[0], ctrl)
    return x, du, dv


def flat_barycentric(ctrl: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (P, 3) of the projection of x onto the plane of the
    triangles' corner points."""
    a, b, c = ctrl[:, 0], ctrl[:, 1], ctrl[:, 2]
    u, v, w = b - a, c - a, x - a
    uu, uv, vv = (np.einsum("pd,pd->p", p, q) for p, q in ((u, u), (u, v), (v, v)))
    wu, wv = np.einsum("pd,pd->p", w, u), np.einsum("pd,pd->p", w, v)
    det = np.maximum(uu * vv - uv * uv, 1e-300)
    l1 = (wu * vv - wv * uv) / det
    l2 = (wv * uu - wu * uv) / det
    return np.stack([1 - l1 - l2, l1, l2], axis=1)


def tri_closest(
    ctrl: np.ndarray, nbr: np.ndarray, x: np.ndarray, f: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closest points to x (P, 3) on the patches of triangles f (P,).

    ``nbr`` (F, 3): the triangle across the edge opposite local vertex k within the same
    patch, -1 where the edge is the patch's border. Returns (points, triangles,
    barycentric coordinates (P, 3)); a point beyond a border edge gets the closest point
    of that edge's curve."""
    f = np.array(f, dtype=np.int64)
    lam = flat_barycentric(ctrl[f], x)
    came = np.full(len(f), -1, dtype=np.int64)
    active = np.arange(len(f))
    for _ in range(_WALK):
        if not active.size:
            break
        fi, li, xi = f[active], lam[active], x[active]
        for _ in range(_NEWTON):
            p, du, dv = tri_eval(ctrl[fi], li, True)
            r = xi - p
            a11 = np.einsum("pd,pd->p", du, du)
            a12 = np.einsum("pd,pd->p", du, dv)
            a22 = np.einsum("pd,pd->p", dv, dv)
            g1, g2 = np.einsum("pd,pd->p", du, r), np.einsum("pd,pd->p", dv, r)
            det = np.maximum(a11 * a22 - a12 * a12, 1e-300)
            d1 = (g1 * a22 - g2 * a12) / det
            d2 = (g2 * a11 - g1 * a12) / det
            l1 = np.clip(li[:, 1] + d1, -0.5, 1.5)
            l2 = np.clip(li[:, 2] + d2, -0.5, 1.5)
            li = np.stack([1 - l1 - l2, l1, l2], axis=1)
        k = np.argmin(li, axis=1)
        out = li[np.arange(len(k)), k] < -1e-12
        nxt = np.where(out, nbr[fi, k], -1)
        back = out & (k == came[active])
        move = (nxt >= 0) & ~back
        lam[active] = li
        mv = active[move]
        if mv.size:
            new = nxt[move]
            f[mv] = new
            lam[mv] = flat_barycentric(ctrl[new], x[mv])
            # the local index in the new triangle of the edge we came through: the
            # vertex of the new triangle that the old one does not have
            came[mv] = _opposite_of_shared(ctrl, fi[move], new)
        active = mv
    # still outside: the closest point of the border edge (or the last edge crossed)
    k = np.argmin(lam, axis=1)
    out = np.flatnonzero(lam[np.arange(len(k)), k] < -1e-12)
    pts = np.empty_like(x)
    inside = np.setdiff1d(np.arange(len(f)), out)
    if inside.size:
        lam[inside] = np.clip(lam[inside], 0.0, None)
        lam[inside] /= lam[inside].sum(axis=1, keepdims=True)
        pts[inside] = tri_eval(ctrl[f[inside]], lam[inside])
    if out.size:
        ko = k[out]
        ectrl = ctrl[f[out][:, None], TRI_EDGE[ko]]
        t = _chord_parameter(ectrl, x[out])
        for _ in range(_NEWTON):
            c, d1, d2 = curve_eval(ectrl, t, True)
            r = c - x[out]
            g = np.einsum("pd,pd->p", d1, r)
            h = np.einsum("pd,pd->p", d2, r) + np.einsum("pd,pd->p", d1, d1)
            h = np.maximum(h, 1e-3 * np.einsum("pd,pd->p", d1, d1) + 1e-300)
            t = np.clip(t - g / h, 0.0, 1.0)
        pts[out] = curve_eval(ectrl, t)
        la = np.zeros((out.size, 3))
        rows = np.arange(out.size)
        la[rows, (ko + 1) % 3] = 1 - t
        la[rows, (ko + 2) % 3] = t
        lam[out] = la
    return pts, f, lam


def _opposite_of_shared(ctrl: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """Local index in ``new`` of its vertex that ``old`` lacks (by corner positions)."""
    a = ctrl[new, :3]
    b = ctrl[old, :3]
    same = np.all(a[:, :, None, :] == b[:, None, :, :], axis=3).any(axis=2)
    return np.argmin(same, axis=1)
