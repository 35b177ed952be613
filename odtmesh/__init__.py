"""odtmesh: mesh smoothing by optimal Delaunay triangulations (Chen & Xu, IMR 2004).

Array convention, used everywhere: points are (N, d) float64 arrays, cells are
(M, d+1) integer arrays of point indices, positively oriented (counter-clockwise in
2D); local facet k of a cell is the one opposite its local vertex k; -1 means "no
neighbour".

    import odtmesh
    mesh = odtmesh.read("in.msh")
    result = odtmesh.smooth(mesh, smoother="odt1", metric="iso", sweeps=10)
    odtmesh.write(result.mesh, "out.msh")
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from . import geometry, metrics, smoothers
from .driver import Result, SweepRecord, smooth
from .errors import MeshError, MetricError, OdtmeshError, OutputError
from .io import read, write
from .mesh import Mesh

try:
    __version__ = version("odtmesh")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

__all__ = [
    "Mesh",
    "MeshError",
    "MetricError",
    "OdtmeshError",
    "OutputError",
    "Result",
    "SweepRecord",
    "__version__",
    "geometry",
    "metrics",
    "read",
    "smooth",
    "smoothers",
    "write",
]
