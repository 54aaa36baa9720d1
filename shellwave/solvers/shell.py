"""The shell's solver: a Koiter energy (shellwave.physics.koiter, with the optional loads,
volume penalty, contact and viscous terms a scene asks for and no others) compiled once into
residual and Jacobian (``ufl.derivative``), solved by PETSc SNES under the prefix ``shell_``.

The volume penalty μ_V (V − V̄)² (shellwave.physics.volume) is global: its Jacobian is the sparse
part plus the rank-one 2μ_V ∇V ∇Vᵀ, applied exactly by a Sherman–Morrison update of the LU
(``_ShermanMorrison``). With a ground, the contact and friction part of the Jacobian may be a
form of its own (``split_ground``), so a chord can keep the shell's part and refresh that one.

* ``ShellOptions.rest_curvature`` κ̄ (a UFL 3x3 tensor in the same ambient frame as b):
  b̄ = (1 - A_I c) b̄₀ + P0 κ̄ P0 (shellwave.physics.koiter). Put Constants in κ̄ to change it
  without a recompile.
* ``edge_moments`` = [(facet_tags, tag, m, axis)]: a conservative moment m (per reference
  length, times ``load_factor``) about ``axis`` (shellwave.physics.loads.edge_moment). The
  rotation is measured from the state at the start of each ``solve()``, so load-step large
  rotations; ``energy_value()`` counts the moment work from that state.
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, field

import numpy as np
import ufl
from dolfinx import cpp as _cpp
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from shellwave.errors import InputError, SolverError
from shellwave.physics import loads
from shellwave.physics.koiter import (Activation, Material, ShellConstants,
                                      kinematics, koiter_energy)
from shellwave.solvers.jit import JIT, compile_forms
from shellwave.solvers.volume_penalty import VolumePenalty
from shellwave.solvers.petsc import reason_name, scoped_options, set_from_options, weak_callback


@dataclass
class PointLoad:
    point: np.ndarray
    force: np.ndarray


@dataclass
class ShellOptions:
    degree: int = 2
    beta: float = 20.0               # CIP penalty (results insensitive over 10–40; see tests)
    quadrature_degree: int = 4
    volume_penalty: float = 0.0      # μ_V; 0: the volume term is not built
    gravity: tuple | None = None     # (ρ, g, unit direction of gravity)
    viscosity: float = 0.0           # η/Δt of the viscous increment; 0: not built
    rest_curvature: object = None    # UFL 3x3 tensor added to b̄ (module docstring); None: not built
    ground: object = None            # contact.Ground: penalty contact + friction; None: not built
    # with a ground: the ground's Jacobian also as a form of its own, refreshed at every
    # iteration of a chord on the kept shell Jacobian (KoiterShell._ground_update; the coupled
    # driver's "ground" attempts)
    split_ground_jacobian: bool = False
    prefix: str = "shell_"
    petsc_options: dict = field(default_factory=dict)


class KoiterShell:
    """Energy, residual (ufl.derivative) and Jacobian of a Koiter shell; SNES solve.

    ``bcs``: a callable V -> list of DirichletBCs on the displacement space (see
    ``pin_points`` and ``fix_facets``); BCs made on another space would be ignored.
    ``clamped`` / ``symmetry``: lists of (facet_tags, tag[, plane normal]) for weak rotation
    conditions; ``line_loads``: (facet_tags, tag, force per length vector);
    ``surface_load``: force per reference area (vector); ``point_loads``: PointLoad list;
    ``edge_moments``: (facet_tags, tag, moment per length, axis) (module docstring).
    Load vectors and moments may be Constants (then changing them needs no recompile).
    """

    def __init__(self, mesh, material: Material, *, activation: Activation | None = None,
                 options: ShellOptions | None = None, bcs=(), clamped=(), symmetry=(),
                 line_loads=(), surface_load=None, point_loads=(), edge_moments=()):
        self.mesh, self.material = mesh, material
        self.opt = options or ShellOptions()
        self.act = activation or Activation()
        self.V = fem.functionspace(mesh, ("Lagrange", self.opt.degree, (3,)))
        self.u = fem.Function(self.V, name="u")
        g = self.opt.ground
        self._friction = g is not None and g.friction > 0
        self.u_prev = fem.Function(self.V, name="u_prev") if self.opt.viscosity > 0 or self._friction else None
        self.eta = None  # the viscosity Constant, when built
        # state from which edge-moment rotations are measured (reset at every solve())
        self.u_moment_ref = fem.Function(self.V, name="u_moment_ref") if edge_moments else None
        self.bcs = list(bcs(self.V)) if callable(bcs) else list(bcs)
        self.load_factor = fem.Constant(mesh, PETSc.ScalarType(1.0))
        self.terms: list[str] = []
        self._E_ground = None
        md = {"quadrature_degree": self.opt.quadrature_degree}
        self.dx = ufl.Measure("dx", domain=mesh, metadata=md)
        self.dS = ufl.Measure("dS", domain=mesh, metadata=md)
        self.energy = self._energy(clamped, symmetry, line_loads, surface_load, edge_moments)
        v, du = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        residual = ufl.derivative(self.energy, self.u, v)
        # the Jacobian as one form per integral type (the hinges' interior-facet part is the
        # largest C file): compiled side by side, assembled one after the other into one matrix
        jacobian = _by_integral_type(ufl.derivative(residual, self.u, du))
        ground = None
        if self._E_ground is not None and self.opt.split_ground_jacobian:
            # the ground's part of the Jacobian alone: a chord keeps the shell's part and refreshes
            # this one at every iteration (the contact and stick/slip pattern change within a step);
            # times ±1: added to or taken from an assembled matrix of the full pattern
            self._ground_sign = fem.Constant(mesh, PETSc.ScalarType(1.0))
            ground = self._ground_sign * ufl.derivative(ufl.derivative(self._E_ground, self.u, v), self.u, du)
        # largest first: the hinges' Jacobian, then the rest of it
        ufl_forms = [*jacobian[::-1], residual, self.energy] + ([ground] if ground is not None else [])
        compile_forms(mesh.comm, ufl_forms, JIT, what="shell forms")
        self._J = [fem.form(a, jit_options=JIT) for a in jacobian]
        self._R = fem.form(residual, jit_options=JIT)
        self._E = fem.form(self.energy, jit_options=JIT)
        self._J_ground = None if ground is None else fem.form(ground, jit_options=JIT)
        self._point_loads = self._locate_point_loads(point_loads)
        self._setup_volume()
        self._setup_snes()

    # -- energy ----------------------------------------------------------------------------
    def _constants(self):
        """Material and activation numbers as Constants: changing them needs no recompile."""
        k = ShellConstants.build(self.mesh, self.material, self.act, self.opt.beta)
        self.constants = k
        self.Y, self.h, self.nu, self.beta, self.A_C, self.A_I = k.Y, k.h, k.nu, k.beta, k.A_C, k.A_I

    def _energy(self, clamped, symmetry, line_loads, surface_load, edge_moments=()):
        """The Koiter energy plus the terms the options and arguments ask for, and no others."""
        self._constants()
        mesh, o = self.mesh, self.opt
        E, terms, k = koiter_energy(mesh, self.u, self.constants, self.act, dx=self.dx, dS=self.dS,
                                    quadrature_degree=o.quadrature_degree, rest_curvature=o.rest_curvature,
                                    clamped=clamped, symmetry=symmetry)
        self.terms += terms
        if o.gravity is not None:
            rho, g, direction = o.gravity
            self.rho_g = fem.Constant(mesh, PETSc.ScalarType(rho * g))
            E += loads.gravity(self.u, self.rho_g, direction, self.dx)
            self.terms.append("gravity")
        if surface_load is not None:
            E += loads.surface_load(self.u, surface_load, self.load_factor, self.dx)
            self.terms.append("surface load")
        for ft, tag, f in line_loads:
            ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)
            E += loads.line_load(self.u, f, self.load_factor, ds(tag))
            self.terms.append(f"line load {tag}")
        for ft, tag, m, axis in edge_moments:
            ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft, metadata={"quadrature_degree": o.quadrature_degree})
            E += loads.edge_moment(mesh, k.N, self.u_moment_ref, m, axis, self.load_factor, ds(tag))
            self.terms.append(f"edge moment {tag}")
        if o.ground is not None:
            from shellwave.physics.contact import GroundForms
            self.ground = GroundForms(mesh, o.ground, self.material.h)
            E_g = self.ground.normal_energy(self.u) * self.dx
            self.terms.append("ground contact")
            if self._friction:
                E_g += self.ground.friction_energy(self.u, self.u_prev) * self.dx
                self.terms.append("ground friction")
            self._E_ground = E_g
            E += E_g
        if o.viscosity > 0:
            # a Constant: settling and step cuts raise it (a shorter pseudo-time step)
            self.eta = fem.Constant(mesh, PETSc.ScalarType(o.viscosity))
            E += loads.viscous_increment(self.u, self.u_prev, self.eta, self.dx)
            self.terms.append("viscous increment")
        return E

    # -- volume penalty (a rank-one Jacobian update) ---------------------------------------
    def _setup_volume(self):
        self.mu_V = self.opt.volume_penalty
        self._volume = None if self.mu_V == 0.0 else VolumePenalty(self.mesh, self.V, self.u, self.mu_V, self.dx,
                                                                   self.bcs, JIT)
        if self._volume is not None:
            self.V_bar = self._volume.V_bar
            self.terms.append("volume penalty")

    @property
    def has_volume(self) -> bool:
        """Whether the volume penalty is built (μ_V > 0)."""
        return self._volume is not None

    def volume(self) -> float:
        """The enclosed volume of the current state (volume penalty only)."""
        return self._volume.volume()

    # -- loads -----------------------------------------------------------------------------
    def _locate_point_loads(self, loads):
        out = []
        for pl in loads:
            p = np.asarray(pl.point, float)
            for i in range(3):
                Vi, to_parent = self.V.sub(i).collapse()
                dofs = fem.locate_dofs_geometrical(
                    (self.V.sub(i), Vi), lambda x, p=p: np.linalg.norm(x - p[:, None], axis=0) < 1e-8)
                owned = dofs[0][dofs[0] < self.V.dofmap.index_map.size_local * 3]
                n = self.mesh.comm.allreduce(len(owned))
                if n != 1:
                    raise InputError(f"point load at {p.tolist()}: no mesh node there (found {n}); "
                                     f"put a mesh vertex at the load point")
                out.append((owned, float(pl.force[i])))
        self.terms += ["point loads"] if loads else []
        return out

    # -- SNES ------------------------------------------------------------------------------
    def _setup_snes(self):
        comm = self.mesh.comm
        self.A = _create_matrix(self._J)
        self._A_body = None  # the full Jacobian less the ground's part (made at the first assembly)
        self.b = fem_petsc.create_vector(self.V)
        self.x = fem_petsc.create_vector(self.V)
        self.snes = PETSc.SNES().create(comm)
        pre = self.opt.prefix
        self.snes.setOptionsPrefix(pre)
        defaults = {"snes_type": "newtonls", "snes_linesearch_type": "bt", "snes_rtol": 1e-10,
                    "snes_atol": 1e-12, "snes_stol": 0.0, "snes_max_it": 50,
                    "ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        user = set(self.opt.petsc_options) | {k for k in ("ksp_type", "pc_type") if PETSc.Options().hasName(pre + k)}
        self._sherman_morrison = self._volume is not None and not ({"ksp_type", "pc_type"} & user)
        if self._volume is not None:
            # rank-one update of the Jacobian: the operator is LRC(A, u, u), u = sqrt(2μ_V) ∂V/∂u.
            # Default: one exact Sherman–Morrison solve with the LU of A (_ShermanMorrison);
            # with a user-chosen KSP/PC (e.g. -shell_ksp_type gmres -shell_pc_type lu) the LU of
            # A preconditions the LRC operator instead (GMRES: 2 iterations per Newton step).
            defaults.update({"ksp_type": "gmres", "ksp_rtol": 1e-12, "ksp_atol": 1e-14, "ksp_max_it": 20})
        defaults.update(self.opt.petsc_options)
        self.snes.setFunction(weak_callback(self._residual), self.b)
        if self._volume is not None:
            self._g_mat = PETSc.Mat().createDense([self.b.getSizes(), 1], comm=comm)
            self._g_mat.setUp()
            self._g_mat.assemble()
            self.J_op = PETSc.Mat().createLRC(self.A, self._g_mat, None, self._g_mat)
            self.snes.setJacobian(weak_callback(self._jacobian), self.J_op, self.A)
        else:
            self.snes.setJacobian(weak_callback(self._jacobian), self.A, self.A)
        if self.opt.ground is not None:
            # contact and friction are far from quadratic: a line search on the energy (the
            # problem is a minimisation) instead of on ‖F‖, which stalls at the friction kink
            self.snes.setObjective(weak_callback(self._objective))
            self.snes.setLineSearchPreCheck(weak_callback(self._descent_precheck))
        set_from_options(self.snes, pre, defaults)
        if self._sherman_morrison:
            ksp = self.snes.getKSP()
            ksp.setType(PETSc.KSP.Type.PREONLY)
            pc = ksp.getPC()
            pc.setType(PETSc.PC.Type.PYTHON)
            pc.setPythonContext(_ShermanMorrison(self))
        self.iterations_total = 0
        self.jacobian_assemblies = 0
        self.negative_curvature_steps = 0
        # chord mode (coupled time loops): keep the Jacobian and its LU across iterations and
        # solves until request_jacobian() (petsc4py has no SNESSetLagJacobian)
        self.reuse_jacobian = False
        self.ground_refresh = False  # with reuse_jacobian: the ground's part still refreshed
        self._jacobian_stale = True
        self.timings = {"residual": 0.0, "jacobian": 0.0, "ground_jacobian": 0.0}
        self.counts = {"residual": 0, "jacobian": 0, "ground_jacobian": 0}

    def _descent_precheck(self, x, y):
        # SNES steps x - λy. An uphill Newton direction (Fᵀy < 0) means yᵀJy < 0: the
        # Hessian is indefinite (measured: a prism buckling under its weight). -y then goes
        # downhill along negative curvature, where a line search on the energy finds a step.
        if self.b.dot(y) < 0:
            y.scale(-1.0)
            self.negative_curvature_steps += 1

    def _objective(self, snes, x):
        self.assign(x)
        return self.energy_value()

    def assign(self, x):
        """u ← the PETSc vector x (ghosts updated)."""
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        fem_petsc.assign(x, self.u)

    def _residual(self, snes, x, b):
        t0 = time.perf_counter()
        self.assemble_residual(x, b)
        self.timings["residual"] += time.perf_counter() - t0
        self.counts["residual"] += 1

    def assemble_residual(self, x, b):
        """b ← the residual at x (volume penalty, point loads and BCs included)."""
        self.assign(x)
        with b.localForm() as bl:
            bl.set(0.0)
        fem_petsc.assemble_vector(b, self._R)
        if self._volume is not None:
            self._volume.add_residual(b)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        lf = float(self.load_factor.value)
        arr = b.getArray()
        for dofs, f in self._point_loads:
            arr[dofs] -= lf * f
        fem_petsc.set_bc(b, self.bcs, x, -1.0)

    @property
    def split_ground(self) -> bool:
        """Whether the ground's Jacobian is a form of its own (``ShellOptions.split_ground_jacobian``
        with a ground): a chord may then refresh only that part."""
        return self._J_ground is not None

    def request_jacobian(self) -> None:
        """With ``reuse_jacobian``: assemble (and so re-factorise) at the next iteration."""
        self._jacobian_stale = True

    def _jacobian(self, snes, x, J, P):
        if J.getType() == "mffd":  # -snes_mf_operator: the FD operator's base point moves every iteration
            J.assemble()
        if self.reuse_jacobian and not self._jacobian_stale:
            if self._J_ground is not None and self.ground_refresh:
                t0 = time.perf_counter()
                self._ground_update(x)  # a changed matrix: the PC re-factorises
                self.timings["ground_jacobian"] += time.perf_counter() - t0
                self.counts["ground_jacobian"] += 1
            return  # unchanged matrix state: the PC keeps its factorisation (a chord step)
        self._jacobian_stale = False
        t0 = time.perf_counter()
        self.assemble_jacobian(x)
        self.timings["jacobian"] += time.perf_counter() - t0
        self.counts["jacobian"] += 1

    def assemble_jacobian(self, x):
        """A ← the Jacobian at x (the volume penalty's sparse part and low-rank factor included)."""
        self.assign(x)
        self.A.zeroEntries()
        for a in self._J:
            # (BC rows: the diagonal is inserted, not added, so once per part still gives 1; PETSc
            # needs a flush between those inserts and the next part's adds)
            fem_petsc.assemble_matrix(self.A, a, self.bcs)
            self.A.assemble(PETSc.Mat.AssemblyType.FLUSH)
        if self._volume is not None:  # 2μ_V (V - V̄) d²V into the sparse part (the rank-one part below)
            self._volume.assemble_second_derivative()
        self.A.assemble()
        if self._volume is not None:
            self._volume.add_sparse_part(self.A)
        if self._J_ground is not None:
            if self._A_body is None:
                self._A_body = self.A.duplicate(copy=True)
            else:
                self.A.copy(self._A_body, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            self._add_ground(self._A_body, -1.0)
        if self._volume is not None:
            self._volume.set_low_rank(self._g_mat)  # J = A + U Uᵀ with U = sqrt(2μ_V) ∂V/∂u
            self.J_op.setLRCMats(self.A, self._g_mat, None, self._g_mat)
        self.jacobian_assemblies += 1

    def _add_ground(self, M, sign: float):
        """M += sign × the ground's Jacobian at the current u (no new nonzeros); the BC rows
        and columns untouched (DOLFINx inserts, not adds, the diagonal: 1, as M has)."""
        self._ground_sign.value = sign
        fem_petsc.assemble_matrix(M, self._J_ground, self.bcs, diag=1.0)
        M.assemble()

    def _ground_update(self, x):
        """A = the kept shell part + the ground's part at x."""
        self.assign(x)
        self._A_body.copy(self.A, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        self._add_ground(self.A, 1.0)

    def solve(self, raise_on_failure: bool = True) -> int:
        """Newton from the current u; returns the iteration count (SolverError on failure)."""
        if self.u_moment_ref is not None:
            self.u_moment_ref.x.array[:] = self.u.x.array
        fem_petsc.assign(self.u, self.x)
        fem_petsc.set_bc(self.x, self.bcs)
        # the scene's options stay in the database while the solver sets up what it creates on
        # first use (the LU factor reads -shell_mat_mumps_*, the volume term's inner LU -shell_sm_*)
        with scoped_options(self.opt.prefix, self.opt.petsc_options):
            self.snes.solve(None, self.x)
        reason = self.snes.getConvergedReason()
        its = self.snes.getIterationNumber()
        self.iterations_total += its
        if reason < 0 or not np.isfinite(self.x.norm()):
            if raise_on_failure:
                raise SolverError(f"shell SNES failed after {its} iterations: "
                                  f"{reason_name(PETSc.SNES.ConvergedReason, reason)}")
            return -1
        self.assign(self.x)
        self.u.x.scatter_forward()
        return its

    def viscous_step(self, raise_on_failure: bool = True) -> int:
        """One overdamped step: minimise E + η/(2Δt)‖u - uⁿ‖² from uⁿ = the current u."""
        if self.u_prev is None:
            raise InputError("shell.viscosity: the viscous step needs viscosity > 0 (or friction)")
        self.u_prev.x.array[:] = self.u.x.array
        return self.solve(raise_on_failure=raise_on_failure)

    def energy_value(self) -> float:
        e = self.mesh.comm.allreduce(fem.assemble_scalar(self._E))
        if self._volume is not None:
            e += self._volume.energy()
        return e

    def stored_energy(self) -> float:
        """Elastic + volume + load/gravity/contact energy of u, without the dissipative terms
        (viscous increment, friction): they vanish at u_prev = u."""
        if self.u_prev is None:
            return self.energy_value()
        keep = self.u_prev.x.array.copy()
        self.u_prev.x.array[:] = self.u.x.array
        try:
            return self.energy_value()
        finally:
            self.u_prev.x.array[:] = keep

    def contact_state(self) -> dict[str, float]:
        """Ground contact of u: normal force ∫p dω₀, patch area (reference area with d > 0),
        max penetration over the nodes, and the weight ρg ∫dω₀ it has to carry."""
        if self.opt.ground is None:
            raise InputError("contact_state: the shell has no ground")
        g = self.ground.ground
        if not hasattr(self, "_contact_forms"):
            d = self.ground.penetration(self.u)
            one = fem.Constant(self.mesh, PETSc.ScalarType(1.0))
            self._contact_forms = [fem.form(f, jit_options=JIT) for f in (
                self.ground.pressure(self.u) * self.dx,
                ufl.conditional(ufl.gt(d, 0.0), 1.0, 0.0) * self.dx, one * self.dx)]
            self._dof_X = self.V.tabulate_dof_coordinates()
        comm = self.mesh.comm
        force, area, area0 = (comm.allreduce(fem.assemble_scalar(f)) for f in self._contact_forms)
        x = self._dof_X + self.u.x.array.reshape(-1, 3)
        pen = comm.allreduce(float((g.height - x @ g.n).max(initial=-np.inf)), op=MPI.MAX)
        return {"normal_force": force, "weight": g.weight_per_area * area0, "patch_area": area,
                "max_penetration": pen}

    def area_ratio(self) -> tuple[float, np.ndarray]:
        """The smallest signed ratio of deformed to reference area element, (F t0 × F t1)·n₀/|n₀|²
        with n₀ = t0 × t1, over the mesh (at the points of a DG space of degree 2p), and where it is
        (reference coordinates). Below 0 the deformed surface folds back inside an element: its
        normal flips, the hinge angle meets the atan2 cut at π and the energy jumps, and Newton stops
        converging (docs/notes-shell.md)."""
        if not hasattr(self, "_ratio"):
            J = ufl.Jacobian(self.mesh)
            k = kinematics(self.mesh, self.u)
            n, n0 = ufl.cross(k.F * J[:, 0], k.F * J[:, 1]), ufl.cross(J[:, 0], J[:, 1])
            Q = fem.functionspace(self.mesh, ("DG", 2 * self.opt.degree))
            self._ratio = fem.Function(Q)
            self._ratio_expr = fem.Expression(ufl.dot(n, n0) / ufl.dot(n0, n0), Q.element.interpolation_points,
                                              jit_options=JIT)
            self._ratio_X = Q.tabulate_dof_coordinates()
        self._ratio.interpolate(self._ratio_expr)
        nloc = self._ratio.function_space.dofmap.index_map.size_local
        r = self._ratio.x.array[:nloc]
        i = int(r.argmin()) if r.size else -1
        local = (float(r[i]) if r.size else np.inf, self.mesh.comm.rank)
        val, owner = self.mesh.comm.allreduce(local, op=MPI.MINLOC)
        where = self.mesh.comm.bcast(self._ratio_X[i] if self.mesh.comm.rank == owner else None, root=owner)
        return val, np.asarray(where)

    def fold_note(self, below: float = 0.25, measured: tuple[float, np.ndarray] | None = None) -> str:
        """A clause for failure messages when an element is folded or crushed (ratio < ``below``);
        ``measured``: an ``area_ratio()`` result of the current state (not measured again)."""
        val, X = measured if measured is not None else self.area_ratio()
        if val >= below:
            return ""
        at = "(" + ", ".join(f"{v:.3g}" for v in X) + ")"
        what = "folds back inside an element" if val < 0 else f"is crushed to {100 * val:.0f} % of its area"
        return (f"; the surface {what} near X={at} (signed area ratio {val:.3g}): "
                f"the mesh does not resolve this deformation (refine mesh.size)")

    def residual_norm(self) -> float:
        fem_petsc.assign(self.u, self.x)
        self._residual(self.snes, self.x, self.b)
        return self.b.norm()


def _by_integral_type(form: ufl.Form) -> list[ufl.Form]:
    """``form`` as [cells and boundary edges, interior edges (the hinges)], the empty left out:
    assembled in this order, the sums are DOLFINx's for the whole form, bit for bit."""
    inner = [i for i in form.integrals() if i.integral_type() == "interior_facet"]
    rest = [i for i in form.integrals() if i.integral_type() != "interior_facet"]
    return [ufl.Form(p) for p in (rest, inner) if p]


def _create_matrix(forms: list[fem.Form]) -> PETSc.Mat:
    """A matrix with the union of the forms' sparsity patterns (they share the function spaces)."""
    V = forms[0].function_spaces
    maps = [W.dofmap.index_map for W in V]
    pattern = _cpp.la.SparsityPattern(V[0].mesh.comm, maps, [W.dofmap.index_map_bs for W in V])
    for a in forms:
        _cpp.fem.build_sparsity_pattern(pattern, a._cpp_object)
    pattern.finalize()
    return _cpp.la.petsc.create_matrix(V[0].mesh.comm, pattern, None)


class _ShermanMorrison:
    """Exact preconditioner (so KSP preonly solves exactly) for J = A + u uᵀ:
    J⁻¹b = A⁻¹b - w (uᵀA⁻¹b)/(1 + uᵀw), w = A⁻¹u computed when A is set up. One LU solve
    per application, against GMRES's 2–3 (each with an LRC product) before."""

    def __init__(self, shell: "KoiterShell"):
        self.sh = weakref.proxy(shell)  # the PC holds this context in C (see weak_callback)
        self.inner = None

    def setUp(self, pc):
        _, P = pc.getOperators()
        if self.inner is None:
            pre = self.sh.opt.prefix + "sm_"
            self.inner = PETSc.KSP().create(P.comm)
            self.inner.setOptionsPrefix(pre)
            set_from_options(self.inner, pre, {"ksp_type": "preonly", "pc_type": "lu",
                                               "pc_factor_mat_solver_type": "mumps"})
        self.inner.setOperators(P)
        self.inner.setUp()
        u = self.sh._volume.factor
        self.w = u.duplicate()
        self.inner.solve(u, self.w)
        self.denom = 1.0 + u.dot(self.w)

    def apply(self, pc, x, y):
        self.inner.solve(x, y)
        y.axpy(-self.sh._volume.factor.dot(y) / self.denom, self.w)


def pin_points(V, pins) -> list:
    """Dirichlet u_i = 0 at points: ``pins`` = [(point, components)], each point a mesh node.

    For a free closed shell the statically determinate set (pole: 0,1,2; opposite pole:
    0,1; one equator node: 1) removes the six rigid modes without loading the shell.
    """
    bcs = []
    for p, comps in pins:
        p = np.asarray(p, float)
        for i in comps:
            Vi, _ = V.sub(i).collapse()
            dofs = fem.locate_dofs_geometrical(
                (V.sub(i), Vi), lambda x, p=p: np.linalg.norm(x - p[:, None], axis=0) < 1e-8)
            n = V.mesh.comm.allreduce(int(np.sum(dofs[0] < V.dofmap.index_map.size_local * 3)))
            if n != 1:
                raise InputError(f"pin at {p.tolist()}: expected one mesh node there, found {n}")
            bcs.append(fem.dirichletbc(fem.Function(Vi), dofs, V.sub(i)))
    return bcs


def rigid_pins(mesh) -> list:
    """A statically determinate pin set for a free closed shell, chosen from mesh nodes.

    p1 (the top node, largest z): u = 0; p2 (the node farthest from p1): the two axis
    components most perpendicular to p2 - p1 (rotations about axes ⟂ p1p2); p3 (farthest
    from the line p1p2): the axis component along which a rotation about p1p2 moves it.
    Six constraints, no redundancy: a self-equilibrated load (chemical activation, volume
    penalty) gets zero reactions, so the pins remove rigid motions without biasing the shape.
    The choice depends only on the node set, so every partition pins the same nodes.
    """
    comm = mesh.comm
    X = mesh.geometry.x[: mesh.geometry.index_map().size_local]
    allX = comm.gather(X, root=0)
    pins = None
    if comm.rank == 0:
        X = np.concatenate(allX)
        X = X[np.lexsort((X[:, 0], X[:, 1], X[:, 2]))]
        p1 = X[-1]
        p2 = X[np.argmax(np.linalg.norm(X - p1, axis=1))]
        d = (p2 - p1) / np.linalg.norm(p2 - p1)
        off = (X - p1) - np.outer((X - p1) @ d, d)
        p3 = X[np.argmax(np.linalg.norm(off, axis=1))]
        keep2 = tuple(sorted(int(i) for i in np.argsort(np.abs(d))[:2]))
        move3 = np.cross(d, p3 - p1)
        pins = [(p1.tolist(), (0, 1, 2)), (p2.tolist(), keep2), (p3.tolist(), (int(np.argmax(np.abs(move3))),))]
    return comm.bcast(pins, root=0)


def fix_facets(V, facet_tags, tag: int, comps=(0, 1, 2)) -> list:
    """Dirichlet u_i = 0 on the tagged boundary edges."""
    fdim = V.mesh.topology.dim - 1
    facets = facet_tags.find(tag)
    bcs = []
    for i in comps:
        dofs = fem.locate_dofs_topological(V.sub(i), fdim, facets)
        bcs.append(fem.dirichletbc(PETSc.ScalarType(0.0), dofs, V.sub(i)))
    return bcs


def continuation(shell: KoiterShell, apply, *, steps: int = 1, max_cuts: int = 8, log=None) -> list[dict]:
    """Reach parameter value 1 from 0 by load stepping with step cutting.

    ``apply(s)`` sets the problem at fraction s (a load factor, A_C c, ...). A failed SNES
    solve restores the last converged u and halves the increment (at most ``max_cuts``
    times in a row); the last failure's SNES reason is raised as SolverError.
    """
    s, ds, cuts, history = 0.0, 1.0 / steps, 0, []
    u_good = shell.u.x.array.copy()
    while s < 1.0 - 1e-14:
        target = min(1.0, s + ds)
        apply(target)
        try:
            its = shell.solve()
        except SolverError as e:
            shell.u.x.array[:] = u_good
            cuts += 1
            if cuts > max_cuts or ds < 1e-6:  # (tiny successful steps between failures: a limit point)
                apply(s)
                raise SolverError(f"continuation stopped at s={s:.4g} after {cuts} step cuts in a row "
                                  f"(increment {ds:.2g}): {e}") from None
            ds *= 0.5
            if log:
                log(f"continuation: step to s={target:.4g} failed ({e}); cutting the step to {ds:.3g}")
            continue
        s, cuts = target, 0
        u_good = shell.u.x.array.copy()
        history.append({"s": s, "newton": its})
        if its <= 4:
            ds = min(2 * ds, 1.0)
    return history
