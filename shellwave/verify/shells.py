"""Koiter shell verification: exact sphere solutions (docs/model.md §1.2, §4).

Closed spheres are free shells: the six rigid modes are removed by a statically
determinate pin set (north pole: u = 0; south pole: u_x = u_y = 0; (R,0,0): u_y = 0),
which reacts no force for a self-equilibrated problem, so it does not bias the answer.
The radius is measured by a least-squares sphere fit of all deformed nodes.
"""

from __future__ import annotations

import time

import numpy as np
from dolfinx import fem
from mpi4py import MPI

from shellwave.geometry import meshes
from shellwave.physics.koiter import Activation, Material
from shellwave.solvers.shell import KoiterShell, pin_points
from shellwave.verify import CaseResult, case, observed_order

SPHERE_PINS = [((0, 0, 1), (0, 1, 2)), ((0, 0, -1), (0, 1)), ((1, 0, 0), (1,))]


def sphere_shell(h: float, *, thickness: float = 0.05, nu: float = 0.33, comm=MPI.COMM_WORLD,
                 order: int = 2, pins: bool = True, **options):
    """Unit sphere with a uniform chemical field c = 1 (A_C, A_I set by the caller)."""
    from shellwave.solvers.shell import ShellOptions

    surf = meshes.build("sphere", size=h, order=order, comm=comm)
    c = fem.Function(fem.functionspace(surf.mesh, ("Lagrange", 1)), name="c")
    c.x.array[:] = 1.0
    sh = KoiterShell(surf.mesh, Material(Y=1.0, h=thickness, nu=nu), activation=Activation(c=c),
                     options=ShellOptions(**options), bcs=(lambda V: pin_points(V, SPHERE_PINS)) if pins else ())
    return sh


def deformed_nodes(sh) -> np.ndarray:
    """Owned deformed node positions of all ranks (order irrelevant for fits)."""
    V = sh.V
    n = V.dofmap.index_map.size_local
    Y = (V.tabulate_dof_coordinates() + sh.u.x.array.reshape(-1, 3))[:n]
    return np.concatenate(sh.mesh.comm.allgather(Y))


def sphere_fit(Y: np.ndarray) -> tuple[float, float]:
    """Least-squares sphere through points: (radius, max |r_i - r| spread)."""
    A = np.c_[2 * Y, np.ones(len(Y))]
    sol, *_ = np.linalg.lstsq(A, (Y**2).sum(1), rcond=None)
    ctr = sol[:3]
    r = float(np.sqrt(sol[3] + ctr @ ctr))
    return r, float(np.ptp(np.linalg.norm(Y - ctr, axis=1)))


def incompatible_sphere_radius(lam: float, h_over_R: float) -> float:
    """Equilibrium radius factor s of a sphere whose rest metric is contracted by λ (b̄ = b̄₀).

    Over spheres x = sX: a = s² P0, b = s b₀, so S = (s²/λ - 1)P0, K = (s - 1)b₀/λ and
    E(s) = 4πR² (1+ν)[2Cλ(s²/λ - 1)² + D(s - 1)²/(R²λ)] with C = Yh/(8(1-ν²)),
    D = Yh³/(12(1-ν²)). dE/ds = 0 gives, with ε = h²/(6R²) (λ and ν cancel):
        s³ - (λ - ε) s - ε = 0,
    whose root near √λ is the answer (ε → 0: the stress-free radius √λ).
    """
    eps = h_over_R**2 / 6.0
    roots = np.roots([1.0, 0.0, -(lam - eps), -eps])
    real = roots[np.abs(roots.imag) < 1e-12].real
    return float(real[np.argmin(np.abs(real - np.sqrt(lam)))])


def _rest_case(level: str) -> CaseResult:
    """Rest mesh: zero energy and residual; a rigid rotation + translation: zero energy."""
    t0 = time.perf_counter()
    sh = sphere_shell({"test": 0.4, "full": 0.2}[level])
    e0, r0 = abs(sh.energy_value()), sh.residual_norm()
    Q = _rotation([1.0, 2.0, 3.0], 0.7)
    sh.u.interpolate(lambda x: (Q - np.eye(3)) @ x + np.array([[0.3], [-0.2], [0.1]]))
    e_rigid = abs(sh.energy_value())
    err = max(e0, r0, e_rigid)
    return CaseResult("shell-rest", error=err, tolerance=1e-12, wall=time.perf_counter() - t0,
                      details={"rest_energy": e0, "rest_residual": r0, "rigid_motion_energy": e_rigid})


def _rotation(axis, angle) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _compatible_case(level: str) -> CaseResult:
    """ā = e^{-A}ā₀, b̄ = e^{-A/2}b̄₀ is a stress-free sphere of radius R e^{-A/2}."""
    t0 = time.perf_counter()
    sh = sphere_shell({"test": 0.4, "full": 0.2}[level])
    det, worst = {}, 0.0
    for A in (0.2, 1.0):
        sh.u.x.array[:] = 0.0
        sh.A_C.value, sh.A_I.value = A, 1.0 - np.exp(-A / 2)
        its = sh.solve()
        r, spread = sphere_fit(deformed_nodes(sh))
        err = abs(r - np.exp(-A / 2))
        det[f"A_C c={A}"] = {"radius": r, "exact": np.exp(-A / 2), "error": err, "spread": spread, "newton": its}
        worst = max(worst, err, spread)
    return CaseResult("shell-compatible-sphere", error=worst, tolerance=1e-8, wall=time.perf_counter() - t0, details=det)


def _incompatible_case(level: str) -> CaseResult:
    """Only ā contracted (A_C c = 0.2, A_I = 0), h/R = 0.05: radius vs the closed-form cubic."""
    t0 = time.perf_counter()
    A, hR = 0.2, 0.05
    exact = incompatible_sphere_radius(np.exp(-A), hR)
    sizes = {"test": (0.4, 0.2), "full": (0.4, 0.2, 0.1)}[level]
    hs, errs, det = [], [], []
    for size in sizes:
        sh = sphere_shell(size, thickness=hR)
        sh.A_C.value, sh.A_I.value = A, 0.0
        its = sh.solve()
        r, spread = sphere_fit(deformed_nodes(sh))
        from shellwave.verify.telegraph import mean_cell_diameter
        hs.append(mean_cell_diameter(sh.mesh))
        errs.append(abs(r - exact))
        det.append({"size": size, "h": hs[-1], "radius": r, "error": errs[-1], "spread": spread, "newton": its})
    order = observed_order(hs, errs)
    tol = {"test": 1.5e-6, "full": 1e-7}[level]
    return CaseResult("shell-incompatible-sphere", error=errs[-1], tolerance=tol, order=order, expected_order=3.5,
                      wall=time.perf_counter() - t0, details={"exact_radius": exact, "levels": det})


def _volume_case(level: str) -> CaseResult:
    """Volume penalty μ_V (V - V̄)² against the 1D minimisation over spheres.

    E(s) = E_KS(s) + μ_V V̄² (s³ - 1)² with E_KS(s) as in incompatible_sphere_radius; the
    Jacobian's rank-one part 2μ_V ∂V⊗∂V is an LRC matrix, so Newton stays quadratic and
    GMRES (preconditioned by the LU of the sparse part) needs two iterations per step.
    """
    from scipy.optimize import minimize_scalar

    t0 = time.perf_counter()
    A, hR, nu, muV = 0.2, 0.05, 0.33, 0.1
    sizes = {"test": (0.4, 0.2), "full": (0.4, 0.2, 0.1)}[level]
    hs, errs, det = [], [], []
    for size in sizes:
        sh = sphere_shell(size, thickness=hR, nu=nu, volume_penalty=muV)
        sh.A_C.value = A
        its = sh.solve()
        gmres = sh.snes.getLinearSolveIterations()
        r, _ = sphere_fit(deformed_nodes(sh))
        lam = np.exp(-A)
        C, D = hR / (8 * (1 - nu**2)), hR**3 / (12 * (1 - nu**2))
        Vb = sh.V_bar
        E = lambda s: 4 * np.pi * (1 + nu) * (2 * C * lam * (s**2 / lam - 1) ** 2 + D * (s - 1) ** 2 / lam) \
            + muV * Vb**2 * (s**3 - 1) ** 2  # noqa: E731
        exact = minimize_scalar(E, bracket=(np.sqrt(lam), 1.0), tol=1e-14).x
        from shellwave.verify.telegraph import mean_cell_diameter
        hs.append(mean_cell_diameter(sh.mesh))
        errs.append(abs(r - exact))
        det.append({"size": size, "radius": r, "exact": exact, "error": errs[-1], "newton": its,
                    "gmres_per_newton": gmres / max(its, 1), "volume": sh.volume(), "V_bar": Vb})
    tol = {"test": 2e-6, "full": 2e-7}[level]
    return CaseResult("shell-volume-penalty", error=errs[-1], tolerance=tol, order=observed_order(hs, errs),
                      expected_order=3.5, wall=time.perf_counter() - t0, details={"levels": det})


case("shell-volume-penalty", "volume penalty: radius vs 1D minimisation; Newton with a rank-one LRC Jacobian")(
    _volume_case)
case("shell-rest", "rest mesh has zero energy/residual; rigid motions have zero energy")(_rest_case)
case("shell-compatible-sphere", "compatible contraction: stress-free sphere of radius R e^{-A/2} (A = 0.2, 1.0)")(
    _compatible_case)
case("shell-incompatible-sphere", "metric-only contraction with bending: closed-form radius, convergence in h")(
    _incompatible_case)
