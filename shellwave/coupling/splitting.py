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

Shell solves keep the Jacobian and its LU across steps (a chord method: SNES lag -1, the
factorisation persists) and start from the extrapolation 2uⁿ − uⁿ⁻¹. The Jacobian is refreshed
when a solve needed more than ``refresh_its`` iterations or failed; a chord whose observed rate
says it would need more than that stops early (``_chord_test``), and
after a fresh-but-frozen Jacobian failed, Newton goes first for the next solves. A failure of the shell or
of the chemistry cuts the step (state restored, two half steps, at most ``max_cuts`` levels)
with a log line; beyond that the step fails with the solvers' reasons. With a viscous term,
a failed shell solve is first retried as an overdamped relaxation at the frozen chemistry
(``relax_steps`` pseudo-steps, viscosity raised where needed): a snap-through the single
incremental step cannot follow (``CoupledShell._relax``; counted in stats "relaxations").

Every solver decision follows from iteration counts and residual norms (SNES's, the same on
every rank), never from measured time, so the same command gives the same numbers; the wall
times in ``StepTimes`` are only reported.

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
from functools import partial

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from shellwave.solvers.chemistry import SurfaceChemistry
from shellwave.errors import InputError, SolverError
from shellwave.physics.koiter import Activation, Material
from shellwave.solvers.shell import KoiterShell, ShellOptions
from shellwave.solvers.timestepping import StepController
from shellwave.solvers.petsc import reason_name

log = logging.getLogger("shellwave")

MODES = ("sensitive", "insensitive")
SPLITTINGS = ("lie", "strang")
WAVE_FORMS = ("material", "conservative")

# chord method: Jacobian/LU kept across solves until refreshed by the driver; plain steps
# (a line search on ‖F‖ needs a true Newton direction)
CHORD = {"snes_type": "newtonls", "snes_linesearch_type": "basic", "snes_max_it": 30, "snes_stol": 0.0,
         "snes_divergence_tolerance": 1e300}  # (-1 means "default" in PETSc >= 3.22, not "off")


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

    def __post_init__(self):
        if self.mode not in MODES:
            raise InputError(f"coupling.mode: '{self.mode}' is not one of {', '.join(MODES)}")
        if self.splitting not in SPLITTINGS:
            raise InputError(f"coupling.splitting: '{self.splitting}' is not one of {', '.join(SPLITTINGS)}")
        if self.wave_form not in WAVE_FORMS:
            raise InputError(f"coupling.wave_form: '{self.wave_form}' is not one of {', '.join(WAVE_FORMS)}")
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
        self._newton_ls = None if user_ls or ground else "bt"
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
        self._refresh = True
        self._skip_fresh = self._fresh_backoff = 0
        self._skip_ground = self._ground_backoff = 0
        self._skip_predict = self._predict_backoff = 0
        self._chord_slow = None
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
        if predict and self._skip_predict > 0:  # the predictor misled the last solves: start from uⁿ
            self._skip_predict -= 1
            predict = False
        if predict:
            r = 1.0 if dt is None or self._dt_old is None else dt / self._dt_old
            sh.u.x.array[:] = 2 * u_start - self.u_old if r == 1.0 else u_start + r * (u_start - self.u_old)
        t0 = time.perf_counter()
        ev0 = {e: _event(e) for e in ("MatLUFactorNum", "MatLUFactorSym", "MatSolve")}
        r0, j0 = sh.timings["residual"], sh.timings["jacobian"] + sh.timings["ground_jacobian"]
        res = jac = fact = solve = 0.0
        try:
            its = self._solve_with_refresh(u_start)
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
        # SNES's iteration count is the same on every rank, so every rank decides alike
        if not sh.split_ground and its > self._refresh_limit():
            self._refresh = True
        return its

    def _refresh_limit(self) -> int:
        """A chord's iteration budget: a longer solve refreshes the Jacobian (on a split ground
        the chord hands over to "ground" iterations instead, which cost a factorisation each)."""
        if self.shell.split_ground:
            return max(self.opt.refresh_its, self.opt.ground_chord_its)
        return self.opt.refresh_its

    def _chord_test(self, snes, its, norms, budget: bool = True, f0: float | None = None,
                    limit: float | None = None):
        """SNES convergence test of a chord attempt: PETSc's default test (rtol, atol, max_it)
        plus a budget. A chord that will not converge within the refresh limit (rate from its
        last two iterations) leads to a refresh after the solve anyway, so when more than 3
        iterations are still to go it stops now and the fresh Jacobian does the rest (which
        takes far fewer). Without ``budget`` (a fresh-but-frozen Jacobian, followed only by
        Newton) it stops only a chord that diverges: ‖F‖ not lower than two iterations before
        (such chords otherwise run on to an overflow). Measurements: docs/notes-coupling.md."""
        R = PETSc.SNES.ConvergedReason
        fnorm = norms[2]
        rtol, atol, _, max_it = snes.getTolerances()
        if self.shell.opt.ground is not None:
            # Newton's last (quadratic) step lands far below rtol, a chord just below it: a decade
            # lower makes the chord's contact force Newton's, for ≈ 2 more residuals
            rtol *= 0.1
        if its == 0:  # (f0: the residual the tolerance is relative to, if not this solve's first)
            self._chord_f = [] if f0 is None else [f0]
        self._chord_f.append(fnorm)
        f = self._chord_f
        if not math.isfinite(fnorm):
            return R.DIVERGED_FUNCTION_NANORINF
        if fnorm < atol:
            return R.CONVERGED_FNORM_ABS
        if its > 0 and fnorm <= rtol * f[0]:
            return R.CONVERGED_FNORM_RELATIVE
        if its >= max_it:
            return R.DIVERGED_MAX_IT
        if limit is not None and not budget and its >= limit:
            self._chord_slow = (its, math.inf)
            return R.DIVERGED_MAX_IT
        if its >= 2 and not budget:
            return R.DIVERGED_DTOL if f[-1] >= f[-3] else R.ITERATING
        if its >= 2:
            rho = math.sqrt(f[-1] / f[-3])  # two steps: chord residuals alternate
            target = max(rtol * f[0], atol)
            left = math.inf if rho >= 1.0 else math.log(target / fnorm) / math.log(rho)
            if left > 3 and its + left > (self._refresh_limit() if limit is None else limit):
                self._chord_slow = (its, its + left)
                return R.DIVERGED_MAX_IT
        return R.ITERATING

    def _solve_with_refresh(self, u_start: np.ndarray) -> int:
        """Chord on the kept LU; on failure a fresh Jacobian; then full Newton from the
        predictor and, last, full Newton from the last state (a predictor after a snap-through
        can land far from the next equilibrium)."""
        sh = self.shell
        u_try = sh.u.x.array.copy()
        # on the ground a fresh-but-then-frozen Jacobian rarely survives the friction and contact
        # nonlinearity: go to Newton; where a fresh-but-frozen Jacobian just failed (strongly
        # nonlinear steps come in runs), Newton goes first for the next 1, 2, 4, 8 solves
        # (doubling while it keeps failing)
        # With the ground's Jacobian split off (KoiterShell._ground_update), the kept LU's chord
        # (cheap iterations) hands over where it stalls to "ground": iterations on the kept shell
        # Jacobian plus the ground's at each iterate, re-factorised (Newton's residuals without
        # its shell assembly), continuing from the chord's last iterate. A refresh ("fresh")
        # assembles the shell's part at the predictor, then does the same.
        split = sh.split_ground
        if split:
            # where the shell's own nonlinearity, not the ground's, stalls the chord the "ground"
            # attempt stops after refresh_its iterations and is skipped for the next 1, 2, 4, 8
            # solves while that goes on. (Not a chord's rate test: like Newton's, its early
            # iterations are slow, the later ones fast.)
            ground = [] if self._skip_ground > 0 else ["ground"]
            self._skip_ground = max(self._skip_ground - 1, 0)
            attempts = (["fresh"] if self._refresh else ["chord"] + ground) + ["newton"]
        else:
            middle = [] if sh.opt.ground is not None or self._skip_fresh > 0 else ["fresh"]
            self._skip_fresh = max(self._skip_fresh - 1, 0)
            attempts = (["chord"] if not self._refresh else []) + middle + ["newton"]
        u_chord, f0 = None, None
        if not np.array_equal(u_try, u_start):
            attempts.append("newton from the last state")
        for k, how in enumerate(attempts):
            if how == "fresh":
                sh.request_jacobian()
                self.stats["jacobian_refreshes"] += 1
            sh.reuse_jacobian = not how.startswith("newton")
            sh.ground_refresh = how in ("ground", "fresh")
            if how == "newton from the last state":
                sh.u.x.array[:] = u_start
            if how == "ground" and u_chord is not None:
                sh.u.x.array[:] = u_chord
            if sh.u_prev is not None:
                sh.u_prev.x.array[:] = u_start
            self._chord_slow = None
            test = {"chord": self._chord_test,
                    "fresh": partial(self._chord_test, budget=False, limit=self.opt.refresh_its if split else None),
                    "ground": partial(self._chord_test, budget=False, f0=f0, limit=self.opt.refresh_its)}
            sh.snes.setConvergenceTest(test.get(how, "default"))
            newton_ls = self._newton_ls if how.startswith("newton") else None
            if newton_ls:
                ls = sh.snes.getLineSearch()
                plain, _ = ls.getType(), ls.setType(newton_ls)
            try:
                its = sh.solve(raise_on_failure=False)
            finally:
                sh.snes.setConvergenceTest("default")
                sh.reuse_jacobian, sh.ground_refresh = True, False
                if newton_ls:
                    ls.setType(plain)
            reason = reason_name(PETSc.SNES.ConvergedReason, sh.snes.getConvergedReason())
            log.debug("shell %s at t=%.4g: %d iterations, %s", how, self.t, sh.snes.getIterationNumber(), reason)
            if how == "fresh":
                self._fresh_backoff = 0 if its >= 0 else max(2 * self._fresh_backoff, 1)
                self._skip_fresh = min(self._fresh_backoff, 8)
            if how == "ground":
                self._ground_backoff = 0 if its >= 0 else max(2 * self._ground_backoff, 1)
                self._skip_ground = min(self._ground_backoff, 8)
            if its >= 0 and how in ("ground", "fresh") and split:
                # the shell's part is renewed only by a Newton solve, where "ground" failed
                # (renewing it after long "ground" solves cost more than it saved); on the ground
                # the block below keeps the LU (no refresh)
                self.stats["ground_solves"] += 1
            if its >= 0:
                # the kept LU is Newton's last: pinned shells refresh it at the next predictor
                # ("fresh"); on the ground the next solve tries a chord on it first (cheaper, the
                # same trajectory; a chord that stalls stops within a few residuals, then Newton)
                self._refresh = how.startswith("newton") and sh.opt.ground is None
                # only the last state converged (the predictor misleads in runs of steps): no
                # predictor for the next 1, 2, 4, 8 solves (doubling while it keeps happening)
                if how == "newton from the last state":
                    self._predict_backoff = max(2 * self._predict_backoff, 1)
                    self._skip_predict = min(self._predict_backoff, 8)
                elif not np.array_equal(u_try, u_start):
                    self._predict_backoff = 0
                return its
            if how == "chord" and self._chord_slow is not None:
                sh.assign(sh.x)  # where it stopped: converging, only slowly
                u_chord, f0 = sh.u.x.array.copy(), self._chord_f[0]
            sh.u.x.array[:] = u_try
            if self._chord_slow is not None:
                log.debug("shell: %s too slow at t=%.4g (%d iterations done, ~%.0f needed); next: %s", how,
                          self.t, *self._chord_slow, attempts[k + 1] if k + 1 < len(attempts) else "none")
                self.stats["slow_chords"] += 1
            elif k + 1 < len(attempts):
                log.info("shell: %s iteration failed (%s) at t=%.4g; trying %s", how, reason, self.t,
                         attempts[k + 1])
        sh.u.x.array[:] = u_start
        self._refresh = True
        if sh.eta is not None and self.opt.relax_steps > 0:
            log.info("shell: newton failed (%s) at t=%.4g; trying overdamped relaxation", reason, self.t)
            its, why = self._relax(u_start)
            if its >= 0:
                return its
            attempts.append("relaxation")
            reason = why
        raise SolverError(f"shell SNES failed at t={self.t:.6g} ({', '.join(attempts)}): {reason}")

    def _relax(self, u_start: np.ndarray) -> tuple[int, str]:
        """Overdamped relaxation at the new (frozen) chemistry, for a snap-through that one
        incremental step at the scene's viscosity η cannot follow (its Hessian + η is indefinite:
        Newton then creeps downhill for many iterations).

        Pseudo-steps, each anchored at the last state (viscous and friction terms), with η raised
        ×4 until a step converges and lowered ×4 after easy ones; done when a step converges at
        the scene's η. The shell's relaxation time is far below the wave's (docs/model.md §1.5), so the
        chemistry waits. Returns (Newton iterations spent, "") or (-1, why) with the state put back."""
        sh = self.shell
        eta0, m, total = float(sh.eta.value), 4.0, 0
        wait, easy, fails = 1, 0, 0  # easy steps before η is lowered; doubled after each failure (no ping-pong)
        sh.u.x.array[:] = u_start
        sh.reuse_jacobian = False  # Newton: η changes the Jacobian
        why = f"not at rest after {self.opt.relax_steps} relaxation steps"
        try:
            for k in range(self.opt.relax_steps):
                sh.eta.value = eta0 * m
                u_n = sh.u.x.array.copy()
                its = sh.viscous_step(raise_on_failure=False)
                log.debug("relaxation step %d: viscosity ×%g, %d iterations", k, m, its)
                if its < 0:
                    sh.u.x.array[:] = u_n
                    fails += 1
                    # (relaxations that succeed fail only a few pseudo-steps: notes-coupling.md)
                    if m >= 4.0**7 or fails >= 8:
                        limit = "4^7 times the viscosity" if m >= 4.0**7 else "8 failed pseudo-steps"
                        why = (f"relaxation gave up after {limit} ("
                               + reason_name(PETSc.SNES.ConvergedReason, sh.snes.getConvergedReason()) + ")")
                        why += sh.fold_note()  # the last pseudo-state: the mesh may be what fails
                        break
                    m *= 4.0
                    wait, easy = min(2 * wait, 16), 0
                    continue
                total += its
                if m == 1.0:
                    self.stats["relaxations"] += 1
                    self.stats["relaxation_steps"] += k + 1
                    log.info("shell: relaxed at t=%.4g in %d overdamped pseudo-steps (%d Newton iterations)",
                             self.t, k + 1, total)
                    return total, ""
                easy = easy + 1 if its <= 6 else 0
                if easy >= wait:
                    m, easy = max(1.0, m / 4.0), 0
        finally:
            sh.eta.value = eta0
            sh.reuse_jacobian = True
        sh.u.x.array[:] = u_start
        return -1, why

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
        self._refresh = True
        self.u_old[:] = self.shell.u.x.array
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
            log.info("start: Newton without the viscous term failed; starting from the overdamped state")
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

    def _moved(self) -> None:
        """After a shell solve that the next chemistry step will see."""
        self._geometry_changed()
        if self.opt.wave_form == "conservative":
            self.chem.carry_with_area(self.u_old)  # u_old: the geometry before this solve

    def _raw_step(self, dt: float) -> None:
        if self._midpoint:
            self.equilibrate(self._midpoint_concentration(dt), dt=dt)
            self._moved()
        c_n = self.chem.c.x.array.copy()
        t0 = time.perf_counter()
        self.chem.step()
        self.times.t["chemistry"] += time.perf_counter() - t0
        self.c_old, self._h_chem = c_n, dt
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
        eta = self.shell.eta
        if eta is not None:  # the scene's viscosity is η/Δt at its Δt: a cut step is stiffer
            eta0 = self.shell.opt.viscosity
            eta.value = eta0 * self.dt / dt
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
        finally:
            if eta is not None:
                eta.value = eta0

    @contextmanager
    def synced(self):
        """Inside: u is the equilibrium of the current c (for output and shape diagnostics).

        Only the midpoint (Strang) splitting needs an extra solve; the state is put back
        afterwards (the kept LU is the extra solve's, so the trajectory changes only within
        the shell tolerance)."""
        if not self._midpoint:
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
