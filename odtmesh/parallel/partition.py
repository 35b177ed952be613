"""Partitioned meshes: METIS parts and the pieces that carry them.

Simplices (the triangles or tetrahedra) are assigned to parts by METIS on their facet
graph (``pymetis``), balanced by cell count. Every other element (boundary lines and
faces, vertex elements, ...) goes with the lowest part that holds all its nodes, so a
boundary line travels with the triangle it bounds. Points in no element go to part 0.
A piece (``odtmesh.io.pvtu``) is a meshio mesh of some of the cells and the points they
use, tied to the whole by global ids; on disk a partitioned mesh is a ``.pvtu``.
"""

from __future__ import annotations

from collections.abc import Sequence

import meshio
import numpy as np

from odtmesh.errors import OdtmeshError
from odtmesh.io.pvtu import GLOBAL_CELL, GLOBAL_POINT, OWNER


def top_family(m: meshio.Mesh) -> str:
    """ "tetra" if the mesh has tetrahedra (of any order), else "triangle"."""
    return "tetra" if any(b.type.startswith("tetra") for b in m.cells) else "triangle"


def main_blocks(m: meshio.Mesh) -> list[int]:
    """The indices of the simplex blocks (the cells that are smoothed)."""
    fam = top_family(m)
    return [i for i, b in enumerate(m.cells) if b.type.startswith(fam)]


def simplices(m: meshio.Mesh) -> np.ndarray:
    """The vertices (int64) of the simplices of all main blocks, in order; higher-order
    nodes left out."""
    k = 4 if top_family(m) == "tetra" else 3
    blocks = main_blocks(m)
    if not blocks:
        return np.zeros((0, k), dtype=np.int64)
    return np.concatenate([np.asarray(m.cells[i].data)[:, :k] for i in blocks]).astype(np.int64)


def metis_parts(m: meshio.Mesh, nparts: int) -> np.ndarray:
    """The part of each simplex (the main blocks in order), by METIS on the graph of
    simplices sharing a facet, balanced by cell count."""
    from odtmesh.kernels.topology import facet_neighbours

    cells = simplices(m)
    if nparts == 1 or len(cells) <= 1:
        return np.zeros(len(cells), dtype=np.int64)
    if nparts > len(cells):
        raise OdtmeshError(f"cannot make {nparts} parts of {len(cells)} cells")
    try:
        import pymetis
    except ImportError:
        raise OdtmeshError("partitioning needs METIS: pip install 'odtmesh[mpi]'") from None

    nbr, _, _ = facet_neighbours(np.ascontiguousarray(cells), len(m.points))
    nbr = np.asarray(nbr)
    valid = nbr >= 0
    xadj = np.concatenate([[0], np.cumsum(valid.sum(axis=1))]).astype(np.int64)
    adjncy = nbr[valid].astype(np.int64)
    _, membership = pymetis.part_graph(nparts, pymetis.CSRAdjacency(xadj, adjncy))
    part = np.asarray(membership, dtype=np.int64)
    if len(np.unique(part)) < nparts:
        raise OdtmeshError(f"METIS left a part empty: {nparts} parts of {len(cells)} cells")
    return part


def element_groups(m: meshio.Mesh, cell_group: np.ndarray) -> list[np.ndarray]:
    """Spread a group per simplex (``cell_group``, the main blocks in order) to every
    block: another element takes the lowest group among the simplices' groups that hold
    all its nodes; one no group holds all of takes its first node's lowest group, a
    point in no simplex group 0."""
    blocks = main_blocks(m)
    simplex_groups: dict[int, np.ndarray] = {}
    at = 0
    for i in blocks:
        n = len(m.cells[i].data)
        simplex_groups[i] = np.asarray(cell_group[at : at + n], dtype=np.int64)
        at += n
    if len(simplex_groups) == len(m.cells):  # simplices only
        return [simplex_groups[i] for i in range(len(m.cells))]
    k = int(cell_group.max()) + 1 if len(cell_group) else 1
    nodes = np.concatenate([np.asarray(m.cells[i].data, dtype=np.int64).ravel() for i in blocks])
    per = np.concatenate(
        [np.repeat(simplex_groups[i], np.asarray(m.cells[i].data).shape[1]) for i in blocks]
    )
    keys = np.unique(nodes * k + per)
    groups: list[np.ndarray] = []
    for i, b in enumerate(m.cells):
        if i in simplex_groups:
            groups.append(simplex_groups[i])
            continue
        data = np.asarray(b.data, dtype=np.int64).reshape(len(b.data), -1)
        first = data[:, 0]
        lo = np.searchsorted(keys, first * k)
        hi = np.searchsorted(keys, (first + 1) * k)
        best = np.full(len(data), k, dtype=np.int64)
        for j in range(int((hi - lo).max()) if len(data) else 0):
            has = np.flatnonzero((lo + j < hi) & (best == k))
            g = keys[lo[has] + j] - first[has] * k
            ok = np.ones(len(has), dtype=bool)
            for c in range(1, data.shape[1]):
                key = data[has, c] * k + g
                pos = np.minimum(np.searchsorted(keys, key), len(keys) - 1)
                ok &= keys[pos] == key
            best[has[ok]] = g[ok]
        none = best == k
        best[none] = np.where(
            hi[none] > lo[none], keys[np.minimum(lo[none], len(keys) - 1)] - first[none] * k, 0
        )
        groups.append(best)
    return groups


def select(m: meshio.Mesh, rows: Sequence[np.ndarray], points: np.ndarray | None = None):
    """The piece of ``m`` holding rows ``rows[i]`` of each block i and the points they
    use (and the points ``points``), with its point data and cell data; empty blocks
    are left out."""
    used = [np.asarray(b.data)[r].ravel() for b, r in zip(m.cells, rows)]
    if points is not None:
        used.append(np.asarray(points))
    kept = np.zeros(len(m.points), dtype=bool)
    for u in used:
        kept[u] = True
    keep = np.flatnonzero(kept)
    local = np.full(len(m.points), -1, dtype=np.int64)
    local[keep] = np.arange(len(keep))
    cells, taken = [], []
    for i, (b, r) in enumerate(zip(m.cells, rows)):
        if len(r):
            data = local[np.asarray(b.data)[r]]
            cells.append(meshio.CellBlock(b.type, data.astype(np.asarray(b.data).dtype)))
            taken.append(i)
    cell_data = {
        name: [np.asarray(arrays[i])[rows[i]] for i in taken]
        for name, arrays in m.cell_data.items()
    }
    point_data = {name: np.asarray(v)[keep] for name, v in m.point_data.items()}
    return meshio.Mesh(
        np.asarray(m.points)[keep], cells, point_data=point_data, cell_data=cell_data
    )


def split(m: meshio.Mesh, nparts: int) -> list[meshio.Mesh]:
    """The ``nparts`` pieces of a whole mesh (METIS), with the global ids and owners."""
    m = with_global_ids(m)
    part = metis_parts(m, nparts)
    groups = element_groups(m, part)
    in_cells = np.zeros(len(m.points), dtype=bool)
    for b in m.cells:
        in_cells[np.asarray(b.data, dtype=np.int64).ravel()] = True
    loose = np.flatnonzero(~in_cells)
    pieces = [
        select(m, [np.flatnonzero(g == p) for g in groups], loose if p == 0 else None)
        for p in range(nparts)
    ]
    return set_owners(pieces)


def with_global_ids(m: meshio.Mesh) -> meshio.Mesh:
    """``m`` with the global point and cell ids of the whole mesh (cell sets, which VTU
    cannot hold, become cell data as meshio's writers do; gmsh's own are left out)."""
    point_data = {k: np.asarray(v) for k, v in m.point_data.items() if k != "gmsh:dim_tags"}
    point_data[GLOBAL_POINT] = np.arange(len(m.points), dtype=np.int64)
    cell_data = {k: [np.asarray(a) for a in v] for k, v in m.cell_data.items()}
    for name, parts in m.cell_sets.items():
        if name.startswith("gmsh:") or name in cell_data:
            continue
        flags = []
        for b, idx in zip(m.cells, parts):
            f = np.zeros(len(b.data), dtype=np.int8)
            if idx is not None and len(idx):
                f[np.asarray(idx)] = 1
            flags.append(f)
        cell_data[name] = flags
    sizes = [len(b.data) for b in m.cells]
    starts = np.concatenate([[0], np.cumsum(sizes)])
    cell_data[GLOBAL_CELL] = [
        np.arange(starts[i], starts[i + 1], dtype=np.int64) for i in range(len(sizes))
    ]
    return meshio.Mesh(
        np.asarray(m.points),
        m.cells,
        point_data=point_data,
        cell_data=cell_data,
        field_data=dict(m.field_data),
    )


def set_owners(pieces: list[meshio.Mesh]) -> list[meshio.Mesh]:
    """Each piece's ``PointOwner``: the lowest piece (index) holding the point."""
    gids = [np.asarray(p.point_data[GLOBAL_POINT], dtype=np.int64) for p in pieces]
    size = max((int(g.max()) + 1 for g in gids if len(g)), default=0)
    owner = np.full(size, len(pieces), dtype=np.int32)
    for k in range(len(pieces) - 1, -1, -1):
        owner[gids[k]] = k
    for p, g in zip(pieces, gids):
        p.point_data[OWNER] = owner[g]
    return pieces
