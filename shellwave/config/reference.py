"""docs/scenes.md, the reference of every scene key, generated from the schema of
``shellwave.config.scenes`` (types, defaults, ranges, choices and the ``doc=``/``unit=`` of each
entry): ``shellwave scenes --doc > docs/scenes.md`` or ``python -m shellwave.config.reference``.
tests/test_scene_files.py fails when docs/scenes.md is not what this writes."""

from __future__ import annotations

import json
from dataclasses import MISSING, fields

from shellwave.config import scenes
from shellwave.config.geometry import DEFAULTS, KINDS, LENGTH_MAX, LENGTH_MIN, POINT_NAMES

SECTION_DOCS = {
    "mesh": "The surface: a built-in kind that gmsh meshes, or a mesh file.",
    "chemistry": "The reaction–diffusion model on the surface, its initial pulse and the arrival record "
                 "(docs/model.md §1.4).",
    "shell": "An active Koiter shell (docs/model.md §1.1–1.3). Without this section the surface is rigid and no "
             "shell is built; with it the scene runs the coupled driver.",
    "coupling": "The chemo-mechanical operator splitting and the shell solver's rules (docs/model.md §1.5); "
                "only with [shell].",
    "ground": "A flat rigid ground under gravity with contact and friction (docs/model.md §1.6); only with "
              "[shell] (pins = \"none\", viscosity > 0).",
    "time": "Time stepping, end time and checkpoints.",
    "output": "What the run writes into its folder besides summary.json, diagnostics.csv and arrival.xdmf.",
}

UNITS = """\
## Units

The model has no units of its own: give every length in one unit **L** (the mesh's: sphere radius,
cube side, mesh file coordinates) and every time in one unit **T** (γ is in L/T, FitzHugh–Nagumo's
reaction sets T = 1). Column *unit*:

| unit | meaning |
|---|---|
| L, T | the scene's length and time unit |
| ℓ | the scene's length scale: sphere `R`, cube `L`, prism `a`, else `mesh.R`/`L`/`a` if given, else 1 |
| Y h/ℓ⁴, Y h/ℓ² | multiples of the shell's Young's modulus × thickness over a power of ℓ, so the paper's table values go in as they are (μ_V = 24 for the oocytes) |
| Y | the stress unit of Young's modulus (only ratios to it matter) |
| c | the concentration's unit (C₀ = 1 in every built-in scene); 1/c: per unit of c |
| × C₀, × ‖F₀‖, ρ g/h, h | multiples of the quantity named |
| d_max/γ | one crossing: the largest distance from the origin over γ |
"""

MESH_FILES = """\
## Mesh files

`mesh.file` reads a triangle surface mesh instead of meshing a built-in kind; a relative path in a
scene file is relative to the scene file's folder (`--set mesh.file=...`: to the working directory).
`mesh.size`, `mesh.order` and the geometry keys do not apply (the file's cells are used as they
are); set `mesh.R`, `L` or `a` to give the scene its length ℓ (the unit of `shell.mu_V`,
`shell.viscosity`), else ℓ = 1.

- **`shellwave mesh KIND ... -o meshes/NAME.msh`** writes a gmsh mesh of a built-in kind with a
  `.json` sidecar (its kind, parameters, named points and edges); such a file is read as the kind
  (exact distances, named points), the sidecar checked against the mesh.
- **A plain gmsh `.msh`** (no sidecar): 3-node or 6-node (curved) triangles. Physical *points* become
  named points (`chemistry.origin = "NAME"`), physical *curves* the boundary edges (facet tags).
- **Any triangle surface meshio reads**: `.vtk`, `.vtu`, `.obj`, `.stl`, `.ply`, ... (3- or 6-node
  triangles; other cells are refused, points and lines are ignored).
- **Named points** of a file: `mesh.points = {origin = [0.0, 0.0, 1.0]}` (each is moved to the
  nearest mesh node; it must lie within one cell of the surface), then `chemistry.origin = "origin"`;
  or `chemistry.origin = [x, y, z]` directly.
- **Orientation**: the triangles must make one orientable manifold surface (no edge in more than
  two triangles). Triangles that disagree with their neighbours are flipped so the surface is
  consistently oriented, and closed surfaces face outward (positive enclosed volume); the run's log
  says how many were flipped. A non-orientable surface (a Möbius strip) is refused in one line.
- The distance to the origin (initial pulse, arrival reference) of a file is the chord |x − p₀|
  (`chemistry.distance = "euclidean"`) unless it is a `shellwave mesh` sphere, cube or prism.
"""


def _type(f) -> str:
    md, d = f.metadata, f.default
    if md.get("type"):
        return md["type"]
    if isinstance(d, bool):
        return "bool"
    if md.get("int") or isinstance(d, int):
        return "integer"
    if isinstance(d, float) or (d is None and md.get("lo") is not None):
        return "number"
    if isinstance(d, str) or md.get("choices"):
        return "string"
    if d is MISSING and f.default_factory is not MISSING:
        return "list" if isinstance(f.default_factory(), list) else "table"
    return "—"


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, float) and v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5):
        return f"{v:g}"
    return repr(v)


def _default(section: str, f) -> str:
    d = f.default if f.default is not MISSING else f.default_factory()
    if d is None:
        if section == "mesh" and f.name in scenes.GEOMETRY_KEYS:
            return "the kind's"
        return "—"
    return f"`{_value(d)}`"


def _allowed(f) -> str:
    md = f.metadata
    if md.get("choices"):
        return ", ".join(f"`{_value(c)}`" for c in md["choices"])
    lo, hi = md.get("lo"), md.get("hi")
    if lo is None and hi is None:
        return ""
    left = "(" if md.get("lo_open") or lo is None else "["
    return f"{left}{_value(lo) if lo is not None else '−∞'}, {_value(hi) if hi is not None else '∞'}{')' if hi is None else ']'}"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def section_table(section: str) -> list[str]:
    cls = scenes.SECTIONS[section]
    rows = ["| key | type | default | unit | allowed | meaning |", "|---|---|---|---|---|---|"]
    for f in fields(cls):
        doc = f.metadata.get("doc", "")
        if not doc:
            raise ValueError(f"{section}.{f.name}: the schema entry has no doc= (docs/scenes.md documents every key)")
        rows.append(f"| `{f.name}` | {_type(f)} | {_cell(_default(section, f))} | {_cell(f.metadata.get('unit') or '—')} "
                    f"| {_cell(_allowed(f))} | {_cell(doc)} |")
    return rows


def markdown() -> str:
    out = ["# Scene keys", "",
           "<!-- generated by `shellwave scenes --doc > docs/scenes.md` from shellwave/config/scenes.py "
           "(the schema's doc= and unit=); tests/test_scene_files.py checks it is current: do not edit -->", "",
           "A scene is a TOML file: `name`, `description`, then the sections below. Every key is optional "
           "(the default applies); an unknown key, a wrong type or a value outside *allowed* stops the run "
           "before it starts, in one line naming `section.key`. `shellwave scenes` lists the built-in scenes "
           "(the files of `scenes/`), `shellwave scenes --show NAME > my.toml` copies one to start from; "
           "`shellwave run my.toml --set section.key=value` changes one key for one run (the value is TOML: "
           "`--set chemistry.origin=[0,0,1]`, bare words are strings).", "",
           "| key | type | meaning |", "|---|---|---|",
           "| `name` | string | names the output folder `results/<name>-NNN` (1 to 100 of `A-Z a-z 0-9 . _ -`, not "
           "starting with a dot; default: the file's name) |",
           "| `description` | string | one line that `shellwave scenes` shows |",
           "| `[petsc]` | table | PETSc options for the solvers, by prefix: `chem_` (the chemistry's TS, SNES, KSP, "
           "PC), `shell_` (the shell's SNES; only with [shell]); e.g. `chem_ts_type = \"beuler\"`; "
           "`shellwave run ... -- -chem_ts_type bdf` overrides them |", "",
           UNITS]
    for section in ("mesh", "chemistry", "shell", "coupling", "ground", "time", "output"):
        out += [f"## [{section}]", "", SECTION_DOCS[section], ""] + section_table(section) + [""]
    out += [f"Mesh lengths (`R`, `L`, `a`, `b`, `c`, `length`, `Ri`, `Ro`) must lie in {LENGTH_MIN:g} … "
            f"{LENGTH_MAX:g} (what gmsh meshes reliably).", ""]
    out += ["## Kinds and their named points", "",
            "The built-in kinds (`mesh.kind`), their geometry keys with defaults, and the named points "
            "`chemistry.origin` may name (positions: `shellwave/geometry/meshes.py`).", "",
            "| kind | geometry (defaults) | named points |", "|---|---|---|"]
    for kind in KINDS:
        geo = ", ".join(f"`{k}` = {_value(v)}" for k, v in DEFAULTS[kind].items() if k in scenes.GEOMETRY_KEYS)
        out.append(f"| `{kind}` | {geo} | {', '.join(f'`{p}`' for p in POINT_NAMES[kind])} |")
    out += ["", MESH_FILES, "## Built-in scenes", "",
            "The files of `scenes/` (`shellwave scenes --show NAME`):", "",
            "| scene | description |", "|---|---|"]
    for name, data in scenes.BUILTIN.items():
        mark = " (default)" if name == scenes.DEFAULT_SCENE else ""
        out.append(f"| `{name}`{mark} | {_cell(data.get('description', ''))} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    import sys
    sys.stdout.write(markdown())
