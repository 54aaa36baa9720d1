"""A checkpoint written on N ranks, resumed on M: how far the resumed run ends from the
uninterrupted one.

    python benchmarks/restart_ranks.py [--out results/bench-restart] [--stop 3] [--pairs 2:1,2:3,1:2]

Two scenes, small: the coupled starfish (mesh 0.3, dt 0.05, 6 steps, shell_rtol 1e-10 so that
the chord's iteration counts do not depend on round-off) and the rigid FHN sphere (mesh 6,
IMEX BDF2, whose history is part of the checkpoint). For each N:M pair the run stops after
``--stop`` steps on N ranks (as a signal would stop it: checkpoint, summary) and is resumed on
M; the csv files are compared with the uninterrupted run on N ranks. Prints a table.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

SCENES = {
    "starfish": ["mesh.size=0.3", "time.crossings=0", "time.dt=0.05", "time.t_end=0.3", "coupling.start_steps=1",
                 "coupling.shell_rtol=1e-10", "output.every=1"],
    "fhn-sphere": ["mesh.size=6", "time.t_end=10"],
}
SCRIPT = """
import sys
import shellwave
from shellwave.config import scenes
from shellwave.driver import dispatch
what, name, out, stop, *sets = sys.argv[1:]
if what == "run":
    dispatch.run(scenes.load(name, sets), out, overwrite=True, stop_after=int(stop) or None)
else:
    dispatch.run(None, resume=out)
"""


def mpirun(n: int, *args) -> None:
    exe = Path(sys.executable)
    cmd = [str(exe.parent / "mpiexec"), "-n", str(n), str(exe), "-c", SCRIPT, *args]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def max_diff(a: Path, b: Path) -> dict[str, float]:
    out = {}
    for f in sorted(p.name for p in a.glob("*.csv")):
        A = np.loadtxt(a / f, delimiter=",", skiprows=1)
        B = np.loadtxt(b / f, delimiter=",", skiprows=1)
        if f == "diagnostics.csv" and A.shape[1] == 4:  # coupled: leave out the solver's iteration counts
            A, B = A[:, :2], B[:, :2]
        out[f] = float(np.nanmax(np.abs(A - B))) if A.shape == B.shape else float("inf")
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--out", default="results/bench-restart")
    p.add_argument("--stop", type=int, default=3)
    p.add_argument("--pairs", default="2:1,2:3,1:2")
    a = p.parse_args()
    out = Path(a.out)
    shutil.rmtree(out, ignore_errors=True)
    pairs = [tuple(int(v) for v in s.split(":")) for s in a.pairs.split(",")]
    rows = []
    for name, sets in SCENES.items():
        for n in sorted({n for n, _ in pairs}):
            mpirun(n, "run", name, str(out / f"{name}-full-np{n}"), "0", *sets)
        for n, m in pairs:
            part = out / f"{name}-{n}to{m}"
            mpirun(n, "run", name, str(part), str(a.stop), *sets)
            mpirun(m, "resume", name, str(part), "0")
            rows.append((name, n, m, max_diff(out / f"{name}-full-np{n}", part)))
    print(f"{'scene':12s} {'N->M':6s} max |resumed - uninterrupted on N| per csv file")
    for name, n, m, d in rows:
        print(f"{name:12s} {n}->{m:<3d}  " + "  ".join(f"{k} {v:.2g}" for k, v in d.items()))


if __name__ == "__main__":
    main()
