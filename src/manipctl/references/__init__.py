"""Set-points and desired trajectories (Eq. 107, 108).

Every reference is one compiled kernel, ``reference(t, params, out)``, that writes
``out = [pos_d (k), vel_d (k), acc_d (k)]``: joint angles in rad or task positions
in m, and their first two time derivatives.

All references here are sums of sinusoids on top of a ramp, per coordinate::

    pos_d_i(t) = offset_i + slope_i t + sum_j amp_ij sin(omega_ij t + phase_ij)

A set-point has no slope and no terms; Eq. 107 and Eq. 108 are two terms each.

A reference may also be *blended in* from a start position (:meth:`Reference.blended`,
what a run on a real arm starts with): over the first ``T_b`` seconds it adds
``d b(s) + e T_b c(s)``, s = t / T_b, with d = start - pos_d(0), e = -vel_d(0),
b(s) = 1 - (10 s^3 - 15 s^4 + 6 s^5) and c(s) = s (1 - s)^3, so it starts at the
arm's pose with zero velocity and joins the reference at T_b with matching
velocity and acceleration.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError


@kt.kernel(kt.REFERENCE_SIG, cache=True, error_model="numpy", _nrt=False)
def trig_reference(t, rp, out):
    # rp = [k, n_terms, offset (k), slope (k), (amp (k), omega (k), phase (k)) * n_terms,
    #       optionally the blend: T_b, d (k), e (k)]
    k = int(rp[0])
    nt = int(rp[1])
    for i in range(k):
        out[i] = rp[2 + i] + rp[2 + k + i] * t
        out[k + i] = rp[2 + k + i]
        out[2 * k + i] = 0.0
    base = 2 + 2 * k
    for j in range(nt):
        o = base + 3 * k * j
        for i in range(k):
            a = rp[o + i]
            w = rp[o + k + i]
            ph = rp[o + 2 * k + i]
            s = math.sin(w * t + ph)
            c = math.cos(w * t + ph)
            out[i] += a * s
            out[k + i] += a * w * c
            out[2 * k + i] -= a * w * w * s
    o = base + 3 * k * nt
    if rp.shape[0] > o and t < rp[o]:
        tb = rp[o]
        u = max(t, 0.0) / tb
        b = 1.0 - u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        db = -30.0 * u * u * (1.0 - u) * (1.0 - u) / tb
        ddb = -60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (tb * tb)
        c = tb * u * (1.0 - u) ** 3
        dc = (1.0 - u) * (1.0 - u) * (1.0 - 4.0 * u)
        ddc = (1.0 - u) * (12.0 * u - 6.0) / tb
        for i in range(k):
            d = rp[o + 1 + i]
            e = rp[o + 1 + k + i]
            out[i] += d * b + e * c
            out[k + i] += d * db + e * dc
            out[2 * k + i] += d * ddb + e * ddc


def _numbers(name: str, value, size: int | None = None) -> np.ndarray:
    """``value`` as float64 (broadcast to ``size``), or InputError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
        if size is not None:
            arr = np.broadcast_to(arr, (size,)) if arr.ndim == 0 else arr.reshape(size)
    except (TypeError, ValueError):
        want = "numbers" if size is None else f"{size} numbers"
        raise InputError(f"{name}: expected {want}, got {value!r}") from None
    return np.ascontiguousarray(arr, dtype=float)


class Reference:
    """A desired position (set-point or trajectory) in joint or task space.

    Parameters
    ----------
    offset : (k,) rad or m
    slope : (k,) rad/s or m/s, optional
    terms : list of (amp (k,), omega (k,) rad/s, phase (k,) rad), optional
    space : "joint" or "task"
    """

    kernel = staticmethod(trig_reference)

    def __init__(self, offset, slope=None, terms=(), space: str = "joint", label: str = ""):
        if space not in ("joint", "task"):
            raise InputError(f"space: expected 'joint' or 'task', got {space!r}")
        offset = _numbers("offset", offset).reshape(-1)
        k = offset.shape[0]
        if k == 0:
            raise InputError("offset: expected at least one coordinate")
        slope = np.zeros(k) if slope is None else _numbers("slope", slope, k)
        parts = [np.array([k, len(terms)], dtype=float), offset, slope]
        for i, term in enumerate(terms):
            if len(term) != 3:
                raise InputError(f"terms[{i}]: expected (amp, omega, phase)")
            amp, omega, phase = (_numbers(f"terms[{i}].{n}", v, k)
                                 for n, v in zip(("amp", "omega", "phase"), term, strict=True))  # fmt: skip
            if np.any((amp != 0) & (omega == 0)):
                raise InputError(
                    f"terms[{i}].omega: an amplitude needs a frequency (rad/s); omega = 0 "
                    "would make the term the constant amp sin(phase)"
                )
            parts += [amp, omega, phase]
        self.params = np.ascontiguousarray(np.concatenate(parts))
        self.k = k
        self.space = space
        self.label = label
        self.is_setpoint = len(terms) == 0 and not np.any(slope)
        if not np.all(np.isfinite(self.params)):
            raise InputError("reference: expected finite numbers")

    @property
    def blend(self):
        """(T_b s, d (k,) the start's offset) of a blended reference (:meth:`blended`), else None."""
        o = 2 + 2 * self.k + 3 * self.k * int(self.params[1])
        if self.params.shape[0] <= o:
            return None
        return float(self.params[o]), self.params[o + 1 : o + 1 + self.k].copy()

    def blended(self, start, duration: float) -> Reference:
        """This reference blended in from the position ``start`` (k,) over
        ``duration`` s (module docstring): pos_d(0) = start with zero velocity
        and the reference itself from ``duration`` on.
        What a run on an arm does from wherever the arm stands."""
        start = _numbers("start", start, self.k)
        if not (math.isfinite(duration) and duration > 0):
            raise InputError(f"blend: expected a positive number of seconds, got {duration!r}")
        if self.blend is not None:
            raise InputError("blend: the reference is already blended")
        ref = Reference.__new__(Reference)
        ref.__dict__.update(self.__dict__)
        r0 = self(0.0)
        d, e = start - r0[: self.k], -r0[self.k : 2 * self.k]
        ref.params = np.ascontiguousarray(np.concatenate([self.params, [duration], d, e]))
        ref.is_setpoint = False
        return ref

    def shifted(self, t0: float) -> Reference:
        """The same reference with its clock started at ``t0``: r'(t) = r(t + t0)
        (a run that goes on from t0, e.g. after a payload is picked up)."""
        if self.blend is not None:
            raise InputError("reference: a blended reference cannot be shifted")
        k, nt = self.k, int(self.params[1])
        offset, slope = self.params[2 : 2 + k], self.params[2 + k : 2 + 2 * k]
        terms = []
        for j in range(nt):
            o = 2 + 2 * k + 3 * k * j
            amp, omega, phase = (self.params[o + i * k : o + (i + 1) * k] for i in range(3))
            terms.append((amp, omega, phase + omega * t0))
        return Reference(offset + slope * t0, slope=slope, terms=terms, space=self.space, label=self.label)

    def __call__(self, t) -> np.ndarray:
        """``[pos_d, vel_d, acc_d]`` (3k,) at time t (s)."""
        out = np.empty(3 * self.k)
        self.kernel(float(t), self.params, out)
        return out

    @classmethod
    def setpoint(cls, value, space: str = "joint") -> Reference:
        """A constant desired position ``value`` (k,) rad or m."""
        return cls(_numbers("value", value).reshape(-1), space=space, label="set-point")

    @classmethod
    def eq107(cls) -> Reference:
        """Eq. 107: q_d(t) = [0.1 + 0.1 t + 0.2 sin t, 0.1 + 0.1 t + 0.2 cos t] rad."""
        return cls(
            [0.1, 0.1],
            slope=[0.1, 0.1],
            terms=[([0.2, 0.2], [1.0, 1.0], [0.0, math.pi / 2])],
            space="joint",
            label="Eq. 107",
        )

    @classmethod
    def eq108(cls) -> Reference:
        """Eq. 108: x_d(t) = [0.15 + 0.05 sin(t/2), 0.15 + 0.05 cos(t/2)] m."""
        return cls(
            [0.15, 0.15],
            terms=[([0.05, 0.05], [0.5, 0.5], [0.0, math.pi / 2])],
            space="task",
            label="Eq. 108",
        )
