"""Configuration: the scene schema, its validation and the built-in catalogue. Imports no dolfinx or gmsh."""
