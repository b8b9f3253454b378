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

These classes are the NumPy statement of the references. :class:`PoseReference`
is what a run takes: any of them as one compiled kernel, :func:`pose_reference`,
whose output ``[pos_d, vel_d, acc_d]`` has k = 6 coordinates in each block::

    pos_d = [p (3) m, r (3) rad]        r = log(R), the world-frame rotation vector
    vel_d = [v (3) m/s, w (3) rad/s]    w the angular velocity, not dr/dt
    acc_d = [a (3) m/s^2, alpha (3) rad/s^2]

(a law rebuilds R = exp(r); |r| = pi, where r's sign is free, is the same R either
way).
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from .. import so3
from ..errors import InputError
from . import Reference

__all__ = ["PoseSample", "PoseSetpoint", "PoseMove", "PoseLissajous", "TimedPoses", "orientation",
           "min_jerk", "PoseReference", "pose_reference", "POSE_K"]  # fmt: skip

#: the coordinates of one block of a pose reference (module docstring)
POSE_K = 6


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


def cruise(t: float, T: float, ramp: float) -> tuple[float, float, float]:
    """s, ds/dt, d2s/dt2 from 0 to 1 over [0, T] at a constant speed V = 1 / (T - ramp)
    between a speed-up over [0, ramp] and a slow-down over [T - ramp, T], each along
    the smoothstep V (3 x^2 - 2 x^3) (x = t / ramp: the acceleration starts and ends at
    0); ramp = 0 is :func:`min_jerk`."""
    if ramp <= 0.0:
        return min_jerk(t, T)
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= T:
        return 1.0, 0.0, 0.0
    V = 1.0 / (T - ramp)
    if t < ramp:
        x = t / ramp
        return V * ramp * x**3 * (1.0 - 0.5 * x), V * x * x * (3.0 - 2.0 * x), V / ramp * 6.0 * x * (1.0 - x)
    if t > T - ramp:
        x = (T - t) / ramp
        return 1.0 - V * ramp * x**3 * (1.0 - 0.5 * x), V * x * x * (3.0 - 2.0 * x), -V / ramp * 6.0 * x * (1.0 - x)
    return V * (0.5 * ramp + (t - ramp)), V, 0.0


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
    With ``ramp`` (s, at most T / 2) the profile is :func:`cruise`: a constant speed
    between a smooth speed-up and slow-down of that length (a wipe at a given speed).
    A move of exactly pi in orientation is refused (its geodesic is not unique)."""

    def __init__(self, p0, R0, p1, R1, T: float, t0: float = 0.0, ramp: float = 0.0):
        if not (math.isfinite(T) and T > 0):
            raise InputError(f"reference.duration: expected a positive number of seconds, got {T!r}")
        if not (math.isfinite(ramp) and 0 <= ramp <= 0.5 * T):
            raise InputError(f"reference.ramp: expected a number of seconds from 0 to half the duration "
                             f"({0.5 * T:g} s), got {ramp!r}")  # fmt: skip
        self.ramp = float(ramp)
        self.p0, self.p1 = _vector3("reference.start.position", p0), _vector3("reference.end.position", p1)
        self.R0 = orientation("reference.start.orientation", R0)
        R1 = orientation("reference.end.orientation", R1)
        self.e = so3.log(R1 @ self.R0.T)  # the world-frame rotation vector from R0 to R1
        if np.linalg.norm(self.e) > math.pi - 1e-9:
            raise InputError("reference.end.orientation: exactly pi from the start: the geodesic is not unique; "
                             "add a waypoint")  # fmt: skip
        self.T, self.t0 = float(T), float(t0)

    def at(self, t: float) -> PoseSample:
        s, ds, dds = cruise(t - self.t0, self.T, self.ramp)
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


# --- compiled ------------------------------------------------------------------------
#: rp = [kind, t_shift, ...]: kind MOVES, then [n, (t0, T, p0 (3), d (3), e (3), q0 (4)) * n];
#: kind LISSAJOUS, then [p_c (3), q_c (4), e1 (3), e2 (3), u (3), A, B, W, k, phase, theta_max]
MOVES, LISSAJOUS = 0, 1
SEGMENT = 16


@kt.jit(cache=True, inline="always", _nrt=False)
def _rotvec_of(w, x, y, z, out, o):
    """out[o : o + 3] = the rotation vector of the unit quaternion (w, x, y, z)."""
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    f = 2.0 / w if s < 1e-12 else 2.0 * math.atan2(s, w) / s
    out[o], out[o + 1], out[o + 2] = f * x, f * y, f * z


@kt.jit(cache=True, inline="always", _nrt=False)
def _turned(th, u0, u1, u2, a, b, c, d):
    """exp(th u) (x) (a, b, c, d): the quaternion turned by th (rad) about the unit u, in the world."""
    h = 0.5 * th
    w, sn = math.cos(h), math.sin(h)
    x, y, z = sn * u0, sn * u1, sn * u2
    return (w * a - x * b - y * c - z * d, w * b + x * a + y * d - z * c,
            w * c - x * d + y * a + z * b, w * d + x * c - y * b + z * a)  # fmt: skip


@kt.kernel(kt.REFERENCE_SIG, cache=True, error_model="numpy", _nrt=False)
def pose_reference(t, rp, out):
    """The pose reference's ``[p, r | v, w | a, alpha]`` (18,) at t (module docstring)."""
    t = t + rp[1]
    if int(rp[0]) == MOVES:
        n = int(rp[2])
        o = 3
        for j in range(1, n):  # the last segment that has started (the first before any)
            if t >= rp[3 + SEGMENT * j]:
                o = 3 + SEGMENT * j
        T = rp[o + 1]
        ramp = rp[o + 15]
        tau = t - rp[o]
        x = tau / T
        if x <= 0.0:
            sv, ds, dds = 0.0, 0.0, 0.0
        elif x >= 1.0:
            sv, ds, dds = 1.0, 0.0, 0.0
        elif ramp > 0.0:  # cruise(): constant speed between two smoothstep ramps
            V = 1.0 / (T - ramp)
            if tau < ramp:
                y = tau / ramp
                sv = V * ramp * y * y * y * (1.0 - 0.5 * y)
                ds, dds = V * y * y * (3.0 - 2.0 * y), V / ramp * 6.0 * y * (1.0 - y)
            elif tau > T - ramp:
                y = (T - tau) / ramp
                sv = 1.0 - V * ramp * y * y * y * (1.0 - 0.5 * y)
                ds, dds = V * y * y * (3.0 - 2.0 * y), -V / ramp * 6.0 * y * (1.0 - y)
            else:
                sv, ds, dds = V * (0.5 * ramp + (tau - ramp)), V, 0.0
        else:
            sv = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
            ds = 30.0 * x * x * (1.0 - x) * (1.0 - x) / T
            dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (T * T)
        e0, e1, e2 = rp[o + 8], rp[o + 9], rp[o + 10]
        th = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        for i in range(3):
            out[i] = rp[o + 2 + i] + sv * rp[o + 5 + i]
            out[6 + i] = ds * rp[o + 5 + i]
            out[12 + i] = dds * rp[o + 5 + i]
            out[9 + i] = ds * rp[o + 8 + i]
            out[15 + i] = dds * rp[o + 8 + i]
        u0, u1, u2 = (e0 / th, e1 / th, e2 / th) if th > 0.0 else (0.0, 0.0, 1.0)
        w, x, y, z = _turned(sv * th, u0, u1, u2, rp[o + 11], rp[o + 12], rp[o + 13], rp[o + 14])
        _rotvec_of(w, x, y, z, out, 3)
        return
    W, k, ph, thm = rp[20], rp[21], rp[22], rp[23]
    s1, c1 = math.sin(W * t), math.cos(W * t)
    s2, c2 = math.sin(k * W * t + ph), math.cos(k * W * t + ph)
    A, B = rp[18], rp[19]
    for i in range(3):
        e1, e2, u = rp[9 + i], rp[12 + i], rp[15 + i]
        out[i] = rp[2 + i] + A * s1 * e1 + B * s2 * e2
        out[6 + i] = A * W * c1 * e1 + B * k * W * c2 * e2
        out[12 + i] = -A * W * W * s1 * e1 - B * (k * W) ** 2 * s2 * e2
        out[9 + i] = thm * W * c1 * u
        out[15 + i] = -thm * W * W * s1 * u
    w, x, y, z = _turned(thm * s1, rp[15], rp[16], rp[17], rp[5], rp[6], rp[7], rp[8])
    _rotvec_of(w, x, y, z, out, 3)


def _segment(move: PoseMove) -> list:
    return [move.t0, move.T, *move.p0, *(move.p1 - move.p0), *move.e, *so3.matrix_to_quat(move.R0), move.ramp]


class PoseReference(Reference):
    """A pose reference as a run takes it (``space = "pose"``, k = 6): one of the
    NumPy references above compiled into :func:`pose_reference` (module docstring).

    Parameters
    ----------
    source : PoseSetpoint, PoseMove, PoseLissajous or TimedPoses
    label : str, how results name it
    """

    kernel = staticmethod(pose_reference)

    def __init__(self, source, label: str = ""):
        if isinstance(source, PoseSetpoint):  # a move of nothing
            params = [MOVES, 0.0, 1, 0.0, 1.0, *source.p, *np.zeros(6), *so3.matrix_to_quat(source.R), 0.0]
        elif isinstance(source, PoseMove):
            params = [MOVES, 0.0, 1, *_segment(source)]
        elif isinstance(source, TimedPoses):
            params = [MOVES, 0.0, len(source.moves), *(v for m in source.moves for v in _segment(m))]
        elif isinstance(source, PoseLissajous):
            L = source
            params = [LISSAJOUS, 0.0, *L.pc, *so3.matrix_to_quat(L.Rc), *L.e1, *L.e2, *L.u, L.A, L.B, L.W, L.k,
                      L.phase, L.th]  # fmt: skip
        else:
            raise InputError(f"reference: expected a PoseSetpoint, PoseMove, PoseLissajous or TimedPoses, got "
                             f"{type(source).__name__}")  # fmt: skip
        self.params = np.ascontiguousarray(params, dtype=float)
        if not np.all(np.isfinite(self.params)):
            raise InputError("reference: expected finite numbers")
        self.source = source
        self.k = POSE_K
        self.space = "pose"
        self.label = label or type(source).__name__
        self.is_setpoint = isinstance(source, PoseSetpoint)

    @property
    def blend(self):
        """None: a pose reference is never blended (a run on an arm moves to its start first)."""
        return None

    def blended(self, start, duration: float):
        raise InputError("reference: a pose reference is not blended in; the arm moves to its first pose")

    def shifted(self, t0: float) -> PoseReference:
        """The same reference with its clock started at ``t0``: r'(t) = r(t + t0)."""
        ref = PoseReference.__new__(PoseReference)
        ref.__dict__.update(self.__dict__)
        ref.params = self.params.copy()
        ref.params[1] += float(t0)
        return ref

    def waypoints(self) -> np.ndarray:
        """(N, 3) m: positions whose convex hull holds the whole path (a move's two
        ends; a Lissajous path sampled finely over its period, which its convex hull
        holds to within A W^2 dt^2 / 8)."""
        src = self.source
        if isinstance(src, PoseSetpoint):
            return src.p[None, :].copy()
        if isinstance(src, PoseMove):
            return np.array([src.p0, src.p1])
        if isinstance(src, TimedPoses):
            return np.array([m.p0 for m in src.moves] + [src.moves[-1].p1])
        period = 2 * math.pi / src.W if src.W != 0 else 1.0
        return np.array([src.at(t).p for t in np.linspace(0.0, period, 721)])

    def at(self, t: float) -> PoseSample:
        """(p, v, a, R, w, alpha) at t (s), from the compiled kernel."""
        r = self(t)
        return PoseSample(r[0:3], r[6:9], r[12:15], so3.exp(r[3:6]), r[9:12], r[15:18])
