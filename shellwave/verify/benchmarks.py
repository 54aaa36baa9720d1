"""Koiter shell benchmarks with exact or published references (docs/model.md §1.1, §4).

Cases (all collective; point values are allreduced, so every rank returns the same result):

* "shell-strip-roll": a flat strip with a prescribed rest curvature κ̄ e_x⊗e_x
  (``ShellOptions.rest_curvature``) clamped at x = 0 rolls into the stress-free cylinder of
  radius R = 1/κ̄ about the axis (·, y, R): x = (R sin(X/R), Y, R(1 - cos(X/R))) for any ν
  and thickness (it is an isometry with b = b̄). Positive κ̄ bends towards +n0 = +e_z.
  Error: max over all deformed nodes of | |x - c|_xz - R | / R, c = (0, ·, R) — a circle
  through the clamped end tangent to e_x there, so a rotation leak at the clamp counts too.
  Tests the clamped edge (u = 0 by Dirichlet, rotation by the weak ``clamped`` term).
  L = 1, b = 0.1, t = 0.05, ν = 0.3; κ̄L = π/2 ("test"), 2π ("full"). The exact answer does
  not depend on t, the error constant does (membrane locking of P2 in this bending-dominated
  state: thinner strips have larger errors, docs/notes-shell.md).
* "shell-cantilever-moment": Sze, Liu & Lo (2004) problem 3.2: L = 12, b = 1, h = 0.1,
  E = 1.2e6, ν = 0, end moment M = λ M_max, M_max = 2πEI/L = 50π/3 (EI = E b h³/12 = 100).
  The moment is the conservative ``edge_moments`` load m = M/b per length about -e_y on the
  free end (rotation of the deformed normal, measured incrementally; see ``shellwave.solvers.shell``).
  Sze's reference is the inextensible elastica: a circle of radius R = EI/M, tip (u_x, u_z)
  = (R sin(L/R) - L, R(1 - cos(L/R))). This Koiter energy adds a small axial compression
  (its b contains the stretch), (tκ)²/12, and a curvature (tκ)²/4 higher: its exact solution
  (``cantilever_koiter``) is a circle too. Error: max over λ ∈ {0.05, 0.25, 0.5, 1} ("full") of
  |u_tip - Koiter exact| / L at the finest mesh (u_tip at the node (L, 0, 0)); the elastica
  deviation (→ 4.6e-4 L at λ = 1 as h → 0, the model difference) is in the details and must
  stay below 2e-3 L at the finest mesh. "test" stops at λ = 0.5 (the end turned by π).
* "shell-scordelis-lo": R = 25, L = 50, 40°, t = 0.25, E = 4.32e8, ν = 0, self-weight 90 per
  area (-90 e_z), diaphragms u_x = u_z = 0 on the curved ends, u_y = 0 at the crown (0, 0, R)
  on the y = 0 symmetry line (removes the axial translation, carries no reaction by
  symmetry). Reference 0.3006 (Kirchhoff–Love, *linear* theory): the linear FE solution is
  the first Newton step from the undeformed state (SNES "ksponly"). The geometrically
  nonlinear response at the full load is ~16 % stiffer (0.252, reported at "full"), so a
  nonlinear solve must not be compared with 0.3006.
* "shell-pinched-hemisphere": R = 10, t = 0.04, E = 6.825e7, ν = 0.3, 18° hole. Full model:
  radial forces of 2, outward at (±R, 0, 0), inward at (0, ±R, 0). Quarter model (x, y ≥ 0):
  the load points lie on the symmetry planes, so each carries half: +1 e_x at load_x,
  -1 e_y at load_y. Symmetry: u_x = 0 on sym_x and u_y = 0 on sym_y (Dirichlet) plus the weak
  ``symmetry`` rotation terms (mirror neighbour, normals e_x / e_y). The remaining rigid mode
  is the z translation, removed by u_z = 0 at load_x: loads and symmetry reactions have no z
  component and the energy is translation invariant, so the pin carries no reaction and a
  z translation does not change the radial displacement. Reference u_x(load_x) = 0.094
  (MacNeal–Harder, linear: ksponly as above). At "full" the full hemisphere (no symmetry
  terms, statically determinate pins u_y = u_z = 0 at (±R,0,0), u_x = u_z = 0 at (0,R,0))
  cross-checks the symmetry terms.
* "shell-pinched-cylinder": MacNeal–Harder / Belytschko et al. (1985): R = 300, L = 600,
  t = 3, E = 3e6, ν = 0.3, rigid diaphragm ends (u_radial = u_circumferential = 0, axial free),
  two opposite radial unit loads P = 1 at mid-length. Reference: radial deflection under the
  load 1.8248e-5 (linear: ksponly). Octant model (``pinched_cylinder``) with three symmetry
  edges. The deflection converges from below (the P2 shell is too stiff on coarse meshes: point
  load, membrane locking), observed rate ~1.5. "full" (sizes 20 … 6): within 2 % at the finest.
  "test" (sizes 40, 30, 20) is a convergence check, not the 2 %: monotone from below, an
  observed order ≥ 0.7 and ≤ 8 % at size 20 (6.5 % measured, docs/notes-shell.md).
* "shell-slit-annulus": Sze 3.3: Ri = 6, Ro = 10, t = 0.03, E = 2.1e7, ν = 0, slit_fixed
  clamped (u = 0 + weak rotation term), line force q = 0.8 per length in +z on slit_loaded at
  the full load, path-followed. References at the full load: w = 13.891 (tip_inner, point A)
  and 17.528 (tip_outer, B). Too slow for "test" (the full path needs ~10 load steps even
  on the coarse mesh, docs/notes-shell.md): "test" follows the coarse mesh to P/P_max = 0.05
  and compares with our own finer-mesh (size 0.5) values at that load, stored below (the
  "full" run recomputes them) — a regression check of the path start, not an external
  reference; "full" is the comparison with Sze at the full load.
* "shell-cip-penalty": the CIP penalty β ∈ {10, 20, 40, 80} (a Constant, no recompile):
  spread of the Scordelis–Lo deflection and of the strip-roll error. The roof spread is of
  the size of the discretisation error (the penalty stiffens the hinges) and shrinks with
  it; the roll is insensitive (see ``_cip_case``).

Solver conventions. Nonlinear solves use full Newton steps (line search "basic"): the
default "bt" line search on ‖F‖ crawls (docs/notes-shell.md)
because a good Newton step of a thin shell first raises the membrane residual; for the same
reason PETSc's divergence test (‖F‖ > 1e4 ‖F₀‖) is switched off. Convergence: ‖F‖ < atol
(scaled with the load) or ‖δu‖ < 1e-10 ‖u‖. Load paths: ``_load_path`` (step doubling after
easy steps, halving on failure; a secant predictor for the roll only); the counts of load
steps and Newton iterations (failed attempts separately) are in the details. Linear
benchmarks (Scordelis–Lo, hemisphere) use one Newton step from u = 0 ("ksponly").

Compile cost: each distinct form costs a 1–3 min JIT, so the cases share five variants:
strip (rest curvature + clamped + edge moment: roll, cantilever and the CIP strip part),
roof (surface load: Scordelis–Lo, CIP, rank check), quarter hemisphere (two symmetry edges),
cylinder octant (three symmetry edges), annulus (clamped + line load). "full" adds the base
variant (full hemisphere). Material, loads, κ̄, moments and β are Constants, so levels and
cases reuse the compiled code.
"""

from __future__ import annotations

import math
import time

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from shellwave.geometry import meshes
from shellwave.errors import SolverError
from shellwave.physics.koiter import Material
from shellwave.solvers.shell import KoiterShell, PointLoad, ShellOptions, fix_facets, pin_points
from shellwave.verify import CaseResult, case, observed_order
from shellwave.verify.telegraph import mean_cell_diameter


def _nonlinear(atol: float, **extra) -> dict:
    opts = {"snes_linesearch_type": "basic", "snes_rtol": 1e-12, "snes_atol": atol, "snes_stol": 1e-10,
            "snes_max_it": 25, "snes_divergence_tolerance": 1e300}
    opts.update(extra)
    return opts


LINEAR = {"snes_type": "ksponly"}  # one Newton step from u = 0: the linear FE solution


# --------------------------------------------------------------------------- helpers


def _point_dofs(V, point, surface=None, edge=None) -> np.ndarray:
    """Owned block dofs of V at ``point`` (on ``edge`` of ``surface`` if given); collective check
    that exactly one rank owns exactly one."""
    n_owned = V.dofmap.index_map.size_local
    if edge is None:
        p = np.asarray(point, float)
        dofs = fem.locate_dofs_geometrical(V, lambda x: np.linalg.norm(x - p[:, None], axis=0) < 1e-8 * max(1.0, np.linalg.norm(p)))
    else:
        dofs = meshes.locate_dofs_on_edge(V, surface, edge, point)
    dofs = dofs[dofs < n_owned]
    n = V.mesh.comm.allreduce(len(dofs))
    if n != 1:
        raise RuntimeError(f"expected one owned node at {np.asarray(point).tolist()}, found {n}")
    return dofs


def _point_u(sh: KoiterShell, dofs) -> np.ndarray:
    """Displacement vector at a node (``_point_dofs``), the same on every rank."""
    local = sh.u.x.array.reshape(-1, 3)[dofs].sum(axis=0) if len(dofs) else np.zeros(3)
    return sh.mesh.comm.allreduce(local, op=MPI.SUM)


def _nodes(sh: KoiterShell) -> tuple[np.ndarray, np.ndarray]:
    """Owned reference and deformed node positions of this rank."""
    n = sh.V.dofmap.index_map.size_local
    X = sh.V.tabulate_dof_coordinates()[:n]
    return X, X + sh.u.x.array.reshape(-1, 3)[:n]


def _load_path(sh: KoiterShell, apply, targets, *, ds0: float, ds_max: float = 1.0, grow_its: int = 8,
               max_cuts: int = 8, at_target=None, predictor: bool = False) -> dict:
    """Follow the parameter s from 0 through ``targets`` (each hit exactly; ``apply(s)`` sets
    the problem at s). Each Newton solve starts from the last converged state (``predictor``:
    from the secant extrapolation u_k + (Δs/Δs_prev)(u_k - u_{k-1}) instead: it pays off for
    the strip roll only, docs/notes-shell.md). The step doubles
    (≤ ds_max) after a solve with ≤ grow_its Newton iterations and halves on a failure
    (restart from the last converged state, at most max_cuts cuts in a row).
    ``at_target(s)`` is called at every target. Returns step/iteration counts."""
    s, ds = 0.0, ds0
    u_k, u_km1, ds_prev = sh.u.x.array.copy(), None, None
    stats = {"steps": 0, "newton": 0, "failed_newton": 0, "cuts": 0, "newton_per_step": []}
    for target in targets:
        cuts = 0
        while s < target - 1e-14:
            step = min(ds, ds_max, target - s)
            apply(s + step)
            sh.u.x.array[:] = u_k if (u_km1 is None or not predictor) else u_k + (step / ds_prev) * (u_k - u_km1)
            it0 = sh.snes.getIterationNumber
            try:
                its = sh.solve()
            except SolverError as e:
                stats["failed_newton"] += it0()
                stats["cuts"] += 1
                cuts += 1
                sh.u.x.array[:] = u_k
                if cuts > max_cuts:
                    apply(s)
                    raise SolverError(f"load path stopped at s={s:.4g} after {max_cuts} step cuts: {e}") from None
                ds = step / 2
                continue
            cuts = 0
            u_km1, u_k, ds_prev = u_k, sh.u.x.array.copy(), step
            s += step
            stats["steps"] += 1
            stats["newton"] += its
            stats["newton_per_step"].append(its)
            if its <= grow_its and step >= ds - 1e-14:
                ds = min(2 * step, ds_max)
        if at_target is not None:
            at_target(target)
    return stats


def _h(mesh) -> float:
    return mean_cell_diameter(mesh)


def _ncells(mesh) -> int:
    return mesh.topology.index_map(2).size_global


# --------------------------------------------------------------------------- strip variant


def strip_shell(size: float, *, length: float, b: float, material: Material, comm=MPI.COMM_WORLD,
                atol: float = 1e-14, beta: float = 20.0, prefix: str = "strip_"):
    """Strip clamped at x = 0 (Dirichlet u = 0 + weak rotation term), a rest curvature
    κ̄ e_x⊗e_x and an end moment m (per length, about -e_y, i.e. turning e_x towards +e_z)
    on the free end, both Constants (0 at start). One compiled variant for roll and moment."""
    surf = meshes.build("strip", size=size, length=length, b=b, comm=comm)
    mesh, ft, E = surf.mesh, surf.facet_tags, surf.edges
    kappa = fem.Constant(mesh, PETSc.ScalarType(0.0))
    m = fem.Constant(mesh, PETSc.ScalarType(0.0))
    ex = ufl.as_vector([1.0, 0.0, 0.0])
    opt = ShellOptions(beta=beta, rest_curvature=kappa * ufl.outer(ex, ex), prefix=prefix,
                       petsc_options=_nonlinear(atol))
    t0 = time.perf_counter()
    sh = KoiterShell(mesh, material, options=opt, bcs=lambda V: fix_facets(V, ft, E["clamped"]),
                     clamped=[(ft, E["clamped"])], edge_moments=[(ft, E["free_end"], m, (0.0, -1.0, 0.0))])
    sh.setup_time = time.perf_counter() - t0
    return sh, kappa, m, surf


ROLL = dict(length=1.0, b=0.1, material=Material(Y=1.0, h=0.05, nu=0.3))


def roll_error(sh: KoiterShell, R: float) -> dict:
    """Deviation of all deformed nodes from the circle of radius R through the clamped end."""
    X, Y = _nodes(sh)
    comm = sh.mesh.comm
    dev = np.abs(np.hypot(Y[:, 0], Y[:, 2] - R) - R) if len(Y) else np.zeros(1)
    ydev = np.abs(Y[:, 1] - X[:, 1]) if len(Y) else np.zeros(1)
    return {"error": comm.allreduce(float(dev.max()), op=MPI.MAX) / R,
            "y_drift": comm.allreduce(float(ydev.max()), op=MPI.MAX)}


def _roll(size: float, kL: float, *, beta: float = 20.0) -> dict:
    p = ROLL
    sh, kappa, _, surf = strip_shell(size, length=p["length"], b=p["b"], material=p["material"], beta=beta)
    t0 = time.perf_counter()
    k_end = kL / p["length"]

    def apply(s):
        kappa.value = s * k_end
    # the secant predictor helps here: the rolled states are a smooth family in κ̄
    # (without it the late steps need many Newton iterations, docs/notes-shell.md)
    stats = _load_path(sh, apply, [1.0], ds0=min(1.0, (math.pi / 4) / kL), ds_max=min(1.0, (math.pi / 2) / kL),
                       predictor=True)
    out = roll_error(sh, 1.0 / k_end)
    tip = _point_u(sh, _point_dofs(sh.V, surf.points["tip"])) + surf.points["tip"]
    R = 1.0 / k_end
    out.update({"size": size, "h": _h(sh.mesh), "cells": _ncells(sh.mesh),
                "tip": tip.tolist(), "tip_exact": [R * math.sin(kL), 0.0, R * (1 - math.cos(kL))],
                "steps": stats["steps"], "newton": stats["newton"], "failed_newton": stats["failed_newton"],
                "solve_s": time.perf_counter() - t0, "setup_s": sh.setup_time})
    return out


_ROLL_LEVELS = {"test": dict(kL=math.pi / 2, sizes=(0.05, 0.025), tol=1e-5),
                "full": dict(kL=2 * math.pi, sizes=(0.05, 0.025, 0.0125), tol=3e-5)}


def _strip_roll_case(level: str) -> CaseResult:
    t0 = time.perf_counter()
    lv = _ROLL_LEVELS[level]
    runs = [_roll(s, lv["kL"]) for s in lv["sizes"]]
    order = observed_order([r["h"] for r in runs], [r["error"] for r in runs])
    return CaseResult("shell-strip-roll", error=float(runs[-1]["error"]), tolerance=lv["tol"], order=order,
                      expected_order=3.5, wall=time.perf_counter() - t0,
                      details={"kappa_L": lv["kL"], "length": ROLL["length"], "b": ROLL["b"],
                               "thickness": ROLL["material"].h, "nu": ROLL["material"].nu, "levels": runs})


# --------------------------------------------------------------------------- cantilever (Sze 3.2)

CANT = dict(length=12.0, b=1.0, material=Material(Y=1.2e6, h=0.1, nu=0.0))
CANT_EI = 1.2e6 * 1.0 * 0.1**3 / 12            # = 100
CANT_MMAX = 2 * math.pi * CANT_EI / 12.0        # = 50π/3
CANT_LOADS = (0.05, 0.25, 0.5, 1.0)  # "full"; "test" stops at 0.5 (the end turned by π)


def cantilever_exact(lam: float) -> tuple[float, float]:
    """Inextensible elastica (Sze's reference): a circle of radius R = EI/M through the clamp."""
    R = CANT_EI / (lam * CANT_MMAX)
    L = CANT["length"]
    return R * math.sin(L / R) - L, R * (1 - math.cos(L / R))


def cantilever_koiter(lam: float) -> tuple[float, float, float]:
    """Exact solution of *this* Koiter energy for the end-moment strip (ν = 0): (u_x, u_z, ε).

    Uniform axial stretch ε and curvature κ (width unchanged, b_yy = 0): per reference area
    E(ε, κ) = Yt/8 ((1+ε)² - 1)² + D/2 (1+ε)⁴ κ² - m (1+ε) κ, since b = -Fᵀ∇N = (1+ε)² κ and
    the end turns by φ = κ(1+ε)L. ∂E/∂κ = 0: κ = m/(D(1+ε)³); then ∂E/∂ε = 0 reduces to
    (Yt/2)((1+ε)² - 1)(1+ε) + m²/(D(1+ε)³) = 0, i.e. ε ≈ -(tκ)²/12 (a compression) and a
    curvature (tκ)²/4 above the elastica's m/D. At M_max (tκ = 0.052) the end overshoots 2π
    by 2.9e-3 rad and the tip moves by 4.6e-4 L: a model effect of order (t/R)² that the
    inextensible elastica does not have, so the FE error is measured against this solution
    and the elastica deviation is reported next to it.
    """
    from scipy.optimize import brentq

    mat, L, b = CANT["material"], CANT["length"], CANT["b"]
    D, Yt = mat.Y * mat.h**3 / 12, mat.Y * mat.h
    m = lam * CANT_MMAX / b

    def g(e):
        return 0.5 * Yt * ((1 + e) ** 2 - 1) * (1 + e) + m**2 / (D * (1 + e) ** 3)
    eps = brentq(g, -0.5, 0.0, xtol=1e-15, rtol=1e-15)
    kappa = m / (D * (1 + eps) ** 3)
    phi = kappa * (1 + eps) * L
    return math.sin(phi) / kappa - L, (1 - math.cos(phi)) / kappa, eps


def _cantilever(size: float, loads=CANT_LOADS) -> dict:
    p = CANT
    sh, _, m, surf = strip_shell(size, length=p["length"], b=p["b"], material=p["material"],
                                 atol=1e-9 * CANT_MMAX, prefix="cant_")
    m.value = CANT_MMAX / p["b"]
    sh.load_factor.value = 0.0
    tip = _point_dofs(sh.V, surf.points["tip"])
    t0 = time.perf_counter()
    rows = []

    def record(lam):
        u = _point_u(sh, tip)
        ux, uz = cantilever_exact(lam)
        kx, kz, eps = cantilever_koiter(lam)
        rows.append({"M/Mmax": lam, "u_x": float(u[0]), "u_z": float(u[2]), "u_y": float(u[1]),
                     "elastica": (ux, uz), "koiter_exact": (kx, kz), "koiter_stretch": eps,
                     "error": float(math.hypot(u[0] - kx, u[2] - kz) / p["length"]),
                     "elastica_error": float(math.hypot(u[0] - ux, u[2] - uz) / p["length"]),
                     "model_difference": float(math.hypot(kx - ux, kz - uz) / p["length"])})

    def apply(s):
        sh.load_factor.value = s
    # the end turns by 2π λ: ≤ 2π/3 per step keeps the incremental rotation measure far from ±π
    stats = _load_path(sh, apply, loads, ds0=0.05, ds_max=1 / 3, grow_its=14, at_target=record)
    return {"size": size, "h": _h(sh.mesh), "cells": _ncells(sh.mesh), "loads": rows,
            "error": max(r["error"] for r in rows), "steps": stats["steps"], "newton": stats["newton"],
            "failed_newton": stats["failed_newton"], "newton_per_step": stats["newton_per_step"],
            "solve_s": time.perf_counter() - t0, "setup_s": sh.setup_time}


_CANT_LEVELS = {"test": dict(sizes=(0.5, 0.25), loads=CANT_LOADS[:3], tol=1e-3),
                "full": dict(sizes=(0.5, 0.25, 0.125), loads=CANT_LOADS, tol=2e-4)}
CANT_ELASTICA_TOL = 2e-3  # |u_tip - elastica| / L at the finest mesh (model difference 4.6e-4)


def _cantilever_case(level: str) -> CaseResult:
    t0 = time.perf_counter()
    lv = _CANT_LEVELS[level]
    runs = [_cantilever(s, lv["loads"]) for s in lv["sizes"]]
    order = observed_order([r["h"] for r in runs], [r["loads"][-1]["error"] for r in runs])
    err = runs[-1]["error"]
    elastica = max(r["elastica_error"] for r in runs[-1]["loads"])
    if elastica > CANT_ELASTICA_TOL:  # the published reference must hold too (fails the case)
        err = max(err, elastica)
    return CaseResult("shell-cantilever-moment", error=float(err), tolerance=lv["tol"], order=order,
                      expected_order=3.5, wall=time.perf_counter() - t0,
                      details={"EI": CANT_EI, "M_max": CANT_MMAX, "max_elastica_error": elastica,
                               "elastica_tolerance": CANT_ELASTICA_TOL, "levels": runs})


# --------------------------------------------------------------------------- Scordelis–Lo roof

ROOF = dict(R=25.0, length=50.0, angle=40.0)
ROOF_MAT = Material(Y=4.32e8, h=0.25, nu=0.0)
ROOF_REF = 0.3006


def roof_shell(size: float, *, comm=MPI.COMM_WORLD, petsc_options=None, beta: float = 20.0):
    surf = meshes.build("roof", size=size, comm=comm, **ROOF)
    mesh, ft, E = surf.mesh, surf.facet_tags, surf.edges
    q = fem.Constant(mesh, np.array([0.0, 0.0, -90.0]))
    crown = surf.points["crown"]
    opt = ShellOptions(beta=beta, prefix="roof_", petsc_options=dict(petsc_options or LINEAR))
    t0 = time.perf_counter()
    sh = KoiterShell(mesh, ROOF_MAT, options=opt,
                     bcs=lambda V: fix_facets(V, ft, E["ends"], (0, 2)) + pin_points(V, [(crown, (1,))]),
                     surface_load=q)
    sh.setup_time = time.perf_counter() - t0
    return sh, surf


def roof_midside(sh, surf) -> float:
    """Vertical displacement at the midside (free edge, y = 0), positive downwards."""
    return float(-_point_u(sh, _point_dofs(sh.V, surf.points["midside"]))[2])


def _roof(size: float, comm=MPI.COMM_WORLD) -> dict:
    sh, surf = roof_shell(size, comm=comm)
    t0 = time.perf_counter()
    sh.solve()
    w = roof_midside(sh, surf)
    return {"size": size, "h": _h(sh.mesh), "cells": _ncells(sh.mesh), "w_midside": w,
            "rel_error": abs(w - ROOF_REF) / ROOF_REF, "solve_s": time.perf_counter() - t0,
            "setup_s": sh.setup_time}


_ROOF_LEVELS = {"test": (2.5, 1.75, 1.25), "full": (2.5, 1.75, 1.25, 1.0, 0.8, 0.6)}


def _scordelis_case(level: str) -> CaseResult:
    t0 = time.perf_counter()
    runs = [_roof(s) for s in _ROOF_LEVELS[level]]
    det = {"reference": ROOF_REF, "levels": runs}
    if level == "full":
        # geometrically nonlinear response at the full load (information, not compared)
        sh, surf = roof_shell(1.25, petsc_options=_nonlinear(1e-8))
        its = sh.solve()
        det["nonlinear_full_load"] = {"size": 1.25, "w_midside": roof_midside(sh, surf), "newton": its}
    # observed order of the error against the reference (0.3006 has 4 digits: the finest
    # meshes are at that resolution, so the order is informative only, not asserted)
    order = observed_order([r["h"] for r in runs], [r["rel_error"] for r in runs])
    return CaseResult("shell-scordelis-lo", error=float(runs[-1]["rel_error"]), tolerance=0.01, order=order,
                      wall=time.perf_counter() - t0, details=det)


# --------------------------------------------------------------------------- pinched hemisphere

HEMI = dict(R=10.0, hole=18.0)
HEMI_MAT = Material(Y=6.825e7, h=0.04, nu=0.3)
HEMI_REF = 0.094


def _hemisphere_quarter(size: float) -> dict:
    surf = meshes.build("hemisphere", size=size, quarter=1, **HEMI)
    mesh, ft, E, P = surf.mesh, surf.facet_tags, surf.edges, surf.points
    t0 = time.perf_counter()
    sh = KoiterShell(
        mesh, HEMI_MAT, options=ShellOptions(prefix="hemi_", petsc_options=LINEAR),
        bcs=lambda V: (fix_facets(V, ft, E["sym_x"], (0,)) + fix_facets(V, ft, E["sym_y"], (1,))
                       + pin_points(V, [(P["load_x"], (2,))])),
        symmetry=[(ft, E["sym_x"], (1.0, 0.0, 0.0)), (ft, E["sym_y"], (0.0, 1.0, 0.0))],
        point_loads=[PointLoad(P["load_x"], np.array([1.0, 0.0, 0.0])),
                     PointLoad(P["load_y"], np.array([0.0, -1.0, 0.0]))])
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    sh.solve()
    ux = _point_u(sh, _point_dofs(sh.V, P["load_x"]))[0]
    uy = _point_u(sh, _point_dofs(sh.V, P["load_y"]))[1]
    return {"size": size, "h": _h(mesh), "cells": _ncells(mesh), "u_load_x": float(ux), "u_load_y": float(uy),
            "rel_error": abs(ux - HEMI_REF) / HEMI_REF, "solve_s": time.perf_counter() - t0, "setup_s": setup}


def _hemisphere_full(size: float) -> dict:
    surf = meshes.build("hemisphere", size=size, quarter=0, **HEMI)
    P = surf.points
    pins = [(P["load_x"], (1, 2)), (P["load_mx"], (1, 2)), (P["load_y"], (0, 2))]
    loads = [PointLoad(P["load_x"], np.array([2.0, 0, 0])), PointLoad(P["load_mx"], np.array([-2.0, 0, 0])),
             PointLoad(P["load_y"], np.array([0, -2.0, 0])), PointLoad(P["load_my"], np.array([0, 2.0, 0]))]
    t0 = time.perf_counter()
    sh = KoiterShell(surf.mesh, HEMI_MAT, options=ShellOptions(prefix="hemif_", petsc_options=LINEAR),
                     bcs=lambda V: pin_points(V, pins), point_loads=loads)
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    sh.solve()
    ux = _point_u(sh, _point_dofs(sh.V, P["load_x"]))[0]
    return {"size": size, "h": _h(surf.mesh), "cells": _ncells(surf.mesh), "u_load_x": float(ux),
            "solve_s": time.perf_counter() - t0, "setup_s": setup}


_HEMI_LEVELS = {"test": (0.7, 0.5, 0.35), "full": (0.7, 0.5, 0.35, 0.25, 0.18)}


def _hemisphere_case(level: str) -> CaseResult:
    t0 = time.perf_counter()
    runs = [_hemisphere_quarter(s) for s in _HEMI_LEVELS[level]]
    det = {"reference": HEMI_REF, "model": "quarter with symmetry terms", "levels": runs}
    err = runs[-1]["rel_error"]
    if level == "full":
        full = _hemisphere_full(0.35)
        quarter = next(r for r in runs if r["size"] == 0.35)
        diff = abs(full["u_load_x"] - quarter["u_load_x"]) / abs(full["u_load_x"])
        det["full_model_check"] = dict(full, quarter_u_load_x=quarter["u_load_x"], rel_difference=diff)
        err = max(err, diff)
    # successive differences (the reference 0.094 is itself ~0.5 % above this model's limit)
    d = [abs(a["u_load_x"] - b["u_load_x"]) for a, b in zip(runs, runs[1:])]
    order = observed_order([r["h"] for r in runs[1:]], d) if len(d) > 1 else None
    return CaseResult("shell-pinched-hemisphere", error=float(err), tolerance=0.02, order=order,
                      wall=time.perf_counter() - t0, details=det)


# --------------------------------------------------------------------------- pinched cylinder

PCYL = dict(R=300.0, length=600.0)
PCYL_MAT = Material(Y=3e6, h=3.0, nu=0.3)
PCYL_P = 1.0
PCYL_REF = 1.8248e-5


def pinched_cylinder(size: float, *, comm=MPI.COMM_WORLD) -> dict:
    """Octant x, y >= 0, 0 <= z <= L/2 of the pinched cylinder (linear: ksponly).

    Diaphragm at z = 0: u_x = u_y = 0 (radial and circumferential), u_z free, rotation free.
    Symmetry planes x = 0, y = 0, z = L/2: the normal displacement component by Dirichlet and
    the weak mirror rotation term; they also remove every rigid mode. The load point
    (R, 0, L/2) lies on two symmetry planes, so the octant carries P/4, radially inward."""
    surf = meshes.build("cylinder", size=size, octant=1, comm=comm, **PCYL)
    mesh, ft, E, P = surf.mesh, surf.facet_tags, surf.edges, surf.points
    t0 = time.perf_counter()
    sh = KoiterShell(
        mesh, PCYL_MAT, options=ShellOptions(prefix="pcyl_", petsc_options=LINEAR),
        bcs=lambda V: (fix_facets(V, ft, E["bottom"], (0, 1)) + fix_facets(V, ft, E["sym_x"], (0,))
                       + fix_facets(V, ft, E["sym_y"], (1,)) + fix_facets(V, ft, E["mid"], (2,))),
        symmetry=[(ft, E["sym_x"], (1.0, 0.0, 0.0)), (ft, E["sym_y"], (0.0, 1.0, 0.0)),
                  (ft, E["mid"], (0.0, 0.0, 1.0))],
        point_loads=[PointLoad(P["load"], np.array([-PCYL_P / 4, 0.0, 0.0]))])
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    sh.solve()
    w = -_point_u(sh, _point_dofs(sh.V, P["load"]))[0]
    return {"size": size, "h": _h(mesh), "cells": _ncells(mesh), "w_load": float(w),
            "rel_error": abs(w - PCYL_REF) / PCYL_REF, "solve_s": time.perf_counter() - t0, "setup_s": setup}


# the test level is a convergence check on coarse meshes (the 2 % needs the full level's);
# measured errors: docs/notes-shell.md
_PCYL_LEVELS = {"test": dict(sizes=(40.0, 30.0, 20.0), tol=0.08),
                "full": dict(sizes=(20.0, 15.0, 10.0, 7.5, 6.0), tol=0.02)}


def _pinched_cylinder_case(level: str) -> CaseResult:
    t0 = time.perf_counter()
    lv = _PCYL_LEVELS[level]
    runs = [pinched_cylinder(s) for s in lv["sizes"]]
    errs = [r["rel_error"] for r in runs]
    # approached from below (the discrete shell is stiffer), the error shrinking at every
    # refinement; otherwise the case fails whatever the last error
    monotone = all(r["w_load"] < PCYL_REF for r in runs) and all(b < a for a, b in zip(errs, errs[1:]))
    order = observed_order([r["h"] for r in runs], errs)
    return CaseResult("shell-pinched-cylinder", error=float(errs[-1] if monotone else math.inf),
                      tolerance=lv["tol"], order=order, expected_order=1.0, wall=time.perf_counter() - t0,
                      details={"reference": PCYL_REF, "model": "octant, 3 symmetry edges, rigid diaphragm",
                               "monotone_from_below": monotone, "levels": runs})


# --------------------------------------------------------------------------- slit annulus (Sze 3.3)

ANN = dict(Ri=6.0, Ro=10.0)
ANN_MAT = Material(Y=2.1e7, h=0.03, nu=0.0)
ANN_Q = 0.8
ANN_REF = {"tip_inner": 13.891, "tip_outer": 17.528}
# our own values at P/P_max = 0.05, mesh size 0.5 (2000 triangles), for the "test" check
ANN_PARTIAL = {"load": 0.05, "size": 0.5, "tip_inner": 2.43871, "tip_outer": 3.35019}


def _annulus(size: float, targets) -> dict:
    surf = meshes.build("annulus", size=size, **ANN)
    mesh, ft, E = surf.mesh, surf.facet_tags, surf.edges
    q = fem.Constant(mesh, np.array([0.0, 0.0, ANN_Q]))
    t0 = time.perf_counter()
    sh = KoiterShell(mesh, ANN_MAT, options=ShellOptions(prefix="ann_", petsc_options=_nonlinear(1e-9)),
                     bcs=lambda V: fix_facets(V, ft, E["slit_fixed"]), clamped=[(ft, E["slit_fixed"])],
                     line_loads=[(ft, E["slit_loaded"], q)])
    setup = time.perf_counter() - t0
    dofs = {k: _point_dofs(sh.V, surf.points[k], surf, "slit_loaded") for k in ANN_REF}
    sh.load_factor.value = 0.0
    rows = []

    def record(lam):
        rows.append({"P/Pmax": lam, **{k: float(_point_u(sh, d)[2]) for k, d in dofs.items()}})

    def apply(s):
        sh.load_factor.value = s
    t0 = time.perf_counter()
    stats = _load_path(sh, apply, targets, ds0=0.05, ds_max=0.25, grow_its=10, at_target=record)
    return {"size": size, "h": _h(mesh), "cells": _ncells(mesh), "loads": rows, "steps": stats["steps"],
            "newton": stats["newton"], "failed_newton": stats["failed_newton"], "cuts": stats["cuts"],
            "solve_s": time.perf_counter() - t0, "setup_s": setup}


def _annulus_case(level: str) -> CaseResult:
    t0 = time.perf_counter()
    if level == "test":
        run = _annulus(1.0, [ANN_PARTIAL["load"]])
        row = run["loads"][-1]
        errs = {k: abs(row[k] - ANN_PARTIAL[k]) / ANN_PARTIAL[k] for k in ANN_REF}
        return CaseResult("shell-slit-annulus", error=float(max(errs.values())), tolerance=0.02,
                          wall=time.perf_counter() - t0,
                          details={"check": "partial load vs our size-0.5 values (regression, not Sze)",
                                   "reference": ANN_PARTIAL, "rel_errors": errs, "run": run})
    runs = [_annulus(s, [0.05, 0.1, 0.25, 0.5, 0.75, 1.0]) for s in (1.0, 0.5)]
    for r in runs:
        row = r["loads"][-1]
        r["rel_errors"] = {k: abs(row[k] - v) / v for k, v in ANN_REF.items()}
        r["error"] = max(r["rel_errors"].values())
    order = observed_order([r["h"] for r in runs], [r["error"] for r in runs])
    return CaseResult("shell-slit-annulus", error=float(runs[-1]["error"]), tolerance=0.02, order=order,
                      wall=time.perf_counter() - t0, details={"reference": ANN_REF, "levels": runs})


# --------------------------------------------------------------------------- CIP penalty

BETAS = (10.0, 20.0, 40.0, 80.0)
_CIP_LEVELS = {"test": dict(roof=1.75, strip=None, kL=None, tol=0.01),
               "full": dict(roof=0.6, strip=0.025, kL=math.pi, tol=0.005)}


def _cip_case(level: str) -> CaseResult:
    """β changed through its Constant on one shell (no recompile).

    Error: the larger relative spread (max - min over β) of the Scordelis–Lo deflection
    (relative to 0.3006) and of the strip-roll radius error (relative to R); tolerance well
    below the Scordelis–Lo 1 % (0.5 % at "full"). "test": the roof only (mesh 1.75); "full":
    the roof at 0.6 and the roll (κ̄L = π, size 0.025). The roof spread shrinks with the mesh
    (irregularly: unstructured meshes); the penalty stiffens, nearly linearly in β, so β is
    part of the discretisation error (ratio spread / |w(β=20) - 0.3006| in the details) and
    vanishes with it. The roll (a zero-energy state, hinges nearly straight) is insensitive.
    Numbers: docs/notes-shell.md.
    """
    t0 = time.perf_counter()
    lv = _CIP_LEVELS[level]
    sh, surf = roof_shell(lv["roof"])
    roof = {}
    for beta in BETAS:
        sh.beta.value = beta
        sh.u.x.array[:] = 0.0
        sh.solve()
        roof[beta] = roof_midside(sh, surf)
    roof_spread = (max(roof.values()) - min(roof.values())) / ROOF_REF
    roof_disc = abs(roof[20.0] - ROOF_REF) / ROOF_REF
    sub = [roof[b] for b in BETAS if b <= 40.0]

    det = {"betas": BETAS, "roof_size": lv["roof"], "roof_w": roof, "roof_spread": roof_spread,
           "roof_spread_beta_10_40": (max(sub) - min(sub)) / ROOF_REF, "roof_discretisation_error": roof_disc,
           "roof_spread_over_discretisation": roof_spread / roof_disc}
    if lv["strip"] is None:  # "test": the roof only (the strip roll is insensitive, see "full")
        return CaseResult("shell-cip-penalty", error=float(roof_spread), tolerance=lv["tol"],
                          wall=time.perf_counter() - t0, details=det)
    p = ROLL
    st, kappa, _, _ = strip_shell(lv["strip"], length=p["length"], b=p["b"], material=p["material"])
    k_end = lv["kL"] / p["length"]
    roll, newton = {}, {}
    for beta in BETAS:
        st.beta.value = beta
        st.u.x.array[:] = 0.0

        def apply(s):
            kappa.value = s * k_end
        stats = _load_path(st, apply, [1.0], ds0=min(1.0, (math.pi / 4) / lv["kL"]),
                           ds_max=min(1.0, (math.pi / 2) / lv["kL"]), predictor=True)
        roll[beta] = roll_error(st, 1.0 / k_end)["error"]
        newton[beta] = stats["newton"]
    roll_spread = max(roll.values()) - min(roll.values())
    err = max(roof_spread, roll_spread)
    det.update({"strip_size": lv["strip"], "strip_kL": lv["kL"], "roll_error": roll, "roll_spread": roll_spread,
                "roll_spread_over_error": roll_spread / roll[20.0], "roll_newton": newton})
    return CaseResult("shell-cip-penalty", error=float(err), tolerance=lv["tol"], wall=time.perf_counter() - t0,
                      details=det)


case("shell-strip-roll", "strip with rest curvature rolls into the cylinder R = 1/κ̄ (clamped edge), h-order")(
    _strip_roll_case)
case("shell-cantilever-moment", "Sze 3.2 cantilever under end moment up to a full circle: tip vs exact")(
    _cantilever_case)
case("shell-scordelis-lo", "Scordelis–Lo roof (linear): midside deflection vs 0.3006, mesh sequence")(
    _scordelis_case)
case("shell-pinched-hemisphere", "pinched hemisphere, quarter model with symmetry edges: 0.094")(
    _hemisphere_case)
case("shell-pinched-cylinder", "pinched cylinder (linear), octant with symmetry edges, diaphragm ends: 1.8248e-5")(
    _pinched_cylinder_case)
case("shell-slit-annulus", "Sze 3.3 slit annular plate, path-followed line load: tip deflections")(
    _annulus_case)
case("shell-cip-penalty", "CIP penalty β ∈ {10..80}: spread of benchmark values vs discretisation error")(
    _cip_case)
