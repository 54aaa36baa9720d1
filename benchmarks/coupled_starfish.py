"""Coupled-loop cost: the starfish scene at >= 20k triangles, P2, one pole-to-pole crossing.

    mpiexec -n 2 python benchmarks/coupled_starfish.py [--size 0.039] [--dt 0.04] [--out results/bench-starfish]

Reports the wall time of the crossing, the per-step split (chemistry, shell residual,
Jacobian, factorisation, solve, output) and the ratio of one coupled step to one shell
residual assembly plus one LU solve, in both readings of "LU solve": a solve with kept
factors ("ratio") and a numeric factorisation plus solve ("ratio_factorise_and_solve").
The unit is timed here, after the run, at its final state (production runs time nothing
they do not report, and decide nothing by time). Targets (issue 4): <= 10 min on 2 ranks,
ratio <= 3.
"""

import argparse
import json
import logging
import sys
import time

import shellwave  # noqa: F401
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver import checkpoint
from shellwave.driver.build import released_solvers
from shellwave.driver.coupled import CoupledRun, run_coupled


def residual_plus_solve(cs, comm) -> tuple[float, float]:
    """Wall times (median of 3, slowest rank) of one shell residual assembly plus (a) one solve
    with the kept LU, the unit the coupled step is measured in, and (b) one LU solve from the
    matrix: numeric refactorisation of the kept Jacobian by the shell's own PC, and solve (the
    same matrix, so the same factors)."""
    from dolfinx.fem.petsc import assign
    sh = cs.shell
    pc = sh.snes.getKSP().getPC()  # the LU kept by the chord iteration
    x, b = sh.x.duplicate(), sh.b.duplicate()
    assign(sh.u, x)

    def timed(refactorise: bool) -> float:
        ts = []
        for _ in range(3):
            comm.barrier()
            t0 = time.perf_counter()
            sh.assemble_residual(x, b)
            if refactorise:
                sh.A.assemble()  # a new matrix state: setUp factorises again (numeric)
                pc.setUp()
            pc.apply(b, x)
            comm.barrier()
            ts.append(time.perf_counter() - t0)
        return float(comm.allreduce(sorted(ts)[1], op=MPI.MAX))

    return timed(False), timed(True)


def unit_at_end(scene, out, comm) -> tuple[float, float]:
    """The run's final state (its end-of-run checkpoint) on a fresh CoupledShell: one solve there
    leaves a Jacobian and its LU, then the unit is timed."""
    with released_solvers() as hold:
        run = CoupledRun(scene, out, comm=comm, hold=hold, resume=checkpoint.load(out, comm))
        run.resume()
        cs = run.cs
        cs.equilibrate(cs.chem.c.x.array, predict=False)
        return residual_plus_solve(cs, comm)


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
    # a checkpoint period longer than the run: only the final state is checkpointed (for the unit)
    scene = scenes.load("starfish", [f"mesh.size={a.size}", f"time.dt={a.dt}", "output.every=20",
                                     "time.checkpoint_every=1000000", *a.overrides])
    out = run_coupled(scene, f"{a.out}-np{comm.size}", overwrite=True, comm=comm)
    unit, unit_lu = unit_at_end(scene, out, comm)
    if comm.rank == 0:
        s = json.loads((out / "summary.json").read_text())
        w = s["wall_time"]
        print(json.dumps({"cells": s["mesh"]["cells"], "shell_dofs": s["shell"]["dofs"], "chem_dofs": s["chemistry"]["dofs"],
                          "ranks": s["ranks"], "steps": s["steps"], "total_s": w["total"], "loop_s": w["loop"],
                          "per_step_s": w["per_step"], "unit_s": unit, "ratio": w["per_step"] / unit,
                          "unit_factorise_and_solve_s": unit_lu, "ratio_factorise_and_solve": w["per_step"] / unit_lu,
                          "split_s": {k: v for k, v in w.items() if k.startswith("loop_") or k in ("output", "start")},
                          "shell": s["shell"]}, indent=1))


if __name__ == "__main__":
    main()
