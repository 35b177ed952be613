"""Reading a mesh file into a ``Mesh``: the format dispatch of ``read`` (gmsh, raw VTU,
``.pvtu`` pieces, meshio's formats), the file kept as the mesh's ``Source`` so that
``write`` can put everything odtmesh does not touch back; ``read_raw`` for the points
and simplices alone.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from odtmesh.io.extract import extract, from_meshio
from odtmesh.io.formats import is_pvtu
from odtmesh.io.load import read_any
from odtmesh.mesh import Mesh


def read(
    path: str | os.PathLike[str], file_format: str | None = None, material: str | None = None
) -> Mesh:
    """Read a triangle or tetrahedral mesh (any format meshio reads) as a :class:`Mesh`.

    Points may be 2D, or 3D with every triangle in one plane z = const (as gmsh writes
    2D meshes); the z column is kept and written back. Cells are reoriented to positive
    volume (and written back as they were stored). A material label per cell is made
    from the cell data that names materials (``MATERIAL_WORDS``: gmsh's physical and
    elementary tags, medit's refs, region attributes), or the integer cell data
    ``material`` names, or from the cell block when there is none. Edges of line blocks
    are constrained (never flipped, treated like interfaces); vertices of other cell
    blocks (points, other cell types; in a tetrahedral mesh its lines, and its triangles
    that are not faces of its tetrahedra) are pinned. In a tetrahedral mesh the
    triangles that are faces are constrained faces (never flipped). A mesh with
    tetrahedra is a 3D mesh of those. A ``.pvtu`` (``odtmesh partition``) is read as the
    whole mesh of its pieces. Raises MeshError with a one-line reason.
    """
    p = Path(path)
    if is_pvtu(p) and file_format is None:  # the pieces, joined
        from odtmesh.io.pvtu import read_pvtu, without_bookkeeping

        return from_meshio(without_bookkeeping(read_pvtu(p)[0]), p, None, material)
    m, g = read_any(p, file_format)
    return from_meshio(m, p, g, material, share=True)


def read_raw(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Points and first-order simplices as the file stores them: no reorientation and no
    refusal of degenerate, inverted or overlapping cells (for reporting on them)."""
    p = Path(path)
    m, g = read_any(p, None)
    pts, cells, *_ = extract(m, p, g, None)
    return pts, cells.astype(np.int64)


def point_data(mesh: Mesh) -> dict[str, np.ndarray]:
    """The point data of the file ``mesh`` was read from (empty for a mesh of arrays)."""
    src = getattr(mesh, "source", None)
    m = getattr(src, "meshio_mesh", None)
    return dict(m.point_data) if m is not None else {}
