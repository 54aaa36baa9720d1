"""Work–precision of the coupled loop: shell tolerance and time step against error and time.

    python benchmarks/coupled_precision.py [--size 0.15] [--crossings 0.5] [--only-adaptive | --only-tol | --only-multirate] [--plot PNG]

The starfish scene; the reference is the run with the smallest dt and the tightest shell
tolerance. Error measures: max |Δκ| R over the kymograph (the curvature along the meridian at
the common output times; over the whole run, dominated by the refocusing at the far pole, and
over t ≤ 1.6 R/γ, before it), the arrival time of the pulse's peak at every node (median and
largest |ΔT| γ/R), |Δ max c| at the end. Splitting (lie vs strang) and the adaptive step (time.adaptive,
largest substep 0.16, tolerances 1e-2 … 1e-4) and multirate steps (coupling.shell_every = 2, 4,
8: the shell solved at every k-th chemistry step) are part of the sweep. ``--plot`` draws the
kymograph error against the loop's wall time (work–precision).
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
from work_precision import arrival, plot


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
    p.add_argument("--only-multirate", dest="only_mr", action="store_true",
                   help="the reference, dt 0.02/0.04/0.08 and the multirate runs at dt 0.02 and 0.04")
    p.add_argument("--plot", help="write the work–precision plot (PNG) of the runs")
    p.add_argument("--reuse", action="store_true", help="keep the runs whose summary.json exists (same code!)")
    a = p.parse_args()
    comm = MPI.COMM_WORLD
    base = Path(a.out)
    T = 0.16  # output interval (a multiple of every dt below)
    t_end = T * round(a.crossings * math.pi / T)  # pole to pole is π R/γ (R = γ = 1); all runs end together
    # (splitting, dt, shell_rtol, adaptive tolerance or None, shell_every); adaptive runs: dt is
    # the largest substep
    runs = [("strang", 0.01, 1e-8, None, 1), ("strang", 0.04, 1e-8, None, 1), ("strang", 0.04, 1e-5, None, 1),
            ("strang", 0.04, 1e-3, None, 1), ("strang", 0.04, 1e-2, None, 1), ("strang", 0.04, 3e-2, None, 1),
            ("strang", 0.04, 1e-1, None, 1), ("strang", 0.02, 1e-3, None, 1),
            ("strang", 0.08, 1e-3, None, 1), ("lie", 0.04, 1e-3, None, 1), ("lie", 0.02, 1e-3, None, 1),
            ("strang", 0.16, 1e-3, 1e-2, 1), ("strang", 0.16, 1e-3, 1e-3, 1), ("strang", 0.16, 1e-3, 1e-4, 1),
            ("strang", 0.04, 1e-3, None, 2), ("strang", 0.04, 1e-3, None, 4),
            ("strang", 0.02, 1e-3, None, 2), ("strang", 0.02, 1e-3, None, 4), ("strang", 0.02, 1e-3, None, 8)]
    if a.only:
        runs = [runs[0]] + [r for r in runs[1:] if r[3] is not None]
    elif a.only_tol:
        runs = [runs[0]] + [r for r in runs[1:] if r[0] == "strang" and r[1] == 0.04 and r[3] is None and r[4] == 1]
    elif a.only_mr:
        runs = [runs[0]] + [r for r in runs[1:] if r[0] == "strang" and r[2] == 1e-3 and r[3] is None]
    res = []
    for split, dt, tol, atol, every in runs:
        name = f"{split}-dt{dt}-tol{tol:g}" + (f"-adaptive{atol:g}" if atol else "") + (f"-every{every}" if every > 1 else "")
        extra = ["time.adaptive=true", f"time.tol={atol}"] if atol else []
        extra += [f"coupling.shell_every={every}"] if every > 1 else []
        sc = scenes.load("starfish", [f"mesh.size={a.size}", f"time.dt={dt}", "time.crossings=0",
                                      f"time.t_end={t_end}",
                                      f"output.every={round(T / dt)}", f"coupling.shell_rtol={tol}",
                                      f"coupling.splitting={split}", *extra])
        out = base / name
        if not (a.reuse and (out / "summary.json").exists()):
            out = run_coupled(sc, out, overwrite=True, comm=comm)
        s, k = load(out)
        res.append((name, split, dt, tol, every, s, k))
    ref = res[0][-2:]
    rows = []
    for name, split, dt, tol, every, s, k in res:
        n = min(len(k), len(ref[1]))
        err_k = float(np.max(np.abs(k[:n, 1:] - ref[1][:n, 1:])))
        early = ref[1][:n, 0] <= 1.6 + 1e-9
        err_k_early = float(np.max(np.abs(k[:n][early, 1:] - ref[1][:n][early, 1:])))
        dT = np.abs(arrival(base / name) - arrival(base / res[0][0]))
        dT = dT[np.isfinite(dT)]
        err_c = abs(s["diagnostics"]["max_c_final"] - ref[0]["diagnostics"]["max_c_final"])
        rows.append({"run": name, "splitting": split, "dt": dt, "shell_rtol": tol, "shell_every": every,
                     "shell_solves": s["shell"]["shell_solves"],
                     "multirate_defect_max": s["shell"].get("multirate_defect_max"),
                     "loop_s": s["wall_time"]["loop"],
                     "per_step_s": s["wall_time"]["per_step"],
                     "shell_its_per_solve": s["shell"]["mean_iterations_per_solve"],
                     "jacobian_refreshes": s["shell"]["jacobian_refreshes"], "kymograph_err": err_k, "kymograph_err_early": err_k_early,
                     "arrival_err_median": float(np.median(dT)), "arrival_err_max": float(dT.max()), "max_c_err": err_c,
                     "substeps": s["shell"].get("substeps", s["steps"]), "rejected": s["shell"].get("rejected_substeps", 0)})
    if comm.rank == 0:
        for r in rows:
            print(json.dumps(r))
        (base / "precision.json").write_text(json.dumps(rows, indent=1))
        if a.plot:
            fixed = [r for r in rows[1:] if r["shell_rtol"] == 1e-3 and r["splitting"] == "strang"
                     and "adaptive" not in r["run"]]
            plot(fixed, a.plot, f"starfish, {res[0][-2]['mesh']['cells']} triangles, t ≤ {t_end:g} R/γ, "
                 f"{comm.size} rank(s)",
                 [("kymograph_err_early", "max |κ − κ_ref| R along the meridian, t ≤ 1.6 R/γ"),
                  ("arrival_err_median", "median |T − T_ref| γ/R of the peak's arrival")])


if __name__ == "__main__":
    main()
