"""Laplace–Beltrami spectra against exact values: the operator every chemistry run uses.

"lb-eigen-sphere": on the unit sphere -Δ has the eigenvalues l(l+1) with multiplicity
2l+1. The first 25 discrete eigenvalues are λ0 = 0 and l = 1..4; the error of a run is the
max relative error over those 24 (l = 1..4). Four combinations of field degree P1/P2 and
geometry order 1/2 are swept over mesh sizes. Expected orders (from theory, confirmed by the runs):
P1 on either geometry 2 (the O(h²) eigenvalue error of P1), P2 on flat facets 2 (the
geometry error dominates: every l is off by the same relative amount), P2 on P2 geometry 4.

Mesh size: the order is fitted against the MEAN cell diameter (``mesh.h`` averaged over
cells), not the max. gmsh's sphere has a few distorted cells at the parametric poles whose
diameter jumps between sizes, so pairwise slopes against the max cell diameter swing widely for
the very same errors while slopes against the mean are steady (docs/notes-verification.md).
Both are kept in the details.

"lb-eigen-dilated": the deformed-metric operator (``surface.metric`` with a displacement)
on a sphere with P2 field and P2 geometry. A uniform dilation u = (λ-1) X must give
l(l+1)/λ²; a rigid rotation u = (Q - I) X must give the undeformed spectrum. Both
displacements are linear in X and therefore interpolated exactly into vector P2 on P2
geometry (isoparametric), so the deformed discrete operators equal λ⁻² K, λ² M and K, M
pointwise at every quadrature point: the discrete identities hold to rounding and are
checked to 1e-12, on top of the comparison with the exact
l(l+1)/λ² (discretisation error).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from mpi4py import MPI
from dolfinx import fem

from shellwave.geometry import meshes
from shellwave.solvers import spectra
from shellwave.verify import CaseResult, Sample, Timer, case, observed_order

LMAX = 4
N_EIG = (LMAX + 1) ** 2  # λ0 plus l = 1..4: 1 + 3 + 5 + 7 + 9 = 25
COMBOS = ((1, 1), (2, 1), (1, 2), (2, 2))  # (field degree, geometry order)
EXPECTED = {(1, 1): 2.0, (2, 1): 2.0, (1, 2): 2.0, (2, 2): 4.0}
SIZES = {"test": (0.2, 0.1), "full": (0.2, 0.1, 0.07, 0.05)}

# About 1.5x the finest-level errors (docs/notes-verification.md): room for another gmsh
# version's mesh, not for a change of order or of a constant by 2. The case tolerance is the
# worst combination's (P1/geom1); the others are in details["P{k}/geom{g}"]["tolerance"].
TOLERANCE = {
    "test": {(1, 1): 2.0e-2, (2, 1): 3.0e-3, (1, 2): 1.7e-2, (2, 2): 3.5e-5},
    "full": {(1, 1): 5.0e-3, (2, 1): 7.5e-4, (1, 2): 4.3e-3, (2, 2): 2.2e-6},
}


def sphere_eigenvalues(lmax: int = LMAX, R: float = 1.0) -> np.ndarray:
    """l(l+1)/R², l = 1..lmax, each repeated 2l+1 times (λ0 = 0 left out)."""
    ls = np.arange(1, lmax + 1)
    return np.repeat(ls * (ls + 1) / R**2, 2 * ls + 1).astype(np.float64)


def max_relative_error(values: np.ndarray, exact: np.ndarray) -> float:
    """Max relative error of the sorted discrete values 1..len(exact) (index 0 is λ0)."""
    return float(np.max(np.abs(values[1:len(exact) + 1] - exact) / exact))


def cell_diameters(mesh) -> tuple[float, float]:
    """(mean, max) of ``mesh.h`` over all cells (collective)."""
    tdim = mesh.topology.dim
    imap = mesh.topology.index_map(tdim)
    h = mesh.h(tdim, np.arange(imap.size_local, dtype=np.int32))
    total = mesh.comm.allreduce(float(h.sum()), op=MPI.SUM)
    hmax = mesh.comm.allreduce(float(h.max()) if h.size else 0.0, op=MPI.MAX)
    return total / imap.size_global, hmax


def _wall(comm, seconds: float) -> float:
    """Slowest rank's time, so results are identical on every rank."""
    return comm.allreduce(seconds, op=MPI.MAX)


def _label(k: int, g: int) -> str:
    return f"P{k}/geom{g}"


@functools.cache
def _measure(level: str) -> dict:
    """Every run of the sphere sweep (cached: run() and sweep() share it, collectively).

    wall = assembly + eigen solve: the mesh build and the form compilation (JIT, cached
    on disk after the first run) are excluded, so the number is the solver's cost.
    """
    if level not in SIZES:
        raise ValueError(f"level={level!r}: allowed levels are {', '.join(SIZES)}")
    exact = sphere_eigenvalues()
    runs: dict[tuple[int, int], list[dict]] = {c: [] for c in COMBOS}
    with Timer() as total:
        for size in SIZES[level]:
            for g in (1, 2):
                mesh = meshes.build("sphere", size=size, order=g).mesh
                hmean, hmax = cell_diameters(mesh)
                for k in (1, 2):
                    forms = spectra.pencil_forms(mesh, degree=k)
                    with Timer() as t:
                        K, M = spectra.assemble_pencil(forms)
                        values = spectra.smallest_eigenvalues(K, M, N_EIG)
                    K.destroy()
                    M.destroy()
                    dofs = forms[0].function_spaces[0].dofmap.index_map.size_global
                    runs[(k, g)].append({"size": size, "h": hmean, "h_max": hmax, "dofs": int(dofs),
                                         "error": max_relative_error(values, exact),
                                         "lambda0": float(values[0]),
                                         "wall": _wall(mesh.comm, t.elapsed)})
    return {"runs": runs, "wall": _wall(MPI.COMM_WORLD, total.elapsed)}


def sweep(level: str) -> list[Sample]:
    """One Sample per (combination, size); wall = assembly + solve (no mesh build, no JIT)."""
    return [Sample(series=_label(k, g),
                   params={"h": r["h"], "h_max": r["h_max"], "dofs": r["dofs"], "size": r["size"]},
                   error=r["error"], wall=r["wall"])
            for (k, g), rs in _measure(level)["runs"].items() for r in rs]


@case("lb-eigen-sphere",
      "Laplace–Beltrami eigenvalues l(l+1) of the unit sphere, l = 1..4, P1/P2 on geometry "
      "order 1/2: max relative error and observed order per combination", sweep=sweep)
def run(level: str) -> CaseResult:
    """error: worst finest-level error (P1/geom1); order: the combination furthest below
    its expected order, so ``passed`` fails if ANY combination loses more than 0.3.
    wall: the whole sweep, mesh builds and JIT included (per-run solver walls in details)."""
    measured = _measure(level)
    runs = measured["runs"]
    details: dict = {"sizes": list(SIZES[level]), "h": "mean cell diameter (see module doc)"}
    worst = None  # (observed - expected, observed, expected, label)
    for (k, g), rs in runs.items():
        hs = [r["h"] for r in rs]
        errs = [r["error"] for r in rs]
        order = observed_order(hs, errs)
        tol = TOLERANCE[level][(k, g)]
        label = _label(k, g)
        details[label] = {
            "h": hs, "h_max": [r["h_max"] for r in rs], "dofs": [r["dofs"] for r in rs],
            "errors": errs, "order": order, "expected_order": EXPECTED[(k, g)],
            "order_vs_h_max": observed_order([r["h_max"] for r in rs], errs),
            "tolerance": tol, "within_tolerance": bool(errs[-1] <= tol),
            "lambda0_max_abs": max(abs(r["lambda0"]) for r in rs),
            "wall": [r["wall"] for r in rs],
        }
        gap = order - EXPECTED[(k, g)] if math.isfinite(order) else -math.inf
        if worst is None or gap < worst[0]:
            worst = (gap, order, EXPECTED[(k, g)], label)
    details["worst_order_combination"] = worst[3]
    error = max(r[-1]["error"] for r in runs.values())
    return CaseResult("lb-eigen-sphere", error=error, tolerance=max(TOLERANCE[level].values()),
                      order=worst[1], expected_order=worst[2], wall=measured["wall"],
                      details=details)


# --------------------------------------------------------------------------- deformed

DILATION = 1.3
ROTATION_AXIS, ROTATION_ANGLE = (1.0, 2.0, 3.0), 0.7
DILATED_SIZE = {"test": 0.2, "full": 0.1}
# about 1.5x the undeformed sphere's P2/geom2 error: the discrete spectrum scales exactly
DILATED_EXACT_TOL = {"test": 5.5e-4, "full": 3.5e-5}
# the discrete identities hold to rounding; the eigen solver's tolerance is 1e-12
IDENTITY_TOL = 1e-12


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """Rodrigues: rotation by ``angle`` about ``axis``."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    W = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * W + (1 - math.cos(angle)) * W @ W


@case("lb-eigen-dilated",
      "deformed-metric Laplace–Beltrami: dilated sphere gives l(l+1)/λ², rotated sphere the "
      "undeformed spectrum (P2 field, P2 displacement, P2 geometry)")
def run_dilated(level: str) -> CaseResult:
    """error = max over the three checks of error/tolerance (so tolerance = 1); each check's
    error and tolerance is in details."""
    if level not in DILATED_SIZE:
        raise ValueError(f"level={level!r}: allowed levels are {', '.join(DILATED_SIZE)}")
    lam = DILATION
    Q = rotation_matrix(ROTATION_AXIS, ROTATION_ANGLE)
    with Timer() as total:
        mesh = meshes.build("sphere", size=DILATED_SIZE[level], order=2).mesh
        V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
        dilation = fem.Function(V, name="u")
        dilation.interpolate(lambda x: (lam - 1.0) * x)
        rotation = fem.Function(V, name="u")
        rotation.interpolate(lambda x: (Q - np.eye(3)) @ x)
        ev = {name: spectra.laplace_beltrami_eigenvalues(mesh, degree=2, n=N_EIG,
                                                         displacement=u)
              for name, u in (("undeformed", None), ("dilated", dilation),
                              ("rotated", rotation))}
    exact = sphere_eigenvalues()
    mu = ev["undeformed"][1:]
    checks = {
        "dilated_vs_exact": (max_relative_error(ev["dilated"], exact / lam**2),
                             DILATED_EXACT_TOL[level]),
        "dilated_vs_undeformed_over_lambda2": (
            float(np.max(np.abs(ev["dilated"][1:] * lam**2 - mu) / mu)), IDENTITY_TOL),
        "rotated_vs_undeformed": (float(np.max(np.abs(ev["rotated"][1:] - mu) / mu)),
                                  IDENTITY_TOL),
    }
    details = {name: {"error": e, "tolerance": t} for name, (e, t) in checks.items()}
    details.update(size=DILATED_SIZE[level], dilation=lam, rotation_axis=ROTATION_AXIS,
                   rotation_angle=ROTATION_ANGLE,
                   undeformed_vs_exact=max_relative_error(ev["undeformed"], exact),
                   lambda0={k: float(v[0]) for k, v in ev.items()})
    error = max(e / t for e, t in checks.values())
    return CaseResult("lb-eigen-dilated", error=error, tolerance=1.0,
                      wall=_wall(mesh.comm, total.elapsed),
                      details=details)
