"""``odtmesh quality``: the error-based quality report of a mesh, as tables with
histograms or one JSON object (``odtmesh.quality``, the library call, computes it)."""

from __future__ import annotations

import json
from pathlib import Path

import click
from rich.console import Console

from odtmesh.assessment.report import quality as assess_quality
from odtmesh.cli.checks import metric_option
from odtmesh.cli.group import COMMANDS, EXIT_CODES, handle_errors
from odtmesh.cli.log import histogram, quality_table


def _p_values(ctx, param, values: tuple[str, ...]) -> list[float]:
    out = []
    for v in values:
        try:
            p = float(v)
        except ValueError:
            raise click.BadParameter(f"{v!r} is not a number (use 1, 2, ... or inf)") from None
        if not p >= 1:
            raise click.BadParameter(f"p must be at least 1 (or inf), got {v}")
        out.append(p)
    return out


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["quality"][2])
@click.argument("mesh", type=click.Path(path_type=Path))
@metric_option("The function f of the error, as for 'odtmesh smooth'.")
@click.option(
    "-p",
    "ps",
    multiple=True,
    callback=_p_values,
    metavar="P",
    help="Norm(s) of Q(T, f, p) = ||f - f_I||_Lp: p >= 1 or inf; repeat for several "
    "[default: 1, 2, inf; 1 for tetrahedra and field: metrics].",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of tables.")
@handle_errors
def quality(mesh: Path, metric: str, ps: list[float], as_json: bool) -> None:
    """Report the quality of the triangle mesh MESH, as stored.

    The error-based quality Q(T, f, p) of the paper (exact for quadratic f at p = 1, 2
    and inf; otherwise by a stated quadrature or sample), the ratio of Q(T, |x|^2, 1) to
    its lower bound for the same number of cells (1 only for an equilateral mesh),
    angles, radius ratios, edge-length ratios in the metric and the inverted and
    degenerate cell counts. Tables with histograms go to stdout; --json prints one
    object for scripts.
    """
    rep = assess_quality(mesh, metric, ps or None)
    if as_json:
        click.echo(json.dumps(rep.as_dict(), indent=2, default=float))
        return
    console = Console(highlight=False)
    console.print(quality_table(rep, str(mesh)))
    three = rep.dimension == 3
    title = "dihedral angles (degrees)" if three else "angles (degrees)"
    console.print(histogram(rep.angles, 0, 180, 18, title))
    console.print(
        histogram(rep.cell_radius_ratios, 0, 1, 10, "radius ratio " + ("3r/R" if three else "2r/R"))
    )
