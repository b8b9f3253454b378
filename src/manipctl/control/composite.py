"""Composite adaptive control (Slotine & Li 1989): beyond the chapter.

Slotine-Li (Eq. 46-47) adapts on the tracking error alone. The composite law also
uses the *prediction error* of the filtered torque: with the first-order filter
``f = lam_f / (p + lam_f)`` applied to both sides of the dynamics,

    tau_f = f * u = W(t) theta,

where W is computed from q and dq only (no acceleration). Writing the dynamics in
Lagrange's form, ``u = d/dt(M dq) - C^T dq + D dq + g`` (because
``Mdot = C + C^T``), with ``M(q) v = Y_M(q, v) theta`` and
``-C^T dq + D dq + g = Y_2(q, dq) theta``:

    W = lam_f (Y_M(q, dq) - W_a) + W_b,
    W_a' = lam_f (Y_M - W_a),  W_a(0) = Y_M(q(0), dq(0)),
    W_b' = lam_f (Y_2 - W_b),  W_b(0) = 0,
    tau_f' = lam_f (u - tau_f), tau_f(0) = 0,

(W_a starts at Y_M of the initial state, so the identity holds from t = 0 with no
transient: :meth:`CompositeAdaptive.initial_state`). Both Y_M and Y_2 come from the
regressor kernel of the Robot contract (Eq. 45, ``Y(q, dq, dq_r, ddq_r)``):

    Y_M(q, v) = Y(q, 0, 0, v) - Y(q, 0, 0, 0),
    row k of Y_2 = row k of Y(q, 0, dq, 0) - sum_j dq_j [Y(q, dq, e_k, 0) - Y(q, 0, e_k, 0)]_j,

the last because ``(C^T dq)_k = dq^T C(q, dq) e_k``: 2 n + 3 regressor calls per
evaluation. The law and its update:

    u = -Ks s + Y(q, dq, dq_r, ddq_r) theta^,
    theta^' = -L (Y^T s + W^T R e),  e = W theta^ - tau_f = W (theta^ - theta),

and with V = 1/2 s^T M s + 1/2 (theta^ - theta)^T L^-1 (theta^ - theta) (Eq. 49):

    dV/dt = -s^T (Ks + D) s - e^T R e <= 0.

The prediction term adds a negative-definite term in the parameter error as soon as
W is exciting, which is what makes the estimate converge faster than Slotine-Li's on
the same persistently exciting reference.
"""

from __future__ import annotations

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import Block, LawLayout, mat, reference_starts, scalar, start, vec
from .adaptation import _minus_L_times, _parameter_error, _project, adaptation_blocks
from .adaptive import AdaptiveController, sliding_at
from .base import gain_matrix, kinetic, positive_scalar
from .registry import law

COMPOSITE_LAYOUT = LawLayout(
    gains=[Block("Ks", ("n", "n")), Block("lam"), *adaptation_blocks(), Block("lam_f"),
           Block("R", ("n", "n"))],  # fmt: skip
    work=[
        Block("dq_r", ("n",)),
        Block("ddq_r", ("n",)),
        Block("s", ("n",)),
        Block("w", ("p",)),
        Block("YA", ("n", "p")),
        Block("YB", ("n", "p")),
        Block("YM", ("n", "p")),
        Block("Y2", ("n", "p")),
        Block("zero", ("n",)),
        Block("unit", ("n",)),
        Block("e", ("n",)),
        Block("Re", ("n",)),
        Block("tau", ("p",)),
    ],
    state=[  # the estimate, then the filters of Y_M, Y_2 and u (lam_f / (s + lam_f))
        Block("theta_hat", ("p",)),
        Block("W_a", ("n", "p")),
        Block("W_b", ("n", "p")),
        Block("tau_f", ("n",)),
    ],
)
C_KS, C_LAM, C_L, C_LAMF, C_R = COMPOSITE_LAYOUT.gains_index("Ks", "lam", "L", "lam_f", "R")
CW_DQR, CW_DDQR, CW_S, CW_W = COMPOSITE_LAYOUT.work_index("dq_r", "ddq_r", "s", "w")
C_THETA, C_WA, C_WB, C_TAUF = COMPOSITE_LAYOUT.state_index("theta_hat", "W_a", "W_b", "tau_f")
CW_YA, CW_YB, CW_YM, CW_Y2, CW_ZERO, CW_UNIT, CW_E, CW_RE, CW_TAU = COMPOSITE_LAYOUT.work_index(
    "YA", "YB", "YM", "Y2", "zero", "unit", "e", "Re", "tau"
)


@kt.kernel(None, cache=True, error_model="numpy", _nrt=False)  # a call: compiled once
def _filter_regressors(q, dq, model, mp, YA, YB, YM, Y2, zero, unit):
    """YM = Y_M(q, dq) (M dq = YM theta) and Y2 = Y_2(q, dq) (-C^T dq + D dq + g)."""
    n, p = YM.shape
    for i in range(n):
        zero[i] = 0.0
        unit[i] = 0.0
    reg = model[kt.REGRESSOR]
    reg(q, zero, zero, zero, mp, YA)  # g
    reg(q, zero, zero, dq, mp, YM)  # M dq + g
    reg(q, zero, dq, zero, mp, Y2)  # D dq + g
    for i in range(n):
        for j in range(p):
            YM[i, j] -= YA[i, j]
    for k in range(n):
        unit[k] = 1.0
        reg(q, dq, unit, zero, mp, YA)  # C(q, dq) e_k + D e_k + g
        reg(q, zero, unit, zero, mp, YB)  # D e_k + g
        unit[k] = 0.0
        for j in range(p):
            acc = 0.0
            for i in range(n):
                acc += dq[i] * (YA[i, j] - YB[i, j])
            Y2[k, j] -= acc  # (C^T dq)_k = dq^T C e_k


@kt.kernel(
    kt.LAW_SIG,
    uses=("regressor_products", "regressor"),
    cache=True, error_model="numpy", _nrt=False,
)
def composite_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """u = -Ks s + Y theta^; theta^' = -L (Y^T s + W^T R (W theta^ - tau_f)), and the
    filters W_a, W_b, tau_f (see the module docstring)."""
    n = q.shape[0]
    theta = vec(z, gains, C_THETA)
    p = theta.shape[0]
    oKs = start(gains, C_KS)
    w = vec(work, gains, CW_W)
    dq_r, ddq_r, s = sliding_at(q, dq, ref, gains, work, C_LAM, CW_DQR, CW_DDQR, CW_S)
    model[kt.REGRESSOR_PRODUCTS](q, dq, dq_r, ddq_r, theta, s, mp, u, w)  # Y theta^, Y^T s
    for i in range(n):
        acc = u[i]
        for j in range(n):
            acc -= gains[oKs + i * n + j] * s[j]
        u[i] = acc
    YA, YB = mat(work, gains, CW_YA, n, p), mat(work, gains, CW_YB, n, p)
    YM, Y2 = mat(work, gains, CW_YM, n, p), mat(work, gains, CW_Y2, n, p)
    _filter_regressors(q, dq, model, mp, YA, YB, YM, Y2, vec(work, gains, CW_ZERO),
                       vec(work, gains, CW_UNIT))  # fmt: skip
    lam_f = scalar(gains, C_LAMF)
    oR = start(gains, C_R)
    # the filter states, flat (n, p) blocks: element (i, j) at i * p + j
    Wa, Wb, tau_f = vec(z, gains, C_WA), vec(z, gains, C_WB), vec(z, gains, C_TAUF)
    e = vec(work, gains, CW_E)
    for i in range(n):  # W = lam_f (YM - W_a) + W_b (into YA), e = W theta^ - tau_f
        acc = 0.0
        for j in range(p):
            wij = lam_f * (YM[i, j] - Wa[i * p + j]) + Wb[i * p + j]
            YA[i, j] = wij
            acc += wij * theta[j]
        e[i] = acc - tau_f[i]
    Re = vec(work, gains, CW_RE)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += gains[oR + i * n + j] * e[j]
        Re[i] = acc
    for j in range(p):  # w <- Y^T s + W^T R e
        acc = w[j]
        for i in range(n):
            acc += YA[i, j] * Re[i]
        w[j] = acc
    tau = vec(work, gains, CW_TAU)
    _minus_L_times(gains, C_L, w, tau)
    _project(theta, tau, gains, C_L, vec(dz, gains, C_THETA))
    dWa, dWb, dtau_f = vec(dz, gains, C_WA), vec(dz, gains, C_WB), vec(dz, gains, C_TAUF)
    for i in range(n):
        for j in range(p):
            dWa[i * p + j] = lam_f * (YM[i, j] - Wa[i * p + j])
            dWb[i * p + j] = lam_f * (Y2[i, j] - Wb[i * p + j])
        dtau_f[i] = lam_f * (u[i] - tau_f[i])


@kt.kernel(kt.LYAPUNOV_SIG, uses=("inertia",), cache=True, error_model="numpy")
def composite_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """Eq. 49 over the estimate (the filters carry no energy):
    V = 1/2 s^T M s + 1/2 dtheta^T L^-1 dtheta."""
    n = q.shape[0]
    lam = scalar(gains, C_LAM)
    s = np.empty(n)
    rp, rv, _ = reference_starts(n)
    for i in range(n):
        s[i] = dq[i] - ref[rv + i] + lam * (q[i] - ref[rp + i])
    return kinetic(plant, pp, q, s) + _parameter_error(vec(z, gains, C_THETA), truth, gains, C_L)


@law(
    "composite-adaptive",
    required=("Ks", "lam", "L"),
    optional=("lam_f", "R", "theta_hat0", "projection"),
)
class CompositeAdaptive(AdaptiveController):
    """Composite adaptive tracking (Slotine & Li 1989): Slotine-Li's law with an
    update driven by both the tracking error and the filtered-torque prediction error:

        u = -Ks s + Y(q, dq, dq_r, ddq_r) theta^,
        theta^' = -L (Y^T s + W^T R (W theta^ - tau_f)),

    W and tau_f filtered with bandwidth lam_f from q, dq and u (module docstring).
    V of Eq. 49 (with the true M and theta) has dV/dt = -s^T (Ks + D) s - e^T R e.

    Parameters
    ----------
    model : Robot (its regressor, Eq. 45; its dynamic_params the default theta_hat0)
    Ks : scalar, (n,) or (n, n), N m s/rad, symmetric positive definite
    lam : positive scalar, 1/s (Eq. 39)
    L : scalar, (p,) or (p, p), symmetric positive definite
    lam_f : positive scalar, 1/s, the torque filter's bandwidth (default 10)
    R : scalar, (n,) or (n, n), 1/(N m)^2 scaled by L: the weight of the prediction
        error (default 1), symmetric positive definite
    theta_hat0 : (p,), optional; projection : as for SlotineLi

    State: ``theta_hat`` (p,), then the filters ``W_a`` (n p), ``W_b`` (n p) and
    ``tau_f`` (n) N m.
    """

    law_kernel = staticmethod(composite_law)
    lyapunov_kernel = staticmethod(composite_lyapunov)
    layout = COMPOSITE_LAYOUT
    equation = "Slotine & Li 1989 (composite)"
    name = "composite-adaptive"

    def __init__(self, model, Ks, lam, L, lam_f=10.0, R=1.0, theta_hat0=None, projection=None):
        super().__init__(model)
        n = model.n
        p = len(model.dynamic_params)
        self.Ks = gain_matrix("Ks", Ks, n)
        self.lam = positive_scalar("lam", lam)
        self.lam_f = positive_scalar("lam_f", lam_f)
        self.R = gain_matrix("R", R, n)
        tail = self._adaptation(L, theta_hat0, projection, p)
        self._pack({"n": n, "p": p}, Ks=self.Ks, lam=self.lam, lam_f=self.lam_f, R=self.R, **tail)
        self.p = p
        self.z0 = self.state_vector(theta_hat=self.adaptation.z0)  # the filters start at 0

    def initial_state(self, q0, dq0) -> np.ndarray:
        """z0 with W_a = Y_M(q0, dq0), so tau_f = W theta holds from t = 0."""
        n = self.model.n
        q0 = np.asarray(q0, dtype=float)
        dq0 = np.asarray(dq0, dtype=float)
        if q0.shape != (n,) or dq0.shape != (n,):
            raise InputError(f"q0, dq0: expected {n} numbers each")
        zero = np.zeros(n)
        YM = self.model.regressor(q0, zero, zero, dq0) - self.model.regressor(q0, zero, zero, zero)
        z = self.z0.copy()
        self.split_state(z)["W_a"][:] = YM.ravel()
        return z

    def lyapunov_truth(self, plant) -> np.ndarray | None:
        true = np.ascontiguousarray(plant.dynamic_params, dtype=float)
        return true if true.shape == (self.p,) else None
