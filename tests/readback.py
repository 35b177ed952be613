"""Reading outputs back as users' tools read them (meshio, gmsh itself), and the
measures the battery tests compare between an input and its output. Written here
independently of odtmesh's own readers."""

from __future__ import annotations

import contextlib
import io
import warnings
from pathlib import Path

import meshio
import numpy as np

#: inputs meshio 5.3 itself cannot read (partitioned 4.1, gmsh's triangle9)
MESHIO_CANNOT_READ = {"gmsh41_partitioned", "gmsh41_p3_incomplete"}


def assert_refused(result, words: str | None, out: Path) -> None:
    """A refusal as the command line promises it: exit status 1, one line on stderr
    starting with ``odtmesh: error:`` (holding ``words``), no output written."""
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("odtmesh: error:"), result.stderr
    assert words is None or words in lines[0]
    assert not out.exists()


def read_meshio(path: Path) -> meshio.Mesh:
    """meshio's reading of ``path``, its chatter silenced."""
    with (
        warnings.catch_warnings(),
        contextlib.redirect_stdout(io.StringIO()),
        contextlib.redirect_stderr(io.StringIO()),
    ):
        warnings.simplefilter("ignore")
        return meshio.read(path)


def counts(m: meshio.Mesh) -> dict[str, int]:
    """Cells per type."""
    out: dict[str, int] = {}
    for b in m.cells:
        out[b.type] = out.get(b.type, 0) + len(b.data)
    return out


def is_gmsh(path: Path) -> bool:
    """Whether the file is a gmsh file (a ``.msh`` may also be ANSYS's)."""
    with open(path, "rb") as fh:
        return fh.read(11) == b"$MeshFormat"


def gmsh_open(path: Path) -> tuple[dict[int, int], dict[tuple[int, int], str]]:
    """What gmsh itself reads of a .msh: elements per gmsh type, and the physical
    groups (dim, tag) with their names."""
    import gmsh

    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        types = {
            int(t): len(gmsh.model.mesh.getElementsByType(t)[0])
            for t in gmsh.model.mesh.getElementTypes()
        }
        groups = {
            (d, t): gmsh.model.getPhysicalName(d, t) for d, t in gmsh.model.getPhysicalGroups()
        }
        return types, groups
    finally:
        gmsh.finalize()


def vtk_read(path: Path) -> tuple[int, int, str]:
    """What VTK's own XML reader (ParaView's) reads of a .vtu: points, cells, and the
    type of the connectivity array as stored."""
    import re

    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader

    r = vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    grid = r.GetOutput()
    head = Path(path).read_bytes()[:200_000].decode(errors="replace")
    found = re.search(r'<DataArray[^>]*type="(\w+)"[^>]*Name="connectivity"', head) or re.search(
        r'<DataArray[^>]*Name="connectivity"[^>]*type="(\w+)"', head
    )
    return grid.GetNumberOfPoints(), grid.GetNumberOfCells(), found.group(1) if found else ""


def measure(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Length of each segment, area of each triangle (in 2D or 3D), volume of each
    tetrahedron: unsigned."""
    x = np.asarray(points, dtype=float)[np.asarray(cells, dtype=np.int64)]
    if x.shape[1] == 2:
        return np.linalg.norm(x[:, 1] - x[:, 0], axis=1)
    if x.shape[1] == 3:
        u, v = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
        if x.shape[2] == 2:
            return 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        return 0.5 * np.linalg.norm(np.cross(u, v), axis=1)
    u, v, w = (x[:, k] - x[:, 0] for k in (1, 2, 3))
    return np.abs(np.einsum("ij,ij->i", np.cross(u, v), w)) / 6


def element_measure_by_tag(m: meshio.Mesh, kind: str) -> dict[tuple[str, int], float]:
    """For the element blocks of ``kind`` ("line" or "triangle"): the total measure of
    the elements of each value of each integer-valued cell data array, and ("", 0) the
    total of all."""
    out: dict[tuple[str, int], float] = {}
    pts = np.asarray(m.points, dtype=float)
    for i, b in enumerate(m.cells):
        if b.type != kind:
            continue
        size = measure(pts, b.data)
        out[("", 0)] = out.get(("", 0), 0.0) + float(size.sum())
        for name, parts in m.cell_data.items():
            v = np.asarray(parts[i])
            if v.ndim != 1 or len(v) != len(size):
                continue
            if not (np.issubdtype(v.dtype, np.integer) or np.all(v == np.round(v))):
                continue
            for t in np.unique(v):
                key = (name, int(t))
                out[key] = out.get(key, 0.0) + float(size[v == t].sum())
    return out


def signed_measure(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Signed area (triangles, first two coordinates) or volume (tetrahedra)."""
    x = np.asarray(points, dtype=float)[np.asarray(cells, dtype=np.int64)]
    if x.shape[1] == 3:
        u, v = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
        return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    u, v, w = (x[:, k] - x[:, 0] for k in (1, 2, 3))
    return np.einsum("ij,ij->i", np.cross(u, v), w) / 6


def faces_of(cells: np.ndarray, size: int | None = None) -> set[tuple[int, ...]]:
    """The sub-simplices of ``size`` vertices (default: the facets) of simplices, as
    sorted vertex tuples."""
    from itertools import combinations

    c = np.asarray(cells, dtype=np.int64)
    k = c.shape[1]
    size = k - 1 if size is None else size
    f = np.concatenate([c[:, list(s)] for s in combinations(range(k), size)])
    return set(map(tuple, np.sort(f, axis=1).tolist()))
