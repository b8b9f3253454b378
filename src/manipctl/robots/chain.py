"""Compiled O(n) recursive dynamics for a tree of revolute joints (any URDF arm).

Every quantity is a spatial vector in world coordinates about the world origin
(Featherstone 2008, Ch. 2): a motion ``(omega, v_O)`` and a force ``(n_O, f)``.
In one common frame a child needs no coordinate transform from its parent, so
each algorithm is a few lines over the parent array. Joint j is a revolute joint
about the world line through ``o_j`` with direction ``z_j``: its motion subspace
is ``S_j = (z_j, o_j x z_j)``.

The algorithms (each one forward-kinematics sweep, then O(n) passes):

- forward dynamics by the articulated-body algorithm, joint damping in the bias
  (``chain_forward_dynamics``; Featherstone 2008, Table 7.1 in a common frame);
- the bias C(q, dq) dq + D dq + g(q) in one Newton-Euler pass (``chain_bias``);
- M(q) by the composite-rigid-body algorithm (``chain_inertia``);
- the Christoffel C (Eq. 6) column by column from one *bilinear* Newton-Euler pass:
  every product of two velocities in the recursion, ``v x S_j dq_j`` and
  ``v x* I v``, is replaced by its symmetric bilinear form in (u, w), which gives
  B(u, w) = C(q, u) w with C(q, u) w = C(q, w) u (Christoffel's C: Property 2,
  Mdot - 2 C skew, holds);
- the Slotine-Li torque Y(q, dq, dq_r, ddq_r) theta (Eq. 45) in the same bilinear
  pass with u = dq, w = dq_r, the joint accelerations ddq_r, gravity, and the
  inertias built from theta (Niemeyer & Slotine 1991: no regressor is formed);
- Y^T s in one more pass: (Y^T s)_j = sigma_j^T df_j/dtheta_j with sigma_j the
  spatial velocity of body j under joint rates s (forward), so the adaptive update
  -L Y^T s needs no n x 11 n matrix (``chain_regressor_products``);
- the explicit regressor Y (row k = (Y^T e_k)^T) and the gravity regressor, kept
  for checks, identification and base parameters;
- the kinematic regressor Y_k (Eq. 16) and its time derivative in closed form.

Parameters (10 per body, Pinocchio's standard order): m, h = m c (3), the
rotational inertia about the joint origin (xx, xy, yy, xz, yz, zz), all in the
joint frame, then one viscous coefficient per joint; theta may be an estimate
(non-physical: the recursions are linear in it).

Scratch: the kernels allocate nothing. The parameter vector ``p`` ends with the
kernels' own scratch space (``scratch_size(n)`` floats, located by the header
entry ``SCR``), so a kernel's caller gives the scratch with the parameters: every
simulation, batch member and step controller holds its own copy of ``p``
(``KernelRobot.kernel_params``), and no kernel keeps anything there between calls.

Layout of ``p``::

    header (HDR) | per joint STRIDE: parent, R (9), t (3), axis (3), m, c (3), I_com (6)
    | damping (n) | base columns (NBASE) | theta of the plant (11 n) | scratch
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt

#: compiled without numba's reference counting: these kernels cannot allocate (the
#: compiler refuses), and the views into the scratch cost no atomic incref/decref
_FAST = {"cache": True, "_nrt": False}
_INLINE = {"cache": True, "inline": "always", "_nrt": False}
_KERNEL = {"cache": True, "error_model": "numpy", "_nrt": False}

# header entries
N, TASK, AX0, AX1, TIP, REGMODE, NBASE, THETA, SCR = range(9)
GRAV = 9  # 3
TIP_T = 12  # 3
TIP_R = 15  # 9
HDR = 24
#: the fields of one joint's block, named once: its parent joint (-1 for the base),
#: the joint frame's rotation R (9, row-major) and translation t (3) in the parent's
#: frame, the joint axis (3, unit), the body's mass, its centre of mass c (3) and its
#: rotational inertia about c (6: xx, xy, yy, xz, yz, zz), all in the joint frame
J_PARENT, J_R, J_T, J_AXIS, J_MASS, J_COM, J_INERTIA = 0, 1, 10, 13, 16, 17, 20
STRIDE = 26  # floats per joint: the fields above

# scratch slots: (name, floats per joint), then FIXED floats
_SLOTS = (
    ("RW", 9), ("OW", 3), ("ZW", 3), ("SJ", 6), ("V1", 6), ("V2", 6), ("AC", 6),
    ("FC", 6), ("SG", 6), ("IA", 36), ("PA", 6), ("UU", 6), ("DD", 1), ("UJ", 1),
    ("CJ", 6), ("TH", 11), ("WF", 11), ("OM", 3), ("OD", 3), ("OQ", 3), ("E", 1), ("Z", 1), ("QK", 1),
)  # fmt: skip
_AT = {}
_o = 0
for _name, _w in _SLOTS:
    _AT[_name] = _o
    _o += _w
PER_JOINT = _o
FIXED = 24  # two spatial temporaries, and the flag of the kinematics in the scratch
KINEMATICS_VALID = FIXED - 1  # 1.0 once the scratch holds the kinematics of q = QK
(S_RW, S_OW, S_ZW, S_SJ, S_V1, S_V2, S_AC, S_FC, S_SG, S_IA, S_PA, S_UU, S_DD, S_UJ, S_CJ,
 S_TH, S_WF, S_OM, S_OD, S_OQ, S_EV, S_ZV, S_QK) = (_AT[k] for k, _ in _SLOTS)  # fmt: skip


def scratch_size(n: int) -> int:
    """Floats of scratch the kernels need for an n-joint chain."""
    return PER_JOINT * n + FIXED


def inertia_matrix(six) -> np.ndarray:
    """(3, 3) rotational inertia from its six stored entries (xx, xy, yy, xz, yz, zz)."""
    xx, xy, yy, xz, yz, zz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def inertia_six(I) -> list:
    """The six stored entries (xx, xy, yy, xz, yz, zz) of a (3, 3) rotational inertia."""
    return [I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]]


def finish(core: np.ndarray, n: int, independent=()) -> np.ndarray:
    """The full parameter vector from its first HDR + STRIDE n + n entries (header,
    joints, damping): the base columns (``independent``; none for the standard
    parameters), the plant's theta (11 n) and zeroed scratch."""
    core = np.asarray(core, dtype=float)[: HDR + STRIDE * n + n]
    idx = np.asarray(independent, dtype=float).reshape(-1)
    th = np.empty(11 * n)
    for j in range(n):
        o = HDR + STRIDE * j
        m, c, I6 = core[o + J_MASS], core[o + J_COM : o + J_COM + 3], core[o + J_INERTIA : o + J_INERTIA + 6]
        Io = inertia_matrix(I6) + m * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axis
        th[10 * j : 10 * j + 10] = [m, *(m * c), *inertia_six(Io)]
    th[10 * n :] = core[HDR + STRIDE * n :]
    p = np.concatenate([core, idx, th, np.zeros(scratch_size(n))])
    p[REGMODE] = 1.0 if idx.size else 0.0
    p[NBASE] = idx.size
    p[THETA] = core.size + idx.size
    p[SCR] = core.size + idx.size + th.size
    return p  # zeroed scratch: the kinematics flag (KINEMATICS_VALID) is off


# --- views into the scratch ------------------------------------------------------
@kt.jit(**_INLINE)
def _rows(p, slot, n, width):
    a = int(p[SCR]) + slot * n
    return p[a : a + width * n].reshape((n, width))


@kt.jit(**_INLINE)
def _vector(p, slot, n, size):
    a = int(p[SCR]) + slot * n
    return p[a : a + size]


@kt.jit(**_INLINE)
def _fixed(p, n, k, size):
    """Fixed scratch (after the per-joint slots) at k."""
    a = int(p[SCR]) + PER_JOINT * n + k
    return p[a : a + size]


@kt.jit(**_INLINE)
def _frames(p, n):
    """The kinematics in the scratch (after ``_fk``): every joint frame's world
    rotation (n, 9), origin (n, 3), axis (n, 3) and motion subspace (n, 6)."""
    return _rows(p, S_RW, n, 9), _rows(p, S_OW, n, 3), _rows(p, S_ZW, n, 3), _rows(p, S_SJ, n, 6)


@kt.jit(**_INLINE)
def _pass_rows(p, n):
    """The rows of one Newton-Euler pass (n, 6 each): the velocities V1 and V2, the
    accelerations, the forces and the velocities under s (``_transpose_pass``)."""
    return (_rows(p, S_V1, n, 6), _rows(p, S_V2, n, 6), _rows(p, S_AC, n, 6),
            _rows(p, S_FC, n, 6), _rows(p, S_SG, n, 6))  # fmt: skip


@kt.jit(**_INLINE)
def _rate_rows(p, n):
    """Angular velocities (n, 3 each) under v and dq, and the rate of the first."""
    return _rows(p, S_OM, n, 3), _rows(p, S_OQ, n, 3), _rows(p, S_OD, n, 3)


@kt.jit(**_INLINE)
def _clear(v):
    for k in range(v.shape[0]):
        v[k] = 0.0


@kt.jit(**_INLINE)
def _parent(p, j):
    return int(p[HDR + STRIDE * j + J_PARENT])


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


# --- spatial algebra -----------------------------------------------------------------
@kt.jit(**_INLINE)
def _crm_add(v, m, scale, out):
    """out += scale (v x m) for motions v, m (6,)."""
    out[0] += scale * (v[1] * m[2] - v[2] * m[1])
    out[1] += scale * (v[2] * m[0] - v[0] * m[2])
    out[2] += scale * (v[0] * m[1] - v[1] * m[0])
    out[3] += scale * (v[1] * m[5] - v[2] * m[4] + v[4] * m[2] - v[5] * m[1])
    out[4] += scale * (v[2] * m[3] - v[0] * m[5] + v[5] * m[0] - v[3] * m[2])
    out[5] += scale * (v[0] * m[4] - v[1] * m[3] + v[3] * m[1] - v[4] * m[0])


@kt.jit(**_INLINE)
def _crf_add(v, f, scale, out):
    """out += scale (v x* f) for a motion v and a force f (6,)."""
    out[0] += scale * (v[1] * f[2] - v[2] * f[1] + v[4] * f[5] - v[5] * f[4])
    out[1] += scale * (v[2] * f[0] - v[0] * f[2] + v[5] * f[3] - v[3] * f[5])
    out[2] += scale * (v[0] * f[1] - v[1] * f[0] + v[3] * f[4] - v[4] * f[3])
    out[3] += scale * (v[1] * f[5] - v[2] * f[4])
    out[4] += scale * (v[2] * f[3] - v[0] * f[5])
    out[5] += scale * (v[0] * f[4] - v[1] * f[3])


@kt.jit(**_INLINE)
def _dot6(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


@kt.jit(**_INLINE)
def _local(R, r, x):
    """A motion x at the world origin, at the joint origin r in the joint frame R:
    (R^T omega, R^T (v_O + omega x r))."""
    wx, wy, wz = x[0], x[1], x[2]
    vx = x[3] + wy * r[2] - wz * r[1]
    vy = x[4] + wz * r[0] - wx * r[2]
    vz = x[5] + wx * r[1] - wy * r[0]
    return (
        R[0] * wx + R[3] * wy + R[6] * wz,
        R[1] * wx + R[4] * wy + R[7] * wz,
        R[2] * wx + R[5] * wy + R[8] * wz,
        R[0] * vx + R[3] * vy + R[6] * vz,
        R[1] * vx + R[4] * vy + R[7] * vz,
        R[2] * vx + R[5] * vy + R[8] * vz,
    )


@kt.jit(**_INLINE)  # inlined: the passes call it per joint (a call costs 10-20 %)
def _inertia_times(th, k, R, r, x, out, scale):
    """out += scale I x: the spatial inertia of the body with parameters th[k:k+10]
    (local, about its joint origin r, frame R) times the motion x (world origin)."""
    w0, w1, w2, l0, l1, l2 = _local(R, r, x)
    m = th[k]
    h0, h1, h2 = th[k + 1], th[k + 2], th[k + 3]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = th[k + 4], th[k + 5], th[k + 6], th[k + 7], th[k + 8], th[k + 9]
    L0 = Ixx * w0 + Ixy * w1 + Ixz * w2 + h1 * l2 - h2 * l1  # I w + h x v
    L1 = Ixy * w0 + Iyy * w1 + Iyz * w2 + h2 * l0 - h0 * l2
    L2 = Ixz * w0 + Iyz * w1 + Izz * w2 + h0 * l1 - h1 * l0
    P0 = m * l0 - (h1 * w2 - h2 * w1)  # m v - h x w
    P1 = m * l1 - (h2 * w0 - h0 * w2)
    P2 = m * l2 - (h0 * w1 - h1 * w0)
    f0 = R[0] * P0 + R[1] * P1 + R[2] * P2
    f1 = R[3] * P0 + R[4] * P1 + R[5] * P2
    f2 = R[6] * P0 + R[7] * P1 + R[8] * P2
    n0 = R[0] * L0 + R[1] * L1 + R[2] * L2 + r[1] * f2 - r[2] * f1  # about the origin
    n1 = R[3] * L0 + R[4] * L1 + R[5] * L2 + r[2] * f0 - r[0] * f2
    n2 = R[6] * L0 + R[7] * L1 + R[8] * L2 + r[0] * f1 - r[1] * f0
    out[0] += scale * n0
    out[1] += scale * n1
    out[2] += scale * n2
    out[3] += scale * f0
    out[4] += scale * f1
    out[5] += scale * f2


@kt.jit(**_INLINE)  # inlined: the passes call it per joint (a call costs 10-20 %)
def _world_inertia(th, k, R, r, out):
    """out (36, row-major 6 x 6) <- the spatial inertia at the world origin of the
    body with parameters th[k:k+10] (local, about its joint origin r, frame R):
    [[I_O, [h_O]x], [-[h_O]x, m 1]] with h_w = R h, I_w = R I R^T about r, and
    h_O = h_w + m r, I_O = I_w + (2 h_w.r + m r.r) 1 - r h_w^T - h_w r^T - m r r^T."""
    m = th[k]
    h0, h1, h2 = th[k + 1], th[k + 2], th[k + 3]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = th[k + 4], th[k + 5], th[k + 6], th[k + 7], th[k + 8], th[k + 9]
    hw0 = R[0] * h0 + R[1] * h1 + R[2] * h2
    hw1 = R[3] * h0 + R[4] * h1 + R[5] * h2
    hw2 = R[6] * h0 + R[7] * h1 + R[8] * h2
    r0, r1, r2 = r[0], r[1], r[2]
    diag = 2.0 * (hw0 * r0 + hw1 * r1 + hw2 * r2) + m * (r0 * r0 + r1 * r1 + r2 * r2)
    for a in range(3):
        # row a of I R^T: (I R^T)[b, a] = sum_c I[b, c] R[a, c]
        ra0, ra1, ra2 = R[3 * a], R[3 * a + 1], R[3 * a + 2]
        t0 = Ixx * ra0 + Ixy * ra1 + Ixz * ra2
        t1 = Ixy * ra0 + Iyy * ra1 + Iyz * ra2
        t2 = Ixz * ra0 + Iyz * ra1 + Izz * ra2
        ha = hw0 if a == 0 else (hw1 if a == 1 else hw2)
        rr = r0 if a == 0 else (r1 if a == 1 else r2)
        for b in range(a, 3):
            Iw = R[3 * b] * t0 + R[3 * b + 1] * t1 + R[3 * b + 2] * t2
            hb = hw0 if b == 0 else (hw1 if b == 1 else hw2)
            rb = r0 if b == 0 else (r1 if b == 1 else r2)
            v = Iw - rr * hb - ha * rb - m * rr * rb
            if a == b:
                v += diag
            out[6 * a + b] = v
            out[6 * b + a] = v
    g0, g1, g2 = hw0 + m * r0, hw1 + m * r1, hw2 + m * r2  # h_O
    # [h_O]x (top right) and -[h_O]x = [h_O]x^T (bottom left)
    out[3], out[4], out[5] = 0.0, -g2, g1
    out[9], out[10], out[11] = g2, 0.0, -g0
    out[15], out[16], out[17] = -g1, g0, 0.0
    out[18], out[19], out[20] = 0.0, g2, -g1
    out[24], out[25], out[26] = -g2, 0.0, g0
    out[30], out[31], out[32] = g1, -g0, 0.0
    for a in range(3):
        for b in range(3):
            out[6 * (3 + a) + 3 + b] = m if a == b else 0.0


@kt.jit(**_INLINE)
def _times36(A, x, out):
    """out <- A x for A (36, row-major 6 x 6)."""
    for a in range(6):
        out[a] = (A[6 * a] * x[0] + A[6 * a + 1] * x[1] + A[6 * a + 2] * x[2]
                  + A[6 * a + 3] * x[3] + A[6 * a + 4] * x[4] + A[6 * a + 5] * x[5])  # fmt: skip


@kt.jit(**_INLINE)  # inlined: the passes call it per joint (a call costs 10-20 %)
def _grad_add(R, r, x, y, scale, out, k):
    """out[k:k+10] += scale d(x^T I y)/d theta for the body at (R, r): the regressor
    of the pairing of two motions x, y through the body's inertia."""
    a0, a1, a2, b0, b1, b2 = _local(R, r, x)
    c0, c1, c2, d0, d1, d2 = _local(R, r, y)
    out[k] += scale * (b0 * d0 + b1 * d1 + b2 * d2)
    # h: v_y x w_x + v_x x w_y
    out[k + 1] += scale * (d1 * a2 - d2 * a1 + b1 * c2 - b2 * c1)
    out[k + 2] += scale * (d2 * a0 - d0 * a2 + b2 * c0 - b0 * c2)
    out[k + 3] += scale * (d0 * a1 - d1 * a0 + b0 * c1 - b1 * c0)
    out[k + 4] += scale * (a0 * c0)
    out[k + 5] += scale * (a0 * c1 + a1 * c0)
    out[k + 6] += scale * (a1 * c1)
    out[k + 7] += scale * (a0 * c2 + a2 * c0)
    out[k + 8] += scale * (a1 * c2 + a2 * c1)
    out[k + 9] += scale * (a2 * c2)


# --- the passes ----------------------------------------------------------------------
#: what the velocities of a pass are: two (bilinear), one (u = w: Newton-Euler) or none
BILINEAR, QUADRATIC, STATIC = 0, 1, 2


@kt.kernel(None, **_FAST)  # one compilation: its flags are runtime values
def _motion(p, n, u, w, acc, grav, kind):
    """Forward: V1 = velocities under u, V2 under w, AC the accelerations of the
    bilinear Newton-Euler recursion: a_j = a_p + S_j acc_j + 1/2 (V1_j x S_j w_j +
    V2_j x S_j u_j), a_base = (0, -g) when ``grav``. With u = w (``kind`` QUADRATIC)
    it is Newton-Euler; STATIC: no velocity terms at all (u = w = 0)."""
    S = _frames(p, n)[3]
    A1, A2, A, _, _ = _pass_rows(p, n)
    for j in range(n):
        par = _parent(p, j)
        for k in range(6):
            if par < 0:
                A1[j, k] = S[j, k] * u[j]
                A2[j, k] = S[j, k] * w[j]
                A[j, k] = S[j, k] * acc[j]
                if grav and k >= 3:
                    A[j, k] -= p[GRAV + k - 3]
            else:
                A1[j, k] = A1[par, k] + S[j, k] * u[j]
                A2[j, k] = A2[par, k] + S[j, k] * w[j]
                A[j, k] = A[par, k] + S[j, k] * acc[j]
        if kind == QUADRATIC:
            _crm_add(A1[j], S[j], u[j], A[j])
        elif kind == BILINEAR:
            _crm_add(A1[j], S[j], 0.5 * w[j], A[j])
            _crm_add(A2[j], S[j], 0.5 * u[j], A[j])


@kt.kernel(None, **_FAST)  # one compilation: its flags are runtime values
def _forces(p, n, th, damp, w, tau, kind):
    """Backward, after ``_motion``: f_j = I_j a_j + 1/2 (V1 x* I V2 + V2 x* I V1),
    tau_j = S_j . (sum of f over the subtree of j) (+ theta_d_j w_j when ``damp``),
    with the inertias of th (11 n: 10 per body, then damping)."""
    Rw, ow, _, S = _frames(p, n)
    A1, A2, A, F, _ = _pass_rows(p, n)
    t1 = _fixed(p, n, 0, 6)
    for j in range(n):
        f = F[j]
        _clear(f)
        _inertia_times(th, 10 * j, Rw[j], ow[j], A[j], f, 1.0)
        if kind == STATIC:
            continue
        _clear(t1)
        _inertia_times(th, 10 * j, Rw[j], ow[j], A2[j], t1, 1.0)
        if kind == QUADRATIC:
            _crf_add(A1[j], t1, 1.0, f)
            continue
        _crf_add(A1[j], t1, 0.5, f)
        _clear(t1)
        _inertia_times(th, 10 * j, Rw[j], ow[j], A1[j], t1, 1.0)
        _crf_add(A2[j], t1, 0.5, f)
    for j in range(n - 1, -1, -1):
        tau[j] = _dot6(S[j], F[j])
        if damp:
            tau[j] += th[10 * n + j] * w[j]
        par = _parent(p, j)
        if par >= 0:
            for k in range(6):
                F[par, k] += F[j, k]


@kt.kernel(None, **_FAST)
def _transpose_pass(p, n, s, w, out):
    """After ``_motion``: out (11 n) = Y^T s, the regressor of s^T tau:
    per body sigma_j^T f_j with sigma_j = sigma_p + S_j s_j, i.e.
    grad(sigma, a) - 1/2 grad(V1 x sigma, V2) - 1/2 grad(V2 x sigma, V1), then the
    damping columns s_j w_j."""
    Rw, ow, _, S = _frames(p, n)
    A1, A2, A, _, G = _pass_rows(p, n)
    t1 = _fixed(p, n, 0, 6)
    for j in range(n):
        par = _parent(p, j)
        for k in range(6):
            G[j, k] = (0.0 if par < 0 else G[par, k]) + S[j, k] * s[j]
        _clear(out[10 * j : 10 * j + 10])
        _grad_add(Rw[j], ow[j], G[j], A[j], 1.0, out, 10 * j)
        _clear(t1)
        _crm_add(A1[j], G[j], 1.0, t1)
        _grad_add(Rw[j], ow[j], t1, A2[j], -0.5, out, 10 * j)
        _clear(t1)
        _crm_add(A2[j], G[j], 1.0, t1)
        _grad_add(Rw[j], ow[j], t1, A1[j], -0.5, out, 10 * j)
    for j in range(n):
        out[10 * n + j] = s[j] * w[j]


@kt.jit(**_INLINE)
def _theta(p, n):
    """The plant's own theta (11 n) in p."""
    a = int(p[THETA])
    return p[a : a + 11 * n]


@kt.jit(**_INLINE)
def _zeros(p, n):
    z = _vector(p, S_ZV, n, n)
    _clear(z)
    return z


@kt.jit(**_INLINE)
def _static(q, p, n):
    """The kinematics of q and a pass at rest (gravity only); returns the zeros."""
    _fk(q, p)
    z = _zeros(p, n)
    _motion(p, n, z, z, z, True, STATIC)
    return z


@kt.jit(**_INLINE)
def _full_theta(p, n, theta):
    """theta in the regressor's parameters (standard, or base) as standard
    parameters with the same torque: the base ones scattered onto their columns."""
    if int(p[REGMODE]) == 0:
        return theta
    th = _vector(p, S_TH, n, 11 * n)
    _clear(th)
    o = HDR + STRIDE * n + n
    for c in range(int(p[NBASE])):
        th[int(p[o + c])] = theta[c]
    return th


@kt.jit(**_INLINE)
def _gather(p, n, full, out):
    """out <- the regressor's columns (standard, or base) of a full (11 n) row."""
    if int(p[REGMODE]) == 0:
        for c in range(11 * n):
            out[c] = full[c]
    else:
        o = HDR + STRIDE * n + n
        for c in range(int(p[NBASE])):
            out[c] = full[int(p[o + c])]


# --- the Robot contract ----------------------------------------------------------
@kt.kernel(kt.Q_DQ_U_P_VEC, **_KERNEL)
def chain_forward_dynamics(q, dq, u, p, ddq):
    """Eq. 3 solved for ddq by the articulated-body algorithm (world frame)."""
    n = q.shape[0]
    _fk(q, p)
    Rw, ow, _, S = _frames(p, n)
    V, _, A, _, _ = _pass_rows(p, n)
    c = _rows(p, S_CJ, n, 6)
    IA = _rows(p, S_IA, n, 36)
    pA = _rows(p, S_PA, n, 6)
    U = _rows(p, S_UU, n, 6)
    Dd = _vector(p, S_DD, n, n)
    uu = _vector(p, S_UJ, n, n)
    th = _theta(p, n)
    t1 = _fixed(p, n, 6, 6)
    for j in range(n):
        par = _parent(p, j)
        for k in range(6):
            V[j, k] = (0.0 if par < 0 else V[par, k]) + S[j, k] * dq[j]
            c[j, k] = 0.0
            pA[j, k] = 0.0
        _crm_add(V[j], S[j], dq[j], c[j])  # v_j x S_j dq_j
        _world_inertia(th, 10 * j, Rw[j], ow[j], IA[j])
        _times36(IA[j], V[j], t1)
        _crf_add(V[j], t1, 1.0, pA[j])  # v x* I v
    for j in range(n - 1, -1, -1):
        Ij = IA[j]
        for k in range(6):
            acc = 0.0
            for l_ in range(6):
                acc += Ij[6 * k + l_] * S[j, l_]
            U[j, k] = acc
        Dd[j] = _dot6(S[j], U[j])
        uu[j] = u[j] - th[10 * n + j] * dq[j] - _dot6(S[j], pA[j])
        par = _parent(p, j)
        if par >= 0:
            inv = 1.0 / Dd[j]
            for k in range(6):
                acc = pA[j, k] + U[j, k] * uu[j] * inv
                for l_ in range(6):
                    Ia = Ij[6 * k + l_] - U[j, k] * U[j, l_] * inv
                    IA[par, 6 * k + l_] += Ia
                    acc += Ia * c[j, l_]
                pA[par, k] += acc
    for j in range(n):
        par = _parent(p, j)
        for k in range(6):
            if par < 0:
                A[j, k] = c[j, k] - (p[GRAV + k - 3] if k >= 3 else 0.0)
            else:
                A[j, k] = A[par, k] + c[j, k]
        ddq[j] = (uu[j] - _dot6(U[j], A[j])) / Dd[j]
        for k in range(6):
            A[j, k] += S[j, k] * ddq[j]


@kt.kernel(kt.Q_DQ_P_VEC, **_KERNEL)
def chain_bias(q, dq, p, h):
    """h = C(q, dq) dq + D dq + g(q): one Newton-Euler pass."""
    n = q.shape[0]
    _fk(q, p)
    _motion(p, n, dq, dq, _zeros(p, n), True, QUADRATIC)
    _forces(p, n, _theta(p, n), True, dq, h, QUADRATIC)


@kt.kernel(kt.Q_P_VEC, **_KERNEL)
def chain_gravity(q, p, g):
    n = q.shape[0]
    _forces(p, n, _theta(p, n), False, _static(q, p, n), g, STATIC)


@kt.jit(**_INLINE)
def _related(p, i, j):
    """Whether i is j, an ancestor or a descendant of j."""
    a, b = (i, j) if i < j else (j, i)  # a parent's index is below its child's
    while b > a:
        b = _parent(p, b)
    return b == a


@kt.kernel(kt.Q_P_MAT, **_KERNEL)
def chain_inertia(q, p, M):
    """M(q) by the composite-rigid-body algorithm."""
    n = q.shape[0]
    _fk(q, p)
    Rw, ow, _, S = _frames(p, n)
    Ic = _rows(p, S_IA, n, 36)
    th = _theta(p, n)
    t1 = _fixed(p, n, 6, 6)
    for j in range(n):
        _world_inertia(th, 10 * j, Rw[j], ow[j], Ic[j])
    for j in range(n - 1, -1, -1):
        for k in range(6):
            acc = 0.0
            for l_ in range(6):
                acc += Ic[j, 6 * k + l_] * S[j, l_]
            t1[k] = acc  # the composite inertia of the subtree times S_j
        i = j
        while i >= 0:
            v = _dot6(S[i], t1)
            M[i, j] = v
            M[j, i] = v
            i = _parent(p, i)
        par = _parent(p, j)
        if par >= 0:
            for k in range(36):
                Ic[par, k] += Ic[j, k]
    for i in range(n):  # entries outside the ancestor lines (branching trees)
        for j in range(n):
            if not _related(p, i, j):
                M[i, j] = 0.0


@kt.kernel(kt.Q_DQ_P_MAT, **_KERNEL)
def chain_coriolis(q, dq, p, C):
    """The Christoffel C (Eq. 6): column j = B(dq, e_j) of the bilinear pass."""
    n = q.shape[0]
    _fk(q, p)
    z = _zeros(p, n)
    e = _vector(p, S_EV, n, n)
    col = _vector(p, S_UJ, n, n)
    th = _theta(p, n)
    for i in range(n):
        e[i] = 0.0
    for j in range(n):
        e[j] = 1.0
        _motion(p, n, dq, e, z, False, BILINEAR)
        _forces(p, n, th, False, e, col, BILINEAR)
        e[j] = 0.0
        for i in range(n):
            C[i, j] = col[i]


@kt.kernel(kt.Q_P_MAT, **_KERNEL)
def chain_damping(q, p, D):
    n = q.shape[0]
    o = HDR + STRIDE * n
    for i in range(n):
        for j in range(n):
            D[i, j] = 0.0
        D[i, i] = p[o + i]


@kt.kernel(kt.REGRESSOR_PRODUCTS_SIG, **_KERNEL)
def chain_regressor_products(q, dq, dq_r, ddq_r, theta, s, p, tau, w):
    """tau = Y(q, dq, dq_r, ddq_r) theta (one bilinear Newton-Euler pass with the
    inertias of theta) and w = Y^T s (one more pass), Eq. 45, without Y."""
    n = q.shape[0]
    _fk(q, p)
    _motion(p, n, dq, dq_r, ddq_r, True, BILINEAR)
    _forces(p, n, _full_theta(p, n, theta), True, dq_r, tau, BILINEAR)
    if int(p[REGMODE]) == 0:
        _transpose_pass(p, n, s, dq_r, w)
    else:
        full = _vector(p, S_WF, n, 11 * n)
        _transpose_pass(p, n, s, dq_r, full)
        _gather(p, n, full, w)


@kt.kernel(None, **_FAST)  # one compilation: its flags are runtime values
def _rows_by_transpose(p, n, w, Y, gravity):
    """After ``_motion``: row k of the regressor is (Y^T e_k)^T, one transpose pass
    per joint. ``gravity``: the (m, m c) columns of every body (Z, n x 4 n); else
    the regressor's own columns (standard or base)."""
    e = _vector(p, S_EV, n, n)
    full = _vector(p, S_WF, n, 11 * n)
    _clear(e)
    for k in range(n):
        e[k] = 1.0
        _transpose_pass(p, n, e, w, full)
        e[k] = 0.0
        if not gravity:
            _gather(p, n, full, Y[k])
            continue
        for j in range(n):
            for c in range(4):
                Y[k, 4 * j + c] = full[10 * j + c]


@kt.kernel(kt.REGRESSOR_SIG, **_KERNEL)
def chain_regressor(q, dq, dq_r, ddq_r, p, Y):
    """Eq. 45: row k of Y is (Y^T e_k)^T (standard or base parameters)."""
    n = q.shape[0]
    _fk(q, p)
    _motion(p, n, dq, dq_r, ddq_r, True, BILINEAR)
    _rows_by_transpose(p, n, dq_r, Y, False)


@kt.kernel(kt.Q_P_MAT, **_KERNEL)
def chain_gravity_regressor(q, p, Z):
    """Z (n, 4 n): g = Z phi with phi = (m, m c) of every body."""
    n = q.shape[0]
    _rows_by_transpose(p, n, _static(q, p, n), Z, True)


# --- kinematics ----------------------------------------------------------------------
@kt.jit(**_INLINE)
def _tip(p, n):
    """The tip's world position (3 scalars) and its joint (after ``_fk``)."""
    tj = int(p[TIP])
    if tj < 0:
        return p[TIP_T], p[TIP_T + 1], p[TIP_T + 2], tj
    Rw, ow, _, _ = _frames(p, n)
    t0, t1, t2 = p[TIP_T], p[TIP_T + 1], p[TIP_T + 2]
    x0 = ow[tj, 0] + Rw[tj, 0] * t0 + Rw[tj, 1] * t1 + Rw[tj, 2] * t2
    x1 = ow[tj, 1] + Rw[tj, 3] * t0 + Rw[tj, 4] * t1 + Rw[tj, 5] * t2
    x2 = ow[tj, 2] + Rw[tj, 6] * t0 + Rw[tj, 7] * t1 + Rw[tj, 8] * t2
    return x0, x1, x2, tj


@kt.jit(**_INLINE)
def _task_rows(p):
    """The world axes of the task coordinates (3 for position, else 2)."""
    if int(p[TASK]) == 0:
        return 0, 1, 2
    return int(p[AX0]), int(p[AX1]), -1


@kt.kernel(kt.Q_P_VEC, **_KERNEL)
def chain_fkine(q, p, x):
    n = q.shape[0]
    _fk(q, p)
    x0, x1, x2, _ = _tip(p, n)
    r0, r1, r2 = _task_rows(p)
    for i, a in enumerate((r0, r1, r2)):
        if a >= 0:
            x[i] = x0 if a == 0 else (x1 if a == 1 else x2)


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
    for i in range(m):
        for j in range(n):
            J[i, j] = 0.0
    k = tj
    while k >= 0:
        d0, d1, d2 = x0 - ow[k, 0], x1 - ow[k, 1], x2 - ow[k, 2]
        c = (zw[k, 1] * d2 - zw[k, 2] * d1, zw[k, 2] * d0 - zw[k, 0] * d2,
             zw[k, 0] * d1 - zw[k, 1] * d0)  # fmt: skip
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
KERNELS = kt.model_kernels(globals(), "chain_")
