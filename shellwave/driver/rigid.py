"""A run of the chemistry on a given (rigid) surface: a scene without [shell].

Only what the scene uses is built: the second field's output only if asked for, no
displacement or metric terms. The loop, the output and the checkpoints are the
shared ones of :class:`shellwave.driver.loop.SceneRun`.
"""

from __future__ import annotations

from shellwave.driver.build import active_terms, build_model
from shellwave.driver.loop import SceneRun
from shellwave.solvers.chemistry import SurfaceChemistry

__all__ = ["RigidRun"]


class RigidRun(SceneRun):
    """The stepper is the :class:`SurfaceChemistry` itself; diagnostics.csv holds t, ∫c dA, max c."""

    row_header = ["t", "total_c", "max_c"]

    def build(self) -> SurfaceChemistry:
        sc = self.scene
        c = sc.chemistry
        return SurfaceChemistry(self.surface.mesh, build_model(sc), dt=sc.time.dt, degree=c.degree,
                                scheme=c.scheme or None,
                                petsc_options={k[len("chem_"):]: v for k, v in sc.petsc.items()})

    def row(self) -> list[float]:
        return [self.chem.t, self.chem.total(), float(self.chem.c.x.petsc_vec.max()[1])]

    def progress(self) -> str:
        return f"  max c={self.rows[-1][2]:.4g}"

    def summary_extra(self) -> dict:
        return {"active_terms": active_terms(self.chem),
                "diagnostics": {"total_c_initial": self.rows[0][1], "total_c_final": self.rows[-1][1],
                                "max_c_final": self.rows[-1][2], "csv": "diagnostics.csv"}}
