"""Topology changes: ``WorkingMesh`` (the one mutable mesh) and the compiled operations
it runs: 2D and 3D flips, edge removal, edge splits and collapses."""
