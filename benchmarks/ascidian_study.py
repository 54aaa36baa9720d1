"""The ascidian (Fig. 1a) over what the paper leaves free: does the crossing stay rotationally
symmetric, with c > 0, to the far pole?

    python benchmarks/ascidian_study.py [--jobs 2] [--keep results/ascidian-study] [--only NAME ...]

Runs the `ascidian` scene once per variant below (one key changed from the scene's default, or
none), serially per run, ``--jobs`` runs at a time, and reads from each run: how it ended
(finished, or the solver's stop and its time), the largest deviation from rotational symmetry
(shape.csv) and when it passed shape.ASYMMETRY_LIMIT, the lowest c on the shell over the
output times (fields.xdmf) and whether and when the wave reached the far pole (arrival.xdmf,
first crossing of the threshold at the node nearest the antipode). The table goes to
docs/fig1-oocytes.md.
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

VARIANTS = {
    "default (h/R 0.05, μ_V 24, σ 0.2, outgoing, material)": [],
    "h/R = 0.1": ["shell.h=0.1"],
    "h/R = 0.2": ["shell.h=0.2"],
    "μ_V = 6": ["shell.mu_V=6.0"],
    "μ_V = 96": ["shell.mu_V=96.0"],
    "σ = 0.1": ["chemistry.sigma=0.1"],
    "σ = 0.3": ["chemistry.sigma=0.3"],
    "initial rate literal": ["chemistry.initial_rate=literal"],
    "initial rate rest": ["chemistry.initial_rate=rest"],
    "conservative wave form": ["coupling.wave_form=conservative"],
    "insensitive (reference)": ["coupling.mode=insensitive"],
}


def run(name: str, sets: list[str], top: Path, extra: list[str]) -> dict:
    out = top / "".join(ch if ch.isalnum() else "-" for ch in name)[:40]
    cmd = [str(Path(sys.executable).parent / "shellwave"), "-q", "run", "ascidian", "--out", str(out), "--overwrite"]
    for s in sets + extra:
        cmd += ["--set", s]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    return {"name": name, "sets": sets, "rc": p.returncode, "wall": time.perf_counter() - t, "out": out,
            "stderr": p.stderr.strip().splitlines()[-1:] if p.returncode else []}


def analyse(r: dict) -> dict:
    import numpy as np

    from shellwave.driver.series import read_series, read_static
    out = r["out"]
    s = json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else {}
    d = s.get("diagnostics", {})
    res = {"t_final": s.get("t_final"), "t_end": s.get("t_end"), "asym_max": d.get("rotational_asymmetry_max"),
           "asym_lost": d.get("axisymmetry_lost")}
    if (out / "fields.xdmf").is_file():
        X, times, c = read_series(out / "fields.xdmf", "c")
        k = int(np.argmin(c.min(axis=1)))
        res["c_min"], res["c_min_t"] = float(c.min()), float(times[k])
        south = int(np.argmin(X[:, 2]))
        res["c_far_max"] = float(c[:, south].max())
    if (out / "arrival.xdmf").is_file():
        X, a = read_static(out / "arrival.xdmf", "arrival_crossing")
        res["far_arrival"] = float(a[int(np.argmin(X[:, 2]))])
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--keep", help="keep the runs in this folder")
    ap.add_argument("--only", nargs="+", help="variants whose name starts with one of these")
    ap.add_argument("--set", action="append", default=[], help="a further override for every run")
    a = ap.parse_args()
    top = Path(a.keep or tempfile.mkdtemp(prefix="ascidian-study-"))
    todo = {k: v for k, v in VARIANTS.items() if not a.only or any(k.startswith(o) for o in a.only)}
    with ThreadPoolExecutor(a.jobs) as pool:
        runs = list(pool.map(lambda kv: run(kv[0], kv[1], top, a.set), todo.items()))
    print(f"| variant | --set | ended | max asymmetry (lost at t) | min c (at t) | far pole: first arrival, max c | wall (s) |"
          f"  (ascidian{', ' + ' '.join(a.set) if a.set else ''}; runs in {top})")
    print("|---|---|---|---|---|---|---|")
    for r in runs:
        x = analyse(r)
        ended = "finished" if r["rc"] == 0 else f"stopped at t = {x['t_final']:.3g} (exit {r['rc']})" if x.get("t_final") else f"exit {r['rc']}"
        lost = f" ({x['asym_lost']['t']:.3g})" if isinstance(x.get("asym_lost"), dict) and "t" in x["asym_lost"] else \
            (f" ({x['asym_lost']:.3g})" if isinstance(x.get("asym_lost"), (int, float)) else "")
        asym = f"{x['asym_max']:.3g}{lost}" if x.get("asym_max") is not None else "—"
        cmin = f"{x['c_min']:.3g} ({x['c_min_t']:.3g})" if "c_min" in x else "—"
        far = x.get("far_arrival")
        fars = ("not reached" if far is None or far != far else f"t = {far:.3g}") + (f", {x['c_far_max']:.3g}" if "c_far_max" in x else "")
        print(f"| {r['name']} | {' '.join(r['sets']) or '—'} | {ended} | {asym} | {cmin} | {fars} | {r['wall']:.0f} |", flush=True)
        if r["stderr"]:
            print(f"|  | | {r['stderr'][0][:150]} | | | | |")


if __name__ == "__main__":
    main()
