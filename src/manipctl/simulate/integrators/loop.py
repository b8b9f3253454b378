"""The closed loop's two bundles and its right-hand side: the :class:`Loop` (the
compiled pieces: the plant's and the law's model kernels with their parameters, the law
with its gains, the reference, n) and the :class:`Work` (every buffer, allocated once
by :func:`workspace`), the status codes, the integration modes, the closed loop's
right-hand side and :func:`controller_period` (the one digital-controller step that
simulate, the step API and the MuJoCo loop share), the explicit stages driven by a
tableau, and the sample record with its release/acquire publication."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, typeof_impl

from ... import kernel_types as kt

OK = 0


DIVERGED = 1


MAX_STEPS = 2


STEP_UNDERFLOW = 3


STATUS = {OK: "ok", DIVERGED: "diverged", MAX_STEPS: "max_steps", STEP_UNDERFLOW: "step_underflow"}

#: the integration modes of ``simulate`` (module docstring): adaptive Dormand-Prince,
#: fixed-step RK4 with the law at every stage, a digital controller (sample and hold),
#: the stiff Rosenbrock-W method, and Dormand-Prince switching to it where stiff
MODES = ("adaptive", "rk4", "zoh", "stiff", "auto")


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
