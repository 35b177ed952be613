"""A meshio mesh to a ``Mesh``: the simplex blocks (any order) and their first-order
skeleton, material labels (gmsh physical groups, ``medit:ref``, cell data named like a
material), constrained facets (line/face elements, interfaces), pins (vertex blocks,
Medit ``Corners`` and ``RequiredVertices``), line elements of a tetrahedral mesh.
"""

from __future__ import annotations

from pathlib import Path
from typing import cast

import meshio
import numpy as np

from odtmesh.errors import MeshError
from odtmesh.io import highorder, msh
from odtmesh.io.formats import format_suffix
from odtmesh.io.source import MEDIT_KEPT, Source, integer_array
from odtmesh.kernels.geometry import cell_facets, facet_keys
from odtmesh.kernels.simplex import signed_volumes
from odtmesh.mesh import Mesh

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


def medit_sections(p: Path) -> dict[str, np.ndarray]:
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
    pts, cells, labels, pinned, cons, src = extract(m, path, gmsh, material)
    keep = "higher-order cells keep their connectivity" if src.high_order is not None else None
    lines = None
    if src.line_rows is not None:
        lr = src.line_rows
        # the line blocks were read as integers (``extract``): integer_array is never None
        rows = [cast(np.ndarray, integer_array(m.cells[i].data)) for i in np.unique(lr[:, 0])]
        lines = np.concatenate([r[lr[lr[:, 0] == i, 1], :2]
                                for r, i in zip(rows, np.unique(lr[:, 0]))])  # fmt: skip
    try:
        mesh = Mesh(pts, cells, labels, pinned, cons, src, keep_topology=keep,
                    line_elements=lines)  # fmt: skip
    except MeshError as exc:
        raise MeshError(f"{where}: {exc}") from None
    if share:
        _share_cells(mesh)
    return mesh


def _family(name: str) -> int:
    """2 for triangle types, 3 for tetrahedron types (any order), 0 otherwise."""
    if name.startswith("triangle"):
        return 2
    if name.startswith("tetra"):
        return 3
    return 0


def extract(m: meshio.Mesh, path: Path | None, gmsh: msh.MshFile | None, material: str | None):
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
        a = integer_array(m.cells[i].data)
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
        data = integer_array(b.data)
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
    medit = medit_sections(path) if path is not None else {}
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


def _are_faces(tris: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Which triangles (K, 3) are faces of the tetrahedra (M, 4)."""
    if not len(tris) or not len(tets):
        return np.zeros(len(tris), dtype=bool)
    return np.isin(facet_keys(tris), facet_keys(cell_facets(tets)))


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
        ints = [integer_array(a) if a.ndim == 1 else None for a in parts]
        if any(a is None for a in ints):
            if material is not None:
                raise MeshError(f"{where}: the cell data {name!r} is not one integer per cell")
            continue
        col = np.concatenate([a for a in ints if a is not None])  # none is None here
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
    # meshio names a converted cell set by the groups it joins: "a-b-gmsh:bounding_entities"
    if low in NOT_MATERIALS or low.endswith("-gmsh:bounding_entities"):
        return False
    return any(w in low for w in MATERIAL_WORDS)
