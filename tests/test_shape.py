"""Shape diagnostics: curvature of profiles of revolution, binned profiles of node sets."""

import numpy as np
import pytest

from shellwave.driver import shape


def test_mean_curvature_radius_of_sphere_and_spheroid():
    s = np.linspace(0, np.pi, 61)
    r = shape.mean_curvature_radius(2 * np.sin(s), 2 * np.cos(s))
    assert np.max(np.abs(r[3:-3] - 2)) < 5e-3
    assert np.max(np.abs(r - 2)) < 0.03  # the poles: umbilic limit
    t = np.linspace(0, np.pi, 201)
    a, b = 1.0, 1.5                       # spheroid: 1/H at the equator = 2/(1/a + a/b²)
    r = shape.mean_curvature_radius(a * np.sin(t), b * np.cos(t), window=9)
    assert r[100] == pytest.approx(2 / (1 / a + a / b**2), rel=5e-3)


def test_mean_curvature_radius_skips_empty_bins():
    """A coarse mesh leaves some meridian bins without a node (NaN): they are interpolated, not
    fed to the filter (which raised on them: a walking sphere at mesh.size=30 crashed)."""
    s = np.linspace(0, np.pi, 16)
    rho, z = 2 * np.sin(s), 2 * np.cos(s)
    rho[[5, 6, 12]] = z[[5, 6, 12]] = np.nan
    r = shape.mean_curvature_radius(rho, z)
    # 13 bins with nodes: the ends are as far off as a full 13-bin profile's (0.25)
    assert np.all(np.isfinite(r)) and np.max(np.abs(r[4:-2] - 2)) < 0.1 and np.max(np.abs(r - 2)) < 0.3
    assert np.all(np.isnan(shape.mean_curvature_radius(rho[2:7], z[2:7])))  # 3 bins with nodes


def test_profile_of_the_undeformed_sphere(sphere_p2, comm):
    from dolfinx import fem
    V = fem.functionspace(sphere_p2.mesh, ("Lagrange", 2, (3,)))
    X, x = shape.owned_nodes(V)
    p = shape.axisymmetric_profile(X, x, np.array([0, 0, 1.0]), nbins=16, comm=comm, centre_ref=np.zeros(3))
    assert np.all(p["count"] > 0)
    assert np.max(np.abs(p["r"] - 1)) < 1e-12 and np.max(p["r_spread"]) < 1e-12
    rH = shape.mean_curvature_radius(p["rho"], p["z"])
    assert np.max(np.abs(rH[2:-2] - 1)) < 0.02
    # a rigid translation changes nothing
    p2 = shape.axisymmetric_profile(X, x + np.array([0.3, -0.1, 0.2]), np.array([0, 0, 1.0]), nbins=16, comm=comm,
                                    centre_ref=np.zeros(3))
    assert np.allclose(p2["rho"], p["rho"]) and np.allclose(p2["z"], p["z"])


@pytest.mark.parallel
def test_symmetry_lost_only_for_a_non_axisymmetric_shape(sphere_p2, comm):
    from dolfinx import fem
    V = fem.functionspace(sphere_p2.mesh, ("Lagrange", 2, (3,)))
    X, _ = shape.owned_nodes(V)
    p0, kw = np.array([0, 0, 1.0]), {"nbins": 16, "comm": comm, "centre_ref": np.zeros(3)}
    th, ph = np.arccos(np.clip(X[:, 2], -1, 1)), np.arctan2(X[:, 1], X[:, 0])
    # axisymmetric: a radial bulge around the equator and a stretch along the axis
    x_sym = X * (1 + 0.2 * np.sin(th) ** 8)[:, None] * np.array([1, 1, 1.3])
    assert shape.symmetry_lost(shape.axisymmetric_profile(X, x_sym, p0, **kw)) is None
    # three dents below the equator (θ ≈ 2): a node 0.1 R off its meridian profile there
    dent = 0.1 * np.exp(-((th - 2.0) / 0.3) ** 2) * np.cos(3 * ph)
    lost = shape.symmetry_lost(shape.axisymmetric_profile(X, X * (1 + dent)[:, None], p0, **kw))
    assert lost is not None
    assert 0.07 < lost[0] < 0.12 and abs(lost[1] - 2.0) < 0.2


def test_azimuthal_pattern_finds_the_mode_and_ignores_a_translation():
    """Radial bumps a cos 5φ on a band around the equator, plus a sideways translation
    (which alone would read as m = 1): the equator's dominant mode is 5 with amplitude a."""
    n = 4000
    k = np.arange(n) + 0.5
    theta, phi = np.arccos(1 - 2 * k / n), np.pi * (1 + 5 ** 0.5) * k   # Fibonacci sphere
    X = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    a = 0.02
    bump = a * np.cos(5 * phi) * np.exp(-((theta - np.pi / 2) / 0.3) ** 2)
    x = X * (1 + bump)[:, None] + np.array([0.1, -0.05, 0.2])
    rings = shape.azimuthal_pattern(X, x, np.array([0, 0, 1.0]), width=0.05)
    eq = min(rings, key=lambda r: abs(r["theta"] - np.pi / 2))
    assert eq["dominant"] == 5 and eq["modes"][5] == pytest.approx(a, rel=0.05)
    assert eq["modes"][1] < 0.05 * a                     # the translation is gone
    assert all(r["modes"].size - 1 <= r["nodes"] // 3 for r in rings)
    flat = shape.azimuthal_pattern(X, X * 1.1, np.array([0, 0, 1.0]), width=0.05)
    assert max(r["modes"][1:].max() for r in flat) < 1e-5  # axisymmetric (u_r = 0.1): no mode
