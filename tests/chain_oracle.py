"""The first chain kernels, kept as test oracles for :mod:`manipctl.robots.chain`.

They compute everything from one world-frame Newton-Euler recursion, column by
column and by polarization (they allocate, and cost 2n passes per C): that is
why they are not the robot's kernels any more, and why they are a good check of
the recursive ones (the tests compare the two, and both with Pinocchio).

- g(q) = RNEA(q, 0, 0) with gravity; C(q, u) u = RNEA(q, u, 0) without gravity;
- M e_j = RNEA(q, 0, e_j) without gravity (column by column);
- the Christoffel C (Eq. 6), whose C(q, u) w is symmetric in (u, w), column by
  column by polarization: C(q, u) e_j = [h(u + s e_j) - h(u - s e_j)] / (4 s) with
  h(v) = C(q, v) v;
- the Slotine-Li regressor by the same polarization:
  Y = [Y_h(dq + dq_r) - Y_h(dq - dq_r)] / 4 + Y_a(ddq_r) + Y_g + diag(dq_r),
  where Y_h(v) is the regressor of h(v), Y_a(a) of M a and Y_g of g;
- d/dt Y_k by a central difference.

They read the same parameter vector (the layout constants of ``chain``).
"""

from __future__ import annotations

import math

import numpy as np

from manipctl import kernel_types as kt
from manipctl.robots.chain import (
    AX0,
    AX1,
    GRAV,
    HDR,
    J_AXIS,
    J_COM,
    J_INERTIA,
    J_MASS,
    J_PARENT,
    J_R,
    J_T,
    NBASE,
    REGMODE,
    STRIDE,
    TASK,
    TIP,
    TIP_T,
    chain_damping,  # noqa: F401  (a read of the damping: nothing to check)
)
from manipctl.robots.chain.layout import _core_size


@kt.jit(cache=True)
def _fk(q, p, Rw, ow, zw):
    """World rotation, origin and axis of every joint frame."""
    n = q.shape[0]
    for j in range(n):
        o = HDR + STRIDE * j
        par = int(p[o + J_PARENT])
        # R0 = R_parent @ R_place; origin = o_parent + R_parent @ t
        for a in range(3):
            acc_o = 0.0
            for b in range(3):
                rp = (1.0 if a == b else 0.0) if par < 0 else Rw[par, a, b]
                acc_o += rp * p[o + J_T + b]
            ow[j, a] = (0.0 if par < 0 else ow[par, a]) + acc_o
        R0 = np.empty((3, 3))
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    rp = (1.0 if a == c else 0.0) if par < 0 else Rw[par, a, c]
                    acc += rp * p[o + J_R + 3 * c + b]
                R0[a, b] = acc
        ax, ay, az = p[o + J_AXIS], p[o + J_AXIS + 1], p[o + J_AXIS + 2]
        cq = math.cos(q[j])
        sq = math.sin(q[j])
        vq = 1.0 - cq
        Rq = np.empty((3, 3))  # Rodrigues
        Rq[0, 0] = cq + ax * ax * vq
        Rq[0, 1] = ax * ay * vq - az * sq
        Rq[0, 2] = ax * az * vq + ay * sq
        Rq[1, 0] = ay * ax * vq + az * sq
        Rq[1, 1] = cq + ay * ay * vq
        Rq[1, 2] = ay * az * vq - ax * sq
        Rq[2, 0] = az * ax * vq - ay * sq
        Rq[2, 1] = az * ay * vq + ax * sq
        Rq[2, 2] = cq + az * az * vq
        for a in range(3):
            zw[j, a] = R0[a, 0] * ax + R0[a, 1] * ay + R0[a, 2] * az
            for b in range(3):
                Rw[j, a, b] = R0[a, 0] * Rq[0, b] + R0[a, 1] * Rq[1, b] + R0[a, 2] * Rq[2, b]


@kt.jit(cache=True, inline="always")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@kt.jit(cache=True)
def _kin(p, v, acc, grav, ow, zw, om, omd, ao):
    """Angular velocity, angular acceleration and origin acceleration of every body
    (world frame) for joint rates v and accelerations acc; gravity as a base
    acceleration of -g when ``grav``."""
    n = v.shape[0]
    t1 = np.empty(3)
    t2 = np.empty(3)
    r = np.empty(3)
    for j in range(n):
        par = int(p[HDR + STRIDE * j + J_PARENT])
        if par < 0:
            for a in range(3):
                om[j, a] = zw[j, a] * v[j]
                omd[j, a] = zw[j, a] * acc[j]
                ao[j, a] = -p[GRAV + a] if grav else 0.0
            continue
        for a in range(3):
            r[a] = ow[j, a] - ow[par, a]
        # omega_dot_j = omega_dot_p + acc_j z_j + v_j (omega_p x z_j)
        _cross(om[par], zw[j], t1)
        for a in range(3):
            omd[j, a] = omd[par, a] + acc[j] * zw[j, a] + v[j] * t1[a]
            om[j, a] = om[par, a] + zw[j, a] * v[j]
        # a_o_j = a_o_p + omega_dot_p x r + omega_p x (omega_p x r)
        _cross(omd[par], r, t1)
        _cross(om[par], r, t2)
        for a in range(3):
            ao[j, a] = ao[par, a] + t1[a]
        _cross(om[par], t2, t1)
        for a in range(3):
            ao[j, a] += t1[a]


@kt.jit(cache=True)
def _rnea(q, v, acc, p, grav, tau, Rw, ow, zw):
    """Newton-Euler in the world frame: tau = M acc + C(q, v) v (+ g if grav)."""
    n = q.shape[0]
    om = np.empty((n, 3))
    omd = np.empty((n, 3))
    ao = np.empty((n, 3))
    _kin(p, v, acc, grav, ow, zw, om, omd, ao)
    F = np.zeros((n, 3))
    Nm = np.zeros((n, 3))  # moment about the joint origin o_j
    c = np.empty(3)
    ac = np.empty(3)
    t1 = np.empty(3)
    t2 = np.empty(3)
    Iw = np.empty((3, 3))
    Iom = np.empty(3)
    for j in range(n):
        o = HDR + STRIDE * j
        m = p[o + J_MASS]
        for a in range(3):
            c[a] = Rw[j, a, 0] * p[o + J_COM] + Rw[j, a, 1] * p[o + J_COM + 1] + Rw[j, a, 2] * p[o + J_COM + 2]
        # a_c = a_o + omega_dot x c + omega x (omega x c)
        _cross(omd[j], c, t1)
        _cross(om[j], c, t2)
        _cross(om[j], t2, ac)
        for a in range(3):
            ac[a] += ao[j, a] + t1[a]
        # I_w = R I_com R^T
        I6 = p[o + J_INERTIA : o + J_INERTIA + 6]  # xx, xy, yy, xz, yz, zz
        Il = np.empty((3, 3))
        Il[0, 0] = I6[0]
        Il[0, 1] = I6[1]
        Il[1, 0] = I6[1]
        Il[1, 1] = I6[2]
        Il[0, 2] = I6[3]
        Il[2, 0] = I6[3]
        Il[1, 2] = I6[4]
        Il[2, 1] = I6[4]
        Il[2, 2] = I6[5]
        for a in range(3):
            for b in range(3):
                acc_ = 0.0
                for k in range(3):
                    for l_ in range(3):
                        acc_ += Rw[j, a, k] * Il[k, l_] * Rw[j, b, l_]
                Iw[a, b] = acc_
        for a in range(3):
            Iom[a] = Iw[a, 0] * om[j, 0] + Iw[a, 1] * om[j, 1] + Iw[a, 2] * om[j, 2]
        _cross(om[j], Iom, t1)
        for a in range(3):
            f = m * ac[a]
            F[j, a] += f
            Nm[j, a] += Iw[a, 0] * omd[j, 0] + Iw[a, 1] * omd[j, 1] + Iw[a, 2] * omd[j, 2] + t1[a]
        # moment of the com force about o_j
        for a in range(3):
            t2[a] = m * ac[a]
        _cross(c, t2, t1)
        for a in range(3):
            Nm[j, a] += t1[a]
    r = np.empty(3)
    for j in range(n - 1, -1, -1):
        tau[j] = zw[j, 0] * Nm[j, 0] + zw[j, 1] * Nm[j, 1] + zw[j, 2] * Nm[j, 2]
        par = int(p[HDR + STRIDE * j + J_PARENT])
        if par >= 0:
            for a in range(3):
                r[a] = ow[j, a] - ow[par, a]
            _cross(r, F[j], t1)
            for a in range(3):
                F[par, a] += F[j, a]
                Nm[par, a] += Nm[j, a] + t1[a]


@kt.jit(cache=True)
def _regressor_add(p, om, omd, ao, Rw, ow, zw, scale, Y):
    """Y[k, 10 j + c] += scale * z_k . (N_c + (o_j - o_k) x f_c) for the unit
    wrench (f_c, N_c about o_j) of body j's parameter c, over the ancestors k of j."""
    n = om.shape[0]
    f = np.empty((10, 3))
    Nm = np.empty((10, 3))
    e = np.empty(3)
    t1 = np.empty(3)
    t2 = np.empty(3)
    Ie = np.empty((3, 3))
    r = np.empty(3)
    Iom = np.empty(3)
    for j in range(n):
        # m: f = a_o, N = 0
        for a in range(3):
            f[0, a] = ao[j, a]
            Nm[0, a] = 0.0
        # m c_k: c_w = R e_k; f = omd x c_w + om x (om x c_w); N = c_w x a_o
        for k in range(3):
            for a in range(3):
                e[a] = Rw[j, a, k]
            _cross(omd[j], e, t1)
            _cross(om[j], e, t2)
            _cross(om[j], t2, r)
            for a in range(3):
                f[1 + k, a] = t1[a] + r[a]
            _cross(e, ao[j], t1)
            for a in range(3):
                Nm[1 + k, a] = t1[a]
        # inertia about o_j, element basis (xx, xy, yy, xz, yz, zz): N = I_w omd + om x (I_w om)
        for c in range(6):
            ia = (0, 0, 1, 0, 1, 2)[c]
            ib = (0, 1, 1, 2, 2, 2)[c]
            for a in range(3):
                for b in range(3):
                    # R (E_ab + E_ba (off-diagonal)) R^T
                    v_ = Rw[j, a, ia] * Rw[j, b, ib]
                    if ia != ib:
                        v_ += Rw[j, a, ib] * Rw[j, b, ia]
                    Ie[a, b] = v_
            for a in range(3):
                Iom[a] = Ie[a, 0] * om[j, 0] + Ie[a, 1] * om[j, 1] + Ie[a, 2] * om[j, 2]
            _cross(om[j], Iom, t1)
            for a in range(3):
                f[4 + c, a] = 0.0
                Nm[4 + c, a] = (
                    Ie[a, 0] * omd[j, 0] + Ie[a, 1] * omd[j, 1] + Ie[a, 2] * omd[j, 2] + t1[a]
                )
        k = j
        while k >= 0:
            for a in range(3):
                r[a] = ow[j, a] - ow[k, a]
            for c in range(10):
                _cross(r, f[c], t1)
                acc = 0.0
                for a in range(3):
                    acc += zw[k, a] * (Nm[c, a] + t1[a])
                Y[k, 10 * j + c] += scale * acc
            k = int(p[HDR + STRIDE * k])


@kt.jit(cache=True)
def _geometry(q, p):
    n = q.shape[0]
    Rw = np.empty((n, 3, 3))
    ow = np.empty((n, 3))
    zw = np.empty((n, 3))
    _fk(q, p, Rw, ow, zw)
    return Rw, ow, zw


@kt.kernel(kt.Q_P_VEC, cache=True, error_model="numpy")
def chain_gravity(q, p, g):
    Rw, ow, zw = _geometry(q, p)
    z = np.zeros(q.shape[0])
    _rnea(q, z, z, p, True, g, Rw, ow, zw)


@kt.kernel(kt.Q_P_MAT, cache=True, error_model="numpy")
def chain_inertia(q, p, M):
    n = q.shape[0]
    Rw, ow, zw = _geometry(q, p)
    z = np.zeros(n)
    e = np.zeros(n)
    col = np.empty(n)
    for j in range(n):
        e[j] = 1.0
        _rnea(q, z, e, p, False, col, Rw, ow, zw)
        e[j] = 0.0
        for i in range(n):
            M[i, j] = col[i]
    for i in range(n):  # symmetric to round-off: make it exact
        for j in range(i + 1, n):
            s = 0.5 * (M[i, j] + M[j, i])
            M[i, j] = s
            M[j, i] = s


@kt.kernel(kt.Q_DQ_P_MAT, cache=True, error_model="numpy")
def chain_coriolis(q, dq, p, C):
    """The Christoffel C (Eq. 6), column by column by polarization."""
    n = q.shape[0]
    Rw, ow, zw = _geometry(q, p)
    z = np.zeros(n)
    vp = np.empty(n)
    vm = np.empty(n)
    hp = np.empty(n)
    hm = np.empty(n)
    s = 0.0
    for i in range(n):
        s += dq[i] * dq[i]
    s = max(1.0, math.sqrt(s))
    for j in range(n):
        for i in range(n):
            vp[i] = dq[i]
            vm[i] = dq[i]
        vp[j] += s
        vm[j] -= s
        _rnea(q, vp, z, p, False, hp, Rw, ow, zw)
        _rnea(q, vm, z, p, False, hm, Rw, ow, zw)
        for i in range(n):
            C[i, j] = (hp[i] - hm[i]) / (4.0 * s)


@kt.jit(cache=True)
def _tip(p, Rw, ow, x3):
    """The tip frame's origin (world) and its joint index."""
    tj = int(p[TIP])
    for a in range(3):
        if tj < 0:
            x3[a] = p[TIP_T + a]
        else:
            x3[a] = (
                ow[tj, a]
                + Rw[tj, a, 0] * p[TIP_T]
                + Rw[tj, a, 1] * p[TIP_T + 1]
                + Rw[tj, a, 2] * p[TIP_T + 2]
            )
    return tj


@kt.jit(cache=True, inline="always")
def _select_rows(p, A3, out):
    if int(p[TASK]) == 0:
        for a in range(3):
            for b in range(A3.shape[1]):
                out[a, b] = A3[a, b]
    else:
        for b in range(A3.shape[1]):
            out[0, b] = A3[int(p[AX0]), b]
            out[1, b] = A3[int(p[AX1]), b]


@kt.jit(cache=True, inline="always")
def _select_columns(p, n, Yf, Y):
    if int(p[REGMODE]) == 0:
        for i in range(Yf.shape[0]):
            for c in range(Yf.shape[1]):
                Y[i, c] = Yf[i, c]
    else:
        o = _core_size(n)  # the column list starts after the core
        for c in range(int(p[NBASE])):
            src = int(p[o + c])
            for i in range(Yf.shape[0]):
                Y[i, c] = Yf[i, src]


@kt.kernel(kt.Q_P_VEC, cache=True, error_model="numpy")
def chain_fkine(q, p, x):
    Rw, ow, zw = _geometry(q, p)
    x3 = np.empty(3)
    _tip(p, Rw, ow, x3)
    if int(p[TASK]) == 0:
        for a in range(3):
            x[a] = x3[a]
    else:
        x[0] = x3[int(p[AX0])]
        x[1] = x3[int(p[AX1])]


@kt.kernel(kt.Q_P_MAT, cache=True, error_model="numpy")
def chain_jacobian(q, p, J):
    n = q.shape[0]
    Rw, ow, zw = _geometry(q, p)
    x3 = np.empty(3)
    tj = _tip(p, Rw, ow, x3)
    J3 = np.zeros((3, n))
    r = np.empty(3)
    t1 = np.empty(3)
    k = tj
    while k >= 0:
        for a in range(3):
            r[a] = x3[a] - ow[k, a]
        _cross(zw[k], r, t1)
        for a in range(3):
            J3[a, k] = t1[a]
        k = int(p[HDR + STRIDE * k])
    _select_rows(p, J3, J)


@kt.kernel(kt.REGRESSOR_SIG, cache=True, error_model="numpy")
def chain_regressor(q, dq, dq_r, ddq_r, p, Y):
    """Eq. 45 for the chain (module docstring); in the base parameters when the
    header says so (the columns listed after the damping)."""
    n = q.shape[0]
    Rw, ow, zw = _geometry(q, p)
    pf = 11 * n
    Yf = np.zeros((n, pf))
    om = np.empty((n, 3))
    omd = np.empty((n, 3))
    ao = np.empty((n, 3))
    z = np.zeros(n)
    v = np.empty(n)
    for i in range(n):
        v[i] = dq[i] + dq_r[i]
    _kin(p, v, z, False, ow, zw, om, omd, ao)
    _regressor_add(p, om, omd, ao, Rw, ow, zw, 0.25, Yf)
    for i in range(n):
        v[i] = dq[i] - dq_r[i]
    _kin(p, v, z, False, ow, zw, om, omd, ao)
    _regressor_add(p, om, omd, ao, Rw, ow, zw, -0.25, Yf)
    _kin(p, z, ddq_r, True, ow, zw, om, omd, ao)
    _regressor_add(p, om, omd, ao, Rw, ow, zw, 1.0, Yf)
    for i in range(n):
        Yf[i, 10 * n + i] = dq_r[i]
    _select_columns(p, n, Yf, Y)


@kt.kernel(kt.Q_P_MAT, cache=True, error_model="numpy")
def chain_gravity_regressor(q, p, Z):
    """Z (n, 4 n): g = Z phi with phi = (m, m c) of every body (the inertia and
    damping columns of the regressor vanish at rest)."""
    n = q.shape[0]
    Rw, ow, zw = _geometry(q, p)
    Yf = np.zeros((n, 10 * n))
    om = np.empty((n, 3))
    omd = np.empty((n, 3))
    ao = np.empty((n, 3))
    z = np.zeros(n)
    _kin(p, z, z, True, ow, zw, om, omd, ao)
    _regressor_add(p, om, omd, ao, Rw, ow, zw, 1.0, Yf)
    for i in range(n):
        for j in range(n):
            for c in range(4):
                Z[i, 4 * j + c] = Yf[i, 10 * j + c]


@kt.jit(cache=True)
def _kin_columns(q, v, p, Rw, ow, zw, Y3):
    """Y3 (3, 3 (n + 1)): tip velocity = Y3 theta_k, theta_k = [t_1 .. t_n, t_tip]
    (each translation in its parent frame): column block i = [omega_i(v)]x R_par(i)."""
    n = q.shape[0]
    om = np.empty((n, 3))
    omd = np.empty((n, 3))
    ao = np.empty((n, 3))
    z = np.zeros(n)
    _kin(p, v, z, False, ow, zw, om, omd, ao)
    for a in range(3):
        for b in range(Y3.shape[1]):
            Y3[a, b] = 0.0
    tj = int(p[TIP])
    e = np.empty(3)
    t1 = np.empty(3)
    # the chain from the tip to the base: joint k's placement t_k is expressed in its
    # parent's frame, which moves with omega of the parent
    k = tj
    blk = n  # the tip offset, in the tip joint's frame
    frame = tj
    while True:
        if frame >= 0:
            for b in range(3):
                for a in range(3):
                    e[a] = Rw[frame, a, b]
                _cross(om[frame], e, t1)
                for a in range(3):
                    Y3[a, 3 * blk + b] = t1[a]
        if k < 0:
            break
        blk = k
        frame = int(p[HDR + STRIDE * k])
        k = frame


@kt.kernel(kt.Q_DQ_P_MAT, cache=True, error_model="numpy")
def chain_kinematic_regressor(q, dq, p, Yk):
    n = q.shape[0]
    Rw, ow, zw = _geometry(q, p)
    Y3 = np.empty((3, 3 * (n + 1)))
    _kin_columns(q, dq, p, Rw, ow, zw, Y3)
    _select_rows(p, Y3, Yk)


@kt.kernel(kt.Q_DQ_V_P_MAT, cache=True, error_model="numpy")
def chain_kinematic_regressor_dot(q, dq, v, p, W):
    """d/dt Y_k(q, v) along dq, by a central difference in q of step 1e-6 scaled
    by |dq| (Y_k is smooth; the error is O(1e-12) relative)."""
    n = q.shape[0]
    s = 0.0
    for i in range(n):
        s += dq[i] * dq[i]
    s = math.sqrt(s)
    m = W.shape[0]
    if s == 0.0:
        for a in range(m):
            for b in range(W.shape[1]):
                W[a, b] = 0.0
        return
    h = 1e-6 / s
    qp = np.empty(n)
    qm = np.empty(n)
    for i in range(n):
        qp[i] = q[i] + h * dq[i]
        qm[i] = q[i] - h * dq[i]
    Yp = np.empty((m, W.shape[1]))
    Ym = np.empty((m, W.shape[1]))
    chain_kinematic_regressor(qp, v, p, Yp)
    chain_kinematic_regressor(qm, v, p, Ym)
    for a in range(m):
        for b in range(W.shape[1]):
            W[a, b] = (Yp[a, b] - Ym[a, b]) / (2.0 * h)


#: the oracles by model slot (kernel_types: INERTIA .. KINEMATIC_REGRESSOR_DOT)
ORACLES = kt.model_kernels(globals(), "chain_", 10)
