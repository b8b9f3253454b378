"""Pose references (issue 41, part 3): a set point, a move between poses, circles
and figure-8s with a changing orientation, and a file of timed poses.

Each gives, at time t (s), world-frame quantities that are consistent with one
another (the tests differentiate them numerically):

    p (3,) m, v (3,) m/s, a (3,) m/s^2      the frame origin's position and rates
    R (3, 3), w (3,) rad/s, alpha (3,) rad/s^2   its rotation, with dR/dt = [w]x R

Orientation moves are geodesics of SO(3) (slerp: R = exp(s e) R0 with e = log(R1
R0^T), the world-frame rotation vector, :mod:`manipctl.so3`), so w = ds/dt e and
alpha = d2s/dt2 e. Positions move along minimum-jerk profiles s(tau) = 10 tau^3 -
15 tau^4 + 6 tau^5 (zero velocity and acceleration at both ends).

An orientation is given (:func:`orientation`) as one of ``{"quat": [w, x, y, z]}``
(scalar first, unit within 1e-6), ``{"rotvec": [x, y, z]}`` (rad, world-frame
rotation vector) or ``{"rpy_deg": [roll, pitch, yaw]}`` (degrees, about the fixed
x, then y, then z axes: the URDF's convention), or directly as a (3, 3) rotation.

These are the NumPy statement of the references; the pose laws' compiled kernels
are to come (issue 41).
"""

from __future__ import annotations

import math

import numpy as np

from . import so3
from .errors import InputError

__all__ = ["PoseSample", "PoseSetpoint", "PoseMove", "PoseLissajous", "TimedPoses", "orientation",
           "min_jerk"]  # fmt: skip


class PoseSample(tuple):
    """(p, v, a, R, w, alpha) at one time (module docstring)."""

    __slots__ = ()

    def __new__(cls, p, v, a, R, w, alpha):
        return super().__new__(cls, (p, v, a, R, w, alpha))

    p = property(lambda self: self[0])
    v = property(lambda self: self[1])
    a = property(lambda self: self[2])
    R = property(lambda self: self[3])
    w = property(lambda self: self[4])
    alpha = property(lambda self: self[5])


def min_jerk(t: float, T: float) -> tuple[float, float, float]:
    """s, ds/dt, d2s/dt2 of the minimum-jerk profile from 0 to 1 over [0, T] (held
    at 0 before and 1 after)."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= T:
        return 1.0, 0.0, 0.0
    x = t / T
    return (10 * x**3 - 15 * x**4 + 6 * x**5, (30 * x**2 - 60 * x**3 + 30 * x**4) / T,
            (60 * x - 180 * x**2 + 120 * x**3) / T**2)  # fmt: skip


def _vector3(field: str, value) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{field}: expected 3 numbers, got {value!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{field}: expected 3 finite numbers, got {a.tolist() if a.size < 10 else a.shape}")
    return a


def orientation(field: str, value) -> np.ndarray:
    """R (3, 3) from ``{"quat": ...}``, ``{"rotvec": ...}``, ``{"rpy_deg": ...}`` or a
    (3, 3) rotation (module docstring); an InputError naming ``field`` otherwise."""
    if isinstance(value, dict):
        if len(value) != 1:
            raise InputError(f"{field}: expected one of quat, rotvec or rpy_deg, got {sorted(value)}")
        (kind, v), = value.items()
        if kind == "quat":
            return so3.quat_to_matrix(so3.normalized_quat(f"{field}.quat", v))
        if kind == "rotvec":
            w = _vector3(f"{field}.rotvec", v)
            return so3.exp(w)
        if kind == "rpy_deg":
            r, p, y = np.radians(_vector3(f"{field}.rpy_deg", v))
            return so3.rpy_to_matrix(r, p, y)
        raise InputError(f"{field}: expected one of quat, rotvec or rpy_deg, got {kind!r}")
    try:
        R = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        R = None
    if R is None or R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError(f"{field}: expected {{quat = [w, x, y, z]}}, {{rotvec = [x, y, z]}}, "
                         f"{{rpy_deg = [r, p, y]}} or a 3 x 3 rotation")  # fmt: skip
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise InputError(f"{field}: expected a rotation (R R^T = I within 1e-9, det R = 1)")
    return R


class PoseSetpoint:
    """A fixed pose (p, R): every rate zero."""

    def __init__(self, p, R):
        self.p, self.R = _vector3("reference.position", p), orientation("reference.orientation", R)

    def at(self, t: float) -> PoseSample:
        z = np.zeros(3)
        return PoseSample(self.p.copy(), z, z.copy(), self.R.copy(), z.copy(), z.copy())


class PoseMove:
    """From (p0, R0) at t0 to (p1, R1) at t0 + T (s): minimum jerk in position, the
    geodesic (slerp) in orientation on the same profile; held outside [t0, t0 + T].
    A move of exactly pi in orientation is refused (its geodesic is not unique)."""

    def __init__(self, p0, R0, p1, R1, T: float, t0: float = 0.0):
        if not (math.isfinite(T) and T > 0):
            raise InputError(f"reference.duration: expected a positive number of seconds, got {T!r}")
        self.p0, self.p1 = _vector3("reference.start.position", p0), _vector3("reference.end.position", p1)
        self.R0 = orientation("reference.start.orientation", R0)
        R1 = orientation("reference.end.orientation", R1)
        self.e = so3.log(R1 @ self.R0.T)  # the world-frame rotation vector from R0 to R1
        if np.linalg.norm(self.e) > math.pi - 1e-9:
            raise InputError("reference.end.orientation: exactly pi from the start: the geodesic is not unique; "
                             "add a waypoint")  # fmt: skip
        self.T, self.t0 = float(T), float(t0)

    def at(self, t: float) -> PoseSample:
        s, ds, dds = min_jerk(t - self.t0, self.T)
        d = self.p1 - self.p0
        return PoseSample(self.p0 + s * d, ds * d, dds * d, so3.exp(s * self.e) @ self.R0, ds * self.e,
                          dds * self.e)  # fmt: skip


class PoseLissajous:
    """A closed path about a centre pose (p_c, R_c): p = p_c + A sin(W t) e1 + B
    sin(k W t + phase) e2 in the plane of the unit vectors e1, e2 (a figure-8 with
    k = 2, phase 0; a circle with k = 1, phase pi/2 and A = B), the orientation R =
    exp(theta(t) u) R_c with theta = theta_max sin(W t) about the fixed unit axis u.
    W in rad/s."""

    def __init__(self, p_c, R_c, A: float, B: float, W: float, k: int = 2, phase: float = 0.0,
                 e1=(1.0, 0.0, 0.0), e2=(0.0, 1.0, 0.0), theta_max: float = 0.0, axis=(0.0, 0.0, 1.0)):  # fmt: skip
        self.pc = _vector3("reference.center.position", p_c)
        self.Rc = orientation("reference.center.orientation", R_c)
        self.e1, self.e2 = (_vector3(f"reference.{n}", e) for n, e in (("e1", e1), ("e2", e2)))
        u = _vector3("reference.axis", axis)
        if np.linalg.norm(u) == 0:
            raise InputError("reference.axis: expected a nonzero vector")
        self.u = u / np.linalg.norm(u)
        self.A, self.B, self.W, self.k, self.phase, self.th = (float(A), float(B), float(W), int(k), float(phase),
                                                               float(theta_max))  # fmt: skip

    def at(self, t: float) -> PoseSample:
        W, k = self.W, self.k
        s1, c1 = math.sin(W * t), math.cos(W * t)
        s2, c2 = math.sin(k * W * t + self.phase), math.cos(k * W * t + self.phase)
        p = self.pc + self.A * s1 * self.e1 + self.B * s2 * self.e2
        v = self.A * W * c1 * self.e1 + self.B * k * W * c2 * self.e2
        a = -self.A * W * W * s1 * self.e1 - self.B * (k * W) ** 2 * s2 * self.e2
        th, dth, ddth = self.th * s1, self.th * W * c1, -self.th * W * W * s1
        return PoseSample(p, v, a, so3.exp(th * self.u) @ self.Rc, dth * self.u, ddth * self.u)


class TimedPoses:
    """A file of timed poses: ``times`` (N,) s increasing, ``positions`` (N, 3) m and
    ``orientations`` (N of any form :func:`orientation` takes); between two poses a
    :class:`PoseMove` (so the arm comes to rest at each), held before the first and
    after the last."""

    def __init__(self, times, positions, orientations):
        t = np.asarray(times, dtype=float)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
            raise InputError("reference.times: expected at least 2 increasing finite times (s)")
        P = np.asarray(positions, dtype=float)
        if P.shape != (t.size, 3):
            raise InputError(f"reference.positions: expected shape ({t.size}, 3), got {P.shape}")
        if len(orientations) != t.size:
            raise InputError(f"reference.orientations: expected {t.size}, got {len(orientations)}")
        Rs = [orientation(f"reference.orientations[{i}]", o) for i, o in enumerate(orientations)]
        self.times = t
        self.moves = [PoseMove(P[i], Rs[i], P[i + 1], Rs[i + 1], t[i + 1] - t[i], t[i]) for i in range(t.size - 1)]

    def at(self, t: float) -> PoseSample:
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.moves) - 1))
        return self.moves[i].at(t)
