"""Wave arrival on the sharp cube and prism against the exact geodesic distance (docs/model.md §3, §4).

A telegraph pulse (γ = 1, α = 0.001) is launched from a named point p0 (face centre, edge
midpoint, vertex) with docs/model.md's outgoing data c = exp(-s²/2σ²), c_t = -γ ∂_s c, s the exact
geodesic distance (unfolding); every node records the time of its first local maximum of c
above 0.02 (diagnostics.ArrivalTimes, parabolic interpolation). The Eikonal prediction is
T = d(p0, x)/γ. Cases "arrival-cube" and "arrival-prism" (L = 1: cube side, prism a = length = 1).

What the peak time of a finite-width outgoing pulse is (the exact relation)
---------------------------------------------------------------------------
On a flat surface the solution is radial and given exactly by a Hankel transform
(:func:`_offset_table`). Its peak at distance d is at

    T_ref(d) = (d + σ τ(d/σ)) / γ,   τ(2) = -0.325, τ(4) = -0.303, τ(8) = -0.289,
                                     τ(16) = -0.281, τ(48) = -0.275, τ(∞) = κ = -0.272,

τ(ρ) ≈ κ - 0.14/ρ for large ρ. So the peak is EARLY by 0.27–0.33 σ/γ: the geometric spreading
term O(σ²/d) is there (-0.14 σ²/d), but the leading shift is a constant -0.27 σ, because the
data are outgoing in the 1D sense (c_t = -γ ∂_s c), not exactly for the 2D wave operator (the
far-field profile, the limit of √r c as r → ∞ at fixed r - γt, peaks 0.272 σ ahead of the
ring r = γt). Hence |T_peak - d/γ| → 0 only linearly in σ, with a known constant.
Damping (c = e^{-αt/2} × undamped + O(α²)) moves the peak by about -α σ²/(2γ²), under 5e-5 σ
for σ <= 0.1: neglected.

Calibration on the sphere: the exact Legendre solution (references.telegraph_sphere) peaks
at τ plus a small curvature correction that vanishes on flat facets (docs/notes-verification.md),
which confirms τ with independent code (Legendre series vs Hankel integral) and the peak picking.

On the cube and the prism every facet is flat and the vertices are cone points. A radial
solution about a cone apex obeys the flat radial equation, and an edge unfolds flat, so T_ref
holds from all three origins. At a node x it holds exactly (up to e^{-M²/2} Gaussian tails)
as long as x sees ONE arrival: the second ray (second-shortest straight unfolding,
:func:`ray_arrivals`) and the earliest wave diffracted by a vertex v (arriving after
d(p0,v) + d(v,x), :func:`diffraction_delay`) both come at least M σ later (M = MARGIN = 4).
Where they come sooner, pulses merge and the first maximum is the merged one, late by a few σ
near the cut locus and in the refocusing region around the farthest point — a property of the
peak-time measure, not a solver error.

Errors (all in time units L/γ; nodes with D_MIN σm <= d <= FAR·max d form the "window", those
of it with both delays >= MARGIN σm are "clean"; σm = the largest σ of the sequence, so every run
of a sequence is measured on the same region of the surface):
  ref   max over clean nodes |T_h - T_ref(d)|  — the solver's error (the case's ``error``);
  eik   max over clean nodes |T_h - d/γ|       — the distance of the computed front from the
        geodesic front: ≈ 0.28 σ + ref, i.e. convergence of the wavefront to the Eikonal front
        at order 1 in σ (the case's ``order``: min over origins of the orders of eik and ref);
  *_window (all reached window nodes, merged peaks included), RMS and mean values, sizes of
  the sets, the weakest first peak on clean nodes: in ``details``.
The case also cross-checks its own ray search against polyhedra.polyhedron_geodesic
(``ray_check``: agreement to round-off is expected; > 1e-9 fails the case).

Discretisation: P1 Lagrange, lumped mass, leapfrog (the cheapest, see the sweep), order-1
geometry (exact on flat facets), dt = h/4; σ and h decrease together with h ∝ σ^1.5, so that the
O(d (h/σ)²) dispersion error of the arrival shrinks like σ too (with h ∝ σ it would stay
constant). Levels: test σ = 0.1, 0.07 (h = σ/4 at σ = 0.1), full σ = 0.1, 0.07, 0.05 (h = σ/6 at
σ = 0.1, 0.0059 at σ = 0.05, 2e5 nodes).

The errors, orders and wall times of both levels are in docs/notes-verification.md: the
solver's error stays a small fixed fraction of σ along the sequence (P1-leapfrog dispersion,
d (h/σ)² ∝ σ), the computed front is 0.28 σ ahead of the geodesic front as τ says, and both
vanish linearly as σ, h -> 0.

Refocusing ("full" only, every σ): geodesic polar coordinates (r, φ) about the antipode — the
farthest point among those fixed by the symmetries of the body that fix p0 (cube: -p0;
prism face centre: the opposite vertical edge's midpoint; prism edge midpoint and vertex: a
point of the mirror plane x = 0, on the bottom triangle resp. the side face y = -a/(2√3)) — with
φ the direction of the shortest path at the antipode (unfolded, a cone angle rescaled to 2π,
:func:`geodesic_polar`). On rings r = ¼, ½, ¾ of 0.8 × (distance to the nearest other vertex),
width ±0.1 of that, the arrival is fitted by Σ a_m cos mφ + b_m sin mφ (m <= 6) and
|c_m| = √(a_m² + b_m²) recorded (details[origin]["refocusing"]["sigma=…"]["rings"]) for the
peak time, the threshold-crossing time and the exact Eikonal d/γ (the σ → 0 limit).

The dominant modes are the 3-fold and 5-fold imprints of docs/model.md Fig. 2 (table in
docs/notes-verification.md). The peak time does NOT reproduce them near the antipode: there
several rays arrive within a few σ and the merged maximum is late over whole angular sectors,
so its modes are off by factors that do not shrink with σ. The first threshold crossing is not
delayed by later rays and its modes approach the Eikonal ones as σ decreases. Issue 4: use the
Eikonal or the crossing modes.

Sweep (cube, vertex origin, σ = 0.1 fixed): P1 leapfrog, P1 CN, P2 CN over h with dt = h/4;
error = ref on clean nodes, wall = time stepping only (results in docs/notes-verification.md).
P1 leapfrog reaches a given error fastest; P1 CN is early by a nearly d-independent amount that
shrinks only slowly with h (a spatial effect of the consistent-mass P1 operator). Hence the
cases use P1 leapfrog.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
import scipy.interpolate
import scipy.special
from mpi4py import MPI

from shellwave.geometry import geodesics, meshes, polyhedra
from shellwave.driver.shape import angular_modes
from shellwave.solvers.chemistry import SurfaceChemistry
from shellwave.physics.reaction_diffusion import Telegraph, gaussian_pulse
from shellwave.driver.diagnostics import ArrivalTimes, gather_nodal
from shellwave.verify import CaseResult, Sample, case, observed_order

GAMMA, ALPHA = 1.0, 0.001
THRESHOLD = 0.02      # ArrivalTimes threshold (C0 = 1); far below every first peak on clean nodes
MARGIN = 4.0          # clean nodes: second ray / diffracted wave >= MARGIN*sigma behind the first
D_MIN = 3.0           # window starts at d = D_MIN σ (the origin's neighbourhood is left out)
FAR = 0.8             # ... and ends at FAR times the largest distance (refocusing region)


# --------------------------------------------------------------------------- exact 2D relation

@functools.lru_cache(maxsize=1)
def _offset_table() -> scipy.interpolate.CubicSpline:
    """τ(ρ) on a grid of ρ = d/σ in [1.5, 400], as a cubic spline in log ρ (see :func:`peak_offset`).

    Units σ = γ = 1. c(ρ, t) = ∫ k J0(kρ) [A(k) cos kt + B(k) sin(kt)/k] dk with the Hankel
    transforms A = e^{-k²/2} of c(., 0) and B = √(π/2) ₁F₁(3/2; 1; -k²/2) of c_t(., 0) = s e^{-s²/2};
    the peak solves c_t(ρ, t) = 0 (Newton, c_tt < 0 checked). Trapezoid rule on k ∈ [0, 100],
    dk = 0.002: τ agrees with k ∈ [0, 300], dk = 0.0005 to 2e-5 (B decays only like k⁻³).
    """
    dk, kmax = 0.002, 100.0
    k = np.arange(0.0, kmax + 0.5 * dk, dk)
    w = np.full(k.size, dk)
    w[0] = w[-1] = 0.5 * dk
    A = np.exp(-0.5 * k**2)
    B = math.sqrt(math.pi / 2) * scipy.special.hyp1f1(1.5, 1.0, -0.5 * k**2)
    rhos = np.geomspace(1.5, 400.0, 64)
    J = (w * k)[None, :] * scipy.special.j0(np.outer(rhos, k))
    t = rhos - 0.272 - 0.14 / rhos
    for _ in range(20):
        s, c = np.sin(np.outer(t, k)), np.cos(np.outer(t, k))
        f1 = np.sum(J * (-A * k * s + B * c), axis=1)           # c_t(ρ, t)
        f2 = np.sum(J * (-A * k * k * c - B * k * s), axis=1)   # c_tt(ρ, t)
        step = f1 / f2
        t = t - step
        if np.max(np.abs(step)) < 1e-11:
            break
    if not (np.all(f2 < 0) and np.max(np.abs(step)) < 1e-9):
        raise RuntimeError("peak_offset: Newton did not converge to a maximum")
    return scipy.interpolate.CubicSpline(np.log(rhos), t - rhos)


def peak_offset(rho) -> np.ndarray:
    """τ(ρ): the peak of the flat 2D outgoing pulse at distance d = ρσ is at t = (d + στ(ρ))/γ."""
    rho = np.asarray(rho, dtype=float)
    return _offset_table()(np.log(np.clip(rho, 1.5, 400.0)))


def reference_peak_time(d, sigma: float, gamma: float = GAMMA) -> np.ndarray:
    d = np.asarray(d, dtype=float)
    return (d + sigma * peak_offset(d / sigma)) / gamma


# --------------------------------------------------------------------------- ray geometry

class _Polyhedron:
    """Convex polyhedron: faces ordered counter-clockwise about the outward normal, per-edge
    frames (a, b, u = edge direction, m = n x u pointing into the face), edge neighbours."""

    def __init__(self, vertices, faces):
        # same oriented faces, edge frames and adjacency as the unfolding reference
        d = polyhedra.polyhedron_data(vertices, faces)
        V = d["V"]
        self.V, self.faces, self.n, self.edges, self.nbr = V, d["faces"], d["n"], d["edges"], d["nbr"]
        self.scale = float(np.ptp(V, axis=0).max())
        self.tol = 1e-9 * self.scale

    def on_face(self, f: int, Y: np.ndarray) -> np.ndarray:
        ok = np.abs((Y - self.edges[f][0][0]) @ self.n[f]) <= self.tol
        for a, _, _, m in self.edges[f]:
            ok &= (Y - a) @ m >= -self.tol
        return ok

    def home(self, X: np.ndarray) -> np.ndarray:
        """One face per point (the first containing it)."""
        home = np.full(len(X), -1)
        for f in range(len(self.faces)):
            home[(home < 0) & self.on_face(f, X)] = f
        if np.any(home < 0):
            raise ValueError(f"{np.count_nonzero(home < 0)} points are not on the surface")
        return home

    def rays(self, source: np.ndarray, X: np.ndarray, cap: float, offer) -> None:
        """All rays (straight lines in an unfolding) of length <= cap from ``source`` to the
        points X, by depth-first search over face sequences carrying the source image S in
        the current face's plane, the window [P, Q] the ray must pass through, and the
        affine back-map (A, b) from the current plane to the start face's plane. Faces may be
        revisited (non-shortest rays can wrap around). Calls offer(idx, dist, S, A, b, f0)
        for the points idx of each visited face reached inside the window."""
        S0 = np.asarray(source, float)
        home = self.home(X)
        members = [np.nonzero(home == f)[0] for f in range(len(self.faces))]
        stack = []
        for f0 in range(len(self.faces)):
            if not self.on_face(f0, S0[None])[0]:
                continue
            idx = members[f0]
            r = np.linalg.norm(X[idx] - S0, axis=1)
            offer(idx[r <= cap], r[r <= cap], S0, np.eye(3), np.zeros(3), f0)
            for k, (a, b, _, m) in enumerate(self.edges[f0]):
                if (S0 - a) @ m > self.tol:                  # not an edge through the source
                    g, kg = self.nbr[f0][k]
                    A, c = self._fold_back(f0, k)
                    stack.append((g, kg, self._unfold(f0, k, S0), a, b, A, c, f0))
        while stack:
            g, kin, S, P, Q, A, c, f0 = stack.pop()
            idx = members[g]
            n = self.n[g]
            dP, dQ = self._oriented(S, P, Q, n)
            if idx.size:
                D = X[idx] - S
                r = np.linalg.norm(D, axis=1)
                eps = 1e-12 * r
                inside = ((np.cross(dP, D) @ n >= -eps * np.linalg.norm(dP))
                          & (np.cross(D, dQ) @ n >= -eps * np.linalg.norm(dQ)) & (r <= cap))
                if inside.any():
                    offer(idx[inside], r[inside], S, A, c, f0)
            for k, (a, b, _, _) in enumerate(self.edges[g]):
                if k == kin:
                    continue
                iv = self._interval(S, dP, dQ, n, a, b)
                if iv is None:
                    continue
                P2, Q2 = a + iv[0] * (b - a), a + iv[1] * (b - a)
                if _segment_distance(S, P2, Q2) <= cap:
                    h, kh = self.nbr[g][k]
                    Ak, ck = self._fold_back(g, k)
                    stack.append((h, kh, self._unfold(g, k, S), P2, Q2, A @ Ak, A @ ck + c, f0))

    def _unfold(self, f, k, S):
        """Image in the neighbour's plane of S (in the plane of f) unfolded across edge k."""
        a, _, u, m = self.edges[f][k]
        g, kg = self.nbr[f][k]
        d = S - a
        return a + (d @ u) * u - (d @ m) * self.edges[g][kg][3]

    def _fold_back(self, f, k):
        """Affine map (A, c), y = A x + c, from the neighbour's plane back to the plane of f."""
        a, _, u, m = self.edges[f][k]
        g, kg = self.nbr[f][k]
        A = np.outer(u, u) - np.outer(m, self.edges[g][kg][3])
        return A, a - A @ a

    @staticmethod
    def _oriented(S, P, Q, n):
        dP, dQ = P - S, Q - S
        return (dQ, dP) if np.cross(dP, dQ) @ n < 0 else (dP, dQ)

    @staticmethod
    def _interval(S, dP, dQ, n, Y0, Y1):
        """Parameters [lo, hi] of Y0 + τ(Y1 - Y0) inside the wedge S + {dP, dQ}, or None."""
        lo, hi = 0.0, 1.0
        for f0, f1 in ((np.cross(dP, Y0 - S) @ n, np.cross(dP, Y1 - S) @ n),
                       (np.cross(Y0 - S, dQ) @ n, np.cross(Y1 - S, dQ) @ n)):
            if f0 < 0 and f1 < 0:
                return None
            if f0 < 0 or f1 < 0:
                r = f0 / (f0 - f1)
                lo, hi = (max(lo, r), hi) if f0 < 0 else (lo, min(hi, r))
        return (lo, hi) if hi - lo > 1e-12 else None

    def corner(self, p: np.ndarray):
        """The faces around the point p in cyclic order with the angle each spans at p:
        [(face, start direction, sector angle)], and the total (cone) angle at p."""
        sectors = []
        for f in range(len(self.faces)):
            if not self.on_face(f, p[None])[0]:
                continue
            P = self.V[self.faces[f]]
            k = next((i for i in range(len(P)) if np.linalg.norm(P[i] - p) <= self.tol), None)
            if k is not None:                       # p is a vertex of f
                s, e = P[(k + 1) % len(P)] - p, P[k - 1] - p
            else:
                k = next((i for i, (a, _, _, m) in enumerate(self.edges[f]) if abs((p - a) @ m) <= self.tol), None)
                if k is None:                       # interior point: the whole plane
                    return [(f, self.edges[f][0][2], 2 * math.pi)], 2 * math.pi
                s, e = self.edges[f][k][2], -self.edges[f][k][2]
            s, e = s / np.linalg.norm(s), e / np.linalg.norm(e)
            sectors.append((f, s, e, _angle(s, e, self.n[f])))
        ordered = [sectors.pop(0)]
        while sectors:
            j = next(i for i, q in enumerate(sectors) if np.linalg.norm(q[1] - ordered[-1][2]) < 1e-9)
            ordered.append(sectors.pop(j))
        return [(f, s, ang) for f, s, _, ang in ordered], sum(q[3] for q in ordered)


def _angle(s, w, n):
    """Counter-clockwise angle (about n) from s to w, in [0, 2π)."""
    a = math.atan2(float(np.cross(s, w) @ n), float(s @ w))
    return a if a >= 0 else a + 2 * math.pi


def _segment_distance(S, P, Q) -> float:
    d = Q - P
    t = np.clip((S - P) @ d / max(d @ d, 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(S - P - t * d))


def ray_arrivals(vertices, faces, source, targets, length_cap: float) -> tuple[np.ndarray, np.ndarray]:
    """Lengths d1 <= d2 of the two shortest distinct rays (straight lines in an unfolding) from
    ``source`` to each target on a convex polyhedron; inf where none is <= ``length_cap``.

    Every ray is a locally shortest surface path, i.e. a geometric-optics arrival of the wave;
    d1 is the geodesic distance (the case checks it against polyhedra.polyhedron_geodesic).
    Distinct rays are distinct source images in the plane of the target's (first) face.
    """
    poly = _Polyhedron(vertices, faces)
    X = np.atleast_2d(np.asarray(targets, float))
    d1, d2 = np.full(len(X), np.inf), np.full(len(X), np.inf)
    S1 = np.full((len(X), 3), np.nan)

    def offer(idx, dist, S, A, c, f0):
        same = np.linalg.norm(S1[idx] - S, axis=1) <= 1e-7 * poly.scale
        better = ~same & (dist < d1[idx])
        second = ~same & ~better & (dist < d2[idx])
        i = idx[better]
        d2[i], d1[i], S1[i] = d1[i], dist[better], S
        d2[idx[second]] = dist[second]
        d1[idx[same]] = np.minimum(d1[idx[same]], dist[same])

    poly.rays(source, X, length_cap, offer)
    return d1, d2


def geodesic_polar(vertices, faces, centre, targets, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Geodesic polar coordinates (r, φ) around ``centre`` of the targets with r <= radius
    (NaN beyond): r the geodesic distance, φ the direction of the shortest path at the
    centre, measured around the centre's cone angle Θ (2π off vertices) and rescaled to
    [0, 2π). Exact by unfolding while the disc contains no other polyhedron vertex."""
    poly = _Polyhedron(vertices, faces)
    X = np.atleast_2d(np.asarray(targets, float))
    p = np.asarray(centre, float)
    sectors, cone = poly.corner(p)
    offset, o = {}, 0.0
    for f, s, ang in sectors:
        offset[f] = (o, s)
        o += ang
    r = np.full(len(X), np.inf)
    phi = np.full(len(X), np.nan)

    def offer(idx, dist, S, A, c, f0):
        better = dist < r[idx]
        i = idx[better]
        if not i.size:
            return
        r[i] = dist[better]
        o0, s = offset[f0]
        W = X[i] @ A.T + c - p                       # first leg of the ray, in the start face
        n = poly.n[f0]
        ang = np.arctan2(np.cross(s, W) @ n, W @ s)
        ang = np.where(ang < -1e-12, ang + 2 * math.pi, np.maximum(ang, 0.0))
        phi[i] = (o0 + ang) * (2 * math.pi / cone)

    poly.rays(p, X, radius, offer)
    far = ~np.isfinite(r)
    r[far] = np.nan
    return r, phi


def diffraction_delay(vertices, faces, source, targets, d1) -> np.ndarray:
    """min over polyhedron vertices v != source of d(p0, v) + d(v, x) - d(p0, x) >= 0: how far
    (in length) behind the first arrival the earliest wave diffracted by a vertex comes."""
    V = np.asarray(vertices, float)
    p0 = np.asarray(source, float)
    dv = polyhedra.polyhedron_geodesic(V, faces, p0, V)
    out = np.full(len(targets), np.inf)
    for v, d0v in zip(V, dv):
        if np.linalg.norm(v - p0) < 1e-9:
            continue
        out = np.minimum(out, d0v + polyhedra.polyhedron_geodesic(V, faces, v, targets) - d1)
    return out


# --------------------------------------------------------------------------- FE run

def arrival_run(surface, origin: str, *, sigma: float, degree: int, scheme: str, dt: float, t_end: float,
                threshold: float = THRESHOLD) -> dict:
    """Outgoing Gaussian from the named point ``origin``; per-node peak arrival, gathered on every rank."""
    mesh = surface.mesh
    comm = mesh.comm
    p0 = geodesics.origin_point(surface, origin)
    dist = _memo(geodesics.distance_function(surface, p0, "geodesic"))
    chem = SurfaceChemistry(mesh, Telegraph(gamma=GAMMA, alpha=ALPHA), dt=dt, degree=degree, scheme=scheme,
                            prefix=f"arr{degree}{scheme}_")
    c0, v0 = gaussian_pulse(dist, sigma=sigma, gamma=GAMMA)
    chem.set_initial(c0, v0)
    arr = ArrivalTimes(chem.V, threshold)
    arr.update(chem.t, chem.c.x.array)
    nsteps = int(math.ceil(t_end / dt - 1e-9))
    wall = 0.0
    for _ in range(nsteps):
        t0 = time.perf_counter()
        chem.step()
        wall += time.perf_counter() - t0
        arr.update(chem.t, chem.c.x.array)
    X, peak, crossing, peak_value = gather_nodal(chem.V, arr.peak, arr.crossing, arr.peak_value)
    c = chem.c.x.array
    local = (float(np.max(np.abs(c))) if np.all(np.isfinite(c)) else math.inf) if c.size else 0.0
    return {"X": X, "peak": peak, "crossing": crossing, "peak_value": peak_value, "p0": p0,
            "dofs": chem.num_dofs, "steps": nsteps, "h": _mean_h(mesh),
            "c_max_final": comm.allreduce(local, op=MPI.MAX),       # inf: the solution blew up / NaN
            "wall": comm.allreduce(wall, op=MPI.MAX)}


def _memo(f):
    """f(x) remembered for the last x: c0 and v0 are interpolated at the same points."""
    last = {}

    def g(x):
        if "x" not in last or last["x"].shape != x.shape or not np.array_equal(last["x"], x):
            last["x"], last["y"] = np.array(x, copy=True), f(x)
        return last["y"]
    return g


def _mean_h(mesh) -> float:
    n = mesh.topology.index_map(2).size_local
    hs = mesh.h(2, np.arange(n, dtype=np.int32))
    return mesh.comm.allreduce(float(hs.sum())) / mesh.comm.allreduce(n)


# --------------------------------------------------------------------------- analysis

def _symmetries(kind: str) -> list[np.ndarray]:
    """Orthogonal symmetries of the sharp cube (48 signed permutations) or prism (D3h, 12)."""
    import itertools
    if kind == "cube":
        out = []
        for perm in itertools.permutations(range(3)):
            for signs in itertools.product((1.0, -1.0), repeat=3):
                Q = np.zeros((3, 3))
                Q[range(3), perm] = signs
                out.append(Q)
        return out
    out = []
    for k in range(3):
        c, s = math.cos(2 * math.pi * k / 3), math.sin(2 * math.pi * k / 3)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        for mx in (1.0, -1.0):
            for mz in (1.0, -1.0):
                out.append(Rz @ np.diag([mx, 1.0, mz]))
    return out


def _surface_point(poly: _Polyhedron, w: np.ndarray) -> np.ndarray:
    """Where the ray from the body centre (the origin) in direction w leaves the polyhedron."""
    t = min((poly.n[f] @ poly.edges[f][0][0]) / (poly.n[f] @ w) for f in range(len(poly.faces))
            if poly.n[f] @ w > 1e-12)
    return t * w


def antipode(surface, p0: np.ndarray) -> np.ndarray:
    """Where the wave from p0 refocuses: the farthest point (exact geodesic) among the points
    fixed by every symmetry of the body that fixes p0 (a line: two points; a plane: the
    section polygon, searched). Cube: -p0 for the three named origins."""
    verts, faces = geodesics.polyhedron(surface)
    poly = _Polyhedron(verts, faces)
    stab = [Q for Q in _symmetries(surface.kind) if np.linalg.norm(Q @ p0 - p0) < 1e-9]
    _, sv, vt = np.linalg.svd(np.vstack([Q - np.eye(3) for Q in stab]))
    basis = vt[np.sum(sv > 1e-9):]          # null space of all (Q - I): the fixed directions
    if len(basis) == 1:
        cand = np.array([_surface_point(poly, basis[0]), _surface_point(poly, -basis[0])])
    elif len(basis) == 2:
        phi = np.linspace(0, 2 * math.pi, 4001)[:-1]
        cand = np.array([_surface_point(poly, math.cos(a) * basis[0] + math.sin(a) * basis[1]) for a in phi])
    else:
        raise ValueError("antipode: origin without symmetry")
    d = polyhedra.polyhedron_geodesic(verts, faces, p0, cand)
    i = int(np.argmax(d))
    if len(basis) == 2:                     # refine the maximum along the section
        import scipy.optimize
        a0 = phi[i]
        f = lambda a: -polyhedra.polyhedron_geodesic(  # noqa: E731
            verts, faces, p0, _surface_point(poly, math.cos(a) * basis[0] + math.sin(a) * basis[1])[None])[0]
        res = scipy.optimize.minimize_scalar(f, bounds=(a0 - 2 * math.pi / 4000, a0 + 2 * math.pi / 4000),
                                             method="bounded", options={"xatol": 1e-10})
        return _surface_point(poly, math.cos(res.x) * basis[0] + math.sin(res.x) * basis[1])
    return cand[i]


def refocusing_modes(surface, p0, X, fields: dict, d, *, mmax: int = 6) -> dict:
    """Angular Fourier modes |c_m|, m = 1..mmax (time units), on geodesic rings around the
    antipode, of each arrival field in ``fields`` and of the Eikonal d/γ."""
    verts, faces = geodesics.polyhedron(surface)
    xs = antipode(surface, p0)
    others = [v for v in np.asarray(verts) if np.linalg.norm(v - xs) > 1e-9]
    near = float(np.min(polyhedra.polyhedron_geodesic(verts, faces, xs, np.array(others))))
    rmax = 0.8 * near
    r, phi = geodesic_polar(verts, faces, xs, X, rmax)
    rings = []
    for frac in (0.25, 0.5, 0.75):
        sel = np.abs(r - frac * rmax) <= 0.1 * rmax
        for T in fields.values():
            sel &= np.isfinite(T)
        if np.count_nonzero(sel) < 4 * mmax:
            continue
        ring = {"radius": frac * rmax, "nodes": int(np.count_nonzero(sel))}
        for name, T in {**fields, "eikonal": d / GAMMA}.items():
            c = angular_modes(phi[sel], T[sel], mmax)
            ring[name] = {"mean": float(c[0]), "modes": c[1:].tolist(), "dominant": int(np.argmax(c[1:]) + 1)}
        rings.append(ring)
    return {"antipode": xs.tolist(), "d_antipode": float(polyhedra.polyhedron_geodesic(verts, faces, p0, xs[None])[0]),
            "cone_angle": _Polyhedron(verts, faces).corner(xs)[1], "rings": rings}


def reference_geometry(surface, p0, X, sigma: float) -> dict:
    """Exact distances, second ray and diffraction delay at the nodes X (rank-0 work, broadcast)."""
    verts, faces = geodesics.polyhedron(surface)
    d = polyhedra.polyhedron_geodesic(verts, faces, p0, X)
    d1, d2 = ray_arrivals(verts, faces, p0, X, float(d.max()) + 2 * MARGIN * sigma)
    delay = diffraction_delay(verts, faces, p0, X, d)
    return {"d": d, "second": d2 - d, "delay": delay, "ray_check": float(np.max(np.abs(d1 - d)))}


def arrival_errors(T, geo: dict, sigma: float, *, mask_sigma: float | None = None,
                   peak_value: np.ndarray | None = None) -> dict:
    """Peak arrival T against the Eikonal d/γ and against the exact finite-σ relation.

    Window: D_MIN σm <= d <= FAR d_far (origin neighbourhood and refocusing region out);
    clean: the part of the window where the second ray and every vertex-diffracted wave
    arrive >= MARGIN σm after the first. σm = ``mask_sigma`` (default σ): a refinement
    sequence uses its largest σ so that all its runs are measured on the same region.
    """
    sm = sigma if mask_sigma is None else mask_sigma
    d = geo["d"]
    d_far = float(d.max())
    win = (d >= D_MIN * sm) & (d <= FAR * d_far)
    clean = win & (geo["second"] >= MARGIN * sm) & (geo["delay"] >= MARGIN * sm)
    reached = np.isfinite(T)
    out = {"nodes": int(d.size), "window": int(np.count_nonzero(win)), "clean": int(np.count_nonzero(clean)),
           "d_far": d_far, "d_clean": [float(d[clean].min()), float(d[clean].max())] if clean.any() else None,
           "unreached_in_window": int(np.count_nonzero(win & ~reached)), "ray_check": geo["ray_check"]}
    e_eik = T - d / GAMMA
    e_ref = T - reference_peak_time(d, sigma)
    for name, m in (("clean", clean), ("window", win & reached)):
        if not np.any(m) or not np.all(reached[m]):
            out.update({f"{k}_{name}": math.inf for k in ("eik_max", "eik_rms", "ref_max", "ref_rms", "ref_mean")})
            continue
        out[f"eik_max_{name}"] = float(np.max(np.abs(e_eik[m])))
        out[f"eik_rms_{name}"] = float(np.sqrt(np.mean(e_eik[m] ** 2)))
        out[f"ref_max_{name}"] = float(np.max(np.abs(e_ref[m])))
        out[f"ref_rms_{name}"] = float(np.sqrt(np.mean(e_ref[m] ** 2)))
        out[f"ref_mean_{name}"] = float(np.mean(e_ref[m]))
    if peak_value is not None and clean.any():
        out["min_peak_value_clean"] = float(np.min(peak_value[clean]))
    if clean.any():
        off = sigma * peak_offset(d[clean] / sigma) / GAMMA
        out["offset_range"] = [float(off.min()), float(off.max())]
    return out


# --------------------------------------------------------------------------- cases

ORIGINS = ("face_centre", "edge_midpoint", "vertex")


def _resolution(sigma: float, level: str) -> tuple[float, float]:
    """(h, dt) of the P1-leapfrog case runs: h ∝ σ^1.5 so that the O((h/σ)²) dispersion error
    of the arrival, accumulated over d = O(L), shrinks like σ along with the finite-σ offset."""
    sig0, ratio = _LEVELS[level]["sigmas"][0], _LEVELS[level]["h_over_sigma"]
    h = sig0 / ratio * (sigma / sig0) ** 1.5
    return h, 0.25 * h


_LEVELS = {
    "test": dict(sigmas=(0.1, 0.07), h_over_sigma=4.0, modes=False),
    "full": dict(sigmas=(0.1, 0.07, 0.05), h_over_sigma=6.0, modes=True),
}


def _farthest(surface, p0) -> float:
    """Largest geodesic distance from p0 to a mesh node (collective)."""
    verts, faces = geodesics.polyhedron(surface)
    x = surface.mesh.geometry.x
    local = float(np.max(polyhedra.polyhedron_geodesic(verts, faces, p0, x))) if len(x) else 0.0
    return surface.mesh.comm.allreduce(local, op=MPI.MAX)


def analyse_run(surface, run: dict, sigma: float, *, modes: bool, mask_sigma: float | None = None) -> dict:
    """Errors of one run (and optionally the refocusing modes); computed on rank 0, broadcast."""
    comm = surface.mesh.comm
    out = None
    if comm.rank == 0:
        geo = reference_geometry(surface, run["p0"], run["X"], sigma)
        out = arrival_errors(run["peak"], geo, sigma, mask_sigma=mask_sigma, peak_value=run["peak_value"])
        if modes:
            out["refocusing"] = refocusing_modes(surface, run["p0"], run["X"],
                                                 {"peak": run["peak"], "crossing": run["crossing"]}, geo["d"])
    return comm.bcast(out, root=0)


def _arrival_case(kind: str, level: str) -> CaseResult:
    p = _LEVELS[level]
    t0 = time.perf_counter()
    runs = {o: [] for o in ORIGINS}
    for sigma in p["sigmas"]:
        h, dt = _resolution(sigma, level)
        surf = meshes.build(kind, size=h, order=1)      # flat facets: order-1 geometry is exact
        for origin in ORIGINS:
            p0 = geodesics.origin_point(surf, origin)
            modes = p["modes"]
            # to the farthest point when the refocusing is analysed, else to the window's end
            t_end = ((1.0 if modes else FAR) * _farthest(surf, p0) + 5 * sigma) / GAMMA
            r = arrival_run(surf, origin, sigma=sigma, degree=1, scheme="leapfrog", dt=dt, t_end=t_end)
            res = analyse_run(surf, r, sigma, modes=modes, mask_sigma=p["sigmas"][0])
            res.update({"sigma": sigma, "h": r["h"], "dt": dt, "dofs": r["dofs"], "steps": r["steps"],
                        "wall": r["wall"], "c_max_final": r["c_max_final"]})
            runs[origin].append(res)
    sig = list(p["sigmas"])
    details = {"kind": kind, "scheme": "P1 leapfrog, lumped mass, geometry order 1 (exact facets)",
               "gamma": GAMMA, "alpha": ALPHA, "threshold": THRESHOLD, "margin_sigma": MARGIN,
               "d_min_sigma": D_MIN, "far_fraction": FAR, "mask_sigma": sig[0]}
    errs, orders, bad = [], [], []
    for origin, rs in runs.items():
        o_eik = observed_order(sig, [r["eik_max_clean"] for r in rs])
        o_ref = observed_order(sig, [r["ref_max_clean"] for r in rs])
        details[origin] = {"runs": [{k: v for k, v in r.items() if k != "refocusing"} for r in rs],
                           "order_eikonal": o_eik, "order_reference": o_ref}
        if p["modes"]:
            details[origin]["refocusing"] = {f"sigma={r['sigma']:g}": r["refocusing"] for r in rs}
        errs.append(rs[-1]["ref_max_clean"])
        orders += [o_eik, o_ref]
        bad += [r["ray_check"] > 1e-9 or not math.isfinite(r["c_max_final"]) for r in rs]
    error = math.nan if any(bad) else max(errs)
    return CaseResult(f"arrival-{kind}", error=error, tolerance=_TOLERANCE[kind][level], order=min(orders),
                      expected_order=1.0, wall=time.perf_counter() - t0, details=details)


# about 1.5x the finest-level errors (docs/notes-verification.md): room for another gmsh mesh,
# not for a constant 2x
_TOLERANCE = {"cube": {"test": 1.2e-2, "full": 4.5e-3}, "prism": {"test": 1.2e-2, "full": 4.5e-3}}


_SWEEP = {
    "test": dict(sigma=0.1, series={"P1 leapfrog": (1, "leapfrog", (0.05, 0.035, 0.025)),
                                    "P1 cn": (1, "cn", (0.05, 0.035)),
                                    "P2 cn": (2, "cn", (0.07, 0.05))}),
    "full": dict(sigma=0.1, series={"P1 leapfrog": (1, "leapfrog", (0.04, 0.028, 0.02, 0.014, 0.01)),
                                    "P1 cn": (1, "cn", (0.04, 0.028, 0.02, 0.014)),
                                    "P2 cn": (2, "cn", (0.07, 0.05, 0.035, 0.025))}),
}
SWEEP_ORIGIN = "vertex"


def _cube_sweep(level: str) -> list[Sample]:
    """Work–precision on the cube at fixed σ: error of the peak arrival against the exact
    finite-σ relation (clean nodes), dt = h/4, against the wall time of the time stepping."""
    p = _SWEEP[level]
    sigma, out = p["sigma"], []
    for series, (degree, scheme, hs) in p["series"].items():
        for h in hs:
            surf = meshes.build("cube", size=h, order=1)
            p0 = geodesics.origin_point(surf, SWEEP_ORIGIN)
            t_end = (FAR * _farthest(surf, p0) + 5 * sigma) / GAMMA
            r = arrival_run(surf, SWEEP_ORIGIN, sigma=sigma, degree=degree, scheme=scheme, dt=0.25 * h, t_end=t_end)
            res = analyse_run(surf, r, sigma, modes=False)
            out.append(Sample(series=series, params={"h": r["h"], "size": h, "dt": 0.25 * h, "dofs": r["dofs"],
                                                     "sigma": sigma, "origin": SWEEP_ORIGIN,
                                                     "ref_rms_clean": res["ref_rms_clean"]},
                              error=res["ref_max_clean"], wall=r["wall"]))
    return out


case("arrival-cube", "peak arrival on the sharp cube vs exact geodesic (face centre, edge, vertex); "
     "σ, h -> 0 and refocusing modes", sweep=_cube_sweep)(lambda level: _arrival_case("cube", level))
case("arrival-prism", "peak arrival on the sharp triangular prism vs exact geodesic (face centre, edge, vertex); "
     "σ, h -> 0 and refocusing modes")(lambda level: _arrival_case("prism", level))
