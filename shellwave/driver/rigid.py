"""Run a scene: build the surface and the chemistry, advance, write output and a summary.

This is the chemistry-on-a-given-surface driver; only what the scene uses is built (the
second field's output only if asked for, no displacement/metric terms on a rigid surface).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path


from shellwave.physics.reaction_diffusion import gaussian_pulse
from shellwave.solvers.chemistry import SurfaceChemistry
from shellwave.driver.diagnostics import ArrivalTimes
from shellwave.geometry.geodesics import distance_function, origin_point, resolve_method
from shellwave.driver.io import FieldWriter, prepare_output_dir, write_csv, write_json
from shellwave.config.scenes import Scene, step_count
from shellwave.driver.build import Phases, cell_size, active_terms, build_model, build_surface, end_time

log = logging.getLogger("shellwave")


def run_rigid(scene: Scene, out, overwrite: bool, comm, base: Path, hold) -> Path:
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
                 "h_max": cell_size(surface.mesh, comm, max), "h_min": cell_size(surface.mesh, comm, min)},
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


