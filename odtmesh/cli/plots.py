"""Pictures (optional extra ``plot``: matplotlib): the mesh coloured by cell quality and
the error per sweep (the paper's Figures 5-8)."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from odtmesh.errors import OdtmeshError
from odtmesh.io.atomic import check_parent, write_atomic
from odtmesh.kernels.geometry import cell_facets, facet_keys
from odtmesh.kernels.shape import triangle_shape


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise OdtmeshError(
            "plotting needs matplotlib, which is not installed: pip install 'odtmesh[plot]'"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def read_log(path: Path) -> list[dict]:
    """Rows of an odtmesh log (.csv or .jsonl) of ``smooth`` (one per sweep) or ``adapt``
    (one per cycle, then the closing stage's under the last cycle's number): each row's
    ``step``, what the step is (``kind``: "sweep" or "cycle") and its ``error``."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise OdtmeshError(f"cannot read the log '{path}': {exc.strerror}") from None
    try:
        if Path(path).suffix.lower() in (".jsonl", ".ndjson"):
            rows = [json.loads(line) for line in text.splitlines() if line.strip()]
        else:
            rows = list(csv.DictReader(text.splitlines()))
        kind = "cycle" if rows and "cycle" in rows[0] else "sweep"
        return [{"step": int(r[kind]), "kind": kind, "error": float(r["error"])} for r in rows]
    except (ValueError, KeyError, TypeError) as exc:
        raise OdtmeshError(f"'{path}' is not an odtmesh log: {exc}") from None


def draw_mesh(ax, points: np.ndarray, cells: np.ndarray, title: str = "", colour: bool = True):
    """The triangles, edges in black, filled by radius ratio (1 = equilateral)."""
    rr, _ = triangle_shape(points, cells)
    if colour:
        pc = ax.tripcolor(
            points[:, 0],
            points[:, 1],
            cells,
            facecolors=rr,
            cmap="viridis",
            vmin=0,
            vmax=1,
            edgecolors="k",
            linewidth=0.2,
        )
    else:
        pc = ax.triplot(points[:, 0], points[:, 1], cells, color="k", linewidth=0.3)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)
    return pc


def boundary_faces(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Faces (F, 3) of tetrahedra that belong to one tetrahedron only, and that cell."""
    faces = cell_facets(cells)
    owner = np.tile(np.arange(len(cells)), 4)
    _, inverse, counts = np.unique(facet_keys(faces), return_inverse=True, return_counts=True)
    once = counts[inverse.ravel()] == 1
    return faces[once], owner[once]


def draw_surface(ax, points: np.ndarray, cells: np.ndarray, title: str = ""):
    """The boundary surface of a tetrahedral mesh, each face coloured by its cell's
    radius ratio."""
    from matplotlib import cm
    from matplotlib.colors import Normalize
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from odtmesh.kernels.shape import tetra_shape

    faces, owner = boundary_faces(cells)
    rr, _ = tetra_shape(points, cells)
    norm = Normalize(0, 1)
    coll = Poly3DCollection(
        points[faces], facecolors=cm.viridis(norm(rr[owner])), edgecolors="k", linewidths=0.2
    )
    ax.add_collection3d(coll)
    lo, hi = points.min(axis=0), points.max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo + 1e-12)
    ax.set_title(title, fontsize=9)
    return cm.ScalarMappable(norm=norm, cmap="viridis")


def plot(
    points: np.ndarray,
    cells: np.ndarray,
    out: Path,
    logs: Sequence[tuple[str, list[dict]]] = (),
    title: str = "",
) -> None:
    """Write a PNG: the mesh coloured by radius ratio (a tetrahedral mesh: its boundary
    surface), and beside it the error per sweep of each log (semilog), as in the paper's
    Figure 6."""
    out = Path(out)
    check_parent(out)
    plt = _pyplot()
    ncol = 2 if logs else 1
    fig = plt.figure(figsize=(5.5 * ncol, 5))
    if points.shape[1] == 2:
        ax0 = fig.add_subplot(1, ncol, 1)
        pc = draw_mesh(ax0, points, cells, title)
        fig.colorbar(pc, ax=ax0, shrink=0.7, label="radius ratio 2r/R")
    else:
        ax0 = fig.add_subplot(1, ncol, 1, projection="3d")
        pc = draw_surface(ax0, points, cells, title)
        fig.colorbar(pc, ax=ax0, shrink=0.6, label="radius ratio 3r/R of the cell")
    if logs:
        ax = fig.add_subplot(1, ncol, 2)
        for name, rows in logs:
            ax.semilogy(
                [r["step"] for r in rows], [r["error"] for r in rows], "o-", ms=3, label=name
            )
        kinds = sorted({r["kind"] for _, rows in logs for r in rows})
        ax.set_xlabel(" / ".join(kinds))
        ax.set_ylabel("interpolation error Q(T, f, 1)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    write_atomic(out, lambda tmp: fig.savefig(tmp, format="png", dpi=120))
    plt.close(fig)
