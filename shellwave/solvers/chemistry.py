"""The chemistry's solver: one reaction–diffusion model (shellwave.physics.reaction_diffusion)
on one surface, advanced in time by one scheme.

The surface is x = X + u; with ``displacement=None`` the reference mesh's own operator is used
and u does not enter any form (nothing about a deformation is compiled or assembled). Both
unknowns live in one blocked Lagrange space (value shape (2,)), so every scheme works on one
monolithic system.

Schemes: "cn" (Crank–Nicolson, TS theta), "bdf2", "beuler" (L-stable, for stiff runs),
"imex" (FHN: diffusion and the linear w-coupling implicit, cubic reaction explicit;
semi-implicit BDF2 with one factorisation per run), "leapfrog" (telegraph, P1 only, lumped mass, explicit, CFL-checked).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from petsc4py import PETSc

from shellwave.config import schemes
from shellwave.config.scenes import check_value
from shellwave.errors import InputError, SolverError
from shellwave.physics import reaction_diffusion
from shellwave.physics.reaction_diffusion import Model
from shellwave.physics.surface import dirichlet_energy_density, mass_density, metric
from shellwave.solvers.timestepping import IMEXBDF2, ImplicitTS, Leapfrog


class SurfaceChemistry:
    """One chemistry model on one surface, advanced by one scheme.

    ``state`` holds (c, second field); ``c`` is a scalar Function kept in sync for output
    and diagnostics. ``displacement`` (a vector Function on the mesh) describes the deformed
    surface whose Laplace–Beltrami operator is used; call ``geometry_changed()`` after
    changing its values.
    """

    def __init__(self, mesh, model: Model, *, dt: float, degree: int = 1, scheme: str | None = None,
                 displacement: fem.Function | None = None, t0: float = 0.0, prefix: str = "chem_",
                 petsc_options: dict | None = None, quadrature_degree: int | None = None):
        scheme = scheme or schemes.default(model.name)
        check_value("chemistry.degree", degree)
        check_value("time.dt", dt)
        schemes.check(model.name, scheme, degree)
        self.mesh, self.model, self.scheme, self.degree = mesh, model, scheme, degree
        self.V = fem.functionspace(mesh, ("Lagrange", degree))
        self.W = fem.functionspace(mesh, ("Lagrange", degree, (2,)))
        self._sub = [self.W.sub(i).collapse()[1] for i in range(2)]
        self.state = fem.Function(self.W, name="state")
        self.c = fem.Function(self.V, name="c")
        self.second = fem.Function(self.V, name=model.fields[1])
        self.displacement = displacement
        self.g = metric(mesh, displacement)
        qd = quadrature_degree or 2 * degree + 2
        self.dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": qd})
        # cubic reaction times a test function: exact for affine P_k at degree 4k
        self.dx_reaction = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": max(qd, 4 * degree)})
        self._total_form = fem.form(self.g.area * self.c * self.dx)
        self._integrator = self._build(dt, t0, prefix, petsc_options)

    # -- forms ----------------------------------------------------------------------------
    def _build(self, dt, t0, prefix, petsc_options):
        m, g = self.model, self.g
        if self.scheme == "leapfrog":
            c, p = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)
            K = fem.form(dirichlet_energy_density(g, c, p) * self.dx)
            lumped = fem.form(mass_density(g, 1.0, p) * self.dx)
            lf = Leapfrog(K, lumped, gamma=m.gamma, alpha=m.alpha, dt=dt, t0=t0)
            self._lf_vecs = (fem_petsc.create_vector(self.V), fem_petsc.create_vector(self.V))
            return lf
        y, ydot = self.state, fem.Function(self.W)
        self.constants = reaction_diffusion.constants(self.mesh, m)
        F, reaction = reaction_diffusion.weak_form(m, g, y, ydot, ufl.TestFunctions(self.W), self.dx,
                                                   self.dx_reaction, self.constants)
        linear = reaction is None
        if reaction is not None:
            if self.scheme == "imex":
                return IMEXBDF2(F, reaction, y, ydot, dt=dt, t0=t0, prefix=prefix,
                                petsc_options=petsc_options)
            F = F - reaction
        return ImplicitTS(F, y, ydot, linear=linear, dt=dt, t0=t0, scheme=self.scheme,
                          prefix=prefix, petsc_options=petsc_options)

    # -- state ----------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self._integrator.t

    @property
    def dt(self) -> float:
        return self._integrator.dt

    @property
    def num_dofs(self) -> int:
        im = self.V.dofmap.index_map
        return im.size_global * 2

    def set_initial(self, c0: Callable, second: Callable | None = None) -> None:
        """Set c and the second field (v for telegraph, w for FHN; default 0) from callables."""
        self.c.interpolate(c0)
        if second is None:
            self.second.x.array[:] = 0.0
        else:
            self.second.interpolate(second)
        self._push()

    def set_fields(self, c: np.ndarray, second: np.ndarray, t: float | None = None) -> None:
        """Set the local dof arrays (owned + ghost) of c and the second field."""
        self.c.x.array[:] = c
        self.second.x.array[:] = second
        self._push(t)

    def _push(self, t: float | None = None) -> None:
        for f, idx in zip((self.c, self.second), self._sub):
            self.state.x.array[idx] = f.x.array
        self.state.x.scatter_forward()
        if self.scheme == "leapfrog":
            c0, v0 = self._lf_vecs
            fem_petsc.assign(self.c, c0)
            fem_petsc.assign(self.second, v0)
            self._integrator.start(c0, v0)
            if t is not None:
                self._integrator.t = t
        else:
            self._integrator.set_state(self.state, t)

    def _pull(self) -> None:
        if self.scheme == "leapfrog":
            lf = self._integrator
            fem_petsc.assign(lf.c, self.c)
            lf.velocity(self._lf_vecs[1])
            fem_petsc.assign(self._lf_vecs[1], self.second)
            self.c.x.scatter_forward()
            self.second.x.scatter_forward()
            return
        for f, idx in zip((self.c, self.second), self._sub):
            f.x.array[:] = self.state.x.array[idx]

    def step(self) -> None:
        self._integrator.step()
        self._pull()

    def geometry_changed(self) -> None:
        """The displacement changed: the operators must be rebuilt at the next step."""
        if self.scheme == "leapfrog":
            raise InputError("chemistry.scheme: leapfrog assumes a fixed geometry; use 'cn' for coupled runs")
        self._integrator.geometry_changed()

    def set_dt(self, dt: float) -> None:
        """Change the step (step cutting in the coupled driver); not for leapfrog."""
        if self.scheme == "leapfrog":
            raise InputError("chemistry.scheme: leapfrog has a fixed (CFL-bound) step; use 'cn' to allow step cutting")
        self._integrator.set_dt(dt)

    def snapshot(self) -> dict:
        """Local state (c, second field, t, multistep history): restore() returns to it exactly."""
        return {"c": self.c.x.array.copy(), "second": self.second.x.array.copy(), "t": self.t,
                "history": self._integrator.history() if self.scheme != "leapfrog" else {}}

    def restore(self, snap: dict) -> None:
        self.set_fields(snap["c"], snap["second"], snap["t"])
        if self.scheme != "leapfrog":
            self._integrator.restore_history(snap["history"])

    def carry_with_area(self, u_before: np.ndarray) -> None:
        """Carry the densities across a change of the geometry from ``u_before`` to the
        displacement's current value so that every ∫ φ q dA is unchanged: q ← M(u)⁻¹ M(u_before) q,
        the exact step of ∂_t(J q) = 0 while the surface moves (coupling.wave_form =
        "conservative"). Telegraph: q = c_t, so (1/J) ∂_t(J c_t) + α c_t = γ² Δc; without it
        (the material form J c_tt) a surface whose area shrinks where c rises drains ∫ c_t dA by
        ∫ c_t ∂_t(dA) at every step. FHN: q = c and w, amounts per area, so
        (1/J) ∂_t(J c) = γ² Δc + f(c) − w and (1/J) ∂_t(J w) = ε(c − κw): a contracting surface
        concentrates both (IMEX BDF2's yⁿ⁻¹ is carried too, so its history is on the surface
        of the coming step). Built on first use."""
        if self.displacement is None or self.scheme == "leapfrog":
            raise InputError("coupling.wave_form: 'conservative' needs a deforming surface and a scheme other than leapfrog")
        fhn = self.model.name != "telegraph"
        if not hasattr(self, "_carry"):
            geom = fem.Function(self.displacement.function_space)
            space = self.W if fhn else self.V
            q, p = ufl.TrialFunction(space), ufl.TestFunction(space)
            form = fem.form(mass_density(metric(self.mesh, geom), ufl.inner(q, p), 1.0) * self.dx)
            A = fem_petsc.create_matrix(form)
            ksp = PETSc.KSP().create(self.mesh.comm)
            ksp.setType("cg")
            ksp.getPC().setType("jacobi")
            ksp.setTolerances(rtol=1e-12, atol=0.0, max_it=1000)
            self._carry = (geom, form, A, ksp, [A.createVecLeft() for _ in range(2)])
        geom, form, A, ksp, rhs = self._carry
        integ = self._integrator
        if not fhn:
            vecs = [self.second.x.petsc_vec]
        elif isinstance(integ, IMEXBDF2):
            vecs = [integ.x, integ.x_prev]
        else:
            fem_petsc.assign(self.state, integ.x)
            vecs = [integ.x]
        for vals in (u_before, None):
            geom.x.array[:] = self.displacement.x.array if vals is None else vals
            A.zeroEntries()
            fem_petsc.assemble_matrix(A, form)
            A.assemble()
            if vals is not None:
                for v, b in zip(vecs, rhs):
                    A.mult(v, b)
        ksp.setOperators(A)
        for v, b in zip(vecs, rhs):
            ksp.solve(b, v)  # the old values are the initial guess
            if ksp.getConvergedReason() <= 0:
                raise SolverError(f"wave_form: the mass solve did not converge ({ksp.getConvergedReason()})")
            v.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        if not fhn:
            self._push()
            return
        # not set_state, which would restart BDF2; its R(yⁿ⁻¹) = ∫ J f φ is an amount: unchanged
        fem_petsc.assign(integ.x, self.state)
        self._pull()

    def total(self) -> float:
        """Total concentration ∫ c dA on the current surface."""
        local = fem.assemble_scalar(self._total_form)
        return self.mesh.comm.allreduce(local)

    @property
    def jacobian_assemblies(self) -> int:
        return getattr(self._integrator, "jacobian_assemblies", 0)
