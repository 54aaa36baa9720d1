"""Closed and open thin-shell surface meshes (gmsh OCC -> DOLFINx, tdim 2 / gdim 3).

Geometry conventions (other modules compute exact geodesics from them):

* sphere     radius ``R`` (1), centred at the origin.
* ellipsoid  semi-axes ``a, b, c`` (1, 1, 0.7): OCC unit sphere scaled by ``dilate``.
* cube       ``[-L/2, L/2]^3`` (L = 1), optional fillet ``rounding`` (0 = sharp).
* prism      equilateral triangular prism, side ``a`` (1), axis z in
             ``[-length/2, length/2]`` (length = 1), triangle vertices at radius
             ``a/sqrt(3)`` and angles 90, 210, 330 degrees; optional ``rounding``.
* cylinder   open lateral surface, radius ``R`` (1), z in ``[0, length]`` (10), no caps.
             Edges "bottom" (z = 0), "top" (z = length). ``octant`` (0) = 1 keeps x >= 0,
             y >= 0, z <= length/2 (the pinched cylinder's eighth): edges "bottom", "mid"
             (z = length/2), "sym_x" (x = 0), "sym_y" (y = 0); points "bottom" (R, 0, 0) and
             "load" (R, 0, length/2).

Open shell-benchmark surfaces (angles in degrees):

* roof       Scordelis-Lo cylindrical patch (R sin phi, y, R cos phi), ``|phi| <= angle``
             (40), radius ``R`` (25), y in ``[-length/2, length/2]`` (50). Edges "ends"
             (y = +-length/2, curved diaphragm edges), "sides" (phi = +-angle, free).
             Points "midside" (R sin(angle), 0, R cos(angle)), "crown" (0, 0, R).
* hemisphere radius ``R`` (10) about the origin, polar angle theta in ``[hole, 90]``
             (hole 18); ``quarter`` (0) = 1 keeps x >= 0, y >= 0. Edges "hole", "equator",
             quarter also "sym_x" (x = 0) and "sym_y" (y = 0). Points "load_x" (R, 0, 0),
             "load_y" (0, R, 0), full one also "load_mx" (-R, 0, 0), "load_my" (0, -R, 0).
* strip      rectangle x in ``[0, length]`` (12), y in ``[-b/2, b/2]`` (b 1), z = 0. Edges
             "clamped" (x = 0), "free_end" (x = length), "sides". Points "tip" (length, 0, 0),
             "tip_left" (length, -b/2, 0), "tip_right" (length, b/2, 0).
* annulus    slit annular plate in z = 0, radii ``Ri`` (6) < ``Ro`` (10), cut along the
             positive x axis. Edges "inner", "outer", "slit_fixed" (polar angle 0+, the side
             y > 0) and "slit_loaded" (angle 2 pi-, the side y < 0). The two slit edges lie
             on top of each other but have their own mesh nodes (built with the gmsh geo
             kernel from two half-annuli joined at angle pi; OCC would fuse them). Points
             "tip_inner" (Ri, 0, 0), "tip_outer" (Ro, 0, 0) are the nodes of the *loaded*
             edge (``POINT_EDGES``); a coincident node of "slit_fixed" sits at the same
             place, so find dofs with ``locate_dofs_on_edge(V, surface, "slit_loaded", x)``
             (or vertices with :func:`locate_on_edge`), never by coordinates alone.

All cells are oriented outward (closed surfaces: away from the enclosed volume; cylinder
and roof: away from the axis; hemisphere: radially; strip and annulus: +z), i.e.
``J[:, 0] x J[:, 1]`` of every cell points out. Meshes are distributed with shared-facet
ghosting so interior-facet (dS) integrals work in parallel.

Boundary edges of open surfaces are gmsh physical curves: ``Surface.facet_tags`` (facet
MeshTags, ``None`` for closed surfaces) carries the values of ``Surface.edges``
(name -> tag), e.g. ``ufl.Measure("ds", mesh, subdomain_data=s.facet_tags)(s.edges["ends"])``.
Named points of open surfaces are mesh nodes (curves are split there).

Named points (``Surface.points``) always lie on the exact surface. With ``rounding = r``
a sharp feature is replaced by the point of the rolling-ball blend in the bisecting
direction of the adjacent face normals (the body is the inner polyhedron offset by r).
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mpi4py import MPI

import numpy as np

import shellwave  # noqa: F401  (imports dolfinx_solver before dolfinx)
from shellwave.errors import InputError
from shellwave.config.geometry import (CLOSED_KINDS, DEFAULTS, KINDS, MAX_TRIANGLES,  # noqa: F401
    MIN_TRIANGLES, area, check_params, size_range, smallest_length)
import dolfinx
import dolfinx.fem
import dolfinx.io.gmsh
import dolfinx.mesh
import ufl

# Named points that belong to one of two coincident edges (their nodes are not shared).
POINT_EDGES: dict[str, dict[str, str]] = {
    "annulus": {"tip_inner": "slit_loaded", "tip_outer": "slit_loaded"},
}
_SURFACE_TAG = 1
_SURFACE_NAME = "surface"


@dataclass
class Surface:
    """A distributed surface mesh and what is known about its exact geometry.

    ``facet_tags``/``edges``: boundary edge groups of open surfaces (``None``/``{}`` for
    closed ones); integrate over one with ``ds(edges[name])`` on
    ``ufl.Measure("ds", mesh, subdomain_data=facet_tags)``, find its facets or dofs with
    :func:`edge_facets`, :func:`locate_dofs_on_edge`, :func:`locate_on_edge`.
    """

    mesh: dolfinx.mesh.Mesh
    kind: str
    params: dict[str, float]  # geometry with defaults filled in, plus size and order (int)
    points: dict[str, np.ndarray] = field(default_factory=dict)
    closed: bool = True
    # Boundary edges (open surfaces): facet MeshTags whose values are ``edges[name]``.
    facet_tags: dolfinx.mesh.MeshTags | None = None
    edges: dict[str, int] = field(default_factory=dict)


def _named_points(kind: str, p: dict[str, float]) -> dict[str, np.ndarray]:
    s2, s3 = math.sqrt(2.0), math.sqrt(3.0)
    if kind == "sphere":
        R = p["R"]
        pts = {"pole": (0, 0, R), "south_pole": (0, 0, -R), "equator": (R, 0, 0)}
    elif kind == "ellipsoid":
        a, b, c = p["a"], p["b"], p["c"]
        pts = {"pole": (0, 0, c), "south_pole": (0, 0, -c), "equator": (a, 0, 0),
               "equator_b": (0, b, 0)}
    elif kind == "cube":
        h, r = p["L"] / 2, p["rounding"]
        i = h - r  # half-width of the inner cube whose r-offset is the body
        pts = {"face_centre": (0, 0, h),
               "edge_midpoint": (0, i + r / s2, i + r / s2),
               "vertex": (i + r / s3, i + r / s3, i + r / s3)}
    elif kind == "prism":
        a, zt, r = p["a"], p["length"] / 2, p["rounding"]
        rho = a / (2 * s3)  # inradius of the triangle; its 90-deg vertex is at y = 2 rho
        ri, zi = rho - r, zt - r  # inner prism
        pts = {
            # centre of the rectangular side face y = -rho (opposite the 90-deg vertex)
            "face_centre": (0, -rho, 0),
            # centre of the top triangle
            "triangle_centre": (0, 0, zt),
            # midpoint of the top triangle edge between the 210- and 330-deg vertices
            "edge_midpoint": (0, -ri - r / s2, zi + r / s2),
            # midpoint of the vertical edge through the 90-deg vertex
            "side_edge_midpoint": (0, 2 * ri + r, 0),
            # top vertex at 90 deg (side normals sum to +y, top normal +z)
            "vertex": (0, 2 * ri + r / s2, zi + r / s2),
        }
    elif kind == "cylinder":
        R, ln = p["R"], p["length"]
        pts = {"bottom": (R, 0, 0)} | ({"load": (R, 0, ln / 2)} if p["octant"] else {"top": (R, 0, ln)})
    elif kind == "roof":
        R, a = p["R"], math.radians(p["angle"])
        pts = {"midside": (R * math.sin(a), 0, R * math.cos(a)), "crown": (0, 0, R)}
    elif kind == "hemisphere":
        R = p["R"]
        pts = {"load_x": (R, 0, 0), "load_y": (0, R, 0)}
        if not p["quarter"]:
            pts |= {"load_mx": (-R, 0, 0), "load_my": (0, -R, 0)}
    elif kind == "strip":
        ln, b = p["length"], p["b"]
        pts = {"tip": (ln, 0, 0), "tip_left": (ln, -b / 2, 0), "tip_right": (ln, b / 2, 0)}
    else:  # annulus: nodes of the loaded slit edge (POINT_EDGES)
        pts = {"tip_inner": (p["Ri"], 0, 0), "tip_outer": (p["Ro"], 0, 0)}
    return {k: np.array(v, dtype=np.float64) for k, v in pts.items()}


def _edge_tags(kind: str, p: dict[str, float]) -> dict[str, int]:
    """Boundary edge groups (gmsh physical curves) of each kind: name -> tag."""
    names = {"cylinder": ["bottom"] + (["mid", "sym_x", "sym_y"] if p.get("octant") else ["top"]),
             "roof": ["ends", "sides"],
             "hemisphere": ["hole", "equator"] + (["sym_x", "sym_y"] if p.get("quarter") else []),
             "strip": ["clamped", "free_end", "sides"],
             "annulus": ["slit_fixed", "slit_loaded", "inner", "outer"]}.get(kind, [])
    return {n: i + 1 for i, n in enumerate(names)}


# --------------------------------------------------------------------------- gmsh


@contextlib.contextmanager
def _gmsh_model(name: str) -> Iterator[object]:
    """A fresh gmsh model; restores options/current model and finalizes only what we opened."""
    import gmsh

    opened = not gmsh.isInitialized()
    if opened:
        gmsh.initialize(readConfigFiles=False)
    touched = ("General.Terminal", "Mesh.MeshSizeMin", "Mesh.MeshSizeMax")
    saved = {k: gmsh.option.getNumber(k) for k in touched}
    previous = gmsh.model.getCurrent() if not opened else None
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add(name)
    try:
        yield gmsh
    finally:
        gmsh.model.setCurrent(name)
        gmsh.model.remove()
        if opened:
            gmsh.finalize()
        else:
            for k, v in saved.items():
                gmsh.option.setNumber(k, v)
            with contextlib.suppress(Exception):
                gmsh.model.setCurrent(previous)


def _glue(occ, surfaces: list[int]) -> None:
    """Make separately built OCC patches conformal (shared curves and points)."""
    if len(surfaces) > 1:
        occ.fragment([(2, surfaces[0])], [(2, t) for t in surfaces[1:]])


def _add_annulus(gmsh, p: dict[str, float]) -> dict[str, list[int]]:
    """Slit annulus from two half-annuli (geo kernel: coincident points stay distinct).

    The upper half (y >= 0) starts at the fixed slit edge (angle 0), the lower half ends at
    the loaded one (angle 2 pi); they share only the radial line at angle pi. Arcs are
    quarter circles (the geo kernel needs arcs < pi).
    """
    geo = gmsh.model.geo
    Ri, Ro = p["Ri"], p["Ro"]
    centre = geo.addPoint(0, 0, 0)

    def ring(r):  # points at angles 0, pi/2, ..., 2 pi: the first and last are duplicates
        return [geo.addPoint(r * math.cos(k * math.pi / 2), r * math.sin(k * math.pi / 2), 0)
                for k in range(5)]

    pi, po = ring(Ri), ring(Ro)
    outer = [geo.addCircleArc(po[k], centre, po[k + 1]) for k in range(4)]
    inner = [geo.addCircleArc(pi[k], centre, pi[k + 1]) for k in range(4)]
    fixed = geo.addLine(pi[0], po[0])
    loaded = geo.addLine(po[4], pi[4])
    joint = geo.addLine(po[2], pi[2])
    upper = geo.addCurveLoop([fixed, outer[0], outer[1], joint, -inner[1], -inner[0]])
    lower = geo.addCurveLoop([-joint, outer[2], outer[3], loaded, -inner[3], -inner[2]])
    geo.addPlaneSurface([upper])
    geo.addPlaneSurface([lower])
    geo.synchronize()
    return {"slit_fixed": [fixed], "slit_loaded": [loaded], "inner": inner, "outer": outer}


def _add_geometry(gmsh, kind: str, p: dict[str, float]) -> dict[str, list[int]] | None:
    """Build the CAD model; returns the boundary curves per edge name when they are known
    by construction (otherwise :func:`_classify_edges` finds them)."""
    if kind == "annulus":
        return _add_annulus(gmsh, p)
    occ = gmsh.model.occ
    if kind == "sphere":
        occ.addSphere(0, 0, 0, p["R"])
    elif kind == "ellipsoid":
        s = occ.addSphere(0, 0, 0, 1.0)
        occ.dilate([(3, s)], 0, 0, 0, p["a"], p["b"], p["c"])
    elif kind == "cube":
        L = p["L"]
        v = occ.addBox(-L / 2, -L / 2, -L / 2, L, L, L)
        if p["rounding"] > 0:
            occ.synchronize()
            edges = [t for _, t in gmsh.model.getEntities(1)]
            occ.fillet([v], edges, [p["rounding"]])
    elif kind == "prism":
        a, ln = p["a"], p["length"]
        rv = a / math.sqrt(3)
        pts = [occ.addPoint(rv * math.cos(math.radians(t)), rv * math.sin(math.radians(t)),
                            -ln / 2) for t in (90, 210, 330)]
        lines = [occ.addLine(pts[i], pts[(i + 1) % 3]) for i in range(3)]
        base = occ.addPlaneSurface([occ.addCurveLoop(lines)])
        out = occ.extrude([(2, base)], 0, 0, ln)
        v = next(t for d, t in out if d == 3)
        if p["rounding"] > 0:
            occ.synchronize()
            edges = [t for _, t in gmsh.model.getEntities(1)]
            occ.fillet([v], edges, [p["rounding"]])
    elif kind == "cylinder":  # extrude a circle (octant: a quarter arc) -> lateral surface only
        c = occ.addCircle(0, 0, 0, p["R"], angle2=math.pi / 2 if p["octant"] else 2 * math.pi)
        occ.extrude([(1, c)], 0, 0, p["length"] / (2 if p["octant"] else 1))
    elif kind == "roof":
        # Four patches (phi <> 0, y <> 0) so that crown and midside are patch corners.
        R, a, h = p["R"], math.radians(p["angle"]), p["length"] / 2
        patches = []
        for y in (-h, 0.0):
            c = occ.addPoint(0, y, 0)
            ends = [occ.addPoint(R * math.sin(t), y, R * math.cos(t)) for t in (-a, 0.0, a)]
            for i in range(2):
                arc = occ.addCircleArc(ends[i], c, ends[i + 1])
                out = occ.extrude([(1, arc)], 0, h, 0)
                patches += [t for d, t in out if d == 2]
        _glue(occ, patches)
    elif kind == "hemisphere":
        # Meridian arc theta in [hole, 90 deg] revolved in quarter turns, so that the
        # equator points at azimuths 0, 90, 180, 270 deg are patch corners.
        R, th = p["R"], math.radians(p["hole"])
        patches = []
        for k in range(1 if p["quarter"] else 4):
            ph = k * math.pi / 2
            c = occ.addPoint(0, 0, 0)
            top = occ.addPoint(R * math.sin(th) * math.cos(ph), R * math.sin(th) * math.sin(ph),
                               R * math.cos(th))
            eq = occ.addPoint(R * math.cos(ph), R * math.sin(ph), 0)
            arc = occ.addCircleArc(top, c, eq)
            out = occ.revolve([(1, arc)], 0, 0, 0, 0, 0, 1, math.pi / 2)
            patches += [t for d, t in out if d == 2]
        _glue(occ, patches)
    else:  # strip: two halves y <> 0 so that the tip (length, 0, 0) is a corner
        ln, b = p["length"], p["b"]
        _glue(occ, [occ.addRectangle(0, -b / 2, 0, ln, b / 2),
                    occ.addRectangle(0, 0, 0, ln, b / 2)])
    occ.synchronize()
    # Keep only surfaces: volumes are not meshed by generate(2) but removing them
    # keeps the model minimal (surfaces and their boundaries survive).
    vols = gmsh.model.getEntities(3)
    if vols:
        gmsh.model.occ.remove(vols)
        occ.synchronize()
    # Fragment/extrude leave unused helper points (arc centres): drop them.
    free = [(0, t) for _, t in gmsh.model.getEntities(0)
            if not gmsh.model.getAdjacencies(0, t)[0].size]
    if free:
        occ.remove(free)
        occ.synchronize()
    return None


def _classify_edges(gmsh, kind: str, p: dict[str, float]) -> dict[str, list[int]]:
    """Boundary curves (on one surface only) grouped by edge name from their midpoints."""
    groups: dict[str, list[int]] = {n: [] for n in _edge_tags(kind, p)}
    if not groups:
        return groups
    scale = max(abs(v) for k, v in p.items() if k in ("R", "length", "b", "Ri", "Ro"))
    tol = 1e-6 * scale

    def name_of(x: np.ndarray) -> str | None:
        near = {}
        if kind == "cylinder":
            near = {"bottom": x[2], "top": x[2] - p["length"]}
            if p["octant"]:
                near = {"bottom": x[2], "mid": x[2] - p["length"] / 2, "sym_x": x[0], "sym_y": x[1]}
        elif kind == "roof":
            near = {"ends": abs(x[1]) - p["length"] / 2,
                    "sides": abs(x[0]) - p["R"] * math.sin(math.radians(p["angle"]))}
        elif kind == "hemisphere":
            near = {"hole": x[2] - p["R"] * math.cos(math.radians(p["hole"])), "equator": x[2]}
            if p["quarter"]:
                near |= {"sym_x": x[0], "sym_y": x[1]}
        elif kind == "strip":
            near = {"clamped": x[0], "free_end": x[0] - p["length"],
                    "sides": abs(x[1]) - p["b"] / 2}
        hits = [n for n, d in near.items() if abs(d) < tol]
        return hits[0] if len(hits) == 1 else None

    for _, c in gmsh.model.getEntities(1):
        up = gmsh.model.getAdjacencies(1, c)[0]
        if len(up) != 1:
            continue  # interior curve between two patches
        # a periodic seam bounds its surface twice, with both signs: combined drops it
        if c not in {abs(t) for _, t in gmsh.model.getBoundary([(2, int(up[0]))], combined=True)}:
            continue
        lo, hi = gmsh.model.getParametrizationBounds(1, c)
        x = np.asarray(gmsh.model.getValue(1, c, [0.5 * (lo[0] + hi[0])]))
        name = name_of(x)
        if name is None:
            raise RuntimeError(f"{kind}: boundary curve {c} at {x} matches no edge group")
        groups[name].append(c)
    return groups


def _outward(kind: str, c: np.ndarray) -> np.ndarray:
    """Reference outward direction of an open surface at the points ``c`` (N, 3)."""
    if kind == "cylinder":
        return c * [1.0, 1.0, 0.0]
    if kind == "roof":
        return c * [1.0, 0.0, 1.0]
    if kind == "hemisphere":
        return c
    return np.broadcast_to([0.0, 0.0, 1.0], c.shape)  # strip, annulus


def _orient_outward(gmsh, kind: str) -> None:
    """Flip whole surface entities so all triangles are consistent and outward.

    gmsh orients the triangles of one surface entity alike (from its parametrisation) but
    entities disagree with each other. An interior edge of a consistently oriented mesh is
    traversed in opposite directions by its two triangles; that gives a parity constraint
    between the entities of the two triangles, solved by a walk over the entity graph.
    """
    tris, owner = [], []
    for _, e in gmsh.model.getEntities(2):
        types, _, nodes = gmsh.model.mesh.getElements(2, e)
        for t, n in zip(types, nodes):
            if t != 2:
                raise RuntimeError(f"expected linear triangles, got gmsh element type {t}")
            n = np.asarray(n, dtype=np.int64).reshape(-1, 3)
            tris.append(n)
            owner.append(np.full(len(n), e, dtype=np.int64))
    tri = np.concatenate(tris)
    own = np.concatenate(owner)
    ents = np.unique(own)

    # Directed edges (a->b) of every triangle, grouped by undirected edge.
    a = tri.reshape(-1)
    b = tri[:, [1, 2, 0]].reshape(-1)
    cell = np.repeat(np.arange(len(tri)), 3)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    forward = a < b
    idx = np.lexsort((hi, lo))
    lo, hi, forward, cell = lo[idx], hi[idx], forward[idx], cell[idx]
    same = (lo[1:] == lo[:-1]) & (hi[1:] == hi[:-1])
    i0 = np.nonzero(same)[0]
    if np.any(same[1:] & same[:-1]):
        raise RuntimeError("non-manifold mesh: an edge is shared by more than two triangles")
    # parity 1 -> both triangles traverse the edge the same way -> exactly one must flip
    parity = (forward[i0] == forward[i0 + 1]).astype(np.int8)
    e0, e1 = own[cell[i0]], own[cell[i0 + 1]]

    if np.any(parity[e0 == e1]):
        raise RuntimeError("gmsh surface entity is not consistently oriented")
    cross = e0 != e1
    pairs = {}
    for x, y, q in zip(e0[cross], e1[cross], parity[cross]):
        pairs.setdefault(int(x), []).append((int(y), int(q)))
        pairs.setdefault(int(y), []).append((int(x), int(q)))
    flip: dict[int, int] = {}
    for start in ents:
        if int(start) in flip:
            continue
        flip[int(start)] = 0
        stack = [int(start)]
        while stack:
            x = stack.pop()
            for y, q in pairs.get(x, []):
                if y not in flip:
                    flip[y] = flip[x] ^ q
                    stack.append(y)
                elif flip[y] != flip[x] ^ q:
                    raise RuntimeError("surface is not orientable")

    # Global sign (the surfaces are connected): enclosed volume (closed) or flux of the
    # reference outward direction (open surfaces).
    tags, coords, _ = gmsh.model.mesh.getNodes()
    xyz = np.zeros((int(tags.max()) + 1, 3))
    xyz[tags] = np.asarray(coords).reshape(-1, 3)
    x0, x1, x2 = xyz[tri[:, 0]], xyz[tri[:, 1]], xyz[tri[:, 2]]
    sign = np.where(np.array([flip[int(e)] for e in own], dtype=bool), -1.0, 1.0)
    if kind in CLOSED_KINDS:
        total = np.sum(sign * np.einsum("ij,ij->i", x0, np.cross(x1, x2))) / 6
    else:
        n = np.cross(x1 - x0, x2 - x0)
        total = np.sum(sign * np.einsum("ij,ij->i", n, _outward(kind, (x0 + x1 + x2) / 3)))
    if total < 0:
        flip = {e: 1 - f for e, f in flip.items()}
    to_flip = [(2, e) for e, f in flip.items() if f]
    if to_flip:
        gmsh.model.mesh.reverse(to_flip)


def _build_model(gmsh, kind: str, p: dict[str, float]) -> dict[str, int]:
    """Geometry, physical groups, mesh, orientation, then curved P2 nodes.

    Returns the boundary edge groups (name -> physical curve tag)."""
    curves = _add_geometry(gmsh, kind, p)
    if curves is None:
        curves = _classify_edges(gmsh, kind, p)
    surfaces = [t for _, t in gmsh.model.getEntities(2)]
    gmsh.model.addPhysicalGroup(2, surfaces, _SURFACE_TAG, name=_SURFACE_NAME)
    edges = _edge_tags(kind, p)
    for name, tag in edges.items():
        if not curves.get(name):
            raise RuntimeError(f"{kind}: no boundary curve found for edge {name!r}")
        gmsh.model.addPhysicalGroup(1, curves[name], tag, name=name)
    gmsh.option.setNumber("Mesh.MeshSizeMin", p["size"])
    gmsh.option.setNumber("Mesh.MeshSizeMax", p["size"])
    gmsh.model.mesh.generate(2)
    # Orient on the linear mesh: setOrder keeps the vertex order of each element.
    _orient_outward(gmsh, kind)
    if int(p["order"]) == 2:
        gmsh.model.mesh.setOrder(2)
    return edges


def _to_dolfinx(gmsh_model, comm: MPI.Comm, ok: bool, err: str, failure=None
                ) -> tuple[dolfinx.mesh.Mesh, dolfinx.mesh.MeshTags | None, dict[str, int]]:
    """Distribute the rank-0 model: mesh, facet tags and the physical curves (name -> tag).
    ``failure(err)``: the exception for a rank-0 failure (default RuntimeError)."""
    # Broadcast failure from rank 0 first, so other ranks do not hang in model_to_mesh.
    ok, err = comm.bcast((ok, err), root=0)
    if not ok:
        raise (failure or (lambda e: RuntimeError(f"gmsh failed on rank 0: {e}")))(err)
    part = dolfinx.mesh.create_cell_partitioner(dolfinx.mesh.GhostMode.shared_facet, 2)
    data = dolfinx.io.gmsh.model_to_mesh(gmsh_model, comm, 0, gdim=3, partitioner=part)
    curves = {n: int(g.tag) for n, g in data.physical_groups.items() if g.dim == 1}
    return data.mesh, data.facet_tags, curves


# --------------------------------------------------------------------------- public API


def build(kind: str, *, size: float, order: int = 2, comm: MPI.Comm = MPI.COMM_WORLD,
          **geometry: float) -> Surface:
    """Mesh surface ``kind`` with target element size ``size`` (collective on ``comm``)."""
    p = check_params(kind, size, order, geometry)
    if comm.rank == 0:
        with _gmsh_model(f"shellwave-{kind}") as gmsh:
            ok, err = True, ""
            try:
                _build_model(gmsh, kind, p)
            except Exception as exc:  # reported collectively below
                ok, err = False, f"{type(exc).__name__}: {exc}"
            mesh, tags, edges = _to_dolfinx(gmsh.model, comm, ok, err)
    else:
        mesh, tags, edges = _to_dolfinx(None, comm, True, "")
    return Surface(mesh, kind, p, _named_points(kind, p), kind in CLOSED_KINDS, tags, edges)


def write_msh(kind: str, path: str | Path, *, size: float, order: int = 2,
              comm: MPI.Comm = MPI.COMM_WORLD, **geometry: float) -> Path:
    """Write a gmsh .msh (rank 0) plus a JSON sidecar with kind/params/points/edges.

    Boundary edges are physical curves of the .msh (their names also in the sidecar).

    Collective on ``comm`` (ends with a barrier so every rank can read the file after);
    pass ``comm=MPI.COMM_SELF`` to call it from one rank only.
    """
    p = check_params(kind, size, order, geometry)
    path = Path(path)
    err = ""
    if comm.rank == 0:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with _gmsh_model(f"shellwave-{kind}") as gmsh:
                edges = _build_model(gmsh, kind, p)
                gmsh.write(str(path))
            meta = {"kind": kind, "params": p, "closed": kind in CLOSED_KINDS,
                    "points": {k: v.tolist() for k, v in _named_points(kind, p).items()},
                    "edges": edges}
            path.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
        except Exception as exc:
            err = f"{type(exc).__name__}: {exc}"
    err = comm.bcast(err, root=0)
    if err:
        raise RuntimeError(f"write_msh failed on rank 0: {err}")
    return path


def _sidecar_problem(meta) -> str:
    """What is wrong with a sidecar's contents ("" if nothing): the fields read_msh relies on,
    with the types and values write_msh gives them."""
    if not isinstance(meta, dict):
        return f"not a JSON object but {type(meta).__name__}"
    missing = [k for k in ("kind", "params", "points", "closed") if k not in meta]
    if missing:
        return f"it lacks {', '.join(repr(k) for k in missing)}"
    kind, params = meta["kind"], meta["params"]
    if kind not in KINDS:
        return f"kind {kind!r} is not one of {', '.join(KINDS)}"
    if not isinstance(params, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                               and math.isfinite(v) for v in params.values()):
        return f"params {params!r} is not a table of finite numbers"
    lacking = [k for k in DEFAULTS[kind] if k not in params]
    if lacking:
        return f"params lacks {', '.join(lacking)} of a {kind}"
    geometry = {k: v for k, v in params.items() if k not in ("size", "order")}
    try:
        size = params.get("size")
        check_params(kind, size if size is not None else size_range(kind, {**DEFAULTS[kind], **geometry})[1],
                     int(params.get("order", 1)), geometry)
    except (ValueError, TypeError, OverflowError) as exc:
        return f"params: {exc}"
    points = meta["points"]
    if not isinstance(points, dict) or not all(
            isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                        and math.isfinite(x) for x in v) for v in points.values()):
        return "points is not a table of [x, y, z] points"
    if meta["closed"] is not (kind in CLOSED_KINDS):
        return f"closed = {meta['closed']!r}, but a {kind} is {'closed' if kind in CLOSED_KINDS else 'open'}"
    edges = meta.get("edges")
    if edges is not None and (not isinstance(edges, dict) or set(edges) != set(_edge_tags(kind, params))
                              or not all(isinstance(v, int) and not isinstance(v, bool) for v in edges.values())):
        return f"edges {edges!r} are not the edge groups of a {kind} ({', '.join(_edge_tags(kind, params)) or 'none'})"
    return ""


# a mesh file's area (quadratic cells: at their P2 geometry) against its sidecar's surface: wide
# enough for the coarsest P1 mesh's cut corners, narrow enough to refuse another surface's
# sidecar (the ratios: docs/notes-runs.md, "Mesh files against their sidecars")
AREA_RATIO = {1: (0.6, 1.1), 2: (0.85, 1.1)}
# the 6-point Gauss rule on the reference triangle (degree 4): points (xi, eta), weights summing to 1/2
_G6_A, _G6_B = 0.445948490915965, 0.091576213509771
_G6 = np.array([[_G6_A, _G6_A], [1 - 2 * _G6_A, _G6_A], [_G6_A, 1 - 2 * _G6_A],
                [_G6_B, _G6_B], [1 - 2 * _G6_B, _G6_B], [_G6_B, 1 - 2 * _G6_B]])
_G6_W = np.array([0.223381589678011] * 3 + [0.109951743655322] * 3) / 2


def _triangle_areas(x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Areas of 3-node (flat) or 6-node (gmsh order: vertices, then the midsides of edges 01, 12,
    20; at their quadratic geometry) triangles."""
    if cells.shape[1] == 3:
        x0, x1, x2 = (x[cells[:, i]] for i in range(3))
        return 0.5 * np.linalg.norm(np.cross(x1 - x0, x2 - x0), axis=1)
    total = np.zeros(len(cells))
    X = x[cells]  # (n, 6, 3)
    for (r, q), w in zip(_G6, _G6_W):
        # derivatives of the P2 shape functions (N0 = l0(2 l0 - 1), ..., N3 = 4 l0 l1, N4 = 4 l1 l2, N5 = 4 l2 l0)
        l0 = 1 - r - q
        dr = np.array([1 - 4 * l0, 4 * r - 1, 0.0, 4 * (l0 - r), 4 * q, -4 * q])
        dq = np.array([1 - 4 * l0, 0.0, 4 * q - 1, -4 * r, 4 * r, 4 * (l0 - q)])
        jr, jq = np.einsum("k,nkd->nd", dr, X), np.einsum("k,nkd->nd", dq, X)
        total += w * np.linalg.norm(np.cross(jr, jq), axis=1)
    return total


def _mesh_problem(gmsh, meta: dict) -> str:
    """What makes the merged gmsh model unfit for shellwave or unlike its sidecar ("" if
    nothing); rank 0, before the mesh is distributed."""
    if len(gmsh.model.mesh.getElementTypes(3)):
        return "it has volume elements; shellwave needs a surface of triangles"
    types = [int(t) for t in gmsh.model.mesh.getElementTypes(2)]
    if not types:
        return "it has no surface elements; shellwave needs a surface of triangles"
    names = {t: gmsh.model.mesh.getElementProperties(t)[0] for t in types}
    if any(t not in (2, 9) for t in types) or len(types) > 1:
        return (f"it has {' and '.join(names.values())} elements; shellwave needs one kind of triangles "
                "(3-node or 6-node: write meshes with `shellwave mesh`)")
    order = 1 if types[0] == 2 else 2
    if int(meta["params"].get("order", order)) != order:
        return f"its cells are of order {order}, its sidecar says order {meta['params']['order']}"
    _, nodes = gmsh.model.mesh.getElementsByType(types[0])
    cells = np.asarray(nodes, dtype=np.int64).reshape(-1, 3 * order)
    tags, coords, _ = gmsh.model.mesh.getNodes()
    x = np.zeros((int(tags.max()) + 1, 3))
    x[tags] = np.asarray(coords).reshape(-1, 3)
    # edges by their two vertices: used twice inside a surface, once on its boundary
    tri = cells[:, :3]
    e = np.sort(np.stack([tri, tri[:, [1, 2, 0]]], axis=2).reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    if counts.max() > 2:
        return f"it is not a manifold surface: {int(np.sum(counts > 2))} edge(s) shared by more than two triangles"
    boundary = int(np.sum(counts == 1))
    if bool(meta["closed"]) != (boundary == 0):
        return (f"its sidecar says a closed {meta['kind']}, but the mesh has {boundary} boundary edges" if meta["closed"]
                else f"its sidecar says an open {meta['kind']}, but the mesh has no boundary")
    p = {**DEFAULTS[meta["kind"]], **meta["params"]}
    ratio = float(np.sum(_triangle_areas(x, cells))) / area(meta["kind"], p)
    lo, hi = AREA_RATIO[order]
    if not lo <= ratio <= hi:
        return (f"its area is {ratio:.3g} × that of the sidecar's {meta['kind']} "
                f"({', '.join(f'{k} = {v:g}' for k, v in meta['params'].items())}): the sidecar does not describe this mesh")
    h = float(np.max(np.linalg.norm(x[tri] - x[tri[:, [1, 2, 0]]], axis=2)))
    used = x[np.unique(tri)]
    for name, pt in meta["points"].items():
        d = float(np.min(np.linalg.norm(used - np.asarray(pt, dtype=float), axis=1)))
        if d > 1.01 * h:
            return f"its sidecar's point {name!r} {pt} is {d:.3g} from the mesh (cells {h:.3g}): the sidecar does not describe this mesh"
    return ""


def _read_sidecar(path: Path) -> tuple[dict | None, str]:
    side = path.with_suffix(".json")
    if not path.is_file():
        return None, "no such file"
    if not side.is_file():
        return None, f"its sidecar {side.name} is missing (write meshes with `shellwave mesh`; the .json goes with the .msh)"
    try:
        meta = json.loads(side.read_bytes().decode("utf-8"))
    except (OSError, ValueError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        return None, f"its sidecar {side.name} is not shellwave mesh metadata ({type(exc).__name__}: {exc})"
    problem = _sidecar_problem(meta)
    if problem:
        return None, f"its sidecar {side.name} is not shellwave mesh metadata: {problem}"
    return meta, ""


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def check_msh(path: str | Path, comm: MPI.Comm = MPI.COMM_WORLD, points: dict | None = None) -> None:
    """The checks of :func:`read_msh` without distributing the mesh (collective; rank 0 reads):
    InputError naming ``mesh.file`` for a missing file or sidecar, one that is not a gmsh
    surface of triangles (quads, volumes, a non-manifold edge), or a sidecar that does not match
    its mesh. A run calls it before it creates its output folder. A file without a sidecar (a
    plain .msh, any meshio format): :func:`_plain_problem`'s checks, ``points`` those of the scene."""
    path = Path(path)
    if not _has_sidecar(path):
        return _check_plain(path, comm, points)
    err = ""
    if comm.rank == 0:
        meta, err = _read_sidecar(path)
        if not err:
            with _gmsh_model("shellwave-check") as gmsh:
                try:
                    gmsh.merge(str(path))
                    problem = _mesh_problem(gmsh, meta)
                    err = problem and f"is not a mesh shellwave can use: {problem}"
                except Exception as exc:
                    err = f"is not a readable gmsh surface mesh ({type(exc).__name__}: {exc})"
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(_one_line(f"mesh.file: '{path}'{' ' if err.startswith('is ') else ': '}{err}"))


def read_msh(path: str | Path, comm: MPI.Comm = MPI.COMM_WORLD, points: dict | None = None) -> Surface:
    """Read a .msh written by :func:`write_msh` (with its ``.json`` sidecar), or any other triangle
    surface file (:func:`read_plain`: a .msh without sidecar, a meshio format). A file that is not
    such a mesh (see :func:`check_msh`) raises InputError naming ``mesh.file`` (a user's scene
    value). ``points``: the scene's named points (``mesh.points``), moved to the nearest node."""
    path = Path(path)
    if not _has_sidecar(path):
        return read_plain(path, comm, points)
    meta, err = None, ""
    if comm.rank == 0:
        meta, err = _read_sidecar(path)
    meta, err = comm.bcast((meta, err), root=0)
    if err:
        raise InputError(_one_line(f"mesh.file: '{path}': {err}"))

    def unreadable(err: str) -> InputError:
        return InputError(_one_line(f"mesh.file: '{path}' {err}"))

    if comm.rank == 0:
        with _gmsh_model("shellwave-read") as gmsh:
            ok, err = True, ""
            try:
                gmsh.merge(str(path))
                problem = _mesh_problem(gmsh, meta)
                if problem:
                    ok, err = False, f"is not a mesh shellwave can use: {problem}"
            except Exception as exc:
                ok, err = False, f"is not a readable gmsh surface mesh ({type(exc).__name__}: {exc})"
            mesh, tags, curves = _to_dolfinx(gmsh.model, comm, ok, err, unreadable)
    else:
        mesh, tags, curves = _to_dolfinx(None, comm, True, "", unreadable)
    user_points, points = points, {k: np.asarray(v, dtype=np.float64) for k, v in meta["points"].items()}
    # Sidecars written before edges existed: fall back to the file's physical curves.
    edges = {k: int(v) for k, v in meta.get("edges", curves).items()}
    if edges != curves:
        raise InputError(f"mesh.file: the physical curves of '{path}' {curves} do not match the "
                         f"sidecar's edges {edges}")
    surface = Surface(mesh, meta["kind"], dict(meta["params"]), points, bool(meta["closed"]), tags, edges)
    if user_points:
        surface.points.update(_snap_points(mesh, user_points, path))
    return surface


def edge_facets(surface: Surface, edge: str) -> np.ndarray:
    """Local facet indices (owned and ghost) of boundary edge group ``edge``."""
    if edge not in surface.edges:
        allowed = ", ".join(surface.edges) or "none (closed surface)"
        raise ValueError(f"edge={edge!r} is not an edge of {surface.kind}: allowed are {allowed}")
    return surface.facet_tags.find(surface.edges[edge])


def _near(x: np.ndarray, point, tol: float | None) -> np.ndarray:
    point = np.asarray(point, dtype=np.float64).reshape(3)
    if tol is None:  # named points are node coordinates up to round-off
        tol = 1e-8 * max(float(np.linalg.norm(point)), 1.0)
    return np.linalg.norm(x - point, axis=1) <= tol


def locate_dofs_on_edge(V: dolfinx.fem.FunctionSpace, surface: Surface, edge: str,
                        point=None, tol: float | None = None) -> np.ndarray:
    """Dofs of ``V`` on boundary edge ``edge`` (as ``locate_dofs_topological``: local,
    owned and ghost, block indices for blocked spaces), optionally only those at ``point``.

    This is how to address one of two coincident edges (the annulus slit): the dofs at
    ``surface.points["tip_inner"]`` on "slit_loaded" are not those on "slit_fixed".
    Collective (``locate_dofs_topological`` with ``remote=True``: a dof on the edge is
    found on every rank holding it); ``tol`` defaults to 1e-8 max(|point|, 1). ``V`` must
    be a full (not a sub-) space; take components of a blocked dof as ``bs * d + i``.
    """
    mesh = V.mesh
    mesh.topology.create_connectivity(1, 2)
    dofs = dolfinx.fem.locate_dofs_topological(V, 1, edge_facets(surface, edge))
    if point is None:
        return dofs
    x = V.tabulate_dof_coordinates()[dofs]
    return dofs[_near(x, point, tol)]


def locate_on_edge(surface: Surface, edge: str, point, tol: float | None = None) -> np.ndarray:
    """Local vertex indices of boundary edge ``edge`` at ``point`` (empty where this rank
    does not hold it; at most one per rank). Not collective (the facets exist already).
    Geometry node of vertex v:
    ``dolfinx.mesh.entities_to_geometry(mesh, 0, [v])``."""
    mesh = surface.mesh
    mesh.topology.create_connectivity(1, 0)
    mesh.topology.create_connectivity(0, 2)
    verts = dolfinx.mesh.compute_incident_entities(mesh.topology, edge_facets(surface, edge), 1, 0)
    nodes = dolfinx.mesh.entities_to_geometry(mesh, 0, verts).reshape(-1)
    return verts[_near(mesh.geometry.x[nodes], point, tol)]


def cell_diameter(mesh: dolfinx.mesh.Mesh) -> dolfinx.fem.Function:
    """DG0 cell size h (``ufl.CellDiameter`` is not handled by FFCx on P2 geometry)."""
    V = dolfinx.fem.functionspace(mesh, ("DG", 0))
    tdim = mesh.topology.dim
    imap = mesh.topology.index_map(tdim)
    cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
    h = dolfinx.fem.Function(V, name="h")
    # DG0 dofs are numbered like cells; ghosts are filled directly (no scatter needed).
    dofs = V.dofmap.list[cells, 0]
    h.x.array[dofs] = mesh.h(tdim, cells)
    return h


def surface_area(mesh: dolfinx.mesh.Mesh) -> float:
    """Global area (collective)."""
    one = dolfinx.fem.Constant(mesh, dolfinx.default_scalar_type(1.0))
    local = dolfinx.fem.assemble_scalar(dolfinx.fem.form(one * ufl.dx(domain=mesh)))
    return float(mesh.comm.allreduce(local, op=MPI.SUM))


# --------------------------------------------------------------------------- plain mesh files

#: the surface formats named in messages (meshio reads more: its extension decides)
MESH_FORMATS = (".msh", ".vtk", ".vtu", ".obj", ".stl", ".ply")
# gmsh element types: 3-node and 6-node triangles; the 6-node one flipped (v0 v2 v1, m20 m12 m01)
_TRI = {2: 1, 9: 2}
_FLIP = {2: [0, 2, 1], 9: [0, 2, 1, 5, 4, 3]}

log = __import__("logging").getLogger("shellwave")


def _has_sidecar(path: Path) -> bool:
    """A shellwave mesh: a .msh with its .json sidecar (else a plain file: :func:`read_plain`)."""
    return path.suffix == ".msh" and path.with_suffix(".json").is_file()


def _load_plain(gmsh, path: Path) -> dict:
    """Load a plain mesh file into the current gmsh model (rank 0): a .msh merged as it is, another
    format read by meshio into one discrete surface. Returns its physical points (name -> xyz)."""
    if path.suffix == ".msh":
        gmsh.merge(str(path))
    else:
        import meshio

        m = meshio.read(str(path))
        kinds = {c.type for c in m.cells} - {"vertex", "line", "line3"}
        if not kinds:
            raise _Unfit("it has no surface cells; shellwave needs a surface of triangles")
        if len(kinds) > 1 or kinds - {"triangle", "triangle6"}:
            raise _Unfit(f"it has {' and '.join(sorted(kinds))} cells; shellwave needs one kind of triangles "
                         "(3-node or 6-node)")
        kind = kinds.pop()
        cells = np.concatenate([c.data for c in m.cells if c.type == kind]).astype(np.int64)
        x = np.zeros((len(m.points), 3))
        x[:, :m.points.shape[1]] = m.points
        used, cells = np.unique(cells, return_inverse=True)  # drop unused points
        cells = cells.reshape(-1, 3 if kind == "triangle" else 6)
        s = gmsh.model.addDiscreteEntity(2)
        gmsh.model.mesh.addNodes(2, s, np.arange(1, len(used) + 1), x[used].ravel())
        gmsh.model.mesh.addElementsByType(s, 2 if kind == "triangle" else 9, [], (cells + 1).ravel())
    named = {}
    for dim, tag in gmsh.model.getPhysicalGroups(0):
        name = gmsh.model.getPhysicalName(dim, tag) or f"point{tag}"
        ents = gmsh.model.getEntitiesForPhysicalGroup(dim, tag)
        _, xyz, _ = gmsh.model.mesh.getNodes(0, int(ents[0]))
        named[name] = np.asarray(xyz, dtype=float)[:3]
    # the cells as one physical surface (model_to_mesh takes the physical groups, each cell once);
    # points are kept as named points, not as vertex tags
    gmsh.model.removePhysicalGroups([(d, t) for d, t in gmsh.model.getPhysicalGroups() if d in (0, 2)])
    gmsh.model.addPhysicalGroup(2, [t for _, t in gmsh.model.getEntities(2)], _SURFACE_TAG, name=_SURFACE_NAME)
    return named


class _Unfit(Exception):
    """Why a mesh file is not a surface shellwave can use (one line)."""


def _triangles(gmsh) -> tuple[int, list[tuple[int, np.ndarray, np.ndarray]], np.ndarray]:
    """The gmsh model's triangles: their type, per surface entity (tag, element tags, nodes (n, k)),
    and the node coordinates by node tag."""
    if len(gmsh.model.mesh.getElementTypes(3)):
        raise _Unfit("it has volume elements; shellwave needs a surface of triangles")
    types = [int(t) for t in gmsh.model.mesh.getElementTypes(2)]
    if not types:
        raise _Unfit("it has no surface elements; shellwave needs a surface of triangles")
    if len(types) > 1 or types[0] not in _TRI:
        names = [gmsh.model.mesh.getElementProperties(t)[0] for t in types]
        raise _Unfit(f"it has {' and '.join(names)} elements; shellwave needs one kind of triangles (3-node or 6-node)")
    etype = types[0]
    k = 3 * _TRI[etype]
    blocks = []
    for _, e in gmsh.model.getEntities(2):
        tags, nodes = gmsh.model.mesh.getElementsByType(etype, e)
        if len(tags):
            blocks.append((e, np.asarray(tags), np.asarray(nodes, dtype=np.int64).reshape(-1, k)))
    ntags, coords, _ = gmsh.model.mesh.getNodes()
    x = np.zeros((int(ntags.max()) + 1, 3))
    x[ntags] = np.asarray(coords).reshape(-1, 3)
    return etype, blocks, x


def orientation_flips(tri: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, bool]:
    """Which triangles (vertex triples, (n, 3)) to flip so the surface is consistently oriented and,
    where a connected part is closed, faces outward (positive enclosed volume); an open part keeps
    the orientation most of its triangles have. Returns (flip mask, closed). Raises _Unfit for a
    non-manifold or non-orientable surface."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    n = len(tri)
    a, b = tri.reshape(-1), tri[:, [1, 2, 0]].reshape(-1)
    cell = np.repeat(np.arange(n), 3)
    key = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    if counts.max() > 2:
        raise _Unfit(f"it is not a manifold surface: {int(np.sum(counts > 2))} edge(s) shared by more than two triangles")
    order = np.argsort(inv, kind="stable")
    pair = counts[inv[order]] == 2
    i0 = order[pair][0::2]
    i1 = order[pair][1::2]
    c0, c1 = cell[i0], cell[i1]
    parity = ((a[i0] < b[i0]) == (a[i1] < b[i1])).astype(np.int64)  # same direction: one of the two flips
    g = coo_matrix((parity + 1, (c0, c1)), shape=(n, n)).tocsr()
    g = g + g.T
    ncomp, comp = connected_components(g, directed=False)
    flip = np.zeros(n, dtype=bool)
    for k in range(ncomp):
        start = int(np.argmax(comp == k))
        nodes, pred = breadth_first_order(g, start, directed=False, return_predecessors=True)
        if len(nodes) < 2:
            continue
        child, parent = nodes[1:], pred[nodes[1:]]
        par = (np.asarray(g[child, parent]).ravel() - 1).astype(bool)  # parents come first in BFS order
        for v, u, q in zip(child.tolist(), parent.tolist(), par.tolist()):
            flip[v] = flip[u] ^ q
    if np.any((flip[c0] ^ flip[c1]) != parity.astype(bool)):
        raise _Unfit("it is not orientable (no consistent choice of normals, e.g. a Möbius strip)")
    boundary = counts[inv] == 1
    open_comp = np.zeros(ncomp, dtype=bool)
    open_comp[np.unique(comp[cell[boundary]])] = True
    x0, x1, x2 = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    vol = np.einsum("ij,ij->i", x0, np.cross(x1, x2)) * np.where(flip, -1.0, 1.0)
    for k in range(ncomp):
        part = comp == k
        if open_comp[k] and np.sum(flip[part]) > np.sum(part) / 2:
            flip[part] = ~flip[part]
        elif not open_comp[k] and np.sum(vol[part]) < 0:
            flip[part] = ~flip[part]
    return flip, not bool(np.any(boundary))


def _plain_problem(gmsh, path: Path) -> tuple[str, dict]:
    """Load ``path`` into the current gmsh model and make it fit (rank 0): the checks, the
    orientation (cells flipped in the model), the physical points. Returns (problem or "", info)."""
    try:
        named = _load_plain(gmsh, path)
        etype, blocks, x = _triangles(gmsh)
        tri = np.concatenate([nodes[:, :3] for _, _, nodes in blocks])
        flip, closed = orientation_flips(tri, x)
    except _Unfit as e:
        return f"is not a mesh shellwave can use: {e}", {}
    k = 0
    for e, tags, nodes in blocks:
        f = flip[k:k + len(tags)]
        k += len(tags)
        if f.any():
            nodes = nodes.copy()
            nodes[f] = nodes[f][:, _FLIP[etype]]
            gmsh.model.mesh.removeElements(2, e)
            gmsh.model.mesh.addElementsByType(e, etype, tags, nodes.ravel())
    edges = float(np.max(np.linalg.norm(x[tri] - x[tri[:, [1, 2, 0]]], axis=2)))
    return "", {"order": _TRI[etype], "closed": closed, "flipped": int(flip.sum()), "cells": len(tri),
                "h": edges, "points": {k: v.tolist() for k, v in named.items()},
                "vertices": x[np.unique(tri)]}


def _point_problem(points: dict | None, vertices: np.ndarray, h: float) -> str:
    for name, p in (points or {}).items():
        d = float(np.min(np.linalg.norm(vertices - np.asarray(p, dtype=float), axis=1)))
        if d > h:
            return f"mesh.points.{name}: {list(p)} is {d:.3g} from the mesh's nearest node; it must lie on the surface (within one cell, {h:.3g})"
    return ""


def _plain_error(path: Path, err: str) -> InputError:
    return InputError(_one_line(err if err.startswith("mesh.points") else
                                f"mesh.file: '{path}'{' ' if err.startswith('is ') else ': '}{err}"))


def _open_plain(gmsh, path: Path, points: dict | None) -> tuple[str, dict]:
    if not path.is_file():
        return "no such file", {}
    try:
        err, info = _plain_problem(gmsh, path)
    except Exception as exc:  # gmsh's or meshio's reader
        what = "gmsh surface mesh" if path.suffix == ".msh" else f"surface mesh (formats: {', '.join(MESH_FORMATS)})"
        return f"is not a readable {what} ({type(exc).__name__}: {_one_line(exc)})", {}
    return err or _point_problem(points, info["vertices"], info["h"]), info


def _check_plain(path: Path, comm: MPI.Comm, points: dict | None) -> None:
    err = ""
    if comm.rank == 0:
        with _gmsh_model("shellwave-check") as gmsh:
            err, _ = _open_plain(gmsh, path, points)
    err = comm.bcast(err, root=0)
    if err:
        raise _plain_error(path, err)


def read_plain(path: str | Path, comm: MPI.Comm = MPI.COMM_WORLD, points: dict | None = None) -> Surface:
    """A surface from a mesh file without shellwave's sidecar: a gmsh .msh (physical curves: the
    boundary edges; physical points: named points) or any triangle mesh meshio reads. Triangles
    are flipped where needed to make it consistently oriented and closed parts outward (logged).
    ``points``: named points (name -> [x, y, z]) moved to the nearest mesh node. Kind "file";
    params: the cells' ``order`` and largest edge ``size``."""
    path = Path(path)
    info, err = {}, ""
    if comm.rank == 0:
        with _gmsh_model("shellwave-plain") as gmsh:
            err, info = _open_plain(gmsh, path, points)
            info.pop("vertices", None)
            mesh, tags, edges = _to_dolfinx(gmsh.model, comm, not err, err, lambda e: _plain_error(path, e))
    else:
        mesh, tags, edges = _to_dolfinx(None, comm, True, "", lambda e: _plain_error(path, e))
    info = comm.bcast(info, root=0)
    if info["flipped"]:
        log.info("mesh.file: %s: flipped %d of %d triangles (consistent orientation%s)", path, info["flipped"],
                 info["cells"], ", outward" if info["closed"] else "")
    named = {k: np.asarray(v, dtype=np.float64) for k, v in info["points"].items()}
    named.update(_snap_points(mesh, points or {}, path))
    return Surface(mesh, "file", {"order": info["order"], "size": info["h"]}, named, info["closed"],
                   tags if edges else None, edges)


def _snap_points(mesh: dolfinx.mesh.Mesh, points: dict, path: Path) -> dict[str, np.ndarray]:
    """The scene's named points moved to the nearest geometry node (collective)."""
    out = {}
    x = mesh.geometry.x
    ncells = mesh.topology.index_map(2).size_local
    h = mesh.comm.allreduce(float(np.max(mesh.h(2, np.arange(ncells, dtype=np.int32)))) if ncells else 0.0, op=MPI.MAX)
    for name, p in points.items():
        p = np.asarray(p, dtype=np.float64)
        d = np.linalg.norm(x - p, axis=1) if len(x) else np.array([np.inf])
        i = int(np.argmin(d))
        best = mesh.comm.allreduce((float(d[i]), x[i].tolist() if len(x) else None), op=MPI.MIN)
        if best[0] > h:
            raise InputError(f"mesh.points.{name}: {p.tolist()} is {best[0]:.3g} from the mesh's nearest node; it must "
                             f"lie on the surface (within one cell, {h:.3g})")
        out[name] = np.asarray(best[1], dtype=np.float64)
    return out
