"""Vision-based adaptive Jacobian tracking with uncertain depth (Eq. 97-104,
Cheah et al. 2007/2010), for the chapter's arm seen by a pinhole camera.

Camera and arm (``shared/spec/vision.md``). The arm's tip p(q) = [L1 c1 + L2 c12,
L1 s1 + L2 s12, 0] lies in the world plane z_w = 0; the camera maps a world point
to P_c = R p + t and to pixels x = [u, v] = [f X / Z + u0, f Y / Z + v0]. Then

    dx/dt = Z^-1 L(x) J_m(q) dq                                   (Eq. 97)
    Z = r3^T p + t3,  L = [[f, 0, u0 - u], [0, f, v0 - v]],  J_m = R dp/dq.

Linear parameterizations (Eq. 99, 100), with w(q, v) = [-s1 v1, -s12 v12, c1 v1, c12 v12]:

    Z(q) = y_z(q)^T theta_z,  y_z = [c1, c12, s1, s12, 1],
    theta_z = [r31 L1, r31 L2, r32 L1, r32 L2, t3]           (depth row, lengths)
    Z dx/dt = Y_z theta_z,  Y_z = dx/dt y_z^T                  (2 x 5, Eq. 99)
    L(x) J_m v = Y_k(x, q, v) theta_k,  Y_k = [[w, 0, -u w], [0, w, -v w]]  (2 x 12)
    theta_k = [a_1 L_1, a_1 L_2, a_2 L_1, a_2 L_2, b_1 L_1, ..., r31 L1, ..., r32 L2]
    a_i = f r1i + u0 r3i, b_i = f r2i + v0 r3i       (intrinsics, rotation, lengths)

The controller (Eq. 101-104), with Ĵ v := Y_k(x, q, v) theta_k^ and ẑ = y_z^T theta_z^:

    Dx = x - x_d, dx_r = dx_d - alpha Dx, ddx_r = ddx_d - alpha Ddx
    dq_r = Ĵ^-1 ẑ dx_r  (the image-space reference: our choice, documented in vision.md)
    ddq_r = Ĵ^-1 [ẑ' dx_r + ẑ ddx_r - Ydot_k(dq_r) theta_k^ - Y_k(dq_r) theta_k^']
    s = dq - dq_r, e = Kp Dx + Kv Ddx
    u = -Ĵ^T ẑ^-1 e + Y_d(q, dq, dq_r, ddq_r) theta_d^           (Eq. 101)
    theta_d^' = -L_d Y_d^T s                                    (Eq. 102)
    theta_k^' = +L_k Y_k(x, q, dq)^T ẑ^-1 e                     (Eq. 103)
    theta_z^' = -L_z Y_z^T ẑ^-1 e  (+ the depth floor)          (Eq. 104)

With Ĵ s = ẑ (Ddx + alpha Dx) - Y_k Dtheta_k + Y_z Dtheta_z, the Lyapunov function

    V = 1/2 s^T M s + 1/2 Dtheta_d^T L_d^-1 Dtheta_d + 1/2 Dtheta_k^T L_k^-1 Dtheta_k
      + 1/2 Dtheta_z^T L_z^-1 Dtheta_z + 1/2 Dx^T (Kp + alpha Kv) Dx

has dV/dt = -s^T D s - Ddx^T Kv Ddx - alpha Dx^T Kp Dx (tests/test_visual.py).

Depth floor (vision.md, pitfall 1): law 104 can drive ẑ to zero in a transient.
The update gets + lam L_z y_z with lam = sigma(ẑ) [max(0, -y_z^T tau) + k_z (z_min
+ eps - ẑ)^+] / (y_z^T L_z y_z), tau the raw update and sigma a C1 ramp from 1 at
ẑ <= z_min + eps to 0 at ẑ >= z_min + 2 eps. It adds -lam (z - ẑ) <= 0 to dV/dt
wherever the true depth exceeds z_min + 2 eps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import kernel_types as kt
from ..errors import InputError
from ..robots.base import KernelRobot
from ..robots.two_link import KERNELS as ARM_KERNELS
from ..robots.two_link import L1, L2, TwoLinkArm
from .adaptive import (
    A_L,
    _parameter_error,
    adaptation_block,
    adaptation_blocks,
)
from .approx_jacobian import SINGULAR_FLAG, lu_solve
from .base import Controller, gain_matrix, half_quadratic, kinetic, positive_scalar
from .layout import Block, LawLayout, flag, scalar, start, vec

# camera parameters, appended to the arm's 9: [f, u0, v0, R (9, row-major), t (3)]
CAM = 9
N_CAM = 15


@njit(cache=True, inline="always")
def _camera_point(q, p, Pc):
    """P_c = R p(q) + t for the tip."""
    x = p[L1] * math.cos(q[0]) + p[L2] * math.cos(q[0] + q[1])
    y = p[L1] * math.sin(q[0]) + p[L2] * math.sin(q[0] + q[1])
    for a in range(3):
        Pc[a] = p[CAM + 3 + 3 * a] * x + p[CAM + 3 + 3 * a + 1] * y + p[CAM + 12 + a]


@njit(kt.Q_P_VEC, cache=True, error_model="numpy")
def visual_fkine(q, p, x):
    """The tip's image x = [u, v] (px)."""
    Pc = np.empty(3)
    _camera_point(q, p, Pc)
    x[0] = p[CAM] * Pc[0] / Pc[2] + p[CAM + 1]
    x[1] = p[CAM] * Pc[1] / Pc[2] + p[CAM + 2]


@njit(kt.Q_P_MAT, cache=True, error_model="numpy")
def visual_jacobian(q, p, J):
    """Eq. 97: J_I = Z^-1 L(x) J_m(q) (px/rad)."""
    Pc = np.empty(3)
    _camera_point(q, p, Pc)
    f, u0, v0 = p[CAM], p[CAM + 1], p[CAM + 2]
    Z = Pc[2]
    u = f * Pc[0] / Z + u0
    v = f * Pc[1] / Z + v0
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    dp = np.empty((2, 2))  # dp/dq (x, y rows)
    dp[0, 0] = -p[L1] * s1 - p[L2] * s12
    dp[0, 1] = -p[L2] * s12
    dp[1, 0] = p[L1] * c1 + p[L2] * c12
    dp[1, 1] = p[L2] * c12
    Jm = np.empty((3, 2))
    for a in range(3):
        for j in range(2):
            Jm[a, j] = p[CAM + 3 + 3 * a] * dp[0, j] + p[CAM + 3 + 3 * a + 1] * dp[1, j]
    for j in range(2):
        J[0, j] = (f * Jm[0, j] + (u0 - u) * Jm[2, j]) / Z
        J[1, j] = (f * Jm[1, j] + (v0 - v) * Jm[2, j]) / Z


VISUAL_KERNELS = ARM_KERNELS[:4] + (visual_fkine, visual_jacobian) + ARM_KERNELS[6:]


def rotation_check(R, name="camera.R") -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError(f"{name}: expected a 3x3 rotation matrix")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or not np.linalg.det(R) > 0:
        raise InputError(f"{name}: expected a rotation matrix (R R^T = I, det R = +1)")
    return R


class Camera:
    """A pinhole camera: focal length ``f`` (px), principal point (u0, v0) px, and
    its pose: world-to-camera rotation ``R`` (3, 3) and translation ``t`` (3,) m
    (a world point p maps to R p + t)."""

    def __init__(self, f, u0, v0, R, t):
        f = float(f)
        if not (math.isfinite(f) and f > 0):
            raise InputError(f"camera.f: expected a positive focal length in pixels, got {f!r}")
        self.f, self.u0, self.v0 = f, float(u0), float(v0)
        self.R = rotation_check(R)
        t = np.asarray(t, dtype=float).reshape(-1)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise InputError("camera.t: expected 3 finite numbers (m)")
        self.t = t

    @classmethod
    def looking_at(cls, target, distance, tilt, f=400.0, u0=320.0, v0=240.0):
        """A camera ``distance`` m from ``target`` (3,), its optical axis tilted by
        ``tilt`` rad from the plane normal (about the world y axis)."""
        target = np.asarray(target, dtype=float)
        C = target + distance * np.array([math.sin(tilt), 0.0, math.cos(tilt)])
        zc = (target - C) / np.linalg.norm(target - C)  # optical axis, into the scene
        yc = np.array([0.0, 1.0, 0.0])
        xc = np.cross(yc, zc)
        xc /= np.linalg.norm(xc)
        yc = np.cross(zc, xc)
        R = np.vstack([xc, yc, zc])
        return cls(f, u0, v0, R, -R @ C)

    def pack(self) -> np.ndarray:
        return np.concatenate([[self.f, self.u0, self.v0], self.R.ravel(), self.t])

    def theta_z(self, l1, l2) -> np.ndarray:
        r31, r32 = self.R[2, 0], self.R[2, 1]
        return np.array([r31 * l1, r31 * l2, r32 * l1, r32 * l2, self.t[2]])

    def theta_k(self, l1, l2) -> np.ndarray:
        R, f, u0, v0 = self.R, self.f, self.u0, self.v0
        a = [f * R[0, i] + u0 * R[2, i] for i in range(2)]
        b = [f * R[1, i] + v0 * R[2, i] for i in range(2)]
        r3 = [R[2, i] for i in range(2)]
        return np.array([c * L for grp in (a, b, r3) for c in grp for L in (l1, l2)])

    def as_dict(self) -> dict:
        return {
            "f": self.f,
            "u0": self.u0,
            "v0": self.v0,
            "R": self.R.tolist(),
            "t": self.t.tolist(),
        }


class VisualArm(KernelRobot):
    """The chapter's arm seen by a camera: the task space is the tip's image (px).

    Dynamics, regressors: the arm's (``TwoLinkArm``). ``fkine`` is the pixel
    position, ``jacobian`` the image Jacobian of Eq. 97. ``kinematic_params`` are
    theta_k of Eq. 100 (12) and ``depth_params`` theta_z of Eq. 99 (5).
    """

    n = 2
    m = 2
    capabilities = frozenset({"back_project", "depth"})

    def __init__(self, arm: TwoLinkArm, camera: Camera):
        if not isinstance(arm, TwoLinkArm):
            raise InputError("arm: the visual model is written for the chapter's two-link arm")
        self.arm, self.camera = arm, camera
        self.params = np.concatenate([arm.params, camera.pack()])
        self.kernels = VISUAL_KERNELS
        self.p_d, self.p_k, self.p_g = 7, 12, 2

    def __getattr__(self, name):
        if name in ("arm", "camera"):
            raise AttributeError(name)
        if name in ("l1", "l2", "reachable", "inverse_kinematics"):
            raise AttributeError(name)  # the task space is the image, not the plane
        return getattr(self.arm, name)

    @property
    def dynamic_params(self):
        return self.arm.dynamic_params

    @property
    def gravity_params(self):
        return self.arm.gravity_params

    @property
    def kinematic_params(self):
        return self.camera.theta_k(self.arm.l1, self.arm.l2)

    @property
    def depth_params(self):
        return self.camera.theta_z(self.arm.l1, self.arm.l2)

    def depth(self, q) -> float:
        """Z(q) (m): the tip's depth in the camera frame, y_z(q)^T theta_z (Eq. 99)."""
        return float(_yz(np.asarray(q, dtype=float)) @ self.depth_params)

    def kinematic_regressor(self, q, dq):  # Eq. 100 needs x: see kinematic_regressor_at
        raise NotImplementedError("VisualArm: use kinematic_regressor_at(x, q, v) (it needs x)")

    def kinematic_regressor_at(self, x, q, v) -> np.ndarray:
        """Y_k(x, q, v) (2, 12) of Eq. 100: L(x) J_m(q) v = Y_k theta_k (the law's kernel)."""
        Y = np.empty((2, 12))
        f = np.ascontiguousarray
        _yk_into(f(x, float), f(q, float), f(v, float), Y)
        return Y

    def depth_regressor(self, q, dx) -> np.ndarray:
        """Y_z(q, dx) (2, 5) of Eq. 99: Z(q) dx = Y_z theta_z."""
        return np.outer(dx, _yz(np.asarray(q, dtype=float)))

    def back_project(self, pixel) -> np.ndarray:
        """The joint angles (elbow up) that put the tip at ``pixel``: the ray meets
        the plane z_w = 0, then the arm's inverse kinematics."""
        c = self.camera
        d_cam = np.array([(pixel[0] - c.u0) / c.f, (pixel[1] - c.v0) / c.f, 1.0])
        C = -c.R.T @ c.t
        d = c.R.T @ d_cam
        s = -C[2] / d[2]
        p = C + s * d
        return self.arm.inverse_kinematics(p[:2], elbow="up")

    def as_dict(self) -> dict:
        return {"robot": "two-link + camera", **self.arm.as_dict(), "camera": self.camera.as_dict()}


# ------------------------------------------------------------------------------
# the law
#
# z = [theta_d (7), theta_k (12), theta_z (5)]
PD, PK, PZ = 7, 12, 5
VISUAL_LAYOUT = LawLayout(
    gains=[
        Block("alpha"),
        Block("adapt_depth", (), "flag"),
        Block("z_min"),  # the depth floor (module docstring): z_min, eps in m, k_z in 1/s
        Block("eps"),
        Block("k_z"),
        Block("Kp", ("m", "m")),
        Block("Kv", ("m", "m")),
        *adaptation_blocks("_d", "pd"),
        *adaptation_blocks("_k", "pk"),
        *adaptation_blocks("_z", "pz"),
    ],
    work=[Block("singular", ())],
)
V_ALPHA, V_ADAPT, V_ZMIN, V_EPS, V_KZ, V_KP, V_KV, V_LD, V_LK, V_LZ = VISUAL_LAYOUT.gains_index(
    "alpha", "adapt_depth", "z_min", "eps", "k_z", "Kp", "Kv", "L_d", "L_k", "L_z"
)
VW_SINGULAR = VISUAL_LAYOUT.work_index("singular")


@njit(cache=True)
def _yz(q):
    """y_z(q) of Eq. 99: Z = y_z^T theta_z."""
    return np.array(
        [math.cos(q[0]), math.cos(q[0] + q[1]), math.sin(q[0]), math.sin(q[0] + q[1]), 1.0]
    )


@njit(cache=True, inline="always")
def _yk_into(x, q, v, Y):
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    w0, w1, w2, w3 = -s1 * v[0], -s12 * (v[0] + v[1]), c1 * v[0], c12 * (v[0] + v[1])
    for r in range(2):
        for c in range(12):
            Y[r, c] = 0.0
    Y[0, 0], Y[0, 1], Y[0, 2], Y[0, 3] = w0, w1, w2, w3
    Y[1, 4], Y[1, 5], Y[1, 6], Y[1, 7] = w0, w1, w2, w3
    for k, wk in enumerate((w0, w1, w2, w3)):
        Y[0, 8 + k] = -x[0] * wk
        Y[1, 8 + k] = -x[1] * wk


@njit(cache=True)
def _visual_core(q, dq, x, dx, z, ref, gains, model, mp, u, dz, want_u):
    """Everything of Eq. 101-104; returns (ok, ẑ, s (2,)). gains: VISUAL_LAYOUT."""
    alpha = scalar(gains, V_ALPHA)
    adapt = flag(gains, V_ADAPT)
    zmin, eps, kz = scalar(gains, V_ZMIN), scalar(gains, V_EPS), scalar(gains, V_KZ)
    Kp = vec(gains, gains, V_KP)
    Kv = vec(gains, gains, V_KV)
    Ld = vec(gains, gains, V_LD + A_L)
    Lk = vec(gains, gains, V_LK + A_L)
    Lz = vec(gains, gains, V_LZ + A_L)
    thd = z[:PD]
    thk = z[PD : PD + PK]
    thz = z[PD + PK :]
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    yz = _yz(q)
    w12 = dq[0] + dq[1]
    dyz = np.array([-s1 * dq[0], -s12 * w12, c1 * dq[0], c12 * w12, 0.0])
    zh = 0.0
    for i in range(PZ):
        zh += yz[i] * thz[i]
    e = np.empty(2)
    ex = np.empty(2)
    edx = np.empty(2)
    for i in range(2):
        ex[i] = x[i] - ref[i]
        edx[i] = dx[i] - ref[2 + i]
    for i in range(2):
        e[i] = (
            Kp[2 * i] * ex[0] + Kp[2 * i + 1] * ex[1]
            + Kv[2 * i] * edx[0] + Kv[2 * i + 1] * edx[1]
        )  # fmt: skip
    ez = np.empty(2)
    for i in range(2):
        ez[i] = e[i] / zh
    # Eq. 103: theta_k^' = L_k Y_k(x, q, dq)^T ẑ^-1 e
    Yk = np.empty((2, PK))
    _yk_into(x, q, dq, Yk)
    dthk = dz[PD : PD + PK]
    for a in range(PK):
        acc = 0.0
        for b in range(PK):
            yb = Yk[0, b] * ez[0] + Yk[1, b] * ez[1]
            acc += Lk[a * PK + b] * yb
        dthk[a] = acc
    # Eq. 104 with the depth floor: theta_z^' = -L_z Y_z^T ẑ^-1 e, Y_z = dx y_z^T
    dthz = dz[PD + PK :]
    if adapt:
        g = dx[0] * ez[0] + dx[1] * ez[1]
        for a in range(PZ):
            acc = 0.0
            for b in range(PZ):
                acc += Lz[a * PZ + b] * yz[b]
            dthz[a] = -acc * g
        # the floor (module docstring)
        lo = zmin + eps
        if zh < lo + eps:
            r = (lo + eps - zh) / eps
            sig = 1.0 if r >= 1.0 else r * r * (3.0 - 2.0 * r)
            ytau = 0.0
            yLy = 0.0
            Ly = np.empty(PZ)
            for a in range(PZ):
                acc = 0.0
                for b in range(PZ):
                    acc += Lz[a * PZ + b] * yz[b]
                Ly[a] = acc
                ytau += yz[a] * dthz[a]
                yLy += yz[a] * acc
            lam = sig * (max(0.0, -ytau) + kz * max(0.0, lo - zh)) / yLy
            for a in range(PZ):
                dthz[a] += lam * Ly[a]
    else:
        for a in range(PZ):
            dthz[a] = 0.0
    dzh = 0.0
    for i in range(PZ):
        dzh += dyz[i] * thz[i] + yz[i] * dthz[i]
    # Ĵ (2 x 2): columns Y_k(x, q, e_j) theta_k
    Jh = np.empty((2, 2))
    ev = np.zeros(2)
    Ytmp = np.empty((2, PK))
    for j in range(2):
        ev[0] = 1.0 if j == 0 else 0.0
        ev[1] = 1.0 if j == 1 else 0.0
        _yk_into(x, q, ev, Ytmp)
        for i in range(2):
            acc = 0.0
            for k in range(PK):
                acc += Ytmp[i, k] * thk[k]
            Jh[i, j] = acc
    xr = np.empty(2)
    xrr = np.empty(2)
    for i in range(2):
        xr[i] = ref[2 + i] - alpha * ex[i]
        xrr[i] = ref[4 + i] - alpha * edx[i]
    A = Jh.copy()
    rhs = np.empty(2)
    for i in range(2):
        rhs[i] = zh * xr[i]
    dqr = np.empty(2)
    ok = lu_solve(A, rhs, 2, dqr)  # dq_r = Ĵ^-1 ẑ dx_r
    # ddq_r = Ĵ^-1 [ẑ' dx_r + ẑ ddx_r - Ydot_k(dq_r) theta_k - Y_k(dq_r) theta_k']
    _yk_into(x, q, dqr, Ytmp)
    # Ydot_k(v): d/dt of Y_k(x, q, v) with v held: w' and the measured dx
    wdot = np.array([-c1 * dq[0] * dqr[0], -c12 * w12 * (dqr[0] + dqr[1]),
                     -s1 * dq[0] * dqr[0], -s12 * w12 * (dqr[0] + dqr[1])])  # fmt: skip
    wv = np.array([-s1 * dqr[0], -s12 * (dqr[0] + dqr[1]), c1 * dqr[0], c12 * (dqr[0] + dqr[1])])
    # rows of Y_k(x, q, v) theta: w . theta[4 i : 4 i + 4] - x_i w . theta[8:12]; their
    # rate with v held: w' . theta[4 i : ..] - (dx_i w + x_i w') . theta[8:12]
    r2 = np.empty(2)
    for i in range(2):
        acc = dzh * xr[i] + zh * xrr[i]
        for k in range(PK):
            acc -= Ytmp[i, k] * dthk[k]
        for k in range(4):
            acc -= wdot[k] * thk[4 * i + k] - (dx[i] * wv[k] + x[i] * wdot[k]) * thk[8 + k]
        r2[i] = acc
    A = Jh.copy()
    ddqr = np.empty(2)
    ok = lu_solve(A, r2, 2, ddqr) and ok
    s = np.empty(2)
    for i in range(2):
        s[i] = dq[i] - dqr[i]
    if want_u:
        Y = np.empty((2, PD))
        model[kt.REGRESSOR](q, dq, dqr, ddqr, mp, Y)
        for k in range(2):
            acc = 0.0
            for j in range(PD):
                acc += Y[k, j] * thd[j]
            acc -= Jh[0, k] * ez[0] + Jh[1, k] * ez[1]
            u[k] = acc  # Eq. 101
        dthd = dz[:PD]
        for a in range(PD):
            acc = 0.0
            for b in range(PD):
                yb = Y[0, b] * s[0] + Y[1, b] * s[1]
                acc += Ld[a * PD + b] * yb
            dthd[a] = -acc  # Eq. 102
    return ok and zh > 0.0, zh, s


@njit(kt.LAW_SIG, cache=True, error_model="numpy")
def visual_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 101-104 (module docstring)."""
    ok, zh, s = _visual_core(q, dq, x, dx, z, ref, gains, model, mp, u, dz, True)
    if not ok:
        work[start(gains, VW_SINGULAR)] = 1.0
        for k in range(2):
            u[k] = math.nan


@njit(kt.LYAPUNOV_SIG, cache=True, error_model="numpy")
def visual_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """V of the module docstring, with the true M and parameters (truth = [theta_d,
    theta_k, theta_z]); without depth adaptation the theta_z term is left out."""
    alpha = scalar(gains, V_ALPHA)
    adapt = flag(gains, V_ADAPT)
    u = np.empty(2)
    dz = np.empty(PD + PK + PZ)
    ok, zh, s = _visual_core(q, dq, x, dx, z, ref, gains, plant, pp, u, dz, False)
    if not ok:
        return math.nan
    v = kinetic(plant, pp, q, s)
    v += half_quadratic(x, ref, gains, start(gains, V_KP))
    v += alpha * half_quadratic(x, ref, gains, start(gains, V_KV))
    v += _parameter_error(z[:PD], truth[:PD], gains, V_LD)
    v += _parameter_error(z[PD : PD + PK], truth[PD : PD + PK], gains, V_LK)
    if adapt:  # without depth adaptation the theta_z term is not part of V
        v += _parameter_error(z[PD + PK :], truth[PD + PK :], gains, V_LZ)
    return v


class VisualServo(Controller):
    """Vision-based adaptive Jacobian tracking with uncertain depth, Eq. 101-104.

    Parameters
    ----------
    model : VisualArm
        The controller's guess: its camera and link lengths give theta_k^(0) and
        theta_z^(0); its dynamics are not used beyond the regressor structure.
    Kp, Kv : (2, 2) or scalar, N m / px^2 and N m s / px^2 (in pixels Kp is about 1e-2).
    alpha : 1/s.
    Ld (7), Lk (12), Lz (5) : adaptation gains (scalars, diagonals or matrices).
    theta_d_hat0 : (7,), default zeros (the dynamics start unknown).
    adapt_depth : False keeps ẑ's parameters fixed at the guess (the fixed-depth
        adaptive Jacobian controller, for comparison: then V is not a Lyapunov function).
    depth_floor : (z_min, eps, k_z) m, m, 1/s of the floor projection, or None to turn it off.

    State: ``theta_d_hat`` (7), ``theta_k_hat`` (12), ``theta_z_hat`` (5).
    """

    law_kernel = staticmethod(visual_law)
    lyapunov_kernel = staticmethod(visual_lyapunov)
    space = "task"
    needs_measurement = True
    equation = "Eq. 101-104"
    name = "visual-servo"
    layout = VISUAL_LAYOUT

    def __init__(
        self,
        model,
        Kp,
        Kv,
        alpha,
        Ld,
        Lk=None,
        Lz=None,
        theta_d_hat0=None,
        adapt_depth: bool = True,
        depth_floor=(0.10, 0.05, 5.0),
        Lk_scale=None,
        Lz_scale=None,
    ):
        if not isinstance(model, VisualArm):
            raise InputError("model: expected a VisualArm (the arm and its camera model)")
        super().__init__(model)
        self.Kp = gain_matrix("Kp", Kp, 2)
        self.Kv = gain_matrix("Kv", Kv, 2)
        self.alpha = positive_scalar("alpha", alpha)
        self.adapt_depth = bool(adapt_depth)
        if depth_floor is None:
            floor = (-1.0, 1.0, 0.0)  # never active (ẑ > 0 always)
        else:
            floor = tuple(float(v) for v in depth_floor)
            if len(floor) != 3 or not (floor[0] > 0 and floor[1] > 0 and floor[2] >= 0):
                raise InputError("depth_floor: expected (z_min > 0 m, eps > 0 m, k_z >= 0 1/s)")
        self.depth_floor = depth_floor
        d0 = np.zeros(PD) if theta_d_hat0 is None else theta_d_hat0
        # vision.md, pitfall 4: L = gamma diag(sigma^2), sigma the size of each group of the guess
        Lk = _grouped(
            "Lk", Lk, Lk_scale, model.kinematic_params, (slice(0, 4), slice(4, 8), slice(8, 12))
        )
        Lz = _grouped("Lz", Lz, Lz_scale, model.depth_params, (slice(0, 4), slice(4, 5)))
        self.dyn = adaptation_block("theta_d_hat", Ld, d0, None, PD, "Ld")
        self.kin = adaptation_block("theta_k_hat", Lk, model.kinematic_params, None, PK, "Lk")
        self.dep = adaptation_block("theta_z_hat", Lz, model.depth_params, None, PZ, "Lz")
        if not model.depth_params[-1] > 0:
            raise InputError("model: the camera guess puts the arm behind the camera")
        self.projection = None
        self.state_names = (("theta_d_hat", PD), ("theta_k_hat", PK), ("theta_z_hat", PZ))
        self.z0 = np.ascontiguousarray(np.concatenate([self.dyn.z0, self.kin.z0, self.dep.z0]))
        self._pack(
            {"m": 2, "pd": PD, "pk": PK, "pz": PZ},
            alpha=self.alpha,
            adapt_depth=self.adapt_depth,
            z_min=floor[0],
            eps=floor[1],
            k_z=floor[2],
            Kp=self.Kp,
            Kv=self.Kv,
            **self.dyn.blocks("_d"),
            **self.kin.blocks("_k"),
            **self.dep.blocks("_z"),
        )
        self.singular_flag = self.work_offset(SINGULAR_FLAG)
        if not self.adapt_depth:
            self.equation = "Eq. 101-103, fixed depth"
            self.name = "visual-servo-fixed-depth"

    def lyapunov_valid(self, plant) -> bool:
        return self.adapt_depth

    def lyapunov_truth(self, plant):
        if not isinstance(plant, VisualArm):
            return None
        return np.concatenate([plant.dynamic_params, plant.kinematic_params, plant.depth_params])

    def estimated_depth(self, result) -> np.ndarray:
        """ẑ(t) (N,) m from the recorded theta_z^."""
        yz = np.array([_yz(np.ascontiguousarray(q)) for q in result.q])
        return np.sum(yz * result.theta_z_hat, axis=1)

    def metrics(self, result, plant) -> dict:
        zt = np.array([plant.depth(q) for q in result.q])
        zh = self.estimated_depth(result)
        late = result.t >= result.t[-1] - 5.0
        e = np.linalg.norm(result.error, axis=1)
        result.extra["depth"] = zt
        result.extra["depth_estimate"] = zh
        return {
            "error_unit": "px",
            "rms_last_5s": float(np.sqrt(np.mean(e[late] ** 2))),
            "depth_min": float(zt.min()),
            "depth_max": float(zt.max()),
            "depth_estimate_min": float(zh.min()),
            "depth_ratio_final": float(zh[-1] / zt[-1]),
            "adapt_depth": self.adapt_depth,
        }


def _grouped(name, L, scale, guess, groups):
    """L as given, or ``scale * diag(sigma^2)`` with sigma the RMS of each group of
    the initial guess (the parameters differ by orders of magnitude)."""
    if (L is None) == (scale is None):
        raise InputError(f"{name}: give {name} or {name}_scale (not both)")
    if L is not None:
        return L
    k = positive_scalar(f"{name}_scale", scale)
    out = np.empty_like(guess)
    for g in groups:
        out[g] = np.mean(guess[g] ** 2)
    if not np.all(out > 0):
        raise InputError(f"{name}_scale: a group of the initial guess is all zero")
    return k * out


def wrong_camera_models(
    camera_kw: dict, arm: TwoLinkArm, n: int = 8, seed: int = 0, low=0.2, high=0.5
):
    """``n`` guesses (VisualArm) with the focal length, distance, tilt and link
    lengths each wrong by a factor 1 +- U(low, high) (random sign), and the
    principal point off by U(low, high) x 100 px in each direction."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        err = lambda: 1 + rng.choice([-1, 1]) * rng.uniform(low, high)  # noqa: E731
        cam = Camera.looking_at(
            camera_kw["target"],
            camera_kw["distance"] * err(),
            camera_kw["tilt"] * err(),
            f=camera_kw["f"] * err(),
            u0=camera_kw["u0"] + rng.choice([-1, 1]) * 100 * rng.uniform(low, high),
            v0=camera_kw["v0"] + rng.choice([-1, 1]) * 100 * rng.uniform(low, high),
        )
        out.append(VisualArm(arm.replace(l1=arm.l1 * err(), l2=arm.l2 * err()), cam))
    return out
