"""The command line as a user meets it: exit codes, one-line errors, outputs, 1 vs 2 ranks.

Errors and short commands run in this process (cli_in_process: shellwave.cli.main, output
captured at the file descriptors); a real subprocess where the process matters: a whole run
as a user starts it, PETSc options after ``--`` (global to a process), mpiexec, signals."""

import json

import h5py
import numpy as np

from conftest import cli_in_process, run_cli

TINY = ["telegraph-sphere", "--set", "mesh.size=0.3", "--set", "time.t_end=0.3", "--set", "output.every=10"]


def test_scenes_and_verify_list(capfd):
    r = cli_in_process(capfd, "scenes")
    assert r.returncode == 0 and "starfish (default)" in r.stdout and "cube-vertex" in r.stdout
    r = cli_in_process(capfd, "verify", "--list")
    assert r.returncode == 0 and "telegraph-sphere" in r.stdout and "lb-eigen-sphere" in r.stdout


def test_run_writes_xdmf_and_summary(tmp_path):
    out = tmp_path / "run"
    r = run_cli("run", *TINY, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert f"output: {out}" in r.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["ranks"] == 1 and s["steps"] == 30 and s["chemistry"]["jacobian_assemblies"] == 1
    assert "laplace-beltrami (reference surface)" in s["active_terms"]
    # the phases are disjoint intervals of the run, each measured: together within the total
    w = s["wall_time"]
    phases = [w[p] for p in ("mesh", "setup", "chemistry", "diagnostics", "output")]
    assert min(phases) > 0 and sum(phases) <= w["total"], w
    with h5py.File(out / "fields.h5") as h:
        groups = list(h["Function"])
        assert set(groups) == {"c", "v"}
        steps = list(h["Function/c"])
        assert len(steps) == 4  # t = 0 and every 10 steps
        assert all(np.isfinite(h["Function/c"][k][:]).all() for k in steps)
    assert (out / "arrival.xdmf").exists() and (out / "diagnostics.csv").exists()


def test_bad_input_is_one_line_without_traceback(tmp_path, capfd):
    not_a_mesh = tmp_path / "notes.msh"
    not_a_mesh.write_text("not a mesh\n")
    not_a_mesh.with_suffix(".json").write_text('{"kind": "sphere", "params": {}, "points": {}, "closed": true}')
    (tmp_path / "no-sidecar.msh").write_text("$MeshFormat\n")
    for args, key in [(["run", "telegraph-sphere", "--set", "time.dt=-1"], "time.dt"),
                      (["run", "no-such-scene"], "scene"),
                      (["run", "telegraph-sphere", "--set", "chemistry.origin=vertex"], "chemistry.origin"),
                      (["run", "telegraph-sphere", "--set", "chemistry.scheme=leapfrog", "--set", "chemistry.degree=2"], "chemistry.degree"),
                      (["run", "telegraph-sphere", "--set", "coupling.mode=sensitive"], "coupling"),
                      (["run", "starfish", "--set", "shell.pins=none", "--set", "shell.viscosity=0"], "shell.pins"),
                      (["run", "starfish", "--set", "coupling.splitting=euler"], "coupling.splitting"),
                      (["run", "--resume", "/nonexistent"], "--resume"),
                      (["mesh", "sphere", "--size", "0", "-o", str(tmp_path / "m.msh")], "size"),
                      (["verify", "no-such-case"], "verify"),
                      (["verify", "--report", str(not_a_mesh / "report")], "cannot write"),  # before the sweeps
                      (["mesh", "sphere", "--size", "0.3", "-o", str(tmp_path / "no" / "m.msh")], "--output"),
                      (["run", "telegraph-sphere", "--set", f"mesh.file='{not_a_mesh}'"], "mesh.file"),
                      (["run", "telegraph-sphere", "--set", f"mesh.file='{tmp_path / 'no-sidecar.msh'}'"], "sidecar"),
                      (["run", "telegraph-sphere", "--set", "mesh.size=0.3", "--set", "chemistry.origin=[0, 0, 5]"],
                       "chemistry.origin"),
                      (["run", "telegraph-sphere", "--out", str(not_a_mesh / "x")], "--out"),
                      (["run", "telegraph-sphere", "--set", "mesh.size=0.3", "--set", "time.crossings=1", "--set",
                        "time.dt=1e-300"], "time.dt")]:  # found after the mesh: its folder exists by then
        r = cli_in_process(capfd, *args, "--out", tmp_path / "x") if args[0] == "run" and "--out" not in args \
            else cli_in_process(capfd, *args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr, r.stderr
        assert not (tmp_path / "x").exists(), args  # a refused run leaves no (empty) folder behind


def test_bad_petsc_option_is_one_line_without_traceback(tmp_path):
    """A PETSc option PETSc itself refuses (a subprocess: the options database is the process's)."""
    r = run_cli("run", "telegraph-sphere", "--set", "mesh.size=0.3", "--out", str(tmp_path / "x"), "--",
                "-chem_ksp_type", "nonsense")
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "-chem_ksp_type nonsense" in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()


def test_leapfrog_dt_above_cfl_is_refused(tmp_path, capfd):
    r = cli_in_process(capfd, "run", "telegraph-sphere", "--set", "mesh.size=0.1", "--set", "mesh.order=1", "--set", "chemistry.degree=1",
                "--set", "chemistry.scheme=leapfrog", "--set", "time.dt=0.2", "--out", str(tmp_path / "lf"))
    assert r.returncode == 3 and "stability bound" in r.stderr and "Traceback" not in r.stderr


def test_existing_output_is_not_overwritten(tmp_path, capfd):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{\"mine\": 1}")
    r = cli_in_process(capfd, "run", *TINY, "--out", str(out))
    assert r.returncode == 2 and "not empty" in r.stderr
    assert json.loads((out / "summary.json").read_text()) == {"mine": 1}


def test_petsc_options_after_double_dash(tmp_path, capfd):
    out = tmp_path / "be"
    r = run_cli("run", *TINY, "--out", str(out), "--", "-chem_ts_type", "beuler", "-chem_ts_typo", "x")
    assert r.returncode == 0, r.stderr
    # a misspelt option is named; the used one is not
    assert "warning: PETSc option(s) -chem_ts_typo not used" in r.stderr and "-chem_ts_type" not in r.stderr
    cn = tmp_path / "cn"
    assert cli_in_process(capfd, "run", *TINY, "--out", cn).returncode == 0
    a = json.loads((out / "summary.json").read_text())["diagnostics"]["max_c_final"]
    b = json.loads((cn / "summary.json").read_text())["diagnostics"]["max_c_final"]
    assert abs(a - b) > 1e-4  # backward Euler damps: the option reached the TS
    table = tmp_path / "table"  # the scene's [petsc] table reaches it alike (it was sent as chem_chem_ts_type)
    r = cli_in_process(capfd, "run", *TINY, "--set", "petsc.chem_ts_type=beuler", "--set", "petsc.chem_ts_typo=1",
                       "--out", table)
    assert r.returncode == 0, r.stderr
    assert json.loads((table / "summary.json").read_text())["diagnostics"]["max_c_final"] == a
    # and its misspelt key is named too (scene options are in the database only while used)
    assert "the scene's [petsc] option(s) chem_ts_typo not used" in r.stderr and "chem_ts_type" not in r.stderr


def test_mesh_command_roundtrip(tmp_path, capfd):
    p = tmp_path / "cube.msh"
    r = cli_in_process(capfd, "mesh", "cube", "--size", "0.3", "--order", "1", "--L", "2", "-o", str(p))
    assert r.returncode == 0 and p.exists(), r.stderr
    r = cli_in_process(capfd, "mesh", "cube", "--size", "0.3", "-o", str(p))
    assert r.returncode == 2 and "exists" in r.stderr
    out = tmp_path / "run"
    r = cli_in_process(capfd, "run", "telegraph-sphere", "--set", f"mesh.file='{p}'", "--set", "chemistry.origin=vertex", "--set", "time.t_end=0.1",
                "--set", "chemistry.degree=1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["mesh"]["kind"] == "cube" and s["chemistry"]["distance"] == "geodesic"


def test_one_and_two_ranks_agree(tmp_path):
    res = {}
    for n in (1, 2):
        out = tmp_path / f"np{n}"
        r = run_cli("run", *TINY, "--out", str(out), np=n)
        assert r.returncode == 0, r.stderr
        res[n] = json.loads((out / "summary.json").read_text())
    assert res[2]["ranks"] == 2
    for key in ("total_c_final", "max_c_final"):
        assert abs(res[1]["diagnostics"][key] - res[2]["diagnostics"][key]) < 1e-10


def test_coupled_scene_one_and_two_ranks_agree(tmp_path, capfd):
    """The coupled driver gives the same answer on 1 and 2 ranks (tight shell tolerance, so
    that partition-dependent round-off cannot change the chord iteration counts)."""
    tiny = ["starfish", "--set", "mesh.size=0.3", "--set", "time.crossings=0", "--set", "time.t_end=0.2", "--set", "coupling.start_steps=1",
            "--set", "time.dt=0.05", "--set", "coupling.shell_rtol=1e-10", "--set", "output.every=2"]
    res = {}
    for n in (1, 2):
        out = tmp_path / f"np{n}"
        r = run_cli("run", *tiny, "--out", str(out), *(["--plot"] if n == 2 else []), np=n)
        assert r.returncode == 0, r.stderr
        res[n] = (json.loads((out / "summary.json").read_text()),
                  np.loadtxt(out / "shape.csv", delimiter=",", skiprows=1))
    assert res[2][0]["ranks"] == 2
    # --plot on 2 ranks: rank 0 draws; drawing it again is refused (nothing overwritten)
    assert f"figure: {tmp_path / 'np2' / 'overview.png'}" in r.stdout and (tmp_path / "np2" / "overview.png").is_file()
    r = cli_in_process(capfd, "plot", tmp_path / "np2")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "exists; pass --overwrite" in r.stderr
    for key in ("max_c_final", "volume_rel_error_max"):
        assert abs(res[1][0]["diagnostics"][key] - res[2][0]["diagnostics"][key]) < 1e-10, key
    # total c, volume error, centroid, max |u| (the asymmetry column is a max over nodes: also equal)
    assert np.max(np.abs(res[1][1] - res[2][1])) < 1e-9


def test_signal_stops_between_steps_and_resumes(tmp_path):
    """SIGTERM (a batch time limit) mid-run on 2 ranks (mpiexec forwards it; the ranks agree on
    the step to stop at): exit 130 with a one-line message, the XDMF/HDF5 output closed and
    readable, a checkpoint; --resume then finishes the run."""
    import signal
    import subprocess

    from conftest import cli_command

    out = tmp_path / "run"
    cmd, env = cli_command("run", "starfish", "--set", "mesh.size=0.3", "--set", "time.crossings=0", "--set", "coupling.start_steps=1",
                           "--set", "time.t_end=2.0", "--set", "time.dt=0.05", "--set", "output.every=2",
                           "--out", str(out), np=2)
    env["PYTHONUNBUFFERED"] = "1"
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    for line in p.stdout:
        if line.startswith("step 4/"):
            p.send_signal(signal.SIGTERM)
            break
    stdout, stderr = p.communicate(timeout=600)
    assert p.returncode == 130, stdout + stderr
    msg = [ln for ln in stderr.splitlines() if ln.startswith("shellwave:")]
    assert len(msg) == 1 and "stopped by a signal" in msg[0] and "Traceback" not in stderr
    meta = json.loads((out / "checkpoint" / "meta.json").read_text())
    assert 4 <= meta["step"] < 40
    with h5py.File(out / "fields.h5", "r") as f:
        assert len(f["Function"]["c"]) >= 2
    r = run_cli("run", "--resume", str(out), np=2)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["steps"] == 40


def test_second_signal_inside_a_petsc_callback_aborts_in_one_line(monkeypatch, capsys):
    """A second Ctrl-C raises KeyboardInterrupt in its handler; landing in a Python callback of a
    PETSc solve it reaches the CLI as a PETSc.Error (seen on a shell Jacobian: a traceback
    ending in 'petsc4py.PETSc.Error: error code 101'). A real SNES callback raises it here."""
    from petsc4py import PETSc

    from shellwave.driver import dispatch
    from shellwave import cli

    def interrupted_run(*args, **kwargs):
        snes = PETSc.SNES().create(PETSc.COMM_SELF)
        x = PETSc.Vec().createSeq(1)

        def residual(snes, x, f):
            raise KeyboardInterrupt  # what the stop handler raises on a second signal
        snes.setFunction(residual, x.duplicate())
        try:
            snes.solve(None, x)
        finally:
            snes.destroy()
            x.destroy()

    monkeypatch.setattr(dispatch, "run", interrupted_run)
    assert cli.main(["run", "starfish"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["shellwave: aborted (second interrupt); the last checkpoint, if any, is kept"], err
