"""Surface chemistry: exact modes, schemes, reuse, failures and stiff/extreme cases."""

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem

from shellwave.physics.reaction_diffusion import FitzHughNagumo, Telegraph
from shellwave.solvers.chemistry import SurfaceChemistry
from shellwave.errors import InputError, SolverError


def _damped(t, omega2, alpha):
    """a'' + α a' + ω² a = 0, a(0) = 1, a'(0) = 0 (under- or overdamped)."""
    disc = alpha**2 / 4 - omega2
    if disc < 0:
        wd = math.sqrt(-disc)
        return math.exp(-alpha * t / 2) * (math.cos(wd * t) + alpha / (2 * wd) * math.sin(wd * t))
    s = math.sqrt(disc)
    r1, r2 = -alpha / 2 + s, -alpha / 2 - s
    return (r2 * math.exp(r1 * t) - r1 * math.exp(r2 * t)) / (r2 - r1)


def _mode_error(chem, amplitude):
    """L2 error against c = amplitude · z (the l = 1 mode on the unit sphere)."""
    z = ufl.SpatialCoordinate(chem.mesh)[2]
    e = fem.assemble_scalar(fem.form((chem.c - amplitude * z) ** 2 * chem.dx))
    return math.sqrt(chem.mesh.comm.allreduce(e))


def _run_mode(surface, *, scheme, degree, dt, T, alpha=0.0, petsc_options=None, prefix="chem_"):
    chem = SurfaceChemistry(surface.mesh, Telegraph(gamma=1.0, alpha=alpha), dt=dt, degree=degree, scheme=scheme,
                            petsc_options=petsc_options, prefix=prefix)
    chem.set_initial(lambda x: x[2])
    for _ in range(round(T / dt)):
        chem.step()
    return chem, _mode_error(chem, _damped(chem.t, 2.0, alpha))


@pytest.mark.parallel
def test_cn_p2_l1_mode_and_jacobian_reuse(sphere_p2):
    chem, err = _run_mode(sphere_p2, scheme="cn", degree=2, dt=0.01, T=1.0, alpha=0.1)
    assert err < 2e-4, err
    # a linear problem at fixed dt: one Jacobian (and one LU factorisation) for the whole run
    assert chem.jacobian_assemblies == 1
    chem.geometry_changed()
    chem.step()
    assert chem.jacobian_assemblies == 2


def test_petsc_options_select_the_scheme(sphere_p2):
    _, err_cn = _run_mode(sphere_p2, scheme="cn", degree=2, dt=0.02, T=1.0)
    _, err_be = _run_mode(sphere_p2, scheme="cn", degree=2, dt=0.02, T=1.0, prefix="be_",
                          petsc_options={"ts_type": "beuler"})
    # backward Euler is first order: far less accurate at the same dt
    assert err_be > 20 * err_cn, (err_be, err_cn)


def test_leapfrog_p1_l1_mode(sphere_p1):
    chem, err = _run_mode(sphere_p1, scheme="leapfrog", degree=1, dt=0.01, T=1.0)
    assert err < 1e-2, err
    assert chem._integrator.dt_max > 0.01


def test_leapfrog_refuses_dt_above_cfl(sphere_p1):
    with pytest.raises(SolverError, match="stability bound"):
        SurfaceChemistry(sphere_p1.mesh, Telegraph(), dt=1.0, degree=1, scheme="leapfrog")


def test_leapfrog_refuses_p2(sphere_p2):
    with pytest.raises(InputError, match="chemistry.degree"):
        SurfaceChemistry(sphere_p2.mesh, Telegraph(), dt=0.01, degree=2, scheme="leapfrog")


@pytest.mark.parametrize("scheme", ["imex", "leapfrog"])
def test_scheme_model_mismatch_rejected(sphere_p2, scheme):
    model = Telegraph() if scheme == "imex" else FitzHughNagumo()
    with pytest.raises(InputError, match="chemistry.scheme"):
        SurfaceChemistry(sphere_p2.mesh, model, dt=0.01, degree=1, scheme=scheme)


def test_cn_conserves_energy_without_damping(sphere_p2):
    """α = 0: CN conserves ½ vᵀMv + ½ γ² cᵀKc exactly (it is a symplectic quadratic invariant)."""
    chem = SurfaceChemistry(sphere_p2.mesh, Telegraph(gamma=1.0, alpha=0.0), dt=0.05, degree=2, scheme="cn")
    chem.set_initial(lambda x: np.exp(-((x[2] - 1) ** 2) / 0.1), lambda x: x[0] * x[1])
    c, v = chem.c, chem.second
    energy = fem.form(0.5 * (v * v + ufl.inner(ufl.grad(c), ufl.grad(c))) * chem.dx)
    E = lambda: chem.mesh.comm.allreduce(fem.assemble_scalar(energy))  # noqa: E731
    E0 = E()
    for _ in range(100):
        chem.step()
    assert abs(E() - E0) / E0 < 1e-9


def test_overdamped_telegraph_matches_exact_mode(sphere_p2):
    """Large α: the mode decays without oscillation, at the slow root ≈ -ω²/α."""
    chem, err = _run_mode(sphere_p2, scheme="cn", degree=2, dt=0.05, T=5.0, alpha=50.0)
    amp = _damped(chem.t, 2.0, 50.0)
    assert 0.6 < amp < 1.0  # still large: the test sees the slow decay, not zero
    assert err < 1e-3 * amp, err


def test_fine_mesh_coarse_dt_cn_stays_bounded(sphere_p1):
    """dt 50× the explicit bound: CN stays stable (energy does not grow); leapfrog refuses."""
    chem = SurfaceChemistry(sphere_p1.mesh, Telegraph(gamma=1.0, alpha=0.001), dt=0.5, degree=1, scheme="cn")
    chem.set_initial(lambda x: np.exp(-(x[0] ** 2 + x[1] ** 2) / 0.02) * (x[2] > 0))
    m0 = chem.c.x.petsc_vec.norm()
    for _ in range(40):
        chem.step()
    assert np.isfinite(chem.c.x.array).all()
    assert chem.c.x.petsc_vec.norm() < 2 * m0
    with pytest.raises(SolverError, match="stability bound"):
        SurfaceChemistry(sphere_p1.mesh, Telegraph(), dt=0.5, degree=1, scheme="leapfrog")


def test_stiff_reaction_implicit_stable_explicit_stops(sphere_p2):
    """c(0) = 5: reaction slope f'(c) ≈ -3c² = -75, so dt = 0.1 is far beyond the explicit
    reaction bound. Fully implicit BDF2 decays to the excited state; IMEX stops with a reason."""
    model = FitzHughNagumo(gamma=0.2, nu=0.1, kappa=1e-4, eps=1e-6)
    implicit = SurfaceChemistry(sphere_p2.mesh, model, dt=0.1, degree=1, scheme="bdf2")
    implicit.set_initial(lambda x: 5.0 + 0 * x[0])
    for _ in range(50):
        implicit.step()
    # uniform state: the PDE reduces to the ODE c' = f(c) - w with w = O(ε t)
    from scipy.integrate import solve_ivp
    ode = solve_ivp(lambda t, y: [model.reaction(y[0])], (0.0, implicit.t), [5.0], rtol=1e-12, atol=1e-12)
    c = implicit.c.x.array
    assert np.isfinite(c).all() and np.allclose(c, ode.y[0, -1], atol=2e-3), (c.max(), ode.y[0, -1])

    imex = SurfaceChemistry(sphere_p2.mesh, model, dt=0.1, degree=1, scheme="imex", prefix="imex_")
    imex.set_initial(lambda x: 5.0 + 0 * x[0])
    with pytest.raises(SolverError, match="non-finite"):
        for _ in range(200):
            imex.step()


def test_newton_failure_reports_reason(sphere_p2):
    model = FitzHughNagumo()
    chem = SurfaceChemistry(sphere_p2.mesh, model, dt=0.5, degree=1, scheme="bdf2", prefix="fail_",
                            petsc_options={"snes_max_it": 1, "snes_rtol": 1e-30, "snes_atol": 1e-300,
                                           "snes_stol": 0.0})
    chem.set_initial(lambda x: np.exp(-((x[2] - 1) ** 2) / 0.1))
    with pytest.raises(SolverError, match="DIVERGED"):
        chem.step()


def test_tiny_eps_fhn_imex_stays_bounded(sphere_p2):
    """ε → 1e-8 decouples w; the pulse is a bistable front and c stays in [ν - δ, 1 + δ]."""
    model = FitzHughNagumo(gamma=0.2, nu=-0.01, kappa=1e-4, eps=1e-8)
    chem = SurfaceChemistry(sphere_p2.mesh, model, dt=0.2, degree=1, scheme="imex")
    chem.set_initial(lambda x: (x[2] > 0.8).astype(float))
    for _ in range(50):
        chem.step()
    c = chem.c.x.array
    assert np.isfinite(c).all() and c.min() > -0.1 and c.max() < 1.1


def _factor(chem):
    it = chem._integrator
    ksp = it.ksp if hasattr(it, "ksp") else it.ts.getSNES().getKSP()
    return ksp.getPC().getFactorMatrix()


@pytest.mark.parallel
@pytest.mark.parametrize("scheme", ["cn", "imex"])
def test_factor_options_reach_the_chemistry_lu(sphere_p2, scheme):
    """A scene's chem_mat_mumps_* options (read by the factor at its first factorisation, inside
    a step) configure it; they used to be in the database only while the TS/KSP read its own."""
    if scheme == "cn":  # the models and degrees of the tests above: no extra compile
        model, degree = Telegraph(gamma=1.0, alpha=0.0), 2
    else:
        model, degree = FitzHughNagumo(gamma=0.2, nu=-0.01, kappa=1e-4, eps=1e-8), 1
    chem = SurfaceChemistry(sphere_p2.mesh, model, dt=0.01, degree=degree, scheme=scheme,
                            petsc_options={"mat_mumps_icntl_14": 45})
    chem.set_initial(lambda x: x[2])
    chem.step()
    assert _factor(chem).getMumpsIcntl(14) == 45


def test_unstable_imex_step_says_so(sphere_p2):
    """A step far beyond the explicit reaction's bound blows up; it stops with a reason that names
    the fix instead of writing the overflow (the model of the test above: no extra compile)."""
    model = FitzHughNagumo(gamma=0.2, nu=-0.01, kappa=1e-4, eps=1e-8)
    chem = SurfaceChemistry(sphere_p2.mesh, model, dt=50.0, degree=1, scheme="imex")
    chem.set_initial(lambda x: (x[2] > 0.8).astype(float))
    with pytest.raises(SolverError, match="unstable at dt=50; reduce time.dt"):
        for _ in range(40):
            chem.step()


def _integrals(chem, fields):
    from mpi4py import MPI
    return [chem.mesh.comm.allreduce(fem.assemble_scalar(fem.form(chem.g.area * f * chem.dx)), op=MPI.SUM)
            for f in fields]


def test_fhn_carry_with_area_concentrates_c_and_w_and_its_history(sphere_p2):
    """coupling.wave_form = 'conservative' for FHN: across a change of the geometry c, w and IMEX
    BDF2's yⁿ⁻¹ keep their amounts ∫ q φ dA for every φ. Uniform dilation by λ (exact on the P2
    sphere) divides them by λ²; a non-uniform one keeps ∫ c dA and ∫ w dA; BDF2 is not restarted."""
    mesh = sphere_p2.mesh
    u = fem.Function(fem.functionspace(mesh, ("Lagrange", 2, (3,))))
    chem = SurfaceChemistry(mesh, FitzHughNagumo(), dt=0.5, degree=1, displacement=u)
    chem.set_initial(lambda x: 0.5 + 0.3 * x[2], lambda x: 0.02 + 0.01 * x[0])
    for _ in range(2):
        chem.step()
    integ = chem._integrator
    before = [chem.c.x.array.copy(), chem.second.x.array.copy(), integ.x_prev.getArray().copy()]
    steps = integ.steps
    lam = 0.9
    u.interpolate(lambda x: (lam - 1.0) * x)
    chem.geometry_changed()
    chem.carry_with_area(np.zeros_like(u.x.array))
    after = [chem.c.x.array, chem.second.x.array, integ.x_prev.getArray()]
    for b, a in zip(before, after):
        assert np.allclose(a, b / lam**2, rtol=1e-9, atol=0), np.max(np.abs(a - b / lam**2))
    assert np.allclose(integ.x.getArray(), chem.state.x.petsc_vec.getArray(), rtol=0, atol=0)
    assert integ.steps == steps  # the step after the carry is a BDF2 step, not a restart
    # non-uniform: the amounts stay, the densities change
    u_before = u.x.array.copy()
    totals = _integrals(chem, (chem.c, chem.second))
    c_before = chem.c.x.array.copy()
    u.interpolate(lambda x: (lam - 1.0) * x + 0.2 * np.array([x[0] * x[2], 0 * x[0], -x[2] ** 2]))
    chem.geometry_changed()
    chem.carry_with_area(u_before)
    assert np.allclose(_integrals(chem, (chem.c, chem.second)), totals, rtol=1e-9, atol=0)
    assert np.max(np.abs(chem.c.x.array - c_before)) > 1e-2
    chem.step()
    assert np.all(np.isfinite(chem.c.x.array))


@pytest.mark.parametrize("rate", ["outgoing", "literal", "rest"])
def test_initial_rates_as_documented(rate):
    """chemistry.initial_rate: c_t(s, 0) for the three readings of the initial data (docs/model.md §1.4)."""
    from shellwave.physics.reaction_diffusion import gaussian_pulse

    s = np.linspace(0.0, 1.0, 11)
    sigma, C0, gamma = 0.2, 1.5, 2.0
    c0, v0 = gaussian_pulse(lambda x: x, sigma=sigma, C0=C0, gamma=gamma, rate=rate)
    g = C0 * np.exp(-s**2 / (2 * sigma**2))
    assert np.allclose(c0(s), g)
    expected = {"outgoing": gamma * s / sigma**2 * g, "literal": s * g, "rest": 0 * s}[rate]
    assert np.allclose(v0(s), expected, rtol=1e-14, atol=0)
    # outgoing is -γ ∂_s c: check against a centred difference
    if rate == "outgoing":
        h = 1e-6
        assert np.allclose(v0(s[1:-1]), -gamma * (c0(s[1:-1] + h) - c0(s[1:-1] - h)) / (2 * h), rtol=1e-6)


def test_initial_rate_refused_when_unknown():
    from shellwave.config.scenes import from_dict

    with pytest.raises(InputError, match=r"chemistry.initial_rate.*outgoing.*literal.*rest"):
        from_dict({"name": "x", "chemistry": {"initial_rate": "inward"}})
