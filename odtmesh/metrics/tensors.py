"""The function f whose interpolation error the mesh should minimise, as the user names it.

Specs (``--metric``):

- ``iso``: f(x) = |x|^2, Hessian 2I (the isotropic case, eq. 17);
- ``quad:H11,H12,H22`` (2D) or ``quad:H11,H12,H22,H13,H23,H33`` (3D): f(x) = x^T H x / 2
  with a constant symmetric positive definite Hessian H (eq. 16);
- ``expr:EXPR``: f given by an expression in x, y (z); its exact Hessian by symbolic
  differentiation (``odtmesh.metrics.expr``);
- ``field:NAME``: point data of the input mesh: sampled values of f (one component; the
  Hessian is recovered by a least-squares quadratic fit), or the Hessian itself (H11 H12
  H22 in 2D, H11 H12 H22 H13 H23 H33 in 3D, or (d, d) per vertex), interpolated on the
  input mesh as the vertices move.

A variable Hessian is made usable as |H| (absolute eigenvalues) with a floor relative to
its largest eigenvalue, optionally scaled for the L^p norm, H_p = det(H)^(-1/(2p+n)) H
(eq. 3). Each vertex's ODT step uses the area-weighted patch average of the cells'
Hessians (the paper's alternative to (19)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from odtmesh.errors import MetricError, OdtmeshError
from odtmesh.kernels import simplex, stats
from odtmesh.mesh import Mesh
from odtmesh.metrics.gradation import GradedMetric, check_hgrad

if TYPE_CHECKING:
    from odtmesh.fields.recovery import Background
    from odtmesh.metrics.expr import Function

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

    @property
    def flip_rule(self) -> str:
        """How flips decide (shown in the summary)."""
        if self.dim == 3:
            return "2-3, 3-2 and 4-4 flips by the empty-sphere test in the metric H (Lemma 1)"
        return "empty-circle test in the metric H (Theorem 2 on the quadrilateral)"

    error_kind = "exact Q(T, f, 1) (Lemma 1 = Theorem 2)"

    def vertex_hessians(
        self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        """The Hessian each vertex's move uses: (1, d, d) when it is the same for all."""
        return self.hessian[None]

    def flip_data(
        self, points: np.ndarray, cells: np.ndarray | None, ids: np.ndarray | None = None
    ) -> FlipData:
        return FlipData(self.hessian[None], np.zeros(0), np.zeros(0, dtype=bool))

    def error(self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None) -> float:
        """Q(T, f, 1), exact (Lemma 1 summed; equal to Theorem 2's eq. (6))."""
        return float(stats.quadratic_error(points, cells, self.hessian[None]))


@dataclass(frozen=True)
class FlipData:
    """What the flip kernel needs: one Hessian (1, d, d) or one per vertex (N, d, d)
    (each triangle then in the mean of its vertices'), nodal values of f (N,) and per
    vertex whether f is convex there (N,): a quadrilateral whose four vertices are all
    convex is judged by Theorem 2 on the nodal values, any other by Lemma 1."""

    hessians: np.ndarray
    values: np.ndarray
    convex: np.ndarray

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(hessians, values, convex) as the compiled flips take them (C-contiguous)."""
        return (
            np.ascontiguousarray(self.hessians, dtype=np.float64),
            np.ascontiguousarray(self.values, dtype=np.float64),
            np.ascontiguousarray(self.convex),
        )


#: matrices per block of ``usable`` (its temporaries are this size, not the input's)
BLOCK = 1 << 15


def usable(h: np.ndarray, floor: float, lp: float | None = None) -> np.ndarray:
    """|H| with eigenvalues at least ``floor`` times the largest (and 1e-12 of the largest
    over all H), optionally scaled for the L^p norm: det(H)^(-1/(2p+n)) H (eq. 3). An H
    that is not finite (f singular there: the apex of sqrt(x^2 + y^2), say) is taken
    as the largest eigenvalue over all H times the identity, the finest metric there is."""
    n = h.shape[-1]
    flat = h.reshape(-1, n, n)
    w = np.empty(flat.shape[:2])
    v = np.empty(flat.shape)
    singular = ~np.isfinite(flat).all(axis=(1, 2))
    for lo in range(0, len(flat), BLOCK):
        part = flat[lo : lo + BLOCK]
        bad = singular[lo : lo + BLOCK]
        if bad.any():
            part = np.where(bad[:, None, None], 0.0, part)
        w[lo : lo + BLOCK], v[lo : lo + BLOCK] = np.linalg.eigh(
            0.5 * (part + np.swapaxes(part, -1, -2))
        )
    a = np.abs(w)
    overall = float(a.max()) if a.size else 0.0
    if singular.any():
        if singular.all():
            raise MetricError("the Hessian of f is not finite at any point where it is needed")
        a[singular] = overall
        v[singular] = np.eye(n)
    top = a.max(axis=-1, keepdims=True)
    a = np.maximum(a, np.maximum(floor * top, max(1e-12 * overall, 1e-300)))
    if lp is not None:
        a = a * np.prod(a, axis=-1, keepdims=True) ** (-1.0 / (2 * lp + n))
    for lo in range(0, len(flat), BLOCK):  # V diag(a) V^T, into V's own memory
        part = v[lo : lo + BLOCK]
        part[...] = (part * a[lo : lo + BLOCK, None, :]) @ np.swapaxes(part, -1, -2)
    return v.reshape(h.shape)


def _patch_average(cells: np.ndarray, vol: np.ndarray, cell_h: np.ndarray, n: int) -> np.ndarray:
    """Area-weighted average over each vertex's patch of per-cell matrices (N, d, d)."""
    d = cell_h.shape[-1]
    flat = cell_h.reshape(len(cells), d * d) * vol[:, None]
    idx = cells.ravel()
    num = np.stack(
        [
            np.bincount(idx, weights=np.repeat(flat[:, j], cells.shape[1]), minlength=n)
            for j in range(d * d)
        ],
        axis=1,
    )
    den = np.bincount(idx, weights=np.repeat(vol, cells.shape[1]), minlength=n)
    den[den == 0] = 1.0
    out = (num / den[:, None]).reshape(n, d, d)
    unused = np.bincount(idx, minlength=n) == 0
    out[unused] = np.eye(d)
    return out


class Variable:
    """Common machinery of the metrics whose Hessian varies in space."""

    dim: int
    spec: str
    floor: float
    lp: float | None
    exact_error = False

    def cell_hessians(
        self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        raise NotImplementedError

    def vertex_hessians(
        self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        vol = np.abs(simplex.signed_volumes(points, cells))
        return _patch_average(cells, vol, self.cell_hessians(points, cells, ids), len(points))


class Expression(Variable):
    """f given by an expression; Hessians exact, the log's error by quadrature."""

    flip_rule = (
        "Theorem 2 on the nodal values where f is convex at the four vertices, else "
        "Lemma 1 with each triangle in its own mean |H|"
    )

    def __init__(self, fn: Function, spec: str, floor: float, lp: float | None) -> None:
        self.fn = fn
        self.dim = fn.dim
        self.spec = spec
        self.floor = floor
        self.lp = lp

    @property
    def description(self) -> str:
        return f"f = {self.fn.text}"

    @property
    def error_kind(self) -> str:
        from odtmesh.kernels.interpolation import rule_text

        return f"||f - f_I||_L1 by quadrature ({rule_text(self.dim)})"

    def cell_hessians(
        self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        cen = points[cells].mean(axis=1)
        return usable(self.fn.hessians(cen), self.floor, self.lp)

    def flip_data(
        self, points: np.ndarray, cells: np.ndarray | None, ids: np.ndarray | None = None
    ) -> FlipData:
        h = self.fn.hessians(points)
        finite = np.isfinite(h).all(axis=(1, 2))
        g = np.where(finite[:, None, None], h, 0.0)  # before the sum: inf - inf warns
        convex = np.all(np.linalg.eigvalsh(0.5 * (g + np.swapaxes(g, -1, -2))) >= 0, axis=1)
        convex &= finite
        return FlipData(usable(h, self.floor, self.lp), self.fn.values(points), convex)

    def cell_errors(self, points: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Each cell's ||f - f_I||_L1 by the quadrature of ``error_kind``."""
        from odtmesh.kernels.interpolation import interpolation_errors

        return interpolation_errors(points, cells, self.fn.value_program)

    def error(self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None) -> float:
        return float(self.cell_errors(points, cells).sum())


class Field(Variable):
    """A Hessian per input vertex (given, or recovered from sampled f), interpolated on
    the input mesh at the vertices' current positions."""

    flip_rule = "Lemma 1 with each triangle in its own mean metric (the error below never rises)"
    error_kind = "metric-based Q: Lemma 1 with each cell's mean metric (Section 2)"

    def __init__(
        self, background: Background, spec: str, floor: float, lp: float | None, recovered: bool
    ) -> None:
        self.background = background
        self.dim = background.points.shape[1]
        self.spec = spec
        self.floor = floor
        self.lp = lp
        self.recovered = recovered

    @property
    def description(self) -> str:
        how = "Hessian recovered from sampled f" if self.recovered else "Hessian given per vertex"
        return f"{self.spec} ({how}, interpolated on the input mesh)"

    def vertex_tensors(self, points: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        return self.background.at(points, ids)

    def cell_hessians(
        self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        h: np.ndarray = self.vertex_tensors(points, ids)[cells].mean(axis=1)
        return h

    def flip_data(
        self, points: np.ndarray, cells: np.ndarray | None, ids: np.ndarray | None = None
    ) -> FlipData:
        return FlipData(self.vertex_tensors(points, ids), np.zeros(0), np.zeros(0, dtype=bool))

    def error(self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None) -> float:
        h = np.ascontiguousarray(self.cell_hessians(points, cells, ids))
        return float(stats.quadratic_error(points, cells, h))


Metric = Quadratic | Expression | Field

#: default relative eigenvalue floor of |H|
HESSIAN_FLOOR = 1e-3


def iso(dim: int) -> Quadratic:
    """The isotropic metric f = |x|^2 in ``dim`` dimensions."""
    return Quadratic(2.0 * np.eye(dim), "iso")


class Sampled(Protocol):
    """What an ``expr:`` metric is checked finite on: the points of a mesh (a Mesh, or
    the arrays of a file read as stored, as the assessment has them)."""

    @property
    def points(self) -> np.ndarray: ...


def parse_metric(
    spec: str,
    dim: int,
    mesh: Sampled | None = None,
    floor: float = HESSIAN_FLOOR,
    lp: float | None = None,
) -> Metric:
    """Build the metric a ``--metric`` spec names, for a mesh of dimension ``dim``.

    ``field:`` needs the ``mesh`` (its point data, on its input positions). An
    expression or a field that is the same quadratic everywhere becomes ``Quadratic``.
    """
    spec = spec.strip()
    if spec == "iso":
        return iso(dim)
    kind, sep, body = spec.partition(":")
    if not sep:
        raise MetricError(f"unknown metric spec {spec!r}: expected iso, quad:, expr: or field:")
    if not 0 <= floor < 1:
        raise MetricError(f"the Hessian floor must be in [0, 1), got {floor}")
    if lp is not None and not lp >= 1:
        raise MetricError(f"the L^p exponent must be at least 1, got {lp}")
    if kind == "quad":
        return Quadratic(_parse_sym(body, dim, "quad"), spec)
    if kind == "expr":
        from odtmesh.metrics.expr import Function

        fn = Function(body, dim)
        if fn.constant_hessian and lp is None:
            h = fn.hessians(np.zeros((1, dim)))[0]
            if np.all(np.isfinite(h)) and np.linalg.eigvalsh(h)[0] > 1e-12 * abs(h).max():
                return Quadratic(h, spec)
        if mesh is not None:
            _check_finite(
                fn.values(np.asarray(mesh.points)), fn.hessians(np.asarray(mesh.points)), spec
            )
        return Expression(fn, spec, floor, lp)
    if kind == "field":
        if not isinstance(mesh, Mesh):
            raise MetricError(f"{spec}: a field metric needs the mesh whose point data it names")
        return _field(mesh, body.strip(), spec, dim, floor, lp)
    raise MetricError(
        f"unknown metric kind {kind!r} in {spec!r}: expected iso, quad:, expr: or field:"
    )


def _check_finite(values: np.ndarray, hessians: np.ndarray, spec: str) -> None:
    bad = ~np.isfinite(values) | ~np.all(np.isfinite(hessians), axis=(1, 2))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise MetricError(f"{spec}: f or its Hessian is not finite at vertex {i}")


def from_values(
    mesh: Mesh,
    values: np.ndarray,
    hessian_floor: float = HESSIAN_FLOOR,
    lp: float | None = None,
    gradation: float | None = None,
) -> Metric | GradedMetric:
    """The metric of a discrete field on ``mesh``, as ``--metric field:NAME`` makes it:
    ``values`` (N,) of f at the vertices (a solution: its Hessian recovered by least
    squares on each vertex's patch), or (N, d, d) tensors (or their N x 3 / N x 6
    components in MMG's order) taken as |H| directly; |H| floored at ``hessian_floor``
    of its largest eigenvalue and, with ``lp``, scaled to the L^p-optimal metric
    (``usable``). With ``gradation`` (> 1, MMG's ``-hgrad``: 1.3 is its default) the
    vertex tensors are graded (``odtmesh.metrics.gradation``: the sizes grow by at most
    that factor per unit of metric length between neighbours) at the scale ``adapt``
    gives them: a ``GradedMetric`` (a constant metric needs no gradation and comes back
    as it is). Pass it to ``odtmesh.adapt(mesh, metric)``."""
    if gradation is not None:
        check_hgrad(gradation)
    metric = _tensor_field(mesh, np.asarray(values, dtype=float), "the values", mesh.dim,
                           hessian_floor, lp)  # fmt: skip
    if gradation is None or not isinstance(metric, Field):
        return metric
    return GradedMetric(metric, gradation)


def _field(mesh: Mesh, name: str, spec: str, dim: int, floor: float, lp: float | None) -> Metric:
    from odtmesh.io.reading import point_data

    if not name:
        raise MetricError(f"{spec}: name the point data, e.g. field:hessian")
    n = len(mesh.points)
    if name.lower().endswith(".sol"):  # an MMG metric file: the metric is f's Hessian
        from odtmesh.io.sol import read_sol

        try:
            a = read_sol(name, n, dim)
        except OdtmeshError as exc:
            raise MetricError(f"{spec}: {exc}") from None
    else:
        data = point_data(mesh)
        if name not in data:
            have = ", ".join(sorted(data)) or "none"
            raise MetricError(f"{spec}: the mesh has no point data {name!r} (it has: {have})")
        a = np.asarray(data[name], dtype=float)
    return _tensor_field(mesh, a, spec, dim, floor, lp)


def _tensor_field(
    mesh: Mesh, a: np.ndarray, spec: str, dim: int, floor: float, lp: float | None
) -> Metric:
    """The metric of values or tensors ``a`` per vertex of ``mesh`` (``from_values``)."""
    from odtmesh.fields.recovery import Background, recover_hessians

    n = len(mesh.points)
    used = np.bincount(np.asarray(mesh.cells).ravel(), minlength=n) > 0
    if a.shape[0] != n:
        raise MetricError(f"{spec}: {a.shape[0]} values for {n} points")
    if not np.all(np.isfinite(a[used])):
        raise MetricError(f"{spec}: the field has NaN or infinite values")
    ncomp = len(SYM_ORDER[dim])
    pts = np.asarray(mesh.points)
    cells = np.asarray(mesh.cells, dtype=np.int64)
    recovered = False
    if a.ndim == 1 or (a.ndim == 2 and a.shape[1] == 1):
        recovered = True
        h = recover_hessians(pts, cells, a.reshape(n))
    elif a.ndim == 2 and a.shape[1] == ncomp:
        h = np.zeros((n, dim, dim))
        for c, (i, j) in enumerate(SYM_ORDER[dim]):
            h[:, i, j] = h[:, j, i] = a[:, c]
    elif a.ndim == 3 and a.shape[1:] == (dim, dim):
        h = a
    elif (a.ndim == 2 and a.shape[1] in (dim * dim, 9)) or (a.ndim == 3 and a.shape[1:] == (3, 3)):
        # a flattened d x d tensor, or a VTK tensor (always 3 x 3): its d x d block
        k = 3 if a.size == n * 9 else dim
        h = a.reshape(n, k, k)[:, :dim, :dim]
    else:
        raise MetricError(
            f"{spec}: expected 1 component (values of f), {ncomp} (the Hessian's "
            f"{', '.join(f'H{i + 1}{j + 1}' for i, j in SYM_ORDER[dim])}), or a ({dim}, {dim}) "
            f"or 3 x 3 tensor per vertex, got shape {a.shape[1:]}"
        )
    h = usable(h, floor, lp)
    hu = h[used]
    # the same everywhere (up to the recovery's rounding): a quadratic f
    if np.allclose(hu, hu[:1], rtol=1e-9, atol=1e-12 * float(np.abs(hu).max())):
        return Quadratic(np.array(hu.mean(axis=0) if recovered else hu[0]), spec)
    h[~used] = np.eye(dim)
    return Field(Background(pts, cells, np.asarray(mesh.neighbours), h), spec, floor, lp, recovered)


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


class Density:
    """rho for CVT II (eq. 13), averaged per simplex: ``expr:`` by the edge-midpoint rule
    (2D, exact for quadratics) or the centroid (3D); ``field:`` as the mean of its values
    interpolated at the cell's vertices."""

    def __init__(
        self, spec: str, fn: Function | None = None, background: Background | None = None
    ) -> None:
        self.spec = spec
        self.fn = fn
        self.background = background

    def cell_values(
        self, points: np.ndarray, cells: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        if self.fn is not None:
            x = points[cells]
            if cells.shape[1] == 3:
                mids = [(x[:, i] + x[:, j]) / 2 for i, j in ((0, 1), (1, 2), (2, 0))]
                rho = sum(self.fn.values(m) for m in mids) / 3
            else:
                rho = self.fn.values(x.mean(axis=1))
        else:
            assert self.background is not None  # a Density has one or the other
            rho = self.background.at(points, ids)[cells].mean(axis=1)
        return np.ascontiguousarray(rho, dtype=np.float64)


def unit_density(metric: Field, power: float = 1.0) -> Density:
    """sqrt(det M) of a field of tensors M, the density of vertices of its unit mesh, to
    the ``power``, at the field's background vertices (per cell the mean of its
    vertices', ``Density``): the cells' weights in the adaptation's ODT sweeps
    (docs/paper.md, "Weighted ODT I")."""
    from odtmesh.fields.recovery import Background

    bg = metric.background
    root = np.sqrt(np.maximum(np.linalg.det(bg.data), 0.0)) ** power
    return Density("sqrt(det M)", background=Background(bg.points, bg.cells, bg.nbr, root))


def parse_density(spec: str, mesh: Mesh) -> Density:
    """A ``--density`` spec (``expr:EXPR`` or ``field:NAME``), checked positive and
    finite on the input mesh (its vertices and cells)."""
    kind, sep, body = spec.strip().partition(":")
    pts = np.asarray(mesh.points)
    cells = np.asarray(mesh.cells, dtype=np.int64)
    if kind == "expr" and sep:
        from odtmesh.metrics.expr import Function

        fn = Function(body, mesh.dim, "density expr")
        dens = Density(spec, fn=fn)
        at_vertices = fn.values(pts[np.unique(cells)])
    elif kind == "field" and sep:
        from odtmesh.fields.recovery import Background
        from odtmesh.io.reading import point_data

        data = point_data(mesh)
        name = body.strip()
        if name not in data:
            have = ", ".join(sorted(data)) or "none"
            raise MetricError(
                f"density {spec}: the mesh has no point data {name!r} (it has: {have})"
            )
        a = np.asarray(data[name], dtype=float)
        if a.ndim == 2 and a.shape[1] == 1:
            a = a[:, 0]
        if a.ndim != 1:
            raise MetricError(f"density {spec}: expected one value per point, got shape {a.shape}")
        at_vertices = a[np.unique(cells)]
        a = np.where(np.isfinite(a), a, 1.0)
        dens = Density(spec, background=Background(pts, cells, np.asarray(mesh.neighbours), a))
    else:
        raise MetricError(f"unknown density spec {spec!r}: expected expr:EXPR or field:NAME")
    cell = dens.cell_values(pts, cells, np.arange(len(pts)))
    for where, v in (("a vertex", at_vertices), ("a cell", cell)):
        if not np.all(np.isfinite(v)):
            raise MetricError(f"density {spec}: not finite at {where}")
        if np.any(v <= 0):
            raise MetricError(f"density {spec}: must be positive, but is {v.min():.6g} at {where}")
    return dens
