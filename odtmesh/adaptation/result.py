"""What an adaptation returns: ``AdaptResult`` (the mesh, its cycles' records, the typed
``AdaptInfo``, and where each new vertex and cell comes from, with the transfer of vertex
and cell fields), ``CycleRecord``, and the output mesh made from the working mesh
(``_output``; higher-order cells through ``_skeleton``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from odtmesh.errors import OdtmeshError
from odtmesh.mesh import Mesh
from odtmesh.remesh.working import WorkingMesh

if TYPE_CHECKING:
    from odtmesh.fields.transfer import Located
    from odtmesh.io.highorder import HighOrder


@dataclass(frozen=True)
class CycleRecord:
    """One row of the adaptation log. Cycle 0 is the input."""

    cycle: int
    vertices: int
    cells: int
    split: int
    collapsed: int
    flips: int
    moved: int
    #: the error of f (its kind is in the result's info: exact for quadratic f, else
    #: quadrature)
    error: float
    #: smallest angle (3D: dihedral angle), degrees
    min_angle: float
    #: the smallest mean ratio of a cell in the cycle's target metric (each cell in the
    #: mean of its vertices' tensors, ``odtmesh.kernels.shape.mean_ratios``): 1 for a cell
    #: regular in it, 0 for a flat one
    min_mean_ratio: float
    #: edge lengths in the cycle's target metric
    max_length: float
    mean_length: float
    #: fraction of the edges with length in BAND
    in_band: float
    seconds: float
    #: "input", "cycle" or "final" (the smoothing, and for tetrahedra the sliver stage,
    #: after the last cycle)
    stage: str = "cycle"

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class AdaptInfo:
    """What a run of ``adapt`` used and how long it took."""

    smoother: str
    #: the paper's equation of the smoother
    equation: str
    #: the function f, as ``Metric.description`` says it, and how its error is computed
    metric: str
    error_kind: str
    #: the L^p norm of the target metric
    p: float
    #: "N vertices" or "error E"
    target: str
    dimension: int
    #: the vertices no adaptation removes (corners, boundary and interface vertices
    #: where the geometric model allows no collapse, pinned)
    fixed_vertices: int
    seconds: float
    #: 2D: the largest distance of the output's boundary and interface vertices from the
    #: geometric model of the input's (``odtmesh.model``; 0 on polygons), None in 3D
    boundary_distance: float | None = None
    #: the output's area (3D: volume) minus the input's, and that over the input's
    area_change: float = 0.0
    relative_area_change: float = 0.0


@dataclass
class AdaptResult:
    """What ``adapt`` returns: the mesh, one record per cycle (0 = input), why it stopped."""

    mesh: Mesh
    records: list[CycleRecord]
    #: "converged" (on target, little changing or the error flat, and still on target
    #: after the closing stage), "off target" (the cycles converged but the closing stage
    #: left the count or the error off target: both named in ``stop_detail``), "cycles"
    #: (the limit reached: the target is named in ``stop_detail``), "callback"
    stop_reason: str
    stop_detail: str = ""
    info: AdaptInfo | None = None
    input: Mesh | None = None

    #: (M,) the cell of ``input`` each adapted cell comes from (its labels, cell data;
    #: ``mesh.origin`` goes on back to the file that was read)
    cell_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: (N,) the vertex of ``input`` each adapted vertex is, -1 for a new one
    vertex_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def _source(self) -> Mesh:
        """The input mesh, which ``adapt`` always records (a result made without one has
        nothing to locate in or transfer from)."""
        if self.input is None:
            raise OdtmeshError("this AdaptResult has no input mesh to transfer from")
        return self.input

    def locate(self) -> Located:
        """Where every adapted vertex lies in the input: ``odtmesh.fields.transfer.Located``
        (the input cell holding it, its barycentric coordinates there)."""
        from odtmesh.fields.transfer import locate

        src = self._source()
        return locate(src.points, src.cells, self.mesh.points, self.mesh.cells,
                      self.cell_parents, np.arange(len(self.mesh.points)))  # fmt: skip

    def transfer(self, values: np.ndarray) -> np.ndarray:
        """Vertex values of the input (N_in, ...) at the adapted vertices: exact at input
        vertices that did not move, linear interpolation at new and moved ones (integer
        values: a new vertex takes its nearest input vertex's)."""
        from odtmesh.fields.transfer import PointTransfer

        src = self._source()
        t = PointTransfer(src.points, src.cells, self.mesh.points,
                          self.mesh.cells, self.cell_parents, self.vertex_parents)  # fmt: skip
        return t.values(values)

    def transfer_cells(self, values: np.ndarray) -> np.ndarray:
        """Cell values of the input (M_in, ...) on the adapted cells: each its parent's."""
        out: np.ndarray = np.asarray(values)[self.cell_parents]
        return out


def _high_order(mesh: Mesh) -> HighOrder | None:
    """The higher-order nodes of the mesh's source (``odtmesh.io.highorder``), or None:
    adaptation changes the first-order skeleton, and the writer gives each new cell
    nodes of its source cell's order."""
    ho: HighOrder | None = getattr(mesh.source, "high_order", None)
    return ho


def _skeleton(mesh: Mesh) -> Mesh:
    """A higher-order mesh without its cells' other nodes (the first-order skeleton
    adaptation works on; ``point_origin`` keeps the source's numbering), else ``mesh``."""
    ho = _high_order(mesh)
    if ho is None or mesh.point_origin is not None:  # an adapted mesh is its skeleton
        return mesh
    keep = np.ones(len(mesh.points), dtype=bool)
    keep[ho.nodes[ho.used]] = False
    keep[np.asarray(mesh.cells).ravel()] = True
    idx = np.flatnonzero(keep)
    new = np.full(len(mesh.points), -1, dtype=np.int64)
    new[idx] = np.arange(len(idx))
    cons = lines = None
    if mesh.constrained is not None:
        cons = (new[np.asarray(mesh.constrained)], np.arange(len(mesh.constrained)))
    if mesh.line_elements is not None:
        lines = (new[np.asarray(mesh.line_elements)], np.arange(len(mesh.line_elements)))
    return Mesh._trusted(mesh, np.asarray(mesh.points)[idx], new[np.asarray(mesh.cells)],
                         constrained=cons, point_origin=idx, lines=lines)  # fmt: skip


def _output(mesh: Mesh, wm: WorkingMesh) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """The adapted mesh in the input's frame: surviving input vertices first (in their
    order), then the new ones; each cell with its input cell. Also each cell's and each
    vertex's parent in ``mesh`` (the mesh's own origins go on back to the file)."""
    wm.release()
    points, cells, origin, vorigin, new_id = wm.compact()
    facets = (new_id[wm.facets], wm.facet_origin) if wm.facets_edited else None
    lines = (new_id[wm.lines], wm.line_origin) if wm.lines_edited else None
    out = Mesh._trusted(mesh, points, cells, origin, facets, point_origin=vorigin, lines=lines)
    return out, np.asarray(origin, dtype=np.int64), np.asarray(vorigin, dtype=np.int64)
