"""Coupled runs (shellwave.driver.coupled: CoupledRun, build_coupled): outputs and active terms, the
terms a scene leaves out, options reaching the solvers, resume = uninterrupted, extending a
finished run, a failure that keeps the last good step. Runs serially and on 2 ranks.
"""

import json

import numpy as np
import pytest

import shellwave  # noqa: F401
from shellwave.config import scenes
from shellwave.driver.coupled import build_coupled, run_coupled
from shellwave.errors import InputError, SolverError
from shellwave.driver.build import build_surface
from conftest import TINY_COUPLED as TINY, summary_of as _summary


@pytest.fixture(scope="module")
def starfish_run(tiny_coupled_run, work):
    """The session's tiny starfish run."""
    scene, out = tiny_coupled_run
    return scene, out, work[2]


# The file's tests in two xdist groups (two workers): the second, runs that share nothing.
SECOND = pytest.mark.xdist_group("coupled-2")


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
    from shellwave.driver.io import read_index, read_series
    assert [set(s.fields) for s in read_index(out / "fields.xdmf")] == [{"c", "u"}] * 3  # t = 0, 3, 6 steps
    assert all(np.isfinite(u).all() for u in read_series(out / "fields.xdmf", "u")[2])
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
    meta = json.loads((part / "checkpoint" / "manifest.json").read_text())
    assert meta["step"] == 4 and _summary(part)["stopped"] == {"step": 4, "t": meta["t"], "by": "stop_after"}
    run_coupled(None, comm=comm, resume=part)
    a, b = _summary(full), _summary(part)
    assert b["resumed_from_step"] == 4
    # one series: the resumed run continued fields.xdmf, to the uninterrupted run's times and values
    from shellwave.driver.io import read_series
    _, ta, ua = read_series(full / "fields.xdmf", "u")
    _, tb, ub = read_series(part / "fields.xdmf", "u")
    assert ta == tb and max(float(np.abs(x - y).max()) for x, y in zip(ua, ub)) < 1e-10
    _same_shape_rows(full, part)
    assert abs(a["diagnostics"]["max_c_final"] - b["diagnostics"]["max_c_final"]) < 1e-12


@pytest.mark.parallel
def test_one_and_two_ranks_agree(work, comm, capfd):
    """A coupled run gives the same answer on 1 and 2 ranks (tight shell tolerance, so that
    partition-dependent round-off cannot change the chord iteration counts); `shellwave plot`
    on 2 ranks: rank 0 draws, and drawing it again is refused on every rank."""
    from mpi4py import MPI
    from conftest import cli_in_process
    if comm.size == 1:
        pytest.skip("the 2-rank session compares with a serial run")
    _, _, base = work
    scene = scenes.load("starfish", TINY + ["time.t_end=0.2", "coupling.shell_rtol=1e-10", "output.every=2"])
    world = run_coupled(scene, base / "np2", comm=comm)
    serial = run_coupled(scene, base / f"np1-rank{comm.rank}", comm=MPI.COMM_SELF)
    a, b = _summary(world), _summary(serial)
    assert (a["ranks"], b["ranks"]) == (2, 1)
    for key in ("max_c_final", "volume_rel_error_max"):
        assert abs(a["diagnostics"][key] - b["diagnostics"][key]) < 1e-10, key
    # total c, volume error, centroid, max |u| (the asymmetry column is a max over nodes: also equal)
    ra, rb = (np.loadtxt(d / "shape.csv", delimiter=",", skiprows=1) for d in (world, serial))
    assert ra.shape == rb.shape and np.max(np.abs(ra - rb)) < 1e-9
    r = cli_in_process(capfd, "plot", world)
    assert r.returncode == 0 and (world / "overview.png").is_file(), r.stderr
    assert (f"figure: {world / 'overview.png'}" in r.stdout) == (comm.rank == 0)
    r = cli_in_process(capfd, "plot", world)
    assert r.returncode == 2 and ("exists; pass --overwrite" in r.stderr) == (comm.rank == 0)  # rank 0 reports


def test_finished_run_is_extended(work, tight_run, comm):
    """A finished run keeps a final checkpoint (here 3 steps, checkpoint_every = 2: written at
    the end, not by the period); --resume with a later t_end continues it to the uninterrupted
    longer run. Resuming it unchanged, or changing anything but the end time, is refused."""
    _, _, base = work
    short = run_coupled(scenes.load("starfish", TIGHT + ["time.t_end=0.15", "time.checkpoint_every=2"]),
                        base / "short", comm=comm)
    assert json.loads((short / "checkpoint" / "manifest.json").read_text())["step"] == 3
    with pytest.raises(InputError, match="time.t_end: the checkpoint is at t=0.15 "):
        run_coupled(None, comm=comm, resume=short)
    with pytest.raises(InputError, match="shell.Y cannot change on resume"):
        run_coupled(None, comm=comm, resume=short, extend=["time.t_end=0.3", "shell.Y=2"])
    run_coupled(None, comm=comm, resume=short, extend=["time.t_end=0.3"])
    b = json.loads((short / "summary-resume-000003.json").read_text())
    assert b["steps"] == 6 and b["scene"]["time"]["t_end"] == 0.3
    assert json.loads((short / "summary.json").read_text())["steps"] == 3  # the first summary kept
    _same_shape_rows(tight_run, short)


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
    meta = json.loads((base / "late" / "checkpoint" / "manifest.json").read_text())
    assert meta["step"] == 3 and meta["t"] == pytest.approx(0.15, abs=1e-12)
    monkeypatch.undo()
    run_coupled(None, comm=comm, resume=base / "late")
    s = _summary(base / "late")
    assert s["steps"] == 6 and s["t_final"] == pytest.approx(0.3, abs=1e-12)


def test_a_run_summary_carries_the_resolution_warning(starfish_run):
    _, out, _ = starfish_run
    s = json.loads((out / "summary.json").read_text())
    h, sigma = s["mesh"]["h_max"], s["scene"]["chemistry"]["sigma"]
    assert (len(s["warnings"]) == 1) == (2.3548 * sigma / h < 3) and all("not resolved" in w for w in s["warnings"])


@pytest.mark.parallel
def test_multirate_resume_equals_uninterrupted(work, comm):
    """coupling.shell_every = 2, interrupted after step 4 (between two solves: the step since
    the last solve, its time and u are in the checkpoint): the resumed run solves at step 5
    as the uninterrupted one does, and ends equal to it."""
    _, _, base = work
    sc = TIGHT + ["coupling.shell_every=2", "time.checkpoint_every=2"]
    full = run_coupled(scenes.load("starfish", sc), base / "mr-full", comm=comm)
    part = run_coupled(scenes.load("starfish", sc), base / "mr-part", comm=comm, stop_after=4)
    run_coupled(None, comm=comm, resume=part)
    a, b = _summary(full), _summary(part)
    assert b["resumed_from_step"] == 4 and a["shell"]["shell_solves"] == b["shell"]["shell_solves"]
    assert a["shell"]["multirate_defect_max"] == pytest.approx(b["shell"]["multirate_defect_max"], rel=1e-9)
    _same_shape_rows(full, part)
    assert abs(a["diagnostics"]["max_c_final"] - b["diagnostics"]["max_c_final"]) < 1e-12
