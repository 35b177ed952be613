"""``Source``: where a Mesh came from and what ``write`` needs to put it back (the file as
meshio or gmsh read it, the simplex blocks, the element rows of the constrained facets),
and the few tables the readers and writers share.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import meshio
import numpy as np

from odtmesh.io import highorder, msh

#: cell types odtmesh smooths, by dimension
SIMPLEX = {2: "triangle", 3: "tetra"}


#: formats whose points must have three coordinates
NEEDS_3D_POINTS = {"gmsh", "gmsh22", "vtu", "vtk", "xdmf", "med", "exodus", "tetgen"}


#: Medit (MMG) sections meshio does not read: entity -> the sections listing its indices
MEDIT_KEPT = {
    "vertex": ("Corners", "RequiredVertices"),
    "edge": ("Ridges", "RequiredEdges"),
    "cell": ("RequiredTriangles", "RequiredTetrahedra"),
}


@dataclass(frozen=True, eq=False)
class Source:
    """Where a Mesh came from, and what ``write`` needs to put it back."""

    path: Path
    meshio_mesh: meshio.Mesh
    #: index of each simplex block in meshio_mesh.cells, and its first row in Mesh.cells
    blocks: tuple[int, ...]
    offsets: tuple[int, ...]
    #: the input's point coordinates beyond the mesh's dimension (the z column), or None
    extra_columns: np.ndarray | None
    #: the gmsh file as read (a .msh input), written back by ``odtmesh.io.msh``
    gmsh: msh.MshFile | None = None
    #: (K, 2): for each row of Mesh.constrained as read, the element block and row it
    #: was read from (2D lines, 3D boundary and interface triangles); (-1, -1) for a
    #: constrained facet that is no element (a required cell's, a high-order cell's)
    facet_rows: np.ndarray | None = None
    #: (L, 2): for each row of Mesh.line_elements (a tetrahedral mesh's line elements),
    #: its block and row
    line_rows: np.ndarray | None = None
    #: (M,) bool: the cell was stored with negative orientation (written back so)
    reversed: np.ndarray | None = None
    #: the non-vertex nodes of higher-order cells
    high_order: highorder.HighOrder | None = None
    #: the names of the cell data used as material labels
    materials: tuple[str, ...] = ()
    #: what ``read`` noticed and the user should hear (one line each)
    notes: tuple[str, ...] = field(default=())
    #: Medit sections meshio does not read (``MEDIT_KEPT``): name -> 1-based indices
    medit: dict[str, np.ndarray] = field(default_factory=dict)


def source_cells(src: Source, d: int) -> np.ndarray:
    """The source's simplices' vertices (its Mesh.cells before any change), as stored."""
    m = src.meshio_mesh
    return np.concatenate([integer_array(m.cells[i].data) for i in src.blocks])[:, : d + 1]


def integer_array(a: np.ndarray) -> np.ndarray | None:
    """``a`` as int64 if it holds whole numbers (any integer type, or floats that are
    whole, as meshio reads some unsigned VTK arrays), else None."""
    a = np.asarray(a)
    if np.issubdtype(a.dtype, np.integer):
        return a.astype(np.int64, copy=False)
    if np.issubdtype(a.dtype, np.floating) and a.size and np.all(np.isfinite(a)):
        if np.all(a == np.round(a)) and np.abs(a).max() < 2**53:
            return a.astype(np.int64)
    if a.size == 0:
        return a.astype(np.int64)
    return None
