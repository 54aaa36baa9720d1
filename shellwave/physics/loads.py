"""External loads and the viscous increment as energies (their negative work), each built
only where a scene or benchmark asks for it; load vectors may be Constants."""

from __future__ import annotations

import numpy as np
import ufl

from shellwave.physics.koiter import kinematics


def gravity(u, rho_g, direction, dx):
    """−ρg ∫ d·u dω₀: a body force ρg per reference area along the unit vector ``direction``."""
    d = ufl.as_vector(np.asarray(direction, float) / np.linalg.norm(direction))
    return -rho_g * ufl.dot(d, u) * dx


def surface_load(u, load, factor, dx):
    """−λ ∫ f·u dω₀: a force ``load`` per reference area, times the load factor λ."""
    return -factor * ufl.dot(ufl.as_vector(load), u) * dx


def line_load(u, force, factor, ds):
    """−λ ∫_E f·u ds: a force per reference length on a boundary edge."""
    return -factor * ufl.dot(ufl.as_vector(force), u) * ds


def edge_moment(mesh, N, u_ref, m, axis, factor, ds):
    """−λ m ∫_E φ ds: a conservative moment per length about the fixed ``axis``, φ the rotation of
    the deformed normal N about it from the normal of the state ``u_ref``,
    φ = atan2((N_r × N)·axis, N_r·N) (exact while one solve turns the edge by less than π)."""
    a = ufl.as_vector(np.asarray(axis, float) / np.linalg.norm(axis))
    Nr = kinematics(mesh, u_ref).N
    phi = ufl.atan2(ufl.dot(ufl.cross(Nr, N), a), ufl.dot(Nr, N))
    return -factor * m * phi * ds


def viscous_increment(u, u_prev, eta, dx):
    """η/2 ∫ |u − uⁿ|² dω₀ (η: viscosity over the step): one overdamped step per solve."""
    return 0.5 * eta * ufl.dot(u - u_prev, u - u_prev) * dx


def viscosity_unit(Y: float, h: float, length: float) -> float:
    """Y h / ℓ²: the unit of a scene's viscosity η/Δt."""
    return Y * h / length**2
