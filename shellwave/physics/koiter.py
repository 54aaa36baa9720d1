"""Geometrically nonlinear Koiter shell with C0 interior-penalty bending (docs/model.md §1.1–1.2).

Energy per reference area, traces with the rest metric ā:

    W = Yh/(8(1-ν²)) [(1-ν) tr(S²) + ν (tr S)²] λ_a  +  D/2 [(1-ν) tr(K²) + ν (tr K)²] λ_a
    S = ā⁻¹(a - ā),   K = ā⁻¹(b - b̄),   D = Yh³/(12(1-ν²)),   λ_a = dω̄/dω₀

in the ambient 3x3 frame of the reference mesh: F = P0 + grad u, a = FᵀF, deformed normal
N = (F t0)×(F t1)/|…| (t_i the columns of the geometry Jacobian), b = -Fᵀ grad N, computed
as b_ji = N_l ∂_i F_lj (exact: N·F e_j = 0 pointwise; the same values as the grad-N form,
about twice as cheap to compile, docs/notes-shell.md). The rest
state is chemically activated: ā = exp(-A_C c) ā₀, b̄ = (1 - A_I c) b̄₀ with ā₀, b̄₀ the same
expressions at u = 0, so the undeformed mesh has exactly zero energy and residual.

Lagrange elements are only C0, so the curvature is elementwise and the missing C1
continuity is restored on interior edges (C0 interior penalty, as for the biharmonic):

    -∫_E {μ·M·μ} (θ - θ̄) ds + β D/(2 h_E) ∫_E (θ - θ̄)² ds,   θ = {|Fμ|} atan2(½[N⁺·t⁻ + N⁻·t⁺], N⁺·N⁻)

θ is the hinge angle between neighbouring cells (μ the in-surface conormal), θ̄ its rest
value (times the same chemical factor as b̄), M = ∂W_B/∂b the bending moment. Dropping the
consistency term leaves an O(1) inconsistency (the error stops converging).

A prescribed rest curvature κ̄ (a UFL 3x3 tensor in the same ambient frame as b) adds to the
rest state: b̄ = (1 - A_I c) b̄₀ + P0 κ̄ P0. The hinge rest angle θ̄ is left as it is: it measures
the kinks of the faceted rest mesh, and the stress-free surface of a smooth κ̄ has none (e.g. a
flat strip with κ̄ = k e_x⊗e_x: θ̄ = 0, its stress-free shape is a C¹ cylinder of radius 1/k
bending towards +n0). Loads: shellwave.physics.loads; the volume: shellwave.physics.volume.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from petsc4py import PETSc

from shellwave.config.scenes import check_value
from shellwave.geometry.meshes import cell_diameter
from shellwave.physics.surface import reference_normal


@dataclass(frozen=True)
class Material:
    Y: float
    h: float
    nu: float = 0.33

    def __post_init__(self):
        for key in ("Y", "h", "nu"):  # the scene schema's ranges
            check_value(f"shell.{key}", getattr(self, key))


@dataclass
class Kinematics:
    F: object
    a: object
    b: object
    N: object


def kinematics(mesh, u=None) -> Kinematics:
    """a, b, N of x = X + u (u=None: the reference surface, built without a zero field)."""
    J = ufl.Jacobian(mesh)
    n0 = reference_normal(mesh)
    P0 = ufl.Identity(3) - ufl.outer(n0, n0)
    F = P0 if u is None else P0 + ufl.grad(u)
    g0, g1 = F * J[:, 0], F * J[:, 1]
    n = ufl.cross(g0, g1)
    N = n / ufl.sqrt(ufl.dot(n, n))
    # b = -Fᵀ grad N = N·grad F (the gradient of N·F = 0): the same value without
    # differentiating N = n/|n|, which halves the Jacobian's compile time and speeds up its
    # assembly (docs/notes-shell.md).
    i, j, l = ufl.indices(3)
    b = ufl.as_tensor(N[l] * ufl.grad(F)[l, j, i], (j, i))
    return Kinematics(F=F, a=F.T * F, b=b, N=N)


def hinge_angle(k: Kinematics, mu) -> object:
    """θ = ρ φ on interior facets: φ = atan2(½[N⁺·t⁻ + N⁻·t⁺], N⁺·N⁻) the angle between the
    cells (t = Fμ/ρ the deformed unit conormals), ρ = {|Fμ|} the stretch across the edge.

    ρ φ scales like the covariant curvature (a uniformly scaled surface keeps φ, and b̄ = (1 - A_I c)
    b̄₀ is matched by the same factor on θ̄). The plain C0-IP measure ½[N⁺·F⁻μ⁻ + N⁻·F⁺μ⁺] = ρ sin φ
    equals ρ φ to O(φ³) on smooth surfaces but is not monotone beyond 90°: a prism's 120° edge had the
    measure of a 60° one and a cube's 90° edge had no hinge stiffness (d sin φ/dφ = 0)."""
    tm, tp = k.F("-") * mu("-"), k.F("+") * mu("+")
    rm, rp = ufl.sqrt(ufl.dot(tm, tm)), ufl.sqrt(ufl.dot(tp, tp))
    sin = 0.5 * (ufl.dot(k.N("+"), tm) / rm + ufl.dot(k.N("-"), tp) / rp)
    return 0.5 * (rm + rp) * ufl.atan2(sin, ufl.dot(k.N("+"), k.N("-")))


@dataclass
class Activation:
    """Chemical activation of the rest state: ā = exp(-A_C c) ā₀, b̄ = (1 - A_I c) b̄₀.

    ``c=None``: no chemistry, the activation is not built at all. A_C and A_I become
    Constants (``shell.A_C.value = ...`` changes them without a recompile).
    """
    c: object = None          # Function / UFL expression on the mesh, or None (no chemistry)
    A_C: float = 0.0
    A_I: float = 0.0


@dataclass
class ShellConstants:
    """The material, penalty and activation numbers as Constants (``.value`` changes one
    without a recompile)."""
    Y: fem.Constant
    h: fem.Constant
    nu: fem.Constant
    beta: fem.Constant
    A_C: fem.Constant
    A_I: fem.Constant

    @classmethod
    def build(cls, mesh, material: Material, activation: Activation, beta: float) -> "ShellConstants":
        c = lambda v: fem.Constant(mesh, PETSc.ScalarType(v))  # noqa: E731
        return cls(c(material.Y), c(material.h), c(material.nu), c(beta), c(activation.A_C), c(activation.A_I))


def koiter_energy(mesh, u, k: ShellConstants, act: Activation, *, dx, dS, quadrature_degree: int,
                  rest_curvature=None, clamped=(), symmetry=()) -> tuple[object, list[str], Kinematics]:
    """Stretching + bending + the interior-penalty hinges + weak rotation conditions on
    ``clamped`` [(facet_tags, tag)] and ``symmetry`` [(facet_tags, tag, plane normal)] edges:
    (the UFL energy, the names of its terms, the kinematics of u)."""
    terms = []
    Y, h, nu = k.Y, k.h, k.nu
    Cm = Y * h / (8 * (1 - nu**2))
    D = Y * h**3 / (12 * (1 - nu**2))
    ku = kinematics(mesh, u)
    k0 = kinematics(mesh)
    P0 = k0.a
    if act.c is not None:
        lam = ufl.exp(-k.A_C * act.c)
        fb = 1.0 - k.A_I * act.c
        abar, inv, area, bbar = lam * P0, P0 / lam, lam, fb * k0.b
        terms.append("chemical activation")
    else:
        fb = None
        abar, inv, area, bbar = P0, P0, 1.0, k0.b
    if rest_curvature is not None:
        bbar = bbar + P0 * rest_curvature * P0  # θ̄ unchanged: see the module docstring
        terms.append("rest curvature")
    S = inv * (ku.a - abar)
    K = inv * (ku.b - bbar)
    W_S = Cm * ((1 - nu) * ufl.tr(S * S) + nu * ufl.tr(S) ** 2) * area
    W_B = 0.5 * D * ((1 - nu) * ufl.tr(K * K) + nu * ufl.tr(K) ** 2) * area
    terms += ["stretching", "bending"]
    E = (W_S + W_B) * dx

    # C0 interior penalty on interior edges
    mu = ufl.FacetNormal(mesh)
    hK = cell_diameter(mesh)
    h_E = ufl.avg(hK)
    Mmom = D * ((1 - nu) * K + nu * ufl.tr(K) * P0)  # ∂W_B/∂b (λ_a cancels)
    theta = hinge_angle(ku, mu)
    theta0 = hinge_angle(k0, mu)
    theta_bar = theta0 if fb is None else ufl.avg(fb) * theta0
    jump = theta - theta_bar
    Mnn = ufl.avg(ufl.dot(mu, Mmom * mu))
    E += (-Mnn * jump + k.beta * D / (2 * h_E) * jump**2) * dS
    terms.append("interior-penalty edges")

    # weak rotation conditions on boundary edges (same CIP form, the far side fixed); each
    # θ is measured from its rest value θ̄ (the same expression at u = 0) as in the interior
    for ft, tag in clamped:
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft, metadata={"quadrature_degree": quadrature_degree})
        # the far side is the reference cell: θ = ½(n0·Fμ - N·μ); at u = 0 (F = P0, N = n0)
        # both terms vanish since μ is tangent to the cell, so θ̄ = 0 on any mesh
        th = 0.5 * (ufl.dot(k0.N, ku.F * mu) - ufl.dot(ku.N, mu))
        E += (-ufl.dot(mu, Mmom * mu) * th + k.beta * D / hK * th**2) * ds(tag)
        terms.append(f"clamped edge {tag}")
    for ft, tag, normal in symmetry:
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft, metadata={"quadrature_degree": quadrature_degree})
        e = ufl.as_vector(np.asarray(normal, float) / np.linalg.norm(normal))
        # mirror image as the neighbour: θ = N·Q F μ with Q = I - 2 e e (half the edge).
        # θ̄ = -2(n0·e)(e·μ) ≠ 0 where the discrete surface meets the plane off 90°
        # (curved P2 meshes); times the interior hinges' chemical factor fb
        th = -2.0 * ufl.dot(ku.N, e) * ufl.dot(e, ku.F * mu)
        th0 = -2.0 * ufl.dot(k0.N, e) * ufl.dot(e, k0.F * mu)
        jump_s = th - (th0 if fb is None else fb * th0)
        E += 0.5 * (-ufl.dot(mu, Mmom * mu) * jump_s + k.beta * D / (2 * hK) * jump_s**2) * ds(tag)
        terms.append(f"symmetry edge {tag}")
    return E, terms, ku
