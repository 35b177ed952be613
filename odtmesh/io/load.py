"""A file into a meshio mesh (or a gmsh ``MshFile``), nothing more: meshio with one-line
errors for what it cannot read, raw VTU through ``rawvtu``, the checks that a path is a
readable file.
"""

from __future__ import annotations

import contextlib
import io as _io
import os
import warnings
from pathlib import Path

import meshio
import numpy as np

from odtmesh.errors import MeshError
from odtmesh.io import msh, rawvtu
from odtmesh.io.atomic import missing_module, one_line
from odtmesh.io.formats import format_suffix, meshio_formats
from odtmesh.io.gmsh import gmsh_to_meshio
from odtmesh.io.memory import release_free_memory
from odtmesh.io.source import integer_array


def read_meshio(p: Path, file_format: str | None = None) -> meshio.Mesh:
    """meshio's reading of p, with one-line errors."""
    check_readable(p)
    if file_format is None and not meshio_formats(p):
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
        raise MeshError(f"cannot read '{p}': {missing_module(exc, 'this format')}") from None
    except (Exception, SystemExit) as exc:  # meshio raises many kinds, and may sys.exit
        reason = one_line(exc) if not isinstance(exc, SystemExit) else ""
        said_text = " ".join(said.getvalue().split()).removeprefix("Error: ")[:300]
        reason = reason or said_text or "not a valid mesh file"
        raise MeshError(f"cannot read '{p}': {reason}") from None


def _integer_cells(m: meshio.Mesh) -> None:
    """Give every cell block of ``m`` integer connectivity: meshio reads VTK's unsigned
    arrays (UInt64, as pygmsh and gmsh's API write them) as floats, which its writers
    would then store as Float64 connectivity."""
    for b in m.cells:
        if isinstance(b.data, np.ndarray) and not np.issubdtype(b.data.dtype, np.integer):
            ints = integer_array(b.data)
            if ints is not None:
                b.data = ints


def check_readable(p: Path) -> None:
    if not p.exists():
        raise MeshError(f"cannot read '{p}': no such file")
    if p.is_dir():
        raise MeshError(f"cannot read '{p}': it is a directory")
    if not os.access(p, os.R_OK):
        raise MeshError(f"cannot read '{p}': permission denied")
    if p.stat().st_size == 0:
        raise MeshError(f"cannot read '{p}': the file is empty")


def read_any(p: Path, file_format: str | None) -> tuple[meshio.Mesh, msh.MshFile | None]:
    sniffed = msh.sniff(p) if file_format is None and p.is_file() else None
    if sniffed is not None and sniffed[0] in ("2.2", "4.1"):
        check_readable(p)
        g = msh.read(p)
        return gmsh_to_meshio(g), g
    fmt = file_format or ("gmsh" if sniffed else None)
    if (fmt or format_suffix(p).lower()) in ("vtu", ".vtu"):
        m = read_raw_vtu(p)
        if m is not None:
            return m, None
    return read_meshio(p, fmt), None


def read_raw_vtu(p: Path) -> meshio.Mesh | None:
    """A VTU file of raw appended arrays read array by array (``rawvtu``: the pieces
    odtmesh writes, and ParaView's uncompressed files); None for other VTU files, which
    meshio reads. Its reasons are one-line MeshErrors."""
    check_readable(p)
    try:
        return rawvtu.read(p)
    except MeshError as exc:
        raise MeshError(f"cannot read '{p}': {exc}") from None
    except (OSError, ValueError) as exc:
        raise MeshError(f"cannot read '{p}': {one_line(exc)}") from None
