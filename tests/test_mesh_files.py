"""Mesh files without shellwave's sidecar: a plain gmsh .msh and the surface formats meshio reads,
their orientation made consistent (outward where closed) and named points given in the scene.
Small meshes written on the fly; ``parallel`` tests also run under mpiexec -n 2."""

import math
from pathlib import Path

import meshio
import numpy as np
import pytest
from mpi4py import MPI

# meshio's STL reader tests a binary file's size in int32 (harmless here)
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")

from shellwave.errors import InputError
from shellwave.geometry import meshes

COMM = MPI.COMM_WORLD


def icosphere(levels=2):
    """Points on the unit sphere and outward triangles (a subdivided icosahedron, 320 cells)."""
    t = (1 + 5 ** 0.5) / 2
    x = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    x = [np.array(p) / np.linalg.norm(p) for p in x]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
         (8, 6, 7), (9, 8, 1)]
    for _ in range(levels):
        mid, g = {}, []

        def m(i, j):
            k = (min(i, j), max(i, j))
            if k not in mid:
                p = x[i] + x[j]
                x.append(p / np.linalg.norm(p))
                mid[k] = len(x) - 1
            return mid[k]
        for a, b, c in f:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            g += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = g
    return np.array(x), np.array(f)


def shared(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("files") if COMM.rank == 0 else None
    return Path(COMM.bcast(str(p) if p else None, root=0))


def write(path: Path, points, cells, kind="triangle") -> Path:
    if COMM.rank == 0:
        meshio.write(str(path), meshio.Mesh(points, [(kind, cells)]))
    COMM.barrier()
    return path


def normals_dot(surface, direction):
    """(J0 × J1) · direction(centroid) of every local cell (P1 vertices)."""
    mesh = surface.mesh
    x = mesh.geometry.x[mesh.geometry.dofmaps[0][:, :3]]
    n = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    return np.einsum("ij,ij->i", n, direction(x.mean(axis=1)))


def scrambled(cells):
    """Every other triangle flipped (a mesh from a careless exporter)."""
    c = cells.copy()
    c[::2] = c[::2][:, [0, 2, 1]]
    return c


@pytest.mark.parallel
@pytest.mark.parametrize("suffix", [".stl", ".obj", ".vtu", ".ply", ".vtk"])
def test_meshio_formats_are_read_outward(tmp_path_factory, suffix):
    x, f = icosphere()
    path = write(shared(tmp_path_factory) / f"ball{suffix}", 2.0 * x, scrambled(f))
    meshes.check_msh(path)
    s = meshes.read_msh(path, points={"origin": [0.0, 0.0, 2.05]})
    assert s.kind == "file" and s.closed and s.params["order"] == 1
    assert COMM.allreduce(s.mesh.topology.index_map(2).size_local) == len(f)
    assert np.all(normals_dot(s, lambda c: c) > 0)  # all outward
    assert abs(meshes.surface_area(s.mesh) - 4 * math.pi * 4) < 0.05 * 16 * math.pi
    o = s.points["origin"]
    assert abs(np.linalg.norm(o) - 2.0) < 1e-12 and o[2] > 1.9  # moved to the nearest node


def test_inside_out_closed_surface_is_turned_outward(tmp_path):
    x, f = icosphere(1)
    s = meshes.read_plain(write(tmp_path / "inside-out.obj", x, f[:, [0, 2, 1]]), MPI.COMM_SELF)
    assert np.all(normals_dot(s, lambda c: c) > 0)


def test_open_surface_made_consistent(tmp_path):
    """A square of 2 × 8 × 8 triangles, every other one flipped: all now face one way (the one most had)."""
    n = 8
    g = np.stack(np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij"), -1).reshape(-1, 2)
    x = np.c_[g, np.zeros(len(g))]
    idx = lambda i, j: i * (n + 1) + j  # noqa: E731
    cells = np.array([c for i in range(n) for j in range(n) for c in
                      ((idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)), (idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)))])
    c = cells.copy()
    c[1::3] = c[1::3][:, [0, 2, 1]]
    s = meshes.read_plain(write(tmp_path / "sheet.vtu", x, c), MPI.COMM_SELF)
    assert not s.closed
    d = normals_dot(s, lambda p: np.broadcast_to([0.0, 0.0, 1.0], p.shape))
    assert np.all(d > 0)


def test_moebius_strip_quads_and_far_points_refused(tmp_path):
    n = 24
    u = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = lambda w: np.c_[(1 + w * np.cos(u / 2)) * np.cos(u), (1 + w * np.cos(u / 2)) * np.sin(u), w * np.sin(u / 2)]  # noqa: E731
    x = np.r_[ring(-0.2), ring(0.2)]
    cells = []
    for i in range(n):
        j = (i + 1) % n
        a, b, c, d = i, j, n + i, n + j
        if j == 0:  # the half twist: the strip closes with its two sides swapped
            b, d = n, 0
        cells += [(a, b, d), (a, d, c)]
    path = write(tmp_path / "moebius.stl", x, np.array(cells))
    with pytest.raises(InputError, match=r"^mesh.file: '.*moebius.stl' is not a mesh shellwave can use: it is not orientable"):
        meshes.check_msh(path, MPI.COMM_SELF)
    quads = write(tmp_path / "quads.vtu", np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), np.array([[0, 1, 2, 3]]),
                  kind="quad")
    with pytest.raises(InputError, match=r"it has quad cells; shellwave needs one kind of triangles"):
        meshes.read_msh(quads, MPI.COMM_SELF)
    x, f = icosphere(1)
    ball = write(tmp_path / "ball.ply", x, f)
    with pytest.raises(InputError, match=r"^mesh.points.origin: \[0.0, 0.0, 3.0\] is 2 from the mesh's nearest node"):
        meshes.check_msh(ball, MPI.COMM_SELF, points={"origin": [0.0, 0.0, 3.0]})
    (tmp_path / "junk.stl").write_text("solid nothing here\n")
    with pytest.raises(InputError, match=r"^mesh.file: '.*junk.stl' is not a (readable surface mesh|mesh shellwave can use)"):
        meshes.check_msh(tmp_path / "junk.stl", MPI.COMM_SELF)


@pytest.mark.parallel
def test_plain_gmsh_file_with_physical_points_and_curves(tmp_path_factory):
    """A user's gmsh .msh (no sidecar): its physical points are named points, its physical curves edges."""
    path = shared(tmp_path_factory) / "plate.msh"
    if COMM.rank == 0:
        with meshes._gmsh_model("user-plate") as gmsh:
            occ = gmsh.model.occ
            r = occ.addRectangle(0, 0, 0, 2, 1)
            occ.synchronize()
            gmsh.option.setNumber("Mesh.MeshSizeMax", 0.25)
            left = [c for _, c in gmsh.model.getEntities(1)
                    if abs(gmsh.model.occ.getCenterOfMass(1, c)[0]) < 1e-9]
            corner = [p for _, p in gmsh.model.getEntities(0) if np.allclose(gmsh.model.getValue(0, p, []), [2, 1, 0])]
            gmsh.model.addPhysicalGroup(1, left, 7, name="clamped")
            gmsh.model.addPhysicalGroup(0, corner, 3, name="tip")
            gmsh.model.addPhysicalGroup(2, [r], 1)
            gmsh.model.mesh.generate(2)
            gmsh.model.mesh.setOrder(2)
            gmsh.write(str(path))
    COMM.barrier()
    meshes.check_msh(path)
    s = meshes.read_msh(path)
    assert s.kind == "file" and not s.closed and s.params["order"] == 2 and s.edges == {"clamped": 7}
    assert np.allclose(s.points["tip"], [2, 1, 0])
    assert abs(meshes.surface_area(s.mesh) - 2.0) < 1e-10
    n = COMM.allreduce(len(meshes.edge_facets(s, "clamped")), op=MPI.SUM)
    assert n >= 4  # the left edge's facets (ghosts counted on both ranks)


def test_shellwave_mesh_without_its_sidecar_is_a_plain_file(tmp_path):
    path = meshes.write_msh("sphere", tmp_path / "s.msh", size=0.6, order=1, comm=MPI.COMM_SELF)
    path.with_suffix(".json").unlink()
    s = meshes.read_msh(path, MPI.COMM_SELF)
    assert s.kind == "file" and s.closed and np.all(normals_dot(s, lambda c: c) > 0)


def test_a_scene_on_a_mesh_file_runs(tmp_path):
    """A rigid run on an .stl with the origin named in the scene (a few steps)."""
    import shellwave
    from shellwave.config import scenes
    x, f = icosphere(2)
    write(tmp_path / "ball.stl", x, scrambled(f))
    scene = tmp_path / "ball.toml"
    scene.write_text('[mesh]\nfile = "ball.stl"\npoints = {top = [0.0, 0.0, 1.0]}\n'
                     '[chemistry]\norigin = "top"\ndegree = 1\nsigma = 0.3\n[time]\ndt = 0.05\nt_end = 0.2\n'
                     '[output]\nevery = 2\n')
    assert scenes.load(str(scene)).mesh.file == str(tmp_path / "ball.stl")
    with pytest.raises(InputError, match=r"^mesh.points: named points are for a mesh file"):
        scenes.load("telegraph-sphere", ["mesh.points={a = [0, 0, 1]}"])
    with pytest.raises(InputError, match=r"^mesh.points: expected a table of named \[x, y, z\] points"):
        scenes.load(str(scene), ["mesh.points={a = [0, 1]}"])
    r = shellwave.run(str(scene), output={"every": 2})
    assert r.summary["steps"] == 4 and r.summary["mesh"]["kind"] == "file"


def test_the_meshes_folder(tmp_path):
    """meshes/ is in the repository (README's `shellwave mesh ... -o meshes/cube.msh` works on a fresh
    clone), its small example passes the sidecar checks, and cube.geo meshes into a file shellwave reads."""
    import subprocess

    import gmsh

    root = Path(__file__).resolve().parents[1]
    tracked = subprocess.run(["git", "ls-files", "meshes"], cwd=root, capture_output=True, text=True).stdout.split()
    assert {"meshes/README.md", "meshes/cube.geo", "meshes/sphere.small.msh", "meshes/sphere.small.json"} <= set(tracked)
    meshes.check_msh(root / "meshes" / "sphere.small.msh", MPI.COMM_SELF)
    out = tmp_path / "cube-geo.msh"
    with meshes._gmsh_model("cube-geo"):
        gmsh.merge(str(root / "meshes" / "cube.geo"))
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.3)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(out))
    s = meshes.read_msh(out, MPI.COMM_SELF)
    assert s.closed and np.allclose(s.points["vertex"], [0.5, 0.5, 0.5]) and np.allclose(s.points["face_centre"], [0, 0, 0.5])
    assert abs(meshes.surface_area(s.mesh) - 6.0) < 1e-10 and np.all(normals_dot(s, lambda c: c) > 0)
