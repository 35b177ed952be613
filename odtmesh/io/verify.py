"""The read-back check of a written file: read it again and name what the format dropped
(cell data, point data, field data, cell sets) or changed (the points, the cells).
"""

from __future__ import annotations

import os
from pathlib import Path

from odtmesh.errors import MeshError
from odtmesh.io.formats import format_suffix
from odtmesh.io.load import read_any
from odtmesh.io.source import Source
from odtmesh.mesh import Mesh

#: outputs with more points than this are read back only when their format differs
#: from the input's (see ``verify``)
VERIFY_MAX_POINTS = 2_000_000


def verify(mesh: Mesh, path: str | os.PathLike[str]) -> list[str]:
    """Read the written file back and name what it lost of the input: points, cells of a
    type, and in one line the point data, cell data and cell sets it could not hold.
    Large outputs in the input's own format are trusted (``VERIFY_MAX_POINTS``)."""
    src: Source | None = mesh.source if isinstance(mesh.source, Source) else None
    p = Path(path)
    if src is None:
        return []
    same = format_suffix(p).lower() == format_suffix(src.path).lower()
    if same and len(mesh.points) > VERIFY_MAX_POINTS:
        return []
    try:
        back, _ = read_any(p, None)
    except MeshError as exc:
        return [f"it cannot be read back ({exc})"]
    m = src.meshio_mesh
    notes = []
    if len(back.points) != len(m.points) and mesh.point_origin is None:
        notes.append(f"it holds {len(back.points)} points, the input {len(m.points)}")
    simplex = {m.cells[i].type for i in src.blocks}
    if mesh.point_origin is not None:  # adapted: the element blocks it edits change too
        for read, now in ((src.facet_rows, mesh.constrained_origin),
                          (src.line_rows, mesh.line_elements_origin)):  # fmt: skip
            if read is not None and now is not None:
                simplex |= {m.cells[i].type for i in set(read[:, 0].tolist()) if i >= 0}
    count_in: dict[str, int] = {}
    for b in m.cells:
        if b.type not in simplex:
            count_in[b.type] = count_in.get(b.type, 0) + len(b.data)
    count_out: dict[str, int] = {}
    for b in back.cells:
        count_out[b.type] = count_out.get(b.type, 0) + len(b.data)
    lost = [f"{t} {n - count_out.get(t, 0)} of {n}" for t, n in count_in.items()
            if count_out.get(t, 0) < n]  # fmt: skip
    if lost:
        notes.append("the format dropped cells: " + ", ".join(lost))
    junk = ("gmsh:dim_tags", "gmsh:bounding_entities")
    gone = []
    for what, a, b in (
        ("point data", m.point_data, back.point_data),
        ("cell data", m.cell_data, back.cell_data),
        ("cell sets", m.cell_sets, back.cell_sets),
    ):
        names = sorted(k for k in a if k not in b and k not in junk)
        if names:
            gone.append(f"{what} {', '.join(names)}")
    if gone:
        notes.append(f"the format cannot hold the {'; '.join(gone)}: left out (.vtu keeps them)")
    return notes
