"""Walking scenes: period/step measurement, and a tiny walking run through the whole pipeline
(start, settling, contact diagnostics, locomotion.csv) on 1 and 2 ranks."""

import json
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from shellwave.config import scenes
from shellwave.driver.locomotion import HEADER, firing_warnings, firings, period, pulse_steps


def test_period_and_steps_of_a_known_signal():
    T, v = 276.0, 1e-4
    t = np.arange(0.0, 1500.0, 0.5)
    c = 0.5 + 0.6 * np.cos(2 * np.pi * t / T)  # starts above threshold: fires at t = 0
    fire = firings(t, c, 0.5)
    assert fire[0] == 0.0 and len(fire) == 6
    assert abs(period(fire) - T) < 1e-2
    steps = pulse_steps(fire, t, v * t)
    assert np.allclose(steps[1:], v * T, rtol=1e-4)
    assert period([0.0]) is None and period([0.0, 3.0]) == 3.0
    assert firing_warnings(fire, 0.5) == [] and firing_warnings([0.0], 0.5) == []


def test_refiring_at_a_coarse_dt_is_flagged():
    """c at the origin hovering about the threshold at dt = 2 (the reported T = 9.997): firings
    a few steps apart are named, with the measured period; paced firings are not."""
    t = np.arange(0.0, 60.0, 2.0)
    c = 0.5 + 0.02 * np.sin(2 * np.pi * t / 6.0 + 0.3)  # 3 steps apart
    fire = firings(t, c, 0.5)
    w = firing_warnings(fire, 2.0)
    assert len(w) == 1 and w[0].startswith("period not resolved:") and "under 5 steps of dt = 2" in w[0], w
    assert f"T = {period(fire):.4g}" in w[0]
    assert firing_warnings([0.0, 300.0, 576.0], 2.0) == []


from conftest import TINY_WALKING as TINY  # noqa: E402  (the session's tiny walking run)


def _run(comm, out):
    from shellwave.driver.coupled import run_coupled
    return run_coupled(scenes.load("walking-sphere", TINY), out, overwrite=True, comm=comm)


@pytest.fixture(scope="module")
def walking_run(tiny_walking_run):
    return tiny_walking_run


@pytest.mark.parallel
def test_walking_pipeline(walking_run):
    out = walking_run
    s = json.loads((out / "summary.json").read_text())
    terms = s["active_terms"]
    for t in ("shell: gravity", "shell: ground contact", "shell: ground friction", "shell: volume penalty"):
        assert t in terms
    data = np.genfromtxt(out / "locomotion.csv", delimiter=",", names=True)
    assert list(data.dtype.names) == HEADER and len(data) == s["steps"] + 1
    # the ground carries the weight (overdamped: up to the small viscous and settling forces)
    assert np.all(np.abs(data["normal_force_over_weight"] - 1) < 2e-3), data["normal_force_over_weight"]
    assert np.all(data["max_penetration"] < 0.05 * s["scene"]["shell"]["h"])
    assert np.all(data["patch_area"] > 0)
    loco = s["locomotion"]
    assert loco["warnings"] == []  # one firing: no period to resolve
    assert loco["firing_times"][0] == 0.0 and abs(np.linalg.norm(loco["direction"]) - 1) < 1e-12
    assert np.isfinite(data["stored_energy"]).all()


@pytest.mark.parallel
def test_walking_one_and_two_ranks_agree(walking_run, tmp_path_factory):
    comm = MPI.COMM_WORLD
    if comm.size == 1:
        pytest.skip("the 2-rank session compares with a serial run")
    serial = _run(MPI.COMM_SELF, tmp_path_factory.mktemp(f"self{comm.rank}"))
    a = np.genfromtxt(walking_run / "locomotion.csv", delimiter=",", skip_header=1)
    b = np.genfromtxt(serial / "locomotion.csv", delimiter=",", skip_header=1)
    scale = np.maximum(np.abs(b).max(axis=0), 1e-30)
    assert np.all(np.abs(a - b).max(axis=0) / scale < 1e-5), np.abs(a - b).max(axis=0) / scale


@pytest.mark.slow  # two more walking runs (make test-full)
def test_split_and_kept_ground_jacobians_agree(tmp_path_factory):
    """The default chord on the ground ("split": the shell's Jacobian kept, the contact and
    friction part refreshed at every iteration) against the kept LU alone ("kept"): the same
    trajectory within the shell tolerance (benchmark: docs/results.md, Walking)."""
    from shellwave.driver.coupled import run_coupled
    comm = MPI.COMM_WORLD
    base = tmp_path_factory.mktemp("kept") if comm.rank == 0 else None
    base = Path(comm.bcast(str(base) if base else None))
    # at the scene's own friction slip (the session's tiny run has 10x: there the two differ by
    # 1.2e-5 in max penetration, 10x the 1.2e-6 measured at the scene's slip)
    tiny = [o for o in TINY if not o.startswith("ground.slip=")]
    split = run_coupled(scenes.load("walking-sphere", tiny), base / "split", overwrite=True, comm=comm)
    kept = run_coupled(scenes.load("walking-sphere", tiny + ["coupling.ground_jacobian=kept"]), base / "kept",
                       overwrite=True, comm=comm)
    a = np.genfromtxt(split / "locomotion.csv", delimiter=",", names=True)
    b = np.genfromtxt(kept / "locomotion.csv", delimiter=",", names=True)
    R = json.loads((kept / "summary.json").read_text())["scene"]["mesh"]["R"]
    # positions to 1e-6 R (the walked distance, in R, is ~1e-3 here: measured 2e-8 R apart),
    # the rest to 1e-5 relative (measured ≤ 1.2e-6)
    for k in HEADER[1:]:
        diff = np.abs(a[k] - b[k]).max()
        tol = 1e-6 * (1.0 if k == "distance" else R) if k in ("cx", "cy", "cz", "distance") else \
            1e-5 * max(np.abs(b[k]).max(), 1e-30)
        assert diff < tol, (k, diff, tol)
    split_stats, kept_stats = (json.loads((d / "summary.json").read_text())["shell"] for d in (split, kept))
    assert split_stats["ground_solves"] > 0 and kept_stats["ground_solves"] == 0
    # split assembles the ground's part alone ("ground" iterations; "fresh" after its first);
    # "kept" never builds it
    assert split_stats["ground_jacobian_assemblies"] > 0
    assert "ground_jacobian_assemblies" not in kept_stats


@pytest.mark.slow  # settling (make test-full)
def test_prism_settles_under_its_weight(tmp_path_factory):
    """At Y = 1 (not the scene's 100) the prism sags far under its weight (ρgL³/D ≈ 1100 at
    L = 57.5): its faces buckle on the way, Newton meets uphill directions (an indefinite Hessian:
    without the descent pre-check the start stopped at a limit point at 0.919 of the weight) and
    still ends at rest with the weight carried by the ground."""
    from pathlib import Path
    from shellwave.driver.coupled import run_coupled
    comm = MPI.COMM_WORLD
    base = tmp_path_factory.mktemp("prism") if comm.rank == 0 else None
    out = Path(comm.bcast(str(base) if base else None)) / "prism"
    run_coupled(scenes.load("walking-prism", ["mesh.size=10.0", "shell.Y=1.0", "shell.viscosity=0.1",
                                                "time.t_end=1.0"]), out, overwrite=True, comm=comm)
    comm.barrier()  # rank 0 writes summary.json and locomotion.csv
    s = json.loads((out / "summary.json").read_text())
    assert s["shell"]["negative_curvature_steps"] > 0
    data = np.genfromtxt(out / "locomotion.csv", delimiter=",", names=True)
    assert np.all(np.abs(data["normal_force_over_weight"] - 1) < 1e-3), data["normal_force_over_weight"]
    assert np.isfinite(data["stored_energy"]).all() and np.all(data["patch_area"] > 0)


@pytest.mark.slow  # settling (make test-full)
def test_prism_scene_stands_at_its_defaults(tmp_path_factory):
    """The scene's Y = 100 (ρgL³/D = 11): the prism settles and carries its weight
    on the ground, its elements far from crushed (at Y = 1 an end wall's element folds during the
    first pulse, docs/results.md "Walking"). Same mesh and terms as the test above: no new compile."""
    from pathlib import Path
    from shellwave.driver.coupled import run_coupled
    comm = MPI.COMM_WORLD
    base = tmp_path_factory.mktemp("prism100") if comm.rank == 0 else None
    out = Path(comm.bcast(str(base) if base else None)) / "prism"
    scene = scenes.load("walking-prism", ["time.t_end=4.0", "output.every=2"])
    assert scene.shell.Y == 100.0 and scene.mesh.size == 10.0
    run_coupled(scene, out, overwrite=True, comm=comm)
    comm.barrier()
    s = json.loads((out / "summary.json").read_text())
    assert s["shell"]["step_cuts"] == 0 and s["shell"]["relaxations"] == 0
    assert 0.7 < s["shell"]["min_area_ratio"] < 1.0
    data = np.genfromtxt(out / "locomotion.csv", delimiter=",", names=True)
    assert np.all(np.abs(data["normal_force_over_weight"] - 1) < 2e-3), data["normal_force_over_weight"]


def test_walking_figure_marks_an_unresolved_period(walking_run, tmp_path):
    """Fig. 3a of the tiny walking run, and of a copy whose c at the origin re-fires every other
    step: that one is marked (period_resolved = 0, a warning for the caller)."""
    import shutil

    from shellwave.driver.locomotion import WALKING_TABLE, walking_figure
    bad = tmp_path / "refire"
    shutil.copytree(walking_run, bad)
    lines = (bad / "locomotion.csv").read_text().splitlines()
    rows = [line.split(",") for line in lines[1:]]
    for k, row in enumerate(rows):
        row[HEADER.index("c_origin")] = "1.0" if k % 2 == 0 else "0.0"
    (bad / "locomotion.csv").write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
    warnings = []
    table = walking_figure({("sphere", "sensitive"): walking_run, ("sphere", "insensitive"): bad},
                           tmp_path / "fig3a.png", warnings=warnings)
    assert (tmp_path / "fig3a.png").stat().st_size > 10_000
    assert [len(r) for r in table] == [len(WALKING_TABLE)] * 2
    assert [r[-1] for r in table] == [1.0, 0.0]
    assert len(warnings) == 1 and warnings[0].startswith("sphere insensitive: period not resolved"), warnings
