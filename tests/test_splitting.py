"""The coupled step (shellwave.coupling.splitting: CoupledShell): step cuts and relaxation of a
stiff step, the predictor, adaptive substeps, the conservative wave form, the start and the
output solves.
"""


import numpy as np
import pytest

import shellwave  # noqa: F401
from mpi4py import MPI
from shellwave.config import scenes
from shellwave.driver.coupled import build_coupled, run_coupled
from shellwave.errors import InputError, SolverError
from shellwave.driver.build import build_surface
from conftest import TINY_COUPLED as TINY, summary_of as _summary


# The file's tests in two xdist groups (two workers): the second, runs that share nothing.
SECOND = pytest.mark.xdist_group("coupled-2")


@SECOND
def test_stiff_step_is_cut_or_stops_with_reason(work, comm):
    """Ascidian-strength activation (A_C = 3 at the pulse) in big steps: the driver either
    cuts steps (logged, counted) or stops with SNES's reason and keeps a checkpoint; no NaN.
    Newton capped at 12 iterations: the second full step needs 29 from the last state
    (measured), so it has to be cut (measured: 2 cuts, to dt/4)."""
    _, _, base = work
    scene = scenes.load("starfish", TINY + ["shell.A_C=3.0", "shell.A_I=1.6", "time.dt=0.15", "time.t_end=0.3",
                                            "coupling.max_cuts=3", "coupling.relax_steps=0", "coupling.start_steps=4",
                                            "petsc.shell_snes_max_it=12"])
    try:
        out = run_coupled(scene, base / "stiff", comm=comm)
    except SolverError as e:
        assert "SNES" in str(e) or "DIVERGED" in str(e) and "checkpoint" in str(e)
        assert (base / "stiff" / "checkpoint" / "manifest.json").exists()
        return
    s = _summary(out)
    assert s["shell"]["step_cuts"] >= 1 and np.isfinite(s["diagnostics"]["max_c_final"])


@pytest.mark.slow  # two stiff runs, 6.6 min of the 26 of a cold make test on a loaded day (make test-full)
@SECOND
def test_failed_step_relaxes_instead_of_stopping(work, comm):
    """The same stiff first step with no step cuts allowed. With plain Newton steps (the scene
    asks for them) Newton fails and the overdamped relaxation at the frozen chemistry carries
    the shell to equilibrium (measured: 7 pseudo-steps); with relax_steps = 0 and no cuts it
    would stop. Newton's default backtracking converges on the same step by itself."""
    _, _, base = work
    stiff = TINY + ["shell.A_C=3.0", "shell.A_I=1.6", "time.dt=0.15", "time.t_end=0.15", "coupling.max_cuts=0",
                    "coupling.start_steps=4"]  # as above: a one-step start fails its 30 iterations first
    s = _summary(run_coupled(scenes.load("starfish", stiff + ["petsc.shell_snes_linesearch_type=basic"]),
                             base / "relax", comm=comm))
    assert s["shell"]["relaxations"] >= 1 and s["shell"]["relaxation_steps"] >= s["shell"]["relaxations"]
    assert s["shell"]["step_cuts"] == 0
    assert np.isfinite(s["diagnostics"]["max_c_final"])
    s = _summary(run_coupled(scenes.load("starfish", stiff), base / "backtrack", comm=comm))
    assert s["shell"]["relaxations"] == 0 and s["shell"]["step_cuts"] == 0
    assert np.isfinite(s["diagnostics"]["max_c_final"])


def test_predictor_backoff_after_only_the_last_state_converged(work, comm, monkeypatch):
    """When only Newton from uⁿ converges, the next 1, 2, 4 solves start from uⁿ (no predictor);
    a predicted solve that converges resets the schedule. A stand-in solve converges only from
    uⁿ (every attempt's start recorded), so the schedule itself is what is checked."""
    scene, _, _ = work
    cs = build_coupled(scene, build_surface(scene, comm))
    sh = cs.shell
    c = cs.c_geom.x.array.copy()
    u_n = sh.u.x.array.copy()
    starts, accept_any = [], [False]

    def solve(raise_on_failure=True):
        from_un = bool(np.array_equal(sh.u.x.array, u_n))
        starts[-1].append(from_un)
        return 2 if from_un or accept_any[0] else -1

    def equilibrate() -> str:
        sh.u.x.array[:] = u_n
        cs.u_old[:] = u_n - 1e-3  # a predictor away from uⁿ
        starts.append([])
        cs.equilibrate(c)
        return "P" if not starts[-1][0] else "-"  # P: the first attempt was the predictor

    monkeypatch.setattr(sh, "solve", solve)
    pattern = "".join(equilibrate() for _ in range(12))
    assert all(s[-1] for s in starts), "every solve ends converged from uⁿ"
    # predicted (fails, then uⁿ), 1 skipped, predicted, 2 skipped, predicted, 4 skipped, ...
    assert pattern == "P-P--P----P-", pattern
    assert cs.ladder._predict_backoff == 8
    accept_any[0] = True  # the predictor works again: the schedule resets
    for _ in range(9):
        equilibrate()
    assert cs.ladder._predict_backoff == 0 and cs.ladder._skip_predict == 0


def _adaptive(dt, extra=()):
    """TINY with a tight shell tolerance, so that runs differ by their time steps only."""
    return scenes.load("starfish", TINY + [f"time.dt={dt}", f"output.every={max(1, round(0.3 / dt))}",
                                           "coupling.shell_rtol=1e-8", "coupling.max_cuts=5", *extra])


@pytest.mark.slow  # 4 runs, the reference in 32 steps: an accuracy study (make test-full)
@SECOND
def test_adaptive_step_controls_the_error(work, comm):
    """time.adaptive: the 0.3 time units as one step split into substeps 0.3/2^k by the
    chemistry's error estimate, against fixed steps of 0.3/32 (reference). Measured (max c at
    t = 0.3): tol 1e-2: 12 substeps, error 4.5e-3; tol 1e-3: 23 substeps, 2.9e-4; tol 1e-4:
    all 32 substeps at 0.3/32, equal to the reference to 4e-14; fixed 0.3/8: 4.0e-3."""
    _, _, base = work
    ref = _summary(run_coupled(_adaptive(0.3 / 32), base / "ad-ref", comm=comm))
    fixed = _summary(run_coupled(_adaptive(0.3 / 8), base / "ad-fixed8", comm=comm))
    runs = {tol: _summary(run_coupled(_adaptive(0.3, ["time.adaptive=true", f"time.tol={tol}"]), base / f"ad-{tol}",
                                      comm=comm)) for tol in (1e-2, 1e-3)}

    def err(s):
        return abs(s["diagnostics"]["max_c_final"] - ref["diagnostics"]["max_c_final"])

    n = {tol: s["shell"]["substeps"] for tol, s in runs.items()}
    assert all(s["steps"] == 1 and s["shell"]["step_cuts"] == 0 for s in runs.values())
    assert 8 < n[1e-2] < n[1e-3] < 32, n                     # tighter tolerance, more (but fewer than ref) steps
    assert err(runs[1e-3]) < err(runs[1e-2]) / 5, (err(runs[1e-3]), err(runs[1e-2]))
    assert err(runs[1e-3]) < err(fixed) / 5, (err(runs[1e-3]), err(fixed))
    assert runs[1e-3]["shell"]["min_substep"] == pytest.approx(0.3 / 32)  # started at the finest level


def _rate_integrals(form: str, comm, nsteps: int = 4) -> tuple[float, list[float]]:
    """∫ c_t dA on the surface the chemistry last saw, after the start and after each step."""
    from dolfinx import fem
    from mpi4py import MPI
    from shellwave.physics.reaction_diffusion import gaussian_pulse
    from shellwave.geometry.geodesics import distance_function, origin_point, resolve_method
    scene = scenes.load("starfish", TINY + [f"coupling.wave_form={form}"])
    surface = build_surface(scene, comm)
    cs = build_coupled(scene, surface)
    dist = distance_function(surface, origin_point(surface, "pole"), resolve_method(surface, "auto"))
    cs.chem.set_initial(*gaussian_pulse(dist, sigma=scene.chemistry.sigma, gamma=cs.model.gamma))
    cs.start(steps=1)
    P = fem.form(cs.chem.g.area * cs.chem.second * cs.chem.dx)
    out = [comm.allreduce(fem.assemble_scalar(P), op=MPI.SUM)]
    for _ in range(nsteps):
        cs.step()
        out.append(comm.allreduce(fem.assemble_scalar(P), op=MPI.SUM))
    return cs.model.alpha * scene.time.dt, out


@SECOND
def test_conservative_wave_form_keeps_the_rate_integral(comm):
    """On the moving surface the material form J c_tt drains ∫ c_t dA by ∫ c_t ∂_t(dA) (the ascidian's
    cap turns c < 0 and buckles: docs/results.md); the conservative form (1/J) ∂_t(J c_t) keeps it, up to
    Crank–Nicolson's damping factor per step. Measured here (1 and 2 ranks alike): material −1.9 … −3.0 %
    per step, conservative ≤ 2e-13."""
    ad, material = _rate_integrals("material", comm)
    _, conservative = _rate_integrals("conservative", comm)
    factor = (1 - ad / 2) / (1 + ad / 2)
    cons = np.array(conservative)
    assert np.allclose(cons[1:], cons[:-1] * factor, rtol=1e-10, atol=0), cons
    mat = np.array(material)
    assert material[0] == pytest.approx(conservative[0], rel=1e-12)  # the same start
    assert np.all(mat[1:] < mat[:-1] * factor - 1e-3 * abs(mat[0])), mat  # drained at every step


@SECOND
def test_conservative_wave_form_is_validated():
    with pytest.raises(InputError, match="coupling.wave_form: 'lagrangian' is not one of"):
        scenes.load("starfish", TINY + ["coupling.wave_form=lagrangian"])
    with pytest.raises(InputError, match="coupling.wave_form: 'conservative' needs coupling.mode"):
        scenes.load("starfish", TINY + ["coupling.wave_form=conservative", "coupling.mode=insensitive"])
    with pytest.raises(InputError, match="coupling.wave_form: 'conservative' needs coupling.mode"):
        scenes.load("walking-sphere-insensitive", ["coupling.wave_form=conservative"])
    assert scenes.load("walking-sphere", ["coupling.wave_form=conservative"]).coupling.wave_form == "conservative"


def _started(scene, comm):
    from shellwave.physics.reaction_diffusion import gaussian_pulse
    from shellwave.geometry.geodesics import distance_function, origin_point, resolve_method
    surface = build_surface(scene, comm)
    cs = build_coupled(scene, surface)
    dist = distance_function(surface, origin_point(surface, "pole"), resolve_method(surface, "auto"))
    cs.chem.set_initial(*gaussian_pulse(dist, sigma=scene.chemistry.sigma, gamma=cs.model.gamma))
    cs.start(steps=1)
    return cs


def test_start_stopped_at_a_limit_point_goes_on_overdamped(work, comm, monkeypatch, caplog):
    """Where the start's static continuation stops (measured: the buckling sphere at size 0.075
    at s = 0.94 of its initial pulse), overdamped steps carry the shell to the full initial
    concentration and the static Newton finishes: the same equilibrium as the plain start.
    Stand-in: a continuation that stops at s = 0.5."""
    import shellwave.solvers.shell as shell_mod
    scene, _, _ = work
    u_ref = _started(scene, comm).shell.u.x.array.copy()

    def stopped(shell, apply, **kwargs):
        apply(0.5)
        shell.solve()
        raise SolverError("continuation stopped at s=0.5 after 9 step cuts in a row (increment 0.002): stand-in")

    monkeypatch.setattr(shell_mod, "continuation", stopped)
    with caplog.at_level("INFO", logger="shellwave"):
        cs = _started(scene, comm)
    assert "going on with overdamped steps from s=0.5" in caplog.text
    assert "full initial concentration reached" in caplog.text
    assert np.array_equal(cs.c_geom.x.array, cs.chem.c.x.array)
    scale = comm.allreduce(float(np.abs(u_ref).max()), op=MPI.MAX)
    diff = comm.allreduce(float(np.abs(cs.shell.u.x.array - u_ref).max()), op=MPI.MAX)
    assert scale > 1e-3 and diff < 1e-6 * scale, (diff, scale)


def test_failed_output_solve_keeps_the_run(work, comm, monkeypatch, caplog):
    """Strang's extra solve for the written u (the equilibrium of the written c) may fail where
    the step converged: the output then carries the step's u (logged, counted), the state is
    unchanged, and the run goes on."""
    scene, _, _ = work
    cs = build_coupled(scene, build_surface(scene, comm))
    cs.start(steps=1)
    cs.step()
    assert cs._midpoint
    u, u_old = cs.shell.u.x.array.copy(), cs.u_old.copy()

    def fail(*args, **kwargs):
        cs.shell.u.x.array[:] += 1.0  # a failed solve leaves its own state behind
        raise SolverError("shell SNES failed (stand-in)")

    monkeypatch.setattr(cs, "equilibrate", fail)
    with caplog.at_level("WARNING", logger="shellwave"):
        with cs.synced():
            assert np.array_equal(cs.shell.u.x.array, u)
    assert np.array_equal(cs.shell.u.x.array, u) and np.array_equal(cs.u_old, u_old)
    assert cs.stats["unsynced_outputs"] == 1
    assert "the written u is the step's own" in caplog.text
    monkeypatch.undo()
    cs.step()
    assert np.all(np.isfinite(cs.shell.u.x.array))


def test_output_solve_extrapolates_half_a_step(work, comm, monkeypatch):
    """Strang's u is the equilibrium of the midpoint c, half a step behind the written c: the
    output solve starts from u + (u − uⁿ⁻¹)/2 and puts u, uⁿ⁻¹ and the step length back."""
    scene, _, _ = work
    cs = build_coupled(scene, build_surface(scene, comm))
    cs.start(steps=1)
    cs.step()
    cs.step()
    u, u_old, dt_old = cs.shell.u.x.array.copy(), cs.u_old.copy(), cs._dt_old
    assert dt_old == pytest.approx(cs.dt)
    real, seen = cs.equilibrate, {}

    def spy(c, **kwargs):
        seen.update(kwargs, start=cs.shell.u.x.array.copy())
        return real(c, **kwargs)

    monkeypatch.setattr(cs, "equilibrate", spy)
    with cs.synced():
        pass
    assert seen["predict"] is True and seen["dt"] == pytest.approx(0.5 * dt_old)
    assert np.array_equal(seen["start"], u)  # equilibrate extrapolates from here
    assert np.array_equal(cs.shell.u.x.array, u) and np.array_equal(cs.u_old, u_old) and cs._dt_old == dt_old


@pytest.mark.parallel
@SECOND
def test_multirate_solves_the_shell_every_kth_step(work, comm):
    """coupling.shell_every = 3: the shell is solved at the first two steps (no slope yet), then
    at every third; the steps between see u extrapolated in time, and the output solves stay
    (the written u is the written c's equilibrium). Six steps: 3 solves fewer than k = 1. Measured
    (380 cells, dt 0.05, t = 0.3, the pulse's fast start): largest solve-to-extrapolation distance
    0.025 ℓ (max |u| 0.14 ℓ), final max c 1.0e-3 from k = 1 (k = 2: 0.018 ℓ, 1.6e-3)."""
    _, _, base = work
    every = {k: _summary(run_coupled(scenes.load("starfish", TINY + ["coupling.shell_rtol=1e-8",
                                                                     f"coupling.shell_every={k}"]),
                                     base / f"mr-{k}", comm=comm)) for k in (1, 3)}
    one, three = every[1]["shell"], every[3]["shell"]
    assert one["shell_solves"] - three["shell_solves"] == 3, (one["shell_solves"], three["shell_solves"])
    assert "multirate_defect_max" not in one
    u_max = max(np.loadtxt(base / "mr-1" / "shape.csv", delimiter=",", skiprows=1)[:, 6])
    assert 0 < three["multirate_defect_max"] < 0.5 * u_max, (three["multirate_defect_max"], u_max)
    dc = abs(every[3]["diagnostics"]["max_c_final"] - every[1]["diagnostics"]["max_c_final"])
    assert 0 < dc < 3e-3, dc


@SECOND
def test_multirate_is_validated():
    with pytest.raises(InputError, match=r"coupling.shell_every: .*0.*1"):
        scenes.load("starfish", TINY + ["coupling.shell_every=0"])
    with pytest.raises(InputError, match="coupling.shell_every: multirate steps"):
        scenes.load("starfish", TINY + ["coupling.shell_every=2", "time.adaptive=true"])
    from shellwave.coupling.splitting import CouplingOptions
    with pytest.raises(InputError, match="coupling.shell_every: multirate steps"):
        CouplingOptions(shell_every=2, adaptive_tol=1e-3)
