"""Approximate-Jacobian set-point control (Eq. 55, 70-71, 74, 75-76).

Task-space regulation from a measured end-effector position x, with an uncertain
Jacobian Ĵ(q) in place of J(q). One kernel implements the family; the options
pick the equation:

============================  ==========  ========  =========================
class (scenario law)          damping     gravity   update of phi^
============================  ==========  ========  =========================
ApproxJacobianPD (Eq. 55)     task        model     -
ApproxJacobianInverse (70-71) task        adaptive  -L Z^T (dq + alpha Ĵ^+ s)
ApproxJacobianJointDamping    joint       model     -
  (Eq. 74)
ApproxJacobianTranspose       task        adaptive  -L Z^T (dq + alpha Ĵ^T s)
  (Eq. 75-76 as printed)
ApproxJacobianTranspose       joint       adaptive  -L Z^T (dq + alpha Ĵ^T s)
  (damping="joint": Cheah 2003)
============================  ==========  ========  =========================

with ``s = s(x~)`` a saturation of Definition 1 (per coordinate) and
``x~ = x - x_d``. Task damping is ``-Ĵ^T Kv (dx - dx_d)`` with the measured task
velocity; joint damping is ``-Kv dq``. Ĵ^+ is the inverse for n = m and
``Ĵ^T (Ĵ Ĵ^T)^-1`` for n > m (ERRATA.md, Eq. 58, 71).

Ĵ is given as a Robot whose ``jacobian`` is Ĵ (e.g.
``arm.replace(l1=0.22, l2=0.18)``), that robot's bound ``.jacobian``, or a
:class:`JacobianKernel` (a compiled ``jac(q, p, J_out)`` with its parameters).
A law that needs Ĵ^+ stops the run with status ``singular`` when Ĵ loses rank.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..layout import (
    Block,
    LawLayout,
    flag,
    integer,
    mat,
    reference_starts,
    scalar,
    sole_state,
    start,
    vec,
)
from ..robots.base import KernelRobot, delegated
from .adaptation import (
    _minus_L_times,
    _no_projection,
    _project,
    _times,
    adaptation_blocks,
    attach_adaptation,
)
from .base import Controller, gain_matrix, positive_scalar
from .registry import law
from .saturation import Saturation, saturate

#: the keys of the adaptive-gravity members of the family (Eq. 70-76)
_ADAPTIVE = ("Kp", "Kv", "jacobian", "L")
_GRAVITY = ("alpha", "saturation", "level", "phi_hat0", "projection")

#: |pivot| / max|A| below this counts as singular in the in-kernel solves
SINGULAR_TOL = 1e-9
#: the work block of the singularity flag (1.0 once a solve failed), in every law
#: that inverts Ĵ
SINGULAR_FLAG = "singular"


@kt.jit(cache=True, inline="always")
def lu_solve(A, b, k, x):
    """Solve A[:k, :k] x = b[:k] by Gaussian elimination with partial pivoting, in
    place (A and b are overwritten). Returns False when a pivot falls below
    ``SINGULAR_TOL * max|A|`` (then x is NaN)."""
    scale = 0.0
    for i in range(k):
        for j in range(k):
            scale = max(scale, abs(A[i, j]))
    if not (scale > 0.0):
        for i in range(k):
            x[i] = math.nan
        return False
    for c in range(k):
        p = c
        for r in range(c + 1, k):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if not (abs(A[p, c]) > SINGULAR_TOL * scale):
            for i in range(k):
                x[i] = math.nan
            return False
        if p != c:
            for j in range(k):
                tmp = A[c, j]
                A[c, j] = A[p, j]
                A[p, j] = tmp
            tmp = b[c]
            b[c] = b[p]
            b[p] = tmp
        for r in range(c + 1, k):
            f = A[r, c] / A[c, c]
            for j in range(c, k):
                A[r, j] -= f * A[c, j]
            b[r] -= f * b[c]
    for i in range(k - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, k):
            acc -= A[i, j] * x[j]
        x[i] = acc / A[i, i]
    return True


@kt.jit(cache=True, inline="always")
def pinv_apply(Jh, v, A, rhs, w, out):
    """out (n) <- Ĵ^+ v: Ĵ^-1 v for n = m, Ĵ^T (Ĵ Ĵ^T)^-1 v for n > m. A (m, m),
    rhs, w (m) are scratch. Returns False if the solve is singular."""
    m, n = Jh.shape
    for i in range(m):
        rhs[i] = v[i]
        for j in range(m):
            if n == m:
                A[i, j] = Jh[i, j]
            else:
                acc = 0.0
                for k in range(n):
                    acc += Jh[i, k] * Jh[j, k]
                A[i, j] = acc
    ok = lu_solve(A, rhs, m, w)
    if n == m:
        for i in range(n):
            out[i] = w[i]
    else:
        for k in range(n):
            acc = 0.0
            for i in range(m):
                acc += Jh[i, k] * w[i]
            out[k] = acc
    return ok


APPROX_JACOBIAN_LAYOUT = LawLayout(
    gains=[
        Block("joint_damping", (), "flag"),  # Kv on dq (n, n) instead of on dx (m, m)
        Block("adaptive", (), "flag"),  # Z phi^ (Eq. 70, 75) instead of g^ (Eq. 55, 74)
        Block("transpose", (), "flag"),  # y = Ĵ^T s (Eq. 76) instead of Ĵ^+ s (Eq. 71)
        Block("saturation", (), "int"),
        Block("level"),
        Block("alpha"),
        Block("Kp", ("m", "m")),
        Block("Kv", ("kv", "kv")),  # kv = n with joint damping, m otherwise
        Block("jacobian", ("nJ",)),  # Ĵ's own parameters
        *adaptation_blocks(),  # p = 0 without adaptive gravity
    ],
    work=[
        Block("singular", ()),  # 1.0 once Ĵ's solve failed (simulate reports it)
        Block("f", ("m",)),
        Block("y", ("n",)),
        Block("v", ("n",)),
        Block("w", ("p",)),
        Block("tau", ("p",)),
        Block("rhs", ("m",)),
        Block("sol", ("m",)),
        Block("Jh", ("m", "n")),
        Block("A", ("m", "m")),
        Block("Z", ("n", "p")),
    ],
    state=[Block("phi_hat", ("p",))],  # p = 0 without adaptive gravity: no state
)
(J_JOINT, J_ADAPTIVE, J_TRANSPOSE, J_SAT, J_LEVEL, J_ALPHA, J_KP, J_KV, J_JAC, J_L) = (
    APPROX_JACOBIAN_LAYOUT.gains_index(
        "joint_damping", "adaptive", "transpose", "saturation", "level", "alpha", "Kp", "Kv",
        "jacobian", "L",
    )
)  # fmt: skip
sole_state(APPROX_JACOBIAN_LAYOUT, "phi_hat")  # the law reads z and writes dz whole
(JW_SINGULAR, JW_F, JW_Y, JW_V, JW_W, JW_TAU, JW_RHS, JW_SOL, JW_JH, JW_A, JW_Z) = (
    APPROX_JACOBIAN_LAYOUT.work_index(
        "singular", "f", "y", "v", "w", "tau", "rhs", "sol", "Jh", "A", "Z"
    )
)  # fmt: skip


@kt.kernel(
    kt.LAW_SIG,
    uses=("gravity", "gravity_regressor", "jacobian"),
    cache=True, error_model="numpy", _nrt=False,
)
def approx_jacobian_law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz):
    """Eq. 55 / 70-71 / 74 / 75-76 (see the module docstring for the options; gains
    and work: APPROX_JACOBIAN_LAYOUT)."""
    n = q.shape[0]
    m = x.shape[0]
    phi = z  # phi_hat, the sole state block (empty without adaptive gravity)
    p = phi.shape[0]
    # the variant (module docstring) and its gains
    joint, adaptive = flag(gains, J_JOINT), flag(gains, J_ADAPTIVE)
    transpose = flag(gains, J_TRANSPOSE)
    kind, level = integer(gains, J_SAT), scalar(gains, J_LEVEL)
    alpha, Kp, Kv = scalar(gains, J_ALPHA), vec(gains, gains, J_KP), vec(gains, gains, J_KV)
    # scratch: task force, the update's direction and rate, Ĵ's solve
    f, y, v = vec(work, gains, JW_F), vec(work, gains, JW_Y), vec(work, gains, JW_V)
    w, tau = vec(work, gains, JW_W), vec(work, gains, JW_TAU)
    rhs, sol = vec(work, gains, JW_RHS), vec(work, gains, JW_SOL)
    Jh = mat(work, gains, JW_JH, m, n)
    A = mat(work, gains, JW_A, m, m)
    Z = mat(work, gains, JW_Z, n, p)

    model[kt.JACOBIAN](q, vec(gains, gains, J_JAC), Jh)  # Ĵ(q) with its own parameters
    # f = Kp s(x~) (+ Kv x~' with task damping); rhs keeps s(x~)
    rp, rv, _ = reference_starts(m)
    for i in range(m):
        rhs[i] = saturate(kind, level, x[i] - ref[rp + i])
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += Kp[i * m + j] * rhs[j]
            if not joint:
                acc += Kv[i * m + j] * (dx[j] - ref[rv + j])
        f[i] = acc
    if adaptive:
        model[kt.GRAVITY_REGRESSOR](q, mp, Z)
        _times(Z, phi, u)  # Z phi^ (Eq. 70, 75)
    else:
        model[kt.GRAVITY](q, mp, u)  # g(q) (Eq. 55, 74)
    for k in range(n):
        acc = 0.0
        for i in range(m):
            acc += Jh[i, k] * f[i]
        u[k] -= acc  # -Ĵ^T f
        if joint:
            acc = 0.0
            for j in range(n):
                acc += Kv[k * n + j] * dq[j]
            u[k] -= acc  # -Kv dq (Eq. 74, Cheah 2003)
    if not adaptive:
        return
    # y = Ĵ^+ s (Eq. 71) or Ĵ^T s (Eq. 76)
    if transpose:
        for k in range(n):
            acc = 0.0
            for i in range(m):
                acc += Jh[i, k] * rhs[i]
            y[k] = acc
    else:
        for i in range(m):
            f[i] = rhs[i]
        if not pinv_apply(Jh, f, A, rhs, sol, y):
            work[start(gains, JW_SINGULAR)] = 1.0  # singular Ĵ: NaN goes out, the run stops
            for k in range(n):
                u[k] = math.nan
    for k in range(n):
        v[k] = dq[k] + alpha * y[k]
    _times(Z, v, w, True)
    _minus_L_times(gains, J_L, w, tau)  # Eq. 71 / 76
    _project(phi, tau, gains, J_L, dz)


@dataclass(frozen=True)
class JacobianKernel:
    """A compiled estimated Jacobian: ``kernel(q, params, J_out)`` with the
    signature ``kernel_types.Q_P_MAT``, its parameter vector, and its shape (m, n)."""

    kernel: object
    params: np.ndarray
    shape: tuple[int, int]


def jacobian_source(jacobian, model) -> JacobianKernel:
    """Resolve a user's Ĵ into a compiled kernel and its parameters, checking the shape.

    Accepts a Robot (its ``jacobian``), a Robot's bound ``.jacobian`` or a
    :class:`JacobianKernel`; a plain Python function is checked for its shape and
    then refused (it cannot run inside the compiled loop).
    """
    want = (model.m, model.n)
    if isinstance(jacobian, JacobianKernel):
        src = jacobian
    else:
        owner = getattr(jacobian, "__self__", None)
        if isinstance(owner, KernelRobot) and getattr(jacobian, "__name__", "") == "jacobian":
            jacobian = owner
        if isinstance(jacobian, KernelRobot):
            if not jacobian.compiled:
                raise InputError("jacobian: expected a robot with compiled kernels")
            src = JacobianKernel(
                jacobian.kernels[kt.JACOBIAN],
                jacobian.make_data(),  # its own data: the kernel may write scratch into it
                (jacobian.m, jacobian.n),
            )
        elif callable(jacobian):
            try:
                shape = np.shape(jacobian(np.zeros(model.n)))
            except Exception as exc:  # noqa: BLE001 - any failure of user code
                raise InputError(f"jacobian: calling it at q = 0 failed: {exc}") from None
            if shape != want:
                raise InputError(f"jacobian: expected shape {want}, got {shape}")
            raise InputError(
                "jacobian: expected a compiled Ĵ (a Robot, its .jacobian, or a "
                "JacobianKernel); a plain Python function cannot run in the compiled loop"
            )
        else:
            raise InputError(
                f"jacobian: expected a Robot, its .jacobian or a JacobianKernel, "
                f"got {type(jacobian).__name__}"
            )
    if tuple(src.shape) != want:
        raise InputError(f"jacobian: expected shape {want}, got {tuple(src.shape)}")
    params = np.ascontiguousarray(src.params, dtype=float)
    if not np.all(np.isfinite(params)):
        raise InputError("jacobian: its parameters must be finite")
    return JacobianKernel(src.kernel, params, want)


class ModelWithJacobian(KernelRobot):
    """The controller's model with its Jacobian slot replaced by Ĵ.

    Everything else (gravity, regressors, parameters) is the base model's;
    ``jacobian(q)`` is Ĵ(q). The law passes Ĵ's own parameters from its gains.
    """

    def __init__(self, base: KernelRobot, source: JacobianKernel):
        self.base = base
        self.source = source
        self.n, self.m = base.n, base.m
        self.p_d, self.p_k, self.p_g = base.p_d, base.p_k, base.p_g
        self.capabilities, self.param_names = base.capabilities, base.param_names
        self.params = base.params
        kernels = list(base.kernels)
        kernels[kt.JACOBIAN] = source.kernel
        self.kernels = tuple(kernels)
        self.compiled = base.compiled

    dynamic_params = delegated("base", "dynamic_params")
    kinematic_params = delegated("base", "kinematic_params")
    gravity_params = delegated("base", "gravity_params")

    def as_dict(self) -> dict:
        return self.base.as_dict()

    def jacobian(self, q) -> np.ndarray:
        """Ĵ(q) (m, n)."""
        out = np.empty((self.m, self.n))
        self.source.kernel(np.ascontiguousarray(q, dtype=float), self.source.params, out)
        return out

    def jacobians(self, qs) -> np.ndarray:
        """Ĵ at N states: (N, n) -> (N, m, n)."""
        qs = np.ascontiguousarray(qs, dtype=float)
        out = np.empty((qs.shape[0], self.m, self.n))
        kern, params = self.source.kernel, self.source.params
        for k in range(qs.shape[0]):
            kern(qs[k], params, out[k])
        return out

    def __repr__(self):
        return f"ModelWithJacobian({self.base!r})"


class ApproxJacobian(Controller):
    """The approximate-Jacobian regulator family (module docstring).

    Parameters
    ----------
    model : Robot
        The controller's model: its gravity g^ (``gravity="model"``) or its gravity
        regressor Z (``gravity="adaptive"``).
    Kp : scalar, (m,) or (m, m), N/m: task stiffness on s(x~).
    Kv : N s/m on the task velocity (``damping="task"``: (m, m)) or N m s/rad on
        dq (``damping="joint"``: (n, n)).
    jacobian : Ĵ, see :func:`jacobian_source`.
    saturation, level : s(.) of Definition 1, level in m.
    damping : "task" or "joint".
    gravity : "model" or "adaptive".
    update : "inverse" (Eq. 71) or "transpose" (Eq. 76), for adaptive gravity.
    L, alpha, phi_hat0, projection : the adaptive-gravity update (L > 0 (p, p),
        alpha > 0 in 1/s for "inverse" and 1/(N s) scale for "transpose").

    State: ``phi_hat`` (p,) N m with adaptive gravity, none otherwise.
    """

    law_kernel = staticmethod(approx_jacobian_law)
    layout = APPROX_JACOBIAN_LAYOUT
    space = "task"
    needs_measurement = True
    equation = "Eq. 55"
    name = "approx-jacobian"

    def __init__(
        self,
        model,
        Kp,
        Kv,
        jacobian,
        saturation: str = "tanh",
        level: float = 0.1,
        damping: str = "task",
        gravity: str = "model",
        update: str = "inverse",
        L=None,
        alpha=None,
        phi_hat0=None,
        projection=None,
    ):
        super().__init__(model)
        n, m = model.n, model.m
        if damping not in ("task", "joint"):
            raise InputError(f"damping: expected 'task' or 'joint', got {damping!r}")
        if gravity not in ("model", "adaptive"):
            raise InputError(f"gravity: expected 'model' or 'adaptive', got {gravity!r}")
        if update not in ("inverse", "transpose"):
            raise InputError(f"update: expected 'inverse' or 'transpose', got {update!r}")
        self.damping, self.gravity_mode, self.update = damping, gravity, update
        self.sat = Saturation(saturation, level)
        self.Kp = gain_matrix("Kp", Kp, m)
        self.Kv = gain_matrix("Kv", Kv, n if damping == "joint" else m)
        self.source = jacobian_source(jacobian, model)
        self.model = ModelWithJacobian(model, self.source)
        adaptive = gravity == "adaptive"
        p = len(model.gravity_params) if adaptive else 0
        if adaptive:
            if L is None:
                raise InputError("L: missing adaptation gain for adaptive gravity")
            self.alpha = positive_scalar("alpha", 1.0 if alpha is None else alpha)
            hat0 = model.gravity_params if phi_hat0 is None else phi_hat0
            # composition: the adaptation is a part, shared with the adaptive laws
            tail = attach_adaptation(self, "phi_hat", L, hat0, projection, p)
        else:
            for name, val in (("L", L), ("alpha", alpha), ("phi_hat0", phi_hat0)):
                if val is not None:
                    raise InputError(f"{name}: only used with gravity = 'adaptive'")
            self.alpha = 0.0
            self.adaptation = self.projection = None
            tail = {"L": np.zeros((0, 0)), "Linv": np.zeros((0, 0)), "diagonal": True,
                    **_no_projection(0)}
        dims = {"n": n, "m": m, "p": p, "kv": self.Kv.shape[0], "nJ": self.source.params.size}
        self._pack(
            dims,
            joint_damping=damping == "joint",
            adaptive=adaptive,
            transpose=update == "transpose",
            saturation=self.sat.code,
            level=self.sat.level,
            alpha=self.alpha,
            Kp=self.Kp,
            Kv=self.Kv,
            jacobian=self.source.params,
            **tail,
        )
        self.singular_flag = self.work_offset(SINGULAR_FLAG)

    def lyapunov_truth(self, plant) -> np.ndarray | None:
        true = np.ascontiguousarray(plant.gravity_params, dtype=float)
        return true if true.shape == self.z0.shape else None

    def metrics(self, result, plant) -> dict:
        out = {}
        if self.adaptation is not None:
            hat = result.states["phi_hat"]
            out = self.adaptation.metrics("phi_hat", hat, plant.gravity_params, result.dz)
        out["jacobian_error_gamma"] = jacobian_gamma(plant, self.model, result.q)
        return out

    def describe(self) -> dict:
        d = super().describe()
        d.update(
            projection=None if self.projection is None else self.projection.as_dict(),
            damping=self.damping,
            gravity=self.gravity_mode,
            update=self.update if self.nz else None,
            saturation={"kind": self.sat.kind, "level": self.sat.level},
        )
        return d


def jacobian_gamma(plant, jhat_model, qs) -> float:
    """max over the states ``qs`` (N, n) of ||J^T(q) - Ĵ^T(q)|| (spectral norm, Eq. 56)."""
    qs = np.atleast_2d(qs)
    D = _jacobians(plant, qs) - _jacobians(jhat_model, qs)
    return float(np.linalg.svd(D, compute_uv=False)[:, 0].max())  # the largest singular values


def _jacobians(robot, qs) -> np.ndarray:
    """(N, m, n): a KernelRobot's in one pass (one data buffer, not one lookup a sample)."""
    if isinstance(robot, KernelRobot):
        return robot.jacobians(qs)
    return np.stack([robot.jacobian(q) for q in qs])


@law("approx-jacobian", required=("Kp", "Kv", "jacobian"), optional=("saturation", "level"))
class ApproxJacobianPD(ApproxJacobian):
    """Eq. 55: ``u = -Ĵ^T (Kp s(x~) + Kv x~') + g(q)``, task-space damping."""

    equation = "Eq. 55"
    name = "approx-jacobian"

    def __init__(self, model, Kp, Kv, jacobian, saturation="tanh", level=0.1):
        super().__init__(model, Kp, Kv, jacobian, saturation, level)


@law(
    "approx-jacobian-joint-damping",
    required=("Kp", "Kv", "jacobian"),
    optional=("saturation", "level"),
    sizes={"Kv": "joint"},
)
class ApproxJacobianJointDamping(ApproxJacobian):
    """Eq. 74 (Cheah et al. 2003): ``u = -Ĵ^T Kp s(x~) - Kv dq + g(q)``."""

    equation = "Eq. 74"
    name = "approx-jacobian-joint-damping"

    def __init__(self, model, Kp, Kv, jacobian, saturation="tanh", level=0.1):
        super().__init__(model, Kp, Kv, jacobian, saturation, level, damping="joint")


@law("approx-jacobian-adaptive-gravity-inverse", required=_ADAPTIVE, optional=_GRAVITY)
class ApproxJacobianInverse(ApproxJacobian):
    """Eq. 70-71: ``u = -Ĵ^T (Kp s(x~) + Kv x~') + Z phi^``,
    ``phi^' = -L Z^T (dq + alpha Ĵ^+ s(x~))``. Stops with status ``singular``
    where Ĵ loses rank."""

    equation = "Eq. 70-71"
    name = "approx-jacobian-adaptive-gravity-inverse"

    def __init__(self, model, Kp, Kv, jacobian, L, alpha=1.0, saturation="tanh", level=0.1,
                 phi_hat0=None, projection=None):  # fmt: skip
        super().__init__(
            model, Kp, Kv, jacobian, saturation, level, "task", "adaptive", "inverse",
            L, alpha, phi_hat0, projection,
        )  # fmt: skip


# (decorators apply from the bottom up: the plain name registers first)
@law(
    "approx-jacobian-adaptive-gravity-joint-damped",
    required=_ADAPTIVE,
    optional=_GRAVITY,
    fixed={"damping": "joint"},
    sizes={"Kv": "joint"},
)
@law("approx-jacobian-adaptive-gravity", required=_ADAPTIVE, optional=_GRAVITY)
class ApproxJacobianTranspose(ApproxJacobian):
    """Eq. 75-76, no inverse Jacobian: ``phi^' = -L Z^T (dq + alpha Ĵ^T s(x~))`` and

    - ``damping="task"`` (Eq. 75 as printed): ``u = -Ĵ^T (Kp s(x~) + Kv x~') + Z phi^``;
    - ``damping="joint"`` (Cheah et al. 2003, the sentence after Eq. 76):
      ``u = -Ĵ^T Kp s(x~) - Kv dq + Z phi^``.
    """

    equation = "Eq. 75-76"
    name = "approx-jacobian-adaptive-gravity"

    def __init__(self, model, Kp, Kv, jacobian, L, alpha=1.0, saturation="tanh", level=0.1,
                 phi_hat0=None, projection=None, damping="task"):  # fmt: skip
        super().__init__(
            model, Kp, Kv, jacobian, saturation, level, damping, "adaptive", "transpose",
            L, alpha, phi_hat0, projection,
        )  # fmt: skip
        if damping == "joint":
            self.equation = "Eq. 75-76, joint damping (Cheah 2003)"
            self.name = "approx-jacobian-adaptive-gravity-joint-damped"
