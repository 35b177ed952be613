"""``odtmesh smooth``: smooth triangle or tetrahedral meshes, one or several files, on
one process or on MPI ranks (``odtmesh.parallel``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click
import numpy as np
from rich.console import Console

from odtmesh import _signals
from odtmesh.assessment.report import QualityReport, assess
from odtmesh.cli import checks
from odtmesh.cli.checks import (
    check_log,
    check_output,
    check_parents,
    density_spec,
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
from odtmesh.cli.log import LOG_COLUMNS, Reporter, summary_table, write_log
from odtmesh.errors import OdtmeshError
from odtmesh.io.formats import default_output, is_pvtu
from odtmesh.io.pins import fix_tag_pins
from odtmesh.io.reading import read
from odtmesh.io.writing import write
from odtmesh.metrics.tensors import HESSIAN_FLOOR, parse_metric
from odtmesh.parallel.launcher import under_launcher
from odtmesh.smoothers import REGISTRY
from odtmesh.smoothing.boundary import CORNER_ANGLE
from odtmesh.smoothing.driver import smooth as run_smooth
from odtmesh.smoothing.driver import smooth_arguments
from odtmesh.smoothing.slivers import SLIVER_TOLERANCE


class _SmootherChoice(click.Choice):
    """The registered smoothers, read when the option is parsed (so a smoother
    registered after import is a choice too)."""

    def __init__(self) -> None:
        super().__init__(list(REGISTRY))

    @property
    def choices(self):
        return tuple(REGISTRY)

    @choices.setter
    def choices(self, value) -> None:
        pass


SMOOTHER_HELP = "; ".join(f"{s.name} eq. {s.equation}: {s.summary}" for s in REGISTRY.values())


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["smooth"][2])
@click.argument(
    "inputs", metavar="INPUT...", nargs=-1, required=True, type=click.Path(path_type=Path)
)
@output_option(
    "Output mesh (one INPUT only) [default: <stem>.smoothed<suffix> beside INPUT]. "
    "The format follows the suffix; .msh is gmsh (the input's gmsh version, else 4.1)."
)
@click.option(
    "--output-dir",
    type=click.Path(path_type=Path, file_okay=False),
    help="Write each output into this existing directory, under the input's file name.",
)
@click.option(
    "-s",
    "--smoother",
    type=_SmootherChoice(),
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
@metric_option(
    "The function f whose interpolation error is minimised: 'iso' (f = |x|^2); "
    "'quad:H11,H12,H22', a constant positive definite Hessian (f = x^T H x / 2); "
    "'expr:EXPR', an expression in x, y (e.g. expr:10*x^2+y^2); 'field:NAME', point "
    "data of INPUT: sampled f (1 component) or its Hessian (H11,H12,H22 or 2x2); "
    "'field:FILE.sol', an MMG metric file (sizes or tensors at the vertices)."
)
@click.option(
    "--hessian-floor",
    type=click.FloatRange(0, 1, max_open=True),
    default=HESSIAN_FLOOR,
    show_default=True,
    help="A variable Hessian is used as |H| with eigenvalues at least this fraction of its "
    "largest.",
)
@click.option(
    "--lp",
    type=click.FloatRange(min=1),
    help="Scale a variable Hessian for the L^p norm: det(H)^(-1/(2p+n)) H (eq. 3).",
)
@click.option(
    "--density",
    callback=density_spec,
    help="Density rho for cvt2 (eq. 13): 'expr:EXPR' or 'field:NAME', averaged per cell "
    "[default: |tau|^(-n/2), eq. (14)].",
)
@click.option(
    "--line-search",
    is_flag=True,
    help="With -s odt2 and an expr: metric: choose each step by the true local L1 error "
    "(what odt2 does there anyway; an error where it cannot).",
)
@click.option(
    "--free-boundary",
    is_flag=True,
    help="Let boundary and interface vertices slide along the input's polyline, all but "
    "the corners; on curved pieces each material's area changes by at most 0.25% "
    "(tetrahedra: within planar boundary patches and along straight feature edges).",
)
@click.option(
    "--transitions/--no-transitions",
    default=True,
    show_default=True,
    help="With --free-boundary: let vertices leave a straight boundary piece into the "
    "domain, or join it, when that lowers the error.",
)
@click.option(
    "--corner-angle",
    type=click.FloatRange(0, 180, min_open=True, max_open=True),
    default=CORNER_ANGLE,
    show_default=True,
    help="With --free-boundary: a curve vertex where the boundary turns by more than this "
    "many degrees is a corner and stays fixed.",
)
@click.option(
    "--fix-tag",
    "fix_tags",
    multiple=True,
    metavar="NAME[=VALUE]",
    help="With --free-boundary: pin the vertices of a gmsh physical group or cell set "
    "(NAME), or of cells or points whose integer data NAME equals VALUE "
    "(e.g. gmsh:physical=10). Repeatable.",
)
@click.option(
    "--swap/--no-swap",
    default=True,
    show_default=True,
    help="Flips after every sweep, by the interpolation error of f: Lawson edge swaps "
    "(triangles), 2-3, 3-2 and 4-4 flips (tetrahedra). --no-swap moves the vertices "
    "only (and, for tetrahedra, skips the sliver stage unless --slivers is given).",
)
@click.option(
    "--slivers/--no-slivers",
    default=None,
    help="Tetrahedra: after the sweeps, raise the smallest dihedral angles by flips and "
    "vertex perturbation, the error rising by at most --sliver-tolerance.  "
    "[default: on for tetrahedra, off with --no-swap]",
)
@click.option(
    "--sliver-tolerance",
    type=click.FloatRange(0, 100),
    default=100 * SLIVER_TOLERANCE,
    show_default=True,
    metavar="PERCENT",
    help="Tetrahedra: how far the sliver stage may raise the error, in percent of the "
    "error after the sweeps (0: only changes that do not raise it; more removes more "
    "slivers).",
)
@material_option(
    "The integer cell data whose values are the materials [default: the cell data "
    "that names them: gmsh's physical and elementary tags, medit refs, region, material "
    "or domain attributes]."
)
@click.option(
    "--guard/--no-guard",
    default=True,
    show_default=True,
    help="Never let a move or flip make a cell's smallest angle (triangles: in the metric "
    "of f; tetrahedra: dihedral) smaller than the input's smallest, so the output is never "
    "worse than the input. --no-guard moves each vertex by its smoother's formula alone.",
)
@log_option(
    "Write one row per sweep (sweep 0 = input): CSV for .csv, JSON Lines for .jsonl. "
    "With several inputs the name must contain {stem}, e.g. logs/{stem}.csv."
)
@no_timings_option(
    "Write 0 in the log's seconds column, so that the same run gives the same log bytes."
)
@quiet_option
@handle_errors
def smooth(
    inputs: tuple[Path, ...],
    output: Path | None,
    output_dir: Path | None,
    smoother: str,
    sweeps: int,
    metric: str,
    hessian_floor: float,
    lp: float | None,
    density: str | None,
    line_search: bool,
    free_boundary: bool,
    transitions: bool,
    corner_angle: float,
    fix_tags: tuple[str, ...],
    swap: bool,
    slivers: bool | None,
    sliver_tolerance: float,
    guard: bool,
    material: str | None,
    log_path: Path | None,
    no_timings: bool,
    quiet: bool,
) -> None:
    """Smooth the triangle or tetrahedral meshes INPUT... and write the results.

    Interior vertices move by the chosen smoother in Gauss-Seidel sweeps, with flips
    after each sweep; vertices on the boundary and on material interfaces (facets between
    cells of different integer cell data, e.g. gmsh physical groups) stay fixed unless
    --free-boundary. Point data, cell data, cell sets and
    other cell blocks are kept. Input files are never changed; outputs are written
    atomically. With several inputs, a file that fails is reported and the others go on;
    the exit status is then 1.

    \b
    Examples:
      odtmesh smooth in.msh                      # odt1, 10 sweeps -> in.smoothed.msh
      odtmesh smooth in.vtu -s cvt1 -n 20 -o out.vtu --log out.csv
      odtmesh smooth in.msh --metric quad:20,0,2 # anisotropic f = 10x^2 + y^2
      odtmesh smooth in.msh -s odt2 --metric 'expr:exp(-((sqrt(x**2+y**2)-0.5)/0.05)**2)'
      odtmesh smooth in.vtu -s odt2 --metric field:hessian
      odtmesh smooth in.msh --free-boundary      # boundary vertices slide (corners fixed)
      odtmesh smooth volume.msh                  # tetrahedra: flips and the sliver stage
      odtmesh smooth meshes/*.msh --output-dir smoothed/ --log logs/{stem}.csv
    """
    many = len(inputs) > 1
    if output is not None and (many or output_dir is not None):
        raise click.UsageError("-o/--output takes one INPUT and no --output-dir")
    if output_dir is not None and not output_dir.is_dir():
        raise click.BadParameter(f"'{output_dir}' is not a directory", param_hint="'--output-dir'")
    check_log(log_path, many)
    jobs = []
    for inp in inputs:
        if output is not None:
            out = output
        elif output_dir is not None:
            out = output_dir / inp.name
        else:
            out = default_output(inp)
        check_output(inp, out, pvtu=True)
        log = Path(str(log_path).replace("{stem}", inp.stem)) if log_path is not None else None
        if log is not None and log.resolve() in (inp.resolve(), out.resolve()):
            raise click.BadParameter("the log would overwrite a mesh", param_hint="'--log'")
        jobs.append((inp, out, log))
    if len({o.resolve() for _, o, _ in jobs}) < len(jobs):
        raise click.UsageError("two inputs would write the same output; use distinct names")

    console = Console(stderr=True, highlight=False)
    options = {
        "smoother": smoother,
        "sweeps": sweeps,
        "metric": metric,
        "swap": swap,
        "slivers": slivers,
        "sliver_tolerance": sliver_tolerance / 100,
        "hessian_floor": hessian_floor,
        "lp": lp,
        "density": density,
        "line_search": line_search,
        "free_boundary": free_boundary,
        "transitions": transitions,
        "corner_angle": corner_angle,
        "guard": guard,
    }
    if fix_tags and not free_boundary:
        raise click.UsageError("--fix-tag pins vertices that --free-boundary would move; add it")
    failed = 0
    for inp, out, log in jobs:
        try:
            if parallel_requested(inp, out):
                outcome = _smooth_parallel(inp, out, log, options, console, quiet, no_timings,
                                           fix_tags, material)  # fmt: skip
                if outcome is not None and not quiet:
                    table = summary_table(outcome.records, outcome.info, outcome.stop_reason,
                                          f"{inp} -> {out}")  # fmt: skip
                    console.print(table)
                continue
            result, shape_in = _smooth_one(
                inp, out, log, options, console, quiet, no_timings, fix_tags, material
            )
        except OdtmeshError as exc:
            if not many:
                raise
            failed += 1
            if str(exc):  # empty: another MPI rank reports it
                click.echo(f"odtmesh: error: {exc}", err=True)
            continue
        if quiet:
            continue
        if many:
            first, last = result.records[0], result.records[-1]
            console.print(
                f"{inp} -> {out}: error {first.error:.6g} -> {last.error:.6g}, "
                f"min angle {first.min_angle:.2f} -> {last.min_angle:.2f}, "
                f"{last.sweep} sweeps, {sum(r.flips for r in result.records)} flips",
                soft_wrap=True,
            )
        else:
            shapes = [shape_in, _shape(result.mesh)]
            table = summary_table(result.records, result.info, result.stop_reason,
                                  f"{inp} -> {out}", shapes)  # fmt: skip
            console.print(table)
    if many and not quiet:
        console.print(f"{len(jobs)} files: {len(jobs) - failed} smoothed, {failed} failed")
    if failed:
        raise click.exceptions.Exit(1)


def parallel_requested(inp: Path, out: Path) -> bool:
    """Whether ``smooth`` runs through ``odtmesh.parallel``: under an MPI launcher, or a
    .pvtu input or output."""
    return under_launcher() or is_pvtu(inp) or is_pvtu(out)


def _smooth_parallel(inp, out, log, options, console, quiet, no_timings, fix_tags, material):
    """Smooth on the MPI ranks (one rank without mpiexec); rank 0 reports and logs."""
    from odtmesh.parallel.smooth import run, world

    comm = world()
    say = None if quiet else (lambda text: console.print(text, soft_wrap=True, highlight=False))
    opts = dict(options, fix_tags=tuple(fix_tags))
    try:
        outcome = run(comm, inp, out, opts, material, say)
    except (KeyboardInterrupt, _signals.Stopped):
        if comm.size > 1:  # the other ranks may wait in a collective: end the job
            from odtmesh.parallel.smooth import abort

            abort(comm, *_signals.status())
        raise
    if outcome is None:
        return None
    if not quiet:
        for text in outcome.notes:
            console.print(f"odtmesh: warning: {out}: {text}", soft_wrap=True)
        if outcome.stuck:
            console.print(f"odtmesh: note: {outcome.stuck} interface vertices could not be "
                          "freed on any rank and kept their place", soft_wrap=True)  # fmt: skip
    if log is not None:
        meta = log_meta(ranks=comm.size)
        write_log(outcome.records, log, meta, timings=not no_timings,
                  columns=LOG_COLUMNS + ["comm_seconds"])  # fmt: skip
    return outcome


def _smooth_one(inp, out, log, options, console, quiet, no_timings, fix_tags=(), material=None):
    check_parents([out, log])
    mesh = read(inp, material=material)
    if not quiet:
        say_notes(console, inp, mesh)
        checks.note_compiling(console, options["smoother"], len(mesh.cells))
    pin = fix_tag_pins(mesh, list(fix_tags)) if fix_tags else None
    with Reporter(console, options["sweeps"], inp.name, quiet) as rep:

        def record(rec):  # a signal swallowed by a library is raised again here
            _signals.check()
            return rep(rec)

        result = run_smooth(mesh, callback=record, pin=pin, **smooth_arguments(options))
    _signals.check()
    # what the summary needs of the input, then the input goes: at 10^6 vertices its
    # arrays are a fifth of the run's memory, and the write makes copies of the output's
    given = result.input
    assert given is not None  # smooth() returns the mesh it was given
    m_in, shape_in = len(given.cells), None if quiet else _shape(given)
    result = dataclasses.replace(result, input=None)
    del mesh
    lost = write(result.mesh, out)
    if not quiet:
        m_out = len(result.mesh.cells)
        if m_in != m_out:
            what = "tetrahedra" if result.mesh.dim == 3 else "triangles"
            why = "flips replace cells" if result.mesh.dim == 3 else "boundary transitions"
            console.print(f"odtmesh: note: {out}: {m_in} -> {m_out} {what} ({why})")
        say_warnings(console, out, lost, result.mesh)
    if log is not None:
        write_log(result.records, log, log_meta(), timings=not no_timings)
    return result, shape_in


def _shape(mesh) -> QualityReport:
    """The shape figures of ``mesh`` that the summary table shows (``assess``, iso)."""
    iso_metric = parse_metric("iso", mesh.dim)
    return assess(np.asarray(mesh.points), np.asarray(mesh.cells), iso_metric, [])
