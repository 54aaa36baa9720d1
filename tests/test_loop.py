"""The shared time loop (shellwave/driver/loop.py): a rigid run stops on a signal like a coupled
one (checkpoint, csv files, a summary saying where it stopped) and resumes to the
uninterrupted run; a solver failure keeps the last good state."""

import json
import os
import signal

import numpy as np
import pytest

from shellwave.config import scenes
from shellwave.driver import dispatch
from shellwave.driver.loop import SceneRun, extended
from shellwave.driver.rigid import RigidRun
from shellwave.errors import InputError, Interrupted, SolverError

RIGID = ["mesh.size=0.3", "time.t_end=0.1"]


def _rows(out):
    return np.loadtxt(out / "diagnostics.csv", delimiter=",", skiprows=1)


@pytest.fixture(scope="module")
def rigid_full(tmp_path_factory, comm):
    p = tmp_path_factory.mktemp("loop") if comm.rank == 0 else None
    from pathlib import Path
    base = Path(comm.bcast(str(p) if p else None, root=0))
    return base, dispatch.run(scenes.load("telegraph-sphere", RIGID), base / "full", comm=comm)


@pytest.mark.parallel
def test_rigid_run_stops_on_a_signal_and_resumes_to_the_uninterrupted_run(rigid_full, comm, monkeypatch):
    base, full = rigid_full
    step = RigidRun.step

    def signalled(self):  # SIGINT arrives during step 4 (on every rank, as mpiexec forwards it)
        step(self)
        if len(self.rows) == 4:
            os.kill(os.getpid(), signal.SIGINT)
    monkeypatch.setattr(RigidRun, "step", signalled)
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(Interrupted, match=r"stopped by a signal after step 4 \(t=0.04\).*--resume"):
        dispatch.run(scenes.load("telegraph-sphere", RIGID), base / "part", comm=comm)
    monkeypatch.setattr(RigidRun, "step", step)
    part = base / "part"
    s = json.loads((part / "summary.json").read_text())
    assert s["stopped"] == {"step": 4, "t": pytest.approx(0.04, abs=1e-14), "by": "signal"}
    assert _rows(part).shape == (5, 3)                     # the csv of what was done
    assert json.loads((part / "checkpoint" / "manifest.json").read_text())["step"] == 4
    assert signal.getsignal(signal.SIGINT) == before  # the handler restored
    dispatch.run(None, resume=part, comm=comm)
    r = json.loads((part / "summary-resume-000004.json").read_text())
    assert r["stopped"] is None and r["resumed_from_step"] == 4 and r["t_final"] == pytest.approx(s["t_end"], abs=1e-12)
    # the same steps from the same state: equal to the last bit on one rank; on two, round-off
    # (once in 7 runs the two meshes' partitions differed, hence the sums' order)
    if comm.size == 1:
        assert np.array_equal(_rows(full), _rows(part))
    assert np.max(np.abs(_rows(full) - _rows(part))) < 1e-13


def test_a_solver_failure_keeps_the_last_good_state(rigid_full, comm, monkeypatch):
    base, full = rigid_full
    step = RigidRun.step

    def failing(self):
        if len(self.rows) == 3:
            raise SolverError("TS diverged (DIVERGED_NONLINEAR_SOLVE)")
        step(self)
    monkeypatch.setattr(RigidRun, "step", failing)
    with pytest.raises(SolverError, match=r"DIVERGED_NONLINEAR_SOLVE\); last good state \(step 2\) saved in"):
        dispatch.run(scenes.load("telegraph-sphere", RIGID), base / "fail", comm=comm)
    monkeypatch.setattr(RigidRun, "step", step)
    assert json.loads((base / "fail" / "checkpoint" / "manifest.json").read_text())["step"] == 2
    dispatch.run(None, resume=base / "fail", comm=comm)
    assert np.max(np.abs(_rows(full) - _rows(base / "fail"))) < 1e-13
    if comm.size == 1:
        assert np.array_equal(_rows(full), _rows(base / "fail"))


def test_a_run_kind_overrides_only_hooks():
    """The loop, the checkpoints and the output are the base class's: the run kinds define
    what they build and record, never a loop of their own."""
    from shellwave.driver.coupled import CoupledRun
    for cls in (RigidRun, CoupledRun):
        assert issubclass(cls, SceneRun)
        for own in ("run", "save", "finish", "resume"):
            assert own not in vars(cls), f"{cls.__name__} overrides {own}"


def test_resume_may_change_the_end_and_the_ground_chord_only():
    """--resume --set: the end time, and the ground chord's strategy (it moves the result only
    within the shell tolerance: benchmarks/walking_solver.py); anything else is refused."""
    data = scenes.load("walking-sphere").as_dict()
    new = scenes.from_dict(extended(data, ["time.t_end=900", "coupling.ground_jacobian=kept"]))
    assert new.time.t_end == 900 and new.coupling.ground_jacobian == "kept"
    assert scenes.load("walking-sphere").coupling.ground_jacobian == "split"
    with pytest.raises(InputError, match="coupling.mode cannot change on resume"):
        extended(data, ["coupling.mode=insensitive"])
    with pytest.raises(InputError, match="coupling.ground_jacobian: 'lu' is not one of"):
        scenes.from_dict(extended(data, ["coupling.ground_jacobian=lu"]))


FHN = ["mesh.size=6", "time.t_end=10"]  # IMEX BDF2: its history (owned entries of a PETSc vector) is checkpointed


@pytest.mark.parallel
def test_a_checkpoint_resumes_on_another_number_of_ranks(shared_tmp, comm):
    """Written on 2 ranks, resumed on 1, and written on 1, resumed on 2: the checkpoint stores
    nodal arrays by node, so both equal the uninterrupted 2-rank run to round-off."""
    from mpi4py import MPI
    if comm.size != 2:
        pytest.skip("needs 2 ranks (mpiexec -n 2)")
    scene = scenes.load("fhn-sphere", FHN)
    full = dispatch.run(scene, shared_tmp / "full", comm=comm)
    dispatch.run(scene, shared_tmp / "2to1", comm=comm, stop_after=40)
    if comm.rank == 0:
        dispatch.run(None, resume=shared_tmp / "2to1", comm=MPI.COMM_SELF)
        dispatch.run(scene, shared_tmp / "1to2", comm=MPI.COMM_SELF, stop_after=40)
    comm.barrier()
    dispatch.run(None, resume=shared_tmp / "1to2", comm=comm)
    for part in ("2to1", "1to2"):
        s = json.loads((shared_tmp / part / "summary-resume-000040.json").read_text())
        assert s["resumed_from_step"] == 40 and s["ranks"] == (1 if part == "2to1" else 2)
        assert np.max(np.abs(_rows(full) - _rows(shared_tmp / part))) < 1e-10, part


@pytest.fixture(scope="module")
def checkpointed(rigid_full, comm):
    """A rigid run stopped at step 4 (its checkpoint intact), to copy and damage."""
    base, _ = rigid_full
    return dispatch.run(scenes.load("telegraph-sphere", RIGID), base / "ck", comm=comm, stop_after=4)


def _damage(how, ck):
    import shutil
    man = ck / "manifest.json"
    arrays = ck / json.loads(man.read_text())["arrays"]
    if how == "truncated arrays":
        arrays.write_bytes(arrays.read_bytes()[:200])
    elif how == "arrays of another step":  # e.g. a kill between a new arrays file and its manifest
        shutil.copy(arrays, ck / "state-000099.npz")
        m = json.loads(man.read_text())
        m["arrays"] = "state-000099.npz"
        man.write_text(json.dumps(m))
        (ck / "state-000099.npz").write_bytes(arrays.read_bytes()[:-1] + b"x")
    elif how == "missing arrays":
        arrays.unlink()
    elif how == "garbled manifest":
        man.write_bytes(b"\x89PNG\x00\xff")
    elif how == "manifest without keys":
        man.write_text("{}")
    elif how == "no manifest":
        man.unlink()


@pytest.mark.parametrize("how, match", [
    ("truncated arrays", r"state-000004.npz is damaged \(its SHA-256 differs from the manifest's\)"),
    ("arrays of another step", r"state-000099.npz is damaged"),
    ("missing arrays", r"state-000004.npz \(named by the manifest, step 4\) is missing"),
    ("garbled manifest", r"manifest.json is damaged"),
    ("manifest without keys", r"manifest.json is damaged \(keys missing\)"),
    ("no manifest", r"has no checkpoint \(checkpoint/manifest.json\)"),
])
def test_a_damaged_checkpoint_is_refused_in_one_line(checkpointed, tmp_path, comm, how, match):
    import shutil
    if comm.size > 1:
        pytest.skip("serial: files damaged on one rank")
    run = tmp_path / "run"
    shutil.copytree(checkpointed, run)
    _damage(how, run / "checkpoint")
    with pytest.raises(InputError, match=match) as e:
        dispatch.run(None, resume=run, comm=comm)
    assert "\n" not in str(e.value)


def test_a_checkpoint_of_another_mesh_is_refused(checkpointed, tmp_path, comm):
    import shutil
    if comm.size > 1:
        pytest.skip("serial")
    run = tmp_path / "run"
    shutil.copytree(checkpointed, run)
    man = run / "checkpoint" / "manifest.json"
    m = json.loads(man.read_text())
    m["scene"]["mesh"]["size"] = 0.35
    man.write_text(json.dumps(m))
    with pytest.raises(InputError, match="the mesh differs from the checkpoint's"):
        dispatch.run(None, resume=run, comm=comm)


def test_a_finished_crossings_run_is_extended_by_crossings(rigid_full, comm):
    """A scene that ends after a number of crossings: resuming its finished run names
    time.crossings (its t_end is not the scene's end), and a larger one extends it."""
    base, _ = rigid_full
    cube = ["mesh.size=0.3", "time.dt=0.1", "time.crossings=0.2", "time.checkpoint_every=1000"]
    out = dispatch.run(scenes.load("cube-rigid", cube), base / "crossings", comm=comm)
    with pytest.raises(InputError, match=r"extend it with --set time.crossings=N") as e:
        dispatch.run(None, resume=out, comm=comm)
    assert "\n" not in str(e.value)
    first = json.loads((out / "summary.json").read_text())
    dispatch.run(None, resume=out, comm=comm, extend=["time.crossings=0.4"])
    second = json.loads((out / f"summary-resume-{first['steps']:06d}.json").read_text())
    assert second["t_end"] == pytest.approx(2 * first["t_end"]) and second["steps"] > first["steps"]
