"""Laplacian smoothing, eq. (10)."""

from __future__ import annotations

import numpy as np

from .base import Patch


class Laplace:
    """x* = (1/k) sum of the k ring neighbours x_j of x_i (eq. 10)."""

    name = "laplace"
    equation = "(10)"
    summary = "mean of the ring neighbours"
    needs_ring = True
    monotone = False

    def targets(self, patch: Patch) -> np.ndarray:
        assert patch.ring is not None and patch.ring_owner is not None
        v = len(patch.x)
        count = np.bincount(patch.ring_owner, minlength=v)
        total = np.stack(
            [
                np.bincount(patch.ring_owner, weights=patch.ring[:, j], minlength=v)
                for j in range(patch.x.shape[1])
            ],
            axis=1,
        )
        return total / count[:, None]
