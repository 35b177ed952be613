"""Reading and writing meshes through meshio, keeping everything odtmesh does not touch.

``read`` builds a :class:`~odtmesh.mesh.Mesh` of the simplex cells (triangles) and keeps
the meshio mesh it came from; ``write`` puts the smoothed points and cells back into it:
other cell blocks, unreferenced points, point data, cell data, field data and cell and
point sets are written as they were read. Points are never renumbered and a cell keeps
its row through flips, so per-cell data stays attached to its cell. Point data stays
attached to its vertex (it is the input's data at that vertex, not re-interpolated).

Writes are atomic: a temporary file in the target directory, then a rename.
"""

from __future__ import annotations

import contextlib
import io as _io
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import meshio
import numpy as np

from .errors import MeshError, OutputError
from .mesh import Mesh

#: cell types odtmesh smooths, by dimension
SIMPLEX = {2: "triangle", 3: "tetra"}
#: formats whose points must have three coordinates
NEEDS_3D_POINTS = {"gmsh", "gmsh22", "vtu", "vtk", "xdmf", "med", "exodus"}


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
    #: "gmsh22" or "gmsh" (4.1) and ascii/binary, when the input was a gmsh file
    gmsh_format: str | None = None
    gmsh_binary: bool = False
    #: (K, 2): for each row of Mesh.constrained as read, its line block and row there
    line_rows: np.ndarray | None = None


def _sniff_gmsh(path: Path) -> tuple[str, bool] | None:
    try:
        with open(path, "rb") as fh:
            head = fh.read(256)
    except OSError:
        return None
    if not head.startswith(b"$MeshFormat"):
        return None
    parts = head.split(b"\n", 2)[1].split() if b"\n" in head else []
    if not parts:
        return None
    version = parts[0].decode(errors="replace")
    binary = len(parts) > 1 and parts[1] == b"1"
    return ("gmsh22" if version.startswith("2") else "gmsh"), binary


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 300 else text[:297] + "..."


def _read_meshio(
    p: Path, file_format: str | None = None, gmsh: tuple[str, bool] | None = None
) -> meshio.Mesh:
    """meshio's reading of p, with one-line errors; ``gmsh`` is ``_sniff_gmsh(p)``."""
    if not p.exists():
        raise MeshError(f"cannot read '{p}': no such file")
    if p.is_dir():
        raise MeshError(f"cannot read '{p}': it is a directory")
    if not os.access(p, os.R_OK):
        raise MeshError(f"cannot read '{p}': permission denied")
    if p.stat().st_size == 0:
        raise MeshError(f"cannot read '{p}': the file is empty")
    fmt = file_format or ("gmsh" if gmsh else None)
    if fmt is None:
        try:
            meshio._helpers._filetypes_from_path(p)
        except meshio.ReadError:
            raise MeshError(
                f"cannot read '{p}': unknown mesh format '{''.join(p.suffixes) or p.name}'"
            ) from None
    said = _io.StringIO()
    try:
        with contextlib.redirect_stderr(said), contextlib.redirect_stdout(said):
            return meshio.read(p, file_format=fmt)
    except (Exception, SystemExit) as exc:  # meshio raises many kinds, and may sys.exit
        reason = _one_line(exc) if not isinstance(exc, SystemExit) else ""
        said_text = " ".join(said.getvalue().split()).removeprefix("Error: ")[:300]
        reason = reason or said_text or "not a valid mesh file"
        raise MeshError(f"cannot read '{p}': {reason}") from None


def read(path: str | os.PathLike[str], file_format: str | None = None) -> Mesh:
    """Read a triangle or tetrahedral mesh (any format meshio reads) as a :class:`Mesh`.

    Points may be 2D, or 3D with every triangle in one plane z = const (as gmsh writes
    2D meshes); the z column is kept and written back. Cells are reoriented
    counter-clockwise. A material label per cell is made from the integer cell data
    (e.g. ``gmsh:physical``), or from the cell block when there is none. Edges of line
    blocks are constrained (never flipped, treated like interfaces); vertices of other
    cell blocks (points, other cell types; in a tetrahedral mesh its lines, and its
    triangles that are not faces of its tetrahedra) are pinned. In a tetrahedral mesh
    the triangles that are faces are constrained faces (never flipped). A mesh with
    tetrahedra is a 3D mesh of those. Raises MeshError with a one-line reason.
    """
    p = Path(path)
    gmsh = _sniff_gmsh(p) if p.is_file() else None
    m = _read_meshio(p, file_format, gmsh)
    return from_meshio(m, p, gmsh)


def from_meshio(
    m: meshio.Mesh, path: Path | None = None, gmsh: tuple[str, bool] | None = None
) -> Mesh:
    """Build a Mesh from a meshio mesh (see ``read``)."""
    where = f"'{path}'" if path is not None else "the mesh"
    pts, cells, labels, pinned, cons, src = _extract(m, path, gmsh)
    try:
        return Mesh(pts, cells, labels, pinned, cons, src)
    except MeshError as exc:
        raise MeshError(f"{where}: {exc}") from None


def _extract(m: meshio.Mesh, path: Path | None, gmsh: tuple[str, bool] | None):
    """Points (2D), triangles as stored, labels, pinned vertices, constrained edges and
    the Source of a meshio mesh, with the checks that need no geometry."""
    where = f"'{path}'" if path is not None else "the mesh"
    pts = np.asarray(m.points)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
        raise MeshError(f"{where} has no usable points (shape {pts.shape})")
    if not np.issubdtype(pts.dtype, np.number):
        raise MeshError(f"{where}: point coordinates are not numbers")
    types = [b.type for b in m.cells]
    kind = "tetra" if "tetra" in types else "triangle"
    if kind == "tetra" and pts.shape[1] != 3:
        raise MeshError(f"{where} has tetrahedra but {pts.shape[1]}D points")
    blocks = tuple(i for i, b in enumerate(m.cells) if b.type == kind)
    if not blocks:
        found = ", ".join(sorted(set(types))) or "none"
        raise MeshError(f"{where} has no triangle or tetrahedron cells (cell types found: {found})")
    cells = np.concatenate([np.asarray(m.cells[i].data) for i in blocks])
    offsets = tuple(int(x) for x in np.cumsum([0] + [len(m.cells[i].data) for i in blocks[:-1]]))
    if not np.issubdtype(cells.dtype, np.integer):
        raise MeshError(f"{where}: cell indices are not integers")
    if len(cells) and (cells.min() < 0 or cells.max() >= len(pts)):
        bad = int(cells.min() if cells.min() < 0 else cells.max())
        raise MeshError(f"{where}: a {kind} refers to point {bad}, but there are {len(pts)} points")
    pts = pts.astype(np.float64)
    extra = None
    if pts.shape[1] == 3 and kind == "triangle":
        z = pts[np.bincount(cells.ravel(), minlength=len(pts)) > 0, 2]
        if z.size and not np.all(np.isfinite(z)):
            raise MeshError(f"{where}: points have NaN or infinite coordinates")
        if z.size and z.min() != z.max():
            raise MeshError(
                f"{where}: the triangles are not planar: their z ranges from {z.min():.6g} "
                f"to {z.max():.6g} (odtmesh smooths 2D meshes in a plane z = const)"
            )
        extra = pts[:, 2:].copy()
        pts = pts[:, :2]
    labels = _labels(m, blocks, len(cells))
    pinned = np.zeros(len(pts), dtype=bool)
    constrained, line_rows = [], []
    for i, b in enumerate(m.cells):
        if i in blocks:
            continue
        data = np.asarray(b.data)
        if data.size and np.issubdtype(data.dtype, np.integer):
            valid = np.flatnonzero((data >= 0).all(axis=1) & (data < len(pts)).all(axis=1))
            data = data[valid]
            if b.type == "line" and kind == "triangle":
                constrained.append(data)  # their vertices are curve vertices
                line_rows.append(np.c_[np.full(len(valid), i), valid])
            elif b.type == "triangle" and kind == "tetra":
                # surface triangles that are faces of the tetrahedra are constrained
                # faces (never flipped, like the boundary and interfaces); the others pin
                # their vertices
                face = _are_faces(data, cells)
                constrained.append(data[face])
                pinned[data[~face].ravel()] = True
            else:
                pinned[data.ravel()] = True
    cons = np.concatenate(constrained) if constrained else None
    src = Source(
        path=path or Path("mesh"),
        meshio_mesh=m,
        blocks=blocks,
        offsets=offsets,
        extra_columns=extra,
        gmsh_format=gmsh[0] if gmsh else None,
        gmsh_binary=gmsh[1] if gmsh else False,
        line_rows=np.concatenate(line_rows).astype(np.int64) if line_rows else None,
    )
    return pts, cells, labels, pinned, cons, src


def facet_keys(f: np.ndarray) -> np.ndarray:
    """One opaque, order-independent key per row of vertex ids (for matching facets)."""
    f = np.ascontiguousarray(np.sort(np.asarray(f, dtype=np.int64), axis=1))
    return f.view(np.dtype((np.void, 8 * f.shape[1]))).ravel()


def _are_faces(tris: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Which triangles (K, 3) are faces of the tetrahedra (M, 4)."""
    if not len(tris) or not len(tets):
        return np.zeros(len(tris), dtype=bool)
    faces = np.concatenate([facet_keys(np.delete(tets, k, axis=1)) for k in range(4)])
    return np.isin(facet_keys(tris), faces)


def read_raw(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Points and triangles as the file stores them: no reorientation and no refusal of
    degenerate, inverted or overlapping cells (for reporting on them)."""
    p = Path(path)
    m = _read_meshio(p, None, _sniff_gmsh(p) if p.is_file() else None)
    pts, cells, *_ = _extract(m, p, None)
    return pts, cells.astype(np.int64)


def _labels(m: meshio.Mesh, blocks: tuple[int, ...], ncells: int) -> np.ndarray:
    cols = []
    for arrays in m.cell_data.values():
        parts = [np.asarray(arrays[i]) for i in blocks]
        if all(a.ndim == 1 and np.issubdtype(a.dtype, np.integer) for a in parts):
            cols.append(np.concatenate(parts).astype(np.int64))
    if not cols:
        cols = [np.repeat(np.arange(len(blocks)), [len(m.cells[i].data) for i in blocks])]
    if len(cols) == 1:
        _, labels = np.unique(cols[0], return_inverse=True)
    else:
        _, labels = np.unique(np.stack(cols, axis=1), axis=0, return_inverse=True)
    return labels.reshape(ncells).astype(np.int64)


def output_format(path: str | os.PathLike[str], source: Source | None = None) -> str:
    """The meshio format name for an output path: its suffix decides, ``.msh`` is gmsh.

    A ``.msh`` output keeps the input's gmsh version (2.2 or 4.1) when the input was a
    gmsh file, and is gmsh 4.1 otherwise (meshio alone would write ANSYS's .msh), or 2.2
    for a mesh of several cell types without gmsh's entity data (see ``write``).
    """
    p = Path(path)
    if p.suffix.lower() == ".msh":
        return source.gmsh_format if source and source.gmsh_format else "gmsh"
    try:
        return meshio._helpers._filetypes_from_path(p)[0]
    except meshio.ReadError:
        raise OutputError(
            f"cannot write '{p}': unknown mesh format '{''.join(p.suffixes) or p.name}'"
        ) from None


def to_meshio(mesh: Mesh, fmt: str | None = None) -> meshio.Mesh:
    """The meshio mesh of ``mesh``: its source with the new points and simplices put back."""
    src: Source | None = mesh.source if isinstance(mesh.source, Source) else None
    pts = np.asarray(mesh.points)
    if src is None:
        out_pts = pts
        cells = [meshio.CellBlock(SIMPLEX[mesh.dim], np.array(mesh.cells))]
        kw: dict = {}
    else:
        m = src.meshio_mesh
        out_pts = pts if src.extra_columns is None else np.hstack([pts, src.extra_columns])
        cells, rows = _blocks(mesh, src)
        cell_data = {
            name: [a if i not in rows else np.asarray(a)[rows[i]] for i, a in enumerate(arrays)]
            for name, arrays in m.cell_data.items()
        }
        cell_sets = {
            name: [
                idx if i not in rows or idx is None else _remap_set(np.asarray(idx), rows[i])
                for i, idx in enumerate(parts)
            ]
            for name, parts in m.cell_sets.items()
        }
        kw = {
            "point_data": m.point_data,
            "cell_data": cell_data,
            "field_data": m.field_data,
            "point_sets": m.point_sets,
            "cell_sets": cell_sets,
        }
    if fmt in ("gmsh", "gmsh22") and kw:
        # meshio 5.3 cannot write gmsh data fields (ElementData/NodeData) that it or gmsh
        # can read back; only gmsh's own tags go into a .msh (see ``gmsh_dropped``)
        kw = dict(
            kw,
            cell_data={k: v for k, v in kw["cell_data"].items() if k.startswith("gmsh:")},
            point_data={k: v for k, v in kw["point_data"].items() if k.startswith("gmsh:")},
        )
    if fmt in NEEDS_3D_POINTS and out_pts.shape[1] == 2:
        out_pts = np.hstack([out_pts, np.zeros((len(out_pts), 1))])
    return meshio.Mesh(out_pts, cells, **kw)


def _blocks(mesh: Mesh, src: Source) -> tuple[list, dict[int, np.ndarray]]:
    """The output's cell blocks, and for each simplex block the source row of each of its
    cells: a cell goes to the block of the source cell it comes from (``Mesh.origin``).
    Line blocks are rebuilt the same way from ``Mesh.constrained`` when boundary
    transitions changed them (``Mesh.constrained_origin``)."""
    m = src.meshio_mesh
    origin = np.arange(len(mesh.cells)) if mesh.origin is None else np.asarray(mesh.origin)
    lines = mesh.constrained_origin is not None and src.line_rows is not None
    cells, rows = [], {}
    for i, b in enumerate(m.cells):
        if lines and i in set(src.line_rows[:, 0].tolist()):
            # boundary transitions edited the line blocks: the current constrained edges
            lr = src.line_rows[np.asarray(mesh.constrained_origin)]
            sel = np.flatnonzero(lr[:, 0] == i)
            rows[i] = lr[sel, 1]
            data = np.asarray(mesh.constrained)[sel].astype(np.asarray(b.data).dtype)
            cells.append(meshio.CellBlock(b.type, data))
            continue
        if i not in src.blocks:
            cells.append(b)
            continue
        lo = src.offsets[src.blocks.index(i)]
        sel = np.flatnonzero((origin >= lo) & (origin < lo + len(b.data)))
        rows[i] = origin[sel] - lo
        data = np.array(mesh.cells[sel]).astype(np.asarray(b.data).dtype)
        cells.append(meshio.CellBlock(b.type, data))
    return cells, rows


def _remap_set(idx: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """A cell set's indices into a block after the block's cells became ``rows``."""
    if idx.dtype == bool:
        idx = np.flatnonzero(idx)
    return np.flatnonzero(np.isin(rows, idx)).astype(idx.dtype if idx.size else np.int64)


def gmsh_dropped(mesh: Mesh, path: str | os.PathLike[str]) -> list[str]:
    """The point and cell data names a gmsh output of ``mesh`` at ``path`` leaves out."""
    src: Source | None = mesh.source if isinstance(mesh.source, Source) else None
    if src is None or output_format(path, src) not in ("gmsh", "gmsh22"):
        return []
    m = src.meshio_mesh
    return sorted(k for k in [*m.point_data, *m.cell_data] if not k.startswith("gmsh:"))


def write(mesh: Mesh, path: str | os.PathLike[str], file_format: str | None = None) -> None:
    """Write ``mesh`` atomically (temporary file in the same directory, then rename).

    The format follows the suffix (``.msh``: gmsh, see ``output_format``) unless
    ``file_format`` names a meshio format. A failure leaves no file behind and an
    existing file at ``path`` untouched. Raises OutputError.
    """
    p = Path(path)
    src: Source | None = mesh.source if isinstance(mesh.source, Source) else None
    fmt = file_format or output_format(p, src)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"cannot write '{p}': directory '{parent}' does not exist")
    if p.is_dir():
        raise OutputError(f"cannot write '{p}': it is a directory")
    m = to_meshio(mesh, fmt)
    if fmt == "gmsh" and "gmsh:dim_tags" not in m.point_data and len({b.type for b in m.cells}) > 1:
        # meshio writes gmsh 4.1 with several cell types only given gmsh's entity data;
        # gmsh 2.2 needs none and opens the same
        fmt = "gmsh22"
    kwargs = {}
    if fmt in ("gmsh", "gmsh22"):
        kwargs["binary"] = bool(src.gmsh_binary) if src else False
    write_atomic(p, lambda tmp: meshio.write(tmp, m, file_format=fmt, **kwargs))


def write_atomic(path: Path, writer, text: str | None = None) -> None:
    """Run ``writer(tmp_path)`` (or write ``text``) to a temporary file, then rename it."""
    parent = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise OutputError(f"cannot write '{path}': {exc.strerror or _one_line(exc)}") from None
    os.close(fd)
    try:
        if text is not None:
            Path(tmp).write_text(text)
        else:
            with (
                contextlib.redirect_stderr(_io.StringIO()),
                contextlib.redirect_stdout(_io.StringIO()),
            ):
                writer(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, SystemExit):  # meshio exits on some write errors
            raise OutputError(f"cannot write '{path}': the writer gave up") from None
        if not isinstance(exc, Exception):  # KeyboardInterrupt, termination: pass on
            raise
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write '{path}': {exc.strerror or _one_line(exc)}") from None
        raise OutputError(f"cannot write '{path}': {_one_line(exc)}") from None
