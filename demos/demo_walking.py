# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Wave-driven walking of shells on the ground (Fig. 3 of Miller, Stoop & Dunkel 2018)
#
# FitzHugh–Nagumo pulses (ν = −0.01: the rest state is unstable, so the origin fires again
# and again) contract the rest metric of a shell that rests on a flat ground under gravity
# (ρ = 0.01, g = 0.5). Contact is a smoothed penalty, friction a regularised Coulomb law
# (shellwave/contact.py). Each pulse shifts the shell a little; we measure
#
# * the wave period T (firings of the origin, not assumed),
# * the centroid's net displacement per pulse along the wave direction, and its sign,
# * the walking speed (R per T) with deformation-sensitive and -insensitive waves,
# * contact: normal force / weight, patch area, penetration.
#
#     python demos/demo_walking.py
#     mpiexec -n 2 python demos/demo_walking.py
#
# `SHELLWAVE_DEMO_QUICK=1`: tiny and short, sphere only (used by the tests).
# `SHELLWAVE_DEMO_SHAPES=sphere` (or `prism`) runs one shape. Output in `results/demo_walking/`.

# %%
import json
import os
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave import scenes
from shellwave.coupled_run import run_coupled
from shellwave.io import write_csv

# %% [markdown]
# ## Parameters

# %%
quick = os.environ.get("SHELLWAVE_DEMO_QUICK") == "1"
# quick: the sphere only (the prism's path is the same code; keeps make test in its budget)
shapes = os.environ.get("SHELLWAVE_DEMO_SHAPES", "sphere" if quick else "sphere,prism").split(",")
settings = {
    "sphere": ["mesh.size=9.0", "time.dt=2.0", "time.t_end=8.0", "output.every=2"] if quick else [],
    "prism": ["mesh.size=16.0", "time.dt=2.0", "time.t_end=8.0", "output.every=2"] if quick else [],
}
R = 25.0  # the paper's length unit for both shapes (prism edges L = 2.3 R)
outdir = Path("results/demo_walking")
comm = MPI.COMM_WORLD

# %% [markdown]
# ## Runs: each shape with sensitive and insensitive waves

# %%
runs = {}
for shape in shapes:
    for mode in ("sensitive", "insensitive"):
        name = f"walking-{shape}" + ("" if mode == "sensitive" else "-insensitive")
        scene = scenes.load(name, settings[shape])
        runs[(shape, mode)] = run_coupled(scene, outdir / name, overwrite=True, comm=comm)

# %% [markdown]
# ## Trajectories (Fig. 3a) and the numbers (rank 0)

# %%
if comm.rank == 0:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(shapes), figsize=(5.5 * len(shapes), 4), squeeze=False)
    table = []
    for ax, shape in zip(axes[0], shapes):
        for mode, style in (("sensitive", "-"), ("insensitive", "--")):
            out = runs[(shape, mode)]
            s = json.loads((out / "summary.json").read_text())
            loco = s["locomotion"]
            data = np.genfromtxt(out / "locomotion.csv", delimiter=",", names=True)
            ell = s["scene"]["mesh"].get("R") or s["scene"]["mesh"].get("a")
            T = loco["period"] or float("nan")
            dist_R = data["distance"] * ell / R
            ax.plot(data["t"] / T if np.isfinite(T) else data["t"], dist_R, style, label=f"{mode} (T = {T:.4g})")
            steps = [v * ell / R for v in loco["displacement_per_pulse_over_length"]]
            table.append([shape, mode, T, len(steps), loco["pulses_forward"],
                          float(np.mean(steps)) if steps else float("nan"), float(dist_R[-1]),
                          loco["max_penetration_over_h"], *loco["normal_force_over_weight_range"],
                          s["wall_time"]["loop"]])
        ax.set_xlabel("t / T" if np.isfinite(T) else "t")
        ax.set_ylabel("distance along the wave / R")
        ax.set_title(f"walking {shape}")
        ax.legend()
    fig.tight_layout()
    fig.savefig(outdir / "trajectories.png", dpi=130)
    header = ["shape", "mode", "period", "pulses", "pulses_forward", "mean_step_R", "distance_R",
              "max_penetration_over_h", "N_over_W_min", "N_over_W_max", "loop_wall_s"]
    write_csv(comm, outdir / "walking.csv", header, table)
    for row in table:
        print("{} {:<11} T = {:.4g}  pulses {} ({} forward)  mean step {:.3g} R  distance {:.3g} R  "
              "max pen {:.2g} h  N/W {:.4f}..{:.4f}  loop {:.0f}s".format(*row))
    print(f"wrote {outdir}/trajectories.png, walking.csv")
