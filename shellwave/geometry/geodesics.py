"""Distance to the wave origin on the built-in surfaces (initial data, arrival checks).

sphere: great-circle distance R·angle; sharp cube/prism: exact geodesic distance by
unfolding (shellwave.geometry.polyhedra); anything else: the chord |x - p0|, which equals the
geodesic distance to second order for a narrow initial pulse.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from shellwave.errors import InputError


def origin_point(surface, origin) -> np.ndarray:
    if isinstance(origin, str):
        if origin not in surface.points:
            raise InputError(f"chemistry.origin: '{origin}' is not a named point of {surface.kind}; "
                             f"allowed: {', '.join(sorted(surface.points))} or [x, y, z]")
        return np.asarray(surface.points[origin], dtype=float)
    p = np.asarray(origin, dtype=float)
    _check_on_surface(surface.mesh, p)
    return p


def _check_on_surface(mesh, p: np.ndarray) -> None:
    """A point given as [x, y, z] must lie on the surface: off it, the initial pulse is the
    tail of a Gaussian (a point 4 R above a sphere started no wave at all)."""
    from mpi4py import MPI

    x = mesh.geometry.x
    comm = mesh.comm
    d = comm.allreduce(float(np.min(np.linalg.norm(x - p, axis=1))) if len(x) else np.inf, op=MPI.MIN)
    ncells = mesh.topology.index_map(2).size_local
    h = mesh.h(2, np.arange(ncells, dtype=np.int32))
    h = comm.allreduce(float(h.max()) if ncells else 0.0, op=MPI.MAX)
    if d > h:
        raise InputError(f"chemistry.origin: {p.tolist()} is {d:.3g} from the surface's nearest node; "
                         f"it must lie on the surface (within one element, {h:.3g})")


def polyhedron(surface):
    from shellwave.geometry import polyhedra

    p = surface.params
    if surface.kind == "cube":
        return polyhedra.cube_polyhedron(p["L"])
    if surface.kind == "prism":
        return polyhedra.prism_polyhedron(p["a"], p["length"])
    return None


def resolve_method(surface, method: str) -> str:
    sharp = surface.params.get("rounding", 0.0) == 0.0
    if method == "auto":
        if surface.kind == "sphere":
            return "polar"
        if surface.kind in ("cube", "prism") and sharp:
            return "geodesic"
        return "euclidean"
    if method == "polar" and surface.kind != "sphere":
        raise InputError(f"chemistry.distance: 'polar' needs a sphere, not {surface.kind}")
    if method == "geodesic" and not (surface.kind in ("cube", "prism", "sphere") and sharp):
        raise InputError(f"chemistry.distance: 'geodesic' is available on sphere and sharp cube/prism, not {surface.kind}")
    return method


def distance_function(surface, p0: np.ndarray, method: str = "auto") -> Callable[[np.ndarray], np.ndarray]:
    """s(x) for points x of shape (3, N), the form dolfinx's interpolate passes."""
    method = resolve_method(surface, method)
    p0 = np.asarray(p0, float)
    if method == "polar" or (method == "geodesic" and surface.kind == "sphere"):
        R = surface.params["R"]
        u0 = p0 / np.linalg.norm(p0)

        def polar(x):
            cosang = (u0 @ x) / np.linalg.norm(x, axis=0)
            return R * np.arccos(np.clip(cosang, -1.0, 1.0))
        return polar
    if method == "geodesic":
        from shellwave.geometry import polyhedra

        verts, faces = polyhedron(surface)

        def geodesic(x):
            return polyhedra.polyhedron_geodesic(verts, faces, p0, np.asarray(x).T)
        return geodesic
    return lambda x: np.linalg.norm(np.asarray(x) - p0[:, None], axis=0)
