"""Arrival times from a synthetic travelling pulse with a known arrival."""

import numpy as np
import pytest

from shellwave.driver.diagnostics import ArrivalTimes, gather_nodal


@pytest.mark.parallel
def test_peak_and_crossing_of_a_travelling_gaussian(sphere_p2):
    from dolfinx import fem
    V = fem.functionspace(sphere_p2.mesh, ("Lagrange", 1))
    x = V.tabulate_dof_coordinates()[:, 0]  # position along a line; pulse c = exp(-(x - t - 2)^2 / 2s^2)
    s, thr = 0.1, 0.5
    arr = ArrivalTimes(V, thr)
    dt = 0.01
    for n in range(0, 400):
        t = n * dt
        arr.update(t, np.exp(-((x - (t - 2.0)) ** 2) / (2 * s**2)))
    # peak at t = x + 2, crossing half-height at t = x + 2 - s*sqrt(2 ln 2)
    assert np.max(np.abs(arr.peak - (x + 2.0))) < 1e-4
    assert np.max(np.abs(arr.crossing - (x + 2.0 - s * np.sqrt(2 * np.log(2))))) < 2e-4
    X, peak = gather_nodal(V, arr.peak)
    assert X.shape[0] == V.dofmap.index_map.size_global and np.all(np.isfinite(peak))


def test_origin_region_arrives_at_zero_and_unreached_is_marked(sphere_p2):
    from dolfinx import fem
    V = fem.functionspace(sphere_p2.mesh, ("Lagrange", 1))
    z = V.tabulate_dof_coordinates()[:, 2]
    arr = ArrivalTimes(V, 0.5)
    for n in range(5):
        arr.update(0.1 * n, np.where(z > 0.9, 1.0 - 0.1 * n, 0.0))
    near = z > 0.9
    assert np.all(arr.peak[near] == 0.0) and np.all(arr.crossing[near] == 0.0)
    assert np.all(np.isinf(arr.peak[~near]))
    crossing, peak = arr.as_functions()
    assert np.all(peak.x.array[near] == 0.0) and np.all(np.isnan(peak.x.array[~near]))  # NaN: never reached


@pytest.mark.parametrize("chemistry, resolved, coarse", [
    ({"model": "telegraph", "sigma": 0.1, "degree": 2}, 0.2, 0.25),    # FWHM 0.2355: 1.18 / 0.94 cells
    ({"model": "telegraph", "sigma": 0.1, "degree": 1}, 0.11, 0.13),   # 2.14 / 1.81 cells
    ({"model": "fhn", "gamma": 0.2, "degree": 2}, 1.81, 2.22),         # front 1.243: 0.69 / 0.56 cells
    ({"model": "fhn", "gamma": 0.2, "degree": 1}, 0.45, 0.69)])        # 2.76 / 1.80 cells
def test_pulse_resolution_by_model_and_degree(chemistry, resolved, coarse):
    """The thresholds of the convergence tables (docs/performance.md, "Resolution"): the walking
    sphere's mesh sizes 1 and 1.5 (h_max 1.81, 2.22) either side of FHN P2's."""
    from shellwave.driver.diagnostics import pulse_resolution
    assert pulse_resolution(chemistry, resolved) == []
    (w,) = pulse_resolution(chemistry, coarse)
    assert w.startswith("pulse not resolved: the ") and f"for P{chemistry['degree']}" in w, w