"""kill -9 at random points of a run, then --resume: how far the resumed run ends from an
uninterrupted one, and whether what was written before the kill stays readable.

    python benchmarks/kill_resume.py [--kills 12] [--np 1] [--seed 1] [--out results/bench-kill]
           [-- scene and --set arguments of shellwave run]

Default run: the rigid telegraph sphere at mesh size 0.12 to t = 6 with a checkpoint every 10
steps. Each trial starts the run, kills it (SIGKILL, no chance to clean up) after a random
delay, checks that checkpoint/ and fields.xdmf can be read, resumes it (repeatedly, if the
kill came before the first checkpoint the run is started again) and compares diagnostics.csv
with the uninterrupted run's. Prints one row per trial and the maximum difference.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ["telegraph-sphere", "--set", "mesh.size=0.12", "--set", "time.t_end=6.0", "--set", "time.checkpoint_every=10",
           "--set", "output.every=5"]


def command(np_: int, *args) -> list[str]:
    exe = Path(sys.executable).parent
    cmd = [str(exe / "shellwave"), *args]
    return [str(exe / "mpiexec"), "-n", str(np_), *cmd] if np_ > 1 else cmd


def readable(run: Path) -> str:
    """'' if the checkpoint (when there is one) and the field series can be read, else why."""
    from shellwave.driver import checkpoint
    from mpi4py import MPI
    why = []
    if (run / "checkpoint" / "manifest.json").exists():
        try:
            checkpoint.load(run, MPI.COMM_SELF)
        except Exception as e:  # noqa: BLE001
            why.append(f"checkpoint: {e}")
    xdmf = run / "fields.xdmf"
    if xdmf.exists():
        try:
            import meshio
            with meshio.xdmf.TimeSeriesReader(str(xdmf)) as r:
                r.read_points_cells()
                for k in range(r.num_steps):
                    r.read_data(k)
        except Exception as e:  # noqa: BLE001
            why.append(f"fields.xdmf: {type(e).__name__}: {e}")
    return "; ".join(why)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--kills", type=int, default=12)
    p.add_argument("--np", type=int, default=1)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", default="results/bench-kill")
    argv = sys.argv[1:]
    own, scene = (argv[: argv.index("--")], argv[argv.index("--") + 1:]) if "--" in argv else (argv, DEFAULT)
    a = p.parse_args(own)
    out = Path(a.out)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.perf_counter()
    ref = out / "uninterrupted"
    subprocess.run(command(a.np, "-q", "run", *scene, "--out", str(ref)), check=True, env=env)
    wall = time.perf_counter() - t0
    ref_rows = np.loadtxt(ref / "diagnostics.csv", delimiter=",", skiprows=1)
    rng = random.Random(a.seed)
    worst, rows = 0.0, []
    for k in range(a.kills):
        run = out / f"kill-{k:02d}"
        delay = rng.uniform(0.1, 0.8) * wall
        proc = subprocess.Popen(command(a.np, "-q", "run", *scene, "--out", str(run)), env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        broken = readable(run)
        step = json.loads((run / "checkpoint" / "manifest.json").read_text())["step"] \
            if (run / "checkpoint" / "manifest.json").exists() else None
        done = (run / "summary.json").exists() and json.loads((run / "summary.json").read_text())["stopped"] is None
        if done:  # killed after its output was written (not counted as a kill during the run)
            r = subprocess.CompletedProcess([], 0)
        elif step is None:  # killed before the first checkpoint: nothing to resume, start again
            r = subprocess.run(command(a.np, "-q", "run", *scene, "--out", str(run), "--overwrite"), env=env,
                               capture_output=True, text=True)
        else:
            r = subprocess.run(command(a.np, "-q", "run", "--resume", str(run)), env=env, capture_output=True, text=True)
        if r.returncode != 0:
            rows.append((k, delay, step, broken, f"resume failed: {r.stderr.strip()}"))
            continue
        got = np.loadtxt(run / "diagnostics.csv", delimiter=",", skiprows=1)
        d = float(np.max(np.abs(got - ref_rows))) if got.shape == ref_rows.shape else float("inf")
        worst = max(worst, d)
        rows.append((k, delay, "finished" if done else step, broken or "readable", f"max|diff| {d:.3g}"))
    print(f"{'kill':>4} {'after s':>8} {'checkpoint step':>16}  files after the kill / resumed run")
    for k, delay, step, broken, res in rows:
        print(f"{k:4d} {delay:8.2f} {step!s:>16}  {broken} / {res}")
    during = sum(r[2] != "finished" for r in rows)
    n_readable = sum(r[3] == "readable" for r in rows)
    print(f"uninterrupted run {wall:.1f} s; {a.kills} kills, {during} of them during the run; files readable after "
          f"{n_readable}; max |diff| of diagnostics.csv from it: {worst:.3g}")


if __name__ == "__main__":
    main()
