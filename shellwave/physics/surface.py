"""Differential geometry of a (possibly deformed) surface, pulled back to the reference mesh.

Everything is written in the ambient 3x3 frame of the reference triangle mesh: ``ufl.grad``
is the tangential gradient of the reference surface, ``P0 = I - n0 n0`` its tangential
projector. A deformed configuration x = X + u is described by its displacement ``u`` only;
we never move the mesh, so a chemistry step on a deformed shell costs one reassembly on the
reference mesh and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

import ufl


def reference_normal(mesh) -> ufl.core.expr.Expr:
    """Unit normal of the reference cells, from the geometry Jacobian.

    ``ufl.CellNormal`` would need cell orientations; the meshes module orients every cell
    outward, so J[:,0] x J[:,1] is the outward normal.
    """
    J = ufl.Jacobian(mesh)
    t0, t1 = J[:, 0], J[:, 1]
    n = ufl.cross(t0, t1)
    return n / ufl.sqrt(ufl.dot(n, n))


def tangential_projector(mesh) -> ufl.core.expr.Expr:
    # grad(SpatialCoordinate) simplifies to Identity(3), not to P0: build it from n0.
    n0 = reference_normal(mesh)
    return ufl.Identity(3) - ufl.outer(n0, n0)


@dataclass(frozen=True)
class Metric:
    """Laplace–Beltrami data of a surface seen from the reference mesh.

    ``inv``: pseudo-inverse of the pulled-back metric on the reference tangent plane (3x3),
    ``area``: ratio of deformed to reference area element. For the undeformed surface
    these are P0 and 1, and no displacement enters the forms at all.
    """

    inv: ufl.core.expr.Expr
    area: ufl.core.expr.Expr
    deformed: bool


def metric(mesh, u=None) -> Metric:
    """Metric of the surface x = X + u (u=None: the reference surface itself).

    With F = P0 + grad u the pulled-back metric is a = F^T F on the tangent plane. Adding
    n0 n0 makes it invertible in 3D; (a + n0 n0)^-1 - n0 n0 is then its tangential
    pseudo-inverse and sqrt(det(a + n0 n0)) the area ratio.
    """
    P0 = tangential_projector(mesh)
    if u is None:
        return Metric(inv=P0, area=ufl.as_ufl(1.0), deformed=False)
    n0 = reference_normal(mesh)
    F = P0 + ufl.grad(u)
    a_full = F.T * F + ufl.outer(n0, n0)
    inv = ufl.inv(a_full) - ufl.outer(n0, n0)
    area = ufl.sqrt(ufl.det(a_full))
    return Metric(inv=inv, area=area, deformed=True)


def dirichlet_energy_density(g: Metric, c, phi) -> ufl.core.expr.Expr:
    """Integrand of ∫ ∇c·∇φ dA on the surface described by ``g`` (per reference area)."""
    if not g.deformed:
        return ufl.inner(ufl.grad(c), ufl.grad(phi))
    return ufl.inner(g.inv * ufl.grad(c), ufl.grad(phi)) * g.area


def mass_density(g: Metric, c, phi) -> ufl.core.expr.Expr:
    """Integrand of ∫ c φ dA on the surface described by ``g`` (per reference area)."""
    if not g.deformed:
        return c * phi
    return c * phi * g.area
