"""What every run builds from a scene: the surface, the chemistry model; per-phase wall time
(reported only); the release of a run's PETSc objects."""

from __future__ import annotations

import gc
import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from shellwave.config.scenes import Scene
from shellwave.errors import InputError
from shellwave.geometry import meshes
from shellwave.physics.reaction_diffusion import FitzHughNagumo, Telegraph


@dataclass
class Phases:
    """Wall time per phase (seconds, max over ranks in the summary)."""
    t: dict[str, float] = field(default_factory=dict)

    def add(self, name: str, dt: float) -> None:
        self.t[name] = self.t.get(name, 0.0) + dt

    def reduced(self, comm) -> dict[str, float]:
        return {k: comm.allreduce(v, op=MPI.MAX) for k, v in self.t.items()}


@contextmanager
def released_solvers():
    """For a run function called inside: ``with released_solvers() as hold: return run(...,
    hold=hold)``, the run passing its mesh to ``hold``. When the run has returned, its solvers'
    PETSc objects are destroyed: petsc4py defers destroying parallel objects to a collective
    ``garbage_cleanup`` on their communicator, and until then they keep their factorisations
    and MPI communicators, of which MPICH has a limited number per process: the 2-rank test
    session ran out (MPI_ERR_OTHER). This cleanup releases some of them (what holds the rest
    was not found: docs/notes-runs.md)."""
    held = []
    yield held.append
    gc.collect()
    for obj in held:
        PETSc.garbage_cleanup(obj.comm)


def build_surface(scene: Scene, comm=MPI.COMM_WORLD) -> meshes.Surface:
    m = scene.mesh
    if m.file:
        if not Path(m.file).is_file():
            raise InputError(f"mesh.file: '{m.file}' does not exist")
        return meshes.read_msh(m.file, comm)
    try:
        return meshes.build(m.kind, size=m.size, order=m.order, comm=comm, **m.geometry())
    except ValueError as e:
        raise InputError(f"mesh: {e}") from None


def build_model(scene: Scene):
    c = scene.chemistry
    if c.model == "telegraph":
        return Telegraph(gamma=c.gamma, alpha=c.alpha)
    return FitzHughNagumo(gamma=c.gamma, nu=c.nu, kappa=c.kappa, eps=c.eps)


def end_time(scene: Scene, dist, V) -> float:
    """time.t_end, or time.crossings × (largest distance from the origin)/γ."""
    if scene.time.crossings == 0:
        return scene.time.t_end
    n = V.dofmap.index_map.size_local
    X = V.tabulate_dof_coordinates()[:n]
    dmax = V.mesh.comm.allreduce(float(np.max(dist(X.T))) if n else 0.0, op=MPI.MAX)
    return scene.time.crossings * dmax / scene.chemistry.gamma


def active_terms(chem) -> list[str]:
    terms = ["mass", "laplace-beltrami" + (" (deformed metric)" if chem.g.deformed else " (reference surface)")]
    if chem.model.name == "telegraph":
        terms.append("damping" if chem.model.alpha > 0 else "undamped")
    else:
        terms += ["cubic reaction", "recovery w"]
    return terms


def cell_size(mesh, comm, op) -> float:
    """The largest (op=max) or smallest (op=min) cell diameter over all ranks."""
    tdim = mesh.topology.dim
    n = mesh.topology.index_map(tdim).size_local
    h = mesh.h(tdim, np.arange(n, dtype=np.int32))
    local = float(op(h)) if n else (math.inf if op is min else 0.0)
    return comm.allreduce(local, op=MPI.MAX if op is max else MPI.MIN)
