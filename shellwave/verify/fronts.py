"""Travelling fronts and pulses on a cylinder against 1D references (docs/model.md §4).

On the lateral cylinder (axis z, no caps, zero-flux ends) a solution that depends on z
only is a solution of the 1D cable equation, so straight fronts and rings travelling
along z must move at the 1D speeds.

"nagumo-front-cylinder": bistable Nagumo front, FHN with ε = κ = 0 (w ≡ 0), D = γ² = 1,
a = ν = 0.1, started as the exact profile u = 1/(1 + exp((z - z0)/√(2D))) (width √2).
Exact speed √(D/2)(1 - 2a) = 0.565685. Speed measured from the arrival times: every node
records when c first rises through 1/2 (ArrivalTimes, linear interpolation in time); 1/v
is the least-squares slope of those times against z over the nodes the front reaches in
the last two thirds of the run (so the start-up transient of the interpolated profile is
over) — a local measurement, far from both ends. A second, global estimate from
d/dt ∫c dA / (area/length) is kept in the details; it is slightly biased by the ends: the
exact profile is not zero-flux at z = 0 (deficit e^{-(z0 + vt)/√(2D)}).
h-convergence of P1 "imex" (SBDF2) at a small dt, dt-convergence at fixed h from
successive differences of the speed (the spatial error cancels), fully implicit "bdf2"
(PETSc TS BDF2, Newton every step) at the finest h must agree with the exact speed too:
the case error is the larger of the two finest-h relative speed errors.

"fhn-pulse-cylinder": FitzHugh–Nagumo with the paper's parameters (γ = 0.2, ν = -0.01,
κ = 1e-4, ε = 0.005) on a long thin cylinder; the pulse is a straight ring started at
z = 0 by c = 1 on z ≤ 2 (w = 0) — the initial data of ``references.fhn_pulse_speed_1d``,
which is called with the same cable length and stations (so the reference is for exactly
this problem; Richardson-extrapolated SBDF2 finite differences, far closer than its
unextrapolated fine run but not independently known, so FE errors near its own error
estimate are not meaningful: docs/notes-verification.md).
Speed = (z2 - z1)/(t2 - t1) with t_i the front passage at the stations (a tent-weighted
local linear fit of the nodal crossing times within ±band of z_i, evaluated at z_i); width =
z2 - z_back(t2), z_back where c falls back through 1/2 at time t2 (the same fit on the
nodal down-crossing times). Circumference: 4 elements around (R = 4h/2π): the ring is
uniform around, so R does not enter the exact solution, and the cost grows only like 1/h.

Background instability (ν < 0): the rest state c = w = 0 is linearly unstable
(growth rate (-ν - εκ)/2 ≈ 5e-3, oscillatory); left alone the medium relaxation-oscillates
with period ≈ 276. Ahead of the pulse the discrete state is exactly at rest (only the
e^{-xv/D} precursor perturbs it), and the run stops as soon as the front has passed the
second station (t ≈ 103 "test", ≈ 312 "full"), before the region behind the pulse re-fires.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
from mpi4py import MPI

from shellwave.geometry import meshes
from shellwave.verify import references
from shellwave.physics.reaction_diffusion import FitzHughNagumo
from shellwave.solvers.chemistry import SurfaceChemistry
from shellwave.driver.diagnostics import ArrivalTimes, gather_nodal
from shellwave.verify import CaseResult, Sample, case, observed_order
from shellwave.verify.telegraph import mean_cell_diameter

# ----------------------------------------------------------------------------- Nagumo front

NAG_GAMMA, NAG_A = 1.0, 0.1
NAG_D = NAG_GAMMA**2
NAG_SPEED = references.nagumo_front_speed(NAG_D, NAG_A)        # 0.565685...
NAG_R, NAG_LENGTH, NAG_Z0, NAG_T = 0.5, 30.0, 9.0, 12.0         # front: z = 9 -> 15.8


def nagumo_cylinder_run(*, h: float, dt: float, degree: int = 1, order: int = 2, scheme: str = "imex",
                        comm=MPI.COMM_WORLD) -> dict:
    """One run of the straight Nagumo front along the cylinder; speeds and relative errors."""
    surf = meshes.build("cylinder", size=h, order=order, R=NAG_R, length=NAG_LENGTH, comm=comm)
    model = FitzHughNagumo(gamma=NAG_GAMMA, nu=NAG_A, kappa=0.0, eps=0.0)
    chem = SurfaceChemistry(surf.mesh, model, dt=dt, degree=degree, scheme=scheme, prefix=f"nagf{degree}{scheme}_")
    chem.set_initial(lambda x: references.nagumo_front_profile(x[2], 0.0, NAG_D, NAG_A, NAG_Z0))
    perimeter = meshes.surface_area(surf.mesh) / NAG_LENGTH
    arrival = ArrivalTimes(chem.V, 0.5)
    arrival.update(chem.t, chem.c.x.array)
    times, totals = [chem.t], [chem.total()]
    nsteps = round(NAG_T / dt)
    wall = 0.0
    for _ in range(nsteps):
        t_step = time.perf_counter()
        chem.step()
        wall += time.perf_counter() - t_step
        arrival.update(chem.t, chem.c.x.array)
        times.append(chem.t)
        totals.append(chem.total())
    times, totals = np.array(times), np.array(totals)
    late = times >= NAG_T / 3
    speed_total = float(np.polyfit(times[late], totals[late], 1)[0] / perimeter)
    X, t_cross = gather_nodal(chem.V, arrival.crossing)
    z = X[:, 2]
    band = (z > NAG_Z0 + NAG_SPEED * NAG_T / 3) & (z < NAG_Z0 + 0.95 * NAG_SPEED * NAG_T)
    if not np.all(np.isfinite(t_cross[band])):
        raise RuntimeError("nagumo-front-cylinder: the front did not reach the measurement band")
    speed = float(1.0 / np.polyfit(z[band], t_cross[band], 1)[0])
    return {"h": mean_cell_diameter(surf.mesh), "size": h, "dt": dt, "degree": degree, "scheme": scheme,
            "dofs": chem.num_dofs, "speed": speed, "rel_error": speed / NAG_SPEED - 1.0,
            "speed_total": speed_total, "rel_error_total": speed_total / NAG_SPEED - 1.0,
            "nodes_fitted": int(band.sum()), "wall": comm.allreduce(wall, op=MPI.MAX)}


# hs: P1 imex h-sweep at dt; dts: dt-sweep at dt_h; p2_hs: P2 imex at dt (reported);
# bdf2: (h, dt) of the fully implicit check
_NAG_LEVELS = {
    "test": dict(hs=(0.5, 0.25), dt=0.025, dt_h=0.5, dts=(0.1, 0.05, 0.025), p2_hs=(), bdf2=(0.25, 0.1)),
    "full": dict(hs=(0.5, 0.25, 0.125), dt=0.0125, dt_h=0.125, dts=(0.1, 0.05, 0.025, 0.0125), p2_hs=(0.5, 0.25),
                 bdf2=(0.125, 0.05)),
}
# ~1.5x the finest-level relative speed error (docs/notes-verification.md)
_NAG_TOL = {"test": 6.5e-4, "full": 1.6e-4}


def _successive_order(dts, values):
    """Order from successive differences |v(dt) - v(dt/2)| (the dt-independent part cancels)."""
    diffs = np.abs(np.diff(np.asarray(values, float)))
    return observed_order(dts[:-1], diffs), diffs.tolist()


def _nagumo_case(level: str) -> CaseResult:
    p = _NAG_LEVELS[level]
    t0 = time.perf_counter()
    runs = {}

    def get(h, dt, degree=1, scheme="imex"):
        key = (h, dt, degree, scheme)
        if key not in runs:
            runs[key] = nagumo_cylinder_run(h=h, dt=dt, degree=degree, scheme=scheme)
        return runs[key]

    hsweep = [get(h, p["dt"]) for h in p["hs"]]
    order_h = observed_order([r["h"] for r in hsweep], [abs(r["rel_error"]) for r in hsweep])
    dsweep = [get(p["dt_h"], dt) for dt in p["dts"]]
    order_dt, diffs = _successive_order(p["dts"], [r["speed"] for r in dsweep])
    p2 = [get(h, p["dt"], degree=2) for h in p["p2_hs"]]
    hb, dtb = p["bdf2"]
    bdf2 = get(hb, dtb, scheme="bdf2")
    imex_same_h = get(hb, p["dt"])
    finest = hsweep[-1]
    error = max(abs(finest["rel_error"]), abs(bdf2["rel_error"]))
    keep = ("h", "size", "dt", "degree", "scheme", "dofs", "speed", "rel_error", "speed_total", "rel_error_total",
            "wall")
    details = {
        "exact_speed": NAG_SPEED, "D": NAG_D, "a": NAG_A, "R": NAG_R, "length": NAG_LENGTH,
        "h_sweep": [{k: r[k] for k in keep} for r in hsweep], "order_h": order_h, "expected_order_h": 2.0,
        "dt_sweep": {"h": p["dt_h"], "dt": list(p["dts"]), "speed": [r["speed"] for r in dsweep],
                     "successive_differences": diffs, "wall": [r["wall"] for r in dsweep]},
        "order_dt": order_dt, "expected_order_dt": 2.0,
        "p2_imex": [{k: r[k] for k in keep} for r in p2],
        "bdf2": {k: bdf2[k] for k in keep},
        "bdf2_minus_imex": (bdf2["speed"] - imex_same_h["speed"]) / NAG_SPEED,
    }
    return CaseResult("nagumo-front-cylinder", error=error, tolerance=_NAG_TOL[level], order=min(order_h, order_dt),
                      expected_order=2.0, wall=time.perf_counter() - t0, details=details)


def _nagumo_sweep(level: str) -> list[Sample]:
    hs = _NAG_LEVELS[level]["hs"]
    out = []
    for degree, scheme in ((1, "imex"), (2, "imex"), (1, "bdf2")):
        for h in hs:
            dt = 0.2 * h
            r = nagumo_cylinder_run(h=h, dt=dt, degree=degree, scheme=scheme)
            out.append(Sample(series=f"P{degree} {scheme}", params={"h": r["h"], "dt": dt, "dofs": r["dofs"]},
                              error=abs(r["rel_error"]), wall=r["wall"]))
    return out


# ----------------------------------------------------------------------------- FHN pulse

FHN = FitzHughNagumo(gamma=0.2, nu=-0.01, kappa=1e-4, eps=0.005)
FHN_X_INIT = 2.0
FHN_AROUND = 4          # elements around the circumference


@functools.lru_cache(maxsize=8)
def _fhn_reference_local(length: float, stations: tuple[float, float]) -> dict:
    return references.fhn_pulse_speed_1d(gamma=FHN.gamma, nu=FHN.nu, kappa=FHN.kappa, eps=FHN.eps, length=length,
                                         stations=stations, x_init=FHN_X_INIT)


def fhn_reference(length: float, stations: tuple[float, float], comm=MPI.COMM_WORLD) -> dict:
    """The 1D reference (computed on rank 0, broadcast: every rank uses the same numbers)."""
    ref = _fhn_reference_local(float(length), tuple(float(s) for s in stations)) if comm.rank == 0 else None
    return comm.bcast(ref, root=0)


def _local_fit(x, y, x0, band):
    """Value at x0 of the weighted least-squares line y(x) through the points within ±band.

    Tent weights 1 - |x - x0|/band vanish at the edge, so a node lying on it (many do: the
    cylinder mesh has rings of nodes at round z) cannot make 1 and 2 ranks differ by its
    coordinate round-off.
    """
    wgt = 1.0 - np.abs(x - x0) / band
    sel = np.isfinite(y) & (wgt > 0)
    if sel.sum() < 3:
        raise RuntimeError(f"fhn-pulse-cylinder: too few nodes near {x0:.4g} to fit a passage")
    return float(np.polyfit(x[sel] - x0, y[sel], 1, w=np.sqrt(wgt[sel]))[1]), int(sel.sum())


def fhn_cylinder_run(*, h: float, dt: float, degree: int = 1, order: int = 2, scheme: str = "imex",
                     length: float, stations: tuple[float, float], comm=MPI.COMM_WORLD) -> dict:
    """One run of the FHN ring pulse; passage times, speed and width (not yet compared)."""
    R = FHN_AROUND * h / (2 * math.pi)
    surf = meshes.build("cylinder", size=h, order=order, R=R, length=length, comm=comm)
    chem = SurfaceChemistry(surf.mesh, FHN, dt=dt, degree=degree, scheme=scheme, prefix=f"fhnp{degree}{scheme}_")
    chem.set_initial(lambda x: np.where(x[2] <= FHN_X_INIT + 1e-9 * length, 1.0, 0.0))
    band = max(2.0 * h, 0.5)
    z1, z2 = stations
    arrival = ArrivalTimes(chem.V, 0.5)
    arrival.update(chem.t, chem.c.x.array)
    down = np.full_like(arrival.crossing, np.inf)    # first fall of c back through 1/2
    c_prev = chem.c.x.array.copy()
    z_local = chem.V.tabulate_dof_coordinates()[:, 2]
    beyond = z_local > z2 + 2.0 * band                # stop once the front is past these
    t_max = 3.0 * (z2 - FHN_X_INIT) / 0.1385 + 100.0
    wall = 0.0
    while True:
        t_step = time.perf_counter()
        chem.step()
        wall += time.perf_counter() - t_step
        c = chem.c.x.array
        arrival.update(chem.t, c)
        fell = np.isfinite(arrival.crossing) & np.isinf(down) & (c_prev >= 0.5) & (c < 0.5)
        down[fell] = chem.t - dt * (0.5 - c[fell]) / (c_prev[fell] - c[fell])
        c_prev = c.copy()
        if comm.allreduce(int(np.any(np.isfinite(arrival.crossing[beyond]))), op=MPI.MAX):
            break
        if chem.t > t_max:
            raise RuntimeError(f"fhn-pulse-cylinder: the pulse did not pass z = {z2} by t = {t_max:.0f}")
    X, t_up, t_down = gather_nodal(chem.V, arrival.crossing, down)
    z = X[:, 2]
    t1, n1 = _local_fit(z, t_up, z1, band)
    t2, n2 = _local_fit(z, t_up, z2, band)
    speed = (z2 - z1) / (t2 - t1)
    # back at time t2: fit z against the down-crossing time near t2 (the back moves at ~speed)
    z_back, n3 = _local_fit(t_down, z, t2, band / speed)
    return {"h": mean_cell_diameter(surf.mesh), "size": h, "R": R, "dt": dt, "degree": degree, "scheme": scheme,
            "dofs": chem.num_dofs, "t1": t1, "t2": t2, "speed": speed, "width": z2 - z_back, "t_end": chem.t,
            "nodes_fitted": (n1, n2, n3), "wall": comm.allreduce(wall, op=MPI.MAX)}


# hs: P1 h-sweep at dt; p2_hs: P2 at dt; dts: P2 dt-sweep at h = dt_h (the best run is the
# last P2 run, or the finest P1 if there is no P2)
_FHN_LEVELS = {
    "test": dict(length=24.0, stations=(8.0, 16.0), hs=(0.2, 0.1), dt=0.05, p2_hs=(), dt_h=None, dts=()),
    "full": dict(length=60.0, stations=(20.0, 45.0), hs=(0.2, 0.1, 0.05), dt=0.025, p2_hs=(0.4, 0.2),
                 dt_h=0.2, dts=(0.1, 0.05, 0.025)),
}
# ~1.5x the best run's max relative (speed, width) error; full: P2 at h = 0.2 is already at the
# SBDF2 time error (docs/notes-verification.md)
_FHN_TOL = {"test": 1.3e-3, "full": 1.2e-4}


def _fhn_compare(r: dict, ref: dict) -> dict:
    r = dict(r)
    r["speed_error"] = r["speed"] / ref["speed"] - 1.0
    r["width_error"] = r["width"] / ref["width"] - 1.0
    return r


def _fhn_case(level: str) -> CaseResult:
    p = _FHN_LEVELS[level]
    t0 = time.perf_counter()
    ref = fhn_reference(p["length"], p["stations"])
    runs = {}

    def get(h, dt, degree):
        key = (h, dt, degree)
        if key not in runs:
            runs[key] = _fhn_compare(fhn_cylinder_run(h=h, dt=dt, degree=degree, length=p["length"],
                                                      stations=p["stations"]), ref)
        return runs[key]

    p1 = [get(h, p["dt"], 1) for h in p["hs"]]
    order_h = observed_order([r["h"] for r in p1], [abs(r["speed_error"]) for r in p1])
    order_w = observed_order([r["h"] for r in p1], [abs(r["width_error"]) for r in p1])
    p2 = [get(h, p["dt"], 2) for h in p["p2_hs"]]
    order_dt, diffs = math.nan, []
    if p["dts"]:
        dsweep = [get(p["dt_h"], dt, 2) for dt in p["dts"]]
        order_dt, diffs = _successive_order(p["dts"], [r["speed"] for r in dsweep])
    best = p2[-1] if p2 else p1[-1]
    error = max(abs(best["speed_error"]), abs(best["width_error"]))
    keep = ("h", "size", "R", "dt", "degree", "dofs", "t1", "t2", "speed", "speed_error", "width", "width_error",
            "t_end", "wall")
    details = {
        "reference": {k: ref[k] for k in ("speed", "width", "times", "stations", "speed_err", "width_err")},
        "length": p["length"], "stations": p["stations"],
        "p1_h_sweep": [{k: r[k] for k in keep} for r in p1], "order_h": order_h, "order_h_width": order_w,
        "expected_order_h": 2.0,
        "p2": [{k: r[k] for k in keep} for r in p2],
        "best": {k: best[k] for k in keep},
    }
    orders = [order_h]
    if p["dts"]:
        details["p2_dt_sweep"] = {"h": p["dt_h"], "dt": list(p["dts"]), "speed": [runs[(p["dt_h"], d, 2)]["speed"]
                                                                              for d in p["dts"]],
                                  "successive_differences": diffs}
        details["order_dt"], details["expected_order_dt"] = order_dt, 2.0
        orders.append(order_dt)
    return CaseResult("fhn-pulse-cylinder", error=error, tolerance=_FHN_TOL[level], order=min(orders),
                      expected_order=2.0, wall=time.perf_counter() - t0, details=details)


def _fhn_sweep(level: str) -> list[Sample]:
    p = _FHN_LEVELS[level]
    ref = fhn_reference(p["length"], p["stations"])
    out = []
    hs = {"test": (0.2, 0.1), "full": (0.4, 0.2, 0.1, 0.05)}[level]
    for degree in (1, 2):
        for h in hs:
            if degree == 2 and h < 0.1:
                continue
            dt = 0.25 * h
            r = _fhn_compare(fhn_cylinder_run(h=h, dt=dt, degree=degree, length=p["length"], stations=p["stations"]),
                             ref)
            out.append(Sample(series=f"P{degree} imex", params={"h": r["h"], "dt": dt, "dofs": r["dofs"]},
                              error=abs(r["speed_error"]), wall=r["wall"]))
    return out


case("nagumo-front-cylinder", "straight Nagumo front on a cylinder vs exact speed: h, dt convergence (P1 imex), bdf2",
     sweep=_nagumo_sweep)(_nagumo_case)
case("fhn-pulse-cylinder", "FHN ring pulse on a thin cylinder vs 1D pulse speed and width (P1 h-sweep, P2)",
     sweep=_fhn_sweep)(_fhn_case)
