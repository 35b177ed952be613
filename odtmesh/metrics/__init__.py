"""The function f whose interpolation error a mesh should minimise: constant Hessians
(``Quadratic``, ``iso``), expressions (``Expression``, exact Hessians by ``metrics.expr``),
sampled values or tensors at the vertices (``Field``, ``from_values``), MMG ``.sol``
sizes, and the spec strings of ``--metric`` and ``--density`` (``parse_metric``,
``parse_density``). See ``odtmesh.metrics.tensors`` for the formulas."""

from odtmesh.metrics.tensors import (
    HESSIAN_FLOOR,
    Density,
    Expression,
    Field,
    Quadratic,
    Variable,
    from_values,
    iso,
    parse_density,
    parse_metric,
    usable,
)

__all__ = [
    "HESSIAN_FLOOR",
    "Density",
    "Expression",
    "Field",
    "Quadratic",
    "Variable",
    "from_values",
    "iso",
    "parse_density",
    "parse_metric",
    "usable",
]
