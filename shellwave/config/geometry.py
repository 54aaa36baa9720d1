"""The built-in surface kinds, their geometric parameters with defaults, and the checks of a
mesh request (kind, size, order, parameters) — pure Python, so a scene is validated before
gmsh or DOLFINx load. The geometry conventions are in ``shellwave.geometry.meshes``."""

from __future__ import annotations

import math

KINDS = ("sphere", "ellipsoid", "cube", "prism", "cylinder", "roof", "hemisphere", "strip",
         "annulus")
CLOSED_KINDS = ("sphere", "ellipsoid", "cube", "prism")

# Geometric parameters each kind accepts, with their defaults.
DEFAULTS: dict[str, dict[str, float]] = {
    "sphere": {"R": 1.0},
    "ellipsoid": {"a": 1.0, "b": 1.0, "c": 0.7},
    "cube": {"L": 1.0, "rounding": 0.0},
    "prism": {"a": 1.0, "length": 1.0, "rounding": 0.0},
    "cylinder": {"R": 1.0, "length": 10.0, "octant": 0},
    "roof": {"R": 25.0, "length": 50.0, "angle": 40.0},
    "hemisphere": {"R": 10.0, "hole": 18.0, "quarter": 0},
    "strip": {"length": 12.0, "b": 1.0},
    "annulus": {"Ri": 6.0, "Ro": 10.0},
}


# The named points of each kind (chemistry.origin = "NAME"; positions: geometry.meshes._named_points,
# tests/test_scene_files.py holds the two to each other); cylinder "top" is "load" with octant = 1,
# hemisphere "load_mx", "load_my" only without quarter
POINT_NAMES: dict[str, tuple[str, ...]] = {
    "sphere": ("pole", "south_pole", "equator"),
    "ellipsoid": ("pole", "south_pole", "equator", "equator_b"),
    "cube": ("face_centre", "edge_midpoint", "vertex"),
    "prism": ("face_centre", "triangle_centre", "edge_midpoint", "side_edge_midpoint", "vertex"),
    "cylinder": ("bottom", "top"),
    "roof": ("midside", "crown"),
    "hemisphere": ("load_x", "load_y", "load_mx", "load_my"),
    "strip": ("tip", "tip_left", "tip_right"),
    "annulus": ("tip_inner", "tip_outer"),
}


def smallest_length(kind: str, geometry: dict[str, float]) -> float:
    """The surface's smallest length (radius, side, width), ``geometry`` over the kind's defaults:
    the scale a shell's thickness must be small against."""
    g = {**DEFAULTS[kind], **geometry}
    if kind == "ellipsoid":
        return min(g["a"], g["b"], g["c"])
    if kind == "prism":
        return min(g["a"], g["length"])
    if kind == "strip":
        return min(g["b"], g["length"])
    if kind == "annulus":
        return g["Ro"] - g["Ri"]
    return g["L"] if kind == "cube" else g["R"]



# --------------------------------------------------------------------------- arguments


def check_params(kind: str, size: float, order: int, geometry: dict) -> dict[str, float]:
    """Validate on every rank (no collective needed) and return the full parameter set."""
    if kind not in KINDS:
        raise ValueError(f"kind={kind!r} is unknown: allowed kinds are {', '.join(KINDS)}")
    try:
        ok = math.isfinite(float(size)) and float(size) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"size={size!r} is invalid: need a finite mesh size > 0")
    if isinstance(order, bool) or order not in (1, 2):
        raise ValueError(f"order={order!r} is invalid: allowed geometry orders are 1 and 2")
    defaults = DEFAULTS[kind]
    unknown = sorted(set(geometry) - set(defaults))
    if unknown:
        raise ValueError(
            f"{', '.join(unknown)} not a parameter of {kind}: allowed are {', '.join(defaults)}"
        )
    try:
        p = {k: float(geometry.get(k, v)) for k, v in defaults.items()}
    except (TypeError, ValueError):
        bad = next(k for k in defaults if not isinstance(geometry.get(k, 0.0), (int, float)))
        raise ValueError(f"{bad}={geometry[bad]!r} is invalid for {kind}: need a number") from None
    for k, v in p.items():
        if k in ("rounding", "quarter", "octant"):
            continue
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{k}={v!r} is invalid for {kind}: need a finite value > 0")
        if k in LENGTHS and not LENGTH_MIN <= v <= LENGTH_MAX:
            raise ValueError(f"{k}={v!r} is invalid for {kind}: need {LENGTH_MIN:g} <= {k} <= {LENGTH_MAX:g} "
                             "(the lengths gmsh meshes reliably)")
        if k in LENGTHS and kind == "ellipsoid" and int(order) == 2 and v < ELLIPSOID_P2_MIN:
            raise ValueError(f"{k}={v!r} is invalid for an order-2 ellipsoid: need {k} >= {ELLIPSOID_P2_MIN:g} "
                             "(gmsh's curved cells of a smaller one are off the surface); or use order 1")
    if kind == "roof" and not p["angle"] < 180:
        raise ValueError(f"angle={p['angle']!r} is invalid for roof: "
                         "need 0 < angle < 180 (degrees)")
    if kind == "hemisphere":
        if not p["hole"] < 90:
            raise ValueError(f"hole={p['hole']!r} is invalid for hemisphere: "
                             "need 0 < hole < 90 (degrees)")
        if p["quarter"] not in (0.0, 1.0):
            raise ValueError(f"quarter={geometry['quarter']!r} is invalid for hemisphere: "
                             "need 0 (full) or 1 (x >= 0, y >= 0)")
        p["quarter"] = int(p["quarter"])
    if kind == "cylinder":
        if p["octant"] not in (0.0, 1.0):
            raise ValueError(f"octant={geometry['octant']!r} is invalid for cylinder: "
                             "need 0 (full) or 1 (x >= 0, y >= 0, z <= length/2)")
        p["octant"] = int(p["octant"])
    if kind == "annulus" and not p["Ri"] < p["Ro"]:
        raise ValueError(f"Ri={p['Ri']!r} is invalid for annulus: need 0 < Ri < Ro = {p['Ro']:g}")
    if "rounding" in p:
        r = p["rounding"]
        if kind == "cube":
            limit, what = p["L"] / 2, f"L/2 = {p['L'] / 2:g}"
        else:
            # Vertical edges (60 deg) eat the triangle from its inradius a/(2 sqrt 3);
            # the horizontal edges eat length/2 from each end.
            limit = min(p["a"] / (2 * math.sqrt(3)), p["length"] / 2)
            what = f"min(a/(2*sqrt(3)), length/2) = {limit:g}"
        if not (math.isfinite(r) and 0 <= r < limit):
            raise ValueError(f"rounding={r!r} is invalid for {kind}: need 0 <= rounding < {what}")
    lo, hi = size_range(kind, p)
    h = float(size)
    if not lo <= h <= hi:
        # equilateral triangles of side size (for a tiny h, h * h underflows to 0)
        cells = area(kind, p) / (0.433 * h * h) if h > 1e-150 else math.inf
        what = (f"too small for this {kind}: about {cells:.2g} triangles (at most {MAX_TRIANGLES:.0e})" if h < lo
                else f"too large for this {kind}: about {cells:.2g} triangles (at least {MIN_TRIANGLES})")
        raise ValueError(f"size={size!r} is {what}; need {lo:.3g} <= size <= {hi:.3g}")
    p["size"] = float(size)
    p["order"] = int(order)  # int so it can be used as a degree directly
    return p


def size_range(kind: str, p: dict[str, float]) -> tuple[float, float]:
    """The mesh sizes that give MIN_TRIANGLES to MAX_TRIANGLES triangles on the surface ``p``
    (all of the kind's parameters, lengths within LENGTH_MIN…LENGTH_MAX)."""
    a = area(kind, p)
    return math.sqrt(a / (0.433 * MAX_TRIANGLES)), math.sqrt(a / (0.433 * MIN_TRIANGLES))


# a typo'd size (1e-5 for 1e-2) would otherwise make gmsh run out of the machine's memory
MAX_TRIANGLES = 3e6
# below this gmsh still meshes (each face or patch with a few triangles), but no field or
# profile on it means anything, and the meridian bins of the shape output come out empty
MIN_TRIANGLES = 16
# the geometric parameters that are lengths, and the range in which gmsh/OpenCASCADE meshes every
# kind at both orders (what fails outside it: docs/notes-runs.md, "Mesh lengths")
LENGTHS = ("R", "L", "a", "b", "c", "length", "Ri", "Ro")
LENGTH_MIN, LENGTH_MAX = 1e-4, 1e5
# below it the P2 nodes of gmsh's (dilated OCC) ellipsoid lie off the surface (docs/notes-runs.md)
ELLIPSOID_P2_MIN = 1e-2


def area(kind: str, p: dict[str, float]) -> float:
    """The surface's area (exact but for the ellipsoid's, ≤ 1.1 % off): the estimate of its
    triangle count, and what a mesh file's sidecar is checked against."""
    if kind == "sphere":
        return 4 * math.pi * p["R"] ** 2
    if kind == "ellipsoid":  # Knud Thomsen's formula (≤ 1.1 % off)
        a, b, c, q = p["a"], p["b"], p["c"], 1.6075
        return 4 * math.pi * (((a * b) ** q + (a * c) ** q + (b * c) ** q) / 3) ** (1 / q)
    # cube, prism: Steiner's formula, the rounded body being the inner polyhedron offset by r
    r = p.get("rounding", 0.0)
    if kind == "cube":
        s = p["L"] - 2 * r
        return 6 * s ** 2 + 6 * math.pi * s * r + 4 * math.pi * r ** 2
    if kind == "prism":
        a, ln = p["a"] - 2 * math.sqrt(3) * r, p["length"] - 2 * r
        return math.sqrt(3) / 2 * a ** 2 + 3 * a * ln + 2 * (math.pi * ln + 1.5 * math.pi * a) * r + 4 * math.pi * r ** 2
    if kind == "cylinder":
        return 2 * math.pi * p["R"] * p["length"] / (8 if p["octant"] else 1)
    if kind == "roof":  # |phi| <= angle
        return 2 * math.radians(p["angle"]) * p["R"] * p["length"]
    if kind == "hemisphere":  # polar angle in [hole, 90 deg]
        return 2 * math.pi * p["R"] ** 2 * math.cos(math.radians(p["hole"])) / (4 if p.get("quarter") else 1)
    if kind == "strip":
        return p["length"] * p["b"]
    return math.pi * (p["Ro"] ** 2 - p["Ri"] ** 2)  # annulus
