"""Saturation functions s(.) in the sense of Definition 1 (Eq. 54).

Each is a scalar kernel ``saturate(kind, level, phi)``; ``level`` (gamma) sets
where it saturates. The kinds:

- ``TANH`` (0): s(phi) = gamma tanh(phi / gamma). Smooth, strictly increasing,
  tends to +-gamma.
- ``FLAT`` (1): s(phi) = phi - phi |phi| / (2 gamma) for |phi| < gamma, and
  +-gamma/2 beyond: C1 and exactly flat past gamma.
"""

from __future__ import annotations

import math

from numba import njit

TANH = 0
FLAT = 1
KINDS = {"tanh": TANH, "flat": FLAT}


@njit(cache=True, error_model="numpy")
def saturate(kind, level, phi):
    if kind == TANH:
        return level * math.tanh(phi / level)
    a = abs(phi)
    if a >= level:
        return 0.5 * level if phi > 0 else -0.5 * level
    return phi - phi * a / (2.0 * level)


@njit(cache=True, error_model="numpy")
def saturate_integral(kind, level, phi):
    """S(phi) = int_0^phi s(sigma) d sigma >= 0 (the potential of s, used by V)."""
    a = abs(phi)
    if kind == TANH:
        r = a / level  # gamma^2 log cosh(phi / gamma), written without overflow
        return level * level * (r + math.log1p(math.exp(-2.0 * r)) - math.log(2.0))
    if a >= level:
        return level * level / 3.0 + 0.5 * level * (a - level)
    return 0.5 * a * a - a * a * a / (6.0 * level)
