"""Work–precision of the coupled loop: shell tolerance and time step against error and time.

    python benchmarks/coupled_precision.py [--size 0.15] [--crossings 0.5] [--only-adaptive | --only-tol]

The starfish scene; the reference is the run with the smallest dt and the tightest shell
tolerance. Error measures: max |Δ r_H|/R over the kymograph (common output times), |Δ max c|
at the end, |Δ volume error|. Splitting (lie vs strang) and the adaptive step (time.adaptive,
largest substep 0.16, tolerances 1e-2 … 1e-4) are part of the sweep.
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver.coupled import run_coupled


def load(out):
    s = json.loads((out / "summary.json").read_text())
    k = np.loadtxt(out / "kymograph.csv", delimiter=",", skiprows=1)
    return s, k


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=float, default=0.15)
    p.add_argument("--crossings", type=float, default=0.5)
    p.add_argument("--out", default="results/bench-coupled-precision")
    p.add_argument("--only-adaptive", dest="only", action="store_true", help="the reference and the adaptive runs")
    p.add_argument("--only-tol", dest="only_tol", action="store_true", help="the reference and the shell tolerances at dt 0.04")
    a = p.parse_args()
    comm = MPI.COMM_WORLD
    base = Path(a.out)
    T = 0.16  # output interval (a multiple of every dt below)
    t_end = T * round(a.crossings * math.pi / T)  # pole to pole is π R/γ (R = γ = 1); all runs end together
    # (splitting, dt, shell_rtol, adaptive tolerance or None); adaptive runs: dt is the largest substep
    runs = [("strang", 0.01, 1e-8, None), ("strang", 0.04, 1e-8, None), ("strang", 0.04, 1e-5, None),
            ("strang", 0.04, 1e-3, None), ("strang", 0.04, 1e-2, None), ("strang", 0.04, 3e-2, None),
            ("strang", 0.04, 1e-1, None), ("strang", 0.02, 1e-3, None),
            ("strang", 0.08, 1e-3, None), ("lie", 0.04, 1e-3, None), ("lie", 0.02, 1e-3, None),
            ("strang", 0.16, 1e-3, 1e-2), ("strang", 0.16, 1e-3, 1e-3), ("strang", 0.16, 1e-3, 1e-4)]
    if a.only:
        runs = [runs[0]] + [r for r in runs[1:] if r[3] is not None]
    elif a.only_tol:
        runs = [runs[0]] + [r for r in runs[1:] if r[0] == "strang" and r[1] == 0.04 and r[3] is None]
    res = []
    for split, dt, tol, atol in runs:
        name = f"{split}-dt{dt}-tol{tol:g}" + (f"-adaptive{atol:g}" if atol else "")
        extra = ["time.adaptive=true", f"time.tol={atol}"] if atol else []
        sc = scenes.load("starfish", [f"mesh.size={a.size}", f"time.dt={dt}", "time.crossings=0",
                                      f"time.t_end={t_end}",
                                      f"output.every={round(T / dt)}", f"coupling.shell_rtol={tol}",
                                      f"coupling.splitting={split}", *extra])
        out = run_coupled(sc, base / name, overwrite=True, comm=comm)
        s, k = load(out)
        res.append((name, split, dt, tol, s, k))
    ref = res[0]
    rows = []
    for name, split, dt, tol, s, k in res:
        n = min(len(k), len(ref[5]))
        err_k = float(np.max(np.abs(k[:n, 1:] - ref[5][:n, 1:])))
        err_c = abs(s["diagnostics"]["max_c_final"] - ref[4]["diagnostics"]["max_c_final"])
        rows.append({"run": name, "splitting": split, "dt": dt, "shell_rtol": tol, "loop_s": s["wall_time"]["loop"],
                     "per_step_s": s["wall_time"]["per_step"],
                     "shell_its_per_solve": s["shell"]["mean_iterations_per_solve"],
                     "jacobian_refreshes": s["shell"]["jacobian_refreshes"], "kymograph_err": err_k, "max_c_err": err_c,
                     "substeps": s["shell"].get("substeps", s["steps"]), "rejected": s["shell"].get("rejected_substeps", 0)})
    if comm.rank == 0:
        for r in rows:
            print(json.dumps(r))
        (base / "precision.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
