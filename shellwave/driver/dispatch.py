"""Run a scene: the coupled run for a scene with [shell], the rigid one otherwise; or resume one."""

from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

from shellwave.config import scenes
from shellwave.config.scenes import Scene, step_count
from shellwave.driver import checkpoint, io
from shellwave.driver.build import check_petsc_options, preflight, released_solvers
from shellwave.driver.coupled import CoupledRun
from shellwave.driver.loop import extended
from shellwave.driver.rigid import RigidRun
from shellwave.errors import InputError

__all__ = ["run"]


def run(scene: Scene | None, out: str | Path | None = None, *, overwrite: bool = False,
        comm=MPI.COMM_WORLD, base: Path = Path("results"), resume: str | Path | None = None,
        extend: list[str] | None = None, stop_after: int | None = None) -> Path:
    """Run ``scene``; returns the output folder (same on every rank).

    ``resume``: continue the run in that folder from its checkpoint (its scene is the
    checkpoint's; any number of ranks); ``extend``: overrides of its end time
    (``time.t_end=…`` or ``time.crossings=…``), so a finished run goes on. ``stop_after``: stop
    after that many steps as a signal would (a checkpoint and a summary are written).

    A scene with a [shell] section is a :class:`~shellwave.driver.coupled.CoupledRun`; without
    one the surface is rigid (:class:`~shellwave.driver.rigid.RigidRun`) and no shell is built.

    Input errors are found before the output folder is created where they can be (the mesh
    file and the PETSc options: build.preflight; then the set-up of the run); one found later
    removes the folders the run created while they are still empty, ``base`` (results/) too."""
    ckpt = None
    if resume is not None:
        ckpt = checkpoint.load(Path(resume), comm)
        meta = ckpt[0]
        scene = scenes.from_dict(extended(meta["scene"], extend))
        t = scene.time
        if t.crossings == 0 and step_count(t.t_end, t.dt) <= meta["step"]:  # before the set-up: fail at once
            raise InputError(f"time.t_end: the checkpoint is at t={meta['t']:.6g} (step {meta['step']}), the run ends "
                             f"at t={t.t_end:.6g}; extend it with --set time.t_end=T, T > {meta['t']:.6g}")
        check_petsc_options(scene, comm)
    else:
        preflight(scene, comm)
    cls = CoupledRun if scene.shell is not None else RigidRun
    try:
        with released_solvers() as hold:
            r = cls(scene, comm=comm, hold=hold, resume=ckpt)  # set-up errors come before any folder
            try:
                r.outdir = Path(resume) if resume is not None else io.prepare_output_dir(comm, out, base / scene.name,
                                                                                          overwrite)
                return r.run(stop_after)
            finally:
                del r  # before released_solvers collects the run's solvers
    except InputError:
        if comm.rank == 0:
            io.remove_empty_created()
        raise
