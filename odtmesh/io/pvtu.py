"""Pieces of a partitioned mesh and ParaView's ``.pvtu`` files.

A *piece* is a meshio mesh holding some of a mesh's cells (of every block) and the
points they use, with three arrays that tie it to the whole:

- point data ``GlobalPointIds`` (int64): the point's index in the whole mesh;
- point data ``PointOwner`` (int32): the lowest piece holding the point (ParaView's
  convention for shared points: each is counted once, by its owner);
- cell data ``GlobalCellIds`` (int64): the cell's index in the whole mesh, counted over
  all its cell blocks in order.

On disk a partitioned mesh is ParaView's parallel unstructured grid: ``OUT.pvtu``, an
index naming the pieces ``OUT/OUT_<k>.vtu`` (relative paths), written pieces first and
the index last, each atomically. The pieces hold their arrays as raw appended binary
data (``rawvtu``: read and written array by array, where meshio's base64 text costs
about five times the arrays); pieces of other layouts are read by meshio. The field
data of the input (gmsh's physical names), which the VTU format has no place for, is
kept in the index as an XML comment ``<!-- odtmesh:field_data {...} -->`` (JSON), which
ParaView ignores.
"""

from __future__ import annotations

import json
import re
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import meshio
import numpy as np

from odtmesh.errors import MeshError, OutputError
from odtmesh.io import rawvtu
from odtmesh.io.atomic import check_parent, move_into_place, temporary_directory, write_atomic

GLOBAL_POINT = "GlobalPointIds"
GLOBAL_CELL = "GlobalCellIds"
OWNER = "PointOwner"
#: the arrays a piece carries for the partition (dropped by ``merge``)
BOOKKEEPING = (GLOBAL_POINT, GLOBAL_CELL, OWNER)
_FIELD_DATA = re.compile(r"<!--\s*odtmesh:field_data\s+(.*?)\s*-->", re.S)


def join(pieces: Sequence[meshio.Mesh], minimum: Sequence[str] = ()) -> meshio.Mesh:
    """One meshio mesh of pieces, their shared points (equal ``GlobalPointIds``) once,
    taken from the first piece that has them (the point data named in ``minimum``: the
    smallest value of all), points in global order, blocks by cell type, cells in global
    order (``GlobalCellIds``); the point data and cell data all pieces have.

    Each array of the result is filled in place from the pieces' arrays (later pieces
    first, so that the first piece's values of a shared point stay), so that joining
    costs little more than the result itself: this is the peak of a rank's memory
    after a band stage."""
    pieces = [p for p in pieces if len(p.points)]
    if not pieces:
        raise MeshError("no piece holds any point")
    gids = [np.asarray(p.point_data[GLOBAL_POINT], dtype=np.int64) for p in pieces]
    uniq = np.unique(np.concatenate(gids) if len(gids) > 1 else gids[0])
    # where each piece's points go in the result
    pos = [np.searchsorted(uniq, g) for g in gids]
    del gids
    width = max(np.asarray(p.points).shape[1] for p in pieces)
    pts = np.zeros((len(uniq), width))
    for p, at in zip(pieces[::-1], pos[::-1]):
        a = np.asarray(p.points)
        pts[at, : a.shape[1]] = a
        if a.shape[1] < width:
            pts[at, a.shape[1] :] = 0.0
    names = set.intersection(*[set(p.point_data) for p in pieces])
    point_data = {}
    for name in sorted(names):
        vs = [np.asarray(p.point_data[name]) for p in pieces]
        v = np.empty((len(uniq),) + vs[0].shape[1:], dtype=np.result_type(*vs))
        for a, at in zip(vs[::-1], pos[::-1]):
            v[at] = a
        if name in minimum:
            for a, at in zip(vs, pos):
                np.minimum.at(v, at, a)
        point_data[name] = v
    cnames = sorted(set.intersection(*[set(p.cell_data) for p in pieces]))
    by_type: dict[str, list] = {}
    for k, p in enumerate(pieces):
        for i, b in enumerate(p.cells):
            by_type.setdefault(b.type, []).append((k, i))
    cells: list[meshio.CellBlock] = []
    cell_data: dict[str, list[np.ndarray]] = {name: [] for name in cnames}
    for t, parts in by_type.items():
        blocks = [np.asarray(pieces[k].cells[i].data) for k, i in parts]
        rows = [[np.asarray(pieces[k].cell_data[name][i]) for k, i in parts] for name in cnames]
        total = sum(len(b) for b in blocks)
        if GLOBAL_CELL in cnames:
            gc = np.concatenate(rows[cnames.index(GLOBAL_CELL)])
            dest = np.empty(total, dtype=np.int64)  # each row's place in the result
            dest[np.argsort(gc, kind="stable")] = np.arange(total)
            del gc
        else:
            dest = np.arange(total)
        data = np.empty((total,) + blocks[0].shape[1:], dtype=np.int64)
        start = 0
        for (k, _), b in zip(parts, blocks):
            for lo in range(0, len(b), _CHUNK):  # bounded temporaries
                hi = min(lo + _CHUNK, len(b))
                data[dest[start + lo : start + hi]] = pos[k][b[lo:hi]]
            start += len(b)
        cells.append(meshio.CellBlock(t, data))
        for name, arrays in zip(cnames, rows):
            v = np.empty((total,) + arrays[0].shape[1:], dtype=np.result_type(*arrays))
            start = 0
            for a in arrays:
                v[dest[start : start + len(a)]] = a
                start += len(a)
            cell_data[name].append(v)
    return meshio.Mesh(
        pts,
        cells,
        point_data=point_data,
        cell_data=cell_data,
        field_data=dict(pieces[0].field_data),
    )


#: rows of cells renumbered at once by ``join``
_CHUNK = 1 << 18


def empty_like(m: meshio.Mesh) -> meshio.Mesh:
    """A piece with no points and no cells, with ``m``'s point data names."""
    pts = np.zeros((0, np.asarray(m.points).shape[1]))
    point_data = {k: np.asarray(v)[:0] for k, v in m.point_data.items()}
    return meshio.Mesh(pts, [], point_data=point_data)


def _columns(a: np.ndarray, width: int) -> np.ndarray:
    return a if a.shape[1] == width else np.hstack([a, np.zeros((len(a), width - a.shape[1]))])


def without_bookkeeping(m: meshio.Mesh) -> meshio.Mesh:
    """``m`` without the partition's arrays (global ids, owners)."""
    return meshio.Mesh(
        m.points,
        m.cells,
        point_data={k: v for k, v in m.point_data.items() if k not in BOOKKEEPING},
        cell_data={k: v for k, v in m.cell_data.items() if k not in BOOKKEEPING},
        field_data=m.field_data,
    )


# --- .pvtu files -----------------------------------------------------------------------


def piece_paths(index: Path, count: int) -> list[Path]:
    """Where the pieces of ``index`` (OUT.pvtu) go: OUT/OUT_<k>.vtu."""
    stem = index.stem
    return [index.parent / stem / f"{stem}_{k}.vtu" for k in range(count)]


def _vtk_type(a: np.ndarray) -> str:
    t = rawvtu.VTK_TYPES.get(np.asarray(a).dtype)
    if t is None:
        raise OutputError(f"the VTU format has no type for {np.asarray(a).dtype} data")
    return t


def _components(a: np.ndarray) -> int:
    a = np.asarray(a)
    return int(np.prod(a.shape[1:])) if a.ndim > 1 else 1


def index_text(piece: meshio.Mesh, sources: Sequence[str], field_data: dict | None) -> str:
    """The XML of a .pvtu index for pieces laid out like ``piece``."""

    def arrays(data: dict) -> str:
        return "".join(
            f'      <PDataArray type="{_vtk_type(v)}" Name="{rawvtu.xml_attr(k)}" '
            f'NumberOfComponents="{_components(v)}"/>\n'
            for k, v in data.items()
        )

    cell_data = {k: v[0] for k, v in piece.cell_data.items() if len(v)}
    point_type = _vtk_type(np.asarray(piece.points))
    comment = ""
    if field_data:
        plain = {k: np.asarray(v).tolist() for k, v in field_data.items()}
        comment = f"<!-- odtmesh:field_data {json.dumps(plain)} -->\n"
    pieces = "".join(f'    <Piece Source="{rawvtu.xml_attr(s)}"/>\n' for s in sources)
    return (
        '<?xml version="1.0"?>\n'
        f"{comment}"
        '<VTKFile type="PUnstructuredGrid" version="0.1" byte_order="LittleEndian">\n'
        '  <PUnstructuredGrid GhostLevel="0">\n'
        f"    <PPointData>\n{arrays(piece.point_data)}    </PPointData>\n"
        f"    <PCellData>\n{arrays(cell_data)}    </PCellData>\n"
        "    <PPoints>\n"
        f'      <PDataArray type="{point_type}" NumberOfComponents="3"/>\n'
        "    </PPoints>\n"
        f"{pieces}"
        "  </PUnstructuredGrid>\n"
        "</VTKFile>\n"
    )


def write_piece(piece: meshio.Mesh, path: Path) -> None:
    """Write one piece as VTU, atomically (points padded to 3D as VTK wants): raw
    appended data where ``rawvtu`` takes the piece, else meshio's base64, uncompressed
    (zlib took a sixth of a run at 10^6 vertices)."""
    out = meshio.Mesh(piece.points, piece.cells, point_data=piece.point_data,
                      cell_data=piece.cell_data)  # fmt: skip

    def by_meshio(tmp: Path) -> None:
        pts = np.asarray(piece.points, dtype=np.float64)
        padded = meshio.Mesh(_columns(pts, 3), out.cells, out.point_data, out.cell_data)
        meshio.vtu.write(tmp, padded, compression=None)

    def by_either(tmp: Path) -> None:
        if not rawvtu.write(tmp, out):
            by_meshio(tmp)

    write_atomic(path, by_either)


class PieceWriter:
    """Writes the pieces of one .pvtu into a temporary directory beside it, then puts
    them in place and the index last (``commit``); ``discard`` leaves nothing."""

    def __init__(self, index: Path, count: int, tmp: Path | None = None) -> None:
        self.index = index
        self.count = count
        check_parent(index)
        self.tmp = temporary_directory(index) if tmp is None else tmp

    def write(self, k: int, piece: meshio.Mesh) -> None:
        write_piece(piece, self.tmp / piece_paths(self.index, self.count)[k].name)

    def commit(self, layout: meshio.Mesh, field_data: dict | None) -> None:
        """Move the pieces into OUT/ (pieces of an earlier write beyond ``count`` are
        removed) and write the index."""
        final = piece_paths(self.index, self.count)
        folder = final[0].parent
        if folder.exists() and not folder.is_dir():
            raise OutputError(f"cannot write '{self.index}': '{folder}' is not a directory")
        folder.mkdir(exist_ok=True)
        for p in final:
            if not (self.tmp / p.name).is_file():
                raise OutputError(f"cannot write '{self.index}': piece '{p.name}' is missing")
        move_into_place([self.tmp / p.name for p in final], folder)
        sources = [f"{folder.name}/{p.name}" for p in final]
        write_atomic(self.index, None, index_text(layout, sources, field_data))
        stale = re.compile(re.escape(self.index.stem) + r"_(\d+)\.vtu")
        for f in folder.iterdir():
            hit = stale.fullmatch(f.name)
            if hit and int(hit.group(1)) >= self.count:
                f.unlink()
        self.discard()

    def discard(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


def write_pvtu(pieces: Sequence[meshio.Mesh], index: Path, field_data: dict | None = None) -> None:
    """Write ``pieces`` as ``index`` (.pvtu) and its pieces; nothing is left on failure."""
    w = PieceWriter(index, len(pieces))
    try:
        for k, p in enumerate(pieces):
            w.write(k, p)
        w.commit(pieces[0], field_data)
    finally:
        w.discard()


def read_index(index: Path) -> tuple[list[Path], dict]:
    """The piece files a .pvtu names, and the field data it keeps."""
    try:
        text = index.read_text()
    except FileNotFoundError:
        raise MeshError(f"'{index}' does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MeshError(f"cannot read '{index}': {getattr(exc, 'strerror', None) or exc}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise MeshError(f"'{index}' is not a valid .pvtu file: {exc}") from None
    grid = root.find("PUnstructuredGrid")
    if root.tag != "VTKFile" or root.get("type") != "PUnstructuredGrid" or grid is None:
        raise MeshError(f"'{index}' is not a parallel unstructured grid (.pvtu) file")
    sources = [p.get("Source") or "" for p in grid.findall("Piece")]
    if not sources or any(not s for s in sources):
        raise MeshError(f"'{index}' names no pieces")
    base = index.parent
    field_data = {}
    hit = _FIELD_DATA.search(text)
    if hit:
        try:
            field_data = {k: np.asarray(v) for k, v in json.loads(hit.group(1)).items()}
        except (ValueError, AttributeError):
            raise MeshError(f"'{index}': the odtmesh:field_data comment is not JSON") from None
    return [base / s for s in sources], field_data


def read_piece(path: Path, k: int, count: int) -> meshio.Mesh:
    """Read piece k of ``count``; a MeshError names it when it is missing or corrupt."""
    what = f"piece {k + 1} of {count} ('{path}')"
    if not path.is_file():
        raise MeshError(f"{what} does not exist")
    from odtmesh.io.load import read_meshio, read_raw_vtu

    with open(path, "rb") as fh:
        head = fh.read(4096)
    if re.search(rb'<Piece\s+NumberOfPoints="0"\s+NumberOfCells="0"', head):
        # a rank whose cells all went to others: meshio cannot read it back
        return meshio.Mesh(np.zeros((0, 3)), [], point_data={GLOBAL_POINT: np.zeros(0, np.int64)})
    try:
        m = read_raw_vtu(path)
        if m is None:
            m = read_meshio(path, "vtu")
    except MeshError as exc:
        raise MeshError(f"{what} cannot be read: {str(exc).split(': ', 1)[-1]}") from None
    if GLOBAL_POINT not in m.point_data:
        raise MeshError(
            f"{what} has no {GLOBAL_POINT} point data (write it with odtmesh partition)"
        )
    if len(m.points) and not np.issubdtype(
        np.asarray(m.point_data[GLOBAL_POINT]).dtype, np.integer
    ):
        raise MeshError(f"{what}: {GLOBAL_POINT} are not integers")
    return m


def read_pvtu(index: Path) -> tuple[meshio.Mesh, dict]:
    """The whole mesh of a .pvtu (its pieces joined) and its field data."""
    paths, field_data = read_index(index)
    pieces = [read_piece(p, k, len(paths)) for k, p in enumerate(paths)]
    m = join(pieces)
    m.field_data = field_data
    return m, field_data
