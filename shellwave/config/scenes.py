"""Scenes: validated run configurations (TOML files or built-in dictionaries).

A scene has the sections [mesh], [chemistry], [time], [output] and [petsc], and for an
active shell [shell] and [coupling] (without [shell] the surface is rigid and no shell is
built). Every key is
checked: an unknown key, a wrong type or an out-of-range value raises ``InputError`` with
one line naming ``section.key`` and what is allowed (like Gusto's configuration objects).
``--set section.key=value`` overrides are parsed as TOML values and validated the same way.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from shellwave.config import schemes
from shellwave.errors import InputError
from shellwave.config.geometry import KINDS, smallest_length


def _spec(default, *, lo=None, hi=None, choices=None, lo_open=False, doc=""):
    return field(default=default, metadata={"lo": lo, "hi": hi, "choices": choices, "lo_open": lo_open, "doc": doc})


class Section:
    """Base of the scene sections: construction from a dict with full validation."""

    _name = ""

    @classmethod
    def from_dict(cls, data: dict) -> "Section":
        if not isinstance(data, dict):
            raise InputError(f"[{cls._name}]: must be a table, got {type(data).__name__}")
        allowed = {f.name: f for f in fields(cls)}
        for key in data:
            if key not in allowed:
                raise InputError(f"{cls._name}.{key}: unknown key; allowed: {', '.join(sorted(allowed))}")
        obj = cls(**{k: _check(cls._name, allowed[k], v) for k, v in data.items()})
        obj.validate()
        return obj

    def validate(self) -> None:
        """Cross-key checks (override)."""

    def as_dict(self) -> dict:
        # None = "not given" (TOML has no null): left out, so as_dict() round-trips through from_dict()
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}


def _check(section: str, f, value):
    key = f"{section}.{f.name}"
    default = f.default
    md = f.metadata
    if md.get("any"):
        return value  # checked by the section's validate()
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(f"{key}: expected true/false, got {value!r}")
    elif md.get("int") or (isinstance(default, int) and not isinstance(default, bool)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{key}: expected an integer, got {value!r}")
    elif isinstance(default, float) or (default is None and md.get("lo") is not None):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{key}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise InputError(f"{key}: must be finite, got {value!r}")
    elif isinstance(default, str) or md.get("choices"):
        if not isinstance(value, str):
            raise InputError(f"{key}: expected a string, got {value!r}")
    if md.get("choices") is not None and value not in md["choices"]:
        raise InputError(f"{key}: '{value}' is not one of {', '.join(repr(c) if c == '' else c for c in md['choices'])}")
    lo, hi = md.get("lo"), md.get("hi")
    below = lo is not None and (value < lo or (md.get("lo_open") and value == lo))
    if below or (hi is not None and value > hi):  # the whole allowed range, whichever side was crossed
        rng = " and ".join(([f"{'>' if md.get('lo_open') else '>='} {lo}"] if lo is not None else [])
                           + ([f"<= {hi}"] if hi is not None else []))
        raise InputError(f"{key}: {value} out of range; must be {rng}")
    return value


GEOMETRY_KEYS = ("R", "L", "a", "b", "c", "length", "rounding", "angle", "hole", "quarter", "Ri", "Ro")


@dataclass
class MeshSection(Section):
    _name = "mesh"
    kind: str = _spec("sphere", choices=KINDS)
    file: str = ""
    size: float = _spec(0.15, lo=0.0, lo_open=True)
    order: int = _spec(2, lo=1, hi=2)
    R: float | None = _spec(None, lo=0.0, lo_open=True)
    L: float | None = _spec(None, lo=0.0, lo_open=True)
    a: float | None = _spec(None, lo=0.0, lo_open=True)
    b: float | None = _spec(None, lo=0.0, lo_open=True)
    c: float | None = _spec(None, lo=0.0, lo_open=True)
    length: float | None = _spec(None, lo=0.0, lo_open=True)
    rounding: float | None = _spec(None, lo=0.0)
    angle: float | None = _spec(None, lo=0.0, lo_open=True)
    hole: float | None = _spec(None, lo=0.0, lo_open=True)
    quarter: int | None = field(default=None, metadata={"lo": 0, "hi": 1, "int": True})
    Ri: float | None = _spec(None, lo=0.0, lo_open=True)
    Ro: float | None = _spec(None, lo=0.0, lo_open=True)

    def geometry(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in GEOMETRY_KEYS if getattr(self, k) is not None}


@dataclass
class ChemistrySection(Section):
    _name = "chemistry"
    model: str = _spec("telegraph", choices=("telegraph", "fhn"))
    scheme: str = _spec("", choices=("",) + schemes.all_names())
    degree: int = _spec(2, lo=1, hi=2)
    gamma: float = _spec(1.0, lo=0.0, lo_open=True)
    alpha: float = _spec(0.001, lo=0.0)
    nu: float = _spec(-0.01, lo=-1.0, hi=1.0)
    kappa: float = _spec(1e-4, lo=0.0)
    eps: float = _spec(0.005, lo=0.0)
    origin: Any = field(default="pole", metadata={"any": True})
    sigma: float = _spec(0.15, lo=0.0, lo_open=True)
    C0: float = _spec(1.0, lo=0.0, lo_open=True, hi=1e6)  # beyond: the state overflows (1e300 did)
    distance: str = _spec("auto", choices=("auto", "polar", "geodesic", "euclidean"))
    threshold: float = _spec(0.05, lo=0.0, lo_open=True)

    def validate(self) -> None:
        schemes.check(self.model, self.scheme or schemes.default(self.model), self.degree)
        o = self.origin
        if isinstance(o, str):
            return
        if not (isinstance(o, list) and len(o) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in o)):
            raise InputError(f"chemistry.origin: expected a named point or [x, y, z], got {o!r}")


@dataclass
class ShellSection(Section):
    """Koiter shell material and activation. ``mu_V`` is in units of Y h / ℓ⁴ and
    ``viscosity`` (η/Δt) in units of Y h / ℓ², ℓ the scene's length (sphere R, cube L,
    prism edge a), so the paper's table values go in as they are (μ_V = 24 for the oocytes)."""
    _name = "shell"
    Y: float = _spec(1.0, lo=0.0, lo_open=True, hi=1e12)  # SI moduli fit; 1e300 overflows the energy
    h: float = _spec(0.05, lo=0.0, lo_open=True)
    nu: float = _spec(0.33, lo=-0.99, hi=0.49)
    A_C: float = _spec(0.0, lo=-10.0, hi=10.0)
    A_I: float = _spec(0.0, lo=-100.0, hi=100.0)
    mu_V: float = _spec(0.0, lo=0.0)
    degree: int = _spec(2, lo=1, hi=2)
    beta: float = _spec(20.0, lo=1.0, hi=1000.0)
    quadrature_degree: int = _spec(4, lo=2, hi=8)
    viscosity: float = _spec(0.0, lo=0.0)
    pins: str = _spec("auto", choices=("auto", "none"))
    perturbation: float = _spec(0.0, lo=0.0, hi=0.1)


@dataclass
class CouplingSection(Section):
    _name = "coupling"
    mode: str = _spec("sensitive", choices=("sensitive", "insensitive"))
    splitting: str = _spec("strang", choices=("strang", "lie"))
    refresh_its: int = _spec(8, lo=1, hi=100)
    ground_chord_its: int = _spec(8, lo=1, hi=100, doc="split ground: a chord's iteration budget before \"ground\" "
                                  "iterations take over (a count, not a timing: runs repeat)")
    max_cuts: int = _spec(4, lo=0, hi=12)
    relax_steps: int = _spec(200, lo=0, hi=10000)
    shell_rtol: float = _spec(1e-3, lo=0.0, lo_open=True, hi=0.1)
    start_steps: int = _spec(4, lo=1, hi=100)
    ground_jacobian: str = _spec("split", choices=("split", "kept"),
                                 doc="on the ground: 'split' chords keep the shell's Jacobian and refresh the "
                                     "contact and friction part at every iteration (re-factorised); 'kept' "
                                     "chords keep the whole LU")
    wave_form: str = _spec("material", choices=("material", "conservative"),
                           doc="sensitive mode: 'material' time derivatives at fixed material points (docs/model.md "
                               "as written); 'conservative' of the amounts per area: (1/J) ∂_t(J c_t) (telegraph: "
                               "∫ c_t dA does not drain where the surface contracts), (1/J) ∂_t(J c) and "
                               "(1/J) ∂_t(J w) (FHN: a contracting surface concentrates c and w)")


@dataclass
class GroundSection(Section):
    """Flat rigid ground under gravity (shellwave.physics.contact): the plane n·x = height, with
    ``height = "auto"`` touching the undeformed shell from below. ``stiffness``: the contact
    penalty k_N = stiffness ρg/h (a flat plate sinks by ≈ h/stiffness); ``friction``: the
    Coulomb coefficient; ``slip``: the friction regularisation ε/h."""
    _name = "ground"
    normal: Any = field(default_factory=lambda: [0.0, 0.0, 1.0], metadata={"any": True})
    height: Any = field(default="auto", metadata={"any": True})
    rho: float = _spec(0.01, lo=0.0, lo_open=True)
    g: float = _spec(0.5, lo=0.0, lo_open=True)
    # above 1e6 the softplus width h/(4 stiffness) is a kink that Newton crawls through; 1e6
    # already sinks a plate by only 1e-6 h (docs/notes-runs.md)
    stiffness: float = _spec(1e3, lo=1.0, hi=1e6)
    friction: float = _spec(1.0, lo=0.0, hi=10.0)
    slip: float = _spec(1e-4, lo=1e-8, hi=1.0)

    def validate(self) -> None:
        n = self.normal
        if not (isinstance(n, list) and len(n) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                            for v in n) and any(v != 0 for v in n)):
            raise InputError(f"ground.normal: expected a non-zero [x, y, z] vector, got {n!r}")
        h = self.height
        if not (h == "auto" or (isinstance(h, (int, float)) and not isinstance(h, bool) and math.isfinite(h))):
            raise InputError(f"ground.height: expected \"auto\" or a number, got {h!r}")


# a run of more steps than this is a typo in dt, not a simulation (10⁷ steps at 0.01 s each: 28 h)
MAX_STEPS = 10_000_000


def step_count(t_end: float, dt: float) -> int:
    """The number of steps of dt to t_end (at least one), refused beyond MAX_STEPS."""
    n = t_end / dt
    if not n <= MAX_STEPS:
        raise InputError(f"time.dt: {dt:g} gives {n:.3g} steps to t_end = {t_end:g}, at most {MAX_STEPS:.0e}; "
                         f"raise time.dt or lower t_end")
    return max(1, round(n))


@dataclass
class TimeSection(Section):
    _name = "time"
    dt: float = _spec(0.01, lo=0.0, lo_open=True)
    t_end: float = _spec(1.0, lo=0.0, lo_open=True)
    crossings: float = _spec(0.0, lo=0.0, doc="if > 0: t_end = crossings × (largest distance from the origin)/γ")
    checkpoint_every: int = _spec(0, lo=0)
    adaptive: bool = _spec(False, doc="coupled scenes, chemistry.scheme cn or bdf2: substeps <= dt chosen by the "
                                      "chemistry's local error (timestepping.StepController)")
    tol: float = _spec(1e-4, lo=0.0, lo_open=True, hi=0.1, doc="local error tolerance of the adaptive step (absolute "
                                                                "and relative)")

    def validate(self) -> None:
        if self.crossings == 0.0 and self.dt > self.t_end:
            raise InputError(f"time.dt: {self.dt} must be <= time.t_end = {self.t_end}")
        if self.crossings == 0.0:
            step_count(self.t_end, self.dt)


@dataclass
class OutputSection(Section):
    _name = "output"
    every: int = _spec(10, lo=1)
    fields: list = field(default_factory=lambda: ["c"])
    xdmf: bool = True

    def validate(self) -> None:
        allowed = ("c", "v", "w", "u", "p")
        if not isinstance(self.fields, list):
            raise InputError(f"output.fields: expected a list of field names (e.g. [\"c\", \"u\"]), got {self.fields!r}; "
                             f"allowed entries: {', '.join(allowed)}")
        if any(f not in allowed for f in self.fields):
            raise InputError(f"output.fields: {self.fields!r}; allowed entries: {', '.join(allowed)}")


@dataclass
class Scene:
    name: str
    description: str
    mesh: MeshSection
    chemistry: ChemistrySection
    time: TimeSection
    output: OutputSection
    petsc: dict[str, Any]
    shell: ShellSection | None = None
    coupling: CouplingSection | None = None
    ground: GroundSection | None = None

    def as_dict(self) -> dict:
        d = {"name": self.name, "description": self.description,
             **{s: getattr(self, s).as_dict() for s in ("mesh", "chemistry", "time", "output")},
             "petsc": self.petsc}
        if self.shell is not None:
            d["shell"], d["coupling"] = self.shell.as_dict(), self.coupling.as_dict()
        if self.ground is not None:
            d["ground"] = self.ground.as_dict()
        return d

    @property
    def length(self) -> float:
        """The scene's length ℓ (sphere R, cube L, prism edge a; else 1)."""
        m = self.mesh
        return float(m.R or m.L or m.a or 1.0)


def check_value(key: str, value):
    """``value`` checked against the scene schema's entry for ``key`` ("section.name"): the one
    table of types and ranges, also for objects built from Python rather than from a scene."""
    section, name = key.split(".", 1)
    f = next(f for f in fields(SECTIONS[section]) if f.name == name)
    return _check(section, f, value)


SECTIONS = {"mesh": MeshSection, "chemistry": ChemistrySection, "time": TimeSection, "output": OutputSection,
            "shell": ShellSection, "coupling": CouplingSection, "ground": GroundSection}
TOP_KEYS = {"name", "description", "petsc", *SECTIONS}


def from_dict(data: dict) -> Scene:
    for key in data:
        if key not in TOP_KEYS:
            raise InputError(f"{key}: unknown scene section; allowed: {', '.join(sorted(TOP_KEYS))}")
    petsc = data.get("petsc", {})
    if not isinstance(petsc, dict) or any(isinstance(v, (dict, list)) for v in petsc.values()):
        raise InputError("petsc: must be a flat table of PETSc options (key = value)")
    for key in petsc:
        if not str(key).startswith(("chem_", "shell_")) or (str(key).startswith("shell_") and "shell" not in data):
            allowed = "chem_ (the chemistry)" + (", shell_ (the shell)" if "shell" in data else "; this rigid scene has no shell")
            raise InputError(f"petsc.{key}: options go to a solver by their prefix: {allowed}")
    chem = ChemistrySection.from_dict(data.get("chemistry", {}))
    out = OutputSection.from_dict(data.get("output", {}))
    second = "v" if chem.model == "telegraph" else "w"
    has_shell = "shell" in data
    if "coupling" in data and not has_shell:
        raise InputError("coupling: a [coupling] section needs a [shell] section (a rigid surface has no coupling)")
    if "ground" in data and not has_shell:
        raise InputError("ground: a [ground] section needs a [shell] section (a rigid surface does not rest on it)")
    for f in out.fields:
        if f == "p" and "ground" not in data:
            raise InputError("output.fields: 'p' (contact pressure) needs a [ground] section")
        if f == "p":
            continue
        if f == "u" and not has_shell:
            raise InputError("output.fields: 'u' (displacement) needs a [shell] section")
        if f not in ("c", second, "u"):
            raise InputError(f"output.fields: '{f}' is not a field of the {chem.model} model (has c, {second})")
    name = data.get("name", "scene")
    if not isinstance(name, str) or not name:
        raise InputError("name: expected a non-empty string")
    shell = ShellSection.from_dict(data["shell"]) if has_shell else None
    tsec = TimeSection.from_dict(data.get("time", {}))
    if tsec.checkpoint_every and not has_shell:
        raise InputError("time.checkpoint_every: checkpoints (and --resume) are for coupled scenes (with a [shell] "
                         "section); a rigid-surface run has none, leave it 0")
    if tsec.adaptive:
        if not has_shell:
            raise InputError("time.adaptive: adaptive steps are for coupled scenes (with a [shell] section)")
        scheme = chem.scheme or schemes.default(chem.model)
        if scheme not in schemes.ERROR_CONSTANTS:
            raise InputError(f"time.adaptive: needs chemistry.scheme one of {', '.join(schemes.ERROR_CONSTANTS)} "
                             f"(the scene's is '{scheme}', which takes fixed steps)")
    mesh = MeshSection.from_dict(data.get("mesh", {}))
    if has_shell:
        _check_thin(shell, mesh)
    if "ground" in data:
        if shell.pins == "auto":
            raise InputError("shell.pins: 'auto' pins the shell in place; a shell on the ground needs pins = 'none'")
        if shell.viscosity == 0:
            raise InputError("shell.viscosity: a shell on the ground needs viscosity > 0 (overdamped settling)")
    coupling = CouplingSection.from_dict(data.get("coupling", {})) if has_shell else None
    if coupling is not None and coupling.wave_form == "conservative":
        if coupling.mode != "sensitive":
            raise InputError("coupling.wave_form: 'conservative' needs coupling.mode = 'sensitive'")
    return Scene(name=name, description=str(data.get("description", "")),
                 mesh=mesh, chemistry=chem,
                 time=tsec, output=out,
                 petsc={str(k): v for k, v in petsc.items()},
                 shell=shell,
                 coupling=coupling,
                 ground=GroundSection.from_dict(data["ground"]) if "ground" in data else None)


# Koiter's model needs h small against the radii of curvature and the in-plane size; the
# built-in scenes have h/ℓ <= 0.084 (walking sphere)
THIN = 0.5


def _check_thin(shell: "ShellSection", m: MeshSection) -> None:
    if m.file:
        return  # the file's size is not known before it is read
    ell = smallest_length(m.kind, m.geometry())
    if shell.h > THIN * ell:
        raise InputError(f"shell.h: {shell.h:g} out of range for this {m.kind} (smallest length {ell:g}); "
                         f"a thin shell needs h <= {THIN:g} × {ell:g} = {THIN * ell:g}")


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """``section.key=value`` (value parsed as TOML, bare words as strings)."""
    data = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise InputError(f"--set: '{item}' is not of the form section.key=value")
        path, raw = item.split("=", 1)
        parts = path.strip().split(".")
        if len(parts) != 2 or not all(parts):
            raise InputError(f"--set: '{path}' must be section.key (e.g. time.dt)")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        data.setdefault(parts[0], {})
        if not isinstance(data[parts[0]], dict):
            raise InputError(f"--set: '{parts[0]}' is not a section")
        data[parts[0]][parts[1]] = value
    keys = {item.split("=", 1)[0].strip() for item in overrides}
    if "time.t_end" in keys and "time.crossings" not in keys and data.get("time", {}).get("crossings", 0.0):
        # the crossings rule would silently win over the value the user just typed
        raise InputError(f"time.t_end: the scene ends after time.crossings = {data['time']['crossings']}; "
                         "add --set time.crossings=0 to end at time.t_end, or set time.crossings")
    return data


BUILTIN: dict[str, dict] = {
    "telegraph-sphere": {
        "name": "telegraph-sphere",
        "description": "Telegraph wave from the north pole of a rigid unit sphere, refocusing at the antipode "
                       "(a rigid surface: no shell is built).",
        "mesh": {"kind": "sphere", "R": 1.0, "size": 0.08, "order": 2},
        "chemistry": {"model": "telegraph", "gamma": 1.0, "alpha": 0.001, "degree": 2, "scheme": "cn",
                      "origin": "pole", "sigma": 0.15},
        "time": {"dt": 0.01, "t_end": math.pi},
        "output": {"every": 5, "fields": ["c", "v"]},
    },
    "fhn-sphere": {
        "name": "fhn-sphere",
        "description": "FitzHugh–Nagumo pulse (paper's parameters) on a rigid sphere of radius 25.",
        "mesh": {"kind": "sphere", "R": 25.0, "size": 1.0, "order": 2},
        "chemistry": {"model": "fhn", "gamma": 0.2, "nu": -0.01, "kappa": 1e-4, "eps": 0.005, "degree": 1,
                      "scheme": "imex", "origin": "pole", "sigma": 2.0, "threshold": 0.5},
        "time": {"dt": 0.1, "t_end": 300.0},
        "output": {"every": 20, "fields": ["c", "w"]},
    },
}

_OOCYTE = {
    "mesh": {"kind": "sphere", "R": 1.0, "size": 0.15, "order": 2},
    "chemistry": {"model": "telegraph", "gamma": 1.0, "alpha": 0.001, "degree": 2, "scheme": "cn",
                  "origin": "pole", "sigma": 0.2},
    "coupling": {"mode": "sensitive", "splitting": "strang"},
    "time": {"dt": 0.04, "crossings": 1.0},
    "output": {"every": 4, "fields": ["c", "u"]},
}


def _scene(name, description, base, **sections):
    d = copy.deepcopy(base)
    for sec, vals in sections.items():
        d.setdefault(sec, {}).update(vals)
    return {"name": name, "description": description, **d}


BUILTIN["starfish"] = _scene(
    "starfish", "Fig. 1b: contraction wave on a starfish oocyte (sphere, A_C = A_I = 0.5, μ_V = 24 Yh/R⁴, "
    "h/R = 0.05), one pole-to-pole crossing (default scene, coarse)", _OOCYTE,
    shell={"Y": 1.0, "h": 0.05, "nu": 0.33, "A_C": 0.5, "A_I": 0.5, "mu_V": 24.0, "viscosity": 1e-3},
    # the mild start needs no continuation: more steps give the same t = 0 state at more cost (docs/notes-runs.md)
    coupling={"start_steps": 1})
BUILTIN["ascidian"] = _scene(
    "ascidian", "Fig. 1a: contraction wave on an ascidian oocyte (sphere, A_C = 1.5, A_I = 1.6, μ_V = 24 Yh/R⁴, "
    "h/R = 0.05), one crossing; in docs/model.md's material form the shell buckles off axis at t ≈ 1.1 and "
    "the run stops at t ≈ 2.2 where elements fold (docs/results.md 'Coupled runs'); coupling.mode=insensitive "
    "runs the crossing", _OOCYTE,
    shell={"Y": 1.0, "h": 0.05, "nu": 0.33, "A_C": 1.5, "A_I": 1.6, "mu_V": 24.0, "viscosity": 1e-3})

_FACETED = {
    "chemistry": {"model": "telegraph", "gamma": 1.0, "alpha": 0.001, "degree": 2, "scheme": "cn", "sigma": 0.08},
    "shell": {"Y": 1.0, "h": 0.05, "nu": 0.33, "A_C": 1.0, "A_I": 0.3, "mu_V": 0.0, "viscosity": 1e-3},
    "coupling": {"mode": "sensitive", "splitting": "strang"},
    "time": {"dt": 0.02, "crossings": 1.0},
    "output": {"every": 10, "fields": ["c", "u"]},
}
for _kind, _mesh, _origins in (
        ("cube", {"kind": "cube", "L": 1.0, "size": 0.08, "order": 2},
         {"face": "face_centre", "edge": "edge_midpoint", "vertex": "vertex"}),
        ("prism", {"kind": "prism", "a": 1.0, "length": 1.0, "size": 0.08, "order": 2},
         {"face": "face_centre", "edge": "edge_midpoint", "vertex": "vertex"})):
    for _where, _pt in _origins.items():
        BUILTIN[f"{_kind}-{_where}"] = _scene(
            f"{_kind}-{_where}", f"Fig. 2: wave on a {_kind} (side L = 20h, A_C = 1, A_I = 0.3) started at a "
            f"{_where} ({_pt}); arrival vs geodesic/γ, refocusing on the opposite side",
            _FACETED, mesh=_mesh, chemistry={"origin": _pt})

BUILTIN["buckling"] = _scene(
    "buckling", "SI: strong curvature inversion (A_I = 40: 1 - A_I c <= -10 on the travelling ring, c = 0.3-0.45) "
    "buckles the ring into an m-fold pattern; symmetry broken by a 1e-4 R bump field", _OOCYTE,
    shell={"Y": 1.0, "h": 0.05, "nu": 0.33, "A_C": 0.0, "A_I": 40.0, "mu_V": 24.0, "perturbation": 1e-4,
           "viscosity": 1e-2},
    coupling={"start_steps": 16})

# Fig. 3: FHN pulses (paper's parameters; ν = -0.01 makes the rest state unstable, so the
# origin region fires again and again) on a shell resting on the ground under gravity.
_WALKING = {
    "chemistry": {"model": "fhn", "gamma": 0.2, "nu": -0.01, "kappa": 1e-4, "eps": 0.005, "degree": 2,
                  "scheme": "imex", "sigma": 5.0, "threshold": 0.5},
    "ground": {"normal": [0.0, 0.0, 1.0], "height": "auto", "rho": 0.01, "g": 0.5, "stiffness": 1e3,
               "friction": 1.0, "slip": 1e-4},
    "coupling": {"mode": "sensitive", "splitting": "strang", "start_steps": 8},
    "time": {"dt": 1.0, "t_end": 1500.0, "checkpoint_every": 100},
    "output": {"every": 10, "fields": ["c", "w", "u", "p"]},
}
for _mode in ("sensitive", "insensitive"):
    _suffix = "" if _mode == "sensitive" else "-insensitive"
    BUILTIN[f"walking-sphere{_suffix}"] = _scene(
        f"walking-sphere{_suffix}", f"Fig. 3b,c: FHN pulses make a sphere (R = 25, h = 0.084 R, A_C = 0.1, "
        f"μ_V = 0.4 Yh/R⁴) on the ground walk; {_mode} waves started on the equator", _WALKING,
        mesh={"kind": "sphere", "R": 25.0, "size": 3.0, "order": 2},
        chemistry={"origin": "equator"},
        shell={"Y": 1.0, "h": 2.1, "nu": 0.33, "A_C": 0.1, "A_I": 0.0, "mu_V": 0.4, "viscosity": 0.1,
               "pins": "none"},
        coupling={"mode": _mode})
    BUILTIN[f"walking-prism{_suffix}"] = _scene(
        f"walking-prism{_suffix}", f"Fig. 3d,e: FHN pulses make a triangular prism (all edges L = 2.3 R = 57.5, "
        f"h = 0.084 R, A_C = 0.2, μ_V = 11.1 Yh/L⁴) lying on a side face walk; {_mode} waves from a vertex",
        _WALKING,
        mesh={"kind": "prism", "a": 57.5, "length": 57.5, "size": 10.0, "order": 2},
        chemistry={"origin": "vertex"},
        ground={"normal": [0.0, 1.0, 0.0]},
        # Y = 100: the paper does not give Y; at Y = 1 (ρgL³/D ≈ 1100) the first pulse crushes
        # an end wall until an element folds (docs/results.md "Walking"); viscosity 1e-3 Yh/ℓ² keeps the
        # absolute η of 0.1 at Y = 1 (0.1 at Y = 100 let the viscous force carry part of the
        # weight: docs/notes-runs.md)
        shell={"Y": 100.0, "h": 2.1, "nu": 0.33, "A_C": 0.2, "A_I": 0.0, "mu_V": 11.1, "viscosity": 0.001,
               "pins": "none"},
        # the stiffer prism's chord stalls on the shell's own nonlinearity, where Newton takes 2:
        # "kept" is the faster strategy (benchmarks/walking_solver.py, docs/notes-runs.md)
        coupling={"mode": _mode, "ground_jacobian": "kept"})

DEFAULT_SCENE = "starfish"


def load(name_or_path: str | None, overrides: list[str] | None = None) -> Scene:
    """A built-in scene by name or a TOML file by path, with ``--set`` overrides."""
    name_or_path = name_or_path or DEFAULT_SCENE
    if name_or_path in BUILTIN:
        data = BUILTIN[name_or_path]
    else:
        p = Path(name_or_path)
        if not p.is_file():
            raise InputError(f"scene: '{name_or_path}' is neither a built-in scene ({', '.join(BUILTIN)}) nor a file")
        try:
            data = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as e:
            raise InputError(f"scene: {p}: invalid TOML ({e})") from None
        data.setdefault("name", p.stem)
    return from_dict(apply_overrides(data, overrides or []))
