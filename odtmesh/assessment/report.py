"""``odtmesh quality``: the error-based quality Q(T, f, p), its bound, and geometry."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from types import SimpleNamespace
from typing import Any

import numpy as np

from odtmesh.errors import MeshError, MetricError
from odtmesh.io.reading import read, read_raw
from odtmesh.kernels import simplex
from odtmesh.kernels.geometry import SMALL_ANGLE, dihedral_angles, triangle_angles
from odtmesh.kernels.interpolation import (
    SUP_LATTICE,
    interpolation_errors,
    quadratic_cell_errors,
    quadratic_sup_errors,
    regular_simplex_constant,
    rule_text,
    sup_errors,
)
from odtmesh.kernels.shape import tetra_shape, triangle_shape
from odtmesh.mesh import Mesh
from odtmesh.metrics.tensors import Expression, Field, Metric, Quadratic, Sampled, parse_metric


@dataclass(frozen=True)
class Range:
    """The smallest, mean and largest value of a figure over the cells."""

    min: float
    mean: float
    max: float


@dataclass(frozen=True)
class QualityReport:
    """The quality of a mesh as ``odtmesh quality`` reports it; ``as_dict()`` is what
    ``odtmesh quality --json`` prints. Angles in degrees; in 3D dihedral angles, and the
    radius ratio is 3r/R (2D: 2r/R)."""

    vertices: int
    cells: int
    dimension: int
    #: the function f, as ``Metric.description`` says it
    metric: str
    #: Q(T, f, p) by p ("1", "2", "inf", ...), and how each was computed
    error: dict[str, float]
    error_method: dict[str, str]
    #: Q(T, |x|^2, 1) over its lower bound for as many cells (1: equal volumes, equilateral)
    bound_ratio: float
    min_angle: float
    max_angle: float
    #: cells with an angle (in 3D a dihedral angle) below geometry.SMALL_ANGLE
    small_angles: int
    radius_ratio: Range
    #: the edge-length ratio in the metric, of the cells that are not degenerate
    edge_ratio: Range
    #: 3D: the dihedral angles' range (None in 2D, and left out of ``as_dict``)
    min_dihedral: float | None
    max_dihedral: float | None
    inverted: int
    degenerate: int
    #: the total volume (2D: area) of the cells that are not degenerate
    area: float
    #: every angle (M, 3) in 2D, dihedral angle (M, 6) in 3D, flattened, and each cell's
    #: radius ratio: what the histograms show (not in ``as_dict``)
    angles: np.ndarray = field(repr=False, compare=False, metadata={"json": False})
    cell_radius_ratios: np.ndarray = field(repr=False, compare=False, metadata={"json": False})

    def as_dict(self) -> dict[str, Any]:
        """The report as ``odtmesh quality --json`` prints it (3D's keys only in 3D)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.metadata.get("json", True) is False or value is None:
                continue
            out[f.name] = vars(value).copy() if isinstance(value, Range) else value
        return out


def _figures(values: np.ndarray) -> Range:
    return Range(float(values.min()), float(values.mean()), float(values.max()))


def quality(
    mesh: Mesh | str | os.PathLike[str],
    metric: Metric | str = "iso",
    p: float | Sequence[float] | None = None,
) -> QualityReport:
    """The error-based quality report of a triangle or tetrahedral mesh: what
    ``odtmesh quality --json`` prints (``QualityReport.as_dict()``).

    ``mesh``: a Mesh, or a file, read as stored (cells in either orientation, inverted and
    degenerate ones counted, not refused). ``metric``: the function f, a Metric or a spec
    string as for ``smooth`` (``field:NAME``: point data of the file or Mesh). ``p``: the
    norm(s) of Q(T, f, p) = ||f - f_I||_Lp, each at least 1 or math.inf [default: 1, 2 and
    inf for triangles; 1 for tetrahedra and ``field:`` metrics].
    """
    source: Sampled
    if isinstance(mesh, Mesh):
        pts, cells, source = np.asarray(mesh.points), np.asarray(mesh.cells), mesh
    else:
        pts, cells = read_raw(mesh)
        field_spec = isinstance(metric, str) and metric.startswith("field:")
        source = read(mesh) if field_spec else SimpleNamespace(points=pts, cells=cells)
    met = parse_metric(metric, pts.shape[1], source) if isinstance(metric, str) else metric
    if p is None:
        # the metric-based error of a field is the p = 1 one; other norms need f itself
        field_f = metric.startswith("field:") if isinstance(metric, str) else isinstance(met, Field)
        ps = [1.0, 2.0, math.inf] if pts.shape[1] == 2 and not field_f else [1.0]
    else:
        ps = [p] if isinstance(p, (int, float)) else list(p)
        for q in ps:
            if isinstance(q, bool) or not isinstance(q, (int, float)) or not q >= 1:
                raise MetricError(f"p must be at least 1 (or inf), got {q!r}")
        ps = [float(q) for q in ps]
    return assess(pts, cells, met, ps)


def _f_of(metric: Metric) -> Callable[[np.ndarray], np.ndarray] | None:
    """f itself on an array of points, where the metric knows it (not for a field)."""
    if isinstance(metric, Quadratic):
        h = metric.hessian
        return lambda x: 0.5 * np.einsum("pi,ij,pj->p", x, h, x)
    if isinstance(metric, Expression):
        return metric.fn.values
    return None


def assess(points: np.ndarray, cells: np.ndarray, metric: Metric, ps: list[float]) -> QualityReport:
    """The quality report of a triangle or tetrahedral mesh as stored (cells in either
    orientation). In 3D the angles are dihedral angles and the radius ratio is 3r/R.

    ``ps``: the p of Q(T, f, p) = ||f - f_I||_Lp wanted (math.inf for the sup norm).
    """
    d = points.shape[1]
    if cells.shape[1] != d + 1 or d not in (2, 3):
        raise MeshError("odtmesh quality handles triangle and tetrahedral meshes")
    if d == 3:
        for p in ps:
            if math.isinf(p) or (p != 1 and not isinstance(metric, Expression)):
                raise MetricError(
                    "for tetrahedra odtmesh quality reports Q(T, f, p) for finite p with an "
                    "expr: metric, and Q(T, f, 1) otherwise; use -p 1"
                )
    used = np.bincount(cells.ravel(), minlength=len(points)) > 0
    if not np.all(np.isfinite(points[used])):
        raise MeshError("points have NaN or infinite coordinates")
    vol = simplex.signed_volumes(np.ascontiguousarray(points), cells)
    extent = float(np.ptp(points[used], axis=0).max())
    degenerate = np.abs(vol) <= 1e-14 * extent**d
    orient = np.sign(np.sum(np.sign(vol[~degenerate]))) or 1.0
    inverted = (~degenerate) & (np.sign(vol) == -orient)
    ok = ~degenerate
    pts = np.ascontiguousarray(points)
    good = np.ascontiguousarray(cells[ok])
    hm = metric.hessian if isinstance(metric, Quadratic) else None
    if d == 2:
        ang = triangle_angles(pts, cells)
        rr, ratio = triangle_shape(pts, cells, hm)
    else:
        ang = dihedral_angles(pts, cells)
        rr, ratio = tetra_shape(pts, cells, hm)
    f = _f_of(metric)
    errors: dict[str, float] = {}
    methods: dict[str, str] = {}
    quadrature: dict[float, float] = {}  # every finite p from one evaluation of f
    for p in ps:
        key = "inf" if math.isinf(p) else f"{p:g}"
        if isinstance(metric, Field):
            if p != 1:
                raise MetricError(
                    f"-p {key}: a field: metric knows only the Hessian, so only the "
                    "metric-based p = 1 error is available"
                )
            errors[key] = metric.error(pts, good, np.arange(len(pts)))
            methods[key] = metric.error_kind
        elif isinstance(metric, Quadratic) and p == 1:
            errors[key] = float(quadratic_cell_errors(pts, good, metric.hessian).sum())
            methods[key] = "exact (Lemma 1)"
        elif isinstance(metric, Quadratic) and p == 2 and d == 2:
            # (f - f_I)^2 has degree 4: Dunavant's 6-point rule (level 0) is exact
            errors[key] = float(interpolation_errors(pts, good, f, 2.0, level=0).sum() ** 0.5)
            methods[key] = "exact (degree-4 Dunavant rule)"
        elif isinstance(metric, Quadratic) and math.isinf(p):
            errors[key] = float(quadratic_sup_errors(pts, good, metric.hessian).max())
            methods[key] = "exact (stationary point or edge midpoints)"
        elif math.isinf(p):
            errors[key] = float(sup_errors(pts, good, f).max())
            methods[key] = f"max over the order-{SUP_LATTICE} barycentric lattice of each cell"
        else:
            if not quadrature:
                finite = sorted({q for q in ps if math.isfinite(q)})
                # an expr: f by its compiled program, as adapt's and smooth's errors
                fq = metric.fn.value_program if isinstance(metric, Expression) else f
                sums = interpolation_errors(pts, good, fq, finite).sum(axis=1)
                quadrature.update(zip(finite, sums))
            errors[key] = float(quadrature[p] ** (1 / p))
            methods[key] = f"quadrature: {rule_text(d)}"
    # how far from optimal: Q(T, |x|^2, 1) over C_n |Omega|^(1+2/n) / M^(2/n)
    q_iso = float(quadratic_cell_errors(pts, good, 2 * np.eye(d)).sum())
    area = float(np.abs(vol[ok]).sum())
    m = int(ok.sum())
    # sum |tau|^(1+2/n) >= M (|Omega| / M)^(1+2/n) (Jensen), equality for equal volumes
    bound = regular_simplex_constant(d) * area ** (1 + 2 / d) / m ** (2 / d) if m else float("nan")
    return QualityReport(
        vertices=int(used.sum()),
        cells=int(len(cells)),
        dimension=d,
        metric=metric.description,
        error=errors,
        error_method=methods,
        bound_ratio=q_iso / bound if m else float("nan"),
        min_angle=float(ang.min()),
        max_angle=float(ang.max()),
        small_angles=int((ang.min(axis=1) < SMALL_ANGLE).sum()),
        radius_ratio=_figures(rr),
        edge_ratio=_figures(ratio[ok]),
        min_dihedral=float(ang.min()) if d == 3 else None,
        max_dihedral=float(ang.max()) if d == 3 else None,
        inverted=int(inverted.sum()),
        degenerate=int(degenerate.sum()),
        area=area,
        angles=ang.ravel(),
        cell_radius_ratios=rr,
    )
