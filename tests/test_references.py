"""Checks of the reference solutions in shellwave.verify.references (pure numpy/scipy, fast)."""

from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import quad, solve_ivp

from shellwave.verify import references as ref

# ---------------------------------------------------------------------------
# telegraph equation on the sphere
# ---------------------------------------------------------------------------

TEL = dict(R=1.0, gamma=1.0, alpha=0.5, sigma=0.2)


def _fv_telegraph(c0, v0, N: int, t: float, *, R: float, gamma: float,
                  alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Independent solver: conservative finite volumes in theta (nodes j*pi/N, half
    cells at the poles, exact cell areas) + solve_ivp(DOP853, rtol 1e-10).
    Returns nodes, c(t) at the nodes and the cell areas / 2 pi R^2."""
    h = np.pi / N
    th = h * np.arange(N + 1)
    faces = np.clip(h * (np.arange(N + 2) - 0.5), 0.0, np.pi)
    area = np.cos(faces[:-1]) - np.cos(faces[1:])
    flux = np.sin(faces[1:-1]) / h
    main = np.zeros(N + 1)
    main[:-1] -= flux
    main[1:] -= flux
    lap = sp.diags([flux / area[1:], main / area, flux / area[:-1]], [-1, 0, 1],
                   format="csr") * (gamma / R) ** 2

    def rhs(_, y):
        c, v = y[:N + 1], y[N + 1:]
        return np.concatenate([v, lap @ c - alpha * v])

    sol = solve_ivp(rhs, (0.0, t), np.concatenate([c0(th), v0(th)]), method="DOP853",
                    rtol=1e-10, atol=1e-12)    # results unchanged vs rtol 1e-13
    assert sol.success
    return th, sol.y[:N + 1, -1], area


def _fv_richardson(c0, v0, N: int, t: float, **kw):
    th, c1, area = _fv_telegraph(c0, v0, N, t, **kw)
    _, c2, _ = _fv_telegraph(c0, v0, 2 * N, t, **kw)
    return th, c1, c2[::2], (4.0 * c2[::2] - c1) / 3.0, area


def _gauss(th, R=TEL["R"], sigma=TEL["sigma"]):
    return np.exp(-(R * th) ** 2 / (2 * sigma**2))


def _l2(err, exact, area):
    return np.sqrt(np.sum(area * err**2) / np.sum(area * exact**2))


@pytest.mark.parametrize("R,sigma,outgoing", [(2.0, 0.1, False), (1.0, 0.1, False),
                                              (2.0, 0.6, False), (1.0, 0.2, True)])
def test_telegraph_reproduces_initial_gaussian(R, sigma, outgoing):
    th = np.linspace(0.0, np.pi, 20001)
    c = ref.telegraph_sphere(th, 0.0, R=R, gamma=1.0, alpha=0.5, sigma=sigma,
                             outgoing=outgoing)
    assert np.max(np.abs(c - np.exp(-(R * th) ** 2 / (2 * sigma**2)))) < 1e-12


@pytest.mark.parametrize("l", [0, 1, 7])
@pytest.mark.parametrize("alpha_kind", ["zero", "tiny", "under", "critical", "over"])
def test_damped_mode_factors_match_ode(l, alpha_kind):
    R, gamma = 1.3, 0.8
    w0 = gamma * np.sqrt(l * (l + 1)) / R
    alpha = {"zero": 0.0, "tiny": 1e-13, "under": 0.3, "critical": 2 * w0,
             "over": 10 * w0 + 0.5}[alpha_kind]
    for t in (0.7, 3.0):
        G0, G1 = ref.damped_mode_factors(np.array([l]), t, R=R, gamma=gamma, alpha=alpha)
        for y0, G in (([1.0, 0.0], G0), ([0.0, 1.0], G1)):
            sol = solve_ivp(lambda _, y: [y[1], -alpha * y[1] - w0**2 * y[0]], (0, t), y0,
                            method="DOP853", rtol=1e-13, atol=1e-15)
            assert abs(G[0] - sol.y[0, -1]) < 1e-10


def test_l1_mode_is_damped_cosine():
    R, gamma, alpha, t = 1.5, 0.7, 0.4, 2.3
    th = np.linspace(0, np.pi, 101)
    c = ref.telegraph_sphere_modes(th, t, [0.0, 1.0], [0.0, 0.0], R=R, gamma=gamma, alpha=alpha)
    beta = alpha / 2
    om = np.sqrt(2 * gamma**2 / R**2 - beta**2)
    a = np.exp(-beta * t) * (np.cos(om * t) + beta / om * np.sin(om * t))
    assert np.max(np.abs(c - a * np.cos(th))) < 1e-14


def test_telegraph_vs_finite_volumes_smooth():
    """c_t(.,0) = 0: smooth data, FV (N=1000, 2000) + Richardson is ~1e-9 accurate."""
    t = 0.3
    th, _, _, rich, _ = _fv_richardson(_gauss, np.zeros_like, 1000, t, R=1.0, gamma=1.0,
                                       alpha=0.5)
    exact = ref.telegraph_sphere(th, t, outgoing=False, **TEL)
    assert np.max(np.abs(rich - exact)) < 1e-6          # measured 1.8e-9


def test_telegraph_modes_vs_finite_volumes_smooth_velocity():
    """Velocity propagator with a smooth (Gaussian) c_t(.,0) and c(.,0) = 0."""
    t = 0.4
    th, _, _, rich, _ = _fv_richardson(np.zeros_like, _gauss, 1000, t, R=1.0, gamma=1.0,
                                       alpha=0.5)
    b = ref.legendre_coefficients(_gauss, 60, theta_cut=12 * TEL["sigma"])
    exact = ref.telegraph_sphere_modes(th, t, np.zeros(1), b, R=1.0, gamma=1.0, alpha=0.5)
    assert np.max(np.abs(rich - exact)) < 1e-6


def test_telegraph_vs_finite_volumes_outgoing():
    """Outgoing data gamma s/sigma^2 c has a conical point at the pole, so the FV
    solver converges at ~h^1.7 near the front; check its error shrinks towards the
    series and the Richardson value agrees to 1e-6 (L2) / 5e-6 (max)."""
    t = 0.3

    def v0(th):
        return TEL["gamma"] * TEL["R"] * th / TEL["sigma"] ** 2 * _gauss(th)

    th, c1, c2, rich, area = _fv_richardson(_gauss, v0, 2000, t, R=1.0, gamma=1.0, alpha=0.5)
    exact = ref.telegraph_sphere(th, t, outgoing=True, **TEL)
    e1, e2 = _l2(c1 - exact, exact, area), _l2(c2 - exact, exact, area)
    assert e2 < e1 / 3.5                                # measured 1.6e-6 / 6.1e-6
    assert _l2(rich - exact, exact, area) < 1e-6        # measured 5.5e-7
    assert np.max(np.abs(rich - exact)) < 5e-6          # measured 3.0e-6


@pytest.mark.parametrize("alpha", [0.5, 0.0])
@pytest.mark.parametrize("outgoing", [False, True])
def test_telegraph_total_follows_law(alpha, outgoing):
    R, gamma, sigma = 1.2, 0.9, 0.25
    kw = dict(R=R, gamma=gamma, alpha=alpha, sigma=sigma, outgoing=outgoing)
    c0_tot = 2 * np.pi * R**2 * quad(lambda th: np.exp(-(R * th) ** 2 / (2 * sigma**2))
                                     * np.sin(th), 0, np.pi, epsabs=1e-15, epsrel=1e-13)[0]
    v0_tot = 0.0
    if outgoing:
        v0_tot = 2 * np.pi * R**2 * quad(lambda th: gamma * R * th / sigma**2
                                         * np.exp(-(R * th) ** 2 / (2 * sigma**2))
                                         * np.sin(th), 0, np.pi, epsabs=1e-15,
                                         epsrel=1e-13)[0]
    x, w = np.polynomial.legendre.leggauss(16)
    edges = np.linspace(0, np.pi, 201)
    th = ((edges[:-1] + edges[1:])[:, None] / 2 + np.diff(edges)[:, None] / 2 * x).ravel()
    wt = (np.diff(edges)[:, None] / 2 * w).ravel()
    for t in (0.0, 0.5, 2.0):
        law = ref.total_concentration_law(t, c0_tot, v0_tot, alpha)
        total = ref.telegraph_sphere_total(t, **kw)
        integral = 2 * np.pi * R**2 * np.sum(wt * np.sin(th) * ref.telegraph_sphere(th, t, **kw))
        assert abs(total - law) < 1e-12 * c0_tot
        assert abs(integral - law) < 1e-8 * c0_tot


def test_total_concentration_law_limits():
    assert ref.total_concentration_law(2.0, 1.0, 0.5, 0.0) == pytest.approx(2.0, rel=1e-15)
    assert ref.total_concentration_law(2.0, 1.0, 0.5, 1e-14) == pytest.approx(2.0, rel=1e-12)
    assert ref.total_concentration_law(1e3, 1.0, 0.5, 2.0) == pytest.approx(1.25, rel=1e-15)


# ---------------------------------------------------------------------------
# Nagumo / FitzHugh-Nagumo
# ---------------------------------------------------------------------------


def test_nagumo_profile_solves_pde():
    D, a, t, h = 0.04, 0.1, 3.0, 1e-3
    x = np.linspace(-2, 2, 81)
    u = ref.nagumo_front_profile(x, t, D, a)
    u_t = (ref.nagumo_front_profile(x, t + h, D, a) - ref.nagumo_front_profile(x, t - h, D, a)) / (2 * h)
    u_xx = (ref.nagumo_front_profile(x + h, t, D, a) - 2 * u
            + ref.nagumo_front_profile(x - h, t, D, a)) / h**2
    assert np.max(np.abs(u_t - D * u_xx - u * (1 - u) * (u - a))) < 1e-5


def test_nagumo_front_speed_from_simulation():
    """FHN machinery with eps = 0 (w = 0) is the Nagumo equation with a = nu."""
    D, a = 0.04, 0.1
    out = ref.fhn_pulse_speed_1d(gamma=np.sqrt(D), nu=a, eps=0.0, length=40.0,
                                 stations=(10.0, 30.0), dx=0.1, dt=0.1)
    exact = ref.nagumo_front_speed(D, a)
    assert abs(out["speed"] / exact - 1) < 1e-2           # the spec
    assert abs(out["speed"] / exact - 1) < 1e-5           # measured 1.6e-7


def test_fhn_pulse_speed_and_width():
    t0 = time.perf_counter()
    out = ref.fhn_pulse_speed_1d()
    elapsed = time.perf_counter() - t0
    assert abs(out["speed"] / 0.1385 - 1) < 1e-2
    assert abs(out["width"] - 5.4) < 0.05
    assert out["speed_err"] / out["speed"] < 2e-4         # fine run vs Richardson
    assert abs(out["speed_fine"] - out["speed_coarse"]) / out["speed"] < 1e-3
    assert elapsed < 10.0


def test_fhn_uniform_period():
    period = ref.fhn_uniform_period(-0.01, 1e-4, 0.005)
    assert abs(period - 276) < 3
    # the relaxation cycle is much slower than the linear focus (2 pi/Im lambda ~ 89)
    lam = np.linalg.eigvals([[0.01, -1.0], [0.005, -0.005 * 1e-4]])
    assert period > 2.5 * 2 * np.pi / abs(lam[0].imag)
