"""Run a scene: the rigid driver for a scene without [shell], the coupled one otherwise."""

from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

from shellwave.config.scenes import Scene
from shellwave.driver.build import released_solvers
from shellwave.driver.coupled import run_coupled
from shellwave.driver.rigid import run_rigid


def run(scene: Scene, out: str | Path | None = None, *, overwrite: bool = False,
        comm=MPI.COMM_WORLD, base: Path = Path("results"), resume: str | Path | None = None,
        extend: list[str] | None = None) -> Path:
    """Run ``scene``; returns the output folder (same on every rank).

    ``resume``: continue the run in that folder from its checkpoint; ``extend``: overrides of
    its end time (``time.t_end=…`` or ``time.crossings=…``), so a finished run goes on.

    A scene with a [shell] section runs the coupled driver (shellwave.driver.coupled); without
    one the surface is rigid and no shell is built."""
    if resume is not None or scene.shell is not None:
        return run_coupled(scene, out, overwrite=overwrite, comm=comm, base=base, resume=resume, extend=extend)
    with released_solvers() as hold:
        return run_rigid(scene, out, overwrite, comm, base, hold)
