"""What one dimension adds to the sweep loop, behind the same hooks.

The driver (``odtmesh.smoothing.driver``) runs the same loop for triangles and tetrahedra; what is
2D only (sliding along curves, boundary transitions, their line elements) and 3D only
(sliding within planar patches, the sliver stage) are extensions, chosen here once from
the mesh. Each hook has a default that does nothing, so a new extension overrides only
what it adds.
"""

from __future__ import annotations

import numpy as np

from odtmesh.errors import OdtmeshError
from odtmesh.mesh import Mesh
from odtmesh.remesh.working import WorkingMesh
from odtmesh.smoothing.boundary import Curves, curves, slide
from odtmesh.smoothing.slivers import SLIVER_ANGLE, remove_slivers

#: no vertex: the empty index array the hooks return by default
NONE: np.ndarray = np.zeros(0, dtype=np.int64)
#: no vertex moves within a plane or along a line (``Extension.kernel_constraints``)
NO_CONSTRAINTS: tuple[np.ndarray, np.ndarray] = (NONE, np.zeros((0, 3)))


class Extension:
    """The hooks, all optional (see the driver for where each is called)."""

    #: whether ``after_class`` must run after every colour class (else the kernel runs
    #: all classes in one call)
    per_class = False
    #: the log's stage name of the record ``finish`` adds
    stage = "final"

    def sliders(self) -> np.ndarray:
        """Vertices this extension moves itself (the sweep kernel skips them)."""
        return NONE

    def kernel_constraints(self) -> tuple[np.ndarray, np.ndarray]:
        """(kind (N,), direction (N, 3)) of the vertices the kernel moves within a plane
        or along a line (``feasibility.on_surface``); empty arrays for none."""
        return NO_CONSTRAINTS

    def after_class(self, run, c: int, h: np.ndarray) -> int:
        """After colour class c moved: the vertices of class c this extension moved."""
        return 0

    def before_sweep(self, run) -> None:
        """Before the moves of a sweep."""

    def after_sweep(self, run) -> int:
        """After the moves of a sweep: the boundary vertices that moved in it."""
        return 0

    def after_flips(self, run) -> tuple[int, int]:
        """After the flips: (vertices that left the boundary, that joined it)."""
        return 0, 0

    def finish(self, run, tolerance: float) -> tuple[int, int] | None:
        """After the last sweep: (vertices moved, flips) of a final stage, logged in a
        record of its own (stage ``stage``), or None for no stage."""
        return None

    def boundary_sliders(self) -> int:
        return 0


class CurveSliding(Extension):
    """Triangles with a free boundary: curve vertices slide along the input's polyline
    (``odtmesh.smoothing.boundary``), and with ``transitions`` leave or join straight boundary
    pieces (``odtmesh.smoothing.transitions``)."""

    per_class = True

    def __init__(self, cv: Curves, transitions: bool) -> None:
        self.cv = cv
        self.transitions = transitions

    def sliders(self) -> np.ndarray:
        return self.cv.sliders

    def after_class(self, run, c: int, h: np.ndarray) -> int:
        wm = run.wm
        st = wm.star()
        idx = np.flatnonzero(wm.col[self.cv.sliders] == c)
        return slide(wm.points, wm.cells, st.ptr, st.inc_t, st.inc_k, self.cv, idx, h,
                     run.frac, run.floor_cos)  # fmt: skip

    def after_flips(self, run) -> tuple[int, int]:
        if not self.transitions:
            return 0, 0
        from odtmesh.smoothing import transitions

        return transitions.run(run, self.cv, run.guard_metric())

    def boundary_sliders(self) -> int:
        return len(self.cv.sliders)


class PlaneSliding(Extension):
    """Tetrahedra with a free boundary: boundary vertices move within their planar patch
    or along their straight feature edge (``odtmesh.smoothing.surface``), in the sweep kernel."""

    def __init__(self, kind: np.ndarray, direction: np.ndarray) -> None:
        self.kind = np.ascontiguousarray(kind)
        self.direction = np.ascontiguousarray(direction)
        self.on = np.flatnonzero(self.kind > 0)

    def kernel_constraints(self) -> tuple[np.ndarray, np.ndarray]:
        return self.kind, self.direction

    def before_sweep(self, run) -> None:
        self.before = run.wm.points[self.on].copy()

    def after_sweep(self, run) -> int:
        return int(np.any(run.wm.points[self.on] != self.before, axis=1).sum())

    def boundary_sliders(self) -> int:
        return int(len(self.on))


class SliverStage(Extension):
    """Tetrahedra: the sliver stage after the last sweep (``odtmesh.smoothing.slivers``)."""

    stage = "slivers"

    def finish(
        self,
        run,
        tolerance: float,
        angle: float = SLIVER_ANGLE,
        shape: tuple | None = None,
        slide: tuple | None = None,
    ) -> tuple[int, int]:
        """The stage on the cells ``slivers.flat_cells(..., angle, shape)``, boundary
        vertices sliding by ``slide`` if given (``slivers.remove_slivers``): (moved,
        flips)."""
        wm = run.wm
        fd = run.metric.flip_data(wm.points, wm.cells, wm.vertex_origin)
        err = run.metric.error(wm.points, wm.cells, wm.vertex_origin)
        cap, m, nflips, moved, made, _ = remove_slivers(
            wm.points, wm.capacity(), wm.m, run.free, fd, err, run.frac,
            run.max_flips * wm.m, tolerance, angle, shape, slide,
        )  # fmt: skip
        wm.adopt(cap, m, made)
        return moved, nflips


def build(
    mesh: Mesh,
    wm: WorkingMesh,
    free_boundary: bool,
    corner_angle: float,
    pin: np.ndarray | None,
    transitions: bool,
    slivers: bool | None,
    swap: bool,
) -> list[Extension]:
    """The extensions of this mesh's dimension for these options."""
    triangles = mesh.cells.shape[1] == 3
    if slivers is None:  # the stage perturbs and flips: not for a moves-only run
        slivers = not triangles and swap
    if slivers and triangles:
        raise OdtmeshError("the sliver stage is for tetrahedral meshes")
    out: list[Extension] = []
    if free_boundary:
        pinned = (
            np.zeros(len(mesh.points), dtype=bool) if mesh.pinned is None else np.array(mesh.pinned)
        )
        if pin is not None:
            pinned |= np.asarray(pin, dtype=bool)
        perm = wm.vertex_origin
        if triangles:
            inv = np.empty(len(perm), dtype=np.int64)
            inv[perm] = np.arange(len(perm))
            out.append(CurveSliding(curves(mesh, corner_angle, pinned).renumbered(inv, perm),
                                    transitions))  # fmt: skip
        else:
            from odtmesh.smoothing.surface import constraints

            kind, direction = constraints(mesh, pinned)
            out.append(PlaneSliding(kind[perm], direction[perm]))
    if slivers:
        out.append(SliverStage())
    return out
