"""Reading and writing meshes, keeping everything odtmesh does not touch.

``read`` builds a :class:`~odtmesh.mesh.Mesh` of the simplex cells (triangles or
tetrahedra, of any order: higher-order cells are smoothed as their first-order skeleton,
see ``odtmesh.highorder``) and keeps the file it came from; ``write`` puts the smoothed
points and cells back into it: other cell blocks, unreferenced points, point data, cell
data, field data and cell and point sets are written as they were read. Points are never
renumbered and a cell keeps its row through flips, so per-cell data stays attached to its
cell, and its orientation as stored (a clockwise surface stays clockwise). Point data
stays attached to its vertex (it is the input's data at that vertex, not re-interpolated).

gmsh files (``.msh`` 2.2 and 4.1, ASCII and binary) are read and written by
``odtmesh.msh``, every other format by meshio. Writes are atomic: the output is written
under its own name into a temporary directory beside the target (formats of several
files, such as XDMF with its HDF5 file or TetGen's .node and .ele, stay consistent), then
renamed into place.
"""

from __future__ import annotations

import contextlib
import io as _io
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import meshio
import numpy as np

from . import highorder, msh, rawvtu
from ._malloc import release_free_memory
from .errors import MeshError, OutputError
from .geometry import facet_keys
from .mesh import Mesh
from .simplex import signed_volumes

#: cell types odtmesh smooths, by dimension
SIMPLEX = {2: "triangle", 3: "tetra"}
#: formats whose points must have three coordinates
NEEDS_3D_POINTS = {"gmsh", "gmsh22", "vtu", "vtk", "xdmf", "med", "exodus", "tetgen"}
#: cell data whose name contains one of these words (case-insensitively) names materials,
#: regions or subdomains, as in the files of common tools (gmsh:physical and
#: gmsh:geometrical, medit:ref, CellEntityIds, MaterialIds, region attributes, ...)
MATERIAL_WORDS = (
    "physical", "geometrical", "partition", "ref", "mat", "region", "domain", "zone",
    "attribute", "entit", "block", "group", "label", "tag", "index",
)  # fmt: skip
#: cell data that numbers or flags cells, never a material (VTK's, FLAC3D's, ...)
NOT_MATERIALS = ("vtkoriginalcellids", "vtkghosttype", "cell_ids", "cellids", "globalcellids",
                 "globalids", "ids", "id", "gmsh:bounding_entities")  # fmt: skip
#: a label array with more distinct values than this fraction of the cells (and more
#: than MATERIAL_MIN_IDS) numbers cells; it is not a material
MATERIAL_ID_FRACTION = 0.5
MATERIAL_MIN_IDS = 64
#: Medit (MMG) sections meshio does not read: entity -> the sections listing its indices
MEDIT_KEPT = {
    "vertex": ("Corners", "RequiredVertices"),
    "edge": ("Ridges", "RequiredEdges"),
    "cell": ("RequiredTriangles", "RequiredTetrahedra"),
}
#: what to install for the formats that need more than odtmesh's own dependencies
EXTRA_FOR = {"h5py": "formats", "netCDF4": "formats"}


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
    #: the gmsh file as read (a .msh input), written back by ``odtmesh.msh``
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


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 300 else text[:297] + "..."


def format_suffix(path: str | os.PathLike[str]) -> str:
    """The file's format suffix: the longest ending meshio knows (``.vol.gz``, ``.vtu``),
    else the last suffix."""
    p = Path(path)
    sfx = [s.lower() for s in p.suffixes]
    for k in range(len(sfx)):
        cand = "".join(sfx[k:])
        if cand in meshio.extension_to_filetypes:
            return "".join(p.suffixes[k:])
    return p.suffix


def _is_ansys(src: Source) -> bool:
    """Whether the source was an ANSYS (Fluent) ``.msh``: a ``.msh`` that is no gmsh file."""
    p = src.path
    return src.gmsh is None and p.suffix.lower() == ".msh" and p.is_file() and msh.sniff(p) is None


def is_pvtu(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a partitioned mesh (ParaView's .pvtu index of pieces)."""
    return Path(path).suffix.lower() == ".pvtu"


def default_output(path: Path, tag: str = "smoothed") -> Path:
    """``<stem>.<tag><suffix>`` beside ``path``, the suffix as ``format_suffix``."""
    sfx = format_suffix(path)
    stem = path.name[: len(path.name) - len(sfx)] if sfx else path.name
    return path.with_name(f"{stem}.{tag}{sfx}")


def _formats(path: Path) -> list[str]:
    """meshio's format names for a path's suffix (empty if unknown)."""
    sfx = format_suffix(path).lower()
    return list(meshio.extension_to_filetypes.get(sfx, []))


def _missing_module(exc: ModuleNotFoundError, what: str) -> str:
    name = exc.name or str(exc)
    extra = EXTRA_FOR.get(name)
    if extra:
        return f"{what} needs the Python package {name}: pip install 'odtmesh[{extra}]'"
    return f"{what} needs the Python package {name}, which is not installed"


def _read_meshio(p: Path, file_format: str | None = None) -> meshio.Mesh:
    """meshio's reading of p, with one-line errors."""
    _check_readable(p)
    if file_format is None and not _formats(p):
        raise MeshError(f"cannot read '{p}': unknown mesh format '{''.join(p.suffixes) or p.name}'")
    said = _io.StringIO()
    try:
        with (
            contextlib.redirect_stderr(said),
            contextlib.redirect_stdout(said),
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("ignore")  # meshio's readers warn as they guess
            m = meshio.read(p, file_format=file_format)
        release_free_memory()  # the readers' pieces of the file's text
        _integer_cells(m)
        return m
    except ModuleNotFoundError as exc:
        raise MeshError(f"cannot read '{p}': {_missing_module(exc, 'this format')}") from None
    except (Exception, SystemExit) as exc:  # meshio raises many kinds, and may sys.exit
        reason = _one_line(exc) if not isinstance(exc, SystemExit) else ""
        said_text = " ".join(said.getvalue().split()).removeprefix("Error: ")[:300]
        reason = reason or said_text or "not a valid mesh file"
        raise MeshError(f"cannot read '{p}': {reason}") from None


def _integer_cells(m: meshio.Mesh) -> None:
    """Give every cell block of ``m`` integer connectivity: meshio reads VTK's unsigned
    arrays (UInt64, as pygmsh and gmsh's API write them) as floats, which its writers
    would then store as Float64 connectivity."""
    for b in m.cells:
        if isinstance(b.data, np.ndarray) and not np.issubdtype(b.data.dtype, np.integer):
            ints = _integer_array(b.data)
            if ints is not None:
                b.data = ints


def _check_readable(p: Path) -> None:
    if not p.exists():
        raise MeshError(f"cannot read '{p}': no such file")
    if p.is_dir():
        raise MeshError(f"cannot read '{p}': it is a directory")
    if not os.access(p, os.R_OK):
        raise MeshError(f"cannot read '{p}': permission denied")
    if p.stat().st_size == 0:
        raise MeshError(f"cannot read '{p}': the file is empty")


def _read_any(p: Path, file_format: str | None) -> tuple[meshio.Mesh, msh.MshFile | None]:
    sniffed = msh.sniff(p) if file_format is None and p.is_file() else None
    if sniffed is not None and sniffed[0] in ("2.2", "4.1"):
        _check_readable(p)
        g = msh.read(p)
        return _gmsh_to_meshio(g), g
    fmt = file_format or ("gmsh" if sniffed else None)
    if (fmt or format_suffix(p).lower()) in ("vtu", ".vtu"):
        m = read_raw_vtu(p)
        if m is not None:
            return m, None
    return _read_meshio(p, fmt), None


def read_raw_vtu(p: Path) -> meshio.Mesh | None:
    """A VTU file of raw appended arrays read array by array (``rawvtu``: the pieces
    odtmesh writes, and ParaView's uncompressed files); None for other VTU files, which
    meshio reads. Its reasons are one-line MeshErrors."""
    _check_readable(p)
    try:
        return rawvtu.read(p)
    except MeshError as exc:
        raise MeshError(f"cannot read '{p}': {exc}") from None
    except (OSError, ValueError) as exc:
        raise MeshError(f"cannot read '{p}': {_one_line(exc)}") from None


def _medit_sections(p: Path) -> dict[str, np.ndarray]:
    """The index sections of an ASCII Medit file that meshio skips (``MEDIT_KEPT``)."""
    if format_suffix(p).lower() != ".mesh":
        return {}
    try:
        tok = p.read_bytes().split()
    except OSError:
        return {}
    names = {n.encode(): n for group in MEDIT_KEPT.values() for n in group}
    out = {}
    for k, t in enumerate(tok):
        if t in names and k + 1 < len(tok):
            try:
                n = int(tok[k + 1])
                out[names[t]] = np.array(tok[k + 2 : k + 2 + n], dtype=np.int64)
            except ValueError:
                continue
    return out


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
        from .partition import read_pvtu, without_bookkeeping

        return from_meshio(without_bookkeeping(read_pvtu(p)[0]), p, None, material)
    m, g = _read_any(p, file_format)
    return from_meshio(m, p, g, material, share=True)


def _share_cells(mesh: Mesh) -> None:
    """Make the source's block of simplices, when it holds exactly ``mesh.cells`` (one
    block of linear simplices, stored positively oriented, as int64), a view of them:
    the two copies are equal, and at 10^6 vertices each is 48 MB."""
    src = mesh.source
    if not isinstance(src, Source) or len(src.blocks) != 1 or src.reversed is not None:
        return
    block = src.meshio_mesh.cells[src.blocks[0]]
    data = block.data
    if isinstance(data, np.ndarray) and data.dtype == np.int64 and data.shape == mesh.cells.shape:
        if np.array_equal(data, mesh.cells):
            block.data = mesh.cells


def from_meshio(
    m: meshio.Mesh,
    path: Path | None = None,
    gmsh: msh.MshFile | None = None,
    material: str | None = None,
    share: bool = False,
) -> Mesh:
    """Build a Mesh from a meshio mesh (see ``read``). ``share``: ``m`` is the caller's
    own, read for this Mesh (never one a user passed in), and its block of simplices may
    become a view of the Mesh's cells."""
    where = f"'{path}'" if path is not None else "the mesh"
    pts, cells, labels, pinned, cons, src = _extract(m, path, gmsh, material)
    keep = "higher-order cells keep their connectivity" if src.high_order is not None else None
    lines = None
    if src.line_rows is not None:
        lr = src.line_rows
        lines = np.concatenate([_integer_array(m.cells[i].data)[lr[lr[:, 0] == i, 1], :2]
                                for i in np.unique(lr[:, 0])])  # fmt: skip
    try:
        mesh = Mesh(pts, cells, labels, pinned, cons, src, keep_topology=keep,
                    line_elements=lines)  # fmt: skip
    except MeshError as exc:
        raise MeshError(f"{where}: {exc}") from None
    if share:
        _share_cells(mesh)
    return mesh


def _integer_array(a: np.ndarray) -> np.ndarray | None:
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


def _family(name: str) -> int:
    """2 for triangle types, 3 for tetrahedron types (any order), 0 otherwise."""
    if name.startswith("triangle"):
        return 2
    if name.startswith("tetra"):
        return 3
    return 0


def _extract(m: meshio.Mesh, path: Path | None, gmsh: msh.MshFile | None, material: str | None):
    """Points, simplices as stored (vertices only), labels, pinned vertices, constrained
    facets and the Source of a meshio mesh, with the checks that need no geometry."""
    where = f"'{path}'" if path is not None else "the mesh"
    pts = np.asarray(m.points)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
        raise MeshError(f"{where} has no usable points (shape {pts.shape})")
    if not np.issubdtype(pts.dtype, np.number):
        raise MeshError(f"{where}: point coordinates are not numbers")
    types = [b.type for b in m.cells]
    d = 3 if any(_family(t) == 3 for t in types) else 2
    if d == 3 and pts.shape[1] != 3:
        raise MeshError(f"{where} has tetrahedra but {pts.shape[1]}D points")
    blocks = tuple(i for i, t in enumerate(types) if _family(t) == d)
    if not blocks:
        found = ", ".join(sorted(set(types))) or "none"
        raise MeshError(
            f"{where} holds no triangles or tetrahedra (cell types: {found}); odtmesh smooths "
            "triangle and tetrahedral meshes of any order"
        )
    raw = []
    for i in blocks:
        a = _integer_array(m.cells[i].data)
        if a is None:
            raise MeshError(f"{where}: cell indices are not integers")
        raw.append(a.reshape(len(a), -1) if a.size else a.reshape(0, d + 1))
    offsets = tuple(int(x) for x in np.cumsum([0] + [len(a) for a in raw[:-1]]))
    # one block of linear simplices (the usual case): its own array, the Mesh copies it
    cells = raw[0] if len(raw) == 1 else np.concatenate([a[:, : d + 1] for a in raw])
    cells = cells[:, : d + 1]
    lo = min(int(a.min()) for a in raw if a.size) if cells.size else 0
    hi = max(int(a.max()) for a in raw if a.size) if cells.size else 0
    if lo < 0 or hi >= len(pts):
        bad = lo if lo < 0 else hi
        raise MeshError(f"{where}: a cell refers to point {bad}, but there are {len(pts)} points")
    pts = pts.astype(np.float64)
    extra = None
    if pts.shape[1] == 3 and d == 2:
        used = np.zeros(len(pts), dtype=bool)
        for a in raw:
            used[a.ravel()] = True
        z = pts[used, 2]
        if z.size and not np.all(np.isfinite(z)):
            raise MeshError(f"{where}: points have NaN or infinite coordinates")
        if z.size and z.min() != z.max():
            raise MeshError(
                f"{where}: the triangles are not planar: their z ranges from {z.min():.6g} "
                f"to {z.max():.6g} (odtmesh smooths 2D meshes in a plane z = const and "
                "tetrahedral meshes, not surfaces curved in 3D)"
            )
        extra = pts[:, 2:].copy()
        pts = pts[:, :2]
    # gmsh's data sections are fields (a solution, an indicator), never materials unless
    # named by --material
    fields = {ds.name for ds in msh.data_sections(gmsh)} if gmsh is not None else set()
    labels, materials, notes = _labels(m, blocks, len(cells), material, where, fields)
    pinned = np.zeros(len(pts), dtype=bool)
    constrained, facet_rows, line_rows = [], [], []
    for i, b in enumerate(m.cells):
        if i in blocks:
            continue
        data = _integer_array(b.data)
        if data is None or not data.size:
            continue
        data = data.reshape(len(data), -1)
        valid = np.flatnonzero((data >= 0).all(axis=1) & (data < len(pts)).all(axis=1))
        data = data[valid]
        fam = 1 if b.type.startswith("line") else _family(b.type)
        if fam == 1 and d == 2:
            constrained.append(data[:, :2])  # their vertices are curve vertices
            facet_rows.append(np.c_[np.full(len(valid), i), valid])
        elif fam == 2 and d == 3:
            # surface triangles that are faces of the tetrahedra are constrained faces
            # (never flipped, like the boundary and interfaces); the others pin theirs
            face = _are_faces(data[:, :3], cells)
            constrained.append(data[face, :3])
            facet_rows.append(np.c_[np.full(int(face.sum()), i), valid[face]])
            pinned[data[~face].ravel()] = True
        else:
            pinned[data.ravel()] = True
            if fam == 1 and d == 3:
                # curves of a tetrahedral mesh (any order): split with their edge by
                # adaptation, their other nodes made anew
                line_rows.append(np.c_[np.full(len(valid), i), valid])
    medit = _medit_sections(path) if path is not None else {}
    for name in MEDIT_KEPT["vertex"]:  # MMG's corners and required vertices stay
        ids = medit.get(name, np.zeros(0, np.int64)) - 1
        pinned[ids[(ids >= 0) & (ids < len(pts))]] = True
    for name in MEDIT_KEPT["cell"]:  # required cells: kept as they are
        ids = medit.get(name, np.zeros(0, np.int64)) - 1
        req = cells[ids[(ids >= 0) & (ids < len(cells))]]
        pinned[req.ravel()] = True
        constrained += [np.delete(req, k, axis=1) for k in range(req.shape[1])]
    ho = _high_order(pts, cells, raw, d)
    if ho is not None:
        pins, facets = highorder.pins_and_facets(ho, cells)
        pinned[pins] = True
        constrained.append(facets)
        if ho.curved.any():
            notes += (
                f"{int(ho.curved.sum())} curved cells are kept as they are (their vertices fixed)",
            )
    cons = np.concatenate(constrained) if constrained else None
    rows_read = np.concatenate(facet_rows).astype(np.int64) if facet_rows else None
    if rows_read is not None and cons is not None and len(rows_read) < len(cons):
        rows_read = np.vstack([rows_read, np.full((len(cons) - len(rows_read), 2), -1)])
    vol = signed_volumes(pts, cells) if len(pts) and pts.shape[1] == d else np.zeros(0)
    src = Source(
        path=path or Path("mesh"),
        meshio_mesh=m,
        blocks=blocks,
        offsets=offsets,
        extra_columns=extra,
        gmsh=gmsh,
        facet_rows=rows_read,
        line_rows=np.concatenate(line_rows).astype(np.int64) if line_rows else None,
        reversed=vol < 0 if np.any(vol < 0) else None,
        high_order=ho,
        materials=materials,
        notes=notes,
        medit=medit,
    )
    return pts, cells, labels, pinned, cons, src


def _high_order(pts, cells, raw, d) -> highorder.HighOrder | None:
    """The higher-order nodes of the simplex blocks, or None if all are first order."""
    k = max(a.shape[1] for a in raw) - (d + 1)
    if k <= 0:
        return None
    extra = np.zeros((len(cells), k), dtype=np.int64)
    used = np.zeros((len(cells), k), dtype=bool)
    order = np.ones(len(cells), dtype=np.int64)
    row = 0
    for a in raw:
        n, w = a.shape
        extra[row : row + n, : w - d - 1] = a[:, d + 1 :]
        used[row : row + n, : w - d - 1] = True
        order[row : row + n] = highorder.order_of(w, d)
        row += n
    return highorder.analyse(pts, cells, extra, used, order)


def read_sol(path: str | os.PathLike[str], n: int, dim: int) -> np.ndarray:
    """An MMG metric file (Medit ``.sol``, ASCII, one solution at the vertices) as an
    (n, dim, dim) metric tensor per vertex: a scalar size h is the metric h^-2 I, a
    tensor is given in MMG's order (m11 m12 m22 in 2D, m11 m12 m13 m22 m23 m33 in 3D).
    Raises MeshError with a one-line reason."""
    p = Path(path)
    _check_readable(p)
    try:
        tok = p.read_text(errors="replace").split()
    except OSError as exc:
        raise MeshError(f"cannot read '{p}': {exc.strerror or _one_line(exc)}") from None
    low = [t.lower() for t in tok]
    if "solatvertices" not in low:
        raise MeshError(f"'{p}' is not an MMG metric file (no SolAtVertices); odtmesh reads "
                        "ASCII .sol files")  # fmt: skip
    try:
        if "dimension" in low:
            fdim = int(tok[low.index("dimension") + 1])
            if fdim != dim:
                raise MeshError(f"'{p}' is a {fdim}D metric, but the mesh is {dim}D")
        k = low.index("solatvertices")
        count, nsol, kind = int(tok[k + 1]), int(tok[k + 2]), int(tok[k + 3])
        if nsol != 1:
            raise MeshError(f"'{p}' holds {nsol} solutions; odtmesh reads one metric")
        ncomp = {1: 1, 3: dim * (dim + 1) // 2}.get(kind)
        if ncomp is None:
            raise MeshError(f"'{p}': solution type {kind} is not a metric (1 scalar, 3 tensor)")
        vals = np.array(tok[k + 4 : k + 4 + count * ncomp], dtype=np.float64)
    except (ValueError, IndexError):
        raise MeshError(f"cannot read '{p}': not a valid .sol file") from None
    if count != n or len(vals) != count * ncomp:
        raise MeshError(f"'{p}' holds {count} values for a mesh of {n} vertices")
    if not np.all(np.isfinite(vals)):
        raise MeshError(f"'{p}' has NaN or infinite values")
    if kind == 1:
        if np.any(vals <= 0):
            raise MeshError(f"'{p}': sizes must be positive")
        return np.eye(dim)[None] / vals[:, None, None] ** 2
    order = [(0, 0), (0, 1), (1, 1)] if dim == 2 else [
        (0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]  # fmt: skip
    vals = vals.reshape(count, ncomp)
    m = np.zeros((count, dim, dim))
    for c, (i, j) in enumerate(order):
        m[:, i, j] = m[:, j, i] = vals[:, c]
    return m


def _are_faces(tris: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Which triangles (K, 3) are faces of the tetrahedra (M, 4)."""
    if not len(tris) or not len(tets):
        return np.zeros(len(tris), dtype=bool)
    faces = np.concatenate([facet_keys(np.delete(tets, k, axis=1)) for k in range(4)])
    return np.isin(facet_keys(tris), faces)


def read_raw(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Points and first-order simplices as the file stores them: no reorientation and no
    refusal of degenerate, inverted or overlapping cells (for reporting on them)."""
    p = Path(path)
    m, g = _read_any(p, None)
    pts, cells, *_ = _extract(m, p, g, None)
    return pts, cells.astype(np.int64)


def _labels(
    m: meshio.Mesh, blocks: tuple[int, ...], ncells: int, material: str | None, where: str,
    fields: frozenset[str] | set[str] = frozenset(),
) -> tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]:  # fmt: skip
    """Material labels (0..L-1 per cell), the cell data names they come from, and notes;
    cell data named in ``fields`` are no materials unless ``material`` names them."""
    notes: tuple[str, ...] = ()
    if material is not None:
        if material not in m.cell_data:
            have = ", ".join(sorted(m.cell_data)) or "none"
            raise MeshError(f"{where}: no cell data {material!r} to take materials from (there "
                            f"is: {have})")  # fmt: skip
        names = [material]
    else:
        names = [k for k in m.cell_data if is_material_name(k) and k not in fields]
    cols, used = [], []
    for name in names:
        arrays = m.cell_data[name]
        parts = [np.asarray(arrays[i]) for i in blocks]
        parts = [a[:, 0] if a.ndim == 2 and a.shape[1] == 1 else a for a in parts]
        ints = [_integer_array(a) if a.ndim == 1 else None for a in parts]
        if any(a is None for a in ints):
            if material is not None:
                raise MeshError(f"{where}: the cell data {name!r} is not one integer per cell")
            continue
        col = np.concatenate(ints)
        distinct = len(np.unique(col))
        if material is None and distinct > max(MATERIAL_MIN_IDS, MATERIAL_ID_FRACTION * ncells):
            notes += (f"cell data {name!r} gives {distinct} of {ncells} cells their own value: "
                      "read as cell ids, not materials",)  # fmt: skip
            continue
        cols.append(col)
        used.append(name)
    if not cols:  # the blocks' own numbers, 0..L-1 over the blocks that hold cells
        sizes = np.array([len(m.cells[i].data) for i in blocks])
        ids = np.cumsum(sizes > 0, dtype=np.int64) - 1
        return np.repeat(ids, sizes), (), notes
    if len(cols) == 1:
        _, labels = np.unique(cols[0], return_inverse=True)
    else:
        _, labels = np.unique(np.stack(cols, axis=1), axis=0, return_inverse=True)
    return labels.reshape(ncells).astype(np.int64), tuple(used), notes


def is_material_name(name: str) -> bool:
    """Whether cell data of this name is read as material labels (``MATERIAL_WORDS``)."""
    low = name.lower()
    return low not in NOT_MATERIALS and any(w in low for w in MATERIAL_WORDS)


def output_format(path: str | os.PathLike[str], source: Source | None = None) -> str:
    """The format name for an output path: its suffix decides, ``.msh`` is gmsh.

    A ``.msh`` output keeps the input's gmsh version (2.2 or 4.1, ASCII or binary) when
    the input was a gmsh file, is ANSYS (Fluent) when the input was an ANSYS ``.msh``,
    and is gmsh 4.1 otherwise.
    """
    p = Path(path)
    if p.suffix.lower() == ".msh":
        return "ansys" if source is not None and _is_ansys(source) else "gmsh"
    fmts = _formats(p)
    if not fmts:
        raise OutputError(
            f"cannot write '{p}': unknown mesh format '{''.join(p.suffixes) or p.name}'"
        )
    return fmts[0]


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
            rebuilt = _high_order_nodes(mesh, src)
            pts = rebuilt.points
        elif src.high_order is not None:
            pts = highorder.place(src.high_order, pts, np.asarray(mesh.cells))
        new_points = _NewPoints(mesh, src, rebuilt) if mesh.point_origin is not None else None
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


class _NewPoints:
    """Point-indexed data of the source for a mesh whose vertices adaptation changed
    (``Mesh.point_origin``): floating-point data take the linear interpolation of the
    source's at every point that is new or moved (a kept point that did not move keeps
    its values exactly); integer data (tags, ids) stay with kept points, and a new point
    takes the value of the nearest vertex of the source cell it lies in. Other cell
    blocks and point sets are renumbered."""

    def __init__(self, mesh: Mesh, src: Source, rebuilt: highorder.Rebuilt | None = None) -> None:
        from .transfer import PointTransfer

        po = np.asarray(mesh.point_origin if rebuilt is None else rebuilt.point_origin)
        points = np.asarray(mesh.points if rebuilt is None else rebuilt.points)
        self.origin = po
        self.renumber = np.full(len(src.meshio_mesh.points), -1, dtype=np.int64)
        kept = np.flatnonzero(po >= 0)
        self.renumber[po[kept]] = kept
        origin = np.arange(len(mesh.cells)) if mesh.origin is None else np.asarray(mesh.origin)
        self.transfer = PointTransfer(
            src.meshio_mesh.points, _source_cells(src, mesh.dim), points, np.asarray(mesh.cells),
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
        out = self.renumber[_integer_array(data)]
        if (out < 0).any():  # pinned vertices are never removed: a bug if this happens
            raise OutputError(f"a {kind} cell lost one of its vertices")
        return out

    def point_set(self, idx) -> np.ndarray:
        idx = np.asarray(idx)
        if idx.dtype == bool:
            return self.data(idx) & (self.origin >= 0)
        got = self.renumber[idx]
        return got[got >= 0]


def _field_value(v):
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


def _source_cells(src: Source, d: int) -> np.ndarray:
    """The source's simplices' vertices (its Mesh.cells before any change), as stored."""
    m = src.meshio_mesh
    return np.concatenate([_integer_array(m.cells[i].data) for i in src.blocks])[:, : d + 1]


def _high_order_nodes(mesh: Mesh, src: Source) -> highorder.Rebuilt:
    """The higher-order nodes of an adapted mesh of a higher-order source."""
    origin = np.arange(len(mesh.cells)) if mesh.origin is None else np.asarray(mesh.origin)
    d = mesh.dim
    src_points = np.asarray(src.meshio_mesh.points, dtype=np.float64)[:, :d]
    return highorder.rebuild(src.high_order, src_points, _source_cells(src, d),
                             np.asarray(mesh.points), _stored_cells(mesh, src), origin,
                             np.asarray(mesh.point_origin))  # fmt: skip


def _blocks(
    mesh: Mesh, src: Source, new_points: _NewPoints | None,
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
        dtype = dtype if np.issubdtype(dtype, np.integer) else np.int64
        if i in edited:
            read_rows, data, r = edited[i]
            data = np.asarray(data).reshape(len(r), -1)
            width = np.asarray(b.data).shape[1]
            if rebuilt is not None and width > data.shape[1]:  # line3, triangle6...
                data = np.c_[data, _element_nodes(rebuilt, src, i, data)]
            other = np.setdiff1d(np.arange(len(b.data)), read_rows)
            if len(other):  # rows of the block that were never facets: as they were
                keep = _integer_array(b.data)[other]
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


def _element_nodes(rebuilt: highorder.Rebuilt, src: Source, block: int,
                   vertices: np.ndarray) -> np.ndarray:  # fmt: skip
    """The other nodes of rebuilt higher-order line or face elements (``vertices`` (R, c)
    in the output's numbering): the cells' nodes at the element type's lattice points,
    read off the source block's first element."""
    b = src.meshio_mesh.cells[block]
    first = _integer_array(b.data)[0]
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
        back, _ = _read_any(p, None)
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
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"cannot write '{p}': directory '{parent}' does not exist")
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
                g = _gmsh_from_meshio(m)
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
        def __iter__(self):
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


def write_atomic(path: Path, writer, text: str | None = None) -> None:
    """Run ``writer(tmp_path)`` (or write ``text``) into a temporary directory beside
    ``path``, under ``path``'s own name, then rename what it wrote into place (the file
    at ``path`` last)."""
    parent = path.parent if str(path.parent) else Path(".")
    try:
        # a short name of its own: the output's name may be as long as the system allows
        tmpdir = Path(tempfile.mkdtemp(prefix=f".{path.name[:24]}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise OutputError(f"cannot write '{path}': {exc.strerror or _one_line(exc)}") from None
    tmp = tmpdir / path.name
    try:
        if text is not None:
            tmp.write_text(text)
        else:
            with (
                contextlib.redirect_stderr(_io.StringIO()),
                contextlib.redirect_stdout(_io.StringIO()),
                warnings.catch_warnings(),
            ):
                warnings.simplefilter("ignore")  # what a format drops is named by verify
                writer(tmp)
        made = sorted(tmpdir.iterdir(), key=lambda f: f.name == path.name)
        if not made or made[-1].name != path.name:
            raise OutputError(f"cannot write '{path}': the writer wrote no such file")
        umask = os.umask(0)
        os.umask(umask)
        for f in made:
            os.chmod(f, 0o666 & ~umask)
            os.replace(f, parent / f.name)
    except BaseException as exc:
        if isinstance(exc, SystemExit):  # meshio exits on some write errors
            raise OutputError(f"cannot write '{path}': the writer gave up") from None
        if isinstance(exc, OutputError) or not isinstance(exc, Exception):
            raise  # KeyboardInterrupt, termination: pass on
        if isinstance(exc, ModuleNotFoundError):
            raise OutputError(
                f"cannot write '{path}': {_missing_module(exc, 'this format')}"
            ) from None
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write '{path}': {exc.strerror or _one_line(exc)}") from None
        raise OutputError(f"cannot write '{path}': {_one_line(exc)}") from None
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def point_data(mesh: Mesh) -> dict[str, np.ndarray]:
    """The point data of the file ``mesh`` was read from (empty for a mesh of arrays)."""
    src = getattr(mesh, "source", None)
    m = getattr(src, "meshio_mesh", None)
    return dict(m.point_data) if m is not None else {}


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


# --------------------------------------------------------------------------- gmsh <-> meshio


def _meshio_knows(name: str, nodes: int, dim: int) -> None:
    """Make sure meshio accepts cell blocks of type ``name``: gmsh's incomplete types
    (triangle9, triangle12) are missing from meshio's tables of cell types, and meshio
    keeps those tables in private modules; where they are not found, such a file is
    refused in one line."""
    try:
        from meshio import _common, _mesh

        if name not in _mesh.topological_dimension:
            _mesh.topological_dimension[name] = dim
            _common.num_nodes_per_cell[name] = nodes
    except (ImportError, AttributeError, TypeError):
        pass
    try:
        meshio.CellBlock(name, np.zeros((0, nodes), dtype=np.int64))
    except Exception:  # noqa: BLE001 - any failure means: this meshio cannot hold it
        raise MeshError(f"gmsh {name} cells cannot be handled with this meshio version") from None


def _gmsh_to_meshio(g: msh.MshFile) -> meshio.Mesh:
    """The meshio mesh of a gmsh file: one cell block per element block (see msh.py)."""
    cells, phys, geo, part = [], [], [], []
    for b in g.blocks:
        name, nodes, dim = msh.TYPES[b.gtype]
        _meshio_knows(name, nodes, dim)
        data = b.nodes[:, msh.TO_MESHIO[name]] if name in msh.TO_MESHIO else b.nodes
        cells.append(meshio.CellBlock(name, data))
        n = len(b.tags)
        if b.extra is not None:  # 2.2: the tags of each element
            t = b.extra
            phys.append(t[:, 0] if t.shape[1] > 0 else np.zeros(n, np.int64))
            geo.append(t[:, 1] if t.shape[1] > 1 else np.zeros(n, np.int64))
            part.append(t[:, 3] if t.shape[1] > 3 else np.zeros(n, np.int64))
        else:
            p = g.physicals.get((b.dim, b.entity), [])
            phys.append(np.full(n, p[0] if p else 0, dtype=np.int64))
            geo.append(np.full(n, b.entity, dtype=np.int64))
    cell_data = {"gmsh:physical": phys, "gmsh:geometrical": geo}
    if any(len(p) and p.any() for p in part):
        cell_data["gmsh:partition"] = part
    point_data = {}
    for ds in msh.data_sections(g):
        if ds.kind == "NodeData":
            point_data[ds.name] = _by_tag(g.node_tags, ds)
        else:
            tags = np.concatenate([b.tags for b in g.blocks])
            values = _by_tag(tags, ds)
            cuts = np.cumsum([len(b.tags) for b in g.blocks])[:-1]
            cell_data.setdefault(ds.name, np.split(values, cuts))
    return meshio.Mesh(g.points, cells, point_data=point_data, cell_data=cell_data,
                       field_data=msh.physical_names(g))  # fmt: skip


def _by_tag(tags: np.ndarray, ds: msh.DataSection) -> np.ndarray:
    """A data section's values for each of ``tags`` (NaN where it has none), (n,) for
    one component, else (n, c)."""
    order = np.argsort(tags, kind="stable")
    pos = np.minimum(np.searchsorted(tags[order], ds.tags), len(tags) - 1)
    ok = tags[order][pos] == ds.tags
    out = np.full((len(tags), ds.values.shape[1]), np.nan)
    out[order[pos[ok]]] = ds.values[ok]
    return out[:, 0] if out.shape[1] == 1 else out


def _gmsh_from_meshio(m: meshio.Mesh) -> msh.MshFile:
    """An MshFile (4.1 ASCII) for a meshio mesh read from another format.

    Entities: one per (dimension, gmsh:geometrical or cell block, gmsh:physical), with its
    physical tag, numbered by its gmsh:geometrical tag where that names one physical
    group; without gmsh:physical, the first integer cell data named like materials
    (``is_material_name``: medit:ref, material, ...) give the physical tags, so a material
    labelling reaches gmsh as physical groups; ``$PhysicalNames`` from field data of the
    form name -> [tag, dim]."""
    pts = np.asarray(m.points, dtype=np.float64)
    if pts.shape[1] == 2:
        pts = np.c_[pts, np.zeros(len(pts))]
    out = msh.MshFile("4.1", False, pts, np.arange(1, len(pts) + 1), [], [])
    # the physical groups: gmsh:physical, else the materials (medit:ref, material, ...)
    physical = next((k for k in ("gmsh:physical", *m.cell_data) if k in m.cell_data
                     and (k == "gmsh:physical" or is_material_name(k))), None)  # fmt: skip
    per_block = []
    for i, cb in enumerate(m.cells):
        name = cb.type
        if name not in msh.GMSH_TYPE:
            raise MeshError(f"gmsh's format cannot hold {name} cells")
        gtype = msh.GMSH_TYPE[name]
        n = len(cb.data)
        phys = _cell_ints(m, physical, i, n) if physical else None
        geo = _cell_ints(m, "gmsh:geometrical", i, n)
        keys = np.c_[geo if geo is not None else np.full(n, -1 - i), phys if phys is not None
                     else np.zeros(n, np.int64)]  # fmt: skip
        uniq, inv = np.unique(keys, axis=0, return_inverse=True) if n else (np.zeros((0, 2)), [])
        per_block.append((gtype, msh.TYPES[gtype][2], uniq, np.asarray(inv).ravel()))
    # an entity keeps its gmsh:geometrical tag where that names one physical group
    pairs: dict[tuple[int, int], set[int]] = {}
    for _, dim, uniq, _ in per_block:
        for g, p in uniq:
            pairs.setdefault((dim, int(g)), set()).add(int(p))
    ents: dict[tuple[int, int, int], int] = {}
    for (dim, g), ps in pairs.items():
        if g > 0 and len(ps) == 1:
            ents[(dim, g, ps.pop())] = g
    next_tag = {d: 1 + max([t for (dd, _, _), t in ents.items() if dd == d], default=0)
                for d in range(4)}  # fmt: skip
    tag = 1
    row_tags = []  # each block's element tags, row by row
    for i, (gtype, dim, uniq, inv) in enumerate(per_block):
        name = m.cells[i].type
        data = np.asarray(m.cells[i].data)
        row_tags.append(np.zeros(len(data), dtype=np.int64))
        for j, (g, p) in enumerate(uniq):
            key = (dim, int(g), int(p))
            if key not in ents:
                ents[key] = next_tag[dim]
                next_tag[dim] += 1
            rows = np.flatnonzero(inv == j)
            row_tags[i][rows] = np.arange(tag, tag + len(rows))
            nodes = data[rows]
            nodes = nodes[:, msh.TO_GMSH[name]] if name in msh.TO_GMSH else nodes
            out.blocks.append(
                msh.Block(
                    dim, ents[key], gtype, np.arange(tag, tag + len(rows)), nodes.astype(np.int64)
                )
            )
            tag += len(rows)
    maxdim = max((b.dim for b in out.blocks), default=0)
    top = next((b.entity for b in out.blocks if b.dim == maxdim), 1)
    out.node_blocks = [(maxdim, top, 0, len(pts), None)]
    names = {k: v for k, v in m.field_data.items() if np.asarray(v).size == 2}
    if names:
        lines = [f"{len(names)}"] + [
            f'{int(np.asarray(v)[1])} {int(np.asarray(v)[0])} "{k}"' for k, v in names.items()
        ]
        out.sections.append(("PhysicalNames", ("\n".join(lines) + "\n").encode()))
    out.sections.append(("Entities", msh.entities_body(out, ents)))
    out.sections += [("Nodes", None), ("Elements", None)]
    # the other point and cell data as gmsh fields ($NodeData, $ElementData)
    fields = [("NodeData", k, out.node_tags, np.asarray(v)) for k, v in m.point_data.items()
              if not k.startswith("gmsh:")]  # fmt: skip
    tags = np.concatenate(row_tags) if row_tags else np.zeros(0, np.int64)
    for k, parts in m.cell_data.items():
        if not k.startswith("gmsh:") and all(isinstance(a, np.ndarray) for a in parts):
            fields.append(("ElementData", k, tags, _concatenated(parts)))
    for kind, k, at, values in fields:
        if values is None or values.dtype.kind not in "biuf" or len(values) != len(at):
            continue
        values = values.reshape(len(at), -1).astype(np.float64)
        if values.shape[1] <= 9:  # gmsh's components: a scalar, a vector, a tensor
            ds = msh.DataSection(kind, k, at, values)
            out.sections.append((kind, msh.data_body(ds, out.binary)))
    return out


def _concatenated(parts: list[np.ndarray]) -> np.ndarray | None:
    """One cell data array over every block, None if the blocks' shapes differ."""
    if len({a.shape[1:] for a in parts}) > 1:
        return None
    return np.concatenate(parts) if parts else None


def _cell_ints(m, name: str, i: int, n: int) -> np.ndarray | None:
    arrays = m.cell_data.get(name)
    if arrays is None:
        return None
    a = np.asarray(arrays[i])
    if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer):
        return None
    return a.astype(np.int64)
