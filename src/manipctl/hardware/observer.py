"""Collision detection by a momentum observer (De Luca, Albu-Schaeffer, Haddadin and
Hirzinger 2003; De Luca and Mattone 2005).

With the generalized momentum p = M(q) dq, Eq. 3 gives

    dp/dt = u + tau_ext - beta(q, dq),   beta = g(q) + D dq + tau_f(dq) - C(q, dq)^T dq

(since dM/dt = C + C^T, the skew-symmetry of Eq. 6). The observer's output

    r(t) = K_O (p(t) - p(0) - int_0^t (u - beta + r) ds)

then obeys dr/dt = K_O (tau_ext - r): each joint's r is the external torque through a
first-order low-pass of bandwidth K_O (1/s), from q, dq and the applied torque only
(no acceleration). It is discretized at the control period h with the applied torque
held over it: I_k = I_{k-1} + h (u_{k-1} - beta_{k-1} + r_{k-1}).

beta is computed from the model's own kernels as bias(q, dq) - (C + C^T) dq, so the
observer includes whatever the model has: damping, rotor inertia, dry friction.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError


class MomentumObserver:
    """The external-torque estimate r (n,) N m of a robot model (module docstring).

    Parameters
    ----------
    robot : a manipctl robot (its inertia, coriolis and bias), the arm's model.
    gain : K_O, 1/s (a number or (n,)): the estimate's bandwidth; the default 100
        reaches 1 - 1/e of a step in 10 ms.
    period : h, s, the control period.
    threshold : None, or N m (a number or (n,)): :meth:`detected` names the first
        joint whose |r| exceeds it.
    """

    def __init__(self, robot, gain=100.0, period: float = 1e-3, threshold=None):
        n = robot.n
        k = _per_joint("observer.gain", gain, n, "positive numbers (1/s)")
        if not np.all(np.isfinite(k) & (k > 0)):
            raise InputError(f"observer.gain: expected positive numbers (1/s), got {gain!r}")
        if not (math.isfinite(period) and period > 0):
            raise InputError(f"observer.period: expected a positive number of seconds, got {period!r}")
        if threshold is not None:
            threshold = _per_joint("collision_threshold", threshold, n, "positive torques (N m)")
            if not np.all(threshold > 0):
                raise InputError(
                    f"collision_threshold: expected positive torques (N m), got {threshold!r}"
                )
        self.robot, self.n, self.gain, self.h, self.threshold = robot, n, k, float(period), threshold
        self.r = np.zeros(n)
        self._p0 = np.zeros(n)
        self._integral = np.zeros(n)
        self._beta = np.zeros(n)
        self._u = np.zeros(n)

    def beta(self, q, dq) -> np.ndarray:
        """beta(q, dq) (n,) N m = g + D dq + tau_f - C^T dq."""
        C = self.robot.coriolis(q, dq)
        return self.robot.bias(q, dq) - (C + C.T) @ dq

    def reset(self, q, dq) -> None:
        """Start at (q, dq) with r = 0."""
        q, dq = np.asarray(q, float), np.asarray(dq, float)
        self._p0 = self.robot.inertia(q) @ dq
        self._integral[:] = 0.0
        self.r[:] = 0.0
        self._beta = self.beta(q, dq)
        self._u[:] = 0.0

    def applied(self, q, dq, u) -> None:
        """The torque u (n,) N m applied from (q, dq) over the next period."""
        self._u[:] = u
        self._beta = self.beta(q, dq)

    def update(self, q, dq) -> np.ndarray:
        """r (n,) N m at the new sample (q, dq), one period after :meth:`applied`."""
        self._integral += self.h * (self._u - self._beta + self.r)
        p = self.robot.inertia(np.asarray(q, float)) @ np.asarray(dq, float)
        self.r[:] = self.gain * (p - self._p0 - self._integral)
        return self.r

    def detected(self) -> int | None:
        """The first joint (0-based) whose |r| exceeds the threshold, or None."""
        if self.threshold is None:
            return None
        over = np.flatnonzero(np.abs(self.r) > self.threshold)
        return int(over[0]) if over.size else None


def _per_joint(name: str, value, n: int, what: str) -> np.ndarray:
    """``value`` (a number or (n,)) as (n,) floats, or an InputError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
        return np.broadcast_to(arr, (n,)).copy()
    except (TypeError, ValueError):
        shape = getattr(np.asarray(value, dtype=object), "shape", ())
        raise InputError(f"{name}: expected {what}, one number or {n} (one a joint), got "
                         f"shape {shape}") from None  # fmt: skip


def wrench_estimate(robot, Q, TAU, lam: float = 0.01) -> np.ndarray:
    """(N, 6) [F (N), M (N m)]: the external wrench at the tip frame's origin (world)
    that the observer's torque TAU (N, n) means at the poses Q (N, n): the damped
    least-squares solution of J(q)^T w = tau, w = (J J^T + lam^2 I)^-1 J tau (J the
    6 x n frame Jacobian, world-aligned), so that a direction in which J loses rank
    (a singular pose) gets no wrench rather than a huge one."""
    Q, TAU = np.atleast_2d(Q), np.atleast_2d(TAU)
    out = np.empty((Q.shape[0], 6))
    eye = lam * lam * np.eye(6)
    for i, (q, tau) in enumerate(zip(Q, TAU, strict=True)):
        J = robot.frame_jacobian(q)
        out[i] = np.linalg.solve(J @ J.T + eye, J @ tau) if np.all(np.isfinite(tau)) else np.nan
    return out
