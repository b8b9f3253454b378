"""An arm that touches the world (issue 44): a rigid environment, a plane (a table or a
wall, bounded by edges or not) or a box, met by one contact point of the arm (its tip,
or a tool's point on it), as a compliant contact inside the plant's compiled forward
dynamics, so every integrator, batch run and sweep has contact (docs/contact.md).

The contact, at the point x (world, m) moving at v = J_p(q) dq (m/s)::

    d   = the penetration: for a plane, -z of x in the environment's frame, where x lies
          over the plane (within its half sizes); for a box, the depth below the nearest
          face, where x lies inside it; else no contact (d <= 0)
    n   = the outward normal there (world)
    f_n = max(0, k d - c (v . n))                 a spring and a damper, never pulling
    f_t = -mu f_n tanh(|v_t| / v_s) v_t / |v_t|   Coulomb friction, smoothed as the
                                                  joint friction is; v_t = v - (v . n) n
    F   = f_n n + f_t                             the environment's force on the arm
    tau = J_p(q)^T F                              added to the torque in Eq. 3

Its data: the robot's parameter vector, then ``ENV_SIZE`` floats of the environment
(:data:`ENV_FIELDS`), then the kernel's scratch, then where the environment starts
(the last float): the chain's kernels read their own part only."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError, number, numbers
from . import chain
from .chain import kinematics as chain_kin
from .chain.layout import SCR, scratch_size
from .urdf import UrdfRobot

_FREE = {"cache": True, "_nrt": False}
_INLINE = {"cache": True, "inline": "always", "_nrt": False}
_KERNEL = {"cache": True, "error_model": "numpy", "_nrt": False}

SHAPES = ("plane", "box")
PLANE, BOX = 0, 1
#: the environment's floats, in order: its shape code, its frame's origin (3, world)
#: and rotation (9, row-major, world from the environment's frame: a plane's normal is
#: its z axis), the half sizes (3; a plane's x and y, inf where unbounded; its third
#: unused), the stiffness k (N/m), the damping c (N s/m), the friction coefficient mu
#: and the smoothing speed v_s (m/s), then the contact point's frame spec (13,
#: ``UrdfRobot.frame_spec``)
ENV_FIELDS = (("shape", 1), ("origin", 3), ("R", 9), ("half", 3), ("stiffness", 1), ("damping", 1),
              ("friction", 1), ("v_s", 1), ("point", chain_kin.FRAME_SPEC_SIZE))  # fmt: skip
_AT = {}
_o = 0
for _k, _w in ENV_FIELDS:
    _AT[_k] = _o
    _o += _w
ENV_SIZE = _o
E_SHAPE, E_ORIGIN, E_R, E_HALF, E_K, E_C, E_MU, E_VS, E_POINT = (_AT[k] for k, _ in ENV_FIELDS)


def _scratch_size(n: int) -> int:
    """The contact kernel's scratch: R (9), x (3), F (7), tau (n), J (6 n)."""
    return 19 + 7 * n


# --- the contact, compiled ----------------------------------------------------------
@kt.jit(**_FREE)
def contact_force(x, v, env, F):
    """F (7,) <- the environment's force on the point x (3,) m moving at v (3,) m/s
    (module docstring), N, its normal part f_n and the outward normal n (3,) where the
    point is inside; returns the penetration d (m, <= 0: no contact, F = 0)."""
    o, r = E_ORIGIN, E_R
    l0, l1, l2 = 0.0, 0.0, 0.0
    for a in range(3):  # the point in the environment's frame: R^T (x - o)
        d = x[a] - env[o + a]
        l0 += env[r + 3 * a] * d
        l1 += env[r + 3 * a + 1] * d
        l2 += env[r + 3 * a + 2] * d
    for a in range(7):
        F[a] = 0.0
    h0, h1, h2 = env[E_HALF], env[E_HALF + 1], env[E_HALF + 2]
    if abs(l0) > h0 or abs(l1) > h1:
        return -1.0
    if env[E_SHAPE] == PLANE:
        depth, axis, sign = -l2, 2, 1.0
    else:
        if abs(l2) > h2:
            return -1.0
        depth, axis, sign = h0 - abs(l0), 0, 1.0 if l0 >= 0 else -1.0
        if h1 - abs(l1) < depth:
            depth, axis, sign = h1 - abs(l1), 1, 1.0 if l1 >= 0 else -1.0
        if h2 - abs(l2) < depth:
            depth, axis, sign = h2 - abs(l2), 2, 1.0 if l2 >= 0 else -1.0
    if not depth > 0.0:
        return depth
    n0, n1, n2 = sign * env[r + axis], sign * env[r + 3 + axis], sign * env[r + 6 + axis]
    F[4], F[5], F[6] = n0, n1, n2
    vn = v[0] * n0 + v[1] * n1 + v[2] * n2
    fn = env[E_K] * depth - env[E_C] * vn
    if not fn > 0.0:
        return depth  # in contact, separating faster than the spring pushes: no pull
    t0, t1, t2 = v[0] - vn * n0, v[1] - vn * n1, v[2] - vn * n2
    s = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    ft = 0.0
    if s > 0.0:
        ft = -env[E_MU] * fn * math.tanh(s / env[E_VS]) / s
    F[0] = fn * n0 + ft * t0
    F[1] = fn * n1 + ft * t1
    F[2] = fn * n2 + ft * t2
    F[3] = fn
    return depth


@kt.jit(**_INLINE)
def _environment(p):
    """The environment's floats (ENV_SIZE) and the scratch after them."""
    a = int(p[p.shape[0] - 1])
    return p[a : a + ENV_SIZE], p[a + ENV_SIZE : p.shape[0] - 1]


@kt.jit(**_FREE)
def contact_state(q, dq, p, R, x, J, F):
    """The contact at (q, dq): the point's pose into R (3, 3) and x (3,), its 6 x n
    Jacobian into J, the force, its normal part and the normal into F (7,); returns
    the penetration (m)."""
    env, _ = _environment(p)
    spec = env[E_POINT : E_POINT + chain_kin.FRAME_SPEC_SIZE]
    chain_kin.chain_frame_pose(q, p, spec, R, x)
    chain_kin.chain_frame_jacobian(q, p, spec, J)
    v = R[0]  # R is no longer needed: its first row holds v = J_p dq
    for a in range(3):
        acc = 0.0
        for j in range(q.shape[0]):
            acc += J[a, j] * dq[j]
        v[a] = acc
    return contact_force(x, v, env, F)


@kt.kernel(kt.Q_DQ_U_P_VEC, **_KERNEL)
def contact_forward_dynamics(q, dq, u, p, ddq):
    """Eq. 3 solved for ddq with the contact's torque J_p^T F added to u (the
    articulated-body algorithm of the chain, :func:`chain.chain_forward_dynamics`)."""
    n = q.shape[0]
    _, w = _environment(p)
    R = w[:9].reshape((3, 3))
    x, F, tau = w[9:12], w[12:19], w[19 : 19 + n]
    J = w[19 + n : 19 + 7 * n].reshape((6, n))
    contact_state(q, dq, p, R, x, J, F)
    for j in range(n):
        tau[j] = u[j] + J[0, j] * F[0] + J[1, j] * F[1] + J[2, j] * F[2]
    chain.chain_forward_dynamics(q, dq, tau, p, ddq)


@kt.kernel(None, **_FREE)
def _trajectory(Q, DQ, p, tip, P, D, X, Xw, R, x, J, F):
    """Per sample i of Q, DQ (N, n): P[i] the force (3), its normal part (P[i, 3]) and
    the normal (P[i, 4:7]), D[i] the penetration, X[i] the contact point and Xw[i] the origin of the frame
    ``tip`` (its spec)."""
    for i in range(Q.shape[0]):
        D[i] = contact_state(Q[i], DQ[i], p, R, x, J, F)
        for a in range(7):
            P[i, a] = F[a]
        for a in range(3):
            X[i, a] = x[a]
        chain_kin.chain_frame_pose(Q[i], p, tip, R, x)
        for a in range(3):
            Xw[i, a] = x[a]


#: the model tuple of a contact plant: the chain's, its forward dynamics replaced
KERNELS = tuple(contact_forward_dynamics if i == kt.FORWARD_DYNAMICS else k for i, k in enumerate(chain.KERNELS))


# --- the environment, in Python -----------------------------------------------------
def _rotation(name, R) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError(f"{name}: expected a finite 3 x 3 rotation, got shape {R.shape}")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise InputError(f"{name}: expected a rotation (R R^T = I within 1e-9, det R = 1)")
    return R


@dataclass(frozen=True)
class Environment:
    """A rigid environment that the arm's contact point meets (module docstring).

    shape : "plane" (its z axis the outward normal: the surface is z = 0 of its frame,
        the inside z < 0) or "box" (centred on its frame's origin)
    origin : (3,) m, the frame's origin in the world (a plane's point on the surface)
    R : (3, 3), the frame's rotation (world from environment; default identity: a
        horizontal table)
    half : (2,) m for a plane, its half sizes along x and y (default inf: unbounded; a
        finite one is an edge where contact is lost), (3,) m for a box
    stiffness : k, N/m (> 0); damping : c, N s/m (>= 0)
    friction : mu (>= 0); v_s : the speed (m/s) over which the friction's sign is
        smoothed (default 1e-3)
    """

    shape: str = "plane"
    origin: tuple = (0.0, 0.0, 0.0)
    R: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    half: tuple | None = None
    stiffness: float = 1e4
    damping: float = 100.0
    friction: float = 0.0
    v_s: float = 1e-3
    #: the fields' names in errors (a scenario's ``plant.environment``)
    where: str = field(default="environment", compare=False)

    def __post_init__(self):
        w = self.where
        if self.shape not in SHAPES:
            raise InputError(f"{w}.shape: expected one of {', '.join(SHAPES)}, got {self.shape!r}")
        set_ = object.__setattr__
        set_(self, "origin", tuple(numbers(f"{w}.origin", self.origin, 3)))
        set_(self, "R", tuple(map(tuple, _rotation(f"{w}.R", self.R))))
        size = 2 if self.shape == "plane" else 3
        half = (math.inf,) * size if self.half is None else self.half
        try:
            half = tuple(float(h) for h in half)
        except (TypeError, ValueError):
            raise InputError(f"{w}.half: expected {size} numbers > 0 (m), got {self.half!r}") from None
        if len(half) != size or not all(h > 0 for h in half):
            raise InputError(f"{w}.half: expected {size} numbers > 0 (m; inf: unbounded), got {list(half)}")
        set_(self, "half", half)
        for name, low, strict in (("stiffness", 0.0, True), ("damping", 0.0, False), ("friction", 0.0, False),
                                  ("v_s", 0.0, True)):  # fmt: skip
            v = number(f"{w}.{name}", getattr(self, name), "a number")
            if not (math.isfinite(v) and (v > low if strict else v >= low)):
                raise InputError(f"{w}.{name}: expected a number {'>' if strict else '>='} {low:g}, got {v:g}")
            set_(self, name, v)

    @property
    def normal(self) -> np.ndarray:
        """(3,) a plane's outward normal (world): the frame's z axis."""
        return np.asarray(self.R)[:, 2].copy()

    def block(self, point: np.ndarray) -> np.ndarray:
        """The ENV_SIZE floats of :data:`ENV_FIELDS`, with the contact point's spec."""
        half = list(self.half) + [math.inf] * (3 - len(self.half))
        return np.concatenate([[SHAPES.index(self.shape)], self.origin, np.asarray(self.R).ravel(), half,
                               [self.stiffness, self.damping, self.friction, self.v_s], point])  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict, where: str = "environment") -> Environment:
        """The environment :meth:`as_dict` wrote (other keys ignored)."""
        half = [math.inf if h == "inf" else h for h in d["half"]]
        return cls(shape=d["shape"], origin=d["origin"], R=d["R"], half=half, stiffness=d["stiffness"],
                   damping=d["damping"], friction=d["friction"], v_s=d["v_s"], where=where)  # fmt: skip

    def as_dict(self) -> dict:
        return {"shape": self.shape, "origin": [float(v) for v in self.origin],
                "R": [[float(v) for v in r] for r in self.R],
                "half": [h if math.isfinite(h) else "inf" for h in self.half], "stiffness": self.stiffness,
                "damping": self.damping, "friction": self.friction, "v_s": self.v_s}  # fmt: skip


class ContactRobot(UrdfRobot):
    """A URDF arm whose forward dynamics meets an :class:`Environment` at one contact
    point (module docstring); everything else is the arm's. Build one with
    :func:`with_environment`. Its runs record the contact (:meth:`records`)."""

    def __init__(self, params, n, m, names, info):
        env = info["environment"]  # JSON: what as_dict writes (a run's info.plant)
        p = np.asarray(params, dtype=float)
        p = p[: int(p[SCR]) + scratch_size(n)]  # the chain's part (a derived arm's too)
        start = p.size
        self.environment = Environment.from_dict(env)
        block = self.environment.block(np.asarray(env["spec"], dtype=float))
        super().__init__(np.concatenate([p, block, np.zeros(_scratch_size(n)), [float(start)]]), n, m, names, info)
        self.kernels = KERNELS

    def __repr__(self):
        return f"ContactRobot({self.info.get('source', '?')!r}, n={self.n}, {self.environment.shape})"

    def _sweep(self, Q, DQ):
        """(P (N, 7): the force, its normal part and the normal, D (N,): the penetration, X (N, 3):
        the contact point, Xw (N, 3): the tip frame's origin) along Q, DQ (N, n)."""
        Q, DQ = (np.ascontiguousarray(np.atleast_2d(a), dtype=float) for a in (Q, DQ))
        N = Q.shape[0]
        P, D, X, Xw = np.empty((N, 7)), np.empty(N), np.empty((N, 3)), np.empty((N, 3))
        _trajectory(Q, DQ, self.make_data(), self.frame_spec(), P, D, X, Xw, np.empty((3, 3)), np.empty(3),
                    np.empty((6, self.n)), np.empty(7))  # fmt: skip
        return P, D, X, Xw

    def contact(self, Q, DQ) -> dict:
        """The contact along a trajectory, Q and DQ (N, n): ``contact_force`` (N, 3) N,
        the environment's force on the arm (world), ``normal_force`` (N,) N, its part
        along the surface's outward normal ``contact_normal`` (N, 3; zero out of contact),
        ``penetration`` (N,) m (<= 0: none), ``contact_point`` (N, 3) m, and
        ``wrist_wrench`` (N, 6) (:meth:`wrist_wrench`)."""
        P, D, X, Xw = self._sweep(Q, DQ)
        F = np.ascontiguousarray(P[:, :3])
        return {"contact_force": F, "normal_force": P[:, 3].copy(), "contact_normal": np.ascontiguousarray(P[:, 4:]),
                "penetration": D, "contact_point": X,
                "wrist_wrench": np.hstack([F, np.cross(X - Xw, F)])}  # fmt: skip

    def wrist_wrench(self, Q, F) -> np.ndarray:
        """(N, 6) [F, (x_c - x_w) x F] (world, N and N m): a force F (N, 3) N at the
        contact point as an ideal force/torque sensor at the tip frame's origin x_w
        reads it, at Q (N, n) (the tool's own weight left out)."""
        Q = np.atleast_2d(Q)
        _, _, X, Xw = self._sweep(Q, np.zeros_like(Q))
        return np.hstack([F, np.cross(X - Xw, F)])

    def inside(self, q) -> str | None:
        """Where the arm at q (n,) rad lies in the environment: the contact point or a
        joint's origin (the first found, in words), or None where it is clear."""
        q = np.ascontiguousarray(numbers("q", q, self.n))
        env = self.make_data()
        env = env[int(env[-1]) : int(env[-1]) + ENV_SIZE]
        c = self.contact(q[None], np.zeros((1, self.n)))
        F = np.empty(7)
        points = [("the contact point", c["contact_point"][0])]
        X = self.skeleton(q)  # joint 1's origin is where the arm is mounted: left out
        points += [(f"joint {j + 1}'s origin", X[j]) for j in range(1, self.n)] + [("the tip frame", X[self.n])]
        for what, x in points:
            depth = contact_force(np.ascontiguousarray(x, dtype=float), np.zeros(3), env, F)
            if depth > 0:
                return f"{what} is {depth * 1e3:.3g} mm inside the {self.environment.shape}"
        return None

    def records(self, result) -> dict:
        """The contact of a run (:meth:`contact` at its samples)."""
        return self.contact(result.q, result.dq)


def with_environment(robot: UrdfRobot, environment: Environment, point=None) -> ContactRobot:
    """``robot`` meeting ``environment`` at its tip frame's origin, or at ``point`` (3,)
    m, a point fixed in the tip frame (a tool's tip)."""
    if not isinstance(robot, UrdfRobot) or isinstance(robot, ContactRobot):
        raise InputError(f"robot: expected a URDF arm without an environment, got {type(robot).__name__}")
    if not isinstance(environment, Environment):
        raise InputError(f"environment: expected an Environment, got {type(environment).__name__}")
    t = np.zeros(3) if point is None else numbers("point", point, 3)
    spec = robot.frame_spec(None, (np.eye(3), t))
    info = dict(robot.info, environment={**environment.as_dict(), "point": t.tolist(), "spec": spec.tolist()})
    return robot._carry(ContactRobot(robot.params, robot.n, robot.m, robot.joint_names, info))
