"""The reaction–diffusion models on a surface (docs/model.md §1.4): the telegraph equation and
FitzHugh–Nagumo (with its cubic reaction), and the initial Gaussian pulse."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Telegraph:
    gamma: float = 1.0
    alpha: float = 0.001
    name: str = field(default="telegraph", init=False)
    fields: tuple[str, str] = field(default=("c", "v"), init=False)


@dataclass(frozen=True)
class FitzHughNagumo:
    gamma: float = 0.2
    nu: float = -0.01
    kappa: float = 1e-4
    eps: float = 0.005
    name: str = field(default="fhn", init=False)
    fields: tuple[str, str] = field(default=("c", "w"), init=False)

    def reaction(self, c):
        return c * (1 - c) * (c - self.nu)


Model = Telegraph | FitzHughNagumo



def gaussian_pulse(distance: Callable[[np.ndarray], np.ndarray], *, sigma: float, C0: float = 1.0,
                   gamma: float | None = None) -> tuple[Callable, Callable | None]:
    """Initial data of MODEL.md §1.4 from a distance function s(x) to the origin.

    c(x,0) = C0 exp(-s²/2σ²); for the telegraph equation the outgoing velocity
    c_t(x,0) = -γ ∂_s c = γ (s/σ²) c(x,0), which keeps c ≥ 0 as the ring expands.
    """
    memo: dict = {}

    def dist(x):
        # c0 and v0 are interpolated at the same points: compute s (maybe a geodesic) once
        key = (x.shape, x.ctypes.data, float(x.sum()))
        if memo.get("key") != key:
            memo["key"], memo["s"] = key, distance(x)
        return memo["s"]

    def c0(x):
        s = dist(x)
        return C0 * np.exp(-(s**2) / (2 * sigma**2))

    if gamma is None:
        return c0, None

    def v0(x):
        s = dist(x)
        return gamma * s / sigma**2 * C0 * np.exp(-(s**2) / (2 * sigma**2))

    return c0, v0
