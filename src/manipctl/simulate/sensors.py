"""A task-space position sensor for digital controllers (Remark 9).

The sensor samples the end-effector position at the controller's rate, adds white
Gaussian noise of standard deviation ``sigma`` (m, per coordinate), delays it by
``delay`` whole samples, and estimates the task velocity from those samples with
one of:

- ``"true"``: J(q) dq, noise-free (the ideal of the continuous-time proofs);
- ``"difference"``: the raw backward difference (x_k - x_{k-1}) / T;
- ``"dirty1"``: that difference through a first-order low-pass at ``cutoff``
  rad/s, discretized exactly: v_k = a v_{k-1} + (1 - a) (x_k - x_{k-1}) / T with
  a = exp(-cutoff T) (a "dirty derivative");
- ``"dirty2"``: two such stages in cascade (second order, critically damped).

The noise is drawn in advance from ``numpy.random.default_rng(seed)``, so a run
is repeatable bit for bit. Before the first sample the sensor is taken to have
seen the arm at rest in its initial position, and the filters start from the
true initial velocity.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError

DERIVATIVES = {"true": 0, "difference": 1, "dirty1": 2, "dirty2": 3}
#: the compiled loop's view of a sensor (:meth:`Sensor.pack`): these entries, in order
SETTINGS = ("delay", "derivative", "a")
SENSOR_DELAY, SENSOR_KIND, SENSOR_A = range(len(SETTINGS))


def filter_start(x0, v0, period: float) -> np.ndarray:
    """The velocity filters' state at t = 0 (see :func:`filter_state`): the last
    sample x(0), both stages at the true v(0), and the sample period T."""
    return np.concatenate([x0, v0, v0, [period]])


@kt.jit(cache=True, inline="always")
def filter_state(sb, m):
    """The filters' state ``sb`` (``filter_start``) as (last sample (m,), first stage
    (m,), second stage (m,), T): its one declaration, read by the compiled loop."""
    return sb[:m], sb[m : 2 * m], sb[2 * m : 3 * m], sb[3 * m]


@dataclass(frozen=True)
class Sensor:
    """Noise (m), delay (whole samples), velocity estimate and its cut-off (rad/s)."""

    sigma: float = 0.0
    delay: int = 0
    derivative: str = "dirty1"
    cutoff: float = 60.0
    seed: int = 0

    def __post_init__(self):
        s = float(self.sigma)
        if not (math.isfinite(s) and s >= 0):
            raise InputError(f"sensor.sigma: expected a noise level >= 0 m, got {self.sigma!r}")
        object.__setattr__(self, "sigma", s)
        for name in ("delay", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InputError(f"sensor.{name}: expected an integer >= 0, got {v!r}")
        if self.derivative not in DERIVATIVES:
            raise InputError(
                f"sensor.derivative: expected one of {', '.join(DERIVATIVES)}, "
                f"got {self.derivative!r}"
            )
        c = float(self.cutoff)
        if not (math.isfinite(c) and c > 0):
            raise InputError(
                f"sensor.cutoff: expected a positive frequency in rad/s, got {self.cutoff!r}"
            )
        object.__setattr__(self, "cutoff", c)

    def pack(self, period: float) -> np.ndarray:
        """[delay, derivative code, a = exp(-cutoff T)] (SETTINGS) for the compiled loop."""
        values = {"delay": float(self.delay), "derivative": float(DERIVATIVES[self.derivative]),
                  "a": math.exp(-self.cutoff * period)}  # fmt: skip
        return np.array([values[k] for k in SETTINGS])

    def noise(self, n_samples: int, m: int) -> np.ndarray:
        """(n_samples, m) m: the noise added at each sample."""
        rng = np.random.default_rng(self.seed)
        return np.ascontiguousarray(self.sigma * rng.standard_normal((n_samples, m)))

    def as_dict(self) -> dict:
        return asdict(self)
