"""Formats by name: the suffix of a path (compound ones such as ``.vtu.gz``), the meshio
format of an output, ``.pvtu`` files, the default output name of a command.
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio

from odtmesh.errors import OutputError
from odtmesh.io import msh
from odtmesh.io.source import Source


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


def meshio_formats(path: Path) -> list[str]:
    """meshio's format names for a path's suffix (empty if unknown)."""
    sfx = format_suffix(path).lower()
    return list(meshio.extension_to_filetypes.get(sfx, []))


def output_format(path: str | os.PathLike[str], source: Source | None = None) -> str:
    """The format name for an output path: its suffix decides, ``.msh`` is gmsh.

    A ``.msh`` output keeps the input's gmsh version (2.2 or 4.1, ASCII or binary) when
    the input was a gmsh file, is ANSYS (Fluent) when the input was an ANSYS ``.msh``,
    and is gmsh 4.1 otherwise.
    """
    p = Path(path)
    if p.suffix.lower() == ".msh":
        return "ansys" if source is not None and _is_ansys(source) else "gmsh"
    fmts = meshio_formats(p)
    if not fmts:
        raise OutputError(
            f"cannot write '{p}': unknown mesh format '{''.join(p.suffixes) or p.name}'"
        )
    return fmts[0]
