# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Contraction waves on oocytes (Fig. 1 of Miller, Stoop & Dunkel 2018)
#
# A telegraph pulse leaves the north pole of a spherical shell (h/R = 0.05). Where c is
# high the rest metric contracts (A_C) and the rest curvature drops (A_I); a volume penalty
# μ_V = 24 Yh/R⁴ keeps the enclosed volume. The shell follows the wave quasi-statically and
# the wave runs on the deformed surface. We record the radius of mean curvature along a
# meridian (kymograph, Fig. 1c), the speed of the curvature peak, the deviation from
# rotational symmetry, the volume, and cross-section outlines.
#
#     python demos/demo_oocytes.py
#     mpiexec -n 2 python demos/demo_oocytes.py
#
# `SHELLWAVE_DEMO_QUICK=1`: coarse mesh and steps, starfish only (used by the tests).
# `SHELLWAVE_DEMO_SCENES=starfish` (or `ascidian`) runs one scene.
# Output in `results/demo_oocytes/`: kymograph PNG + CSV per scene, outlines PNG, speeds CSV.

# %%
import json
import os
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver.coupled import run_coupled
from shellwave.errors import SolverError
from shellwave.driver.io import read_series, write_csv

# %% [markdown]
# ## Parameters

# %%
quick = os.environ.get("SHELLWAVE_DEMO_QUICK") == "1"
names = os.environ.get("SHELLWAVE_DEMO_SCENES", "starfish" if quick else "starfish,ascidian").split(",")
if not set(names) <= {"starfish", "ascidian"}:
    raise SystemExit(f"SHELLWAVE_DEMO_SCENES={','.join(names)}: allowed a comma list of starfish, ascidian")
# quick: 0.9 of a crossing (on this coarse mesh the refocusing pulse shrinks below one
# element at the south pole and the shell solve fails there: DIVERGED_MAX_IT, measured)
overrides = (["mesh.size=0.3", "time.dt=0.1", "time.crossings=0.9", "output.every=2"] if quick
             else ["mesh.size=0.1", "time.dt=0.025", "output.every=4"])
fit_window = (0.25 * np.pi, 0.75 * np.pi)   # polar angles where the peak speed is fitted
outdir = Path("results/demo_oocytes")
comm = MPI.COMM_WORLD

# %% [markdown]
# ## Runs (the coupled driver; each writes fields.xdmf, kymograph.csv, shape.csv)

# %%
runs, failed = {}, {}
for name in names:
    scene = scenes.load(name, overrides)
    try:
        runs[name] = (scene, run_coupled(scene, outdir / name, overwrite=True, comm=comm))
    except SolverError as e:  # reported, not hidden: the other scene still runs
        failed[name] = str(e)
        if comm.rank == 0:
            print(f"{name}: stopped: {e}")
if not runs:
    raise SystemExit(f"no oocyte scene completed: {failed}")

# %% [markdown]
# ## Analysis (rank 0): peak of the radius of mean curvature along the meridian
# The kymograph rows are r_H per reference polar-angle bin. The wave flattens the shell
# (b̄ shrinks), so r_H peaks at the wave. Its position in the lab frame is the arc length
# along the deformed meridian profile; a straight-line fit away from the poles gives the
# speed and R².

# %%
def peak_track(kymo: np.ndarray, theta: np.ndarray, R: float):
    t, rH = kymo[:, 0], kymo[:, 1:]
    inner = (theta > 0.1 * np.pi) & (theta < 0.9 * np.pi)  # the pole bins are the initial pulse
    k = np.argmax(np.where(inner, rH, -np.inf), axis=1)
    return t, theta[k], rH[np.arange(len(t)), k]


def fit_speed(t, s):
    A = np.c_[t, np.ones_like(t)]
    coef, res, *_ = np.linalg.lstsq(A, s, rcond=None)
    pred = A @ coef
    r2 = 1 - np.sum((s - pred) ** 2) / max(np.sum((s - s.mean()) ** 2), 1e-300)
    return float(coef[0]), float(r2)


if comm.rank == 0:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    fig, axes = plt.subplots(1, len(runs), figsize=(5.5 * len(runs), 4), squeeze=False)
    for ax, (name, (scene, out)) in zip(axes[0], runs.items()):
        kymo = np.loadtxt(out / "kymograph.csv", delimiter=",", skiprows=1)
        nb = kymo.shape[1] - 1
        theta = (np.arange(nb) + 0.5) * np.pi / nb
        t, th_peak, r_peak = peak_track(kymo, theta, scene.length)
        s = json.loads((out / "summary.json").read_text())
        # a kymograph row is a meridian only while the shape is axisymmetric (the ascidian buckles
        # at t ≈ 1.2): the fits stop there
        lost = s["diagnostics"]["axisymmetry_lost"]
        t_sym = lost["t"] if lost else np.inf
        # the window in θ, before the refocusing (there the antipodal focus, not the front, is
        # the largest r_H: e.g. t = 3.1, θ = 0.63π at size 0.1)
        sel = (th_peak > fit_window[0]) & (th_peak < fit_window[1]) & (t < min(0.85 * t.max(), t_sym))
        speed, r2 = fit_speed(t[sel], scene.length * th_peak[sel]) if sel.sum() >= 3 else (float("nan"),) * 2
        near = (th_peak < fit_window[0]) & (t < min(0.5 * t.max(), t_sym))
        speed_near = fit_speed(t[near], scene.length * th_peak[near])[0] if near.sum() >= 3 else float("nan")
        rows.append([name, speed, r2, speed_near, scene.chemistry.gamma, s["diagnostics"]["volume_rel_error_max"],
                     s["diagnostics"]["rotational_asymmetry_max"], t_sym, s["wall_time"]["total"]])
        im = ax.pcolormesh(theta / np.pi, t, kymo[:, 1:], shading="auto", cmap="viridis",
                           vmin=np.percentile(kymo[:, 1:], 2), vmax=np.percentile(kymo[:, 1:], 98))
        ax.plot(th_peak / np.pi, t, "w.", ms=3, label="r_H peak")
        if np.isfinite(t_sym):
            ax.axhline(t_sym, color="r", ls="--", lw=1, label="axisymmetry lost")
        ax.set_xlabel("reference polar angle θ/π (from the wave origin)")
        ax.set_ylabel("t")
        ax.set_title(f"{name}: radius of mean curvature r_H/R")
        fig.colorbar(im, ax=ax)
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "kymographs.png", dpi=130)

    # cross-section outlines in the plane through the axis (|y| small), at a few times
    fig, axes = plt.subplots(1, len(runs), figsize=(4.5 * len(runs), 4.5), squeeze=False)
    for ax, (name, (scene, out)) in zip(axes[0], runs.items()):
        X, times, U = read_series(out / "fields.xdmf", "u")
        band = np.abs(X[:, 1]) < 0.6 * scene.mesh.size
        for i in np.linspace(0, len(times) - 1, 5).astype(int):
            x = X[band] + U[i][band]
            ang = np.arctan2(x[:, 0], x[:, 2])
            o = np.argsort(ang)
            ax.plot(x[o, 0], x[o, 2], "-", lw=1, label=f"t={times[i]:.2f}")
        ax.set_aspect("equal")
        ax.set_title(f"{name}: outline (x-z plane)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(outdir / "outlines.png", dpi=130)

    write_csv(MPI.COMM_SELF, outdir / "speeds.csv", ["scene", "peak_speed_mid", "fit_r2", "peak_speed_near_origin", "gamma",
                                                     "volume_rel_error_max", "rotational_asymmetry_max",
                                                     "axisymmetric_until", "wall_s"], rows)
    for r in rows:
        print(f"{r[0]}: r_H peak speed {r[1]:.4g} (R² {r[2]:.4f}) away from the poles, {r[3]:.4g} near the origin "
              f"(γ = {r[4]}); max |V/V̄ - 1| = {r[5]:.2e}; max asymmetry {r[6]:.2e}"
              + (f" (axisymmetric until t = {r[7]:.3g}; fits stop there)" if np.isfinite(r[7]) else "")
              + f"; wall {r[8]:.0f} s")
    print(f"wrote {outdir}/kymographs.png, outlines.png, speeds.csv")
