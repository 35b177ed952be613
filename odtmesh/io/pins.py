"""``--fix-tag``: the vertices of the elements with given tags (gmsh physical groups by
number or name, or cell data values) pinned for a run.
"""

from __future__ import annotations

import numpy as np

from odtmesh.errors import MeshError
from odtmesh.mesh import Mesh


def fix_tag_pins(mesh: Mesh, specs: list[str]) -> np.ndarray:
    """Vertices pinned by ``--fix-tag`` specs: ``NAME=VALUE`` for integer cell data (for
    example ``gmsh:physical=10``: the vertices of every cell, in any block, with that
    value) or point data (the vertices with that value); ``NAME`` alone for a gmsh
    physical group name or a cell set."""
    src = getattr(mesh, "source", None)
    m = getattr(src, "meshio_mesh", None)
    n = len(mesh.points)
    out = np.zeros(n, dtype=bool)
    if not specs:
        return out
    if m is None:
        raise MeshError("--fix-tag needs a mesh read from a file (its cell or point data)")
    for spec in specs:
        name, sep, value = spec.partition("=")
        name = name.strip()
        hit = np.zeros(n, dtype=bool)
        if sep:
            try:
                val = int(value)
            except ValueError:
                raise MeshError(f"--fix-tag {spec}: {value!r} is not an integer") from None
            if name in m.cell_data:
                for block, data in zip(m.cells, m.cell_data[name]):
                    sel = np.asarray(data).reshape(len(block.data), -1)[:, 0] == val
                    hit[np.asarray(block.data)[sel].ravel()] = True
            elif name in m.point_data:
                hit |= np.asarray(m.point_data[name]).reshape(n, -1)[:, 0] == val
            else:
                have = ", ".join(sorted(set(m.cell_data) | set(m.point_data))) or "none"
                raise MeshError(
                    f"--fix-tag {spec}: no cell or point data {name!r} (there is: {have})"
                )
        elif (
            name in (m.field_data or {})
            and not name.startswith("gmsh:")
            and "gmsh:physical" in m.cell_data
        ):
            tag, dim = (list(np.asarray(m.field_data[name]).ravel()) + [None])[:2]
            for block, data in zip(m.cells, m.cell_data["gmsh:physical"]):
                bdim = {"vertex": 0, "line": 1, "triangle": 2, "tetra": 3}.get(block.type)
                if dim is None or bdim == dim:
                    sel = np.asarray(data) == tag
                    hit[np.asarray(block.data)[sel].ravel()] = True
        elif name in (m.cell_sets or {}):
            for block, rows in zip(m.cells, m.cell_sets[name]):
                hit[np.asarray(block.data)[np.asarray(rows, dtype=np.int64)].ravel()] = True
        else:
            names = sorted(  # meshio's own gmsh: entries are not the user's groups
                k
                for k in set(m.field_data or {}) | set(m.cell_sets or {})
                if not k.startswith("gmsh:")
            )
            raise MeshError(
                f"--fix-tag {spec}: no physical group or cell set {name!r} "
                f"(there is: {', '.join(names) or 'none'}); or use NAME=VALUE"
            )
        if not hit.any():
            raise MeshError(f"--fix-tag {spec}: names no vertex")
        out |= hit
    return out
