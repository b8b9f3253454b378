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

from .. import kernel_types as kt
from ..errors import InputError
from .base import Controller, gain_matrix, half_quadratic, kinetic, positive_scalar
from .layout import Block, LawLayout, flag, integer, mat, reference, scalar, start, vec
from .registry import law
from .saturation import Saturation, saturate, saturate_integral

# ---------------------------------------------------------------------------------
# the declarations: one group of blocks per adapted vector, one PD head


def adaptation_blocks(suffix: str = "", size: str = "p") -> list[Block]:
    """The gains blocks of one adapted vector of ``size`` parameters: its gain L, L^-1
    (for V), whether L is diagonal (then -L v costs O(p)) and its projection box
    (on, lower, upper, eps), in this order; a kernel reaches them from the group's
    first index (``A_L``, ... below)."""
    return [
        Block(f"L{suffix}", (size, size)),
        Block(f"Linv{suffix}", (size, size)),
        Block(f"diagonal{suffix}", (), "flag"),
        Block(f"projection{suffix}", (), "flag"),
        Block(f"lower{suffix}", (size,)),
        Block(f"upper{suffix}", (size,)),
        Block(f"eps{suffix}", (size,)),
    ]


#: positions of the blocks inside one adaptation group (derived from its declaration)
A_L, A_LINV, A_DIAG, A_ON, A_LOWER, A_UPPER, A_EPS = LawLayout(
    gains=adaptation_blocks()
).gains_index("L", "Linv", "diagonal", "projection", "lower", "upper", "eps")

#: the PD part shared by Eq. 37-38 and Eq. 52-53
PD_HEAD = [
    Block("Kp", ("n", "n")),
    Block("Kv", ("n", "n")),
    Block("alpha"),
    Block("saturation", (), "int"),
    Block("level"),
]

ADAPTIVE_GRAVITY_LAYOUT = LawLayout(
    gains=[*PD_HEAD, Block("desired", (), "flag"), *adaptation_blocks()],
    work=[
        Block("key", ("n",)),  # the q_d that Z(q_d) was computed at
        Block("Z", ("n", "p")),
        Block("v", ("n",)),
        Block("w", ("p",)),
        Block("tau", ("p",)),
    ],
    state=[Block("phi_hat", ("p",))],
)
SLOTINE_LI_LAYOUT = LawLayout(
    gains=[Block("Ks", ("n", "n")), Block("lam"), *adaptation_blocks()],
    work=[
        Block("dq_r", ("n",)),
        Block("ddq_r", ("n",)),
        Block("s", ("n",)),
        Block("w", ("p",)),
    ],
    state=[Block("theta_hat", ("p",))],
)
DESIRED_REGRESSOR_LAYOUT = LawLayout(
    gains=[*PD_HEAD, *adaptation_blocks()],
    work=[
        Block("key", (3, "n")),  # the reference that Y_d was computed at
        Block("Y", ("n", "p")),
        Block("v", ("n",)),
        Block("w", ("p",)),
        Block("tau", ("p",)),
    ],
    state=[Block("theta_hat", ("p",))],
)
#: the PD head's blocks: the first five of both layouts that start with it
H_KP, H_KV, H_ALPHA, H_SAT, H_LEVEL = LawLayout(gains=PD_HEAD).gains_index(
    "Kp", "Kv", "alpha", "saturation", "level"
)
G_DESIRED, G_L = ADAPTIVE_GRAVITY_LAYOUT.gains_index("desired", "L")
GW_KEY, GW_Z, GW_V, GW_W, GW_TAU = ADAPTIVE_GRAVITY_LAYOUT.work_index("key", "Z", "v", "w", "tau")
S_KS, S_LAM, S_L = SLOTINE_LI_LAYOUT.gains_index("Ks", "lam", "L")
SW_DQR, SW_DDQR, SW_S, SW_W = SLOTINE_LI_LAYOUT.work_index("dq_r", "ddq_r", "s", "w")
R_L = DESIRED_REGRESSOR_LAYOUT.gains_index("L")
RW_KEY, RW_Y, RW_V, RW_W, RW_TAU = DESIRED_REGRESSOR_LAYOUT.work_index("key", "Y", "v", "w", "tau")
#: the estimate: each law's one state block (a view of z, and of dz for its rate)
G_PHI = ADAPTIVE_GRAVITY_LAYOUT.state_index("phi_hat")
S_THETA = SLOTINE_LI_LAYOUT.state_index("theta_hat")
R_THETA = DESIRED_REGRESSOR_LAYOUT.state_index("theta_hat")


# ---------------------------------------------------------------------------------
# shared compiled pieces


@kt.jit(cache=True, inline="always")  # every adaptive law's hot path
def _project(theta, tau, gains, a, out):
    """out <- tau projected (smooth box, see the module docstring), with the box of
    the adaptation group whose first header index is ``a``. (Read by offset, not
    through views: a view costs reference counting on every call of a hot helper.)"""
    p = theta.shape[0]
    on = flag(gains, a + A_ON)
    o_lo = start(gains, a + A_LOWER)
    o_hi = start(gains, a + A_UPPER)
    o_eps = start(gains, a + A_EPS)
    for i in range(p):
        d = tau[i]
        if on:
            lo = gains[o_lo + i]
            hi = gains[o_hi + i]
            eps = gains[o_eps + i]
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


@kt.jit(cache=True, inline="always")
def _times(Y, v, out, transpose=False):
    """out <- Y v (the regressor torque of Property 4), or with ``transpose``
    Y^T v (the direction of every gradient update)."""
    rows, cols = (Y.shape[1], Y.shape[0]) if transpose else (Y.shape[0], Y.shape[1])
    for i in range(rows):
        acc = 0.0
        for j in range(cols):
            acc += (Y[j, i] if transpose else Y[i, j]) * v[j]
        out[i] = acc


@kt.jit(cache=True, inline="always")
def L_times(gains, a, v, out, sign):
    """out <- sign L v with the L (p, p) of the adaptation group at header index
    ``a``: O(p) when the group says L is diagonal (the same numbers: the dense sum
    adds only zeros to L_ii v_i), else the dense product."""
    p = v.shape[0]
    o = start(gains, a + A_L)
    if flag(gains, a + A_DIAG):
        for i in range(p):
            out[i] = sign * (gains[o + i * p + i] * v[i])
        return
    for i in range(p):
        acc = 0.0
        for j in range(p):
            acc += gains[o + i * p + j] * v[j]
        out[i] = sign * acc


@kt.jit(cache=True, inline="always")
def _minus_L_times(gains, a, v, out):
    """out <- -L v with the L (p, p) of the adaptation group at header index ``a``."""
    L_times(gains, a, v, out, -1.0)


@kt.jit(cache=True, inline="always")
def _parameter_error(hat, truth, gains, a):
    """1/2 (theta - theta^)^T L^-1 (theta - theta^) with the group at index ``a``:
    O(p) when L (so L^-1) is diagonal, the same terms as the dense sum without its
    zeros."""
    o = start(gains, a + A_LINV)
    if not flag(gains, a + A_DIAG):
        return half_quadratic(hat, truth, gains, o)
    p = hat.shape[0]
    e = 0.0
    for i in range(p):
        e += 0.5 * (truth[i] - hat[i]) * gains[o + i * p + i] * (truth[i] - hat[i])
    return e


@kt.jit(cache=True, inline="always")
def _same(a, b, k):
    """Whether a[:k] == b[:k] exactly (NaN never matches)."""
    for i in range(k):
        if not (a[i] == b[i]):
            return False
    return True


# ---------------------------------------------------------------------------------
# adaptive gravity, Eq. 37-38 (gains and work: ADAPTIVE_GRAVITY_LAYOUT)


@kt.jit(cache=True, inline="always")
def _pd_head(gains):
    """Kp, Kv (flat n x n), alpha, the saturation's kind and level of ``PD_HEAD``."""
    return (vec(gains, gains, H_KP), vec(gains, gains, H_KV), scalar(gains, H_ALPHA),
            integer(gains, H_SAT), scalar(gains, H_LEVEL))  # fmt: skip


@kt.jit(cache=True, inline="always")  # every adaptive law's hot path
def _pd_adaptive(q, dq, ref, gains, R, theta, v, w, tau, u, dtheta, a, tracking):
    """The PD + regressor law of Eq. 37-38 (``tracking`` off: e' = dq) and of Eq.
    52-53 (on: e' = dq - dq_d), with the regressor R (n, p) given:
    u = -Kp q~ - Kv e' + R theta^ and theta^' = -L R^T (e' + alpha s(q~)), projected,
    with the adaptation group at ``a``."""
    n = q.shape[0]
    Kp, Kv, alpha, kind, level = _pd_head(gains)
    q_d, dq_d, _ = reference(ref, n)
    _times(R, theta, u)  # R theta^
    for i in range(n):
        acc = u[i]
        for j in range(n):
            de = dq[j] - dq_d[j] if tracking else dq[j]
            acc -= Kp[i * n + j] * (q[j] - q_d[j]) + Kv[i * n + j] * de
        u[i] = acc  # Eq. 37 / 52
        v[i] = (dq[i] - dq_d[i] if tracking else dq[i]) + alpha * saturate(
            kind, level, q[i] - q_d[i]
        )
    _times(R, v, w, True)  # R^T (e' + alpha s(q~))
    _minus_L_times(gains, a, w, tau)  # Eq. 38 / 53
    _project(theta, tau, gains, a, dtheta)


@kt.kernel(kt.LAW_SIG, uses=("gravity_regressor",), cache=True, error_model="numpy", _nrt=False)
def adaptive_gravity_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 37: u = -Kv dq - Kp q~ + Z(q) phi^; Eq. 38: phi^' = -L Z^T (dq + alpha s(q~)).

    With ``desired`` set, Z is evaluated at q_d (Kelly 1993), cached on q_d."""
    n = q.shape[0]
    phi = vec(z, gains, G_PHI)
    key = vec(work, gains, GW_KEY)
    Z = mat(work, gains, GW_Z, n, phi.shape[0])
    if flag(gains, G_DESIRED):
        q_d = reference(ref, n)[0]
        if not _same(q_d, key, n):  # Z(q_d) depends on the reference only
            model[kt.GRAVITY_REGRESSOR](q_d, mp, Z)
            for i in range(n):
                key[i] = q_d[i]
    else:
        model[kt.GRAVITY_REGRESSOR](q, mp, Z)
    _pd_adaptive(q, dq, ref, gains, Z, phi, vec(work, gains, GW_V), vec(work, gains, GW_W),
                 vec(work, gains, GW_TAU), u, vec(dz, gains, G_PHI), G_L, False)  # fmt: skip


@kt.kernel(kt.LYAPUNOV_SIG, uses=("inertia", "damping"), cache=True, error_model="numpy")
def adaptive_gravity_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """V = 1/2 dq^T M dq + 1/2 q~^T Kp q~ + alpha s(q~)^T M dq
         + alpha sum_i (Kv_ii + D_ii) S(q~_i) + 1/2 dphi^T L^-1 dphi,

    S the potential of s (Tomei 1991; derived in docs/adaptive.md). With diagonal
    Kp, Kv, D: dV/dt = -dq^T (D + Kv) dq - alpha s^T Kp q~ + alpha dq^T S'(q~) M dq
    + alpha s^T C^T(q, dq) dq, which is <= 0 for alpha small enough."""
    n = q.shape[0]
    Kp, Kv, alpha, kind, level = _pd_head(gains)
    M = np.empty((n, n))
    D = np.empty((n, n))
    plant[kt.INERTIA](q, pp, M)
    plant[kt.DAMPING](q, pp, D)
    q_d = reference(ref, n)[0]
    v = 0.0
    for i in range(n):
        ei = q[i] - q_d[i]
        si = saturate(kind, level, ei)
        v += alpha * (Kv[i * n + i] + D[i, i]) * saturate_integral(kind, level, ei)
        for j in range(n):
            ej = q[j] - q_d[j]
            v += 0.5 * dq[i] * M[i, j] * dq[j] + 0.5 * ei * Kp[i * n + j] * ej
            v += alpha * si * M[i, j] * dq[j]
    return v + _parameter_error(vec(z, gains, G_PHI), truth, gains, G_L)


# ---------------------------------------------------------------------------------
# Slotine-Li, Eq. 39-47 (gains and work: SLOTINE_LI_LAYOUT)


@kt.jit(cache=True, inline="always")
def _sliding(q, dq, ref, gains, work):
    """dq_r, ddq_r and s of Eq. 39-40, in their work blocks (SLOTINE_LI_LAYOUT)."""
    return sliding_at(q, dq, ref, gains, work, S_LAM, SW_DQR, SW_DDQR, SW_S)


@kt.jit(cache=True, inline="always")
def sliding_at(q, dq, ref, gains, work, i_lam, i_dqr, i_ddqr, i_s):
    """dq_r, ddq_r and s of Eq. 39-40 with lambda and the three work blocks at the
    given header indices (any law that builds on Slotine-Li's sliding variable)."""
    n = q.shape[0]
    lam = scalar(gains, i_lam)
    dq_r, ddq_r, s = vec(work, gains, i_dqr), vec(work, gains, i_ddqr), vec(work, gains, i_s)
    q_d, dq_d, ddq_d = reference(ref, n)
    for i in range(n):
        dq_r[i] = dq_d[i] - lam * (q[i] - q_d[i])  # Eq. 39
        ddq_r[i] = ddq_d[i] - lam * (dq[i] - dq_d[i])  # its derivative
        s[i] = dq[i] - dq_r[i]  # Eq. 40
    return dq_r, ddq_r, s


@kt.kernel(kt.LAW_SIG, uses=("regressor_products",), cache=True, error_model="numpy", _nrt=False)
def slotine_li_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 46: u = -Ks s + Y(q, dq, dq_r, ddq_r) theta^; Eq. 47: theta^' = -L Y^T s."""
    n = q.shape[0]
    theta, dtheta = vec(z, gains, S_THETA), vec(dz, gains, S_THETA)
    p = theta.shape[0]
    oKs = start(gains, S_KS)
    w = vec(work, gains, SW_W)
    dq_r, ddq_r, s = _sliding(q, dq, ref, gains, work)
    # Eq. 45: u = Y theta^ and w = Y^T s, without forming Y (O(n) passes on a chain)
    model[kt.REGRESSOR_PRODUCTS](q, dq, dq_r, ddq_r, theta, s, mp, u, w)
    for i in range(n):
        acc = u[i]
        for j in range(n):
            acc -= gains[oKs + i * n + j] * s[j]
        u[i] = acc  # Eq. 46
    _minus_L_times(gains, S_L, w, dtheta)  # Eq. 47 (dtheta holds the raw update)
    for j in range(p):
        w[j] = dtheta[j]
    _project(theta, w, gains, S_L, dtheta)


@kt.kernel(kt.LYAPUNOV_SIG, uses=("inertia",), cache=True, error_model="numpy")
def slotine_li_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """Eq. 49: V = 1/2 s^T M(q) s + 1/2 dtheta^T L^-1 dtheta, with the true M and theta."""
    n = q.shape[0]
    lam = scalar(gains, S_LAM)
    s = np.empty(n)
    q_d, dq_d, _ = reference(ref, n)
    for i in range(n):
        s[i] = dq[i] - dq_d[i] + lam * (q[i] - q_d[i])
    return kinetic(plant, pp, q, s) + _parameter_error(vec(z, gains, S_THETA), truth, gains, S_L)


# ---------------------------------------------------------------------------------
# desired-trajectory regressor, Eq. 52-53 (gains and work: DESIRED_REGRESSOR_LAYOUT)


@kt.kernel(kt.LAW_SIG, uses=("regressor",), cache=True, error_model="numpy", _nrt=False)
def desired_regressor_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 52: u = -Kp q~ - Kv q~' + Y_d(q_d, dq_d, ddq_d) theta^;
    Eq. 53: theta^' = -L Y_d^T (q~' + alpha s(q~)).

    Y_d depends on the reference only: it is cached on (q_d, dq_d, ddq_d) in
    ``work``, so the stages that share a time (and a hardware loop that passes a
    precomputed reference) skip the regressor."""
    n = q.shape[0]
    k = 3 * n  # the whole reference: Y_d is cached on it
    theta = vec(z, gains, R_THETA)
    key = vec(work, gains, RW_KEY)
    Y = mat(work, gains, RW_Y, n, theta.shape[0])
    if not _same(ref, key, k):
        q_d, dq_d, ddq_d = reference(ref, n)
        model[kt.REGRESSOR](q_d, dq_d, dq_d, ddq_d, mp, Y)
        for i in range(k):
            key[i] = ref[i]
    _pd_adaptive(q, dq, ref, gains, Y, theta, vec(work, gains, RW_V), vec(work, gains, RW_W),
                 vec(work, gains, RW_TAU), u, vec(dz, gains, R_THETA), R_L, True)  # fmt: skip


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
                raise InputError(
                    f"{name}.{sorted(extra)[0]}: unknown key; expected lower, upper, layer"
                )
            for k in ("lower", "upper"):
                if k not in value:
                    raise InputError(f"{name}.{k}: missing bound")
            proj = cls(
                np.asarray(value["lower"], dtype=float),
                np.asarray(value["upper"], dtype=float),
                float(value.get("layer", 0.01)),
            )
        else:
            raise InputError(f"{name}: expected a table with lower and upper")
        if proj is None:
            return None
        for k in ("lower", "upper"):
            arr = np.asarray(getattr(proj, k), dtype=float).reshape(-1)
            if arr.shape != (p,):
                raise InputError(f"{name}.{k}: expected {p} numbers, got {arr.size}")
            if not np.all(np.isfinite(arr)):
                raise InputError(f"{name}.{k}: expected finite numbers")
        lo = np.asarray(proj.lower, dtype=float).reshape(p)
        hi = np.asarray(proj.upper, dtype=float).reshape(p)
        bad = np.nonzero(lo >= hi)[0]
        if bad.size:
            i = int(bad[0])
            raise InputError(
                f"{name}: expected lower < upper, got lower[{i}] = {lo[i]:g} >= upper[{i}] = {hi[i]:g}"
            )
        if not (0.0 < proj.layer < 0.5) or not math.isfinite(proj.layer):
            raise InputError(f"{name}.layer: expected a fraction in (0, 0.5), got {proj.layer!r}")
        return cls(lo, hi, float(proj.layer))

    @property
    def eps(self) -> np.ndarray:
        return self.layer * (self.upper - self.lower)

    def blocks(self, suffix: str = "") -> dict:
        """The projection blocks of an adaptation group (``adaptation_blocks``)."""
        return {
            f"projection{suffix}": True,
            f"lower{suffix}": self.lower,
            f"upper{suffix}": self.upper,
            f"eps{suffix}": self.eps,
        }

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


def _no_projection(p: int, suffix: str = "") -> dict:
    z = np.zeros(p)
    return {f"projection{suffix}": False, f"lower{suffix}": z, f"upper{suffix}": z, f"eps{suffix}": z}


def _is_diagonal(K: np.ndarray) -> bool:
    return bool(np.all(K == np.diag(np.diag(K))))


@dataclass
class AdaptationBlock:
    """One adapted parameter vector: its gain L (p, p), L^-1, projection and initial
    value z0; ``blocks(suffix)`` gives its ``adaptation_blocks`` values."""

    L: np.ndarray
    Linv: np.ndarray
    projection: Projection | None
    z0: np.ndarray

    def metrics(self, name: str, hat, true, dz) -> dict:
        """Parameter error and projection activity of the estimate ``name`` from its
        recorded values ``hat`` (N, p) and rates ``dz`` (N, p), for metrics.json."""
        true = np.asarray(true, dtype=float)
        if true.shape != hat.shape[1:]:
            return {f"{name}_final": hat[-1].tolist()}
        rel = np.abs(hat - true) / np.maximum(np.abs(true), 1e-12)
        out = {
            f"{name}_final": hat[-1].tolist(),
            f"{name}_true": true.tolist(),
            "parameter_error_relative_final": rel[-1].tolist(),
            "parameter_error_relative_max_final": float(rel[-1].max()),
        }
        if self.projection is not None:
            act = self.projection.active(hat, dz)
            out["projection"] = self.projection.as_dict()
            out["projection_active_fraction"] = float(np.mean(np.any(act, axis=1)))
            out["projection_active_fraction_per_parameter"] = np.mean(act, axis=0).tolist()
            out["projection_inside_bounds"] = bool(np.all(self.projection.inside(hat)))
        return out

    def blocks(self, suffix: str = "") -> dict:
        p = self.z0.size
        box = _no_projection(p, suffix) if self.projection is None else self.projection.blocks(suffix)
        return {f"L{suffix}": self.L, f"Linv{suffix}": self.Linv,
                f"diagonal{suffix}": _is_diagonal(self.L), **box}  # fmt: skip


def adaptation_block(name: str, L, hat0, projection, p: int, L_name: str = "L") -> AdaptationBlock:
    """Validate an adaptation gain, an initial estimate (``name`` + "0") and bounds."""
    Lm = gain_matrix(L_name, L, p)
    Linv = np.linalg.inv(Lm)
    Linv = 0.5 * (Linv + Linv.T)
    name0 = f"{name}0"
    try:
        arr = np.asarray(hat0, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name0}: expected {p} numbers") from None
    if arr.shape != (p,):
        raise InputError(f"{name0}: expected {p} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name0}: expected finite numbers")
    proj_name = "projection" if name in ("theta_hat", "phi_hat") else f"projection_{name}"
    proj = Projection.make(projection, p, proj_name)
    if proj is not None:
        if not _is_diagonal(Lm):
            raise InputError(f"{L_name}: the box projection needs a diagonal {L_name}")
        if not proj.inside(arr):
            raise InputError(f"{name0}: expected a value inside the projection bounds")
    return AdaptationBlock(Lm, Linv, proj, np.ascontiguousarray(arr))


def attach_adaptation(controller, estimate: str, L, hat0, projection, p: int) -> dict:
    """Give ``controller`` one adapted vector named ``estimate`` (its state): sets
    ``adaptation``, ``L``, ``Linv``, ``projection``, ``state_names`` and ``z0``, and
    returns the adaptation group's blocks for ``_pack``. (Composition: any
    Controller can hold one, not only an AdaptiveController.)"""
    blk = controller.adaptation = adaptation_block(estimate, L, hat0, projection, p)
    controller.L, controller.Linv, controller.projection = blk.L, blk.Linv, blk.projection
    controller.state_names = ((estimate, p),)
    controller.z0 = blk.z0
    return blk.blocks()


class AdaptiveController(Controller):
    """Shared set-up of the adaptive laws: the adaptation gain L, the estimate's
    initial value and the projection. Subclasses set ``estimate`` (the state's name)
    and ``truth_attr`` (the plant attribute holding the true parameters)."""

    estimate = "theta_hat"
    truth_attr = "dynamic_params"

    def _adaptation(self, L, hat0, projection, p: int) -> dict:
        """Validate the adaptation (L, the initial estimate, bounds): sets the state
        and returns the adaptation group's blocks for ``_pack``."""
        if hat0 is None:
            hat0 = getattr(self.model, self.truth_attr)  # the model's own values
        return attach_adaptation(self, self.estimate, L, hat0, projection, p)

    def _pd_adaptation(self, p, Kp, Kv, L, alpha, saturation, level, hat0, projection, **extra):
        """Validate and pack the PD head shared by Eq. 37-38 and Eq. 52-53
        (``PD_HEAD``), the blocks in ``extra`` and the adaptation of p parameters."""
        n = self.model.n
        head = self._gains(n, Kp=Kp, Kv=Kv)
        self.alpha = positive_scalar("alpha", alpha)
        self.sat = Saturation(saturation, level)  # Definition 1, or a one-line error
        self.saturation, self.level = self.sat.kind, self.sat.level
        head.update(alpha=self.alpha, saturation=self.sat.code, level=self.sat.level)
        tail = self._adaptation(L, hat0, projection, p)
        self._pack({"n": n, "p": p}, **head, **extra, **tail)

    def lyapunov_truth(self, plant) -> np.ndarray | None:
        """The plant's true parameters, or None when they are not in the law's
        parameterization (e.g. a URDF plant under a TwoLinkArm model)."""
        true = np.ascontiguousarray(getattr(plant, self.truth_attr), dtype=float)
        return true if true.shape == self.z0.shape else None

    def metrics(self, result, plant) -> dict:
        """Parameter error and projection activity, for metrics.json."""
        hat = result.states[self.estimate]
        return self.adaptation.metrics(
            self.estimate, hat, getattr(plant, self.truth_attr), result.dz
        )

    def describe(self) -> dict:
        d = super().describe()
        d["projection"] = None if self.projection is None else self.projection.as_dict()
        return d


@law(
    "adaptive-gravity",
    required=("Kp", "Kv", "L"),
    optional=("alpha", "saturation", "level", "phi_hat0", "projection", "desired"),
)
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
    layout = ADAPTIVE_GRAVITY_LAYOUT
    equation = "Eq. 37-38"
    name = "adaptive-gravity"
    estimate = "phi_hat"
    truth_attr = "gravity_params"

    def __init__(self, model, Kp, Kv, L, alpha=1.0, saturation: str = "tanh",
                 level: float = 0.1, phi_hat0=None, projection=None, desired: bool = False):  # fmt: skip
        super().__init__(model)
        self.desired = bool(desired)
        self._pd_adaptation(len(model.gravity_params), Kp, Kv, L, alpha, saturation, level,
                            phi_hat0, projection, desired=self.desired)  # fmt: skip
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


@law("slotine-li", required=("Ks", "lam", "L"), optional=("theta_hat0", "projection"))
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
    layout = SLOTINE_LI_LAYOUT
    equation = "Eq. 46-47"
    name = "slotine-li"

    def __init__(self, model, Ks, lam, L, theta_hat0=None, projection=None):
        super().__init__(model)
        n = model.n
        p = len(model.dynamic_params)
        self.Ks = gain_matrix("Ks", Ks, n)
        self.lam = positive_scalar("lam", lam)
        tail = self._adaptation(L, theta_hat0, projection, p)
        self._pack({"n": n, "p": p}, Ks=self.Ks, lam=self.lam, **tail)


@law(
    "desired-regressor",
    required=("Kp", "Kv", "L"),
    optional=("alpha", "saturation", "level", "theta_hat0", "projection"),
)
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
    layout = DESIRED_REGRESSOR_LAYOUT
    equation = "Eq. 52-53"
    name = "desired-regressor"

    def __init__(self, model, Kp, Kv, L, alpha=1.0, saturation: str = "tanh",
                 level: float = 0.1, theta_hat0=None, projection=None):  # fmt: skip
        super().__init__(model)
        self._pd_adaptation(len(model.dynamic_params), Kp, Kv, L, alpha, saturation, level,
                            theta_hat0, projection)  # fmt: skip

    def regressor_table(self, reference, t) -> np.ndarray:
        """Y_d at the times ``t`` (N,) s: (N, n, p), computed off-line."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = self.model.n
        out = []
        for ti in t:
            r = reference(ti)
            out.append(self.model.regressor(r[:n], r[n : 2 * n], r[n : 2 * n], r[2 * n :]))
        return np.array(out)
