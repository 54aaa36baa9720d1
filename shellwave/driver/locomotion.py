"""Walking on the ground (Fig. 3): centroid trajectory, contact, wave period, net step per pulse.

``Tracker.record`` is called once per coupled step; its rows become locomotion.csv. The wave
period T is measured, not assumed: the firing times are the upward crossings of
``threshold`` by c at the origin node (linear interpolation between steps; the initial pulse
counts as a firing at t = 0). The walking direction is the direction the wave sweeps
along the ground: from the origin's foot point on the ground plane towards the reference
centroid's. The net displacement of pulse k is the centroid's displacement along it
between firings k and k + 1.

A period is only measured when it is resolved in time: firings fewer than ``MIN_STEPS`` time
steps apart (a coarse dt lets c at the origin hover about the threshold and cross it again
and again: a walking run at dt = 2 reported T = 9.997 from such re-firings) are named in the
summary's ``"warnings"`` (and logged), and so is a period of fewer than ``MIN_STEPS`` steps.
"""

from __future__ import annotations

import logging

import numpy as np
from mpi4py import MPI

from shellwave.driver import shape

log = logging.getLogger(__name__)

MIN_STEPS = 5  # time steps per firing interval below which a period is not resolved

HEADER = ["t", "cx", "cy", "cz", "distance", "normal_force_over_weight", "patch_area", "max_penetration",
          "stored_energy", "c_origin"]


class Tracker:
    def __init__(self, cs, p0, length: float, threshold: float, comm=MPI.COMM_WORLD):
        self.cs, self.comm, self.length, self.threshold = cs, comm, length, threshold
        g = cs.shell.opt.ground
        self.n = g.n
        p0 = np.asarray(p0, float)
        X, x = shape.owned_nodes(cs.shell.V, cs.shell.u)
        d = shape.centroid(X, comm) - p0
        d -= (d @ self.n) * self.n
        nd = np.linalg.norm(d)
        self.direction = d / nd if nd > 1e-12 * length else np.zeros(3)
        self.c_ref = shape.centroid(x, comm)  # distances from the settled state
        # the chemistry dof nearest to the origin (one owner rank)
        Xc = cs.chem.V.tabulate_dof_coordinates()[: cs.chem.V.dofmap.index_map.size_local]
        dist = np.linalg.norm(Xc - p0, axis=1)
        i = int(np.argmin(dist)) if len(dist) else -1
        best = comm.allreduce((float(dist[i]) if i >= 0 else np.inf, comm.rank), op=MPI.MINLOC)
        self._origin_dof = i if comm.rank == best[1] else None
        self.rows: list[list[float]] = []

    def c_origin(self) -> float:
        v = float(self.cs.chem.c.x.array[self._origin_dof]) if self._origin_dof is not None else 0.0
        return self.comm.allreduce(v, op=MPI.SUM)

    def record(self, t: float) -> list[float]:
        sh = self.cs.shell
        _, x = shape.owned_nodes(sh.V, sh.u)
        cen = shape.centroid(x, self.comm)
        st = sh.contact_state()
        row = [t, *cen.tolist(), float((cen - self.c_ref) @ self.direction) / self.length,
               st["normal_force"] / st["weight"], st["patch_area"], st["max_penetration"], sh.stored_energy(),
               self.c_origin()]
        self.rows.append(row)
        return row

    def summary(self) -> dict:
        r = np.asarray(self.rows)
        fire = firings(r[:, 0], r[:, 9], self.threshold) if len(r) else []
        T = period(fire)
        steps = pulse_steps(fire, r[:, 0], r[:, 4]) if len(r) else []
        after = r[r[:, 0] >= (fire[1] if len(fire) > 1 else 0.0)] if len(r) else r
        dt = float(np.median(np.diff(r[:, 0]))) if len(r) > 1 else None
        warnings = firing_warnings(fire, dt)
        if self.comm.rank == 0:
            for w in warnings:
                log.warning("warning: %s", w)
        return {
            "direction": self.direction.tolist(), "firing_times": fire, "period": T,
            "warnings": warnings,
            "period_note": "mean interval of firings after the first (the initial pulse is not paced)",
            "displacement_per_pulse_over_length": steps,
            "pulses": len(steps), "pulses_forward": int(sum(s > 0 for s in steps)),
            "distance_final_over_length": float(r[-1, 4]) if len(r) else None,
            "speed_length_per_period": (float(np.mean(steps)) if steps else None),
            "normal_force_over_weight_range": [float(after[:, 5].min()), float(after[:, 5].max())] if len(after) else None,
            "max_penetration_over_h": float(r[:, 7].max() / self.cs.shell.material.h) if len(r) else None,
            "patch_area_range": [float(r[:, 6].min()), float(r[:, 6].max())] if len(r) else None,
            "stored_energy_range": [float(r[:, 8].min()), float(r[:, 8].max())] if len(r) else None,
        }



def firings(t: np.ndarray, c: np.ndarray, threshold: float) -> list[float]:
    """Upward crossings of ``threshold`` (linear interpolation); t[0] if c starts above it."""
    out = [float(t[0])] if len(c) and c[0] >= threshold else []
    up = np.nonzero((c[:-1] < threshold) & (c[1:] >= threshold))[0]
    for i in up:
        out.append(float(t[i] + (threshold - c[i]) / (c[i + 1] - c[i]) * (t[i + 1] - t[i])))
    return out


def period(fire: list[float]) -> float | None:
    """Mean firing interval, leaving out the first interval (the initial pulse is imposed,
    not paced) when there are enough firings."""
    if len(fire) >= 3:
        return float(np.mean(np.diff(fire[1:])))
    return float(fire[1] - fire[0]) if len(fire) == 2 else None


def firing_warnings(fire: list[float], dt: float | None, min_steps: int = MIN_STEPS) -> list[str]:
    """What makes the period of the firing times ``fire`` untrustworthy at time step ``dt``:
    intervals of fewer than ``min_steps`` steps (re-firing while c hovers about the threshold,
    not a paced pulse; a mean period of fewer than ``min_steps`` steps always has some)."""
    if not dt or dt <= 0 or len(fire) < 2:
        return []
    gaps = np.diff(fire)
    close = gaps < min_steps * dt
    if not close.any():
        return []
    i = int(np.argmin(gaps))
    T = period(fire)
    return [f"period not resolved: {int(close.sum())} of {len(gaps)} firing intervals are under {min_steps} "
            f"steps of dt = {dt:.4g} (shortest {gaps[i]:.4g} at t = {fire[i]:.4g}; measured T = {T:.4g}): "
            "re-firing about the threshold, not paced pulses (reduce time.dt)"]


def pulse_steps(fire: list[float], t: np.ndarray, distance: np.ndarray) -> list[float]:
    """Distance walked between consecutive firings."""
    return [float(np.interp(b, t, distance) - np.interp(a, t, distance)) for a, b in zip(fire[:-1], fire[1:])]


WALKING_TABLE = ["shape", "mode", "period", "pulses", "pulses_forward", "mean_step_R", "distance_R",
                 "max_penetration_over_h", "N_over_W_min", "N_over_W_max", "loop_wall_s", "period_resolved"]


def run_firing_warnings(out, summary: dict) -> list[str]:
    """``firing_warnings`` of a finished walking run, from its locomotion.csv (all rows of a resumed
    run): the firings of c at the origin and the run's time step."""
    from pathlib import Path
    data = np.genfromtxt(Path(out) / "locomotion.csv", delimiter=",", names=True)
    data = np.atleast_1d(data)
    if len(data) < 2:
        return []
    ch = summary["scene"]["chemistry"]
    fire = firings(data["t"], data["c_origin"], ch["threshold"] * ch.get("C0", 1.0))
    return firing_warnings(fire, float(np.median(np.diff(data["t"]))))


def walking_figure(runs: dict, png, R: float = 25.0, warnings: list | None = None) -> list[list]:
    """Fig. 3a from finished runs: distance/R against t/T per shape, both modes on one axis,
    with the contact patch area and the max penetration/h below it.

    ``runs`` maps (shape, mode) to a run folder (a resumed run: its last summary), mode one of
    "sensitive", "insensitive" and "conservative" (sensitive with coupling.wave_form =
    "conservative"); each run's t is scaled by its own T; returns the
    rows of WALKING_TABLE (rank 0 only: reads files, writes ``png``). A run whose period is not
    resolved (``firing_warnings``: firings under MIN_STEPS steps apart) is marked in its legend
    and the figure's title, has period_resolved = 0, and its warnings are appended to
    ``warnings`` (prefixed with its shape and mode)."""
    from pathlib import Path

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from shellwave.driver.io import read_summary

    shapes = list(dict.fromkeys(s for s, _ in runs))
    fig, axes = plt.subplots(3, len(shapes), figsize=(5.5 * len(shapes), 8.5), squeeze=False, sharex="col",
                             gridspec_kw={"height_ratios": [2, 1, 1]})
    table = []
    found = [] if warnings is None else warnings
    n_before = len(found)
    for col, shp in enumerate(shapes):
        ax, ax_patch, ax_pen = axes[:, col]
        column = []
        for mode, style in (("sensitive", "-"), ("insensitive", "--"), ("conservative", ":")):
            if (shp, mode) not in runs:
                continue
            out = Path(runs[(shp, mode)])
            s = read_summary(out)
            bad = run_firing_warnings(out, s)
            found.extend(f"{shp} {mode}: {w}" for w in bad)
            column.append((mode, style, out, s, bad))
        # t / T where every run of the column has a resolved period, else t in R/γ for all
        by_period = all(s["locomotion"]["period"] and not bad for *_, s, bad in column)
        for mode, style, out, s, bad in column:
            loco = s["locomotion"]
            data = np.genfromtxt(out / "locomotion.csv", delimiter=",", names=True)
            ell = s["scene"]["mesh"].get("R") or s["scene"]["mesh"].get("a")
            h = s["scene"]["shell"]["h"]
            T = loco["period"] or float("nan")
            x = data["t"] / T if by_period else data["t"] * s["scene"]["chemistry"]["gamma"] / R
            dist_R = data["distance"] * ell / R
            ax.plot(x, dist_R, style, label=f"{mode} (T = {T:.4g}{', not resolved' if bad else ''})")
            ax_patch.plot(x, data["patch_area"] / R**2, style, lw=0.8, label=mode)
            ax_pen.plot(x, data["max_penetration"] / h, style, lw=0.8, label=mode)
            steps = [v * ell / R for v in loco["displacement_per_pulse_over_length"]]
            table.append([shp, mode, T, len(steps), loco["pulses_forward"],
                          float(np.mean(steps)) if steps else float("nan"), float(dist_R[-1]),
                          loco["max_penetration_over_h"], *loco["normal_force_over_weight_range"],
                          s["wall_time"]["loop"], 0.0 if bad else 1.0])
        ax.set_ylabel("distance along the wave / R")
        ax.set_title(f"walking {shp}")
        ax.legend()
        ax_patch.set_ylabel("contact patch area / R²")
        ax_patch.set_yscale("log")
        ax_pen.set_ylabel("max penetration / h")
        ax_pen.set_xlabel("t / T" if by_period else "t / (R/γ)  (no resolved period)")
    if len(found) > n_before:
        fig.suptitle("warning: a period is not resolved\n(firings < %d steps apart, see the legend)"
                     % MIN_STEPS, color="C3", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=130)
    plt.close(fig)
    return table
