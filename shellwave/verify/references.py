"""Exact / high-accuracy reference solutions for verifying the finite-element solvers.

Pure numpy/scipy (no dolfinx), so the references can be checked on their own
(``tests/test_references.py``) and then trusted when the FE results are compared
against them.

Contents
--------
* Damped wave ("telegraph") equation on a sphere, axisymmetric, by an exact
  Legendre-mode expansion: :func:`telegraph_sphere`, :func:`telegraph_sphere_total`,
  :func:`total_concentration_law` (+ the mode-level helpers they are built from).
* Nagumo / FitzHugh-Nagumo travelling waves in 1D: :func:`nagumo_front_speed`,
  :func:`nagumo_front_profile`, :func:`fhn_pulse_speed_1d`, :func:`fhn_uniform_period`.
(Exact geodesics on polyhedra, used in production too, are in ``shellwave.geometry.polyhedra``.)
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable

import numpy as np
from scipy.linalg import lapack
from scipy.integrate import solve_ivp
from scipy.special import roots_legendre

# ---------------------------------------------------------------------------
# 1. Telegraph equation on the sphere
# ---------------------------------------------------------------------------

_GL_ORDER = 32
_GL_X, _GL_W = roots_legendre(_GL_ORDER)
_LMAX_CAP = 20000      # modes for the (slowly converging) outgoing velocity
_LMAX_C_CAP = 1000     # modes for c(.,0); beyond, coefficient round-off (~l^2 eps) dominates


def _theta_nodes(theta_cut: float, lmax: int,
                 max_panel: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes/weights in theta on [0, theta_cut].

    Why theta and not mu = cos(theta): the integrands f(theta) P_l(cos theta) sin(theta)
    are analytic in theta even when f has a conical point at the pole (the
    "outgoing" velocity ~ s), so panel quadrature in theta is spectrally accurate
    for every field we project; in mu such data behaves like sqrt(1 - mu).  Panels
    of width <= 20/(lmax+1) with 32 points each resolve P_l (~cos((l+1/2) theta)) for
    all l <= lmax, and avoid the O(N^2) cost of one huge Gauss rule; ``max_panel``
    additionally bounds the width (e.g. 2 sigma/R to resolve a narrow Gaussian).
    """
    npan = max(1, int(np.ceil(theta_cut * (lmax + 1) / 20.0)),
               int(np.ceil(theta_cut / max_panel)))
    edges = np.linspace(0.0, theta_cut, npan + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[:-1] + edges[1:])
    theta = (mid[:, None] + half[:, None] * _GL_X).ravel()
    weights = (half[:, None] * _GL_W).ravel()
    return theta, weights


def _legendre_sweep(mu: np.ndarray, lmax: int):
    """Yield (l, P_l(mu)) for l = 0..lmax by the three-term recurrence
    (l+1) P_{l+1} = (2l+1) mu P_l - l P_{l-1}, in place (the yielded array is reused)."""
    p_prev = np.ones_like(mu)
    yield 0, p_prev
    if lmax < 1:
        return
    p = mu.copy()
    nxt = np.empty_like(mu)
    yield 1, p
    for l in range(1, lmax):
        np.multiply(mu, p, out=nxt)
        nxt *= (2 * l + 1) / (l + 1)
        p_prev *= -l / (l + 1)
        nxt += p_prev
        p_prev, p, nxt = p, nxt, p_prev
        yield l + 1, p


def legendre_coefficients(values: Callable[[np.ndarray], np.ndarray], lmax: int, *,
                          theta_cut: float = np.pi, max_panel: float = np.inf) -> np.ndarray:
    """Coefficients a_l of f(theta) = sum_l a_l P_l(cos theta), l = 0..lmax.

    a_l = (2l+1)/2 int_0^pi f P_l(cos th) sin th dth, by composite Gauss-Legendre in
    theta on [0, theta_cut] (use theta_cut < pi only when f vanishes to round-off
    beyond it; ``max_panel`` caps the panel width).  P_l comes from the three-term
    recurrence, one vector per l.
    """
    theta, w = _theta_nodes(theta_cut, lmax, max_panel)
    g = w * np.asarray(values(theta), dtype=float) * np.sin(theta)
    coef = np.empty(lmax + 1)
    for l, p in _legendre_sweep(np.cos(theta), lmax):
        coef[l] = np.einsum("i,i->", g, p)   # not BLAS ddot: threaded ddot on short
                                             # vectors is slow on a busy machine
    return coef * (2 * np.arange(lmax + 1) + 1) / 2.0


def legendre_series(coef: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Evaluate sum_l coef[l] P_l(cos theta) by the (stable) forward recurrence."""
    theta = np.asarray(theta, dtype=float)
    coef = np.trim_zeros(np.asarray(coef, dtype=float), "b")
    mu = np.atleast_1d(np.cos(theta))
    out = np.zeros_like(mu)
    tmp = np.empty_like(mu)
    for l, p in _legendre_sweep(mu, coef.size - 1):
        np.multiply(p, coef[l], out=tmp)
        out += tmp
    return out.reshape(theta.shape)


def damped_mode_factors(l: np.ndarray, t: float, *, R: float, gamma: float,
                        alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Propagators (G0, G1) with a(t) = G0 a(0) + G1 a'(0) for a'' + alpha a' + w0^2 a = 0.

    w0^2 = gamma^2 l(l+1)/R^2.  With beta = alpha/2 and d = w0^2 - beta^2:
    under/critically damped (d >= 0): S = e^{-beta t} sin(w t)/w via np.sinc, so
    w -> 0 gives t; overdamped: e^{-beta t} cosh / sinh are rewritten with the slow
    rate lam = beta - kappa = w0^2/(beta+kappa) (no cancellation, no overflow) and
    expm1, so kappa -> 0 and l = 0 (G1 = (1-e^{-alpha t})/alpha, alpha -> 0: t) are
    exact.  G0 = C + beta S, G1 = S.  Assumes alpha >= 0.
    """
    l = np.asarray(l, dtype=float)
    w02 = gamma**2 * l * (l + 1) / R**2
    beta = 0.5 * alpha
    d = w02 - beta**2
    C = np.empty_like(l)
    S = np.empty_like(l)
    osc = d >= 0
    om = np.sqrt(d[osc])
    damp = np.exp(-beta * t)
    C[osc] = damp * np.cos(om * t)
    S[osc] = damp * t * np.sinc(om * t / np.pi)
    over = ~osc
    kap = np.sqrt((beta - np.sqrt(w02[over])) * (beta + np.sqrt(w02[over])))
    slow = w02[over] / (beta + kap)          # beta - kappa >= 0
    C[over] = 0.5 * (np.exp(-slow * t) + np.exp(-(beta + kap) * t))
    S[over] = np.exp(-slow * t) * (-np.expm1(-2.0 * kap * t)) / (2.0 * kap)
    return C + beta * S, S


def telegraph_sphere_modes(theta: np.ndarray, t: float, a0: np.ndarray, v0: np.ndarray, *,
                           R: float, gamma: float, alpha: float) -> np.ndarray:
    """c(theta, t) for c_tt + alpha c_t = gamma^2 Lap c from Legendre coefficients of
    c(.,0) (a0) and c_t(.,0) (v0); exact in time, mode by mode."""
    a0 = np.asarray(a0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    n = max(a0.size, v0.size)
    a0 = np.pad(a0, (0, n - a0.size))
    v0 = np.pad(v0, (0, n - v0.size))
    G0, G1 = damped_mode_factors(np.arange(n), t, R=R, gamma=gamma, alpha=alpha)
    return legendre_series(G0 * a0 + G1 * v0, theta)


def _gaussian_lmax(sigma_r: float, tol: float) -> int:
    """Smallest l beyond which the flat-space estimate of the Gaussian's Legendre
    coefficients, (2l+1) (sigma/R)^2 exp(-l(l+1) (sigma/R)^2 / 2), sums below tol."""
    l = np.arange(1, _LMAX_CAP + 1, dtype=float)
    est = (2 * l + 1) * sigma_r**2 * np.exp(-l * (l + 1) * sigma_r**2 / 2)
    tail = np.cumsum(est[::-1])[::-1]
    ok = np.nonzero(tail < tol)[0]
    return int(l[ok[0]]) if ok.size else _LMAX_CAP


@functools.lru_cache(maxsize=32)
def _telegraph_initial_coefficients(R: float, sigma: float, C0: float, gamma: float,
                                    outgoing: bool, lmax: int | None,
                                    vtol: float) -> tuple[np.ndarray, np.ndarray]:
    """Legendre coefficients of c(.,0) and c_t(.,0), with lmax chosen if not given.

    Choice of lmax: the Legendre coefficients of the Gaussian behave like the heat
    kernel's, a_l ~ C0 (2l+1) (sigma/R)^2 exp(-l(l+1) sigma^2/(2R^2)); lmax is the
    first l where the sum of this estimate beyond l is < 1e-14 C0 (a sup-norm bound
    since |P_l| <= 1; the test checks c(.,0) is reproduced to 1e-12).  Computed
    coefficients are not used for the decision because their round-off floor
    (~1e-15..1e-13, growing with l) would dominate a summed tail.  Because s = R theta,
    the data has a conical point at the antipode of relative height
    exp(-pi^2 R^2/(2 sigma^2)); its tail is added to the estimate and only matters for
    sigma/R >~ 0.4 (then lmax is capped at 1000 and a warning is issued).

    The outgoing velocity gamma s/sigma^2 c is a cone at the pole (s ~ |x|), so its
    coefficients decay only like b_l ~ -(gamma C0 R/sigma^2)/(l(l+1)); the induced
    sup-norm error of c(t) (largest at the wave front s = gamma t) scales like
    C0 (R/sigma)^2 lmax^-3 (worst for small t, when the front is still near the pole;
    prefactors in docs/notes-verification.md), so lmax is raised until
    100 C0 (R/sigma)^2 lmax^-3 < vtol C0.  Exception: when the front refocuses
    at a pole (gamma t ~ k pi R, k >= 1) the tail terms add up in phase there and the
    error reaches the bound sum_{l>lmax} |b_l| / w_l ~ C0 (R/sigma)^2 / (2 lmax^2);
    pass a larger lmax explicitly if that matters.
    """
    sigma_r = sigma / R
    theta_cut = min(np.pi, 12.0 * sigma_r)     # exp(-72) ~ 5e-32: data is zero beyond

    def c0(th: np.ndarray) -> np.ndarray:
        return C0 * np.exp(-(R * th) ** 2 / (2 * sigma**2))

    def v0(th: np.ndarray) -> np.ndarray:
        return gamma * R * th / sigma**2 * c0(th)

    if lmax is None:
        lmax_c = _gaussian_lmax(sigma_r, 1e-14)
        # conical point of c(.,0) at the antipode: slope k in the distance from it
        # gives a_l ~ (-1)^l k/(l(l+1)), i.e. a sup-norm tail k/(lmax+1) there.
        k_anti = np.exp(-np.pi**2 / (2 * sigma_r**2)) * np.pi / sigma_r**2
        lmax_c = max(lmax_c, int(np.ceil(k_anti / 1e-13)))
        if lmax_c > _LMAX_C_CAP:
            warnings.warn(f"telegraph_sphere: sigma/R={sigma_r:.3g} is so broad that the data "
                          f"has a conical point at the antipode; lmax capped at {_LMAX_C_CAP}, "
                          f"sup error of c(.,0) ~{k_anti / _LMAX_C_CAP:.0e} C0", stacklevel=3)
            lmax_c = _LMAX_C_CAP
        lmax_v = int(np.ceil((100.0 * sigma_r**-2 / vtol) ** (1.0 / 3.0))) if outgoing else 0
        if lmax_v > _LMAX_CAP:
            warnings.warn(f"telegraph_sphere: outgoing data with sigma/R={sigma_r:.3g} needs "
                          f"lmax={lmax_v} for vtol={vtol:g}; capped at {_LMAX_CAP}", stacklevel=3)
            lmax_v = _LMAX_CAP
    else:
        lmax_c = lmax_v = lmax
    n = max(lmax_c, lmax_v) + 1
    a = np.zeros(n)
    a[:lmax_c + 1] = legendre_coefficients(c0, lmax_c, theta_cut=theta_cut,
                                           max_panel=2 * sigma_r)
    b = np.zeros(n)
    if outgoing:
        b[:lmax_v + 1] = legendre_coefficients(v0, lmax_v, theta_cut=theta_cut,
                                               max_panel=2 * sigma_r)
    a.flags.writeable = False
    b.flags.writeable = False
    return a, b


def telegraph_sphere(theta: np.ndarray, t: float, *, R: float, gamma: float, alpha: float,
                     sigma: float, C0: float = 1.0, outgoing: bool = True,
                     lmax: int | None = None, vtol: float = 1e-8) -> np.ndarray:
    """Axisymmetric solution of c_tt + alpha c_t = gamma^2 Lap c on the sphere of radius R.

    theta: polar angle from the origin point (north pole).  Initial data
    c(theta,0) = C0 exp(-s^2/(2 sigma^2)), s = R theta, and c_t(theta,0) =
    -gamma d_s c = gamma s/sigma^2 c if ``outgoing`` (a ring launched outwards at the
    wave speed gamma) else 0.  Each Legendre mode P_l(cos theta) (Lap eigenvalue
    -l(l+1)/R^2) evolves as an exact damped oscillator, so the only error is the
    truncation at lmax (see :func:`_telegraph_initial_coefficients`: < 1e-13 C0 for
    c(.,0); for outgoing data ~vtol C0, limited by the conical point of c_t(.,0) at
    the pole, except close to refocusing at a pole, t ~ k pi R/gamma, where it rises
    to ~C0 (R/sigma)^2/(2 lmax^2)).  Cost ~ lmax x len(theta); coefficients are cached,
    so repeated calls at many t are cheap.
    """
    a, b = _telegraph_initial_coefficients(float(R), float(sigma), float(C0), float(gamma),
                                           bool(outgoing), lmax, float(vtol))
    return telegraph_sphere_modes(theta, t, a, b, R=R, gamma=gamma, alpha=alpha)


def total_concentration_law(t: float | np.ndarray, C0_total: float, V0_total: float,
                            alpha: float) -> float | np.ndarray:
    """C(t) solving C'' + alpha C' = 0, C(0) = C0_total, C'(0) = V0_total.

    Integrating the telegraph equation over a closed surface kills the Laplacian, so
    the total amount obeys this ODE: C = C0 + V0 (1 - e^{-alpha t})/alpha (-> C0 + V0 t
    as alpha -> 0, evaluated without cancellation via expm1).
    """
    t = np.asarray(t, dtype=float)
    if alpha == 0.0:
        out = C0_total + V0_total * t
    else:
        out = C0_total + V0_total * (-np.expm1(-alpha * t)) / alpha
    return out if out.ndim else float(out)


def telegraph_sphere_total(t: float | np.ndarray, *, R: float, gamma: float, alpha: float,
                           sigma: float, C0: float = 1.0, outgoing: bool = True,
                           lmax: int | None = None, vtol: float = 1e-8) -> float | np.ndarray:
    """Total amount int c dA over the sphere for :func:`telegraph_sphere`.

    int c dA = R^2 int_0^2pi int_{-1}^1 c dmu dphi = 2 pi R^2 sum_l a_l int P_l dmu
    = 4 pi R^2 a_0(t), since int_{-1}^1 P_l dmu = 2 delta_l0; a_0 obeys the l = 0
    oscillator, i.e. :func:`total_concentration_law` with totals 4 pi R^2 a_0(0),
    4 pi R^2 b_0(0).
    """
    a, b = _telegraph_initial_coefficients(float(R), float(sigma), float(C0), float(gamma),
                                           bool(outgoing), lmax, float(vtol))
    area = 4.0 * np.pi * R**2
    return total_concentration_law(t, area * a[0], area * b[0], alpha)


# ---------------------------------------------------------------------------
# 2. Nagumo / FitzHugh-Nagumo travelling waves in 1D
# ---------------------------------------------------------------------------


def nagumo_front_speed(D: float, a: float) -> float:
    """Exact speed sqrt(D/2) (1 - 2a) of the front of u_t = D u_xx + u(1-u)(u-a).

    Valid for the bistable case 0 < a < 1/2 and, for steep initial data, also for
    -1/2 < a <= 0 where this pushed front outruns the linear (KPP) speed 2 sqrt(-a D).
    """
    return float(np.sqrt(D / 2.0) * (1.0 - 2.0 * a))


def nagumo_front_profile(x: np.ndarray, t: float, D: float, a: float,
                         x0: float = 0.0) -> np.ndarray:
    """Exact travelling front 1/(1 + exp((x - x0 - c t)/sqrt(2D))), c = nagumo_front_speed;
    u = 1 behind (x < x0 + c t), u = 0 ahead."""
    c = nagumo_front_speed(D, a)
    z = (np.asarray(x, dtype=float) - x0 - c * t) / np.sqrt(2.0 * D)
    return 0.5 * (1.0 - np.tanh(0.5 * z))          # = 1/(1+e^z) without overflow


def _cubic_crossing(x4: np.ndarray, y4: np.ndarray, level: float) -> float:
    """Root of the cubic through 4 samples in their middle interval (x4[1], x4[2]).

    Why cubic: linear interpolation of crossing times/positions has an O(h^2) error
    whose sign depends on where the crossing falls in the cell, which would spoil
    the Richardson extrapolation; the cubic's O(h^4) error is negligible.
    """
    poly = np.polynomial.Polynomial.fit(x4, np.asarray(y4) - level, 3)
    lo, hi = x4[1], x4[2]
    roots = poly.roots()
    roots = roots[np.abs(roots.imag) < 1e-12 * max(1.0, abs(hi - lo))].real
    inside = roots[(roots >= lo - 1e-9 * (hi - lo)) & (roots <= hi + 1e-9 * (hi - lo))]
    if inside.size == 0:       # cubic wiggles out: fall back to the linear estimate
        y1, y2 = y4[1] - level, y4[2] - level
        return float(lo + (hi - lo) * y1 / (y1 - y2))
    return float(inside[np.argmin(np.abs(inside - 0.5 * (lo + hi)))])


def _level_crossings(y: np.ndarray, level: float, upward: bool) -> np.ndarray:
    """Indices i with y[i] < level <= y[i+1] (upward) or y[i] >= level > y[i+1]."""
    if upward:
        return np.nonzero((y[:-1] < level) & (y[1:] >= level))[0]
    return np.nonzero((y[:-1] >= level) & (y[1:] < level))[0]


def _crossing_at(xs: np.ndarray, ys: np.ndarray, i: int, level: float) -> float:
    """Cubic crossing in the interval (xs[i], xs[i+1]), using the neighbours i-1, i+2."""
    j = int(np.clip(i - 1, 0, len(xs) - 4))
    return _cubic_crossing(xs[j:j + 4], ys[j:j + 4], level) if j == i - 1 else \
        float(xs[i] + (xs[i + 1] - xs[i]) * (level - ys[i]) / (ys[i + 1] - ys[i]))


def _fhn_run_1d(*, gamma: float, nu: float, kappa: float, eps: float, length: float,
                dx: float, dt: float, stations: tuple[float, float], x_init: float,
                t_max: float) -> dict:
    """One SBDF2 run of the 1D FHN cable; returns the front passage times and width.

    c_t = gamma^2 c_xx + c(1-c)(c-nu) - w, w_t = eps (c - kappa w) on [0, length],
    zero flux (ghost-node mirror), c = 1 on [0, x_init], w = 0 initially.  SBDF2:
    (3u^{n+1} - 4u^n + u^{n-1})/(2dt) = D Lap u^{n+1} + 2F(u^n) - F(u^{n-1}), i.e.
    diffusion implicit (tridiagonal LU factored once, LAPACK gttrf/gttrs), reaction
    explicit with second-order extrapolation; the first step is IMEX Euler.  Stops
    two steps after the front (c rising through 1/2) has passed the second station.
    """
    n = int(round(length / dx)) + 1
    dx = length / (n - 1)
    x = dx * np.arange(n)
    D = gamma**2
    i1, i2 = (int(round(s / dx)) for s in stations)
    r = D / dx**2

    def factor(coef: float):
        # coef*I - dt D Lap; Lap rows [1, -2, 1], mirrored ends [-2, 2]
        d = np.full(n, coef + 2 * dt * r)
        dl = np.full(n - 1, -dt * r)
        du = np.full(n - 1, -dt * r)
        du[0] = -2 * dt * r
        dl[-1] = -2 * dt * r
        out = lapack.dgttrf(dl, d, du)
        if out[-1] != 0:
            raise RuntimeError("tridiagonal factorisation failed")
        return out[:-1]

    lu1 = factor(1.0)
    lu2 = factor(1.5)

    def solve(lu, rhs: np.ndarray) -> np.ndarray:
        sol, info = lapack.dgttrs(*lu, rhs)
        return sol

    def react(c: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return c * (1.0 - c) * (c - nu) - w, eps * (c - kappa * w)

    c = np.where(x <= x_init + 1e-12 * dx, 1.0, 0.0)
    w = np.zeros(n)
    fc, fw = react(c, w)
    c_old, w_old, fc_old, fw_old = c, w, fc, fw
    c = solve(lu1, c + dt * fc)
    w = w + dt * fw
    times = [0.0, dt]
    hist = [[c_old[i1], c[i1]], [c_old[i2], c[i2]]]
    steps = 1
    passed2_at = None
    nmax = int(np.ceil(t_max / dt))
    while steps < nmax:
        fc, fw = react(c, w)
        rhs_c = 2.0 * c - 0.5 * c_old + dt * (2.0 * fc - fc_old)
        w_new = (4.0 * w - w_old + 2.0 * dt * (2.0 * fw - fw_old)) / 3.0
        c_old, w_old, fc_old, fw_old = c, w, fc, fw
        c, w = solve(lu2, rhs_c), w_new
        steps += 1
        times.append(steps * dt)
        hist[0].append(c[i1])
        hist[1].append(c[i2])
        if passed2_at is None and hist[1][-2] < 0.5 <= hist[1][-1]:
            passed2_at = steps
        if passed2_at is not None and steps >= passed2_at + 2:
            break
    else:
        raise RuntimeError(f"front did not reach x={stations[1]} by t_max={t_max}")
    times = np.array(times)
    t_cross = []
    for h in hist:
        h = np.array(h)
        k = _level_crossings(h, 0.5, upward=True)
        t_cross.append(_crossing_at(times, h, int(k[0]), 0.5))
    # width of the region c > 1/2 at the final step (pulse: front minus back)
    up = _level_crossings(c, 0.5, upward=True)      # back of a pulse (c rises with x)
    down = _level_crossings(c, 0.5, upward=False)   # front
    x_front = _crossing_at(x, c, int(down[-1]), 0.5)
    behind = up[up < down[-1]]
    x_back = _crossing_at(x, c, int(behind[-1]), 0.5) if behind.size else 0.0
    return {"t1": t_cross[0], "t2": t_cross[1], "x1": x[i1], "x2": x[i2],
            "speed": (x[i2] - x[i1]) / (t_cross[1] - t_cross[0]),
            "width": x_front - x_back, "t_end": times[-1]}


def fhn_pulse_speed_1d(*, gamma: float = 0.2, nu: float = -0.01, kappa: float = 1e-4,
                       eps: float = 0.005, length: float = 60.0, dx: float = 0.05,
                       dt: float = 0.05, stations: tuple[float, float] = (20.0, 45.0),
                       x_init: float = 2.0, t_max: float = 1000.0) -> dict:
    """Speed and width of the FHN pulse c_t = gamma^2 c_xx + c(1-c)(c-nu) - w,
    w_t = eps (c - kappa w) on a 1D zero-flux cable, by direct simulation.

    The pulse is started at the left end (c = 1 on [0, x_init], w = 0); its speed is
    (x2 - x1)/(t2 - t1) from the times the front (c rising through 1/2) passes the
    stations x1, x2 (cubic interpolation in time), its width the length where c > 1/2
    when the front has passed x2.  Two runs, (dx, dt) and (dx/2, dt/2), of the
    second-order scheme (:func:`_fhn_run_1d`) are Richardson-extrapolated,
    X = X_fine + (X_fine - X_coarse)/3; ``speed_err``/``width_err`` = |X - X_fine| are
    the error estimates of the fine run (the extrapolated values are far better).

    Background instability: with nu < 0 the rest state c = w = 0 is linearly unstable
    (Jacobian [[-nu, -1], [eps, -eps kappa]]: oscillatory growth at rate
    (-nu - eps kappa)/2 ~ 0.005; -nu = 0.01 is the rate of c alone at frozen w), and
    left alone the medium relaxation-oscillates with the period of
    :func:`fhn_uniform_period` (~276 for the defaults).  Ahead of the front the medium
    is exactly at rest (perturbed only by the e^{-x c/D} precursor, which the front
    overtakes long before it has grown), so the measurement stays clean as long as it
    uses the *first* arrival at each station and finishes before anything from behind
    matters: the region excited first recovers and re-fires after about one uniform
    period, and later the whole medium would oscillate.  The defaults put x1 = 20
    (front there at t ~ 132, long after the pulse shape has settled: other stations
    give the same speed, docs/notes-verification.md) and x2 = 45 (t ~ 312, 15 units
    from the right end);
    the run stops two steps after the front passes x2, and the width is taken on the
    rightmost pulse.  With eps = 0, w stays 0 and the run measures the Nagumo front
    (:func:`nagumo_front_speed` with a = nu; "width" is then the front position).
    """
    kw = dict(gamma=gamma, nu=nu, kappa=kappa, eps=eps, length=length,
              stations=stations, x_init=x_init, t_max=t_max)
    coarse = _fhn_run_1d(dx=dx, dt=dt, **kw)
    fine = _fhn_run_1d(dx=dx / 2, dt=dt / 2, **kw)
    speed = fine["speed"] + (fine["speed"] - coarse["speed"]) / 3.0
    width = fine["width"] + (fine["width"] - coarse["width"]) / 3.0
    return {"speed": speed, "width": width,
            "times": (fine["t1"], fine["t2"]), "stations": (fine["x1"], fine["x2"]),
            "speed_coarse": coarse["speed"], "speed_fine": fine["speed"],
            "width_coarse": coarse["width"], "width_fine": fine["width"],
            "speed_err": abs(speed - fine["speed"]), "width_err": abs(width - fine["width"]),
            "times_coarse": (coarse["t1"], coarse["t2"])}


def fhn_uniform_period(nu: float = -0.01, kappa: float = 1e-4, eps: float = 0.005, *,
                       c_start: float = 1e-6, n_periods: int = 4) -> float:
    """Period of the space-independent FHN oscillation c' = c(1-c)(c-nu) - w,
    w' = eps (c - kappa w), started from the tiny perturbation (c_start, 0).

    Fact check for the unstable background of :func:`fhn_pulse_speed_1d`: for nu < 0
    the rest state is an unstable focus, Jacobian trace tr = -nu - eps kappa and
    determinant det = eps (1 + nu kappa), so the perturbation grows like e^{tr t/2}
    (0.005 for the defaults) while rotating with period 2 pi/sqrt(det - tr^2/4) (~89),
    until it reaches a relaxation limit cycle whose much longer period (~276 for the
    defaults) is measured here as the mean spacing of the last ``n_periods`` upward
    crossings of c = 1/2.
    """
    def rhs(_, y):
        c, w = y
        return [c * (1 - c) * (c - nu) - w, eps * (c - kappa * w)]

    def up(_, y):
        return y[0] - 0.5
    up.direction = 1.0

    growth = max(0.5 * (-nu - eps * kappa), 1e-4)
    t_end = np.log(1.0 / c_start) / growth + 2000.0
    t_cross: list[float] = []
    while len(t_cross) < n_periods + 2:
        sol = solve_ivp(rhs, (0.0, t_end), [c_start, 0.0], method="DOP853",
                        rtol=1e-9, atol=1e-14, events=up)
        t_cross = list(sol.t_events[0])
        if len(t_cross) >= n_periods + 2 or t_end > 1e6:
            break
        t_end *= 2.0
    if len(t_cross) < n_periods + 2:
        raise RuntimeError("no sustained oscillation found (is the rest state stable?)")
    tc = np.array(t_cross[-(n_periods + 1):])
    return float(np.mean(np.diff(tc)))
