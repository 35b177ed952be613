"""The file battery: small meshes as the tools odtmesh's users mesh with write them.

gmsh (its Python API, with and without physical groups, ASCII and binary, 2.2 and 4.1,
recombined, embedded entities, holes, partitioned, second and third order, reversed
orientation), Shewchuk's Triangle (the ``triangle`` package: quality meshes, holes,
regions), scipy's Delaunay, and meshio's writers for every format that holds triangles
or tetrahedra, plus the files odtmesh must refuse in one line.

    python tests/battery.py DIR      # writes the files into DIR and lists them

``make(directory)`` returns one :class:`Case` per file; ``tests/io/test_battery.py`` smooths
each with the defaults and with ``--free-boundary`` and checks what comes back.
"""

from __future__ import annotations

import contextlib
import io
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import meshio
import numpy as np


@dataclass
class Case:
    """One input file and what the checks expect of it."""

    name: str
    path: Path
    dim: int = 2
    #: refused: the words the one-line error must contain
    refuse: str | None = None
    #: the run changes the connectivity's cell count (3D flips) or not
    options: list[str] = field(default_factory=list)
    #: higher-order: the nodes to check (curved boundary kept, midpoints)
    high_order: bool = False


def _quiet(fn: Callable[[], None]) -> None:
    with (
        warnings.catch_warnings(),
        contextlib.redirect_stdout(io.StringIO()),
        contextlib.redirect_stderr(io.StringIO()),
    ):
        warnings.simplefilter("ignore")
        fn()


# ----------------------------------------------------------------------------- gmsh


@contextlib.contextmanager
def _gmsh(name: str):
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add(name)
    try:
        yield gmsh
    finally:
        gmsh.finalize()


def _write(gmsh, path: Path, version: float = 4.1, binary: bool = False, save_all=False):
    gmsh.option.setNumber("Mesh.MshFileVersion", version)
    gmsh.option.setNumber("Mesh.Binary", int(binary))
    gmsh.option.setNumber("Mesh.SaveAll", int(save_all))
    gmsh.write(str(path))


def gmsh_square(d: Path) -> list[Case]:
    """The unit square, no physical groups (gmsh's default), every version/encoding."""
    out = []
    with _gmsh("square") as gmsh:
        gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.12)
        gmsh.model.mesh.generate(2)
        for version, binary in ((4.1, False), (4.1, True), (2.2, False), (2.2, True)):
            p = d / f"gmsh{int(version * 10)}{'b' if binary else ''}_nophys.msh"
            _write(gmsh, p, version, binary)
            out.append(Case(p.stem, p))
    return out


def gmsh_two_materials(d: Path) -> list[Case]:
    """A disc in a square, physical groups with names, curved interface; also order 2
    and 3 and 2.2."""
    out = []
    with _gmsh("two") as gmsh:
        sq = gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        disc = gmsh.model.occ.addDisk(0.5, 0.5, 0, 0.25, 0.25)
        gmsh.model.occ.fragment([(2, sq)], [(2, disc)])
        gmsh.model.occ.synchronize()
        surfs = [t for _, t in gmsh.model.getEntities(2)]
        inner = min(surfs, key=lambda s: gmsh.model.occ.getMass(2, s))
        outer = [s for s in surfs if s != inner]
        gmsh.model.addPhysicalGroup(2, [inner], 1, "inclusion")
        gmsh.model.addPhysicalGroup(2, outer, 2, "matrix")
        gmsh.model.addPhysicalGroup(1, [c for _, c in gmsh.model.getBoundary([(2, inner)])], 10,
                                    "interface")  # fmt: skip
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.1)
        gmsh.model.mesh.generate(2)
        for version, binary in ((4.1, False), (2.2, True)):
            p = d / f"gmsh{int(version * 10)}{'b' if binary else ''}_materials.msh"
            _write(gmsh, p, version, binary)
            out.append(Case(p.stem, p))
        gmsh.model.mesh.setOrder(2)
        p = d / "gmsh41_p2_materials.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, high_order=True))
        gmsh.model.mesh.setOrder(3)
        p = d / "gmsh41_p3_materials.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, high_order=True))
    return out


def gmsh_incomplete(d: Path) -> list[Case]:
    """Incomplete (serendipity) order 3 triangles, gmsh's triangle9."""
    with _gmsh("inc") as gmsh:
        gmsh.model.occ.addDisk(0, 0, 0, 1, 0.6)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.2)
        gmsh.option.setNumber("Mesh.SecondOrderIncomplete", 1)
        gmsh.model.mesh.generate(2)
        gmsh.model.mesh.setOrder(3)
        p = d / "gmsh41_p3_incomplete.msh"
        _write(gmsh, p)
    return [Case(p.stem, p, high_order=True)]


def gmsh_recombined(d: Path) -> list[Case]:
    """Two squares, one recombined into quadrangles: triangles and quads in one file;
    and a fully recombined square (quadrangles only: refused)."""
    out = []
    with _gmsh("rec") as gmsh:
        a = gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        b = gmsh.model.occ.addRectangle(1, 0, 0, 1, 1)
        gmsh.model.occ.fragment([(2, a)], [(2, b)])
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.15)
        gmsh.model.mesh.setRecombine(2, a)
        gmsh.model.mesh.generate(2)
        p = d / "gmsh41_partly_recombined.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p))
    with _gmsh("quads") as gmsh:
        gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.15)
        gmsh.option.setNumber("Mesh.RecombineAll", 1)
        gmsh.model.mesh.generate(2)
        p = d / "gmsh41_quads_only.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, refuse="quad"))
    return out


def gmsh_embedded(d: Path) -> list[Case]:
    """A square with a hole, an embedded point and an embedded curve, SaveAll."""
    with _gmsh("emb") as gmsh:
        r = gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        h = gmsh.model.occ.addDisk(0.7, 0.7, 0, 0.12, 0.12)
        gmsh.model.occ.cut([(2, r)], [(2, h)])
        pt = gmsh.model.occ.addPoint(0.3, 0.3, 0)
        a = gmsh.model.occ.addPoint(0.2, 0.6, 0)
        b = gmsh.model.occ.addPoint(0.45, 0.8, 0)
        ln = gmsh.model.occ.addLine(a, b)
        gmsh.model.occ.synchronize()
        s = gmsh.model.getEntities(2)[0][1]
        gmsh.model.mesh.embed(0, [pt], 2, s)
        gmsh.model.mesh.embed(1, [ln], 2, s)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.08)
        gmsh.model.mesh.generate(2)
        p = d / "gmsh41_embedded_hole.msh"
        _write(gmsh, p, save_all=True)
        q = d / "gmsh22_embedded_hole.msh"
        _write(gmsh, q, 2.2, save_all=True)
    return [Case(p.stem, p), Case(q.stem, q)]


def gmsh_partitioned(d: Path) -> list[Case]:
    """A square with physical groups, partitioned in 3 (4.1 and 2.2)."""
    out = []
    with _gmsh("part") as gmsh:
        r = gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [r], 5, "domain")
        gmsh.model.addPhysicalGroup(1, [1, 2, 3, 4], 7, "wall")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.1)
        gmsh.model.mesh.generate(2)
        gmsh.model.mesh.partition(3)
        for version in (4.1, 2.2):
            p = d / f"gmsh{int(version * 10)}_partitioned.msh"
            _write(gmsh, p, version)
            out.append(Case(p.stem, p))
    return out


def gmsh_clockwise(d: Path) -> list[Case]:
    """A surface whose normal is -z: clockwise triangles."""
    with _gmsh("cw") as gmsh:
        gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.12)
        gmsh.model.mesh.generate(2)
        gmsh.model.mesh.reverse([(2, 1)])
        p = d / "gmsh41_clockwise.msh"
        _write(gmsh, p)
    return [Case(p.stem, p)]


def gmsh_boxes(d: Path) -> list[Case]:
    """Tetrahedra: a cube without physical groups (4.1 ASCII/binary, 2.2); a box minus a
    sphere with two physical volumes... and its second-order version (tetra10); a cube
    with a curve embedded in it, second order without physical groups (line3 on every
    curve) and first order with a physical volume and curve."""
    out = []
    with _gmsh("cube") as gmsh:
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.25)
        gmsh.model.mesh.generate(3)
        for version, binary in ((4.1, False), (4.1, True), (2.2, False)):
            p = d / f"gmsh{int(version * 10)}{'b' if binary else ''}_cube.msh"
            _write(gmsh, p, version, binary)
            out.append(Case(p.stem, p, dim=3))
    with _gmsh("holed") as gmsh:
        bx = gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        sp = gmsh.model.occ.addSphere(0.5, 0.5, 0.5, 0.25)
        gmsh.model.occ.cut([(3, bx)], [(3, sp)])
        gmsh.model.occ.synchronize()
        vol = gmsh.model.getEntities(3)[0][1]
        gmsh.model.addPhysicalGroup(3, [vol], 1, "solid")
        gmsh.model.addPhysicalGroup(2, [s for _, s in gmsh.model.getEntities(2)], 2, "skin")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.2)
        gmsh.model.mesh.generate(3)
        p = d / "gmsh41_box_minus_sphere.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, dim=3))
        gmsh.model.mesh.setOrder(2)
        p = d / "gmsh41_box_minus_sphere_p2.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, dim=3, high_order=True))
    with _gmsh("wire") as gmsh:  # a curve embedded in a volume; and gmsh's default P2
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        a = gmsh.model.occ.addPoint(0.2, 0.5, 0.5)
        b = gmsh.model.occ.addPoint(0.8, 0.5, 0.5)
        wire = gmsh.model.occ.addLine(a, b)
        gmsh.model.occ.synchronize()
        gmsh.model.mesh.embed(1, [wire], 3, 1)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
        p = d / "gmsh41_cube_wire_p2_nophys.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, dim=3, high_order=True))
        gmsh.model.mesh.setOrder(1)
        gmsh.model.addPhysicalGroup(3, [1], 1, "solid")
        gmsh.model.addPhysicalGroup(1, [wire], 2, "wire")
        p = d / "gmsh41_cube_wire.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, dim=3))
    with _gmsh("hex") as gmsh:
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.34)
        gmsh.option.setNumber("Mesh.RecombineAll", 1)
        gmsh.option.setNumber("Mesh.Recombine3DAll", 1)
        gmsh.model.mesh.setTransfiniteAutomatic()
        gmsh.model.mesh.generate(3)
        p = d / "gmsh41_hexahedra.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, dim=3, refuse="hexahedron"))
    with _gmsh("sphere") as gmsh:
        gmsh.model.occ.addSphere(0, 0, 0, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.4)
        gmsh.model.mesh.generate(2)
        p = d / "gmsh41_sphere_surface.msh"
        _write(gmsh, p)
        out.append(Case(p.stem, p, refuse="not planar"))
    return out


def gmsh_converted(d: Path) -> list[Case]:
    """A gmsh box minus a sphere (tetrahedra, boundary triangles with their physical and
    geometrical tags, named groups) as meshio converts it to the other formats users
    hand to odtmesh: VTK, Medit, MED, XDMF, Exodus, Abaqus, Nastran, Ansys, Kratos,
    PERMAS, gmsh 2.2 (and gmsh's own SU2 file); and a 2D mesh with materials as
    meshio writes gmsh 2.2 and Ansys."""
    out = []
    with _gmsh("conv") as gmsh:
        bx = gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        sp = gmsh.model.occ.addSphere(0.5, 0.5, 0.5, 0.25)
        gmsh.model.occ.cut([(3, bx)], [(3, sp)])
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [gmsh.model.getEntities(3)[0][1]], 1, "solid")
        faces = [s for _, s in gmsh.model.getEntities(2)]
        hole = next(f for f in faces if gmsh.model.getType(2, f) == "Sphere")
        gmsh.model.addPhysicalGroup(2, [f for f in faces if f != hole], 2, "walls")
        gmsh.model.addPhysicalGroup(2, [hole], 3, "hole")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.model.mesh.generate(3)
        src = d / "conv3d_src.msh"
        _write(gmsh, src)
        p = d / "gmsh_box_minus_sphere.su2"  # gmsh's own SU2 writer: markers from groups
        gmsh.write(str(p))
        out.append(Case(p.name, p, dim=3))
    m3 = _by_type(_read_quiet(src))
    m2 = _by_type(_read_quiet(d / "gmsh41_materials.msh"))
    for m, dim, formats in ((m3, 3, CONVERTED_3D), (m2, 2, CONVERTED_2D)):
        for sfx, fmt in formats:
            p = d / (f"conv{dim}d" + sfx)
            # Ansys holds no lines or points
            mm = _by_type(m, ("triangle", "tetra")) if fmt == "ansys" else m
            _quiet(lambda p=p, fmt=fmt, mm=mm: meshio.write(p, mm, file_format=fmt))
            out.append(Case(p.name, p, dim=dim))
    return out


#: (suffix, meshio format) of the box minus a sphere's conversions
CONVERTED_3D = [
    (".vtu", "vtu"), (".vtk", "vtk"), (".mesh", "medit"), (".med", "med"), (".xdmf", "xdmf"),
    (".exo", "exodus"), (".inp", "abaqus"), (".bdf", "nastran"), ("_ansys.msh", "ansys"),
    (".mdpa", "mdpa"), (".post", "permas"),
    ("_gmsh22.msh", "gmsh22"),
]  # fmt: skip
CONVERTED_2D = [("_gmsh22.msh", "gmsh22"), ("_ansys.msh", "ansys")]


def _by_type(m: meshio.Mesh, only: tuple[str, ...] | None = None) -> meshio.Mesh:
    """``m`` with one block per cell type (gmsh's reader gives one per entity, which
    MED and others refuse; ``only`` these types) and without meshio's gmsh:dim_tags (its
    medit writer fails on it), as a user's conversion script writes it."""
    types = [t for t in dict.fromkeys(b.type for b in m.cells) if only is None or t in only]
    cells = [(t, np.vstack([b.data for b in m.cells if b.type == t])) for t in types]
    data = {
        k: [np.concatenate([v[i] for i, b in enumerate(m.cells) if b.type == t]) for t in types]
        for k, v in m.cell_data.items()
    }
    return meshio.Mesh(m.points, cells, cell_data=data)


def _read_quiet(path: Path) -> meshio.Mesh:
    out: list[meshio.Mesh] = []
    _quiet(lambda: out.append(meshio.read(path)))
    return out[0]


def pygmsh_meshes(d: Path) -> list[Case]:
    """pygmsh's meshes as its users save them (``mesh.write``: meshio's writers, gmsh's
    unsigned connectivity): a geo box and L-shape, an OCC disk, as .vtu and as .msh."""
    import pygmsh

    out = []
    with pygmsh.geo.Geometry() as geom:
        geom.add_box(0, 1, 0, 1, 0, 1, mesh_size=0.3)
        box = geom.generate_mesh()
    with pygmsh.geo.Geometry() as geom:
        geom.add_polygon([[0, 0], [1, 0], [1, 0.5], [0.5, 0.5], [0.5, 1], [0, 1]],
                         mesh_size=0.1)  # fmt: skip
        ell = geom.generate_mesh()
    with pygmsh.occ.Geometry() as geom:
        geom.characteristic_length_max = 0.2
        geom.add_disk([0, 0], 1.0)
        disk = geom.generate_mesh()
    for name, mesh, dim in (("box", box, 3), ("lshape", ell, 2), ("disk", disk, 2)):
        for sfx, fmt in ((".vtu", "vtu"), (".msh", "gmsh22")):
            p = d / f"pygmsh_{name}{sfx}"
            _quiet(lambda p=p, mesh=mesh, fmt=fmt: mesh.write(p, file_format=fmt))
            out.append(Case(p.stem + ("_vtu" if sfx == ".vtu" else ""), p, dim=dim))
    return out


def mmg_output(d: Path) -> list[Case]:
    """MMG3D's own output (Medit, with Corners, Ridges, RequiredVertices, references):
    the converted box minus a sphere remeshed by mmg3d_O3."""
    import subprocess

    import mmgpy

    exe = Path(mmgpy.__file__).parent / "bin" / "mmg3d_O3"
    src = d / "conv3d.mesh"
    p = d / "mmg3d_out.mesh"
    subprocess.run([str(exe), "-in", str(src), "-out", str(p), "-hmax", "0.3", "-v", "-1"],
                   check=True, capture_output=True)  # fmt: skip
    return [Case(p.stem, p, dim=3)]


# --------------------------------------------------------------------- Triangle, scipy


def triangle_meshes(d: Path) -> list[Case]:
    """Triangle's quality mesh of the square, and one with a hole and two regions (the
    region attributes as cell data)."""
    import triangle

    sq = {
        "vertices": np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),
        "segments": np.array([[0, 1], [1, 2], [2, 3], [3, 0]]),
    }
    t = triangle.triangulate(sq, "pqa0.002")
    p = d / "triangle_quality.vtu"
    _quiet(lambda: meshio.write(p, meshio.Mesh(t["vertices"], [("triangle", t["triangles"])])))
    # outer square, inner square hole, a dividing segment making two regions
    v = np.array(
        [[0, 0], [2, 0], [2, 1], [0, 1], [0.3, 0.3], [0.6, 0.3], [0.6, 0.6], [0.3, 0.6],
         [1, 0], [1, 1]], float)  # fmt: skip
    seg = np.array([[0, 8], [8, 1], [1, 2], [2, 9], [9, 3], [3, 0], [4, 5], [5, 6], [6, 7],
                    [7, 4], [8, 9]])  # fmt: skip
    geo = {
        "vertices": v,
        "segments": seg,
        "holes": np.array([[0.45, 0.45]]),
        "regions": np.array([[0.8, 0.5, 1, 0], [1.5, 0.5, 2, 0]]),
    }
    t = triangle.triangulate(geo, "pqAa0.004")
    attr = t["triangle_attributes"][:, 0]
    q = d / "triangle_regions_hole.vtu"
    m = meshio.Mesh(
        t["vertices"], [("triangle", t["triangles"])], cell_data={"triangle_attributes": [attr]}
    )
    _quiet(lambda: meshio.write(q, m))
    return [Case(p.stem, p), Case(q.stem, q)]


def scipy_meshes(d: Path) -> list[Case]:
    """scipy Delaunay of random points in the square with jittered boundary points (a
    jagged boundary), and a random cube of tetrahedra."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(7)
    side = np.linspace(0, 1, 13)[1:-1]
    bnd = np.r_[
        np.c_[side, 0 * side], np.c_[side, 0 * side + 1], np.c_[0 * side, side],
        np.c_[0 * side + 1, side], [[0, 0], [1, 0], [1, 1], [0, 1]],
    ]  # fmt: skip
    bnd[:-4] += rng.normal(0, 0.01, bnd[:-4].shape) * (bnd[:-4] % 1 != 0)
    pts = np.r_[bnd, rng.uniform(0.05, 0.95, (150, 2))]
    tri = Delaunay(pts).simplices
    p = d / "scipy_jagged.vtu"
    _quiet(lambda: meshio.write(p, meshio.Mesh(pts, [("triangle", tri)])))
    g = np.linspace(0, 1, 4)
    cube = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    pts3 = np.r_[cube, rng.uniform(0.1, 0.9, (80, 3))]
    q = d / "scipy_cube.vtu"
    _quiet(lambda: meshio.write(q, meshio.Mesh(pts3, [("tetra", _delaunay3(pts3))])))
    return [Case(p.stem, p), Case(q.stem, q, dim=3)]


# ------------------------------------------------------------------ meshio's writers


def _delaunay3(pts: np.ndarray) -> np.ndarray:
    """scipy's Delaunay tetrahedra without the flat ones it makes of coplanar points."""
    from scipy.spatial import Delaunay

    cells = Delaunay(pts).simplices
    x = pts[cells]
    vol = np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])
    return cells[np.abs(vol) > 1e-12]


#: formats meshio writes and reads back with triangles (suffix: point/cell data kept)
MESHIO_2D = [
    ".vtu", ".vtk", ".xdmf", ".med", ".hmf", ".exo", ".mesh", ".meshb", ".vol", ".vol.gz",
    ".dato.gz", ".post", ".inp", ".bdf", ".nas", ".avs", ".tec", ".mdpa", ".obj", ".off",
    ".ply", ".stl", ".wkt",
]  # fmt: skip
MESHIO_3D = [".vtu", ".vtk", ".xdmf", ".med", ".mesh", ".meshb", ".node", ".vol", ".inp",
             ".avs", ".su2", ".exo"]  # fmt: skip


def _base2d():
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(3)
    g = np.linspace(0, 1, 9)
    bnd = np.array([[x, y] for x in g for y in g if x in (0, 1) or y in (0, 1)])
    pts = np.r_[bnd, rng.uniform(0.05, 0.95, (90, 2))]
    tri = Delaunay(pts).simplices
    mat = (pts[tri].mean(axis=1)[:, 0] > 0.5).astype(np.int64) + 1
    return pts, tri, mat


def meshio_formats(d: Path) -> list[Case]:
    """One 2D mesh (with point data, an integer material and float cell data) through
    each meshio writer; one tetrahedral mesh through the 3D ones; and the variants real
    tools write: unsigned connectivity, VTK's vtkOriginalCellIds, 2D points."""

    out = []
    pts, tri, mat = _base2d()
    p3 = np.c_[pts, np.zeros(len(pts))]
    m = meshio.Mesh(
        p3,
        [("triangle", tri)],
        point_data={"u": pts[:, 0] ** 2},
        cell_data={"material": [mat], "q": [np.arange(len(tri)) * 0.5]},
    )
    for sfx in MESHIO_2D:
        p = d / ("meshio2d" + sfx)
        _quiet(lambda p=p: meshio.write(p, m))
        out.append(Case(p.name, p))
    # unsigned connectivity (pygmsh, gmsh's API arrays): meshio reads UInt64 back as float
    p = d / "meshio2d_uint64.vtu"
    _quiet(lambda: meshio.write(p, meshio.Mesh(p3, [("triangle", tri.astype(np.uint64))])))
    out.append(Case(p.stem, p))
    # an id per cell is data, not a material
    p = d / "meshio2d_cell_ids.vtu"
    ids = {"vtkOriginalCellIds": [np.arange(len(tri))]}
    _quiet(lambda: meshio.write(p, meshio.Mesh(p3, [("triangle", tri)], cell_data=ids)))
    out.append(Case(p.stem, p))
    rng = np.random.default_rng(5)
    g = np.linspace(0, 1, 4)
    cube = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    q = np.r_[cube, rng.uniform(0.1, 0.9, (60, 3))]
    tet = _delaunay3(q)
    tmat = (q[tet].mean(axis=1)[:, 2] > 0.5).astype(np.int64) + 1
    m3 = meshio.Mesh(q, [("tetra", tet)], point_data={"u": q[:, 0]},
                     cell_data={"material": [tmat]})  # fmt: skip
    for sfx in MESHIO_3D:
        p = d / ("meshio3d" + sfx)
        mesh = m3 if sfx not in (".su2",) else meshio.Mesh(q, [("tetra", tet)])
        _quiet(lambda p=p, mesh=mesh: meshio.write(p, mesh))
        out.append(Case(p.name, p, dim=3))
    return out


GENERATORS = [
    gmsh_square, gmsh_two_materials, gmsh_incomplete, gmsh_recombined, gmsh_embedded,
    gmsh_partitioned, gmsh_clockwise, gmsh_boxes, triangle_meshes, scipy_meshes,
    meshio_formats, gmsh_converted, pygmsh_meshes, mmg_output,
]  # fmt: skip


def names() -> list[str]:
    """The case names, known before the files are written (a test checks them against
    ``make``), for parametrising tests."""
    return [
        "gmsh41_nophys", "gmsh41b_nophys", "gmsh22_nophys", "gmsh22b_nophys",
        "gmsh41_materials", "gmsh22b_materials", "gmsh41_p2_materials",
        "gmsh41_p3_materials", "gmsh41_p3_incomplete", "gmsh41_partly_recombined",
        "gmsh41_quads_only", "gmsh41_embedded_hole", "gmsh22_embedded_hole",
        "gmsh41_partitioned", "gmsh22_partitioned", "gmsh41_clockwise", "gmsh41_cube",
        "gmsh41b_cube", "gmsh22_cube", "gmsh41_box_minus_sphere",
        "gmsh41_box_minus_sphere_p2", "gmsh41_cube_wire_p2_nophys", "gmsh41_cube_wire",
        "gmsh41_hexahedra", "gmsh41_sphere_surface",
        "triangle_quality", "triangle_regions_hole", "scipy_jagged", "scipy_cube",
        *("meshio2d" + s for s in MESHIO_2D),
        "meshio2d_uint64", "meshio2d_cell_ids",
        *("meshio3d" + s for s in MESHIO_3D),
        "gmsh_box_minus_sphere.su2", *("conv3d" + s for s, _ in CONVERTED_3D),
        *("conv2d" + s for s, _ in CONVERTED_2D),
        *(f"pygmsh_{n}{s}" for n in ("box", "lshape", "disk") for s in ("", "_vtu")),
        "mmg3d_out",
    ]  # fmt: skip


def make(directory: Path) -> list[Case]:
    """Write every file of the battery into ``directory``; one Case per file."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    cases = []
    for gen in GENERATORS:
        cases += gen(directory)
    return cases


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/battery.py DIR")
    for c in make(Path(sys.argv[1])):
        print(f"{c.path}  {c.dim}D" + (f"  refused ({c.refuse})" if c.refuse else ""))
