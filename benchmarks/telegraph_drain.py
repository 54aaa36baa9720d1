"""The drain of ∫c dA on a deforming shell, checked on a finished coupled telegraph run.

    shellwave run ascidian --set mesh.size=0.3 --set time.crossings=0 --set time.t_end=1.6 \\
        --set time.dt=0.02 --set output.every=1 --set 'output.fields=["c","v","u"]' --out results/asc-drain
    python benchmarks/telegraph_drain.py results/asc-drain

Testing c_tt + α c_t = γ² Δ_ω c with 1 over the deformed surface gives
(d/dt + α) ∫c_t dA = ∫c_t (dA)˙; where the shell follows its rest metric, (dA)˙ ≈ −A_C c_t dA.
Both sides and the estimate are evaluated from the written v = c_t and u (differences between
consecutive outputs, so output.every=1), serially.
"""

import json
import sys

import numpy as np
from scipy.spatial import cKDTree

import shellwave  # noqa: F401  (MPI before PETSc)
import ufl
from dolfinx import fem
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver.io import read_series
from shellwave.driver.build import build_surface
from shellwave.physics.surface import metric


def main(out: str) -> None:
    s = json.load(open(f"{out}/summary.json"))
    sc = scenes.from_dict(s["scene"])
    mesh = build_surface(sc, MPI.COMM_SELF).mesh
    alpha, A_C = sc.chemistry.alpha, sc.shell.A_C
    V = fem.functionspace(mesh, ("Lagrange", sc.chemistry.degree))
    W = fem.functionspace(mesh, ("Lagrange", sc.shell.degree, (3,)))
    X, ts, vs = read_series(f"{out}/fields.xdmf", "v")
    _, _, us = read_series(f"{out}/fields.xdmf", "u")
    dist, idx = cKDTree(X).query(V.tabulate_dof_coordinates())  # file nodes -> dofs (P2 on P2)
    if dist.max() > 1e-10:
        sys.exit("telegraph_drain: the written nodes are not the dofs (chemistry and shell degree = geometry order)")
    v, u, u2 = fem.Function(V), fem.Function(W), fem.Function(W)
    dt = fem.Constant(mesh, 1.0)
    a1, a2 = metric(mesh, u).area, metric(mesh, u2).area
    total = fem.form(v * a1 * ufl.dx)
    rate = fem.form(v * (a2 - a1) / dt * ufl.dx)
    estimate = fem.form(-A_C * v * v * a1 * ufl.dx)
    I = []
    for k in range(len(ts)):
        v.x.array[:], u.x.array[:] = vs[k][idx], us[k][idx].ravel()
        I.append(fem.assemble_scalar(total))
    rows = []
    for k in range(len(ts) - 1):
        dt.value = ts[k + 1] - ts[k]
        v.x.array[:] = 0.5 * (vs[k][idx] + vs[k + 1][idx, 0])
        u.x.array[:], u2.x.array[:] = us[k][idx].ravel(), us[k + 1][idx].ravel()
        rhs = fem.assemble_scalar(rate)
        u.x.array[:] = 0.5 * (us[k][idx] + us[k + 1][idx]).ravel()
        lhs = (I[k + 1] - I[k]) / dt.value + alpha * 0.5 * (I[k + 1] + I[k])
        rows.append((0.5 * (ts[k] + ts[k + 1]), lhs, rhs, fem.assemble_scalar(estimate)))
    t, lhs, rhs, est = np.array(rows).T
    for k in range(0, len(t), max(1, len(t) // 12)):
        print(f"t={t[k]:.3f}  (d/dt+α)∫c_t dA {lhs[k]:+.4e}  ∫c_t (dA)˙ {rhs[k]:+.4e}  −A_C∫c_t² dA {est[k]:+.4e}")
    scale = np.abs(rhs).max()
    print(f"identity: max |lhs − rhs| = {np.abs(lhs - rhs).max() / scale:.3g} of max |rhs|; "
          f"time integrals {np.trapezoid(lhs, t):.4g} and {np.trapezoid(rhs, t):.4g}")
    print(f"estimate / rhs, time integrals: {np.trapezoid(est, t) / np.trapezoid(rhs, t):.3g}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
