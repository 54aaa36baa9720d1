"""Exact geodesics on convex polyhedra by unfolding (shellwave.geometry.polyhedra): known
distances, metric properties, and an independent exact solver (pygeodesic) on jittered meshes."""

from __future__ import annotations

import time

import numpy as np
import pytest

from shellwave.geometry import polyhedra as ref

def _face_planes(V, F):
    """(normal, offset, polygon) per face, outward."""
    centre = V.mean(0)
    out = []
    for f in F:
        P = V[f]
        n = np.cross(P[1] - P[0], P[2] - P[0])
        n /= np.linalg.norm(n)
        if n @ (P[0] - centre) < 0:
            n = -n
        out.append((n, n @ P[0], P))
    return out


def _random_surface_points(V, F, m, rng):
    """Uniform random points on the polyhedron surface (fan triangles by area)."""
    tris = np.array([[V[f[0]], V[f[k]], V[f[k + 1]]] for f in F for k in range(1, len(f) - 1)])
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    k = rng.choice(len(tris), m, p=area / area.sum())
    r1, r2 = rng.random(m), rng.random(m)
    s = np.sqrt(r1)
    return ((1 - s)[:, None] * tris[k, 0] + (s * (1 - r2))[:, None] * tris[k, 1]
            + (s * r2)[:, None] * tris[k, 2])


def _jittered_mesh(V, F, levels, rng, jitter=0.15):
    """Triangle mesh of the polyhedron surface: fan triangles midpoint-subdivided
    `levels` times, merged, then every vertex moved randomly within its face (interior
    vertices) or along its edge (edge vertices), so the vertices are generic points."""
    tris = np.array([[V[f[0]], V[f[k]], V[f[k + 1]]] for f in F for k in range(1, len(f) - 1)])
    for _ in range(levels):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tris = np.concatenate([np.stack(t, 1) for t in
                               ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    pts = tris.reshape(-1, 3)
    key = np.round(pts / np.abs(pts).max() * 2**30).astype(np.int64)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    P = np.zeros((len(uniq), 3))
    P[inv] = pts
    T = inv.reshape(-1, 3).astype(np.int32)
    edge_len = np.min(np.linalg.norm(tris[:, 1] - tris[:, 0], axis=1))
    planes = _face_planes(V, F)
    for i, p in enumerate(P):
        normals = [n for n, d, _ in planes if abs(n @ p - d) < 1e-12]
        step = jitter * edge_len * (2 * rng.random(3) - 1)
        if len(normals) == 1:
            n = normals[0]
            P[i] = p + step - (step @ n) * n
        elif len(normals) == 2:
            e = np.cross(*normals)
            e /= np.linalg.norm(e)
            P[i] = p + (step @ e) * e
    return P, T


POLYS = {"cube": ref.cube_polyhedron(2.0), "prism": ref.prism_polyhedron(1.0, 3.0)}


def test_cube_known_distances():
    L = 1.7
    V, F = ref.cube_polyhedron(L)
    h = L / 2
    d = ref.polyhedron_geodesic(V, F, np.array([0, 0, h]),
                                np.array([[0, 0, -h], [h, 0, 0], [0, -h, 0], [0, 0, h]]))
    np.testing.assert_allclose(d, [2 * L, L, L, 0.0], rtol=0, atol=1e-14)
    d = ref.polyhedron_geodesic(V, F, np.array([h, h, h]), np.array([[-h, -h, -h], [-h, h, -h]]))
    np.testing.assert_allclose(d, [np.sqrt(5) * L, np.sqrt(2) * L], rtol=0, atol=1e-14)


def test_prism_known_distances():
    a, length = 1.0, 3.0
    V, F = ref.prism_polyhedron(a, length)
    np.testing.assert_allclose(np.linalg.norm(V[:, :2], axis=1), a / np.sqrt(3), rtol=1e-15)
    z = length / 2
    d = ref.polyhedron_geodesic(V, F, np.array([0, 0, z]), np.array([[0, 0, -z], V[0], V[3]]))
    # centroid to centroid straight over a side face; to the bottom apex: the top
    # triangle unfolded onto a side face (centroid a/(2 sqrt 3) above the top edge,
    # a/2 beside the corner); to the top apex: straight within the top face
    inr = a / (2 * np.sqrt(3))
    np.testing.assert_allclose(d, [length + 2 * inr, np.hypot(a / 2, length + inr),
                                   a / np.sqrt(3)], rtol=0, atol=1e-14)
    d = ref.polyhedron_geodesic(V, F, V[0], np.array([V[3], V[4], V[0]]))
    np.testing.assert_allclose(d, [length, np.hypot(length, a), 0.0], atol=1e-14)


@pytest.mark.parametrize("name", POLYS)
def test_geodesic_symmetry_and_triangle_inequality(name):
    V, F = POLYS[name]
    rng = np.random.default_rng(3)
    X = _random_surface_points(V, F, 16, rng)
    D = np.array([ref.polyhedron_geodesic(V, F, x, X) for x in X])
    assert np.max(np.abs(D - D.T)) < 1e-12
    assert np.max(np.abs(np.diag(D))) < 1e-12
    assert np.all(D[:, None, :] <= D[:, :, None] + D[None, :, :] + 1e-12)
    euclid = np.linalg.norm(X[:, None] - X[None], axis=2)
    assert np.all(D >= euclid - 1e-12)


@pytest.mark.parametrize("name", POLYS)
def test_geodesic_vs_pygeodesic(name):
    """Exact MMP (pygeodesic) on a triangulation of the same surface: the triangle
    mesh is flat on each face, so its geodesics are the polyhedron's."""
    pg = pytest.importorskip("pygeodesic.geodesic")
    V, F = POLYS[name]
    rng = np.random.default_rng(7)
    P, T = _jittered_mesh(V, F, 4, rng)
    # sources: random generic vertices, a polyhedron vertex (never jittered) and an
    # edge midpoint (a subdivision vertex, moved back to the exact midpoint)
    V_idx = int(np.argmin(np.linalg.norm(P - V[0], axis=1)))
    mid = 0.5 * (V[F[0][0]] + V[F[0][1]])
    M_idx = int(np.argmin(np.linalg.norm(P - mid, axis=1)))
    P[M_idx] = mid
    assert np.all(P[V_idx] == V[0])
    alg = pg.PyGeodesicAlgorithmExact(P, T)
    sources = list(rng.choice(len(P), 4, replace=False)) + [V_idx, M_idx]
    for s in sources:
        d_mmp, _ = alg.geodesicDistances(np.array([s], dtype=np.int32), None)
        d = ref.polyhedron_geodesic(V, F, P[s], P)
        assert np.max(np.abs(d - d_mmp)) < 1e-9, s        # measured ~5e-15


def test_geodesic_many_targets_fast():
    V, F = ref.cube_polyhedron(2.0)
    rng = np.random.default_rng(0)
    X = _random_surface_points(V, F, 50000, rng)
    t0 = time.perf_counter()
    d = ref.polyhedron_geodesic(V, F, np.array([0.3, -0.2, 1.0]), X)
    assert time.perf_counter() - t0 < 5.0
    assert np.all(np.isfinite(d)) and d.max() <= 4.1
