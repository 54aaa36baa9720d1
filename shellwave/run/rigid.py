"""Run a scene: build the surface and the chemistry, advance, write output and a summary.

This is the chemistry-on-a-given-surface driver; only what the scene uses is built (the
second field's output only if asked for, no displacement/metric terms on a rigid surface).
"""

from __future__ import annotations

import gc
import logging
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from shellwave import meshes
from shellwave.chemistry import FitzHughNagumo, SurfaceChemistry, Telegraph, gaussian_pulse
from shellwave.diagnostics import ArrivalTimes
from shellwave.errors import InputError
from shellwave.geodesics import distance_function, origin_point, resolve_method
from shellwave.io import FieldWriter, prepare_output_dir, write_csv, write_json
from shellwave.scenes import Scene, step_count

log = logging.getLogger("shellwave")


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
    and MPI communicators. MPICH has about 2000 per process; the 2-rank test session aborted
    with MPI_ERR_OTHER when they ran out. Measured on 2 ranks: a coupled run kept 13, with this
    cleanup 8 (what holds those was not found; serially 0)."""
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


def run(scene: Scene, out: str | Path | None = None, *, overwrite: bool = False,
        comm=MPI.COMM_WORLD, base: Path = Path("results"), resume: str | Path | None = None,
        extend: list[str] | None = None) -> Path:
    """Run ``scene``; returns the output folder (same on every rank).

    ``resume``: continue the run in that folder from its checkpoint; ``extend``: overrides of
    its end time (``time.t_end=…`` or ``time.crossings=…``), so a finished run goes on.

    A scene with a [shell] section runs the coupled driver (shellwave.coupled_run); without
    one the surface is rigid and no shell is built."""
    if resume is not None or scene.shell is not None:
        from shellwave.coupled_run import run_coupled
        return run_coupled(scene, out, overwrite=overwrite, comm=comm, base=base, resume=resume, extend=extend)
    with released_solvers() as hold:
        return _run_rigid(scene, out, overwrite, comm, base, hold)


def _run_rigid(scene: Scene, out, overwrite: bool, comm, base: Path, hold) -> Path:
    wall0 = time.perf_counter()
    phases = Phases()
    outdir = prepare_output_dir(comm, out, base / scene.name, overwrite)

    t0 = time.perf_counter()
    surface = build_surface(scene, comm)
    hold(surface.mesh)
    phases.add("mesh", time.perf_counter() - t0)

    c = scene.chemistry
    model = build_model(scene)
    p0 = origin_point(surface, c.origin)
    method = resolve_method(surface, c.distance)
    dist = distance_function(surface, p0, method)
    t0 = time.perf_counter()
    chem = SurfaceChemistry(surface.mesh, model, dt=scene.time.dt, degree=c.degree,
                            scheme=c.scheme or None, petsc_options={k[len("chem_"):]: v for k, v in scene.petsc.items()})
    c0, v0 = gaussian_pulse(dist, sigma=c.sigma, C0=c.C0,
                            gamma=model.gamma if model.name == "telegraph" else None)
    chem.set_initial(c0, v0)
    phases.add("setup", time.perf_counter() - t0)
    nsteps = step_count(end_time(scene, dist, chem.V), scene.time.dt)  # before anything is written

    written = [f for f in (chem.c, chem.second) if f.name in scene.output.fields]
    writer = FieldWriter(outdir / "fields.xdmf", surface.mesh, written) if scene.output.xdmf else None
    arrival = ArrivalTimes(chem.V, c.threshold * c.C0)
    arrival.update(0.0, chem.c.x.array)
    rows = [[0.0, chem.total(), float(chem.c.x.petsc_vec.max()[1])]]
    if writer:
        writer.write(0.0)

    log.info("%s: %d steps of dt=%g on %d cells, %d dofs, %d rank(s) -> %s", scene.name, nsteps,
             scene.time.dt, surface.mesh.topology.index_map(2).size_global, chem.num_dofs, comm.size, outdir)
    t_loop = time.perf_counter()
    report_every = max(1, nsteps // 10)
    for n in range(1, nsteps + 1):
        t0 = time.perf_counter()
        chem.step()
        phases.add("chemistry", time.perf_counter() - t0)
        t0 = time.perf_counter()
        arrival.update(chem.t, chem.c.x.array)
        rows.append([chem.t, chem.total(), float(chem.c.x.petsc_vec.max()[1])])
        phases.add("diagnostics", time.perf_counter() - t0)
        if writer and n % scene.output.every == 0:
            t0 = time.perf_counter()
            writer.write(chem.t)
            phases.add("output", time.perf_counter() - t0)
        if n % report_every == 0 or n == nsteps:
            el = time.perf_counter() - t_loop
            log.info("step %d/%d  t=%.4g  max c=%.4g  elapsed %.1fs  ETA %.1fs", n, nsteps, chem.t,
                     rows[-1][2], el, el / n * (nsteps - n))

    t0 = time.perf_counter()
    if writer:
        writer.close()
    arr_writer = FieldWriter(outdir / "arrival.xdmf", surface.mesh, list(arrival.as_functions()))
    arr_writer.write(chem.t)
    arr_writer.close()
    write_csv(comm, outdir / "diagnostics.csv", ["t", "total_c", "max_c"], rows)
    phases.add("output", time.perf_counter() - t0)

    summary = {
        "scene": scene.as_dict(),
        "mesh": {"kind": surface.kind, "params": surface.params, "cells": surface.mesh.topology.index_map(2).size_global,
                 "h_max": _h(surface.mesh, comm, max), "h_min": _h(surface.mesh, comm, min)},
        "chemistry": {"model": model.name, "scheme": chem.scheme, "degree": chem.degree, "dofs": chem.num_dofs,
                      "origin": p0, "distance": method, "jacobian_assemblies": chem.jacobian_assemblies},
        "active_terms": active_terms(chem),
        "ranks": comm.size,
        "steps": nsteps,
        "t_final": chem.t,
        "wall_time": {**phases.reduced(comm), "total": time.perf_counter() - wall0},
        "diagnostics": {"total_c_initial": rows[0][1], "total_c_final": rows[-1][1], "max_c_final": rows[-1][2],
                        "csv": "diagnostics.csv"},
        "outputs": {"fields": "fields.xdmf" if writer else None, "arrival": "arrival.xdmf"},
    }
    write_json(comm, outdir / "summary.json", summary)
    log.info("wrote %s (fields.xdmf, arrival.xdmf, diagnostics.csv, summary.json) in %.1fs", outdir,
             time.perf_counter() - wall0)
    return outdir


def end_time(scene: Scene, dist, V) -> float:
    """time.t_end, or time.crossings × (largest distance from the origin)/γ."""
    if scene.time.crossings == 0:
        return scene.time.t_end
    n = V.dofmap.index_map.size_local
    X = V.tabulate_dof_coordinates()[:n]
    dmax = V.mesh.comm.allreduce(float(np.max(dist(X.T))) if n else 0.0, op=MPI.MAX)
    return scene.time.crossings * dmax / scene.chemistry.gamma


def active_terms(chem: SurfaceChemistry) -> list[str]:
    terms = ["mass", "laplace-beltrami" + (" (deformed metric)" if chem.g.deformed else " (reference surface)")]
    if chem.model.name == "telegraph":
        terms.append("damping" if chem.model.alpha > 0 else "undamped")
    else:
        terms += ["cubic reaction", "recovery w"]
    return terms


def _h(mesh, comm, op) -> float:
    tdim = mesh.topology.dim
    n = mesh.topology.index_map(tdim).size_local
    h = mesh.h(tdim, np.arange(n, dtype=np.int32))
    local = float(op(h)) if n else (math.inf if op is min else 0.0)
    return comm.allreduce(local, op=MPI.MAX if op is max else MPI.MIN)
