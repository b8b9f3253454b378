"""Adaptive laws: adaptive gravity (Eq. 37-38), Slotine-Li (Eq. 39-47, 49) and the
desired-trajectory regressor (Eq. 52-53), each with optional parameter projection
(Remark 6).

The estimate (``phi_hat`` or ``theta_hat``) is the controller's state z and is
integrated with the plant. Each update law is the chapter's, followed by the same
projection helper, so all three laws share one implementation of Remark 6.

Projection
----------
A smooth box projection (Ioannou & Sun 1996, Sec. 4.4 with a boundary layer): for
each parameter i with bounds ``[lower_i, upper_i]`` and layer width
``eps_i = layer * (upper_i - lower_i)``, the raw update tau_i is kept inside the
box and scaled by ``1 - c_i`` when it points outwards, where c_i rises linearly
from 0 at ``upper_i - eps_i`` to 1 at ``upper_i - eps_i / 2`` (and likewise at the
lower bound). The update is Lipschitz (so the adaptive-step integrator does not
chatter) and vanishes before the bound: the exact solution stays within
``eps_i / 2`` of the inside of the box, which leaves a margin of ``eps_i / 2`` for
the integration error, so the computed theta_hat never leaves the box. With a diagonal
L the Lyapunov argument survives: the projection adds
``sum_i c_i tau_i (L^-1)_ii (theta_i - theta_hat_i)`` to dV/dt, which is <= 0
whenever the true theta lies inside ``[lower + eps, upper - eps]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import kernel_types as kt
from .base import Controller, gain_matrix, half_quadratic, kinetic, positive_scalar
from .saturation import Saturation, saturate, saturate_integral

# ---------------------------------------------------------------------------------
# shared compiled pieces


@njit(cache=True, inline="always")
def _project(theta, tau, gains, o, out):
    """out <- tau projected (smooth box, see the module docstring).

    ``gains[o:]`` = [on, lower (p), upper (p), eps (p)]."""
    p = theta.shape[0]
    on = gains[o] > 0.5
    for i in range(p):
        d = tau[i]
        if on:
            lo = gains[o + 1 + i]
            hi = gains[o + 1 + p + i]
            eps = gains[o + 1 + 2 * p + i]
            if d > 0.0:
                c = 2.0 * (theta[i] - (hi - eps)) / eps
            elif d < 0.0:
                c = 2.0 * ((lo + eps) - theta[i]) / eps
            else:
                c = 0.0
            if c >= 1.0:
                d = 0.0
            elif c > 0.0:
                d *= 1.0 - c
        out[i] = d


@njit(cache=True, inline="always")
def _minus_L_times(gains, oL, v, out):
    """out <- -L v with L (p, p) row-major at gains[oL:]."""
    p = v.shape[0]
    for i in range(p):
        acc = 0.0
        for j in range(p):
            acc += gains[oL + i * p + j] * v[j]
        out[i] = -acc


@njit(cache=True, inline="always")
def _same(a, b, k):
    """Whether a[:k] == b[:k] exactly (NaN never matches)."""
    for i in range(k):
        if not (a[i] == b[i]):
            return False
    return True


# ---------------------------------------------------------------------------------
# adaptive gravity, Eq. 37-38
#
# gains = [Kp (n n), Kv (n n), alpha, kind, level, desired, L (p p), Linv (p p),
#          projection (1 + 3 p)]
# work  = [key (n), Z (n p), v (n), w (p), tau (p)]


@njit(kt.LAW_SIG, cache=True, error_model="numpy")
def adaptive_gravity_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 37: u = -Kv dq - Kp q~ + Z(q) phi^; Eq. 38: phi^' = -L Z^T (dq + alpha s(q~)).

    With ``desired`` set, Z is evaluated at q_d (Kelly 1993), cached on q_d."""
    n = q.shape[0]
    p = z.shape[0]
    nn = n * n
    alpha = gains[2 * nn]
    kind = int(gains[2 * nn + 1])
    level = gains[2 * nn + 2]
    desired = gains[2 * nn + 3] > 0.5
    oL = 2 * nn + 4
    oP = oL + 2 * p * p
    Z = work[n : n + n * p].reshape((n, p))
    v = work[n + n * p : 2 * n + n * p]
    w = work[2 * n + n * p : 2 * n + n * p + p]
    tau = work[2 * n + n * p + p : 2 * n + n * p + 2 * p]
    if desired:
        if not _same(ref, work, n):  # Z(q_d) depends on the reference only
            model[kt.GRAVITY_REGRESSOR](ref[:n], mp, Z)
            for i in range(n):
                work[i] = ref[i]
    else:
        model[kt.GRAVITY_REGRESSOR](q, mp, Z)
    for i in range(n):
        acc = 0.0
        for j in range(p):
            acc += Z[i, j] * z[j]  # Z phi^
        for j in range(n):
            acc -= gains[i * n + j] * (q[j] - ref[j]) + gains[nn + i * n + j] * dq[j]
        u[i] = acc  # Eq. 37
        v[i] = dq[i] + alpha * saturate(kind, level, q[i] - ref[i])
    for j in range(p):
        acc = 0.0
        for i in range(n):
            acc += Z[i, j] * v[i]
        w[j] = acc  # Z^T (dq + alpha s(q~))
    _minus_L_times(gains, oL, w, tau)  # Eq. 38
    _project(z, tau, gains, oP, dz)


@njit(kt.LYAPUNOV_SIG, cache=True, error_model="numpy")
def adaptive_gravity_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """V = 1/2 dq^T M dq + 1/2 q~^T Kp q~ + alpha s(q~)^T M dq
         + alpha sum_i (Kv_ii + D_ii) S(q~_i) + 1/2 dphi^T L^-1 dphi,

    S the potential of s (Tomei 1991; derived in docs/adaptive.md). With diagonal
    Kp, Kv, D: dV/dt = -dq^T (D + Kv) dq - alpha s^T Kp q~ + alpha dq^T S'(q~) M dq
    + alpha s^T C^T(q, dq) dq, which is <= 0 for alpha small enough."""
    n = q.shape[0]
    p = z.shape[0]
    nn = n * n
    alpha = gains[2 * nn]
    kind = int(gains[2 * nn + 1])
    level = gains[2 * nn + 2]
    oLinv = 2 * nn + 4 + p * p
    M = np.empty((n, n))
    D = np.empty((n, n))
    plant[kt.INERTIA](q, pp, M)
    plant[kt.DAMPING](q, pp, D)
    v = 0.0
    for i in range(n):
        ei = q[i] - ref[i]
        si = saturate(kind, level, ei)
        v += alpha * (gains[nn + i * n + i] + D[i, i]) * saturate_integral(kind, level, ei)
        for j in range(n):
            ej = q[j] - ref[j]
            v += 0.5 * dq[i] * M[i, j] * dq[j] + 0.5 * ei * gains[i * n + j] * ej
            v += alpha * si * M[i, j] * dq[j]
    return v + half_quadratic(z, truth, gains, oLinv)


# ---------------------------------------------------------------------------------
# Slotine-Li, Eq. 39-47
#
# gains = [Ks (n n), lambda, L (p p), Linv (p p), projection (1 + 3 p)]
# work  = [dq_r (n), ddq_r (n), s (n), w (p), Y (n p)]


@njit(cache=True, inline="always")
def _sliding(q, dq, ref, lam, dq_r, ddq_r, s):
    n = q.shape[0]
    for i in range(n):
        dq_r[i] = ref[n + i] - lam * (q[i] - ref[i])  # Eq. 39
        ddq_r[i] = ref[2 * n + i] - lam * (dq[i] - ref[n + i])  # its derivative
        s[i] = dq[i] - dq_r[i]  # Eq. 40


@njit(kt.LAW_SIG, cache=True, error_model="numpy")
def slotine_li_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 46: u = -Ks s + Y(q, dq, dq_r, ddq_r) theta^; Eq. 47: theta^' = -L Y^T s."""
    n = q.shape[0]
    p = z.shape[0]
    nn = n * n
    lam = gains[nn]
    oL = nn + 1
    oP = oL + 2 * p * p
    dq_r = work[0:n]
    ddq_r = work[n : 2 * n]
    s = work[2 * n : 3 * n]
    w = work[3 * n : 3 * n + p]
    Y = work[3 * n + p : 3 * n + p + n * p].reshape((n, p))
    _sliding(q, dq, ref, lam, dq_r, ddq_r, s)
    model[kt.REGRESSOR](q, dq, dq_r, ddq_r, mp, Y)  # Eq. 45
    for i in range(n):
        acc = 0.0
        for j in range(p):
            acc += Y[i, j] * z[j]
        for j in range(n):
            acc -= gains[i * n + j] * s[j]
        u[i] = acc  # Eq. 46
    for j in range(p):
        acc = 0.0
        for i in range(n):
            acc += Y[i, j] * s[i]
        w[j] = acc  # Y^T s
    _minus_L_times(gains, oL, w, dz)  # Eq. 47 (dz holds the raw update)
    for j in range(p):
        w[j] = dz[j]
    _project(z, w, gains, oP, dz)


@njit(kt.LYAPUNOV_SIG, cache=True, error_model="numpy")
def slotine_li_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """Eq. 49: V = 1/2 s^T M(q) s + 1/2 dtheta^T L^-1 dtheta, with the true M and theta."""
    n = q.shape[0]
    p = z.shape[0]
    nn = n * n
    lam = gains[nn]
    oLinv = nn + 1 + p * p
    s = np.empty(n)
    for i in range(n):
        s[i] = dq[i] - ref[n + i] + lam * (q[i] - ref[i])
    return kinetic(plant, pp, q, s) + half_quadratic(z, truth, gains, oLinv)


# ---------------------------------------------------------------------------------
# desired-trajectory regressor, Eq. 52-53
#
# gains = [Kp (n n), Kv (n n), alpha, kind, level, L (p p), Linv (p p), projection]
# work  = [key (3 n), Y_d (n p), v (n), w (p), tau (p)]


@njit(kt.LAW_SIG, cache=True, error_model="numpy")
def desired_regressor_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 52: u = -Kp q~ - Kv q~' + Y_d(q_d, dq_d, ddq_d) theta^;
    Eq. 53: theta^' = -L Y_d^T (q~' + alpha s(q~)).

    Y_d depends on the reference only: it is cached on (q_d, dq_d, ddq_d) in
    ``work``, so the stages that share a time (and a hardware loop that passes a
    precomputed reference) skip the regressor."""
    n = q.shape[0]
    p = z.shape[0]
    nn = n * n
    alpha = gains[2 * nn]
    kind = int(gains[2 * nn + 1])
    level = gains[2 * nn + 2]
    oL = 2 * nn + 3
    oP = oL + 2 * p * p
    k = 3 * n
    Y = work[k : k + n * p].reshape((n, p))
    v = work[k + n * p : k + n * p + n]
    w = work[k + n * p + n : k + n * p + n + p]
    tau = work[k + n * p + n + p : k + n * p + n + 2 * p]
    if not _same(ref, work, k):
        model[kt.REGRESSOR](ref[:n], ref[n : k - n], ref[n : k - n], ref[k - n : k], mp, Y)
        for i in range(k):
            work[i] = ref[i]
    for i in range(n):
        acc = 0.0
        for j in range(p):
            acc += Y[i, j] * z[j]
        for j in range(n):
            acc -= gains[i * n + j] * (q[j] - ref[j]) + gains[nn + i * n + j] * (dq[j] - ref[n + j])
        u[i] = acc  # Eq. 52
        v[i] = dq[i] - ref[n + i] + alpha * saturate(kind, level, q[i] - ref[i])
    for j in range(p):
        acc = 0.0
        for i in range(n):
            acc += Y[i, j] * v[i]
        w[j] = acc
    _minus_L_times(gains, oL, w, tau)  # Eq. 53
    _project(z, tau, gains, oP, dz)


# ---------------------------------------------------------------------------------
# Python side


@dataclass(frozen=True)
class Projection:
    """Bounds for an estimate: ``lower <= theta_hat <= upper`` (Remark 6).

    ``layer`` is the boundary-layer width as a fraction of each bound's width
    (see the module docstring); the true parameters must lie inside
    ``[lower + eps, upper - eps]`` for the Lyapunov argument.
    """

    lower: np.ndarray
    upper: np.ndarray
    layer: float = 0.01

    @classmethod
    def make(cls, value, p: int, name: str = "projection") -> Projection | None:
        """From None, a Projection, or a mapping with ``lower``, ``upper`` (and ``layer``)."""
        if value is None or isinstance(value, Projection):
            proj = value
        elif isinstance(value, dict):
            extra = set(value) - {"lower", "upper", "layer"}
            if extra:
                raise ValueError(
                    f"{name}.{sorted(extra)[0]}: unknown key; expected lower, upper, layer"
                )
            for k in ("lower", "upper"):
                if k not in value:
                    raise ValueError(f"{name}.{k}: missing bound")
            proj = cls(
                np.asarray(value["lower"], dtype=float),
                np.asarray(value["upper"], dtype=float),
                float(value.get("layer", 0.01)),
            )
        else:
            raise ValueError(f"{name}: expected a table with lower and upper")
        if proj is None:
            return None
        for k in ("lower", "upper"):
            arr = np.asarray(getattr(proj, k), dtype=float).reshape(-1)
            if arr.shape != (p,):
                raise ValueError(f"{name}.{k}: expected {p} numbers, got {arr.size}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}.{k}: expected finite numbers")
        lo = np.asarray(proj.lower, dtype=float).reshape(p)
        hi = np.asarray(proj.upper, dtype=float).reshape(p)
        bad = np.nonzero(lo >= hi)[0]
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"{name}: expected lower < upper, got lower[{i}] = {lo[i]:g} >= upper[{i}] = {hi[i]:g}"
            )
        if not (0.0 < proj.layer < 0.5) or not math.isfinite(proj.layer):
            raise ValueError(f"{name}.layer: expected a fraction in (0, 0.5), got {proj.layer!r}")
        return cls(lo, hi, float(proj.layer))

    @property
    def eps(self) -> np.ndarray:
        return self.layer * (self.upper - self.lower)

    def pack(self) -> np.ndarray:
        return np.concatenate([[1.0], self.lower, self.upper, self.eps])

    def inside(self, theta: np.ndarray) -> np.ndarray:
        """Whether each row of theta (..., p) lies inside the bounds."""
        return np.all((theta >= self.lower) & (theta <= self.upper), axis=-1)

    def active(self, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """Where the projection changed the update: (..., p) booleans, from the
        estimate and its (projected) derivative at recorded samples."""
        up = (theta > self.upper - self.eps) & (dtheta >= 0)
        down = (theta < self.lower + self.eps) & (dtheta <= 0)
        return up | down

    def as_dict(self) -> dict:
        return {"lower": self.lower.tolist(), "upper": self.upper.tolist(), "layer": self.layer}


def _no_projection(p: int) -> np.ndarray:
    return np.concatenate([[0.0], np.zeros(3 * p)])


def _is_diagonal(K: np.ndarray) -> bool:
    return bool(np.all(K == np.diag(np.diag(K))))


@dataclass
class AdaptationBlock:
    """One adapted parameter vector: its gain L (p, p), L^-1, projection, initial
    value z0 and the packed gains ``[L, L^-1, projection]`` the kernels read."""

    L: np.ndarray
    Linv: np.ndarray
    projection: Projection | None
    z0: np.ndarray
    packed: np.ndarray


def adaptation_block(name: str, L, hat0, projection, p: int, L_name: str = "L") -> AdaptationBlock:
    """Validate an adaptation gain, an initial estimate (``name`` + "0") and bounds."""
    Lm = gain_matrix(L_name, L, p)
    Linv = np.linalg.inv(Lm)
    Linv = 0.5 * (Linv + Linv.T)
    name0 = f"{name}0"
    try:
        arr = np.asarray(hat0, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name0}: expected {p} numbers") from None
    if arr.shape != (p,):
        raise ValueError(f"{name0}: expected {p} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name0}: expected finite numbers")
    proj_name = "projection" if name in ("theta_hat", "phi_hat") else f"projection_{name}"
    proj = Projection.make(projection, p, proj_name)
    if proj is not None:
        if not _is_diagonal(Lm):
            raise ValueError(f"{L_name}: the box projection needs a diagonal {L_name}")
        if not proj.inside(arr):
            raise ValueError(f"{name0}: expected a value inside the projection bounds")
    packed = np.concatenate(
        [Lm.ravel(), Linv.ravel(), _no_projection(p) if proj is None else proj.pack()]
    )
    return AdaptationBlock(Lm, Linv, proj, np.ascontiguousarray(arr), packed)


class AdaptiveController(Controller):
    """Shared set-up of the adaptive laws: the adaptation gain L, the estimate's
    initial value and the projection. Subclasses set ``estimate`` (the state's name)
    and ``truth_attr`` (the plant attribute holding the true parameters)."""

    estimate = "theta_hat"
    truth_attr = "dynamic_params"

    def _adaptation(self, L, hat0, projection, p: int) -> np.ndarray:
        if hat0 is None:
            hat0 = getattr(self.model, self.truth_attr)  # the model's own values
        blk = adaptation_block(self.estimate, L, hat0, projection, p)
        self.L, self.Linv, self.projection = blk.L, blk.Linv, blk.projection
        self.state_names = ((self.estimate, p),)
        self.z0 = blk.z0
        return blk.packed

    def _pd_head(self, Kp, Kv, alpha, saturation, level) -> list:
        """Validate the PD part shared by Eq. 37-38 and Eq. 52-53 and return its packed
        gains: [Kp (n n), Kv (n n), [alpha, saturation kind, level]]."""
        n = self.model.n
        self.Kp = gain_matrix("Kp", Kp, n)
        self.Kv = gain_matrix("Kv", Kv, n)
        self.alpha = positive_scalar("alpha", alpha)
        self.sat = Saturation(saturation, level)  # Definition 1, or a one-line error
        self.saturation, self.level = self.sat.kind, self.sat.level
        return [
            self.Kp.ravel(),
            self.Kv.ravel(),
            [self.alpha, float(self.sat.code), self.sat.level],
        ]

    def lyapunov_truth(self, plant) -> np.ndarray | None:
        """The plant's true parameters, or None when they are not in the law's
        parameterization (e.g. a URDF plant under a TwoLinkArm model)."""
        true = np.ascontiguousarray(getattr(plant, self.truth_attr), dtype=float)
        return true if true.shape == self.z0.shape else None

    def metrics(self, result, plant) -> dict:
        """Parameter error and projection activity, for metrics.json."""
        hat = result.states[self.estimate]
        true = np.asarray(getattr(plant, self.truth_attr), dtype=float)
        if true.shape != hat.shape[1:]:
            return {f"{self.estimate}_final": hat[-1].tolist()}
        rel = np.abs(hat - true) / np.maximum(np.abs(true), 1e-12)
        out = {
            f"{self.estimate}_final": hat[-1].tolist(),
            f"{self.estimate}_true": true.tolist(),
            "parameter_error_relative_final": rel[-1].tolist(),
            "parameter_error_relative_max_final": float(rel[-1].max()),
        }
        if self.projection is not None:
            act = self.projection.active(hat, result.dz)
            out["projection"] = self.projection.as_dict()
            out["projection_active_fraction"] = float(np.mean(np.any(act, axis=1)))
            out["projection_active_fraction_per_parameter"] = np.mean(act, axis=0).tolist()
            out["projection_inside_bounds"] = bool(np.all(self.projection.inside(hat)))
        return out

    def describe(self) -> dict:
        d = super().describe()
        d["projection"] = None if self.projection is None else self.projection.as_dict()
        return d


class AdaptiveGravity(AdaptiveController):
    """Adaptive PD with a gravity regressor, Eq. 37-38 (Tomei 1991):

        u = -Kv dq - Kp q~ + Z(q) phi^,   phi^' = -L Z^T(q) (dq + alpha s(q~)).

    With ``desired=True``, Z is evaluated at q_d instead (Kelly 1993), so it can be
    computed off-line; that variant has no V here (its proof needs the potential
    energy, which the Robot contract does not expose).

    Parameters
    ----------
    model : Robot
        Its gravity regressor Z is used; its ``gravity_params`` are the default
        ``phi_hat0``.
    Kp, Kv : scalar, (n,) or (n, n), N m/rad and N m s/rad, symmetric positive definite.
    L : scalar, (p,) or (p, p)
        Adaptation gain, symmetric positive definite.
    alpha : positive scalar, 1/s.
    saturation, level : the s(.) of Eq. 38 ("tanh" or "flat") and its gamma in rad.
    phi_hat0 : (p,) N m, optional.
    projection : None, :class:`Projection` or {"lower", "upper", "layer"}.
    desired : bool, Z(q_d) instead of Z(q).

    State: ``phi_hat`` (p,) N m.
    """

    law_kernel = staticmethod(adaptive_gravity_law)
    lyapunov_kernel = staticmethod(adaptive_gravity_lyapunov)
    equation = "Eq. 37-38"
    name = "adaptive-gravity"
    estimate = "phi_hat"
    truth_attr = "gravity_params"

    def __init__(
        self,
        model,
        Kp,
        Kv,
        L,
        alpha=1.0,
        saturation: str = "tanh",
        level: float = 0.1,
        phi_hat0=None,
        projection=None,
        desired: bool = False,
    ):
        super().__init__(model)
        n = model.n
        p = len(model.gravity_params)
        self.desired = bool(desired)
        head = self._pd_head(Kp, Kv, alpha, saturation, level) + [[float(self.desired)]]
        tail = self._adaptation(L, phi_hat0, projection, p)
        self.gains = np.ascontiguousarray(np.concatenate(head + [tail]))
        self.work_size = 2 * n + n * p + 2 * p
        if self.desired:
            self.lyapunov_kernel = None
            self.equation = "Eq. 37-38 with Z(q_d)"

    def lyapunov_valid(self, plant) -> bool:
        # the cross term needs diagonal Kp, Kv and D (the potential of s is per joint)
        D = plant.damping(np.zeros(plant.n))
        return (
            self.lyapunov_kernel is not None
            and _is_diagonal(self.Kp)
            and _is_diagonal(self.Kv)
            and _is_diagonal(D)
        )


class SlotineLi(AdaptiveController):
    """Slotine-Li adaptive tracking, Eq. 39-47:

        dq_r = dq_d - lambda q~,  s = dq - dq_r,
        u = -Ks s + Y(q, dq, dq_r, ddq_r) theta^,  theta^' = -L Y^T s.

    V of Eq. 49 is monitored with the true M and theta (dV/dt = -s^T (D + Ks) s).

    Parameters
    ----------
    model : Robot
        Its regressor Y (Eq. 45) is used; its ``dynamic_params`` are the default
        ``theta_hat0``.
    Ks : scalar, (n,) or (n, n), N m s/rad, symmetric positive definite.
    lam : positive scalar, 1/s (the lambda of Eq. 39).
    L : scalar, (p,) or (p, p), symmetric positive definite.
    theta_hat0 : (p,), optional.
    projection : None, :class:`Projection` or {"lower", "upper", "layer"}.

    State: ``theta_hat`` (p,) in the units of ``model.dynamic_params``.
    """

    law_kernel = staticmethod(slotine_li_law)
    lyapunov_kernel = staticmethod(slotine_li_lyapunov)
    equation = "Eq. 46-47"
    name = "slotine-li"

    def __init__(self, model, Ks, lam, L, theta_hat0=None, projection=None):
        super().__init__(model)
        n = model.n
        p = len(model.dynamic_params)
        self.Ks = gain_matrix("Ks", Ks, n)
        self.lam = positive_scalar("lambda", lam)
        tail = self._adaptation(L, theta_hat0, projection, p)
        self.gains = np.ascontiguousarray(np.concatenate([self.Ks.ravel(), [self.lam], tail]))
        self.work_size = 3 * n + p + n * p


class DesiredRegressor(AdaptiveController):
    """Adaptive control with the desired-trajectory regressor, Eq. 52-53 (Arimoto 1996):

        u = -Kp q~ - Kv q~' + Y_d(q_d, dq_d, ddq_d) theta^,
        theta^' = -L Y_d^T (q~' + alpha s(q~)),

    with ``Y_d = Y(q_d, dq_d, dq_d, ddq_d)`` of Eq. 45. Y_d depends on the reference
    only: the law caches it on the reference, and :meth:`regressor_table`
    precomputes it along a trajectory for a hardware loop. No V is monitored (the
    proof needs gain conditions the chapter does not state).

    Parameters
    ----------
    model : Robot
    Kp, Kv : scalar, (n,) or (n, n), symmetric positive definite.
    L : scalar, (p,) or (p, p), symmetric positive definite.
    alpha : positive scalar, 1/s.
    saturation, level : s(.) of Eq. 53 and its gamma in rad.
    theta_hat0 : (p,), optional.
    projection : None, :class:`Projection` or {"lower", "upper", "layer"}.

    State: ``theta_hat`` (p,).
    """

    law_kernel = staticmethod(desired_regressor_law)
    equation = "Eq. 52-53"
    name = "desired-regressor"

    def __init__(
        self,
        model,
        Kp,
        Kv,
        L,
        alpha=1.0,
        saturation: str = "tanh",
        level: float = 0.1,
        theta_hat0=None,
        projection=None,
    ):
        super().__init__(model)
        n = model.n
        p = len(model.dynamic_params)
        head = self._pd_head(Kp, Kv, alpha, saturation, level)
        tail = self._adaptation(L, theta_hat0, projection, p)
        self.gains = np.ascontiguousarray(np.concatenate(head + [tail]))
        self.work_size = 3 * n + n * p + n + 2 * p

    def regressor_table(self, reference, t) -> np.ndarray:
        """Y_d at the times ``t`` (N,) s: (N, n, p), computed off-line."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = self.model.n
        out = []
        for ti in t:
            r = reference(ti)
            out.append(self.model.regressor(r[:n], r[n : 2 * n], r[n : 2 * n], r[2 * n :]))
        return np.array(out)
