"""The ascidian (Fig. 1a) over what the paper leaves free: does the crossing stay rotationally
symmetric, with c > 0, to the far pole?

    python benchmarks/ascidian_study.py [--jobs 2] [--keep results/ascidian-study] [--only NAME ...]

Runs the `ascidian` scene once per variant below (one key changed from the scene's default, or
none), serially per run, ``--jobs`` runs at a time, and reads from each run: how it ended
(finished, or the solver's stop and its time), the largest deviation from rotational symmetry
(shape.csv) and when it passed shape.ASYMMETRY_LIMIT, the lowest c on the shell over the
output times (fields.xdmf) and whether and when the wave reached the far pole (arrival.xdmf,
first crossing of the threshold at the node nearest the antipode). With ``--keep`` a variant
run before is read again, not rerun (an interrupted study continues). The table goes to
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
    "initial rate literal": ["chemistry.initial_rate=literal"],
    "initial rate rest": ["chemistry.initial_rate=rest"],
    "h/R = 0.1": ["shell.h=0.1"],
    "h/R = 0.2": ["shell.h=0.2"],
    "conservative wave form": ["coupling.wave_form=conservative"],
    "μ_V = 6": ["shell.mu_V=6.0"],
    "μ_V = 96": ["shell.mu_V=96.0"],
    "σ = 0.1": ["chemistry.sigma=0.1"],
    "σ = 0.3": ["chemistry.sigma=0.3"],
    "insensitive (reference)": ["coupling.mode=insensitive"],
}


def run(name: str, sets: list[str], top: Path, extra: list[str]) -> dict:
    out = top / "".join(ch if ch.isalnum() else "-" for ch in name)[:40]
    done = out / "study.json"
    if done.is_file():  # a run of an earlier invocation with --keep: read, not run again
        return {**json.loads(done.read_text()), "out": out}
    cmd = [str(Path(sys.executable).parent / "shellwave"), "-q", "run", "ascidian", "--out", str(out), "--overwrite"]
    for s in sets + extra:
        cmd += ["--set", s]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    r = {"name": name, "sets": sets, "rc": p.returncode, "wall": time.perf_counter() - t,
         "stderr": p.stderr.strip().splitlines()[-1:] if p.returncode else []}
    done.write_text(json.dumps(r))
    return {**r, "out": out}


def analyse(r: dict) -> dict:
    import numpy as np

    from shellwave.driver.series import read_series, read_static
    out = r["out"]
    s = json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else {}
    d = s.get("diagnostics", {})
    res = {"t_final": s.get("t_final"), "t_end": s.get("t_end"), "asym_max": d.get("rotational_asymmetry_max"),
           "asym_lost": d.get("axisymmetry_lost"), "area_ratio": s.get("shell", {}).get("min_area_ratio")}
    if (out / "shape.csv").is_file():
        rows = np.loadtxt(out / "shape.csv", delimiter=",", skiprows=1, ndmin=2)
        res["total_c_end"] = float(rows[-1, 1])
    if (out / "fields.xdmf").is_file():
        X, times, c = read_series(out / "fields.xdmf", "c")
        c = np.array(c)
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
    ap.add_argument("--report", action="store_true", help="tabulate the finished runs in --keep, run nothing")
    a = ap.parse_args()
    top = Path(a.keep or tempfile.mkdtemp(prefix="ascidian-study-"))
    todo = {k: v for k, v in VARIANTS.items() if not a.only or any(k.startswith(o) for o in a.only)}
    if a.report:
        runs = [{**json.loads((d / "study.json").read_text()), "out": d}
                for d in sorted(top.iterdir(), key=lambda d: d.stat().st_mtime) if (d / "study.json").is_file()]
    else:
        with ThreadPoolExecutor(a.jobs) as pool:
            runs = list(pool.map(lambda kv: run(kv[0], kv[1], top, a.set), todo.items()))
    print(f"| variant | --set | ended | max asymmetry (lost at t) | min c (at t) | ∫c dA at the end | smallest area ratio | far pole: first arrival, max c | wall (s) |"
          f"  (ascidian{', ' + ' '.join(a.set) if a.set else ''}; runs in {top})")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in runs:
        x = analyse(r)
        ended = "finished" if r["rc"] == 0 else f"stopped at t = {x['t_final']:.3g} (exit {r['rc']})" if x.get("t_final") else f"exit {r['rc']}"
        lost = f" ({x['asym_lost']['t']:.3g})" if isinstance(x.get("asym_lost"), dict) and "t" in x["asym_lost"] else \
            (f" ({x['asym_lost']:.3g})" if isinstance(x.get("asym_lost"), (int, float)) else "")
        asym = f"{x['asym_max']:.3g}{lost}" if x.get("asym_max") is not None else "—"
        cmin = f"{x['c_min']:.3g} ({x['c_min_t']:.3g})" if "c_min" in x else "—"
        far = x.get("far_arrival")
        fars = ("not reached" if far is None or far != far else f"t = {far:.3g}") + (f", {x['c_far_max']:.3g}" if "c_far_max" in x else "")
        tc = f"{x['total_c_end']:.3g}" if "total_c_end" in x else "—"
        ar = f"{x['area_ratio']:.3g}" if x.get("area_ratio") is not None else "—"
        print(f"| {r['name']} | {' '.join(r['sets']) or '—'} | {ended} | {asym} | {cmin} | {tc} | {ar} | {fars} | {r['wall']:.0f} |", flush=True)
        if r["stderr"]:
            print(f"|  | | {r['stderr'][0][:150]} | | | | | | |")


if __name__ == "__main__":
    main()
