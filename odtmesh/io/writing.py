"""Writing a ``Mesh``: the points and cells of the run into the file it was read from (every
other block, point and cell data, cell sets and field data as read; new and removed
vertices and cells renumbered through the blocks; higher-order nodes rebuilt), then
written atomically in the format of the output's suffix.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import meshio
import numpy as np

from odtmesh.errors import MeshError, OutputError
from odtmesh.io import highorder, msh
from odtmesh.io.atomic import check_parent, write_atomic
from odtmesh.io.formats import format_suffix, output_format
from odtmesh.io.gmsh import gmsh_from_meshio
from odtmesh.io.newpoints import NewPoints
from odtmesh.io.source import (
    MEDIT_KEPT,
    NEEDS_3D_POINTS,
    SIMPLEX,
    Source,
    integer_array,
    source_cells,
)
from odtmesh.mesh import Mesh


def to_meshio(mesh: Mesh, fmt: str | None = None) -> meshio.Mesh:
    """The meshio mesh of ``mesh``: its source with the new points and simplices put back."""
    return _to_meshio(mesh, fmt)[0]


def _to_meshio(mesh: Mesh, fmt: str | None) -> tuple[meshio.Mesh, dict[int, np.ndarray]]:
    """``to_meshio``, and for each changed cell block the source row of each of its cells."""
    src: Source | None = mesh.source if isinstance(mesh.source, Source) else None
    pts = np.asarray(mesh.points)
    rows: dict[int, np.ndarray] = {}
    if src is None:
        out_pts = pts
        cells = [meshio.CellBlock(SIMPLEX[mesh.dim], np.array(mesh.cells))]
        kw: dict = {}
    else:
        m = src.meshio_mesh
        rebuilt = None
        if src.high_order is not None and mesh.point_origin is not None:
            rebuilt = _high_order_nodes(mesh, src, src.high_order)
            pts = rebuilt.points
        elif src.high_order is not None:
            pts = highorder.place(src.high_order, pts, np.asarray(mesh.cells))
        new_points = NewPoints(mesh, src, rebuilt) if mesh.point_origin is not None else None
        extra = src.extra_columns
        if extra is not None and new_points is not None:
            extra = new_points.data(extra)
        out_pts = pts if extra is None else np.hstack([pts, extra])
        cells, rows = _blocks(mesh, src, new_points, rebuilt)
        if new_points is not None:
            cells = [b if i in rows else new_points.block(b) for i, b in enumerate(cells)]
        cell_data = {  # as arrays (meshio's netgen reader gives lists)
            name: [
                np.asarray(a) if i not in rows else np.asarray(a)[rows[i]]
                for i, a in enumerate(arrays)
            ]  # fmt: skip
            for name, arrays in m.cell_data.items()
        }
        cell_sets = {
            name: [
                idx if i not in rows or idx is None else _remap_set(np.asarray(idx), rows[i])
                for i, idx in enumerate(parts)
            ]
            for name, parts in m.cell_sets.items()
            if not name.startswith("gmsh:")
        }
        point_data = {k: np.asarray(v) for k, v in m.point_data.items() if k != "gmsh:dim_tags"}
        point_sets = m.point_sets
        if new_points is not None:
            point_data = {k: new_points.data(v) for k, v in point_data.items()}
            point_sets = {k: new_points.point_set(v) for k, v in point_sets.items()}
        kw = {
            "point_data": point_data,
            "cell_data": cell_data,
            "field_data": {
                k: _field_value(v)
                for k, v in m.field_data.items()
                if fmt == "med" or not k.startswith("med:")
            },  # fmt: skip
            "point_sets": point_sets,
            "cell_sets": cell_sets,
        }
    if fmt == "su2" and mesh.dim == 2:  # SU2 knows a 2D mesh by NDIME= 2 alone
        out_pts = out_pts[:, :2]
    if fmt in NEEDS_3D_POINTS and out_pts.shape[1] == 2:
        out_pts = np.hstack([out_pts, np.zeros((len(out_pts), 1))])
    return meshio.Mesh(out_pts, cells, **kw), rows


def _field_value(v: object) -> object:
    """A field data value as writers expect it: meshio's netgen reader gives lists of
    numbers (the VTK writers need arrays); other lists (MED's names) stay lists."""
    if isinstance(v, list) and v and all(isinstance(x, (int, float, np.number)) for x in v):
        return np.asarray(v)
    return v


def _stored_cells(mesh: Mesh, src: Source) -> np.ndarray:
    """The mesh's cells in the orientation their source cells were stored in."""
    origin = np.arange(len(mesh.cells)) if mesh.origin is None else np.asarray(mesh.origin)
    out_cells = np.asarray(mesh.cells)
    if src.reversed is not None:
        out_cells = out_cells.copy()
        flip = src.reversed[origin]
        out_cells[flip, :2] = out_cells[flip, 1::-1]
    return out_cells


def _high_order_nodes(mesh: Mesh, src: Source, ho: highorder.HighOrder) -> highorder.Rebuilt:
    """The higher-order nodes of an adapted mesh of a higher-order source (``ho``, its
    ``high_order``)."""
    origin = np.arange(len(mesh.cells)) if mesh.origin is None else np.asarray(mesh.origin)
    d = mesh.dim
    src_points = np.asarray(src.meshio_mesh.points, dtype=np.float64)[:, :d]
    return highorder.rebuild(ho, src_points, source_cells(src, d),
                             np.asarray(mesh.points), _stored_cells(mesh, src), origin,
                             np.asarray(mesh.point_origin))  # fmt: skip


def _blocks(
    mesh: Mesh, src: Source, new_points: NewPoints | None,
    rebuilt: highorder.Rebuilt | None = None,
) -> tuple[list, dict[int, np.ndarray]]:  # fmt: skip
    """The output's cell blocks, and for each changed block the source row of each of its
    cells: a cell goes to the block of the source cell it comes from (``Mesh.origin``),
    in the orientation that cell was stored in. Element blocks that an operation edited
    (boundary transitions, splits and collapses) are rebuilt the same way: line and face
    elements from ``Mesh.constrained`` and ``Mesh.constrained_origin``, the line elements
    of a tetrahedral mesh from ``Mesh.line_elements``; the rows of such a block that were
    no constrained facet stay as they were (renumbered by ``new_points``)."""
    m = src.meshio_mesh
    origin = np.arange(len(mesh.cells)) if mesh.origin is None else np.asarray(mesh.origin)
    out_cells = _stored_cells(mesh, src)
    edited = {}  # block -> (element rows read, current elements, their source rows)
    for read, now, now_rows in (
        (src.facet_rows, mesh.constrained, mesh.constrained_origin),
        (src.line_rows, mesh.line_elements, mesh.line_elements_origin),
    ):
        if read is None or now_rows is None:
            continue
        lr = read[np.asarray(now_rows)]
        for i in np.unique(read[:, 0][read[:, 0] >= 0]).tolist():
            sel = np.flatnonzero(lr[:, 0] == i)
            edited[i] = (read[read[:, 0] == i, 1], np.asarray(now)[sel], lr[sel, 1])
    cells, rows = [], {}
    for i, b in enumerate(m.cells):
        dtype = np.asarray(b.data).dtype
        dtype = dtype if np.issubdtype(dtype, np.integer) else np.dtype(np.int64)
        if i in edited:
            read_rows, data, r = edited[i]
            data = np.asarray(data).reshape(len(r), -1)
            width = np.asarray(b.data).shape[1]
            if rebuilt is not None and width > data.shape[1]:  # line3, triangle6...
                data = np.c_[data, _element_nodes(rebuilt, src, i, data)]
            other = np.setdiff1d(np.arange(len(b.data)), read_rows)
            if len(other):  # rows of the block that were never facets: as they were
                keep = _connectivity(b)[other]
                if new_points is not None:
                    keep = new_points.renumbered(keep, b.type)
                data = np.vstack([data, keep])
                r = np.concatenate([r, other])
            order = np.argsort(r, kind="stable")
            rows[i] = r[order]
            cells.append(meshio.CellBlock(b.type, data[order].astype(dtype)))
            continue
        if i not in src.blocks:
            cells.append(b)
            continue
        lo = src.offsets[src.blocks.index(i)]
        sel = np.flatnonzero((origin >= lo) & (origin < lo + len(b.data)))
        rows[i] = origin[sel] - lo
        # every cell in this block (one block of simplices): no copy of the connectivity
        data = out_cells if len(sel) == len(out_cells) else out_cells[sel]
        if rebuilt is not None:  # adapted: the new cells' own nodes
            w = np.asarray(b.data).shape[1] - mesh.dim - 1
            data = np.c_[out_cells[sel], rebuilt.nodes[sel, :w]]
        elif src.high_order is not None:  # connectivity kept: the stored rows as they were
            data = np.asarray(b.data)[rows[i]]
        cells.append(meshio.CellBlock(b.type, np.asarray(data).astype(dtype, copy=False)))
    return cells, rows


def _connectivity(b: meshio.CellBlock) -> np.ndarray:
    """A source block's node indices as int64 (whole numbers, as the reader made them)."""
    a = integer_array(b.data)
    if a is None:
        raise OutputError(f"the {b.type} cells of the source have node indices that are not "
                          "whole numbers")  # fmt: skip
    return a


def _element_nodes(rebuilt: highorder.Rebuilt, src: Source, block: int,
                   vertices: np.ndarray) -> np.ndarray:  # fmt: skip
    """The other nodes of rebuilt higher-order line or face elements (``vertices`` (R, c)
    in the output's numbering): the cells' nodes at the element type's lattice points,
    read off the source block's first element."""
    b = src.meshio_mesh.cells[block]
    first = _connectivity(b)[0]
    c = vertices.shape[1]
    alpha, order = highorder.element_lattice(np.asarray(src.meshio_mesh.points, float)[first], c)
    out = np.stack([rebuilt.find(vertices, np.broadcast_to(a, vertices.shape), order)
                    for a in alpha], axis=1)  # fmt: skip
    if (out < 0).any():
        raise OutputError(f"a {b.type} element of the adapted mesh has no cell with its nodes")
    return out


def _remap_set(idx: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """A cell set's indices into a block after the block's cells became ``rows``."""
    if idx.dtype == bool:
        idx = np.flatnonzero(idx)
    return np.flatnonzero(np.isin(rows, idx)).astype(idx.dtype if idx.size else np.int64)


def write(mesh: Mesh, path: str | os.PathLike[str], file_format: str | None = None) -> list[str]:
    """Write ``mesh`` atomically (a temporary directory beside ``path``, then a rename).

    The format follows the suffix (``.msh``: gmsh, see ``output_format``) unless
    ``file_format`` names a meshio format. A failure leaves no file behind and an
    existing file at ``path`` untouched. Returns notes on what the format could not hold
    (one line each). Raises OutputError.
    """
    p = Path(path)
    src: Source | None = mesh.source if isinstance(mesh.source, Source) else None
    fmt = file_format or output_format(p, src)
    check_parent(p)
    if p.is_dir():
        raise OutputError(f"cannot write '{p}': it is a directory")
    m, rows = _to_meshio(mesh, fmt)
    notes: list[str] = []
    if fmt == "gmsh":
        if src is not None and src.gmsh is not None:
            # the input's version, encoding, physical names and entities
            renodes = mesh.point_origin is not None
            g = msh.with_new_nodes(src.gmsh, len(m.points)) if renodes else src.gmsh
            blocks = _gmsh_blocks(g, m, rows, renodes)
            msh.place_nodes(g, blocks)
            fresh = _gmsh_data(src.gmsh, g, m, blocks)
        else:
            try:
                g = gmsh_from_meshio(m)
            except MeshError as exc:
                raise OutputError(f"cannot write '{p}': {exc}") from None
            blocks, fresh = g.blocks, {}
        dropped: list[str] = []

        def writer(tmp: Path) -> None:
            points = np.asarray(m.points, dtype=float)
            dropped.extend(msh.write(tmp, g, points, blocks, fresh))

        write_atomic(p, writer)
        if dropped:
            notes.append(f"the gmsh sections {', '.join(dropped)} no longer fit the changed "
                         "nodes or elements and were left out")  # fmt: skip
        return notes
    if fmt == "su2":
        m = _su2_cells(m)
    if fmt in ("vtu", "vtk"):
        m = _without_empty_blocks(m)
    known = {b.type for b in m.cells}

    medit, dropped = _medit_out(mesh, src, p)
    if dropped:
        notes.append(f"the Medit sections {', '.join(dropped)} no longer fit the changed "
                     "cells and were left out")  # fmt: skip

    def write_meshio(tmp: Path) -> None:
        try:
            meshio.write(tmp, m, file_format=fmt)
            if medit:
                text = tmp.read_text()
                end = text.rstrip().rfind("End")
                tmp.write_text(text[:end] + medit + text[end:])
        except KeyError as exc:  # meshio's writers look cell types up in their tables
            if exc.args and exc.args[0] in known:
                raise OutputError(
                    f"cannot write '{p}': the {fmt} format cannot hold {exc.args[0]} cells"
                ) from None
            raise

    write_atomic(p, write_meshio)
    return notes


def _medit_out(mesh: Mesh, src: Source | None, p: Path) -> tuple[str, list[str]]:
    """The Medit sections of the input to write into an ASCII Medit output, and those
    that no longer fit (edges or cells renumbered by transitions or flips)."""
    if src is None or not src.medit or format_suffix(p).lower() != ".mesh":
        return "", []
    fits = {
        "vertex": mesh.point_origin is None,
        "edge": mesh.constrained_origin is None and mesh.point_origin is None,
        "cell": mesh.origin is None,
    }
    text, dropped = [], []
    for kind, names in MEDIT_KEPT.items():
        for name in names:
            if name not in src.medit:
                continue
            if not fits[kind]:
                dropped.append(name)
                continue
            ids = src.medit[name]
            text.append(f"\n{name}\n{len(ids)}\n" + "".join(f"{i}\n" for i in ids))
    return "".join(text) + ("\n" if text else ""), dropped


def _without_empty_blocks(m: meshio.Mesh) -> meshio.Mesh:
    """``m`` without its cell blocks that hold no cell, for the VTK formats: they store
    one list of cells with a type each, so an empty block is not in the file anyway, and
    meshio's VTK writers fail on one."""
    keep = [i for i, b in enumerate(m.cells) if len(b.data)]
    if len(keep) == len(m.cells):
        return m
    return meshio.Mesh(
        m.points,
        [m.cells[i] for i in keep],
        point_data=m.point_data,
        cell_data={k: [v[i] for i in keep] for k, v in m.cell_data.items()},
        field_data=m.field_data,
        point_sets=m.point_sets,
        cell_sets={k: [v[i] for i in keep] for k, v in m.cell_sets.items()},
    )


def _su2_cells(m: meshio.Mesh) -> meshio.Mesh:
    """meshio 5.3's SU2 writer unpacks each cell block as (type, data) when it writes the
    boundary markers, which its CellBlock no longer allows: give it blocks that do."""

    class Unpackable(meshio.CellBlock):
        def __iter__(self) -> Iterator[object]:
            return iter((self.type, self.data))

    try:
        m.cells = [Unpackable(b.type, b.data) for b in m.cells]
    except (TypeError, AttributeError):  # another meshio: write as it is
        pass
    return m


def _gmsh_data(
    read: msh.MshFile, g: msh.MshFile, m: meshio.Mesh, blocks: list[msh.Block]
) -> dict[tuple[str, str], msh.DataSection]:
    """The input's $NodeData and $ElementData fields at the output's nodes and elements
    (from ``m``'s point and cell data: interpolated at new points, by parent for new
    cells), for ``msh.write`` to put in place of sections that no longer fit."""
    out = {}
    for ds in msh.data_sections(read):
        if ds.kind == "NodeData" and ds.name in m.point_data:
            tags, values = g.node_tags, np.asarray(m.point_data[ds.name], dtype=float)
        elif ds.kind == "ElementData" and ds.name in m.cell_data:
            tags = np.concatenate([b.tags for b in blocks])
            values = np.concatenate([np.asarray(v, dtype=float) for v in m.cell_data[ds.name]])
        else:
            continue
        values = values.reshape(len(tags), -1)
        has = ~np.isnan(values).all(axis=1)  # where the input's field had no value
        out[(ds.kind, ds.name)] = msh.DataSection(ds.kind, ds.name, tags[has], values[has],
                                                  ds.step, ds.time)  # fmt: skip
    return out


def _gmsh_blocks(
    g: msh.MshFile, m: meshio.Mesh, rows: dict[int, np.ndarray], renodes: bool = False
) -> list[msh.Block]:
    """The gmsh file's element blocks with the output's connectivity: element tags kept
    for cells that stay (the first cell made from an input cell keeps its tag), new ones
    (above the file's largest) for added cells; with ``renodes`` (adaptation made new
    nodes) every block takes its nodes from ``m`` and the elements are numbered 1..M in
    file order, as gmsh numbers a new mesh."""
    out = []
    top = max((int(b.tags.max()) for b in g.blocks if len(b.tags)), default=0)
    for i, (b, cb) in enumerate(zip(g.blocks, m.cells)):
        data = np.asarray(cb.data)
        name = msh.TYPES[b.gtype][0]
        nodes = data[:, msh.TO_GMSH[name]] if name in msh.TO_GMSH else data
        if i not in rows:
            if renodes:
                b = msh.Block(b.dim, b.entity, b.gtype, b.tags, nodes.astype(np.int64), b.extra)
            out.append(b)
            continue
        r = rows[i]
        first = np.zeros(len(r), dtype=bool)
        first[np.unique(r, return_index=True)[1]] = True
        tags = b.tags[r].copy()
        new = np.flatnonzero(~first)
        tags[new] = top + 1 + np.arange(len(new))
        top += len(new)
        extra = None if b.extra is None else b.extra[r]
        out.append(msh.Block(b.dim, b.entity, b.gtype, tags, nodes.astype(np.int64), extra))
    if renodes:
        start = np.cumsum([0] + [len(b.tags) for b in out])
        out = [msh.Block(b.dim, b.entity, b.gtype, np.arange(start[i] + 1, start[i + 1] + 1),
                         b.nodes, b.extra) for i, b in enumerate(out)]  # fmt: skip
    return out
