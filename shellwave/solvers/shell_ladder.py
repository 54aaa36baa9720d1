"""How one shell solve of a time loop is attempted, cheapest first (docs/model.md §1.5).

The Jacobian and its LU are kept across solves (a chord method: SNES keeps the factorisation
while the matrix state is unchanged) and refreshed when a solve needed more iterations than
``refresh_its`` or failed; a chord whose observed rate says it would need more than that stops
early (:meth:`ShellSolveLadder.chord_test`). After a chord: a fresh Jacobian, then full Newton
from the predictor and, last, from the last state; with a viscous term, an overdamped relaxation
at the frozen chemistry (:meth:`ShellSolveLadder.relax`). Attempts that keep failing are skipped
for the next 1, 2, 4, 8 solves. On the ground with a split Jacobian, "ground" attempts keep the
shell's part and refresh the contact and friction part at every iteration.

Every decision depends on iteration counts and residual norms only (the same on every rank),
never on wall time: the same run gives the same numbers.
"""

from __future__ import annotations

import logging
import math
from functools import partial

import numpy as np
from petsc4py import PETSc

from shellwave.errors import SolverError
from shellwave.solvers.petsc import reason_name

log = logging.getLogger("shellwave")

# chord method: Jacobian/LU kept across solves until refreshed by the driver; plain steps
# (a line search on ‖F‖ needs a true Newton direction)
CHORD = {"snes_type": "newtonls", "snes_linesearch_type": "basic", "snes_max_it": 30, "snes_stol": 0.0,
         "snes_divergence_tolerance": 1e300}  # (-1 means "default" in PETSc >= 3.22, not "off")



class ShellSolveLadder:
    """The attempts of a shell solve and what the last solves taught (skips, backoffs).

    ``opt``: the coupling options (``refresh_its``, ``ground_chord_its``, ``relax_steps``);
    ``stats``: the run's counters, updated in place; ``clock``: the current time (for messages).
    """

    def __init__(self, shell, opt, stats: dict, *, clock, newton_linesearch: str | None):
        self.shell, self.opt, self.stats, self._clock = shell, opt, stats, clock
        self._newton_ls = newton_linesearch
        self._refresh = True
        self._skip_fresh = self._fresh_backoff = 0
        self._skip_ground = self._ground_backoff = 0
        self._skip_predict = self._predict_backoff = 0
        self._chord_slow = None

    @property
    def t(self) -> float:
        return self._clock()

    def request_refresh(self) -> None:
        """The next solve starts with a fresh Jacobian (the state jumped)."""
        self._refresh = True

    def use_predictor(self) -> bool:
        """Whether this solve may start from the predictor (not while it keeps misleading)."""
        if self._skip_predict > 0:
            self._skip_predict -= 1
            return False
        return True

    def after_solve(self, its: int) -> None:
        """A solve that took more iterations than the chord's budget refreshes the Jacobian."""
        if not self.shell.split_ground and its > self.refresh_limit():
            self._refresh = True

    def refresh_limit(self) -> int:
        """A chord's iteration budget: a longer solve refreshes the Jacobian (on a split ground
        the chord hands over to "ground" iterations instead, which cost a factorisation each)."""
        if self.shell.split_ground:
            return max(self.opt.refresh_its, self.opt.ground_chord_its)
        return self.opt.refresh_its

    def chord_test(self, snes, its, norms, budget: bool = True, f0: float | None = None,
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
            # lower makes the chord's contact force Newton's (docs/notes-coupling.md)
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
            if left > 3 and its + left > (self.refresh_limit() if limit is None else limit):
                self._chord_slow = (its, its + left)
                return R.DIVERGED_MAX_IT
        return R.ITERATING

    def solve(self, u_start: np.ndarray) -> int:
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
            test = {"chord": self.chord_test,
                    "fresh": partial(self.chord_test, budget=False, limit=self.opt.refresh_its if split else None),
                    "ground": partial(self.chord_test, budget=False, f0=f0, limit=self.opt.refresh_its)}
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
                log.debug("shell: %s iteration failed (%s) at t=%.4g; trying %s", how, reason, self.t,
                         attempts[k + 1])
        sh.u.x.array[:] = u_start
        self._refresh = True
        if sh.eta is not None and self.opt.relax_steps > 0:
            log.info("shell: newton failed (%s) at t=%.4g; trying overdamped relaxation", reason, self.t)
            its, why = self.relax(u_start)
            if its >= 0:
                return its
            attempts.append("relaxation")
            reason = why
        raise SolverError(f"shell SNES failed at t={self.t:.6g} ({', '.join(attempts)}): {reason}")

    def relax(self, u_start: np.ndarray) -> tuple[int, str]:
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
