"""The ``odtmesh`` command line: a thin shell over the Python API.

Exit status: 0 success; 1 a data error (unreadable or invalid mesh, unusable metric,
unwritable output), one line ``odtmesh: error: ...`` on stderr; 2 a usage error (click's
message); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).

This module is light (click and the standard library): the commands live in a module
each (``odtmesh.cli.smooth``, ``adapt``, ``quality``, ``plot``, ``partition`` with
``merge``; what they share in ``odtmesh.cli.checks``) and are imported when one runs, so
that ``odtmesh --help`` does not import numpy, numba and meshio.
"""

from __future__ import annotations

import functools
import importlib
import os
import traceback

import click

from odtmesh import _signals
from odtmesh.errors import OdtmeshError

#: the commands: name -> (module, function, the one-line help of ``odtmesh --help``)
COMMANDS = {
    "adapt": (
        "odtmesh.cli.adapt",
        "adapt",
        "Refine, coarsen, flip and smooth to a vertex count or error target.",
    ),
    "merge": ("odtmesh.cli.partition", "merge", "Join the pieces of a .pvtu into one mesh."),
    "partition": (
        "odtmesh.cli.partition",
        "partition",
        "Split a mesh into parts (.pvtu) for mpiexec -n P odtmesh smooth.",
    ),
    "plot": (
        "odtmesh.cli.plot",
        "plot",
        "Draw a mesh, cells coloured by radius ratio, to a PNG.",
    ),
    "quality": ("odtmesh.cli.quality", "quality", "Report the error-based quality of a mesh."),
    "smooth": ("odtmesh.cli.smooth", "smooth", "Smooth triangle or tetrahedral meshes (ODT)."),
}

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
        if self.message:  # empty: another MPI rank reports it
            click.echo(f"odtmesh: error: {self.message}", err=True)


class Interrupted(click.ClickException):
    def __init__(self, code: int, what: str) -> None:
        super().__init__(what)
        # click declares exit_code a class variable; this one's is the signal's status
        setattr(self, "exit_code", code)  # noqa: B010

    def show(self, file=None) -> None:  # noqa: ARG002
        click.echo(f"odtmesh: {self.message}", err=True)


def handle_errors(fn):
    """Map library errors to one stderr line and the documented exit status."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except OdtmeshError as exc:
            raise DataError(str(exc)) from None
        except (KeyboardInterrupt, _signals.Stopped):
            raise Interrupted(*_signals.status()) from None
        except (click.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise
        except Exception as exc:  # a bug: one line, the traceback only on request
            if _signals.pending():  # a library turned the signal into another error
                raise Interrupted(*_signals.status()) from None
            if os.environ.get("ODTMESH_DEBUG"):
                traceback.print_exc()
            msg = " ".join(str(exc).split())
            raise DataError(
                f"internal error ({type(exc).__name__}: {msg}); please report it "
                "(set ODTMESH_DEBUG=1 for the traceback)"
            ) from None

    return wrapper


class _LazyGroup(click.Group):
    """A group whose commands are imported when one is run or asked for its help
    (click's lazy-loading pattern); its own help lists them from ``COMMANDS``."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(COMMANDS))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in self.commands or cmd_name not in COMMANDS:
            return super().get_command(ctx, cmd_name)
        module, name, _ = COMMANDS[cmd_name]
        from odtmesh.io.memory import fix_mmap_threshold

        fix_mmap_threshold()  # before the command allocates anything large
        command = getattr(importlib.import_module(module), name)
        self.add_command(command, cmd_name)
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][2]) for name in sorted(COMMANDS)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(
    cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]}, epilog=EXIT_CODES
)
@click.version_option(package_name="odtmesh", prog_name="odtmesh")
def cli() -> None:
    """Improve simplicial meshes by optimal Delaunay triangulation (ODT) smoothing.

    Implements the smoothers of L. Chen and J. Xu, "Mesh smoothing schemes based on
    optimal Delaunay triangulations" (IMR 2004), and adaptation by refinement,
    coarsening, swaps and ODT smoothing. Run 'odtmesh smooth --help' or
    'odtmesh adapt --help' to start.
    """


def main(argv: list[str] | None = None) -> None:
    """Run the command line (the console script is ``odtmesh.__main__:main``)."""
    _signals.install()
    try:
        cli.main(args=argv, prog_name="odtmesh")
    except (KeyboardInterrupt, _signals.Stopped):  # outside a command (parsing)
        _signals.leave()
