"""What a smoother sees of one colour class: the patches (stars) of its vertices."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


@dataclass
class Patch:
    """The stars Omega_i of the V vertices of one colour class, as flat arrays.

    Vertices of one class share no cell, so every incident cell (P of them) belongs to
    exactly one star: ``owner[p]`` is the index (0..V-1) of its moving vertex.
    """

    #: (V, d) current positions x_i
    x: np.ndarray
    #: (P,) star each incident cell belongs to
    owner: np.ndarray
    #: (P, d, d) coordinates of the cell's other vertices (the facet opposite x_i)
    facet: np.ndarray
    #: (P,) cell volumes |tau|
    vol: np.ndarray
    #: (P, d) gradient of |tau| with respect to x_i (constant: |tau| is affine in x_i)
    grad: np.ndarray
    #: (V, d, d) Hessian of f used for each vertex (constant, or patch averaged)
    hessian: np.ndarray
    #: (R,) owner of each ring neighbour and (R, d) its position (only if ``needs_ring``)
    ring_owner: np.ndarray | None = None
    ring: np.ndarray | None = None
    #: per incident cell data a smoother may ask for (e.g. a density), by name
    extra: dict[str, Any] | None = None

    def sum(self, values: np.ndarray) -> np.ndarray:
        """Sum per star of per-cell values (P,) or (P, d)."""
        v = len(self.x)
        if values.ndim == 1:
            return np.bincount(self.owner, weights=values, minlength=v)
        return np.stack(
            [
                np.bincount(self.owner, weights=values[:, j], minlength=v)
                for j in range(values.shape[1])
            ],
            axis=1,
        )

    @property
    def patch_volume(self) -> np.ndarray:
        """|Omega_i| per star."""
        return self.sum(self.vol)

    @property
    def centroids(self) -> np.ndarray:
        """(P, d) centroid of each incident cell."""
        return (self.x[self.owner] + self.facet.sum(axis=1)) / (self.facet.shape[1] + 1)


class Smoother(Protocol):
    """One smoothing formula of the paper."""

    #: registry name, used on the command line
    name: str
    #: the paper's equation, for help texts and docs
    equation: str
    #: one-line description
    summary: str
    #: whether ``Patch.ring`` must be filled
    needs_ring: bool
    #: whether each move minimises the exact local error (so the error never rises)
    monotone: bool

    def targets(self, patch: Patch) -> np.ndarray:
        """Target positions (V, d) for the vertices of the class."""
        ...


def weighted_mean(patch: Patch, points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per-star weighted mean of per-cell points (P, d) with weights (P,)."""
    return patch.sum(points * weights[:, None]) / patch.sum(weights)[:, None]
