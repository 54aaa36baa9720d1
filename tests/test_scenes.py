"""Scene validation: every bad key or value is one line naming section.key."""

import math

import pytest

from shellwave.config import scenes
from shellwave.errors import InputError


def test_builtin_scenes_validate():
    for name in scenes.BUILTIN:
        s = scenes.load(name)
        assert s.name == name and s.time.dt > 0


@pytest.mark.parametrize("override, match", [
    ("mesh.kind=torus", r"mesh.kind: 'torus' is not one of"),
    ("mesh.size=-1", r"mesh.size: -1.0 out of range; must be > 0"),
    ("mesh.order=3", r"mesh.order: 3 out of range; must be >= 1 and <= 2"),
    ("mesh.colour=1", r"mesh.colour: unknown key; allowed:"),
    ("time.dt='fast'", r"time.dt: expected a number"),
    ("time.dt=5.0", r"time.dt: 5.0 must be <= time.t_end"),
    ("chemistry.model=gray-scott", r"chemistry.model: 'gray-scott' is not one of telegraph, fhn"),
    ("chemistry.alpha=-0.1", r"chemistry.alpha: -0.1 out of range; must be >= 0"),
    ("chemistry.degree=true", r"chemistry.degree: expected an integer"),
    ("chemistry.origin=[1, 2]", r"chemistry.origin: expected a named point or \[x, y, z\]"),
    ("output.fields=['c', 'w']", r"output.fields: 'w' is not a field of the telegraph model"),
    ("output.every=0", r"output.every: 0 out of range; must be >= 1"),
    ("output.fields=c", r"output.fields: expected a list of field names"),
    ("time.dt=nan", r"time.dt: must be finite"),
    ("chemistry.C0=1e300", r"chemistry.C0: 1e\+300 out of range; must be > 0.0 and <= 1000000.0"),
    ("time.dt=1e-300", r"time.dt: 1e-300 gives .* steps to t_end = .*, at most 1e\+07; raise time.dt"),
    ("petsc.snes_rtol=1e-8", r"petsc.snes_rtol: options go to a solver by their prefix: chem_"),
    ("petsc.shell_snes_rtol=1e-8", r"petsc.shell_snes_rtol: .*this rigid scene has no shell"),
    ("chemistry", r"--set: 'chemistry' is not of the form"),
    ("dt=1", r"--set: 'dt' must be section.key"),
    # a newline in a --set stays one line (issue 30)
    ("chemistry.model=tele\ngraph", r"^chemistry.model: 'tele\\ngraph' is not one of"),
    ("chem\nistry.model=fhn", r"^'chem\\nistry': unknown scene section"),
    ("mesh.col\nour=1", r"^mesh.'col\\nour': unknown key"),
    ("time\n", r"^--set: 'time\\n' is not of the form"),
])
def test_bad_overrides_name_the_key(override, match):
    with pytest.raises(InputError, match=match) as e:
        scenes.load("telegraph-sphere", [override])
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("scene, override, match", [
    ("starfish", "shell.h=0.6", r"shell.h: 0.6 out of range for this sphere \(smallest length 1\); a thin shell needs h <= 0.5"),
    ("walking-prism", "mesh.length=4", r"shell.h: 2.1 out of range for this prism \(smallest length 4\)"),
])
def test_thick_shell_refused(scene, override, match):
    with pytest.raises(InputError, match=match) as e:
        scenes.load(scene, [override])
    assert "\n" not in str(e.value)
    scenes.load(scene, [override.replace("0.6", "0.5").replace("=4", "=4.2")])  # at the bound: accepted


def test_step_count():
    assert scenes.step_count(3.0, 1.0) == 3 and scenes.step_count(1.0, 0.3) == 3 and scenes.step_count(0.1, 1.0) == 1
    assert scenes.step_count(1.0, 1e-7) == scenes.MAX_STEPS
    for dt in (0.9e-7, 1e-320):  # t_end/dt = inf for a denormal dt
        with pytest.raises(InputError, match=r"time.dt: .* steps to t_end = 1, at most 1e\+07"):
            scenes.step_count(1.0, dt)


def test_overrides_are_typed():
    s = scenes.load("telegraph-sphere", ["time.t_end=0.5", "chemistry.origin=[0, 0, 1]", "chemistry.scheme=leapfrog",
                                               "chemistry.degree=1"])
    assert math.isclose(s.time.t_end, 0.5) and s.chemistry.origin == [0, 0, 1] and s.chemistry.scheme == "leapfrog"


def test_end_time_set_on_a_crossings_scene_is_not_ignored():
    # the crossings rule used to override the typed t_end without a word
    with pytest.raises(InputError, match=r"^time.t_end: .*time.crossings=0") as e:
        scenes.load("starfish", ["time.t_end=0.5"])
    assert "\n" not in str(e.value)
    s = scenes.load("starfish", ["time.t_end=0.5", "time.crossings=0"])
    assert s.time.crossings == 0 and math.isclose(s.time.t_end, 0.5)
    assert scenes.load("starfish", ["time.crossings=2"]).time.crossings == 2


def test_toml_file_and_unknown_section(tmp_path):
    p = tmp_path / "wave.toml"
    p.write_text('[mesh]\nkind = "cube"\nL = 2.0\n[time]\ndt = 0.1\nt_end = 1.0\n[petsc]\nchem_ksp_type = "preonly"\n')
    s = scenes.load(str(p))
    assert s.name == "wave" and s.mesh.geometry() == {"L": 2.0} and s.petsc == {"chem_ksp_type": "preonly"}
    p.write_text("[ground]\nheight = 1\n")
    with pytest.raises(InputError, match=r"ground: a \[ground\] section needs a \[shell\] section"):
        scenes.load(str(p))
    p.write_text("[colour]\nred = 1\n")
    with pytest.raises(InputError, match="colour: unknown scene section"):
        scenes.load(str(p))
    p.write_text("[shell]\nY = 2\nA_C = 0.5\n[coupling]\nmode = \"insensitive\"\n")
    s = scenes.load(str(p))
    assert s.shell.Y == 2.0 and s.shell.A_C == 0.5 and s.coupling.mode == "insensitive"
    assert scenes.from_dict(s.as_dict()).as_dict() == s.as_dict()  # checkpoints store scenes this way
    p.write_text("[shell]\nYoung = 2\n")
    with pytest.raises(InputError, match="shell.Young: unknown key"):
        scenes.load(str(p))
    p.write_text("[mesh\n")
    with pytest.raises(InputError, match="invalid TOML"):
        scenes.load(str(p))
    with pytest.raises(InputError, match="neither a built-in scene"):
        scenes.load(str(tmp_path / "missing.toml"))


@pytest.mark.parametrize("override, match", [
    ("ground.stiffness=0.5", r"ground.stiffness: 0.5 out of range; must be >= 1.0"),
    ("ground.friction=-1", r"ground.friction: -1.0 out of range; must be >= 0.0"),
    ("ground.normal=[0, 0]", r"ground.normal: expected a non-zero \[x, y, z\] vector"),
    ("ground.height='low'", r'ground.height: expected "auto" or a number'),
    ("ground.grip=1", r"ground.grip: unknown key"),
])
def test_bad_ground_names_the_key(override, match):
    with pytest.raises(InputError, match=match) as e:
        scenes.load("walking-sphere", [override])
    assert "\n" not in str(e.value)


def test_ground_needs_free_shell():
    with pytest.raises(InputError, match="shell.pins: 'auto' pins the shell in place"):
        scenes.load("walking-sphere", ["shell.pins=auto"])
    with pytest.raises(InputError, match="shell.viscosity: a shell on the ground needs viscosity > 0"):
        scenes.load("walking-sphere", ["shell.viscosity=0"])


def test_walking_scenes_have_both_modes():
    for shape in ("sphere", "prism"):
        a, b = scenes.load(f"walking-{shape}"), scenes.load(f"walking-{shape}-insensitive")
        assert (a.coupling.mode, b.coupling.mode) == ("sensitive", "insensitive")
        assert a.ground is not None and a.chemistry.model == "fhn" and a.shell.A_I == 0.0
        assert scenes.from_dict(a.as_dict()).as_dict() == a.as_dict()
    with pytest.raises(InputError, match="output.fields: 'p' .* needs a \\[ground\\]"):
        scenes.load("starfish", ["output.fields=['c', 'p']"])


@pytest.mark.parametrize("scene, overrides, match", [
    ("telegraph-sphere", ["time.adaptive=true"], r"time.adaptive: adaptive steps are for coupled scenes"),
    ("walking-sphere", ["time.adaptive=true"], r"time.adaptive: needs chemistry.scheme one of cn, bdf2 \(the scene's is 'imex'"),
    ("starfish", ["time.adaptive=1"], r"time.adaptive: expected true/false"),
    ("starfish", ["time.tol=0"], r"time.tol: 0.0 out of range; must be > 0.0 and <= 0.1"),
])
def test_adaptive_needs_a_coupled_ts_scene(scene, overrides, match):
    with pytest.raises(InputError, match=match) as e:
        scenes.load(scene, overrides)
    assert "\n" not in str(e.value)
    assert scenes.load("starfish", ["time.adaptive=true", "chemistry.scheme=bdf2"]).time.adaptive


@pytest.mark.parametrize("key, value", [("ground.friction", 11.0), ("ground.stiffness", 1e7), ("chemistry.degree", 3),
                                        ("time.dt", -1.0), ("shell.nu", 0.495), ("shell.Y", 1e13), ("shell.h", 0.0),
                                        ("coupling.mode", "sideways"), ("coupling.refresh_its", 0)])
def test_objects_refuse_what_the_scene_refuses(key, value, sphere_p1):
    """One table of ranges: a value the scene schema refuses is refused, with the same message,
    by the object a Python user builds directly."""
    from shellwave.physics.contact import Ground
    from shellwave.physics.reaction_diffusion import Telegraph
    from shellwave.solvers.chemistry import SurfaceChemistry

    with pytest.raises(InputError) as scene_err:
        scenes.check_value(key, value)
    section, name = key.split(".")
    with pytest.raises(InputError) as obj_err:
        if section == "ground":
            Ground(**{name: value})
        elif section == "coupling":
            from shellwave.coupling.splitting import CouplingOptions
            CouplingOptions(**{name: value})
        elif section == "shell":
            from shellwave.physics.koiter import Material
            Material(**{"Y": 1.0, "h": 0.1, name: value})
        else:
            SurfaceChemistry(sphere_p1.mesh, Telegraph(), **({"dt": value} if name == "dt" else {"dt": 0.1, name: value}))
    assert str(obj_err.value) == str(scene_err.value) and key in str(obj_err.value)


def test_scheme_and_model_are_checked_with_the_scene():
    with pytest.raises(InputError, match="chemistry.scheme: 'imex' is not valid for telegraph"):
        scenes.load("telegraph-sphere", ["chemistry.scheme=imex"])
    with pytest.raises(InputError, match="chemistry.degree: leapfrog needs degree 1"):
        scenes.load("telegraph-sphere", ["chemistry.scheme=leapfrog", "chemistry.degree=2"])


@pytest.mark.parametrize("scene, override, match", [
    ("telegraph-sphere", "chemistry.origin=[nan, 0, 1]", r"^chemistry.origin\[0\]: must be finite, got nan"),
    ("telegraph-sphere", "chemistry.origin=[0, -inf, 1]", r"^chemistry.origin\[1\]: must be finite, got -inf"),
    ("telegraph-sphere", "petsc.chem_ksp_rtol=nan", r"^petsc.chem_ksp_rtol: must be finite"),
    ("telegraph-sphere", "mesh.R=inf", r"^mesh.R: must be finite"),
    ("walking-sphere", "ground.normal=[0, nan, 1]", r"^ground.normal\[1\]: must be finite"),
    ("walking-sphere", "ground.height=inf", r"^ground.height: must be finite"),
])
def test_non_finite_numbers_refused_everywhere(scene, override, match):
    """A nan origin was accepted and failed later as "solver failed" (issue 30, 7)."""
    with pytest.raises(InputError, match=match) as e:
        scenes.load(scene, [override])
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("override, match", [
    ("mesh.size=1e300", r"^mesh.size=1e\+300 is too large for this sphere.*; need 0.00311 <= size <= 1.35$"),
    ("mesh.size=1e-300", r"^mesh.size=1e-300 is too small for this sphere.*; need 0.00311 <= size <= 1.35$"),
    ("mesh.R=1e300", r"^mesh.R: 1e\+300 out of range; must be >= 0.0001 and <= 100000.0$"),
    ("mesh.R=1e-300", r"^mesh.R: 1e-300 out of range; must be >= 0.0001 and <= 100000.0$"),
    # a small sphere with the scene's size 0.08: the size's range, not "need size <= 0"
    ("mesh.R=1e-3", r"^mesh.size=0.08 is too large for this sphere: about 0.0045 triangles \(at least 16\); "
                    r"need 3.11e-06 <= size <= 0.00135$"),
    ("mesh.L=2", r"^mesh.L not a parameter of sphere"),
])
def test_mesh_sizes_and_lengths_bounded(override, match):
    """1e300 overflowed the triangle estimate (an OverflowError traceback after the output
    folder was made, issue 30, 5): the whole mesh request is checked with the scene."""
    with pytest.raises(InputError, match=match) as e:
        scenes.load("telegraph-sphere", [override])
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match=r"^mesh.L: 1e\+300 out of range"):
        scenes.load("cube-face", ["mesh.L=1e300"])


@pytest.mark.parametrize("name", ["../../x", "a/b", ".hidden", "a b", "", "x" * 101, 3])
def test_scene_names_are_one_folder_name(tmp_path, name):
    """name = "../../x" wrote outside results/ (issue 30, 8)."""
    p = tmp_path / "s.toml"
    p.write_text(f"name = {name!r}\n" if isinstance(name, str) else f"name = {name}\n")
    with pytest.raises(InputError, match=r"^name: .* is not a scene name; allowed: .*A-Z a-z 0-9 \. _ -") as e:
        scenes.load(str(p))
    assert "\n" not in str(e.value)
    p.write_text('name = "wave_1.b-2"\n')
    assert scenes.load(str(p)).name == "wave_1.b-2"
    q = tmp_path / ".my wave.toml"  # a file's stem made a name, not refused
    q.write_text("[time]\nt_end = 0.5\n")
    assert scenes.load(str(q)).name == "my-wave"


def test_scene_file_not_utf8(tmp_path):
    """A binary or Latin-1 scene file gave a UnicodeDecodeError traceback (issue 30, 6)."""
    for data in (b"\x00\x01\xff\xfe\x89PNG", 'name = "café"\n'.encode("latin-1")):
        p = tmp_path / "bin.toml"
        p.write_bytes(data)
        with pytest.raises(InputError, match=r"^scene: '.*bin.toml' is not a UTF-8 text file \(byte \d+: ") as e:
            scenes.load(str(p))
        assert "\n" not in str(e.value)


def test_relative_mesh_file_is_relative_to_the_scene_file(tmp_path, monkeypatch):
    """It resolved against the working directory (issue 30, minor); --set stays cwd-relative."""
    (tmp_path / "scenes").mkdir()
    p = tmp_path / "scenes" / "s.toml"
    p.write_text('[mesh]\nfile = "meshes/m.msh"\n')
    monkeypatch.chdir(tmp_path)
    assert scenes.load("scenes/s.toml").mesh.file == "scenes/meshes/m.msh"
    assert scenes.load(str(p)).mesh.file == str(tmp_path / "scenes" / "meshes" / "m.msh")
    assert scenes.load("scenes/s.toml", ["mesh.file='here.msh'"]).mesh.file == "here.msh"
    p.write_text(f'[mesh]\nfile = "{tmp_path / "abs.msh"}"\n')
    assert scenes.load("scenes/s.toml").mesh.file == str(tmp_path / "abs.msh")
