"""The fixed-step schemes: classic RK4 with the law at every stage
(:func:`integrate_rk4`, the tableau ``RK4_A``, ``RK4_B``, ``RK4_C``) and the digital
controller, u held over each sample period while the plant takes RK4 sub-steps
(:func:`integrate_zoh`), with a task-space sensor (:func:`integrate_zoh_sensor`)."""

from __future__ import annotations

import numpy as np

from ... import kernel_types as kt
from ..sensors import SENSOR_A, SENSOR_DELAY, SENSOR_KIND, filter_state
from .dormand_prince import _SIM_RET
from .loop import (
    _ENTRY,
    _FAST,
    DIVERGED,
    LOOP,
    OK,
    WORK,
    _closed_loop,
    _copy,
    _held_plant,
    _measure,
    _out_of_bounds,
    _record,
    _stages,
    _task_velocity,
    _unpack,
    controller_period,
    loop_state,
)

# classic RK4
RK4_C = np.array([0.0, 0.5, 0.5, 1.0])


RK4_A = np.array(
    [[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
)


RK4_B = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])


@kt.jit(cache=True, inline="always")
def _rk4_step(t, y, h, L, W, f):
    """One RK4 step of dy/dt = f in place on y (the RK4 tableau): f is
    :func:`_closed_loop` (the law at every stage) or :func:`_held_plant`
    (sample-and-hold)."""
    K = W.K
    f(t, y, L, W, K[0])
    _stages(RK4_A, RK4_C, t, y, h, L, W, f)
    for i in range(y.shape[0]):
        acc = 0.0
        for s in range(4):
            acc += RK4_B[s] * K[s, i]
        y[i] += h * acc


@kt.jit(cache=True, inline="always")
def _sense(k, y, L, W, sensor, noise, hist, sb):
    """Sample k of the sensor (module sensors): W.q, W.dq, W.z unpacked from y and
    W.x, W.dx what the sensor reports (delayed, noisy, the chosen velocity estimate)."""
    q, x, dx = W.q, W.x, W.dx
    m = x.shape[0]
    _unpack(y, L, W)
    delay, kind, a = int(sensor[SENSOR_DELAY]), int(sensor[SENSOR_KIND]), sensor[SENSOR_A]
    D = delay + 1
    L.plant[kt.FKINE](q, L.pp, x)  # the true position now ...
    for i in range(m):
        hist[k % D, i] = x[i]
    for i in range(m):  # ... and what the sensor reports: delayed, noisy
        x[i] = hist[(k - delay) % D, i] + noise[k, i]  # before sample 0: x(0)
    if kind == 0:
        _task_velocity(L, W)  # the true velocity (the position is the sensor's)
    else:
        last, v1, v2, T = filter_state(sb, m)
        for i in range(m):
            raw = (x[i] - last[i]) / T
            last[i] = x[i]
            if kind == 1:
                dx[i] = raw
            else:
                v1[i] = a * v1[i] + (1.0 - a) * raw
                if kind == 2:
                    dx[i] = v1[i]
                else:
                    v2[i] = a * v2[i] + (1.0 - a) * v1[i]
                    dx[i] = v2[i]


@kt.jit(cache=True, inline="always")
def _digital_sample(k, t, h, every, y, L, W, use_sensor, sensor, noise, hist, sb, U_rec, XM, DXM):
    """Sample k of a digital controller (the loops of ``integrate_zoh`` and of the
    plant schemes): the measurement (true, or the sensor's of :func:`_sense`), one
    :func:`controller_period`, and with a sensor, at a recorded sample, what it saw
    and applied (U_rec, XM, DXM row k // every)."""
    if use_sensor:
        _sense(k, y, L, W, sensor, noise, hist, sb)
    else:
        _measure(y, L, W)
    controller_period(t, h, W.q, W.dq, W.x, W.dx, W.z, L.law, L.ctrl, L.mp, L.gains,
                      L.ref_fn, L.rp, W.ref, W.w, W.u, W.dz)  # fmt: skip
    if use_sensor and k % every == 0:
        r = k // every
        for i in range(L.n):
            U_rec[r, i] = W.u[i]
        for i in range(W.x.shape[0]):
            XM[r, i] = W.x[i]
            DXM[r, i] = W.dx[i]


@kt.jit(cache=True, inline="always")
def _NO_SENSOR(W, Y_out):
    """Stand-ins for the sensor arrays of :func:`_fixed` when there is no sensor
    (never read; this code may not allocate)."""
    return W.ref, Y_out, Y_out, W.ref, Y_out, Y_out, Y_out


@kt.jit(cache=True, inline="always")  # the body of _held and _whole, one each
def _fixed(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, hold,
           use_sensor, sensor, noise, hist, sb, U_rec, XM, DXM):  # fmt: skip
    """The fixed-step loop of all three schemes. ``hold``: one
    :func:`controller_period` per period (the law once, z by forward Euler), u held
    over ``substeps`` RK4 steps of the plant; otherwise RK4 of the whole loop.
    ``use_sensor`` (with ``hold``): the law reads the sensor of :func:`_sense`, and
    what it saw and applied is recorded at every output sample (the sensor arrays
    are not touched otherwise)."""
    n = L.n
    N = t_out.shape[0]
    y = W.y
    _copy(y0, y)
    t0 = t_out[0]
    count = _record(t0, y, T_out, Y_out, 0)
    steps = (N - 1) * every
    status = OK
    t = t0
    done = 0
    if _out_of_bounds(y, bound):
        return DIVERGED, count, 0, 0
    for k in range(steps + 1):
        t = t0 + k * h
        if hold:  # the digital controller: sample, law, z by forward Euler
            _digital_sample(k, t, h, every, y, L, W, use_sensor, sensor, noise, hist, sb, U_rec, XM, DXM)
        if k == steps:
            break
        done = k + 1
        if hold:
            z_next = loop_state(y, n)[2]
            for i in range(z_next.shape[0]):
                z_next[i] = W.z[i]  # z_{k+1}, held by the plant's sub-steps
            hs = h / substeps
            for s in range(substeps):
                _rk4_step(t + s * hs, y, hs, L, W, _held_plant)
        else:
            _rk4_step(t, y, h, L, W, _closed_loop)
        t = t0 + (k + 1) * h
        if (k + 1) % every == 0:
            count = _record(t, y, T_out, Y_out, count)
        if _out_of_bounds(y, bound):
            status = DIVERGED
            break
    if status != OK and T_out[count - 1] != t:
        count = _record(t, y, T_out, Y_out, count)
    return status, count, done, 0


@kt.kernel(None, **_FAST)  # use_sensor: a runtime flag (zoh with and without a sensor)
def _held(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out,
          use_sensor, sensor, noise, hist, sb, U_rec, XM, DXM):  # fmt: skip
    """:func:`_fixed` for a digital controller (u held over the period): one
    compilation for ``integrate_zoh`` and ``integrate_zoh_sensor``."""
    return _fixed(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, True,
                  use_sensor, sensor, noise, hist, sb, U_rec, XM, DXM)  # fmt: skip


FIXED_SIG = _SIM_RET(LOOP, WORK, kt.vec, kt.vec, kt.f8, kt.i8, kt.i8, kt.f8, kt.vec, kt.mat)


@kt.kernel(FIXED_SIG, **_ENTRY)
def integrate_rk4(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out):
    """Fixed-step RK4 of the whole closed loop, step h; a sample every ``every``
    steps. (``substeps`` is unused here; the signature is shared with zoh.)"""
    sensor, noise, hist, sb, U_rec, XM, DXM = _NO_SENSOR(W, Y_out)  # (inlining takes no *args)
    return _fixed(L, W, y0, t_out, h, 1, every, bound, T_out, Y_out, False, False,
                  sensor, noise, hist, sb, U_rec, XM, DXM)  # fmt: skip


@kt.kernel(FIXED_SIG, **_ENTRY)
def integrate_zoh(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out):
    """Sample-and-hold at period h: one :func:`controller_period` per sample, u
    held, the plant by ``substeps`` RK4 steps."""
    return _held(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, False,
                 *_NO_SENSOR(W, Y_out))  # fmt: skip


SENSOR_SIG = _SIM_RET(
    *FIXED_SIG.args,
    kt.vec,  # sensor: [delay, derivative code, a]
    kt.mat,  # noise (steps + 1, m)
    kt.mat,  # history of true positions (delay + 1, m)
    kt.vec,  # [x_prev (m), v1 (m), v2 (m), h]
    kt.mat,  # U_rec (N, n): the torque applied at each recorded sample
    kt.mat,  # XM (N, m): the measured position there
    kt.mat,  # DXM (N, m): the estimated velocity there
)


@kt.kernel(SENSOR_SIG, **_ENTRY)
def integrate_zoh_sensor(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out,
                         sensor, noise, hist, sb, U_rec, XM, DXM):  # fmt: skip
    """Sample-and-hold at period h with the law fed by a sensor (module sensors):
    u held, the plant by ``substeps`` RK4 steps, z by forward Euler. The applied
    torque and the measurements are recorded at every output sample.

    ``hist`` must hold the initial position in every row, and ``sb`` =
    ``sensors.filter_start(x0, v0, h)``."""
    return _held(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, True,
                  sensor, noise, hist, sb, U_rec, XM, DXM)  # fmt: skip
