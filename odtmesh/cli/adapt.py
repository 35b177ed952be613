"""``odtmesh adapt``: refine, coarsen, flip and smooth a mesh to a vertex count or an
error target (``odtmesh.adaptation``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import click
from rich.console import Console

from odtmesh import _signals
from odtmesh.cli import checks
from odtmesh.cli.checks import (
    check_log,
    check_output,
    check_parents,
    log_meta,
    log_option,
    material_option,
    metric_option,
    no_timings_option,
    output_option,
    quiet_option,
    say_notes,
    say_warnings,
)
from odtmesh.cli.group import COMMANDS, EXIT_CODES, handle_errors
from odtmesh.cli.log import write_log
from odtmesh.io.formats import default_output
from odtmesh.io.reading import read
from odtmesh.io.writing import write
from odtmesh.metrics.tensors import HESSIAN_FLOOR

if TYPE_CHECKING:
    from rich.console import JustifyMethod

    from odtmesh.metrics.gradation import GradedMetric
    from odtmesh.metrics.tensors import Metric


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["adapt"][2])
@click.argument("inp", metavar="INPUT", type=click.Path(path_type=Path))
@metric_option(
    "The function f whose interpolation error the adapted mesh minimises, as for "
    "'odtmesh smooth' (iso, quad:, expr:, field:NAME of INPUT as the background mesh)."
)
@click.option(
    "-N",
    "--vertices",
    type=int,
    help="Target vertex count (the result lands within 1-2%). Give this or --error.",
)
@click.option(
    "--error",
    "error_target",
    type=float,
    metavar="TOL",
    help="Target error Q(T, f, p) as the log measures it. Give this or --vertices.",
)
@click.option(
    "-p",
    "p",
    type=click.FloatRange(min=1),
    default=1.0,
    show_default=True,
    help="The L^p norm whose optimal metric det(|H|)^(-1/(2p+n)) |H| (eq. 3) is the target.",
)
@click.option(
    "--cycles",
    type=click.IntRange(min=1),
    default=20,
    show_default=True,
    help="At most this many cycles of split, collapse, flips and ODT sweeps.",
)
@click.option(
    "-s",
    "--smoother",
    type=click.Choice(["odt1", "odt2"]),
    default="odt1",
    show_default=True,
    help="The ODT smoother of each cycle's sweeps: odt1 (eq. 16), or odt2 (eq. 19, the "
    "paper's for its third example: with an expr: metric each step by the true local L1 "
    "error, several times slower). Tetrahedra with an expr: metric close with odt2 "
    "sweeps either way.",
)
@click.option(
    "-n",
    "--sweeps",
    type=click.IntRange(min=0),
    default=2,
    show_default=True,
    help="ODT sweeps (each with flips) per cycle.",
)
@click.option(
    "--hessian-floor",
    type=click.FloatRange(0, 1, max_open=True),
    default=HESSIAN_FLOOR,
    show_default=True,
    help="|H| with eigenvalues at least this fraction of its largest.",
)
@click.option(
    "--gradation",
    type=float,
    metavar="G",
    default=None,
    help="Grade the metric (a field: metric: its tensors at INPUT's vertices), at the "
    "scale of the target, so that sizes grow by at most the factor G > 1 per unit of "
    "metric length between neighbouring vertices (Borouchaki, Hecht and Frey 1998; "
    "MMG's -hgrad, whose default is 1.3). Finer meshes beside steep size changes, such as "
    "a singularity a coarse mesh's recovered Hessian underestimates. [default: off]",
)
@output_option(
    "Output mesh [default: <stem>.adapted<suffix> beside INPUT]; the format follows "
    "the suffix, .msh is gmsh."
)
@material_option("The integer cell data of the materials, as for 'odtmesh smooth'.")
@log_option("Write one row per cycle (cycle 0 = input): CSV for .csv, JSON Lines for .jsonl.")
@no_timings_option("Write 0 in the log's seconds column.")
@quiet_option
@handle_errors
def adapt(
    inp: Path,
    metric: str,
    vertices: int | None,
    error_target: float | None,
    p: float,
    cycles: int,
    smoother: str,
    sweeps: int,
    hessian_floor: float,
    gradation: float | None,
    output: Path | None,
    material: str | None,
    log_path: Path | None,
    no_timings: bool,
    quiet: bool,
) -> None:
    """Adapt the triangle or tetrahedral mesh INPUT to f: refine, coarsen, flip and
    smooth it towards the L^p-optimal metric of f, to a vertex count or an error.

    Each cycle splits the edges longer than sqrt 2 in the target metric (conforming
    bisection; new boundary and interface vertices on the input's boundary and
    interfaces), collapses those shorter than 1/sqrt 2 (never inverting a cell, never
    moving a corner, boundary or interface), flips by the interpolation error of f and
    makes ODT sweeps. Material labels, cell data, cell sets and tagged line/face
    elements are kept (a new cell carries its parent's); point data is interpolated at
    new vertices. Reaching --cycles is not an error: the mesh is written and the summary
    says why it stopped.

    \b
    Examples:
      odtmesh adapt in.msh --vertices 10000                 # isotropic, 10000 vertices
      odtmesh adapt in.vtu --metric 'expr:exp(-((sqrt(x**2+y**2)-0.5)/0.001)**2)' -N 4000
      odtmesh adapt in.vtu --metric field:hessian --error 1e-4 --log cycles.csv
    """
    from odtmesh.adaptation.cycles import adapt as run_adapt
    from odtmesh.cli.log import ADAPT_COLUMNS

    if (vertices is None) == (error_target is None):
        raise click.UsageError("give exactly one of --vertices and --error")
    if vertices is not None and vertices <= 0:
        raise click.BadParameter(f"must be positive, got {vertices}", param_hint="'--vertices'")
    if error_target is not None and not (0 < error_target < math.inf):
        raise click.BadParameter(f"must be a positive number, got {error_target}",
                                 param_hint="'--error'")  # fmt: skip
    if gradation is not None and not (1 < gradation < math.inf):
        raise click.BadParameter(f"must be a number above 1 (MMG's -hgrad), got {gradation}",
                                 param_hint="'--gradation'")  # fmt: skip
    out = output if output is not None else default_output(inp, "adapted")
    check_output(inp, out)
    check_log(log_path)
    check_parents([out, log_path])
    console = Console(stderr=True, highlight=False)
    mesh = read(inp, material=material)
    if not quiet:
        say_notes(console, inp, mesh)
        # the largest mesh of the run: the target's cells (about 2 per vertex for
        # triangles, 6 for tetrahedra), or the input's for an error target
        checks.note_compiling(
            console, smoother, max(len(mesh.cells), (vertices or 0) * (2 if mesh.dim == 2 else 6))
        )

    def progress(rec) -> None:
        _signals.check()
        if not quiet:
            console.print(
                f"{inp.name}: {rec.stage} {rec.cycle}: {rec.vertices} vertices, split "
                f"{rec.split}, collapsed {rec.collapsed}, flips {rec.flips}, error "
                f"{rec.error:.6g}, min angle {rec.min_angle:.2f}, min mean ratio "
                f"{rec.min_mean_ratio:.3f}, edges in [0.7, 1.4] "
                f"{100 * rec.in_band:.1f}% ({rec.seconds:.2f} s)",
                soft_wrap=True,
            )

    chosen: str | Metric | GradedMetric = metric
    if gradation is not None:
        from odtmesh.adaptation.cycles import with_gradation
        from odtmesh.metrics.tensors import parse_metric

        chosen = with_gradation(parse_metric(metric, mesh.dim, mesh, hessian_floor, p), gradation)
    result = run_adapt(mesh, chosen, vertices=vertices, error=error_target, p=p, cycles=cycles,
                       smoother=smoother, sweeps=sweeps, hessian_floor=hessian_floor,
                       callback=progress)  # fmt: skip
    _signals.check()
    lost = write(result.mesh, out)
    info = result.info
    assert info is not None  # adapt() always says what it used
    geometry = {}
    if info.boundary_distance is not None:
        geometry["boundary_distance"] = f"{info.boundary_distance:.6g}"
    geometry["area_change"] = f"{info.area_change:.6g}"
    geometry["relative_area_change"] = f"{info.relative_area_change:.6g}"
    if log_path is not None:
        write_log(result.records, log_path, log_meta(**geometry), timings=not no_timings,
                  columns=ADAPT_COLUMNS)  # fmt: skip
    if quiet:
        return
    say_warnings(console, out, lost, result.mesh)
    from rich.table import Table

    first, last = result.records[0], result.records[-1]
    what = "dihedral angle" if result.mesh.dim == 3 else "angle"
    t = Table(title=f"{inp} -> {out}", title_justify="left")
    columns: tuple[tuple[str, JustifyMethod], ...] = (
        ("", "left"),
        ("before", "right"),
        ("after", "right"),
    )
    for col, just in columns:
        t.add_column(col, justify=just)
    t.add_row("vertices", str(first.vertices), str(last.vertices))
    t.add_row("cells", str(first.cells), str(last.cells))
    t.add_row("error", f"{first.error:.6g}", f"{last.error:.6g}")
    t.add_row(f"min {what}", f"{first.min_angle:.2f}", f"{last.min_angle:.2f}")
    t.add_row("min mean ratio", f"{first.min_mean_ratio:.3f}", f"{last.min_mean_ratio:.3f}")
    t.add_row("edges in [0.7, 1.4]", f"{100 * first.in_band:.1f}%", f"{100 * last.in_band:.1f}%")
    t.add_row("max / mean edge length", f"{first.max_length:.3g} / {first.mean_length:.3g}",
              f"{last.max_length:.3g} / {last.mean_length:.3g}")  # fmt: skip
    area = "volume" if result.mesh.dim == 3 else "area"
    change = f"{info.area_change:.3g} ({100 * info.relative_area_change:+.3g}%)"
    t.add_row(f"{area} change", "", change)
    if info.boundary_distance is not None:
        t.add_row("boundary off the model", "", f"{info.boundary_distance:.3g}")
    t.add_row("cycles", "", str(last.cycle))
    t.add_row("time (s)", "", f"{sum(r.seconds for r in result.records):.2f}")
    why = result.stop_reason + (f" ({result.stop_detail})" if result.stop_detail else "")
    t.caption = (
        f"target {info.target}, p = {info.p:g}; {info.metric}; error: "
        f"{info.error_kind}; edge lengths and mean ratios in the target metric; stopped: {why}"
    )
    t.caption_justify = "left"
    console.print(t)
