"""The ``odtmesh`` command line: a thin shell over the Python API.

Exit status: 0 success; 1 a data error (unreadable or invalid mesh, unusable metric,
unwritable output), one line ``odtmesh: error: ...`` on stderr; 2 a usage error (click's
message); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import traceback
from pathlib import Path

import click
from rich.console import Console

from . import __version__
from .driver import smooth as run_smooth
from .errors import MetricError, OdtmeshError
from .io import output_format, read, write
from .metrics import parse_metric
from .report import Reporter, log_kind, summary_table, write_log
from .smoothers import REGISTRY

EXIT_CODES = """\b
Exit status:
  0    success
  1    data error: unreadable or invalid mesh, unusable metric, output not writable
  2    usage error: bad option or argument
  130  interrupted (Ctrl-C); 143 terminated (SIGTERM)"""


class DataError(click.ClickException):
    """An OdtmeshError as the CLI shows it: one line, exit status 1."""

    exit_code = 1

    def show(self, file=None) -> None:  # noqa: ARG002 - click's signature
        click.echo(f"odtmesh: error: {self.message}", err=True)


class Interrupted(click.ClickException):
    def __init__(self, code: int, what: str) -> None:
        super().__init__(what)
        self.exit_code = code

    def show(self, file=None) -> None:  # noqa: ARG002
        click.echo(f"odtmesh: {self.message}", err=True)


class _Terminated(BaseException):
    """Raised from the SIGTERM handler so that clean-ups run."""


def _on_sigterm(signum, frame) -> None:  # noqa: ARG001
    raise _Terminated()


def handle_errors(fn):
    """Map library errors to one stderr line and the documented exit status."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except OdtmeshError as exc:
            raise DataError(str(exc)) from None
        except KeyboardInterrupt:
            raise Interrupted(130, "interrupted") from None
        except _Terminated:
            raise Interrupted(143, "terminated") from None
        except (click.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise
        except Exception as exc:  # a bug: one line, the traceback only on request
            if os.environ.get("ODTMESH_DEBUG"):
                traceback.print_exc()
            msg = " ".join(str(exc).split())
            raise DataError(
                f"internal error ({type(exc).__name__}: {msg}); please report it "
                "(set ODTMESH_DEBUG=1 for the traceback)"
            ) from None

    return wrapper


def _metric_spec(ctx, param, value: str) -> str:
    """Check a --metric spec's syntax before any work (the dimension is checked later)."""
    kind = value.split(":", 1)[0].strip()
    dim = 2
    if kind == "quad":
        dim = 3 if len(value.split(":", 1)[1].split(",")) == 6 else 2
    try:
        parse_metric(value, dim)
    except MetricError as exc:
        raise click.BadParameter(str(exc)) from None
    return value


@click.group(context_settings={"help_option_names": ["-h", "--help"]}, epilog=EXIT_CODES)
@click.version_option(__version__, prog_name="odtmesh")
def cli() -> None:
    """Improve simplicial meshes by optimal Delaunay triangulation (ODT) smoothing.

    Implements the smoothers of L. Chen and J. Xu, "Mesh smoothing schemes based on
    optimal Delaunay triangulations" (IMR 2004). Run 'odtmesh smooth --help' to start.
    """


SMOOTHER_HELP = "; ".join(f"{s.name} eq. {s.equation}: {s.summary}" for s in REGISTRY.values())


@cli.command(epilog=EXIT_CODES)
@click.argument("input", type=click.Path(path_type=Path, dir_okay=True))
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Output mesh [default: INPUT's <stem>.smoothed<suffix>, beside it]. The format "
    "follows the suffix; .msh is gmsh (the input's gmsh version, else 4.1).",
)
@click.option(
    "-s",
    "--smoother",
    type=click.Choice(list(REGISTRY)),
    default="odt1",
    show_default=True,
    help=SMOOTHER_HELP + ".",
)
@click.option(
    "-n",
    "--sweeps",
    type=click.IntRange(min=0),
    default=10,
    show_default=True,
    help="Number of Gauss-Seidel sweeps.",
)
@click.option(
    "--metric",
    default="iso",
    show_default=True,
    callback=_metric_spec,
    help="The function f whose interpolation error is minimised: 'iso' (f = |x|^2) or "
    "'quad:H11,H12,H22', a constant positive definite Hessian (f = x^T H x / 2).",
)
@click.option(
    "--swap/--no-swap",
    default=True,
    show_default=True,
    help="Lawson edge swaps after every sweep, by the interpolation error of f.",
)
@click.option(
    "--log",
    "log_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write one row per sweep (sweep 0 = input): CSV for .csv, JSON Lines for .jsonl.",
)
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
@handle_errors
def smooth(
    input: Path,
    output: Path | None,
    smoother: str,
    sweeps: int,
    metric: str,
    swap: bool,
    log_path: Path | None,
    quiet: bool,
) -> None:
    """Smooth the triangle mesh INPUT and write the result.

    Interior vertices move by the chosen smoother in Gauss-Seidel sweeps; vertices on the
    boundary and on material interfaces (edges between cells of different integer cell
    data, e.g. gmsh physical groups) stay fixed. Point data, cell data, cell sets and
    other cell blocks are kept. The input file is never changed.

    \b
    Examples:
      odtmesh smooth in.msh                      # odt1, 10 sweeps -> in.smoothed.msh
      odtmesh smooth in.vtu -s cvt1 -n 20 -o out.vtu --log out.csv
      odtmesh smooth in.msh --metric quad:20,0,2 # anisotropic f = 10x^2 + y^2
    """
    out = output if output is not None else input.with_name(f"{input.stem}.smoothed{input.suffix}")
    if input.exists() and out.exists() and out.resolve() == input.resolve():
        raise click.BadParameter("the output would overwrite the input", param_hint="'-o'")
    try:
        output_format(out)
    except OdtmeshError as exc:
        raise click.BadParameter(str(exc), param_hint="'-o'") from None
    if log_path is not None:
        if log_kind(log_path) is None:
            raise click.BadParameter(
                f"'{log_path}': the log must end in .csv or .jsonl", param_hint="'--log'"
            )
        if log_path.resolve() in (input.resolve(), out.resolve()):
            raise click.BadParameter("the log would overwrite a mesh", param_hint="'--log'")
    for p in [out] + ([log_path] if log_path else []):
        parent = p.parent if str(p.parent) else Path(".")
        if not parent.is_dir():
            raise OdtmeshError(f"cannot write '{p}': directory '{parent}' does not exist")

    console = Console(stderr=True, highlight=False)
    mesh = read(input)
    with Reporter(console, sweeps, input.name, quiet) as rep:
        result = run_smooth(mesh, smoother, metric, sweeps=sweeps, swap=swap, callback=rep)
    write(result.mesh, out)
    if log_path is not None:
        write_log(result.records, log_path)
    if not quiet:
        info = dict(result.info, stop_reason=result.stop_reason)
        console.print(summary_table(result.records, info, f"{input} -> {out}"))


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        cli.main(args=argv, prog_name="odtmesh")
    except KeyboardInterrupt:  # outside a command (e.g. while importing or parsing)
        click.echo("odtmesh: interrupted", err=True)
        sys.exit(130)
