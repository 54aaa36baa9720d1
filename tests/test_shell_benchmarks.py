"""Koiter shell benchmarks (shellwave.verify.benchmarks): the roof's "test" level in make test,
the other "test" levels and the "full" levels slow (make test-full).

First run of this file compiles five form variants (strip, roof, quarter hemisphere, cylinder octant,
annulus; 2-4 min each cold on 2 cores); later runs load them from the FFCx cache.
"""

import pytest
from mpi4py import MPI

import shellwave  # noqa: F401  (MPI before PETSc)
from shellwave.verify import REGISTRY
from shellwave.verify import benchmarks


# the "full" levels: ~15 min serial (make test-full)
CASES = ["shell-strip-roll", "shell-cantilever-moment", "shell-scordelis-lo", "shell-pinched-hemisphere",
         "shell-pinched-cylinder", "shell-slit-annulus", "shell-cip-penalty"]


@pytest.mark.parametrize("name", [pytest.param(c, marks=() if c == "shell-scordelis-lo" else pytest.mark.slow)
                                  for c in CASES])
def test_benchmark_test_level(name):
    """Convergence studies (3 meshes each, 4 compiled variants): the roof in make test (its forms
    are the rank test's below), all of them in make test-full."""
    r = REGISTRY[name].run("test")
    print(r)
    assert r.passed, r


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_benchmark_full_level(name):
    r = REGISTRY[name].run("full")
    print(r)
    assert r.passed, r


@pytest.mark.parallel
def test_scordelis_lo_same_on_one_and_all_ranks():
    """The midside deflection on COMM_WORLD equals a serial (COMM_SELF) solve on every rank."""
    if MPI.COMM_WORLD.size == 1:
        pytest.skip("compares a distributed run with a serial one: the 2-rank session")
    world = benchmarks._roof(2.5)["w_midside"]
    serial = benchmarks._roof(2.5, comm=MPI.COMM_SELF)["w_midside"]
    # every rank got the same world value, and it matches the serial one
    assert MPI.COMM_WORLD.allreduce(world, op=MPI.MAX) == MPI.COMM_WORLD.allreduce(world, op=MPI.MIN)
    assert abs(world - serial) < 1e-9 * abs(serial), (world, serial)
    assert abs(serial - 0.2930935) < 1e-6  # the stored size-2.5 value (0.3006 needs finer meshes)


def test_cantilever_koiter_closed_form():
    """The exact Koiter end-moment solution: compression ε ≈ -(tκ)²/12 and a curvature
    (tκ)²/4 above the elastica's, so the end overshoots 2πλ by ≈ 2πλ (tκ)²/6."""
    import math
    t, L = 0.1, 12.0
    for lam in (0.25, 1.0):
        k = 2 * math.pi * lam / L
        ux, uz, eps = benchmarks.cantilever_koiter(lam)
        assert abs(eps / (-(t * k) ** 2 / 12) - 1) < 0.01, eps
        ex, ez = benchmarks.cantilever_exact(lam)
        assert 0 < math.hypot(ux - ex, uz - ez) / L < 1e-3
    assert benchmarks.cantilever_exact(1.0) == pytest.approx((-12.0, 0.0), abs=1e-12)
