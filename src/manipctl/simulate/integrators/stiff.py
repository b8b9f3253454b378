"""The stiff solver (:func:`integrate_stiff`): Rodas5P (order 5, L-stable, a new
Jacobian every step) and the Rosenbrock-W method ROS34PW2 (order 3 with any Jacobian)
where the law's state z is by far the larger part of y, and, with ``auto``,
Dormand-Prince switching to them where Hairer's stiffness test finds its steps
limited by stability, and back."""

from __future__ import annotations

import math

import numpy as np
from numba import types

from ... import kernel_types as kt
from .dormand_prince import _SIM_RET, ADAPTIVE_SIG, DP_A, DP_C, _dp_dense, _dp_error, _dp_factor
from .loop import (
    _ENTRY,
    DIVERGED,
    MAX_STEPS,
    OK,
    STEP_UNDERFLOW,
    _closed_loop,
    _closed_loop_once,
    _copy,
    _out_of_bounds,
    _publish,
    _record,
    _rms_norm,
    _stages,
)
from .schemes import CUBE, FD_STEP, _lu_apply, _lu_factor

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
