"""Chemo-mechanical coupling by operator splitting (docs/model.md §1.5).

One coupled step of length Δt:

    1. the shell is brought to equilibrium for a concentration c_g (rest geometry ā(c_g), b̄(c_g)),
    2. the chemistry advances from tⁿ to tⁿ⁺¹ on the surface X + u (deformation-sensitive
       mode) or on the reference surface (deformation-insensitive mode).

The shell is quasi-static (τ_m ≪ τ_w): its sub-step is a projection onto equilibrium, so
a symmetric (Strang) composition B(Δt/2) A(Δt) B(Δt/2) amounts to evaluating the geometry
at the step's midpoint. Splittings:

* "lie":    c_g = cⁿ (geometry lagged by a step; first order in Δt),
* "strang": c_g = c^{n+1/2} extrapolated to second order: cⁿ + Δt/2 vⁿ for the telegraph
  equation (v = c_t is part of its state), (3cⁿ − cⁿ⁻¹)/2 for FHN; second order in Δt.

Either way one shell solve per step (plus one at output times, so that written u belongs to
the written c). In insensitive mode the chemistry does not see u, nothing deformation-related
is compiled into it, and the shell is solved at c^{n+1}.

Each shell solve starts from the extrapolation 2uⁿ − uⁿ⁻¹ and is attempted cheapest first by a
``ShellSolveLadder`` (shellwave.solvers.shell_ladder: kept LU, fresh Jacobian, Newton,
overdamped relaxation; decisions from iteration counts and residuals only, so the same command
gives the same numbers; the wall times in ``StepTimes`` are only reported). A failure of the
shell or of the chemistry cuts the step (state restored, two half steps, at most ``max_cuts``
levels) with a log line; beyond that the step fails with the solvers' reasons.

Multirate (``shell_every`` = k > 1, scene coupling.shell_every): the shell is solved at every
k-th step only, as one step of the span since its last solve; the steps between see u
extrapolated linearly in time through the last two solves, and each solve's distance from that
extrapolation is reported as the multirate error estimate. It suits runs whose Δt the chemistry
sets rather than the pace of the shape (docs/performance.md, "Multirate steps").

With ``adaptive_tol`` (scene: time.adaptive, time.tol) a step is taken as error-controlled
substeps Δt/2^k (``CoupledShell._adaptive_step``, estimator timestepping.StepController).

Rigid modes of a free shell are removed by the viscous increment η/(2Δt)‖u − uⁿ‖² (the
overdamped dynamics of the paper): the activation is self-equilibrated, so the drag sums to
zero and no rigid drift is produced; its relaxation time η/(Yh/ℓ²) is kept far below τ_w.
"""

from __future__ import annotations

import logging
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from shellwave.solvers.chemistry import SurfaceChemistry
from shellwave.config.scenes import check_value
from shellwave.errors import InputError, SolverError
from shellwave.physics.koiter import Activation, Material
from shellwave.solvers.shell import KoiterShell, ShellOptions
from shellwave.solvers.timestepping import StepController
from shellwave.solvers.petsc import reason_name
from shellwave.solvers.shell_ladder import CHORD, ShellSolveLadder

log = logging.getLogger("shellwave")


@dataclass
class CouplingOptions:
    mode: str = "sensitive"
    splitting: str = "strang"
    # refresh the shell Jacobian after a solve with more iterations; also a chord's budget (large
    # meshes, where a refresh costs more chord iterations, may want more: docs/notes-coupling.md)
    refresh_its: int = 8
    # on a split ground: a chord's budget (at least refresh_its) before "ground" iterations, each
    # re-factorised, take over; 8 is what the timed rule gave at its median (docs/notes-coupling.md)
    ground_chord_its: int = 8
    max_cuts: int = 4           # step-cut levels (Δt/2^k) before giving up
    relax_steps: int = 200      # overdamped pseudo-steps a failed shell solve may relax by (0: none)
    # a shell solve stops at ‖F‖ < shell_rtol ‖F₀‖ (F₀: the imbalance this step's change of c
    # left after the predictor), or below the floor shell_atol × Y h ℓ. The residual is
    # always measured afresh, so these errors do not accumulate over steps.
    shell_rtol: float = 1e-3   # its error stays far below the time step's (docs/notes-coupling.md)
    shell_atol: float = 1e-12
    adaptive_tol: float | None = None  # if set: substeps <= dt chosen by the chemistry's local error
    # "material": the time derivatives at fixed material points (docs/model.md §1.4 as written);
    # "conservative": of the amounts per area, (1/J) ∂_t(J c_t) (telegraph) or (1/J) ∂_t(J c),
    # (1/J) ∂_t(J w) (FHN), so a moving surface does not drain or create them
    wave_form: str = "material"
    # multirate: the shell solved at every k-th step, u extrapolated in time in between
    shell_every: int = 1

    def __post_init__(self):
        for key in ("mode", "splitting", "wave_form", "refresh_its", "ground_chord_its", "max_cuts", "relax_steps",
                    "shell_rtol", "shell_every"):  # the scene schema's choices and ranges
            check_value(f"coupling.{key}", getattr(self, key))
        if self.shell_every > 1 and self.adaptive_tol is not None:
            raise InputError("coupling.shell_every: multirate steps (> 1) and time.adaptive exclude each other; "
                             "set one of them")
        if self.wave_form == "conservative" and self.mode != "sensitive":
            raise InputError("coupling.wave_form: 'conservative' needs coupling.mode = 'sensitive' "
                             "(an insensitive run's chemistry does not see the surface move)")


@dataclass
class StepTimes:
    """Wall time of the coupled loop by phase (seconds, local)."""
    t: dict[str, float] = field(default_factory=lambda: {k: 0.0 for k in (
        "chemistry", "shell_residual", "shell_jacobian", "shell_factorisation", "shell_solve", "shell_other")})


def _event(name: str) -> float:
    return PETSc.Log.Event(name).getPerfInfo()["time"]


class CoupledShell:
    """A chemistry on an active Koiter shell, advanced by operator splitting.

    ``chem_kwargs`` go to SurfaceChemistry (degree, scheme, petsc_options, prefix);
    ``shell_options`` to the KoiterShell (its petsc_options are merged over CHORD).
    """

    def __init__(self, mesh, model, material: Material, *, A_C: float, A_I: float, dt: float,
                 length: float, options: CouplingOptions | None = None,
                 shell_options: ShellOptions | None = None, chem_kwargs: dict | None = None, bcs=()):
        self.opt = options or CouplingOptions()
        self.mesh, self.model, self.dt, self.length = mesh, model, dt, length
        kw = dict(chem_kwargs or {})
        sopt = shell_options or ShellOptions()
        ground = {"snes_linesearch_type": "bt"} if sopt.ground is not None else {}  # on the energy: see KoiterShell
        # Newton's attempts backtrack on ‖F‖ (the chord's take plain steps: a line search needs a
        # true Newton direction); plain Newton steps overshoot at sharp edges (notes-coupling.md)
        user_ls = "snes_linesearch_type" in sopt.petsc_options or \
            PETSc.Options().hasName(sopt.prefix + "snes_linesearch_type")
        newton_ls = None if user_ls or ground else "bt"
        sopt.petsc_options = {**CHORD, **ground, "snes_rtol": self.opt.shell_rtol,
                              "snes_atol": self.opt.shell_atol * material.Y * material.h * length,
                              **sopt.petsc_options}
        degree = kw.get("degree", 1)
        self.c_geom = fem.Function(fem.functionspace(mesh, ("Lagrange", degree)), name="c_geometry")
        self.shell = KoiterShell(mesh, material, activation=Activation(c=self.c_geom, A_C=A_C, A_I=A_I),
                                 options=sopt, bcs=bcs)
        self.shell.reuse_jacobian = True
        disp = self.shell.u if self.opt.mode == "sensitive" else None
        self.chem = SurfaceChemistry(mesh, model, dt=dt, displacement=disp, **kw)
        if self.chem.scheme == "leapfrog" and self.opt.mode == "sensitive":
            raise InputError("chemistry.scheme: leapfrog assumes a fixed geometry; use 'cn' for deformation-sensitive runs")
        self.u_old = self.shell.u.x.array.copy()   # uⁿ⁻¹ for the predictor
        self._dt_old: float | None = None           # the step that led from u_old to u
        self.c_old = None                          # cⁿ⁻¹ for the FHN midpoint extrapolation
        self._h_chem = None                        # the step from cⁿ⁻¹ to cⁿ
        self.times = StepTimes()
        self.stats = {"steps": 0, "shell_solves": 0, "shell_iterations": 0, "jacobian_refreshes": 0,
                      "step_cuts": 0, "max_shell_iterations": 0, "relaxations": 0, "relaxation_steps": 0,
                      "slow_chords": 0, "ground_solves": 0, "unsynced_outputs": 0}
        # which attempts a shell solve makes (chord, fresh Jacobian, Newton, relaxation)
        self.ladder = ShellSolveLadder(self.shell, self.opt, self.stats, clock=lambda: self.t,
                                       newton_linesearch=newton_ls)
        # multirate (shell_every = k > 1): the last two solves' geometry times t_a > t_b, u_a (u_b
        # is u_old) and the chemistry steps since the last solve
        self._mr = None
        if self.opt.shell_every > 1:
            self._mr = {"t_a": None, "t_b": None, "u_a": self.shell.u.x.array.copy(), "since": 0}
            self.stats["multirate_defect_max"] = 0.0
        self.controller = None
        self.level = 0              # adaptive mode: the next substep is dt/2^level
        if self.opt.adaptive_tol is not None:
            self.controller = StepController(self.chem.scheme, self.opt.adaptive_tol, mesh.comm)
            self.stats.update({"substeps": 0, "rejected_substeps": 0, "min_substep": dt})

    # -- state ----------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.chem.t

    def snapshot(self) -> dict:
        s = {"chem": self.chem.snapshot(), "u": self.shell.u.x.array.copy(), "u_old": self.u_old.copy(),
             "c_old": None if self.c_old is None else self.c_old.copy(), "dt_old": self._dt_old,
             "h_chem": self._h_chem}
        if self.shell.u_prev is not None:
            s["u_prev"] = self.shell.u_prev.x.array.copy()
        if self._mr is not None:
            s["multirate"] = {**self._mr, "u_a": self._mr["u_a"].copy()}
        return s

    def restore(self, s: dict) -> None:
        self.chem.restore(s["chem"])
        self.shell.u.x.array[:] = s["u"]
        self.u_old[:] = s["u_old"]
        self.c_old = None if s["c_old"] is None else s["c_old"].copy()
        self._dt_old = s.get("dt_old")
        self._h_chem = s.get("h_chem")
        if self.shell.u_prev is not None and "u_prev" in s:
            self.shell.u_prev.x.array[:] = s["u_prev"]
        if self._mr is not None and "multirate" in s:
            m = s["multirate"]
            self._mr = {"t_a": m["t_a"], "t_b": m["t_b"], "u_a": np.array(m["u_a"], copy=True), "since": int(m["since"])}
        self._geometry_changed()

    def _geometry_changed(self) -> None:
        if self.opt.mode == "sensitive":
            self.chem.geometry_changed()

    # -- shell ----------------------------------------------------------------------------
    def equilibrate(self, c: np.ndarray, *, predict: bool = True, dt: float | None = None) -> int:
        """Shell equilibrium for the concentration array ``c`` (warm start, chord, refresh).

        The predictor extrapolates linearly from the last step, scaled by the step ratio
        dt / (that step's dt), so a cut step after a large jump is not thrown twice as far."""
        sh = self.shell
        self.c_geom.x.array[:] = c
        u_start = sh.u.x.array.copy()
        if predict and not self.ladder.use_predictor():  # it misled the last solves: start from uⁿ
            predict = False
        if predict:
            r = 1.0 if dt is None or self._dt_old is None else dt / self._dt_old
            sh.u.x.array[:] = 2 * u_start - self.u_old if r == 1.0 else u_start + r * (u_start - self.u_old)
        t0 = time.perf_counter()
        ev0 = {e: _event(e) for e in ("MatLUFactorNum", "MatLUFactorSym", "MatSolve")}
        r0, j0 = sh.timings["residual"], sh.timings["jacobian"] + sh.timings["ground_jacobian"]
        res = jac = fact = solve = 0.0
        try:
            its = self.ladder.solve(u_start)
        finally:
            T = self.times.t
            fact = _event("MatLUFactorNum") + _event("MatLUFactorSym") - ev0["MatLUFactorNum"] - ev0["MatLUFactorSym"]
            solve = _event("MatSolve") - ev0["MatSolve"]
            res, jac = sh.timings["residual"] - r0, sh.timings["jacobian"] + sh.timings["ground_jacobian"] - j0
            T["shell_residual"] += res
            T["shell_jacobian"] += jac
            T["shell_factorisation"] += fact
            T["shell_solve"] += solve
            T["shell_other"] += time.perf_counter() - t0 - res - jac - fact - solve
        self.u_old[:] = u_start
        if dt is not None:
            self._dt_old = dt
        self.stats["shell_solves"] += 1
        self.stats["shell_iterations"] += its
        self.stats["max_shell_iterations"] = max(self.stats["max_shell_iterations"], its)
        self.ladder.after_solve(its)
        return its

    # -- coupled step ---------------------------------------------------------------------
    @property
    def _midpoint(self) -> bool:
        return self.opt.mode == "sensitive" and self.opt.splitting == "strang"

    def _midpoint_concentration(self, dt: float) -> np.ndarray:
        c = self.chem.c.x.array
        if self.model.name == "telegraph":
            return c + 0.5 * dt * self.chem.second.x.array
        if self.c_old is None:
            return c.copy()
        r = 1.0 if self._h_chem is None else dt / self._h_chem  # variable steps: slope over the last step
        return c + 0.5 * r * (c - self.c_old)

    def start(self, steps: int = 4) -> None:
        """Equilibrium for the initial concentration (continuation in its amplitude).

        On the ground the weight is ramped with the activation; where the static continuation
        meets a limit point (as the prism under its weight and the buckling sphere do:
        docs/notes-coupling.md) the shell is taken the rest of the way by
        overdamped steps, which pass a snap-through that statics cannot (a shell without
        viscosity stops there with the reason)."""
        from shellwave.solvers.shell import continuation

        c0 = self.chem.c.x.array.copy()
        self.shell.reuse_jacobian = False
        mu_f = rho_g = None
        if self.shell.opt.ground is not None:
            mu_f = float(self.shell.ground.friction.value)
            self.shell.ground.friction.value = 0.0  # placed on the ground, not slid there
            rho_g, g0 = self.shell.rho_g, float(self.shell.rho_g.value)
        reached = [0.0]

        def apply(s):  # the activation and, on the ground, the weight (the shell sags a lot)
            reached[0] = s
            self.c_geom.x.array[:] = s * c0
            if rho_g is not None:
                rho_g.value = s * g0
        stopped = None
        try:
            continuation(self.shell, apply, steps=steps, log=log.info)
        except SolverError as e:
            if self.shell.eta is None or not str(e).startswith("continuation stopped"):
                raise
            stopped = e
        finally:
            self.shell.reuse_jacobian = True
            if mu_f is not None:
                self.shell.ground.friction.value = mu_f
        if stopped is not None or rho_g is not None:  # on the ground: always settle onto it
            if stopped is not None:
                log.info("%s; going on with overdamped steps from s=%.4g", stopped, reached[0])
            self.shell.reuse_jacobian = False
            try:
                self._settle(apply, reached[0])
            finally:
                self.shell.reuse_jacobian = True
        if rho_g is None and self.shell.bcs and self.shell.eta is not None:
            self._static_start()
        self.ladder.request_refresh()
        self.u_old[:] = self.shell.u.x.array
        if self._mr is not None:
            # the start's equilibrium is c⁰'s, at no step's geometry time: the extrapolation begins
            # with the first two solves of the loop
            self._mr = {"t_a": None, "t_b": None, "u_a": self.shell.u.x.array.copy(), "since": 0}
        self._geometry_changed()

    def _static_start(self) -> None:
        """A pinned shell starts in equilibrium with c⁰: the continuation's solves carry the
        viscous term η/2‖u − u_prev‖² anchored at the undeformed shell, which holds soft (bending)
        modes back, so the start depended on η and on whether an output solve followed
        (docs/notes-coupling.md). Newton at η = 0 from that state; if it fails, the overdamped
        state stays (logged)."""
        sh, eta0 = self.shell, float(self.shell.eta.value)
        keep = sh.u.x.array.copy()
        sh.eta.value = 0.0
        sh.reuse_jacobian = False
        try:
            its = sh.solve(raise_on_failure=False)
        finally:
            sh.eta.value = eta0
            sh.reuse_jacobian = True
        if its < 0:
            sh.u.x.array[:] = keep
            log.debug("start: Newton without the viscous term failed; starting from the overdamped state")
        else:
            log.info("start: equilibrium of the initial concentration in %d Newton iterations (no viscous term)", its)
        if sh.u_prev is not None:
            sh.u_prev.x.array[:] = sh.u.x.array

    def _settle(self, apply, s: float = 1.0, max_steps: int = 1500) -> None:
        """Overdamped steps with the chemistry frozen until the shell rests on the ground
        (the continuation's viscous anchor at the initial state held it back): until no node
        moves by more than 10 ε per step (ε the friction slip; below it is the stick creep).
        A pinned shell (no ground) stops at full load and the scene's viscosity: the static
        Newton of _static_start finishes from there.

        Below full load (s < 1) each step also raises the load. A step that fails is retried
        with 4× the viscosity (a shorter pseudo-time step) and half the load increment; the
        viscosity relaxes back once steps are easy, and rest is only judged at the scene's."""
        sh = self.shell
        ground = sh.opt.ground is not None
        tol = 10 * float(sh.ground.eps.value) if ground else np.inf
        what = "settling on the ground" if ground else "start"
        eta0 = float(sh.eta.value)
        ds, k, du = 1.0 / 16, 0, np.inf
        while k < max_steps:
            target = min(1.0, s + ds)
            if target != s:
                apply(target)
            u_n = sh.u.x.array.copy()
            its = sh.viscous_step(raise_on_failure=False)
            if its < 0:
                reason = reason_name(PETSc.SNES.ConvergedReason, sh.snes.getConvergedReason())
                sh.u.x.array[:] = u_n
                apply(s)
                if sh.eta.value > 1e4 * eta0:
                    raise SolverError(f"{what} failed at load s={s:.4g}: the overdamped step did not converge "
                                      f"at 10^4 times the viscosity ({reason})" + sh.fold_note())
                sh.eta.value *= 4.0
                ds *= 0.5
                log.info("%s: overdamped step at s=%.4g failed (%s); viscosity ×%g, load step %.3g",
                         what, target, reason, float(sh.eta.value) / eta0, ds)
                continue
            k, s = k + 1, target
            du = self.mesh.comm.allreduce(float(np.abs(sh.u.x.array - u_n).max(initial=0.0)), op=MPI.MAX)
            if its <= 6 and sh.eta.value > eta0:
                sh.eta.value = max(eta0, 0.5 * float(sh.eta.value))
            if its <= 4:
                ds = min(2 * ds, 1.0 / 16)
            if s >= 1.0 and sh.eta.value == eta0 and du < tol:
                break
            if k % 20 == 0:
                log.info("%s: %d overdamped steps, load s=%.4g, viscosity ×%g, last change "
                         "%.2g ℓ", what, k, s, float(sh.eta.value) / eta0, du / self.length)
        else:
            if s < 1.0:
                raise SolverError(f"{what}: the full {'weight' if ground else 'initial concentration'} is not "
                                  f"reached after {max_steps} overdamped steps (load s={s:.4g})")
            log.warning("%s: still moving after %d overdamped steps (last change %.2g ℓ); going on",
                        what, max_steps, du / self.length)
        if not ground:
            log.info("start: full initial concentration reached in %d overdamped steps", k)
            return
        st = sh.contact_state()
        log.info("settled on the ground in %d overdamped steps (last change %.2g ℓ): normal force/weight %.6f, "
                 "patch area %.4g, max penetration %.3g", k, du / self.length, st["normal_force"] / st["weight"],
                 st["patch_area"], st["max_penetration"])

    def _moved(self, u_before: np.ndarray | None = None) -> None:
        """After a change of u that the next chemistry step will see (``u_before``: the
        geometry it saw last; default u_old, the state before this solve)."""
        self._geometry_changed()
        if self.opt.wave_form == "conservative":
            self.chem.carry_with_area(self.u_old if u_before is None else u_before)

    def _extrapolated(self, t: float) -> np.ndarray:
        """Multirate: u at time t, linear in time through the last two solves (constant after one)."""
        m = self._mr
        if m["t_b"] is None:  # (t_a is None too: before the first solve)
            return m["u_a"].copy()
        r = (t - m["t_a"]) / (m["t_a"] - m["t_b"])
        return m["u_a"] + r * (m["u_a"] - self.u_old)

    @contextmanager
    def _as_one_step(self, span: float, friction: bool = False):
        """Inside: the shell's per-step terms are those of one step of length ``span``: the
        viscous increment η/span (the scene's viscosity is η/Δt at its Δt) and, with
        ``friction``, the slip ε × span/Δt, so η and the creep velocity ε/Δt stay the scene's
        (docs/model.md §1.5: a longer span is then the same overdamped dynamics, coarser)."""
        sh, keep = self.shell, []  # (Constant, value to put back)
        if sh.eta is not None:
            keep.append((sh.eta, float(sh.eta.value)))
            sh.eta.value = sh.opt.viscosity * self.dt / span
        if friction and sh.opt.ground is not None:
            keep.append((sh.ground.eps, float(sh.ground.eps.value)))
            sh.ground.eps.value = keep[-1][1] * span / self.dt
        try:
            yield
        finally:
            for const, value in reversed(keep):
                const.value = value

    def _multirate_solve(self, t_g: float, c: np.ndarray) -> np.ndarray | None:
        """The shell's equilibrium for ``c`` at time t_g as one step from the last solve (u_a at
        t_a) over the span t_g − t_a (``_as_one_step``), from the extrapolation. The first solve
        is a step from the start, as without multirate. Returns the extrapolation it started
        from (None without two solves)."""
        m, sh = self._mr, self.shell
        slope = m["t_b"] is not None
        guess = self._extrapolated(t_g) if slope else None
        sh.u.x.array[:] = m["u_a"]
        self._dt_old = m["t_a"] - m["t_b"] if slope else None
        if m["t_a"] is None:
            self.equilibrate(c, predict=False)
        else:
            with self._as_one_step(t_g - m["t_a"], friction=True):
                self.equilibrate(c, predict=slope, dt=t_g - m["t_a"])
        return guess

    def _multirate_geometry(self, t_g: float, c: np.ndarray) -> None:
        """The shell at the geometry time t_g of this chemistry step: solved at every k-th step
        (and while there are not two solves to extrapolate through), else extrapolated. A
        solve's distance from the extrapolation is the multirate error estimate (summary.json
        "shell")."""
        m, sh = self._mr, self.shell
        # the geometry the chemistry saw last, for the conservative form's carry
        u_seen = sh.u.x.array.copy() if self.opt.wave_form == "conservative" else None
        if m["t_b"] is None or m["since"] + 1 >= self.opt.shell_every:
            guess = self._multirate_solve(t_g, c)
            if guess is not None:
                d = self.mesh.comm.allreduce(float(np.abs(sh.u.x.array - guess).max(initial=0.0)), op=MPI.MAX)
                self.stats["multirate_defect_max"] = max(self.stats["multirate_defect_max"], d / self.length)
            self._mr = {"t_a": t_g, "t_b": m["t_a"], "u_a": sh.u.x.array.copy(), "since": 0}
        else:
            sh.u.x.array[:] = self._extrapolated(t_g)
            m["since"] += 1
        self._moved(u_seen)

    def _chemistry_step(self, dt: float) -> None:
        c_n = self.chem.c.x.array.copy()
        t0 = time.perf_counter()
        self.chem.step()
        self.times.t["chemistry"] += time.perf_counter() - t0
        self.c_old, self._h_chem = c_n, dt

    def _raw_step(self, dt: float) -> None:
        if self._mr is not None:
            t_g = self.t + 0.5 * dt if self._midpoint else self.t + dt
            if self._midpoint:
                self._multirate_geometry(t_g, self._midpoint_concentration(dt))
            self._chemistry_step(dt)
            if not self._midpoint:
                self._multirate_geometry(t_g, self.chem.c.x.array)
            return
        if self._midpoint:
            self.equilibrate(self._midpoint_concentration(dt), dt=dt)
            self._moved()
        self._chemistry_step(dt)
        if not self._midpoint:  # lie / insensitive: the geometry follows c^{n+1}
            self.equilibrate(self.chem.c.x.array, dt=dt)
            self._moved()

    def step(self) -> None:
        """Advance by Δt, cutting the step on failure (state restored, two half steps); in
        adaptive mode by error-controlled substeps that end on tⁿ + Δt."""
        try:
            if self.controller is not None:
                self._adaptive_step()
            else:
                self._step(self.dt, 0)
        finally:
            if self.chem.scheme != "leapfrog":
                self.chem.set_dt(self.dt)
        self.stats["steps"] += 1

    def _chem_owned(self) -> np.ndarray:
        n = self.chem.V.dofmap.index_map.size_local * self.chem.V.dofmap.index_map_bs
        return np.concatenate([self.chem.c.x.array[:n], self.chem.second.x.array[:n]])

    def _adaptive_step(self) -> None:
        """Substeps h = Δt/2^k (k ≤ max_cuts, so they tile [tⁿ, tⁿ + Δt] and the chemistry
        and shell operators take few distinct shifts): a substep whose estimated error
        exceeds twice the tolerance is redone at least one level finer, a failed one
        (shell or chemistry) too; after an accepted substep the level follows the error
        (coarser by at most one level, where the substep grid allows it). The shell sees
        each substep as a step with the scene's viscosity η/Δt taken as η/h: the viscous
        increment is a per-step regularisation (the quasi-static limit is η → 0), so an
        adaptive run tends to the fixed-step run of its substeps (with η/Δt scaled to a fixed
        η instead it did not: docs/notes-coupling.md)."""
        ctl, dt, kmax = self.controller, self.dt, self.opt.max_cuts
        if not ctl.times:
            ctl.push(self.t, self._chem_owned())
        done = 0  # substeps of the finest size dt/2^kmax completed in this step
        total = 2**kmax
        while done < total:
            k = self.level if len(ctl.times) >= 3 else kmax  # no estimate yet: the finest level, then grow
            while done % 2**(kmax - k):  # a substep starts on its own grid
                k += 1
            h = dt / 2**k
            snap = self.snapshot()
            self.chem.set_dt(h)
            try:
                self._raw_step(h)
            except SolverError as e:
                self.restore(snap)
                if k >= kmax:
                    raise SolverError(f"step at t={snap['chem']['t']:.6g} failed at the smallest substep "
                                      f"(dt={h:.3g} = dt/2^{kmax}): {e}") from None
                self.stats["step_cuts"] += 1
                log.info("step cut: t=%.6g dt=%.3g -> %.3g (%s)", snap["chem"]["t"], h, h / 2, e)
                self.level = k + 1
                continue
            y = self._chem_owned()
            err = ctl.error(self.t, y)
            fac = ctl.factor(err)
            if err is not None and err > 2.0 and k < kmax:
                self.restore(snap)
                self.stats["rejected_substeps"] += 1
                self.level = min(kmax, max(k + 1, k + math.ceil(-math.log2(fac))))
                log.info("substep rejected: t=%.6g dt=%.3g, error %.3g x tol -> dt %.3g", snap["chem"]["t"], h, err,
                         dt / 2**self.level)
                continue
            ctl.push(self.t, y)
            done += 2**(kmax - k)
            self.stats["substeps"] += 1
            self.stats["min_substep"] = min(self.stats["min_substep"], h)
            # the level whose step is the largest power-of-two fraction of dt not above h·fac
            want = 0 if fac >= 2**k else math.ceil(math.log2(dt / (h * fac)) - 1e-12)
            self.level = min(kmax, max(want, k - 1))

    def _step(self, dt: float, level: int) -> None:
        snap = self.snapshot()
        if self.chem.scheme != "leapfrog":
            self.chem.set_dt(dt)
        with self._as_one_step(dt):  # a cut step is stiffer (η/Δt at the cut Δt)
            try:
                self._raw_step(dt)
            except SolverError as e:
                self.restore(snap)
                if level >= self.opt.max_cuts or self.chem.scheme == "leapfrog":
                    raise SolverError(f"step at t={snap['chem']['t']:.6g} failed after {level} step cuts "
                                      f"(dt={dt:.3g}): {e}") from None
                self.stats["step_cuts"] += 1
                log.info("step cut: t=%.6g dt=%.3g -> %.3g (%s)", snap["chem"]["t"], dt, dt / 2, e)
                self._step(dt / 2, level + 1)
                self._step(dt / 2, level + 1)

    @contextmanager
    def synced(self):
        """Inside: u is the equilibrium of the current c (for output and shape diagnostics).

        Only the midpoint (Strang) splitting needs an extra solve; the state is put back
        afterwards (the kept LU is the extra solve's, so the trajectory changes only within
        the shell tolerance). Multirate: also after a step whose u was extrapolated."""
        if not self._midpoint and (self._mr is None or self._mr["since"] == 0):
            yield
            return
        keep = (self.shell.u.x.array.copy(), self.u_old.copy(),
                None if self.shell.u_prev is None else self.shell.u_prev.x.array.copy(), self._dt_old)

        def put_back():
            self.shell.u.x.array[:] = keep[0]
            self.u_old[:] = keep[1]
            if keep[2] is not None:
                self.shell.u_prev.x.array[:] = keep[2]
            self._dt_old = keep[3]
        try:
            if self._mr is not None:  # a step from the last solve, as the next solve would take
                self._multirate_solve(self.t, self.chem.c.x.array)
            else:
                # u is the equilibrium of the midpoint c, half a step behind: extrapolate by that half
                self.equilibrate(self.chem.c.x.array, predict=self._dt_old is not None,
                                 dt=None if self._dt_old is None else 0.5 * self._dt_old)
        except SolverError as e:
            # the step itself converged; losing the run to its output would be worse
            put_back()
            self.stats["unsynced_outputs"] += 1
            log.warning("t=%.6g: the shell equilibrium of the written c failed (%s); the written u is the "
                        "step's own (the equilibrium of its midpoint concentration)", self.t, e)
        try:
            yield
        finally:
            put_back()

    def phase_times(self, comm=MPI.COMM_WORLD) -> dict[str, float]:
        return {k: comm.allreduce(v, op=MPI.MAX) for k, v in self.times.t.items()}
