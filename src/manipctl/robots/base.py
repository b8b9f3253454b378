"""The Robot contract: names, shapes and units of every method.

A robot has ``n`` joints and ``m`` task coordinates. Its dynamics (Eq. 3) are::

    M(q) ddq + C(q, dq) dq + D(q) dq + g(q) = u

Every method takes NumPy arrays (anything ``np.asarray`` accepts) and returns new
arrays. ``KernelRobot`` implements all of them on top of the fifteen compiled model
kernels listed in :mod:`manipctl.kernel_types`, so the NumPy face of a robot and
the compiled simulator share one implementation of every equation.

A model is immutable: ``robot.replace(m1=5.5)`` returns a new one. That is how a
controller gets a wrong model of the plant.
"""

from __future__ import annotations

import threading
from typing import Protocol, runtime_checkable

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError


@runtime_checkable
class Robot(Protocol):
    """What every robot provides (see the module docstring for the equations)."""

    n: int
    m: int

    def inertia(self, q) -> np.ndarray: ...  # (n,) rad -> (n, n) kg m^2
    def coriolis(self, q, dq) -> np.ndarray: ...  # -> (n, n), Christoffel form
    def damping(self, q) -> np.ndarray: ...  # -> (n, n) N m s/rad
    def gravity(self, q) -> np.ndarray: ...  # -> (n,) N m
    def fkine(self, q) -> np.ndarray: ...  # -> (m,) m
    def jacobian(self, q) -> np.ndarray: ...  # -> (m, n)
    def regressor(self, q, dq, dq_r, ddq_r) -> np.ndarray: ...  # -> (n, p_d)
    def kinematic_regressor(self, q, dq) -> np.ndarray: ...  # -> (m, p_k)
    def gravity_regressor(self, q) -> np.ndarray: ...  # -> (n, p_g)
    def kinematic_regressor_dot(self, q, dq, v) -> np.ndarray: ...  # -> (m, p_k)
    def forward_dynamics(self, q, dq, u) -> np.ndarray: ...  # -> ddq (n,) rad/s^2
    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray: ...  # -> u (n,) N m
    def bias(self, q, dq) -> np.ndarray: ...  # -> C dq + D dq + g (+ dry friction) (n,) N m
    def joint_friction(self, dq) -> np.ndarray: ...  # -> the dry friction (n,) N m
    def regressor_products(self, q, dq, dq_r, ddq_r, theta, s) -> tuple: ...  # Y theta, Y^T s
    def estimated_jacobian(self, q, dq, theta_k, dtheta_k) -> tuple: ...  # Ĵ, dĴ/dt

    @property
    def dynamic_params(self) -> np.ndarray: ...  # (p_d,)

    @property
    def kinematic_params(self) -> np.ndarray: ...  # (p_k,)

    @property
    def gravity_params(self) -> np.ndarray: ...  # (p_g,)


#: what a robot may offer beyond the Robot contract; each robot states its own in
#: ``capabilities`` (never probed with hasattr):
CAPABILITIES = {
    "inverse_kinematics": "closed-form x -> q (inverse_kinematics(x, elbow), reachable(x))",
    "planar_links": "a planar arm in the world x-y plane, joints about z: link_lengths() (n,) m "
    "(the arm drawings, the camera model of the visual law)",
    "back_project": "an image point -> q (back_project(pixel)), for a camera's view of the arm",
    "depth": "the camera depth of the tip (depth(q))",
    "joint_limits": "joint_limits() -> (lower (n,), upper (n,)) rad",
    "velocity_limits": "velocity_limits() -> (n,) rad/s",
    "friction": "joint friction and rotor inertia: friction (a dict of (n,) arrays), "
    "with_friction(...), the Coulomb and rotor columns of parametrized(..., friction=, armature=)",
}


def delegated(holder: str, name: str) -> property:
    """A read-only attribute forwarded to ``self.<holder>.<name>`` (for robots that
    wrap another: the approximate-Jacobian model, the arm behind a camera)."""
    return property(lambda self: getattr(getattr(self, holder), name), doc=f"{holder}.{name}")


def _vec(name: str, value, size: int) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.shape != (size,):
        raise InputError(f"{name}: expected shape ({size},), got {arr.shape}")
    return arr


def frozen(params) -> np.ndarray:
    """``params`` as a read-only float64 vector of its own: a robot's model, which
    nothing writes (the kernels' scratch lives in each loop's :meth:`make_data`)."""
    p = np.array(params, dtype=np.float64).reshape(-1)
    p.flags.writeable = False
    return p


def same_model(a, b) -> bool:
    """Whether robots a and b are one model: the same kernels and the same parameters
    (a controller that knows its plant exactly: one data may serve both, and a law's
    cancellation is exact)."""
    if a is b:
        return True
    pa, pb = np.asarray(a.params), np.asarray(b.params)
    return (type(a) is type(b) and tuple(a.kernels) == tuple(b.kernels)
            and pa.shape == pb.shape and bool(np.array_equal(pa, pb)))  # fmt: skip


class KernelRobot:
    """A robot whose model is a tuple of compiled kernels plus a parameter vector.

    Subclasses set ``n``, ``m``, ``p_d``, ``p_k``, ``p_g`` and provide ``kernels``
    (the model tuple of :mod:`manipctl.kernel_types`) and ``params`` (a read-only
    float64 vector). Everything else is derived here.
    """

    n: int
    m: int
    p_d: int
    p_k: int
    p_g: int
    kernels: tuple
    params: np.ndarray
    #: True when every kernel is numba-compiled (the simulator can run it natively).
    compiled: bool = True
    #: the optional abilities of this robot (keys of ``CAPABILITIES``)
    capabilities: frozenset = frozenset()
    #: the physical parameters ``replace`` accepts by name (e.g. "m1"); may be empty
    param_names: tuple = ()

    @property
    def kinematic_rows(self) -> int:
        """Rows of the kinematic regressor Y_k and of Ĵ: the task's (m); a robot
        whose task has rows that do not depend on theta_k says fewer."""
        return self.m

    def make_data(self) -> np.ndarray:
        """The data of one loop: a private, writable copy of ``params`` (the model,
        read-only), which the kernels take as their ``p`` and may use as scratch
        (:mod:`manipctl.robots.chain` keeps its kinematics there). Every simulation,
        batch member, step controller and thread takes its own; two never share one
        (within one loop, a plant and a law's model that are one model, the same
        kernels and numbers, take one: ``simulate.loop_pieces``). (Pinocchio's Model
        and Data, with the data holding the model's numbers.)"""
        return np.array(self.params, dtype=np.float64)

    #: the name loops used before make_data
    kernel_params = make_data

    def thread_data(self) -> np.ndarray:
        """This thread's data (:meth:`make_data`, made at its first call), for the
        NumPy methods below: the robot itself is never written, and two threads
        calling it never share scratch."""
        cache = self.__dict__.get("_data_by_thread")
        if cache is None:
            cache = {}
            object.__setattr__(self, "_data_by_thread", cache)  # (frozen dataclasses too)
        tid = threading.get_ident()
        data = cache.get(tid)
        if data is None:
            data = cache[tid] = self.make_data()
        return data

    def records(self, result) -> dict:
        """What this plant adds to a run's ``extra`` (arrays per sample of
        ``result``): none here; a contact plant records its contact
        (:class:`manipctl.robots.contact.ContactRobot`)."""
        return {}

    def has(self, capability: str) -> bool:
        """Whether this robot offers ``capability`` (one of ``CAPABILITIES``)."""
        if capability not in CAPABILITIES:
            raise InputError(
                f"capability: expected one of {', '.join(CAPABILITIES)}, got {capability!r}"
            )
        return capability in self.capabilities

    # -- dynamics ---------------------------------------------------------------
    def inertia(self, q) -> np.ndarray:
        """Inertia matrix M(q), (n, n) kg m^2, for q (n,) rad."""
        out = np.empty((self.n, self.n))
        self.kernels[kt.INERTIA](_vec("q", q, self.n), self.thread_data(), out)
        return out

    def coriolis(self, q, dq) -> np.ndarray:
        """Coriolis and centripetal matrix C(q, dq), (n, n), Christoffel form (Eq. 6)."""
        out = np.empty((self.n, self.n))
        self.kernels[kt.CORIOLIS](_vec("q", q, self.n), _vec("dq", dq, self.n), self.thread_data(), out)
        return out

    def damping(self, q) -> np.ndarray:
        """Viscous damping matrix D(q), (n, n) N m s/rad."""
        out = np.empty((self.n, self.n))
        self.kernels[kt.DAMPING](_vec("q", q, self.n), self.thread_data(), out)
        return out

    def gravity(self, q) -> np.ndarray:
        """Gravity torque g(q), (n,) N m."""
        out = np.empty(self.n)
        self.kernels[kt.GRAVITY](_vec("q", q, self.n), self.thread_data(), out)
        return out

    def forward_dynamics(self, q, dq, u) -> np.ndarray:
        """Joint acceleration ddq (n,) rad/s^2 from Eq. 3 for torque u (n,) N m (the
        simulator's own kernel: the articulated-body algorithm for a URDF arm)."""
        out = np.empty(self.n)
        self.kernels[kt.FORWARD_DYNAMICS](
            _vec("q", q, self.n), _vec("dq", dq, self.n), _vec("u", u, self.n), self.thread_data(), out
        )
        return out

    def bias(self, q, dq) -> np.ndarray:
        """C(q, dq) dq + D dq + g(q), (n,) N m: the torque at zero acceleration."""
        out = np.empty(self.n)
        self.kernels[kt.BIAS](_vec("q", q, self.n), _vec("dq", dq, self.n), self.thread_data(), out)
        return out

    def regressor_products(self, q, dq, dq_r, ddq_r, theta, s) -> tuple[np.ndarray, np.ndarray]:
        """(Y theta (n,), Y^T s (p_d,)) with Y = regressor(q, dq, dq_r, ddq_r), Eq. 45,
        computed without Y (what the adaptive laws use)."""
        tau = np.empty(self.n)
        w = np.empty(self.p_d)
        self.kernels[kt.REGRESSOR_PRODUCTS](
            _vec("q", q, self.n), _vec("dq", dq, self.n), _vec("dq_r", dq_r, self.n),
            _vec("ddq_r", ddq_r, self.n), _vec("theta", theta, self.p_d), _vec("s", s, self.n),
            self.thread_data(), tau, w,
        )  # fmt: skip
        return tau, w

    def implicit_damping_data(self, h: float) -> np.ndarray | None:
        """The data (:meth:`make_data`) with which the FORWARD_DYNAMICS kernel solves
        (M + h D) ddq = u - C dq - D dq - g instead of Eq. 3: the joint damping D taken
        implicitly over a step of h s, as Drake's discrete plant and MuJoCo's Euler
        take it (``plant_scheme="euler"``). None where this robot's data cannot carry
        it (here: the closed forms have no rotor inertia to add h D to)."""
        return None

    def joint_friction(self, dq) -> np.ndarray:
        """(n,) N m: the dry (Coulomb, Stribeck) friction at dq; none on this robot
        (:meth:`manipctl.robots.urdf.UrdfRobot.with_friction` gives an arm some)."""
        _vec("dq", dq, self.n)
        return np.zeros(self.n)

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """Torque u (n,) N m that produces ddq (n,) rad/s^2 at (q, dq), Eq. 3 (with
        the rotor inertia in M and the dry friction of :meth:`joint_friction`)."""
        q = _vec("q", q, self.n)
        dq = _vec("dq", dq, self.n)
        ddq = _vec("ddq", ddq, self.n)
        return (
            self.inertia(q) @ ddq + (self.coriolis(q, dq) + self.damping(q)) @ dq + self.gravity(q)
            + self.joint_friction(dq)
        )

    # -- kinematics -------------------------------------------------------------
    def fkine(self, q) -> np.ndarray:
        """Task-space position x = h(q), (m,) m (Eq. 13)."""
        out = np.empty(self.m)
        self.kernels[kt.FKINE](_vec("q", q, self.n), self.thread_data(), out)
        return out

    def jacobian(self, q) -> np.ndarray:
        """Jacobian J(q), (m, n), with dx = J dq (Eq. 14)."""
        out = np.empty((self.m, self.n))
        self.kernels[kt.JACOBIAN](_vec("q", q, self.n), self.thread_data(), out)
        return out

    def jacobians(self, qs) -> np.ndarray:
        """J at N states: ``qs`` (N, n) rad -> (N, m, n), one data buffer for all (what
        a metric over a recorded run needs: no per-sample lookups)."""
        qs = np.ascontiguousarray(qs, dtype=np.float64)
        if qs.ndim != 2 or qs.shape[1] != self.n:
            raise InputError(f"qs: expected shape (N, {self.n}), got {qs.shape}")
        out = np.empty((qs.shape[0], self.m, self.n))
        data, jac = self.thread_data(), self.kernels[kt.JACOBIAN]
        for k in range(qs.shape[0]):
            jac(qs[k], data, out[k])
        return out

    # -- regressors -------------------------------------------------------------
    def regressor(self, q, dq, dq_r, ddq_r) -> np.ndarray:
        """Slotine-Li regressor Y (n, p_d), Eq. 45:
        ``Y @ dynamic_params = M ddq_r + C(q, dq) dq_r + D dq_r + g``."""
        out = np.empty((self.n, self.p_d))
        self.kernels[kt.REGRESSOR](
            _vec("q", q, self.n),
            _vec("dq", dq, self.n),
            _vec("dq_r", dq_r, self.n),
            _vec("ddq_r", ddq_r, self.n),
            self.thread_data(),
            out,
        )
        return out

    def kinematic_regressor(self, q, dq) -> np.ndarray:
        """Kinematic regressor Y_k (m, p_k), Eq. 16: ``Y_k @ kinematic_params = J dq``."""
        out = np.empty((self.kinematic_rows, self.p_k))
        self.kernels[kt.KINEMATIC_REGRESSOR](
            _vec("q", q, self.n), _vec("dq", dq, self.n), self.thread_data(), out
        )
        return out

    def gravity_regressor(self, q) -> np.ndarray:
        """Gravity regressor Z (n, p_g), Eq. 69: ``Z @ gravity_params = g(q)``."""
        out = np.empty((self.n, self.p_g))
        self.kernels[kt.GRAVITY_REGRESSOR](_vec("q", q, self.n), self.thread_data(), out)
        return out

    def estimated_jacobian(self, q, dq, theta_k, dtheta_k) -> tuple[np.ndarray, np.ndarray]:
        """(Ĵ (m, n), dĴ/dt (m, n)) for kinematic parameters ``theta_k`` (p_k,) moving
        at ``dtheta_k``: Ĵ v = Y_k(q, v) theta_k, and the rate along dq (Eq. 84)."""
        Jh = np.empty((self.kinematic_rows, self.n))
        Jd = np.empty((self.kinematic_rows, self.n))
        self.kernels[kt.ESTIMATED_JACOBIAN](
            _vec("q", q, self.n), _vec("dq", dq, self.n), _vec("theta_k", theta_k, self.p_k),
            _vec("dtheta_k", dtheta_k, self.p_k), self.thread_data(), Jh, Jd,
        )  # fmt: skip
        return Jh, Jd

    def kinematic_regressor_dot(self, q, dq, v) -> np.ndarray:
        """d/dt Y_k(q, v) (m, p_k) along dq with v held (1/s times Y_k's units):
        ``d/dt [J(q, theta_k) v] = kinematic_regressor_dot(q, dq, v) @ theta_k``
        for a constant v and theta_k (the d/dt J^-1 of Eq. 84)."""
        out = np.empty((self.kinematic_rows, self.p_k))
        self.kernels[kt.KINEMATIC_REGRESSOR_DOT](
            _vec("q", q, self.n), _vec("dq", dq, self.n), _vec("v", v, self.n), self.thread_data(), out
        )
        return out
