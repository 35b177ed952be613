"""VTU files with their arrays as raw appended binary data, read and written array by
array.

meshio writes a VTU file by building its whole XML text in memory (base64 text is 4/3
of the data) and reads one by parsing all of it, so a piece of a partitioned mesh costs
about five times its arrays at its read and again at its write. That is the peak of a
rank's memory on small pieces. Here the XML header is small, and each array goes
straight between the file and its numpy array: VTK's "appended" layout with
``encoding="raw"`` (every array a block of its byte count, UInt64, then its bytes,
after the ``_`` that opens ``<AppendedData>``), which VTK, ParaView and meshio read.

``write`` takes what meshio's writer would write the same way (cells of fixed node
counts, numeric arrays of one or two dimensions, no sets or field data) and returns
False for anything else; ``read`` reads what ``write`` writes, and any VTU file of that
layout, and returns None for other VTU files. The caller then uses meshio. The meshes
they give are those meshio gives for the same file.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
from meshio._vtk_common import (
    meshio_to_vtk_order,
    meshio_to_vtk_type,
    num_nodes_per_cell,
    vtk_to_meshio_order,
    vtk_to_meshio_type,
)

from odtmesh.errors import MeshError

#: VTK's type names of the numpy types (those meshio writes)
VTK_TYPES: dict[np.dtype, str] = {
    np.dtype(np.int8): "Int8",
    np.dtype(np.int16): "Int16",
    np.dtype(np.int32): "Int32",
    np.dtype(np.int64): "Int64",
    np.dtype(np.uint8): "UInt8",
    np.dtype(np.uint16): "UInt16",
    np.dtype(np.uint32): "UInt32",
    np.dtype(np.uint64): "UInt64",
    np.dtype(np.float32): "Float32",
    np.dtype(np.float64): "Float64",
}
_NUMPY_TYPES = {v: k for k, v in VTK_TYPES.items()}
#: how far into a file its header (everything before the appended data) may reach
_HEADER_LIMIT = 1 << 24


def xml_attr(s: str) -> str:
    """``s`` escaped for an XML attribute in double quotes."""
    return s.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace(">", "&gt;")


def _writable(m: meshio.Mesh) -> bool:
    if sys.byteorder != "little" or not m.cells or m.point_sets or m.cell_sets or m.field_data:
        return False
    for block in m.cells:
        if block.type not in num_nodes_per_cell or block.type not in meshio_to_vtk_type:
            return False
        d = block.data
        if not isinstance(d, np.ndarray) or d.ndim != 2 or d.dtype.kind not in "iu":
            return False
        if d.shape[1] != num_nodes_per_cell[block.type]:
            return False
    arrays = list(m.point_data.values()) + [a for v in m.cell_data.values() for a in v]
    return all(
        isinstance(a, np.ndarray) and a.ndim in (1, 2) and a.dtype in VTK_TYPES for a in arrays
    )


def write(path: Path, m: meshio.Mesh) -> bool:
    """Write ``m`` to ``path`` as a raw appended VTU file (points padded to 3D); False,
    writing nothing, if ``m`` has what this writer leaves to meshio (see the module)."""
    if not _writable(m):
        return False
    pts = np.asarray(m.points, dtype=np.float64)
    if pts.shape[1] < 3:
        pts = np.hstack([pts, np.zeros((len(pts), 3 - pts.shape[1]))])
    ncells = sum(len(b.data) for b in m.cells)
    blocks = []
    for b in m.cells:
        order = meshio_to_vtk_order(b.type)
        blocks.append(b.data if order is None else b.data[:, order])
    end = np.cumsum([0] + [b.size for b in blocks])
    offsets = [end[k] + b.shape[1] * np.arange(1, len(b) + 1) for k, b in enumerate(blocks)]
    types = [np.full(len(b.data), meshio_to_vtk_type[b.type], dtype=np.uint8) for b in m.cells]
    # each array in the order of the header: (name, parts written one after another)
    point_data = [(k, [np.asarray(v)]) for k, v in m.point_data.items()]
    cell_data = [(k, [np.asarray(x) for x in v]) for k, v in m.cell_data.items()]
    cells = [("connectivity", [b.ravel() for b in blocks]), ("offsets", offsets), ("types", types)]
    arrays = point_data + cell_data + [("Points", [pts])] + cells
    dtypes = [np.result_type(*parts) for _, parts in arrays]
    sizes = [sum(a.size for a in parts) * t.itemsize for (_, parts), t in zip(arrays, dtypes)]
    at = 0
    lines = []
    for (name, parts), dtype, nbytes in zip(arrays, dtypes, sizes):
        comp = f' NumberOfComponents="{parts[0].shape[1]}"' if parts[0].ndim == 2 else ""
        lines.append(
            f'        <DataArray type="{VTK_TYPES[dtype]}" Name="{xml_attr(name)}"{comp} '
            f'format="appended" offset="{at}"/>\n'
        )
        at += 8 + nbytes
    npd, ncd = len(point_data), len(cell_data)
    header = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
        'header_type="UInt64">\n'
        "  <UnstructuredGrid>\n"
        f'    <Piece NumberOfPoints="{len(pts)}" NumberOfCells="{ncells}">\n'
        + ("      <PointData>\n" + "".join(lines[:npd]) + "      </PointData>\n" if npd else "")
        + ("      <CellData>\n" + "".join(lines[npd:npd + ncd]) + "      </CellData>\n"
           if ncd else "")
        + "      <Points>\n" + lines[npd + ncd] + "      </Points>\n"
        + "      <Cells>\n" + "".join(lines[npd + ncd + 1:]) + "      </Cells>\n"
        "    </Piece>\n"
        "  </UnstructuredGrid>\n"
        '  <AppendedData encoding="raw">\n   _'
    )  # fmt: skip
    with open(path, "wb") as fh:
        fh.write(header.encode())
        for (_, parts), dtype, nbytes in zip(arrays, dtypes, sizes):
            fh.write(np.uint64(nbytes).tobytes())
            for a in parts:
                _dump(fh, a.astype(dtype, copy=False))
        fh.write(b"\n  </AppendedData>\n</VTKFile>\n")
    return True


def _dump(fh, a: np.ndarray) -> None:
    fh.write(np.ascontiguousarray(a).data.cast("B"))


def _header(fh) -> tuple[bytes, int] | None:
    """The file's text before ``<AppendedData``, and where its data starts (after the
    ``_``); None if the file has no raw appended data there."""
    head = b""
    while b"<AppendedData" not in head:
        chunk = fh.read(1 << 16)
        if not chunk or len(head) > _HEADER_LIMIT:
            return None
        head += chunk
    start = head.index(b"<AppendedData")
    close = head.find(b">", start)
    while close < 0 or head.find(b"_", close) < 0:
        chunk = fh.read(1 << 12)
        if not chunk or len(head) > _HEADER_LIMIT:
            return None
        head += chunk
        close = head.find(b">", start)
    tag = head[start : close + 1]
    if b'encoding="raw"' not in tag:
        return None
    underscore = head.index(b"_", close)
    if head[close + 1 : underscore].strip():
        return None
    return head[:start], underscore + 1


def read(path: Path) -> meshio.Mesh | None:
    """The mesh of a raw appended VTU file; None if the file is not of that layout (see
    the module). A MeshError if it is, but its data are cut short or do not fit."""
    with open(path, "rb") as fh:
        found = _header(fh)
        if found is None:
            return None
        text, base = found
        try:
            root = ET.fromstring(text + b"</VTKFile>")
        except ET.ParseError:
            return None
        grid = root.find("UnstructuredGrid")
        pieces = grid.findall("Piece") if grid is not None else []
        if (
            root.tag != "VTKFile"
            or root.get("type") != "UnstructuredGrid"
            or root.get("compressor")
            or root.get("byte_order", "LittleEndian") != "LittleEndian"
            or grid is None
            or len(pieces) != 1
            or root.find("FieldData") is not None
            or grid.find("FieldData") is not None
        ):
            return None
        piece = pieces[0]
        every = piece.findall(".//DataArray")
        if any(a.get("format") != "appended" or a.get("type") not in _NUMPY_TYPES for a in every):
            return None
        size = np.dtype(np.uint64 if root.get("header_type") == "UInt64" else np.uint32)
        end = fh.seek(0, 2)  # no array may claim more bytes than the file has

        def data(a: ET.Element) -> np.ndarray:
            dtype = _NUMPY_TYPES[a.get("type", "")]
            try:
                fh.seek(base + int(a.get("offset", "")))
            except ValueError:
                raise MeshError(f"array '{a.get('Name')}' has no offset") from None
            n = np.fromfile(fh, size, 1)
            if len(n) != 1 or int(n[0]) % dtype.itemsize or fh.tell() + int(n[0]) > end:
                raise MeshError(f"array '{a.get('Name')}' is cut short")
            count = int(n[0]) // dtype.itemsize
            out = np.fromfile(fh, dtype, count)
            if len(out) != count:
                raise MeshError(f"array '{a.get('Name')}' is cut short")
            nc = a.get("NumberOfComponents")
            if nc is not None:
                if int(nc) < 1 or out.size % int(nc):
                    raise MeshError(f"array '{a.get('Name')}' does not fit its components")
                out = out.reshape(-1, int(nc))
            return out

        npts = int(piece.get("NumberOfPoints", "0"))
        ncells = int(piece.get("NumberOfCells", "0"))
        pts_el = piece.find("Points/DataArray")
        cells_el = {a.get("Name"): a for a in piece.findall("Cells/DataArray")}
        if pts_el is None or set(cells_el) != {"connectivity", "offsets", "types"}:
            return None
        points = data(pts_el)
        if points.size != 3 * npts:
            raise MeshError(f"{points.size // 3} points, not {npts}")
        points = points.reshape(npts, 3)
        conn, offs, types = (data(cells_el[k]) for k in ("connectivity", "offsets", "types"))
        if len(offs) != ncells or len(types) != ncells:
            raise MeshError(f"the cell arrays do not hold {ncells} cells")
        point_data = {a.get("Name"): data(a) for a in piece.findall("PointData/DataArray")}
        cell_raw = {a.get("Name"): data(a) for a in piece.findall("CellData/DataArray")}
    if any(len(v) != npts for v in point_data.values()):
        raise MeshError("point data do not fit the points")
    if any(len(v) != ncells for v in cell_raw.values()):
        raise MeshError("cell data do not fit the cells")
    blocks = _blocks(conn, offs, types, npts)
    if blocks is None:
        return None
    cells: list[tuple[str, np.ndarray]] = []
    cell_data: dict[str | None, list[np.ndarray]] = {k: [] for k in cell_raw}
    for kind, lo, hi, d in blocks:
        cells.append((kind, d))
        for k, v in cell_raw.items():
            cell_data[k].append(v[lo:hi])
    return meshio.Mesh(points, cells, point_data=point_data, cell_data=cell_data)


def _blocks(
    conn: np.ndarray, offs: np.ndarray, types: np.ndarray, npts: int
) -> list[tuple[str, int, int, np.ndarray]] | None:
    """(meshio type, first cell, end, node array) for each run of one cell type, the
    node arrays views of ``conn`` where VTK's node order is meshio's; None if a run has
    a type of varying node count (meshio's reader handles those)."""
    out: list[tuple[str, int, int, np.ndarray]] = []
    if not len(types):
        return out
    breaks = np.flatnonzero(types[1:] != types[:-1]) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [len(types)]])
    for lo, hi in zip(starts.tolist(), ends.tolist()):
        kind = vtk_to_meshio_type.get(int(types[lo]))
        n = num_nodes_per_cell.get(kind)
        if n is None:
            return None
        first = int(offs[lo - 1]) if lo else 0
        if not np.array_equal(offs[lo:hi], first + n * np.arange(1, hi - lo + 1)):
            raise MeshError(f"the offsets of the {kind} cells do not fit their node count")
        if first + n * (hi - lo) > len(conn):
            raise MeshError("the connectivity is cut short")
        d = conn[first : first + n * (hi - lo)].reshape(hi - lo, n)
        if len(d) and (d.min() < 0 or d.max() >= npts):
            raise MeshError(f"a {kind} cell names a point that does not exist")
        order = vtk_to_meshio_order(int(types[lo]), dtype=d.dtype)
        out.append((kind, lo, hi, d if order is None else d[:, order]))
    return out
