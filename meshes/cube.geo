// The unit cube [-L/2, L/2]^3 of shellwave's "cube" kind (L = 1) as a gmsh .geo, to start your own
// geometry from. Mesh it and use the file in a scene:
//     gmsh -2 -order 2 meshes/cube.geo -o meshes/cube-geo.msh
//     [mesh]
//     file = "../meshes/cube-geo.msh"     # relative to the scene file's folder
//     [chemistry]
//     origin = "vertex"                   # a Physical Point below
// shellwave reads it as a plain .msh (no sidecar): it orients the triangles outward itself, takes
// the Physical Points as named points and uses the chord distance to the origin. (`shellwave mesh
// cube ...` writes the same cube with its sidecar: exact geodesics, all named points.)
SetFactory("OpenCASCADE");
L = 1.0;
size = 0.1;
Box(1) = {-L/2, -L/2, -L/2, L, L, L};
Mesh.MeshSizeMin = size;
Mesh.MeshSizeMax = size;
// the named points: a vertex and the centre of the top face (a mesh node: the face is split there)
Point(100) = {0, 0, L/2};
BooleanFragments{ Surface{1:6}; Delete; }{ Point{100}; Delete; }
Physical Point("vertex") = {Point In BoundingBox{L/2 - 1e-6, L/2 - 1e-6, L/2 - 1e-6, L/2 + 1e-6, L/2 + 1e-6, L/2 + 1e-6}};
Physical Point("face_centre") = {Point In BoundingBox{-1e-6, -1e-6, L/2 - 1e-6, 1e-6, 1e-6, L/2 + 1e-6}};
Physical Surface("surface") = {Surface{:}};
