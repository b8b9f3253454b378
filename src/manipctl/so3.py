"""Rotations, done once (issue 41): SO(3)'s exponential and log maps, unit
quaternions and the orientation errors the pose laws use.

Conventions, written down once:

- A rotation R (3, 3) maps a frame's coordinates to the world's (``p_world = R
  p_frame``), as the chain's forward kinematics and Pinocchio's ``oMf.rotation``.
- A rotation vector w (3,) = theta * axis, theta in [0, pi]; ``exp(w)`` is
  Rodrigues' formula and ``log`` its inverse, ``log(exp(w)) = w`` for |w| < pi.
- A unit quaternion is (w, x, y, z), scalar first (scipy's ``as_quat`` is scalar
  last unless ``scalar_first=True``); q and -q are the same rotation.
  :func:`quat_to_matrix` takes any sign; :func:`matrix_to_quat` returns w >= 0.
- The orientation error of a frame at R against a desired R_d is

      e_R = log(R R_d^T)   (3,) rad, in world coordinates,

  the rotation vector that takes the desired orientation to the current one,
  measured in the world: for a small error it is the world-frame angle by which R
  is ahead of R_d, so a law feeds back -K e_R as a world-frame moment (the sign of
  p - p_d for the position). It is continuous through every pose but the one
  exactly pi away, where the axis is ambiguous: there |e_R| = pi, and
  :func:`log` picks the axis from the rotation's symmetric part.
- libfranka's ``cartesian_impedance_control`` error is :func:`quat_error`:
  e_o = -R vec(q^-1 (x) q_d), with q_d flipped where q_d . q < 0 (the shorter way
  round). It equals sin(theta / 2) * axis in world coordinates (so 2 e_o ~ e_R near
  zero), and saturates at theta = pi instead of jumping.
- :func:`log_jacobian_inv` is the inverse of the left Jacobian: with R_e = R R_d^T,
  d/dt e_R = J_l^{-1}(e_R) (omega - R_e omega_d) for world-frame angular velocities
  omega of R and omega_d of R_d (:func:`error_rate`).

The maps are compiled helpers (``manipctl.kernel_types.jit``) that Python calls with
float64 arrays; they return new arrays. Each is a thin wrapper of an allocation-free
form that returns scalars or writes into an output (:func:`log3`, :func:`exp_into`,
:func:`quat_of`, :func:`quat_error3`, :func:`rotation_error3`): those are what the pose laws' kernels, compiled
without reference counting, call. One implementation of each map.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel_types as kt

__all__ = ["hat", "exp", "log", "quat_to_matrix", "matrix_to_quat", "quat_multiply", "rotation_error",
           "quat_error", "log_jacobian_inv", "error_rate", "normalized_quat", "rpy_to_matrix", "exp_into",
           "log3", "quat_of", "quat_error3", "rotation_error3"]  # fmt: skip

#: below this angle (rad) the maps use their series (the exact forms lose digits)
SMALL = 1e-4
#: the allocation-free forms: no reference counting, callable from the law kernels
_FREE = {"cache": True, "_nrt": False}


@kt.jit(cache=True)
def hat(w):
    """The skew matrix [w]x (3, 3) of w (3,): hat(w) v = w x v."""
    out = np.zeros((3, 3))
    out[0, 1], out[0, 2] = -w[2], w[1]
    out[1, 0], out[1, 2] = w[2], -w[0]
    out[2, 0], out[2, 1] = -w[1], w[0]
    return out


@kt.jit(**_FREE)
def exp_into(w0, w1, w2, R):
    """R (3, 3) = exp([w]x) for w = (w0, w1, w2), written into R: Rodrigues' formula
    (a series below SMALL rad)."""
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    t = math.sqrt(t2)
    if t < SMALL:
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
    else:
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    # I + a K + b K^2 with K = [w]x and K^2 = w w^T - t2 I
    R[0, 0] = 1.0 + b * (w0 * w0 - t2)
    R[1, 1] = 1.0 + b * (w1 * w1 - t2)
    R[2, 2] = 1.0 + b * (w2 * w2 - t2)
    R[0, 1] = -a * w2 + b * w0 * w1
    R[1, 0] = a * w2 + b * w0 * w1
    R[0, 2] = a * w1 + b * w0 * w2
    R[2, 0] = -a * w1 + b * w0 * w2
    R[1, 2] = -a * w0 + b * w1 * w2
    R[2, 1] = a * w0 + b * w1 * w2


@kt.jit(cache=True)
def exp(w):
    """R (3, 3) = exp([w]x), Rodrigues' formula (a series below SMALL rad)."""
    R = np.empty((3, 3))
    exp_into(w[0], w[1], w[2], R)
    return R


@kt.jit(cache=True)
def log(R):
    """w (3,) with exp(w) = R, |w| in [0, pi] (module docstring): robust near 0 (a
    series) and near pi (the axis from the symmetric part, its sign from the skew
    part)."""
    out = np.empty(3)
    out[0], out[1], out[2] = log3(R)
    return out


@kt.jit(**_FREE)
def log3(R):
    """:func:`log` of R (3, 3) as three scalars (allocation-free)."""
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = min(max(c, -1.0), 1.0)
    s0, s1, s2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]  # 2 sin(t) axis
    s = 0.5 * math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)  # sin(t), right to the matrix's digits
    t = math.atan2(s, c)  # not acos(c): near pi it loses half the digits
    if c > 0.0:  # t < pi/2: the axis from the skew part, accurate there
        f = 0.5 * (1.0 + t * t / 6.0) if t < SMALL else 0.5 * t / s
        return f * s0, f * s1, f * s2
    # t >= pi/2: the axis from the symmetric part,
    # R + R^T = 2 cos(t) I + 2 (1 - cos t) a a^T: the largest |a_k| from the diagonal
    # (at least 1/sqrt(3): no digits lost), the others from row k, the sign from the
    # skew part R - R^T = 2 sin(t) [a]x
    d = 2.0 * (1.0 - c)
    k = 0
    if R[1, 1] > R[k, k]:
        k = 1
    if R[2, 2] > R[k, k]:
        k = 2
    ak = math.sqrt(max((R[k, k] - c) / (1.0 - c), 0.0))
    a0 = (R[k, 0] + R[0, k]) / (d * ak)
    a1 = (R[k, 1] + R[1, k]) / (d * ak)
    a2 = (R[k, 2] + R[2, k]) / (d * ak)
    if k == 0:
        a0 = ak
    elif k == 1:
        a1 = ak
    else:
        a2 = ak
    sk = s0 if k == 0 else (s1 if k == 1 else s2)
    if sk < 0.0:
        a0, a1, a2 = -a0, -a1, -a2
    norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    return t * a0 / norm, t * a1 / norm, t * a2 / norm


@kt.jit(cache=True)
def quat_to_matrix(q):
    """R (3, 3) of the quaternion q = (w, x, y, z) (normalized here; either sign)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R


@kt.jit(cache=True)
def matrix_to_quat(R):
    """The unit quaternion (w, x, y, z) of R, w >= 0 (Shepperd's method: from the
    largest of w, x, y, z, so no digits are lost anywhere)."""
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = quat_of(R)
    return q


@kt.jit(**_FREE)
def quat_of(R):
    """:func:`matrix_to_quat` of R as four scalars (w, x, y, z), w >= 0 (allocation-free)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr >= R[0, 0] and tr >= R[1, 1] and tr >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + tr)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return w / n, x / n, y / n, z / n


@kt.jit(cache=True)
def quat_multiply(a, b):
    """The Hamilton product a (x) b of quaternions (w, x, y, z): R(a b) = R(a) R(b)."""
    out = np.empty(4)
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return out


@kt.jit(cache=True)
def rotation_error(R, Rd):
    """e_R (3,) rad = log(R R_d^T): the world-frame rotation vector from R_d to R
    (module docstring)."""
    out = np.empty(3)
    out[0], out[1], out[2] = rotation_error3(R, Rd, np.empty((3, 3)))
    return out


@kt.jit(**_FREE)
def rotation_error3(R, Rd, W):
    """:func:`rotation_error` as three scalars (allocation-free), with R R_d^T into the
    scratch W (3, 3), which may be Rd itself."""
    r00 = R[0, 0] * Rd[0, 0] + R[0, 1] * Rd[0, 1] + R[0, 2] * Rd[0, 2]
    r01 = R[0, 0] * Rd[1, 0] + R[0, 1] * Rd[1, 1] + R[0, 2] * Rd[1, 2]
    r02 = R[0, 0] * Rd[2, 0] + R[0, 1] * Rd[2, 1] + R[0, 2] * Rd[2, 2]
    r10 = R[1, 0] * Rd[0, 0] + R[1, 1] * Rd[0, 1] + R[1, 2] * Rd[0, 2]
    r11 = R[1, 0] * Rd[1, 0] + R[1, 1] * Rd[1, 1] + R[1, 2] * Rd[1, 2]
    r12 = R[1, 0] * Rd[2, 0] + R[1, 1] * Rd[2, 1] + R[1, 2] * Rd[2, 2]
    r20 = R[2, 0] * Rd[0, 0] + R[2, 1] * Rd[0, 1] + R[2, 2] * Rd[0, 2]
    r21 = R[2, 0] * Rd[1, 0] + R[2, 1] * Rd[1, 1] + R[2, 2] * Rd[1, 2]
    r22 = R[2, 0] * Rd[2, 0] + R[2, 1] * Rd[2, 1] + R[2, 2] * Rd[2, 2]
    W[0, 0], W[0, 1], W[0, 2] = r00, r01, r02
    W[1, 0], W[1, 1], W[1, 2] = r10, r11, r12
    W[2, 0], W[2, 1], W[2, 2] = r20, r21, r22
    return log3(W)


@kt.jit(cache=True)
def quat_error(R, Rd):
    """libfranka's e_o (3,) = -R vec(q^-1 (x) q_d), q_d flipped where q_d . q < 0:
    sin(theta / 2) times the axis from R_d to R, in world coordinates."""
    out = np.empty(3)
    out[0], out[1], out[2], _ = quat_error3(R, Rd)
    return out


@kt.jit(**_FREE)
def quat_error3(R, Rd):
    """:func:`quat_error` as three scalars (allocation-free), and eta >= 0, the
    scalar part of q^-1 (x) q_d after the flip (cos(theta / 2)): (e0, e1, e2, eta)."""
    w, x, y, z = quat_of(R)
    a, b, c, d = quat_of(Rd)
    if w * a + x * b + y * c + z * d < 0.0:
        a, b, c, d = -a, -b, -c, -d
    # q^-1 (x) q_d with q^-1 = (w, -x, -y, -z)
    eta = w * a + x * b + y * c + z * d
    v0 = w * b - x * a - y * d + z * c
    v1 = w * c + x * d - y * a - z * b
    v2 = w * d - x * c + y * b - z * a
    return (-(R[0, 0] * v0 + R[0, 1] * v1 + R[0, 2] * v2), -(R[1, 0] * v0 + R[1, 1] * v1 + R[1, 2] * v2),
            -(R[2, 0] * v0 + R[2, 1] * v1 + R[2, 2] * v2), eta)  # fmt: skip


@kt.jit(cache=True)
def log_jacobian_inv(w):
    """J_l^{-1}(w) (3, 3), the inverse left Jacobian of SO(3): for R_e = exp(w),
    d/dt w = J_l^{-1}(w) omega_e where dR_e/dt = [omega_e]x R_e (world frame):
    I - [w]x / 2 + (1 / t^2 - (1 + cos t) / (2 t sin t)) [w]x^2 (a series below
    SMALL); singular at t = pi, where the error's axis is ambiguous."""
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    t = math.sqrt(t2)
    if t < SMALL:
        c = 1.0 / 12.0 + t2 / 720.0
    else:
        c = 1.0 / t2 - (1.0 + math.cos(t)) / (2.0 * t * math.sin(t))
    K = hat(w)
    return np.eye(3) - 0.5 * K + c * (K @ K)


@kt.jit(cache=True)
def error_rate(R, Rd, omega, omega_d):
    """d/dt e_R (3,) for e_R = log(R R_d^T), with dR/dt = [omega]x R and dR_d/dt =
    [omega_d]x R_d (world-frame angular velocities): R_e = R R_d^T moves as
    dR_e/dt = [omega - R_e omega_d]x R_e, so d/dt e_R = J_l^{-1}(e_R) (omega - R_e
    omega_d)."""
    Re = R @ Rd.T
    return log_jacobian_inv(log(Re)) @ (omega - Re @ omega_d)


def normalized_quat(field: str, q) -> np.ndarray:
    """q (4,) (w, x, y, z) as a unit quaternion: finite and nonzero, and unit within
    1e-6 (then normalized); else an InputError naming ``field``."""
    from .errors import InputError

    try:
        a = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{field}: expected a quaternion (w, x, y, z) of 4 numbers, got {q!r}") from None
    if a.shape != (4,):
        raise InputError(f"{field}: expected a quaternion (w, x, y, z) of 4 numbers, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{field}: expected a finite quaternion (w, x, y, z), got {a.tolist()}")
    norm = float(np.linalg.norm(a))
    if norm == 0.0:
        raise InputError(f"{field}: expected a unit quaternion (w, x, y, z), got zero")
    if abs(norm - 1.0) > 1e-6:
        raise InputError(f"{field}: expected a unit quaternion (w, x, y, z) (norm 1 within 1e-6), got norm "
                         f"{norm:.9g}")  # fmt: skip
    return a / norm


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R (3, 3) of roll, pitch, yaw (rad) about the fixed world axes x, then y, then
    z: R = Rz(yaw) Ry(pitch) Rx(roll), the URDF's convention (scipy's
    ``Rotation.from_euler("xyz", [roll, pitch, yaw])``)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))  # fmt: skip
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])  # fmt: skip
