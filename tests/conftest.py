"""Shared fixtures: meshes are built once per session (they are collective and cheap, but
every rank must build the same ones in the same order)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def comm():
    return MPI.COMM_WORLD


@pytest.fixture(scope="session")
def sphere_p2():
    from shellwave.geometry import meshes
    return meshes.build("sphere", size=0.25, order=2)


@pytest.fixture(scope="session")
def sphere_p1():
    from shellwave.geometry import meshes
    return meshes.build("sphere", size=0.15, order=1)


# The tiny coupled run (starfish) and the tiny walking run (walking-sphere) of the session:
# built once, read by several tests (which must not write into their folders).
TINY_COUPLED = ["mesh.size=0.3", "time.crossings=0", "time.dt=0.05", "time.t_end=0.3", "output.every=3",
                "coupling.start_steps=1"]
# ground.slip 10x the scene's: settled in 13 overdamped steps instead of 35 (half the run's 73 s)
TINY_WALKING = ["mesh.size=9.0", "time.dt=2.0", "time.t_end=8.0", "output.every=2", "ground.slip=0.001"]


def _shared_dir(tmp_path_factory, comm, name):
    p = tmp_path_factory.mktemp(name) if comm.rank == 0 else None
    return Path(comm.bcast(str(p) if p else None, root=0))


@pytest.fixture(scope="session")
def tiny_coupled_run(tmp_path_factory, comm):
    """(scene, output folder) of a 6-step starfish run at mesh size 0.3 on COMM_WORLD."""
    from shellwave.config import scenes
    from shellwave.driver.coupled import run_coupled
    scene = scenes.load("starfish", TINY_COUPLED)
    return scene, run_coupled(scene, _shared_dir(tmp_path_factory, comm, "tiny-coupled") / "run", comm=comm)


@pytest.fixture(scope="session")
def tiny_walking_run(tmp_path_factory, comm):
    """Output folder of a 4-step walking-sphere run at mesh size 9 on COMM_WORLD."""
    from shellwave.config import scenes
    from shellwave.driver.coupled import run_coupled
    return run_coupled(scenes.load("walking-sphere", TINY_WALKING),
                       _shared_dir(tmp_path_factory, comm, "tiny-walking") / "world", overwrite=True, comm=comm)


@pytest.fixture(scope="module")
def work(tmp_path_factory, comm):
    """(the tiny starfish scene, None, a folder for the module's runs): the coupled test files'
    (most of their tests need no run)."""
    from shellwave.config import scenes
    return scenes.load("starfish", TINY_COUPLED), None, _shared_dir(tmp_path_factory, comm, "cpl")


def summary_of(out):
    """The summary of a run's last part (a resumed run's own, else summary.json)."""
    from shellwave.driver.io import read_summary
    return read_summary(out)


@pytest.fixture
def shared_tmp(tmp_path_factory, comm):
    """A temporary folder that is the same on every rank."""
    p = tmp_path_factory.mktemp("run") if comm.rank == 0 else None
    return Path(comm.bcast(str(p) if p else None, root=0))


def free_communicators(comm=MPI.COMM_WORLD) -> int:
    """How many more communicators MPI can create now (MPICH: about 2000 per process)."""
    import gc
    gc.collect()
    made = []
    try:
        while len(made) < 5000:
            made.append(comm.Dup())
    except MPI.Exception:
        pass
    for c in made:
        c.Free()
    return len(made)


def mpiexec() -> str:
    """The mpiexec of this Python's environment (the mpich wheel's .venv/bin/mpiexec), else the one on
    PATH (the dolfinx/dolfinx image's venv has none: its MPI is the system's)."""
    here = Path(sys.executable).parent / "mpiexec"
    found = str(here) if here.exists() else shutil.which("mpiexec")
    if found is None:
        pytest.skip("no mpiexec (neither beside this Python nor on PATH)")
    return found


def cli_command(*args, np=1) -> tuple[list[str], dict]:
    """The shellwave command line (under mpiexec for np > 1) and an environment without the
    parent's MPI variables, for a subprocess."""
    exe = [str(ROOT / ".venv" / "bin" / "shellwave")] if (ROOT / ".venv" / "bin" / "shellwave").exists() \
        else [sys.executable, "-m", "shellwave.cli"]
    cmd = exe + list(args)
    if np > 1:
        cmd = [mpiexec(), "-n", str(np)] + cmd
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "MPI", "HYDRA", "OMPI"))}
    return cmd, env


def cli_in_process(capfd, *args):
    """`shellwave ARGS` called in this process (``shellwave.cli.main``): exit status, stdout and
    stderr (file-descriptor level, as a subprocess would show them) in run_cli's shape. For
    what needs no subprocess: errors found before or while setting up a run, short commands.
    Not for PETSc options after ``--`` (they would stay in this process's options database)."""
    from types import SimpleNamespace

    from shellwave import cli
    assert "--" not in args, "PETSc options stay in the process's database: use run_cli"
    capfd.readouterr()
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as e:  # argparse
        code = e.code if isinstance(e.code, int) else 1
    out, err = capfd.readouterr()
    return SimpleNamespace(returncode=code, stdout=out, stderr=err)


def run_cli(*args, cwd=None, np=1, timeout=600):
    """Run the shellwave command line in a subprocess (serial tests only)."""
    cmd, env = cli_command(*args, np=np)
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


# files that read a session run (tiny_coupled_run) go to the worker of its main user
GROUP = {"test_plots": "test_coupled"}


@pytest.hookimpl(wrapper=True)
def pytest_collection_modifyitems(config, items):
    """Under `pytest -n N --dist loadgroup` (make test) a test file's tests stay on one worker,
    so its module fixtures (compiled shells, runs) are built once; the demos, each its own
    mpiexec run with no fixture, go to whichever worker is free.

    Two things kept the groups from working (issue 29): the marks were added after
    pytest-xdist's worker had read them (its own pytest_collection_modifyitems appends
    "@group" to the node ids the scheduler groups by), and pytest 9.2 keeps a node's id in
    `_id`, so xdist 3.8's `item._nodeid = ...` no longer changes it (pytest-xdist issue
    1386). A wrapper adds the marks before every other implementation and puts the suffix
    on the id itself after them, where xdist's did not."""
    for item in items:
        if item.path.name != "test_demos.py" and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(GROUP.get(item.path.stem, item.path.stem)))
    result = yield
    if getattr(config.option, "loadgroup", False):  # set in xdist workers only
        from _pytest.nodeid import NodeId
        for item in items:
            names = sorted({str(m.args[0] if m.args else m.kwargs.get("name", "default"))
                            for m in item.iter_markers("xdist_group")})
            suffix = "@" + "_".join(names)
            if names and not item.nodeid.endswith(suffix) and isinstance(getattr(item, "_id", None), NodeId):
                item._id = NodeId.parse(item.nodeid + suffix)
    return result
