"""Telegraph verification cases at test level (coarse; `shellwave verify` runs them finer)."""

import pytest

from shellwave.verify import load_all


@pytest.mark.parametrize("name", ["telegraph-sphere", "telegraph-conservation", "telegraph-dilated"])
def test_case_passes(name):
    r = load_all()[name].run("test")
    print(r)
    assert r.passed, r


def test_sphere_case_rejects_a_wrong_order():
    """The pass criterion is not vacuous: an observed order below expectation fails."""
    from shellwave.verify import CaseResult
    assert not CaseResult("x", error=1e-3, tolerance=1e-2, order=1.5, expected_order=2.0).passed
    assert not CaseResult("x", error=float("nan"), tolerance=1e-2).passed
    assert not CaseResult("x", error=2e-2, tolerance=1e-2).passed
