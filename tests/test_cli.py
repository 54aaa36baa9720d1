"""The command line as a user meets it: exit codes, one-line errors, outputs, 1 vs 2 ranks.

Errors and short commands run in this process (cli_in_process: shellwave.cli.main, output
captured at the file descriptors); a real subprocess where the process matters: a whole run
as a user starts it, PETSc options after ``--`` (global to a process), mpiexec, signals."""

import json

import numpy as np

from conftest import cli_in_process, run_cli
from shellwave.driver.io import read_index, read_series

TINY = ["telegraph-sphere", "--set", "mesh.size=0.3", "--set", "time.t_end=0.3", "--set", "output.every=10"]


def test_scenes_and_verify_list(capfd):
    r = cli_in_process(capfd, "scenes")
    assert r.returncode == 0 and "starfish (default)" in r.stdout and "cube-vertex" in r.stdout
    r = cli_in_process(capfd, "verify", "--list")
    assert r.returncode == 0 and "telegraph-sphere" in r.stdout and "lb-eigen-sphere" in r.stdout
    r = cli_in_process(capfd, "scenes", "--show", "cube-rigid")
    assert r.returncode == 0 and r.stdout.startswith("# cube-rigid: ") and 'name = "cube-rigid"' in r.stdout
    r = cli_in_process(capfd, "scenes", "--show", "torus")
    assert r.returncode == 2 and "scene: 'torus' is not a built-in scene; allowed: ascidian," in r.stderr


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
    phases = [w[p] for p in ("mesh", "setup", "step", "diagnostics", "output")]
    assert min(phases) > 0 and sum(phases) <= w["total"], w
    steps = read_index(out / "fields.xdmf")
    assert len(steps) == 4  # t = 0 and every 10 steps
    assert all(set(s.fields) == {"c", "v"} for s in steps)  # every field in each step's grid
    _, _, c = read_series(out / "fields.xdmf", "c")
    assert all(np.isfinite(ck).all() for ck in c)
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
                      (["run", "telegraph-sphere", "--set", f"mesh.file='{tmp_path / 'no-sidecar.msh'}'"],
                       "is not a readable gmsh surface mesh"),  # no sidecar: read as a plain .msh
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


def test_signal_stops_between_steps_and_resumes(tmp_path):
    """SIGTERM (a batch time limit) mid-run on 2 ranks (mpiexec forwards it; the ranks agree on
    the step to stop at): exit 130 with a one-line message, the XDMF/HDF5 output closed and
    readable, a checkpoint; --resume then finishes the run."""
    import signal
    import subprocess

    from conftest import cli_command

    out = tmp_path / "run"
    cmd, env = cli_command("run", "starfish", "--set", "mesh.size=0.3", "--set", "time.crossings=0", "--set", "coupling.start_steps=1",
                           "--set", "time.t_end=1.0", "--set", "time.dt=0.05", "--set", "output.every=2",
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
    meta = json.loads((out / "checkpoint" / "manifest.json").read_text())
    assert 4 <= meta["step"] < 20
    assert len(read_series(out / "fields.xdmf", "c")[1]) >= 2
    r = run_cli("run", "--resume", str(out), np=2)
    assert r.returncode == 0, r.stderr
    from shellwave.driver.io import read_summary
    s = read_summary(out)
    assert s["steps"] == 20 and s["stopped"] is None and s["resumed_from_step"] == meta["step"]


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


QUAD_MSH = """$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n4\n1 0 0 0\n2 1 0 0\n3 1 1 0\n4 0 1 0\n$EndNodes
$Elements\n1\n1 3 2 1 1 1 2 3 4\n$EndElements\n"""
# three triangles on the edge 1-2
NON_MANIFOLD_MSH = """$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n5\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 -1 0\n5 0 0 1
$EndNodes\n$Elements\n3\n1 2 2 1 1 1 2 3\n2 2 2 1 1 2 1 4\n3 2 2 1 1 1 2 5\n$EndElements\n"""
STRIP_SIDECAR = '{"kind": "strip", "params": {"length": 1.0, "b": 1.0}, "closed": false, "points": {}}'


def _cli_with_petsc_options(capfd, *args):
    """cli_in_process for a command line with PETSc options after ``--``: they are removed from
    this process's options database afterwards."""
    from types import SimpleNamespace

    from petsc4py import PETSc

    from shellwave import cli
    opts = PETSc.Options()
    before = opts.getAll()
    capfd.readouterr()
    try:
        code = cli.main([str(a) for a in args])
    finally:
        for k in opts.getAll():
            if k not in before:
                opts.delValue(k)
    out, err = capfd.readouterr()
    return SimpleNamespace(returncode=code, stdout=out, stderr=err)


def test_bad_input_leaves_nothing_behind(tmp_path, capfd, monkeypatch):
    """Issue 30's bad inputs (4-9 and the minor ones): one line naming the key or file, exit 2,
    and no results/ folder, run folder or file left behind, all found before anything is
    written where they can be (PETSc options and mesh files by driver.build.preflight)."""
    monkeypatch.chdir(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    (work / "bin.toml").write_bytes(b"\x00\x01\xff\xfe\x89PNG")
    (work / "up.toml").write_text('name = "../../x"\n[mesh]\nsize = 0.3\n')
    (work / "quad.msh").write_text(QUAD_MSH)
    (work / "fold.msh").write_text(NON_MANIFOLD_MSH)
    for name in ("quad", "fold"):
        (work / f"{name}.json").write_text(STRIP_SIDECAR)
    r = cli_in_process(capfd, "mesh", "sphere", "--size", "0.6", "--order", "1", "-o", work / "s.msh")
    assert r.returncode == 0, r.stderr
    (work / "s.json").write_text((work / "s.json").read_text().replace('"R": 1.0', '"R": 2.0'))
    from shellwave.config import scenes  # a checkpoint to resume: --resume checks the options against its scene
    from shellwave.driver import dispatch
    dispatch.run(scenes.load("fhn-sphere", ["mesh.size=6", "time.t_end=2"]), work / "ck", stop_after=1)
    rigid = ["run", "telegraph-sphere", "--set", "mesh.size=0.3"]
    cases = [
        (["run", "--resume", work / "ck", "--", "-chem_mat_mumps_icntl_14", "abc"], "-chem_mat_mumps_icntl_14 abc"),
        (rigid + ["--", "-chem_pc_factor_mat_solver_type", "nonsense"], "-chem_pc_factor_mat_solver_type nonsense"),
        (rigid + ["--", "-chem_mat_mumps_icntl_14", "abc"], "-chem_mat_mumps_icntl_14 abc"),
        (rigid + ["--set", "petsc.chem_mat_mumps_icntl_14='abc'"], "petsc.chem_mat_mumps_icntl_14"),
        (["run", "starfish", "--set", "mesh.size=0.3", "--", "-shell_mat_mumps_icntl_14", "abc"],
         "-shell_mat_mumps_icntl_14 abc"),
        (["run", "telegraph-sphere", "--set", "mesh.size=1e300"], "mesh.size"),
        (["run", "telegraph-sphere", "--set", "mesh.R=1e300"], "mesh.R"),
        (["run", "telegraph-sphere", "--set", "mesh.R=1e-300"], "mesh.R: 1e-300 out of range; must be >= 0.0001"),
        (["mesh", "sphere", "--size", "1e300", "-o", work / "x.msh"], "size=1e+300 is too large"),
        (["mesh", "sphere", "--size", "0.3", "--R", "1e300", "-o", work / "x.msh"], "R=1e+300 is invalid"),
        (["run", work / "bin.toml"], "is not a UTF-8 text file"),
        (rigid + ["--set", "chemistry.origin=[nan,0,1]"], "chemistry.origin[0]: must be finite"),
        (["run", work / "up.toml"], "name: '../../x' is not a scene name"),
        (rigid + ["--set", f"mesh.file='{work / 's.msh'}'"], "the sidecar does not describe this mesh"),
        (rigid + ["--set", "chemistry.model=tele\ngraph"], r"chemistry.model: 'tele\ngraph'"),
        (["run", "--", "stray"], "PETSc option value 'stray' after -- has no -key"),
        (rigid + ["--set", f"mesh.file='{work / 'quad.msh'}'"], "Quadrilateral 4 elements"),
        (rigid + ["--set", f"mesh.file='{work / 'fold.msh'}'"], "not a manifold surface"),
        # found once the mesh is built, after the run folder was made: it and results/ go again
        (rigid + ["--set", "chemistry.origin=[0, 0, 5]"], "chemistry.origin"),
        (rigid + ["--set", "chemistry.origin=[0, 0, 5]", "--out", tmp_path / "a" / "b" / "run"], "chemistry.origin"),
    ]
    listing = sorted(tmp_path.rglob("*"))
    for args, key in cases:
        run = _cli_with_petsc_options if "--" in args else cli_in_process
        r = run(capfd, *args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr, (args, r.stderr)
        assert "WARNING" not in r.stdout and "not used" not in r.stderr, r.stdout  # no solver ran
        assert sorted(tmp_path.rglob("*")) == listing, args  # no results/, run folder or file
        assert not (tmp_path.parent / "x-001").exists()


def test_levels_after_the_subcommand_and_run_help(capfd):
    """-v/-q were accepted only before the subcommand (issue 31); run --help names the scenes,
    shows examples and the -- PETSc pass-through."""
    from shellwave.cli import _parser
    p = _parser()
    for args, verbose, quiet in [(["run", "-v", "starfish"], True, False), (["-v", "run", "starfish"], True, False),
                                 (["run", "starfish", "-q"], False, True), (["scenes"], False, False),
                                 (["-q", "scenes", "-v"], True, True)]:
        a = p.parse_args(args)
        assert (a.verbose, a.quiet) == (verbose, quiet), args
    r = cli_in_process(capfd, "run", "--help")
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    for want in ("cube-rigid", "walking-sphere-insensitive", "Default: starfish", "examples:", "--set mesh.size=0.05",
                 "everything after -- goes to PETSc", "prefix chem_", "docs/scenes.md"):
        assert want in text, want
    r = cli_in_process(capfd, "scenes", "-q")
    assert r.returncode == 0 and "starfish (default)" in r.stdout
