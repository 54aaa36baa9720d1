"""The enclosed volume of a deformed closed shell and the units of its penalty (docs/model.md §1.3):
E_V = μ_V (V − V̄)², with a scene's μ_V in units of Y h / ℓ⁴."""

from __future__ import annotations

import ufl

from shellwave.physics.koiter import kinematics


def enclosed_volume(mesh, u, dx):
    """V = ⅓ ∮ x·n dA = ⅓ ∫ x·(F t0 × F t1)/|t0 × t1| dA₀ of x = X + u (outward cells)."""
    k = kinematics(mesh, u)
    x = ufl.SpatialCoordinate(mesh) + u
    J = ufl.Jacobian(mesh)
    j0 = ufl.cross(J[:, 0], J[:, 1])
    return ufl.dot(x, ufl.cross(k.F * J[:, 0], k.F * J[:, 1])) / (3 * ufl.sqrt(ufl.dot(j0, j0))) * dx


def penalty_unit(Y: float, h: float, length: float) -> float:
    """Y h / ℓ⁴: the unit of a scene's μ_V (the paper's table values go in as they are)."""
    return Y * h / length**4

