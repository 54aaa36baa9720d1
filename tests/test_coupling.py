"""Coupled driver (shellwave.coupling, shellwave.coupled_run): terms left out, resume =
uninterrupted, step cutting, splitting order. Runs serially and on 2 ranks.

One compiled shell variant is shared (sphere with volume penalty, the starfish forms);
"no volume term" is checked on the same mesh type without compiling the shell.
"""

import json

import numpy as np
import pytest

import shellwave  # noqa: F401
from shellwave import scenes
from shellwave.coupled_run import build_coupled, run_coupled
from shellwave.errors import InputError, SolverError
from shellwave.simulation import build_surface

pytestmark = pytest.mark.parallel

TINY = ["mesh.size=0.3", "time.crossings=0", "time.dt=0.05", "time.t_end=0.3", "output.every=3"]


def _summary(out):
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def starfish_run(tmp_path_factory, comm):
    p = tmp_path_factory.mktemp("cpl") if comm.rank == 0 else None
    base = comm.bcast(str(p) if p else None, root=0)
    from pathlib import Path
    scene = scenes.load("starfish", TINY)
    out = run_coupled(scene, Path(base) / "full", comm=comm)
    return scene, out, Path(base)


def test_run_outputs_and_terms(starfish_run):
    scene, out, _ = starfish_run
    s = _summary(out)
    terms = s["active_terms"]
    assert "laplace-beltrami (deformed metric)" in terms and "shell: volume penalty" in terms
    assert "shell: viscous increment" in terms  # the scene's overdamped relaxation (shell.viscosity > 0)
    assert "recovery w" not in terms and "shell: gravity" not in terms and "shell: rest curvature" not in terms
    assert s["steps"] == 6 and s["shell"]["step_cuts"] == 0
    # the volume penalty holds V at V̄ (μ_V = 24 Yh/R⁴) to a fraction of a percent here
    assert 0 < s["diagnostics"]["volume_rel_error_max"] < 5e-3
    for k in ("loop_chemistry", "loop_shell_residual", "loop_shell_jacobian", "loop_shell_solve", "output"):
        assert s["wall_time"][k] >= 0
    import h5py
    with h5py.File(out / "fields.h5") as h:
        assert set(h["Function"]) == {"c", "u"}
        assert len(h["Function/u"]) == 3  # t = 0, 3, 6 steps
        assert all(np.isfinite(h["Function/u"][k][:]).all() for k in h["Function/u"])
    kymo = np.loadtxt(out / "kymograph.csv", delimiter=",", skiprows=1)
    assert kymo.shape[0] == 3 and np.all(np.isfinite(kymo))


def test_scene_leaves_out_unused_terms(comm):
    """Insensitive mode compiles no deformed metric into the chemistry; μ_V = 0 builds no volume
    forms (the faceted scenes' shell variant, so no extra compile)."""
    scene = scenes.load("starfish", TINY + ["coupling.mode=insensitive", "shell.mu_V=0"])
    cs = build_coupled(scene, build_surface(scene, comm))
    assert cs.chem.displacement is None and not cs.chem.g.deformed
    assert cs.shell._vol is None and "volume penalty" not in cs.shell.terms
    assert cs.shell.u_prev is not None  # viscosity > 0 in the scene: the viscous term is built


def test_resume_equals_uninterrupted(starfish_run, comm):
    """A resumed run refreshes the shell Jacobian, so its chord iterates differ from the
    uninterrupted run's by the shell tolerance: with shell_rtol = 1e-5 the final max c differed
    by 4.6e-9 (measured); with shell_rtol = 1e-10 both runs agree to round-off."""
    _, _, base = starfish_run
    tight = TINY + ["coupling.shell_rtol=1e-10"]
    full = run_coupled(scenes.load("starfish", tight), base / "full-tight", comm=comm)
    ck = scenes.load("starfish", tight + ["time.checkpoint_every=2"])
    part = run_coupled(ck, base / "part", comm=comm, stop_after=4)   # "interrupted" after step 4
    meta = json.loads((part / "checkpoint" / "meta.json").read_text())
    assert meta["step"] == 4 and not (part / "summary.json").exists()
    run_coupled(None, comm=comm, resume=part)
    a, b = _summary(full), _summary(part)
    assert b["resumed_from_step"] == 4 and (part / "fields-resume-000004.xdmf").exists()
    assert (part / "fields.xdmf").exists()                              # nothing replaced
    ra = np.loadtxt(full / "shape.csv", delimiter=",", skiprows=1)
    rb = np.loadtxt(part / "shape.csv", delimiter=",", skiprows=1)
    assert ra.shape == rb.shape
    assert np.max(np.abs(ra - rb)) < 1e-11, np.max(np.abs(ra - rb))
    assert abs(a["diagnostics"]["max_c_final"] - b["diagnostics"]["max_c_final"]) < 1e-12


def test_stiff_step_is_cut_or_stops_with_reason(starfish_run, comm):
    """Ascidian-strength activation (A_C = 3 at the pulse) in big steps: the driver either
    cuts steps (logged, counted) or stops with SNES's reason and keeps a checkpoint; no NaN."""
    _, _, base = starfish_run
    scene = scenes.load("starfish", TINY + ["shell.A_C=3.0", "shell.A_I=1.6", "time.dt=0.15", "time.t_end=0.3",
                                            "coupling.max_cuts=3", "coupling.relax_steps=0"])
    try:
        out = run_coupled(scene, base / "stiff", comm=comm)
    except SolverError as e:
        assert "SNES" in str(e) or "DIVERGED" in str(e) and "checkpoint" in str(e)
        assert (base / "stiff" / "checkpoint" / "meta.json").exists()
        return
    s = _summary(out)
    assert np.isfinite(s["diagnostics"]["max_c_final"])


def test_failed_step_relaxes_instead_of_stopping(starfish_run, comm):
    """The same stiff first step with no step cuts allowed: Newton fails, the overdamped
    relaxation at the frozen chemistry carries the shell to equilibrium (measured: 7
    pseudo-steps); without it this run stops (test above, relax_steps = 0)."""
    _, _, base = starfish_run
    scene = scenes.load("starfish", TINY + ["shell.A_C=3.0", "shell.A_I=1.6", "time.dt=0.15", "time.t_end=0.15",
                                            "coupling.max_cuts=0"])
    s = _summary(run_coupled(scene, base / "relax", comm=comm))
    assert s["shell"]["relaxations"] >= 1 and s["shell"]["relaxation_steps"] >= s["shell"]["relaxations"]
    assert s["shell"]["step_cuts"] == 0
    assert np.isfinite(s["diagnostics"]["max_c_final"])


def test_invalid_coupled_scenes():
    with pytest.raises(InputError, match="coupling"):
        scenes.load("telegraph-sphere", ["coupling.mode=sensitive"])
    with pytest.raises(InputError, match="shell.A_C"):
        scenes.load("starfish", ["shell.A_C=100"])
    with pytest.raises(InputError, match="time.crossings"):
        scenes.load("starfish", ["time.crossings=-1"])
    with pytest.raises(InputError, match="output.fields"):
        scenes.load("telegraph-sphere", ["output.fields=['u']"])
