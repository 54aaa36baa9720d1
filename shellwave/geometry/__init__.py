"""Surfaces: gmsh meshes in DOLFINx, named points and edges, exact geodesics of the built-in shapes."""
