"""A run of a scene with an active shell: build only what it uses (the loop, checkpoints and
shared output are :class:`shellwave.driver.loop.SceneRun`'s).

Output folder (besides what every run writes):

    fields.xdmf          c (and v/w, u if asked) at output times; u is the shell's equilibrium
                         for the written c (open in ParaView, "Warp By Vector" with u)
    shape.csv            per output time: total c, volume error, centroid, max |u|, deviation
                         from rotational symmetry about the origin axis (summary.json
                         "diagnostics" → "axisymmetry_lost": when it first exceeds
                         shape.ASYMMETRY_LIMIT, logged as a warning; watched only where the
                         reference shape is a surface of revolution about that axis and
                         there is no ground)
    kymograph.csv        per output time: radius of mean curvature per reference polar-angle bin
                         (closed surfaces; the paper's Fig. 1c)
    locomotion.csv       scenes with a [ground]: per step centroid, distance walked along the
                         wave direction (in units of ℓ), normal force / weight, contact patch
                         area, max penetration, stored energy, c at the origin; summary.json
                         "locomotion" has the measured wave period and the net step per pulse
    checkpoint/          state of the last checkpoint (``shellwave run --resume DIR``); a
                         finished run writes one at its end, so it can be extended
                         (``--resume DIR --set time.t_end=T``; only the end time may change)

A resumed run continues in the same folder: the same fields.xdmf series, its own summary
``summary-resume-NNNNNN.json`` beside summary.json, arrival.xdmf and the csv files rewritten
for the whole run (the earlier rows unchanged).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from shellwave.config.scenes import Scene
from shellwave.coupling.splitting import CoupledShell, CouplingOptions
from shellwave.driver import shape
from shellwave.driver.build import build_model
from shellwave.driver.locomotion import HEADER, Tracker
from shellwave.driver.loop import SceneRun
from shellwave.driver.io import write_csv
from shellwave.errors import InputError
from shellwave.physics.contact import Ground, resting_height
from shellwave.physics.koiter import Material
from shellwave.physics.loads import viscosity_unit
from shellwave.physics.volume import penalty_unit
from shellwave.solvers.shell import ShellOptions, pin_points, rigid_pins

__all__ = ["CoupledRun", "build_coupled", "run_coupled"]

log = logging.getLogger("shellwave")


def build_coupled(scene: Scene, surface) -> CoupledShell:
    """The CoupledShell of a scene: volume term only if μ_V > 0, viscous term only if η > 0,
    deformed-metric chemistry only in sensitive mode."""
    sh, cp, ch = scene.shell, scene.coupling, scene.chemistry
    ell = scene.length
    mat = Material(Y=sh.Y, h=sh.h, nu=sh.nu)
    if sh.mu_V > 0 and not surface.closed:
        raise InputError("shell.mu_V: the volume penalty needs a closed surface; set it to 0")
    ground = None
    if scene.ground is not None:
        gs = scene.ground
        height = resting_height(surface.mesh, gs.normal) if gs.height == "auto" else float(gs.height)
        ground = Ground(normal=tuple(float(v) for v in gs.normal), height=height, rho=gs.rho, g=gs.g,
                        stiffness=gs.stiffness, friction=gs.friction, slip=gs.slip)
    if sh.pins == "auto":
        if not surface.closed:
            raise InputError("shell.pins: 'auto' (rigid-mode pins) needs a closed surface")
        bcs = lambda V: pin_points(V, rigid_pins(surface.mesh))  # noqa: E731
    else:
        if sh.viscosity == 0:
            raise InputError("shell.pins: 'none' leaves the rigid modes free; set shell.viscosity > 0")
        bcs = ()
    opts = ShellOptions(degree=sh.degree, beta=sh.beta, quadrature_degree=sh.quadrature_degree,
                        volume_penalty=sh.mu_V * penalty_unit(mat.Y, mat.h, ell),
                        viscosity=sh.viscosity * viscosity_unit(mat.Y, mat.h, ell), ground=ground,
                        split_ground_jacobian=cp.ground_jacobian == "split",
                        gravity=None if ground is None else (ground.rho, ground.g, tuple(-ground.n)),
                        petsc_options={k[len("shell_"):]: v for k, v in scene.petsc.items() if k.startswith("shell_")})
    chem_petsc = {k[len("chem_"):]: v for k, v in scene.petsc.items() if k.startswith("chem_")}
    return CoupledShell(surface.mesh, build_model(scene), mat, A_C=sh.A_C, A_I=sh.A_I, dt=scene.time.dt, length=ell,
                        options=CouplingOptions(mode=cp.mode, splitting=cp.splitting, refresh_its=cp.refresh_its,
                                                ground_chord_its=cp.ground_chord_its,
                                                max_cuts=cp.max_cuts, shell_rtol=cp.shell_rtol,
                                                relax_steps=cp.relax_steps, wave_form=cp.wave_form,
                                                shell_every=cp.shell_every,
                                                adaptive_tol=scene.time.tol if scene.time.adaptive else None),
                        shell_options=opts, bcs=bcs,
                        chem_kwargs=dict(degree=ch.degree, scheme=ch.scheme or None, petsc_options=chem_petsc))


def _perturb(cs: CoupledShell, amplitude: float, ell: float) -> None:
    """A smooth, partition-independent normal bump field (symmetry breaking for buckling)."""
    if amplitude == 0:
        return
    X = cs.shell.V.tabulate_dof_coordinates() / ell
    xi = np.sin(5.1 * X[:, 0] + 1.3) * np.cos(4.3 * X[:, 1] - 0.7) * np.sin(3.7 * X[:, 2] + 2.1)
    nrm = X / np.maximum(np.linalg.norm(X, axis=1, keepdims=True), 1e-12)
    cs.shell.u.x.array[:] += (amplitude * ell * xi[:, None] * nrm).ravel()


def active_terms(cs: CoupledShell) -> list[str]:
    from shellwave.driver.build import active_terms as chem_terms
    return chem_terms(cs.chem) + [f"shell: {t}" for t in cs.shell.terms] + [
        f"coupling: {cs.opt.mode}, {cs.opt.splitting if cs.opt.mode == 'sensitive' else 'one-way'}"] + (
        [f"chemistry: conservative form ({'c_t' if cs.model.name == 'telegraph' else 'c and w'} carried with the area)"]
        if cs.opt.wave_form == "conservative" else [])


class CoupledRun(SceneRun):
    """The stepper is the :class:`CoupledShell`; besides the shared output: u (and p) in
    fields.xdmf, shape.csv, kymograph.csv, locomotion.csv, the fold and symmetry watches."""

    row_header = ["t", "max_c", "shell_iterations", "jacobian_refreshes"]

    def build(self) -> CoupledShell:
        if self.scene.shell is None:
            raise InputError("--resume: the checkpointed scene has no shell")
        PETSc.Log.begin()
        self.lu_count0 = PETSc.Log.Event("MatLUFactorNum").getPerfInfo()["count"]  # the log spans a process's runs
        cs = build_coupled(self.scene, self.surface)
        comm, sc = self.comm, self.scene
        self.X_nodes, _ = shape.owned_nodes(cs.shell.V)
        self.centre_ref = shape.box_centre(self.X_nodes, comm) if sc.mesh.file else np.zeros(3)  # built-ins: at 0
        self.nbins = max(16, int(math.pi * sc.length / sc.mesh.size))
        self.shape_rows, self.kymo_rows = [], []
        # the smallest signed area ratio seen at the output steps (< 0: an element folds; see KoiterShell.area_ratio)
        self.area_min = {"ratio": np.inf, "t": None, "X": None}
        self.sym_lost: dict = {}
        self.tracker = None
        self._its = 0
        return cs

    @property
    def cs(self) -> CoupledShell:
        return self.stepper

    def _watch_symmetry(self) -> bool:
        """When the shape first stops being a surface of revolution about the origin's axis:
        watched only where the reference shape is one (a sphere, not a cube) and no ground breaks it."""
        X = self.X_nodes
        return self.surface.closed and self.cs.shell.opt.ground is None and shape.symmetry_lost(
            shape.axisymmetric_profile(X, X, self.p0, nbins=self.nbins, comm=self.comm, centre_ref=self.centre_ref),
            limit=0.1 * shape.ASYMMETRY_LIMIT) is None

    def _tracker(self) -> Tracker | None:
        ch = self.scene.chemistry
        if self.cs.shell.opt.ground is None:
            return None
        return Tracker(self.cs, self.p0, self.scene.length, ch.threshold * ch.C0, self.comm)

    def start(self) -> None:
        _perturb(self.cs, self.scene.shell.perturbation, self.scene.length)
        self.cs.start(steps=self.scene.coupling.start_steps)
        self.watch_symmetry = self._watch_symmetry()
        self.tracker = self._tracker()  # distances from the settled state

    def step(self) -> None:
        its0 = self.cs.stats["shell_iterations"]
        self.cs.step()
        self._its = self.cs.stats["shell_iterations"] - its0

    def row(self) -> list[float]:
        return [self.cs.t, float(self.chem.c.x.petsc_vec.max()[1]), self._its, self.cs.stats["jacobian_refreshes"]]

    def record(self, n: int) -> None:
        super().record(n)
        if self.tracker:
            self.tracker.record(self.cs.t)

    def written(self) -> list:
        wanted, cs = self.scene.output.fields, self.cs
        out = super().written()
        if "u" in wanted:
            out.append(cs.shell.u)
        self.pressure = None
        if "p" in wanted:
            Vp = fem.functionspace(self.surface.mesh, ("Lagrange", 1))
            p_fun = fem.Function(Vp, name="p")
            self.pressure = (p_fun, fem.Expression(cs.shell.ground.pressure(cs.shell.u), Vp.element.interpolation_points))
            out.append(p_fun)
        return out

    def output(self, n: int) -> None:
        cs, comm, t = self.cs, self.comm, self.cs.t
        with cs.synced():
            if self.pressure is not None:
                self.pressure[0].interpolate(self.pressure[1])
            super().output(n)
            X, x = shape.owned_nodes(cs.shell.V, cs.shell.u)
            umax = comm.allreduce(float(np.abs(cs.shell.u.x.array).max(initial=0.0)), op=MPI.MAX)
            vol = cs.shell.volume() / cs.shell.V_bar - 1.0 if cs.shell.has_volume else float("nan")
            cen = shape.centroid(x, comm)
            prof = shape.axisymmetric_profile(X, x, self.p0, nbins=self.nbins, comm=comm,
                                              centre_ref=self.centre_ref) if self.surface.closed else None
            spread = float(np.nanmax(prof["r_spread"])) if prof is not None else float("nan")
            lost = shape.symmetry_lost(prof) if self.watch_symmetry and not self.sym_lost else None
            if lost:
                self.sym_lost.update(t=t, deviation=lost[0], theta=lost[1])
                log.warning("t=%.6g: the shape is no longer axisymmetric about the origin's axis (a node %.3g × "
                            "the reference radius off the meridian profile at θ=%.3g rad); kymograph.csv from here "
                            "averages different meridians", t, lost[0], lost[1])
            self.shape_rows.append([t, cs.chem.total(), vol, *cen.tolist(), umax, spread])
            if prof is not None and self.surface.kind in ("sphere", "ellipsoid"):
                self.kymo_rows.append([t, *shape.mean_curvature_radius(prof["rho"], prof["z"]).tolist()])
            ratio, at = cs.shell.area_ratio()
            if ratio < self.area_min["ratio"]:
                if ratio < 0.25 <= self.area_min["ratio"]:
                    log.warning("t=%.6g%s", t, cs.shell.fold_note(measured=(ratio, at)))
                self.area_min.update(ratio=ratio, t=t, X=at.tolist())

    def progress(self) -> str:
        cs = self.cs
        sub = "" if cs.controller is None else \
            f"  substeps {cs.stats['substeps']} (next dt {self.scene.time.dt / 2**cs.level:.3g})"
        return f"  max c={self.rows[-1][1]:.3g}  shell its {self.rows[-1][2]}{sub}"

    def describe(self) -> str:
        return f"chemistry {self.chem.num_dofs} dofs, shell {self.cs.shell.V.dofmap.index_map.size_global * 3} dofs"

    # -- checkpoints --------------------------------------------------------------------
    def spaces(self) -> dict:
        return {**super().spaces(), "shell": (self.cs.shell.V, (3,))}

    def records(self) -> dict:
        return {"rows": self.rows, "shape_rows": self.shape_rows, "kymo_rows": self.kymo_rows,
                "loco_rows": self.tracker.rows if self.tracker else [], "area_min": self.area_min,
                "symmetry_lost": self.sym_lost, "stats": self.cs.stats}

    def restore_records(self, meta: dict) -> None:
        super().restore_records(meta)
        self.shape_rows, self.kymo_rows = meta["shape_rows"], meta["kymo_rows"]
        self.area_min = dict(meta["area_min"])
        self.sym_lost = meta.get("symmetry_lost") or {}
        self.cs.stats.update(meta["stats"])
        self.watch_symmetry = self._watch_symmetry()
        self.tracker = self._tracker()
        if self.tracker:
            self.tracker.rows = meta["loco_rows"]
            self.tracker.c_ref = np.array(self.tracker.rows[0][1:4])

    def snapshot(self) -> dict:
        s = super().snapshot()
        cs = self.cs
        if cs.controller is not None:  # the adaptive step's history, so a resumed run takes the same substeps
            ctl = cs.controller.state()  # states: owned c then owned second field, as (2, n) by node
            s["controller"] = {"times": ctl["times"], "states": [a.reshape(2, -1) for a in ctl["states"]],
                               "level": cs.level}
        return s

    def restore(self, state: dict) -> None:
        super().restore(state)
        cs = self.cs
        if cs.controller is not None and "controller" in state:
            ctl = state["controller"]
            cs.controller.set_state({"times": ctl["times"], "states": [np.asarray(a).reshape(-1) for a in ctl["states"]]})
            cs.level = int(ctl["level"])

    # -- the end ------------------------------------------------------------------------
    def write_tables(self) -> None:
        comm, out = self.comm, self.outdir
        write_csv(comm, out / "shape.csv", ["t", "total_c", "volume_rel_error", "cx", "cy", "cz", "max_abs_u",
                                            "rotational_asymmetry"], self.shape_rows)
        if self.tracker:
            write_csv(comm, out / "locomotion.csv", HEADER, self.tracker.rows)
        if self.kymo_rows:
            th = (np.arange(self.nbins) + 0.5) * math.pi / self.nbins
            write_csv(comm, out / "kymograph.csv", ["t", *[f"theta={v:.5f}" for v in th]], self.kymo_rows)

    def summary_extra(self) -> dict:
        cs, am = self.cs, self.area_min
        vols = [r[2] for r in self.shape_rows if np.isfinite(r[2])]
        lu = int(PETSc.Log.Event("MatLUFactorNum").getPerfInfo()["count"] - self.lu_count0)
        return {
            "shell": {"dofs": cs.shell.V.dofmap.index_map.size_global * 3, "terms": cs.shell.terms, **cs.stats,
                      "negative_curvature_steps": cs.shell.negative_curvature_steps,
                      # work of the whole run (start and output solves included), machine-independent
                      "residual_assemblies": cs.shell.counts["residual"],
                      "jacobian_assemblies": cs.shell.counts["jacobian"],
                      **({"ground_jacobian_assemblies": cs.shell.counts["ground_jacobian"]} if cs.shell.split_ground
                         else {}),
                      "lu_factorisations_all_solvers": lu,
                      "mean_iterations_per_solve": cs.stats["shell_iterations"] / max(cs.stats["shell_solves"], 1),
                      "min_area_ratio": am["ratio"] if np.isfinite(am["ratio"]) else None, "min_area_ratio_t": am["t"],
                      "min_area_ratio_X": am["X"]},
            "active_terms": active_terms(cs),
            "wall_time": {f"loop_{k}": v for k, v in cs.phase_times(self.comm).items()},
            "diagnostics": {"max_c_final": self.rows[-1][1],
                            "volume_rel_error_max": max((abs(v) for v in vols), default=None),
                            "rotational_asymmetry_max": max((r[7] for r in self.shape_rows if np.isfinite(r[7])),
                                                            default=None),
                            "axisymmetry_lost": self.sym_lost or None,
                            "csv": ["diagnostics.csv", "shape.csv"] + (["kymograph.csv"] if self.kymo_rows else [])
                            + (["locomotion.csv"] if self.tracker else [])},
            "locomotion": self.tracker.summary() if self.tracker else None,
        }


def run_coupled(scene: Scene | None, out=None, *, overwrite: bool = False, comm=MPI.COMM_WORLD,
                base: Path = Path("results"), resume=None, stop_after: int | None = None,
                extend: list[str] | None = None) -> Path:
    """Run a coupled scene (or resume the run in the folder ``resume``); the output folder.

    ``stop_after``: leave the loop after that many steps, as an interrupted run would (a
    checkpoint, the csv files and a summary with ``"stopped"`` are written). ``extend``: with
    ``resume``, new ``time.t_end=…`` / ``time.crossings=…`` (a finished run goes on)."""
    from shellwave.driver.dispatch import run
    if resume is None and scene.shell is None:
        raise InputError("run_coupled: the scene has no [shell] section")
    return run(scene, out, overwrite=overwrite, comm=comm, base=base, resume=resume, extend=extend,
               stop_after=stop_after)
