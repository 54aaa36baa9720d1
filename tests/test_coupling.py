"""Coupled driver (shellwave.coupling.splitting, shellwave.driver.coupled): terms left out, resume =
uninterrupted, step cutting, splitting order. Runs serially and on 2 ranks.

One compiled shell variant is shared (sphere with volume penalty, the starfish forms);
"no volume term" is checked on the same mesh type without compiling the shell.
"""

import json

import numpy as np
import pytest

import shellwave  # noqa: F401
from mpi4py import MPI
from shellwave.config import scenes
from shellwave.driver.coupled import build_coupled, run_coupled
from shellwave.errors import InputError, SolverError
from shellwave.driver.build import build_surface


# start_steps = 1: the mild starfish start needs no continuation (the same equilibrium to 1e-12
# as 4 steps, measured; the start was 9 of a run's 12 s)
TINY = ["mesh.size=0.3", "time.crossings=0", "time.dt=0.05", "time.t_end=0.3", "output.every=3", "coupling.start_steps=1"]


def _summary(out):
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def work(tmp_path_factory, comm):
    """(the tiny starfish scene, None, a folder for this module's runs): most tests need no run."""
    from pathlib import Path
    p = tmp_path_factory.mktemp("cpl") if comm.rank == 0 else None
    return scenes.load("starfish", TINY), None, Path(comm.bcast(str(p) if p else None, root=0))


@pytest.fixture(scope="module")
def starfish_run(tiny_coupled_run, work):
    """The session's tiny starfish run (conftest's TINY_COUPLED is this module's TINY)."""
    from conftest import TINY_COUPLED
    assert TINY_COUPLED == TINY
    scene, out = tiny_coupled_run
    return scene, out, work[2]


# The file's tests in two xdist groups (two workers): the second, runs that share nothing.
SECOND = pytest.mark.xdist_group("test_coupling-2")


@pytest.mark.parallel
def test_run_outputs_and_terms(starfish_run):
    scene, out, _ = starfish_run
    s = _summary(out)
    terms = s["active_terms"]
    assert "laplace-beltrami (deformed metric)" in terms and "shell: volume penalty" in terms
    assert "shell: viscous increment" in terms  # the scene's overdamped relaxation (shell.viscosity > 0)
    assert "recovery w" not in terms and "shell: gravity" not in terms and "shell: rest curvature" not in terms
    assert s["steps"] == 6 and s["shell"]["step_cuts"] == 0
    # the volume penalty holds V at V̄ (μ_V = 24 Yh/R⁴) to a fraction of a percent here
    assert 0 < s["diagnostics"]["volume_rel_error_max"] < 5e-3
    assert s["diagnostics"]["rotational_asymmetry_max"] < 0.02 and s["diagnostics"]["axisymmetry_lost"] is None
    w = s["wall_time"]
    assert min(w[k] for k in ("loop_chemistry", "loop_shell_residual", "loop_shell_jacobian", "loop_shell_solve",
                              "output")) > 0, w  # each part measured
    # mesh, set-up, start and time loop are disjoint intervals of the run (on one rank: the
    # phases are maxima over ranks, the loop and total rank 0's own)
    if s["ranks"] == 1:
        assert 0 < w["mesh"] + w["setup"] + w["start"] + w["loop"] <= w["total"], w
    import h5py
    with h5py.File(out / "fields.h5") as h:
        assert set(h["Function"]) == {"c", "u"}
        assert len(h["Function/u"]) == 3  # t = 0, 3, 6 steps
        assert all(np.isfinite(h["Function/u"][k][:]).all() for k in h["Function/u"])
    kymo = np.loadtxt(out / "kymograph.csv", delimiter=",", skiprows=1)
    assert kymo.shape[0] == 3 and np.all(np.isfinite(kymo))


@pytest.mark.parallel
def test_a_run_frees_its_communicators(work, comm):
    """A finished run releases its solvers and their MPI communicators (measured: 29–32 kept
    per run when the PETSc callbacks held the solver, 0 serially and 8 on 2 ranks now)."""
    from conftest import free_communicators
    _, _, base = work
    scene = scenes.load("starfish", TINY + ["time.t_end=0.1"])
    run_coupled(scene, base / "free-0", comm=comm)   # first-use allocations (MPI, PETSc) not counted
    before = free_communicators(comm)
    run_coupled(scene, base / "free-1", comm=comm)
    assert before - free_communicators(comm) <= 10


def test_scene_leaves_out_unused_terms(comm):
    """Insensitive mode compiles no deformed metric into the chemistry; μ_V = 0 builds no volume
    forms (the faceted scenes' shell variant, so no extra compile)."""
    scene = scenes.load("starfish", TINY + ["coupling.mode=insensitive", "shell.mu_V=0"])
    cs = build_coupled(scene, build_surface(scene, comm))
    assert cs.chem.displacement is None and not cs.chem.g.deformed
    assert not cs.shell.has_volume and "volume penalty" not in cs.shell.terms
    assert cs.shell.u_prev is not None  # viscosity > 0 in the scene: the viscous term is built


@pytest.mark.parametrize("option, check", [
    ("shell_sm_pc_factor_mat_solver_type=superlu_dist", lambda pc: pc.getFactorSolverType() == "superlu_dist"),
    ("shell_sm_mat_mumps_icntl_14=45", lambda pc: pc.getFactorMatrix().getMumpsIcntl(14) == 45)])
def test_scene_options_reach_the_volume_solver(comm, option, check):
    """A scene's shell_sm_* options configure the LU inside the Sherman–Morrison PC of the volume
    term, the factor's own ones (read at its first factorisation) included; they used to be in
    the database only while the SNES read its options (measured: a superlu_dist run was MUMPS,
    and a block low-rank one stored uncompressed factors)."""
    scene = scenes.load("starfish", TINY + [f"petsc.{option}"])
    cs = build_coupled(scene, build_surface(scene, comm))
    cs.chem.c.x.array[:] = 0.5  # uniform activation: the start has a shell to solve
    cs.start(steps=1)
    assert cs.shell.snes.getIterationNumber() > 0
    assert check(cs.shell.snes.getKSP().getPC().getPythonContext().inner.getPC())


# A resumed run refreshes the shell Jacobian, so its chord iterates differ from the
# uninterrupted run's by the shell tolerance: with shell_rtol = 1e-5 the final max c differed
# by 4.6e-9 (measured); with shell_rtol = 1e-10 both runs agree to round-off.
TIGHT = TINY + ["coupling.shell_rtol=1e-10"]


@pytest.fixture(scope="module")
def tight_run(work, comm):
    _, _, base = work
    return run_coupled(scenes.load("starfish", TIGHT), base / "full-tight", comm=comm)


def _same_shape_rows(full, part):
    ra = np.loadtxt(full / "shape.csv", delimiter=",", skiprows=1)
    rb = np.loadtxt(part / "shape.csv", delimiter=",", skiprows=1)
    assert ra.shape == rb.shape
    assert np.max(np.abs(ra - rb)) < 1e-11, np.max(np.abs(ra - rb))


@pytest.mark.parallel
def test_resume_equals_uninterrupted(work, tight_run, comm):
    _, _, base = work
    full = tight_run
    ck = scenes.load("starfish", TIGHT + ["time.checkpoint_every=2"])
    part = run_coupled(ck, base / "part", comm=comm, stop_after=4)   # "interrupted" after step 4
    meta = json.loads((part / "checkpoint" / "meta.json").read_text())
    assert meta["step"] == 4 and not (part / "summary.json").exists()
    run_coupled(None, comm=comm, resume=part)
    a, b = _summary(full), _summary(part)
    assert b["resumed_from_step"] == 4 and (part / "fields-resume-000004.xdmf").exists()
    assert (part / "fields.xdmf").exists()                              # nothing replaced
    _same_shape_rows(full, part)
    assert abs(a["diagnostics"]["max_c_final"] - b["diagnostics"]["max_c_final"]) < 1e-12


def test_finished_run_is_extended(work, tight_run, comm):
    """A finished run keeps a final checkpoint (here 3 steps, checkpoint_every = 2: written at
    the end, not by the period); --resume with a later t_end continues it to the uninterrupted
    longer run. Resuming it unchanged, or changing anything but the end time, is refused."""
    _, _, base = work
    short = run_coupled(scenes.load("starfish", TIGHT + ["time.t_end=0.15", "time.checkpoint_every=2"]),
                        base / "short", comm=comm)
    assert json.loads((short / "checkpoint" / "meta.json").read_text())["step"] == 3
    with pytest.raises(InputError, match="time.t_end: the checkpoint is at t=0.15 "):
        run_coupled(None, comm=comm, resume=short)
    with pytest.raises(InputError, match="shell.Y cannot change on resume"):
        run_coupled(None, comm=comm, resume=short, extend=["time.t_end=0.3", "shell.Y=2"])
    run_coupled(None, comm=comm, resume=short, extend=["time.t_end=0.3"])
    b = json.loads((short / "summary-resume-000003.json").read_text())
    assert b["steps"] == 6 and b["scene"]["time"]["t_end"] == 0.3
    assert _summary(short)["steps"] == 3                                  # the first summary kept
    _same_shape_rows(tight_run, short)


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
        assert (base / "stiff" / "checkpoint" / "meta.json").exists()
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


def test_invalid_coupled_scenes():
    with pytest.raises(InputError, match="coupling"):
        scenes.load("telegraph-sphere", ["coupling.mode=sensitive"])
    with pytest.raises(InputError, match="shell.A_C"):
        scenes.load("starfish", ["shell.A_C=100"])
    with pytest.raises(InputError, match="time.crossings"):
        scenes.load("starfish", ["time.crossings=-1"])
    with pytest.raises(InputError, match="output.fields"):
        scenes.load("telegraph-sphere", ["output.fields=['u']"])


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


@SECOND
def test_adaptive_resume_equals_uninterrupted(work, comm):
    """The controller's history and level go into the checkpoint: a resumed adaptive run takes
    the same substeps as an uninterrupted one (shell_rtol 1e-10 as in the resume test above:
    the resumed run refreshes the shell Jacobian; at 1e-8 the states differed by 3e-11)."""
    _, _, base = work
    extra = ["time.adaptive=true", "time.tol=1e-3", "time.checkpoint_every=1", "output.every=1",
             "coupling.shell_rtol=1e-10"]
    full = run_coupled(_adaptive(0.1, extra), base / "ad-full", comm=comm)
    part = run_coupled(_adaptive(0.1, extra), base / "ad-part", comm=comm, stop_after=1)
    run_coupled(None, comm=comm, resume=part)
    a, b = _summary(full), _summary(part)
    assert b["resumed_from_step"] == 1 and a["shell"]["substeps"] == b["shell"]["substeps"] > 3
    ra = np.loadtxt(full / "shape.csv", delimiter=",", skiprows=1)
    rb = np.loadtxt(part / "shape.csv", delimiter=",", skiprows=1)
    assert ra.shape == rb.shape
    assert np.max(np.abs(ra - rb)) < 1e-11, np.max(np.abs(ra - rb))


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


@SECOND
def test_failure_after_a_converged_step_checkpoints_that_step(work, comm, monkeypatch):
    """A failure after step n converged (here at its output) leaves the state at step n: the
    checkpoint says step n at t_n, and the resumed run ends at t_end with the full step count."""
    from contextlib import contextmanager
    from shellwave.coupling.splitting import CoupledShell
    _, _, base = work
    scene = scenes.load("starfish", TINY + ["time.checkpoint_every=100"])  # no periodic checkpoint
    real = CoupledShell.synced

    @contextmanager
    def synced(self):
        if self.t > 0.1:
            raise SolverError("output solve failed (stand-in)")
        with real(self):
            yield

    monkeypatch.setattr(CoupledShell, "synced", synced)
    with pytest.raises(SolverError, match=r"last good state \(step 3\)"):
        run_coupled(scene, base / "late", comm=comm)
    meta = json.loads((base / "late" / "checkpoint" / "meta.json").read_text())
    assert meta["step"] == 3 and meta["t"] == pytest.approx(0.15, abs=1e-12)
    monkeypatch.undo()
    run_coupled(None, comm=comm, resume=base / "late")
    s = _summary(base / "late")
    assert s["steps"] == 6 and s["t_final"] == pytest.approx(0.3, abs=1e-12)
