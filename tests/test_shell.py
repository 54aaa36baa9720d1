"""Koiter shell: exact sphere checks, material/activation via Constants, input validation."""

import numpy as np
import pytest

from shellwave.errors import InputError, SolverError
from shellwave.physics.koiter import Material
from shellwave.verify import load_all
from shellwave.verify.shells import incompatible_sphere_radius


@pytest.mark.parametrize("name", ["shell-rest", "shell-compatible-sphere", "shell-incompatible-sphere"])
def test_sphere_cases(name):
    r = load_all()[name].run("test")
    print(r)
    assert r.passed, r


def test_closed_form_limits():
    # no bending (h → 0): the stress-free radius √λ; thick shells resist the contraction more
    assert abs(incompatible_sphere_radius(0.8, 1e-8) - np.sqrt(0.8)) < 1e-12
    assert incompatible_sphere_radius(0.8, 0.2) > incompatible_sphere_radius(0.8, 0.05) > np.sqrt(0.8)


@pytest.mark.parametrize("kw, key", [({"Y": 0.0, "h": 1.0}, "shell.Y"), ({"Y": 1.0, "h": -1.0}, "shell.h"),
                                     ({"Y": 1.0, "h": 1.0, "nu": 0.5}, "shell.nu")])
def test_material_validation(kw, key):
    with pytest.raises(InputError, match=key):
        Material(**kw)


@pytest.fixture(scope="module")
def free_sphere():
    """One compiled variant (gravity + viscous increment, no pins) shared by two tests."""
    from shellwave.verify.shells import sphere_shell
    return sphere_shell(0.4, pins=False, viscosity=0.01, gravity=(0.01, 0.5, (0.0, 0.0, -1.0)))


def test_gravity_energy_of_a_translation(free_sphere):
    """E_g = -ρ g ∫ d·u: a rigid translation t·d costs -ρ g |ω| t (plus the viscous η/2 |ω| t²)."""
    import math

    from dolfinx import fem
    sh = free_sphere
    assert {"gravity", "viscous increment"} <= set(sh.terms)
    sh.u.interpolate(lambda x: np.vstack([0 * x[0], 0 * x[0], -0.3 + 0 * x[0]]))
    sh.u_prev.x.array[:] = 0.0
    area = sh.mesh.comm.allreduce(fem.assemble_scalar(fem.form(1.0 * sh.dx)))  # same quadrature
    expected = -0.01 * 0.5 * area * 0.3 + 0.5 * 0.01 * area * 0.3**2
    assert math.isclose(sh.energy_value(), expected, rel_tol=1e-12)
    sh.u.x.array[:] = 0.0


def test_viscous_relaxation_of_a_free_sphere(free_sphere):
    """No pins: the viscous increment removes the rigid-mode singularity, and repeated
    overdamped steps relax to the closed-form radius without rigid drift."""
    from dolfinx import fem

    from shellwave.verify.shells import deformed_nodes, sphere_fit, sphere_shell
    sh = free_sphere
    assert not sh.bcs
    sh.rho_g.value = 0.0  # gravity off: a free shell would fall
    sh.u.x.array[:] = 0.0
    sh.A_C.value = 0.2
    radii = []
    for _ in range(25):
        sh.viscous_step()
        radii.append(sphere_fit(deformed_nodes(sh))[0])
    pinned = sphere_shell(0.4)
    pinned.A_C.value = 0.2
    pinned.solve()
    r_eq = sphere_fit(deformed_nodes(pinned))[0]
    assert abs(radii[-1] - r_eq) < 1e-8, (radii[-1], r_eq)
    assert all(a >= b - 1e-12 for a, b in zip(radii, radii[1:]))  # monotone overdamped approach
    # no rigid drift: elastic forces are self-equilibrated, so each viscous step keeps the
    # area-weighted mean displacement ∫u dω at zero (the discrete rigid-translation invariant)
    mean_u = [sh.mesh.comm.allreduce(fem.assemble_scalar(fem.form(sh.u[i] * sh.dx))) for i in range(3)]
    assert np.max(np.abs(mean_u)) < 1e-10, mean_u


def test_area_ratio_finds_crushed_and_folded_elements(free_sphere):
    """x = λX scales every area element by λ² (exact for the P2 interpolant); the mirror image
    x = (X, Y, -Z) reverses the orientation: ratio -(1 - 2 n_z²), -1 on the equator."""
    sh = free_sphere
    keep = sh.u.x.array.copy()  # the module's other tests leave a relaxed state
    try:
        sh.u.x.array[:] = 0.0
        assert abs(sh.area_ratio()[0] - 1.0) < 1e-10 and sh.fold_note() == ""
        sh.u.interpolate(lambda x: -0.5 * x)
        ratio, _ = sh.area_ratio()
        assert abs(ratio - 0.25) < 1e-10
        assert "crushed to 25 %" in sh.fold_note(below=0.3)
        sh.u.interpolate(lambda x: np.vstack([0 * x[0], 0 * x[0], -2 * x[2]]))
        ratio, X = sh.area_ratio()
        assert -1.0 - 1e-10 <= ratio < -0.95 and abs(X[2]) < 0.1
        assert "folds back inside an element" in sh.fold_note()
    finally:
        sh.u.x.array[:] = keep


def test_strong_contraction_needs_and_gets_continuation():
    """A_C c = 3 (area to 5 %): plain Newton fails with a named reason; continuation converges
    to the exact compatible radius e^{-1.5}."""
    from shellwave.solvers.shell import continuation
    from shellwave.verify.shells import deformed_nodes, sphere_fit, sphere_shell
    sh = sphere_shell(0.4, petsc_options={"snes_max_it": 15})
    sh.A_C.value, sh.A_I.value = 3.0, 1 - np.exp(-1.5)
    with pytest.raises(SolverError, match="DIVERGED"):
        sh.solve()
    assert np.isfinite(sh.u.x.array).all()
    sh.u.x.array[:] = 0.0

    def apply(s):
        sh.A_C.value, sh.A_I.value = 3.0 * s, 1 - np.exp(-1.5 * s)
    hist = continuation(sh, apply)
    r, spread = sphere_fit(deformed_nodes(sh))
    assert abs(r - np.exp(-1.5)) < 1e-8 and spread < 1e-8 and len(hist) >= 2


def test_thin_shell_and_curvature_inversion_converge_or_stop_cleanly():
    from shellwave.solvers.shell import continuation
    from shellwave.verify.shells import deformed_nodes, incompatible_sphere_radius, sphere_fit, sphere_shell
    thin = sphere_shell(0.4, thickness=1e-3)
    thin.A_C.value = 0.2
    thin.solve()
    r, _ = sphere_fit(deformed_nodes(thin))
    assert abs(r - incompatible_sphere_radius(np.exp(-0.2), 1e-3)) < 1e-5
    inv = sphere_shell(0.4)

    def apply(s):
        inv.A_I.value = 11.0 * s  # 1 - A_I c = -10
    try:
        continuation(inv, apply, steps=4)
    except SolverError as e:
        assert "continuation stopped" in str(e)
    assert np.isfinite(inv.u.x.array).all()


@pytest.mark.parallel
def test_one_and_two_ranks_agree():
    """The distributed solve (shared-facet ghosting, interior-facet terms across ranks) gives
    the serial answer: compare with the same problem on COMM_SELF on every rank."""
    from mpi4py import MPI
    if MPI.COMM_WORLD.size == 1:
        pytest.skip("compares a distributed run with a serial one: the 2-rank session")

    from shellwave.verify.shells import deformed_nodes, sphere_fit, sphere_shell
    radii = {}
    for name, comm in (("world", MPI.COMM_WORLD), ("self", MPI.COMM_SELF)):
        sh = sphere_shell(0.4, comm=comm, volume_penalty=0.1)
        sh.A_C.value = 0.2
        its = sh.solve()
        radii[name] = (sphere_fit(deformed_nodes(sh))[0], sh.energy_value(), its)
    assert abs(radii["world"][0] - radii["self"][0]) < 1e-12
    assert abs(radii["world"][1] - radii["self"][1]) < 1e-12 * abs(radii["self"][1])
    assert radii["world"][2] == radii["self"][2]


@pytest.mark.parametrize("kind,exact", [
    # cube: 12 edges of length 1 folded by π/2; prism (a = length = 1): 3 long edges folded by
    # 2π/3 and 6 end edges by π/2
    ("cube", 12 * np.pi / 2),
    ("prism", 3 * 2 * np.pi / 3 + 6 * np.pi / 2),
])
@pytest.mark.parallel
def test_hinge_angle_is_the_fold_angle_of_sharp_edges(kind, exact):
    """∫ θ ds over the interior edges of the undeformed faceted mesh = Σ length × fold angle.
    The sine measure ½[N⁺·μ⁻ + N⁻·μ⁺] gives 12 (cube) and 3·sin(2π/3) + 6 (prism) instead."""
    import ufl
    from dolfinx import fem
    from mpi4py import MPI

    from shellwave.geometry import meshes
    from shellwave.physics.koiter import hinge_angle, kinematics

    mesh = meshes.build(kind, size=0.25, order=1).mesh
    theta = hinge_angle(kinematics(mesh), ufl.FacetNormal(mesh))
    total = mesh.comm.allreduce(fem.assemble_scalar(fem.form(theta * ufl.dS)), op=MPI.SUM)
    assert abs(abs(total) - exact) < 1e-10 * exact


def test_matrix_free_operator_with_a_kept_lu():
    """-snes_mf_operator with GMRES and the LU of a stale Jacobian (the chord mode of the
    coupled driver): the finite-difference operator follows the iterate, so Newton–Krylov
    reaches the same equilibrium as plain Newton (the branch used to raise AttributeError)."""
    from shellwave.verify.shells import sphere_shell
    ref = sphere_shell(0.4)
    ref.A_C.value = 0.2
    ref.solve()
    sh = sphere_shell(0.4, petsc_options={"snes_mf_operator": None, "ksp_type": "gmres", "ksp_rtol": 1e-10,
                                          "snes_rtol": 1e-10, "snes_max_it": 40})
    sh.A_C.value = 0.1
    sh.solve()                      # Jacobian assembled at the A_C = 0.1 state ...
    sh.reuse_jacobian = True
    sh.A_C.value = 0.2
    n_jac = sh.counts["jacobian"]
    its = sh.solve()                # ... and kept as the preconditioner for A_C = 0.2
    assert sh.counts["jacobian"] == n_jac and its > 0
    assert np.max(np.abs(sh.u.x.array - ref.u.x.array)) < 1e-8


def test_jacobian_is_the_derivative_of_the_residual(free_sphere):
    """The Jacobian assembled in parts (hinges, cells) against central differences of the
    residual at a deformed state, pinned rows included (their diagonal 1 once, not per part)."""
    from dolfinx.fem import petsc as fem_petsc

    from shellwave.solvers.shell import pin_points
    from shellwave.verify.shells import SPHERE_PINS
    sh = free_sphere
    assert len(sh._J) == 2 and "viscous increment" in sh.terms
    keep_bcs, sh.bcs = sh.bcs, pin_points(sh.V, SPHERE_PINS)
    try:
        sh.u_prev.x.array[:] = 0.0
        sh.u.interpolate(lambda x: 0.05 * np.vstack([np.sin(3 * x[1]), x[0] * x[2], np.cos(2 * x[0]) - 1]))
        x = sh.u.x.petsc_vec.copy()
        d_fun = sh.u.copy()
        d_fun.interpolate(lambda x: np.vstack([x[1] * x[2], np.sin(2 * x[2]), x[0] ** 2]))
        d = d_fun.x.petsc_vec
        pinned = np.concatenate([bc.dof_indices()[0][: bc.dof_indices()[1]] for bc in sh.bcs])
        sh.assemble_jacobian(x)
        Jd = d.duplicate()
        # the pinned rows are the identity (the residual there is x - 0), the columns zeroed
        sh.A.mult(d, Jd)
        assert len(pinned) and np.allclose(Jd.array[pinned], d.array[pinned], rtol=1e-12, atol=0)
        d.array[pinned] = 0.0
        sh.A.mult(d, Jd)
        eps = 1e-6
        bp, bm = fem_petsc.create_vector(sh.V), fem_petsc.create_vector(sh.V)
        sh.assemble_residual(x + eps * d, bp)
        sh.assemble_residual(x - eps * d, bm)
        fd = (bp - bm) / (2 * eps)
        err = (fd - Jd).norm() / Jd.norm()
        assert err < 1e-8, err  # (1.6e-10 measured: round-off of the difference)
    finally:
        sh.bcs = keep_bcs
        sh.u.x.array[:] = 0.0
