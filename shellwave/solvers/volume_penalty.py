"""The volume penalty μ_V (V − V̄)² of a closed shell (docs/model.md §1.3) as its solver needs it.

V is global, so its Hessian 2μ_V [(V − V̄) ∇²V + ∇V ∇Vᵀ] is a sparse part plus a dense rank-one
part: the sparse part is added to the assembled Jacobian, the rank-one factor
U = √(2μ_V) ∇V is handed to a low-rank (LRC) operator and applied exactly by a Sherman–Morrison
update of the sparse part's LU (``shellwave.solvers.shell._ShermanMorrison``). The UFL of V is
``shellwave.physics.volume.enclosed_volume``.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from petsc4py import PETSc

from shellwave.physics.volume import enclosed_volume


class VolumePenalty:
    """μ_V (V − V̄)² for the displacement ``u`` on ``V``; V̄ is the volume at construction.

    ``bcs``: the shell's Dirichlet conditions (the gradient and the sparse part are zero on
    their rows, as the shell's own residual and Jacobian are)."""

    def __init__(self, mesh, V, u, mu_V: float, dx, bcs, jit_options: dict):
        vol = enclosed_volume(mesh, u, dx)
        v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
        self.mesh, self.mu_V, self.bcs = mesh, mu_V, bcs
        self._vol = fem.form(vol, jit_options=jit_options)
        self._dvol = fem.form(ufl.derivative(vol, u, v), jit_options=jit_options)
        self._d2vol = fem.form(ufl.derivative(ufl.derivative(vol, u, v), u, du), jit_options=jit_options)
        self.V_bar = self.volume()
        self.gradient = fem_petsc.create_vector(V)   # ∇V at the last assemble_gradient()
        self._d2 = None
        self.factor = None                            # U = √(2μ_V) ∇V at the last set_low_rank()

    def volume(self) -> float:
        return self.mesh.comm.allreduce(fem.assemble_scalar(self._vol))

    def energy(self) -> float:
        return self.mu_V * (self.volume() - self.V_bar) ** 2

    def pressure(self) -> float:
        """dE_V/dV = 2μ_V (V − V̄)."""
        return 2 * self.mu_V * (self.volume() - self.V_bar)

    def assemble_gradient(self) -> None:
        g = self.gradient
        with g.localForm() as gl:
            gl.set(0.0)
        fem_petsc.assemble_vector(g, self._dvol)
        g.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fem_petsc.set_bc(g, self.bcs, alpha=0.0)

    def add_residual(self, b) -> None:
        """b += 2μ_V (V − V̄) ∇V (b: owned values, before the ghost reduction of the caller)."""
        self.assemble_gradient()
        b.axpy(self.pressure(), self.gradient)

    def assemble_second_derivative(self) -> None:
        """∇²V into its own matrix (zero on the BC rows and columns)."""
        self._d2 = self._d2 or fem_petsc.create_matrix(self._d2vol)
        self._d2.zeroEntries()
        fem_petsc.assemble_matrix(self._d2, self._d2vol, self.bcs, diag=0.0)
        self._d2.assemble()

    def add_sparse_part(self, A) -> None:
        """A += 2μ_V (V − V̄) ∇²V (after assemble_second_derivative, A assembled)."""
        A.axpy(self.pressure(), self._d2)

    def set_low_rank(self, U_mat) -> None:
        """The one column of the dense ``U_mat`` ← √(2μ_V) ∇V, so that J = A + U Uᵀ."""
        self.assemble_gradient()
        col = U_mat.getDenseColumnVec(0)
        self.gradient.copy(col)
        col.scale(np.sqrt(2 * self.mu_V))
        self.factor = col.copy()
        U_mat.restoreDenseColumnVec(0)
        U_mat.assemble()
