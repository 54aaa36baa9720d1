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
# (shellwave/physics/contact.py). Each pulse shifts the shell a little; we measure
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
import os
from pathlib import Path

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver.coupled import run_coupled
from shellwave.driver.io import write_csv
from shellwave.driver.locomotion import WALKING_TABLE, walking_figure

# %% [markdown]
# ## Parameters

# %%
quick = os.environ.get("SHELLWAVE_DEMO_QUICK") == "1"
# quick: the sphere only (the prism's path is the same code; keeps make test in its budget)
shapes = os.environ.get("SHELLWAVE_DEMO_SHAPES", "sphere" if quick else "sphere,prism").split(",")
if not set(shapes) <= {"sphere", "prism"}:
    raise SystemExit(f"SHELLWAVE_DEMO_SHAPES={','.join(shapes)}: allowed a comma list of sphere, prism")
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
    table = walking_figure(runs, outdir / "trajectories.png", R=R)
    write_csv(MPI.COMM_SELF, outdir / "walking.csv", WALKING_TABLE, table)  # (only rank 0 is here)
    for row in table:
        print("{} {:<11} T = {:.4g}  pulses {} ({} forward)  mean step {:.3g} R  distance {:.3g} R  "
              "max pen {:.2g} h  N/W {:.4f}..{:.4f}  loop {:.0f}s".format(*row))
    print(f"wrote {outdir}/trajectories.png, walking.csv")
