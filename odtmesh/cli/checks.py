"""What the commands share: the checks of their arguments before any work (output
paths, logs, parent directories, specs), the options several take, and the lines they
print about files (notes, warnings, the first-run compilation).

Every command checks its paths here, and only here; the parent-directory check is the
writers' own (``odtmesh.io.atomic.check_parent``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path

import click

from odtmesh.cli.log import log_kind
from odtmesh.errors import MetricError, OdtmeshError
from odtmesh.io.atomic import check_parent
from odtmesh.io.formats import is_pvtu, output_format
from odtmesh.io.verify import verify
from odtmesh.kernels import compiled
from odtmesh.metrics.expr import parse as parse_expr
from odtmesh.metrics.tensors import parse_metric
from odtmesh.smoothers import REGISTRY

# --- the specs of f and of the density, checked when the option is parsed ---


def metric_spec(ctx, param, value: str) -> str:
    """Check a --metric spec's syntax before any work (the dimension is checked later)."""
    kind, _, body = value.strip().partition(":")
    try:
        if kind == "quad":
            parse_metric(value, 3 if len(body.split(",")) == 6 else 2)
        elif kind == "expr":
            parse_expr(body, 3)
        elif kind == "field":
            if not body.strip():
                raise MetricError(f"{value}: name the point data, e.g. field:hessian")
        elif value.strip() != "iso":
            parse_metric(value, 2)
    except MetricError as exc:
        raise click.BadParameter(str(exc)) from None
    return value


def density_spec(ctx, param, value: str | None) -> str | None:
    """Check a --density spec's syntax before any work."""
    if value is None:
        return None
    kind, sep, body = value.strip().partition(":")
    try:
        if kind == "expr" and sep:
            parse_expr(body, 3, "density expr")
        elif not (kind == "field" and sep and body.strip()):
            raise MetricError(f"unknown density spec {value!r}: expected expr:EXPR or field:NAME")
    except MetricError as exc:
        raise click.BadParameter(str(exc)) from None
    return value


# --- the options several commands take (each command keeps its own help text) ---


def metric_option(help: str):
    return click.option("--metric", default="iso", show_default=True, callback=metric_spec,
                        help=help)  # fmt: skip


def output_option(help: str, required: bool = False):
    return click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False),
                        required=required, help=help)  # fmt: skip


def log_option(help: str):
    return click.option("--log", "log_path", type=click.Path(path_type=Path, dir_okay=False),
                        help=help)  # fmt: skip


def material_option(help: str):
    return click.option("--material", metavar="NAME", help=help)


def no_timings_option(help: str):
    return click.option("--no-timings", is_flag=True, help=help)


quiet_option = click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")


# --- the checks of paths, before any work ---


def not_the_input(inp: Path, out: Path) -> None:
    """A usage error if ``out`` is the file ``inp``."""
    if out.exists() and inp.exists() and out.resolve() == inp.resolve():
        raise click.BadParameter(f"the output '{out}' would overwrite the input", param_hint="'-o'")


def writable_format(out: Path) -> None:
    """A usage error unless ``out``'s suffix names a format odtmesh writes."""
    try:
        output_format(out)
    except OdtmeshError as exc:
        raise click.BadParameter(str(exc), param_hint="'-o'") from None


def check_output(inp: Path, out: Path, pvtu: bool = False) -> None:
    """The output of a command on ``inp``: not the input, in a format odtmesh writes
    (``pvtu``: a .pvtu index is one too)."""
    not_the_input(inp, out)
    if not (pvtu and is_pvtu(out)):
        writable_format(out)


def check_log(path: Path | None, many: bool = False) -> None:
    """A --log path: a log suffix; with several inputs (``many``) a name with {stem}."""
    if path is None:
        return
    if log_kind(path) is None:
        raise click.BadParameter(
            f"'{path}': the log must end in .csv or .jsonl", param_hint="'--log'"
        )
    if many and "{stem}" not in str(path):
        raise click.BadParameter(
            "with several inputs the log name must contain {stem}", param_hint="'--log'"
        )


def check_parents(paths: Iterable[Path | None]) -> None:
    """A data error unless the directory of each path (None: none) exists."""
    for p in paths:
        if p is not None:
            check_parent(p)


# --- what the commands print and log about files ---


def version() -> str:
    """odtmesh's version (read from the installed metadata only when a log needs it)."""
    import odtmesh

    return odtmesh.__version__


def log_meta(**more) -> dict:
    """The first row's extra columns of a log: the version and the command line."""
    return {"version": version(), "command": " ".join(["odtmesh", *sys.argv[1:]]), **more}


def say_notes(console, inp: Path, mesh) -> None:
    """The notes the reader left on ``mesh`` (what it made of the file)."""
    for note in getattr(mesh.source, "notes", ()):
        console.print(f"odtmesh: note: {inp}: {note}", soft_wrap=True)


def say_warnings(console, out: Path, lost: list[str], mesh) -> None:
    """What the format of ``out`` could not hold, and what reading it back found."""
    for text in lost + verify(mesh, out):
        console.print(f"odtmesh: warning: {out}: {text}", soft_wrap=True)


def kernels_compiled(smoother: str, cells: int) -> bool:
    """Whether the smoother's sweep kernel for a mesh of this many cells runs without
    compiling (else the first run compiles, half a minute): built ahead of time, or in
    numba's cache."""
    sweep = REGISTRY[smoother].sweep
    if isinstance(sweep, compiled.Kernel):
        return sweep.ready(cells)
    return compiled.in_numba_cache(sweep)  # a plug-in's numba function


def note_compiling(console, smoother: str, cells: int) -> None:
    """Say so before a run whose sweep kernel, for meshes of this many cells, compiles."""
    if not kernels_compiled(smoother, cells):
        console.print("odtmesh: compiling the kernels (first run only, about half a minute)")
