"""Regenerate the sample meshes. Run from the repository root:

    python sample_meshes/make_samples.py

square.vtu needs numpy, scipy and meshio; two_materials.msh needs the gmsh Python
package (installed by the ``test`` extra).
"""

from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np
from scipy.spatial import Delaunay

HERE = Path(__file__).resolve().parent


def paper_square(seed: int = 2004, per_side: int = 20, interior: int = 361):
    """The paper's first example: per_side equally spaced nodes on each side of the unit
    square (corners shared), `interior` uniformly random interior nodes, Delaunay."""
    s = np.linspace(0.0, 1.0, per_side)
    ring = np.concatenate(
        [
            np.c_[s[:-1], 0 * s[:-1]],
            np.c_[0 * s[:-1] + 1, s[:-1]],
            np.c_[s[:0:-1], 0 * s[:-1] + 1],
            np.c_[0 * s[:-1], s[:0:-1]],
        ]
    )
    rng = np.random.default_rng(seed)
    pts = np.vstack([ring, rng.uniform(0.0, 1.0, (interior, 2))])
    cells = Delaunay(pts).simplices
    return pts, cells


def two_materials(path: Path, size: float = 0.08) -> None:
    """A disc of radius 0.3 (physical surface 2, "disc") inside the unit square (physical
    surface 1, "outer"), with physical curves for the outer boundary (10) and the
    interface (20), meshed by gmsh's default 2D algorithm, written as gmsh 4.1 ASCII."""
    import gmsh

    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("two_materials")
        sq = gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        disc = gmsh.model.occ.addDisk(0.5, 0.5, 0, 0.3, 0.3)
        out, _ = gmsh.model.occ.fragment([(2, sq)], [(2, disc)])
        gmsh.model.occ.synchronize()
        surfaces = [t for dim, t in out if dim == 2]
        areas = {t: gmsh.model.occ.getMass(2, t) for t in surfaces}
        inner = min(areas, key=areas.get)
        outer = max(areas, key=areas.get)
        gmsh.model.addPhysicalGroup(2, [outer], 1, "outer")
        gmsh.model.addPhysicalGroup(2, [inner], 2, "disc")
        inner_curves = {c for _, c in gmsh.model.getBoundary([(2, inner)], oriented=False)}
        outer_curves = {c for _, c in gmsh.model.getBoundary([(2, outer)], oriented=False)}
        gmsh.model.addPhysicalGroup(1, sorted(outer_curves - inner_curves), 10, "boundary")
        gmsh.model.addPhysicalGroup(1, sorted(inner_curves), 20, "interface")
        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.option.setNumber("Mesh.MeshSizeMin", size)
        gmsh.model.mesh.generate(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def main() -> None:
    pts, cells = paper_square()
    meshio.write(HERE / "square.vtu", meshio.Mesh(np.c_[pts, 0 * pts[:, 0]], [("triangle", cells)]))
    two_materials(HERE / "two_materials.msh")


if __name__ == "__main__":
    main()
