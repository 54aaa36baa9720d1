"""Front and pulse verification cases at test level (coarse; `shellwave verify` runs them finer)."""

import pytest

import shellwave  # noqa: F401  (MPI before PETSc)
from shellwave.verify import load_all


@pytest.mark.parametrize("name", ["nagumo-front-cylinder", "fhn-pulse-cylinder"])
def test_case_passes(name):
    r = load_all()[name].run("test")
    print(r)
    assert r.passed, r


def test_fronts_cases_have_sweeps():
    cases = load_all()
    assert cases["nagumo-front-cylinder"].sweep is not None
    assert cases["fhn-pulse-cylinder"].sweep is not None
