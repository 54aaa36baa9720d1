"""Work–precision of the walking loop: chemistry step and multirate shell steps against the
error of the walking step and of the arrival, and the wall time.

    python benchmarks/walking_precision.py [--size 6] [--t-end 300] [--out DIR] [--plot PNG] [--reuse] [--runs 0,2,4]

The walking sphere (sensitive) through its first pulse: the step between firings 0 and 1, the
first firing interval, and the arrival time of the pulse's peak at every node. The reference is
Δt = 0.25 with the shell solved at every step. The scene's viscosity is η/Δt and its friction
slip a creep per step: both are scaled with Δt so that η and the creep velocity stay the
scene's (docs/results.md, "Walking on the ground": at fixed viscosity the step changes with Δt
by ×2.6). Runs are serial and resumable: ``--reuse`` keeps the finished ones and resumes a
killed one from its checkpoint (every 100 time units); ``--runs`` picks some of RUNS (by
index: two processes can share the work, then one with ``--reuse`` tabulates). Results:
docs/performance.md, "Multirate steps".
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver.coupled import run_coupled
from work_precision import arrival, plot

# (dt, shell_every); the first is the reference
RUNS = [(0.25, 1), (0.5, 1), (1.0, 1), (1.0, 2), (1.0, 5), (1.0, 10), (0.5, 4), (0.5, 10), (2.0, 1)]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=float, default=6.0)
    p.add_argument("--t-end", dest="t_end", type=float, default=300.0)
    p.add_argument("--out", default="results/bench-walking-precision")
    p.add_argument("--plot", help="write the work–precision plot (PNG)")
    p.add_argument("--reuse", action="store_true", help="keep the runs whose summary.json exists (same code!)")
    p.add_argument("--runs", help="comma-separated indices into RUNS (default: all); only runs, no table")
    a = p.parse_args()
    comm = MPI.COMM_WORLD
    base = Path(a.out)
    base_scene = scenes.load("walking-sphere")
    eta_dt, slip = base_scene.shell.viscosity, base_scene.ground.slip
    res = []
    for i, (dt, every) in enumerate(RUNS):
        if a.runs and str(i) not in a.runs.split(","):
            continue
        name = f"dt{dt:g}-every{every}"
        sc = scenes.load("walking-sphere", [f"mesh.size={a.size}", f"time.dt={dt}", f"time.t_end={a.t_end}",
                                            f"output.every={max(1, round(10 / dt))}", f"shell.viscosity={eta_dt / dt}",
                                            f"ground.slip={slip * dt}", f"coupling.shell_every={every}",
                                            f"time.checkpoint_every={round(100 / dt)}"])
        out = base / name
        if a.reuse and (out / "summary.json").exists():
            pass
        elif a.reuse and (out / "checkpoint" / "manifest.json").exists():
            run_coupled(None, comm=comm, resume=out)
        else:
            out = run_coupled(sc, out, overwrite=True, comm=comm)
        s = json.loads((out / "summary.json").read_text())
        res.append((name, dt, every, s, arrival(out)))
    if a.runs:
        return
    ref = res[0]
    rows = []
    for name, dt, every, s, T in res:
        lo, lr = s["locomotion"], ref[3]["locomotion"]
        if len(lo["firing_times"]) < 2:  # (Δt = 2: the origin had not fired again by t_end)
            lo = {**lo, "displacement_per_pulse_over_length": [math.nan], "firing_times": [0.0, math.nan]}
        dT = np.abs(T - ref[4])
        dT = dT[np.isfinite(dT)]
        rows.append({"run": name, "dt": dt, "shell_every": every, "loop_s": s["wall_time"]["loop"],
                     "shell_solves": s["shell"]["shell_solves"], "jacobian_assemblies": s["shell"]["jacobian_assemblies"],
                     "step_R": lo["displacement_per_pulse_over_length"][0],
                     "step_err_R": abs(lo["displacement_per_pulse_over_length"][0]
                                       - lr["displacement_per_pulse_over_length"][0]),
                     "interval": lo["firing_times"][1] - lo["firing_times"][0],
                     "interval_err": abs(lo["firing_times"][1] - lr["firing_times"][1]),
                     "arrival_err_median": float(np.median(dT)), "arrival_err_max": float(dT.max()),
                     "multirate_defect_max": s["shell"].get("multirate_defect_max")})
    if comm.rank == 0:
        for r in rows:
            print(json.dumps(r))
        (base / "precision.json").write_text(json.dumps(rows, indent=1))
        if a.plot:
            plot(rows[1:], a.plot, f"walking sphere (sensitive), {ref[3]['mesh']['cells']} cells, first pulse "
                 f"(t ≤ {a.t_end:g}), {comm.size} rank(s); reference Δt = {ref[1]:g}, k = 1",
                 [("step_err_R", "|Δ step of the first pulse| / R"),
                  ("arrival_err_median", "median |T − T_ref| of the peak's arrival")])


if __name__ == "__main__":
    main()
