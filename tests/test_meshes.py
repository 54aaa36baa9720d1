"""Surface meshes: geometry, orientation, ghosting, I/O and argument checks.

Tests marked ``parallel`` also run under ``mpiexec -n 2``: every rank runs the same
collectives and assertions; global quantities are allreduced. Of the tests run for P1 and P2
geometry, the P2 one (more nodes per cell across the partition) runs on 2 ranks.
"""

import functools
import math
from pathlib import Path

import numpy as np
import pytest

import shellwave  # noqa: F401  (dolfinx_solver before dolfinx)
from mpi4py import MPI
import dolfinx
import dolfinx.geometry
import ufl

from shellwave.geometry import meshes
from shellwave.errors import InputError

COMM = MPI.COMM_WORLD
SIZE = {"sphere": 0.2, "ellipsoid": 0.2, "cube": 0.2, "prism": 0.2, "cylinder": 0.5,
        "roof": 4.0, "hemisphere": 2.0, "strip": 0.3, "annulus": 1.2}
# Open kinds with boundary edges (a few hundred cells each at SIZE / the given size).
OPEN = [("cylinder", {}, None), ("roof", {}, None), ("hemisphere", {}, None),
        ("hemisphere", {"quarter": 1}, 1.2), ("strip", {}, None), ("annulus", {}, None)]
OPEN_IDS = [k + ("-quarter" if g else "") for k, g, _ in OPEN]


@functools.cache
def _surface(kind: str, order: int, size: float | None = None, **geometry) -> meshes.Surface:
    # Cached: tests run in the same order on every rank, so builds stay collective.
    return meshes.build(kind, size=size or SIZE[kind], order=order, **geometry)


@pytest.fixture(scope="module", autouse=True)
def _free_cached_surfaces():
    """Each mesh holds MPI communicators (its index maps' neighbourhood communicators) and
    MPICH has about 2000 per process: kept for the whole session, this module's ~40 cached
    meshes used 230 of them (measured), and the 2-rank test run aborted later with
    MPI_ERR_OTHER (make's "Error 15") when they ran out."""
    yield
    _surface.cache_clear()


def _exact_area(kind: str, p: dict[str, float]) -> float:
    if kind == "sphere":
        return 4 * math.pi * p["R"] ** 2
    if kind == "ellipsoid":  # oblate spheroid a = b > c
        a, c = p["a"], p["c"]
        e = math.sqrt(1 - c**2 / a**2)
        return 2 * math.pi * a**2 + math.pi * c**2 / e * math.log((1 + e) / (1 - e))
    if kind == "cylinder":
        return 2 * math.pi * p["R"] * p["length"]
    if kind == "roof":
        return p["R"] * 2 * math.radians(p["angle"]) * p["length"]
    if kind == "hemisphere":
        return 2 * math.pi * p["R"] ** 2 * math.cos(math.radians(p["hole"])) * (
            0.25 if p["quarter"] else 1.0)
    if kind == "strip":
        return p["length"] * p["b"]
    if kind == "annulus":
        return math.pi * (p["Ro"] ** 2 - p["Ri"] ** 2)
    # Steiner formula: body = inner polyhedron K offset by r; A = S(K) + 2 M(K) r + 4 pi r^2
    r = p["rounding"]
    if kind == "cube":
        s = p["L"] - 2 * r
        return 6 * s**2 + 6 * math.pi * s * r + 4 * math.pi * r**2
    a, ln = p["a"] - 2 * math.sqrt(3) * r, p["length"] - 2 * r
    S = 3 * a * ln + 2 * (math.sqrt(3) / 4) * a**2
    M = math.pi * ln + 1.5 * math.pi * a  # vertical edges 2pi/3, horizontal pi/2
    return S + 2 * M * r + 4 * math.pi * r**2


def _exact_edges(kind: str, p: dict[str, float]) -> dict[str, float]:
    """Exact length of every boundary edge group."""
    if kind == "cylinder":
        return {"bottom": 2 * math.pi * p["R"], "top": 2 * math.pi * p["R"]}
    if kind == "roof":
        a = math.radians(p["angle"])
        return {"ends": 2 * p["R"] * 2 * a, "sides": 2 * p["length"]}
    if kind == "hemisphere":
        R, h = p["R"], math.radians(p["hole"])
        f = 0.25 if p["quarter"] else 1.0
        e = {"hole": f * 2 * math.pi * R * math.sin(h), "equator": f * 2 * math.pi * R}
        if p["quarter"]:
            e |= {"sym_x": R * (math.pi / 2 - h), "sym_y": R * (math.pi / 2 - h)}
        return e
    if kind == "strip":
        return {"clamped": p["b"], "free_end": p["b"], "sides": 2 * p["length"]}
    assert kind == "annulus"
    return {"slit_fixed": p["Ro"] - p["Ri"], "slit_loaded": p["Ro"] - p["Ri"],
            "inner": 2 * math.pi * p["Ri"], "outer": 2 * math.pi * p["Ro"]}


def _edge_lengths(s: meshes.Surface) -> dict[str, float]:
    """Global length of every tagged edge group, with ds(tag) on the facet tags."""
    m = s.mesh
    ds = ufl.Measure("ds", domain=m, subdomain_data=s.facet_tags)
    one = dolfinx.fem.Constant(m, 1.0)
    return {n: COMM.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(one * ds(t))))
            for n, t in s.edges.items()}


def _inward_cells(s: meshes.Surface) -> int:
    """Global number of owned cells whose J[:,0] x J[:,1] (first three nodes) is not outward."""
    m = s.mesh
    n = m.topology.index_map(2).size_local
    X = m.geometry.x[m.geometry.dofmaps[0][:n, :3]]
    normal = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    # All closed kinds are convex around the origin; the cylinder and roof are outward
    # away from their axis (z, y), the hemisphere radially, flat plates along +z.
    c = X.mean(axis=1)
    if s.kind == "cylinder":
        c[:, 2] = 0.0
    elif s.kind == "roof":
        c[:, 1] = 0.0
    elif s.kind in ("strip", "annulus"):
        c = np.broadcast_to([0.0, 0.0, 1.0], c.shape)
    bad = int(np.sum(np.einsum("ij,ij->i", normal, c) <= 0))
    return COMM.allreduce(bad, op=MPI.SUM)


def _distance_to_mesh(m: dolfinx.mesh.Mesh, x: np.ndarray) -> float:
    """Global distance from x to the mesh (convex hulls of cell geometry nodes)."""
    tdim = m.topology.dim
    cells = np.arange(m.topology.index_map(tdim).size_local, dtype=np.int32)
    tree = dolfinx.geometry.bb_tree(m, tdim, entities=cells)
    mid = dolfinx.geometry.create_midpoint_tree(m, tdim, cells)
    pt = np.asarray(x, dtype=np.float64).reshape(1, 3)
    c = dolfinx.geometry.compute_closest_entity(tree, mid, m, pt)
    d = math.sqrt(dolfinx.geometry.squared_distance(m, tdim, c, pt)[0]) if c[0] >= 0 else math.inf
    return COMM.allreduce(d, op=MPI.MIN)


@pytest.mark.parametrize("order", [1, pytest.param(2, marks=pytest.mark.parallel)])
@pytest.mark.parametrize("kind", meshes.KINDS)
def test_build_area_and_orientation(kind, order):
    s = _surface(kind, order)
    assert s.kind == kind and s.mesh.topology.dim == 2 and s.mesh.geometry.x.shape[1] == 3
    assert s.mesh.geometry.cmaps[0].degree == order
    assert s.closed == (kind in ("sphere", "ellipsoid", "cube", "prism"))
    area = meshes.surface_area(s.mesh)
    rel = abs(area - _exact_area(kind, s.params)) / _exact_area(kind, s.params)
    tol = 1e-12 if kind in ("cube", "prism", "strip") else (2e-2 if order == 1 else 1e-4)
    assert rel < tol, f"{kind} P{order} area rel. error {rel:.2e}"
    assert _inward_cells(s) == 0


@pytest.mark.parametrize("kind", ["cube", "prism"])
@pytest.mark.parametrize("order", [1, pytest.param(2, marks=pytest.mark.parallel)])
def test_rounded_area_and_orientation(kind, order):
    s = _surface(kind, order, 0.1, rounding=0.1)
    area = meshes.surface_area(s.mesh)
    rel = abs(area - _exact_area(kind, s.params)) / _exact_area(kind, s.params)
    assert rel < (3e-2 if order == 1 else 1e-3), f"rounded {kind} P{order}: {rel:.2e}"
    assert _inward_cells(s) == 0


@pytest.mark.parallel
def test_sphere_p2_geometry_much_more_accurate():
    err = {o: abs(meshes.surface_area(_surface("sphere", o, 0.1).mesh) / (4 * math.pi) - 1)
           for o in (1, 2)}
    assert err[2] < 1e-5
    assert 5e-4 < err[1] < 5e-3
    assert err[2] < err[1] / 100


@pytest.mark.parallel
def test_shared_facet_ghosting_edge_length():
    dist = _surface("cube", 2)
    serial = meshes.build("cube", size=SIZE["cube"], order=2, comm=MPI.COMM_SELF)

    def edge_length(m):
        form = dolfinx.fem.form(ufl.avg(dolfinx.fem.Constant(m, 1.0)) * ufl.dS(domain=m))
        return m.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)

    total, ref = edge_length(dist.mesh), edge_length(serial.mesh)
    assert total > 0 and abs(total - ref) < 1e-10 * ref
    if COMM.size > 1:  # every rank owns cells and has ghost cells across the interface
        imap = dist.mesh.topology.index_map(2)
        assert COMM.allreduce(min(imap.size_local, imap.num_ghosts), op=MPI.MIN) > 0


@pytest.mark.parallel
def test_cylinder_boundary_is_two_circles():
    s = _surface("cylinder", 2)
    m = s.mesh
    one = dolfinx.fem.Constant(m, 1.0)
    ds_len = m.comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(one * ufl.ds)))
    assert abs(ds_len / (4 * math.pi * s.params["R"]) - 1) < 2e-4  # P2 circles, h = 0.5


@pytest.mark.parallel
@pytest.mark.parametrize(
    "kind, geometry",
    [("sphere", {}), ("ellipsoid", {}), ("cube", {}), ("prism", {}), ("cylinder", {}),
     ("cube", {"rounding": 0.1}), ("prism", {"rounding": 0.1})],
)
def test_named_points_on_surface(kind, geometry):
    size = 0.1 if geometry else None
    s = _surface(kind, 2, size, **geometry)
    assert s.points
    for name, x in s.points.items():
        # GJK distance to the hull of the P2 nodes: the exact convex surface bulges out of
        # it by ~(h/2)^2/(8 rho) on curved parts (rho = 0.1 fillet: ~3e-3); a wrong point
        # (e.g. the sharp corner of a rounded cube) is off by ~0.07.
        assert _distance_to_mesh(s.mesh, x) < 5e-3, f"{kind} {name} {x}"
    expected = {"sphere": ["pole", "equator"], "cube": ["face_centre", "edge_midpoint", "vertex"],
                "prism": ["face_centre", "triangle_centre", "edge_midpoint", "vertex"],
                "cylinder": ["bottom"], "ellipsoid": ["pole", "equator"]}[kind]
    assert set(expected) <= set(s.points)


@pytest.mark.parametrize(
    "kind, geometry",
    [("sphere", {"R": 0.7}), ("ellipsoid", {"a": 1.2, "b": 0.9}), ("cube", {"L": 2.0}),
     ("prism", {"a": 1.5, "length": 0.8}), ("cylinder", {"length": 3.0}),
     ("cube", {"rounding": 0.2}), ("prism", {"a": 2.0, "length": 3.0, "rounding": 0.4}),
     ("roof", {"angle": 100.0}), ("hemisphere", {"hole": 30.0}),
     ("hemisphere", {"quarter": 1}), ("strip", {"b": 2.0}), ("annulus", {"Ri": 1.0})],
)
def test_named_points_on_cad(kind, geometry):
    # Exact check against the OCC geometry itself (serial, no mesh needed).
    p = meshes.check_params(kind, 0.2, 2, geometry)
    with meshes._gmsh_model("points") as gmsh:
        meshes._add_geometry(gmsh, kind, p)
        for name, x in meshes._named_points(kind, p).items():
            d = min(np.linalg.norm(np.asarray(gmsh.model.getClosestPoint(2, t, x)[0]) - x)
                    for _, t in gmsh.model.getEntities(2))
            assert d < 1e-7, f"{kind} {name}: {d:.2e}"


def test_named_point_values():
    L = 1.0
    c = meshes._named_points("cube", {"L": L, "rounding": 0.0})
    np.testing.assert_allclose(c["face_centre"], [0, 0, L / 2])
    np.testing.assert_allclose(c["edge_midpoint"], [0, L / 2, L / 2])
    np.testing.assert_allclose(c["vertex"], [L / 2] * 3)
    p = meshes._named_points("prism", {"a": 1.0, "length": 1.0, "rounding": 0.0})
    np.testing.assert_allclose(p["vertex"], [0, 1 / math.sqrt(3), 0.5])
    np.testing.assert_allclose(p["triangle_centre"], [0, 0, 0.5])
    np.testing.assert_allclose(p["face_centre"], [0, -1 / (2 * math.sqrt(3)), 0])


@pytest.mark.parallel
@pytest.mark.parametrize("kind, geometry", [("sphere", {"R": 0.8}), ("prism", {"rounding": 0.1})])
def test_msh_roundtrip(tmp_path, kind, geometry):
    path = Path(COMM.bcast(str(tmp_path), root=0)) / f"{kind}.msh"
    out = meshes.write_msh(kind, path, size=0.2, order=2, **geometry)
    assert out == path and path.exists() and path.with_suffix(".json").exists()
    ref = meshes.build(kind, size=0.2, order=2, **geometry)
    s = meshes.read_msh(path)
    assert (s.kind, s.params, s.closed) == (ref.kind, ref.params, ref.closed)
    assert s.points.keys() == ref.points.keys()
    for k in s.points:
        np.testing.assert_allclose(s.points[k], ref.points[k], rtol=0, atol=1e-15)
    assert s.mesh.geometry.cmaps[0].degree == 2
    assert abs(meshes.surface_area(s.mesh) - meshes.surface_area(ref.mesh)) < 1e-12
    assert _inward_cells(s) == 0


@pytest.mark.parametrize("order", [1, pytest.param(2, marks=pytest.mark.parallel)])
def test_cell_diameter(order):
    s = _surface("sphere", order)
    h = meshes.cell_diameter(s.mesh)
    assert h.function_space.element.basix_element.degree == 0
    assert np.all(h.x.array > 0) and np.all(h.x.array < 3 * SIZE["sphere"])
    # usable in a form on P2 geometry, where ufl.CellDiameter is not
    total = COMM.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(h * ufl.dx)))
    assert 0 < total < 3 * SIZE["sphere"] * meshes.surface_area(s.mesh)


@pytest.mark.parallel
def test_gmsh_state_left_as_found():
    import gmsh

    assert not gmsh.isInitialized()  # build() finalized what it opened
    if COMM.rank == 0:
        gmsh.initialize()
        gmsh.model.add("user")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 7.0)
    try:
        meshes.build("sphere", size=0.3, order=1)
        if COMM.rank == 0:
            assert gmsh.isInitialized() and gmsh.model.getCurrent() == "user"
            assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 7.0
    finally:
        if COMM.rank == 0:
            gmsh.finalize()


def test_triangle_estimate_matches_gmsh(sphere_p1):
    # the estimate behind the size limit: within 10 % of what gmsh makes
    n = sphere_p1.mesh.topology.index_map(2).size_global
    assert abs(meshes.area("sphere", {"R": 1.0}) / (0.433 * 0.15 ** 2) / n - 1) < 0.1, n


@pytest.mark.parametrize(
    "args, kwargs, name",
    [
        (("torus",), {"size": 0.2}, "kind"),
        (("sphere",), {"size": 0.0}, "size"),
        (("sphere",), {"size": -0.1}, "size"),
        (("sphere",), {"size": 0.2, "order": 3}, "order"),
        (("sphere",), {"size": 0.2, "R": -1.0}, "R"),
        (("sphere",), {"size": 0.2, "L": 1.0}, "L"),
        (("cube",), {"size": 0.2, "rounding": -0.1}, "rounding"),
        (("cube",), {"size": 0.2, "rounding": 0.5}, "rounding"),
        (("cube",), {"size": 0.2, "L": 2.0, "rounding": 1.2}, "rounding"),
        (("prism",), {"size": 0.2, "rounding": 0.3}, "rounding"),
        (("ellipsoid",), {"size": 0.2, "c": 0.0}, "c"),
        (("sphere",), {"size": 1e-5}, "size"),  # ~3e11 triangles: refused before gmsh starts
        (("sphere",), {"size": 5.0}, "size"),   # ~1 triangle: a mesh on which nothing means anything
        (("sphere",), {"size": 1e300}, "size"),  # these three raised OverflowError (issue 30, 5)
        (("sphere",), {"size": 0.2, "R": 1e300}, "R"),
        (("cube",), {"size": 1e300, "L": 1e300}, "L"),
        (("sphere",), {"size": 1e-300}, "size"),  # size ** 2 underflowed to a ZeroDivisionError
        (("sphere",), {"size": 0.2, "R": 1e-300}, "R"),  # was "need size <= 0"
        (("ellipsoid",), {"size": 0.001, "a": 0.005, "b": 0.005, "c": 0.004}, "c"),  # P2 off the surface
    ],
)
def test_invalid_arguments(args, kwargs, name):
    with pytest.raises(ValueError) as info:
        meshes.build(*args, **kwargs)
    msg = str(info.value)
    assert "\n" not in msg and name in msg
    assert any(w in msg for w in ("allowed", "need")), msg
    with pytest.raises(ValueError):
        meshes.write_msh(*args, "unused.msh", **kwargs)


@pytest.mark.parametrize(
    "args, kwargs, name",
    [
        (("roof",), {"size": 4.0, "angle": 0.0}, "angle"),
        (("roof",), {"size": 4.0, "angle": 180.0}, "angle"),
        (("roof",), {"size": 4.0, "R": -25.0}, "R"),
        (("hemisphere",), {"size": 2.0, "hole": 0.0}, "hole"),
        (("hemisphere",), {"size": 2.0, "hole": 90.0}, "hole"),
        (("hemisphere",), {"size": 2.0, "quarter": 2}, "quarter"),
        (("hemisphere",), {"size": 2.0, "quarter": 0.5}, "quarter"),
        (("strip",), {"size": 0.3, "b": 0.0}, "b"),
        (("strip",), {"size": 0.3, "R": 1.0}, "R"),
        (("annulus",), {"size": 1.0, "Ri": 10.0}, "Ri"),
        (("annulus",), {"size": 1.0, "Ri": 0.0}, "Ri"),
        (("annulus",), {"size": 1.0, "Ro": 5.0}, "Ri"),
        (("annulus",), {"size": 1.0, "order": 3}, "order"),
    ],
)
def test_invalid_open_arguments(args, kwargs, name):
    test_invalid_arguments(args, kwargs, name)


# --------------------------------------------------------------------------- open surfaces


def _open(kind: str, geometry: dict, size: float | None, order: int) -> meshes.Surface:
    return _surface(kind, order, size, **geometry)


@pytest.mark.parametrize("order", [1, pytest.param(2, marks=pytest.mark.parallel)])
@pytest.mark.parametrize("kind, geometry, size", OPEN, ids=OPEN_IDS)
def test_open_area_edges_orientation(kind, geometry, size, order):
    s = _open(kind, geometry, size, order)
    assert not s.closed and s.mesh.geometry.cmaps[0].degree == order
    ncells = s.mesh.topology.index_map(2).size_global
    assert 100 < ncells < 700, ncells  # keep the tests small
    area, exact = meshes.surface_area(s.mesh), _exact_area(kind, s.params)
    flat = kind == "strip"
    tol = 1e-12 if flat else (2e-2 if order == 1 else 1e-4)
    rel = abs(area / exact - 1)
    assert rel < tol, f"{kind} P{order} area rel. error {rel:.2e}"

    exact_edges = _exact_edges(kind, s.params)
    assert s.facet_tags is not None and s.facet_tags.dim == 1
    assert list(s.edges) == list(exact_edges) and len(set(s.edges.values())) == len(s.edges)
    lengths = _edge_lengths(s)
    for name, L in lengths.items():
        straight = kind == "strip" or name in ("sides", "slit_fixed", "slit_loaded")
        tol = 1e-12 if straight else (2e-2 if order == 1 else 2e-4)
        rel = abs(L / exact_edges[name] - 1)
        assert rel < tol, f"{kind} P{order} edge {name}: {L} vs {exact_edges[name]} ({rel:.2e})"
    # every exterior facet carries exactly one edge tag (nothing untagged, no overlaps)
    m = s.mesh
    m.topology.create_connectivity(1, 2)
    ext = dolfinx.mesh.exterior_facet_indices(m.topology)
    nf = m.topology.index_map(1).size_local
    ext = ext[ext < nf]
    tagged = s.facet_tags.indices[s.facet_tags.indices < nf]
    assert len(np.unique(tagged)) == len(tagged)
    assert COMM.allreduce(len(np.setxor1d(ext, tagged)), op=MPI.SUM) == 0
    assert _inward_cells(s) == 0


@pytest.mark.parallel
@pytest.mark.parametrize("kind, geometry, size", OPEN, ids=OPEN_IDS)
def test_open_nodes_on_exact_surface(kind, geometry, size):
    s = _open(kind, geometry, size, 2)
    p, x = s.params, s.mesh.geometry.x
    eps = 1e-9 * max(v for k, v in p.items() if k in ("R", "length", "Ro"))
    lo = np.min(COMM.allgather(x.min(axis=0) if len(x) else np.full(3, np.inf)), axis=0)
    hi = np.max(COMM.allgather(x.max(axis=0) if len(x) else np.full(3, -np.inf)), axis=0)
    if kind == "cylinder":  # (-R, 0, z) need not be a node: compare z only
        R, h = p["R"], p["length"]
        assert np.allclose(np.hypot(x[:, 0], x[:, 1]), R, atol=eps)
        lo[:2], hi[:2] = -R, R
        box = ([-R, -R, 0], [R, R, h])
    elif kind == "roof":
        R, a, h = p["R"], math.radians(p["angle"]), p["length"] / 2
        assert np.allclose(np.hypot(x[:, 0], x[:, 2]), R, atol=eps)
        assert np.all(np.abs(np.arctan2(x[:, 0], x[:, 2])) <= a + 1e-12)
        box = ([-R * math.sin(a), -h, R * math.cos(a)], [R * math.sin(a), h, R])
    elif kind == "hemisphere":
        R, th = p["R"], math.radians(p["hole"])
        assert np.allclose(np.linalg.norm(x, axis=1), R, atol=eps)
        assert np.all(x[:, 2] <= R * math.cos(th) + eps)
        box = ([0 if p["quarter"] else -R, 0 if p["quarter"] else -R, 0],
               [R, R, R * math.cos(th)])
    elif kind == "strip":
        box = ([0, -p["b"] / 2, 0], [p["length"], p["b"] / 2, 0])
    else:
        r = np.hypot(x[:, 0], x[:, 1])
        assert np.all((r >= p["Ri"] - eps) & (r <= p["Ro"] + eps))
        box = ([-p["Ro"], -p["Ro"], 0], [p["Ro"], p["Ro"], 0])
    np.testing.assert_allclose(lo, box[0], atol=eps)
    np.testing.assert_allclose(hi, box[1], atol=eps)


def _global_node_distance(m: dolfinx.mesh.Mesh, x) -> float:
    d = np.linalg.norm(m.geometry.x - np.asarray(x), axis=1)
    return COMM.allreduce(float(d.min()) if len(d) else math.inf, op=MPI.MIN)


@pytest.mark.parametrize("order", [1, pytest.param(2, marks=pytest.mark.parallel)])
@pytest.mark.parametrize("kind, geometry, size", OPEN, ids=OPEN_IDS)
def test_open_named_points_are_nodes(kind, geometry, size, order):
    s = _open(kind, geometry, size, order)
    expected = {"cylinder": {"bottom", "top"}, "roof": {"midside", "crown"},
                "hemisphere": {"load_x", "load_y"}
                | (set() if geometry else {"load_mx", "load_my"}),
                "strip": {"tip", "tip_left", "tip_right"},
                "annulus": {"tip_inner", "tip_outer"}}[kind]
    assert set(s.points) == expected
    p = s.params
    if kind == "roof":
        a = math.radians(p["angle"])
        np.testing.assert_allclose(s.points["midside"],
                                   [p["R"] * math.sin(a), 0, p["R"] * math.cos(a)])
    if kind == "strip":
        np.testing.assert_allclose(s.points["tip_left"], [p["length"], -p["b"] / 2, 0])
    for name, x in s.points.items():
        assert _global_node_distance(s.mesh, x) < 1e-12 * p["size"], f"{kind} {name}"
        # ... and on the boundary edge it names, where it is an edge point
        edge = {"midside": "sides", "load_x": "equator", "tip": "free_end",
                "tip_inner": "slit_loaded", "tip_outer": "slit_loaded"}.get(name)
        if edge:
            n = len(meshes.locate_on_edge(s, edge, x))
            assert COMM.allreduce(n, op=MPI.MAX) == 1, f"{kind} {name} not on {edge}"


def _global_vertices(m: dolfinx.mesh.Mesh, verts: np.ndarray) -> set[int]:
    g = m.topology.index_map(0).local_to_global(verts.astype(np.int32))
    return set().union(*COMM.allgather({int(v) for v in g}))


@pytest.mark.parametrize("order", [1, pytest.param(2, marks=pytest.mark.parallel)])
def test_annulus_slit_edges_are_distinct(order):
    s = _surface("annulus", order)
    m = s.mesh
    m.topology.create_connectivity(1, 0)
    m.topology.create_connectivity(0, 2)
    verts = {e: dolfinx.mesh.compute_incident_entities(m.topology, meshes.edge_facets(s, e), 1, 0)
             for e in ("slit_fixed", "slit_loaded")}
    fixed, loaded = (_global_vertices(m, verts[e]) for e in ("slit_fixed", "slit_loaded"))
    assert len(fixed) == len(loaded) >= 3 and not fixed & loaded  # no shared mesh vertex

    # ... they coincide geometrically (same x along y = 0) and the slit is open: the whole
    # boundary is both slit edges plus both circles
    def xs(e):
        nodes = dolfinx.mesh.entities_to_geometry(m, 0, verts[e]).reshape(-1)
        X = m.geometry.x[nodes]
        assert np.allclose(X[:, 1:], 0, atol=1e-12)
        return np.unique(np.concatenate(COMM.allgather(np.round(X[:, 0], 10))))

    np.testing.assert_array_equal(xs("slit_fixed"), xs("slit_loaded"))
    one = dolfinx.fem.Constant(m, 1.0)
    total = COMM.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(one * ufl.ds)))
    p = s.params
    exact = 2 * (p["Ro"] - p["Ri"]) + 2 * math.pi * (p["Ro"] + p["Ri"])
    assert abs(total / exact - 1) < (2e-2 if order == 1 else 1e-4)

    # The loaded-edge dof at a tip is found by edge + point; the fixed edge has its own.
    V = dolfinx.fem.functionspace(m, ("Lagrange", order, (3,)))
    nown = V.dofmap.index_map.size_local
    for name in ("tip_inner", "tip_outer"):
        assert meshes.POINT_EDGES["annulus"][name] == "slit_loaded"
        found = {}
        for e in ("slit_loaded", "slit_fixed"):
            d = meshes.locate_dofs_on_edge(V, s, e, s.points[name])
            owned = d[d < nown]
            found[e] = set().union(*COMM.allgather(
                {int(g) for g in V.dofmap.index_map.local_to_global(owned.astype(np.int32))}))
            assert len(found[e]) == 1, (name, e, found[e])
        assert found["slit_loaded"] != found["slit_fixed"]
        v = {e: _global_vertices(m, meshes.locate_on_edge(s, e, s.points[name]))
             for e in ("slit_loaded", "slit_fixed")}
        assert len(v["slit_loaded"]) == len(v["slit_fixed"]) == 1
        assert v["slit_loaded"] <= loaded and v["slit_fixed"] <= fixed
    assert len(meshes.locate_dofs_on_edge(V, s, "inner")) > 0


@pytest.mark.parallel
@pytest.mark.parametrize("kind", ["sphere", "cube"])
def test_closed_surfaces_have_no_edges(kind):
    s = _surface(kind, 2)
    assert s.facet_tags is None and s.edges == {}
    with pytest.raises(ValueError, match="edge='ends' is not an edge of"):
        meshes.edge_facets(s, "ends")


def test_unknown_edge_name():
    s = _surface("strip", 1)
    with pytest.raises(ValueError) as info:
        meshes.edge_facets(s, "tip")
    assert "clamped, free_end, sides" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parallel
@pytest.mark.parametrize("kind, geometry, size", [OPEN[1], OPEN[3], OPEN[5]],
                         ids=[OPEN_IDS[1], OPEN_IDS[3], OPEN_IDS[5]])
def test_msh_roundtrip_keeps_edge_tags(tmp_path, kind, geometry, size):
    path = Path(COMM.bcast(str(tmp_path), root=0)) / f"{kind}.msh"
    meshes.write_msh(kind, path, size=size or SIZE[kind], order=2, **geometry)
    ref = _open(kind, geometry, size, 2)
    s = meshes.read_msh(path)
    assert (s.kind, s.params, s.closed, s.edges) == (ref.kind, ref.params, ref.closed, ref.edges)
    assert s.points.keys() == ref.points.keys()
    got, want = _edge_lengths(s), _edge_lengths(ref)
    for name in ref.edges:
        assert abs(got[name] - want[name]) < 1e-12 * want[name], name
    area = meshes.surface_area(ref.mesh)
    assert abs(meshes.surface_area(s.mesh) - area) < 1e-12 * area
    assert _inward_cells(s) == 0
    if kind == "annulus":  # still two separate slit edges after the file roundtrip
        s.mesh.topology.create_connectivity(1, 0)
        fixed, loaded = (_global_vertices(s.mesh, dolfinx.mesh.compute_incident_entities(
            s.mesh.topology, meshes.edge_facets(s, e), 1, 0))
            for e in ("slit_fixed", "slit_loaded"))
        assert fixed and loaded and not fixed & loaded


def test_read_msh_sidecar_edges(tmp_path):
    import json

    path = meshes.write_msh("strip", tmp_path / "strip.msh", size=0.5, order=1)
    side = path.with_suffix(".json")
    meta = json.loads(side.read_text())
    assert meta["edges"] == {"clamped": 1, "free_end": 2, "sides": 3}
    del meta["edges"]  # sidecars written before edges existed: taken from the .msh
    side.write_text(json.dumps(meta))
    assert meshes.read_msh(path).edges == {"clamped": 1, "free_end": 2, "sides": 3}
    meta["edges"] = {"clamped": 1, "free_end": 3, "sides": 2}
    side.write_text(json.dumps(meta))
    with pytest.raises(InputError, match="^mesh.file: .*do not match"):
        meshes.read_msh(path)


def test_smallest_length_fills_in_the_defaults():
    assert meshes.smallest_length("sphere", {}) == 1.0
    assert meshes.smallest_length("prism", {"a": 2.0}) == 1.0      # the default length
    assert meshes.smallest_length("ellipsoid", {"c": 0.2}) == 0.2
    assert meshes.smallest_length("annulus", {"Ri": 9.0}) == 1.0   # the width Ro − Ri
    assert meshes.smallest_length("cube", {"L": 3.0}) == 3.0


@pytest.mark.parametrize("kind, geometry", [("roof", {}), ("hemisphere", {}), ("hemisphere", {"quarter": 1}),
                                            ("cube", {"rounding": 0.2}), ("prism", {"rounding": 0.1})])
def test_area_estimate_is_the_exact_area(kind, geometry):
    """The estimate behind the size range and the sidecar check: the roof's was half of it,
    the hemisphere's had no hole, the rounded cube's and prism's no rounding."""
    p = meshes.check_params(kind, SIZE[kind], 1, geometry)
    assert math.isclose(meshes.area(kind, p), _exact_area(kind, p), rel_tol=1e-12)


def test_size_message_gives_the_range():
    with pytest.raises(ValueError, match=r"^size=1e\+300 is too large for this sphere: about 0 triangles "
                                         r"\(at least 16\); need 0.00311 <= size <= 1.35$"):
        meshes.check_params("sphere", 1e300, 2, {})
    lo, hi = meshes.size_range("sphere", {"R": 1.0})
    meshes.check_params("sphere", lo, 2, {})  # the bounds themselves are allowed
    meshes.check_params("sphere", hi, 2, {})


@functools.cache
def _small_sphere_file(folder: str) -> Path:
    return meshes.write_msh("sphere", Path(folder) / "s.msh", size=0.6, order=1)


def _write_gmsh(path: Path, build) -> Path:
    """A foreign .msh made by ``build(gmsh)`` on rank 0, with a strip's sidecar."""
    import json

    if COMM.rank == 0:
        with meshes._gmsh_model("test-foreign") as gmsh:
            build(gmsh)
            gmsh.write(str(path))
        path.with_suffix(".json").write_text(json.dumps(
            {"kind": "strip", "params": {"length": 1.0, "b": 1.0, "size": 0.3, "order": 1}, "closed": False,
             "points": {}}))
    COMM.barrier()
    return path


def _quads(gmsh):
    gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
    gmsh.model.occ.synchronize()
    gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
    gmsh.model.mesh.setRecombine(2, 1)
    gmsh.model.mesh.generate(2)


def _three_sheets(gmsh):  # three squares on one edge: not a manifold
    o = gmsh.model.occ
    a, b, c = o.addRectangle(0, 0, 0, 1, 1), o.addRectangle(0, -1, 0, 1, 1), o.addRectangle(0, 0, 0, 1, 1)
    o.rotate([(2, c)], 0, 0, 0, 1, 0, 0, -math.pi / 2)
    o.fragment([(2, a)], [(2, b), (2, c)])
    o.synchronize()
    gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
    gmsh.model.mesh.generate(2)


def _shared_folder(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("sidecar") if COMM.rank == 0 else None
    return Path(COMM.bcast(str(p) if p else None, root=0))


@pytest.mark.parametrize("change, match", [
    ({"kind": "torus"}, r"sidecar s.json is not shellwave mesh metadata: kind 'torus' is not one of"),
    ({"kind": 3}, r"kind 3 is not one of"),
    ({"params": {}}, r"params lacks R of a sphere"),
    ({"params": "abc"}, r"params 'abc' is not a table of finite numbers"),
    ({"params": {"R": -1.0}}, r"params: R=-1.0 is invalid for sphere"),
    ({"points": {"pole": "x"}}, r"points is not a table of \[x, y, z\] points"),
    ({"closed": False}, r"closed = False, but a sphere is closed"),
    ({"edges": {"ends": 1}}, r"edges .* are not the edge groups of a sphere \(none\)"),
    ({"kind": "strip", "params": {"length": 12.0, "b": 1.0}, "closed": False, "edges": {}},
     r"edges \{\} are not the edge groups of a strip"),
    ({"kind": "strip", "params": {"length": 12.0, "b": 1.0}, "closed": False,
      "edges": {"clamped": 1, "free_end": 2, "sides": 3}}, r"is not a mesh shellwave can use: its sidecar says an open strip, but the mesh has no boundary"),
    ({"params": {"R": 2.0}}, r"its area is 0.2\d+ × that of the sidecar's sphere \(R = 2\): the sidecar does not"),
    ({"kind": "cube", "params": {"L": 1.0, "rounding": 0.0}, "points": {}}, r"its area is [12].\d+ × that of the sidecar's cube"),
    ({"points": {"pole": [0, 0, 3]}}, r"its sidecar's point 'pole' \[0, 0, 3\] is 2 from the mesh"),
    ({"params": {"R": 1.0, "order": 2}}, r"its cells are of order 1, its sidecar says order 2"),
    ([], r"not shellwave mesh metadata: not a JSON object but list"),
    (b"\xff\xfe", r"not shellwave mesh metadata \(UnicodeDecodeError"),
])
def test_sidecar_must_match_its_mesh(tmp_path_factory, change, match):
    """A sidecar of another mesh gave a ValueError traceback or, worse, was believed (issue 30, 9).
    check_msh (what a run calls before it creates its folder) and read_msh refuse it alike."""
    import json
    import shutil

    src = _small_sphere_file(str(_shared_folder(tmp_path_factory)))
    folder = _shared_folder(tmp_path_factory)
    path = folder / "s.msh"
    if COMM.rank == 0:
        shutil.copy(src, path)
        meta = json.loads(src.with_suffix(".json").read_text())
        side = path.with_suffix(".json")
        if isinstance(change, bytes):
            side.write_bytes(change)
        elif isinstance(change, dict):
            side.write_text(json.dumps({**meta, **change}))
        else:
            side.write_text(json.dumps(change))
    COMM.barrier()
    meshes.check_msh(src)  # the original passes
    for check in (meshes.check_msh, meshes.read_msh):
        with pytest.raises(InputError, match=f"^mesh.file: '{path}'.*{match}") as e:
            check(path)
        assert "\n" not in str(e.value)


@pytest.mark.parallel
@pytest.mark.parametrize("build, match", [
    (_quads, r"is not a mesh shellwave can use: it has Quadrilateral 4 elements; shellwave needs one kind of triangles"),
    (_three_sheets, r"is not a mesh shellwave can use: it is not a manifold surface: \d+ edge\(s\) shared by more "
                    r"than two triangles"),
])
def test_quad_and_non_manifold_files_refused(tmp_path_factory, build, match):
    """Both were accepted without a word (issue 30, minor); the error reaches every rank."""
    path = _write_gmsh(_shared_folder(tmp_path_factory) / "foreign.msh", build)
    for check in (meshes.check_msh, meshes.read_msh):
        with pytest.raises(InputError, match=f"^mesh.file: '{path}' {match}"):
            check(path)
