"""Compiled closed-loop integrators: adaptive-step and fixed-step schemes.

The state is ``y = [q (n), dq (n), z (nz)]``: the plant and the controller's own
state integrated as one ODE. The right-hand side is composed here from the plant's
model kernels (forward dynamics, Eq. 3), the controller's law and the reference,
all passed as function pointers, so each integrator below is compiled once and
cached for every plant, law and reference.

Every integrator takes two bundles: a :class:`Loop` (the compiled pieces of the
closed loop: the plant's and the controller's model kernels with their parameters,
the law with its gains, the reference with its parameters, and n) and a
:class:`Work` (every buffer, allocated once in Python by :func:`workspace`).

Schemes
-------
``integrate_adaptive``
    Dormand-Prince 5(4) with error control on every component of y and Shampine's
    4th-order dense output onto the output grid (the scheme of MATLAB's ode45 and
    SciPy's RK45). The stages are driven by the tableau ``DP_A``, ``DP_C``,
    ``DP_E``, ``DENSE_P``; a new explicit scheme is a new table.
``integrate_rk4``
    Classic fixed-step RK4 (the tableau ``RK4_A``, ``RK4_B``, ``RK4_C``), the law
    evaluated at every stage.
``integrate_zoh``
    A digital controller: at each sample :func:`controller_period` evaluates the
    law once and advances the controller state by forward Euler,
    ``z_{k+1} = z_k + T dz_k`` (what a controller running at that rate computes),
    and u is held for the sample period while the plant is integrated with RK4
    sub-steps. :class:`~manipctl.realtime.StepController` (and through it the
    MuJoCo loop) calls the same :func:`controller_period`, so the three agree by
    construction.

``integrate_stiff``
    The Rosenbrock method Rodas5P (order 5, L-stable, linearly implicit, a new
    Jacobian every step) with error control and a forward-difference Jacobian of
    the compiled right-hand side (only its q and dq columns where the law's state z
    is by far the larger part: :func:`jacobian_columns`; while z's coupling is then
    not small, the Rosenbrock-W method ROS34PW2, of order 3 with any Jacobian)
    (``mode="stiff"``); with ``auto`` (``mode="auto"``), Dormand-Prince 5(4) that
    switches to it where Hairer's stiffness test finds its steps limited by
    stability, and back, as LSODA does. The adaptive laws' parameters are in y, in
    the same integration.
``integrate_zoh_scheme``
    A digital controller whose plant between samples is integrated by error-
    controlled Dormand-Prince steps (u held) or, ``plant_scheme="implicit"``, by
    ROS2 (or linearly implicit Euler, ``"semi-implicit"``) with the law linearized
    at the sample (see :data:`PLANT_SCHEMES`).

Every integrator stops when the state stops being finite or leaves ``|y_i| <=
bound``, and returns the samples computed so far plus the last state reached.

Return value: ``(status, count, n_steps, n_rejected)`` where the first ``count``
rows of ``T_out``/``Y_out`` are valid.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, typeof_impl

from . import kernel_types as kt
from .errors import InputError
from .sensors import SENSOR_A, SENSOR_DELAY, SENSOR_KIND, filter_state

OK = 0
DIVERGED = 1
MAX_STEPS = 2
STEP_UNDERFLOW = 3
STATUS = {OK: "ok", DIVERGED: "diverged", MAX_STEPS: "max_steps", STEP_UNDERFLOW: "step_underflow"}

#: the integration modes of ``simulate`` (module docstring): adaptive Dormand-Prince,
#: fixed-step RK4 with the law at every stage, a digital controller (sample and hold),
#: the stiff Rosenbrock-W method, and Dormand-Prince switching to it where stiff
MODES = ("adaptive", "rk4", "zoh", "stiff", "auto")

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
# classic RK4
RK4_C = np.array([0.0, 0.5, 0.5, 1.0])
RK4_A = np.array(
    [[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
)
RK4_B = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])


#: the plant's model kernels that the loops call (the Lyapunov function may add more)
PLANT_SLOTS = kt.slots("forward_dynamics", "fkine", "jacobian")


# --- the two bundles ----------------------------------------------------------
class Loop(NamedTuple):
    """The compiled pieces of one closed loop (built by ``simulate.loop_pieces``)."""

    plant: object  #: the plant's model kernels (kernel_types.MODEL)
    pp: np.ndarray  #: the plant's parameters
    ctrl: object  #: the controller's model kernels
    mp: np.ndarray  #: the controller model's parameters
    law: object  #: the law (kernel_types.LAW)
    gains: np.ndarray  #: the law's packed gains
    ref_fn: object  #: the reference (kernel_types.REFERENCE)
    rp: np.ndarray  #: the reference's parameters
    n: int  #: joints


LOOP = types.NamedTuple(
    (kt.MODEL, kt.vec, kt.MODEL, kt.vec, kt.LAW, kt.vec, kt.REFERENCE, kt.vec, kt.i8), Loop
)


@typeof_impl.register(Loop)
def _typeof_loop(val, c):
    # numba would type a named tuple member by member on every call (~0.2 ms for the
    # ten-pointer models); a Loop is only built by simulate.loop_pieces, whose
    # members have exactly these types
    return LOOP


class Work(NamedTuple):
    """Every buffer an integrator writes, allocated once by :func:`workspace`."""

    q: np.ndarray  #: (n,) the state unpacked from y
    dq: np.ndarray  #: (n,)
    z: np.ndarray  #: (nz,)
    ref: np.ndarray  #: (nref,) the reference at t
    x: np.ndarray  #: (m,) the measurement (m = 0: the law does not read it)
    dx: np.ndarray  #: (m,)
    J: np.ndarray  #: (m, n)
    u: np.ndarray  #: (n,) the law's torque
    dz: np.ndarray  #: (nz,)
    ddq: np.ndarray  #: (n,) the plant's acceleration (its FORWARD_DYNAMICS kernel)
    K: np.ndarray  #: (7, ny) the Runge-Kutta stages
    y: np.ndarray  #: (ny,) the current state
    y_stage: np.ndarray  #: (ny,) a stage's state (the proposed step after the last stage)
    w: np.ndarray  #: (nw,) the law's scratch space


WORK = types.NamedTuple(
    (kt.vec,) * 6 + (kt.mat, kt.vec, kt.vec, kt.vec)
    + (kt.mat, kt.vec, kt.vec, kt.vec),
    Work,
)  # fmt: skip


@typeof_impl.register(Work)
def _typeof_work(val, c):
    return WORK  # a Work is only built by workspace() (or in compiled code)


def workspace(n: int, m: int, nref: int, ny: int, nw: int = 0) -> Work:
    """Every buffer an integrator needs, allocated here, in Python.

    The integrators are compiled without numba's reference counting (``_nrt=False``),
    which makes them about three times faster: each array passed to a kernel
    pointer otherwise costs atomic incref/decref operations. Such code must not
    allocate, so the buffers come from here. ``m = 0`` skips the task-space
    measurement during integration (for laws that do not read x); ``nw`` is the
    size of the law's scratch space (``Controller.work_size``).
    """
    e = np.empty
    nz = ny - 2 * n
    return Work(
        e(n), e(n), e(nz), e(nref), e(m), e(m), e((m, n)), e(n), e(nz), e(n),
        e((7, ny)), e(ny), e(ny),
        np.full(nw, np.nan),  # NaN: a law's cache key never matches at the start
    )  # fmt: skip


_FAST = {"cache": True, "error_model": "numpy", "_nrt": False}
# the four entry points release the GIL, so simulate(progress=...) can watch T_out
# fill from another thread while they run
_ENTRY = {**_FAST, "nogil": True}


@kt.jit(cache=True, inline="always")
def _forward_dynamics(L, W):
    """Eq. 3 solved for W.ddq by the plant's own kernel at W.q, W.dq and torque W.u
    (NaN where M is not positive definite: the step then fails as diverged)."""
    L.plant[kt.FORWARD_DYNAMICS](W.q, W.dq, W.u, L.pp, W.ddq)


@kt.jit(cache=True, inline="always")
def loop_state(y, n):
    """The closed loop's state ``y = [q (n), dq (n), z (nz)]`` (and its rate dy) as
    three views (see :func:`loop_starts`)."""
    a, b, c = loop_starts(n)
    return y[a:b], y[b:c], y[c:]


@kt.jit(cache=True, inline="always")
def loop_starts(n):
    """Where q, dq and z start in the closed loop's state y (and its rate dy): its
    one declaration. The hot paths index by these starts (a view costs more than
    an index there)."""
    return 0, n, 2 * n


@kt.jit(cache=True, inline="always")
def _unpack(y, L, W):
    """W.q, W.dq, W.z <- the blocks of y."""
    oq, odq, oz = loop_starts(L.n)
    for i in range(L.n):
        W.q[i] = y[oq + i]
        W.dq[i] = y[odq + i]
    for i in range(W.z.shape[0]):
        W.z[i] = y[oz + i]


@kt.jit(cache=True, inline="always")
def _task_velocity(L, W):
    """W.dx <- J(q) dq with the plant's Jacobian at W.q (J into W.J)."""
    L.plant[kt.JACOBIAN](W.q, L.pp, W.J)
    for i in range(W.x.shape[0]):
        s = 0.0
        for j in range(L.n):
            s += W.J[i, j] * W.dq[j]
        W.dx[i] = s


@kt.jit(cache=True, inline="always")
def _measure(y, L, W):
    """Unpack y into W.q, W.dq, W.z and take the true measurement x = h(q),
    dx = J(q) dq (skipped by a workspace with m = 0: laws that do not read x)."""
    _unpack(y, L, W)
    if W.x.shape[0] > 0:
        L.plant[kt.FKINE](W.q, L.pp, W.x)
        _task_velocity(L, W)


@kt.jit(cache=True, inline="always")
def _law_at(t, y, L, W):
    """The reference and the law at (t, y): W.u and W.dz filled."""
    _measure(y, L, W)
    L.ref_fn(t, L.rp, W.ref)
    L.law(t, W.q, W.dq, W.x, W.dx, W.z, W.ref, L.gains, L.ctrl, L.mp, W.w, W.u, W.dz)


@kt.jit(cache=True, inline="always")
def controller_period(t, h, q, dq, x, dx, z, law, ctrl, mp, gains, ref_fn, rp, ref, w, u, dz):
    """One period of a digital controller (a periodic discrete update): the
    reference at t, the law on the measurement (q, dq, x, dx), and z advanced by
    forward Euler over the period h, ``z <- z + h dz``. The torque u is then held
    for h by whatever plant is behind it: RK4 sub-steps (``integrate_zoh``),
    MuJoCo or a real arm (``StepController``). This is the only implementation."""
    ref_fn(t, rp, ref)
    law(t, q, dq, x, dx, z, ref, gains, ctrl, mp, w, u, dz)
    for i in range(z.shape[0]):
        z[i] += h * dz[i]


@kt.jit(cache=True, inline="always")  # the hot path: a call would copy L and W each time
def _closed_loop(t, y, L, W, dy):
    """dy/dt of the closed loop: [dq, ddq (Eq. 3), dz (the law)]."""
    n = L.n
    _law_at(t, y, L, W)
    _forward_dynamics(L, W)
    oq, odq, oz = loop_starts(n)  # dy = [dq, ddq, dz]
    for i in range(n):
        dy[oq + i] = W.dq[i]
        dy[odq + i] = W.ddq[i]
    for i in range(W.dz.shape[0]):
        dy[oz + i] = W.dz[i]


@kt.kernel(None, **_FAST)
def _closed_loop_once(t, y, L, W, dy):
    """:func:`_closed_loop` as a call, for the adaptive loop's two evaluations outside
    its step loop (the first derivative and the initial-step probe): inlined there, it
    would be compiled twice more for two calls per run."""
    _closed_loop(t, y, L, W, dy)


@kt.jit(cache=True, inline="always")
def _held_plant(t, y, L, W, dy):
    """dy/dt with u (W.u) held and z frozen (sample-and-hold)."""
    n = L.n
    oq, odq, oz = loop_starts(n)
    for i in range(n):
        W.q[i] = y[oq + i]
        W.dq[i] = y[odq + i]
    _forward_dynamics(L, W)
    for i in range(n):
        dy[oq + i] = W.dq[i]
        dy[odq + i] = W.ddq[i]
    for i in range(oz, y.shape[0]):
        dy[i] = 0.0


@kt.jit(cache=True, inline="always")
def _stages(A, C, t, y, h, L, W, f):
    """Stages 1.. of an explicit Runge-Kutta tableau (A, C) of dy/dt = f: W.K[s] =
    f(t + C[s] h, y + h sum_{j<s} A[s, j] K[j]), with W.K[0] given. The last
    stage's state is left in W.y_stage."""
    K, y_stage = W.K, W.y_stage
    ny = y.shape[0]
    for s in range(1, C.shape[0]):
        # sum_j A[s, j] K[j] accumulated in y_stage, term by term in j (the same sum,
        # in the same order, as an inner loop over j; this order vectorizes over i)
        a = A[s, 0]
        for i in range(ny):
            y_stage[i] = a * K[0, i]
        for j in range(1, s):
            a = A[s, j]
            for i in range(ny):
                y_stage[i] += a * K[j, i]
        for i in range(ny):
            y_stage[i] = y[i] + h * y_stage[i]
        f(t + C[s] * h, y_stage, L, W, K[s])


@kt.jit(cache=True, inline="always")
def _copy(src, dst):
    """dst[:] = src, written out: slice assignment needs numba's runtime."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@intrinsic
def _publish(typingctx, arr, i, v):
    """``arr[i] = v`` (float64) as an atomic store with release order: a thread that
    sees the new value (:func:`_observe`) also sees every store made before it."""
    sig = types.void(arr, i, v)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]])
        val = context.cast(builder, args[2], signature.args[2], aryty.dtype)
        i64 = ir.IntType(64)
        builder.store_atomic(builder.bitcast(val, i64), builder.bitcast(ptr, i64.as_pointer()), "release", 8)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _observe(typingctx, arr, i):
    """``arr[i]`` (float64) as an atomic load with acquire order (the other half of
    :func:`_publish`)."""
    sig = arr.dtype(arr, i)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]])
        i64 = ir.IntType(64)
        raw = builder.load_atomic(builder.bitcast(ptr, i64.as_pointer()), "acquire", 8)
        return builder.bitcast(raw, ir.DoubleType())

    return sig, codegen


@kt.jit(cache=True, inline="always")
def _record(t, y, T_out, Y_out, count):
    """Row ``count`` of the output <- (t, y), the time last (:func:`_publish`: a
    sample whose time is seen is whole); returns the samples written."""
    _copy(y, Y_out[count])
    _publish(T_out, count, t)
    return count + 1


@kt.kernel(types.int64(kt.vec, types.int64), **_ENTRY)
def ready_samples(T_out, start):
    """The samples an integrator running on another thread has written so far, from
    ``start``: the first k >= start whose time is still NaN (the grid T_out starts
    as NaN; every integrator writes a sample's row, then its time, :func:`_record`),
    or T_out's length. Rows below it may be read (:func:`_observe`)."""
    k = start
    while k < T_out.shape[0]:
        tk = _observe(T_out, k)
        if tk != tk:
            break
        k += 1
    return k


@kt.jit(cache=True, inline="always")
def _out_of_bounds(y, bound):
    for i in range(y.shape[0]):
        v = y[i]
        if not (abs(v) <= bound):  # also catches NaN
            return True
    return False


@kt.jit(cache=True, inline="always")
def _rms_norm(v, y, rtol, atol):
    """sqrt(mean((v_i / (atol + rtol |y_i|))^2))."""
    acc = 0.0
    for i in range(y.shape[0]):
        acc += (v[i] / (atol + rtol * abs(y[i]))) ** 2
    return math.sqrt(acc / y.shape[0])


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


# --- the plant between two samples: the schemes of plant_scheme -------------------
#: the plant schemes of ``mode="zoh"`` (``simulate(..., plant_scheme=...)``): RK4
#: sub-steps with u held (``integrate_zoh``); error-controlled Dormand-Prince steps
#: with u held; the law linearized at the sample and the plant by a linearly implicit
#: (Rosenbrock-W) scheme, the law's stiffness and damping and the joint damping
#: treated implicitly; the same with one linearly implicit Euler step; symplectic Euler
PLANT_SCHEMES = ("rk4", "adaptive", "implicit", "semi-implicit", "euler")
#: each scheme's code for :func:`integrate_zoh_scheme` is its index in PLANT_SCHEMES
SCHEME_ADAPTIVE = PLANT_SCHEMES.index("adaptive")
SCHEME_IMPLICIT = PLANT_SCHEMES.index("implicit")
#: the same linearization, one linearly implicit Euler step (I - h W) k = h f per
#: sub-step: first order and L-stable, one plant evaluation a step (Drake's discrete
#: plant with implicit PD gains is this kind of step)
SCHEME_SEMI_IMPLICIT = PLANT_SCHEMES.index("semi-implicit")
#: u held, symplectic (semi-implicit) Euler sub-steps: dq <- dq + h ddq(q, dq, u), then
#: q <- q + h dq with the new dq. First order, one forward-dynamics evaluation a
#: sub-step, the law's forces explicit and the joint damping implicit where the plant's
#: data carries it (simulate passes ``implicit_damping_data``: ddq solves (M + h D) ddq
#: = u - bias): the step of Drake's discrete plant with an explicit PD, and of MuJoCo's
#: Euler. Stable while h times the law's damping over each inertia (Kd h / M) stays
#: below about 2
SCHEME_EULER = PLANT_SCHEMES.index("euler")
#: the plant's kernels the implicit scheme adds to the loop's (its W matrix)
IMPLICIT_SLOTS = kt.slots("inertia", "damping")
#: ROS2's gamma (Verwer, Spee, Blom & Hundsdorfer 1999): L-stable, and of order 2
#: for any W (the Jacobian may be approximate: it is fixed over a period)
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: forward-difference step of the law's linearization, relative to max(1, |y_j|)
FD_STEP = 1.4901161193847656e-08
#: the implicit scheme linearizes the law (2 n + 1 law calls) and factors its W matrix
#: every this many periods; between, u_k, q_k and dq_k are each sample's own and only
#: the gains G and W are a few milliseconds old (ROS2 is a W-method: W may be
#: approximate; G shapes the torque within a period only)
LINEARIZE_EVERY = 10
#: the most plant steps (accepted + rejected) the adaptive scheme takes in one period
MAX_PERIOD_STEPS = 100_000


#: a stack of (n, n) matrices, each C-contiguous as the model kernels take them
CUBE = types.float64[:, :, ::1]


def scheme_scratch(n: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scratch of :func:`integrate_zoh_scheme`: five (n, n) matrices, five rows
    of n floats and five of ny (the layout of :func:`_scheme_rows`; each block
    C-contiguous and of its own length, as the model kernels take them)."""
    return np.zeros((5, n, n)), np.zeros((5, n)), np.zeros((5, ny))


@kt.jit(cache=True, inline="always")
def _scheme_rows(Sm, Sn, Sv):
    """The blocks of the scheme scratch: Gq, Gd (the law's d u / d q and d u / d dq
    at the sample), M and D (the plant's inertia and damping there), A (M - g h (Gd -
    D) - (g h)^2 Gq, factored); the n-rows u0, q_k, dq_k, pivots, b; the ny-rows
    y_tmp, k1, k2, f, counts."""
    return Sm[0], Sm[1], Sm[2], Sm[3], Sm[4], Sn[0], Sn[1], Sn[2], Sv[0], Sv[1], Sv[2], \
        Sv[3], Sn[3], Sv[4], Sn[4]  # fmt: skip


@kt.jit(cache=True, inline="always")
def _lu_factor(A, piv, k):
    """A[:k, :k] <- its LU factors with partial pivoting (row swaps in piv, as
    floats). False when a pivot is zero or not finite."""
    for c in range(k):
        p = c
        for r in range(c + 1, k):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        piv[c] = p
        if not (abs(A[p, c]) > 0.0) or A[p, c] != A[p, c]:
            return False
        if p != c:
            for j in range(k):
                tmp = A[c, j]
                A[c, j] = A[p, j]
                A[p, j] = tmp
        for r in range(c + 1, k):
            f = A[r, c] / A[c, c]
            A[r, c] = f
            for j in range(c + 1, k):
                A[r, j] -= f * A[c, j]
    return True


@kt.jit(cache=True, inline="always")
def _lu_apply(A, piv, b, k):
    """b[:k] <- A^-1 b with the factors of :func:`_lu_factor`, in place."""
    for c in range(k):
        p = int(piv[c])
        if p != c:
            tmp = b[c]
            b[c] = b[p]
            b[p] = tmp
    for i in range(1, k):
        acc = b[i]
        for j in range(i):
            acc -= A[i, j] * b[j]
        b[i] = acc
    for i in range(k - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, k):
            acc -= A[i, j] * b[j]
        b[i] = acc / A[i, i]


@kt.jit(cache=True, inline="always")
def _linearized_plant(y, L, W, Sm, Sn, Sv, out):
    """dy/dt of the plant driven by the law's linearization at the sample,
    u = u_k + Gq (q - q_k) + Gd (dq - dq_k) (z frozen): into out."""
    n = L.n
    Gq, Gd, M, A, D, u0, qk, dqk, yt, k1, k2, f, piv, counts, b = _scheme_rows(Sm, Sn, Sv)
    oq, odq, oz = loop_starts(n)
    for i in range(n):
        W.q[i] = y[oq + i]
        W.dq[i] = y[odq + i]
    for i in range(n):
        acc = u0[i]
        for j in range(n):
            acc += Gq[i, j] * (W.q[j] - qk[j]) + Gd[i, j] * (W.dq[j] - dqk[j])
        W.u[i] = acc
    _forward_dynamics(L, W)
    for i in range(n):
        out[oq + i] = W.dq[i]
        out[odq + i] = W.ddq[i]
    for i in range(oz, y.shape[0]):
        out[i] = 0.0


@kt.jit(cache=True, inline="always")
def _linearize_law(t, y, L, W, Sm, Sn, Sv):
    """Gq, Gd <- the law's d u / d q and d u / d dq at (t, y) by forward differences
    (2 n + 1 law calls), u0 <- u there; q_k, dq_k <- the sample's state."""
    n = L.n
    Gq, Gd, M, A, D, u0, qk, dqk, yt, k1, k2, f, piv, counts, b = _scheme_rows(Sm, Sn, Sv)
    _law_at(t, y, L, W)
    for i in range(n):
        u0[i] = W.u[i]
        qk[i] = y[i]
        dqk[i] = y[n + i]
    for i in range(y.shape[0]):
        yt[i] = y[i]
    for j in range(2 * n):
        e = FD_STEP * max(1.0, abs(y[j]))
        yt[j] = y[j] + e
        _law_at(t, yt, L, W)
        yt[j] = y[j]
        G = Gq if j < n else Gd
        c = j if j < n else j - n
        for i in range(n):
            G[i, c] = (W.u[i] - u0[i]) / e


@kt.jit(cache=True, inline="always")
def _implicit_matrix(L, W, Sm, Sn, Sv, gh):
    """M, D <- the plant's inertia and damping at q_k; A <- M - gh (Gd - D) - gh^2 Gq,
    factored (the Schur form of I - gh J, J = [[0, I], [M^-1 Gq, M^-1 (Gd - D)]]; gh
    is g hs for ROS2, hs for linearly implicit Euler). False when A is singular."""
    n = L.n
    Gq, Gd, M, A, D, u0, qk, dqk, yt, k1, k2, f, piv, counts, b = _scheme_rows(Sm, Sn, Sv)
    L.plant[kt.INERTIA](qk, L.pp, M)
    L.plant[kt.DAMPING](qk, L.pp, D)
    for i in range(n):
        for j in range(n):
            A[i, j] = M[i, j] - gh * (Gd[i, j] - D[i, j]) - gh * gh * Gq[i, j]
    return _lu_factor(A, piv, n)


@kt.jit(cache=True, inline="always")
def _w_solve(Sm, Sn, Sv, n, gh, r, k):
    """k <- (I - gh J)^-1 r over the 2 n plant components (z's stay 0):
    (M - gh G' - gh^2 Gq) b = M r2 + gh Gq r1, a = r1 + gh b."""
    Gq, Gd, M, A, D, u0, qk, dqk, yt, k1, k2, f, piv, counts, b = _scheme_rows(Sm, Sn, Sv)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * r[n + j] + gh * Gq[i, j] * r[j]
        b[i] = acc
    _lu_apply(A, piv, b, n)
    for i in range(n):
        k[n + i] = b[i]
        k[i] = r[i] + gh * b[i]
    for i in range(2 * n, k.shape[0]):
        k[i] = 0.0


@kt.jit(cache=True, inline="always")
def _ros2_step(y, hs, L, W, Sm, Sn, Sv):
    """One ROS2 step of the linearized plant in place on y:
    (I - g hs J) k1 = f(y), (I - g hs J) k2 = f(y + hs k1) - 2 k1,
    y <- y + hs (3/2 k1 + 1/2 k2)."""
    n = L.n
    Gq, Gd, M, A, D, u0, qk, dqk, yt, k1, k2, f, piv, counts, b = _scheme_rows(Sm, Sn, Sv)
    ny = y.shape[0]
    _linearized_plant(y, L, W, Sm, Sn, Sv, f)
    _w_solve(Sm, Sn, Sv, n, ROS2_GAMMA * hs, f, k1)
    for i in range(ny):
        yt[i] = y[i] + hs * k1[i]
    _linearized_plant(yt, L, W, Sm, Sn, Sv, f)
    for i in range(2 * n):
        f[i] -= 2.0 * k1[i]
    _w_solve(Sm, Sn, Sv, n, ROS2_GAMMA * hs, f, k2)
    for i in range(2 * n):
        y[i] += hs * (1.5 * k1[i] + 0.5 * k2[i])


@kt.jit(cache=True, inline="always")
def _euler_w_step(y, hs, L, W, Sm, Sn, Sv):
    """One linearly implicit Euler step of the linearized plant in place on y:
    (I - hs J) k = f(y), y <- y + hs k."""
    n = L.n
    Gq, Gd, M, A, D, u0, qk, dqk, yt, k1, k2, f, piv, counts, b = _scheme_rows(Sm, Sn, Sv)
    _linearized_plant(y, L, W, Sm, Sn, Sv, f)
    _w_solve(Sm, Sn, Sv, n, hs, f, k1)
    for i in range(2 * n):
        y[i] += hs * k1[i]


@kt.jit(cache=True, inline="always")
def _dp_period(t, h, y, L, W, h_try, rtol, atol, counts):
    """The plant over one period [t, t + h] with u held by error-controlled
    Dormand-Prince 5(4) steps (z frozen), from the step h_try; returns the next
    step to try, or -1.0 (step underflow) / -2.0 (too many steps). counts[0], [1]:
    accepted and rejected steps."""
    K, y_new = W.K, W.y_stage
    ny = y.shape[0]
    t_end = t + h
    tc = t
    _held_plant(tc, y, L, W, K[0])
    hi = min(h_try, h)
    steps = 0
    while tc < t_end:
        if steps >= MAX_PERIOD_STEPS:
            return -2.0
        steps += 1
        last = tc + hi >= t_end - 1e-12 * max(1.0, abs(t_end))
        hs = t_end - tc if last else hi
        if not (hs >= 10.0 * 2.220446049250313e-16 * max(abs(tc), 1.0)):
            return -1.0
        _stages(DP_A, DP_C, tc, y, hs, L, W, _held_plant)
        err = _dp_error(hs, y, y_new, K, rtol, atol)
        if err <= 1.0:
            tc = t_end if last else tc + hs
            for i in range(ny):
                y[i] = y_new[i]
                K[0, i] = K[6, i]
            counts[0] += 1
            if not last or hs >= hi:  # a step shortened to reach the period's end keeps hi
                hi = hs * _dp_factor(err)
        else:
            counts[1] += 1
            hi = hs * _dp_factor(err)
    return hi


SCHEME_SIG = _SIM_RET(*FIXED_SIG.args, kt.i8, kt.f8, kt.f8, CUBE, kt.mat, kt.mat)


@kt.kernel(SCHEME_SIG, **_ENTRY)
def integrate_zoh_scheme(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, scheme,
                         rtol, atol, Sm, Sn, Sv):  # fmt: skip
    """:func:`_scheme_held` without a sensor: the law reads the true state."""
    return _scheme_held(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, scheme,
                        rtol, atol, Sm, Sn, Sv, False, *_NO_SENSOR(W, Y_out))  # fmt: skip


SCHEME_SENSOR_SIG = _SIM_RET(*SCHEME_SIG.args, *SENSOR_SIG.args[len(FIXED_SIG.args) :])


@kt.kernel(SCHEME_SENSOR_SIG, **_ENTRY)
def integrate_zoh_scheme_sensor(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, scheme,
                                rtol, atol, Sm, Sn, Sv, sensor, noise, hist, sb, U_rec, XM, DXM):  # fmt: skip
    """:func:`_scheme_held` with the law fed by a sensor (as ``integrate_zoh_sensor``;
    the schemes that hold u: ``SCHEME_ADAPTIVE``, ``SCHEME_EULER``)."""
    return _scheme_held(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, scheme,
                        rtol, atol, Sm, Sn, Sv, True, sensor, noise, hist, sb, U_rec, XM, DXM)  # fmt: skip


@kt.kernel(None, **_FAST)  # use_sensor: a runtime flag (one compilation for both entries)
def _scheme_held(L, W, y0, t_out, h, substeps, every, bound, T_out, Y_out, scheme, rtol, atol,
                 Sm, Sn, Sv, use_sensor, sensor, noise, hist, sb, U_rec, XM, DXM):  # fmt: skip
    """A digital controller at period h (one :func:`controller_period` per sample, z
    by forward Euler, as ``integrate_zoh``) with the plant between samples by
    ``scheme``: ``SCHEME_ADAPTIVE``, u held and Dormand-Prince steps with error
    control (rtol, atol) inside the period; ``SCHEME_EULER``, u held and ``substeps``
    symplectic Euler steps; ``SCHEME_IMPLICIT``, the law linearized
    at the sample (u = u_k + Gq (q - q_k) + Gd (dq - dq_k): its stiffness and damping
    act on the state within the period, as Drake's implicit PD gains and MuJoCo's
    implicit actuators do) and the plant by ``substeps`` ROS2 steps, its W matrix
    from the plant's inertia and damping at the sample. ``Sm, Sn, Sv``: the scratch of
    :func:`scheme_scratch`. ``use_sensor``: the law reads the sensor of :func:`_sense`
    (the linearized schemes linearize the law on the true state: simulate refuses a
    sensor for them), and what it saw and applied is recorded at every output sample.
    Returns ``(status, count, plant steps, rejected steps)``."""
    n = L.n
    N = t_out.shape[0]
    y = W.y
    _copy(y0, y)
    t0 = t_out[0]
    count = _record(t0, y, T_out, Y_out, 0)
    steps = (N - 1) * every
    status = OK
    t = t0
    counts = Sv[4]  # [accepted, rejected] plant steps of a period (the adaptive scheme)
    done_steps = 0
    rejected = 0
    h_try = h / substeps
    if _out_of_bounds(y, bound):
        return DIVERGED, count, 0, 0
    for k in range(steps + 1):
        t = t0 + k * h
        linear = scheme == SCHEME_IMPLICIT or scheme == SCHEME_SEMI_IMPLICIT
        relinearize = linear and k % LINEARIZE_EVERY == 0
        if relinearize:
            _linearize_law(t, y, L, W, Sm, Sn, Sv)
        _digital_sample(k, t, h, every, y, L, W, use_sensor, sensor, noise, hist, sb, U_rec, XM, DXM)
        if linear:  # this sample's torque and state, whatever G's age
            u0, qk, dqk = Sn[0], Sn[1], Sn[2]
            for i in range(n):
                u0[i] = W.u[i]
                qk[i] = y[i]
                dqk[i] = y[n + i]
        if k == steps:
            break
        z_next = loop_state(y, n)[2]
        for i in range(z_next.shape[0]):
            z_next[i] = W.z[i]  # z_{k+1}, held by the plant over the period
        if linear:
            hs = h / substeps
            gh = ROS2_GAMMA * hs if scheme == SCHEME_IMPLICIT else hs
            if relinearize and not _implicit_matrix(L, W, Sm, Sn, Sv, gh):
                status = DIVERGED
                break
            for _ in range(substeps):
                if scheme == SCHEME_IMPLICIT:
                    _ros2_step(y, hs, L, W, Sm, Sn, Sv)
                else:
                    _euler_w_step(y, hs, L, W, Sm, Sn, Sv)
            done_steps += substeps
        elif scheme == SCHEME_EULER:
            hs = h / substeps
            for _ in range(substeps):
                for i in range(n):
                    W.q[i] = y[i]
                    W.dq[i] = y[n + i]
                _forward_dynamics(L, W)  # at u_k, held
                for i in range(n):
                    y[n + i] = W.dq[i] + hs * W.ddq[i]
                    y[i] = W.q[i] + hs * y[n + i]
            done_steps += substeps
        else:
            counts[0] = 0.0
            counts[1] = 0.0
            h_try = _dp_period(t, h, y, L, W, h_try, rtol, atol, counts)
            done_steps += int(counts[0])
            rejected += int(counts[1])
            if h_try < 0.0:
                status = STEP_UNDERFLOW if h_try == -1.0 else MAX_STEPS
                break
        t = t0 + (k + 1) * h
        if (k + 1) % every == 0:
            count = _record(t, y, T_out, Y_out, count)
        if _out_of_bounds(y, bound):
            status = DIVERGED
            break
    if status != OK and T_out[count - 1] != t:
        count = _record(t, y, T_out, Y_out, count)
    return status, count, done_steps, rejected


# --- the stiff solver: two Rosenbrock methods, and the switch from Dormand-Prince ---
#: ROS34PW2 (Rang & Angermann 2005): a Rosenbrock-W method of order 3 with an embedded
#: order-2 solution, L-stable and stiffly accurate, of order 3 with any W (so the
#: Jacobian may be kept over several steps). Stage i: (I - h g J) k_i = h f(t + c_i h,
#: y + sum_j A_ij k_j) + h J sum_{j<i} G_ij k_j + G_i h^2 df/dt.
ROSW_GAMMA = 4.3586652150845900e-1
ROSW_A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0],
        [8.7173304301691801e-1, 0.0, 0.0, 0.0],
        [8.4457060015369423e-1, -1.1299064236484185e-1, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ]
)
ROSW_G = np.array(
    [
        [ROSW_GAMMA, 0.0, 0.0, 0.0],
        [-8.7173304301691801e-1, ROSW_GAMMA, 0.0, 0.0],
        [-9.0338057013044082e-1, 5.4180672388095326e-2, ROSW_GAMMA, 0.0],
        [2.4212380706095346e-1, -1.2232505839045147, 5.4526025533510214e-1, ROSW_GAMMA],
    ]
)
ROSW_B = np.array([2.4212380706095346e-1, -1.2232505839045147, 1.5452602553351020, 4.3586652150845900e-1])
ROSW_BHAT = np.array([3.7810903145819369e-1, -9.6042292212423178e-2, 0.5, 2.1793326075422950e-1])
ROSW_C = ROSW_A.sum(axis=1)  #: the stage times
ROSW_GSUM = ROSW_G.sum(axis=1)  #: the df/dt weights
#: Dormand-Prince's stiffness test (Hairer's DOPRI5): h |lambda| above this ...
STIFF_HLAMBDA = 3.25
#: ... on this many accepted steps (not interrupted by STIFF_CLEAR calm ones) switches
STIFF_STEPS = 15
STIFF_CLEAR = 6
#: the Rosenbrock steps go back to Dormand-Prince after this many accepted steps with
#: h rho(J) below NONSTIFF_HRHO (inside Dormand-Prince's stability region)
NONSTIFF_STEPS = 5
NONSTIFF_HRHO = 2.0
#: accepted ROS34PW2 steps over which one Jacobian is kept (W-method; a rejected
#: step always takes a new one; Rodas5P takes one every step)
JAC_EVERY = 8
#: the Rosenbrock steps' tolerance relative to the one asked for: its embedded error
#: is of order 2 (Dormand-Prince's of order 4), so at the same rtol its global error
#: would be some ten times Dormand-Prince's; this makes one rtol mean about the same
#: error for both (measured on adaptive-tracking and the Panda PD, benchmarks/work_precision.py)
ROSW_TOL = 0.2
#: the counters the stiff entry leaves in its scratch (row STIFF_COUNTS of Sv):
#: [Rosenbrock steps, Jacobians, switches to the stiff method, switches back]; entry
#: STIFF_NJ of that row says how many leading columns of J it computes (below), and
#: entry STIFF_RODAS returns how many of the Rosenbrock steps were Rodas5P's
STIFF_COUNTS = 15
STIFF_NJ = 4
STIFF_RODAS = 5
#: the closed-loop evaluations of one Rodas5P step (its stages; the last is f at y1)
RODAS_STAGES = 8
#: a Jacobian without the z columns serves Rodas5P while z barely moves over a step
#: and what its motion would add to a stage is small: both, scaled by the tolerance,
#: below this (:func:`_z_coupling`: an adaptation all but frozen). Otherwise
#: ROS34PW2 (a W-method, of order 3 with that J) takes the steps
Z_COUPLING = 0.1


def stiff_scratch(ny: int, nj: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The scratch of :func:`integrate_stiff`: J and the factored I - h g J (2, ny,
    ny), and 19 rows of ny (the layout of :func:`_stiff_rows`). ``nj``: the leading
    columns of J that the solver computes (default all): ``2 n`` keeps only the
    derivatives by the state (q, dq) and treats the law's own state z explicitly
    (see :func:`jacobian_columns`)."""
    Sv = np.zeros((19, max(ny, STIFF_RODAS + 1)))
    Sv[STIFF_COUNTS, STIFF_NJ] = ny if nj is None else nj
    return np.zeros((2, ny, ny)), Sv


def jacobian_columns(n: int, ny: int) -> int:
    """The leading columns of J the stiff solver computes for a loop of n joints and
    ny states: all of them where that costs at most twice a Rodas5P step with only q
    and dq's (ny + 1 <= 2 (8 + 2 n + 1) loop evaluations), else only q and dq's (2 n):
    an adaptive law's many parameters (Slotine-Li on the Panda has 77 against 14).
    Without z's columns, the Jacobian takes 2 n + 1 evaluations instead of ny + 1 and
    its factorization a (2 n)-square block, and z's coupling is explicit: Rodas5P,
    whose order needs the true J, takes the steps while that coupling is small
    (:func:`_z_coupling` below ``Z_COUPLING``: a slow adaptation), ROS34PW2, a
    W-method of order 3 with any matrix in place of J, while it is not."""
    return ny if ny + 1 <= 2 * (RODAS_STAGES + 2 * n + 1) else 2 * n


@kt.jit(cache=True, inline="always")
def _stiff_rows(Sm, Sv):
    """J, A (the factored I - h g J), the stages k (8 rows), f0 = f(t, y), df/dt,
    y_tmp, acc, f_new, pivots, v (power iteration), counts, and the dense output's
    three rows."""
    return Sm[0], Sm[1], Sv[0:8], Sv[8], Sv[9], Sv[10], Sv[11], Sv[12], Sv[13], Sv[14], \
        Sv[15], Sv[16:19]  # fmt: skip


@kt.jit(cache=True, inline="always")
def _jacobian_fd(t, y, f0, L, W, J, ft, yt, fn, nj):
    """J <- d f / d y at (t, y) by forward differences in its first nj columns (nj
    evaluations of the closed loop, f0 = f(t, y) given; the columns from nj on are
    taken as zero and never read), ft <- d f / d t (one more)."""
    ny = y.shape[0]
    for i in range(ny):
        yt[i] = y[i]
    for j in range(nj):
        e = FD_STEP * max(abs(y[j]), 1e-3)
        yt[j] = y[j] + e
        _closed_loop(t, yt, L, W, fn)
        yt[j] = y[j]
        for i in range(ny):
            J[i, j] = (fn[i] - f0[i]) / e
    e = FD_STEP * max(abs(t), 1.0)
    _closed_loop(t + e, y, L, W, fn)
    for i in range(ny):
        ft[i] = (fn[i] - f0[i]) / e


@kt.jit(cache=True, inline="always")
def _spectral_radius(J, v, w, nj):
    """|lambda_max| of J, roughly: six power iterations from ones (v, w scratch) on
    its leading (nj, nj) block, which has J's eigenvalues but zeros when J's columns
    from nj on are taken as zero (J block lower triangular)."""
    for i in range(nj):
        v[i] = 1.0
    rho = 0.0
    for _ in range(6):
        nv = 0.0
        for i in range(nj):
            acc = 0.0
            for j in range(nj):
                acc += J[i, j] * v[j]
            w[i] = acc
            nv += acc * acc
        nv = math.sqrt(nv)
        if not (nv > 0.0):
            return 0.0
        nold = 0.0
        for i in range(nj):
            nold += v[i] * v[i]
        rho = nv / math.sqrt(nold)
        for i in range(nj):
            v[i] = w[i] / nv
    return rho


@kt.jit(cache=True, inline="always")
def _factor_w(J, A, piv, nj, gh):
    """A <- I - gh J over the leading (nj, nj) block (J's columns from nj on are
    taken as zero), factored (:func:`_lu_factor`); False when it is singular."""
    for i in range(nj):
        for j in range(nj):
            A[i, j] = -gh * J[i, j]
        A[i, i] += 1.0
    return _lu_factor(A, piv, nj)


@kt.jit(cache=True, inline="always")
def _w_block_solve(J, A, piv, r, nj, gh):
    """r <- (I - gh J)^-1 r with A from :func:`_factor_w`: J's columns from nj on are
    zero, so I - gh J is block lower triangular; its leading block's solve, then the
    rows below it, r_z + gh J_zx r_x."""
    _lu_apply(A, piv, r, nj)
    for i in range(nj, r.shape[0]):
        jk = 0.0
        for j in range(nj):
            jk += J[i, j] * r[j]
        r[i] += gh * jk


@kt.jit(cache=True, inline="always")
def _stage_state(y, k, a, s, out):
    """out <- y + sum_{j<s} a[s, j] k_j: a Rosenbrock stage's argument."""
    for i in range(y.shape[0]):
        acc_i = y[i]
        for j in range(s):
            acc_i += a[s, j] * k[j, i]
        out[i] = acc_i


#: a call, not inlined: the kernel inlines the closed loop into Rodas5P's stages
#: (the common method); a second inlined copy in ROS34PW2's made every step of
#: adaptive-tracking a third slower (measured), one call per step costs it nothing
@kt.jit(cache=True, error_model="numpy", _nrt=False)
def _rosw_step(t, y, h, L, W, Sm, Sv, y_new, nj):
    """One ROS34PW2 step from (t, y) with the kept J and df/dt (f0 = f(t, y)):
    y_new and the scaled error's ingredients; returns False when I - h g J is
    singular. The error vector is left in acc. J's columns from nj on are taken as
    zero (never read), so I - h g J is block lower triangular: its leading (nj, nj) block is factored, and
    the rest of each stage follows from that block's solution."""
    ny = y.shape[0]
    J, A, k, f0, ft, yt, acc, fn, piv, v, counts, dd = _stiff_rows(Sm, Sv)
    gh = ROSW_GAMMA * h
    if not _factor_w(J, A, piv, nj, gh):
        return False
    for s in range(4):
        if s == 0:
            for i in range(ny):
                fn[i] = f0[i]
        else:
            _stage_state(y, k, ROSW_A, s, yt)
            _closed_loop(t + ROSW_C[s] * h, yt, L, W, fn)
        for i in range(ny):  # sum_{j<s} G_sj k_j, then J times it
            acc_i = 0.0
            for j in range(s):
                acc_i += ROSW_G[s, j] * k[j, i]
            yt[i] = acc_i
        for i in range(ny):
            jv = 0.0
            for j in range(nj):
                jv += J[i, j] * yt[j]
            k[s, i] = h * fn[i] + h * jv + ROSW_GSUM[s] * h * h * ft[i]
        _w_block_solve(J, A, piv, k[s], nj, gh)
    for i in range(ny):
        yn = y[i]
        er = 0.0
        for s in range(4):
            yn += ROSW_B[s] * k[s, i]
            er += (ROSW_B[s] - ROSW_BHAT[s]) * k[s, i]
        y_new[i] = yn
        acc[i] = er
    return True


#: Rodas5P (Steinebach 2023, BIT Numer. Math. 63:27): a Rosenbrock method of order 5
#: with an embedded order-4 solution, 8 stages, L-stable and stiffly accurate, with a
#: dense output of order 4 from its stages. In Hairer & Wanner's transformed form (IV.7):
#: (I / (h g) - J) k_i = f(t + c_i h, y + sum_j a_ij k_j) + sum_j (C_ij / h) k_j + h d_i df/dt,
#: y1 = y + sum_j b_j k_j, the error k_8. A Rosenbrock method, not a W-method: its order
#: needs J at the step's start (a new Jacobian every step)
RODAS_GAMMA = 0.21193756319429014
_RA = [
    [],
    [3.0],
    [2.849394379747939, 0.45842242204463923],
    [-6.954028509809101, 2.489845061869568, -10.358996098473584],
    [2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641],
    [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256,
     0.030198172008377946],
]
_RC = [
    [],
    [-14.155112264123755],
    [-17.97296035885952, -2.859693295451294],
    [147.12150275711716, -1.41221402718213, 71.68940251302358],
    [165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306],
    [24.854864614690072, -3.0009227002832186, 47.4931110020768, 5.5814197821558125,
     -0.6610691825249471],
    [30.91273214028599, -3.1208243349937974, 77.79954646070892, 34.28646028294783,
     -19.097331116725623, -28.087943162872662],
    [37.80277123390563, -3.2571969029072276, 112.26918849496327, 66.9347231244047,
     -40.06618937091002, -54.66780262877968, -9.48861652309627],
]


def _lower(rows, n):
    """An (n, n) matrix whose leading rows are ``rows`` (ragged), zeros elsewhere."""
    out = np.zeros((n, n))
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


#: the stage inputs: stages 7 and 8 (and y1) add the last stage to the one before
RODAS_A = _lower(_RA + [_RA[5] + [1.0], _RA[5] + [1.0, 1.0]], 8)
RODAS_B = np.array(_RA[5] + [1.0, 1.0, 1.0])
RODAS_CC = _lower(_RC, 8)
RODAS_C = np.array([0.0, 0.6358126895828704, 0.4095798393397535, 0.9769306725060716,
                    0.4288403609558664, 1.0, 1.0, 1.0])  # fmt: skip
RODAS_D = np.array([0.21193756319429014, -0.42387512638858027, -0.3384627126235924,
                    1.8046452872882734, 2.325825639765069, 0.0, 0.0, 0.0])  # fmt: skip
#: the dense output: y(t + th h) = (1 - th) y + th (y1 + (1 - th) (e1 + th (e2 + th e3))),
#: e_r = sum_j RODAS_H[r, j] k_j
RODAS_H = np.array([
    [25.948786856663858, -2.5579724845846235, 10.433815404888879, -2.3679251022685204,
     0.524948541321073, 1.1241088310450404, 0.4272876194431874, -0.17202221070155493],
    [-9.91568850695171, -0.9689944594115154, 3.0438037242978453, -24.495224566215796,
     20.176138334709044, 15.98066361424651, -6.789040303419874, -6.710236069923372],
    [11.419903575922262, 2.8879645146136994, 72.92137995996029, 80.12511834622643,
     -52.072871366152654, -59.78993625266729, -0.15582684282751913, 4.883087185713722],
])  # fmt: skip


@kt.jit(cache=True, inline="always")
def _rodas_step(t, y, h, L, W, Sm, Sv, y_new, nj):
    """One Rodas5P step from (t, y) with J and df/dt at (t, y) (f0 = f(t, y)): y_new,
    the error vector k_8 in acc, and the dense output's rows; False when I - h g J is
    singular. J's columns from nj on are taken as zero (the block structure of
    :func:`_w_block_solve`)."""
    ny = y.shape[0]
    J, A, k, f0, ft, yt, acc, fn, piv, v, counts, dd = _stiff_rows(Sm, Sv)
    gh = RODAS_GAMMA * h
    if not _factor_w(J, A, piv, nj, gh):
        return False
    inv_h = 1.0 / h
    for s in range(8):
        if s == 0:
            for i in range(ny):
                fn[i] = f0[i]
        else:
            _stage_state(y, k, RODAS_A, s, yt)
            _closed_loop(t + RODAS_C[s] * h, yt, L, W, fn)
        dh = RODAS_D[s] * h
        for i in range(ny):
            r = fn[i] + dh * ft[i]
            for j in range(s):
                r += RODAS_CC[s, j] * inv_h * k[j, i]
            k[s, i] = gh * r
        _w_block_solve(J, A, piv, k[s], nj, gh)
    for i in range(ny):
        yn = y[i]
        e1 = 0.0
        e2 = 0.0
        e3 = 0.0
        for s in range(8):
            ks = k[s, i]
            yn += RODAS_B[s] * ks
            e1 += RODAS_H[0, s] * ks
            e2 += RODAS_H[1, s] * ks
            e3 += RODAS_H[2, s] * ks
        y_new[i] = yn
        acc[i] = k[7, i]
        dd[0, i] = e1
        dd[1, i] = e2
        dd[2, i] = e3
    return True


@kt.jit(cache=True, inline="always")
def _rodas_dense(t, h, y, y1, dd, tq, out):
    """Rodas5P's dense output of the step [t, t + h] at tq."""
    th = (tq - t) / h
    th1 = 1.0 - th
    for i in range(y.shape[0]):
        out[i] = th1 * y[i] + th * (y1[i] + th1 * (dd[0, i] + th * (dd[1, i] + th * dd[2, i])))


@kt.jit(cache=True, inline="always")
def _z_coupling(t, y, h, f0, L, W, yt, fn, nj, rtol, atol):
    """How much the columns of J from nj on (z's), which the solver leaves out, would
    matter over a step h, each scaled by the tolerance (RMS): the larger of how far z
    moves over the step, h |f_z|, and what its motion would add to a Rodas5P stage,
    g h^2 |J_xz f_z| (by one directional difference of the closed loop along f_z: one
    evaluation; yt, fn scratch). 0 when z does not move."""
    ny = y.shape[0]
    fz = 0.0
    zmax = 1.0
    mz = 0.0
    for i in range(nj, ny):
        fz = max(fz, abs(f0[i]))
        zmax = max(zmax, abs(y[i]))
        mz += (h * f0[i] / (atol + rtol * abs(y[i]))) ** 2
    if not (fz > 0.0):
        return 0.0 if fz == 0.0 else np.inf
    mz = math.sqrt(mz / (ny - nj))
    if mz >= Z_COUPLING:
        return mz  # z moves: no need to look further
    e = FD_STEP * zmax / fz  # the step moves z by FD_STEP * zmax at most
    for i in range(nj):
        yt[i] = y[i]
    for i in range(nj, ny):
        yt[i] = y[i] + e * f0[i]
    _closed_loop(t, yt, L, W, fn)
    acc = 0.0
    for i in range(nj):
        d = RODAS_GAMMA * h * h * (fn[i] - f0[i]) / e
        acc += (d / (atol + rtol * abs(y[i]))) ** 2
    return max(mz, math.sqrt(acc / nj))


@kt.jit(cache=True, inline="always")
def _hermite(t, h, y, y1, f0, f1, tq, out):
    """The cubic Hermite interpolant of (y, f0) at t and (y1, f1) at t + h, at tq."""
    th = (tq - t) / h
    th2 = th * th
    th3 = th2 * th
    h00 = 2 * th3 - 3 * th2 + 1
    h10 = th3 - 2 * th2 + th
    h01 = -2 * th3 + 3 * th2
    h11 = th3 - th2
    for i in range(y.shape[0]):
        out[i] = h00 * y[i] + h10 * h * f0[i] + h01 * y1[i] + h11 * h * f1[i]


STIFF_SIG = _SIM_RET(*ADAPTIVE_SIG.args, types.boolean, CUBE, kt.mat)


@kt.kernel(STIFF_SIG, **_ENTRY)
def integrate_stiff(L, W, y0, t_out, rtol, atol, h_max, max_steps, bound, T_out, Y_out,
                    auto, Sm, Sv):  # fmt: skip
    """The closed loop over the grid t_out by the Rosenbrock method Rodas5P with
    error control (rtol, atol), a forward-difference Jacobian of the compiled
    right-hand side at every step and its own dense output of order 4. Where J
    leaves z's columns out (:func:`jacobian_columns`), Rodas5P takes the steps while
    what they would add is small (:func:`_z_coupling` below ``Z_COUPLING``, tested
    at every Jacobian), and the Rosenbrock-W method ROS34PW2 (order 3 with any J,
    kept over JAC_EVERY steps, the output by cubic Hermite interpolation) while it
    is not. ``auto``: start with Dormand-Prince 5(4) and switch to the stiff
    method when Hairer's test finds the steps limited by stability (h |lambda| >
    STIFF_HLAMBDA on STIFF_STEPS steps), and back when h rho(J) stays inside
    Dormand-Prince's region (NONSTIFF_STEPS steps below NONSTIFF_HRHO), as LSODA
    switches Adams and BDF. ``Sm, Sv``: :func:`stiff_scratch`; its row STIFF_COUNTS
    returns [Rosenbrock steps, Jacobians, switches to stiff, switches back] and, at
    STIFF_RODAS, the Rosenbrock steps that were Rodas5P's."""
    ny = y0.shape[0]
    N = t_out.shape[0]
    J, A, k, f0, ft, yt, acc, fn, piv, v, counts, dd = _stiff_rows(Sm, Sv)
    K, y, y_new = W.K, W.y, W.y_stage
    nj = min(int(counts[STIFF_NJ]), ny) if counts[STIFF_NJ] >= 1.0 else ny
    for i in range(4):
        counts[i] = 0.0
    counts[STIFF_RODAS] = 0.0
    _copy(y0, y)
    t = t_out[0]
    t_end = t_out[N - 1]
    count = _record(t, y, T_out, Y_out, 0)
    if N == 1:
        return OK, count, 0, 0
    if _out_of_bounds(y, bound):
        return DIVERGED, count, 0, 0
    _closed_loop_once(t, y, L, W, f0)
    for i in range(ny):
        K[0, i] = f0[i]
    d0 = _rms_norm(y, y, rtol, atol)
    d1 = _rms_norm(f0, y, rtol, atol)
    h = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h = min(h, h_max, t_end - t)
    stiff = not auto
    need_j = True
    jac_age = 0
    rho = 0.0  # the spectral radius of the kept J (auto)
    rejected = False  # the last Rosenbrock try was rejected: the next step may not grow
    err_prev = 1.0  # the last accepted Rosenbrock step's scaled error (the PI controller)
    rodas = nj >= ny  # Rodas5P (else ROS34PW2): with the whole J, or z's coupling small
    n_stiff = 0
    n_calm = 0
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
        if not (h >= h_min):
            status = STEP_UNDERFLOW
            break
        if stiff:
            if need_j:
                _jacobian_fd(t, y, f0, L, W, J, ft, yt, fn, nj)
                counts[1] += 1.0
                need_j = False
                jac_age = 0
                if nj < ny:  # Rodas5P needs J whole, unless what it leaves out is small
                    use = _z_coupling(t, y, h, f0, L, W, yt, fn, nj, rtol, atol) < Z_COUPLING
                    if use != rodas:
                        rodas = use
                        err_prev = 1.0
                if auto:  # the switch back's test: rho(J) is J's, whatever the step
                    rho = _spectral_radius(J, v, yt, nj)
            ok = _rodas_step(t, y, h, L, W, Sm, Sv, y_new, nj) if rodas else \
                _rosw_step(t, y, h, L, W, Sm, Sv, y_new, nj)  # fmt: skip
            if not ok:
                n_rej += 1
                h *= 0.25
                need_j = jac_age > 0
                rejected = True
                continue
            err = 0.0
            for i in range(ny):
                sc = (1.0 if rodas else ROSW_TOL) * (atol + rtol * max(abs(y[i]), abs(y_new[i])))
                err += (acc[i] / sc) ** 2
            err = math.sqrt(err / ny)
            if err <= 1.0:
                _closed_loop(t + h, y_new, L, W, fn)
                t_new = t + h
                while count < N and t_out[count] <= t_new + 1e-12 * max(1.0, abs(t_new)):
                    if rodas:
                        _rodas_dense(t, h, y, y_new, dd, min(t_out[count], t_new), Y_out[count])
                    else:
                        _hermite(t, h, y, y_new, f0, fn, min(t_out[count], t_new), Y_out[count])
                    _publish(T_out, count, t_out[count])
                    count += 1
                t = t_new
                for i in range(ny):
                    y[i] = y_new[i]
                    f0[i] = fn[i]
                n_steps += 1
                counts[0] += 1.0
                if rodas:
                    counts[STIFF_RODAS] += 1.0
                if _out_of_bounds(y, bound):
                    status = DIVERGED
                    break
                # a PI controller (Gustafsson): the last accepted error damps the step's swings
                e1 = max(err, 1e-10)
                p = 5.0 if rodas else 3.0  # the embedded solution's order + 1
                fac = min(5.0, max(0.2, 0.9 * e1 ** (-0.7 / p) * err_prev ** (0.4 / p)))
                err_prev = e1
                if rejected:  # after a rejection, no growth (Hairer & Wanner IV.8)
                    fac = min(fac, 1.0)
                    rejected = False
                jac_age += 1
                if jac_age >= (1 if rodas else JAC_EVERY):
                    need_j = True
                if auto:  # back to Dormand-Prince once its steps would be stable
                    if h * rho < NONSTIFF_HRHO:
                        n_calm += 1
                        if n_calm >= NONSTIFF_STEPS:
                            stiff = False
                            n_calm = 0
                            n_stiff = 0
                            counts[3] += 1.0
                            for i in range(ny):
                                K[0, i] = f0[i]
                    else:
                        n_calm = 0
                h = h * fac
            else:  # too long a step: a shorter one, with a new J only if this one is old
                n_rej += 1
                need_j = jac_age > 0
                rejected = True
                p = 5.0 if rodas else 3.0
                h = h * (0.2 if err != err else max(0.2, 0.9 * err ** (-1.0 / p)))
            continue
        # Dormand-Prince 5(4), with K[0] = f(t, y)
        _stages(DP_A, DP_C, t, y, h, L, W, _closed_loop)
        err = _dp_error(h, y, y_new, K, rtol, atol)
        if err <= 1.0:
            # Hairer's stiffness test: h |lambda| from the last two stages (both at t + h)
            num = 0.0
            den = 0.0
            for i in range(ny):
                y6 = y[i]
                for s in range(5):
                    y6 += h * DP_A[5, s] * K[s, i]
                num += (K[6, i] - K[5, i]) ** 2
                den += (y_new[i] - y6) ** 2
            count = _dp_dense(t, h, y, K, t_out, T_out, Y_out, count)
            t = t + h
            for i in range(ny):
                y[i] = y_new[i]
                K[0, i] = K[6, i]
                f0[i] = K[6, i]
            n_steps += 1
            if _out_of_bounds(y, bound):
                status = DIVERGED
                break
            if den > 0.0 and h * math.sqrt(num / den) > STIFF_HLAMBDA:
                n_stiff += 1
                n_calm = 0
                if n_stiff >= STIFF_STEPS:
                    stiff = True
                    need_j = True
                    n_stiff = 0
                    counts[2] += 1.0
            else:
                n_calm += 1
                if n_calm >= STIFF_CLEAR:
                    n_stiff = 0
        else:
            n_rej += 1
        h = h * _dp_factor(err)
    if status != OK:
        count = _record(t, y, T_out, Y_out, count)
    return status, count, n_steps, n_rej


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
