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

from shellwave.config import schemes
from shellwave.config.scenes import Scene
from shellwave.errors import InputError
from shellwave.geometry import meshes
from shellwave.physics.reaction_diffusion import FitzHughNagumo, Telegraph
from shellwave.solvers.petsc import check_options
from shellwave.solvers.shell_ladder import CHORD
from shellwave.solvers.timestepping import direct_solve_options, ts_options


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


def preflight(scene: Scene, comm=MPI.COMM_WORLD) -> None:
    """What can be checked of a scene before its run creates anything (collective): its mesh file
    (sidecar, cells, that the two match) and the PETSc options of the solvers it builds."""
    if scene.mesh.file:
        meshes.check_msh(scene.mesh.file, comm, points=scene.mesh.points)
    check_petsc_options(scene, comm)


# the shell's SNES as the coupled loop sets it up (KoiterShell's direct solve, the chord's Newton)
_SHELL_SNES = {"snes_type": "newtonls", "snes_rtol": 1e-10, "snes_atol": 1e-12, "ksp_type": "preonly",
               "pc_type": "lu", "pc_factor_mat_solver_type": "mumps", **CHORD}


def check_petsc_options(scene: Scene, comm=MPI.COMM_WORLD) -> None:
    """The command line's and the scene's PETSc options, tried on probe solvers of the kinds the
    scene builds (solvers.petsc.check_options): the chemistry's TS (or the IMEX scheme's KSP;
    leapfrog reads none), the shell's SNES and, with the volume term, its inner LU (``shell_sm_``)."""
    ch = scene.chemistry
    scheme = ch.scheme or schemes.default(ch.model)
    chem = {k[len("chem_"):]: v for k, v in scene.petsc.items() if k.startswith("chem_")}
    if scheme == "imex":
        check_options(comm, "ksp", "chem_", direct_solve_options, chem)
    elif scheme != "leapfrog":
        check_options(comm, "ts", "chem_", lambda o: ts_options(scheme, ch.model == "telegraph", "chem_", o), chem)
    if scene.shell is not None:
        shell = {k[len("shell_"):]: v for k, v in scene.petsc.items() if k.startswith("shell_")}
        check_options(comm, "snes", "shell_", lambda o: {**_SHELL_SNES, **o}, shell)
        if scene.shell.mu_V > 0:
            sm = {k[len("sm_"):]: v for k, v in shell.items() if k.startswith("sm_")}
            check_options(comm, "ksp", "shell_sm_", direct_solve_options, sm)


def build_surface(scene: Scene, comm=MPI.COMM_WORLD) -> meshes.Surface:
    m = scene.mesh
    if m.file:
        if not Path(m.file).is_file():
            raise InputError(f"mesh.file: '{m.file}' does not exist")
        return meshes.read_msh(m.file, comm, points=m.points)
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
