"""Optimal Delaunay triangulation smoother I, eqs. (16) and (17)."""

from __future__ import annotations

import numpy as np

from .base import Patch


class ODT1:
    """x* = -H^{-1} / |Omega_i| * sum_tau grad|tau| * sum_{k in tau, k != i} f(x_k) (eq. 16).

    With the factor 1/2 of PAPER-NOTES.md: f(x) = x^T H x / 2, so that for f = |x|^2
    (H = 2I) this is eq. (17). f is evaluated relative to x_i: adding an affine function to
    f changes no interpolation error, and this keeps large coordinates well conditioned.
    x* is the exact minimiser of the local error E(x) with the connectivity fixed.
    """

    name = "odt1"
    equation = "(16)/(17)"
    summary = "minimiser of the local interpolation error of f (ODT smoother I)"
    needs_ring = False
    monotone = True

    def targets(self, patch: Patch) -> np.ndarray:
        rel = patch.facet - patch.x[patch.owner][:, None, :]
        h = patch.hessian[patch.owner]
        fk = 0.5 * np.einsum("pki,pij,pkj->p", rel, h, rel)
        rhs = patch.sum(patch.grad * fk[:, None]) / patch.patch_volume[:, None]
        return patch.x - np.linalg.solve(patch.hessian, rhs[..., None])[..., 0]
