"""The adaptive step's error estimator (shellwave.solvers.timestepping.StepController) on ODEs with
known local errors; its use in the coupled step is tested in test_splitting.py."""

import math

import numpy as np
import pytest

import shellwave  # noqa: F401
from mpi4py import MPI

from shellwave.solvers.timestepping import StepController


def _cn(lam: np.ndarray, y: np.ndarray, h: float) -> np.ndarray:
    """Crank–Nicolson step of y' = λ y."""
    return y * (1 + 0.5 * h * lam) / (1 - 0.5 * h * lam)


def _bdf2(lam, y1, y0, h1, h0):
    """Variable-step BDF2 step of y' = λ y from y0 (t − h0) and y1 (t) (Hairer–Wanner III.5)."""
    w = h1 / h0
    a0, a1, a2 = (1 + 2 * w) / (1 + w), -(1 + w), w * w / (1 + w)
    return -(a1 * y1 + a2 * y0) / (a0 - h1 * lam)


def _cn_estimate(hs, lam, tol=1e-6):
    """(estimate, true) weighted local errors of the last of the CN steps ``hs``."""
    ctl = StepController("cn", tol, MPI.COMM_SELF)
    t, y = 0.0, np.ones_like(lam)
    ctl.push(t, y)
    for h in hs[:-1]:
        y, t = _cn(lam, y, h), t + h
        ctl.push(t, y)
    h = hs[-1]
    y_new = _cn(lam, y, h)
    true = _cn(lam, np.exp(lam * t), h) - np.exp(lam * (t + h))  # from the exact y(tₙ)
    return ctl.error(t + h, y_new), math.sqrt(np.mean((true / (tol * (1 + np.abs(y_new)))) ** 2))


def test_estimate_matches_the_local_error_of_cn():
    """y' = λy, several λ: the estimate C h³ y''' (y''' from the last four CN states) against
    the true local error CN(y(tₙ)) − y(tₙ₊₁). Equal steps: 5.7 % off at h = 0.02 (max|λ|h =
    0.04), halving with h (measured 5.7, 2.9, 1.5 %). Steps varying by up to 2× (as the
    controller's levels do): the local errors of unequal steps enter the divided difference,
    an O(1) bias that does not vanish with h (measured 10–17 %); within 20 %."""
    lam = np.array([-1.0, -0.5, 0.7, 2.0])
    rel = []
    for s in (1.0, 0.5):
        est, true = _cn_estimate([s * 0.02] * 4, lam)
        rel.append(abs(est / true - 1))
    assert rel[0] < 0.07 and 0.4 < rel[1] / rel[0] < 0.6, rel
    for s in (1.0, 0.25):
        est, true = _cn_estimate([s * h for h in (0.02, 0.03, 0.015, 0.025)], lam)
        assert est == pytest.approx(true, rel=0.2), (s, est, true)


def test_estimate_of_bdf2_and_needs_history():
    lam = np.array([-1.0, 1.5])
    tol = 1e-6
    ctl = StepController("bdf2", tol, MPI.COMM_SELF)
    h = 0.01
    ys = [np.exp(lam * 0.0), np.exp(lam * h)]  # exact start values
    ctl.push(0.0, ys[0])
    assert ctl.error(h, ys[1]) is None  # fewer than three states: no estimate
    ctl.push(h, ys[1])
    for n in range(2, 5):
        ys.append(_bdf2(lam, ys[-1], ys[-2], h, h))
        if n < 4:
            ctl.push(n * h, ys[-1])
    t = 3 * h
    err = ctl.error(4 * h, ys[-1])
    true = _bdf2(lam, np.exp(lam * t), np.exp(lam * (t - h)), h, h) - np.exp(lam * (t + h))
    true_norm = math.sqrt(np.mean((true / (tol * (1 + np.abs(ys[-1])))) ** 2))
    assert err == pytest.approx(true_norm, rel=0.1), (err, true_norm)  # measured: -6.4 % (h = 0.01), -5.7 % (0.005)


def test_step_factor_and_state_round_trip():
    ctl = StepController("cn", 1e-4, MPI.COMM_SELF)
    assert ctl.factor(None) == 1.0 and ctl.factor(0.0) == 2.0
    assert ctl.factor(1e-6) == 2.0 and ctl.factor(1e6) == 0.2
    assert ctl.factor(1.0) == pytest.approx(0.9)
    assert ctl.factor(8.0) == pytest.approx(0.45)  # err^(-1/3): third-order local error
    for k in range(4):
        ctl.push(0.1 * k, np.full(3, float(k**3)))
    other = StepController("cn", 1e-4, MPI.COMM_SELF)
    other.set_state(ctl.state())
    y = np.full(3, 64.0)
    assert other.error(0.4, y) == ctl.error(0.4, y) > 0
    with pytest.raises(ValueError, match="no error constant"):
        StepController("imex", 1e-4, MPI.COMM_SELF)
