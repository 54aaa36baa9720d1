"""A flat rigid ground: smoothed penalty contact and regularised Coulomb friction (docs/model.md §1.6).

The ground is the plane n·x = z₀ (n its unit normal, pointing to the side the shell is on).
With the penetration d = z₀ − n·(X + u) of a material point, all per *reference* area:

* normal contact, a smoothed quadratic penalty (C∞, so SNES sees a smooth problem)

      W_N = k_N/2 s(d)²,   s(d) = δ ln(1 + e^{d/δ})   (softplus, ≈ max(d, 0) for |d| ≫ δ)

  pressure p = ∂W_N/∂d = k_N s(d) s'(d). The stiffness is chosen through the weight it must
  carry: k_N = stiffness × ρg/h, so a flat plate resting under its own weight sinks by
  ≈ h/stiffness (δ = h/(4 stiffness)); a curved shell's patch pressure is higher and its
  penetration is measured (``max_penetration``) rather than assumed.

* friction, the overdamped incremental potential of regularised Coulomb friction with the
  normal pressure lagged at the state uⁿ at the start of the step (as in incremental-potential
  contact: the step is then a minimisation and ``ufl.derivative`` gives its residual):

      W_T = μ_f p(uⁿ) [√(|Δu_t|² + ε²) − ε],   Δu_t = (I − n⊗n)(u − uⁿ)

  The tangential traction is μ_f p Δu_t/√(|Δu_t|² + ε²): below the Coulomb limit μ_f p the
  contact sticks up to a creep of ≈ ε per step (ε = ``slip`` × h), above it the patch slides
  and the excess force goes into the viscous increment (shell.viscosity), which sets the
  sliding speed: v = (f − μ_f p)/η. tests/test_contact.py checks both regimes and the
  weight balance against these formulas.

Gravity is the body force ρg per reference area along −n (shell.ShellOptions.gravity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from shellwave.config.scenes import check_value
from shellwave.errors import InputError


@dataclass(frozen=True)
class Ground:
    normal: tuple = (0.0, 0.0, 1.0)   # unit normal, pointing to the shell's side
    height: float = 0.0               # z₀ of n·x = z₀
    rho: float = 0.01                 # surface mass density
    g: float = 0.5
    stiffness: float = 1e3            # k_N = stiffness ρg/h: a flat plate sinks by ≈ h/stiffness
    friction: float = 1.0             # Coulomb coefficient μ_f (0: frictionless, W_T not built)
    slip: float = 1e-4                # ε/h: slip regularisation (stick creep per step ≈ ε)

    def __post_init__(self):
        n = np.asarray(self.normal, float)
        if n.shape != (3,) or not np.linalg.norm(n) > 0:
            raise InputError(f"ground.normal: {self.normal!r} must be a non-zero [x, y, z] vector")
        for key in ("rho", "g", "stiffness", "friction", "slip"):
            check_value(f"ground.{key}", getattr(self, key))

    @property
    def n(self) -> np.ndarray:
        n = np.asarray(self.normal, float)
        return n / np.linalg.norm(n)

    @property
    def weight_per_area(self) -> float:
        return self.rho * self.g

    def k_N(self, h: float) -> float:
        return self.stiffness * self.weight_per_area / h

    def delta(self, h: float) -> float:
        return 0.25 * h / self.stiffness

    def eps(self, h: float) -> float:
        return self.slip * h


def _softplus(d, delta):
    # stable for both signs: max(d, 0) + δ ln(1 + e^{-|d|/δ})
    return ufl.max_value(d, 0.0) + delta * ufl.ln(1.0 + ufl.exp(-abs(d) / delta))


def _sigmoid(d, delta):
    e = ufl.exp(-abs(d) / delta)
    return ufl.conditional(ufl.gt(d, 0.0), 1.0 / (1.0 + e), e / (1.0 + e))


class GroundForms:
    """The ground's numbers as Constants (changing stiffness, friction, ... needs no
    recompile) and its UFL terms for one shell thickness h."""

    def __init__(self, mesh, ground: Ground, h: float):
        c = lambda v: fem.Constant(mesh, PETSc.ScalarType(v))  # noqa: E731
        self.mesh, self.ground, self.h = mesh, ground, h
        self.n = fem.Constant(mesh, np.asarray(ground.n, dtype=PETSc.ScalarType))
        self.height, self.k_N, self.delta = c(ground.height), c(ground.k_N(h)), c(ground.delta(h))
        self.friction, self.eps = c(ground.friction), c(ground.eps(h))

    def penetration(self, u):
        """d = z₀ − n·(X + u)."""
        return self.height - ufl.dot(self.n, ufl.SpatialCoordinate(self.mesh) + u)

    def pressure(self, u):
        """Contact pressure p(u) per reference area."""
        d = self.penetration(u)
        return self.k_N * _softplus(d, self.delta) * _sigmoid(d, self.delta)

    def normal_energy(self, u):
        return 0.5 * self.k_N * _softplus(self.penetration(u), self.delta) ** 2

    def friction_energy(self, u, u_prev):
        du = u - u_prev
        dut = du - ufl.dot(du, self.n) * self.n
        return self.friction * self.pressure(u_prev) * (ufl.sqrt(ufl.dot(dut, dut) + self.eps**2) - self.eps)


def resting_height(mesh, ground_normal) -> float:
    """z₀ at which the plane touches the undeformed mesh from below (min of n·X over nodes)."""
    n = np.asarray(ground_normal, float)
    n = n / np.linalg.norm(n)
    local = float((mesh.geometry.x @ n).min(initial=np.inf))
    return mesh.comm.allreduce(local, op=MPI.MIN)
