"""Does a scene's mesh resolve its wave? The front speed on the rigid surface against mesh size.

    python benchmarks/resolution.py SCENE --sizes 0.3 0.15 0.1 0.075 [--np 2] [--set KEY=VALUE ...]

Runs the scene's chemistry on its undeformed surface (the [shell], [coupling] and [ground]
sections dropped: the chemistry's resolution is a property of the mesh, and rigid runs are
cheap) at each mesh size, reads the first arrival of the front at every node (arrival.xdmf)
and fits t = d / V + t₀ over the nodes with d in the middle of the range (DMIN…DMAX of the
largest distance: away from the initial data and the refocusing). V against the finest size
is the convergence table of docs/performance.md, "Resolution"; the row of the scene's own
size says whether its default resolves the wave (issue 32: within 2 %).
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DMIN, DMAX = 0.2, 0.8

CHILD = r"""
import json, sys
import shellwave
from shellwave.config import scenes
data = scenes.read_scene_file(sys.argv[1])
for section in ("shell", "coupling", "ground"):
    data.pop(section, None)
data.setdefault("output", {})["fields"] = ["c"]
data["name"] = data["name"] + "-rigid"
data = scenes.apply_overrides(data, sys.argv[3:])
r = shellwave.run(scenes.from_dict(data), out=sys.argv[2])
print(json.dumps({"path": str(r.path)}))
"""


def speed(run: Path) -> dict:
    import numpy as np

    from shellwave.analysis.plots import _distance
    from shellwave.driver.series import read_static
    summary = json.loads((run / "summary.json").read_text())
    X, a = read_static(run / "arrival.xdmf", "arrival_crossing")
    d, _ = _distance(X, summary)
    ok = np.isfinite(a) & (d > DMIN * d.max()) & (d < DMAX * d.max())
    slope, t0 = np.polyfit(d[ok], a[ok], 1)
    return {"V": 1.0 / slope, "t0": t0, "nodes": int(ok.sum()), "cells": summary["mesh"].get("cells"),
            "h_max": summary["mesh"].get("h_max"), "warnings": summary.get("warnings", [])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--sizes", type=float, nargs="+", required=True)
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--keep", help="keep the runs in this folder")
    a = ap.parse_args()
    from shellwave.config import scenes
    path = scenes.scenes_dir() / f"{a.scene}.toml" if not a.scene.endswith(".toml") else Path(a.scene)
    top = Path(a.keep or tempfile.mkdtemp(prefix="resolution-"))
    rows = []
    for size in sorted(a.sizes, reverse=True):
        out = top / f"size-{size:g}"
        cmd = ([] if a.np == 1 else [str(Path(sys.executable).parent / "mpiexec"), "-n", str(a.np)])
        t = time.perf_counter()
        subprocess.run(cmd + [sys.executable, "-c", CHILD, str(path), str(out), f"mesh.size={size}", *a.set],
                       check=True, capture_output=True, text=True)
        rows.append({"size": size, "wall": time.perf_counter() - t, **speed(out)})
        print(f"size {size:g}: V = {rows[-1]['V']:.5f} ({rows[-1]['wall']:.0f} s)", file=sys.stderr, flush=True)
    ref = rows[-1]["V"]
    print(f"| mesh.size | cells | h_max | front speed V | V / V(finest) − 1 | wall (s) |  ({a.scene}, {a.np} rank(s){', ' + ' '.join(a.set) if a.set else ''})")
    print("|---|---|---|---|---|---|")
    for r in rows:
        flag = " (warned: not resolved)" if any("not resolved" in w for w in r["warnings"]) else ""
        print(f"| {r['size']:g} | {r['cells']} | {r['h_max']:.3g} | {r['V']:.5f} | {r['V'] / ref - 1:+.2%}{flag} | {r['wall']:.0f} |")


if __name__ == "__main__":
    main()
