"""``odtmesh partition`` and ``odtmesh merge``: a mesh split into the pieces of a .pvtu
for MPI runs, and the pieces joined again."""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console

from odtmesh.cli.checks import (
    not_the_input,
    output_option,
    quiet_option,
    say_warnings,
    writable_format,
)
from odtmesh.cli.group import COMMANDS, EXIT_CODES, handle_errors
from odtmesh.io.formats import is_pvtu
from odtmesh.io.reading import read
from odtmesh.io.writing import write


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["partition"][2])
@click.argument("inp", metavar="INPUT", type=click.Path(path_type=Path))
@click.option(
    "-n",
    "--parts",
    type=click.IntRange(min=1),
    required=True,
    help="The number of parts (pieces): the ranks that will smooth it.",
)
@output_option(
    "The .pvtu index to write; the pieces go to OUT/OUT_<k>.vtu beside it "
    "[default: INPUT's name with .pvtu]."
)
@quiet_option
@handle_errors
def partition(inp: Path, parts: int, output: Path | None, quiet: bool) -> None:
    """Split a mesh into parts for MPI runs: ParaView's .pvtu and one .vtu per part.

    The triangles or tetrahedra are split by METIS on their facet graph, balanced by
    cell count; boundary lines and faces go with the part that holds them. Each piece
    carries the global point ids (point data GlobalPointIds), the lowest part holding
    each point (PointOwner) and the global cell ids (cell data GlobalCellIds), with all
    the input's point and cell data. Run 'mpiexec -n P odtmesh smooth OUT.pvtu' on it;
    'odtmesh merge' joins the pieces again.

    \b
    Examples:
      odtmesh partition big.msh -n 8 -o big.pvtu
      mpiexec -n 8 odtmesh smooth big.pvtu -o big.smoothed.pvtu
      odtmesh merge big.smoothed.pvtu -o big.smoothed.msh
    """
    from odtmesh.io.pvtu import write_pvtu
    from odtmesh.parallel import partition as pt

    out = output if output is not None else inp.with_name(Path(inp.name).stem + ".pvtu")
    if not is_pvtu(out):
        raise click.BadParameter(f"'{out}': the output is a .pvtu index", param_hint="'-o'")
    not_the_input(inp, out)
    mesh = read(inp)
    m = mesh.source.meshio_mesh
    pieces = pt.split(m, parts)
    write_pvtu(pieces, out, dict(m.field_data))
    if not quiet:
        sizes = [sum(len(b.data) for b in p.cells if b.type.startswith(pt.top_family(p)))
                 for p in pieces]  # fmt: skip
        Console(stderr=True, highlight=False).print(
            f"{inp} -> {out}: {parts} pieces of {min(sizes)} to {max(sizes)} cells", soft_wrap=True
        )


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["merge"][2])
@click.argument("inp", metavar="INPUT", type=click.Path(path_type=Path))
@output_option(
    "The mesh to write, in any format 'smooth' writes (.msh, .vtu, .mesh, ...).", required=True
)
@quiet_option
@handle_errors
def merge(inp: Path, output: Path, quiet: bool) -> None:
    """Join the pieces of a .pvtu (written by 'partition' or 'smooth') into one mesh.

    Points shared by pieces (equal GlobalPointIds) become one; points and cells come
    back in their global order; the partition's arrays (GlobalPointIds, PointOwner,
    GlobalCellIds) are left out, all other point and cell data kept.

    \b
    Example:
      odtmesh merge big.smoothed.pvtu -o big.smoothed.msh
    """
    if not is_pvtu(inp):
        raise click.BadParameter(f"'{inp}' is not a .pvtu index", param_hint="'INPUT'")
    if is_pvtu(output):
        raise click.BadParameter("merge writes one mesh, not a .pvtu", param_hint="'-o'")
    writable_format(output)
    mesh = read(inp)
    lost = write(mesh, output)
    if not quiet:
        console = Console(stderr=True, highlight=False)
        say_warnings(console, output, lost, mesh)
        console.print(f"{inp} -> {output}: {len(mesh.points)} points, {len(mesh.cells)} cells",
                      soft_wrap=True)  # fmt: skip
