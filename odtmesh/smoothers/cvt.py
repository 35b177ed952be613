"""Centroidal Voronoi tessellation smoothers, eqs. (12), (13) and (14)."""

from __future__ import annotations

import numpy as np

from .base import Patch, weighted_mean


class CVT1:
    """x* = sum_tau x_tau |tau| / |Omega_i|, x_tau the centroid of tau (eq. 12)."""

    name = "cvt1"
    equation = "(12)"
    summary = "volume-weighted mean of the cell centroids of the patch"
    needs_ring = False
    monotone = False

    def targets(self, patch: Patch) -> np.ndarray:
        return weighted_mean(patch, patch.centroids, patch.vol)


class CVT2:
    """x* = sum x_tau rho_tau |tau| / sum rho_tau |tau| (eq. 13).

    The density rho_tau is the mean of rho over tau; the default rho_tau = |tau|^(-n/2)
    gives eq. (14), in 2D the lumped Laplacian x* = 2/3 mean(ring) + 1/3 x_i. A density
    supplied per incident cell as ``patch.extra["density"]`` replaces the default.
    """

    name = "cvt2"
    equation = "(13)/(14)"
    summary = "density-weighted centroid; default density |tau|^(-n/2), eq. (14)"
    needs_ring = False
    monotone = False

    def targets(self, patch: Patch) -> np.ndarray:
        rho = (patch.extra or {}).get("density")
        if rho is None:
            rho = patch.vol ** (-patch.x.shape[1] / 2)
        return weighted_mean(patch, patch.centroids, rho * patch.vol)
