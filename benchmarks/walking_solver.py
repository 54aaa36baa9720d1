"""Shell solver cost on the ground: the two chord strategies resumed from one checkpoint.

    mpiexec -n 2 python benchmarks/walking_solver.py --from DIR [--steps 20] [--out DIR]

DIR is a walking run with a checkpoint (e.g. `mpiexec -n 2 shellwave run walking-sphere
--set time.t_end=300 --out DIR`, on the same number of ranks). It is copied twice and each copy
resumed for --steps steps, with `coupling.ground_jacobian` = "kept" (chord on the kept LU, then
Newton) and "split" (chord on the kept LU, then iterations on the kept shell Jacobian plus the
ground's at each iterate). Reported per strategy: loop time per step and its split, the shell
work of the resumed part (residual and Jacobian assemblies, factorisations), and the largest
difference of locomotion.csv between the two over the resumed steps.
"""

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave.driver import checkpoint
from shellwave.driver.coupled import run_coupled

MODES = ("kept", "split")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--from", dest="src", required=True, help="a walking run with a checkpoint")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--out", default="results/bench-walking-solver")
    a = p.parse_args()
    comm = MPI.COMM_WORLD
    src, out = Path(a.src), Path(a.out)
    meta, _ = checkpoint.load(src, comm)
    t0, dt = float(meta["t"]), float(meta["scene"]["time"]["dt"])
    t_end = t0 + a.steps * dt
    rows = {}
    for mode in MODES:
        d = out / mode
        if comm.rank == 0:
            shutil.rmtree(d, ignore_errors=True)
            shutil.copytree(src, d)
        comm.barrier()
        run_coupled(None, resume=d, comm=comm, extend=[f"time.t_end={t_end!r}", f"coupling.ground_jacobian={mode}"])
        name = f"summary-resume-{int(meta['step']):06d}.json"
        s = json.loads((d / name).read_text())
        rows[mode] = (s, np.genfromtxt(d / "locomotion.csv", delimiter=",", names=True))
    if comm.rank != 0:
        return
    report = {"from": str(src), "t": [t0, t_end], "ranks": comm.size, "modes": {}}
    for mode, (s, _) in rows.items():
        w, sh = s["wall_time"], s["shell"]
        report["modes"][mode] = {
            "per_step": w["per_step"],
            "loop": {k[5:]: round(v, 2) for k, v in w.items() if k.startswith("loop_")},
            "residual_assemblies": sh["residual_assemblies"], "jacobian_assemblies": sh["jacobian_assemblies"],
            "lu_factorisations": sh["lu_factorisations_all_solvers"], "ground_solves": sh.get("ground_solves")}
    (_, a_kept), (_, a_split) = rows["kept"], rows["split"]
    new = a_kept["t"] > t0
    report["max_difference"] = {k: float(np.abs(a_kept[k][new] - a_split[k][new]).max())
                                for k in a_kept.dtype.names[1:]}
    print(json.dumps(report, indent=1))
    (out / "report.json").write_text(json.dumps(report, indent=1))
    k, sp = report["modes"]["kept"]["per_step"], report["modes"]["split"]["per_step"]
    print(f"{a.steps} steps from t = {t0:g}: kept {k:.2f} s per step, split {sp:.2f} s per step ({k / sp:.2f}x)")


if __name__ == "__main__":
    main()
