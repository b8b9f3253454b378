"""One registry of the numbers a run is judged by: name -> a function of a result,
with its meaning and its unit.

The same name means the same number everywhere: in ``metrics.json``
(:func:`manipctl.simulate.results.compute_metrics`), in a ``compare`` claim
(``metric = "..."``), in the comparison table and in a sweep's columns. Each
metric is a scalar (float; NaN where a run has no such number, e.g. no V);
per-joint detail lives under its own name (``peak_abs_u_joints`` beside
``peak_abs_u``).

A metric reads a result's arrays (``t``, ``error``, ``u``, ``V``, ``states``) and
its ``metrics`` dict, where a law leaves numbers only it can compute
(:meth:`manipctl.control.Controller.metrics`: the visual law's ``rms_last_5s``,
the adaptive-Jacobian law's ``nullspace_cost_mean``). Add one with the
:func:`metric` decorator::

    @metric("rms_u", unit="N m", meaning="RMS over the run of |u| (2-norm per sample)")
    def _rms_u(res): ...

This module knows no result class (it reads attributes), so every layer above the
base can use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = ["Metric", "METRICS", "Measured", "metric", "value", "unit", "describe", "names", "settling_time"]

#: the unit that stands for the run's own error unit (rad, m or px)
ERROR_UNIT = "error"


@dataclass(frozen=True)
class Metric:
    """One metric: ``of(result) -> float``, what it means and its unit (``"error"``:
    the run's error unit, rad, m or px)."""

    name: str
    of: Callable
    unit: str
    meaning: str


#: every metric by name, in the order they are declared
METRICS: dict[str, Metric] = {}


def metric(name: str, unit: str, meaning: str):
    """Decorator: register ``fn(result) -> float`` as the metric ``name``."""

    def register(fn):
        if name in METRICS:
            raise ValueError(f"metric {name!r}: declared twice")
        METRICS[name] = Metric(name, fn, unit, meaning)
        return fn

    return register


def names() -> tuple[str, ...]:
    """The registered metric names."""
    return tuple(METRICS)


def _get(name: str) -> Metric:
    found = METRICS.get(name)
    if found is None:
        raise InputError(f"metric: expected one of {', '.join(METRICS)}, got {name!r}")
    return found


def value(name: str, result) -> float:
    """The metric ``name`` of ``result``, a float (NaN where the run has none)."""
    v = _get(name).of(result)
    return float("nan") if v is None else float(v)


def unit(name: str, result=None) -> str:
    """The unit of the metric ``name`` (of ``result``'s error, for an error metric)."""
    u = _get(name).unit
    if u != ERROR_UNIT:
        return u
    if result is None:
        return "rad, m or px"
    return result.metrics.get("error_unit") or ("rad" if result.space == "joint" else "m")


def describe() -> list[tuple[str, str, str]]:
    """(name, unit, meaning) of every metric, for docs and help texts."""
    return [(m.name, "the run's error unit" if m.unit == ERROR_UNIT else m.unit, m.meaning)
            for m in METRICS.values()]  # fmt: skip


# -- the helpers ----------------------------------------------------------------------


def window_mask(t: np.ndarray, window) -> np.ndarray:
    """The samples of ``t`` (s) in ``window = [start, end]`` s, its ends to 1e-12 s."""
    a, b = window
    return (t >= a - 1e-12) & (t <= b + 1e-12)


def pose_error_norms(err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mm, deg) per sample of a pose run's ``extra["pose_error"]`` (N, 6): the norm of
    the position error in mm and the angle of the orientation error log(R R_d^T) in
    degrees."""
    return np.linalg.norm(err[:, :3], axis=1) * 1e3, np.degrees(np.linalg.norm(err[:, 3:], axis=1))


def _norm(result) -> np.ndarray:
    """|e| per sample (a :class:`Measured` result holds it once)."""
    cached = getattr(result, "error_norm", None)
    return cached if cached is not None else np.linalg.norm(result.error, axis=1)


class Measured:
    """A result read once for several metrics: its arrays, its error (a property of
    the result, computed on each read) and the error's norm per sample."""

    def __init__(self, result):
        self.t, self.u, self.V, self.space = result.t, result.u, result.V, result.space
        self.metrics, self.states = result.metrics, result.states
        self.error = result.error
        self.error_norm = np.linalg.norm(self.error, axis=1)


def settling_time(t: np.ndarray, err_norm: np.ndarray, fraction: float = 0.02) -> float | None:
    """Earliest time after which ``err_norm`` stays within ``fraction`` of its
    initial value until the end; None if it never settles (or starts at zero)."""
    e0 = float(err_norm[0])
    if not e0 > 0:
        return None
    outside = np.nonzero(err_norm > fraction * e0)[0]
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last + 1 >= t.size:
        return None
    return float(t[last + 1])


def _error_at(result, at: float) -> float:
    """The error norm at the sample at ``at`` s (NaN if the run has none)."""
    idx = np.nonzero(np.abs(result.t - at) <= 1e-9 * max(1.0, at))[0]
    return float(np.linalg.norm(result.error[idx[0]])) if idx.size else float("nan")


def convergence_time(result, threshold: float) -> float:
    """The first time (s) from which every entry of the adaptive estimate stays
    within ``threshold`` (a fraction) of its true value to the end of the run; inf
    if it never settles, NaN if the run has no estimate with a known truth."""
    for name, hat in result.states.items():
        true = result.metrics.get(f"{name}_true")
        if true is None:
            continue
        true = np.asarray(true, dtype=float)
        if hat.shape[1:] != true.shape:
            continue
        rel = (np.abs(hat - true) / np.maximum(np.abs(true), 1e-12)).max(axis=1)
        outside = np.nonzero(rel >= threshold)[0]
        if outside.size == 0:
            return float(result.t[0])
        k = int(outside[-1]) + 1
        return float(result.t[k]) if k < result.t.size else float("inf")
    return float("nan")


def _law_metric(name: str):
    """A number the law leaves in ``result.metrics`` (NaN where this law has none)."""
    return lambda r: r.metrics.get(name, math.nan)


# -- the metrics ------------------------------------------------------------------------

#: the share of the run whose largest error is the steady-state error
STEADY_FRACTION = 0.1


@metric("final_error", ERROR_UNIT, "the error norm |e| at the last sample")
def _final_error(r):
    return float(_norm(r)[-1])


@metric("steady_state_error", ERROR_UNIT,
        "the largest error norm over the last 10 % of the run")  # fmt: skip
def _steady_state_error(r):
    en, t = _norm(r), r.t
    tail = t >= t[-1] - STEADY_FRACTION * (t[-1] - t[0])
    return float(en[tail].max())


@metric("rms_error_last_half", ERROR_UNIT, "the RMS of the error norm over the second half of the run")
def _rms_error_last_half(r):
    en, t = _norm(r), r.t
    tail = t >= t[0] + 0.5 * (t[-1] - t[0])
    return float(np.sqrt(np.mean(en[tail] ** 2)))


@metric("peak_abs_u", "N m", "the largest |u_i| over every joint and sample")
def _peak_abs_u(r):
    return float(np.abs(r.u).max())


@metric("rms_u", "N m", "the RMS over the samples of the torque's 2-norm")
def _rms_u(r):
    return float(np.sqrt(np.mean(np.sum(r.u**2, axis=1))))


@metric("energy", "N^2 m^2 s", "the integral of |u|^2 over the run (trapezoidal)")
def _energy(r):
    u2 = np.sum(r.u**2, axis=1)
    return float(np.sum(0.5 * (u2[1:] + u2[:-1]) * np.diff(r.t)))


@metric("settling_time_2pct", "s",
        "the time after which |e| stays within 2 % of |e(0)| (NaN: never)")  # fmt: skip
def _settling(r):
    return settling_time(r.t, _norm(r), 0.02)


@metric("V_max_increase", "V's unit",
        "the largest rise of the Lyapunov function V between samples (0: it never rose)")  # fmt: skip
def _v_rise(r):
    if r.V is None or r.V.size < 2:
        return math.nan
    return float(max(np.diff(r.V).max(), 0.0))


@metric("error_at_10s", ERROR_UNIT, "the error norm at t = 10 s (NaN: no sample there)")
def _at_10(r):
    return _error_at(r, 10.0)


@metric("error_at_30s", ERROR_UNIT, "the error norm at t = 30 s (NaN: no sample there)")
def _at_30(r):
    return _error_at(r, 30.0)


metric("parameter_convergence_time_2pct", "s",
       "the time from which every adapted parameter stays within 2 % of its true value "
       "(inf: never; NaN: no estimate with a known truth)")(lambda r: convergence_time(r, 0.02))  # fmt: skip
metric("rms_last_5s", ERROR_UNIT,
       "the visual law's RMS image error over the last 5 s")(_law_metric("rms_last_5s"))  # fmt: skip
metric("nullspace_cost_mean", "1",
       "the adaptive-Jacobian law's mean null-space cost over the run")(_law_metric("nullspace_cost_mean"))  # fmt: skip
