"""Does feedback make the walking sphere's waves faster? (Fig. 3: ~10 % higher frequency.)

    python benchmarks/walking_feedback.py [--t-end 300] [--size 3] [--runs DIR_SENSITIVE DIR_INSENSITIVE]

Runs walking-sphere and walking-sphere-insensitive (or reads finished runs) and reports per
mode the wave period T (summary.json "locomotion"; the default t_end passes the second
firing, ≈ 280) and the first pulse's speed in the
reference frame: a least-squares fit of the first 0.5-crossing time (arrival.h5) against the
polar distance R·θ from the origin, in distance windows that start past the initial pulse
(3σ = 15) and end where the front is at t ≈ 200 (≈ 40). The period is not a wave property
here: the origin re-fires at the period of the local FHN limit cycle (275.77 for the scene's
ν, κ, ε), which the metric cannot change.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from shellwave.io import read_series

WINDOWS = ((10.0, 20.0), (15.0, 25.0), (15.0, 30.0), (20.0, 30.0))


def polar_distance(X: np.ndarray, p0: np.ndarray) -> np.ndarray:
    """R·θ from the origin p0 on the sphere |x| = |p0|."""
    R = float(np.linalg.norm(p0))
    return R * np.arccos(np.clip((X @ p0) / (np.linalg.norm(X, axis=1) * R), -1.0, 1.0))


def fit_speed(d: np.ndarray, a: np.ndarray, lo: float, hi: float) -> dict | None:
    """Least-squares front speed from arrival times a at distances d in [lo, hi]."""
    m = np.isfinite(a) & (a >= 0) & (d >= lo) & (d <= hi)
    if m.sum() < 10:
        return None
    k, t0 = np.polyfit(d[m], a[m], 1)
    rms = float(np.sqrt(np.mean((a[m] - (k * d[m] + t0)) ** 2)))
    return {"window": [lo, hi], "nodes": int(m.sum()), "speed": 1.0 / k, "t0": t0, "rms": rms}


def front_speed(run: Path) -> dict:
    s = json.loads((run / "summary.json").read_text())
    p0 = np.asarray(s["chemistry"]["origin"], float)
    X, _, values = read_series(run / "arrival.h5", "arrival_crossing")
    a = values[-1].ravel()
    d = polar_distance(X, p0)
    ok = np.isfinite(a) & (a >= 0)
    loco = s.get("locomotion") or {}  # a rigid-sphere run (fhn-sphere) has none
    fits = [fit_speed(d, a, lo, hi) for lo, hi in WINDOWS]
    return {"period": loco.get("period"), "firings": loco.get("firing_times"),
            "reached": float(d[ok].max()) if ok.any() else 0.0, "fits": [f for f in fits if f]}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--t-end", type=float, default=300.0)
    p.add_argument("--size", type=float, default=3.0)
    p.add_argument("--out", default="results/bench-walking-feedback")
    p.add_argument("--runs", nargs="+", default=None, metavar="DIR",
                   help="finished runs: sensitive and insensitive, or any number for a speed table")
    a = p.parse_args()
    if a.runs is None:
        import shellwave  # noqa: F401
        from shellwave import scenes
        from shellwave.coupled_run import run_coupled

        runs = []
        for name in ("walking-sphere", "walking-sphere-insensitive"):
            sc = scenes.load(name, [f"time.t_end={a.t_end}", f"mesh.size={a.size}", "output.every=40"])
            runs.append(run_coupled(sc, Path(a.out) / name, overwrite=True))
    else:
        runs = [Path(r) for r in a.runs]
    res = {str(r): front_speed(r) for r in runs}
    if len(runs) != 2:  # e.g. a resolution study of rigid runs
        for r, v in res.items():
            print(r, " ".join(f"{f['window']}: {f['speed']:.4f} (rms {f['rms']:.2f})" for f in v["fits"]))
        return
    print(json.dumps(res, indent=1))
    (sens, ins) = res.values()
    for fs, fi in zip(sens["fits"], ins["fits"]):
        print(f"window {fs['window']}: speed sensitive {fs['speed']:.4f} (rms {fs['rms']:.2f}), insensitive "
              f"{fi['speed']:.4f} (rms {fi['rms']:.2f}): feedback {100 * (fs['speed'] / fi['speed'] - 1):+.2f} %")
    if sens["period"] and ins["period"]:
        print(f"period sensitive {sens['period']:.2f}, insensitive {ins['period']:.2f}: frequency "
              f"{100 * (ins['period'] / sens['period'] - 1):+.2f} % with feedback")


if __name__ == "__main__":
    main()
