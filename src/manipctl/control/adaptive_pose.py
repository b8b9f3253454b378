"""Adaptive pose tracking under uncertain kinematics and dynamics (issue 41): the
chapter's adaptive Jacobian (Eq. 77-96) extended to the tool's orientation
(docs/pose.md, "Adaptive pose tracking").

The plant's task is the measured pose of its tool, x = [p, vec R] (12,), dx = [v,
vec(dR/dt)] (:meth:`UrdfRobot.pose_task`). With the rotation-vector error e_o =
log(R R_d^T), R_e = R R_d^T and the measured angular velocity w (dR/dt R^T = [w]x):

    e_p = p - p_d,  e_v = v - v_d,  e_w = w - R_e w_d
    J^ = [Y_k(q, .) theta_k^ ; J_w(q)]      (6, n): the position rows of Eq. 77, J_w exact
    xi_r = [v_d - alpha e_p ; R_e w_d - alpha e_o]                     (Eq. 78, extended)
    xi_r' = [a_d - alpha e_v ; e_w x R_e w_d + R_e alpha_d - alpha J_l^-1(e_o) e_w]  (Eq. 79)
    dq_r = J^+ xi_r (+ the null-space motion of Eq. 105 when n > 6), ddq_r its exact rate
    s = dq - dq_r                                                      (Eq. 85)
    F = [Kv e_v + Kp e_p ; d_o e_w + k_o e_o]
    u = -J^^T F + Y(q, dq, dq_r, ddq_r) theta_d^                       (Eq. 90)
    theta_k^' = L_k Y_k^T(q, dq) F_p                                    (Eq. 91, position rows)
    theta_d^' = -L_d Y^T s                                              (Eq. 92)

The angular velocity does not depend on the link lengths nor on the tool, so J_w is
the model's and exact; the tool's rotation enters only through the measured R, and
nothing adapts it. V of docs/pose.md is recorded:

    V = 1/2 s^T M s + 1/2 Dtheta_d^T L_d^-1 Dtheta_d + 1/2 Dtheta_k^T L_k^-1 Dtheta_k
        + 1/2 e_p^T (Kp + alpha Kv) e_p + 1/2 (k_o + alpha d_o) |e_o|^2
    dV/dt = -s^T D s - e_v^T Kv e_v - alpha e_p^T Kp e_p - d_o |e_w|^2 - alpha k_o |e_o|^2

It assumes the pose measured, J^ of full row rank along the motion (where its solve
fails the run stops with status ``singular``) and |e_o| < pi.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import Block, LawLayout, flag, mat, reference_starts, scalar, start, vec
from ..references.pose import POSE_K
from ..robots.chain import kinematics as chain
from ..so3 import exp_into, rotation_error3
from .adaptation import (
    L_times,
    _parameter_error,
    _project,
    adaptation_block,
    adaptation_blocks,
)
from .adaptive_jacobian import (
    _nullspace_setup,
    dynamic_half,
    nullspace_cost,
    pinv_blocks,
    pinv_rates,
    square_rates,
)
from .approx_jacobian import SINGULAR_FLAG
from .base import half_quadratic, kinetic, positive_scalar
from .pose import _PoseLaw, _urdf, check_reach
from .registry import law

__all__ = ["AdaptivePose"]

ADAPTIVE_POSE_LAYOUT = LawLayout(
    gains=[
        Block("frame", (chain.FRAME_SPEC_SIZE,)),  # the model's tip: its joint (J_w)
        Block("alpha"),
        Block("Kp", (3, 3)),
        Block("Kv", (3, 3)),
        Block("Ko"),
        Block("Do"),
        *adaptation_blocks("_k", "pk"),
        *adaptation_blocks("_d", "pd"),
        Block("adapt", (), "flag"),
        Block("nullspace_gain"),
        Block("nullspace_center", ("n",)),
        Block("nullspace_weights", ("n",)),
    ],
    work=[
        Block("singular", ()),  # 1.0 once J^'s solve failed
        Block("F", (6,)),
        Block("ep", (3,)),
        Block("eo", (3,)),
        Block("ev", (3,)),
        Block("ew", (3,)),
        Block("dq_r", ("n",)),
        Block("ddq_r", ("n",)),
        Block("s", ("n",)),
        Block("wk", ("pk",)),
        Block("tk", ("pk",)),
        Block("wd", ("pd",)),
        Block("td", ("pd",)),
        Block("Yk", (3, "pk")),
        Block("Jp", (3, "n")),
        Block("Jpd", (3, "n")),
        Block("J6", (6, "n")),
        Block("Jh", (6, "n")),
        Block("Jd", (6, "n")),
        Block("R", (3, 3)),
        Block("Rd", (3, 3)),
        Block("xr", (6,)),
        Block("xrr", (6,)),
        Block("psi", ("n",)),
        Block("dpsi", ("n",)),
        *pinv_blocks(),
    ],
    state=[Block("theta_k_hat", ("pk",)), Block("theta_d_hat", ("pd",))],
)
KZ_K, KZ_D = ADAPTIVE_POSE_LAYOUT.state_index("theta_k_hat", "theta_d_hat")
(G_FRAME, G_ALPHA, G_KP, G_KV, G_KO, G_DO, G_LK, G_LD, G_ADAPT, G_NK, G_NC,
 G_NW) = ADAPTIVE_POSE_LAYOUT.gains_index("frame", "alpha", "Kp", "Kv", "Ko", "Do", "L_k", "L_d", "adapt",
                                          "nullspace_gain", "nullspace_center", "nullspace_weights")  # fmt: skip
(W_SING, W_F, W_EP, W_EO, W_EV, W_EW, W_DQR, W_DDQR, W_S, W_WK, W_TK, W_WD, W_TD, W_YK, W_JP, W_JPD, W_J6,
 W_JH, W_JD, W_R, W_RD, W_XR, W_XRR, W_PSI, W_DPSI, W_PINV) = ADAPTIVE_POSE_LAYOUT.work_index(
    "singular", "F", "ep", "eo", "ev", "ew", "dq_r", "ddq_r", "s", "wk", "tk", "wd", "td", "Yk", "Jp", "Jpd",
    "J6", "Jh", "Jd", "R", "Rd", "xr", "xrr", "psi", "dpsi", "pinv_A")  # fmt: skip
W_END = ADAPTIVE_POSE_LAYOUT.work_end_index()
_FREE = {"cache": True, "_nrt": False}


@kt.jit(cache=True, inline="always", _nrt=False)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@kt.jit(cache=True, inline="always", _nrt=False)
def _skew_part(dx, R, i, j):
    """Entry (i, j) of the skew part of dR/dt R^T, dR/dt = dx[3:] row-major."""
    sij = 0.0
    sji = 0.0
    for c in range(3):
        sij += dx[3 + 3 * i + c] * R[j, c]
        sji += dx[3 + 3 * j + c] * R[i, c]
    return 0.5 * (sij - sji)


@kt.jit(**_FREE)
def pose_errors(x, dx, ref, gains, work):
    """From the measured pose x (12,) and its rate dx: e_p, e_v, e_o = log(R R_d^T),
    e_w = w - R_e w_d, the task force F (6,) and xi_r, xi_r' (module docstring) into
    the law's work blocks."""
    rp, rv, ra = reference_starts(POSE_K)
    R, Rd = mat(work, gains, W_R, 3, 3), mat(work, gains, W_RD, 3, 3)
    ep, eo, ev, ew = vec(work, gains, W_EP), vec(work, gains, W_EO), vec(work, gains, W_EV), vec(work, gains, W_EW)
    F, xr, xrr = vec(work, gains, W_F), vec(work, gains, W_XR), vec(work, gains, W_XRR)
    alpha = scalar(gains, G_ALPHA)
    ko, do = scalar(gains, G_KO), scalar(gains, G_DO)
    Kp, Kv = start(gains, G_KP), start(gains, G_KV)
    for a in range(3):
        for b in range(3):
            R[a, b] = x[3 + 3 * a + b]
    # w from dR/dt R^T = [w]x (its skew part: exact for an exact rate)
    w = (_skew_part(dx, R, 2, 1), _skew_part(dx, R, 0, 2), _skew_part(dx, R, 1, 0))
    exp_into(ref[rp + 3], ref[rp + 4], ref[rp + 5], Rd)
    eo[0], eo[1], eo[2] = rotation_error3(R, Rd, Rd)  # Rd <- R_e = R R_d^T
    Re = Rd
    wd0, wd1, wd2 = ref[rv + 3], ref[rv + 4], ref[rv + 5]
    g = (Re[0, 0] * wd0 + Re[0, 1] * wd1 + Re[0, 2] * wd2, Re[1, 0] * wd0 + Re[1, 1] * wd1 + Re[1, 2] * wd2,
         Re[2, 0] * wd0 + Re[2, 1] * wd1 + Re[2, 2] * wd2)  # R_e w_d  # fmt: skip
    ad0, ad1, ad2 = ref[ra + 3], ref[ra + 4], ref[ra + 5]
    for i in range(3):
        ep[i] = x[i] - ref[rp + i]
        ev[i] = dx[i] - ref[rv + i]
        ew[i] = w[i] - g[i]
    for i in range(3):
        acc = 0.0
        for j in range(3):
            acc += gains[Kv + 3 * i + j] * ev[j] + gains[Kp + 3 * i + j] * ep[j]
        F[i] = acc
        F[3 + i] = do * ew[i] + ko * eo[i]
        xr[i] = ref[rv + i] - alpha * ep[i]
        xr[3 + i] = g[i] - alpha * eo[i]
        xrr[i] = ref[ra + i] - alpha * ev[i]
    # d/dt (R_e w_d) = e_w x R_e w_d + R_e alpha_d; d/dt e_o = J_l^-1(e_o) e_w with
    # J_l^-1(e) v = v - e x v / 2 + c e x (e x v), c = 1/t^2 - (1 + cos t) / (2 t sin t)
    c0, c1, c2 = _cross(ew[0], ew[1], ew[2], g[0], g[1], g[2])
    t2 = eo[0] * eo[0] + eo[1] * eo[1] + eo[2] * eo[2]
    t = math.sqrt(t2)
    cj = 1.0 / 12.0 + t2 / 720.0 if t < 1e-4 else 1.0 / t2 - (1.0 + math.cos(t)) / (2.0 * t * math.sin(t))
    f0, f1, f2 = _cross(eo[0], eo[1], eo[2], ew[0], ew[1], ew[2])
    h0, h1, h2 = _cross(eo[0], eo[1], eo[2], f0, f1, f2)
    de = (ew[0] - 0.5 * f0 + cj * h0, ew[1] - 0.5 * f1 + cj * h1, ew[2] - 0.5 * f2 + cj * h2)
    ra_ = (Re[0, 0] * ad0 + Re[0, 1] * ad1 + Re[0, 2] * ad2, Re[1, 0] * ad0 + Re[1, 1] * ad1 + Re[1, 2] * ad2,
           Re[2, 0] * ad0 + Re[2, 1] * ad1 + Re[2, 2] * ad2)  # fmt: skip
    cc = (c0, c1, c2)
    for i in range(3):
        xrr[3 + i] = cc[i] + ra_[i] - alpha * de[i]


@kt.jit(**_FREE)
def pose_jacobian(q, dq, mp, gains, work):
    """J^ = [J^_p ; J_w] and its rate [dJ^_p/dt ; dJ_w/dt] (6, n) into Jh and Jd, from
    the position rows in Jp, Jpd (the model's ESTIMATED_JACOBIAN) and the frame's
    angular rows: dz_k/dt = w_k x z_k, w_k the angular velocity of joint k's body
    (the sum of z_j dq_j over the path up to k)."""
    n = q.shape[0]
    J6, Jh, Jd = mat(work, gains, W_J6, 6, n), mat(work, gains, W_JH, 6, n), mat(work, gains, W_JD, 6, n)
    Jp, Jpd = mat(work, gains, W_JP, 3, n), mat(work, gains, W_JPD, 3, n)
    chain.chain_frame_jacobian(q, mp, vec(gains, gains, G_FRAME), J6)
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(n):
        z0, z1, z2 = J6[3, k], J6[4, k], J6[5, k]
        for i in range(3):
            Jh[i, k] = Jp[i, k]
            Jd[i, k] = Jpd[i, k]
            Jh[3 + i, k] = J6[3 + i, k]
        if z0 == 0.0 and z1 == 0.0 and z2 == 0.0:  # off the frame's path
            Jd[3, k], Jd[4, k], Jd[5, k] = 0.0, 0.0, 0.0
            continue
        a0 += z0 * dq[k]
        a1 += z1 * dq[k]
        a2 += z2 * dq[k]
        Jd[3, k], Jd[4, k], Jd[5, k] = _cross(a0, a1, a2, z0, z1, z2)


@kt.jit(**_FREE)
def pose_reference_rates(q, dq, gains, work):
    """dq_r = J^+ xi_r and its exact rate ddq_r (Eq. 83-84; Eq. 105's null-space motion
    when n > 6); False where J^ (or J^ J^^T) is singular."""
    n = q.shape[0]
    Jh, Jd = mat(work, gains, W_JH, 6, n), mat(work, gains, W_JD, 6, n)
    xr, xrr = vec(work, gains, W_XR), vec(work, gains, W_XRR)
    dqr, ddqr = vec(work, gains, W_DQR), vec(work, gains, W_DDQR)
    psi, dpsi = vec(work, gains, W_PSI), vec(work, gains, W_DPSI)
    if n == 6:
        return square_rates(Jh, Jd, xr, xrr, dqr, ddqr, work, gains, W_PINV)
    k = scalar(gains, G_NK)
    c, w = vec(gains, gains, G_NC), vec(gains, gains, G_NW)
    for i in range(n):
        psi[i] = -k * w[i] * (q[i] - c[i])
        dpsi[i] = -k * w[i] * dq[i]
    return pinv_rates(Jh, Jd, xr, xrr, psi, dpsi, dqr, ddqr, work, gains, W_PINV)


@kt.kernel(
    kt.LAW_SIG,
    uses=("kinematic_regressor", "estimated_jacobian", "regressor_products"),
    cache=True, error_model="numpy", _nrt=False,
)  # fmt: skip
def adaptive_pose_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Adaptive pose tracking (module docstring). x, dx (12,): the measured pose;
    z = [theta_k^ (pk), theta_d^ (pd)]; gains and work: ADAPTIVE_POSE_LAYOUT."""
    n = q.shape[0]
    thk, thd = vec(z, gains, KZ_K), vec(z, gains, KZ_D)
    dthk, dthd = vec(dz, gains, KZ_K), vec(dz, gains, KZ_D)
    pk = thk.shape[0]
    F, s = vec(work, gains, W_F), vec(work, gains, W_S)
    dqr, ddqr = vec(work, gains, W_DQR), vec(work, gains, W_DDQR)
    wk, tk, wd, td = vec(work, gains, W_WK), vec(work, gains, W_TK), vec(work, gains, W_WD), vec(work, gains, W_TD)
    Yk = mat(work, gains, W_YK, 3, pk)
    Jh = mat(work, gains, W_JH, 6, n)
    adapt = flag(gains, G_ADAPT)
    pose_errors(x, dx, ref, gains, work)
    # Eq. 91 on the position rows: theta_k^' = L_k Y_k^T(q, dq) F_p, then the projection
    model[kt.KINEMATIC_REGRESSOR](q, dq, mp, Yk)
    for k in range(pk):
        acc = 0.0
        for i in range(3):
            acc += Yk[i, k] * F[i]
        wk[k] = acc
    L_times(gains, G_LK, wk, tk, 1.0)
    _project(thk, tk, gains, G_LK, dthk)
    if not adapt:
        for k in range(pk):
            dthk[k] = 0.0
    model[kt.ESTIMATED_JACOBIAN](q, dq, thk, dthk, mp, mat(work, gains, W_JP, 3, n), mat(work, gains, W_JPD, 3, n))
    pose_jacobian(q, dq, mp, gains, work)
    ok = pose_reference_rates(q, dq, gains, work)
    for i in range(n):
        s[i] = dq[i] - dqr[i]  # Eq. 85
    dynamic_half(q, dq, dqr, ddqr, thd, s, F, Jh, model, mp, gains, G_LD, u, wd, td, dthd)  # Eq. 90, 92
    if not adapt:
        for k in range(thd.shape[0]):
            dthd[k] = 0.0
    if not ok:
        work[start(gains, W_SING)] = 1.0
        for k in range(n):
            u[k] = math.nan


@kt.kernel(kt.LYAPUNOV_SIG, uses=("estimated_jacobian", "inertia"), cache=True, error_model="numpy")
def adaptive_pose_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """V of the module docstring, with the plant's M and true parameters ``truth`` =
    [theta_k, theta_d], s from the law's own dq_r (theta_k^' taken as zero: dq_r does
    not depend on it)."""
    n = q.shape[0]
    thk, thd = vec(z, gains, KZ_K), vec(z, gains, KZ_D)
    pk = thk.shape[0]
    work = np.zeros(int(gains[W_END]))  # the law's work size: V is a monitor, not the hot path
    pose_errors(x, dx, ref, gains, work)
    plant[kt.ESTIMATED_JACOBIAN](q, dq, thk, np.zeros(pk), pp, mat(work, gains, W_JP, 3, n),
                                 mat(work, gains, W_JPD, 3, n))  # fmt: skip
    pose_jacobian(q, dq, pp, gains, work)
    if not pose_reference_rates(q, dq, gains, work):
        return math.nan
    dqr = vec(work, gains, W_DQR)
    s = np.empty(n)
    for i in range(n):
        s[i] = dq[i] - dqr[i]
    alpha = scalar(gains, G_ALPHA)
    ep, eo = vec(work, gains, W_EP), vec(work, gains, W_EO)
    zero = np.zeros(3)
    v = kinetic(plant, pp, q, s)
    v += half_quadratic(zero, ep, gains, start(gains, G_KP))
    v += alpha * half_quadratic(zero, ep, gains, start(gains, G_KV))
    v += 0.5 * (scalar(gains, G_KO) + alpha * scalar(gains, G_DO)) * (eo[0] ** 2 + eo[1] ** 2 + eo[2] ** 2)
    v += _parameter_error(thk, truth[:pk], gains, G_LK)
    return v + _parameter_error(thd, truth[pk:], gains, G_LD)


@law(
    "adaptive-pose",
    required=("Kp", "Kv", "Ko", "Do", "alpha", "Lk", "Ld"),
    optional=("theta_k_hat0", "theta_d_hat0", "projection_k", "projection_d", "theta_k_hat0_scale",
              "theta_k_hat0_tip_error", "theta_d_hat0_scale", "nullspace_gain", "adapt"),
    keys={"Kp": ("gain", "3 x 3 position stiffness (N/m)"),
          "Kv": ("gain", "3 x 3 position damping (N s/m)"),
          "Ko": ("positive", "orientation stiffness k_o (N m/rad), isotropic"),
          "Do": ("positive", "orientation damping d_o (N m s/rad), isotropic"),
          "theta_k_hat0_scale": ("vector", "factors on the model's chain translations, one per translation "
                                 "(n + 1: the joints', then the tip's) or one for all: a wrong kinematic model"),
          "adapt": ("flag", "adapt theta_k^ and theta_d^ (default true; false: the same law with them fixed)")},
)  # fmt: skip
class AdaptivePose(_PoseLaw):
    """Adaptive pose tracking of a tool with unknown link lengths, tool offset and
    dynamics (module docstring; docs/pose.md).

    The plant's task must be its tool's measured pose (:meth:`UrdfRobot.pose_task`:
    x = [p, vec R], m = 12); the model is the arm (position task) whose chain
    translations, theta_k^ (3 (n + 1), the last the tool point in the flange's
    joint frame), and dynamic parameters theta_d^ are adapted.

    Parameters
    ----------
    model : UrdfRobot, the controller's model (its joint axes and regressors)
    Kp, Kv : scalar, (3,) or (3, 3) N/m and N s/m, symmetric positive definite
    Ko, Do : positive scalars, N m/rad and N m s/rad (isotropic: the proof needs it)
    alpha : positive scalar 1/s (Eq. 78)
    Lk, Ld : adaptation gains (p_k, p_k) and (p_d, p_d)
    theta_k_hat0 : (p_k,) m, default the model's translations (or ``theta_k_hat0_scale``)
    theta_d_hat0 : (p_d,), default the model's dynamic parameters
    projection_k, projection_d : optional bounds
    nullspace_gain, nullspace_center, nullspace_weights : Eq. 105's motion for n > 6
    adapt : False holds theta_k^ and theta_d^ (the comparison without adaptation)
    """

    law_kernel = staticmethod(adaptive_pose_law)
    lyapunov_kernel = staticmethod(adaptive_pose_lyapunov)
    layout = ADAPTIVE_POSE_LAYOUT
    needs_measurement = True
    measures_pose = True
    equation = "Eq. 90-92 extended to the pose (docs/pose.md)"
    name = "adaptive-pose"

    def __init__(self, model, Kp, Kv, Ko, Do, alpha, Lk, Ld, theta_k_hat0=None, theta_d_hat0=None,
                 projection_k=None, projection_d=None, theta_k_hat0_scale=None, nullspace_gain=0.0,
                 nullspace_center=None, nullspace_weights=None, adapt=True):  # fmt: skip
        super().__init__(_urdf(model))
        n = model.n
        if model.kinematic_rows != 3 or model.m != 3:
            raise InputError("model: the adaptive pose law's model is the arm with its position task "
                             "(the plant's task is the measured pose)")  # fmt: skip
        if n < 6:
            raise InputError(f"model: the pose has 6 coordinates; this arm has {n} joints")
        self.frame, self.tool = model.info.get("tip"), None
        spec = model.frame_spec(self.frame)
        self.error_kind, self.null_space = "rotvec", False
        self.q_ns, self.K_ns, self.D_ns = np.zeros(n), 0.0, 0.0
        self.pinv_damping = 0.0  #: J^ is inverted exactly (the proof needs J^+)
        pk, pd = len(model.kinematic_params), len(model.dynamic_params)
        self._gains(3, Kp=Kp, Kv=Kv)
        self.Ko, self.Do = positive_scalar("Ko", Ko), positive_scalar("Do", Do)
        self.alpha = positive_scalar("alpha", alpha)
        k0 = np.array(model.kinematic_params if theta_k_hat0 is None else theta_k_hat0, dtype=float).reshape(-1)
        if theta_k_hat0_scale is not None:
            if theta_k_hat0 is not None:
                raise InputError("theta_k_hat0_scale: give theta_k_hat0 or its scale, not both")
            f = np.asarray(theta_k_hat0_scale, dtype=float).reshape(-1)
            if f.size == 1:
                f = np.full(n + 1, f[0])
            if f.shape != (n + 1,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
                raise InputError(f"theta_k_hat0_scale: expected one positive factor or {n + 1} (one per "
                                 "translation: the joints', then the tip's)")  # fmt: skip
            k0 = k0 * np.repeat(f, 3)
        d0 = model.dynamic_params if theta_d_hat0 is None else theta_d_hat0
        self.kin = adaptation_block("theta_k_hat", Lk, k0, projection_k, pk, "Lk")
        self.dyn = adaptation_block("theta_d_hat", Ld, d0, projection_d, pd, "Ld")
        self.adapt = bool(adapt)
        self.z0 = np.ascontiguousarray(np.concatenate([self.kin.z0, self.dyn.z0]))
        self.nullspace = _nullspace_setup(model, nullspace_gain, nullspace_center, nullspace_weights)
        self._pack({"n": n, "pk": pk, "pd": pd, "m": 6}, frame=spec, alpha=self.alpha, Kp=self.Kp, Kv=self.Kv,
                   Ko=self.Ko, Do=self.Do, **self.kin.blocks("_k"), **self.dyn.blocks("_d"), adapt=self.adapt,
                   nullspace_gain=self.nullspace.gain, nullspace_center=self.nullspace.center,
                   nullspace_weights=self.nullspace.weights)  # fmt: skip
        self.singular_flag = self.work_offset(SINGULAR_FLAG)

    def check_first_call(self, plant, reference, q0, dq0, z0) -> None:
        """The plant measures its tool's pose (:meth:`UrdfRobot.pose_task`), has the
        model's joints, and the path lies within the tool's reach: one line otherwise."""
        _urdf(plant, "plant")
        if plant.info.get("task") != "pose":
            raise InputError("plant: the adaptive pose law reads the measured pose of the tool: give it the arm "
                             "measured by its pose (UrdfRobot.pose_task(tool=...)); a scenario file does this "
                             "for this law, with [plant] tool")  # fmt: skip
        if plant.n != self.model.n:
            raise InputError(f"plant: expected {self.model.n} joints (the model's), got {plant.n}")
        check_reach(plant, plant.info.get("tip"), plant.tool(), reference)

    def record_spec(self, plant) -> np.ndarray:
        """The true frame of the records: the plant's measured tool."""
        return plant.task_frame_spec()

    def lyapunov_valid(self, plant) -> bool:
        from ..robots.urdf import UrdfRobot

        return (self.adapt and isinstance(plant, UrdfRobot) and plant.info.get("task") == "pose"
                and self.lyapunov_truth(plant) is not None)  # fmt: skip

    def lyapunov_truth(self, plant) -> np.ndarray | None:
        true = np.concatenate([plant.kinematic_params, plant.dynamic_params_like(self.model)])
        return np.ascontiguousarray(true, dtype=float) if true.shape == self.z0.shape else None

    def metrics(self, result, plant) -> dict:
        out = super().metrics(result, plant)
        hat = result.states["theta_k_hat"]
        true = np.asarray(plant.kinematic_params, dtype=float)
        out["theta_k_hat_final"] = hat[-1].tolist()
        if true.shape == hat.shape[1:]:
            out["theta_k_hat_true"] = true.tolist()
            out["tool_point_error_initial_mm"] = float(np.linalg.norm(hat[0, -3:] - true[-3:]) * 1e3)
            out["tool_point_error_final_mm"] = float(np.linalg.norm(hat[-1, -3:] - true[-3:]) * 1e3)
        out["adapt"] = self.adapt
        if self.model.n > 6:
            out["nullspace_cost_mean"] = float(np.mean(nullspace_cost(result.q, self.nullspace)))
        return out

    def describe(self) -> dict:
        out = super().describe()
        out["adapt"] = self.adapt
        return out
