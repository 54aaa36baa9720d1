"""Coupled-loop cost: the starfish scene at >= 20k triangles, P2, one pole-to-pole crossing.

    mpiexec -n 2 python benchmarks/coupled_starfish.py [--size 0.039] [--dt 0.04] [--out results/bench-starfish]

Reports the wall time of the crossing, the per-step split (chemistry, shell residual,
Jacobian, factorisation, solve, output) and, measured in the same run, the ratio of one
coupled step to one shell residual assembly plus one LU solve, in both readings of "LU solve":
a solve with the kept factors ("ratio") and a numeric factorisation plus solve
("ratio_factorise_and_solve"). Targets (issue 4): <= 10 min on 2 ranks, ratio <= 3.
"""

import argparse
import json
import logging
import sys

import shellwave  # noqa: F401
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver.coupled import run_coupled


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=float, default=0.039)  # 20 004 triangles
    p.add_argument("--dt", type=float, default=0.04)
    p.add_argument("--out", default="results/bench-starfish")
    p.add_argument("--set", dest="overrides", action="append", default=[])
    a = p.parse_args()
    comm = MPI.COMM_WORLD
    logging.basicConfig(level=logging.INFO if comm.rank == 0 else logging.WARNING, format="%(message)s",
                        stream=sys.stdout)
    scene = scenes.load("starfish", [f"mesh.size={a.size}", f"time.dt={a.dt}", "output.every=20", *a.overrides])
    out = run_coupled(scene, f"{a.out}-np{comm.size}", overwrite=True, comm=comm)
    if comm.rank == 0:
        s = json.loads((out / "summary.json").read_text())
        w = s["wall_time"]
        print(json.dumps({"cells": s["mesh"]["cells"], "shell_dofs": s["shell"]["dofs"], "chem_dofs": s["chemistry"]["dofs"],
                          "ranks": s["ranks"], "steps": s["steps"], "total_s": w["total"], "loop_s": w["loop"],
                          "per_step_s": w["per_step"], "unit_s": w["shell_residual_plus_lu_solve"],
                          "ratio": w["step_over_residual_plus_solve"],
                          "unit_factorise_and_solve_s": w["shell_residual_plus_factorise_and_solve"],
                          "ratio_factorise_and_solve": w["step_over_residual_plus_factorise_and_solve"],
                          "split_s": {k: v for k, v in w.items() if k.startswith("loop_") or k in ("output", "start")},
                          "shell": s["shell"]}, indent=1))


if __name__ == "__main__":
    main()
