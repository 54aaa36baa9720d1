"""Scenes: validated run configurations (TOML files; the built-in ones in the top-level ``scenes/``).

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
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from shellwave.config import schemes
from shellwave.errors import InputError
from shellwave.config.geometry import KINDS, LENGTH_MAX, LENGTH_MIN, check_params, smallest_length


# the telegraph's initial rates c_t(x, 0) (physics/reaction_diffusion.gaussian_pulse)
INITIAL_RATES = ("outgoing", "literal", "rest")


def _spec(default, *, lo=None, hi=None, choices=None, lo_open=False, doc="", unit="", **extra):
    """A schema entry: default, range or choices, and for docs/scenes.md (config/reference.py)
    its meaning ``doc`` and ``unit`` (L: the mesh's length unit, T: time, ℓ: the scene's length,
    see reference.UNITS)."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "choices": choices, "lo_open": lo_open,
                                            "doc": doc, "unit": unit, **extra})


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
                raise InputError(f"{cls._name}.{_shown(key)}: unknown key; allowed: {', '.join(sorted(allowed))}")
        obj = cls(**{k: _check(cls._name, allowed[k], v) for k, v in data.items()})
        obj.validate()
        return obj

    def validate(self) -> None:
        """Cross-key checks (override)."""

    def as_dict(self) -> dict:
        # None = "not given" (TOML has no null): left out, so as_dict() round-trips through from_dict()
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}


def _shown(key) -> str:
    """A key as a message shows it: as it is if it is a plain name, else quoted (a newline in
    a --set key must not break the one-line message)."""
    key = str(key)
    return key if re.fullmatch(r"[\w.-]+", key) else repr(key)


def _refuse_nonfinite(value, key: str) -> None:
    """No number anywhere in a scene may be nan or ±inf (TOML has them; a nan origin made the
    run fail much later as "solver failed")."""
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"{key}: must be finite, got {value!r} (no number in a scene may be nan or inf)")
    if isinstance(value, dict):
        for k, v in value.items():
            _refuse_nonfinite(v, f"{key}.{_shown(k)}" if key else _shown(k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _refuse_nonfinite(v, f"{key}[{i}]")


# a scene's name names its output folder results/<name>-NNN: one path component, not hidden
NAME_RE = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
NAME_MAX = 100


def check_name(name) -> str:
    if not isinstance(name, str) or not NAME_RE.fullmatch(name) or len(name) > NAME_MAX:
        raise InputError(f"name: {name!r} is not a scene name; allowed: 1 to {NAME_MAX} of the characters "
                         "A-Z a-z 0-9 . _ - (not starting with a dot; it names the folder results/<name>-NNN)")
    return name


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
        raise InputError(f"{key}: {value!r} is not one of {', '.join(repr(c) if c == '' else c for c in md['choices'])}")
    lo, hi = md.get("lo"), md.get("hi")
    below = lo is not None and (value < lo or (md.get("lo_open") and value == lo))
    if below or (hi is not None and value > hi):  # the whole allowed range, whichever side was crossed
        rng = " and ".join(([f"{'>' if md.get('lo_open') else '>='} {lo}"] if lo is not None else [])
                           + ([f"<= {hi}"] if hi is not None else []))
        raise InputError(f"{key}: {value} out of range; must be {rng}")
    return value


def _length(doc: str):
    """A length of the surface (gmsh meshes LENGTH_MIN…LENGTH_MAX reliably, config/geometry.py)."""
    return _spec(None, lo=LENGTH_MIN, hi=LENGTH_MAX, unit="L", doc=doc)


GEOMETRY_KEYS = ("R", "L", "a", "b", "c", "length", "rounding", "angle", "hole", "quarter", "Ri", "Ro")


@dataclass
class MeshSection(Section):
    _name = "mesh"
    kind: str = _spec("sphere", choices=KINDS,
                      doc="the built-in surface gmsh meshes (its geometry keys below; its named points: docs/scenes.md "
                          "\"Kinds and their named points\"); ignored with mesh.file")
    file: str = _spec("", doc="a surface mesh file instead of a built-in kind (relative to the scene file's "
                              "folder; --set: to the working directory): see docs/scenes.md \"Mesh files\"")
    size: float = _spec(0.15, lo=0.0, lo_open=True, unit="L",
                        doc="target edge length of the triangles (gmsh); the kind's area must give 16 to 3·10⁶ "
                            "triangles")
    order: int = _spec(2, lo=1, hi=2, doc="geometry order of the cells: 2 = curved (P2) cells on the exact "
                                          "surface, 1 = flat triangles")
    R: float | None = _length("radius: sphere (default 1), cylinder (1), roof (25), hemisphere (10)")
    L: float | None = _length("cube side (default 1)")
    a: float | None = _length("ellipsoid semi-axis along x (default 1); prism: side of the triangle (1)")
    b: float | None = _length("ellipsoid semi-axis along y (default 1); strip: width (1)")
    c: float | None = _length("ellipsoid semi-axis along z (default 0.7)")
    length: float | None = _length("prism length along z (default 1); cylinder (10), roof (50), strip (12)")
    rounding: float | None = _spec(None, lo=0.0, unit="L",
                                   doc="cube, prism: fillet radius of the edges and vertices (default 0: sharp; "
                                       "below L/2, resp. min(a/(2√3), length/2))")
    angle: float | None = _spec(None, lo=0.0, lo_open=True, unit="degrees",
                                doc="roof: half opening angle of the cylindrical patch (default 40, below 180)")
    hole: float | None = _spec(None, lo=0.0, lo_open=True, unit="degrees",
                               doc="hemisphere: polar angle of the hole at the top (default 18, below 90)")
    quarter: int | None = _spec(None, lo=0, hi=1, int=True,
                                doc="hemisphere: 1 keeps the quarter x ≥ 0, y ≥ 0 (default 0: the whole)")
    Ri: float | None = _length("annulus: inner radius (default 6)")
    Ro: float | None = _length("annulus: outer radius (default 10)")
    points: Any = field(default=None, metadata={
        "any": True, "type": "table of [x, y, z]", "unit": "L",
        "doc": "named points of a mesh file, e.g. {origin = [0.0, 0.0, 1.0]} (each moved to the nearest mesh node, "
               "within one cell), for chemistry.origin = \"origin\"; only with mesh.file"})

    def geometry(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in GEOMETRY_KEYS if getattr(self, k) is not None}

    def validate(self) -> None:
        if self.points is not None:
            if not self.file:
                raise InputError("mesh.points: named points are for a mesh file (mesh.file); a built-in kind has its own")
            if not isinstance(self.points, dict) or not all(
                    NAME_RE.fullmatch(str(k)) and isinstance(v, list) and len(v) == 3
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
                    for k, v in self.points.items()):
                raise InputError(f"mesh.points: expected a table of named [x, y, z] points (e.g. "
                                 f"{{origin = [0.0, 0.0, 1.0]}}), got {self.points!r}")
        if self.file:
            return  # the file is checked where it is read (geometry.meshes.check_msh)
        try:  # the kind's parameters together: rounding against L, the triangle count of size, ...
            check_params(self.kind, self.size, self.order, self.geometry())
        except ValueError as e:  # "size=1e+300 is too large ...; need ..." or "R=..."
            raise InputError(f"mesh.{e}") from None


@dataclass
class ChemistrySection(Section):
    _name = "chemistry"
    model: str = _spec("telegraph", choices=("telegraph", "fhn"),
                       doc="telegraph: the damped wave c_tt + α c_t = γ² Δc; fhn: FitzHugh–Nagumo "
                           "c_t = γ² Δc + c (1 − c)(c − ν) − w, w_t = ε (c − κ w) (docs/model.md §1.4)")
    scheme: str = _spec("", choices=("",) + schemes.all_names(),
                        doc="time stepping; \"\" = the model's default (telegraph: cn, fhn: imex). telegraph: cn "
                            "(Crank–Nicolson), bdf2, beuler, leapfrog (explicit, lumped P1 mass, degree 1, rigid or "
                            "insensitive runs); fhn: imex (BDF2, explicit cubic reaction), cn, bdf2, beuler")
    degree: int = _spec(2, lo=1, hi=2, doc="Lagrange degree of c (and v or w)")
    gamma: float = _spec(1.0, lo=0.0, lo_open=True, unit="L/T",
                         doc="γ: the wave speed (telegraph); for fhn γ² is the diffusivity (unit L²/T)")
    alpha: float = _spec(0.001, lo=0.0, unit="1/T", doc="α: telegraph damping (0: undamped)")
    nu: float = _spec(-0.01, lo=-1.0, hi=1.0, unit="c",
                      doc="ν: fhn excitation threshold of the cubic c (1 − c)(c − ν) (ν < 0: the rest state is "
                          "unstable, the origin fires again and again)")
    kappa: float = _spec(1e-4, lo=0.0, doc="κ: fhn recovery coupling, w_t = ε (c − κ w)")
    eps: float = _spec(0.005, lo=0.0, unit="1/T", doc="ε: fhn recovery rate")
    origin: Any = field(default="pole", metadata={
        "any": True, "type": "string or [x, y, z]", "unit": "L",
        "doc": "the centre p₀ of the initial pulse: a named point of the mesh (docs/scenes.md \"Kinds and their named points\"; "
               "mesh.points for a file) or a point [x, y, z] on the surface (within one cell)"})
    sigma: float = _spec(0.15, lo=0.0, lo_open=True, unit="L",
                         doc="σ: width of the initial Gaussian c = C₀ exp(−s²/(2σ²)), s the distance to the origin")
    C0: float = _spec(1.0, lo=0.0, lo_open=True, hi=1e6, unit="c",  # beyond: the state can overflow
                      doc="C₀: amplitude of the initial pulse (telegraph: with the rate chemistry.initial_rate; "
                          "fhn: w = 0)")
    initial_rate: str = _spec("outgoing", choices=INITIAL_RATES,
                              doc="telegraph: the initial rate c_t(x, 0). outgoing = −γ ∂_s c = γ (s/σ²) c (one ring "
                                  "moving out, c ≥ 0); literal = C₀ s exp(−s²/(2σ²)), the paper's text as written "
                                  "(no γ/σ²: 1/(γ/σ²) of outgoing, 1/25 at σ = 0.2); rest = 0 (c splits into an "
                                  "outgoing and an incoming ring)")
    distance: str = _spec("auto", choices=("auto", "polar", "geodesic", "euclidean"),
                          doc="the distance s to the origin of the initial pulse and of the arrival reference d/γ: "
                              "polar = great circle (sphere), geodesic = exact by unfolding (sphere, sharp cube and "
                              "prism), euclidean = the chord |x − p₀|; auto = polar on a sphere, geodesic on a sharp "
                              "cube or prism, else euclidean (mesh files too)")
    threshold: float = _spec(0.05, lo=0.0, lo_open=True, unit="× C₀",
                             doc="arrival level: a node's first arrival (arrival.xdmf) is when c first rises through "
                                 "threshold × C₀; on the ground also the level whose crossings at the origin count "
                                 "the pulses (locomotion.csv)")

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
    Y: float = _spec(1.0, lo=0.0, lo_open=True, hi=1e12, unit="Y",  # SI moduli fit; beyond, the energy can overflow
                     doc="Young's modulus (its unit is the stress unit; only ratios to it matter: μ_V, viscosity, "
                         "ground.rho·g)")
    h: float = _spec(0.05, lo=0.0, lo_open=True, unit="L",
                     doc="shell thickness (bending stiffness D = Y h³/(12 (1 − ν²))); at most 0.5 × the surface's "
                         "smallest length")
    nu: float = _spec(0.33, lo=-0.99, hi=0.49, doc="ν: Poisson ratio")
    A_C: float = _spec(0.0, lo=-10.0, hi=10.0, unit="1/c",
                       doc="A_C: contraction of the rest metric, ā(c) = exp(−A_C c) ā₀ (docs/model.md §1.2)")
    A_I: float = _spec(0.0, lo=-100.0, hi=100.0, unit="1/c",
                       doc="A_I: change of the rest curvature, b̄(c) = (1 − A_I c) b̄₀ (A_I c > 1 inverts it)")
    mu_V: float = _spec(0.0, lo=0.0, unit="Y h/ℓ⁴",
                        doc="μ_V: volume penalty μ_V (V − V̄)² of a closed shell (0: no volume term)")
    degree: int = _spec(2, lo=1, hi=2, doc="Lagrange degree of the displacement u")
    beta: float = _spec(20.0, lo=1.0, hi=1000.0,
                        doc="β: C0 interior-penalty weight of the hinge term β D/(2 h_E) ∫ (θ − θ̄)² on interior "
                            "edges (the results hardly depend on it: docs/notes-shell.md, \"CIP penalty β\")")
    quadrature_degree: int = _spec(4, lo=2, hi=8, doc="quadrature degree of the shell's energy integrals")
    viscosity: float = _spec(0.0, lo=0.0, unit="Y h/ℓ²",
                             doc="η/Δt of the viscous increment η/(2Δt) ‖u − uⁿ‖²: each shell solve one overdamped "
                                 "step (0: static equilibrium every step); > 0 needed on the ground and with "
                                 "pins = \"none\"")
    pins: str = _spec("auto", choices=("auto", "none"),
                      doc="auto: statically determinate pins against the rigid motions of a closed shell (3 + 2 + 1 "
                          "dofs: pole, opposite pole, one equator vertex); none: free (needs viscosity > 0)")
    perturbation: float = _spec(0.0, lo=0.0, hi=0.1, unit="ℓ",
                                doc="amplitude of a smooth normal bump field added to u at the start (symmetry "
                                    "breaking, e.g. buckling)")


@dataclass
class CouplingSection(Section):
    _name = "coupling"
    mode: str = _spec("sensitive", choices=("sensitive", "insensitive"),
                      doc="sensitive: the wave sees the deformed surface's metric; insensitive: the reference "
                          "one (the shell still deforms)")
    splitting: str = _spec("strang", choices=("strang", "lie"),
                           doc="strang: the shell at the step's midpoint concentration (2nd order); lie: at cⁿ "
                               "(1st order)")
    refresh_its: int = _spec(8, lo=1, hi=100,
                             doc="the shell's Jacobian (kept LU) is refreshed after a solve that took more "
                                 "iterations than this; also a chord attempt's iteration budget")
    ground_chord_its: int = _spec(8, lo=1, hi=100, doc="split ground: a chord's iteration budget before \"ground\" "
                                  "iterations take over (a count, not a timing: runs repeat)")
    max_cuts: int = _spec(4, lo=0, hi=12,
                          doc="a step whose shell or chemistry solve fails is cut in halves, down to Δt/2^max_cuts, "
                              "before the run stops")
    relax_steps: int = _spec(200, lo=0, hi=10000,
                             doc="overdamped pseudo-steps a failed shell solve may relax by at the frozen "
                                 "chemistry (0: none)")
    shell_rtol: float = _spec(1e-3, lo=0.0, lo_open=True, hi=0.1, unit="× ‖F₀‖",
                              doc="a shell solve stops at ‖F‖ < shell_rtol ‖F₀‖, F₀ the imbalance the step's change "
                                  "of c leaves after the predictor")
    start_steps: int = _spec(4, lo=1, hi=100,
                             doc="continuation steps of the initial equilibrium: the activation by the initial c (on "
                                 "the ground also the weight) is ramped up in this many shell solves; at a limit "
                                 "point overdamped steps take it the rest of the way")
    shell_every: int = _spec(1, lo=1, hi=64,
                             doc="multirate: the shell is solved at every k-th chemistry step; in between the "
                                 "chemistry sees u extrapolated linearly in time from the last two solves "
                                 "(summary.json \"shell\" multirate_defect_max: how far each solve landed from "
                                 "that extrapolation, in ℓ); 1: every step")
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
    normal: Any = field(default_factory=lambda: [0.0, 0.0, 1.0], metadata={
        "any": True, "type": "[x, y, z]", "doc": "the ground's upward normal n (gravity pulls along −n)"})
    height: Any = field(default="auto", metadata={
        "any": True, "type": "\"auto\" or number", "unit": "L",
        "doc": "the plane n·x = height; auto: touching the undeformed shell from below"})
    rho: float = _spec(0.01, lo=0.0, lo_open=True, unit="Y T²/L",
                       doc="ρ: mass per reference area; the weight per area ρ g is a pressure (in the unit of Y)")
    g: float = _spec(0.5, lo=0.0, lo_open=True, unit="L/T²", doc="gravitational acceleration")
    # above 1e6 the softplus width h/(4 stiffness) is a kink that Newton crawls through; 1e6
    # already sinks a plate by only 1e-6 h (docs/notes-runs.md)
    stiffness: float = _spec(1e3, lo=1.0, hi=1e6, unit="ρ g/h",
                             doc="contact penalty k_N = stiffness ρg/h of the smoothed normal contact (a flat plate "
                                 "sinks by ≈ h/stiffness)")
    friction: float = _spec(1.0, lo=0.0, hi=10.0, doc="μ_f: Coulomb friction coefficient (locomotion needs it)")
    slip: float = _spec(1e-4, lo=1e-8, hi=1.0, unit="h", doc="ε/h: the friction's slip regularisation")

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
    dt: float = _spec(0.01, lo=0.0, lo_open=True, unit="T", doc="Δt: the time step (at most 10⁷ steps)")
    t_end: float = _spec(1.0, lo=0.0, lo_open=True, unit="T",
                         doc="the end time (used when crossings = 0; --set time.t_end on a crossings scene needs "
                             "--set time.crossings=0 with it)")
    crossings: float = _spec(0.0, lo=0.0, unit="d_max/γ",
                             doc="if > 0: t_end = crossings × (largest distance from the origin)/γ")
    checkpoint_every: int = _spec(0, lo=0, doc="a checkpoint every this many steps (0: only at the end and on a "
                                               "stop); `shellwave run --resume DIR` continues from the last")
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
    every: int = _spec(10, lo=1, doc="fields and shape output every this many steps (and at the last)")
    fields: list = field(default_factory=lambda: ["c"], metadata={
        "type": "list of strings", "choices": None,
        "doc": "the fields written: c; v = c_t (telegraph) or w (fhn); u the displacement (with [shell]); p the "
               "contact pressure (with [ground])"})
    xdmf: bool = _spec(True, doc="write fields.xdmf/.h5 (the fields at output steps, for ParaView); false: no "
                                 "field files (arrival.xdmf, the csv files and summary.json are still written)")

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
    if not isinstance(data, dict):
        raise InputError(f"scene: must be a table of sections, got {type(data).__name__}")
    for key in data:
        if key not in TOP_KEYS:
            raise InputError(f"{_shown(key)}: unknown scene section; allowed: {', '.join(sorted(TOP_KEYS))}")
    _refuse_nonfinite(data, "")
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
    name = check_name(data.get("name", "scene"))
    shell = ShellSection.from_dict(data["shell"]) if has_shell else None
    tsec = TimeSection.from_dict(data.get("time", {}))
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
    if coupling is not None and coupling.shell_every > 1 and tsec.adaptive:
        raise InputError("coupling.shell_every: multirate steps (> 1) and time.adaptive exclude each other; "
                         "set one of them")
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
            raise InputError(f"--set: {item!r} is not of the form section.key=value")
        path, raw = item.split("=", 1)
        parts = path.strip().split(".")
        if len(parts) != 2 or not all(parts):
            raise InputError(f"--set: {path!r} must be section.key (e.g. time.dt)")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        data.setdefault(parts[0], {})
        if not isinstance(data[parts[0]], dict):
            raise InputError(f"--set: {parts[0]!r} is not a section")
        data[parts[0]][parts[1]] = value
    keys = {item.split("=", 1)[0].strip() for item in overrides}
    if "time.t_end" in keys and "time.crossings" not in keys and data.get("time", {}).get("crossings", 0.0):
        # the crossings rule would silently win over the value the user just typed
        raise InputError(f"time.t_end: the scene ends after time.crossings = {data['time']['crossings']}; "
                         "add --set time.crossings=0 to end at time.t_end, or set time.crossings")
    return data


def scenes_dir() -> Path:
    """The folder of the built-in scene files: the top-level ``scenes/`` of a source checkout,
    which the package links as ``shellwave/scenes`` (and a wheel carries as package data)."""
    here = Path(__file__).resolve().parent.parent  # the shellwave package (a checkout's link resolved)
    for d in (here / "scenes", here.parent / "scenes"):
        if d.is_dir() and any(d.glob("*.toml")):
            return d
    raise FileNotFoundError(f"the built-in scene files are missing (looked in {here / 'scenes'})")


class Catalogue(Mapping):
    """The built-in scenes: name -> the table of ``scenes/NAME.toml`` (read on first use, a
    fresh copy each time). Iterates in name order."""

    def __init__(self):
        self._data: dict[str, dict] | None = None

    def _load(self) -> dict[str, dict]:
        if self._data is None:
            data = {}
            for f in sorted(scenes_dir().glob("*.toml"), key=lambda f: f.stem):
                d = tomllib.loads(f.read_text(encoding="utf-8"))
                if d.get("name") != f.stem:  # tests/test_scene_files.py holds every file to it
                    raise RuntimeError(f"built-in scene {f}: name = {d.get('name')!r}, not the file's stem")
                data[f.stem] = d
            self._data = data
        return self._data

    def __getitem__(self, name: str) -> dict:
        return copy.deepcopy(self._load()[name])

    def __iter__(self):
        return iter(self._load())

    def __len__(self) -> int:
        return len(self._load())

    def __contains__(self, name) -> bool:
        return name in self._load()

    def path(self, name: str) -> Path:
        """The scene's file (``shellwave scenes --show NAME`` prints it)."""
        if name not in self:
            raise InputError(f"scene: {name!r} is not a built-in scene; allowed: {', '.join(self)}")
        return scenes_dir() / f"{name}.toml"


BUILTIN = Catalogue()

DEFAULT_SCENE = "starfish"


def load(name_or_path: str | None, overrides: list[str] | None = None) -> Scene:
    """A built-in scene by name or a TOML file by path, with ``--set`` overrides."""
    name_or_path = name_or_path or DEFAULT_SCENE
    if name_or_path in BUILTIN:
        data = BUILTIN[name_or_path]
    else:
        data = read_scene_file(name_or_path)
    return from_dict(apply_overrides(data, overrides or []))


def read_scene_file(name_or_path: str) -> dict:
    """A scene file's table; its name defaults to the file's stem (made a valid name), a
    relative ``mesh.file`` in it is relative to the file's folder."""
    p = Path(name_or_path)
    if not p.is_file():
        raise InputError(f"scene: {str(name_or_path)!r} is neither a built-in scene ({', '.join(BUILTIN)}) nor a file")
    try:
        text = p.read_bytes().decode("utf-8")
        data = tomllib.loads(text)
    except OSError as e:
        raise InputError(f"scene: {str(p)!r}: cannot read it ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise InputError(f"scene: {str(p)!r} is not a UTF-8 text file (byte {e.start}: {e.object[e.start:e.start + 1]!r}); "
                         "a scene is a TOML file") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"scene: {str(p)!r}: invalid TOML ({_one_line(str(e))})") from None
    if "name" not in data:
        stem = re.sub(r"[^A-Za-z0-9._-]+", "-", p.stem).lstrip(".")[:NAME_MAX]
        data["name"] = stem if NAME_RE.fullmatch(stem) else "scene"
    mesh = data.get("mesh")
    if isinstance(mesh, dict) and isinstance(mesh.get("file"), str) and mesh["file"] \
            and not Path(mesh["file"]).is_absolute():
        mesh["file"] = str(p.parent / mesh["file"])
    return data


def _one_line(text: str) -> str:
    return " ".join(text.split())
