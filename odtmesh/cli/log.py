"""What the CLI shows and logs: the per-sweep log file, progress and the summary table.

The library never prints; everything here is called by the CLI.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.console import Console
from rich.table import Table

from odtmesh.io.atomic import write_atomic
from odtmesh.kernels.geometry import SMALL_ANGLE
from odtmesh.smoothing.driver import SmoothInfo, SweepRecord

if TYPE_CHECKING:
    from rich.progress import Progress, TaskID

    from odtmesh.assessment.report import QualityReport

#: the log's columns, in order (see README "The log")
LOG_COLUMNS = [
    "sweep",
    "error",
    "moved",
    "flips",
    "min_angle",
    "max_angle",
    "seconds",
    "boundary_moved",
    "small_angles",
    "left_boundary",
    "joined_boundary",
    "stage",
]
#: the adaptation log's columns (``odtmesh.adapt.CycleRecord``)
ADAPT_COLUMNS = [
    "cycle",
    "vertices",
    "cells",
    "split",
    "collapsed",
    "flips",
    "moved",
    "error",
    "min_angle",
    "min_mean_ratio",
    "max_length",
    "mean_length",
    "in_band",
    "seconds",
    "stage",
]
LOG_SUFFIXES = {".csv": "csv", ".jsonl": "jsonl", ".ndjson": "jsonl"}


def log_kind(path: Path) -> str | None:
    """'csv' or 'jsonl' for a log path, by suffix; None if the suffix is not a log format."""
    return LOG_SUFFIXES.get(path.suffix.lower())


def _num(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def format_log(
    records: Sequence[Any],
    kind: str,
    meta: dict[str, str] | None = None,
    timings: bool = True,
    columns: Sequence[str] = LOG_COLUMNS,
) -> str:
    """The log text: CSV with a header row, or one JSON object per line; ``columns``
    of the records (``SweepRecord``: LOG_COLUMNS; ``adapt.CycleRecord``: ADAPT_COLUMNS).

    The first row also carries ``meta`` (the odtmesh version and the command) in
    extra trailing columns/keys; ``timings=False`` writes 0 for the seconds (and the
    communication seconds of a run on several ranks).
    """
    meta = meta or {}
    columns = list(columns)
    rows = []
    for r in records:
        row = r.as_dict()
        if not timings:
            for k in ("seconds", "comm_seconds"):
                if k in row:
                    row[k] = 0.0
        rows.append(row)
    cols = columns + list(meta)
    if kind == "jsonl":
        out = []
        for i, r in enumerate(rows):
            obj = {k: _num(r[k]) for k in columns}
            if i == 0:
                obj.update(meta)
            out.append(json.dumps(obj) + "\n")
        return "".join(out)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for i, r in enumerate(rows):
        vals = [repr(r[k]) if isinstance(r[k], float) else r[k] for k in columns]
        w.writerow(vals + [meta[k] if i == 0 else "" for k in meta])
    return buf.getvalue()


def write_log(
    records: Sequence[Any],
    path: Path,
    meta: dict[str, str] | None = None,
    timings: bool = True,
    columns: Sequence[str] = LOG_COLUMNS,
) -> None:
    """Write the log atomically; the format follows the suffix (.csv, .jsonl)."""
    kind = log_kind(path) or "csv"
    write_atomic(path, None, text=format_log(records, kind, meta, timings, columns))


class Reporter:
    """Progress on stderr: a rich bar on a terminal, one plain line per sweep otherwise."""

    def __init__(self, console: Console, total: int, label: str, quiet: bool) -> None:
        self.console = console
        self.total = total
        self.label = label
        self.quiet = quiet
        self.progress: Progress | None = None
        self.task: TaskID | None = None

    def __enter__(self) -> Reporter:
        if not self.quiet and self.console.is_terminal:
            # imported here: a run that shows no bar (not a terminal, --quiet) skips it
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            self.progress = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("error {task.fields[error]}"),
                TimeElapsedColumn(),
                console=self.console,
                transient=True,
            )
            self.progress.__enter__()
            self.task = self.progress.add_task(self.label, total=self.total, error="-")
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.progress is not None:
            self.progress.__exit__(exc_type, exc, tb)

    def __call__(self, rec: SweepRecord) -> None:
        if self.quiet:
            return
        if self.progress is not None and self.task is not None:
            self.progress.update(self.task, completed=rec.sweep, error=f"{rec.error:.6g}")
        elif rec.stage == "slivers":
            self.console.print(
                f"{self.label}: sliver stage error {rec.error:.6g} moved {rec.moved} "
                f"flips {rec.flips} min angle {rec.min_angle:.2f} ({rec.seconds:.3f} s)",
                highlight=False,
                soft_wrap=True,
            )
        else:
            self.console.print(
                f"{self.label}: sweep {rec.sweep}/{self.total} error {rec.error:.6g} "
                f"moved {rec.moved} flips {rec.flips} min angle {rec.min_angle:.2f} "
                f"({rec.seconds:.3f} s)",
                highlight=False,
                soft_wrap=True,
            )


def summary_table(
    records: Sequence[SweepRecord],
    info: SmoothInfo | None,
    stop_reason: str,
    title: str,
    shapes: Sequence[QualityReport] | None = None,
) -> Table:
    """Before/after table: error, angles, shape (from ``odtmesh quality``), flips, time."""
    first, last = records[0], records[-1]
    sweeps = [r for r in records if r.stage != "slivers"]
    stage = [r for r in records if r.stage == "slivers"]
    t = Table(title=title, title_justify="left")
    t.add_column("")
    t.add_column("before", justify="right")
    t.add_column("after", justify="right")
    change = (last.error / first.error - 1) * 100 if first.error else float("nan")
    t.add_row("error Q(T, f, 1)", f"{first.error:.6g}", f"{last.error:.6g} ({change:+.1f}%)")
    what = "dihedral angle" if info is not None and info.dimension == 3 else "angle"
    t.add_row(f"min {what}", f"{first.min_angle:.2f}", f"{last.min_angle:.2f}")
    t.add_row(f"max {what}", f"{first.max_angle:.2f}", f"{last.max_angle:.2f}")
    t.add_row(
        f"cells with {what} < {SMALL_ANGLE:g}", str(first.small_angles), str(last.small_angles)
    )
    if stage:
        before, after = sweeps[-1], stage[0]
        de = (after.error / before.error - 1) * 100 if before.error else float("nan")
        t.add_row(
            "sliver stage",
            f"{before.min_angle:.2f} deg, {before.small_angles} < {SMALL_ANGLE:g}",
            f"{after.min_angle:.2f} deg, {after.small_angles} < {SMALL_ANGLE:g}, "
            f"error {de:+.2f}%, {after.moved} moved, {after.flips} flips",
        )
    if shapes:
        a, b = shapes
        t.add_row("Q(T, |x|^2, 1) / bound", f"{a.bound_ratio:.4f}", f"{b.bound_ratio:.4f}")
        t.add_row("min radius ratio", f"{a.radius_ratio.min:.3f}", f"{b.radius_ratio.min:.3f}")
    t.add_row("sweeps", "", str(last.sweep))
    t.add_row("flips", "", str(sum(r.flips for r in sweeps)))
    if any(r.boundary_moved for r in records):
        t.add_row("boundary moves", "", str(sum(r.boundary_moved for r in records)))
    left = sum(r.left_boundary for r in records)
    joined = sum(r.joined_boundary for r in records)
    if left or joined:
        t.add_row("boundary transitions", "", f"{left} left, {joined} joined")
    t.add_row("time (s)", "", f"{sum(r.seconds for r in records):.3f}")

    def get(name: str) -> Any:
        return getattr(info, name, None)

    t.caption = (
        f"{get('smoother')} {get('equation')}; {get('metric')}; "
        f"error: {get('error_kind')}; flips: {get('flip_rule')}; "
        f"stopped: {stop_reason}"
        + (f"; no flips: {get('keep_topology')}" if get("keep_topology") else "")
    )
    t.caption_justify = "left"
    return t


def histogram(values, lo: float, hi: float, bins: int, title: str, width: int = 40) -> Table:
    """A terminal histogram: one row per bin with a bar and the count."""
    counts, edges = np.histogram(np.clip(values, lo, hi), bins=bins, range=(lo, hi))
    top = max(int(counts.max()), 1)
    t = Table(title=title, title_justify="left", show_header=False, box=None, pad_edge=False)
    t.add_column(justify="right")
    t.add_column()
    t.add_column(justify="right")
    for c, a, b in zip(counts, edges[:-1], edges[1:]):
        bar = "█" * int(round(width * c / top))
        if c and not bar:
            bar = "▏"
        t.add_row(f"{a:g}-{b:g}", f"[cyan]{bar}[/cyan]", str(int(c)))
    return t


def quality_table(rep: QualityReport, title: str) -> Table:
    """The quality report as a table."""
    t = Table(title=title, title_justify="left", show_header=False)
    t.add_column()
    t.add_column(justify="right")
    t.add_row("vertices / cells / dimension", f"{rep.vertices} / {rep.cells} / {rep.dimension}")
    t.add_row("f", str(rep.metric))
    for p, v in rep.error.items():
        t.add_row(f"Q(T, f, {p})", f"{v:.6g}  [dim]({rep.error_method[p]})[/dim]")
    t.add_row("Q(T, |x|^2, 1) / lower bound", f"{rep.bound_ratio:.4f}")
    what = "dihedral angle" if rep.dimension == 3 else "angle"
    t.add_row(f"min / max {what}", f"{rep.min_angle:.2f} / {rep.max_angle:.2f}")
    t.add_row(f"cells with {what} < {SMALL_ANGLE:g}", str(rep.small_angles))
    rr, er = rep.radius_ratio, rep.edge_ratio
    t.add_row("radius ratio min / mean / max", f"{rr.min:.3f} / {rr.mean:.3f} / {rr.max:.3f}")
    t.add_row(
        "edge ratio in the metric min / mean / max",
        f"{er.min:.3f} / {er.mean:.3f} / {er.max:.3f}",
    )
    t.add_row("inverted / degenerate cells", f"{rep.inverted} / {rep.degenerate}")
    return t
