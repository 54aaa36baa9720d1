"""Telegraph equation on the sphere against the Legendre-series reference (docs/model.md §4).

An axisymmetric pulse from the north pole expands, crosses the equator and refocuses at
the antipode at t = πR/γ. The reference (shellwave.verify.references.telegraph_sphere) is exact to
round-off, so every digit of the error is the solver's. Errors are taken at t = T/4, T/2,
3T/4 and T (T = πR/γ): nodal max error and L2 error of c_h - I_h c_ref.
"""

from __future__ import annotations

import math
import time

import numpy as np
from dolfinx import fem
from mpi4py import MPI

from shellwave.geometry import meshes
from shellwave.verify import references
from shellwave.solvers.chemistry import SurfaceChemistry
from shellwave.physics.reaction_diffusion import Telegraph, gaussian_pulse
from shellwave.driver.diagnostics import gather_nodal
from shellwave.verify import CaseResult, Sample, case, observed_order

R, GAMMA = 1.0, 1.0
T_REFOCUS = math.pi * R / GAMMA


def _polar(x):
    return np.arccos(np.clip(x[2] / np.linalg.norm(x, axis=0), -1.0, 1.0))


def telegraph_sphere_run(*, h: float, degree: int, order: int, scheme: str, dt: float, sigma: float,
                         alpha: float = 0.001, fractions=(0.25, 0.5, 0.75, 1.0), dilation: float | None = None,
                         comm=MPI.COMM_WORLD) -> dict:
    """One FE run; errors against the reference at the given fractions of T_REFOCUS.

    ``dilation`` λ: solve on the unit-sphere mesh with the prescribed displacement
    u = (λ-1)X, whose exact solution is the one on a sphere of radius λ (with zero initial
    velocity, because the outgoing velocity is defined with the reference distance).
    """
    surf = meshes.build("sphere", size=h, order=order, R=R, comm=comm)
    mesh = surf.mesh
    disp = None
    Rref, sig_ref, outgoing = R, sigma, True
    if dilation is not None:
        U = fem.functionspace(mesh, ("Lagrange", order, (3,)))
        disp = fem.Function(U)
        disp.interpolate(lambda x: (dilation - 1.0) * x)
        Rref, sig_ref, outgoing = dilation * R, dilation * sigma, False
    model = Telegraph(gamma=GAMMA, alpha=alpha)
    chem = SurfaceChemistry(mesh, model, dt=dt, degree=degree, scheme=scheme, displacement=disp,
                            prefix=f"tgv{degree}{order}{scheme}_")
    c0, v0 = gaussian_pulse(lambda x: R * _polar(x), sigma=sigma, gamma=GAMMA if outgoing else None)
    chem.set_initial(c0, v0)
    T = T_REFOCUS * (Rref / R)
    targets = [f * T for f in fractions]
    ref = fem.Function(chem.V)
    err_form = fem.form(chem.g.area * (chem.c - ref) ** 2 * chem.dx)
    out = {"t": [], "l2": [], "max": [], "dofs": chem.num_dofs, "h": h, "dt": dt,
           "total": [(0.0, chem.total())]}
    nsteps = round(targets[-1] / dt)
    k, wall = 0, 0.0
    for n in range(1, nsteps + 1):
        t_step = time.perf_counter()
        chem.step()
        wall += time.perf_counter() - t_step
        out["total"].append((chem.t, chem.total()))
        while k < len(targets) and abs(chem.t - targets[k]) < 0.5 * dt:
            th = lambda x: _polar(x)  # noqa: E731
            ref.interpolate(lambda x: references.telegraph_sphere(th(x), chem.t, R=Rref, gamma=GAMMA, alpha=alpha,
                                                                  sigma=sig_ref, outgoing=outgoing))
            l2 = math.sqrt(comm.allreduce(fem.assemble_scalar(err_form)))
            X, ch, rf = gather_nodal(chem.V, chem.c.x.array, ref.x.array)
            out["t"].append(chem.t)
            out["l2"].append(l2)
            out["max"].append(float(np.max(np.abs(ch - rf))))
            k += 1
    # time stepping only (first factorisation included; mesh, JIT and reference excluded)
    out["wall"] = comm.allreduce(wall, op=MPI.MAX)
    out["h"] = mean_cell_diameter(mesh)
    return out


def mean_cell_diameter(mesh) -> float:
    """Mean cell diameter: gmsh's few distorted cells at the poles make max h erratic."""
    n = mesh.topology.index_map(2).size_local
    hs = mesh.h(2, np.arange(n, dtype=np.int32))
    return mesh.comm.allreduce(float(hs.sum())) / mesh.comm.allreduce(n)


# levels: (sigma, mesh sizes, dt of the h-sweep, dt sweep at the finest h)
_LEVELS = {
    "test": dict(sigma=0.3, hs=(0.3, 0.15), dt=0.0025, dts=(0.08, 0.04)),
    "full": dict(sigma=0.3, hs=(0.3, 0.15, 0.075), dt=0.00125, dts=(0.08, 0.04, 0.02)),
}


def _sphere_case(level: str) -> CaseResult:
    p = _LEVELS[level]
    t0 = time.perf_counter()
    hs, errs, runs = [], [], []
    for h in p["hs"]:
        r = telegraph_sphere_run(h=h, degree=2, order=2, scheme="cn", dt=p["dt"], sigma=p["sigma"])
        runs.append(r)
        hs.append(r["h"])
        errs.append(max(r["l2"]))
    order_h = observed_order(hs, errs)
    dts, errs_t = [], []
    for dt in p["dts"]:
        r = telegraph_sphere_run(h=p["hs"][-1], degree=2, order=2, scheme="cn", dt=dt, sigma=p["sigma"])
        dts.append(dt)
        errs_t.append(max(r["l2"]))
    order_t = observed_order(dts, errs_t)
    # tolerance: about 1.5x the finest-level L2 error (pulse amplitude 1; docs/notes-verification.md)
    tol = {"test": 3.5e-3, "full": 6e-4}[level]
    details = {
        "h_sweep": [{"h": r["h"], "dofs": r["dofs"], "dt": r["dt"], "t": r["t"], "l2": r["l2"], "max": r["max"],
                     "wall": r["wall"]} for r in runs],
        "order_h": order_h, "expected_order_h": 3.0,
        "dt_sweep": {"dt": dts, "l2": errs_t}, "order_dt": order_t, "expected_order_dt": 2.0,
    }
    # report the order that is furthest below its expectation (h: 3 for P2, dt: 2 for CN)
    order, expected = (order_h, 3.0) if order_h / 3.0 <= order_t / 2.0 else (order_t, 2.0)
    return CaseResult("telegraph-sphere", error=errs[-1], tolerance=tol, order=order, expected_order=expected,
                      wall=time.perf_counter() - t0, details=details)


def _sphere_sweep(level: str) -> list[Sample]:
    p = _LEVELS[level]
    out = []
    combos = [(2, 2, "cn"), (1, 2, "cn"), (2, 1, "cn"), (1, 1, "cn"), (1, 1, "leapfrog"), (2, 2, "bdf2")]
    for degree, order, scheme in combos:
        for h in p["hs"]:
            dt = p["dt"] * (h / p["hs"][-1])
            if scheme == "leapfrog":
                dt = min(dt, 0.25 * h)  # CFL ~ h/(γ·c): stays stable on every level
            r = telegraph_sphere_run(h=h, degree=degree, order=order, scheme=scheme, dt=dt, sigma=p["sigma"])
            out.append(Sample(series=f"P{degree}/geom{order} {scheme}", params={"h": r["h"], "dt": dt, "dofs": r["dofs"]},
                              error=max(r["l2"]), wall=r["wall"]))
    return out


def _conservation_case(level: str) -> CaseResult:
    """Total concentration C = ∫ c dω obeys C'' + αC' = 0: C(t) = C0 + C'(0)(1 - e^{-αt})/α.

    Both CN and leapfrog reduce, for C, to the exact recurrence ΔC_{n+1} = ρ ΔC_n with
    ρ = (1 - α dt/2)/(1 + α dt/2) (constants are in the kernel of K); that is checked to
    round-off (the error reported). The continuous law holds to the schemes' O(dt²),
    reported in details. A large damping (α = 1) makes the law non-trivial.
    """
    t0 = time.perf_counter()
    alpha, dt = 1.0, 0.01
    h = {"test": 0.3, "full": 0.1}[level]
    rho = (1 - alpha * dt / 2) / (1 + alpha * dt / 2)
    worst, det = 0.0, {}
    surf = meshes.build("sphere", size=h, order=2, R=R)
    for scheme, degree in (("cn", 2), ("leapfrog", 1)):
        chem = SurfaceChemistry(surf.mesh, Telegraph(gamma=GAMMA, alpha=alpha), dt=dt, degree=degree, scheme=scheme,
                                prefix=f"tgc{scheme}_")
        c0, v0 = gaussian_pulse(lambda x: R * _polar(x), sigma=0.3, gamma=GAMMA)
        chem.set_initial(c0, v0)
        C = [chem.total()]
        Cdot0 = chem.mesh.comm.allreduce(fem.assemble_scalar(fem.form(chem.second * chem.dx)))
        for n in range(200):
            chem.step()
            C.append(chem.total())
        C = np.array(C)
        dC = np.diff(C)
        discrete = float(np.max(np.abs(dC[1:] - rho * dC[:-1])) / abs(C[0]))
        times = dt * np.arange(len(C))
        law = C[0] + Cdot0 * (1.0 - np.exp(-alpha * times)) / alpha
        det[scheme] = {"discrete_law_error": discrete, "continuous_law_error": float(np.max(np.abs(C - law)) / abs(C[0])),
                       "C0": C[0], "Cdot0": Cdot0, "t_end": chem.t}
        worst = max(worst, discrete)
    return CaseResult("telegraph-conservation", error=worst, tolerance=1e-11, wall=time.perf_counter() - t0, details=det)


def _dilated_case(level: str) -> CaseResult:
    """Prescribed uniform dilation u = (λ-1)X: the solution is the one on a sphere of radius λ."""
    t0 = time.perf_counter()
    h, dt, sigma = {"test": (0.2, 0.01, 0.3), "full": (0.1, 0.005, 0.3)}[level]
    r = telegraph_sphere_run(h=h, degree=2, order=2, scheme="cn", dt=dt, sigma=sigma, dilation=1.3)
    tol = {"test": 2e-2, "full": 2e-3}[level]
    return CaseResult("telegraph-dilated", error=max(r["l2"]), tolerance=tol, wall=time.perf_counter() - t0,
                      details={"lambda": 1.3, "t": r["t"], "l2": r["l2"], "max": r["max"]})


case("telegraph-sphere", "telegraph pulse on the sphere vs Legendre series: h and dt convergence (P2/P2, CN)",
     sweep=_sphere_sweep)(_sphere_case)
case("telegraph-conservation", "total concentration obeys C'' + αC' = 0 (CN P2 and leapfrog P1)")(_conservation_case)
case("telegraph-dilated", "prescribed uniform dilation: Laplace–Beltrami of the deformed metric")(_dilated_case)
