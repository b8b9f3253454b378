"""Saturation functions s(.) in the sense of Definition 1 (Eq. 54).

Each is a scalar kernel ``saturate(kind, level, phi)``; ``level`` (gamma) sets
where it saturates. The kinds:

- ``TANH`` (0): s(phi) = gamma tanh(phi / gamma). Smooth, strictly increasing,
  tends to +-gamma (so it saturates only asymptotically).
- ``FLAT`` (1): s(phi) = phi - phi |phi| / (2 gamma) for |phi| < gamma, and
  +-gamma/2 beyond: C1 and exactly flat past gamma (S is C2, as Definition 1 asks).

:class:`Saturation` is the Python face: validation, vectorized evaluation and the
constants c_bar, d, d_bar of Eq. 54.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError

TANH = 0
FLAT = 1
KINDS = {"tanh": TANH, "flat": FLAT}


@kt.jit(cache=True, error_model="numpy")
def saturate(kind, level, phi):
    if kind == TANH:
        return level * math.tanh(phi / level)
    a = abs(phi)
    if a >= level:
        return 0.5 * level if phi > 0 else -0.5 * level
    return phi - phi * a / (2.0 * level)


@kt.jit(cache=True, error_model="numpy")
def saturate_integral(kind, level, phi):
    """S(phi) = int_0^phi s(sigma) d sigma >= 0 (the potential of s, used by V)."""
    a = abs(phi)
    if kind == TANH:
        r = a / level  # gamma^2 log cosh(phi / gamma), without cancellation or overflow
        if r < 20.0:
            sh = math.sinh(0.5 * r)
            return level * level * math.log1p(2.0 * sh * sh)  # cosh r = 1 + 2 sinh^2(r/2)
        return level * level * (r + math.log1p(math.exp(-2.0 * r)) - math.log(2.0))
    if a >= level:
        return level * level / 3.0 + 0.5 * level * (a - level)
    return 0.5 * a * a - a * a * a / (6.0 * level)


@dataclass(frozen=True)
class Saturation:
    """A saturation of Definition 1: ``kind`` ("tanh" or "flat") and ``level``
    (gamma, in the unit of its argument: rad for joint errors, m for task errors).

    Kinds that are not saturating (e.g. "linear") break Definition 1 and are
    refused, as is a non-positive or non-finite level.
    """

    kind: str = "tanh"
    level: float = 0.1

    def __post_init__(self):
        if not (isinstance(self.kind, str) and self.kind in KINDS):
            raise InputError(
                f"saturation: {self.kind!r} does not meet Definition 1 (Eq. 54); "
                f"expected one of {', '.join(KINDS)}"
            )
        try:
            lv = float(self.level)
        except (TypeError, ValueError):
            lv = math.nan
        if not (math.isfinite(lv) and lv > 0):
            raise InputError(
                f"level: expected a positive saturation level, got {self.level!r} "
                "(Definition 1 needs s strictly increasing near 0)"
            )
        object.__setattr__(self, "level", lv)

    @property
    def code(self) -> int:
        return KINDS[self.kind]

    @property
    def s_max(self) -> float:
        """The saturated value s_i of Definition 1 (``|s| < s_max`` for tanh)."""
        return self.level if self.kind == "tanh" else 0.5 * self.level

    @property
    def gamma(self) -> float:
        """Where s becomes flat: ``level`` for "flat"; infinite for tanh (asymptotic)."""
        return self.level if self.kind == "flat" else math.inf

    def __call__(self, phi) -> np.ndarray:
        f = np.vectorize(lambda v: saturate(self.code, self.level, float(v)), otypes=[float])
        return f(np.asarray(phi, dtype=float))

    def potential(self, phi) -> np.ndarray:
        """S(phi) = int_0^phi s, >= 0."""
        f = np.vectorize(
            lambda v: saturate_integral(self.code, self.level, float(v)), otypes=[float]
        )
        return f(np.asarray(phi, dtype=float))

    def constants(self, phi_max: float) -> dict:
        """The constants of Eq. 54 on ``|phi| <= phi_max``:

        - ``d`` = inf phi / s(phi) (both kinds: 1, the slope at 0);
        - ``d_bar`` = sup phi / s(phi) = phi_max / s(phi_max) (phi / s grows with
          ``|phi|``, without bound: no saturating s has a d_bar on all of R, so the
          range is part of the answer);
        - ``c_bar`` = inf S(phi) / s(phi)^2 (both kinds: 1/2, reached as phi -> 0).

        These are closed forms; ``tests/test_saturation.py`` checks them and the
        inequalities of Eq. 54 on a grid.
        """
        R = float(phi_max)
        if not (math.isfinite(R) and R > 0):
            raise InputError(f"phi_max: expected a positive range, got {phi_max!r}")
        s_R = saturate(self.code, self.level, R)
        return {
            "kind": self.kind,
            "level": self.level,
            "s_max": self.s_max,
            "gamma": self.gamma,
            "phi_max": R,
            "c_bar": 0.5,
            "d": 1.0,
            "d_bar": R / s_R,
        }
