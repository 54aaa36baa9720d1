"""Time integrators for the surface chemistry: a PETSc TS wrapper and an explicit leapfrog.

``ImplicitTS`` solves F(t, y, ẏ) = 0 for a UFL form F with PETSc TS. The TS type, SNES, KSP and PC all come from the PETSc
options database under the integrator's prefix, so ``-chem_ts_type bdf`` etc. work.

Cost: for a linear implicit part the Jacobian shift·∂F/∂ẏ + ∂F/∂y only changes when the
shift (dt, stage coefficient) or the geometry changes; between such changes the Jacobian is
left untouched, and PETSc keeps the LU factorisation because the matrix state is unchanged.
"""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from petsc4py import PETSc

from shellwave.config import schemes
from shellwave.errors import SolverError
from shellwave.solvers.petsc import reason_name, scoped_options, set_from_options, weak_callback

#: Default PETSc options of each named scheme (users override through the options database).
SCHEMES: dict[str, dict[str, object]] = {
    "cn": {"ts_type": "theta", "ts_theta_theta": 0.5, "ts_theta_endpoint": None},
    "beuler": {"ts_type": "beuler"},
    "bdf2": {"ts_type": "bdf", "ts_bdf_order": 2},
}

_LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def ts_options(scheme: str, linear: bool, prefix: str, petsc_options: dict | None) -> dict[str, object]:
    """The options ImplicitTS sets under ``prefix`` for ``scheme`` (the scene's ``petsc_options``
    over its defaults; the command line's stay in the database and win over both)."""
    user_type = (petsc_options or {}).get("ts_type") or (PETSc.Options().getString(prefix + "ts_type") if PETSc.Options().hasName(prefix + "ts_type") else None)
    # a user-chosen TS type replaces the whole scheme (its theta etc. would conflict)
    defaults = {**({} if user_type else SCHEMES[scheme]), **_LU, "ts_adapt_type": "none"}
    # Linear problems: one linear solve per stage is exact (ksponly: 2 residual
    # assemblies per CN step instead of 3 with a Newton step). Nonlinear: Newton with
    # a plain step (the FHN reaction is mild; a line search would waste assemblies).
    if linear:
        defaults.update({"snes_type": "ksponly"})
    else:
        defaults.update({"snes_type": "newtonls", "snes_linesearch_type": "basic"})
    defaults.update(petsc_options or {})
    return defaults


def direct_solve_options(petsc_options: dict | None) -> dict[str, object]:
    """The options IMEXBDF2's KSP sets (an LU by MUMPS unless the scene's say otherwise)."""
    return {**_LU, **(petsc_options or {})}


class ImplicitTS:
    """PETSc TS for F(t, y, ẏ) = 0 with F given as a UFL form.

    ``y`` and ``ydot`` are the Functions the forms are written in; the integrator owns its
    own solution vector, copies stage values into them and writes the accepted state back
    into ``y`` after every step.
    """

    def __init__(
        self,
        F: ufl.Form,
        y: fem.Function,
        ydot: fem.Function,
        *,
        dt: float,
        scheme: str,
        linear: bool = False,
        t0: float = 0.0,
        prefix: str = "chem_",
        petsc_options: dict | None = None,
        form_compiler_options: dict | None = None,
    ):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme: '{scheme}' is not one of {sorted(SCHEMES)}")
        V = y.function_space
        comm = V.mesh.comm
        self.y, self.ydot, self.linear = y, ydot, linear
        self._shift = fem.Constant(V.mesh, PETSc.ScalarType(0.0))
        du = ufl.TrialFunction(V)
        jac = self._shift * ufl.derivative(F, ydot, du) + ufl.derivative(F, y, du)
        fco = form_compiler_options or {}
        self._F = fem.form(F, form_compiler_options=fco)
        self._J = fem.form(jac, form_compiler_options=fco)
        self.A = fem_petsc.create_matrix(self._J)
        self.x = fem_petsc.create_vector(V)
        fem_petsc.assign(y, self.x)
        self._last_shift = None
        self.jacobian_assemblies = 0

        self.ts = PETSc.TS().create(comm)
        self.ts.setOptionsPrefix(prefix)
        defaults = ts_options(scheme, linear, prefix, petsc_options)
        self.ts.setIFunction(weak_callback(self._ifunction), fem_petsc.create_vector(V))
        self.ts.setIJacobian(weak_callback(self._ijacobian), self.A, self.A)
        self.ts.setTime(t0)
        self.ts.setTimeStep(dt)
        self.ts.setMaxTime(1e300)
        self.ts.setMaxSteps(2**31 - 1)
        self.ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
        self.ts.setErrorIfStepFails(False)
        set_from_options(self.ts, prefix, defaults)
        # the factor reads its mat_mumps_* options at the first factorisation, inside a step
        self._scope = (prefix, dict(petsc_options or {}))
        self.ts.setSolution(self.x)
        self.ts.setUp()

    # -- state -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.ts.getTime()

    @property
    def dt(self) -> float:
        return self.ts.getTimeStep()

    def set_state(self, y: fem.Function, t: float | None = None) -> None:
        fem_petsc.assign(y, self.x)
        if t is not None:
            self.ts.setTime(t)

    def geometry_changed(self) -> None:
        """The forms' coefficients changed (e.g. a new displacement): rebuild the Jacobian."""
        self._last_shift = None

    def set_dt(self, dt: float) -> None:
        self.ts.setTimeStep(dt)

    def history(self) -> dict:
        return {}

    def restore_history(self, h: dict) -> None:
        pass

    # -- PETSc callbacks -----------------------------------------------------------------
    def _load(self, x, f: fem.Function) -> None:
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        fem_petsc.assign(x, f)

    def _ifunction(self, ts, t, x, xdot, f):
        self._load(x, self.y)
        self._load(xdot, self.ydot)
        with f.localForm() as fl:
            fl.set(0.0)
        fem_petsc.assemble_vector(f, self._F)
        f.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def _ijacobian(self, ts, t, x, xdot, shift, J, P):
        if self.linear and shift == self._last_shift:
            return  # unchanged matrix: PETSc keeps the factorisation
        self._load(x, self.y)
        self._load(xdot, self.ydot)
        self._shift.value = shift
        P.zeroEntries()
        fem_petsc.assemble_matrix(P, self._J)
        P.assemble()
        self._last_shift = shift
        self.jacobian_assemblies += 1

    # -- stepping ------------------------------------------------------------------------
    def step(self) -> None:
        with scoped_options(*self._scope):
            self.ts.step()
        reason = self.ts.getConvergedReason()
        if reason < 0:
            snes = self.ts.getSNES()
            raise SolverError(
                f"TS step failed at t={self.t:.6g}: {reason_name(PETSc.TS.ConvergedReason, reason)}"
                f" (SNES: {reason_name(PETSc.SNES.ConvergedReason, snes.getConvergedReason())})"
            )
        if not np.isfinite(self.x.norm()):
            raise SolverError(f"TS step produced a non-finite state at t={self.t:.6g}")
        fem_petsc.assign(self.x, self.y)
        self.y.x.scatter_forward()


class IMEXBDF2:
    """Semi-implicit BDF2 (SBDF2) for M ẏ + L y = R(y): L implicit, R explicit.

    M (3yⁿ⁺¹ - 4yⁿ + yⁿ⁻¹)/(2dt) + L yⁿ⁺¹ = 2R(yⁿ) - R(yⁿ⁻¹), started by one IMEX Euler
    step. Written here rather than with TS ARKIMEX because ARKIMEX adds the explicit part
    G to the stages as a rate, which requires an identity mass matrix; a consistent FE mass
    would scale the reaction by M (the Nagumo front then runs at a wrong speed:
    docs/notes-solvers.md).
    The system matrix is constant for fixed dt and geometry: one factorisation per run.
    F must be linear in (y, ẏ); M = ∂F/∂ẏ and L = ∂F/∂y are derived from it.
    """

    def __init__(self, F: ufl.Form, G: ufl.Form, y: fem.Function, ydot: fem.Function, *, dt: float,
                 t0: float = 0.0, prefix: str = "chem_", petsc_options: dict | None = None,
                 form_compiler_options: dict | None = None):
        V = y.function_space
        du = ufl.TrialFunction(V)
        fco = form_compiler_options or {}
        self.y, self.dt, self.t = y, dt, t0
        self._M = fem.form(ufl.derivative(F, ydot, du), form_compiler_options=fco)
        self._L = fem.form(ufl.derivative(F, y, du), form_compiler_options=fco)
        self._G = fem.form(G, form_compiler_options=fco)
        self.A = fem_petsc.create_matrix(self._L)
        self.Mmat = fem_petsc.create_matrix(self._M)
        self.ksp = PETSc.KSP().create(V.mesh.comm)
        self.ksp.setOptionsPrefix(prefix)
        set_from_options(self.ksp, prefix, direct_solve_options(petsc_options))
        self._scope = (prefix, dict(petsc_options or {}))  # for the factor, as in ImplicitTS
        self.x = fem_petsc.create_vector(V)
        self.x_prev = self.x.duplicate()
        self.r = self.x.duplicate()
        self.r_prev = self.x.duplicate()
        self.b = self.x.duplicate()
        self._w = self.x.duplicate()
        self._order = None  # 1 after the first (Euler) step, None when the operator is stale
        self.jacobian_assemblies = 0
        fem_petsc.assign(y, self.x)
        self.steps = 0

    def set_state(self, y: fem.Function, t: float | None = None) -> None:
        fem_petsc.assign(y, self.x)
        self.steps = 0  # restart with an Euler step: no yⁿ⁻¹ for the new state
        if t is not None:
            self.t = t

    def geometry_changed(self) -> None:
        self._order = None

    def set_dt(self, dt: float) -> None:
        if dt != self.dt:
            self.dt, self._order, self.steps = dt, None, 0  # restart BDF2 with an Euler step

    def history(self) -> dict:
        """yⁿ⁻¹, R(yⁿ⁻¹) and the step count (what a restart needs to continue BDF2 exactly)."""
        return {"x_prev": self.x_prev.getArray().copy(), "r_prev": self.r_prev.getArray().copy(),
                "steps": self.steps}

    def restore_history(self, h: dict) -> None:
        self.x_prev.getArray()[:] = h["x_prev"]
        self.r_prev.getArray()[:] = h["r_prev"]
        self.steps = int(h["steps"])

    def _operator(self, order: int) -> None:
        a = 1.0 / self.dt if order == 1 else 1.5 / self.dt
        self.Mmat.zeroEntries()
        fem_petsc.assemble_matrix(self.Mmat, self._M)
        self.Mmat.assemble()
        self.A.zeroEntries()
        fem_petsc.assemble_matrix(self.A, self._L)
        self.A.assemble()
        self.A.axpy(a, self.Mmat)
        self.ksp.setOperators(self.A)
        self._order = order
        self.jacobian_assemblies += 1

    def _explicit(self, x, out) -> None:
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        fem_petsc.assign(x, self.y)
        with out.localForm() as ol:
            ol.set(0.0)
        fem_petsc.assemble_vector(out, self._G)
        out.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    @property
    def _stale(self) -> bool:
        return self._order is None

    def step(self) -> None:
        order = 1 if self.steps == 0 else 2
        if self._stale or self._order != order:
            self._operator(order)
        self._explicit(self.x, self.r)
        dt = self.dt
        if order == 1:
            self.Mmat.mult(self.x, self.b)  # M yⁿ/dt + R(yⁿ)
            self.b.scale(1.0 / dt)
            self.b.axpy(1.0, self.r)
        else:
            self._w.set(0.0)  # M (4yⁿ - yⁿ⁻¹)/(2dt) + 2R(yⁿ) - R(yⁿ⁻¹)
            self._w.axpy(2.0 / dt, self.x)
            self._w.axpy(-0.5 / dt, self.x_prev)
            self.Mmat.mult(self._w, self.b)
            self.b.axpy(2.0, self.r)
            self.b.axpy(-1.0, self.r_prev)
        self.x.copy(self.x_prev)
        self.r.copy(self.r_prev)
        with scoped_options(*self._scope):
            self.ksp.solve(self.b, self.x)
        reason = self.ksp.getConvergedReason()
        if reason < 0:
            raise SolverError(f"IMEX step failed at t={self.t:.6g}: KSP {reason_name(PETSc.KSP.ConvergedReason, reason)}")
        if not np.isfinite(self.x.norm()):
            raise SolverError(f"IMEX step produced a non-finite state at t={self.t + dt:.6g}: the explicit "
                              f"reaction is unstable at dt={dt:g}; reduce time.dt")
        self.t += dt
        self.steps += 1
        fem_petsc.assign(self.x, self.y)
        self.y.x.scatter_forward()


class Leapfrog:
    """Explicit centred scheme for c_tt + α c_t = -γ² M_L⁻¹ K c with a lumped (P1) mass.

    (c⁺ - 2c + c⁻)/dt² + α (c⁺ - c⁻)/(2 dt) = -γ² M_L⁻¹ K c, started by a Taylor step.
    Stable for dt ≤ 2 / (γ √λ_max(M_L⁻¹K)); a larger dt is refused.
    """

    def __init__(self, K: fem.Form, lumped_mass: fem.Form, *, gamma: float, alpha: float, dt: float,
                 t0: float = 0.0):
        self.K = fem_petsc.assemble_matrix(K)
        self.K.assemble()
        self.mass = fem_petsc.assemble_vector(lumped_mass)
        self.mass.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        if self.mass.min()[1] <= 0.0:
            raise SolverError("leapfrog: lumped mass has non-positive entries (use P1 elements)")
        self.gamma, self.alpha, self.dt, self.t = gamma, alpha, dt, t0
        self.lambda_max = self._lambda_max()
        self.dt_max = 2.0 / (gamma * math.sqrt(self.lambda_max))
        if dt > self.dt_max:
            raise SolverError(
                f"time.dt={dt:.4g} exceeds the leapfrog stability bound dt_max={self.dt_max:.4g} "
                f"(= 2/(γ√λ_max), λ_max={self.lambda_max:.4g}); use dt <= {self.dt_max:.4g} or an implicit scheme"
            )
        self.c = self.mass.duplicate()
        self.c_prev = self.mass.duplicate()
        self._work = self.mass.duplicate()

    def _lambda_max(self) -> float:
        """Largest eigenvalue of M_L⁻¹K (SLEPc, generalised Hermitian, mass diagonal)."""
        from slepc4py import SLEPc

        M = PETSc.Mat().createAIJ(self.K.getSizes(), comm=self.K.comm)
        M.setPreallocationNNZ(1)
        M.setDiagonal(self.mass)
        M.assemble()
        eps = SLEPc.EPS().create(self.K.comm)
        eps.setOperators(self.K, M)
        eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.LARGEST_REAL)
        eps.setDimensions(1)
        eps.setTolerances(1e-8, 500)
        eps.getST().setType(SLEPc.ST.Type.SHIFT)
        eps.solve()
        if eps.getConverged() < 1:
            raise SolverError("leapfrog: SLEPc did not find λ_max for the stability bound")
        lam = eps.getEigenvalue(0).real
        eps.destroy()
        M.destroy()
        # Krylov estimates approach λ_max from below: keep a small safety margin.
        return lam * (1.0 + 1e-6)

    def _accel(self, c, out) -> None:
        self.K.mult(c, out)
        out.pointwiseDivide(out, self.mass)
        out.scale(-self.gamma**2)

    def start(self, c0: PETSc.Vec, v0: PETSc.Vec) -> None:
        """c⁻ chosen so that the centred scheme reproduces c(0) and c_t(0) (Taylor)."""
        c0.copy(self.c)
        self._accel(c0, self._work)
        self._work.axpy(-self.alpha, v0)
        # c(-dt) = c0 - dt v0 + dt²/2 a0
        c0.copy(self.c_prev)
        self.c_prev.axpy(-self.dt, v0)
        self.c_prev.axpy(0.5 * self.dt**2, self._work)

    def step(self) -> None:
        dt, a = self.dt, self.alpha
        self._accel(self.c, self._work)
        # c⁺ (1 + α dt/2) = 2c - (1 - α dt/2) c⁻ + dt² acc
        self._work.scale(dt * dt)
        self._work.axpy(2.0, self.c)
        self._work.axpy(-(1.0 - 0.5 * a * dt), self.c_prev)
        self._work.scale(1.0 / (1.0 + 0.5 * a * dt))
        self.c.copy(self.c_prev)
        self._work.copy(self.c)
        self.t += dt
        if not np.isfinite(self.c.norm()):
            raise SolverError(f"leapfrog produced a non-finite state at t={self.t:.6g}")

    def velocity(self, out: PETSc.Vec) -> None:
        """Backward-difference velocity (c - c⁻)/dt, for diagnostics."""
        self.c.copy(out)
        out.axpy(-1.0, self.c_prev)
        out.scale(1.0 / self.dt)


class StepController:
    """Error-controlled step size for a second-order integrator (CN, BDF2), from its own
    accepted states: the local error of the step tₙ → tₙ₊₁ is estimated as C h³ y''' with
    y''' taken from the cubic through yₙ₋₂ … yₙ₊₁ (variable steps: divided differences),
    C = 1/12 (CN) or 2/9 (BDF2). In the weighted RMS norm of PETSc TSAdapt (atol = rtol =
    ``tol``) an error ``err`` > 1 is too large; the next step is h·clip(0.9 err^(-1/3), 0.2, 2).

    The estimator keeps its history in plain arrays (``state``/``set_state``), so a
    checkpointed run resumes with the same steps as an uninterrupted one.
    """

    def __init__(self, scheme: str, tol: float, comm):
        if scheme not in schemes.ERROR_CONSTANTS:
            raise ValueError(f"StepController: scheme '{scheme}' has no error constant")
        self.C, self.tol, self.comm = schemes.ERROR_CONSTANTS[scheme], tol, comm
        self.times: list[float] = []
        self.states: list[np.ndarray] = []

    def push(self, t: float, y: np.ndarray) -> None:
        """An accepted state (owned entries only)."""
        self.times = (self.times + [float(t)])[-3:]
        self.states = (self.states + [np.array(y, copy=True)])[-3:]

    def error(self, t: float, y: np.ndarray) -> float | None:
        """Weighted local error of the step from the last pushed state to (t, y); None while
        fewer than three states are known."""
        if len(self.times) < 3:
            return None
        ts = [*self.times, float(t)]
        # third divided difference: y''' ≈ 6 f[t0, t1, t2, t3]
        d = [*self.states, y]
        for k in range(1, 4):
            d = [(d[i + 1] - d[i]) / (ts[i + k] - ts[i]) for i in range(len(d) - 1)]
        h = ts[3] - ts[2]
        est = self.C * h**3 * 6.0 * d[0]
        w = est / (self.tol * (1.0 + np.abs(y)))
        n = self.comm.allreduce(w.size)
        return math.sqrt(self.comm.allreduce(float(w @ w)) / max(n, 1))

    def factor(self, err: float | None) -> float:
        """Step-size factor for the next step."""
        if err is None:
            return 1.0
        if err == 0.0:
            return 2.0
        return min(2.0, max(0.2, 0.9 * err ** (-1.0 / 3.0)))

    def state(self) -> dict:
        return {"times": list(self.times), "states": [s.copy() for s in self.states]}

    def set_state(self, s: dict) -> None:
        self.times = [float(t) for t in s["times"]]
        self.states = [np.array(a, copy=True) for a in s["states"]]
