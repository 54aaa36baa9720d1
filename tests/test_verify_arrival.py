"""Wave arrival on faceted shells: the verification cases at test level, and an origin exactly
on a cube vertex / edge (no NaN, arrival pattern with the symmetry of the cube that fixes the
origin; 2 ranks reproduce the serial numbers)."""

import numpy as np
import pytest
from mpi4py import MPI
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import cKDTree

import shellwave  # noqa: F401  (MPI before PETSc)
from shellwave.geometry import geodesics, meshes
from shellwave.verify import load_all
from shellwave.verify import arrival as A


SIGMA, H = 0.1, 0.03


@pytest.mark.parallel
@pytest.mark.parametrize("name", ["arrival-cube", "arrival-prism"])
def test_case_passes(name, comm):
    r = load_all()[name].run("test")
    print(r.name, r.error, r.tolerance, r.order, r.wall)
    assert r.passed, r
    assert comm.allgather(r.error) == [r.error] * comm.size      # identical on every rank
    for origin in A.ORIGINS:
        for run in r.details[origin]["runs"]:
            assert run["ray_check"] < 1e-12         # own ray search agrees with polyhedra.polyhedron_geodesic
            assert run["clean"] > 0.1 * run["window"]       # errors are measured on a sizeable region


@pytest.fixture(scope="module")
def cube():
    return meshes.build("cube", size=H, order=1)


def _run(surface, origin):
    p0 = geodesics.origin_point(surface, origin)
    t_end = (A.FAR * A._farthest(surface, p0) + 5 * SIGMA) / A.GAMMA
    return A.arrival_run(surface, origin, sigma=SIGMA, degree=1, scheme="leapfrog", dt=0.25 * H, t_end=t_end)


class _FaceInterpolant:
    """Piecewise-linear interpolant of nodal values, face by face of the polyhedron."""

    def __init__(self, surface, X, values):
        self.poly = A._Polyhedron(*geodesics.polyhedron(surface))
        self.f = []
        for face in range(len(self.poly.faces)):
            on = self.poly.on_face(face, X)
            self.f.append(LinearNDInterpolator(self._uv(face, X[on]), values[on]))

    def _uv(self, face, Y):
        a, _, u, m = self.poly.edges[face][0]
        return np.column_stack([(Y - a) @ u, (Y - a) @ m])

    def __call__(self, Y):
        home = self.poly.home(Y)
        out = np.full(len(Y), np.nan)
        for face, f in enumerate(self.f):
            sel = home == face
            out[sel] = f(self._uv(face, Y[sel]))
        return out


@pytest.mark.parametrize("origin", ["vertex", "edge_midpoint"])
def test_origin_on_a_vertex_or_edge_gives_the_symmetric_pattern(cube, origin, comm):
    r = _run(cube, origin)
    X, T, p0 = r["X"], r["peak"], r["p0"]
    assert np.isfinite(r["c_max_final"]) and not np.isnan(T).any()
    i0 = int(np.argmin(np.linalg.norm(X - p0, axis=1)))
    assert np.linalg.norm(X[i0] - p0) < 1e-12 and T[i0] == 0.0       # a node sits on the origin
    geo = A.reference_geometry(cube, p0, X, SIGMA)                     # deterministic: same on every rank
    d = geo["d"]
    win = (d >= A.D_MIN * SIGMA) & (d <= A.FAR * d.max())
    assert np.all(np.isfinite(T[win]))
    clean = win & (geo["second"] >= A.MARGIN * SIGMA) & (geo["delay"] >= A.MARGIN * SIGMA)
    interp = _FaceInterpolant(cube, X, T)
    fixing, breaking = [], []
    for Q in A._symmetries("cube"):
        if np.allclose(Q, np.eye(3)):
            continue
        other = interp(X[clean] @ Q.T)
        seen = np.isfinite(other)      # images outside the run's window were not reached
        assert np.count_nonzero(seen) > 0.5 * np.count_nonzero(clean)
        defect = float(np.max(np.abs(other[seen] - T[clean][seen])))
        (fixing if np.linalg.norm(Q @ p0 - p0) < 1e-12 else breaking).append(defect)
    # vertex: the 5 non-trivial permutations of (x, y, z); edge (0, L/2, L/2): x -> -x, y <-> z and both
    print(origin, "fixing", np.round(np.array(fixing) / SIGMA, 4), "breaking min", min(breaking) / SIGMA)
    assert len(fixing) == {"vertex": 5, "edge_midpoint": 3}[origin]
    # measured ≤ 0.009 σ at H = 0.03 (the mesh is not symmetric, plus interpolation); the pattern
    # itself is far from symmetric under the symmetries that move the origin (measured ≥ 8.8 σ)
    assert max(fixing) < 0.02 * SIGMA, fixing
    assert min(breaking) > 1.0 * SIGMA, breaking
    # Nodes that the mesh maps exactly onto nodes (gmsh's cube mesh has some of these symmetries),
    # over the whole window: where pulses merge the peak time jumps, and O(h) mesh asymmetry moves
    # the jump by a node (measured at H = 0.03: 0.17 % (vertex) and 0.22 % (edge) of the pairs
    # differ by more than 0.02 σ, by up to 1.6 σ).
    tree, diffs = cKDTree(X), []
    for Q in A._symmetries("cube"):
        if np.linalg.norm(Q @ p0 - p0) < 1e-12 and not np.allclose(Q, np.eye(3)):
            dist, j = tree.query(X[win] @ Q.T)
            same = (dist < 1e-12) & np.isfinite(T[j])
            diffs.append(np.abs(T[j[same]] - T[win][same]))
    diffs = np.concatenate(diffs)
    print(origin, diffs.size, np.mean(diffs > 0.02 * SIGMA), np.sort(diffs)[-5:] / SIGMA)
    assert diffs.size > 1000 and np.mean(diffs > 0.02 * SIGMA) < 0.01
    if comm.size > 1:            # the same run on one rank gives the same arrival times
        serial = meshes.build("cube", size=H, order=1, comm=MPI.COMM_SELF)
        rs = _run(serial, origin)
        dist, j = cKDTree(rs["X"]).query(X)
        assert np.max(dist) < 1e-12
        both = np.isfinite(T)
        assert np.array_equal(both, np.isfinite(rs["peak"][j]))
        assert np.max(np.abs(T[both] - rs["peak"][j][both])) < 1e-9
