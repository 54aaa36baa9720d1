"""Exact geodesic distance on convex polyhedra (the sharp cube and prism) by unfolding faces:
production geodesics for initial data and arrival references."""

from __future__ import annotations

import numpy as np



def cube_polyhedron(L: float) -> tuple[np.ndarray, list[list[int]]]:
    """Vertices and (outward, counter-clockwise) square faces of the cube [-L/2, L/2]^3."""
    h = 0.5 * L
    vertices = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    # index = 4*(x>0) + 2*(y>0) + (z>0)
    faces = [[0, 1, 3, 2], [4, 6, 7, 5],     # x = -h, x = +h
             [0, 4, 5, 1], [2, 3, 7, 6],     # y = -h, y = +h
             [0, 2, 6, 4], [1, 5, 7, 3]]     # z = -h, z = +h
    return vertices, faces


def prism_polyhedron(a: float, length: float) -> tuple[np.ndarray, list[list[int]]]:
    """Equilateral triangular prism: side a, axis z in [-length/2, length/2], triangle
    vertices at radius a/sqrt(3) and polar angles 90, 210, 330 degrees."""
    r = a / np.sqrt(3.0)
    tri = np.array([[0.0, r], [-0.5 * a, -0.5 * r], [0.5 * a, -0.5 * r]])   # exact cos/sin
    z = 0.5 * length
    vertices = np.vstack([np.column_stack([tri, np.full(3, -z)]),
                          np.column_stack([tri, np.full(3, z)])])
    faces = [[0, 2, 1], [3, 4, 5],                              # bottom, top
             [0, 1, 4, 3], [1, 2, 5, 4], [2, 0, 3, 5]]          # sides
    return vertices, faces


def polyhedron_data(vertices: np.ndarray, faces: list[list[int]]) -> dict:
    """Outward-oriented faces with per-edge frames and the edge adjacency.

    Faces are re-ordered counter-clockwise about their outward normal (the vertex
    mean is inside a convex polyhedron), so for edge k from vertex k to k+1 with unit
    direction u the in-plane normal m = n x u points into the face.
    """
    V = np.asarray(vertices, dtype=float)
    centre = V.mean(axis=0)
    out = {"V": V, "faces": [], "n": [], "edges": [], "nbr": []}
    edge_map: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for fi, face in enumerate(faces):
        idx = list(face)
        P = V[idx]
        n = np.zeros(3)
        for k in range(len(idx)):            # Newell's normal: robust for any polygon
            n += np.cross(P[k], P[(k + 1) % len(idx)])
        n /= np.linalg.norm(n)
        if np.dot(n, P.mean(axis=0) - centre) < 0:
            idx = idx[::-1]
            n = -n
        P = V[idx]
        edges = []
        for k in range(len(idx)):
            a, b = P[k], P[(k + 1) % len(idx)]
            u = (b - a) / np.linalg.norm(b - a)
            edges.append((a, b, u, np.cross(n, u)))
            key = (min(idx[k], idx[(k + 1) % len(idx)]), max(idx[k], idx[(k + 1) % len(idx)]))
            edge_map.setdefault(key, []).append((fi, k))
        out["faces"].append(idx)
        out["n"].append(n)
        out["edges"].append(edges)
    nbr = [[None] * len(f) for f in out["faces"]]
    for key, uses in edge_map.items():
        if len(uses) != 2:
            raise ValueError(f"edge {key} is shared by {len(uses)} faces; need a closed polyhedron")
        (f, k), (g, kg) = uses
        nbr[f][k] = (g, kg)
        nbr[g][kg] = (f, k)
    out["nbr"] = nbr
    out["scale"] = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    return out


def _on_face(poly: dict, fi: int, X: np.ndarray, tol: float) -> np.ndarray:
    """Mask of points X (m,3) lying on face fi (plane distance and edge half-planes)."""
    a0 = poly["edges"][fi][0][0]
    ok = np.abs((X - a0) @ poly["n"][fi]) <= tol
    for a, _, _, m in poly["edges"][fi]:
        ok &= (X - a) @ m >= -tol
    return ok


def _unfold(poly: dict, f: int, k: int, S: np.ndarray) -> np.ndarray:
    """Image of S (in the plane of face f) after unfolding across edge k of f into the
    plane of the neighbour: same position along the edge, same distance from it, on
    the far side from the neighbour's interior."""
    a, _, u, m = poly["edges"][f][k]
    g, kg = poly["nbr"][f][k]
    d = S - a
    return a + (d @ u) * u - (d @ m) * poly["edges"][g][kg][3]


def _cross_n(u: np.ndarray, v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(u x v) . n for 3-vectors u, v (rows allowed) -- a signed 2D cross product in the
    plane with normal n; written out because np.cross is slow for single vectors."""
    return ((u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]) * n[0]
            + (u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]) * n[1]
            + (u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]) * n[2])


def _wedge_interval(S: np.ndarray, P: np.ndarray, Q: np.ndarray, n: np.ndarray,
                    Y0: np.ndarray, Y1: np.ndarray) -> tuple[float, float] | None:
    """Parameter interval [lo, hi] of Y0 + tau (Y1 - Y0) inside the wedge from S
    spanned by P and Q (orientation-free), or None if it is (numerically) empty."""
    dP, dQ = P - S, Q - S
    if _cross_n(dP, dQ, n) < 0:
        dP, dQ = dQ, dP
    lo, hi = 0.0, 1.0
    for f0, f1 in ((_cross_n(dP, Y0 - S, n), _cross_n(dP, Y1 - S, n)),
                   (_cross_n(Y0 - S, dQ, n), _cross_n(Y1 - S, dQ, n))):
        if f0 < 0 and f1 < 0:
            return None
        if f0 < 0 or f1 < 0:
            root = f0 / (f0 - f1)
            if f0 < 0:
                lo = max(lo, root)
            else:
                hi = min(hi, root)
    return (lo, hi) if hi - lo > 1e-12 else None


def polyhedron_geodesic(vertices: np.ndarray, faces: list[list[int]], source: np.ndarray,
                        targets: np.ndarray) -> np.ndarray:
    """Exact geodesic (shortest surface-path) distances on a convex polyhedron.

    Shortest paths on a convex polyhedron cross each face at most once (faces are
    convex) and never pass through a vertex, so each is a straight segment in the
    unfolding along some sequence of distinct faces.  A depth-first search over such
    sequences carries the unfolded image S of the source in the plane of the current
    face plus the window [P, Q] on the edge it entered through: the straight line
    from S must pass through [P, Q], i.e. lie in the wedge S-P-Q.  Entering the next
    face through edge e narrows the window to e's part inside the wedge; empty
    windows are pruned, as are windows farther from S than the largest distance
    found so far.  Targets on the current face inside the wedge get the candidate
    |X - S| (every candidate is the length of a real surface path, so the minimum is
    the geodesic distance).  Points on an edge or at a vertex belong to several
    faces; all are used and the minimum taken.  Exact to round-off; vectorised over
    the targets of each face (so a whole mesh's nodes are cheap: docs/notes-runs.md).

    faces: planar convex polygons (vertex indices, any orientation) of a closed
    convex polyhedron; source (3,), targets (m,3) on the surface (1e-9 relative).
    """
    poly = polyhedron_data(vertices, faces)
    X = np.atleast_2d(np.asarray(targets, dtype=float))
    S0 = np.asarray(source, dtype=float)
    tol = 1e-9 * poly["scale"]
    nf = len(poly["faces"])
    on = [np.nonzero(_on_face(poly, f, X, tol))[0] for f in range(nf)]
    covered = np.zeros(len(X), dtype=bool)
    for idx in on:
        covered[idx] = True
    if not covered.all():
        raise ValueError(f"{np.count_nonzero(~covered)} targets are not on the surface")
    src_faces = [f for f in range(nf) if _on_face(poly, f, S0[None, :], tol)[0]]
    if not src_faces:
        raise ValueError("source is not on the surface")
    best = np.full(len(X), np.inf)
    Xf = [X[idx] for idx in on]

    def visit(g: int, S: np.ndarray, P: np.ndarray, Q: np.ndarray) -> None:
        idx = on[g]
        if idx.size == 0:
            return
        n = poly["n"][g]
        dP, dQ = P - S, Q - S
        if _cross_n(dP, dQ, n) < 0:
            dP, dQ = dQ, dP
        D = Xf[g] - S
        dist = np.sqrt(np.einsum("ij,ij->i", D, D))
        eps = 1e-12 * dist
        inside = ((_cross_n(dP, D, n) >= -eps * np.linalg.norm(dP))
                  & (_cross_n(D, dQ, n) >= -eps * np.linalg.norm(dQ)))
        sel = idx[inside]
        best[sel] = np.minimum(best[sel], dist[inside])

    for f0 in src_faces:
        idx = on[f0]
        best[idx] = np.minimum(best[idx], np.linalg.norm(Xf[f0] - S0, axis=1))
        stack = []
        for k, (a, b, _, m) in enumerate(poly["edges"][f0]):
            if np.dot(S0 - a, m) <= tol:       # source on this edge's line
                continue
            g, kg = poly["nbr"][f0][k]
            stack.append((g, kg, _unfold(poly, f0, k, S0), a, b, frozenset((f0, g))))
        while stack:
            g, kin, S, P, Q, seen = stack.pop()
            visit(g, S, P, Q)
            ub = best.max()
            for k, (a, b, _, _) in enumerate(poly["edges"][g]):
                if k == kin:
                    continue
                h, kh = poly["nbr"][g][k]
                if h in seen:
                    continue
                iv = _wedge_interval(S, P, Q, poly["n"][g], a, b)
                if iv is None:
                    continue
                P2, Q2 = a + iv[0] * (b - a), a + iv[1] * (b - a)
                if np.isfinite(ub) and _segment_distance(S, P2, Q2) > ub:
                    continue
                stack.append((h, kh, _unfold(poly, g, k, S), P2, Q2, seen | {h}))
    return best


def _segment_distance(S: np.ndarray, P: np.ndarray, Q: np.ndarray) -> float:
    """Euclidean distance from S to the segment PQ (lower bound for any path through it)."""
    d = Q - P
    tau = np.clip(np.dot(S - P, d) / max(np.dot(d, d), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(S - P - tau * d))
