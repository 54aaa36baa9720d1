"""Ground contact and friction (shellwave.physics.contact) against their scalar laws.

A flat plate on the ground translates rigidly (no elastic energy), so the finite-element
solution must match the one-point balance exactly:

* weight: ρg = p(d) at rest, normal force ∫p = weight,
* sliding block: per step f = η Δu + μ_f p Δu/√(Δu² + ε²) (slides above μ_f p, creeps ≈ ε below).
"""

import numpy as np
import pytest
from dolfinx import fem
from petsc4py import PETSc
from scipy.optimize import brentq

from shellwave.physics.contact import Ground, resting_height
from shellwave.errors import InputError
from shellwave.physics.koiter import Material
from shellwave.solvers.shell import KoiterShell, ShellOptions


ETA = 1e-3  # η/Δt of the viscous increment


@pytest.fixture(scope="module")
def plate():
    from shellwave.geometry import meshes
    surf = meshes.build("strip", size=1.0, order=2, length=4.0, b=2.0)
    mat = Material(Y=1.0, h=0.1)
    ground = Ground(normal=(0.0, 0.0, 1.0), height=resting_height(surf.mesh, (0, 0, 1)), rho=0.01, g=0.5,
                    stiffness=1e3, friction=0.5, slip=1e-3)
    load = fem.Constant(surf.mesh, PETSc.ScalarType((0.0, 0.0, 0.0)))
    sh = KoiterShell(surf.mesh, mat, options=ShellOptions(ground=ground, viscosity=ETA,
                                                          gravity=(ground.rho, ground.g, -ground.n)),
                     surface_load=load)
    # settle: overdamped steps until the viscous force is gone
    for _ in range(30):
        sh.viscous_step()
    return sh, ground, load


def _p(d, ground, h):
    delta, k = ground.delta(h), ground.k_N(h)
    s = max(d, 0) + delta * np.log1p(np.exp(-abs(d) / delta))
    return k * s * 0.5 * (1 + np.tanh(0.5 * d / delta))


@pytest.mark.parallel
def test_weight_is_carried(plate):
    sh, ground, _ = plate
    h = sh.material.h
    st = sh.contact_state()
    assert abs(st["normal_force"] / st["weight"] - 1) < 1e-9, st
    d_exact = brentq(lambda d: _p(d, ground, h) - ground.weight_per_area, -h, h, xtol=1e-15)
    assert abs(st["max_penetration"] - d_exact) < 1e-9 * h, (st, d_exact)
    assert st["max_penetration"] < 2 * h / ground.stiffness  # the stiffness rule of the docstring
    assert abs(st["patch_area"] / (4.0 * 2.0) - 1) < 1e-12
    assert sh.terms[-3:] == ["ground contact", "ground friction", "viscous increment"]


@pytest.mark.parametrize("ratio", [2.0, 0.5])
def test_sliding_block(plate, ratio):
    """f = ratio × μ_f ρg along x: the per-step slip solves the scalar friction law."""
    sh, ground, load = plate
    h, pN = sh.material.h, ground.weight_per_area
    eps, mu = ground.eps(h), ground.friction
    f = ratio * mu * pN
    load.value[:] = (f, 0.0, 0.0)
    try:
        x0 = sh.u.x.array.reshape(-1, 3)[:, 0].copy()
        slips = []
        for _ in range(3):
            sh.viscous_step()
            x1 = sh.u.x.array.reshape(-1, 3)[:, 0].copy()
            slips.append(x1 - x0)
            x0 = x1
        du = brentq(lambda s: ETA * s + mu * pN * s / np.sqrt(s * s + eps * eps) - f, 0.0, 10.0, xtol=1e-16)
        for s in slips:
            assert np.allclose(s, du, rtol=1e-7, atol=0), (s.min(), s.max(), du)
        if ratio > 1:
            assert du > 0.9 * (f - mu * pN) / ETA  # slides at ≈ (f − μ_f p)/η per step
        else:
            assert du < 1.2 * eps * ratio / np.sqrt(1 - ratio**2)  # sticks: creep ≈ ε per step
        st = sh.contact_state()
        assert abs(st["normal_force"] / st["weight"] - 1) < 1e-9  # friction does not load the normal
    finally:
        load.value[:] = 0.0


@pytest.mark.parametrize("kw, key", [({"stiffness": 0.0}, "ground.stiffness"), ({"friction": -1.0}, "ground.friction"),
                                     ({"normal": (0, 0, 0)}, "ground.normal"), ({"slip": 0.0}, "ground.slip")])
def test_ground_validation(kw, key):
    with pytest.raises(InputError, match=key):
        Ground(**kw)


@pytest.mark.parallel
def test_split_ground_jacobian_after_a_rigid_shift(plate):
    """The coupled chord's Jacobian (KoiterShell._ground_update): the shell's part kept from
    an assembly at u₁, the ground's at u₂. A rigid shift leaves the shell's part unchanged
    (stretching and bending see only differences), so at u₂ = u₁ + shift it must be the full
    Jacobian at u₂, while the ground's part has changed (the plate pressed in, slid by ~ε).
    One node is pinned, so that the BC rows (identity) are checked too."""
    _, ground, _ = plate
    from mpi4py import MPI
    from shellwave.geometry import meshes
    from shellwave.solvers.shell import pin_points
    surf = meshes.build("strip", size=1.0, order=2, length=4.0, b=2.0)
    x = surf.mesh.geometry.x
    corner = x[np.argmin(x[:, 0] + x[:, 1])] if len(x) else np.full(3, np.inf)
    key = surf.mesh.comm.allreduce((float(corner[0] + corner[1]), tuple(corner)), op=MPI.MIN)
    mat = Material(Y=1.0, h=0.1)
    sh = KoiterShell(surf.mesh, mat, options=ShellOptions(ground=ground, viscosity=ETA, split_ground_jacobian=True,
                                                          gravity=(ground.rho, ground.g, -ground.n)),
                     bcs=lambda V: pin_points(V, [(key[1], (0, 1))]))
    h = mat.h
    sh.assemble_jacobian(sh.x)
    J1 = sh.A.copy()
    shift = np.array([ground.eps(h), 0.0, -2 * h / ground.stiffness])
    sh.u.x.array[:] = (sh.u.x.array.reshape(-1, 3) + shift).ravel()
    fem.petsc.assign(sh.u, sh.x)
    sh._ground_update(sh.x)
    split = sh.A.copy()
    sh.assemble_jacobian(sh.x)
    full = sh.A.copy()
    change = J1.copy()
    change.axpy(-1.0, full)
    split.axpy(-1.0, full)
    scale = full.norm(PETSc.NormType.FROBENIUS)
    assert change.norm(PETSc.NormType.FROBENIUS) > 1e-3 * scale  # the ground's part did change
    assert split.norm(PETSc.NormType.FROBENIUS) < 1e-12 * scale
