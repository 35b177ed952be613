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
    from . import geometry, metrics, smoothers, transfer
    from .adaptation import AdaptResult, CycleRecord, adapt
    from .driver import Result, SweepRecord, smooth
    from .errors import MeshError, MetricError, OdtmeshError, OutputError
    from .io import read, write
    from .mesh import Mesh

_WHERE = {
    "geometry": None,
    "metrics": None,
    "smoothers": None,
    "transfer": None,
    "AdaptResult": "adaptation",
    "CycleRecord": "adaptation",
    "adapt": "adaptation",
    "Result": "driver",
    "SweepRecord": "driver",
    "smooth": "driver",
    "MeshError": "errors",
    "MetricError": "errors",
    "OdtmeshError": "errors",
    "OutputError": "errors",
    "read": "io",
    "write": "io",
    "Mesh": "mesh",
}


def __getattr__(name: str) -> Any:
    """Load the public names lazily, so that the command line starts (and can be
    interrupted cleanly) before numpy and the kernels are imported."""
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("odtmesh")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree
            value = "0+unknown"
    elif name in _WHERE:
        module = _WHERE[name]
        if module is None:
            value = importlib.import_module(f".{name}", __name__)
        else:
            value = getattr(importlib.import_module(f".{module}", __name__), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "AdaptResult",
    "CycleRecord",
    "Mesh",
    "MeshError",
    "MetricError",
    "OdtmeshError",
    "OutputError",
    "Result",
    "SweepRecord",
    "__version__",
    "adapt",
    "geometry",
    "metrics",
    "read",
    "smooth",
    "smoothers",
    "transfer",
    "write",
]
