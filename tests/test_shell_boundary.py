"""Koiter shell boundary terms at rest (issue 29): the weak rotation terms of clamped and
symmetry edges must leave the undeformed shell, and any stress-free state, at rest.

On curved P2 meshes the discrete surface meets a symmetry plane slightly off 90°, so the
mirror hinge θ = -2(N·e)(e·Fμ) has a rest value θ̄ ≠ 0 that must be subtracted (as the
interior hinges do), times the chemical factor fb of b̄ when the activation is on.

Scale: the residual (energy) of a small physical load, a uniform 0.1 % stretch u = 1e-3 X
with the activation off. Round-off of the rest residual is ~2e-16 of it; the unsubtracted θ̄
left 7e-4 (hemisphere) and 3e-3 (octant) (docs/notes-shell.md). (The benchmarks' point loads
are no scale for round-off: P = 1 strains the E = 3e6, t = 3 cylinder by ~1e-7, and its rest
round-off is 2.5e-9 of the octant's load P/4.)

No Dirichlet conditions: the whole residual vector counts, boundary dofs included. Serial
only (nothing here depends on the distribution); four compiled variants, two of them slow.
"""

import math

import pytest
from dolfinx import fem

import shellwave  # noqa: F401  (MPI before PETSc)
from shellwave.geometry import meshes
from shellwave.physics.koiter import Activation, Material
from shellwave.solvers.shell import KoiterShell, ShellOptions

EX, EY, EZ = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
# geometry, mesh size, material, symmetry edges (plane normals), clamped edge
GEOMETRIES = {
    "quarter-hemisphere": dict(kind="hemisphere", size=0.7, geom=dict(R=10.0, hole=18.0, quarter=1),
                               mat=Material(Y=6.825e7, h=0.04, nu=0.3), sym={"sym_x": EX, "sym_y": EY},
                               clamped="hole"),
    "cylinder-octant": dict(kind="cylinder", size=60.0, geom=dict(R=300.0, length=600.0, octant=1),
                            mat=Material(Y=3e6, h=3.0, nu=0.3), sym={"sym_x": EX, "sym_y": EY, "mid": EZ},
                            clamped="bottom"),
}
TOL = 1e-10  # relative to the 0.1 % stretch's residual and energy
STRETCH = 1e-3


@pytest.fixture(scope="module")
def shells():
    cache = {}

    def get(name, chemistry):
        if (name, chemistry) not in cache:
            g = GEOMETRIES[name]
            surf = meshes.build(g["kind"], size=g["size"], **g["geom"])
            ft, E = surf.facet_tags, surf.edges
            act = None
            if chemistry:  # c = 0: the activation's factors are built but equal 1 at rest
                c = fem.Function(fem.functionspace(surf.mesh, ("Lagrange", 1)), name="c")
                act = Activation(c=c, A_C=0.2, A_I=0.3)
            sh = KoiterShell(surf.mesh, g["mat"], activation=act, options=ShellOptions(prefix="rest_"),
                             symmetry=[(ft, E[n], e) for n, e in g["sym"].items()],
                             clamped=[(ft, E[g["clamped"]])])
            assert not sh.bcs
            sh.u.interpolate(lambda x: STRETCH * x)
            sh.scale = (abs(sh.energy_value()), sh.residual_norm())  # c = 0: activation inactive
            sh.u.x.array[:] = 0.0
            cache[name, chemistry] = sh
        return cache[name, chemistry]
    return get


def _relative(sh):
    """|E(u)| and ‖R(u)‖ relative to those of the 0.1 % stretch."""
    return abs(sh.energy_value()) / sh.scale[0], sh.residual_norm() / sh.scale[1]


# the plain variants (no activation: θ̄ without the factor fb) are two more compiled shells,
# 55 s of make test: make test-full runs them
@pytest.mark.parametrize("chemistry", [pytest.param(False, marks=pytest.mark.slow), True], ids=["plain", "activation-c0"])
@pytest.mark.parametrize("name", list(GEOMETRIES))
def test_boundary_terms_at_rest(shells, name, chemistry):
    """u = 0 on a curved P2 mesh with clamped and symmetry edges: zero energy and residual."""
    g = GEOMETRIES[name]
    sh = shells(name, chemistry)
    assert sum(t.startswith("symmetry edge") for t in sh.terms) == len(g["sym"])
    assert any(t.startswith("clamped edge") for t in sh.terms)
    sh.u.x.array[:] = 0.0
    e, r = _relative(sh)
    print(name, chemistry, "energy rel.", e, "residual rel.", r)
    assert e < TOL and r < TOL, (e, r)


@pytest.mark.parametrize("name", list(GEOMETRIES))
def test_scaled_stress_free_state(shells, name):
    """Uniform c = 1 with A_I c = 1 - exp(-A_C c/2): the rest state is the surface scaled by
    s = exp(-A_C c/2) (ā = s²ā₀, b̄ = s b̄₀; every hinge and mirror hinge angle times s), so
    u = (s - 1)X has zero energy and residual. Fails if a boundary θ̄ misses the factor fb."""
    sh = shells(name, True)
    A = 0.2
    s = math.exp(-A / 2)
    sh.act.c.x.array[:] = 1.0
    sh.A_C.value, sh.A_I.value = A, 1.0 - s
    try:
        sh.u.interpolate(lambda x: (s - 1.0) * x)
        e, r = _relative(sh)
        # the same u with the activation off is strained: the check has something to detect
        sh.A_C.value, sh.A_I.value = 0.0, 0.0
        e_off, r_off = _relative(sh)
    finally:
        sh.act.c.x.array[:] = 0.0
        sh.A_C.value, sh.A_I.value = 0.2, 0.3
        sh.u.x.array[:] = 0.0
    print(name, "energy rel.", e, "residual rel.", r, "(activation off:", e_off, r_off, ")")
    assert e < TOL and r < TOL, (e, r)
    assert e_off > 1.0 and r_off > 1.0
