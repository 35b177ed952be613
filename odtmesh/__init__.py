"""odtmesh: mesh smoothing by optimal Delaunay triangulations (Chen & Xu, IMR 2004).

Array convention, used everywhere: points are (N, d) float64 arrays, cells are
(M, d+1) integer arrays of point indices, positively oriented (counter-clockwise in
2D); local facet k of a cell is the one opposite its local vertex k; -1 means "no
neighbour".

    import odtmesh
    mesh = odtmesh.read("in.msh")
    result = odtmesh.smooth(mesh, smoother="odt1", metric="iso", sweeps=10)
    odtmesh.write(result.mesh, "out.msh")
    adapted = odtmesh.adapt(mesh, metric="iso", vertices=10000)  # refine and coarsen
    report = odtmesh.quality(result.mesh, metric="iso")  # what `odtmesh quality --json` prints

The less common settings of ``smooth`` go in ``odtmesh.SmoothOptions`` (``options=``:
the density of cvt2, the Hessian floor, L^p scaling, the line search, the free
boundary's corners and transitions, the sliver stage). Results are typed:
``Result.info`` is a ``SmoothInfo``, ``AdaptResult.info`` an ``AdaptInfo``, ``quality``
returns a ``QualityReport``. The function f: a spec string (``"iso"``, ``"quad:..."``,
``"expr:..."``, ``"field:NAME"``) or one of ``odtmesh.Quadratic``, ``iso(dim)``,
``Expression``, ``Field`` (``odtmesh.metrics`` has the rest); ``Density`` for cvt2.

In a solver's loop: ``metric = odtmesh.metrics.from_values(mesh, u)`` (u at the
vertices: its Hessian recovered), ``res = odtmesh.adapt(mesh, metric, vertices=N)``,
then ``res.transfer(u)`` and ``res.transfer_cells(q)`` carry vertex and cell fields
over (``res.locate()``, ``res.cell_parents``, ``res.vertex_parents``: where each new
vertex and cell comes from).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names below are loaded on first use (a light `import odtmesh`)
    from odtmesh import metrics, smoothers
    from odtmesh.adaptation.cycles import adapt
    from odtmesh.adaptation.result import AdaptInfo, AdaptResult, CycleRecord
    from odtmesh.assessment import QualityReport, Range, quality
    from odtmesh.errors import MeshError, MetricError, OdtmeshError, OutputError
    from odtmesh.fields import transfer
    from odtmesh.io.reading import read
    from odtmesh.io.writing import write
    from odtmesh.mesh import Mesh
    from odtmesh.metrics import Density, Expression, Field, Quadratic, iso
    from odtmesh.smoothing import Result, SmoothInfo, SmoothOptions, SweepRecord, smooth

_WHERE = {
    "metrics": "odtmesh.metrics",
    "smoothers": "odtmesh.smoothers",
    "transfer": "odtmesh.fields.transfer",
    "AdaptInfo": "odtmesh.adaptation.result",
    "AdaptResult": "odtmesh.adaptation.result",
    "CycleRecord": "odtmesh.adaptation.result",
    "adapt": "odtmesh.adaptation.cycles",
    "QualityReport": "odtmesh.assessment.report",
    "Range": "odtmesh.assessment.report",
    "quality": "odtmesh.assessment.report",
    "Density": "odtmesh.metrics.tensors",
    "Expression": "odtmesh.metrics.tensors",
    "Field": "odtmesh.metrics.tensors",
    "Quadratic": "odtmesh.metrics.tensors",
    "iso": "odtmesh.metrics.tensors",
    "Result": "odtmesh.smoothing.driver",
    "SmoothInfo": "odtmesh.smoothing.driver",
    "SmoothOptions": "odtmesh.smoothing.driver",
    "SweepRecord": "odtmesh.smoothing.driver",
    "smooth": "odtmesh.smoothing.driver",
    "MeshError": "odtmesh.errors",
    "MetricError": "odtmesh.errors",
    "OdtmeshError": "odtmesh.errors",
    "OutputError": "odtmesh.errors",
    "read": "odtmesh.io.reading",
    "write": "odtmesh.io.writing",
    "Mesh": "odtmesh.mesh",
}


def __getattr__(name: str) -> Any:
    """Load the public names lazily, so that the command line starts (and can be
    interrupted cleanly) before numpy and the kernels are imported."""
    value: Any
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("odtmesh")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree
            value = "0+unknown"
    elif name in _WHERE:
        module = importlib.import_module(_WHERE[name])
        value = module if module.__name__.endswith(f".{name}") else getattr(module, name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "AdaptInfo",
    "AdaptResult",
    "CycleRecord",
    "Density",
    "Expression",
    "Field",
    "Mesh",
    "MeshError",
    "MetricError",
    "OdtmeshError",
    "OutputError",
    "Quadratic",
    "QualityReport",
    "Range",
    "Result",
    "SmoothInfo",
    "SmoothOptions",
    "SweepRecord",
    "__version__",
    "adapt",
    "iso",
    "metrics",
    "quality",
    "read",
    "smooth",
    "smoothers",
    "transfer",
    "write",
]
