"""Names of the chemistry time-stepping schemes and the facts about them that input validation
needs, kept free of PETSc imports so that ``scenes`` can check a scene before any solver loads."""

from __future__ import annotations

from shellwave.errors import InputError

#: schemes valid for each chemistry model
VALID: dict[str, tuple[str, ...]] = {"telegraph": ("cn", "bdf2", "beuler", "leapfrog"),
                                     "fhn": ("imex", "cn", "bdf2", "beuler")}

#: local-error constant C of an order-2 scheme, y_{n+1} - y(t_{n+1}) ≈ C h³ y''': the schemes
#: that support an error-controlled step (timestepping.StepController)
ERROR_CONSTANTS: dict[str, float] = {"cn": 1.0 / 12.0, "bdf2": 2.0 / 9.0}


def default(model: str) -> str:
    """The scheme a scene gets when it names none: CN for the (linear) telegraph equation, IMEX
    for FitzHugh–Nagumo (explicit cubic reaction: one linear solve per step)."""
    return "cn" if model == "telegraph" else "imex"


def all_names() -> tuple[str, ...]:
    return tuple(sorted({s for names in VALID.values() for s in names}))


def check(model: str, scheme: str, degree: int) -> None:
    """The scheme's fit to the model and the field degree (the one check, for scenes and solvers)."""
    if scheme not in VALID[model]:
        raise InputError(f"chemistry.scheme: '{scheme}' is not valid for {model}; allowed: {', '.join(VALID[model])}")
    if scheme == "leapfrog" and degree != 1:
        raise InputError("chemistry.degree: leapfrog needs degree 1 (row-sum lumping of P2 "
                         "gives vertex weights ≈ 0); use scheme 'cn' for P2")
