"""How fast can feedback through the metric make an FHN pulse? The "ideal" sensitive limit.

    python benchmarks/ideal_feedback.py [--sizes 6 3 1.5] [--A-C 0 0.1 0.2] [--dt 1]

The walking scenes' waves see the deformed metric. Here the shell is replaced by its ideal
limit: the surface follows its rest metric exactly, a = exp(-A_C c) ā₀ (isotropic, lagged one
step), on the rigid sphere of the walking scenes (R = 25, FHN with the paper's parameters, σ = 5,
started on the equator). In 2D ∫∇c·∇φ dA is unchanged by an isotropic metric factor, so only the
measure J = exp(-A_C c) of the time derivative and the reaction enters:

    ∫ J (c_t + w) φ + γ² ∫ ∇c·∇φ = ∫ J c(1-c)(c-ν) φ,    ∫ J (w_t - ε(c - κ w)) ψ = 0,

i.e. c_t = γ² e^{A_C c} Δ₀c + f(c): diffusion is faster where c is high. The forms are the
library's FHN forms (shellwave.solvers.chemistry) written out with J, because SurfaceChemistry takes its
metric from a displacement and this metric is not the metric of any displacement. The front speed in the
reference frame (least-squares fit of the first 0.5-crossing time against R·θ for
15 ≤ R·θ ≤ 30, benchmarks/walking_feedback.py's fit) is printed per mesh size and A_C; A_C = 0 is
the rigid sphere (equal to `shellwave run fhn-sphere` with the same settings). Serial.

    python benchmarks/ideal_feedback.py --periods [--A-C 0 0.1 0.2]

The period, which the origin's local limit cycle sets, in the same ideal limit: the FHN ODE
(no diffusion) in the material form (docs/model.md: J does not enter, so A_C cannot change it) and
in the conservative form (coupling.wave_form = "conservative", amounts per area:
∂_t(J c) = J (f(c) − w) with J = e^{−A_C c}, i.e. c_t = (f(c) − w)/(1 − A_C c), and w carried
too or not), from the last three upward crossings of c = 0.5 over t ≤ 6000.
"""

import argparse

import numpy as np
import ufl

import shellwave  # noqa: F401  (MPI before PETSc)
from mpi4py import MPI
from dolfinx import fem

from shellwave.config import scenes
from shellwave.physics.reaction_diffusion import gaussian_pulse
from shellwave.driver.diagnostics import ArrivalTimes
from shellwave.geometry.geodesics import distance_function, origin_point, resolve_method
from shellwave.driver.build import build_surface
from shellwave.solvers.timestepping import IMEXBDF2
from walking_feedback import fit_speed, polar_distance   # benchmarks/: the same fit

GAMMA, NU, KAPPA, EPS = 0.2, -0.01, 1e-4, 0.005   # docs/model.md §2
SIGMA, T_END, WINDOW = 5.0, 200.0, (15.0, 30.0)


def front_speed(size: float, A_C: float, dt: float) -> tuple[float, int]:
    """Reference-frame speed of the first pulse and the number of cells."""
    scene = scenes.load("fhn-sphere", ["chemistry.origin=equator", f"mesh.size={size}"])
    surf = build_surface(scene, MPI.COMM_SELF)
    mesh = surf.mesh
    p0 = origin_point(surf, "equator")
    dist = distance_function(surf, p0, resolve_method(surf, "auto"))
    V = fem.functionspace(mesh, ("Lagrange", 2))
    W = fem.functionspace(mesh, ("Lagrange", 2, (2,)))
    ic = np.asarray(W.sub(0).collapse()[1]).ravel()
    y, ydot, J = fem.Function(W), fem.Function(W), fem.Function(V)
    J.x.array[:] = 1.0
    c, w = ufl.split(y)
    cd, wd = ufl.split(ydot)
    p, q = ufl.TestFunctions(W)
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 6})
    dxr = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 8})   # cubic reaction, P2
    F = (J * (cd + w) * p + GAMMA**2 * ufl.inner(ufl.grad(c), ufl.grad(p)) + J * (wd - EPS * (c - KAPPA * w)) * q) * dx
    G = J * c * (1 - c) * (c - NU) * p * dxr
    c0 = fem.Function(V)
    c0.interpolate(gaussian_pulse(dist, sigma=SIGMA)[0])
    y.x.array[ic] = c0.x.array
    ts = IMEXBDF2(F, G, y, ydot, dt=dt, prefix="ideal_")
    arrival = ArrivalTimes(V, 0.5)
    arrival.update(0.0, c0.x.array)
    for _ in range(round(T_END / dt)):
        if A_C:
            J.x.array[:] = np.exp(-A_C * y.x.array[ic])
            ts.geometry_changed()   # new measure: reassemble and refactorise
        ts.step()
        arrival.update(ts.t, y.x.array[ic])
    X = V.tabulate_dof_coordinates()
    fit = fit_speed(polar_distance(X, np.asarray(p0)), arrival.crossing[: len(X)], *WINDOW)
    return fit["speed"], mesh.topology.index_map(2).size_global


def local_period(A_C: float, carry_w: bool) -> float:
    """Limit-cycle period of the conservative-form FHN ODE in the ideal limit J = e^{−A_C c}."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        c, w = y
        ct = (c * (1 - c) * (c - NU) - w) / (1 - A_C * c)   # d(Jc)/dt = J (f − w)
        return [ct, EPS * (c - KAPPA * w) + (A_C * w * ct if carry_w else 0.0)]  # d(Jw)/dt = J ε(c − κw)

    s = solve_ivp(rhs, (0.0, 6000.0), [1e-3, 0.0], rtol=1e-10, atol=1e-12, max_step=0.5)
    c = s.y[0]
    up = s.t[1:][(c[:-1] < 0.5) & (c[1:] >= 0.5)]
    return float(np.mean(np.diff(up)[-3:]))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", type=float, nargs="+", default=[6.0, 3.0, 1.5])
    p.add_argument("--A-C", dest="A_C", type=float, nargs="+", default=[0.0, 0.1, 0.2])
    p.add_argument("--dt", type=float, default=1.0)
    p.add_argument("--periods", action="store_true", help="the local limit cycle's period instead")
    a = p.parse_args()
    if a.periods:
        base = local_period(0.0, False)
        print(f"material form (any A_C): {base:.2f}")
        for A_C in a.A_C:
            pc, pcw = local_period(A_C, False), local_period(A_C, True)
            print(f"A_C={A_C:<5g} conservative, c carried: {pc:.2f} ({100 * (pc / base - 1):+.2f}%); "
                  f"c and w carried: {pcw:.2f} ({100 * (pcw / base - 1):+.2f}%)", flush=True)
        return
    print("size  cells   " + "  ".join(f"A_C={x:<5g}" for x in a.A_C) + "  (reference-frame speed; % vs A_C=0)")
    for size in a.sizes:
        speeds, cells = [], 0
        for A_C in a.A_C:
            v, cells = front_speed(size, A_C, a.dt)
            speeds.append(v)
        base = speeds[a.A_C.index(0.0)] if 0.0 in a.A_C else None
        cols = [f"{v:.5f}" + (f" ({100 * (v / base - 1):+.2f}%)" if base and v != base else "") for v in speeds]
        print(f"{size:<5g} {cells:<7d} " + "  ".join(cols), flush=True)


if __name__ == "__main__":
    main()
