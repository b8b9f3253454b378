"""Task-space laws: task PD + gravity (Eq. 28, sign per ERRATA.md).

The reference is task-space: ``ref = [x_d (m), dx_d (m), ddx_d (m)]`` in metres.
``x`` and ``dx`` are the measured task-space position and velocity.
"""

from __future__ import annotations

from .. import kernel_types as kt
from ..layout import Block, LawLayout, mat, reference, reference_starts, start, vec
from .base import Controller, half_quadratic, kinetic
from .joint_space import _same_gravity, _same_kinematics
from .registry import law

TASK_PD_LAYOUT = LawLayout(
    gains=[Block("Kp", ("m", "m")), Block("Kv", ("m", "m"))], work=[Block("J", ("m", "n"))]
)
KP, KV = TASK_PD_LAYOUT.gains_index("Kp", "Kv")
W_J = TASK_PD_LAYOUT.work_index("J")


@kt.kernel(kt.LAW_SIG, uses=("gravity", "jacobian"), cache=True, error_model="numpy", _nrt=False)
def task_pd_gravity_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Task-space PD plus gravity, Eq. 28 (corrected): u = -J^T (Kv x~' + Kp x~) + g^(q).

    gains and work: TASK_PD_LAYOUT.
    """
    n = q.shape[0]
    m = x.shape[0]
    Kp = vec(gains, gains, KP)
    Kv = vec(gains, gains, KV)
    J = mat(work, gains, W_J, m, n)  # scratch: nothing allocated per call
    model[kt.JACOBIAN](q, mp, J)
    model[kt.GRAVITY](q, mp, u)
    rp, rv, _ = reference_starts(m)
    for i in range(m):
        f = 0.0  # f = Kv (dx - dx_d) + Kp (x - x_d)
        for j in range(m):
            f += Kv[i * m + j] * (dx[j] - ref[rv + j]) + Kp[i * m + j] * (x[j] - ref[rp + j])
        for k in range(n):
            u[k] -= J[i, k] * f  # Eq. 28: -J^T f


@kt.kernel(kt.LYAPUNOV_SIG, uses=("inertia",), cache=True, error_model="numpy")
def task_pd_lyapunov(t, q, dq, x, dx, z, ref, gains, plant, pp, truth):
    """Eq. 30: V = 1/2 dq^T M(q) dq + 1/2 x~^T Kp x~, with the true M."""
    return kinetic(plant, pp, q, dq) + half_quadratic(x, reference(ref, x.shape[0])[0], gains, start(gains, KP))


@law("task-pd-gravity", required=("Kp", "Kv"))
class TaskPDGravity(Controller):
    """Task-space PD plus gravity, Eq. 28 with the sign of ERRATA.md::

        u = -J^T(q) (Kv (dx - dx_d) + Kp (x - x_d)) + g^(q)

    ``J`` and ``g^`` come from the controller's model; ``x``, ``dx`` are measured.

    Parameters
    ----------
    model : Robot
    Kp, Kv : scalar, (m,) or (m, m)
        Symmetric positive definite gains, N/m and N s/m.
    """

    law_kernel = staticmethod(task_pd_gravity_law)
    layout = TASK_PD_LAYOUT
    lyapunov_kernel = staticmethod(task_pd_lyapunov)
    space = "task"
    needs_measurement = True
    equation = "Eq. 28"
    name = "task-pd-gravity"

    def __init__(self, model, Kp, Kv):
        super().__init__(model)
        self._pack({"n": model.n, "m": model.m}, **self._gains(model.m, Kp=Kp, Kv=Kv))

    def lyapunov_valid(self, plant) -> bool:
        return _same_kinematics(self.model, plant) and _same_gravity(self.model, plant)
