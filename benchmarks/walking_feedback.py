"""Does feedback make the walking sphere's waves faster? (Fig. 3: ~10 % higher frequency.)

    python benchmarks/walking_feedback.py [--t-end 300] [--size 3] [--runs DIR_SENSITIVE DIR_INSENSITIVE]

Runs walking-sphere and walking-sphere-insensitive (or reads finished runs) and reports per
mode the wave period T (summary.json "locomotion"; the default t_end passes the second
firing, ≈ 280) and the first pulse's speed in the
reference frame: a least-squares fit of the first 0.5-crossing time (arrival.xdmf) against the
polar distance R·θ from the origin, in distance windows that start past the initial pulse
(3σ = 15) and end where the front is at t ≈ 200 (≈ 40); and the median local speed 1/|∇a|
in the same windows, in the reference metric and in the metric the front crossed (the
deformed surface when the front passed), which separates the stretch of the surface from a
change of the pulse itself. The period is not a wave property
here: the origin re-fires at the period of the local FHN limit cycle (275.77 for the scene's
ν, κ, ε), which the metric cannot change.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from shellwave.driver.io import field_names, linear_triangles, read_mesh, read_series, read_static, read_summary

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


def local_speeds(run: Path, X: np.ndarray, a: np.ndarray, d: np.ndarray) -> dict:
    """Median local front speed 1/|∇a| per distance window, with the gradient of the arrival
    time a taken per sub-triangle in the reference metric and, where the run wrote u, in the
    metric the front crossed: the deformed triangle at the time the front passed it (u
    interpolated between outputs at the mean arrival of its nodes)."""
    T = read_mesh(run / "arrival.xdmf")[1]
    if T.shape[1] != 6:
        return {}
    # each P2 triangle as its 4 sub-triangles, so that the local gradient sees the P2 nodes
    tris = linear_triangles(T)
    x = {"reference": X[tris]}
    if (run / "fields.xdmf").is_file() and "u" in field_names(run / "fields.xdmf"):
        _, times, U = read_series(run / "fields.xdmf", "u")
        times, U = np.asarray(times), np.stack(U)
        te = np.clip(a[tris].mean(axis=1), times[0], times[-1])
        k = np.clip(np.searchsorted(times, te) - 1, 0, len(times) - 2)
        w = ((te - times[k]) / (times[k + 1] - times[k]))[:, None, None]
        rows = np.arange(len(k))[:, None]
        x["at passage"] = X[tris] + (1 - w) * U[k][rows, tris] + w * U[k + 1][rows, tris]
    ok = (a[tris] > 0).all(axis=1)
    dt = d[tris].mean(axis=1)
    out = {}
    for name, xt in x.items():
        E = np.stack([xt[:, 1] - xt[:, 0], xt[:, 2] - xt[:, 0]], axis=2)
        da = np.stack([a[tris[:, 1]] - a[tris[:, 0]], a[tris[:, 2]] - a[tris[:, 0]]], axis=1)
        c = np.linalg.solve(np.einsum("nki,nkj->nij", E, E), da[..., None])[..., 0]
        with np.errstate(divide="ignore"):
            v = 1.0 / np.linalg.norm(np.einsum("nki,ni->nk", E, c), axis=1)
        out[name] = [float(np.median(v[ok & (dt >= lo) & (dt <= hi)])) for lo, hi in WINDOWS]
    return out


def front_speed(run: Path) -> dict:
    s = read_summary(run)  # a resumed run: the whole run's firings and period
    p0 = np.asarray(s["chemistry"]["origin"], float)
    X, a = read_static(run / "arrival.xdmf", "arrival_crossing")  # NaN: never reached
    d = polar_distance(X, p0)
    ok = np.isfinite(a) & (a >= 0)
    loco = s.get("locomotion") or {}  # a rigid-sphere run (fhn-sphere) has none
    fits = [fit_speed(d, a, lo, hi) for lo, hi in WINDOWS]
    return {"period": loco.get("period"), "firings": loco.get("firing_times"),
            "reached": float(d[ok].max()) if ok.any() else 0.0, "fits": [f for f in fits if f],
            "local": local_speeds(run, X, a, d)}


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
        from shellwave.config import scenes
        from shellwave.driver.coupled import run_coupled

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
            for metric, med in v["local"].items():
                print(f"  local 1/|grad a|, {metric} metric:", " ".join(f"{list(w)}: {m:.4f}" for w, m in zip(WINDOWS, med)))
        return
    print(json.dumps(res, indent=1))
    (sens, ins) = res.values()
    for fs, fi in zip(sens["fits"], ins["fits"]):
        print(f"window {fs['window']}: speed sensitive {fs['speed']:.4f} (rms {fs['rms']:.2f}), insensitive "
              f"{fi['speed']:.4f} (rms {fi['rms']:.2f}): feedback {100 * (fs['speed'] / fi['speed'] - 1):+.2f} %")
    # the insensitive pulse runs in the reference metric: that is its own speed
    sl, il = sens["local"], ins["local"]
    if "reference" in sl and "reference" in il:
        for i, w in enumerate(WINDOWS):
            line = (f"window {list(w)}: median local speed, insensitive {il['reference'][i]:.4f}; sensitive "
                    f"{sl['reference'][i]:.4f} in the reference metric ({100 * (sl['reference'][i] / il['reference'][i] - 1):+.2f} %)")
            if "at passage" in sl:
                line += (f", {sl['at passage'][i]:.4f} in the metric it crossed "
                         f"({100 * (sl['at passage'][i] / il['reference'][i] - 1):+.2f} %)")
            print(line)
    if sens["period"] and ins["period"]:
        print(f"period sensitive {sens['period']:.2f}, insensitive {ins['period']:.2f}: frequency "
              f"{100 * (ins['period'] / sens['period'] - 1):+.2f} % with feedback")


if __name__ == "__main__":
    main()
