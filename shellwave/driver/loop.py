"""One time loop for every run, rigid surface or coupled shell.

A run of a scene is a :class:`SceneRun`. The base class builds what every run has (the
surface, the distance from the origin, the initial pulse, the arrival times), owns the loop
(per-step records, output every ``output.every`` steps, checkpoints, a stop on SIGINT/SIGTERM,
the last good state kept when a solver fails) and writes what every run writes (fields.xdmf,
arrival.xdmf, diagnostics.csv, summary.json). A subclass builds its stepper (:meth:`build`),
advances it by one step (:meth:`step`) and adds its own records through the hooks below:
``driver/rigid.py`` (the chemistry on a given surface) and ``driver/coupled.py`` (the
chemistry on the shell it deforms).

A stopped run (a signal, ``stop_after``) keeps a checkpoint and writes its csv files and a
summary with ``"stopped"`` set; ``--resume`` continues it in the same folder.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from mpi4py import MPI

from shellwave.config import scenes as scenes_mod
from shellwave.config.scenes import Scene, step_count
from shellwave.driver import checkpoint
from shellwave.driver.build import Phases, build_surface, cell_size, end_time
from shellwave.driver.diagnostics import ArrivalTimes, pulse_resolution
from shellwave.driver.io import FieldWriter, write_csv, write_json, write_static
from shellwave.errors import InputError, Interrupted, SolverError
from shellwave.geometry.geodesics import distance_function, origin_point, resolve_method
from shellwave.physics.reaction_diffusion import gaussian_pulse

__all__ = ["SceneRun", "stop_requests", "extended", "EXTENDABLE"]

log = logging.getLogger("shellwave")

# what --resume may change: the end, and solver choices that change the result only within the
# solver's tolerance
EXTENDABLE = ("time.t_end", "time.crossings", "coupling.ground_jacobian")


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


class SceneRun:
    """A run of ``scene`` in ``outdir`` (which may be set after the set-up, before :meth:`run`);
    ``resume``: (meta, reader) of a checkpoint to continue (:func:`checkpoint.load`).

    Subclasses set :attr:`row_header` and implement :meth:`build` (returns the stepper, with
    ``.t``, ``.step()``, ``.snapshot()``, ``.restore()``, and a ``.chem``-like chemistry) and
    :meth:`row`; the other hooks have defaults."""

    row_header: list[str] = []

    def __init__(self, scene: Scene, outdir: Path | None = None, *, comm, hold, resume: tuple | None = None):
        self.wall0 = time.perf_counter()
        self.scene, self.outdir, self.comm = scene, None if outdir is None else Path(outdir), comm
        self.phases = Phases()
        self.meta, self.reader = resume if resume is not None else (None, None)
        with self.timed("mesh"):
            self.surface = build_surface(scene, comm)
            hold(self.surface.mesh)
        ch = scene.chemistry
        self.p0 = origin_point(self.surface, ch.origin)
        self.method = resolve_method(self.surface, ch.distance)
        self.dist = distance_function(self.surface, self.p0, self.method)
        with self.timed("setup"):
            self.stepper = self.build()
            self.chem = self.stepper.chem if hasattr(self.stepper, "chem") else self.stepper
            model = self.chem.model
            c0, v0 = gaussian_pulse(self.dist, sigma=ch.sigma, C0=ch.C0, rate=ch.initial_rate,
                                    gamma=model.gamma if model.name == "telegraph" else None)
            self.chem.set_initial(c0, v0)
        self.t_end = end_time(scene, self.dist, self.chem.V)
        self.nsteps = step_count(self.t_end, scene.time.dt)
        self.arrival = ArrivalTimes(self.chem.V, ch.threshold * ch.C0)
        self.rows: list[list[float]] = []
        self.step0 = 0 if self.meta is None else int(self.meta["step"])
        self.stopped: dict | None = None

    # -- hooks --------------------------------------------------------------------------
    def build(self):
        """The stepper of this run (called once, before the initial pulse is set)."""
        raise NotImplementedError

    def step(self) -> None:
        """Advance one step of ``time.dt`` (a failure raises SolverError and leaves the last good state)."""
        self.stepper.step()

    def row(self) -> list[float]:
        """This step's row of diagnostics.csv (:attr:`row_header`)."""
        raise NotImplementedError

    def start(self) -> None:
        """A fresh run's state at t = 0, before the first record."""

    def record(self, n: int) -> None:
        """Every step's records (also at step 0 of a fresh run)."""
        self.arrival.update(self.stepper.t, self.chem.c.x.array)
        self.rows.append(self.row())

    def output(self, n: int) -> None:
        """At output steps (step 0 and every ``output.every`` steps, and the last one)."""
        if self.writer:
            self.writer.write(self.stepper.t)

    def written(self) -> list:
        """The Functions fields.xdmf holds."""
        return [f for f in (self.chem.c, self.chem.second) if f.name in self.scene.output.fields]

    def progress(self) -> str:
        """The end of the progress line."""
        return ""

    def records(self) -> dict:
        """What a resumed run continues (rows of the csv files, extremes seen so far)."""
        return {"rows": self.rows}

    def restore_records(self, meta: dict) -> None:
        self.rows = meta["rows"]

    def snapshot(self) -> dict:
        """The state a resumed run continues from exactly (arrays of this rank)."""
        a = self.arrival
        t, c = a.history
        return {"stepper": self.stepper.snapshot(),
                "arrival": {"crossing": a.crossing, "peak": a.peak, "peak_value": a.peak_value,
                            "t": np.array(t), "c": np.array(c)}}

    def restore(self, state: dict) -> None:
        self.stepper.restore(state["stepper"])
        a, s = self.arrival, state["arrival"]
        a.crossing[:], a.peak[:], a.peak_value[:] = s["crossing"], s["peak"], s["peak_value"]
        a.set_history(list(s["t"]), list(s["c"]))

    def spaces(self) -> dict:
        """The node sets of the checkpointed arrays: {name: (function space, block sizes)}."""
        return {"chem": (self.chem.V, (1,)), "chem_pair": (self.chem.W, (2,))}

    @staticmethod
    def owned(key: str) -> bool:
        """Checkpointed arrays over owned nodes only (PETSc vectors' and the step controller's);
        the others are Functions' arrays, over owned and ghost nodes."""
        return key.endswith(("/x_prev", "/r_prev")) or "/controller/states/" in key

    def write_tables(self) -> None:
        """csv files besides diagnostics.csv."""

    def summary_extra(self) -> dict:
        """This kind of run's part of summary.json."""
        return {}

    # -- the loop -----------------------------------------------------------------------
    @contextmanager
    def timed(self, phase: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.phases.add(phase, time.perf_counter() - t0)

    def save(self, n: int) -> None:
        with self.timed("checkpoint"):
            checkpoint.save(self.outdir, self.snapshot(),
                            {"scene": self.scene.as_dict(), "step": n, "t": self.stepper.t, **self.records()},
                            self.comm, checkpoint.Layout(self.spaces()), owned=self.owned)

    def resume(self) -> None:
        """Set the state and the records to the checkpoint's (``resume`` given at construction)."""
        self.restore(self.reader(checkpoint.Layout(self.spaces())))
        self.restore_records(self.meta)

    def _begin(self) -> None:
        if self.meta is None:
            with self.timed("start"):
                self.start()
            self.record(0)
        else:
            if self.nsteps <= self.step0:
                hint = "time.crossings=N" if self.scene.time.crossings else "time.t_end=T"
                raise InputError(f"time.t_end: the checkpoint is at t={self.meta['t']:.6g} (step {self.step0}), the "
                                 f"run ends at t={self.t_end:.6g}; extend it with --set {hint} (a later end)")
            self.resume()
            log.info("resuming %s at step %d, t=%.6g", self.outdir, self.step0, self.meta["t"])
        # a resumed run continues the series (entries after the checkpoint are recomputed)
        self.writer = FieldWriter(self.outdir / "fields.xdmf", self.surface.mesh, self.written(),
                                  resume_at=None if self.meta is None else self.meta["t"]) \
            if self.scene.output.xdmf else None
        if self.meta is None:
            with self.timed("output"):
                self.output(0)

    def run(self, stop_after: int | None = None) -> Path:
        """The loop; ``stop_after``: stop after that many steps, as a signal would."""
        self._begin()
        comm, sc = self.comm, self.scene
        nsteps, step0, every, ck_every = self.nsteps, self.step0, sc.output.every, sc.time.checkpoint_every
        log.info("%s: %d steps of dt=%g (t_end=%.5g) on %d cells, %s, %d rank(s) -> %s", sc.name, nsteps - step0,
                 sc.time.dt, self.t_end, self.surface.mesh.topology.index_map(2).size_global, self.describe(),
                 comm.size, self.outdir)
        # said before the loop, so a user can stop an unresolved run at once; also in the summary
        self.h_max = cell_size(self.surface.mesh, comm, max)
        self.warnings = pulse_resolution(sc.as_dict()["chemistry"], self.h_max)
        for w in self.warnings:
            log.warning("warning: %s", w)
        t_loop, report = time.perf_counter(), max(1, (nsteps - step0) // 20)
        good = step0
        with stop_requests() as stop_asked:
            try:
                for n in range(step0 + 1, nsteps + 1):
                    with self.timed("step"):
                        self.step()
                    good = n  # a failure from here on (output, diagnostics) leaves the state at step n
                    with self.timed("diagnostics"):
                        self.record(n)
                    if n % every == 0 or n == nsteps:
                        with self.timed("output"):
                            self.output(n)
                    if ck_every and n % ck_every == 0:
                        self.save(n)
                    if (n - step0) % report == 0 or n == nsteps:
                        el = time.perf_counter() - t_loop
                        log.info("step %d/%d  t=%.4g%s  elapsed %.0fs  ETA %.0fs", n, nsteps, self.stepper.t,
                                 self.progress(), el, el / (n - step0) * (nsteps - n))
                    if n < nsteps and ((stop_after is not None and n - step0 >= stop_after) or stop_asked(comm)):
                        self.stopped = {"step": n, "t": self.stepper.t,
                                        "by": "stop_after" if stop_after is not None else "signal"}
                        break
            except SolverError as e:
                # the stepper holds the last good state (a failed step is restored): keep it resumable
                self.save(good)
                self._close()
                raise SolverError(f"{e}; last good state (step {good}) saved in {self.outdir}/checkpoint") from None
        self.loop_wall = time.perf_counter() - t_loop
        n_done = self.stopped["step"] if self.stopped else nsteps
        self.finish(n_done)
        # after the output: a run killed before this checkpoint resumes from the last one and
        # still writes its output; a finished run can always be extended
        if self.stopped or (ck_every and n_done % ck_every):
            self.save(n_done)
        if self.stopped and self.stopped["by"] == "signal":
            raise Interrupted(f"stopped by a signal after step {n_done} (t={self.stepper.t:.6g}); files closed, "
                              f"continue with: shellwave run --resume {self.outdir}")
        return self.outdir

    def describe(self) -> str:
        return f"chemistry {self.chem.num_dofs} dofs"

    def _close(self) -> None:
        if self.writer:
            self.writer.close()

    def finish(self, n_done: int) -> None:
        """Close the series; write arrival.xdmf, the csv files and summary.json."""
        comm = self.comm
        with self.timed("output"):
            self._close()
            # the arrival times of the whole run (a resumed one restored them): one static grid
            write_static(self.outdir / "arrival.xdmf", self.surface.mesh, list(self.arrival.as_functions()), self.stepper.t)
            write_csv(comm, self.outdir / "diagnostics.csv", self.row_header, self.rows)
            self.write_tables()
        mesh, chem = self.surface.mesh, self.chem
        steps_run = max(1, n_done - self.step0)
        summary = {
            "scene": self.scene.as_dict(),
            "mesh": {"kind": self.surface.kind, "params": self.surface.params,
                     "cells": mesh.topology.index_map(2).size_global,
                     "h_max": self.h_max, "h_min": cell_size(mesh, comm, min)},
            "chemistry": {"model": chem.model.name, "scheme": chem.scheme, "degree": chem.degree, "dofs": chem.num_dofs,
                          "origin": self.p0, "distance": self.method, "jacobian_assemblies": chem.jacobian_assemblies},
            "ranks": comm.size, "steps": self.nsteps, "resumed_from_step": self.step0 if self.meta else None,
            "stopped": self.stopped, "t_end": self.t_end, "t_final": self.stepper.t,
            **self.summary_extra(),
        }
        summary["wall_time"] = {**self.phases.reduced(comm), **summary.get("wall_time", {}), "loop": self.loop_wall,
                                "per_step": self.loop_wall / steps_run, "total": time.perf_counter() - self.wall0}
        summary["outputs"] = {"fields": "fields.xdmf" if self.writer else None, "arrival": "arrival.xdmf"}
        summary["warnings"] = self.warnings + ((summary.get("locomotion") or {}).get("warnings") or [])
        # a resumed run writes its own summary beside the first one (nothing written before is replaced)
        name = "summary.json" if self.meta is None or not (self.outdir / "summary.json").exists() \
            else f"summary-resume-{self.step0:06d}.json"
        write_json(comm, self.outdir / name, summary)
        log.info("wrote %s in %.1fs (loop %.1fs, %.3gs/step)", self.outdir, time.perf_counter() - self.wall0,
                 self.loop_wall, self.loop_wall / steps_run)


def extended(data: dict, extend: list[str] | None) -> dict:
    """The checkpointed scene ``data`` with a new end time; any other change would make the
    resumed run a different run than the one checkpointed."""
    if not extend:
        return data
    for item in extend:
        key = item.split("=", 1)[0].strip()
        if key not in EXTENDABLE:
            raise InputError(f"--resume: --set {key} cannot change on resume (allowed: {', '.join(EXTENDABLE)})")
    return scenes_mod.apply_overrides(data, extend)
