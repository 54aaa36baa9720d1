"""The built-in scene catalogue is data: one TOML file per scene in the top-level scenes/."""

from pathlib import Path

import pytest

from shellwave.config import scenes

ROOT = Path(__file__).resolve().parents[1]


def test_the_catalogue():
    """The files the Python dicts became (checked equal to them, Scene.as_dict() and table, when they
    moved: commit 3b4da09), plus the rigid faceted variants."""
    assert set(scenes.BUILTIN) == {
        "telegraph-sphere", "fhn-sphere", "starfish", "ascidian", "buckling", "cube-face", "cube-edge", "cube-vertex",
        "prism-face", "prism-edge", "prism-vertex", "walking-sphere", "walking-prism", "walking-sphere-insensitive",
        "walking-prism-insensitive", "cube-rigid", "prism-rigid"}


@pytest.mark.parametrize("name", list(scenes.BUILTIN))
def test_every_scene_file_validates_and_says_what_it_is(name):
    path = scenes.BUILTIN.path(name)
    assert path.parent.resolve() == (ROOT / "scenes").resolve() and path.stem == name
    text = path.read_text(encoding="utf-8")
    assert text.startswith(f"# {name}: "), "a comment header naming the scene and what it is"
    s = scenes.load(name)
    assert s.name == name and s.description
    assert scenes.load(str(path)).as_dict() == s.as_dict()  # the file by path is the same scene


def test_key_values_are_the_papers():
    """What the paper's figures need (docs/model.md §2)."""
    star, asc = scenes.load("starfish"), scenes.load("ascidian")
    assert (star.shell.A_C, star.shell.A_I, star.shell.mu_V, star.shell.h / star.mesh.R) == (0.5, 0.5, 24.0, 0.05)
    assert (asc.shell.A_C, asc.shell.A_I, asc.shell.mu_V) == (1.5, 1.6, 24.0)
    for kind in ("cube", "prism"):
        for where, pt in (("face", "face_centre"), ("edge", "edge_midpoint"), ("vertex", "vertex")):
            s = scenes.load(f"{kind}-{where}")
            assert (s.shell.A_C, s.shell.A_I, s.chemistry.origin) == (1.0, 0.3, pt)
            assert s.length == 20 * s.shell.h
        rigid, coupled = scenes.load(f"{kind}-rigid"), scenes.load(f"{kind}-vertex")
        assert rigid.shell is None and rigid.coupling is None and "u" not in rigid.output.fields
        assert (rigid.mesh.as_dict(), rigid.chemistry.as_dict(), rigid.time.as_dict()) == \
            (coupled.mesh.as_dict(), coupled.chemistry.as_dict(), coupled.time.as_dict())
    assert scenes.load("buckling").shell.A_I == 40.0
    for mode in ("sensitive", "insensitive"):
        sfx = "" if mode == "sensitive" else "-insensitive"
        ws, wp = scenes.load(f"walking-sphere{sfx}"), scenes.load(f"walking-prism{sfx}")
        assert ws.coupling.mode == wp.coupling.mode == mode and ws.chemistry.model == wp.chemistry.model == "fhn"
        assert (ws.mesh.R, ws.shell.A_C, ws.shell.mu_V, round(ws.shell.h / ws.mesh.R, 3)) == (25.0, 0.1, 0.4, 0.084)
        assert (wp.mesh.a, wp.mesh.length, wp.shell.A_C, wp.shell.mu_V) == (57.5, 57.5, 0.2, 11.1)
        assert ws.ground is not None and wp.ground is not None
    fhn = scenes.load("fhn-sphere").chemistry
    assert (fhn.gamma, fhn.nu, fhn.kappa, fhn.eps) == (0.2, -0.01, 1e-4, 0.005)
    assert scenes.DEFAULT_SCENE == "starfish" and scenes.load(None).name == "starfish"


def test_the_package_finds_its_scenes_as_package_data():
    """An installed wheel carries scenes/ as shellwave/scenes (pyproject package-data); a checkout
    links it there."""
    import shellwave
    link = Path(shellwave.__file__).parent / "scenes"
    assert link.is_dir() and sorted(p.name for p in link.glob("*.toml")) == sorted(p.name for p in (ROOT / "scenes").glob("*.toml"))
    assert 'shellwave = ["scenes/*.toml"]' in (ROOT / "pyproject.toml").read_text()


def test_docs_scenes_md_is_current():
    """docs/scenes.md is generated from the schema: regenerate it with
    `shellwave scenes --doc > docs/scenes.md` after changing a key."""
    from shellwave.config import reference
    assert (ROOT / "docs" / "scenes.md").read_text(encoding="utf-8") == reference.markdown(), \
        "docs/scenes.md is stale: run `shellwave scenes --doc > docs/scenes.md`"


def test_every_key_is_documented():
    from shellwave.config import reference
    text = reference.markdown()
    for section, cls in scenes.SECTIONS.items():
        reference.section_table(section)  # raises on a key without doc=
    for key in ("chemistry.threshold", "chemistry.C0", "chemistry.distance", "shell.beta", "shell.quadrature_degree",
                "output.xdmf", "coupling.start_steps"):
        section, name = key.split(".")
        assert f"## [{section}]" in text and f"| `{name}` |" in text.split(f"## [{section}]")[1].split("## ")[0]
    # units the paper's values need
    assert "| `mu_V` | number | `0.0` | Y h/ℓ⁴ |" in text and "| `gamma` | number | `1.0` | L/T |" in text


def test_named_point_names_are_the_meshes():
    """config.geometry.POINT_NAMES (what docs/scenes.md lists) against the positions of geometry.meshes."""
    from shellwave.config.geometry import DEFAULTS, POINT_NAMES
    from shellwave.geometry.meshes import _named_points
    for kind, names in POINT_NAMES.items():
        p = dict(DEFAULTS[kind])
        got = set(_named_points(kind, p))
        if kind == "cylinder":
            got |= set(_named_points(kind, {**p, "octant": 1})) - {"load"}
        assert got == set(names), kind
