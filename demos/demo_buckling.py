# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Curvature inversion buckles the sphere (SI of Miller, Stoop & Dunkel 2018)
#
# With a large A_I the rest curvature b̄ = (1 - A_I c) b̄₀ is inverted where the wave is
# (1 - A_I c ≤ -10 where c ≥ 11/A_I). The shell cannot follow smoothly and buckles into a
# pattern with a discrete symmetry around the wave axis; a tiny bump field (1e-4 R) breaks
# the mesh's near-symmetry so the instability can pick its mode. We measure
#
# * the pattern: angular Fourier modes of the radial displacement on the ring of the largest
#   non-axisymmetric deformation (dominant mode number m),
# * how much the wave changes: the arrival time at the equator and the antipode compared
#   with the same wave on a rigid sphere (run with the same chemistry, no shell).
#
#     python demos/demo_buckling.py
#     mpiexec -n 2 python demos/demo_buckling.py
#
# `SHELLWAVE_DEMO_QUICK=1`: coarse (used by the tests). Output in `results/demo_buckling/`.

# %%
import json
import os
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave import scenes, simulation
from shellwave.coupled_run import run_coupled
from shellwave.io import read_series
from shellwave.verify.arrival import angular_modes

# %% [markdown]
# ## Parameters

# %%
quick = os.environ.get("SHELLWAVE_DEMO_QUICK") == "1"
common = ["mesh.size=0.3", "time.dt=0.1"] if quick else ["mesh.size=0.1", "time.dt=0.025"]
outdir = Path("results/demo_buckling")
comm = MPI.COMM_WORLD

# %% [markdown]
# ## The buckling run and its rigid twin

# %%
scene = scenes.load("buckling", common + ["output.every=2" if quick else "output.every=4"])
out = run_coupled(scene, outdir / "buckling", overwrite=True, comm=comm)
rigid = {k: v for k, v in scene.as_dict().items() if k not in ("shell", "coupling")}
rigid["output"] = {"every": 1000, "fields": ["c"]}
rigid_out = simulation.run(scenes.from_dict(rigid), outdir / "rigid", overwrite=True, comm=comm)

# %% [markdown]
# ## Pattern and wave speed (rank 0)

# %%
if comm.rank == 0:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    X, times, U = read_series(out / "fields.h5", "u")
    r0 = np.linalg.norm(X, axis=1)
    theta = np.arccos(np.clip(X[:, 2] / r0, -1, 1))
    phi = np.arctan2(X[:, 1], X[:, 0])
    best = (0.0, None, None, None)
    for i, u in enumerate(U):
        ur = np.einsum("ij,ij->i", u, X / r0[:, None])         # radial displacement
        for th in np.linspace(0.15, 0.85, 15) * np.pi:           # rings of the reference sphere
            sel = np.abs(theta - th) < 0.5 * scene.mesh.size
            if sel.sum() < 24:
                continue
            c = angular_modes(phi[sel], ur[sel], mmax=12)
            if c[1:].max() > best[0]:
                best = (float(c[1:].max()), i, th, c)
    amp, i_best, th_best, c_best = best
    m_dom = int(np.argmax(c_best[1:]) + 1) if c_best is not None else -1

    def arrival_at(out_dir, name, angle):
        Xa, _, T = read_series(out_dir / "arrival.h5", name)
        ang = np.arccos(np.clip(Xa[:, 2] / np.linalg.norm(Xa, axis=1), -1, 1))
        sel = np.abs(ang - angle) < 0.5 * scene.mesh.size
        t = T[-1][sel, 0]
        return float(np.mean(t[t >= 0])) if np.any(t >= 0) else float("nan")

    rows = []
    for label, ang in (("equator", np.pi / 2), ("antipode region", 0.9 * np.pi)):
        tb, tr = arrival_at(out, "arrival_crossing", ang), arrival_at(rigid_out, "arrival_crossing", ang)
        rows.append((label, tb, tr, tb / tr - 1))
    s = json.loads((out / "summary.json").read_text())
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    if c_best is not None:
        ax[0].bar(np.arange(1, 13), c_best[1:])
        ax[0].set_title(f"radial displacement modes at θ={th_best / np.pi:.2f}π, t={times[i_best]:.2f}")
        ax[0].set_xlabel("azimuthal mode m")
        ur = np.einsum("ij,ij->i", U[i_best], X / r0[:, None])
        sel = np.abs(theta - th_best) < 0.5 * scene.mesh.size
        o = np.argsort(phi[sel])
        ax[1].plot(phi[sel][o], ur[sel][o], ".-")
        ax[1].set_xlabel("azimuth φ")
        ax[1].set_ylabel("u_r")
        ax[1].set_title(f"dominant m = {m_dom}")
    fig.tight_layout()
    fig.savefig(outdir / "buckling_modes.png", dpi=130)
    with open(outdir / "buckling.csv", "w") as fh:
        fh.write("quantity,value\n")
        fh.write(f"dominant_mode,{m_dom}\nmode_amplitude,{amp}\nring_theta,{th_best}\n")
        fh.write(f"time,{times[i_best] if i_best is not None else float('nan')}\n")
        fh.write(f"step_cuts,{s['shell']['step_cuts']}\n")
        for label, tb, tr, rel in rows:
            fh.write(f"arrival_{label.replace(' ', '_')}_coupled,{tb}\narrival_{label.replace(' ', '_')}_rigid,{tr}\n")
            fh.write(f"arrival_{label.replace(' ', '_')}_relative_change,{rel}\n")
    print(f"buckling: dominant azimuthal mode m = {m_dom} (|c_m| = {amp:.3g} R at θ = {th_best / np.pi:.2f}π, "
          f"t = {times[i_best]:.2f}); step cuts {s['shell']['step_cuts']}")
    for label, tb, tr, rel in rows:
        print(f"  arrival at the {label}: {tb:.4f} coupled vs {tr:.4f} rigid ({100 * rel:+.2f} %)")
    print(f"wrote {outdir}/buckling_modes.png, buckling.csv")
