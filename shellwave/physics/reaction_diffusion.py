"""The reaction–diffusion models on a surface (docs/model.md §1.4), in mixed first-order form.

Telegraph (damped wave), unknowns (c, v = c_t):
    c_t = v,            v_t = -α v + γ² Δ c
FitzHugh–Nagumo, unknowns (c, w):
    c_t = γ² Δ c + c (1 - c)(c - ν) - w,      w_t = ε (c - κ w)

Δ is the Laplace–Beltrami operator of the surface that the Metric ``g`` describes (deformed or
reference, shellwave.physics.surface). The parameters enter the forms as fem.Constants, so a
new value needs no recompile. Also here: the initial Gaussian pulse."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import ufl
from dolfinx import fem
from petsc4py import PETSc

from shellwave.config.scenes import INITIAL_RATES
from shellwave.physics.surface import Metric, dirichlet_energy_density, mass_density


@dataclass(frozen=True)
class Telegraph:
    gamma: float = 1.0
    alpha: float = 0.001
    name: str = field(default="telegraph", init=False)
    fields: tuple[str, str] = field(default=("c", "v"), init=False)


@dataclass(frozen=True)
class FitzHughNagumo:
    gamma: float = 0.2
    nu: float = -0.01
    kappa: float = 1e-4
    eps: float = 0.005
    name: str = field(default="fhn", init=False)
    fields: tuple[str, str] = field(default=("c", "w"), init=False)

    def reaction(self, c, nu=None):
        """The cubic kinetics f(c) = c (1 - c)(c - ν) (``nu``: a Constant to use for ν)."""
        return c * (1 - c) * (c - (self.nu if nu is None else nu))


Model = Telegraph | FitzHughNagumo


def constants(mesh, model: Model) -> dict[str, fem.Constant]:
    """The model's parameters as Constants on ``mesh`` (set ``.value`` to change one)."""
    names = ("gamma", "alpha") if model.name == "telegraph" else ("gamma", "nu", "kappa", "eps")
    return {k: fem.Constant(mesh, PETSc.ScalarType(getattr(model, k))) for k in names}


def weak_form(model: Model, g: Metric, y, ydot, tests, dx, dx_reaction, k: dict):
    """The semi-discrete residual M ẏ + A(y) = 0 of the mixed system, split as (F, reaction):
    F holds the mass, diffusion and linear terms, ``reaction`` (FHN only, else None) the
    cubic kinetics ∫ f(c) p dA, so an IMEX scheme can treat it explicitly; the full residual is
    F - reaction. ``k``: the Constants of :func:`constants`."""
    c, s = ufl.split(y)
    cd, sd = ufl.split(ydot)
    p, q = tests
    M = lambda a, b: mass_density(g, a, b) * dx  # noqa: E731
    K = lambda a, b: dirichlet_energy_density(g, a, b) * dx  # noqa: E731
    if model.name == "telegraph":
        return M(cd - s, p) + M(sd + k["alpha"] * s, q) + k["gamma"] ** 2 * K(c, q), None
    F = M(cd + s, p) + k["gamma"] ** 2 * K(c, p) + M(sd - k["eps"] * (c - k["kappa"] * s), q)
    return F, mass_density(g, model.reaction(c, k["nu"]), p) * dx_reaction



def gaussian_pulse(distance: Callable[[np.ndarray], np.ndarray], *, sigma: float, C0: float = 1.0,
                   gamma: float | None = None, rate: str = "outgoing") -> tuple[Callable, Callable | None]:
    """Initial data of docs/model.md §1.4 from a distance function s(x) to the origin.

    c(x,0) = C0 exp(-s²/2σ²); for the telegraph equation (``gamma`` given) c_t(x,0) by ``rate``:
    "outgoing" -γ ∂_s c = γ (s/σ²) c(x,0), which keeps c ≥ 0 as the ring expands; "literal"
    C0 s exp(-s²/2σ²), the paper's text read as written (no γ/σ²); "rest" 0 (two rings, in and out).
    """
    if rate not in INITIAL_RATES:
        raise ValueError(f"rate: expected one of {', '.join(INITIAL_RATES)}, got {rate!r}")
    memo: dict = {}

    def dist(x):
        # c0 and v0 are interpolated at the same points: compute s (maybe a geodesic) once
        key = (x.shape, x.ctypes.data, float(x.sum()))
        if memo.get("key") != key:
            memo["key"], memo["s"] = key, distance(x)
        return memo["s"]

    def c0(x):
        s = dist(x)
        return C0 * np.exp(-(s**2) / (2 * sigma**2))

    if gamma is None:
        return c0, None

    def v0(x):
        s = dist(x)
        if rate == "rest":
            return np.zeros_like(s)
        factor = gamma / sigma**2 if rate == "outgoing" else 1.0
        return factor * s * C0 * np.exp(-(s**2) / (2 * sigma**2))

    return c0, v0
