# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Waves on faceted shells (Fig. 2 of Miller, Stoop & Dunkel 2018)
#
# A telegraph pulse on a cube and on a triangular prism (side L = 20h, A_C = 1, A_I = 0.3,
# coupled, deformation-sensitive), started at a face centre, an edge midpoint and a vertex.
# The wave first spreads radially, breaks symmetry at edges and vertices and refocuses on
# the opposite side with an imprint of the geometry. We compare the arrival time (peak of c)
# with the Eikonal time d_geo/γ of the undeformed polyhedron (exact geodesics by unfolding)
# and measure the angular Fourier modes of the arrival time on rings around the refocusing
# point (the antipode): the dominant mode is the symmetry the geometry imprints.
#
#     python demos/demo_faceted.py
#     mpiexec -n 2 python demos/demo_faceted.py
#
# `SHELLWAVE_DEMO_QUICK=1`: coarse, cube-vertex and prism-vertex only (used by the tests).
# Output in `results/demo_faceted/`: arrival-vs-geodesic PNG, modes PNG, errors.csv.

# %%
import json
import os
import types
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave.geometry import geodesics
from shellwave.geometry import polyhedra
from shellwave.config import scenes
from shellwave.driver.coupled import run_coupled
from shellwave.driver.io import read_static, write_csv
from shellwave.verify.arrival import refocusing_modes

# %% [markdown]
# ## Parameters

# %%
quick = os.environ.get("SHELLWAVE_DEMO_QUICK") == "1"
names = ["cube-vertex", "prism-vertex"] if quick else [f"{k}-{w}" for k in ("cube", "prism")
                                                        for w in ("face", "edge", "vertex")]
overrides = ["mesh.size=0.25", "chemistry.sigma=0.15", "time.dt=0.04", "output.every=100"] if quick else []
outdir = Path("results/demo_faceted")
comm = MPI.COMM_WORLD

# %% [markdown]
# ## Runs

# %%
runs = {}
for name in names:
    scene = scenes.load(name, overrides)
    runs[name] = (scene, run_coupled(scene, outdir / name, overwrite=True, comm=comm))

# %% [markdown]
# ## Arrival time against the Eikonal d/γ, and the refocusing modes (rank 0)
# The peak of an outgoing Gaussian leads d/γ by ≈ 0.3 σ/γ on a flat face (issue 2's exact
# relation), so the error figure reports the median offset in units of σ/γ and the spread
# around it; the coupling (contraction of the metric) shortens the paths further.

# %%
if comm.rank == 0:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, modes = [], {}
    fig, axes = plt.subplots(1, len(runs), figsize=(3.6 * len(runs), 3.6), squeeze=False)
    for ax, (name, (scene, out)) in zip(axes[0], runs.items()):
        X, T = read_static(out / "arrival.xdmf", "arrival_peak")  # NaN: never reached
        s = json.loads((out / "summary.json").read_text())
        p0 = np.asarray(s["chemistry"]["origin"], float)
        surf = types.SimpleNamespace(kind=scene.mesh.kind, params=s["mesh"]["params"])
        verts, faces = geodesics.polyhedron(surf)
        d = polyhedra.polyhedron_geodesic(verts, faces, p0, X)
        gamma, sigma = scene.chemistry.gamma, scene.chemistry.sigma
        ok = (T >= 0) & (d > 3 * sigma)
        off = (T[ok] - d[ok] / gamma) / (sigma / gamma)
        med = float(np.median(off))
        spread = float(np.percentile(np.abs(off - med), 95))
        m = refocusing_modes(surf, p0, X, {"peak": np.where(T >= 0, T, np.nan)}, d)
        ring = m["rings"][-1] if m["rings"] else None
        dom = ring["peak"]["dominant"] if ring else -1
        modes[name] = ring["peak"]["modes"] if ring else []
        rows.append([name, int(ok.sum()), med, spread, dom, ring["eikonal"]["dominant"] if ring else -1,
                     s["wall_time"]["total"]])
        ax.plot(d[ok] / gamma, T[ok], ".", ms=1.5)
        lim = [0, float(d.max() / gamma)]
        ax.plot(lim, lim, "k--", lw=1, label="Eikonal d/γ")
        ax.set_title(f"{name}\nmedian offset {med:.2f} σ/γ")
        ax.set_xlabel("d_geo/γ")
        ax.set_ylabel("arrival (peak)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(outdir / "arrival_vs_geodesic.png", dpi=130)

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for k, (name, mm) in enumerate(modes.items()):
        if mm:
            ax.bar(np.arange(1, len(mm) + 1) + 0.8 * k / len(modes) - 0.4, mm, width=0.8 / len(modes), label=name)
    ax.set_xlabel("angular mode m around the antipode")
    ax.set_ylabel("|c_m| of the arrival time")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(outdir / "refocusing_modes.png", dpi=130)

    write_csv(MPI.COMM_SELF, outdir / "errors.csv", ["scene", "nodes", "median_offset_sigma_over_gamma", "p95_spread",
                                                     "dominant_mode", "eikonal_dominant_mode", "wall_s"], rows)
    for r in rows:
        print(f"{r[0]}: arrival - d/γ median {r[2]:+.3f} σ/γ (95 % within ±{r[3]:.3f}); refocusing mode "
              f"{r[4]} (Eikonal: {r[5]}); wall {r[6]:.0f} s")
    print(f"wrote {outdir}/arrival_vs_geodesic.png, refocusing_modes.png, errors.csv")
