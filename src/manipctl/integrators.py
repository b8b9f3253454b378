"""Compiled closed-loop integrators: adaptive-step and fixed-step schemes.

The state is ``y = [q (n), dq (n), z (nz)]``: the plant and the controller's own
state integrated as one ODE. The right-hand side is composed here from the plant's
model kernels (forward dynamics, Eq. 3), the controller's law and the reference,
all passed as function pointers, so each integrator below is compiled once and
cached for every plant, law and reference.

Schemes
-------
``integrate_adaptive``
    Dormand-Prince 5(4) with error control on every component of y and Shampine's
    4th-order dense output onto the output grid (the scheme of MATLAB's ode45 and
    SciPy's RK45).
``integrate_rk4``
    Classic fixed-step RK4, the law evaluated at every stage.
``integrate_zoh``
    A digital controller: at each sample the law is evaluated once, u is held for
    the sample period while the plant is integrated with RK4 sub-steps, and the
    controller state is updated by forward Euler, ``z_{k+1} = z_k + T dz_k``
    (what a controller running at that rate computes).

Every integrator stops when the state stops being finite or leaves ``|y_i| <=
bound``, and returns the samples computed so far plus the last state reached.

Return value: ``(status, count, n_steps, n_rejected)`` where the first ``count``
rows of ``T_out``/``Y_out`` are valid.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from . import kernel_types as kt

OK = 0
DIVERGED = 1
MAX_STEPS = 2
STEP_UNDERFLOW = 3
STATUS = {OK: "ok", DIVERGED: "diverged", MAX_STEPS: "max_steps", STEP_UNDERFLOW: "step_underflow"}

# Dormand-Prince 5(4) tableau
C2, C3, C4, C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
E1, E3, E4, E5, E6, E7 = (
    -71 / 57600,
    71 / 16695,
    -71 / 1920,
    17253 / 339200,
    -22 / 525,
    1 / 40,
)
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


@njit(cache=True, error_model="numpy", inline="always")
def _solve_spd(A, b, out):
    """Solve A out = b for symmetric positive definite A (n, n), in place on A.

    Returns False (and NaNs in ``out``) if A is not positive definite.
    """
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:
            for i in range(n):
                out[i] = np.nan
            return False
        d = math.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for i in range(n):  # L w = b
        s = b[i]
        for k in range(i):
            s -= A[i, k] * out[k]
        out[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T out = w
        s = out[i]
        for k in range(i + 1, n):
            s -= A[k, i] * out[k]
        out[i] = s / A[i, i]
    return True


WORKSPACE = types.Tuple(
    (
        kt.vec,
        kt.vec,
        kt.vec,
        kt.vec,
        kt.vec,
        kt.vec,
        kt.mat,
        kt.vec,
        kt.vec,
    )  # q dq z ref x dx J u dz
    + (kt.mat, kt.mat, kt.mat, kt.vec, kt.vec)  # M C D b ddq
    + (kt.mat, kt.vec, kt.vec, kt.vec)  # K (7, ny) stages, y, y_new, y_stage
    + (kt.vec,)  # the law's scratch space
)


def workspace(n: int, m: int, nref: int, ny: int, nw: int = 0) -> tuple:
    """Every buffer an integrator needs, allocated here, in Python.

    The integrators are compiled without numba's reference counting (``_nrt=False``),
    which makes them about three times faster: each array passed to a kernel
    pointer otherwise costs atomic incref/decref operations. Such code must not
    allocate, so the buffers come from here. ``m = 0`` skips the task-space
    measurement during integration (for laws that do not read x); ``nw`` is the
    size of the law's scratch space (``Controller.work_size``).
    """
    nz = ny - 2 * n
    e = np.empty
    return (
        e(n),
        e(n),
        e(nz),
        e(nref),
        e(m),
        e(m),
        e((m, n)),
        e(n),
        e(nz),
        e((n, n)),
        e((n, n)),
        e((n, n)),
        e(n),
        e(n),
        e((7, ny)),
        e(ny),
        e(ny),
        e(ny),
        np.full(nw, np.nan),  # NaN: a law's cache key never matches at the start
    )


_FAST = {"cache": True, "error_model": "numpy", "_nrt": False}


@njit(cache=True, inline="always")
def _forward_dynamics(q, dq, u, plant, pp, M, C, D, b, ddq):
    """Eq. 3 solved for ddq with the plant's own model."""
    n = q.shape[0]
    plant[kt.INERTIA](q, pp, M)
    plant[kt.CORIOLIS](q, dq, pp, C)
    plant[kt.DAMPING](q, pp, D)
    plant[kt.GRAVITY](q, pp, b)
    for i in range(n):
        s = u[i] - b[i]
        for j in range(n):
            s -= (C[i, j] + D[i, j]) * dq[j]
        b[i] = s
    _solve_spd(M, b, ddq)


@njit(cache=True, inline="always")
def _unpack(y, n, q, dq, z):
    for i in range(n):
        q[i] = y[i]
        dq[i] = y[n + i]
    for i in range(z.shape[0]):
        z[i] = y[2 * n + i]


@njit(cache=True, inline="always")
def _law_at(
    t, y, n, plant, pp, ctrl, mp, law, gains, ref_fn, rp, q, dq, z, ref, x, dx, J, u, dz, w
):
    """Reference, true measurement (x = h(q), dx = J(q) dq) and the law at (t, y).
    Leaves q, dq, z unpacked from y, u and dz filled. A workspace with m = 0
    skips the measurement (for laws that do not read x)."""
    _unpack(y, n, q, dq, z)
    ref_fn(t, rp, ref)
    if x.shape[0] > 0:
        plant[kt.FKINE](q, pp, x)
        plant[kt.JACOBIAN](q, pp, J)
        for i in range(x.shape[0]):
            s = 0.0
            for j in range(n):
                s += J[i, j] * dq[j]
            dx[i] = s
    law(t, q, dq, x, dx, z, ref, gains, ctrl, mp, w, u, dz)


@njit(cache=True, inline="always")
def _closed_loop(
    t,
    y,
    n,
    plant,
    pp,
    ctrl,
    mp,
    law,
    gains,
    ref_fn,
    rp,
    q,
    dq,
    z,
    ref,
    x,
    dx,
    J,
    u,
    dz,
    w,
    M,
    C,
    D,
    b,
    ddq,
    dy,
):
    """dy/dt of the closed loop: [dq, ddq (Eq. 3), dz (the law)]."""
    _law_at(t, y, n, plant, pp, ctrl, mp, law, gains, ref_fn, rp, q, dq, z, ref, x, dx, J, u, dz, w)
    _forward_dynamics(q, dq, u, plant, pp, M, C, D, b, ddq)
    for i in range(n):
        dy[i] = dq[i]
        dy[n + i] = ddq[i]
    for i in range(dz.shape[0]):
        dy[2 * n + i] = dz[i]


@njit(cache=True, inline="always")
def _held_plant(y, n, u, plant, pp, q, dq, M, C, D, b, ddq, dy):
    """dy/dt with u held and z frozen (sample-and-hold)."""
    for i in range(n):
        q[i] = y[i]
        dq[i] = y[n + i]
    _forward_dynamics(q, dq, u, plant, pp, M, C, D, b, ddq)
    for i in range(n):
        dy[i] = dq[i]
        dy[n + i] = ddq[i]
    for i in range(2 * n, y.shape[0]):
        dy[i] = 0.0


@njit(cache=True, inline="always")
def _copy(src, dst):
    """dst[:] = src, written out: slice assignment needs numba's runtime."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True, inline="always")
def _out_of_bounds(y, bound):
    for i in range(y.shape[0]):
        v = y[i]
        if not (abs(v) <= bound):  # also catches NaN
            return True
    return False


_SIM_ARGS = (
    kt.MODEL,
    kt.vec,
    kt.MODEL,
    kt.vec,
    kt.LAW,
    kt.vec,
    kt.REFERENCE,
    kt.vec,  # loop pieces
    kt.i8,
    kt.i8,
    kt.i8,  # n, m, nref
    kt.vec,
    kt.vec,  # y0, t_out
)
_SIM_RET = types.UniTuple(kt.i8, 4)

ADAPTIVE_SIG = _SIM_RET(*_SIM_ARGS, kt.f8, kt.f8, kt.f8, kt.i8, kt.f8, kt.vec, kt.mat, WORKSPACE)


@njit(ADAPTIVE_SIG, **_FAST)
def integrate_adaptive(
    plant,
    pp,
    ctrl,
    mp,
    law,
    gains,
    ref_fn,
    rp,
    n,
    m,
    nref,
    y0,
    t_out,
    rtol,
    atol,
    h_max,
    max_steps,
    bound,
    T_out,
    Y_out,
    W,
):
    ny = y0.shape[0]
    N = t_out.shape[0]
    q, dq, z, ref, x, dx, J, u, dz, M, C, D, b, ddq, K, y, y_new, y_stage, w = W
    _copy(y0, y)
    t = t_out[0]
    t_end = t_out[N - 1]
    T_out[0] = t
    _copy(y, Y_out[0])
    count = 1
    if N == 1:
        return OK, count, 0, 0
    if _out_of_bounds(y, bound):
        return DIVERGED, count, 0, 0
    _closed_loop(
        t,
        y,
        n,
        plant,
        pp,
        ctrl,
        mp,
        law,
        gains,
        ref_fn,
        rp,
        q,
        dq,
        z,
        ref,
        x,
        dx,
        J,
        u,
        dz,
        w,
        M,
        C,
        D,
        b,
        ddq,
        K[0],
    )

    # initial step (Hairer, Norsett & Wanner, II.4)
    d0 = 0.0
    d1 = 0.0
    for i in range(ny):
        sc = atol + rtol * abs(y[i])
        d0 += (y[i] / sc) ** 2
        d1 += (K[0, i] / sc) ** 2
    d0 = math.sqrt(d0 / ny)
    d1 = math.sqrt(d1 / ny)
    h = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h = min(h, h_max, t_end - t)
    for i in range(ny):
        y_stage[i] = y[i] + h * K[0, i]
    _closed_loop(
        t + h,
        y_stage,
        n,
        plant,
        pp,
        ctrl,
        mp,
        law,
        gains,
        ref_fn,
        rp,
        q,
        dq,
        z,
        ref,
        x,
        dx,
        J,
        u,
        dz,
        w,
        M,
        C,
        D,
        b,
        ddq,
        K[1],
    )
    d2 = 0.0
    for i in range(ny):
        sc = atol + rtol * abs(y[i])
        d2 += ((K[1, i] - K[0, i]) / sc) ** 2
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
        # stages 2..7 (K[0] holds f(t, y), first same as last)
        for i in range(ny):
            y_stage[i] = y[i] + h * A21 * K[0, i]
        _closed_loop(
            t + C2 * h,
            y_stage,
            n,
            plant,
            pp,
            ctrl,
            mp,
            law,
            gains,
            ref_fn,
            rp,
            q,
            dq,
            z,
            ref,
            x,
            dx,
            J,
            u,
            dz,
            w,
            M,
            C,
            D,
            b,
            ddq,
            K[1],
        )
        for i in range(ny):
            y_stage[i] = y[i] + h * (A31 * K[0, i] + A32 * K[1, i])
        _closed_loop(
            t + C3 * h,
            y_stage,
            n,
            plant,
            pp,
            ctrl,
            mp,
            law,
            gains,
            ref_fn,
            rp,
            q,
            dq,
            z,
            ref,
            x,
            dx,
            J,
            u,
            dz,
            w,
            M,
            C,
            D,
            b,
            ddq,
            K[2],
        )
        for i in range(ny):
            y_stage[i] = y[i] + h * (A41 * K[0, i] + A42 * K[1, i] + A43 * K[2, i])
        _closed_loop(
            t + C4 * h,
            y_stage,
            n,
            plant,
            pp,
            ctrl,
            mp,
            law,
            gains,
            ref_fn,
            rp,
            q,
            dq,
            z,
            ref,
            x,
            dx,
            J,
            u,
            dz,
            w,
            M,
            C,
            D,
            b,
            ddq,
            K[3],
        )
        for i in range(ny):
            y_stage[i] = y[i] + h * (A51 * K[0, i] + A52 * K[1, i] + A53 * K[2, i] + A54 * K[3, i])
        _closed_loop(
            t + C5 * h,
            y_stage,
            n,
            plant,
            pp,
            ctrl,
            mp,
            law,
            gains,
            ref_fn,
            rp,
            q,
            dq,
            z,
            ref,
            x,
            dx,
            J,
            u,
            dz,
            w,
            M,
            C,
            D,
            b,
            ddq,
            K[4],
        )
        for i in range(ny):
            y_stage[i] = y[i] + h * (
                A61 * K[0, i] + A62 * K[1, i] + A63 * K[2, i] + A64 * K[3, i] + A65 * K[4, i]
            )
        _closed_loop(
            t + h,
            y_stage,
            n,
            plant,
            pp,
            ctrl,
            mp,
            law,
            gains,
            ref_fn,
            rp,
            q,
            dq,
            z,
            ref,
            x,
            dx,
            J,
            u,
            dz,
            w,
            M,
            C,
            D,
            b,
            ddq,
            K[5],
        )
        for i in range(ny):
            y_new[i] = y[i] + h * (
                B1 * K[0, i] + B3 * K[2, i] + B4 * K[3, i] + B5 * K[4, i] + B6 * K[5, i]
            )
        _closed_loop(
            t + h,
            y_new,
            n,
            plant,
            pp,
            ctrl,
            mp,
            law,
            gains,
            ref_fn,
            rp,
            q,
            dq,
            z,
            ref,
            x,
            dx,
            J,
            u,
            dz,
            w,
            M,
            C,
            D,
            b,
            ddq,
            K[6],
        )
        err = 0.0
        for i in range(ny):
            e = h * (
                E1 * K[0, i]
                + E3 * K[2, i]
                + E4 * K[3, i]
                + E5 * K[4, i]
                + E6 * K[5, i]
                + E7 * K[6, i]
            )
            sc = atol + rtol * max(abs(y[i]), abs(y_new[i]))
            err += (e / sc) ** 2
        err = math.sqrt(err / ny)
        if err <= 1.0:
            t_new = t + h
            # dense output onto every grid time inside (t, t_new]
            while count < N and t_out[count] <= t_new + 1e-12 * max(1.0, abs(t_new)):
                th = (t_out[count] - t) / h
                if th > 1.0:
                    th = 1.0
                th2 = th * th
                th3 = th2 * th
                th4 = th3 * th
                for i in range(ny):
                    acc = 0.0
                    for s in range(7):
                        acc += K[s, i] * (
                            DENSE_P[s, 0] * th
                            + DENSE_P[s, 1] * th2
                            + DENSE_P[s, 2] * th3
                            + DENSE_P[s, 3] * th4
                        )
                    Y_out[count, i] = y[i] + h * acc
                T_out[count] = t_out[count]
                count += 1
            t = t_new
            for i in range(ny):
                y[i] = y_new[i]
                K[0, i] = K[6, i]
            n_steps += 1
            if _out_of_bounds(y, bound):
                status = DIVERGED
                break
            fac = 10.0 if err == 0.0 else min(10.0, 0.9 * err ** (-0.2))
            h = h * fac
        else:
            n_rej += 1
            if err != err:  # NaN: the trial state blew up
                h = h * 0.2
            else:
                h = h * max(0.2, 0.9 * err ** (-0.2))
    if status != OK:
        # keep the last state reached, so a diverging run shows how it diverged
        T_out[count] = t
        _copy(y, Y_out[count])
        count += 1
    return status, count, n_steps, n_rej


FIXED_SIG = _SIM_RET(*_SIM_ARGS, kt.f8, kt.i8, kt.i8, kt.f8, kt.vec, kt.mat, WORKSPACE)


@njit(**_FAST)
def _rk4_step(t, y, h, n, plant, pp, ctrl, mp, law, gains, ref_fn, rp, W, K, y_stage, hold):
    """One RK4 step in place on y. With ``hold``, u (W[7]) is held and z frozen
    (sample-and-hold); otherwise the law runs at every stage."""
    ny = y.shape[0]
    q, dq, z, ref, x, dx, J, u, dz, M, C, D, b, ddq, _K, _y, _yn, _ys, w = W
    for s in range(4):
        if s == 0:
            for i in range(ny):
                y_stage[i] = y[i]
            ts = t
        elif s < 3:
            for i in range(ny):
                y_stage[i] = y[i] + 0.5 * h * K[s - 1, i]
            ts = t + 0.5 * h
        else:
            for i in range(ny):
                y_stage[i] = y[i] + h * K[2, i]
            ts = t + h
        if hold:
            _held_plant(y_stage, n, u, plant, pp, q, dq, M, C, D, b, ddq, K[s])
        else:
            _closed_loop(
                ts,
                y_stage,
                n,
                plant,
                pp,
                ctrl,
                mp,
                law,
                gains,
                ref_fn,
                rp,
                q,
                dq,
                z,
                ref,
                x,
                dx,
                J,
                u,
                dz,
                w,
                M,
                C,
                D,
                b,
                ddq,
                K[s],
            )
    for i in range(ny):
        y[i] += h / 6.0 * (K[0, i] + 2.0 * K[1, i] + 2.0 * K[2, i] + K[3, i])


@njit(cache=True, inline="always")
def _sensed_law(
    k, t, y, n, plant, pp, ctrl, mp, law, gains, ref_fn, rp, W, sensor, noise, hist, sb
):
    """Sample k of the sensor (module sensors) and the law on what it measured."""
    q, dq, z, ref, x, dx, J, u, dz = W[:9]
    w = W[18]
    m = x.shape[0]
    _unpack(y, n, q, dq, z)
    ref_fn(t, rp, ref)
    delay = int(sensor[0])
    kind = int(sensor[1])
    a = sensor[2]
    D = delay + 1
    plant[kt.FKINE](q, pp, x)  # the true position now ...
    for i in range(m):
        hist[k % D, i] = x[i]
    for i in range(m):  # ... and what the sensor reports: delayed, noisy
        x[i] = hist[(k - delay) % D, i] + noise[k, i]  # before sample 0: x(0)
    if kind == 0:
        plant[kt.JACOBIAN](q, pp, J)
        for i in range(m):
            s = 0.0
            for j in range(n):
                s += J[i, j] * dq[j]
            dx[i] = s
    else:
        T = sb[3 * m]
        for i in range(m):
            raw = (x[i] - sb[i]) / T
            sb[i] = x[i]
            if kind == 1:
                dx[i] = raw
            else:
                sb[m + i] = a * sb[m + i] + (1.0 - a) * raw
                if kind == 2:
                    dx[i] = sb[m + i]
                else:
                    sb[2 * m + i] = a * sb[2 * m + i] + (1.0 - a) * sb[m + i]
                    dx[i] = sb[2 * m + i]
    law(t, q, dq, x, dx, z, ref, gains, ctrl, mp, w, u, dz)


@njit(cache=True, inline="always")
def _NO_SENSOR(W, Y_out):
    """Stand-ins for the sensor arrays of :func:`_fixed` when there is no sensor
    (never read; this code may not allocate)."""
    return W[3], Y_out, Y_out, W[3], Y_out, Y_out, Y_out


@njit(**_FAST)
def _fixed(
    plant, pp, ctrl, mp, law, gains, ref_fn, rp, n, m, nref, y0, t_out, h, substeps, every,
    bound, T_out, Y_out, hold, W, use_sensor, sensor, noise, hist, sb, U_rec, XM, DXM,
):  # fmt: skip
    """The fixed-step loop of all three schemes. ``hold``: the law once per period,
    u held over ``substeps`` RK4 steps of the plant, z by forward Euler; otherwise
    RK4 of the whole loop. ``use_sensor`` (with ``hold``): the law reads the sensor
    of :func:`_sensed_law`, and what it saw and applied is recorded at every output
    sample (the sensor arrays are not touched otherwise)."""
    ny = y0.shape[0]
    N = t_out.shape[0]
    q, dq, z, ref, x, dx, J, u, dz, M, C, D, b, ddq = W[:14]
    w = W[18]
    K = W[14]
    y = W[15]
    y_stage = W[17]
    _copy(y0, y)
    t0 = t_out[0]
    T_out[0] = t0
    _copy(y, Y_out[0])
    count = 1
    steps = (N - 1) * every
    status = OK
    t = t0
    done = 0
    if _out_of_bounds(y, bound):
        return DIVERGED, count, 0, 0
    for k in range(steps + 1):
        t = t0 + k * h
        if use_sensor:
            _sensed_law(
                k, t, y, n, plant, pp, ctrl, mp, law, gains, ref_fn, rp, W, sensor, noise, hist, sb
            )
            if k % every == 0:  # a recorded sample: what the controller saw and did
                r = k // every
                for i in range(n):
                    U_rec[r, i] = u[i]
                for i in range(m):
                    XM[r, i] = x[i]
                    DXM[r, i] = dx[i]
        if k == steps:
            break
        done = k + 1
        if hold:
            if not use_sensor:
                _law_at(
                    t,
                    y,
                    n,
                    plant,
                    pp,
                    ctrl,
                    mp,
                    law,
                    gains,
                    ref_fn,
                    rp,
                    q,
                    dq,
                    z,
                    ref,
                    x,
                    dx,
                    J,
                    u,
                    dz,
                    w,
                )
            hs = h / substeps
            for s in range(substeps):
                _rk4_step(
                    t + s * hs,
                    y,
                    hs,
                    n,
                    plant,
                    pp,
                    ctrl,
                    mp,
                    law,
                    gains,
                    ref_fn,
                    rp,
                    W,
                    K,
                    y_stage,
                    True,
                )
            for i in range(2 * n, ny):
                y[i] += h * dz[i - 2 * n]  # forward Euler, as the digital controller does
        else:
            _rk4_step(t, y, h, n, plant, pp, ctrl, mp, law, gains, ref_fn, rp, W, K, y_stage, False)
        t = t0 + (k + 1) * h
        if (k + 1) % every == 0:
            T_out[count] = t
            _copy(y, Y_out[count])
            count += 1
        if _out_of_bounds(y, bound):
            status = DIVERGED
            break
    if status != OK and T_out[count - 1] != t:
        T_out[count] = t
        _copy(y, Y_out[count])
        count += 1
    return status, count, done, 0


@njit(FIXED_SIG, **_FAST)
def integrate_rk4(
    plant,
    pp,
    ctrl,
    mp,
    law,
    gains,
    ref_fn,
    rp,
    n,
    m,
    nref,
    y0,
    t_out,
    h,
    substeps,
    every,
    bound,
    T_out,
    Y_out,
    W,
):
    """Fixed-step RK4 of the whole closed loop, step h; a sample every ``every``
    steps. (``substeps`` is unused here; the signature is shared with zoh.)"""
    return _fixed(
        plant,
        pp,
        ctrl,
        mp,
        law,
        gains,
        ref_fn,
        rp,
        n,
        m,
        nref,
        y0,
        t_out,
        h,
        1,
        every,
        bound,
        T_out,
        Y_out,
        False,
        W,
        False,
        *_NO_SENSOR(W, Y_out),
    )


@njit(FIXED_SIG, **_FAST)
def integrate_zoh(
    plant,
    pp,
    ctrl,
    mp,
    law,
    gains,
    ref_fn,
    rp,
    n,
    m,
    nref,
    y0,
    t_out,
    h,
    substeps,
    every,
    bound,
    T_out,
    Y_out,
    W,
):
    """Sample-and-hold at period h: the law once per sample, u held, the plant by
    ``substeps`` RK4 steps, z by forward Euler."""
    return _fixed(
        plant,
        pp,
        ctrl,
        mp,
        law,
        gains,
        ref_fn,
        rp,
        n,
        m,
        nref,
        y0,
        t_out,
        h,
        substeps,
        every,
        bound,
        T_out,
        Y_out,
        True,
        W,
        False,
        *_NO_SENSOR(W, Y_out),
    )


SENSOR_SIG = _SIM_RET(
    *_SIM_ARGS,
    kt.f8,
    kt.i8,
    kt.i8,
    kt.f8,
    kt.vec,
    kt.mat,
    WORKSPACE,
    kt.vec,  # sensor: [delay, derivative code, a]
    kt.mat,  # noise (steps + 1, m)
    kt.mat,  # history of true positions (delay + 1, m)
    kt.vec,  # [x_prev (m), v1 (m), v2 (m)]
    kt.mat,  # U_rec (N, n): the torque applied at each recorded sample
    kt.mat,  # XM (N, m): the measured position there
    kt.mat,  # DXM (N, m): the estimated velocity there
)


@njit(SENSOR_SIG, **_FAST)
def integrate_zoh_sensor(
    plant,
    pp,
    ctrl,
    mp,
    law,
    gains,
    ref_fn,
    rp,
    n,
    m,
    nref,
    y0,
    t_out,
    h,
    substeps,
    every,
    bound,
    T_out,
    Y_out,
    W,
    sensor,
    noise,
    hist,
    sb,
    U_rec,
    XM,
    DXM,
):
    """Sample-and-hold at period h with the law fed by a sensor (module sensors):
    u held, the plant by ``substeps`` RK4 steps, z by forward Euler. The applied
    torque and the measurements are recorded at every output sample.

    ``hist`` must hold the initial position in every row, and ``sb`` =
    [x(0) (m), v(0) (m), v(0) (m), h]."""
    return _fixed(
        plant, pp, ctrl, mp, law, gains, ref_fn, rp, n, m, nref, y0, t_out, h, substeps, every,
        bound, T_out, Y_out, True, W, True, sensor, noise, hist, sb, U_rec, XM, DXM,
    )  # fmt: skip


@njit(kt.LYAPUNOV_SIG, cache=True, error_model="numpy")
def no_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """Stand-in for a controller without a Lyapunov function."""
    return np.nan


OUTPUTS_SIG = types.void(
    kt.MODEL,
    kt.vec,
    kt.MODEL,
    kt.vec,
    kt.LAW,
    kt.vec,
    kt.REFERENCE,
    kt.vec,
    kt.i8,
    kt.i8,
    kt.i8,
    kt.LYAPUNOV,
    kt.vec,
    kt.vec,
    kt.mat,
    kt.i8,
    kt.mat,
    kt.mat,
    kt.mat,
    kt.mat,
    kt.mat,
    kt.vec,
    WORKSPACE,
)


@njit(OUTPUTS_SIG, **_FAST)
def evaluate_outputs(
    plant,
    pp,
    ctrl,
    mp,
    law,
    gains,
    ref_fn,
    rp,
    n,
    m,
    nref,
    lyap,
    truth,
    T,
    Y,
    count,
    U,
    X,
    DX,
    REF,
    DZ,
    V,
    W,
):
    """At each recorded sample, recompute the reference, the true measurement, the
    torque and dz (the law at the recorded state, so u is exactly consistent), and
    V with the true plant."""
    ny = Y.shape[1]
    q, dq, z, ref, x, dx, J, u, dz, M, C, D, b, ddq = W[:14]
    w = W[18]
    for k in range(count):
        _law_at(
            T[k],
            Y[k],
            n,
            plant,
            pp,
            ctrl,
            mp,
            law,
            gains,
            ref_fn,
            rp,
            q,
            dq,
            z,
            ref,
            x,
            dx,
            J,
            u,
            dz,
            w,
        )
        for i in range(n):
            U[k, i] = u[i]
        for i in range(m):
            X[k, i] = x[i]
            DX[k, i] = dx[i]
        for i in range(nref):
            REF[k, i] = ref[i]
        for i in range(ny - 2 * n):
            DZ[k, i] = dz[i]
        V[k] = lyap(T[k], q, dq, x, dx, z, ref, gains, plant, pp, truth)
