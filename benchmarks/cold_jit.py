"""Cold start of a shell scene: form compilation against assembly speed, per compiler flag set.

    python benchmarks/cold_jit.py [--scene starfish] [--set mesh.size=0.075] [--flags "-O2 -march=x86-64-v3" "-O1"]

For each flag set (SHELLWAVE_JIT_OPT) in a fresh FFCx cache: the wall time of building the
scene's shell and chemistry (mesh excluded: what a first run spends compiling), the same with
the cache filled, and then the assembly cost of the shell's Jacobian (median of 5) and
residual (median of 11) at the initial state. Run serially, machine otherwise idle; every
measurement is a separate process. Results: docs/performance.md, "Cold start".
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

CHILD = r"""
import json, sys, time
import shellwave
from shellwave.config import scenes
from shellwave.driver.build import build_surface
from shellwave.driver.coupled import build_coupled
scene = scenes.load(sys.argv[1], sys.argv[2:])
surface = build_surface(scene)
t0 = time.perf_counter()
cs = build_coupled(scene, surface)
build = time.perf_counter() - t0
sh = cs.shell
x = sh.x.duplicate(); b = sh.b.duplicate()
def med(f, n):
    ts = []
    for _ in range(n):
        t = time.perf_counter(); f(); ts.append(time.perf_counter() - t)
    return sorted(ts)[n // 2]
print(json.dumps({"build": build, "jacobian": med(lambda: sh.assemble_jacobian(x), 5),
                  "residual": med(lambda: sh.assemble_residual(x, b), 11), "cells": surface.mesh.topology.index_map(2).size_global}))
"""


def child(scene: str, flags: str, cache: str, overrides: list[str]) -> dict:
    env = {**os.environ, "SHELLWAVE_JIT_OPT": flags, "XDG_CACHE_HOME": cache}
    out = subprocess.run([sys.executable, "-c", CHILD, scene, *overrides], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="starfish")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--flags", nargs="+", default=["-O2 -march=x86-64-v3", "-O1 -march=x86-64-v3", "-O1"])
    a = ap.parse_args()
    print(f"| flags | cold build (s) | warm build (s) | Jacobian (s) | residual (s) |  ({a.scene} {' '.join(a.set)})")
    print("|---|---|---|---|---|")
    for flags in a.flags:
        with tempfile.TemporaryDirectory(prefix="cold-jit-") as cache:
            t = time.perf_counter()
            cold = child(a.scene, flags, cache, a.set)
            warm = child(a.scene, flags, cache, a.set)
        print(f"| `{flags}` | {cold['build']:.1f} | {warm['build']:.1f} | {warm['jacobian']:.4f} | "
              f"{warm['residual']:.4f} |  ({cold['cells']} cells, {time.perf_counter() - t:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
