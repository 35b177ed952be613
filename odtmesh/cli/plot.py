"""``odtmesh plot``: draw a mesh coloured by radius ratio, and the error per step of
logs, to a PNG (the pictures: ``odtmesh.cli.plots``)."""

from __future__ import annotations

from pathlib import Path

import click

from odtmesh.cli.checks import output_option
from odtmesh.cli.group import COMMANDS, EXIT_CODES, handle_errors


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["plot"][2])
@click.argument("mesh", type=click.Path(path_type=Path))
@output_option("The picture to write (PNG).", required=True)
@click.option(
    "--log",
    "logs",
    multiple=True,
    type=click.Path(path_type=Path),
    help="An odtmesh log (.csv or .jsonl) whose error per sweep is drawn beside the "
    "mesh; repeat to compare runs.",
)
@handle_errors
def plot(mesh: Path, output: Path, logs: tuple[Path, ...]) -> None:
    """Draw the mesh MESH, cells coloured by radius ratio, to a PNG (a tetrahedral mesh:
    its boundary surface).

    Needs the optional extra: pip install 'odtmesh[plot]'.
    """
    from odtmesh.cli.plots import plot as draw
    from odtmesh.cli.plots import read_log
    from odtmesh.io.reading import read_raw

    if output.suffix.lower() != ".png":
        raise click.BadParameter("the picture must be a .png file", param_hint="'-o'")
    pts, cells = read_raw(mesh)
    draw(pts, cells, output, [(p.stem, read_log(p)) for p in logs], title=mesh.name)
