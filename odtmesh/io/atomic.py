"""Atomic output: every file odtmesh writes is written under its own name into a temporary
directory beside the target and renamed into place, so that a reader never sees half a
file and a failed write leaves what was there; the one-line reasons of the failures.
"""

from __future__ import annotations

import contextlib
import io as _io
import os
import shutil
import tempfile
import warnings
from pathlib import Path

from odtmesh.errors import OutputError

#: what to install for the formats that need more than odtmesh's own dependencies
EXTRA_FOR = {"h5py": "formats", "netCDF4": "formats"}


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 300 else text[:297] + "..."


def missing_module(exc: ModuleNotFoundError, what: str) -> str:
    name = exc.name or str(exc)
    extra = EXTRA_FOR.get(name)
    if extra:
        return f"{what} needs the Python package {name}: pip install 'odtmesh[{extra}]'"
    return f"{what} needs the Python package {name}, which is not installed"


def parent_dir(path: Path) -> Path:
    """The directory ``path`` is written into (``.`` for a bare file name)."""
    return path.parent if str(path.parent) else Path(".")


def check_parent(path: Path) -> None:
    """OutputError unless the directory ``path`` is to be written into exists."""
    parent = parent_dir(path)
    if not parent.is_dir():
        raise OutputError(f"cannot write '{path}': directory '{parent}' does not exist")


def temporary_directory(path: Path) -> Path:
    """A new temporary directory beside ``path``, for the files of an atomic write."""
    try:
        # a short name of its own: the output's name may be as long as the system allows
        return Path(
            tempfile.mkdtemp(prefix=f".{path.name[:24]}.", suffix=".tmp", dir=parent_dir(path))
        )
    except OSError as exc:
        raise OutputError(f"cannot write '{path}': {exc.strerror or one_line(exc)}") from None


def move_into_place(files: list[Path], folder: Path) -> None:
    """Rename ``files`` (written in a temporary directory) into ``folder``, in order, each
    with the permissions a new file gets (the umask's)."""
    umask = os.umask(0)
    os.umask(umask)
    for f in files:
        os.chmod(f, 0o666 & ~umask)
        os.replace(f, folder / f.name)


def write_atomic(path: Path, writer, text: str | None = None) -> None:
    """Run ``writer(tmp_path)`` (or write ``text``) into a temporary directory beside
    ``path``, under ``path``'s own name, then rename what it wrote into place (the file
    at ``path`` last)."""
    tmpdir = temporary_directory(path)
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
        move_into_place(made, parent_dir(path))
    except BaseException as exc:
        if isinstance(exc, SystemExit):  # meshio exits on some write errors
            raise OutputError(f"cannot write '{path}': the writer gave up") from None
        if isinstance(exc, OutputError) or not isinstance(exc, Exception):
            raise  # KeyboardInterrupt, termination: pass on
        if isinstance(exc, ModuleNotFoundError):
            raise OutputError(
                f"cannot write '{path}': {missing_module(exc, 'this format')}"
            ) from None
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write '{path}': {exc.strerror or one_line(exc)}") from None
        raise OutputError(f"cannot write '{path}': {one_line(exc)}") from None
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
