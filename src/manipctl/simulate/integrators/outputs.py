"""The output pass (:func:`evaluate_outputs`: the reference, the true measurement,
u, dz and V at every recorded sample, each from its own state alone), the stand-in V
of a law without one, and the checks of the output grid and the controller's rate
that every loop shares."""

from __future__ import annotations

import math

import numpy as np
from numba import types

from ... import kernel_types as kt
from ...errors import InputError
from .loop import _ENTRY, LOOP, WORK, _law_at


@kt.kernel(kt.LYAPUNOV_SIG, uses=(), cache=True, error_model="numpy")
def no_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """Stand-in for a controller without a Lyapunov function."""
    return np.nan


OUTPUTS_SIG = types.void(LOOP, WORK, kt.LYAPUNOV, kt.vec, kt.vec, kt.mat, kt.i8,
                         kt.mat, kt.mat, kt.mat, kt.mat, kt.mat, kt.vec)  # fmt: skip


@kt.kernel(OUTPUTS_SIG, **_ENTRY)  # nogil: simulate.record runs two halves at once
def evaluate_outputs(L, W, lyap, truth, T, Y, count, U, X, DX, REF, DZ, V):
    """At each recorded sample, recompute the reference, the true measurement, the
    torque and dz (the law at the recorded state, so u is exactly consistent), and
    V with the true plant. Each sample is computed from its own (T[k], Y[k]) alone,
    so any split of the samples gives the same numbers."""
    for k in range(count):
        _law_at(T[k], Y[k], L, W)
        for i in range(L.n):
            U[k, i] = W.u[i]
        for i in range(W.x.shape[0]):
            X[k, i] = W.x[i]
            DX[k, i] = W.dx[i]
        for i in range(W.ref.shape[0]):
            REF[k, i] = W.ref[i]
        for i in range(W.dz.shape[0]):
            DZ[k, i] = W.dz[i]
        V[k] = lyap(T[k], W.q, W.dq, W.x, W.dx, W.z, W.ref, L.gains, L.plant, L.pp, truth)


#: the most bytes the recorded arrays of one run may take (the run is refused before
#: any work beyond it: raise dt_out or shorten t_final)
MAX_RECORD_BYTES = 2**30


#: the most controller periods of one fixed-step run (about minutes of compute)
MAX_FIXED_STEPS = 200_000_000


def output_grid(t_final: float, dt_out: float, floats_per_sample: int = 0) -> np.ndarray:
    """The recorded grid 0, dt_out, ..., t_final, or ``InputError`` naming the field:
    also when the recorded arrays (``floats_per_sample`` float64 per sample) would
    exceed ``MAX_RECORD_BYTES``. (Shared by simulate, simulate_batch and the MuJoCo loop.)"""
    if not (math.isfinite(dt_out) and dt_out > 0):
        raise InputError(f"dt_out: expected a positive number of seconds, got {dt_out}")
    samples = t_final / dt_out
    size = 8.0 * samples * max(floats_per_sample, 1)
    if size > MAX_RECORD_BYTES:
        raise InputError(
            f"t_final: {t_final:g} s at dt_out = {dt_out:g} s is {samples:.3g} samples "
            f"(~{size / 2**30:.3g} GiB recorded, at most {MAX_RECORD_BYTES / 2**30:g}); "
            "raise dt_out or shorten the run"
        )
    n_out = int(round(t_final / dt_out))
    if n_out < 1 or abs(n_out * dt_out - t_final) > 1e-9 * max(1.0, t_final):
        raise InputError(f"t_final: {t_final} s is not a whole number of dt_out = {dt_out} s")
    return np.linspace(0.0, t_final, n_out + 1)


def controller_rate(rate_hz: float, dt_out: float, t_final: float | None = None) -> tuple[float, int]:
    """(h, every): the controller period 1/rate_hz and the periods per recorded
    sample, or ``ValueError`` naming the field (shared by simulate's fixed-step
    modes, the MuJoCo loop and StepController)."""
    try:
        rate_hz = float(rate_hz)
    except (TypeError, ValueError):
        raise InputError(f"rate_hz: expected a positive rate in Hz, got {rate_hz!r}") from None
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise InputError(f"rate_hz: expected a positive rate in Hz, got {rate_hz}")
    h = 1.0 / rate_hz
    if dt_out is None:
        return h, 1
    if t_final is not None and t_final * rate_hz > MAX_FIXED_STEPS:
        raise InputError(
            f"rate_hz: {rate_hz:g} Hz over {t_final:g} s is {t_final * rate_hz:.3g} controller "
            f"periods, at most {MAX_FIXED_STEPS:.3g}; lower the rate or shorten the run"
        )
    every = int(round(dt_out / h))
    if every < 1 or abs(every * h - dt_out) > 1e-9 * dt_out:
        raise InputError(
            f"dt_out: expected a whole number of controller periods (1/{rate_hz:g} s), got {dt_out}"
        )
    return h, every
