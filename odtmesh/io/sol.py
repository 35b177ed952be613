"""MMG's ``.sol`` files: sizes (one scalar per vertex) or metric tensors (3 or 6 entries per
vertex in MMG's order), read for ``--metric field:FILE.sol``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from odtmesh.errors import MeshError
from odtmesh.io.atomic import one_line
from odtmesh.io.load import check_readable


def read_sol(path: str | os.PathLike[str], n: int, dim: int) -> np.ndarray:
    """An MMG metric file (Medit ``.sol``, ASCII, one solution at the vertices) as an
    (n, dim, dim) metric tensor per vertex: a scalar size h is the metric h^-2 I, a
    tensor is given in MMG's order (m11 m12 m22 in 2D, m11 m12 m13 m22 m23 m33 in 3D).
    Raises MeshError with a one-line reason."""
    p = Path(path)
    check_readable(p)
    try:
        tok = p.read_text(errors="replace").split()
    except OSError as exc:
        raise MeshError(f"cannot read '{p}': {exc.strerror or one_line(exc)}") from None
    low = [t.lower() for t in tok]
    if "solatvertices" not in low:
        raise MeshError(f"'{p}' is not an MMG metric file (no SolAtVertices); odtmesh reads "
                        "ASCII .sol files")  # fmt: skip
    try:
        if "dimension" in low:
            fdim = int(tok[low.index("dimension") + 1])
            if fdim != dim:
                raise MeshError(f"'{p}' is a {fdim}D metric, but the mesh is {dim}D")
        k = low.index("solatvertices")
        count, nsol, kind = int(tok[k + 1]), int(tok[k + 2]), int(tok[k + 3])
        if nsol != 1:
            raise MeshError(f"'{p}' holds {nsol} solutions; odtmesh reads one metric")
        ncomp = {1: 1, 3: dim * (dim + 1) // 2}.get(kind)
        if ncomp is None:
            raise MeshError(f"'{p}': solution type {kind} is not a metric (1 scalar, 3 tensor)")
        vals = np.array(tok[k + 4 : k + 4 + count * ncomp], dtype=np.float64)
    except (ValueError, IndexError):
        raise MeshError(f"cannot read '{p}': not a valid .sol file") from None
    if count != n or len(vals) != count * ncomp:
        raise MeshError(f"'{p}' holds {count} values for a mesh of {n} vertices")
    if not np.all(np.isfinite(vals)):
        raise MeshError(f"'{p}' has NaN or infinite values")
    if kind == 1:
        if np.any(vals <= 0):
            raise MeshError(f"'{p}': sizes must be positive")
        return np.eye(dim)[None] / vals[:, None, None] ** 2
    order = [(0, 0), (0, 1), (1, 1)] if dim == 2 else [
        (0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]  # fmt: skip
    vals = vals.reshape(count, ncomp)
    m = np.zeros((count, dim, dim))
    for c, (i, j) in enumerate(order):
        m[:, i, j] = m[:, j, i] = vals[:, c]
    return m
