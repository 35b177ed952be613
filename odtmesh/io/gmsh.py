"""gmsh's ``MshFile`` and meshio's mesh, each into the other: elements by gmsh type, physical
groups and their names as cell data and field data, entities kept, node and element
data sections as point and cell data.
"""

from __future__ import annotations

import meshio
import numpy as np

from odtmesh.errors import MeshError
from odtmesh.io import msh
from odtmesh.io.extract import is_material_name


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


def gmsh_to_meshio(g: msh.MshFile) -> meshio.Mesh:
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


def gmsh_from_meshio(m: meshio.Mesh) -> msh.MshFile:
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
    fields: list[tuple[str, str, np.ndarray, np.ndarray | None]]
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
