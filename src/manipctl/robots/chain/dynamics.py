"""The O(n) passes (articulated body, Newton-Euler, composite rigid body, the
bilinear pass, Y^T s) and the Robot contract's dynamics kernels."""

from __future__ import annotations

import math

from ... import kernel_types as kt
from .kinematics import _fk
from .layout import (
    _FAST,
    _INLINE,
    _KERNEL,
    F_COLS,
    F_ON,
    F_STRIBECK,
    F_VISCOUS,
    F_VST,
    F_WIDTH,
    GRAV,
    NBASE,
    NTH,
    REGMODE,
    S_CJ,
    S_DD,
    S_EV,
    S_IA,
    S_PA,
    S_TH,
    S_UJ,
    S_UU,
    S_WF,
    S_ZV,
    THETA,
    _clear,
    _core_size,
    _fixed,
    _frames,
    _friction_at,
    _friction_settings,
    _parent,
    _pass_rows,
    _rows,
    _vector,
)
from .spatial import _crf_add, _crm_add, _dot6, _grad_add, _inertia_times, _times36, _world_inertia

# --- the passes ----------------------------------------------------------------------
#: what the velocities of a pass are: two (bilinear), one (u = w: Newton-Euler) or none
BILINEAR, QUADRATIC, STATIC = 0, 1, 2
#: REGMODE of a payload's parameters on a known arm (0: standard, 1: a column list)
PAYLOAD = 2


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
    """The plant's own theta (13 n) in p: 10 per body, then Fv, Fc and Ia per joint."""
    a = int(p[THETA])
    return p[a : a + NTH * n]


@kt.jit(**_INLINE)
def _sign(p, n, j, v):
    """sign(v) smoothed at joint j: tanh(v / v_s_j)."""
    return math.tanh(v / p[_friction_at(n, F_WIDTH) + j])


@kt.jit(**_INLINE)
def _dry(p, n, th, dq, tau):
    """tau += the plant's dry friction: (Fc + Fs exp(-(dq / v_st)^2)) tanh(dq / v_s),
    with Fc from th and the Stribeck excess Fs from the core."""
    st = _friction_at(n, F_STRIBECK)
    vst = p[_friction_settings(n) + F_VST]
    for j in range(n):
        level = th[11 * n + j]
        fs = p[st + j]
        if fs != 0.0:
            r = dq[j] / vst
            level += fs * math.exp(-r * r)
        tau[j] += level * _sign(p, n, j, dq[j])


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
    """theta in the regressor's parameters (standard, base, or a payload's) as
    standard parameters with the same torque: the base ones scattered onto their
    columns; a payload's added to the known arm's own (the body j = p[o] carrying its
    frame gets T theta, T the 10 x 10 map after j)."""
    mode = int(p[REGMODE])
    if mode == 0:
        return theta
    th = _vector(p, S_TH, n, NTH * n)
    o = _core_size(n)
    if mode == PAYLOAD:
        own = _theta(p, n)
        for c in range(NTH * n):
            th[c] = own[c]
        j = int(p[o])
        for r in range(10):
            acc = 0.0
            for c in range(10):
                acc += p[o + 1 + 10 * r + c] * theta[c]
            th[10 * j + r] += acc
        return th
    _clear(th)
    for c in range(int(p[NBASE])):
        th[int(p[o + c])] = theta[c]
    return th


@kt.jit(**_INLINE)
def _gather(p, n, full, out):
    """out <- the regressor's columns (standard, a column list, or a payload's) of a
    full (13 n) row."""
    mode = int(p[REGMODE])
    if mode == 0:
        for c in range(11 * n):
            out[c] = full[c]
    elif mode == PAYLOAD:  # out = T^T (the 10 columns of body j)
        o = _core_size(n)
        j = int(p[o])
        for c in range(10):
            acc = 0.0
            for r in range(10):
                acc += p[o + 1 + 10 * r + c] * full[10 * j + r]
            out[c] = acc
    else:
        o = _core_size(n)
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
    on = p[_friction_settings(n) + F_ON] != 0.0
    if on:  # the dry friction first, into uu (then uu = u - the rest)
        _clear(uu)
        _dry(p, n, th, dq, uu)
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
        if on:  # the rotor inertia on M's diagonal: D_j = S^T I^A S + Ia_j
            Dd[j] += th[12 * n + j]
            uu[j] = u[j] - th[10 * n + j] * dq[j] - _dot6(S[j], pA[j]) - uu[j]
        else:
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
    """h = C(q, dq) dq + D dq + g(q) (+ the dry friction): one Newton-Euler pass."""
    n = q.shape[0]
    _fk(q, p)
    _motion(p, n, dq, dq, _zeros(p, n), True, QUADRATIC)
    th = _theta(p, n)
    _forces(p, n, th, True, dq, h, QUADRATIC)
    if p[_friction_settings(n) + F_ON] != 0.0:
        _dry(p, n, th, dq, h)


@kt.kernel(kt.Q_DQ_U_P_VEC, **_KERNEL)
def chain_inverse_dynamics(q, dq, ddq, p, tau):
    """tau = M(q) ddq + C(q, dq) dq + D dq + g(q) (+ the rotor inertia Ia ddq and the
    dry friction): one Newton-Euler pass with the joint accelerations ddq."""
    n = q.shape[0]
    _fk(q, p)
    _motion(p, n, dq, dq, ddq, True, QUADRATIC)
    th = _theta(p, n)
    _forces(p, n, th, True, dq, tau, QUADRATIC)
    if p[_friction_settings(n) + F_ON] != 0.0:
        _dry(p, n, th, dq, tau)
        for j in range(n):
            tau[j] += th[12 * n + j] * ddq[j]  # the rotor inertia, M's diagonal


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
    if p[_friction_settings(n) + F_ON] != 0.0:
        for j in range(n):
            M[j, j] += th[12 * n + j]  # the rotor inertia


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
    o = _friction_at(n, F_VISCOUS)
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
    th = _full_theta(p, n, theta)
    _forces(p, n, th, True, dq_r, tau, BILINEAR)
    if int(p[REGMODE]) == 0:
        _transpose_pass(p, n, s, dq_r, w)
    else:
        full = _vector(p, S_WF, n, NTH * n)
        _transpose_pass(p, n, s, dq_r, full)
        if p[_friction_settings(n) + F_COLS] != 0.0:  # Coulomb and rotor columns
            for j in range(n):
                sg = _sign(p, n, j, dq[j])
                tau[j] += th[11 * n + j] * sg + th[12 * n + j] * ddq_r[j]
                full[11 * n + j] = s[j] * sg
                full[12 * n + j] = s[j] * ddq_r[j]
        elif int(p[REGMODE]) == PAYLOAD and p[_friction_settings(n) + F_ON] != 0.0:
            for j in range(n):  # the known arm's own dry friction and rotor inertia
                tau[j] += th[11 * n + j] * _sign(p, n, j, dq[j]) + th[12 * n + j] * ddq_r[j]
        _gather(p, n, full, w)


@kt.kernel(None, **_FAST)  # one compilation: its flags are runtime values
def _rows_by_transpose(p, n, dq, w, acc, Y, gravity):
    """After ``_motion``: row k of the regressor is (Y^T e_k)^T, one transpose pass
    per joint. ``gravity``: the (m, m c) columns of every body (Z, n x 4 n); else
    the regressor's own columns (standard or base; the Coulomb and rotor columns
    sign(dq_k) and acc_k where it has them)."""
    e = _vector(p, S_EV, n, n)
    full = _vector(p, S_WF, n, NTH * n)
    _clear(e)
    cols = not gravity and p[_friction_settings(n) + F_COLS] != 0.0
    for k in range(n):
        e[k] = 1.0
        _transpose_pass(p, n, e, w, full)
        e[k] = 0.0
        if cols:
            for j in range(n):
                full[11 * n + j] = 0.0
                full[12 * n + j] = 0.0
            full[11 * n + k] = _sign(p, n, k, dq[k])
            full[12 * n + k] = acc[k]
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
    _rows_by_transpose(p, n, dq, dq_r, ddq_r, Y, False)


@kt.kernel(kt.Q_P_MAT, **_KERNEL)
def chain_gravity_regressor(q, p, Z):
    """Z (n, 4 n): g = Z phi with phi = (m, m c) of every body."""
    n = q.shape[0]
    z = _static(q, p, n)
    _rows_by_transpose(p, n, z, z, z, Z, True)


