"""Is quadrature degree 4 (the default) enough for the shell? Accuracy and assembly cost per degree.

    python benchmarks/shell_quadrature.py [--degrees 2 3 4 6] [--size 1.0]

Scordelis–Lo roof (linear, docs/model.md §4; reference 0.3006) and the incompatible sphere
(closed-form radius, shellwave.verify.shells) per quadrature degree: the answer, its change
against the highest degree, and the residual / Jacobian assembly times (JIT excluded).
Each degree is a separate form compile (~1 min each, cached afterwards).
"""

import argparse
import json
import time
from pathlib import Path

import shellwave  # noqa: F401
import numpy as np
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI

from shellwave.geometry import meshes
from shellwave.solvers.shell import KoiterShell, ShellOptions, fix_facets, pin_points
from shellwave.verify import benchmarks as B
from shellwave.verify.shells import deformed_nodes, incompatible_sphere_radius, sphere_fit, sphere_shell


def _timed_assembly(sh, reps=5):
    fem_petsc.assign(sh.u, sh.x)
    t0 = time.perf_counter()
    for _ in range(reps):
        sh.assemble_residual(sh.x, sh.b)
    tr = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        sh.assemble_jacobian(sh.x)
    return tr, (time.perf_counter() - t0) / reps


def roof(size, qd):
    import numpy as np
    from dolfinx import fem
    surf = meshes.build("roof", size=size, **B.ROOF)
    mesh, ft, E = surf.mesh, surf.facet_tags, surf.edges
    q = fem.Constant(mesh, np.array([0.0, 0.0, -90.0]))
    sh = KoiterShell(mesh, B.ROOF_MAT, options=ShellOptions(quadrature_degree=qd, prefix=f"q{qd}_", petsc_options=dict(B.LINEAR)),
                     bcs=lambda V: fix_facets(V, ft, E["ends"], (0, 2)) + pin_points(V, [(surf.points["crown"], (1,))]),
                     surface_load=q)
    sh.solve()
    w = B.roof_midside(sh, surf)
    tr, tj = _timed_assembly(sh)
    return {"case": "scordelis-lo", "qd": qd, "cells": surf.mesh.topology.index_map(2).size_global, "value": w,
            "rel_error_vs_0.3006": abs(w - B.ROOF_REF) / B.ROOF_REF, "residual_s": tr, "jacobian_s": tj}


def sphere(size, qd):
    sh = sphere_shell(size, thickness=0.1, quadrature_degree=qd, prefix=f"qs{qd}_")
    sh.A_C.value = 0.2
    sh.solve()
    r, _ = sphere_fit(deformed_nodes(sh))
    exact = incompatible_sphere_radius(np.exp(-0.2), 0.1)
    tr, tj = _timed_assembly(sh)
    return {"case": "incompatible-sphere", "qd": qd, "value": r, "rel_error_vs_exact": abs(r - exact) / exact,
            "residual_s": tr, "jacobian_s": tj}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--degrees", type=int, nargs="+", default=[2, 3, 4, 6])
    p.add_argument("--size", type=float, default=1.0)
    p.add_argument("--sphere-size", type=float, default=0.2)
    p.add_argument("--out", default="results/bench")
    a = p.parse_args()
    rows = [roof(a.size, q) for q in a.degrees] + [sphere(a.sphere_size, q) for q in a.degrees]
    if MPI.COMM_WORLD.rank == 0:
        for r in rows:
            print(json.dumps(r))
        Path(a.out).mkdir(parents=True, exist_ok=True)
        (Path(a.out) / "shell_quadrature.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
