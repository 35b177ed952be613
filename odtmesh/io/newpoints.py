"""Point data at the vertices a run added or moved: float data linearly interpolated in the
input mesh at each new position (exact for linear fields), integer data from the
nearest input vertex; kept vertices keep their values.
"""

from __future__ import annotations

import meshio
import numpy as np

from odtmesh.errors import OutputError
from odtmesh.io import highorder
from odtmesh.io.source import Source, integer_array, source_cells
from odtmesh.mesh import Mesh


class NewPoints:
    """Point-indexed data of the source for a mesh whose vertices adaptation changed
    (``Mesh.point_origin``): floating-point data take the linear interpolation of the
    source's at every point that is new or moved (a kept point that did not move keeps
    its values exactly); integer data (tags, ids) stay with kept points, and a new point
    takes the value of the nearest vertex of the source cell it lies in. Other cell
    blocks and point sets are renumbered."""

    def __init__(self, mesh: Mesh, src: Source, rebuilt: highorder.Rebuilt | None = None) -> None:
        from odtmesh.fields.transfer import PointTransfer

        po = np.asarray(mesh.point_origin if rebuilt is None else rebuilt.point_origin)
        points = np.asarray(mesh.points if rebuilt is None else rebuilt.points)
        self.origin = po
        self.renumber = np.full(len(src.meshio_mesh.points), -1, dtype=np.int64)
        kept = np.flatnonzero(po >= 0)
        self.renumber[po[kept]] = kept
        origin = np.arange(len(mesh.cells)) if mesh.origin is None else np.asarray(mesh.origin)
        self.transfer = PointTransfer(
            src.meshio_mesh.points, source_cells(src, mesh.dim), points, np.asarray(mesh.cells),
            origin, po, None if rebuilt is None else rebuilt.nodes,
        )  # fmt: skip

    def data(self, values: np.ndarray) -> np.ndarray:
        return self.transfer.values(values)

    def block(self, b: meshio.CellBlock) -> meshio.CellBlock:
        data = self.renumbered(np.asarray(b.data), b.type)
        dtype = np.asarray(b.data).dtype
        return meshio.CellBlock(b.type, data.astype(dtype if np.issubdtype(dtype, np.integer)
                                                    else np.int64))  # fmt: skip

    def renumbered(self, data: np.ndarray, kind: str) -> np.ndarray:
        """Element rows ``data`` of the source in the output's numbering."""
        out = self.renumber[integer_array(data)]
        if (out < 0).any():  # pinned vertices are never removed: a bug if this happens
            raise OutputError(f"a {kind} cell lost one of its vertices")
        return out

    def point_set(self, idx) -> np.ndarray:
        idx = np.asarray(idx)
        if idx.dtype == bool:
            return self.data(idx) & (self.origin >= 0)
        got = self.renumber[idx]
        return got[got >= 0]
