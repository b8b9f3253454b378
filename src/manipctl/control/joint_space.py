"""Joint-space set-point laws: PD + gravity (Eq. 20, 34), PID (Eq. 35, 36, 106).

The reference is joint-space: ``ref = [q_d (n), dq_d (n), ddq_d (n)]`` in rad.
Gains are full (n, n) matrices, declared in ``PD_LAYOUT`` and ``PID_LAYOUT``.
"""

from __future__ import annotations

import numpy as np

from .. import kernel_types as kt
from ..layout import (
    Block,
    LawLayout,
    integer,
    reference,
    reference_starts,
    scalar,
    sole_state,
    start,
    vec,
)
from .base import Controller, half_quadratic, kinetic, positive_scalar
from .registry import law
from .saturation import Saturation, saturate

PD_LAYOUT = LawLayout(gains=[Block("Kp", ("n", "n")), Block("Kv", ("n", "n"))])
KP, KV = PD_LAYOUT.gains_index("Kp", "Kv")
#: ``saturation`` is a Definition 1 code, or -1 for the integral of q~ itself (Eq. 35)
PID_LAYOUT = LawLayout(
    gains=[
        Block("Kp", ("n", "n")),
        Block("Ki", ("n", "n")),
        Block("Kv", ("n", "n")),
        Block("saturation", (), "int"),
        Block("level"),
    ],
    state=[Block("integral", ("n",))],  # the integral of q~ (or of s(q~))
)
I_KP, I_KI, I_KV, I_SAT, I_LEVEL = PID_LAYOUT.gains_index("Kp", "Ki", "Kv", "saturation", "level")
sole_state(PID_LAYOUT, "integral")  # the law reads z and writes dz whole


@kt.jit(cache=True, inline="always")
def _pd_terms(q, dq, ref, Kp, Kv, u):
    """u <- u - Kp (q - q_d) - Kv dq, with Kp, Kv flat (n*n,) row-major."""
    n = q.shape[0]
    rp, _, _ = reference_starts(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Kp[i * n + j] * (q[j] - ref[rp + j]) + Kv[i * n + j] * dq[j]
        u[i] -= acc


@kt.kernel(kt.LAW_SIG, uses=("gravity",), cache=True, error_model="numpy", _nrt=False)
def pd_gravity_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """PD plus gravity, Eq. 20: u = -Kv dq - Kp q~ + g^(q) (gains: PD_LAYOUT)."""
    model[kt.GRAVITY](q, mp, u)  # g^(q) from the controller's own model
    _pd_terms(q, dq, ref, vec(gains, gains, KP), vec(gains, gains, KV), u)  # Eq. 20


@kt.kernel(kt.LAW_SIG, uses=("gravity",), cache=True, error_model="numpy", _nrt=False)
def pd_desired_gravity_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """PD plus desired gravity, Eq. 34: u = -Kv dq - Kp q~ + g^(q_d) (gains: PD_LAYOUT)."""
    model[kt.GRAVITY](reference(ref, q.shape[0])[0], mp, u)  # g^(q_d): computable off-line
    _pd_terms(q, dq, ref, vec(gains, gains, KP), vec(gains, gains, KV), u)  # Eq. 34


@kt.kernel(kt.LYAPUNOV_SIG, uses=("inertia",), cache=True, error_model="numpy")
def pd_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """Eq. 22: V = 1/2 dq^T M(q) dq + 1/2 q~^T Kp q~, with the true M."""
    return kinetic(plant, pp, q, dq) + half_quadratic(q, reference(ref, q.shape[0])[0], gains, start(gains, KP))


@kt.kernel(None, cache=True, error_model="numpy", _nrt=False)  # with_gravity: a runtime flag
def _pid(q, dq, z, ref, gains, model, mp, u, dz, with_gravity):
    # gains: PID_LAYOUT; a saturation code < 0 means the integral of q~ itself
    n = q.shape[0]
    kind = integer(gains, I_SAT)
    level = scalar(gains, I_LEVEL)
    Ki = vec(gains, gains, I_KI)
    integral, d_integral = z, dz  # the sole state block (sole_state above)
    rp, _, _ = reference_starts(n)
    if with_gravity:
        model[kt.GRAVITY](q, mp, u)
    else:
        for i in range(n):
            u[i] = 0.0
    _pd_terms(q, dq, ref, vec(gains, gains, I_KP), vec(gains, gains, I_KV), u)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Ki[i * n + j] * integral[j]
        u[i] -= acc  # - Ki * integral
        e = q[i] - ref[rp + i]
        d_integral[i] = e if kind < 0 else saturate(kind, level, e)


@kt.kernel(kt.LAW_SIG, uses=(), cache=True, error_model="numpy", _nrt=False)
def pid_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """PID, Eq. 35: u = -Kv dq - Kp q~ - Ki int q~ dt. z = int q~ dt."""
    _pid(q, dq, z, ref, gains, model, mp, u, dz, False)  # Eq. 35 (Eq. 36 when saturated)


@kt.kernel(kt.LAW_SIG, uses=("gravity",), cache=True, error_model="numpy", _nrt=False)
def pid_gravity_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """PID plus gravity, Eq. 106: u = -Kv dq - Kp q~ - Ki int q~ dt + g^(q)."""
    _pid(q, dq, z, ref, gains, model, mp, u, dz, True)  # Eq. 106


@law("pd-gravity", required=("Kp", "Kv"))
class PDGravity(Controller):
    """PD plus gravity, Eq. 20: ``u = -Kv dq - Kp (q - q_d) + g^(q)``.

    With a wrong ``model`` (e.g. ``arm.scaled(1.1, [...])``) g^ is that model's
    gravity, and the arm settles with an offset (Fig. 15).

    Parameters
    ----------
    model : Robot
        The controller's model of the arm (its gravity is used).
    Kp, Kv : scalar, (n,) or (n, n)
        Symmetric positive definite gains, N m/rad and N m s/rad.
    """

    law_kernel = staticmethod(pd_gravity_law)
    lyapunov_kernel = staticmethod(pd_lyapunov)
    layout = PD_LAYOUT
    equation = "Eq. 20"
    name = "pd-gravity"

    def __init__(self, model, Kp, Kv):
        super().__init__(model)
        self._pack({"n": model.n}, **self._gains(model.n, Kp=Kp, Kv=Kv))

    def lyapunov_valid(self, plant) -> bool:
        # Eq. 25 needs g^ = g; otherwise V of Eq. 22 may rise.
        return _same_gravity(self.model, plant)


@law("pd-desired-gravity", required=("Kp", "Kv"))
class PDDesiredGravity(PDGravity):
    """PD plus desired gravity, Eq. 34: ``u = -Kv dq - Kp (q - q_d) + g^(q_d)``.

    The gravity term is a constant, computable off-line.
    """

    law_kernel = staticmethod(pd_desired_gravity_law)
    lyapunov_kernel = None  # Eq. 22 is not a Lyapunov function for Eq. 34
    equation = "Eq. 34"
    name = "pd-desired-gravity"


@law("pid", required=("Kp", "Ki", "Kv"))
class PID(Controller):
    """PID, Eq. 35: ``u = -Kv dq - Kp q~ - Ki int q~ dt`` (no gravity term).

    The state is ``integral`` (n,), rad s. Locally asymptotically stable only.
    """

    law_kernel = staticmethod(pid_law)
    layout = PID_LAYOUT
    equation = "Eq. 35"
    name = "pid"
    _saturation = None

    def __init__(self, model, Kp, Ki, Kv, saturation: str | None = None, level: float = 1.0):
        super().__init__(model)
        n = model.n
        self._gains(n, Kp=Kp, Ki=Ki, Kv=Kv)
        if saturation is None:  # the integral of q~ itself (Eq. 35)
            kind = -1
            self.level = positive_scalar("level", level)
        else:  # Eq. 36: a saturation of Definition 1
            sat = Saturation(saturation, level)
            kind, self.level = sat.code, sat.level
        self.saturation = saturation
        self._pack(
            {"n": n}, Kp=self.Kp, Ki=self.Ki, Kv=self.Kv, saturation=kind, level=self.level
        )
        self.z0 = np.zeros(n)


@law("saturated-pid", required=("Kp", "Ki", "Kv"), optional=("saturation", "level"))
class SaturatedPID(PID):
    """Saturated-integral PID, Eq. 36: ``u = -Kv dq - Kp q~ - Ki int s(q~) dt``.

    ``s`` is a saturation of Definition 1 (``"tanh"`` or ``"flat"``) with level
    ``level`` rad.
    """

    equation = "Eq. 36"
    name = "saturated-pid"

    def __init__(self, model, Kp, Ki, Kv, saturation: str = "tanh", level: float = 0.1):
        super().__init__(model, Kp, Ki, Kv, saturation=saturation, level=level)


@law("pid-gravity", required=("Kp", "Ki", "Kv"))
class PIDGravity(PID):
    """PID plus gravity, Eq. 106: ``u = -Kv dq - Kp q~ - Ki int q~ dt + g^(q)``."""

    law_kernel = staticmethod(pid_gravity_law)
    equation = "Eq. 106"
    name = "pid-gravity"


def _same_gravity(model, plant) -> bool:
    a, b = np.asarray(model.gravity_params), np.asarray(plant.gravity_params)
    # another robot class may parameterize gravity otherwise: then not comparable
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-12, atol=0))


def _same_kinematics(model, plant) -> bool:
    """Whether the model's kinematic parameters are the plant's (to 1e-12); another
    robot class, whose parameters are not comparable, is not."""
    try:
        return bool(np.allclose(model.kinematic_params, plant.kinematic_params, rtol=1e-12, atol=0))
    except ValueError:
        return False
