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
# With a large A_I the rest curvature b̄ = (1 - A_I c) b̄₀ is inverted where the wave is:
# A_I = 40 gives 1 - A_I c ≤ -10 on the travelling ring (c ≈ 0.3–0.45 there). The ring
# cannot take that curvature without stretching and buckles into a pattern with a discrete
# symmetry around the wave axis; a tiny bump field (1e-4 R) breaks the mesh's
# near-symmetry so the instability can pick its mode. We measure
#
# * the pattern: at each output, the azimuthal Fourier modes of the radial displacement on
#   rings of the reference sphere; the ring with the largest non-axisymmetric amplitude
#   gives the dominant mode number m (and the buckle wavelength 2πR sin θ / m),
# * how much the wave changes: the arrival time at the equator and the antipode compared
#   with the same wave on a rigid sphere (run with the same chemistry, no shell).
#
#     python demos/demo_buckling.py
#     mpiexec -n 2 python demos/demo_buckling.py
#
# `SHELLWAVE_DEMO_QUICK=1`: coarse and only to t = 1.6, past the equator (used by the tests).
# Output in `results/demo_buckling/`.

# %%
import json
import os
from pathlib import Path

import numpy as np

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver import dispatch, shape
from shellwave.driver.coupled import run_coupled
from shellwave.driver.io import read_series, read_static

# %% [markdown]
# ## Parameters

# %%
quick = os.environ.get("SHELLWAVE_DEMO_QUICK") == "1"
# quick: the pattern forms before t = 1.6; the refocusing at the antipode needs relaxations
common = ["mesh.size=0.3", "time.dt=0.1", "time.crossings=0", "time.t_end=1.6"] if quick else []
# else the scene's: size 0.15, dt 0.04, one crossing
outdir = Path("results/demo_buckling")
comm = MPI.COMM_WORLD

# %% [markdown]
# ## The buckling run and its rigid twin

# %%
scene = scenes.load("buckling", common + ["output.every=2" if quick else "output.every=4"])
out = run_coupled(scene, outdir / "buckling", overwrite=True, comm=comm)
rigid = {k: v for k, v in scene.as_dict().items() if k not in ("shell", "coupling")}
rigid["output"] = {"every": 1000, "fields": ["c"]}
rigid_out = dispatch.run(scenes.from_dict(rigid), outdir / "rigid", overwrite=True, comm=comm)

# %% [markdown]
# ## Pattern and wave speed (rank 0)
# A mode counts as the pattern where it stands out: at least 10× the bump field, twice the
# next mode on its ring, and a wavelength of at least two elements (shorter is mesh noise).

# %%
if comm.rank == 0:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = json.loads((out / "summary.json").read_text())
    p0 = np.asarray(s["chemistry"]["origin"], float)
    X, times, U = read_series(out / "fields.xdmf", "u")
    rows = []   # per output: t, ring θ, dominant m, |c_m|, next |c|, wavelength
    for t, u in zip(times, U):
        rings = shape.azimuthal_pattern(X, X + u, p0, width=0.5 * scene.mesh.size)
        ring = max(rings, key=lambda r: r["modes"][1:].max())
        c = ring["modes"][1:]
        m = ring["dominant"]
        rows.append([t, ring["theta"], m, c[m - 1], np.sort(c)[-2], 2 * np.pi * np.sin(ring["theta"]) / m])
    rows = np.array(rows)
    bump = scene.shell.perturbation
    clear = (rows[:, 3] >= 10 * bump) & (rows[:, 3] >= 2 * rows[:, 4]) & (rows[:, 5] >= 2 * scene.mesh.size)
    # the pattern where the ring is longest: the clear output nearest the equator
    k_best = int(np.argmin(np.where(clear, np.abs(rows[:, 1] - np.pi / 2), np.inf))) if clear.any() \
        else int(np.argmax(rows[:, 3]))

    def arrival_at(out_dir, name, angle):
        Xa, T = read_static(out_dir / "arrival.xdmf", name)  # NaN: never reached
        ang = np.arccos(np.clip(Xa[:, 2] / np.linalg.norm(Xa, axis=1), -1, 1))
        sel = np.abs(ang - angle) < 0.5 * scene.mesh.size
        t = T[sel]
        return float(np.mean(t[t >= 0])) if np.any(t >= 0) else float("nan")

    arrivals = []
    for label, ang in (("equator", np.pi / 2), ("antipode region", 0.9 * np.pi)):
        tb, tr = arrival_at(out, "arrival_crossing", ang), arrival_at(rigid_out, "arrival_crossing", ang)
        arrivals.append((label, tb, tr, tb / tr - 1))

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    ax[0].plot(rows[~clear, 0], rows[~clear, 2], ".", color="0.7", label="no clear mode")
    sc = ax[0].scatter(rows[clear, 0], rows[clear, 2], c=np.log10(rows[clear, 3]), s=40, cmap="viridis",
                       label="clear mode")
    fig.colorbar(sc, ax=ax[0], label="log10 |c_m| / R")
    ax[0].set_xlabel("t")
    ax[0].set_ylabel("dominant azimuthal mode m")
    ax[0].set_title("buckling pattern on the ring of largest |c_m|")
    ax[0].legend(fontsize=8)
    ax[1].plot(rows[:, 0], rows[:, 1] / np.pi, "b.-", label="ring θ/π")
    ax[1].plot(rows[clear, 0], rows[clear, 5], "ro", label="wavelength 2π sin θ/m (R), clear modes")
    ax[1].set_xlabel("t")
    ax[1].legend()
    t_b, th_b = rows[k_best, 0], rows[k_best, 1]
    theta, phi, ur = shape.polar_radial_displacement(X, X + U[times.index(t_b)], p0)
    sel = np.abs(theta - th_b) < 0.5 * scene.mesh.size
    phi = phi[sel]
    # the axisymmetric part varies across the band: remove its linear trend in θ
    dth = theta[sel] - th_b
    trend = np.polyval(np.polyfit(dth, ur[sel], 1), dth)
    o = np.argsort(phi)
    ax[2].plot(phi[o], (ur[sel] - trend)[o], ".", ms=3, label="nodes of the ring")
    m_b = int(rows[k_best, 2])
    A = np.column_stack([np.cos(m_b * phi), np.sin(m_b * phi)])
    coef = np.linalg.lstsq(A, ur[sel] - trend, rcond=None)[0]
    fine = np.linspace(-np.pi, np.pi, 400)
    ax[2].plot(fine, coef[0] * np.cos(m_b * fine) + coef[1] * np.sin(m_b * fine), "r-", label=f"mode m = {m_b}")
    ax[2].legend(fontsize=8)
    ax[2].set_xlabel("azimuth φ")
    ax[2].set_ylabel("u_r − axisymmetric part (R)")
    ax[2].set_title(f"t = {t_b:.2f}, ring θ = {th_b / np.pi:.2f}π: m = {int(rows[k_best, 2])}")
    fig.tight_layout()
    fig.savefig(outdir / "buckling_modes.png", dpi=130)
    np.savetxt(outdir / "buckling_pattern.csv", np.column_stack([rows, clear]), delimiter=",",
               header="t,ring_theta,dominant_m,amplitude,next_amplitude,wavelength,clear", comments="", fmt="%.6g")
    with open(outdir / "buckling.csv", "w") as fh:
        fh.write("quantity,value\n")
        fh.write(f"dominant_mode,{int(rows[k_best, 2])}\nmode_amplitude,{rows[k_best, 3]}\n")
        fh.write(f"ring_theta,{th_b}\ntime,{t_b}\nclear_outputs,{int(clear.sum())}\n")
        fh.write(f"step_cuts,{s['shell']['step_cuts']}\nrelaxations,{s['shell']['relaxations']}\n")
        for label, tb, tr, rel in arrivals:
            key = label.replace(" ", "_")
            fh.write(f"arrival_{key}_coupled,{tb}\narrival_{key}_rigid,{tr}\narrival_{key}_relative_change,{rel}\n")
    seq = " ".join(f"{int(m)}@{t:.2f}" for t, m in zip(rows[clear, 0], rows[clear, 2]))
    print(f"buckling: {int(clear.sum())} of {len(rows)} outputs show a clear azimuthal mode; nearest the equator: m = "
          f"{int(rows[k_best, 2])} (|c_m| = {rows[k_best, 3]:.3g} R at θ = {th_b / np.pi:.2f}π, t = {t_b:.2f}); "
          f"step cuts {s['shell']['step_cuts']}, relaxations {s['shell']['relaxations']}")
    print(f"  clear modes m@t: {seq or 'none'}")
    for label, tb, tr, rel in arrivals:
        if np.isnan(tb + tr):
            print(f"  arrival at the {label}: not reached by t = {times[-1]:.2f}")
        else:
            print(f"  arrival at the {label}: {tb:.4f} coupled vs {tr:.4f} rigid ({100 * rel:+.2f} %)")
    print(f"wrote {outdir}/buckling_modes.png, buckling_pattern.csv, buckling.csv")
