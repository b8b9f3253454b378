"""A planar n-link arm seen by a pinhole camera (Eq. 97-100, Cheah et al. 2007/2010):
the robot of the visual-servoing law (:mod:`manipctl.control.visual`), whose task
space is the tip's image (px).

The tip p(q) = sum_i L_i [c_i, s_i, 0] (c_i = cos(sigma_i), s_i = sin(sigma_i),
sigma_i = q_1 + ... + q_i) lies in the world plane z_w = 0; the camera maps a world
point to P_c = R p + t and to pixels x = [u, v] = [f X / Z + u0, f Y / Z + v0], so
dx/dt = Z^-1 L(x) J_m(q) dq (Eq. 97). Depth and image velocity are linear in
parameters (Eq. 99, 100): Z(q) = y_z(q)^T theta_z with y_z = [c_1..c_n, s_1..s_n, 1],
and L(x) J_m v = Y_k(x, q, v) theta_k (2 x 6n); the module docstring of
:mod:`manipctl.control.visual` writes them out.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import Block, LawLayout
from .base import KernelRobot, delegated, frozen
from .two_link import TwoLinkArm

#: the camera block (Camera.pack), appended to the arm's parameters after its n link
#: lengths: [..., L_1..L_n, camera, n]; its fields in order (R row-major)
CAMERA_LAYOUT = LawLayout(
    work=[Block("f"), Block("u0"), Block("v0"), Block("R", (3, 3)), Block("t", (3,))]
)
_CAMERA_SPANS = CAMERA_LAYOUT.offsets({})[1]  # name -> (start, stop) in the block
CAM_F, CAM_U0, CAM_V0, CAM_R, CAM_T = (start for start, _ in _CAMERA_SPANS.values())
N_CAM = CAMERA_LAYOUT.work_size({})


@kt.jit(cache=True, inline="always")
def _blocks(p):
    """(n, offset of the link lengths, offset of the camera) in a VisualArm's params."""
    n = int(p[p.shape[0] - 1])
    cam = p.shape[0] - 1 - N_CAM
    return n, cam - n, cam


@kt.jit(cache=True, inline="always")
def _camera(p):
    """The camera of a VisualArm's params as named views: (f, u0, v0, R (3, 3), t (3,))."""
    _, _, cam = _blocks(p)
    R = p[cam + CAM_R : cam + CAM_R + 9].reshape((3, 3))
    return p[cam + CAM_F], p[cam + CAM_U0], p[cam + CAM_V0], R, p[cam + CAM_T : cam + CAM_T + 3]


@kt.jit(cache=True, inline="always")
def _tip(q, p, dp, want_dp):
    """The planar tip (x, y) = sum_i L_i [c_i, s_i], and (if ``want_dp``) dp/dq
    (2, n) into dp: dp/dq_j = sum_{i >= j} L_i [-s_i, c_i]."""
    n, lo, _ = _blocks(p)
    lengths = p[lo : lo + n]  # L_1..L_n
    x = 0.0
    y = 0.0
    sig = 0.0
    if want_dp:
        for j in range(n):
            dp[0, j] = 0.0
            dp[1, j] = 0.0
    for i in range(n):
        sig += q[i]
        ci, si = math.cos(sig), math.sin(sig)
        x += lengths[i] * ci
        y += lengths[i] * si
        if want_dp:
            for j in range(i + 1):
                dp[0, j] -= lengths[i] * si
                dp[1, j] += lengths[i] * ci
    return x, y


@kt.jit(cache=True, inline="always")
def _camera_point(p, x, y):
    """P_c = R [x, y, 0] + t (three numbers)."""
    R, t = _camera(p)[3:]
    return (
        R[0, 0] * x + R[0, 1] * y + t[0],
        R[1, 0] * x + R[1, 1] * y + t[1],
        R[2, 0] * x + R[2, 1] * y + t[2],
    )


@kt.kernel(kt.Q_P_VEC, cache=True, error_model="numpy", _nrt=False)
def visual_fkine(q, p, x):
    """The tip's image x = [u, v] (px)."""
    px, py = _tip(q, p, x.reshape(1, 2), False)  # (dp not wanted: x is not touched)
    c0, c1, c2 = _camera_point(p, px, py)
    f, u0, v0 = _camera(p)[:3]
    x[0] = f * c0 / c2 + u0
    x[1] = f * c1 / c2 + v0


@kt.kernel(kt.Q_P_MAT, cache=True, error_model="numpy", _nrt=False)
def visual_jacobian(q, p, J):
    """Eq. 97: J_I = Z^-1 L(x) J_m(q) (px/rad), (2, n)."""
    n = q.shape[0]
    px, py = _tip(q, p, J, True)  # J holds dp/dq until it is overwritten column by column
    c0, c1, Z = _camera_point(p, px, py)
    f, u0, v0, R, _ = _camera(p)
    u = f * c0 / Z + u0
    v = f * c1 / Z + v0
    for j in range(n):
        d0, d1 = J[0, j], J[1, j]
        j0 = R[0, 0] * d0 + R[0, 1] * d1
        j1 = R[1, 0] * d0 + R[1, 1] * d1
        j2 = R[2, 0] * d0 + R[2, 1] * d1
        J[0, j] = (f * j0 + (u0 - u) * j2) / Z
        J[1, j] = (f * j1 + (v0 - v) * j2) / Z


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
        """The camera block of a VisualArm's params (CAMERA_LAYOUT)."""
        fields = {"f": self.f, "u0": self.u0, "v0": self.v0, "R": self.R.ravel(), "t": self.t}
        out = np.empty(N_CAM)
        for name, (a, b) in _CAMERA_SPANS.items():
            out[a:b] = fields[name]
        return out

    def theta_z(self, lengths) -> np.ndarray:
        """theta_z (2n + 1,) of Eq. 99 for link lengths (n,) m."""
        L = np.asarray(lengths, dtype=float)
        return np.concatenate([self.R[2, 0] * L, self.R[2, 1] * L, [self.t[2]]])

    def theta_k(self, lengths) -> np.ndarray:
        """theta_k (6n,) of Eq. 100 for link lengths (n,) m."""
        R, f, u0, v0 = self.R, self.f, self.u0, self.v0
        a = [f * R[0, j] + u0 * R[2, j] for j in range(2)]
        b = [f * R[1, j] + v0 * R[2, j] for j in range(2)]
        r3 = [R[2, j] for j in range(2)]
        return np.array([c * L for grp in (a, b, r3) for c in grp for L in lengths])

    def as_dict(self) -> dict:
        return {
            "f": self.f,
            "u0": self.u0,
            "v0": self.v0,
            "R": self.R.tolist(),
            "t": self.t.tolist(),
        }


class VisualArm(KernelRobot):
    """A planar arm seen by a camera: the task space is the tip's image (px).

    ``arm`` is any robot with the ``planar_links`` capability (its tip moves in
    the world plane z_w = 0, joints about z: the chapter's :class:`TwoLinkArm`, or
    :meth:`UrdfRobot.planar`). Dynamics and regressors are the arm's. ``fkine`` is
    the pixel position, ``jacobian`` the image Jacobian of Eq. 97 (2, n).
    ``kinematic_params`` are theta_k of Eq. 100 (6n) and ``depth_params`` theta_z of
    Eq. 99 (2n + 1).
    """

    m = 2

    def __init__(self, arm, camera: Camera):
        if not (isinstance(arm, KernelRobot) and arm.has("planar_links")):
            raise InputError(
                "arm: the visual model needs a planar arm (a robot with the 'planar_links' "
                "capability: TwoLinkArm or UrdfRobot.planar)"
            )
        self.arm, self.camera = arm, camera
        self.n = arm.n
        self.lengths = np.asarray(arm.link_lengths(), dtype=float)
        self.params = frozen(np.concatenate([arm.params, self.lengths, camera.pack(), [arm.n]]))
        kernels = list(arm.kernels)
        kernels[kt.FKINE], kernels[kt.JACOBIAN] = visual_fkine, visual_jacobian
        self.kernels = tuple(kernels)
        self.p_d, self.p_g = arm.p_d, arm.p_g
        self.p_k = 6 * self.n
        self.p_z = 2 * self.n + 1
        # the image is the task space: the arm's plane-space abilities do not carry over
        self.capabilities = frozenset(
            {"depth", *(("back_project",) if arm.has("inverse_kinematics") else ())}
        )

    dynamic_params = delegated("arm", "dynamic_params")
    gravity_params = delegated("arm", "gravity_params")

    def joint_friction(self, dq) -> np.ndarray:
        """The arm's dry friction (its kernels, which this robot runs, include it)."""
        return self.arm.joint_friction(dq)

    @property
    def kinematic_params(self):
        return self.camera.theta_k(self.lengths)

    @property
    def depth_params(self):
        return self.camera.theta_z(self.lengths)

    def depth(self, q) -> float:
        """Z(q) (m): the tip's depth in the camera frame, y_z(q)^T theta_z (Eq. 99)."""
        return float(_yz(np.ascontiguousarray(q, dtype=float)) @ self.depth_params)

    def kinematic_regressor(self, q, dq):  # Eq. 100 needs x: see kinematic_regressor_at
        raise NotImplementedError("VisualArm: use kinematic_regressor_at(x, q, v) (it needs x)")

    def kinematic_regressor_at(self, x, q, v) -> np.ndarray:
        """Y_k(x, q, v) (2, 6n) of Eq. 100: L(x) J_m(q) v = Y_k theta_k (the law's kernel)."""
        Y = np.empty((2, self.p_k))
        f = np.ascontiguousarray
        _yk_into(f(x, float), _yz(f(q, float)), f(v, float), Y)
        return Y

    def depth_regressor(self, q, dx) -> np.ndarray:
        """Y_z(q, dx) (2, 2n + 1) of Eq. 99: Z(q) dx = Y_z theta_z."""
        return np.outer(dx, _yz(np.ascontiguousarray(q, dtype=float)))

    def back_project(self, pixel) -> np.ndarray:
        """The joint angles (elbow up) that put the tip at ``pixel``: the ray meets
        the plane z_w = 0, then the arm's inverse kinematics."""
        if not self.has("back_project"):
            raise InputError("initial.x0: this arm has no closed-form inverse kinematics; give q0")
        c = self.camera
        d_cam = np.array([(pixel[0] - c.u0) / c.f, (pixel[1] - c.v0) / c.f, 1.0])
        C = -c.R.T @ c.t
        d = c.R.T @ d_cam
        s = -C[2] / d[2]
        p = C + s * d
        return self.arm.inverse_kinematics(p[:2], elbow="up")

    def as_dict(self) -> dict:
        return {"robot": "planar arm + camera", **self.arm.as_dict(), "camera": self.camera.as_dict()}


def visual_sizes(n: int) -> tuple[int, int]:
    """(p_k, p_z) of an n-joint planar arm: 6n and 2n + 1."""
    return 6 * n, 2 * n + 1


@kt.jit(cache=True, inline="always")
def _yz_into(q, out):
    """out <- y_z(q) of Eq. 99 (2n + 1,): Z = y_z^T theta_z."""
    n = q.shape[0]
    sig = 0.0
    for i in range(n):
        sig += q[i]
        out[i] = math.cos(sig)
        out[n + i] = math.sin(sig)
    out[2 * n] = 1.0


@kt.jit(cache=True)
def _yz(q):
    """y_z(q) of Eq. 99 (2n + 1,), a new array (for Python and the monitors)."""
    out = np.empty(2 * q.shape[0] + 1)
    _yz_into(q, out)
    return out


@kt.jit(cache=True, inline="always")
def _w(yz, n, part, i, om, Om):
    """Entry ``part * n + i`` of w(q, v) of the module docstring and its rate with v
    held, from yz = y_z(q) (it holds c_i and s_i), omega_i = v_1 + ... + v_i and
    Omega_i, the same sum of dq: w = [-s_i omega_i, c_i omega_i] (part 0, 1),
    w' = [-c_i Omega_i omega_i, -s_i Omega_i omega_i]."""
    ci, si = yz[i], yz[n + i]
    if part == 0:
        return -si * om, -ci * Om * om
    return ci * om, -si * Om * om


@kt.jit(cache=True, inline="always")
def _yk_into(x, yz, v, Y):
    """Y_k(x, q, v) (2, 6n) of Eq. 100, with yz = y_z(q)."""
    n = v.shape[0]
    for c in range(2 * n):
        Y[0, 2 * n + c] = 0.0
        Y[1, c] = 0.0
    for part in range(2):
        om = 0.0
        for i in range(n):
            om += v[i]
            w, _ = _w(yz, n, part, i, om, 0.0)
            k = part * n + i
            Y[0, k] = w
            Y[1, 2 * n + k] = w
            Y[0, 4 * n + k] = -x[0] * w
            Y[1, 4 * n + k] = -x[1] * w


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
