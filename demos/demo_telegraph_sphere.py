# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # A telegraph wave on a rigid sphere, checked against its exact solution
#
# A narrow Gaussian pulse leaves the north pole of the unit sphere with the outgoing
# velocity c_t = -γ ∂_s c, expands into a ring, crosses the equator and refocuses at the
# south pole at t = πR/γ. The axisymmetric solution is a Legendre series whose modes are
# damped oscillators (docs/model.md §4), so we can compare every node with the exact answer.
#
# Run it (serial or in parallel):
#
#     python demos/demo_telegraph_sphere.py
#     mpiexec -n 2 python demos/demo_telegraph_sphere.py
#
# `SHELLWAVE_DEMO_QUICK=1` makes it coarse (used by the tests). Output: a PNG of the
# profiles along a meridian and a CSV of the errors in `results/demo_telegraph_sphere/`.

# %%
import os
import time
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave.geometry import meshes
from shellwave.verify import references
from shellwave.solvers.chemistry import SurfaceChemistry
from shellwave.physics.reaction_diffusion import Telegraph, gaussian_pulse
from shellwave.driver.diagnostics import gather_nodal

# %% [markdown]
# ## Parameters

# %%
quick = os.environ.get("SHELLWAVE_DEMO_QUICK") == "1"
R, gamma, alpha, sigma = 1.0, 1.0, 0.001, 0.2
h = 0.3 if quick else 0.08        # mesh size
dt = 0.01 if quick else 0.0025    # Crank–Nicolson step
degree, order = 2, 2              # P2 field on curved P2 geometry
T = np.pi * R / gamma             # refocusing time
snapshots = [0.25 * T, 0.5 * T, 0.75 * T, T]
outdir = Path("results/demo_telegraph_sphere")
comm = MPI.COMM_WORLD

# %% [markdown]
# ## Surface, model and initial pulse
# The distance to the pole is R·θ; `gaussian_pulse` gives c(x,0) and the outgoing c_t(x,0).

# %%
surface = meshes.build("sphere", size=h, order=order, R=R, comm=comm)
theta = lambda x: np.arccos(np.clip(x[2] / np.linalg.norm(x, axis=0), -1, 1))  # noqa: E731
chem = SurfaceChemistry(surface.mesh, Telegraph(gamma=gamma, alpha=alpha), dt=dt, degree=degree, scheme="cn")
c0, v0 = gaussian_pulse(lambda x: R * theta(x), sigma=sigma, gamma=gamma)
chem.set_initial(c0, v0)
if comm.rank == 0:
    print(f"{surface.mesh.topology.index_map(2).size_global} triangles, {chem.num_dofs} dofs, {comm.size} rank(s)")

# %% [markdown]
# ## Time loop
# One LU factorisation serves the whole run (linear problem, fixed dt).

# %%
profiles = []
t0 = time.perf_counter()
k = 0
while k < len(snapshots):
    chem.step()
    if abs(chem.t - snapshots[k]) < 0.5 * dt:
        X, c = gather_nodal(chem.V, chem.c.x.array)
        th = theta(X.T)
        exact = references.telegraph_sphere(th, chem.t, R=R, gamma=gamma, alpha=alpha, sigma=sigma)
        err = float(np.max(np.abs(c - exact)))
        profiles.append((chem.t, th, c, err))
        if comm.rank == 0:
            print(f"t = {chem.t:.3f}: max nodal error {err:.2e}  ({time.perf_counter() - t0:.1f} s)")
        k += 1

# %% [markdown]
# ## Plot: FE nodes against the exact profile
# Nodes of all longitudes collapse onto one curve when the solution is axisymmetric.

# %%
if comm.rank == 0:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    fine = np.linspace(0, np.pi, 600)
    for t, th, c, err in profiles:
        line = ax.plot(fine, references.telegraph_sphere(fine, t, R=R, gamma=gamma, alpha=alpha, sigma=sigma),
                       lw=1, label=f"exact, t = {t:.2f}")
        ax.plot(th, c, ".", ms=2, color=line[0].get_color(), alpha=0.4)
    ax.set_xlabel("polar angle θ")
    ax.set_ylabel("c")
    ax.set_title("telegraph wave on the unit sphere: FE nodes (dots) vs Legendre series")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "profiles.png", dpi=120)
    with open(outdir / "errors.csv", "w") as fh:
        fh.write("t,max_nodal_error\n")
        for t, *_, err in profiles:
            fh.write(f"{t:.6f},{err:.6e}\n")
    print(f"wrote {outdir}/profiles.png and errors.csv")
