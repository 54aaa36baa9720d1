"""The attempts of one shell solve (shellwave.solvers.shell_ladder: ShellSolveLadder): the
chord budget (deterministic: iteration counts only).
"""

import shellwave  # noqa: F401
from shellwave.driver.coupled import build_coupled
from shellwave.driver.build import build_surface


def test_chord_budget_stops_a_slow_chord(work, comm):
    """The chord attempt's convergence test: PETSc's tests, plus a stop when the observed rate
    says the tolerance is more than 3 iterations and the refresh limit away."""
    from petsc4py import PETSc
    R = PETSc.SNES.ConvergedReason
    scene, _, _ = work
    cs = build_coupled(scene, build_surface(scene, comm))
    snes = cs.shell.snes
    rtol = snes.getTolerances()[0]
    assert rtol == scene.coupling.shell_rtol
    cs.opt.refresh_its = 10
    assert cs.ladder.refresh_limit() == 10

    def run(norms):
        return [cs.ladder.chord_test(snes, k, (0.0, 0.0, f)) for k, f in enumerate(norms)]

    fast = [1.0, 0.1, 0.01, 0.9 * rtol]
    assert run(fast) == [R.ITERATING] * 3 + [R.CONVERGED_FNORM_RELATIVE]
    slow = [1.0, 0.8, 0.64]  # rate 0.8: ~31 iterations to 1e-3
    assert run(slow)[-1] == R.DIVERGED_MAX_IT and cs.ladder._chord_slow[0] == 2 and 25 < cs.ladder._chord_slow[1] < 35
    cs.ladder._chord_slow = None
    nearly = [1.0, 0.3, 0.09, 0.027]  # rate 0.3: converges at 6 < 10, so it goes on
    assert run(nearly) == [R.ITERATING] * 4 and cs.ladder._chord_slow is None
    assert run([1.0, float("nan")])[-1] == R.DIVERGED_FUNCTION_NANORINF
    # a fresh-but-frozen Jacobian (no budget): a slow chord goes on, a diverging one stops
    fresh = [cs.ladder.chord_test(snes, k, (0.0, 0.0, f), budget=False) for k, f in enumerate(slow + [0.5])]
    assert fresh == [R.ITERATING] * 4
    fresh = [cs.ladder.chord_test(snes, k, (0.0, 0.0, f), budget=False) for k, f in enumerate([1.0, 0.5, 1.2])]
    assert fresh == [R.ITERATING] * 2 + [R.DIVERGED_DTOL]
