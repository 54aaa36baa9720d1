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
    ("time.checkpoint_every=5", r"time.checkpoint_every: checkpoints .* are for coupled scenes"),
    ("petsc.snes_rtol=1e-8", r"petsc.snes_rtol: options go to a solver by their prefix: chem_"),
    ("petsc.shell_snes_rtol=1e-8", r"petsc.shell_snes_rtol: .*this rigid scene has no shell"),
    ("chemistry", r"--set: 'chemistry' is not of the form"),
    ("dt=1", r"--set: 'dt' must be section.key"),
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


def test_resume_may_change_the_end_and_the_ground_chord_only():
    """--resume --set: the end time, and the ground chord's strategy (it moves the result only
    within the shell tolerance: benchmarks/walking_solver.py); anything else is refused."""
    from shellwave.driver.coupled import _extended
    data = scenes.load("walking-sphere").as_dict()
    new = scenes.from_dict(_extended(data, ["time.t_end=900", "coupling.ground_jacobian=kept"]))
    assert new.time.t_end == 900 and new.coupling.ground_jacobian == "kept"
    assert scenes.load("walking-sphere").coupling.ground_jacobian == "split"
    with pytest.raises(InputError, match="coupling.mode cannot change on resume"):
        _extended(data, ["coupling.mode=insensitive"])
    with pytest.raises(InputError, match="coupling.ground_jacobian: 'lu' is not one of"):
        scenes.from_dict(_extended(data, ["coupling.ground_jacobian=lu"]))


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
