"""The function f whose interpolation error the mesh should minimise, as the user names it.

Specs (``--metric``):

- ``iso``: f(x) = |x|^2, Hessian 2I (the isotropic case, eq. 17);
- ``quad:H11,H12,H22`` (2D) or ``quad:H11,H12,H22,H13,H23,H33`` (3D): f(x) = x^T H x / 2
  with a constant symmetric positive definite Hessian H (eq. 16).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .errors import MetricError
from .quality import quadratic_cell_errors

#: order of the entries of a symmetric tensor in specs and fields (MMG's .sol order)
SYM_ORDER = {2: [(0, 0), (0, 1), (1, 1)], 3: [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)]}


@dataclass(frozen=True)
class Quadratic:
    """f(x) = x^T H x / 2 with a constant symmetric positive definite Hessian H."""

    hessian: np.ndarray
    spec: str = "iso"

    @property
    def dim(self) -> int:
        return int(self.hessian.shape[0])

    @property
    def description(self) -> str:
        if self.spec == "iso":
            return "f = |x|^2 (isotropic)"
        return f"f = x^T H x / 2, H = {np.array2string(self.hessian, separator=', ')}"

    #: the log's error is exact (Lemma 1 / Theorem 2)
    exact_error = True
    #: how flips decide (shown in the summary)
    flip_rule = "empty-circle test in the metric H (Theorem 2 on the quadrilateral)"

    def vertex_hessians(self, points: np.ndarray) -> np.ndarray:
        """The Hessian each vertex's move uses: (1, d, d) when it is the same for all."""
        return self.hessian[None]

    def error(self, points: np.ndarray, cells: np.ndarray) -> float:
        """Q(T, f, 1), exact (Lemma 1 summed; equal to Theorem 2's eq. (6))."""
        return float(kernels.quadratic_error(points, cells, self.hessian[None]))

    def cell_errors(self, points: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Exact Q(tau, f, 1) of each cell (Lemma 1)."""
        return quadratic_cell_errors(points, cells, self.hessian)


Metric = Quadratic


def iso(dim: int) -> Quadratic:
    """The isotropic metric f = |x|^2 in ``dim`` dimensions."""
    return Quadratic(2.0 * np.eye(dim), "iso")


def parse_metric(spec: str, dim: int) -> Metric:
    """Build the metric a ``--metric`` spec names, for a mesh of dimension ``dim``."""
    spec = spec.strip()
    if spec == "iso":
        return iso(dim)
    kind, sep, body = spec.partition(":")
    if not sep:
        raise MetricError(f"unknown metric spec {spec!r}: expected 'iso' or 'quad:H11,H12,H22'")
    if kind == "quad":
        return Quadratic(_parse_sym(body, dim, "quad"), spec)
    raise MetricError(f"unknown metric kind {kind!r} in {spec!r}: expected 'iso' or 'quad:'")


def _parse_sym(body: str, dim: int, kind: str) -> np.ndarray:
    order = SYM_ORDER[dim]
    names = ",".join(f"H{i + 1}{j + 1}" for i, j in order)
    parts = [p.strip() for p in body.split(",")]
    if len(parts) != len(order):
        raise MetricError(
            f"{kind}: needs {len(order)} numbers for a {dim}D mesh ({names}), got {len(parts)}"
        )
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        bad = next(p for p in parts if not _is_float(p))
        raise MetricError(f"{kind}: {bad!r} is not a number (expected {names})") from None
    if not all(np.isfinite(vals)):
        raise MetricError(f"{kind}: entries must be finite numbers, got {body!r}")
    h = np.zeros((dim, dim))
    for (i, j), v in zip(order, vals):
        h[i, j] = h[j, i] = v
    ev = np.linalg.eigvalsh(h)
    if ev[0] <= 1e-12 * max(abs(ev[-1]), 1e-300):
        raise MetricError(
            f"{kind}: H must be positive definite, but its eigenvalues are "
            f"{', '.join(f'{e:.6g}' for e in ev)}"
        )
    return h


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
