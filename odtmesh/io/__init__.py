"""Reading and writing meshes, keeping everything odtmesh does not touch.

``read`` (``reading``) builds a :class:`~odtmesh.mesh.Mesh` of the simplex cells
(triangles or tetrahedra, of any order: higher-order cells are smoothed as their
first-order skeleton, see ``highorder``) and keeps the file it came from (``source``);
``write`` (``writing``) puts the smoothed points and cells back into it: other cell
blocks, unreferenced points, point data, cell data, field data and cell and point sets
are written as they were read. A cell keeps its row through flips, so per-cell data
stays attached to its cell, and its orientation as stored (a clockwise surface stays
clockwise); point data stays with its vertex, and is interpolated at new vertices
(``newpoints``).

gmsh files (``.msh`` 2.2 and 4.1, ASCII and binary) are read and written by ``msh``
(and ``gmsh`` for the conversion to meshio's mesh), ``.pvtu`` pieces by ``pvtu``, raw
VTU by ``rawvtu``, every other format by meshio (``load``, ``extract``). Writes are
atomic (``atomic``): the output is written under its own name into a temporary
directory beside the target (formats of several files, such as XDMF with its HDF5 file
or TetGen's .node and .ele, stay consistent), then renamed into place; ``verify``
reads it back.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from odtmesh.io.reading import read
    from odtmesh.io.writing import write

__all__ = ["read", "write"]


def __getattr__(name: str) -> Any:
    """``read`` and ``write`` loaded on first use: importing ``odtmesh.io.msh`` alone does
    not import meshio."""
    if name in __all__:
        module = "odtmesh.io.reading" if name == "read" else "odtmesh.io.writing"
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
