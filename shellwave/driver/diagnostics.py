"""Run-time diagnostics of a wave: per-node first arrival, gathered nodal data.

Arrival is how wavefronts are compared with geodesics (Eikonal T = d/γ). Two measures per
node: the first time c crosses a threshold upwards (linear interpolation between steps) and
the time of the first local maximum of c above the threshold (parabolic interpolation
through three samples, so O(dt²) accurate). For an outgoing pulse the peak time is the
robust one: it does not depend on the pulse amplitude, which decays as the ring expands.
"""

from __future__ import annotations

import numpy as np
from dolfinx import fem


class ArrivalTimes:
    """Track first threshold crossing and first peak of c at every local node."""

    def __init__(self, V: fem.FunctionSpace, threshold: float):
        n = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
        self.V, self.threshold = V, threshold
        self.crossing = np.full(n, np.inf)
        self.peak = np.full(n, np.inf)
        self.peak_value = np.zeros(n)
        self._t: list[float] = []
        self._c: list[np.ndarray] = []

    def update(self, t: float, c: np.ndarray) -> None:
        c = np.array(c, copy=True)
        if self._c:
            t1, c1 = self._t[-1], self._c[-1]
            up = (c1 < self.threshold) & (c >= self.threshold) & np.isinf(self.crossing)
            frac = (self.threshold - c1[up]) / (c[up] - c1[up])
            self.crossing[up] = t1 + frac * (t - t1)
            if len(self._c) == 1:
                # the origin region starts at its peak
                start = (c1 >= self.threshold) & (c1 > c)
                self.crossing[start & np.isinf(self.crossing)] = t1
                self.peak[start] = t1
                self.peak_value[start] = c1[start]
            else:
                t0, c0 = self._t[-2], self._c[-2]
                new = (c1 >= c0) & (c1 > c) & (c1 >= self.threshold) & np.isinf(self.peak)
                # parabola through (t0,c0), (t1,c1), (t,c): vertex time (uniform or not)
                d0, d2 = t0 - t1, t - t1
                a0, a2 = c0[new] - c1[new], c[new] - c1[new]
                den = a0 * d2 - a2 * d0
                with np.errstate(divide="ignore", invalid="ignore"):
                    shift = 0.5 * (a0 * d2**2 - a2 * d0**2) / den
                shift = np.where(np.isfinite(shift), np.clip(shift, d0, d2), 0.0)
                self.peak[new] = t1 + shift
                self.peak_value[new] = c1[new]
        else:
            self.crossing[c >= self.threshold] = t
        self._t = (self._t + [t])[-2:]
        self._c = (self._c + [c])[-2:]

    @property
    def history(self) -> tuple[list[float], list[np.ndarray]]:
        """The last two (t, c) samples the next update interpolates with (for a checkpoint)."""
        return list(self._t), [c.copy() for c in self._c]

    def set_history(self, t: list[float], c: list[np.ndarray]) -> None:
        """Restore what :attr:`history` returned (a resumed run continues the same interpolation)."""
        self._t, self._c = list(t), [np.asarray(ci, float).copy() for ci in c]

    def as_functions(self) -> tuple[fem.Function, fem.Function]:
        """Crossing and peak times as Functions; NaN at nodes the wave never reached (ParaView
        leaves them out of the colour range); written once, as one grid (series.write_static)."""
        out = []
        for name, data in (("arrival_crossing", self.crossing), ("arrival_peak", self.peak)):
            f = fem.Function(self.V, name=name)
            f.x.array[:] = np.where(np.isfinite(data), data, np.nan)
            out.append(f)
        return out[0], out[1]


def gather_nodal(V: fem.FunctionSpace, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """Owned node coordinates and values, gathered on every rank in global dof order.

    Lets analysis code (arrival vs geodesic, error against a reference) be written once
    for serial and parallel runs and give identical numbers.
    """
    im = V.dofmap.index_map
    n = im.size_local
    gidx = im.local_to_global(np.arange(n, dtype=np.int32))
    comm = V.mesh.comm
    X = V.tabulate_dof_coordinates()[:n]
    parts = comm.allgather((gidx, X, [a[:n] for a in arrays]))
    N = im.size_global
    Xg = np.empty((N, 3))
    out = [np.empty(N) for _ in arrays]
    for g, x, vals in parts:
        Xg[g] = x
        for o, v in zip(out, vals):
            o[g] = v
    return (Xg, *out)


# the fewest cells of h_max across the pulse or front, by (model, degree of c), that keep its speed
# on the rigid surface within 2 % of the mesh-converged one (calibrated: docs/performance.md,
# "Resolution")
MIN_CELLS = {("telegraph", 1): 2.0, ("telegraph", 2): 1.0, ("fhn", 1): 2.5, ("fhn", 2): 0.65}


def pulse_resolution(chemistry: dict, h_max: float) -> list[str]:
    """A warning when the mesh does not resolve the wave: fewer than MIN_CELLS cells (of the
    largest cell diameter) across the telegraph pulse (the initial Gaussian's full width at
    half maximum, 2.355 σ) or the FHN front (its 10–90 % width 2 ln 9 √2 γ). ``chemistry``: the
    scene's [chemistry] table."""
    model, degree = chemistry.get("model", "telegraph"), int(chemistry.get("degree", 2))
    if model == "fhn":
        w, what = 2 * np.log(9) * np.sqrt(2) * float(chemistry["gamma"]), "FHN front (10–90 %, 2 ln9 √2 γ)"
    else:
        w, what = 2 * np.sqrt(2 * np.log(2)) * float(chemistry["sigma"]), "pulse (FWHM 2.355 σ)"
    need = MIN_CELLS[(model, degree)]
    if w / h_max >= need:
        return []
    return [f"pulse not resolved: the {what} is {w:.3g} = {w / h_max:.2g} cells of h_max = {h_max:.3g} "
            f"(< {need:g} for P{degree}: its speed is likely > 2 % off; refine mesh.size)"]
