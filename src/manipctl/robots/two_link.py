"""The chapter's two-link planar arm: Fig. 1, Table 1, Appendix 2, Examples 1-4.

Uniform rods (ERRATA.md): the factor 4/3 in M(q) is the rod's inertia about its
joint. ``q1`` is measured from the horizontal x axis, ``q2`` relative to link 1,
gravity acts along -y. The task space is the tip position (x, y) in metres.

The parameter vector ``p`` handed to the kernels is, in this order::

    p = [m1, m2, l1, l2, lc1, lc2, d1, d2, g]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from dataclasses import replace as _dc_replace

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from .base import KernelRobot, frozen

PARAM_NAMES = ("m1", "m2", "l1", "l2", "lc1", "lc2", "d1", "d2", "g")
M1, M2, L1, L2, LC1, LC2, D1, D2, G = range(9)


@kt.jit(cache=True, inline="always")
def _M(q, p):
    # Eq. 113: (M11, M12, M22)
    h = p[M2] * p[L1] * p[LC2]
    c2 = math.cos(q[1])
    m22 = 4.0 / 3.0 * p[M2] * p[LC2] ** 2
    return 4.0 / 3.0 * p[M1] * p[LC1] ** 2 + m22 + p[M2] * p[L1] ** 2 + 2.0 * h * c2, m22 + h * c2, m22


@kt.kernel(kt.Q_P_MAT, cache=True, error_model="numpy", _nrt=False)
def _inertia(q, p, M):
    M[0, 0], M[0, 1], M[1, 1] = _M(q, p)
    M[1, 0] = M[0, 1]


@kt.jit(cache=True, inline="always")
def _C(q, dq, p):
    # Eq. 114 (Christoffel form, Eq. 6): (C11, C12, C21, C22)
    h = p[M2] * p[L1] * p[LC2] * math.sin(q[1])
    return -h * dq[1], -h * (dq[0] + dq[1]), h * dq[0], 0.0


@kt.kernel(kt.Q_DQ_P_MAT, cache=True, error_model="numpy", _nrt=False)
def _coriolis(q, dq, p, C):
    C[0, 0], C[0, 1], C[1, 0], C[1, 1] = _C(q, dq, p)


@kt.kernel(kt.Q_P_MAT, cache=True, error_model="numpy", _nrt=False)
def _damping(q, p, D):
    # Eq. 4: D = diag(D11, D22)
    D[0, 0] = p[D1]
    D[0, 1] = 0.0
    D[1, 0] = 0.0
    D[1, 1] = p[D2]


@kt.jit(cache=True, inline="always")
def _g(q, p):
    # Eq. 115
    c12 = math.cos(q[0] + q[1])
    return (
        (p[M1] * p[LC1] + p[M2] * p[L1]) * p[G] * math.cos(q[0]) + p[M2] * p[LC2] * p[G] * c12,
        p[M2] * p[LC2] * p[G] * c12,
    )


@kt.kernel(kt.Q_P_VEC, cache=True, error_model="numpy", _nrt=False)
def _gravity(q, p, g):
    g[0], g[1] = _g(q, p)


@kt.kernel(kt.Q_P_VEC, cache=True, error_model="numpy", _nrt=False)
def _fkine(q, p, x):
    # Eq. 17
    x[0] = p[L1] * math.cos(q[0]) + p[L2] * math.cos(q[0] + q[1])
    x[1] = p[L1] * math.sin(q[0]) + p[L2] * math.sin(q[0] + q[1])


@kt.kernel(kt.Q_P_MAT, cache=True, error_model="numpy", _nrt=False)
def _jacobian(q, p, J):
    # Eq. 18
    s1 = math.sin(q[0])
    c1 = math.cos(q[0])
    s12 = math.sin(q[0] + q[1])
    c12 = math.cos(q[0] + q[1])
    J[0, 0] = -p[L1] * s1 - p[L2] * s12
    J[0, 1] = -p[L2] * s12
    J[1, 0] = p[L1] * c1 + p[L2] * c12
    J[1, 1] = p[L2] * c12


@kt.jit(cache=True, inline="always")
def _Y(q, dq, dq_r, ddq_r):
    # Example 2 in the Slotine-Li form of Eq. 45, row by row (2 x 7):
    # Y(q, dq, dq_r, ddq_r) theta_d = M ddq_r + C(q, dq) dq_r + D dq_r + g
    c1 = math.cos(q[0])
    c2 = math.cos(q[1])
    s2 = math.sin(q[1])
    c12 = math.cos(q[0] + q[1])
    return (
        ddq_r[0],
        ddq_r[1],
        c2 * (2.0 * ddq_r[0] + ddq_r[1]) - s2 * (dq[1] * dq_r[0] + (dq[0] + dq[1]) * dq_r[1]),
        dq_r[0],
        0.0,
        c1,
        c12,
        0.0,
        ddq_r[0] + ddq_r[1],
        c2 * ddq_r[0] + s2 * dq[0] * dq_r[0],
        0.0,
        dq_r[1],
        0.0,
        c12,
    )


@kt.kernel(kt.REGRESSOR_SIG, cache=True, error_model="numpy", _nrt=False)
def _regressor(q, dq, dq_r, ddq_r, p, Y):
    y = _Y(q, dq, dq_r, ddq_r)
    for i in range(2):
        for j in range(7):
            Y[i, j] = y[7 * i + j]


@kt.kernel(kt.REGRESSOR_PRODUCTS_SIG, cache=True, error_model="numpy", _nrt=False)
def _regressor_products(q, dq, dq_r, ddq_r, theta, s, p, tau, w):
    # tau = Y theta, w = Y^T s from the closed-form Y (no matrix stored)
    y = _Y(q, dq, dq_r, ddq_r)
    for i in range(2):
        acc = 0.0
        for j in range(7):
            acc += y[7 * i + j] * theta[j]
        tau[i] = acc
    for j in range(7):
        acc = 0.0
        acc += y[j] * s[0]
        acc += y[7 + j] * s[1]
        w[j] = acc


@kt.kernel(kt.Q_DQ_U_P_VEC, cache=True, error_model="numpy", _nrt=False)
def _forward_dynamics(q, dq, u, p, ddq):
    # Eq. 3 solved for ddq: b = u - g - (C + D) dq, then M ddq = b by Cholesky, the
    # same operations in the same order as the generic M, C, D, g solve the
    # integrators used before this kernel existed (so every two-link run is unchanged)
    m11, m12, m22 = _M(q, p)
    c11, c12, c21, c22 = _C(q, dq, p)
    g1, g2 = _g(q, p)
    b1 = u[0] - g1
    b1 -= (c11 + p[D1]) * dq[0]
    b1 -= (c12 + 0.0) * dq[1]
    b2 = u[1] - g2
    b2 -= (c21 + 0.0) * dq[0]
    b2 -= (c22 + p[D2]) * dq[1]
    l11 = math.sqrt(m11)  # NaN (error_model numpy) or 0 where m11 <= 0: caught below
    l21 = m12 / l11
    s = m22 - l21 * l21
    if not (m11 > 0.0 and s > 0.0):  # M not positive definite: NaN stops the run
        ddq[0] = math.nan
        ddq[1] = math.nan
        return
    l22 = math.sqrt(s)
    w1 = b1 / l11
    w2 = (b2 - l21 * w1) / l22
    x2 = w2 / l22
    ddq[1] = x2
    ddq[0] = (w1 - l21 * x2) / l11


@kt.jit(cache=True, inline="always")
def _h(q, dq, p):
    # C(q, dq) dq + D dq + g
    c11, c12, c21, c22 = _C(q, dq, p)
    g1, g2 = _g(q, p)
    return (c11 + p[D1]) * dq[0] + c12 * dq[1] + g1, c21 * dq[0] + (c22 + p[D2]) * dq[1] + g2


@kt.kernel(kt.Q_DQ_P_VEC, cache=True, error_model="numpy", _nrt=False)
def _bias(q, dq, p, h):
    h[0], h[1] = _h(q, dq, p)


@kt.kernel(kt.Q_DQ_U_P_VEC, cache=True, error_model="numpy", _nrt=False)
def _inverse_dynamics(q, dq, ddq, p, tau):
    # Eq. 3 for u: M ddq + (C + D) dq + g, from the closed forms
    m11, m12, m22 = _M(q, p)
    h1, h2 = _h(q, dq, p)
    tau[0] = m11 * ddq[0] + m12 * ddq[1] + h1
    tau[1] = m12 * ddq[0] + m22 * ddq[1] + h2


@kt.kernel(kt.Q_DQ_P_MAT, cache=True, error_model="numpy", _nrt=False)
def _kinematic_regressor(q, dq, p, Yk):
    # Eq. 19: Y_k(q, dq) [L1, L2] = J(q) dq
    s1 = math.sin(q[0])
    c1 = math.cos(q[0])
    s12 = math.sin(q[0] + q[1])
    c12 = math.cos(q[0] + q[1])
    Yk[0, 0] = -s1 * dq[0]
    Yk[0, 1] = -s12 * (dq[0] + dq[1])
    Yk[1, 0] = c1 * dq[0]
    Yk[1, 1] = c12 * (dq[0] + dq[1])


@kt.kernel(kt.Q_P_MAT, cache=True, error_model="numpy", _nrt=False)
def _gravity_regressor(q, p, Z):
    # Example 4: Z(q) phi = g(q)
    c12 = math.cos(q[0] + q[1])
    Z[0, 0] = math.cos(q[0])
    Z[0, 1] = c12
    Z[1, 0] = 0.0
    Z[1, 1] = c12


@kt.kernel(kt.Q_DQ_V_P_MAT, cache=True, error_model="numpy", _nrt=False)
def _kinematic_regressor_dot(q, dq, v, p, W):
    # d/dt of Y_k(q, v) (Eq. 19) along dq, with v held: used by the d/dt J^-1 of Eq. 84
    s1 = math.sin(q[0])
    c1 = math.cos(q[0])
    s12 = math.sin(q[0] + q[1])
    c12 = math.cos(q[0] + q[1])
    w12 = dq[0] + dq[1]
    v12 = v[0] + v[1]
    W[0, 0] = -c1 * dq[0] * v[0]
    W[0, 1] = -c12 * w12 * v12
    W[1, 0] = -s1 * dq[0] * v[0]
    W[1, 1] = -s12 * w12 * v12


@kt.kernel(kt.ESTIMATED_JACOBIAN_SIG, cache=True, error_model="numpy", _nrt=False)
def _estimated_jacobian(q, dq, thk, dthk, p, Jh, Jd):
    # Ĵ e_j = Y_k(q, e_j) theta_k and its rate Ydot_k(q, dq; e_j) theta_k + Y_k(q, e_j)
    # theta_k' (Eq. 19, 84), column by column, the sums in the order k = 0, 1
    s1 = math.sin(q[0])
    c1 = math.cos(q[0])
    s12 = math.sin(q[0] + q[1])
    c12 = math.cos(q[0] + q[1])
    w12 = dq[0] + dq[1]
    for j in range(2):
        e0 = 1.0 if j == 0 else 0.0
        e1 = 1.0 - e0
        v12 = e0 + e1
        y = (-s1 * e0, -s12 * v12, c1 * e0, c12 * v12)
        yd = (-c1 * dq[0] * e0, -c12 * w12 * v12, -s1 * dq[0] * e0, -s12 * w12 * v12)
        for i in range(2):
            acc = 0.0
            acc += y[2 * i] * thk[0]
            acc += y[2 * i + 1] * thk[1]
            Jh[i, j] = acc
            acc = 0.0
            acc += yd[2 * i] * thk[0] + y[2 * i] * dthk[0]
            acc += yd[2 * i + 1] * thk[1] + y[2 * i + 1] * dthk[1]
            Jd[i, j] = acc


KERNELS = kt.model_kernels(globals(), "_")


@dataclass(frozen=True, eq=True)
class TwoLinkArm(KernelRobot):
    """The chapter's two-link planar arm. Defaults are Table 1.

    Parameters
    ----------
    m1, m2 : float, kg
        Link masses (> 0).
    l1, l2 : float, m
        Link lengths (> 0).
    lc1, lc2 : float, m
        Distance from each joint to its link's centre of mass, in (0, l].
    d1, d2 : float, N m s/rad
        Viscous joint damping (>= 0).
    g : float, m/s^2
        Gravitational acceleration, acting along -y.

    Examples
    --------
    >>> arm = TwoLinkArm()
    >>> arm.gravity([0.0, 0.0]).round(4)
    array([19.62 ,  4.905])
    >>> wrong = arm.scaled(1.1, ["m1", "m2", "l1", "l2"])  # the "measured" model
    """

    capabilities = frozenset({"inverse_kinematics", "planar_links"})
    param_names = PARAM_NAMES

    m1: float = 5.0
    m2: float = 5.0
    l1: float = 0.2
    l2: float = 0.2
    lc1: float = 0.1
    lc2: float = 0.1
    d1: float = 1.0
    d2: float = 1.0
    g: float = 9.81
    params: np.ndarray = field(init=False, repr=False, compare=False)

    n = 2
    m = 2
    p_d = 7
    p_k = 2
    p_g = 2
    kernels = KERNELS

    def __post_init__(self):
        for name in PARAM_NAMES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(
                value, (int, float, np.floating, np.integer)
            ):
                raise InputError(f"{name}: expected a real number, got {value!r}")
            if not math.isfinite(float(value)):
                raise InputError(f"{name}: expected a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("m1", "m2"):
            if getattr(self, name) <= 0:
                raise InputError(f"{name}: mass must be > 0 kg, got {getattr(self, name)}")
        for name in ("l1", "l2"):
            if getattr(self, name) <= 0:
                raise InputError(f"{name}: length must be > 0 m, got {getattr(self, name)}")
        for lc, l in (("lc1", "l1"), ("lc2", "l2")):
            if not 0 < getattr(self, lc) <= getattr(self, l):
                raise InputError(
                    f"{lc}: expected a value in (0, {l}] = (0, {getattr(self, l)}] m, "
                    f"got {getattr(self, lc)}"
                )
        for name in ("d1", "d2"):
            if getattr(self, name) < 0:
                raise InputError(
                    f"{name}: damping must be >= 0 N m s/rad, got {getattr(self, name)}"
                )
        object.__setattr__(self, "params", frozen([getattr(self, k) for k in PARAM_NAMES]))

    # -- models -------------------------------------------------------------------
    def replace(self, **changes) -> TwoLinkArm:
        """A new arm with some parameters changed, e.g. ``arm.replace(l1=0.22)``."""
        unknown = set(changes) - set(PARAM_NAMES)
        if unknown:
            raise InputError(
                f"{sorted(unknown)[0]}: unknown TwoLinkArm parameter; expected one of "
                f"{', '.join(PARAM_NAMES)}"
            )
        return _dc_replace(self, **changes)

    def scaled(self, factor: float, names) -> TwoLinkArm:
        """The "measured" model of the mismatch experiments: each named parameter
        multiplied by ``factor`` (Figs. 15-19 use 1.1 on m1, m2, l1, l2)."""
        if isinstance(names, str):
            names = [names]
        for k in names:
            if k not in PARAM_NAMES:
                raise InputError(f"names: unknown parameter {k!r}; expected some of {', '.join(PARAM_NAMES)}")
        return self.replace(**{k: getattr(self, k) * float(factor) for k in names})

    def as_dict(self) -> dict:
        """The parameters as a plain dict (for metrics.json)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name in PARAM_NAMES}

    # -- parameter vectors ----------------------------------------------------------
    @property
    def dynamic_params(self) -> np.ndarray:
        """theta_d of Example 2, (7,): [4/3 m1 lc1^2 + 4/3 m2 lc2^2 + m2 l1^2,
        4/3 m2 lc2^2, m2 l1 lc2, d1, d2, (m1 lc1 + m2 l1) g, m2 lc2 g]."""
        m1, m2, l1, lc1, lc2, g = self.m1, self.m2, self.l1, self.lc1, self.lc2, self.g
        return np.array(
            [
                4 / 3 * m1 * lc1**2 + 4 / 3 * m2 * lc2**2 + m2 * l1**2,
                4 / 3 * m2 * lc2**2,
                m2 * l1 * lc2,
                self.d1,
                self.d2,
                (m1 * lc1 + m2 * l1) * g,
                m2 * lc2 * g,
            ]
        )

    @property
    def kinematic_params(self) -> np.ndarray:
        """theta_k of Example 3 / Eq. 19, (2,): [l1, l2] m."""
        return np.array([self.l1, self.l2])

    @property
    def gravity_params(self) -> np.ndarray:
        """phi of Example 4, (2,): [(m1 lc1 + m2 l1) g, m2 lc2 g] N m."""
        return np.array(
            [(self.m1 * self.lc1 + self.m2 * self.l1) * self.g, self.m2 * self.lc2 * self.g]
        )

    # -- kinematics -----------------------------------------------------------------
    def link_lengths(self) -> np.ndarray:
        """[l1, l2] m (the ``planar_links`` capability)."""
        return np.array([self.l1, self.l2])

    def inverse_kinematics(self, x, elbow: str = "up") -> np.ndarray:
        """Joint angles q (2,) rad that put the tip at x (2,) m.

        ``elbow="up"`` puts the elbow on the counter-clockwise side of the line from
        the base to the tip (q2 <= 0); ``"down"`` on the clockwise side (q2 >= 0).
        Raises ``ValueError`` if x is out of reach.
        """
        if elbow not in ("up", "down"):
            raise InputError(f"elbow: expected 'up' or 'down', got {elbow!r}")
        x = np.asarray(x, dtype=float)
        if x.shape != (2,) or not np.all(np.isfinite(x)):
            raise InputError(f"x: expected 2 finite numbers (m), got {x.tolist()}")
        r2 = float(x @ x)
        c2 = (r2 - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        tol = 1e-12
        if c2 > 1 + tol or c2 < -1 - tol:
            r = math.sqrt(r2)
            raise InputError(
                f"x: {x.tolist()} is out of reach (|x| = {r:.4g} m, the arm reaches "
                f"[{abs(self.l1 - self.l2):.4g}, {self.l1 + self.l2:.4g}] m)"
            )
        c2 = min(1.0, max(-1.0, c2))
        q2 = math.acos(c2)
        if elbow == "up":
            q2 = -q2
        q1 = math.atan2(x[1], x[0]) - math.atan2(
            self.l2 * math.sin(q2), self.l1 + self.l2 * math.cos(q2)
        )
        return np.array([q1, q2])

    def reachable(self, x) -> bool:
        """Whether the tip position x (2,) m is within reach."""
        r = float(np.hypot(*np.asarray(x, dtype=float)))
        return abs(self.l1 - self.l2) - 1e-12 <= r <= self.l1 + self.l2 + 1e-12
