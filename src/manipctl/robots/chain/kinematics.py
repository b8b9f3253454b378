"""Forward kinematics into the scratch, the Jacobian, the tip and the kinematic
regressor Y_k (Eq. 16) with its time derivative."""

from __future__ import annotations

import math

from ... import kernel_types as kt
from .layout import (
    _FAST,
    _INLINE,
    _KERNEL,
    AX0,
    AX1,
    HDR,
    J_AXIS,
    J_PARENT,
    J_R,
    J_T,
    KINEMATICS_VALID,
    S_QK,
    STRIDE,
    TASK,
    TIP,
    TIP_R,
    TIP_T,
    _fixed,
    _frames,
    _parent,
    _rate_rows,
    _vector,
)


@kt.kernel(None, **_FAST)
def _fk(q, p):
    """World rotation (RW, row-major), origin (OW), axis (ZW) and motion subspace
    S_j = (z_j, o_j x z_j) (SJ) of every joint frame; skipped when the scratch
    already holds them for this q (QK), so the kernels of one law evaluation share
    one forward-kinematics sweep."""
    n = q.shape[0]
    key = _vector(p, S_QK, n, n)
    valid = _fixed(p, n, KINEMATICS_VALID, 1)
    same = valid[0] == 1.0
    for j in range(n):
        if not key[j] == q[j]:  # NaN never matches
            same = False
            key[j] = q[j]
    if same:
        return
    valid[0] = 1.0
    Rw, ow, zw, S = _frames(p, n)
    for j in range(n):
        o = HDR + STRIDE * j
        par = int(p[o + J_PARENT])
        # R0 = R_parent R_place (into Rw[j]); o_j = o_parent + R_parent t
        for a in range(3):
            if par < 0:
                ow[j, a] = p[o + J_T + a]
                for b in range(3):
                    Rw[j, 3 * a + b] = p[o + J_R + 3 * a + b]
            else:
                acc = ow[par, a]
                for b in range(3):
                    acc += Rw[par, 3 * a + b] * p[o + J_T + b]
                ow[j, a] = acc
                for b in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += Rw[par, 3 * a + c] * p[o + J_R + 3 * c + b]
                    Rw[j, 3 * a + b] = acc
        ax, ay, az = p[o + J_AXIS], p[o + J_AXIS + 1], p[o + J_AXIS + 2]
        cq = math.cos(q[j])
        sq = math.sin(q[j])
        vq = 1.0 - cq
        # Rodrigues
        q00 = cq + ax * ax * vq
        q01 = ax * ay * vq - az * sq
        q02 = ax * az * vq + ay * sq
        q10 = ay * ax * vq + az * sq
        q11 = cq + ay * ay * vq
        q12 = ay * az * vq - ax * sq
        q20 = az * ax * vq - ay * sq
        q21 = az * ay * vq + ax * sq
        q22 = cq + az * az * vq
        for a in range(3):
            r0 = Rw[j, 3 * a]
            r1 = Rw[j, 3 * a + 1]
            r2 = Rw[j, 3 * a + 2]
            zw[j, a] = r0 * ax + r1 * ay + r2 * az
            Rw[j, 3 * a] = r0 * q00 + r1 * q10 + r2 * q20
            Rw[j, 3 * a + 1] = r0 * q01 + r1 * q11 + r2 * q21
            Rw[j, 3 * a + 2] = r0 * q02 + r1 * q12 + r2 * q22
        S[j, 0] = zw[j, 0]
        S[j, 1] = zw[j, 1]
        S[j, 2] = zw[j, 2]
        S[j, 3] = ow[j, 1] * zw[j, 2] - ow[j, 2] * zw[j, 1]
        S[j, 4] = ow[j, 2] * zw[j, 0] - ow[j, 0] * zw[j, 2]
        S[j, 5] = ow[j, 0] * zw[j, 1] - ow[j, 1] * zw[j, 0]



# --- kinematics ----------------------------------------------------------------------
@kt.jit(**_INLINE)
def _point(p, n, tj, src, o):
    """The world position (3 scalars) of the point src[o : o + 3] given in joint tj's
    frame (tj < 0: the base's, the world's), after ``_fk``."""
    t0, t1, t2 = src[o], src[o + 1], src[o + 2]
    if tj < 0:
        return t0, t1, t2
    Rw, ow, _, _ = _frames(p, n)
    x0 = ow[tj, 0] + Rw[tj, 0] * t0 + Rw[tj, 1] * t1 + Rw[tj, 2] * t2
    x1 = ow[tj, 1] + Rw[tj, 3] * t0 + Rw[tj, 4] * t1 + Rw[tj, 5] * t2
    x2 = ow[tj, 2] + Rw[tj, 6] * t0 + Rw[tj, 7] * t1 + Rw[tj, 8] * t2
    return x0, x1, x2


@kt.jit(**_INLINE)
def _tip(p, n):
    """The tip's world position (3 scalars) and its joint (after ``_fk``)."""
    tj = int(p[TIP])
    x0, x1, x2 = _point(p, n, tj, p, TIP_T)
    return x0, x1, x2, tj


#: the task modes (header TASK): the tip's position (m = 3), two of its world axes
#: (m = 2), or its pose (m = 12: the position, then the tip frame's world rotation R,
#: row-major; dx = [v, vec(dR/dt)] with dR/dt = [w]x R)
TASK_POSITION, TASK_AXES, TASK_POSE = 0, 1, 2


@kt.jit(**_INLINE)
def _task_rows(p):
    """The world axes of the task's position coordinates (3 for position and for the
    pose's first rows, else 2)."""
    if int(p[TASK]) != TASK_AXES:
        return 0, 1, 2
    return int(p[AX0]), int(p[AX1]), -1


@kt.jit(**_INLINE)
def _tip_rotation(p, n, a, b):
    """Entry (a, b) of the tip frame's world rotation R_tipjoint R_tip (after ``_fk``)."""
    tj = int(p[TIP])
    if tj < 0:
        return p[TIP_R + 3 * a + b]
    Rw = _frames(p, n)[0]
    acc = 0.0
    for c in range(3):
        acc += Rw[tj, 3 * a + c] * p[TIP_R + 3 * c + b]
    return acc


#: the rotation rows' stand-in outside the pose task (nothing computed)
_NO_ROTATION = (0.0,) * 9


@kt.jit(**_INLINE)
def _tip_rotation9(p, n):
    """The tip frame's world rotation, its 9 entries row-major (after ``_fk``)."""
    return (_tip_rotation(p, n, 0, 0), _tip_rotation(p, n, 0, 1), _tip_rotation(p, n, 0, 2),
            _tip_rotation(p, n, 1, 0), _tip_rotation(p, n, 1, 1), _tip_rotation(p, n, 1, 2),
            _tip_rotation(p, n, 2, 0), _tip_rotation(p, n, 2, 1), _tip_rotation(p, n, 2, 2))  # fmt: skip


@kt.kernel(kt.Q_P_VEC, **_KERNEL)
def chain_fkine(q, p, x):
    n = q.shape[0]
    _fk(q, p)
    x0, x1, x2, _ = _tip(p, n)
    r0, r1, r2 = _task_rows(p)
    for i, a in enumerate((r0, r1, r2)):
        if a >= 0:
            x[i] = x0 if a == 0 else (x1 if a == 1 else x2)
    if int(p[TASK]) == TASK_POSE:
        for a in range(3):
            for b in range(3):
                x[3 + 3 * a + b] = _tip_rotation(p, n, a, b)


@kt.kernel(kt.Q_P_MAT, **_KERNEL)
def chain_points(q, p, X):
    """X (n + 1, 3) m: every joint's world origin, then the tip (a skeleton to draw)."""
    n = q.shape[0]
    _fk(q, p)
    ow = _frames(p, n)[1]
    for j in range(n):
        for a in range(3):
            X[j, a] = ow[j, a]
    X[n, 0], X[n, 1], X[n, 2], _ = _tip(p, n)


@kt.kernel(kt.Q_P_MAT, **_KERNEL)
def chain_jacobian(q, p, J):
    n = q.shape[0]
    _fk(q, p)
    _, ow, zw, _ = _frames(p, n)
    x0, x1, x2, tj = _tip(p, n)
    rows = _task_rows(p)
    m = J.shape[0]
    pose = int(p[TASK]) == TASK_POSE
    Rt = _tip_rotation9(p, n) if pose else _NO_ROTATION  # once, for every column of the rotation rows
    for i in range(m):
        for j in range(n):
            J[i, j] = 0.0
    k = tj
    while k >= 0:
        d0, d1, d2 = x0 - ow[k, 0], x1 - ow[k, 1], x2 - ow[k, 2]
        c = (zw[k, 1] * d2 - zw[k, 2] * d1, zw[k, 2] * d0 - zw[k, 0] * d2,
             zw[k, 0] * d1 - zw[k, 1] * d0)  # fmt: skip
        if pose:  # d vec(R) / dq_k = vec([z_k]x R), column by column of R
            for i in range(3):
                J[i, k] = c[i]
            for b in range(3):
                e0, e1, e2 = Rt[b], Rt[3 + b], Rt[6 + b]
                J[3 + b, k] = zw[k, 1] * e2 - zw[k, 2] * e1
                J[6 + b, k] = zw[k, 2] * e0 - zw[k, 0] * e2
                J[9 + b, k] = zw[k, 0] * e1 - zw[k, 1] * e0
        else:
            for i in range(m):
                J[i, k] = c[rows[i]]
        k = _parent(p, k)


@kt.kernel(None, **_FAST)
def _omegas(p, n, v, Om):
    """Om_j = the angular velocity of frame j under joint rates v."""
    zw = _frames(p, n)[2]
    for j in range(n):
        par = _parent(p, j)
        for a in range(3):
            Om[j, a] = (0.0 if par < 0 else Om[par, a]) + zw[j, a] * v[j]


@kt.jit(**_INLINE)  # inlined: the passes call it per joint (a call costs 10-20 %)
def _kinematic_blocks(p, n, Yk, dot):
    """Y_k (Eq. 16) or, with ``dot``, d/dt Y_k along dq (after ``_omegas`` into OM
    (of v), OQ (of dq) and OD (the rate of OM)): the block of the translation t_i
    (in the frame f = parent of joint i, or the tip joint for the tip offset) is
    [omega_f]x R_f, and its rate [omega_f']x R_f + [omega_f]x [omega_f(dq)]x R_f."""
    Rw = _frames(p, n)[0]
    Om, Oq, Od = _rate_rows(p, n)
    rows = _task_rows(p)
    m = Yk.shape[0]
    for i in range(m):
        for b in range(Yk.shape[1]):
            Yk[i, b] = 0.0
    tj = int(p[TIP])
    k = tj
    blk = n
    frame = tj
    while True:
        if frame >= 0:
            for b in range(3):
                e0, e1, e2 = Rw[frame, b], Rw[frame, 3 + b], Rw[frame, 6 + b]  # R_f e_b
                w0, w1, w2 = Om[frame, 0], Om[frame, 1], Om[frame, 2]
                c0 = w1 * e2 - w2 * e1
                c1 = w2 * e0 - w0 * e2
                c2 = w0 * e1 - w1 * e0
                if dot:
                    g0, g1, g2 = Oq[frame, 0], Oq[frame, 1], Oq[frame, 2]
                    r0 = g1 * e2 - g2 * e1  # omega(dq) x R e_b
                    r1 = g2 * e0 - g0 * e2
                    r2 = g0 * e1 - g1 * e0
                    a0, a1, a2 = Od[frame, 0], Od[frame, 1], Od[frame, 2]
                    c0 = a1 * e2 - a2 * e1 + w1 * r2 - w2 * r1
                    c1 = a2 * e0 - a0 * e2 + w2 * r0 - w0 * r2
                    c2 = a0 * e1 - a1 * e0 + w0 * r1 - w1 * r0
                c = (c0, c1, c2)
                for i in range(m):
                    Yk[i, 3 * blk + b] = c[rows[i]]
        if k < 0:
            break
        blk = k
        frame = _parent(p, k)
        k = frame


@kt.kernel(kt.Q_DQ_P_MAT, **_KERNEL)
def chain_kinematic_regressor(q, dq, p, Yk):
    """Y_k(q, v = dq) (m, 3 (n + 1)): J(q) v = Y_k theta_k, theta_k the joint
    translations (each in its parent's frame) and the tip offset."""
    n = q.shape[0]
    _fk(q, p)
    _omegas(p, n, dq, _rate_rows(p, n)[0])
    _kinematic_blocks(p, n, Yk, False)


@kt.kernel(kt.Q_DQ_V_P_MAT, **_KERNEL)
def chain_kinematic_regressor_dot(q, dq, v, p, W):
    """d/dt Y_k(q, v) along dq, v held, in closed form: omega_j(v)' =
    omega_p(v)' + (omega_j(dq) x z_j) v_j and R_f' = [omega_f(dq)]x R_f."""
    n = q.shape[0]
    _fk(q, p)
    zw = _frames(p, n)[2]
    Om, Oq, Od = _rate_rows(p, n)
    _omegas(p, n, v, Om)
    _omegas(p, n, dq, Oq)
    for j in range(n):
        par = _parent(p, j)
        c0 = Oq[j, 1] * zw[j, 2] - Oq[j, 2] * zw[j, 1]
        c1 = Oq[j, 2] * zw[j, 0] - Oq[j, 0] * zw[j, 2]
        c2 = Oq[j, 0] * zw[j, 1] - Oq[j, 1] * zw[j, 0]
        for a, ca in enumerate((c0, c1, c2)):
            Od[j, a] = (0.0 if par < 0 else Od[par, a]) + ca * v[j]
    _kinematic_blocks(p, n, W, True)


@kt.kernel(kt.ESTIMATED_JACOBIAN_SIG, **_KERNEL)
def chain_estimated_jacobian(q, dq, thk, dthk, p, Jh, Jd):
    """Ĵ(q, theta_k) and its rate in closed form, one sweep. The rotations do not
    depend on the translations theta_k, so Ĵ is the geometric Jacobian of the chain
    with translations theta_k: column j = z_j x (x^ - o^_j) on the tip's path, with
    o^_j = o^_p + R_p t^_j and x^ = o^_tip + R_tip t^_tip. Its rate along dq (and
    theta_k' = dthk): z_j' x (x^ - o^_j) + z_j x (x^' - o^_j'), z_j' = omega_j x z_j,
    o^_j' = o^_p' + omega_p x (R_p t^_j) + R_p t^_j'. (This is Y_k(q, e_j) theta_k
    and Ydot_k(q, dq; e_j) theta_k + Y_k(q, e_j) theta_k', Eq. 84, without Y_k.)"""
    n = q.shape[0]
    _fk(q, p)
    Rw, _, zw, _ = _frames(p, n)
    P, Oq, Pd = _rate_rows(p, n)  # o^_j, omega_j(dq), o^_j'
    _omegas(p, n, dq, Oq)
    for j in range(n):
        par = _parent(p, j)
        for a in range(3):
            if par < 0:
                P[j, a] = thk[3 * j + a]
                Pd[j, a] = dthk[3 * j + a]
            else:
                r = 0.0
                rd = 0.0
                for b in range(3):
                    r += Rw[par, 3 * a + b] * thk[3 * j + b]
                    rd += Rw[par, 3 * a + b] * dthk[3 * j + b]
                P[j, a] = P[par, a] + r
                Pd[j, a] = Pd[par, a] + rd
        if par >= 0:  # + omega_p x (R_p t^_j), with R_p t^_j = o^_j - o^_p
            d0, d1, d2 = P[j, 0] - P[par, 0], P[j, 1] - P[par, 1], P[j, 2] - P[par, 2]
            w0, w1, w2 = Oq[par, 0], Oq[par, 1], Oq[par, 2]
            Pd[j, 0] += w1 * d2 - w2 * d1
            Pd[j, 1] += w2 * d0 - w0 * d2
            Pd[j, 2] += w0 * d1 - w1 * d0
    tj = int(p[TIP])
    t0, t1, t2 = thk[3 * n], thk[3 * n + 1], thk[3 * n + 2]
    u0, u1, u2 = dthk[3 * n], dthk[3 * n + 1], dthk[3 * n + 2]
    if tj < 0:
        x0, x1, x2, y0, y1, y2 = t0, t1, t2, u0, u1, u2
    else:
        R = Rw[tj]
        d0 = R[0] * t0 + R[1] * t1 + R[2] * t2  # R_tip t^_tip
        d1 = R[3] * t0 + R[4] * t1 + R[5] * t2
        d2 = R[6] * t0 + R[7] * t1 + R[8] * t2
        w0, w1, w2 = Oq[tj, 0], Oq[tj, 1], Oq[tj, 2]
        x0, x1, x2 = P[tj, 0] + d0, P[tj, 1] + d1, P[tj, 2] + d2
        y0 = Pd[tj, 0] + R[0] * u0 + R[1] * u1 + R[2] * u2 + w1 * d2 - w2 * d1
        y1 = Pd[tj, 1] + R[3] * u0 + R[4] * u1 + R[5] * u2 + w2 * d0 - w0 * d2
        y2 = Pd[tj, 2] + R[6] * u0 + R[7] * u1 + R[8] * u2 + w0 * d1 - w1 * d0
    rows = _task_rows(p)
    m = Jh.shape[0]
    for i in range(m):
        for j in range(n):
            Jh[i, j] = 0.0
            Jd[i, j] = 0.0
    k = tj
    while k >= 0:
        d0, d1, d2 = x0 - P[k, 0], x1 - P[k, 1], x2 - P[k, 2]
        e0, e1, e2 = y0 - Pd[k, 0], y1 - Pd[k, 1], y2 - Pd[k, 2]
        z0, z1, z2 = zw[k, 0], zw[k, 1], zw[k, 2]
        w0, w1, w2 = Oq[k, 0], Oq[k, 1], Oq[k, 2]
        g0, g1, g2 = w1 * z2 - w2 * z1, w2 * z0 - w0 * z2, w0 * z1 - w1 * z0  # z_k'
        c = (z1 * d2 - z2 * d1, z2 * d0 - z0 * d2, z0 * d1 - z1 * d0)
        cd = (g1 * d2 - g2 * d1 + z1 * e2 - z2 * e1, g2 * d0 - g0 * d2 + z2 * e0 - z0 * e2,
              g0 * d1 - g1 * d0 + z0 * e1 - z1 * e0)  # fmt: skip
        for i in range(m):
            Jh[i, k] = c[rows[i]]
            Jd[i, k] = cd[rows[i]]
        k = _parent(p, k)


#: the model kernels in kernel_types order


# --- the pose of a frame (issue 41) -----------------------------------------------
#: a frame's spec (13,): the joint whose body carries it (-1: the base), then its
#: rotation R_f (9, row-major) and origin t_f (3) in that joint's frame (a URDF
#: frame's placement composed with a tool offset: ``UrdfRobot.frame_spec``)
FRAME_SPEC_SIZE = 13
FRAME_POSE_SIG = kt.types.void(kt.vec, kt.vec, kt.vec, kt.mat, kt.vec)  # q, p, spec, R, x
FRAME_JACOBIAN_SIG = kt.types.void(kt.vec, kt.vec, kt.vec, kt.mat)  # q, p, spec, J (6, n)
FRAME_DRIFT_SIG = kt.types.void(kt.vec, kt.vec, kt.vec, kt.vec, kt.vec)  # q, dq, p, spec, out (6,)


@kt.jit(**_INLINE)
def _frame_origin(p, n, spec):
    """The frame's world origin (3 scalars) and its joint (after ``_fk``)."""
    tj = int(spec[0])
    x0, x1, x2 = _point(p, n, tj, spec, 10)
    return x0, x1, x2, tj


@kt.kernel(FRAME_POSE_SIG, **_KERNEL)
def chain_frame_pose(q, p, spec, R, x):
    """The frame's world rotation R (3, 3) and origin x (3,) m: R = R_j R_f, x = o_j
    + R_j t_f with (R_j, o_j) its joint's frame from the forward kinematics."""
    n = q.shape[0]
    _fk(q, p)
    x[0], x[1], x[2], tj = _frame_origin(p, n, spec)
    if tj < 0:
        for a in range(3):
            for b in range(3):
                R[a, b] = spec[1 + 3 * a + b]
        return
    Rw = _frames(p, n)[0]
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += Rw[tj, 3 * a + c] * spec[1 + 3 * c + b]
            R[a, b] = acc


@kt.kernel(FRAME_JACOBIAN_SIG, **_KERNEL)
def chain_frame_jacobian(q, p, spec, J):
    """The frame's 6 x n geometric Jacobian, world-aligned, linear rows first
    (Pinocchio's LOCAL_WORLD_ALIGNED): column k of an ancestor joint k is
    (z_k x (x - o_k), z_k), of any other joint zero."""
    n = q.shape[0]
    _fk(q, p)
    _, ow, zw, _ = _frames(p, n)
    x0, x1, x2, tj = _frame_origin(p, n, spec)
    for i in range(6):
        for j in range(n):
            J[i, j] = 0.0
    k = tj
    while k >= 0:
        d0, d1, d2 = x0 - ow[k, 0], x1 - ow[k, 1], x2 - ow[k, 2]
        J[0, k] = zw[k, 1] * d2 - zw[k, 2] * d1
        J[1, k] = zw[k, 2] * d0 - zw[k, 0] * d2
        J[2, k] = zw[k, 0] * d1 - zw[k, 1] * d0
        J[3, k] = zw[k, 0]
        J[4, k] = zw[k, 1]
        J[5, k] = zw[k, 2]
        k = _parent(p, k)


@kt.jit(**_INLINE)
def _on_path(p, k, j):
    """Whether joint k is j or one of its ancestors."""
    while j > k:
        j = _parent(p, j)
    return j == k


@kt.jit(**_INLINE)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@kt.kernel(FRAME_DRIFT_SIG, **_KERNEL)
def chain_frame_drift(q, dq, p, spec, out):
    """dJ/dt dq (6,) of :func:`chain_frame_jacobian`: the frame origin's classical
    acceleration and the frame's angular acceleration at ddq = 0 (world-aligned).

    With z_k fixed in joint k's parent body, dz_k/dt = w_par x z_k (w_par the
    parent's angular velocity), and the column's derivative is (dz_k x (x - o_k) +
    z_k x (dx - do_k), dz_k). Summed with dq_k, the linear part is A x x - B + C x dx
    - D with A = sum dq_k dz_k (the angular part), B = sum dq_k dz_k x o_k, C = sum
    dq_k z_k and D = sum dq_k z_k x do_k: one pass from the root to the frame's
    joint, the parent's w and do carried along (parents come before children)."""
    n = q.shape[0]
    _fk(q, p)
    _, ow, zw, _ = _frames(p, n)
    x0, x1, x2, tj = _frame_origin(p, n, spec)
    w0 = w1 = w2 = 0.0  # the angular velocity of the last ancestor's body
    o0 = o1 = o2 = 0.0  # the last ancestor's origin, and its velocity
    v0 = v1 = v2 = 0.0
    A0 = A1 = A2 = B0 = B1 = B2 = C0 = C1 = C2 = D0 = D1 = D2 = 0.0
    first = True
    for k in range(tj + 1):
        if not _on_path(p, k, tj):
            continue  # not on the path to the frame
        if first:  # the first joint's origin is fixed to the base
            v0 = v1 = v2 = 0.0
            first = False
        else:
            c0, c1, c2 = _cross(w0, w1, w2, ow[k, 0] - o0, ow[k, 1] - o1, ow[k, 2] - o2)
            v0, v1, v2 = v0 + c0, v1 + c1, v2 + c2
        o0, o1, o2 = ow[k, 0], ow[k, 1], ow[k, 2]
        z0, z1, z2 = zw[k, 0], zw[k, 1], zw[k, 2]
        e0, e1, e2 = _cross(w0, w1, w2, z0, z1, z2)  # dz_k/dt
        s = dq[k]
        A0, A1, A2 = A0 + s * e0, A1 + s * e1, A2 + s * e2
        b0, b1, b2 = _cross(e0, e1, e2, o0, o1, o2)
        B0, B1, B2 = B0 + s * b0, B1 + s * b1, B2 + s * b2
        C0, C1, C2 = C0 + s * z0, C1 + s * z1, C2 + s * z2
        d0, d1, d2 = _cross(z0, z1, z2, v0, v1, v2)
        D0, D1, D2 = D0 + s * d0, D1 + s * d1, D2 + s * d2
        w0, w1, w2 = w0 + s * z0, w1 + s * z1, w2 + s * z2
    if tj < 0:
        for i in range(6):
            out[i] = 0.0
        return
    c0, c1, c2 = _cross(w0, w1, w2, x0 - o0, x1 - o1, x2 - o2)
    xd0, xd1, xd2 = v0 + c0, v1 + c1, v2 + c2  # the frame origin's velocity
    a0, a1, a2 = _cross(A0, A1, A2, x0, x1, x2)
    f0, f1, f2 = _cross(C0, C1, C2, xd0, xd1, xd2)
    out[0] = a0 - B0 + f0 - D0
    out[1] = a1 - B1 + f1 - D1
    out[2] = a2 - B2 + f2 - D2
    out[3], out[4], out[5] = A0, A1, A2
