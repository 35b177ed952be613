"""Functions on a mesh: point location in a simplicial mesh, linear interpolation and the
transfer of vertex and cell fields between meshes, Hessian recovery from vertex values."""
