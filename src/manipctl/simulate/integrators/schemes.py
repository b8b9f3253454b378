"""The plant between two samples of a digital controller (``plant_scheme``,
:data:`PLANT_SCHEMES`): error-controlled Dormand-Prince steps with u held, the law
linearized at the sample with ROS2 or one linearly implicit Euler step, and
symplectic Euler (:func:`integrate_zoh_scheme`, :func:`integrate_zoh_scheme_sensor`)."""

from __future__ import annotations

import math

import numpy as np
from numba import types

from ... import kernel_types as kt
from .dormand_prince import _SIM_RET, DP_A, DP_C, _dp_error, _dp_factor
from .fixed import _NO_SENSOR, FIXED_SIG, SENSOR_SIG, _digital_sample
from .loop import (
    _ENTRY,
    _FAST,
    DIVERGED,
    MAX_STEPS,
    OK,
    STEP_UNDERFLOW,
    _copy,
    _forward_dynamics,
    _held_plant,
    _law_at,
    _out_of_bounds,
    _record,
    _stages,
    loop_starts,
    loop_state,
)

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
