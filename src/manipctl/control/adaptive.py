"""Adaptive laws: adaptive gravity (Eq. 37-38), Slotine-Li (Eq. 39-47, 49) and the
desired-trajectory regressor (Eq. 52-53), each with optional parameter projection
(Remark 6).

The estimate (``phi_hat`` or ``theta_hat``) is the controller's state z and is
integrated with the plant. Each update law is the chapter's, followed by the same
projection helper, so all three laws share one implementation of Remark 6: the
adaptation machinery (L, the projection, the parameter error of V) lives in
:mod:`manipctl.control.adaptation`, shared with the composite, approximate-Jacobian,
adaptive-Jacobian and visual laws.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import (
    Block,
    LawLayout,
    flag,
    integer,
    mat,
    reference,
    reference_starts,
    scalar,
    sole_state,
    start,
    vec,
)
from .adaptation import (  # noqa: F401 (the machinery's old home: its names stay importable)
    A_DIAG,
    A_EPS,
    A_L,
    A_LINV,
    A_LOWER,
    A_ON,
    A_UPPER,
    AdaptationBlock,
    L_times,
    Projection,
    _is_diagonal,
    _minus_L_times,
    _no_projection,
    _parameter_error,
    _project,
    _times,
    adaptation_block,
    adaptation_blocks,
    attach_adaptation,
)
from .base import Controller, gain_matrix, kinetic, positive_scalar
from .registry import law
from .saturation import Saturation, saturate, saturate_integral

# ---------------------------------------------------------------------------------
# the declarations: one group of blocks per adapted vector, one PD head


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
#: the estimate: each law's one state block (the V monitors take it as a view of z)
G_PHI = ADAPTIVE_GRAVITY_LAYOUT.state_index("phi_hat")
S_THETA = SLOTINE_LI_LAYOUT.state_index("theta_hat")
# ... and the only one: the laws read z and write dz whole (no view on their hot path)
sole_state(ADAPTIVE_GRAVITY_LAYOUT, "phi_hat")
sole_state(SLOTINE_LI_LAYOUT, "theta_hat")
sole_state(DESIRED_REGRESSOR_LAYOUT, "theta_hat")


# ---------------------------------------------------------------------------------
# shared compiled pieces (the adaptation's are in adaptation.py)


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
    rp, rv, _ = reference_starts(n)
    _times(R, theta, u)  # R theta^
    for i in range(n):
        acc = u[i]
        for j in range(n):
            de = dq[j] - ref[rv + j] if tracking else dq[j]
            acc -= Kp[i * n + j] * (q[j] - ref[rp + j]) + Kv[i * n + j] * de
        u[i] = acc  # Eq. 37 / 52
        v[i] = (dq[i] - ref[rv + i] if tracking else dq[i]) + alpha * saturate(
            kind, level, q[i] - ref[rp + i]
        )
    _times(R, v, w, True)  # R^T (e' + alpha s(q~))
    _minus_L_times(gains, a, w, tau)  # Eq. 38 / 53
    _project(theta, tau, gains, a, dtheta)


@kt.kernel(kt.LAW_SIG, uses=("gravity_regressor",), cache=True, error_model="numpy", _nrt=False)
def adaptive_gravity_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 37: u = -Kv dq - Kp q~ + Z(q) phi^; Eq. 38: phi^' = -L Z^T (dq + alpha s(q~)).

    With ``desired`` set, Z is evaluated at q_d (Kelly 1993), cached on q_d."""
    n = q.shape[0]
    phi = z  # phi_hat, the sole state block (sole_state above)
    key = vec(work, gains, GW_KEY)
    Z = mat(work, gains, GW_Z, n, phi.shape[0])
    if flag(gains, G_DESIRED):
        rp, _, _ = reference_starts(n)
        q_d = reference(ref, n)[0]
        if not _same(q_d, key, n):  # Z(q_d) depends on the reference only
            model[kt.GRAVITY_REGRESSOR](q_d, mp, Z)
            for i in range(n):
                key[i] = ref[rp + i]
    else:
        model[kt.GRAVITY_REGRESSOR](q, mp, Z)
    _pd_adaptive(q, dq, ref, gains, Z, phi, vec(work, gains, GW_V), vec(work, gains, GW_W),
                 vec(work, gains, GW_TAU), u, dz, G_L, False)  # fmt: skip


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
    rp, _, _ = reference_starts(n)
    v = 0.0
    for i in range(n):
        ei = q[i] - ref[rp + i]
        si = saturate(kind, level, ei)
        v += alpha * (Kv[i * n + i] + D[i, i]) * saturate_integral(kind, level, ei)
        for j in range(n):
            ej = q[j] - ref[rp + j]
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
    rp, rv, ra = reference_starts(n)
    for i in range(n):
        dq_r[i] = ref[rv + i] - lam * (q[i] - ref[rp + i])  # Eq. 39
        ddq_r[i] = ref[ra + i] - lam * (dq[i] - ref[rv + i])  # its derivative
        s[i] = dq[i] - dq_r[i]  # Eq. 40
    return dq_r, ddq_r, s


@kt.kernel(kt.LAW_SIG, uses=("regressor_products",), cache=True, error_model="numpy", _nrt=False)
def slotine_li_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 46: u = -Ks s + Y(q, dq, dq_r, ddq_r) theta^; Eq. 47: theta^' = -L Y^T s."""
    n = q.shape[0]
    theta, dtheta = z, dz  # theta_hat, the sole state block (sole_state above)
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
    rp, rv, _ = reference_starts(n)
    for i in range(n):
        s[i] = dq[i] - ref[rv + i] + lam * (q[i] - ref[rp + i])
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
    theta = z  # theta_hat, the sole state block (sole_state above)
    key = vec(work, gains, RW_KEY)
    Y = mat(work, gains, RW_Y, n, theta.shape[0])
    if not _same(ref, key, k):
        q_d, dq_d, ddq_d = reference(ref, n)
        model[kt.REGRESSOR](q_d, dq_d, dq_d, ddq_d, mp, Y)
        for i in range(k):
            key[i] = ref[i]
    _pd_adaptive(q, dq, ref, gains, Y, theta, vec(work, gains, RW_V), vec(work, gains, RW_W),
                 vec(work, gains, RW_TAU), u, dz, R_L, True)  # fmt: skip


# ---------------------------------------------------------------------------------
# Python side


class AdaptiveController(Controller):
    """Shared set-up of the adaptive laws: the adaptation gain L, the estimate's
    initial value and the projection. Subclasses set ``estimate`` (the state's name)
    and ``truth_attr`` (the plant attribute holding the true parameters)."""

    estimate = "theta_hat"
    truth_attr = "dynamic_params"

    def _adaptation(self, L, hat0, projection, p: int, L_friction=None) -> dict:
        """Validate the adaptation (L, the initial estimate, bounds): sets the state
        and returns the adaptation group's blocks for ``_pack``. ``L_friction`` (a
        number) is the gain of the friction and rotor parameters, ``projection =
        {"friction": [low, high]}`` bounds them alone (both on a URDF model's
        ``friction_columns``; L then a number or a diagonal)."""
        if hat0 is None:
            hat0 = getattr(self.model, self.truth_attr)  # the model's own values
        wants = L_friction is not None or (isinstance(projection, dict) and "friction" in projection)
        if wants:
            if self.truth_attr != "dynamic_params" or not self.model.has("friction"):
                key = "L_friction" if L_friction is not None else "projection.friction"
                raise InputError(f"{key}: the law's model has no friction parameters (a URDF arm's)")
            cols = self.model.friction_columns()
            self.friction_columns = cols
        if L_friction is not None:
            Lm = gain_matrix("L", L, p)
            if not np.array_equal(Lm, np.diag(np.diag(Lm))):
                raise InputError("L: with L_friction, expected a number or a diagonal (a list)")
            diag = np.diag(Lm).copy()
            diag[cols] = positive_scalar("L_friction", L_friction)
            L = diag
        if isinstance(projection, dict) and "friction" in projection:
            extra = set(projection) - {"friction", "layer"}
            if extra:
                raise InputError(f"projection.{sorted(extra)[0]}: with friction, expected only layer")
            try:
                lo, hi = (float(x) for x in projection["friction"])
            except (TypeError, ValueError):
                raise InputError(f"projection.friction: expected [low, high], got {projection['friction']!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise InputError(f"projection.friction: expected [low, high] with low < high, got [{lo:g}, {hi:g}]")
            # the other parameters: a box so wide that it never acts (its layer a
            # fraction of its width, far from any parameter an arm has)
            lower, upper = np.full(p, -FREE_BOUND), np.full(p, FREE_BOUND)
            lower[cols], upper[cols] = lo, hi
            projection = {"lower": lower, "upper": upper, "layer": projection.get("layer", 0.01)}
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

    def _truth(self, plant) -> np.ndarray:
        """The plant's parameters in the law's: where the model's regressor has the
        friction or rotor columns (a URDF arm's), the plant's in those same columns."""
        if self.truth_attr == "dynamic_params" and plant.has("friction") and self.model.has("friction"):
            return plant.dynamic_params_like(self.model)
        return np.asarray(getattr(plant, self.truth_attr), dtype=float)

    def lyapunov_truth(self, plant) -> np.ndarray | None:
        """The plant's true parameters, or None when they are not in the law's
        parameterization (e.g. a URDF plant under a TwoLinkArm model)."""
        true = np.ascontiguousarray(self._truth(plant), dtype=float)
        return true if true.shape == self.z0.shape else None

    def metrics(self, result, plant) -> dict:
        """Parameter error and projection activity, for metrics.json."""
        hat = result.states[self.estimate]
        return self.adaptation.metrics(self.estimate, hat, self._truth(plant), result.dz)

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


#: the bound of the parameters that ``projection = {"friction": [low, high]}`` leaves free
FREE_BOUND = 1e6


@law("slotine-li", required=("Ks", "lam", "L"), optional=("theta_hat0", "projection", "L_friction"),
     keys={"L_friction": ("positive", "adaptation gain of the friction and rotor parameters "
                          "(a URDF model's friction columns; default L)")})  # fmt: skip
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
        On a URDF model, {"friction": [low, high], "layer"} bounds only its friction and
        rotor parameters (``model.friction_columns()``: Fc, Fv >= 0 with low = 0).
    L_friction : optional number: the adaptation gain of those parameters (L the rest).

    State: ``theta_hat`` (p,) in the units of ``model.dynamic_params``.
    """

    law_kernel = staticmethod(slotine_li_law)
    lyapunov_kernel = staticmethod(slotine_li_lyapunov)
    layout = SLOTINE_LI_LAYOUT
    equation = "Eq. 46-47"
    name = "slotine-li"

    def __init__(self, model, Ks, lam, L, theta_hat0=None, projection=None, L_friction=None):
        super().__init__(model)
        n = model.n
        p = len(model.dynamic_params)
        self.Ks = gain_matrix("Ks", Ks, n)
        self.lam = positive_scalar("lam", lam)
        tail = self._adaptation(L, theta_hat0, projection, p, L_friction)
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
