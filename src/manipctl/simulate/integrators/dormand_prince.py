"""Dormand-Prince 5(4) with error control on every component of y and Shampine's
4th-order dense output onto the output grid (:func:`integrate_adaptive`; the scheme of
MATLAB's ode45 and SciPy's RK45), driven by the tableau ``DP_A``, ``DP_C``, ``DP_E``,
``DENSE_P``."""

from __future__ import annotations

import math

import numpy as np
from numba import types

from ... import kernel_types as kt
from .loop import (
    _ENTRY,
    DIVERGED,
    LOOP,
    MAX_STEPS,
    OK,
    STEP_UNDERFLOW,
    WORK,
    _closed_loop,
    _closed_loop_once,
    _copy,
    _out_of_bounds,
    _publish,
    _record,
    _rms_norm,
    _stages,
)

# --- tableaux -----------------------------------------------------------------
# Dormand-Prince 5(4). Row 6 of A is the 5th-order solution (first same as last).
DP_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])


DP_A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0, 0.0],
        [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0],
    ]
)


#: the error estimate: the 5th-order minus the embedded 4th-order weights
DP_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])


# Shampine's dense output: y(t + th h) = y + h * sum_i K_i * (P_i . [th, th^2, th^3, th^4])
DENSE_P = np.array(
    [
        [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ]
)


@kt.jit(cache=True, inline="always")
def _dp_error(h, y, y_new, K, rtol, atol):
    """The scaled RMS error of a Dormand-Prince step from y to y_new over h (its
    stages in K): h sum_s DP_E[s] K[s] against atol + rtol max(|y|, |y_new|)."""
    ny = y.shape[0]
    err = 0.0
    for i in range(ny):
        e = 0.0
        for s in range(7):
            e += DP_E[s] * K[s, i]
        err += (h * e / (atol + rtol * max(abs(y[i]), abs(y_new[i])))) ** 2
    return math.sqrt(err / ny)


@kt.jit(cache=True, inline="always")
def _dp_factor(err):
    """The next step over this one for a Dormand-Prince step of scaled error err: at
    most 10x after an accepted step, at least 0.2x after a rejected one (0.2 when err
    is NaN: the trial state blew up)."""
    if err <= 1.0:
        return 10.0 if err == 0.0 else min(10.0, 0.9 * err ** (-0.2))
    if err != err:
        return 0.2
    return max(0.2, 0.9 * err ** (-0.2))


@kt.jit(cache=True, inline="always")
def _dp_dense(t, h, y, K, t_out, T_out, Y_out, count):
    """Shampine's dense output of the accepted step from (t, y) over h onto every grid
    time of t_out inside (t, t + h]; returns the samples written so far."""
    N = t_out.shape[0]
    t_new = t + h
    while count < N and t_out[count] <= t_new + 1e-12 * max(1.0, abs(t_new)):
        th = min((t_out[count] - t) / h, 1.0)
        th2 = th * th
        th3 = th2 * th
        th4 = th3 * th
        for i in range(y.shape[0]):
            acc = 0.0
            for s in range(7):
                acc += K[s, i] * (
                    DENSE_P[s, 0] * th
                    + DENSE_P[s, 1] * th2
                    + DENSE_P[s, 2] * th3
                    + DENSE_P[s, 3] * th4
                )
            Y_out[count, i] = y[i] + h * acc
        _publish(T_out, count, t_out[count])
        count += 1
    return count


_SIM_RET = types.UniTuple(kt.i8, 4)

ADAPTIVE_SIG = _SIM_RET(LOOP, WORK, kt.vec, kt.vec, kt.f8, kt.f8, kt.f8, kt.i8, kt.f8, kt.vec, kt.mat)


@kt.kernel(ADAPTIVE_SIG, **_ENTRY)
def integrate_adaptive(L, W, y0, t_out, rtol, atol, h_max, max_steps, bound, T_out, Y_out):
    """Dormand-Prince 5(4) from y0 over the grid t_out (module docstring)."""
    ny = y0.shape[0]
    N = t_out.shape[0]
    K, y, y_new = W.K, W.y, W.y_stage  # after the last stage, y_stage is the proposed step
    _copy(y0, y)
    t = t_out[0]
    t_end = t_out[N - 1]
    count = _record(t, y, T_out, Y_out, 0)
    if N == 1:
        return OK, count, 0, 0
    if _out_of_bounds(y, bound):
        return DIVERGED, count, 0, 0
    _closed_loop_once(t, y, L, W, K[0])

    # initial step (Hairer, Norsett & Wanner, II.4)
    d0 = _rms_norm(y, y, rtol, atol)
    d1 = _rms_norm(K[0], y, rtol, atol)
    h = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h = min(h, h_max, t_end - t)
    for i in range(ny):
        W.y_stage[i] = y[i] + h * K[0, i]
    _closed_loop_once(t + h, W.y_stage, L, W, K[1])
    d2 = 0.0
    for i in range(ny):
        d2 += ((K[1, i] - K[0, i]) / (atol + rtol * abs(y[i]))) ** 2
    d2 = math.sqrt(d2 / ny) / h
    if max(d1, d2) <= 1e-15:
        h1 = max(1e-6, h * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** 0.2
    h = min(100 * h, h1, h_max)

    n_steps = 0
    n_rej = 0
    status = OK
    while count < N:
        if n_steps + n_rej >= max_steps:
            status = MAX_STEPS
            break
        h = min(h, h_max)
        if t + h > t_end:
            h = t_end - t
        h_min = 10.0 * 2.220446049250313e-16 * max(abs(t), 1.0)
        if not (h >= h_min):  # also catches a NaN step (a non-finite derivative)
            status = STEP_UNDERFLOW
            break
        _stages(DP_A, DP_C, t, y, h, L, W, _closed_loop)  # K[0] holds f(t, y): first same as last
        err = _dp_error(h, y, y_new, K, rtol, atol)
        if err <= 1.0:
            count = _dp_dense(t, h, y, K, t_out, T_out, Y_out, count)
            t = t + h
            for i in range(ny):
                y[i] = y_new[i]
                K[0, i] = K[6, i]
            n_steps += 1
            if _out_of_bounds(y, bound):
                status = DIVERGED
                break
        else:
            n_rej += 1
        h = h * _dp_factor(err)
    if status != OK:
        # keep the last state reached, so a diverging run shows how it diverged
        count = _record(t, y, T_out, Y_out, count)
    return status, count, n_steps, n_rej
