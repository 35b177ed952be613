"""A smooth geometric model of a mesh's boundaries and interfaces, built from the mesh.

Features (``odtmesh.model.features``):

- 2D: the feature edges are the boundary, the material interfaces and the constrained
  edges; they form *curves*, chains of segments between *corners*: vertices where the
  curve turns by more than ``corner_angle`` (default 30 degrees), where other than two
  feature edges meet, where the edges' tags change (constrained edge tag, materials on
  either side) and pinned vertices. A closed curve without corners has none.
- 3D: the faces of the tetrahedra on the boundary or between materials, and the
  constrained faces, split into *patches* by *ridges*: edges where the faces' normals
  turn by more than ``ridge_angle`` (default 45 degrees, as MMG), where the face tags
  change, edges with other than two faces, and the mesh's line elements. Ridge edges form
  *ridge curves* between corners (as in 2D: other than two ridge edges, a turn by more
  than ``corner_angle``, pinned vertices).
- FROZEN vertices, where no model can be built, never an exception: a boundary touching
  itself (a non-manifold edge or vertex of the domain's boundary, two triangles sharing a
  vertex only in 2D), patches touching at a vertex, a cusp (a vertex whose normal makes
  more than 75 degrees with one of its faces', a cone's tip). They stay where they are;
  ``Model.notes`` says how many and why. Faces at them keep flat edges there.

Reconstruction (docs/model.md has the why and the measured accuracy):

- curves (2D curves, 3D ridges): one cubic Bezier per segment, through its two vertices,
  with the tangent at each vertex of the circle through the vertex and its two chain
  neighbours (one-sided at a corner: the circle through it and the next two), and the
  handle length of the circular arc with those end tangents, L / (3 cos^2(a/2)) (L the
  chord, a the tangent's angle to it). Circles are reproduced to O(h^6), straight pieces
  exactly (three collinear vertices give the chord's direction: the cubic is the segment).
- 3D patches: a cubic Bezier triangle per input face (PN triangles, as MMG): the normal
  of each (vertex, patch) from a least-squares quadric over the vertex's two rings in the
  patch (planes exactly), the edge control points on the vertices' tangent planes with
  the circle's handle length, the ridge curves' own control points on ridge edges (the
  patches meet the ridge curves exactly), the centre point E + (E - V) / 2.

API::

    model = odtmesh.model.build(mesh, corner_angle=30.0, ridge_angle=45.0,
                                facet_tags=None, pinned=None)
    model.kind          # (N,) INTERIOR, SURFACE, CURVE, CORNER or FROZEN per vertex
    model.piece         # (N,) patch of a SURFACE vertex, curve of a CURVE vertex, else -1
    model.vertex_hint   # (N,) an element of each boundary vertex, -1 inside
    model.hints_of(elements)               # hints of input edges (K, 2) / faces (K, 3)
    model.project(points, hint)            # -> (closest points, new hints)
    model.edge_point(a, b, hint)           # -> (point between a and b, hint)
    model.curvature(points, hint)          # -> (P,) curvature at the closest points
    model.distances(points), model.distance(points)   # per point / largest
    size_for_deviation(kappa, D)           # sqrt(8 D / kappa)

A *hint* is an element number: 0 .. S-1 the segments (``model.segments``), S .. S+F-1 the
faces (``model.faces``, 3D). It says which piece a point belongs to; ``project`` keeps the
point on that piece (a curve between its corners, a patch within its ridges), walking
from the hinted element to the one the closest point is on, and returns that element as
the point's new hint. A vertex's first hint is ``vertex_hint``; a new vertex on an edge
takes the edge's (``hints_of``: its segment, or one of its faces). Hint -1: the nearest
piece. CORNER and FROZEN vertices must not move; a CURVE vertex in 3D (on a ridge) is
projected with a segment hint, a SURFACE vertex with a face hint.

Cost: one pass over the cells finds the boundary facets; everything else is proportional
to the boundary (arrays of the facets, their edges and vertices; (N,) arrays of small
integers per vertex). Distances use a ``scipy.spatial.cKDTree`` of points on the model.
"""

from odtmesh.model.features import CORNER, CURVE, FROZEN, INTERIOR, KIND_NAMES, SURFACE
from odtmesh.model.model import CORNER_ANGLE, RIDGE_ANGLE, Model, build, size_for_deviation

__all__ = [
    "CORNER", "CORNER_ANGLE", "CURVE", "FROZEN", "INTERIOR", "KIND_NAMES", "Model",
    "RIDGE_ANGLE", "SURFACE", "build", "size_for_deviation",
]  # fmt: skip
