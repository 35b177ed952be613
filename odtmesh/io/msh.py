"""gmsh's MSH format, versions 2.2 and 4.1, ASCII and binary, read and written by odtmesh.

meshio's gmsh writer fails on files gmsh writes by default (no physical groups,
recombined surfaces with triangles and quadrangles in one entity, partitioned meshes) and
its reader on partitioned 4.1 files. odtmesh therefore reads a ``.msh`` into an
:class:`MshFile` that keeps every section it does not change byte for byte (physical
names, entities, partitioned entities, periodic links, ghost elements, data sections,
sections of newer gmsh versions) and writes it back with the new node coordinates and
element connectivity, in the input's version and encoding.

``odtmesh.io`` turns an MshFile into the meshio mesh the rest of odtmesh works on: one
cell block per element block of the file (4.1) or per run of elements of one type (2.2),
node order as stored, cell data ``gmsh:physical`` (the entity's first physical tag, 0 if
none) and ``gmsh:geometrical`` (the entity tag), ``gmsh:partition`` for partitioned 2.2
files, and field data from ``$PhysicalNames`` (``physical_names``); and makes an MshFile
(4.1, with a ``$Entities`` section carrying the physical tags, ``entities_body``) for a
mesh read from another format. meshio itself is used in ``odtmesh.io`` only.

Layout facts are from gmsh's reference manual ("MSH file format"): in 4.1 every count and
tag of ``$Nodes`` and ``$Elements`` is a size_t, entity dimensions, tags and element
types are ints; in 2.2 binary everything in ``$Elements`` is an int.
"""

from __future__ import annotations

import io as _io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from odtmesh.errors import MeshError

#: gmsh element type -> (meshio cell type, number of nodes, dimension)
TYPES: dict[int, tuple[str, int, int]] = {
    1: ("line", 2, 1),
    2: ("triangle", 3, 2),
    3: ("quad", 4, 2),
    4: ("tetra", 4, 3),
    5: ("hexahedron", 8, 3),
    6: ("wedge", 6, 3),
    7: ("pyramid", 5, 3),
    8: ("line3", 3, 1),
    9: ("triangle6", 6, 2),
    10: ("quad9", 9, 2),
    11: ("tetra10", 10, 3),
    12: ("hexahedron27", 27, 3),
    13: ("wedge18", 18, 3),
    14: ("pyramid14", 14, 3),
    15: ("vertex", 1, 0),
    16: ("quad8", 8, 2),
    17: ("hexahedron20", 20, 3),
    18: ("wedge15", 15, 3),
    19: ("pyramid13", 13, 3),
    20: ("triangle9", 9, 2),
    21: ("triangle10", 10, 2),
    22: ("triangle12", 12, 2),
    23: ("triangle15", 15, 2),
    25: ("triangle21", 21, 2),
    26: ("line4", 4, 1),
    27: ("line5", 5, 1),
    28: ("line6", 6, 1),
    29: ("tetra20", 20, 3),
    30: ("tetra35", 35, 3),
    31: ("tetra56", 56, 3),
    36: ("quad16", 16, 2),
    37: ("quad25", 25, 2),
    38: ("quad36", 36, 2),
    42: ("triangle28", 28, 2),
    43: ("triangle36", 36, 2),
    44: ("triangle45", 45, 2),
    45: ("triangle55", 55, 2),
    46: ("triangle66", 66, 2),
    62: ("line7", 7, 1),
    63: ("line8", 8, 1),
    64: ("line9", 9, 1),
    65: ("line10", 10, 1),
    66: ("line11", 11, 1),
    71: ("tetra84", 84, 3),
    72: ("tetra120", 120, 3),
    92: ("hexahedron64", 64, 3),
    93: ("hexahedron125", 125, 3),
}
GMSH_TYPE = {name: t for t, (name, _, _) in TYPES.items()}

#: node orders that differ between gmsh and meshio (VTK): meshio row = gmsh row[perm]
TO_MESHIO = {
    "tetra10": [0, 1, 2, 3, 4, 5, 6, 7, 9, 8],
    "hexahedron20": [0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 13, 9, 16, 18, 19, 17, 10, 12, 14, 15],
    "hexahedron27": [0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 13, 9, 16, 18, 19, 17, 10, 12, 14, 15,
                     22, 23, 21, 24, 20, 25, 26],
    "wedge15": [0, 1, 2, 3, 4, 5, 6, 9, 7, 12, 14, 13, 8, 10, 11],
    "pyramid13": [0, 1, 2, 3, 4, 5, 8, 10, 6, 7, 9, 11, 12],
}  # fmt: skip
TO_GMSH = {k: list(np.argsort(v)) for k, v in TO_MESHIO.items()}


@dataclass
class Block:
    """One element block: elements of one type in one entity (2.2: a run of one type)."""

    dim: int
    entity: int
    gtype: int
    #: (n,) element tags
    tags: np.ndarray
    #: (n, k) node indices (0-based rows of MshFile.points), gmsh's node order
    nodes: np.ndarray
    #: 2.2 only: (n, t) the element's integer tags (physical, elementary, partitions...)
    extra: np.ndarray | None = None


@dataclass
class MshFile:
    """A gmsh file as read: what odtmesh changes parsed, everything else raw."""

    version: str  # "2.2" or "4.1"
    binary: bool
    points: np.ndarray  # (N, 3)
    node_tags: np.ndarray  # (N,)
    #: 4.1: (dim, entity, parametric, count, parametric coordinates or None) per node block
    node_blocks: list[tuple[int, int, int, int, np.ndarray | None]]
    blocks: list[Block]
    #: (name, body) of every other section in file order; "Nodes"/"Elements" mark
    #: where those go (body None)
    sections: list[tuple[str, bytes | None]] = field(default_factory=list)
    #: (dim, entity) -> physical tags, from $Entities / $PartitionedEntities (4.1)
    physicals: dict[tuple[int, int], list[int]] = field(default_factory=dict)
    partitioned: bool = False
    #: the nodes are no longer the file's (``with_new_nodes``)
    new_nodes: bool = False
    #: ``data_sections`` once parsed
    fields: list[DataSection] | None = field(default=None, repr=False)
    #: 4.1 with new nodes: the points in the order of $Nodes (``place_nodes``)
    node_order: np.ndarray | None = field(default=None, repr=False)


#: sections that name nodes, which no longer fit once the nodes are new
NODE_SECTIONS = ("NodeData", "ElementNodeData", "Periodic", "GhostElements")


def with_new_nodes(msh: MshFile, n: int) -> MshFile:
    """``msh`` for ``n`` new nodes (adaptation made them): tags 1..n, in 4.1 one node
    block on the first entity of the highest dimension; every other section kept (the
    physical names, entities, partitions), those that name nodes left out when written."""
    top = max((b.dim for b in msh.blocks), default=0)
    entity = next((b.entity for b in msh.blocks if b.dim == top), 1)
    return MshFile(
        msh.version, msh.binary, np.full((n, 3), np.nan), np.arange(1, n + 1, dtype=np.int64),
        [(top, entity, 0, n, None)], msh.blocks, msh.sections, msh.physicals, msh.partitioned,
        new_nodes=True, fields=data_sections(msh),
    )  # fmt: skip


def place_nodes(msh: MshFile, blocks: list[Block]) -> None:
    """Put each new node of a 4.1 file on the entity of lowest dimension whose elements
    hold it (a surface's nodes on the surface, a curve's on the curve, as gmsh does), so
    ``getNodes(dim, tag)`` finds them; nodes in no element go on the first entity of the
    highest dimension. Sets ``node_blocks`` and ``node_order``."""
    if msh.version != "4.1" or not msh.new_nodes:
        return
    n = len(msh.node_tags)
    top, first = msh.node_blocks[0][:2] if msh.node_blocks else (3, 1)
    dim = np.full(n, 4, dtype=np.int64)
    ent = np.full(n, first, dtype=np.int64)
    for b in sorted(blocks, key=lambda b: b.dim):
        nodes = np.unique(b.nodes)
        nodes = nodes[dim[nodes] > b.dim]
        dim[nodes], ent[nodes] = b.dim, b.entity
    dim[dim == 4] = top
    order = np.lexsort((np.arange(n), ent, dim))
    key = np.c_[dim[order], ent[order]]
    cut = np.flatnonzero(np.any(key[1:] != key[:-1], axis=1)) + 1
    starts = np.r_[0, cut]
    counts = np.diff(np.r_[starts, n])
    msh.node_blocks = [(int(key[s, 0]), int(key[s, 1]), 0, int(k), None)
                       for s, k in zip(starts, counts)]  # fmt: skip
    msh.node_order = order


def sniff(path: Path) -> tuple[str, bool] | None:
    """("2.2" or "4.1" or another version string, binary) if ``path`` is a gmsh file."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(256)
    except OSError:
        return None
    if not head.startswith(b"$MeshFormat"):
        return None
    lines = head.split(b"\n")
    parts = lines[1].split() if len(lines) > 1 else []
    if not parts:
        return None
    return parts[0].decode(errors="replace"), len(parts) > 1 and parts[1] == b"1"


# --------------------------------------------------------------------------- reading


class _Cursor:
    """Sequential reads from a section body, binary or ASCII tokens."""

    def __init__(self, body: bytes, binary: bool) -> None:
        self.body = body
        self.pos = 0
        self.binary = binary
        self.tok: list[bytes] = [] if binary else body.split()
        self.ti = 0

    def _take(self, n: int, dtype: str) -> np.ndarray:
        """The next n numbers (binary: of ``dtype``; ASCII: tokens, as float64)."""
        if self.binary:
            a = np.frombuffer(self.body, dtype=dtype, count=n, offset=self.pos)
            self.pos += a.nbytes
            return a
        tok = self.tok[self.ti : self.ti + n]
        self.ti += n
        if len(tok) < n:
            raise ValueError("the section ends early")
        return np.array(tok, dtype=np.float64) if n else np.zeros(0)

    def ints(self, n: int, dtype: str = "<i4") -> np.ndarray:
        return self._take(n, dtype).astype(np.int64)

    def floats(self, n: int) -> np.ndarray:
        return self._take(n, "<f8").astype(np.float64)

    def size(self, n: int = 1) -> np.ndarray:
        return self.ints(n, "<u8")

    def int1(self) -> int:
        return int(self.ints(1)[0])

    def size1(self) -> int:
        return int(self.size(1)[0])


def _sections(data: bytes) -> list[tuple[str, bytes]]:
    """The file's sections, (name, body) in order (the body excludes both marker lines)."""
    out = []
    pos = 0
    n = len(data)
    while pos < n:
        if data[pos : pos + 1] in (b"\n", b"\r", b" ", b"\t"):
            pos += 1
            continue
        if data[pos : pos + 1] != b"$":
            raise ValueError(f"unexpected data at byte {pos}")
        eol = data.find(b"\n", pos)
        eol = n if eol < 0 else eol
        name = data[pos + 1 : eol].strip().decode(errors="replace")
        end_mark = b"$End" + name.encode()
        end = data.find(b"\n" + end_mark, eol)
        if end < 0:
            raise ValueError(f"section ${name} has no ${'End' + name}")
        out.append((name, data[eol + 1 : end + 1]))
        pos = end + 1 + len(end_mark)
    return out


def read(path: Path) -> MshFile:
    """Read a gmsh 2.2 or 4.1 file (ASCII or binary). Raises MeshError."""
    try:
        data = Path(path).read_bytes()
        return _parse(data)
    except MeshError:
        raise
    except (ValueError, IndexError, KeyError, OverflowError) as exc:
        raise MeshError(f"cannot read '{path}': not a valid gmsh file ({exc})") from None


def _parse(data: bytes) -> MshFile:
    secs = _sections(data)
    if not secs or secs[0][0] != "MeshFormat":
        raise ValueError("no $MeshFormat")
    head = secs[0][1].split(b"\n")[0].split()
    version, binary = head[0].decode(), len(head) > 1 and head[1] == b"1"
    if binary and len(head) > 2 and head[2] != b"8":
        raise MeshError(f"gmsh binary files with data size {head[2].decode()} are not supported")
    if version not in ("2.2", "4.1"):
        raise MeshError(
            f"gmsh format {version} is not supported (odtmesh reads 2.2 and 4.1; "
            "gmsh -save -format msh41 converts)"
        )
    if binary:
        body = secs[0][1]
        nl = body.find(b"\n")
        if np.frombuffer(body, dtype="<i4", count=1, offset=nl + 1)[0] != 1:
            raise MeshError("big-endian gmsh binary files are not supported")
    msh = MshFile(version, binary, np.zeros((0, 3)), np.zeros(0, np.int64), [], [])
    elements = None
    for name, body in secs[1:]:
        if name == "Nodes":
            _read_nodes(msh, body)
            msh.sections.append((name, None))
        elif name == "Elements":
            elements = body
            msh.sections.append((name, None))
        else:
            if name == "Entities" and version == "4.1":
                msh.physicals.update(_entity_physicals(body, binary, False))
            elif name == "PartitionedEntities":
                msh.physicals.update(_entity_physicals(body, binary, True))
                msh.partitioned = True
            msh.sections.append((name, body))
    if not len(msh.node_tags) or elements is None:
        raise MeshError("the gmsh file has no $Nodes or no $Elements")
    index = _node_index(msh.node_tags)
    if version == "4.1":
        _read_elements41(msh, elements, index)
    else:
        _read_elements22(msh, elements, index)
    return msh


def _node_index(tags: np.ndarray):
    """A function from node tags to row indices."""
    hi = int(tags.max())
    if hi < 4 * len(tags) + 1024:
        lut = np.full(hi + 1, -1, dtype=np.int64)
        lut[tags] = np.arange(len(tags))

        def look(t: np.ndarray) -> np.ndarray:
            if t.size and (t.min() < 0 or t.max() > hi):
                raise ValueError("an element refers to a node that does not exist")
            r = lut[t]
            if r.size and r.min() < 0:
                raise ValueError("an element refers to a node that does not exist")
            return r

        return look
    order = np.argsort(tags)
    st = tags[order]

    def look_sorted(t: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(st, t), 0, len(st) - 1)
        if t.size and not np.array_equal(st[i], t):
            raise ValueError("an element refers to a node that does not exist")
        return order[i]

    return look_sorted


def _read_nodes(msh: MshFile, body: bytes) -> None:
    if msh.version == "2.2":
        if msh.binary:
            nl = body.find(b"\n")
            n = int(body[:nl])
            rec = np.frombuffer(
                body, dtype=np.dtype([("t", "<i4"), ("x", "<f8", 3)]), count=n, offset=nl + 1
            )
            msh.node_tags = rec["t"].astype(np.int64)
            msh.points = rec["x"].astype(np.float64)
        else:
            c = _Cursor(body, False)
            n = c.int1()
            a = c.floats(4 * n).reshape(n, 4)
            msh.node_tags = a[:, 0].astype(np.int64)
            msh.points = a[:, 1:].copy()
        return
    c = _Cursor(body, msh.binary)
    nblocks, n, _, _ = (int(x) for x in c.size(4))
    tags, pts = [], []
    for _ in range(nblocks):
        dim, ent, par = (int(x) for x in c.ints(3))
        k = c.size1()
        tags.append(c.size(k))
        ncoord = 3 + (dim if par else 0)
        xyz = c.floats(k * ncoord).reshape(k, ncoord)
        pts.append(xyz[:, :3])
        msh.node_blocks.append((dim, ent, par, k, xyz[:, 3:].copy() if par else None))
    msh.node_tags = np.concatenate(tags) if tags else np.zeros(0, np.int64)
    msh.points = np.concatenate(pts) if pts else np.zeros((0, 3))
    if len(msh.node_tags) != n:
        raise ValueError(f"$Nodes announces {n} nodes but holds {len(msh.node_tags)}")


def _entity_physicals(body: bytes, binary: bool, partitioned: bool) -> dict:
    """(dim, tag) -> physical tags of every entity of a 4.1 $Entities or
    $PartitionedEntities section."""
    c = _Cursor(body, binary)
    if partitioned:
        c.size1()  # number of partitions
        nghost = c.size1()
        c.ints(2 * nghost)
    counts = [int(x) for x in c.size(4)]
    out = {}
    for dim, count in enumerate(counts):
        for _ in range(count):
            tag = c.int1()
            if partitioned:
                c.ints(2)  # parent dim, parent tag
                npart = c.size1()
                c.ints(npart)
            c.floats(3 if dim == 0 else 6)
            nphys = c.size1()
            out[(dim, tag)] = [int(x) for x in c.ints(nphys)]
            if dim > 0:
                nb = c.size1()
                c.ints(nb)
    return out


def _read_elements41(msh: MshFile, body: bytes, index) -> None:
    c = _Cursor(body, msh.binary)
    nblocks, total, _, _ = (int(x) for x in c.size(4))
    count = 0
    for _ in range(nblocks):
        dim, ent, gtype = (int(x) for x in c.ints(3))
        k = c.size1()
        if gtype not in TYPES:
            raise MeshError(f"gmsh element type {gtype} is not supported")
        nn = TYPES[gtype][1]
        a = c.size(k * (nn + 1)).reshape(k, nn + 1)
        msh.blocks.append(Block(dim, ent, gtype, a[:, 0].copy(), index(a[:, 1:]).reshape(k, nn)))
        count += k
    if count != total:
        raise ValueError(f"$Elements announces {total} elements but holds {count}")


def _read_elements22(msh: MshFile, body: bytes, index) -> None:
    nl = body.find(b"\n")
    total = int(body[:nl])
    rows: list[tuple[int, int, np.ndarray]] = []  # (gtype, ntags, (k, 1+ntags+nn) array)
    if msh.binary:
        pos = nl + 1
        got = 0
        while got < total:
            gtype, k, nt = (int(x) for x in np.frombuffer(body, "<i4", 3, pos))
            pos += 12
            if gtype not in TYPES:
                raise MeshError(f"gmsh element type {gtype} is not supported")
            w = 1 + nt + TYPES[gtype][1]
            a = np.frombuffer(body, "<i4", k * w, pos).reshape(k, w).astype(np.int64)
            pos += 4 * k * w
            rows.append((gtype, nt, a))
            got += k
    else:
        lines = body[nl + 1 :].split(b"\n")
        lines = [ln for ln in lines if ln.strip()]
        if len(lines) != total:
            raise ValueError(f"$Elements announces {total} elements but holds {len(lines)}")
        # group runs of lines with the same type and tag count, then parse each run at once
        start = 0
        while start < len(lines):
            head = lines[start].split()
            gtype, nt = int(head[1]), int(head[2])
            if gtype not in TYPES:
                raise MeshError(f"gmsh element type {gtype} is not supported")
            w = 3 + nt + TYPES[gtype][1]
            end = start + 1
            while end < len(lines):
                h = lines[end].split(None, 3)
                if h[1] != head[1] or h[2] != head[2]:
                    break
                end += 1
            tok = b" ".join(lines[start:end]).split()
            if len(tok) != w * (end - start):
                raise ValueError("an element line has the wrong number of entries")
            a = np.array(tok, dtype=np.float64).astype(np.int64).reshape(end - start, w)
            rows.append((gtype, nt, np.delete(a, [1, 2], axis=1)))
            start = end
    # merge consecutive runs of one type and tag count into blocks
    for gtype, nt, a in rows:
        last = msh.blocks[-1] if msh.blocks else None
        if (
            last is not None
            and last.extra is not None  # every 2.2 block has its integer tags
            and last.gtype == gtype
            and last.extra.shape[1] == nt
        ):
            last.tags = np.concatenate([last.tags, a[:, 0]])
            last.extra = np.concatenate([last.extra, a[:, 1 : 1 + nt]])
            last.nodes = np.concatenate([last.nodes, index(a[:, 1 + nt :])])
            continue
        ent = int(a[0, 2]) if nt >= 2 else 0
        msh.blocks.append(
            Block(TYPES[gtype][2], ent, gtype, a[:, 0].copy(), index(a[:, 1 + nt :]),
                  a[:, 1 : 1 + nt].copy())
        )  # fmt: skip


def physical_names(msh: MshFile) -> dict[str, np.ndarray]:
    """meshio's field data of $PhysicalNames: name -> [tag, dim]."""
    out = {}
    for name, body in msh.sections:
        if name != "PhysicalNames" or body is None:
            continue
        for line in body.decode(errors="replace").splitlines()[1:]:
            parts = line.split(maxsplit=2)
            if len(parts) == 3:
                out[parts[2].strip().strip('"')] = np.array([int(parts[1]), int(parts[0])])
    return out


@dataclass
class DataSection:
    """One $NodeData or $ElementData section: a field's values at nodes or elements."""

    kind: str  # "NodeData" or "ElementData"
    name: str
    #: (n,) node or element tags, (n, c) values
    tags: np.ndarray
    values: np.ndarray
    step: int = 0
    time: float = 0.0


def _data_section(kind: str, body: bytes, binary: bool) -> DataSection:
    """Parse a data section (gmsh's manual: string, real and integer tags as text lines,
    then per entry a tag and its values; binary: an int32 tag and float64 values)."""
    pos = 0

    def line() -> str:
        nonlocal pos
        eol = body.index(b"\n", pos)
        text = body[pos:eol].decode(errors="replace").strip()
        pos = eol + 1
        return text

    groups = []
    for _ in range(3):
        k = int(line())
        groups.append([line() for _ in range(k)])
    strings, reals, ints = groups
    name = strings[0].strip('"') if strings else ""
    # meshio's writer under numpy 2 stores the time as "np.float64(0.0)"
    time = float(reals[0].removeprefix("np.float64(").rstrip(")")) if reals else 0.0
    if len(ints) < 3:
        raise ValueError(f"${kind} has {len(ints)} integer tags, not 3 or more")
    step, comp, n = (int(x) for x in ints[:3])
    if binary:
        rec = np.frombuffer(body, dtype=np.dtype([("t", "<i4"), ("v", "<f8", comp)]),
                            count=n, offset=pos)  # fmt: skip
        tags, values = rec["t"].astype(np.int64), rec["v"].reshape(n, comp).astype(np.float64)
    else:
        text = body[pos:].replace(b"np.float64(", b"").replace(b")", b"")  # meshio's, as above
        a = np.array(text.split()[: n * (comp + 1)], dtype=np.float64)
        a = a.reshape(n, comp + 1)
        tags, values = a[:, 0].astype(np.int64), a[:, 1:]
    return DataSection(kind, name, tags, values, step, time)


def data_sections(msh: MshFile) -> list[DataSection]:
    """The file's $NodeData and $ElementData fields, the last time step of each name
    (a section that cannot be parsed is left out: it stays in the file as it is)."""
    if msh.fields is not None:
        return msh.fields
    last: dict[tuple[str, str], DataSection] = {}
    for name, body in msh.sections:
        ds = _parsed(name, body, msh.binary)
        if ds is not None:
            last[(name, ds.name)] = ds
    msh.fields = list(last.values())
    return msh.fields


def _parsed(name: str, body: bytes | None, binary: bool) -> DataSection | None:
    """A data section parsed, None for any other section or one that cannot be."""
    if name not in ("NodeData", "ElementData") or body is None:
        return None
    try:
        return _data_section(name, body, binary)
    except (ValueError, IndexError):
        return None


def data_body(ds: DataSection, binary: bool) -> bytes:
    """The body of a data section for ``ds`` (one string tag, its name; one real tag,
    the time; three integer tags: step, components, count)."""
    n, comp = ds.values.shape
    head = f'1\n"{ds.name}"\n1\n{ds.time!r}\n3\n{ds.step}\n{comp}\n{n}\n'.encode()
    if binary:
        rec = np.empty(n, dtype=np.dtype([("t", "<i4"), ("v", "<f8", comp)]))
        rec["t"] = ds.tags
        rec["v"] = ds.values.reshape(n, comp)
        return head + rec.tobytes() + b"\n"
    return head + _ascii_rows(np.c_[ds.tags, ds.values], int_cols=1)


# --------------------------------------------------------------------------- writing


def write(
    path, msh: MshFile, points: np.ndarray, blocks: list[Block],
    fresh: dict[tuple[str, str], DataSection] | None = None,
) -> list[str]:  # fmt: skip
    """Write ``msh`` with new ``points`` (N, 3) and element ``blocks`` (in gmsh's node
    order). Sections that name elements or nodes which are no longer the file's are
    left out, except a data section whose (kind, name) ``fresh`` holds (its values at
    the new nodes or elements), written in place of the field's last time step. Returns
    the names of the sections left out."""
    fresh = fresh or {}
    last = {(ds.kind, ds.name): ds for ds in data_sections(msh)}
    out = _io.BytesIO()
    w = out.write
    b = msh.binary
    w(b"$MeshFormat\n" + f"{msh.version} {int(b)} 8\n".encode())
    if b:
        w(np.array([1], "<i4").tobytes() + b"\n")
    w(b"$EndMeshFormat\n")
    dropped = []
    renumbered = _renumbered(msh, blocks)
    for name, body in msh.sections:
        if name == "Nodes":
            body = _nodes41(msh, points) if msh.version == "4.1" else _nodes22(msh, points)
        elif name == "Elements":
            body = _elements41(msh, blocks) if msh.version == "4.1" else _elements22(msh, blocks)
        elif (renumbered and name in ("ElementData", "ElementNodeData", "GhostElements")) or (
            msh.new_nodes and name in NODE_SECTIONS
        ):
            ds = _parsed(name, body, msh.binary)
            key = None if ds is None else (ds.kind, ds.name)
            if ds is None or key not in fresh or ds.step != last[key].step:
                dropped.append(name)
                continue
            body = data_body(fresh[key], msh.binary)
        assert body is not None  # only Nodes and Elements are kept empty, made above
        w(f"${name}\n".encode())
        w(body)
        if not body.endswith(b"\n"):
            w(b"\n")
        w(f"$End{name}\n".encode())
    Path(path).write_bytes(out.getvalue())
    return sorted(set(dropped))


def _renumbered(msh: MshFile, blocks: list[Block]) -> bool:
    """Whether the element tags of ``blocks`` differ from the file's."""
    if len(blocks) != len(msh.blocks):
        return True
    return any(not np.array_equal(a.tags, o.tags) for a, o in zip(blocks, msh.blocks))


def _nodes22(msh: MshFile, points: np.ndarray) -> bytes:
    n = len(points)
    if msh.binary:
        rec = np.empty(n, dtype=np.dtype([("t", "<i4"), ("x", "<f8", 3)]))
        rec["t"] = msh.node_tags
        rec["x"] = points
        return f"{n}\n".encode() + rec.tobytes() + b"\n"
    return f"{n}\n".encode() + _ascii_rows(np.c_[msh.node_tags, points], int_cols=1)


def _nodes41(msh: MshFile, points: np.ndarray) -> bytes:
    tags = msh.node_tags
    if msh.node_order is not None:
        tags, points = tags[msh.node_order], points[msh.node_order]
    n = len(tags)
    out = _io.BytesIO()
    head = [len(msh.node_blocks), n, int(tags.min()) if n else 0, int(tags.max()) if n else 0]
    _line(out, msh.binary, [], head)
    start = 0
    for dim, ent, par, k, pc in msh.node_blocks:
        xyz = points[start : start + k]
        moved = not np.array_equal(xyz, msh.points[start : start + k])
        if par and moved:  # the parametric coordinates no longer fit: leave them out
            par, pc = 0, None
        _line(out, msh.binary, [dim, ent, par], [k])
        t = tags[start : start + k]
        coords = xyz if not par else np.c_[xyz, pc]
        if msh.binary:
            out.write(t.astype("<u8").tobytes())
            out.write(np.ascontiguousarray(coords, dtype="<f8").tobytes())
        else:
            out.write(_ascii_rows(t[:, None], int_cols=1) + _ascii_rows(coords, int_cols=0))
        start += k
    if msh.binary:
        out.write(b"\n")
    return out.getvalue()


def _elements41(msh: MshFile, blocks: list[Block]) -> bytes:
    out = _io.BytesIO()
    alltags = np.concatenate([b.tags for b in blocks]) if blocks else np.zeros(0, np.int64)
    n = len(alltags)
    head = [len(blocks), n, int(alltags.min()) if n else 0, int(alltags.max()) if n else 0]
    _line(out, msh.binary, [], head)
    for blk in blocks:
        _line(out, msh.binary, [blk.dim, blk.entity, blk.gtype], [len(blk.tags)])
        rows = np.c_[blk.tags, msh.node_tags[blk.nodes]]
        if msh.binary:
            out.write(rows.astype("<u8").tobytes())
        else:
            out.write(_ascii_rows(rows, int_cols=rows.shape[1]))
    if msh.binary:
        out.write(b"\n")
    return out.getvalue()


def _elements22(msh: MshFile, blocks: list[Block]) -> bytes:
    total = sum(len(b.tags) for b in blocks)
    out = _io.BytesIO()
    out.write(f"{total}\n".encode())
    for blk in blocks:
        extra = blk.extra if blk.extra is not None else np.zeros((len(blk.tags), 2), np.int64)
        k = len(blk.tags)
        if not k:
            continue
        nodes = msh.node_tags[blk.nodes]
        if msh.binary:
            out.write(np.array([blk.gtype, k, extra.shape[1]], "<i4").tobytes())
            out.write(np.c_[blk.tags, extra, nodes].astype("<i4").tobytes())
        else:
            rows = np.c_[blk.tags, np.full(k, blk.gtype), np.full(k, extra.shape[1]), extra, nodes]
            out.write(_ascii_rows(rows, int_cols=rows.shape[1]))
    if msh.binary:
        out.write(b"\n")
    return out.getvalue()


def _line(out, binary: bool, ints: list[int], sizes: list[int]) -> None:
    """A header line: ints (int32 in binary) then sizes (size_t in binary)."""
    if binary:
        out.write(np.array(ints, "<i4").tobytes() + np.array(sizes, "<u8").tobytes())
    else:
        out.write((" ".join(str(int(x)) for x in [*ints, *sizes]) + "\n").encode())


def _ascii_rows(rows: np.ndarray, int_cols: int) -> bytes:
    """Rows of numbers as text lines, the first ``int_cols`` columns as integers, the
    rest as floats with 17 significant digits (exact round trip)."""
    if not len(rows):
        return b""
    buf = _io.StringIO()
    fmt = " ".join(["%d"] * int_cols + ["%.17g"] * (rows.shape[1] - int_cols))
    np.savetxt(buf, rows, fmt=fmt)
    return buf.getvalue().encode()


def entities_body(msh: MshFile, ents: dict[tuple[int, int, int], int]) -> bytes:
    """An ASCII 4.1 $Entities body: each entity's bounding box and physical tag."""
    per_dim: dict[int, list[str]] = {d: [] for d in range(4)}
    for (dim, _, phys), tag in sorted(ents.items(), key=lambda kv: (kv[0][0], kv[1])):
        nodes = np.concatenate(
            [b.nodes.ravel() for b in msh.blocks if (b.dim, b.entity) == (dim, tag)]
        )
        p = msh.points[nodes]
        ph = f"1 {phys}" if phys else "0"
        if dim == 0:
            x = p[0]
            per_dim[0].append(f"{tag} {float(x[0])!r} {float(x[1])!r} {float(x[2])!r} {ph}")
        else:
            lo, hi = p.min(axis=0), p.max(axis=0)
            box = " ".join(repr(float(v)) for v in (*lo, *hi))
            per_dim[dim].append(f"{tag} {box} {ph} 0")
        msh.physicals[(dim, tag)] = [phys] if phys else []
    lines = [" ".join(str(len(per_dim[d])) for d in range(4))]
    for d in range(4):
        lines += per_dim[d]
    return ("\n".join(lines) + "\n").encode()
