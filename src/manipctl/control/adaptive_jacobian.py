"""Adaptive Jacobian tracking (Eq. 77-96, Cheah et al. 2004), with Eq. 90-91 as
corrected in ERRATA.md.

With the estimated kinematic parameters theta_k^ (Eq. 77):

    Ĵ(q, theta_k^) v = Y_k(q, v) theta_k^            (Eq. 16/19, linear in v)
    dx_r  = dx_d - alpha (x - x_d)                    (Eq. 78)
    ddx_r = ddx_d - alpha (dx - dx_d)                 (Eq. 79, measured dx)
    dq_r  = Ĵ^-1 dx_r                                 (Eq. 83)
    ddq_r = Ĵ^-1 (ddx_r - dĴ/dt dq_r)                 (Eq. 84: d/dt Ĵ^-1 = -Ĵ^-1 dĴ/dt Ĵ^-1)
    dĴ/dt v = Ydot_k(q, dq; v) theta_k^ + Y_k(q, v) theta_k^'   (depends on dq and theta_k^')
    s = dq - dq_r                                     (Eq. 85)
    u = -Ĵ^T (Kv x~' + Kp x~) + Y(q, dq, dq_r, ddq_r) theta_d^   (Eq. 90)
    theta_k^' = +L_k Y_k^T(q, dq) (Kv x~' + Kp x~)    (Eq. 91)
    theta_d^' = -L_d Y^T(q, dq, dq_r, ddq_r) s         (Eq. 92)

V of Eq. 94 is monitored: dV/dt = -s^T D s - x~'^T Kv x~' - alpha x~^T Kp x~ (Eq. 96).
Where Ĵ loses rank the run stops with status ``singular`` (no damped inverse: the
proof needs Ĵ^-1).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError, number, numbers
from ..layout import Block, LawLayout, mat, reference, reference_starts, scalar, start, vec
from .adaptation import (
    L_times,
    _minus_L_times,
    _parameter_error,
    _project,
    adaptation_block,
    adaptation_blocks,
)
from .approx_jacobian import SINGULAR_FLAG, lu_solve, pinv_apply
from .base import Controller, half_quadratic, kinetic, positive_scalar
from .registry import law


def pinv_blocks(prefix: str = "pinv_") -> list:
    """The scratch of :func:`pinv_rates` as work blocks, m the rows of Ĵ; a law lists
    them in its layout and passes the header index of the first (``{prefix}A``)."""
    return [Block(f"{prefix}A", ("m", "m")), Block(f"{prefix}A2", ("m", "m")),
            *(Block(f"{prefix}{k}", ("m",)) for k in ("rhs", "sol", "r", "dr", "w"))]  # fmt: skip


#: the places of pinv_rates' blocks in their group (from the declaration)
P_A, P_A2, P_RHS, P_SOL, P_R, P_DR, P_W = (
    i - LawLayout(work=pinv_blocks()).work_index("pinv_A")
    for i in LawLayout(work=pinv_blocks()).work_index(
        "pinv_A", "pinv_A2", "pinv_rhs", "pinv_sol", "pinv_r", "pinv_dr", "pinv_w"
    )
)


ADAPTIVE_JACOBIAN_LAYOUT = LawLayout(
    gains=[
        Block("alpha"),
        Block("Kp", ("m", "m")),
        Block("Kv", ("m", "m")),
        *adaptation_blocks("_k", "pk"),
        *adaptation_blocks("_d", "pd"),
        Block("nullspace_gain"),  # Eq. 105: psi = -k grad h, h = 1/2 sum w_i (q_i - c_i)^2
        Block("nullspace_center", ("n",)),
        Block("nullspace_weights", ("n",)),
    ],
    work=[
        Block("singular", ()),  # 1.0 once Ĵ's solve failed (simulate reports it)
        Block("f", ("m",)),
        Block("dq_r", ("n",)),
        Block("ddq_r", ("n",)),
        Block("s", ("n",)),
        Block("wk", ("pk",)),
        Block("tk", ("pk",)),
        Block("wd", ("pd",)),
        Block("td", ("pd",)),
        Block("Jh", ("m", "n")),
        Block("Yk", ("m", "pk")),
        Block("Jd", ("m", "n")),  # dĴ/dt
        # _reference_rates: x_r, its rate, the null-space motion psi and its rate
        Block("xr", ("m",)),
        Block("xrr", ("m",)),
        Block("psi", ("n",)),
        Block("dpsi", ("n",)),
        *pinv_blocks(),  # pinv_rates' scratch (and the square solve's)
    ],
    state=[Block("theta_k_hat", ("pk",)), Block("theta_d_hat", ("pd",))],
)
KZ_K, KZ_D = ADAPTIVE_JACOBIAN_LAYOUT.state_index("theta_k_hat", "theta_d_hat")
K_ALPHA, K_KP, K_KV, K_LK, K_LD, K_NK, K_NC, K_NW = ADAPTIVE_JACOBIAN_LAYOUT.gains_index(
    "alpha", "Kp", "Kv", "L_k", "L_d", "nullspace_gain", "nullspace_center", "nullspace_weights"
)
(KW_SINGULAR, KW_F, KW_DQR, KW_DDQR, KW_S, KW_WK, KW_TK, KW_WD, KW_TD, KW_JH, KW_YK, KW_JD,
 KW_XR, KW_XRR, KW_PSI, KW_DPSI, KW_PINV) = ADAPTIVE_JACOBIAN_LAYOUT.work_index(
    "singular", "f", "dq_r", "ddq_r", "s", "wk", "tk", "wd", "td", "Jh", "Yk", "Jd",
    "xr", "xrr", "psi", "dpsi", "pinv_A",
)  # fmt: skip
#: the end of the work blocks in the header (a V monitor sizes a work buffer by it)
KW_END = ADAPTIVE_JACOBIAN_LAYOUT.work_end_index()


@kt.jit(cache=True, inline="always")
def _nullspace(q, gains, psi, dpsi, dq):
    """psi = -k grad h(q), h = 1/2 sum_i w_i (q_i - mid_i)^2 (Eq. 105), and its rate."""
    n = q.shape[0]
    k = scalar(gains, K_NK)
    c = vec(gains, gains, K_NC)
    w = vec(gains, gains, K_NW)
    for i in range(n):
        psi[i] = -k * w[i] * (q[i] - c[i])
        dpsi[i] = -k * w[i] * dq[i]


@kt.jit(cache=True, inline="always")
def _gram(Jh, A):
    """A <- Ĵ Ĵ^T (m, m)."""
    m, n = Jh.shape
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(n):
                acc += Jh[i, k] * Jh[j, k]
            A[i, j] = acc


@kt.jit(cache=True, inline="always")
def square_rates(Jh, Jd, xr, xrr, dqr, ddqr, work, gains, g):
    """A square Ĵ (n = m): dq_r = Ĵ^-1 x_r and ddq_r = Ĵ^-1 (x_r' - dĴ/dt dq_r) (Eq.
    83-84; x_r' in xrr is overwritten), on the scratch of :func:`pinv_blocks` whose
    first is at header index ``g``. False where Ĵ is singular."""
    m, n = Jh.shape
    A = mat(work, gains, g + P_A, m, m)
    rhs, sol = vec(work, gains, g + P_RHS), vec(work, gains, g + P_SOL)
    ok = pinv_apply(Jh, xr, A, rhs, sol, dqr)
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += Jd[i, j] * dqr[j]
        xrr[i] -= acc
    ok = pinv_apply(Jh, xrr, A, rhs, sol, ddqr) and ok
    return ok


@kt.jit(cache=True, inline="always")
def dynamic_half(q, dq, dqr, ddqr, thd, s, F, Jh, model, mp, gains, i_ld, u, wd, td, dthd):
    """The dynamic half of Eq. 89-92 for any task force F (m,) and Ĵ (m, n): u = Y
    theta_d^ - Ĵ^T F, with Y theta_d^ and Y^T s (into wd) from the model's regressor
    products (Y never formed), and theta_d^' = -L_d Y^T s projected (the adaptation
    group at header index ``i_ld``; td its raw rate)."""
    m, n = Jh.shape
    model[kt.REGRESSOR_PRODUCTS](q, dq, dqr, ddqr, thd, s, mp, u, wd)
    for k in range(n):
        acc = u[k]
        for i in range(m):
            acc -= Jh[i, k] * F[i]
        u[k] = acc  # Eq. 90
    _minus_L_times(gains, i_ld, wd, td)  # Eq. 92, then the projection
    _project(thd, td, gains, i_ld, dthd)


@kt.kernel(None, cache=True)
def _reference_rates(x, dx, ref, alpha, q, dq, gains, work, Jh, Jd, dqr, ddqr):
    """dq_r (Eq. 83, or Eq. 105 when n > m) and its exact derivative ddq_r (Eq. 84),
    from Ĵ and its rate Jd = dĴ/dt (the model's ESTIMATED_JACOBIAN kernel).

    Square: dq_r = Ĵ^-1 dx_r, ddq_r = Ĵ^-1 (ddx_r - dĴ/dt dq_r).
    Redundant: dq_r = Ĵ^T A^-1 (dx_r - Ĵ psi) + psi with A = Ĵ Ĵ^T, so with
    w = A^-1 r, r = dx_r - Ĵ psi: ddq_r = dĴ^T w + Ĵ^T A^-1 (dr - dA w) + dpsi,
    dr = ddx_r - dĴ psi - Ĵ dpsi, dA = dĴ Ĵ^T + Ĵ dĴ^T.
    Its scratch is the law's work blocks (ADAPTIVE_JACOBIAN_LAYOUT: nothing is
    allocated). Returns False when Ĵ (or A) is singular."""
    m, n = Jh.shape
    xr, xrr = vec(work, gains, KW_XR), vec(work, gains, KW_XRR)
    psi, dpsi = vec(work, gains, KW_PSI), vec(work, gains, KW_DPSI)
    rp, rv, ra = reference_starts(m)
    for i in range(m):
        xr[i] = ref[rv + i] - alpha * (x[i] - ref[rp + i])  # Eq. 78
        xrr[i] = ref[ra + i] - alpha * (dx[i] - ref[rv + i])  # Eq. 79
    if n == m:  # the square solve borrows pinv_rates' blocks
        return square_rates(Jh, Jd, xr, xrr, dqr, ddqr, work, gains, KW_PINV)
    _nullspace(q, gains, psi, dpsi, dq)
    return pinv_rates(Jh, Jd, xr, xrr, psi, dpsi, dqr, ddqr, work, gains, KW_PINV)


@kt.kernel(None, cache=True, error_model="numpy", _nrt=False)  # a call: compiled once
def pinv_rates(Jh, Jd, xr, xrr, psi, dpsi, dqr, ddqr, work, gains, g):
    """The redundant reference velocity (Eq. 105) and its exact derivative, for any
    law with an estimated Jacobian Ĵ (m, n), n > m, and its rate Jd = dĴ/dt:

        dq_r = Ĵ^T A^-1 (x_r - Ĵ psi) + psi,  A = Ĵ Ĵ^T,

    with x_r (m,) and its rate xrr, psi (n,) and its rate dpsi. With w = A^-1 r,
    r = x_r - Ĵ psi: ddq_r = dĴ^T w + Ĵ^T A^-1 (dr - dA w) + dpsi, where
    dr = xrr - dĴ psi - Ĵ dpsi and dA = dĴ Ĵ^T + Ĵ dĴ^T. Its scratch: the work
    blocks of :func:`pinv_blocks`, the first at header index ``g``. False where A is
    singular."""
    m, n = Jh.shape
    A, A2 = mat(work, gains, g + P_A, m, m), mat(work, gains, g + P_A2, m, m)
    rhs, sol = vec(work, gains, g + P_RHS), vec(work, gains, g + P_SOL)
    r, dr, w = vec(work, gains, g + P_R), vec(work, gains, g + P_DR), vec(work, gains, g + P_W)
    for i in range(m):
        a1 = 0.0
        a2_ = 0.0
        for j in range(n):
            a1 += Jh[i, j] * psi[j]
            a2_ += Jd[i, j] * psi[j] + Jh[i, j] * dpsi[j]
        r[i] = xr[i] - a1
        dr[i] = xrr[i] - a2_
    _gram(Jh, A)
    for i in range(m):  # the first solve works on copies of A and r
        sol[i] = r[i]
        for j in range(m):
            A2[i, j] = A[i, j]
    ok = lu_solve(A2, sol, m, w)
    for k in range(n):
        acc = psi[k]
        for i in range(m):
            acc += Jh[i, k] * w[i]
        dqr[k] = acc  # Eq. 105
    # dr - dA w, dA = Jd Jh^T + Jh Jd^T
    for i in range(m):
        acc = dr[i]
        for j in range(m):
            dA = 0.0
            for k in range(n):
                dA += Jd[i, k] * Jh[j, k] + Jh[i, k] * Jd[j, k]
            acc -= dA * w[j]
        rhs[i] = acc
    ok = lu_solve(A, rhs, m, sol) and ok  # A is still Ĵ Ĵ^T: the first solve used a copy
    for k in range(n):
        acc = dpsi[k]
        for i in range(m):
            acc += Jd[i, k] * w[i] + Jh[i, k] * sol[i]
        ddqr[k] = acc
    return ok


@kt.kernel(
    kt.LAW_SIG,
    uses=("kinematic_regressor", "estimated_jacobian", "regressor_products"),
    cache=True, error_model="numpy", _nrt=False,
)
def adaptive_jacobian_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 90-92 with Eq. 78-85 (Eq. 105 for n > m; module docstring).
    z = [theta_k^ (pk), theta_d^ (pd)]; gains and work: ADAPTIVE_JACOBIAN_LAYOUT."""
    n = q.shape[0]
    m = x.shape[0]
    alpha, Kp, Kv = scalar(gains, K_ALPHA), vec(gains, gains, K_KP), vec(gains, gains, K_KV)
    # the task force Kv x~' + Kp x~ and the sliding variables of Eq. 83-85
    f, s = vec(work, gains, KW_F), vec(work, gains, KW_S)
    dqr, ddqr = vec(work, gains, KW_DQR), vec(work, gains, KW_DDQR)
    # the two updates' directions and raw rates (theta_k: wk, tk; theta_d: wd, td)
    wk, tk = vec(work, gains, KW_WK), vec(work, gains, KW_TK)
    wd, td = vec(work, gains, KW_WD), vec(work, gains, KW_TD)
    pk = wk.shape[0]
    Jh = mat(work, gains, KW_JH, m, n)
    Yk = mat(work, gains, KW_YK, m, pk)
    Jd = mat(work, gains, KW_JD, m, n)
    thk, thd = vec(z, gains, KZ_K), vec(z, gains, KZ_D)
    dthk, dthd = vec(dz, gains, KZ_K), vec(dz, gains, KZ_D)
    rp, rv, _ = reference_starts(m)

    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += Kv[i * m + j] * (dx[j] - ref[rv + j])
            acc += Kp[i * m + j] * (x[j] - ref[rp + j])
        f[i] = acc  # Kv x~' + Kp x~
    # Eq. 91: theta_k^' = L_k Y_k^T(q, dq) f, then the projection
    model[kt.KINEMATIC_REGRESSOR](q, dq, mp, Yk)
    for k in range(pk):
        acc = 0.0
        for i in range(m):
            acc += Yk[i, k] * f[i]
        wk[k] = acc
    L_times(gains, K_LK, wk, tk, 1.0)
    _project(thk, tk, gains, K_LK, dthk)
    # Ĵ(q, theta_k^) and dĴ/dt (with theta_k^'), then Eq. 83-84 (Eq. 105 when redundant)
    model[kt.ESTIMATED_JACOBIAN](q, dq, thk, dthk, mp, Jh, Jd)
    ok = _reference_rates(x, dx, ref, alpha, q, dq, gains, work, Jh, Jd, dqr, ddqr)
    for i in range(n):
        s[i] = dq[i] - dqr[i]  # Eq. 85
    # Eq. 89-90, 92: Y theta_d^ and Y^T s without forming Y
    dynamic_half(q, dq, dqr, ddqr, thd, s, f, Jh, model, mp, gains, K_LD, u, wd, td, dthd)
    if not ok:
        work[start(gains, KW_SINGULAR)] = 1.0
        for k in range(n):
            u[k] = math.nan


@kt.kernel(kt.LYAPUNOV_SIG, uses=("estimated_jacobian", "inertia"), cache=True, error_model="numpy")
def adaptive_jacobian_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """Eq. 94: V = 1/2 s^T M s + 1/2 dtheta_d^T L_d^-1 dtheta_d
    + 1/2 dtheta_k^T L_k^-1 dtheta_k + 1/2 x~^T (Kp + alpha Kv) x~ (true M, theta),
    with s from the law's own dq_r (:func:`_reference_rates`)."""
    n = q.shape[0]
    m = x.shape[0]
    thk, thd = vec(z, gains, KZ_K), vec(z, gains, KZ_D)
    pk = thk.shape[0]
    alpha = scalar(gains, K_ALPHA)
    Jh = np.empty((m, n))
    Jd = np.empty((m, n))
    plant[kt.ESTIMATED_JACOBIAN](q, dq, thk, np.zeros(pk), pp, Jh, Jd)
    dqr = np.empty(n)
    ddqr = np.empty(n)  # not needed for V: theta_k^' is passed as zero
    work = np.empty(int(gains[KW_END]))  # the law's work size: V is a monitor, not the hot path
    if not _reference_rates(x, dx, ref, alpha, q, dq, gains, work, Jh, Jd, dqr, ddqr):
        return math.nan
    s = np.empty(n)
    for i in range(n):
        s[i] = dq[i] - dqr[i]  # Eq. 85
    v = kinetic(plant, pp, q, s)
    v += half_quadratic(x, reference(ref, x.shape[0])[0], gains, start(gains, K_KP))
    v += alpha * half_quadratic(x, reference(ref, x.shape[0])[0], gains, start(gains, K_KV))
    # truth: [theta_k, theta_d], in the state's order (lyapunov_truth)
    v += _parameter_error(thk, truth[:pk], gains, K_LK)
    return v + _parameter_error(thd, truth[pk:], gains, K_LD)


@law(
    "adaptive-jacobian",
    required=("Kp", "Kv", "alpha", "Lk", "Ld"),
    optional=("theta_k_hat0", "theta_d_hat0", "projection_k", "projection_d",
              "theta_hat_uniform", "seed", "theta_k_hat0_tip_error", "theta_d_hat0_scale",
              "nullspace_gain"),
)  # fmt: skip
class AdaptiveJacobian(Controller):
    """Adaptive Jacobian tracking, Eq. 90-92 (module docstring).

    Parameters
    ----------
    model : Robot
        Its kinematic regressor Y_k, its time derivative and its dynamic regressor
        Y are used (the structure, not its parameter values).
    Kp, Kv : scalar, (m,) or (m, m): N/m and N s/m, symmetric positive definite.
    alpha : positive scalar, 1/s (Eq. 78).
    Lk, Ld : adaptation gains, (p_k, p_k) and (p_d, p_d), symmetric positive definite.
    theta_k_hat0 : (p_k,) m, default the model's kinematic parameters.
    theta_d_hat0 : (p_d,), default the model's dynamic parameters.
    projection_k, projection_d : optional bounds ({"lower", "upper", "layer"}).
    nullspace_gain, nullspace_center, nullspace_weights : for a redundant arm
        (n > m), Eq. 105's psi = -k grad h, h = 1/2 sum w_i (q_i - c_i)^2; the
        default centre is the middle of the URDF's joint limits and the weights
        1 / range^2 (joint-limit avoidance). Ignored when n = m.

    State: ``theta_k_hat`` (p_k,) and ``theta_d_hat`` (p_d,).
    """

    law_kernel = staticmethod(adaptive_jacobian_law)
    lyapunov_kernel = staticmethod(adaptive_jacobian_lyapunov)
    layout = ADAPTIVE_JACOBIAN_LAYOUT
    space = "task"
    needs_measurement = True
    equation = "Eq. 90-92"
    name = "adaptive-jacobian"

    def __init__(self, model, Kp, Kv, alpha, Lk, Ld, theta_k_hat0=None, theta_d_hat0=None,
                 projection_k=None, projection_d=None, nullspace_gain=0.0,
                 nullspace_center=None, nullspace_weights=None):  # fmt: skip
        super().__init__(model)
        n, m = model.n, model.m
        if n < m:
            raise InputError(f"model: needs n >= m joints; this robot has n = {n}, m = {m}")
        pk, pd = len(model.kinematic_params), len(model.dynamic_params)
        self._gains(m, Kp=Kp, Kv=Kv)
        self.alpha = positive_scalar("alpha", alpha)
        k0 = model.kinematic_params if theta_k_hat0 is None else theta_k_hat0
        d0 = model.dynamic_params if theta_d_hat0 is None else theta_d_hat0
        self.kin = adaptation_block("theta_k_hat", Lk, k0, projection_k, pk, "Lk")
        self.dyn = adaptation_block("theta_d_hat", Ld, d0, projection_d, pd, "Ld")
        self.projection = None
        self.z0 = np.ascontiguousarray(np.concatenate([self.kin.z0, self.dyn.z0]))
        self.nullspace = _nullspace_setup(
            model, nullspace_gain, nullspace_center, nullspace_weights
        )
        self._pack(
            {"n": n, "m": m, "pk": pk, "pd": pd},
            alpha=self.alpha,
            Kp=self.Kp,
            Kv=self.Kv,
            **self.kin.blocks("_k"),
            **self.dyn.blocks("_d"),
            nullspace_gain=self.nullspace.gain,
            nullspace_center=self.nullspace.center,
            nullspace_weights=self.nullspace.weights,
        )
        self.singular_flag = self.work_offset(SINGULAR_FLAG)

    def lyapunov_truth(self, plant) -> np.ndarray | None:
        true = np.ascontiguousarray(
            np.concatenate([plant.kinematic_params, plant.dynamic_params]), dtype=float
        )
        return true if true.shape == self.z0.shape else None

    def metrics(self, result, plant) -> dict:
        out = {}
        for name, true, blk in (
            ("theta_k_hat", plant.kinematic_params, self.kin),
            ("theta_d_hat", plant.dynamic_params, self.dyn),
        ):
            hat = result.states[name]
            true = np.asarray(true, dtype=float)
            out[f"{name}_final"] = hat[-1].tolist()
            if true.shape != hat.shape[1:]:
                continue
            out[f"{name}_true"] = true.tolist()
            out[f"{name}_error_relative_final"] = (
                np.abs(hat[-1] - true) / np.maximum(np.abs(true), 1e-12)
            ).tolist()
            if blk.projection is not None:
                act = blk.projection.active(hat, self.split_state(result.dz)[name])
                out[f"{name}_projection"] = blk.projection.as_dict()
                out[f"{name}_projection_active_fraction"] = float(np.mean(np.any(act, axis=1)))
                out[f"{name}_projection_inside_bounds"] = bool(np.all(blk.projection.inside(hat)))
        if self.model.n > self.model.m:
            h = nullspace_cost(result.q, self.nullspace)
            out["nullspace_gain"] = self.nullspace.gain
            out["nullspace_cost_mean"] = float(np.mean(h))
            out["nullspace_cost_final"] = float(h[-1])
        bounds = [k for k in out if k.endswith("_projection_inside_bounds")]
        if bounds:
            out["projection_inside_bounds"] = all(out[k] for k in bounds)
        return out

    def describe(self) -> dict:
        d = Controller.describe(self)
        d["projection_k"] = None if self.kin.projection is None else self.kin.projection.as_dict()
        d["projection_d"] = None if self.dyn.projection is None else self.dyn.projection.as_dict()
        return d


class Nullspace(NamedTuple):
    """The null-space motion of Eq. 105: psi = -gain grad h, h = 1/2 sum_i w_i (q_i - c_i)^2."""

    gain: float  #: 1/s
    center: np.ndarray  #: c (n,) rad
    weights: np.ndarray  #: w (n,) 1/rad^2


def _nullspace_setup(model, gain, center, weights) -> Nullspace:
    """The null-space motion for Eq. 105, checked (default: the joint ranges' middles)."""
    n = model.n
    k = number("nullspace_gain", gain, "a number >= 0 (1/s)")
    if k < 0:
        raise InputError(f"nullspace_gain: expected a number >= 0 (1/s), got {gain!r}")
    if center is None or weights is None:
        lo, hi = (
            model.joint_limits()
            if model.has("joint_limits")
            else (np.full(n, -np.pi), np.full(n, np.pi))
        )
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        mid = np.where(finite, 0.5 * (lo + hi), 0.0)
        wgt = np.where(finite, 1.0 / np.where(finite, hi - lo, 1.0) ** 2, 0.0)
        center = mid if center is None else center
        weights = wgt if weights is None else weights
    c = numbers("nullspace_center", center, n)
    w = numbers("nullspace_weights", weights, n)
    if np.any(w < 0):
        raise InputError("nullspace_weights: expected finite numbers >= 0")
    return Nullspace(float(k), c, w)


def nullspace_cost(q, nullspace: Nullspace) -> np.ndarray:
    """h(q) = 1/2 sum_i w_i (q_i - c_i)^2 at each row of q (N, n)."""
    return 0.5 * np.sum(nullspace.weights * (q - nullspace.center) ** 2, axis=-1)
