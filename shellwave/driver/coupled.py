"""Run a scene with an active shell: build only what it uses, advance, write, checkpoint.

Output folder (besides what shellwave.driver.rigid writes for rigid scenes):

    fields.xdmf          c (and v/w, u if asked) at output times; u is the shell's equilibrium
                         for the written c (open in ParaView, "Warp By Vector" with u)
    shape.csv            per output time: total c, volume error, centroid, max |u|, deviation
                         from rotational symmetry about the origin axis (summary.json
                         "diagnostics" → "axisymmetry_lost": when it first exceeds
                         shape.ASYMMETRY_LIMIT, logged as a warning; watched only where the
                         reference shape is a surface of revolution about that axis and
                         there is no ground)
    kymograph.csv        per output time: radius of mean curvature per reference polar-angle bin
                         (closed surfaces; the paper's Fig. 1c)
    locomotion.csv       scenes with a [ground]: per step centroid, distance walked along the
                         wave direction (in units of ℓ), normal force / weight, contact patch
                         area, max penetration, stored energy, c at the origin; summary.json
                         "locomotion" has the measured wave period and the net step per pulse
    checkpoint/          state of the last checkpoint (``shellwave run --resume DIR``); a
                         finished run writes one at its end, so it can be extended
                         (``--resume DIR --set time.t_end=T``; only the end time may change)

A resumed run continues in the same folder and writes its fields to
``fields-resume-NNNNNN.xdmf`` and its summary to ``summary-resume-NNNNNN.json`` when
summary.json exists (nothing written before is replaced; the csv files are rewritten with
all rows, the earlier ones unchanged).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from shellwave.config import scenes as scenes_mod
from shellwave.driver import shape
from shellwave.physics.reaction_diffusion import gaussian_pulse
from shellwave.physics.contact import Ground, resting_height
from shellwave.driver.locomotion import HEADER, Tracker
from shellwave.coupling.splitting import CoupledShell, CouplingOptions
from shellwave.driver.diagnostics import ArrivalTimes
from shellwave.errors import InputError, Interrupted, SolverError
from shellwave.geometry.geodesics import distance_function, origin_point, resolve_method
from shellwave.driver.io import FieldWriter, prepare_output_dir, write_csv, write_json
from shellwave.config.scenes import Scene, step_count
from shellwave.physics.loads import viscosity_unit
from shellwave.physics.volume import penalty_unit
from shellwave.physics.koiter import Material
from shellwave.solvers.shell import ShellOptions, pin_points, rigid_pins
from shellwave.driver.build import Phases, cell_size, build_model, build_surface, end_time, released_solvers

log = logging.getLogger("shellwave")


def build_coupled(scene: Scene, surface) -> CoupledShell:
    """The CoupledShell of a scene: volume term only if μ_V > 0, viscous term only if η > 0,
    deformed-metric chemistry only in sensitive mode."""
    sh, cp, ch = scene.shell, scene.coupling, scene.chemistry
    ell = scene.length
    mat = Material(Y=sh.Y, h=sh.h, nu=sh.nu)
    if sh.mu_V > 0 and not surface.closed:
        raise InputError("shell.mu_V: the volume penalty needs a closed surface; set it to 0")
    ground = None
    if scene.ground is not None:
        gs = scene.ground
        height = resting_height(surface.mesh, gs.normal) if gs.height == "auto" else float(gs.height)
        ground = Ground(normal=tuple(float(v) for v in gs.normal), height=height, rho=gs.rho, g=gs.g,
                        stiffness=gs.stiffness, friction=gs.friction, slip=gs.slip)
    if sh.pins == "auto":
        if not surface.closed:
            raise InputError("shell.pins: 'auto' (rigid-mode pins) needs a closed surface")
        bcs = lambda V: pin_points(V, rigid_pins(surface.mesh))  # noqa: E731
    else:
        if sh.viscosity == 0:
            raise InputError("shell.pins: 'none' leaves the rigid modes free; set shell.viscosity > 0")
        bcs = ()
    opts = ShellOptions(degree=sh.degree, beta=sh.beta, quadrature_degree=sh.quadrature_degree,
                        volume_penalty=sh.mu_V * penalty_unit(mat.Y, mat.h, ell),
                        viscosity=sh.viscosity * viscosity_unit(mat.Y, mat.h, ell), ground=ground,
                        split_ground_jacobian=cp.ground_jacobian == "split",
                        gravity=None if ground is None else (ground.rho, ground.g, tuple(-ground.n)),
                        petsc_options={k[len("shell_"):]: v for k, v in scene.petsc.items() if k.startswith("shell_")})
    chem_petsc = {k[len("chem_"):]: v for k, v in scene.petsc.items() if k.startswith("chem_")}
    return CoupledShell(surface.mesh, build_model(scene), mat, A_C=sh.A_C, A_I=sh.A_I, dt=scene.time.dt, length=ell,
                        options=CouplingOptions(mode=cp.mode, splitting=cp.splitting, refresh_its=cp.refresh_its,
                                                ground_chord_its=cp.ground_chord_its,
                                                max_cuts=cp.max_cuts, shell_rtol=cp.shell_rtol,
                                                relax_steps=cp.relax_steps, wave_form=cp.wave_form,
                                                adaptive_tol=scene.time.tol if scene.time.adaptive else None),
                        shell_options=opts, bcs=bcs,
                        chem_kwargs=dict(degree=ch.degree, scheme=ch.scheme or None, petsc_options=chem_petsc))


def _perturb(cs: CoupledShell, amplitude: float, ell: float) -> None:
    """A smooth, partition-independent normal bump field (symmetry breaking for buckling)."""
    if amplitude == 0:
        return
    X = cs.shell.V.tabulate_dof_coordinates() / ell
    xi = np.sin(5.1 * X[:, 0] + 1.3) * np.cos(4.3 * X[:, 1] - 0.7) * np.sin(3.7 * X[:, 2] + 2.1)
    nrm = X / np.maximum(np.linalg.norm(X, axis=1, keepdims=True), 1e-12)
    cs.shell.u.x.array[:] += (amplitude * ell * xi[:, None] * nrm).ravel()


def active_terms(cs: CoupledShell) -> list[str]:
    from shellwave.driver.build import active_terms as chem_terms
    return chem_terms(cs.chem) + [f"shell: {t}" for t in cs.shell.terms] + [
        f"coupling: {cs.opt.mode}, {cs.opt.splitting if cs.opt.mode == 'sensitive' else 'one-way'}"] + (
        [f"chemistry: conservative form ({'c_t' if cs.model.name == 'telegraph' else 'c and w'} carried with the area)"]
        if cs.opt.wave_form == "conservative" else [])


@contextmanager
def stop_requests():
    """SIGINT/SIGTERM (Ctrl-C, a batch system's time limit) only ask the loop to stop after the
    current step, so output files are closed and a checkpoint is written; a second signal
    interrupts at once. Yields a callable: has any rank been asked to stop?"""
    asked = [False]
    if threading.current_thread() is not threading.main_thread():
        yield lambda comm: False
        return
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def handler(signum, frame):
        if asked[0]:
            raise KeyboardInterrupt
        asked[0] = True
        log.warning("%s: stopping after this step (a checkpoint is kept); signal again to abort",
                    signal.Signals(signum).name)
    for s in old:
        signal.signal(s, handler)
    try:
        yield lambda comm: comm.allreduce(asked[0], op=MPI.LOR)  # all ranks stop at the same step
    finally:
        for s, h in old.items():
            signal.signal(s, h)


# -- checkpoints -----------------------------------------------------------------------------
def _node_hash(cs: CoupledShell) -> str:
    X = cs.shell.V.tabulate_dof_coordinates()
    return hashlib.sha1(np.round(X, 10).tobytes()).hexdigest()


def save_checkpoint(outdir: Path, cs: CoupledShell, arrival: ArrivalTimes, meta: dict, comm) -> None:
    ck = outdir / "checkpoint"
    if comm.rank == 0:
        ck.mkdir(exist_ok=True)
    comm.barrier()
    snap = cs.snapshot()
    arrays = {"c": snap["chem"]["c"], "second": snap["chem"]["second"], "u": snap["u"], "u_old": snap["u_old"],
              "arr_crossing": arrival.crossing, "arr_peak": arrival.peak, "arr_peak_value": arrival.peak_value,
              "arr_t": np.array(arrival.history[0]), "arr_c": np.array(arrival.history[1])}
    if snap["c_old"] is not None:
        arrays["c_old"] = snap["c_old"]
    if "u_prev" in snap:
        arrays["u_prev"] = snap["u_prev"]
    for k, v in snap["chem"]["history"].items():
        arrays[f"hist_{k}"] = np.asarray(v)
    steps = {"dt_old": snap["dt_old"], "h_chem": snap["h_chem"]}
    if cs.controller is not None:  # the adaptive step's history, so a resumed run takes the same substeps
        ctl = cs.controller.state()
        arrays.update({f"ctl_{i}": a for i, a in enumerate(ctl["states"])})
        steps.update({"level": cs.level, "ctl_times": ctl["times"]})
    tmp = ck / f"rank{comm.rank}.tmp.npz"
    np.savez(tmp, node_hash=np.array(_node_hash(cs)), **arrays)
    os.replace(tmp, ck / f"rank{comm.rank}.npz")
    comm.barrier()  # meta.json marks a complete checkpoint: written after every rank's arrays
    write_json(comm, ck / "meta.json", {**meta, "t": snap["chem"]["t"], "ranks": comm.size,
                                        "stats": cs.stats, "steps_state": steps})


def load_checkpoint(resume: Path, comm) -> tuple[dict, dict]:
    ck = Path(resume) / "checkpoint"
    meta_p = ck / "meta.json"
    if not meta_p.is_file():
        raise InputError(f"--resume: '{resume}' has no checkpoint (checkpoint/meta.json)")
    meta = json.loads(meta_p.read_text())
    if meta["ranks"] != comm.size:
        raise InputError(f"--resume: the checkpoint was written by {meta['ranks']} rank(s); "
                         f"resume with mpiexec -n {meta['ranks']}")
    data = dict(np.load(ck / f"rank{comm.rank}.npz"))
    return meta, data


def restore_checkpoint(cs: CoupledShell, arrival: ArrivalTimes, meta: dict, data: dict) -> None:
    if str(data["node_hash"]) != _node_hash(cs):
        raise InputError("--resume: the mesh partition differs from the checkpoint's (same scene and ranks needed)")
    hist = {k[5:]: data[k] for k in data if k.startswith("hist_")}
    snap = {"chem": {"c": data["c"], "second": data["second"], "t": meta["t"], "history": hist},
            "u": data["u"], "u_old": data["u_old"], "c_old": data.get("c_old")}
    st = meta.get("steps_state", {})
    snap.update({"dt_old": st.get("dt_old"), "h_chem": st.get("h_chem")})
    if "u_prev" in data:
        snap["u_prev"] = data["u_prev"]
    cs.restore(snap)
    if cs.controller is not None and "ctl_times" in st:
        times = st["ctl_times"]
        cs.controller.set_state({"times": times, "states": [data[f"ctl_{i}"] for i in range(len(times))]})
        cs.level = int(st["level"])
    arrival.crossing[:], arrival.peak[:], arrival.peak_value[:] = data["arr_crossing"], data["arr_peak"], data["arr_peak_value"]
    arrival.set_history(list(data["arr_t"]), list(data["arr_c"]))
    for k, v in meta["stats"].items():
        cs.stats[k] = v


# -- the run -----------------------------------------------------------------------------------
def run_coupled(scene: Scene | None, out=None, *, overwrite: bool = False, comm=MPI.COMM_WORLD,
                base: Path = Path("results"), resume=None, stop_after: int | None = None,
                extend: list[str] | None = None) -> Path:
    """``stop_after``: leave the loop after that many steps, as an interrupted run would
    (the checkpoint is kept, summary and csv files are not written). ``extend``: with
    ``resume``, new ``time.t_end=…`` / ``time.crossings=…`` (a finished run goes on)."""
    with released_solvers() as hold:
        return _run_coupled(scene, out, overwrite, comm, base, resume, stop_after, hold, extend)


# the end, and solver choices that change the result only within the solver's tolerance
EXTENDABLE = ("time.t_end", "time.crossings", "coupling.ground_jacobian")


def _extended(data: dict, extend: list[str] | None) -> dict:
    """The checkpointed scene with a new end time; any other change would make the resumed
    run a different run than the one checkpointed."""
    if not extend:
        return data
    keys = [item.split("=", 1)[0].strip() for item in extend]
    for key in keys:
        if key not in EXTENDABLE:
            raise InputError(f"--resume: --set {key} cannot change on resume (allowed: {', '.join(EXTENDABLE)})")
    return scenes_mod.apply_overrides(data, extend)


def _check_extends(meta: dict, t_end: float, nsteps: int) -> None:
    if nsteps <= meta["step"]:
        raise InputError(f"time.t_end: the checkpoint is at t={meta['t']:.6g} (step {meta['step']}), the run ends at "
                         f"t={t_end:.6g}; extend it with --set time.t_end=T, T > {meta['t']:.6g}")


def _run_coupled(scene: Scene | None, out, overwrite: bool, comm, base: Path, resume, stop_after: int | None,
                 hold, extend: list[str] | None = None) -> Path:
    wall0 = time.perf_counter()
    PETSc.Log.begin()
    lu_count0 = PETSc.Log.Event("MatLUFactorNum").getPerfInfo()["count"]  # the log spans a process's runs
    phases = Phases()
    meta = data = None
    if resume is not None:
        meta, data = load_checkpoint(Path(resume), comm)
        scene = scenes_mod.from_dict(_extended(meta["scene"], extend))
        if scene.time.crossings == 0:  # before the set-up: a finished run resumed as it is fails at once
            _check_extends(meta, scene.time.t_end, step_count(scene.time.t_end, scene.time.dt))
        outdir = Path(resume)
    else:
        outdir = prepare_output_dir(comm, out, base / scene.name, overwrite)
    if scene.shell is None:
        raise InputError("--resume: the checkpointed scene has no shell")

    t0 = time.perf_counter()
    surface = build_surface(scene, comm)
    hold(surface.mesh)
    phases.add("mesh", time.perf_counter() - t0)
    ch = scene.chemistry
    p0 = origin_point(surface, ch.origin)
    method = resolve_method(surface, ch.distance)
    dist = distance_function(surface, p0, method)

    t0 = time.perf_counter()
    cs = build_coupled(scene, surface)
    phases.add("setup", time.perf_counter() - t0)
    model = cs.model
    gamma = model.gamma
    c0, v0 = gaussian_pulse(dist, sigma=ch.sigma, C0=ch.C0, gamma=gamma if model.name == "telegraph" else None)
    cs.chem.set_initial(c0, v0)

    X_nodes, _ = shape.owned_nodes(cs.shell.V)
    t_end = end_time(scene, dist, cs.chem.V)
    dt = scene.time.dt
    nsteps = step_count(t_end, dt)
    if meta is not None and scene.time.crossings:  # t_end scenes were checked before the set-up
        _check_extends(meta, t_end, nsteps)
    arrival = ArrivalTimes(cs.chem.V, ch.threshold * ch.C0)
    closed = surface.closed
    centre_ref = shape.box_centre(X_nodes, comm) if scene.mesh.file else np.zeros(3)  # built-ins: centred at 0
    nbins = max(16, int(math.pi * scene.length / scene.mesh.size))
    rows, shape_rows, kymo_rows = [], [], []
    step0 = 0
    if meta is None:
        t0 = time.perf_counter()
        _perturb(cs, scene.shell.perturbation, scene.length)
        cs.start(steps=scene.coupling.start_steps)
        phases.add("start", time.perf_counter() - t0)
        arrival.update(0.0, cs.chem.c.x.array)
        rows.append([0.0, float(cs.chem.c.x.petsc_vec.max()[1]), 0, 0])
        fields_name = "fields.xdmf"
    else:
        restore_checkpoint(cs, arrival, meta, data)
        step0, rows, shape_rows, kymo_rows = meta["step"], meta["rows"], meta["shape_rows"], meta["kymo_rows"]
        fields_name = f"fields-resume-{step0:06d}.xdmf"
        log.info("resuming %s at step %d, t=%.6g", outdir, step0, meta["t"])

    wanted = scene.output.fields
    written = [f for f in (cs.chem.c, cs.chem.second) if f.name in wanted]
    if "u" in wanted:
        written.append(cs.shell.u)
    pressure = None
    if "p" in wanted:
        Vp = fem.functionspace(surface.mesh, ("Lagrange", 1))
        p_fun = fem.Function(Vp, name="p")
        p_expr = fem.Expression(cs.shell.ground.pressure(cs.shell.u), Vp.element.interpolation_points)
        pressure = (p_fun, p_expr)
        written.append(p_fun)
    writer = FieldWriter(outdir / fields_name, surface.mesh, written) if scene.output.xdmf else None

    # the smallest signed area ratio seen at the output steps (< 0: an element folds; see KoiterShell.area_ratio)
    area_min = dict(meta["area_min"]) if meta is not None and "area_min" in meta else {"ratio": np.inf, "t": None, "X": None}
    # when the shape first stops being a surface of revolution about the origin's axis; watched
    # only where the reference shape is one (a sphere, not a cube) and no ground breaks it
    watch_symmetry = closed and cs.shell.opt.ground is None and shape.symmetry_lost(
        shape.axisymmetric_profile(X_nodes, X_nodes, p0, nbins=nbins, comm=comm, centre_ref=centre_ref),
        limit=0.1 * shape.ASYMMETRY_LIMIT) is None
    sym_lost = (meta.get("symmetry_lost") if meta is not None else None) or {}

    def output(n: int, t: float) -> None:
        t1 = time.perf_counter()
        with cs.synced():
            if pressure is not None:
                pressure[0].interpolate(pressure[1])
            if writer:
                writer.write(t)
            X, x = shape.owned_nodes(cs.shell.V, cs.shell.u)
            umax = comm.allreduce(float(np.abs(cs.shell.u.x.array).max(initial=0.0)), op=MPI.MAX)
            vol = cs.shell.volume() / cs.shell.V_bar - 1.0 if cs.shell.has_volume else float("nan")
            cen = shape.centroid(x, comm)
            prof = shape.axisymmetric_profile(X, x, p0, nbins=nbins, comm=comm, centre_ref=centre_ref) if closed else None
            spread = float(np.nanmax(prof["r_spread"])) if prof is not None else float("nan")
            lost = shape.symmetry_lost(prof) if watch_symmetry and not sym_lost else None
            if lost:
                sym_lost.update(t=t, deviation=lost[0], theta=lost[1])
                log.warning("t=%.6g: the shape is no longer axisymmetric about the origin's axis (a node %.3g × "
                            "the reference radius off the meridian profile at θ=%.3g rad); kymograph.csv from here "
                            "averages different meridians", t, lost[0], lost[1])
            shape_rows.append([t, cs.chem.total(), vol, *cen.tolist(), umax, spread])
            if prof is not None and surface.kind in ("sphere", "ellipsoid"):
                kymo_rows.append([t, *shape.mean_curvature_radius(prof["rho"], prof["z"]).tolist()])
            ratio, at = cs.shell.area_ratio()
            if ratio < area_min["ratio"]:
                if ratio < 0.25 <= area_min["ratio"]:
                    log.warning("t=%.6g%s", t, cs.shell.fold_note(measured=(ratio, at)))
                area_min.update(ratio=ratio, t=t, X=at.tolist())
        phases.add("output", time.perf_counter() - t1)

    def meta_now(n: int) -> dict:
        return {"scene": scene.as_dict(), "step": n, "rows": rows, "shape_rows": shape_rows, "kymo_rows": kymo_rows,
                "loco_rows": tracker.rows if tracker else [], "area_min": area_min,
                "symmetry_lost": sym_lost}

    tracker = None
    if cs.shell.opt.ground is not None:
        tracker = Tracker(cs, p0, scene.length, ch.threshold * ch.C0, comm)
        if meta is None:
            tracker.record(0.0)
        else:
            tracker.rows = meta["loco_rows"]
            tracker.c_ref = np.array(tracker.rows[0][1:4])
    if meta is None:
        output(0, 0.0)
    log.info("%s: %d steps of dt=%g (t_end=%.5g) on %d cells, chemistry %d dofs, shell %d dofs, %d rank(s) -> %s",
             scene.name, nsteps, dt, t_end, surface.mesh.topology.index_map(2).size_global, cs.chem.num_dofs,
             cs.shell.V.dofmap.index_map.size_global * 3, comm.size, outdir)
    every, ck_every = scene.output.every, scene.time.checkpoint_every
    t_loop, report = time.perf_counter(), max(1, (nsteps - step0) // 20)
    n = good = step0
    with stop_requests() as stop_asked:
        try:
            for n in range(step0 + 1, nsteps + 1):
                its0 = cs.stats["shell_iterations"]
                cs.step()
                good = n  # a failure from here on (output, diagnostics) leaves cs at step n
                t1 = time.perf_counter()
                arrival.update(cs.t, cs.chem.c.x.array)
                if tracker:
                    tracker.record(cs.t)
                rows.append([cs.t, float(cs.chem.c.x.petsc_vec.max()[1]), cs.stats["shell_iterations"] - its0,
                             cs.stats["jacobian_refreshes"]])
                phases.add("diagnostics", time.perf_counter() - t1)
                if n % every == 0 or n == nsteps:
                    output(n, cs.t)
                if ck_every and n % ck_every == 0:
                    t1 = time.perf_counter()
                    save_checkpoint(outdir, cs, arrival, meta_now(n), comm)
                    phases.add("checkpoint", time.perf_counter() - t1)
                if (n - step0) % report == 0 or n == nsteps:
                    el = time.perf_counter() - t_loop
                    sub = "" if cs.controller is None else f"  substeps {cs.stats['substeps']} (next dt {dt / 2**cs.level:.3g})"
                    log.info("step %d/%d  t=%.4g  max c=%.3g  shell its %d%s  elapsed %.0fs  ETA %.0fs", n, nsteps, cs.t,
                             rows[-1][1], rows[-1][2], sub, el, el / (n - step0) * (nsteps - n))
                if stop_after is not None and n - step0 >= stop_after:
                    if writer:
                        writer.close()
                    return outdir
                if n < nsteps and stop_asked(comm):
                    save_checkpoint(outdir, cs, arrival, meta_now(n), comm)
                    if writer:
                        writer.close()
                    raise Interrupted(f"stopped by a signal after step {n} (t={cs.t:.6g}); files closed, "
                                      f"continue with: shellwave run --resume {outdir}")
        except SolverError as e:
            # cs holds the last good state (a failed step is restored): keep it resumable
            save_checkpoint(outdir, cs, arrival, meta_now(good), comm)
            if writer:
                writer.close()
            raise SolverError(f"{e}; last good state (step {good}) saved in {outdir}/checkpoint") from None
    loop_wall = time.perf_counter() - t_loop
    if ck_every and nsteps % ck_every:  # a finished run can always be extended (--resume DIR --set time.t_end=T)
        t1 = time.perf_counter()
        save_checkpoint(outdir, cs, arrival, meta_now(nsteps), comm)
        phases.add("checkpoint", time.perf_counter() - t1)

    t1 = time.perf_counter()
    if writer:
        writer.close()
    arr_writer = FieldWriter(outdir / ("arrival.xdmf" if meta is None else f"arrival-resume-{step0:06d}.xdmf"),
                             surface.mesh, list(arrival.as_functions()))
    arr_writer.write(cs.t)
    arr_writer.close()
    write_csv(comm, outdir / "diagnostics.csv", ["t", "max_c", "shell_iterations", "jacobian_refreshes"], rows)
    write_csv(comm, outdir / "shape.csv", ["t", "total_c", "volume_rel_error", "cx", "cy", "cz", "max_abs_u",
                                           "rotational_asymmetry"], shape_rows)
    if tracker:
        write_csv(comm, outdir / "locomotion.csv", HEADER, tracker.rows)
    if kymo_rows:
        th = (np.arange(nbins) + 0.5) * math.pi / nbins
        write_csv(comm, outdir / "kymograph.csv", ["t", *[f"theta={v:.5f}" for v in th]], kymo_rows)
    phases.add("output", time.perf_counter() - t1)

    pt = cs.phase_times(comm)
    steps_run = max(1, nsteps - step0)
    vols = [r[2] for r in shape_rows if np.isfinite(r[2])]
    summary = {
        "scene": scene.as_dict(),
        "mesh": {"kind": surface.kind, "params": surface.params, "cells": surface.mesh.topology.index_map(2).size_global,
                 "h_max": cell_size(surface.mesh, comm, max), "h_min": cell_size(surface.mesh, comm, min)},
        "chemistry": {"model": model.name, "scheme": cs.chem.scheme, "degree": cs.chem.degree, "dofs": cs.chem.num_dofs,
                      "origin": p0, "distance": method, "jacobian_assemblies": cs.chem.jacobian_assemblies},
        "shell": {"dofs": cs.shell.V.dofmap.index_map.size_global * 3, "terms": cs.shell.terms, **cs.stats,
                  "negative_curvature_steps": cs.shell.negative_curvature_steps,
                  # work of the whole run (start and output solves included), machine-independent
                  "residual_assemblies": cs.shell.counts["residual"], "jacobian_assemblies": cs.shell.counts["jacobian"],
                  **({"ground_jacobian_assemblies": cs.shell.counts["ground_jacobian"]} if cs.shell.split_ground else {}),
                  "lu_factorisations_all_solvers": int(PETSc.Log.Event("MatLUFactorNum").getPerfInfo()["count"]
                                                       - lu_count0),
                  "mean_iterations_per_solve": cs.stats["shell_iterations"] / max(cs.stats["shell_solves"], 1),
                  "min_area_ratio": area_min["ratio"] if np.isfinite(area_min["ratio"]) else None, "min_area_ratio_t": area_min["t"],
                  "min_area_ratio_X": area_min["X"]},
        "active_terms": active_terms(cs),
        "ranks": comm.size, "steps": nsteps, "resumed_from_step": step0 if meta else None, "t_end": t_end,
        "t_final": cs.t,
        "wall_time": {**phases.reduced(comm), **{f"loop_{k}": v for k, v in pt.items()},
                      "loop": loop_wall, "per_step": loop_wall / steps_run,
                      "total": time.perf_counter() - wall0},
        "diagnostics": {"max_c_final": rows[-1][1], "volume_rel_error_max": max((abs(v) for v in vols), default=None),
                        "rotational_asymmetry_max": max((r[7] for r in shape_rows if np.isfinite(r[7])), default=None),
                        "axisymmetry_lost": sym_lost or None,
                        "csv": ["diagnostics.csv", "shape.csv"] + (["kymograph.csv"] if kymo_rows else [])
                        + (["locomotion.csv"] if tracker else [])},
        "locomotion": tracker.summary() if tracker else None,
        "outputs": {"fields": fields_name if writer else None, "arrival": "arrival.xdmf"},
    }
    # an interrupted run never wrote its summary: a resumed one writes it unless it exists
    # (a fresh run, also one with overwrite, writes summary.json)
    name = "summary.json" if meta is None or not (outdir / "summary.json").exists() else f"summary-resume-{step0:06d}.json"
    write_json(comm, outdir / name, summary)
    log.info("wrote %s in %.1fs (loop %.1fs, %.3gs/step)", outdir, time.perf_counter() - wall0, loop_wall,
             loop_wall / steps_run)
    return outdir
