"""Laplace–Beltrami spectra of a (possibly deformed) surface.

The spectrum of -Δ is the sharpest check of the operator the chemistry uses: the stiffness
and mass forms are built from the same densities (``surface.py``) as the time steppers, so
an error in the deformed metric, the quadrature or the geometry order shows up here as a
wrong eigenvalue with a known exact value (sphere: l(l+1)/R²).

We solve the generalised symmetric problem K x = λ M x with SLEPc (GHEP) in
shift-and-invert mode: the smallest eigenvalues of a Laplacian are the worst separated
ones for a plain Krylov method, and (K - σM)^-1 turns them into the best separated. With
σ slightly below 0, K - σM is positive definite although K has the constants as its null
space on a closed surface, so no null-space handling is needed and λ0 = 0 comes out as an
ordinary eigenvalue.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from petsc4py import PETSc
from slepc4py import SLEPc

from shellwave.errors import SolverError
from shellwave.physics.surface import dirichlet_energy_density, mass_density, metric
from shellwave.solvers.petsc import set_from_options

#: Defaults of the eigen solver; ``-lb_eps_*`` / ``-lb_st_*`` options override them.
PREFIX = "lb_"
_DEFAULTS: dict[str, object] = {
    "st_ksp_type": "preonly",
    "st_pc_type": "lu",
    "st_pc_factor_mat_solver_type": "mumps",
}


def pencil_forms(mesh, *, degree: int, displacement: fem.Function | None = None,
                 quadrature_degree: int | None = None) -> tuple[fem.Form, fem.Form]:
    """Compiled stiffness and mass forms of -Δ on x = X + u in Lagrange P``degree``.

    Separate from the assembly so callers can time assembly + solve without the JIT. The
    quadrature default 2·degree + 2 matches ``chemistry.py``, so this is the operator the
    time steppers see.
    """
    V = fem.functionspace(mesh, ("Lagrange", degree))
    c, p = ufl.TrialFunction(V), ufl.TestFunction(V)
    g = metric(mesh, displacement)
    q = quadrature_degree or 2 * degree + 2
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": q})
    K = fem.form(dirichlet_energy_density(g, c, p) * dx)
    M = fem.form(mass_density(g, c, p) * dx)
    return K, M


def assemble_pencil(forms: tuple[fem.Form, fem.Form]) -> tuple[PETSc.Mat, PETSc.Mat]:
    """Assembled (K, M); no boundary conditions (closed surfaces, or natural BCs)."""
    mats = []
    for f in forms:
        A = fem_petsc.assemble_matrix(f)
        A.assemble()
        mats.append(A)
    return mats[0], mats[1]


def smallest_eigenvalues(K: PETSc.Mat, M: PETSc.Mat, n: int, *, target: float = -0.1,
                         tol: float = 1e-12) -> np.ndarray:
    """The n eigenvalues of K x = λ M x nearest to ``target`` (below the spectrum), sorted.

    The tolerance is tight because a P2 field on P2 geometry reaches relative eigenvalue
    errors of 1e-9 on fine meshes and runs on different rank counts are compared to 1e-10.
    Rank 0's values are broadcast, so every rank returns the same array bit for bit.
    """
    if n < 1:
        raise ValueError(f"n={n} must be >= 1")
    comm = K.getComm().tompi4py()
    eps = SLEPc.EPS().create(K.getComm())
    try:
        eps.setOptionsPrefix(PREFIX)
        eps.setOperators(K, M)
        eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
        eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
        eps.setDimensions(nev=n)
        eps.setTarget(target)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        eps.setTolerances(tol=tol, max_it=200)
        st = eps.getST()
        st.setType(SLEPc.ST.Type.SINVERT)
        st.setShift(target)
        set_from_options(eps, PREFIX, _DEFAULTS)
        eps.solve()
        nconv = eps.getConverged()
        if nconv < n:
            raise SolverError(f"eigen solver: {nconv} of {n} eigenpairs converged "
                              f"(reason {eps.getConvergedReason()})")
        values = np.sort(np.array([eps.getEigenvalue(i).real for i in range(nconv)]))[:n]
    finally:
        eps.destroy()
    return comm.bcast(values, root=0)


def laplace_beltrami_eigenvalues(mesh, *, degree: int, n: int,
                                 displacement: fem.Function | None = None,
                                 quadrature_degree: int | None = None) -> np.ndarray:
    """The n smallest eigenvalues of -Δ on the surface x = X + u (u = ``displacement``).

    Collective on ``mesh.comm``; the same sorted real array on every rank. On a closed
    surface the first value is the constant mode, 0 up to the solver tolerance.
    """
    K, M = assemble_pencil(pencil_forms(mesh, degree=degree, displacement=displacement,
                                        quadrature_degree=quadrature_degree))
    try:
        return smallest_eigenvalues(K, M, n)
    finally:
        K.destroy()
        M.destroy()
