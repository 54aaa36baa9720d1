"""Verification cases: each compares a solver with an exact or independent reference.

A case is a function ``run(level) -> CaseResult`` registered with ``@case``. Levels:
"test" (coarse, seconds: what ``make test`` runs), "full" (``shellwave verify``: finer
meshes, observed orders). A case may also provide ``sweep(level) -> list[Sample]`` for the
work–precision report (error against wall time over a refinement sweep).
Every case is collective: call it on all ranks; results are identical on every rank.
"""

from __future__ import annotations

import importlib
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np


@dataclass
class CaseResult:
    name: str
    error: float
    tolerance: float
    order: float | None = None       # observed convergence order (None: not a convergence case)
    expected_order: float | None = None
    wall: float = 0.0
    details: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        ok = bool(np.isfinite(self.error)) and self.error <= self.tolerance
        if self.expected_order is not None and self.order is not None:
            ok = ok and self.order >= self.expected_order - 0.3
        return ok

    def as_dict(self) -> dict:
        d = asdict(self)
        d["passed"] = self.passed
        return d


@dataclass
class Sample:
    """One run of a refinement sweep: what was run, its error and its wall time."""
    series: str        # e.g. "P2/geom2 CN" (one line in the work–precision plot)
    params: dict
    error: float
    wall: float


@dataclass
class Case:
    name: str
    description: str
    run: Callable[[str], CaseResult]
    sweep: Callable[[str], list[Sample]] | None = None


REGISTRY: dict[str, Case] = {}
_MODULES = ("eigen", "telegraph", "fronts", "arrival", "shells", "benchmarks")


def case(name: str, description: str, sweep: Callable | None = None):
    def deco(fn):
        REGISTRY[name] = Case(name, description, fn, sweep)
        return fn
    return deco


def load_all() -> dict[str, Case]:
    for mod in _MODULES:
        try:
            importlib.import_module(f"shellwave.verify.{mod}")
        except ModuleNotFoundError as e:  # a case module not written yet must not hide the rest
            if e.name != f"shellwave.verify.{mod}":
                raise
    return REGISTRY


def observed_order(hs, errors) -> float:
    """Least-squares slope of log(error) against log(h) (or dt)."""
    h, e = np.log(np.asarray(hs, float)), np.log(np.asarray(errors, float))
    return float(np.polyfit(h, e, 1)[0]) if len(h) > 1 else math.nan


class Timer:
    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.elapsed = time.perf_counter() - self.t0
