"""The commands of ``odtmesh`` (the group and its error handling: ``odtmesh.cli``)."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import click
import numpy as np
from rich.console import Console

from odtmesh import _signals
from odtmesh.cli.group import COMMANDS, EXIT_CODES, handle_errors
from odtmesh.cli.log import LOG_COLUMNS, Reporter, log_kind, summary_table, write_log
from odtmesh.errors import MetricError, OdtmeshError
from odtmesh.io.formats import default_output, is_pvtu, output_format
from odtmesh.io.pins import fix_tag_pins
from odtmesh.io.reading import read
from odtmesh.io.verify import verify
from odtmesh.io.writing import write
from odtmesh.kernels import compiled
from odtmesh.metrics.expr import parse as parse_expr
from odtmesh.metrics.tensors import HESSIAN_FLOOR, parse_metric
from odtmesh.parallel.launcher import under_launcher
from odtmesh.smoothers import REGISTRY
from odtmesh.smoothing.boundary import CORNER_ANGLE
from odtmesh.smoothing.driver import smooth as run_smooth
from odtmesh.smoothing.slivers import SLIVER_TOLERANCE


def _metric_spec(ctx, param, value: str) -> str:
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


def _density_spec(ctx, param, value: str | None) -> str | None:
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


class _SmootherChoice(click.Choice):
    """The registered smoothers, read when the option is parsed (so a smoother
    registered after import is a choice too)."""

    def __init__(self) -> None:
        super().__init__(list(REGISTRY))

    @property
    def choices(self):  # type: ignore[override]
        return tuple(REGISTRY)

    @choices.setter
    def choices(self, value) -> None:
        pass


SMOOTHER_HELP = "; ".join(f"{s.name} eq. {s.equation}: {s.summary}" for s in REGISTRY.values())


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["smooth"][2])
@click.argument(
    "inputs", metavar="INPUT...", nargs=-1, required=True, type=click.Path(path_type=Path)
)
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Output mesh (one INPUT only) [default: <stem>.smoothed<suffix> beside INPUT]. "
    "The format follows the suffix; .msh is gmsh (the input's gmsh version, else 4.1).",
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
@click.option(
    "--metric",
    default="iso",
    show_default=True,
    callback=_metric_spec,
    help="The function f whose interpolation error is minimised: 'iso' (f = |x|^2); "
    "'quad:H11,H12,H22', a constant positive definite Hessian (f = x^T H x / 2); "
    "'expr:EXPR', an expression in x, y (e.g. expr:10*x^2+y^2); 'field:NAME', point "
    "data of INPUT: sampled f (1 component) or its Hessian (H11,H12,H22 or 2x2); "
    "'field:FILE.sol', an MMG metric file (sizes or tensors at the vertices).",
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
    callback=_density_spec,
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
@click.option(
    "--material",
    metavar="NAME",
    help="The integer cell data whose values are the materials [default: the cell data "
    "that names them: gmsh's physical and elementary tags, medit refs, region, material "
    "or domain attributes].",
)
@click.option(
    "--guard/--no-guard",
    default=True,
    show_default=True,
    help="Never let a move or flip make a cell's smallest angle (triangles: in the metric "
    "of f; tetrahedra: dihedral) smaller than the input's smallest, so the output is never "
    "worse than the input. --no-guard moves each vertex by its smoother's formula alone.",
)
@click.option(
    "--log",
    "log_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write one row per sweep (sweep 0 = input): CSV for .csv, JSON Lines for .jsonl. "
    "With several inputs the name must contain {stem}, e.g. logs/{stem}.csv.",
)
@click.option(
    "--no-timings",
    is_flag=True,
    help="Write 0 in the log's seconds column, so that the same run gives the same log bytes.",
)
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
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
    if log_path is not None:
        if log_kind(log_path) is None:
            raise click.BadParameter(
                f"'{log_path}': the log must end in .csv or .jsonl", param_hint="'--log'"
            )
        if many and "{stem}" not in str(log_path):
            raise click.BadParameter(
                "with several inputs the log name must contain {stem}", param_hint="'--log'"
            )
    jobs = []
    for inp in inputs:
        if output is not None:
            out = output
        elif output_dir is not None:
            out = output_dir / inp.name
        else:
            out = default_output(inp)
        if out.exists() and inp.exists() and out.resolve() == inp.resolve():
            raise click.BadParameter(
                f"the output '{out}' would overwrite the input", param_hint="'-o'"
            )
        try:
            if not is_pvtu(out):
                output_format(out)
        except OdtmeshError as exc:
            raise click.BadParameter(str(exc), param_hint="'-o'") from None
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
                    console.print(summary_table(outcome.records, outcome.info, f"{inp} -> {out}"))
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
        info = dict(result.info, stop_reason=result.stop_reason)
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
            console.print(summary_table(result.records, info, f"{inp} -> {out}", shapes))
    if many and not quiet:
        console.print(f"{len(jobs)} files: {len(jobs) - failed} smoothed, {failed} failed")
    if failed:
        raise click.exceptions.Exit(1)


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["adapt"][2])
@click.argument("inp", metavar="INPUT", type=click.Path(path_type=Path))
@click.option(
    "--metric",
    default="iso",
    show_default=True,
    callback=_metric_spec,
    help="The function f whose interpolation error the adapted mesh minimises, as for "
    "'odtmesh smooth' (iso, quad:, expr:, field:NAME of INPUT as the background mesh).",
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
    "-o",
    "--output",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Output mesh [default: <stem>.adapted<suffix> beside INPUT]; the format follows "
    "the suffix, .msh is gmsh.",
)
@click.option("--material", metavar="NAME", help="The integer cell data of the materials, "
              "as for 'odtmesh smooth'.")  # fmt: skip
@click.option(
    "--log",
    "log_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write one row per cycle (cycle 0 = input): CSV for .csv, JSON Lines for .jsonl.",
)
@click.option("--no-timings", is_flag=True, help="Write 0 in the log's seconds column.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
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
    out = output if output is not None else default_output(inp, "adapted")
    if out.exists() and inp.exists() and out.resolve() == inp.resolve():
        raise click.BadParameter(f"the output '{out}' would overwrite the input", param_hint="'-o'")
    try:
        output_format(out)
    except OdtmeshError as exc:
        raise click.BadParameter(str(exc), param_hint="'-o'") from None
    if log_path is not None and log_kind(log_path) is None:
        raise click.BadParameter(f"'{log_path}': the log must end in .csv or .jsonl",
                                 param_hint="'--log'")  # fmt: skip
    for q in [out] + ([log_path] if log_path else []):
        parent = q.parent if str(q.parent) else Path(".")
        if not parent.is_dir():
            raise OdtmeshError(f"cannot write '{q}': directory '{parent}' does not exist")
    console = Console(stderr=True, highlight=False)
    mesh = read(inp, material=material)
    if not quiet:
        for note in getattr(mesh.source, "notes", ()):
            console.print(f"odtmesh: note: {inp}: {note}", soft_wrap=True)
        # the largest mesh of the run: the target's cells (about 2 per vertex for
        # triangles, 6 for tetrahedra), or the input's for an error target
        _note_compiling(
            console, smoother, max(len(mesh.cells), (vertices or 0) * (2 if mesh.dim == 2 else 6))
        )

    def progress(rec) -> None:
        _signals.check()
        if not quiet:
            console.print(
                f"{inp.name}: {rec.stage} {rec.cycle}: {rec.vertices} vertices, split "
                f"{rec.split}, collapsed {rec.collapsed}, flips {rec.flips}, error "
                f"{rec.error:.6g}, min angle {rec.min_angle:.2f}, edges in [0.7, 1.4] "
                f"{100 * rec.in_band:.1f}% ({rec.seconds:.2f} s)",
                soft_wrap=True,
            )

    result = run_adapt(mesh, metric, vertices=vertices, error=error_target, p=p, cycles=cycles,
                       smoother=smoother, sweeps=sweeps, hessian_floor=hessian_floor,
                       callback=progress)  # fmt: skip
    _signals.check()
    lost = write(result.mesh, out)
    if log_path is not None:
        meta = {"version": _version(), "command": " ".join(["odtmesh", *sys.argv[1:]])}
        write_log(result.records, log_path, meta, timings=not no_timings, columns=ADAPT_COLUMNS)
    if quiet:
        return
    for text in lost + verify(result.mesh, out):
        console.print(f"odtmesh: warning: {out}: {text}", soft_wrap=True)
    from rich.table import Table

    first, last = result.records[0], result.records[-1]
    what = "dihedral angle" if result.mesh.dim == 3 else "angle"
    t = Table(title=f"{inp} -> {out}", title_justify="left")
    for col, just in (("", "left"), ("before", "right"), ("after", "right")):
        t.add_column(col, justify=just)
    t.add_row("vertices", str(first.vertices), str(last.vertices))
    t.add_row("cells", str(first.cells), str(last.cells))
    t.add_row("error", f"{first.error:.6g}", f"{last.error:.6g}")
    t.add_row(f"min {what}", f"{first.min_angle:.2f}", f"{last.min_angle:.2f}")
    t.add_row("edges in [0.7, 1.4]", f"{100 * first.in_band:.1f}%", f"{100 * last.in_band:.1f}%")
    t.add_row("max / mean edge length", f"{first.max_length:.3g} / {first.mean_length:.3g}",
              f"{last.max_length:.3g} / {last.mean_length:.3g}")  # fmt: skip
    t.add_row("cycles", "", str(last.cycle))
    t.add_row("time (s)", "", f"{sum(r.seconds for r in result.records):.2f}")
    info = result.info
    why = result.stop_reason + (f" ({result.stop_detail})" if result.stop_detail else "")
    t.caption = (
        f"target {info['target']}, p = {info['p']:g}; {info['metric']}; error: "
        f"{info['error_kind']}; edge lengths in the target metric; stopped: {why}"
    )
    t.caption_justify = "left"
    console.print(t)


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
@click.option(
    "--metric",
    default="iso",
    show_default=True,
    callback=_metric_spec,
    help="The function f of the error, as for 'odtmesh smooth'.",
)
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
    import json as _json
    from types import SimpleNamespace

    from odtmesh.cli.log import histogram, quality_table
    from odtmesh.io.reading import read_raw
    from odtmesh.quality.report import assess

    pts, cells = read_raw(mesh)
    spec = metric
    if spec.startswith("field:"):
        met = parse_metric(spec, pts.shape[1], read(mesh))
    else:
        met = parse_metric(spec, pts.shape[1], SimpleNamespace(points=pts, cells=cells))
    # the metric-based error of a field is the p = 1 one; other norms need f itself
    full = pts.shape[1] == 2 and not spec.startswith("field:")
    rep = assess(pts, cells, met, ps or ([1.0, 2.0, math.inf] if full else [1.0]))
    if as_json:
        out = {k: v for k, v in rep.items() if not k.startswith("_")}
        click.echo(_json.dumps(out, indent=2, default=float))
        return
    console = Console(highlight=False)
    console.print(quality_table(rep, str(mesh)))
    three = rep["dimension"] == 3
    title = "dihedral angles (degrees)" if three else "angles (degrees)"
    console.print(histogram(rep["_angles"], 0, 180, 18, title))
    console.print(
        histogram(rep["_radius_ratio"], 0, 1, 10, "radius ratio " + ("3r/R" if three else "2r/R"))
    )


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["plot"][2])
@click.argument("mesh", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path, dir_okay=False),
    required=True,
    help="The picture to write (PNG).",
)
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


def _version() -> str:
    """odtmesh's version (read from the installed metadata only when a log needs it)."""
    import odtmesh

    return odtmesh.__version__


def _kernels_compiled(smoother: str, cells: int) -> bool:
    """Whether the smoother's sweep kernel for a mesh of this many cells runs without
    compiling (else the first run compiles, half a minute): built ahead of time, or in
    numba's cache."""
    sweep = REGISTRY[smoother].sweep
    if isinstance(sweep, compiled.Kernel):
        return sweep.ready(cells)
    return compiled.in_numba_cache(sweep)  # a plug-in's numba function


def _note_compiling(console, smoother: str, cells: int) -> None:
    """Say so before a run whose sweep kernel, for meshes of this many cells, compiles."""
    if not _kernels_compiled(smoother, cells):
        console.print("odtmesh: compiling the kernels (first run only, about half a minute)")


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
        meta = {"version": _version(), "command": " ".join(["odtmesh", *sys.argv[1:]]),
                "ranks": comm.size}  # fmt: skip
        write_log(outcome.records, log, meta, timings=not no_timings,
                  columns=LOG_COLUMNS + ["comm_seconds"])  # fmt: skip
    return outcome


def _smooth_one(inp, out, log, options, console, quiet, no_timings, fix_tags=(), material=None):
    for p in [out] + ([log] if log else []):
        parent = p.parent if str(p.parent) else Path(".")
        if not parent.is_dir():
            raise OdtmeshError(f"cannot write '{p}': directory '{parent}' does not exist")
    mesh = read(inp, material=material)
    if not quiet:
        for note in getattr(mesh.source, "notes", ()):
            console.print(f"odtmesh: note: {inp}: {note}", soft_wrap=True)
        _note_compiling(console, options["smoother"], len(mesh.cells))
    pin = fix_tag_pins(mesh, list(fix_tags)) if fix_tags else None
    with Reporter(console, options["sweeps"], inp.name, quiet) as rep:

        def record(rec):  # a signal swallowed by a library is raised again here
            _signals.check()
            return rep(rec)

        result = run_smooth(mesh, callback=record, pin=pin, **options)
    _signals.check()
    # what the summary needs of the input, then the input goes: at 10^6 vertices its
    # arrays are a fifth of the run's memory, and the write makes copies of the output's
    m_in, shape_in = len(result.input.cells), None if quiet else _shape(result.input)
    result = dataclasses.replace(result, input=None)
    del mesh
    lost = write(result.mesh, out)
    if not quiet:
        m_out = len(result.mesh.cells)
        if m_in != m_out:
            what = "tetrahedra" if result.mesh.dim == 3 else "triangles"
            why = "flips replace cells" if result.mesh.dim == 3 else "boundary transitions"
            console.print(f"odtmesh: note: {out}: {m_in} -> {m_out} {what} ({why})")
        for text in lost + verify(result.mesh, out):
            console.print(f"odtmesh: warning: {out}: {text}", soft_wrap=True)
    if log is not None:
        meta = {"version": _version(), "command": " ".join(["odtmesh", *sys.argv[1:]])}
        write_log(result.records, log, meta, timings=not no_timings)
    return result, shape_in


def _shape(mesh):
    """The shape figures of ``mesh`` that the summary table shows (``assess``, iso)."""
    from odtmesh.quality.report import assess

    iso_metric = parse_metric("iso", mesh.dim)
    return assess(np.asarray(mesh.points), np.asarray(mesh.cells), iso_metric, [])


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["partition"][2])
@click.argument("inp", metavar="INPUT", type=click.Path(path_type=Path))
@click.option(
    "-n",
    "--parts",
    type=click.IntRange(min=1),
    required=True,
    help="The number of parts (pieces): the ranks that will smooth it.",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path, dir_okay=False),
    help="The .pvtu index to write; the pieces go to OUT/OUT_<k>.vtu beside it "
    "[default: INPUT's name with .pvtu].",
)
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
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
    from odtmesh.io import pvtu
    from odtmesh.parallel import partition as pt

    out = output if output is not None else inp.with_name(Path(inp.name).stem + ".pvtu")
    if not is_pvtu(out):
        raise click.BadParameter(f"'{out}': the output is a .pvtu index", param_hint="'-o'")
    if out.exists() and inp.exists() and out.resolve() == inp.resolve():
        raise click.BadParameter(f"the output '{out}' would overwrite the input", param_hint="'-o'")
    mesh = read(inp)
    m = mesh.source.meshio_mesh
    pieces = pt.split(m, parts)
    pvtu.write_pvtu(pieces, out, dict(m.field_data))
    if not quiet:
        sizes = [sum(len(b.data) for b in p.cells if b.type.startswith(pt.top_family(p)))
                 for p in pieces]  # fmt: skip
        Console(stderr=True, highlight=False).print(
            f"{inp} -> {out}: {parts} pieces of {min(sizes)} to {max(sizes)} cells", soft_wrap=True
        )


@click.command(epilog=EXIT_CODES, short_help=COMMANDS["merge"][2])
@click.argument("inp", metavar="INPUT", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path, dir_okay=False),
    required=True,
    help="The mesh to write, in any format 'smooth' writes (.msh, .vtu, .mesh, ...).",
)
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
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
    try:
        output_format(output)
    except OdtmeshError as exc:
        raise click.BadParameter(str(exc), param_hint="'-o'") from None
    mesh = read(inp)
    lost = write(mesh, output)
    if not quiet:
        console = Console(stderr=True, highlight=False)
        for text in lost + verify(mesh, output):
            console.print(f"odtmesh: warning: {output}: {text}", soft_wrap=True)
        console.print(f"{inp} -> {output}: {len(mesh.points)} points, {len(mesh.cells)} cells",
                      soft_wrap=True)  # fmt: skip
