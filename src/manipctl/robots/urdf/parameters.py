"""A URDF arm's parameters: the standard, friction and base parameters (Gautier 1990)
that the regressor's columns hold, the named parameters (``panda.m7``), payloads,
replaced inertias, kinematics and damping, and the parametrizations the adaptive
laws take (:class:`ParameterMethods`, a part of :class:`UrdfRobot`)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import numpy as np

from ...errors import InputError, number
from .. import chain


@dataclass(frozen=True)
class BaseParameters:
    """Base (minimal) parameters (Gautier 1990), from QR with column pivoting of
    regressors stacked at random states.

    ``theta_b = K @ theta`` maps the standard parameters to the base ones;
    ``Y_b = Y[:, independent]`` and ``Y_b @ theta_b = Y @ theta``.
    """

    rank: int
    independent: np.ndarray  # (p_b,) columns of Y kept
    K: np.ndarray  # (p_b, p)
    tolerance: float
    samples: int
    singular_values: np.ndarray
    #: (p,) where Y's columns sit in the full row of 13 n (10 per body, then Fv, Fc
    #: and Ia per joint): the standard 11 n, then the Coulomb and rotor columns asked for
    columns: np.ndarray | None = None

    @property
    def full_independent(self) -> np.ndarray:
        """The kept columns as indices into the full row (what the kernels read)."""
        return self.independent if self.columns is None else self.columns[self.independent]


#: the named parameters of one body (UrdfRobot.param_names), and where each lives
_BODY_FIELDS = ("m", "cx", "cy", "cz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz", "d")


_BODY_NAME = re.compile(r"^(m|cx|cy|cz|Ixx|Ixy|Iyy|Ixz|Iyz|Izz|d)([1-9][0-9]*)$")


_BODY_OFFSET = {
    "m": chain.J_MASS, "cx": chain.J_COM, "cy": chain.J_COM + 1, "cz": chain.J_COM + 2,
    **{k: chain.J_INERTIA + i for i, k in enumerate(("Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz"))},
}  # fmt: skip


def _param_index(field: str, j: int, n: int) -> int:
    """The index in the parameter vector of body j's (0-based) named field."""
    if field == "d":
        return chain.HDR + chain.STRIDE * n + j
    return chain.HDR + chain.STRIDE * j + _BODY_OFFSET[field]


#: the farthest centre of mass (m from its frame) and the heaviest payload (kg) taken:
#: beyond them the numbers are a typo, not an arm's load
PAYLOAD_REACH = 10.0


PAYLOAD_MASS = 1e4



class ParameterMethods:
    """The parameter methods of :class:`~manipctl.robots.urdf.UrdfRobot` (its ``params``,
    ``n``, ``m``, ``joint_names`` and ``info``)."""

    def _core(self) -> np.ndarray:
        """A copy of the header, the joints and the friction (chain.finish adds the rest)."""
        return np.array(self.params[: chain.core_size(self.n)])

    def _independent(self) -> np.ndarray:
        """The regressor's columns in the full row (empty for the standard 11 n)."""
        o = chain.core_size(self.n)
        return np.array(self.params[o : o + int(self.params[chain.NBASE])])

    def _finish(self, core) -> np.ndarray:
        """The parameter vector of ``core`` with this arm's regressor columns."""
        payload = self.params[chain.REGMODE] == chain.PAYLOAD
        return chain.finish(core, self.n, self._independent(), payload=payload)

    def _theta_full(self) -> np.ndarray:
        """(13 n,) the plant's theta: 10 per body, then Fv, Fc and Ia per joint."""
        o = int(self.params[chain.THETA])
        return np.array(self.params[o : o + chain.NTH * self.n])

    def _carry(self, r: Self) -> Self:
        """r with this arm's structure: the Pinocchio model, capabilities, the base
        parameters and the planar lengths."""
        r._pin_model = self._pin_model
        r.capabilities = self.capabilities
        r._base = self._base
        if "_lengths" in self.__dict__:
            r._lengths = self._lengths
        return r

    def _joint(self, j):
        o = chain.HDR + chain.STRIDE * j
        return self.params[o : o + chain.STRIDE]

    @property
    def standard_params(self) -> np.ndarray:
        """(11 n,): per body (m, m c, I_origin (6)), then the joint damping: the
        plant's theta that ``chain.finish`` computed into the parameter vector."""
        o = int(self.params[chain.THETA])
        return np.array(self.params[o : o + 11 * self.n])

    @property
    def dynamic_params(self) -> np.ndarray:
        """The regressor's parameters: the standard 11 n, those with the Coulomb (and
        rotor) columns, the base parameters K theta, or a payload's 10 (none on the
        arm the model knows: zeros)."""
        if self.params[chain.REGMODE] == 0:
            return self.standard_params
        if self.params[chain.REGMODE] == chain.PAYLOAD:
            return np.zeros(10)
        full = self._theta_full()
        if self._base is None:  # standard columns with friction: a selection
            return full[self._independent().astype(int)]
        cols = self._base.columns
        return self._base.K @ (full[:11 * self.n] if cols is None else full[cols])

    def dynamic_params_like(self, model: Self) -> np.ndarray:
        """This arm's parameters in ``model``'s regressor columns (the same joints
        and structure): what an adaptive law on ``model`` should converge to."""
        if not isinstance(model, ParameterMethods) or model.n != self.n:  # a URDF arm
            raise InputError(f"model: expected a URDF arm of {self.n} joints, got {model!r}")
        if model.params[chain.REGMODE] == 0:
            return self.standard_params
        if model.params[chain.REGMODE] == chain.PAYLOAD:  # this arm's payload in the model's frame
            return self.payload_params(model.info["payload_frame"])
        full = self._theta_full()
        if model._base is None:
            return full[model._independent().astype(int)]
        cols = model._base.columns
        return model._base.K @ (full[: 11 * self.n] if cols is None else full[cols])

    def friction_columns(self) -> np.ndarray:
        """Indices into ``dynamic_params`` of the viscous, Coulomb and rotor
        parameters (in base parameters: those kept alone), for gains and bounds of
        their own (the adaptive laws' ``L_friction`` and ``projection.friction``)."""
        n = self.n
        if self.params[chain.REGMODE] == 0:
            return np.arange(10 * n, 11 * n)
        if self.params[chain.REGMODE] == chain.PAYLOAD:
            return np.arange(0)
        cols = self._independent().astype(int)
        if self._base is None:
            return np.flatnonzero(cols >= 10 * n)
        K = np.abs(self._base.K) > 1e-9
        return np.flatnonzero((cols >= 10 * n) & (K.sum(axis=1) == 1))

    def payload_params(self, frame: str | None = None) -> np.ndarray:
        """(10,) the payload this arm carries (:meth:`with_payload`) as parameters in
        ``frame`` (m, m c, its inertia about the frame's origin); zeros without one."""
        pl = self.info.get("payload")
        if pl is None:
            return np.zeros(10)
        m, c, Ic = pl["mass"], np.asarray(pl["com"]), np.asarray(pl["inertia"])
        Io = Ic + m * (c @ c * np.eye(3) - np.outer(c, c))
        phi = np.array([m, *(m * c), *chain.inertia_six(Io)])
        j, T = self.payload_map(pl["frame"])
        k, Tm = self.payload_map(frame)
        if k != j:
            raise InputError(f"frame: {frame!r} is not on the body that carries the payload")
        return np.linalg.solve(Tm, T @ phi)

    def payload_map(self, frame: str | None = None) -> tuple[int, np.ndarray]:
        """(j, T): the 10 standard parameters of a payload in ``frame`` (m, m c, its
        inertia about the frame's origin in the frame's axes: xx, xy, yy, xz, yz, zz)
        become T @ those in joint j's frame (m, m c, about the joint origin), the
        parameters of body j that the payload adds to. Linear, so T is built column by
        column."""
        j, R, t = self.frame_placement(frame)
        T = np.empty((10, 10))
        for k in range(10):
            e = np.zeros(10)
            e[k] = 1.0
            T[:, k] = _moved(e, R, t)
        return j, T

    def with_payload(self, mass: float, com, inertia=None, frame: str | None = None) -> Self:
        """The arm carrying a rigid payload: ``mass`` kg, its centre of mass ``com``
        (3,) m and ``inertia`` (3, 3) kg m^2 about that centre (default 0: a point
        mass), both in ``frame``'s coordinates (default: the tip frame), added to the
        body that carries the frame. Every kernel and every law's model follow."""
        mass = number("payload.mass", mass, "a mass in kg")
        if not mass > 0:
            raise InputError(f"payload.mass: expected a mass > 0 kg, got {mass:g}")
        try:
            c = np.asarray(com, dtype=float).reshape(-1) if com is not None else np.zeros(3)
        except (TypeError, ValueError):
            c = np.zeros(0)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InputError(f"payload.com: expected 3 finite numbers (m), got {com!r}")
        if np.abs(c).max() > PAYLOAD_REACH:  # (1e200 would overflow the inertia about the joint)
            raise InputError(f"payload.com: expected a centre of mass within {PAYLOAD_REACH:g} m of the "
                             f"frame along each axis, got {com!r}")  # fmt: skip
        if mass > PAYLOAD_MASS:
            raise InputError(f"payload.mass: expected at most {PAYLOAD_MASS:g} kg, got {mass:g}")
        try:
            Ic = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=float)
        except (TypeError, ValueError):  # ragged rows
            Ic = np.zeros(0)
        if Ic.shape != (3, 3) or not np.all(np.isfinite(Ic)) or not np.allclose(Ic, Ic.T, atol=1e-12):
            raise InputError("payload.inertia: expected a symmetric 3 x 3 matrix (kg m^2)")
        w = np.linalg.eigvalsh(Ic)
        if w[0] < -1e-12 or w[2] > w[0] + w[1] + 1e-12:
            raise InputError("payload.inertia: expected principal moments >= 0, each at most the sum of "
                             f"the other two, got {', '.join(f'{x:.3g}' for x in w)}")  # fmt: skip
        frame = frame or self.info.get("tip")
        j, T = self.payload_map(frame)
        Io = Ic + mass * (c @ c * np.eye(3) - np.outer(c, c))
        phi = np.array([mass, *(mass * c), *chain.inertia_six(Io)])
        th = self.standard_params
        th[10 * j : 10 * j + 10] += T @ phi
        if "payload" in self.info:  # a second payload: the record is the two as one body
            phi = phi + self.payload_params(frame)
            mass, c = float(phi[0]), phi[1:4] / phi[0]
            Ic = chain.inertia_matrix(phi[4:10]) - mass * (c @ c * np.eye(3) - np.outer(c, c))
        try:
            r = self.replace_standard_params(th)
        except InputError as exc:  # a valid payload on a body without a proper inertia of its own
            if not str(exc).startswith("theta: body"):
                raise
            name = self.info.get("example") or Path(self.info.get("source", "this arm")).name
            raise InputError(f"payload: not supported on {name}: the body "
                             "that carries it is a thin rod with no inertia about its axis (a planar arm "
                             "as the chapter's), to which a rigid payload cannot be added") from None  # fmt: skip
        r.info = dict(r.info, payload={"frame": frame, "mass": mass, "com": c.tolist(), "inertia": Ic.tolist()})
        return r

    @property
    def kinematic_params(self) -> np.ndarray:
        t = [self._joint(j)[chain.J_T : chain.J_T + 3] for j in range(self.n)]
        t.append(self.params[chain.TIP_T : chain.TIP_T + 3])
        return np.concatenate(t)

    @property
    def gravity_params(self) -> np.ndarray:
        th = self.standard_params[: 10 * self.n].reshape(self.n, 10)
        return th[:, :4].ravel()

    def replace_standard_params(self, theta, columns=None) -> Self:
        """A copy whose bodies and damping are the standard parameters ``theta``
        (11 n: per body m, m c, I about the joint origin; then the damping), e.g. an
        identified estimate; ``columns`` (indices into the full 13 n row, default the
        first len(theta)) places further entries: 11 n + j is joint j's Coulomb level,
        12 n + j its rotor inertia. Every mass must be positive and every inertia
        about the centre of mass positive definite (a physical body), the friction
        >= 0; the kernels, the regressor and ``dynamic_params`` all follow."""
        th = np.asarray(theta, dtype=float).reshape(-1)
        n = self.n
        cols = np.arange(th.size) if columns is None else np.asarray(columns, dtype=int).reshape(-1)
        if (th.size < 11 * n or cols.shape != th.shape or not np.array_equal(cols[: 11 * n], np.arange(11 * n))
                or np.any(cols >= chain.NTH * n) or not np.all(np.isfinite(th))):  # fmt: skip
            raise InputError(f"theta: expected {11 * n} finite standard parameters (then Coulomb or "
                             f"rotor entries, at most {chain.NTH * n} in all)")  # fmt: skip
        extra = th[11 * n :]
        if np.any(extra < 0):
            raise InputError(f"theta: the friction and rotor entries must be >= 0, got {extra.min():g}")
        th, more = th[: 11 * n], dict(zip(cols[11 * n :].tolist(), extra.tolist(), strict=True))
        p = self._core()
        for j in range(self.n):
            m, h, I6 = th[10 * j], th[10 * j + 1 : 10 * j + 4], th[10 * j + 4 : 10 * j + 10]
            if not m > 0:
                raise InputError(f"theta: body {j + 1} ({self.joint_names[j]}): mass {m!r} is not positive")
            c = h / m
            Io = chain.inertia_matrix(I6)
            Ic = Io - m * (c @ c * np.eye(3) - np.outer(c, c))
            if np.linalg.eigvalsh(Ic).min() <= 0:
                raise InputError(
                    f"theta: body {j + 1} ({self.joint_names[j]}): the inertia about its centre "
                    "of mass is not positive definite"
                )
            o = chain.HDR + chain.STRIDE * j
            p[o + chain.J_MASS], p[o + chain.J_COM : o + chain.J_COM + 3] = m, c
            p[o + chain.J_INERTIA : o + chain.J_INERTIA + 6] = chain.inertia_six(Ic)
        o = chain.HDR + chain.STRIDE * self.n
        p[o : o + self.n] = th[10 * self.n :]
        for c, v in more.items():  # 11 n + j: Coulomb, 12 n + j: rotor
            p[chain.friction_at(n, chain.F_COULOMB) + c - 11 * n] = v
        r = self._rebuilt(p)
        r.info.pop("payload", None)  # new bodies: nothing says which part of them is a payload
        return r

    def _rebuilt(self, core) -> Self:
        """This arm with the header, joints and friction ``core`` (its structure:
        the Pinocchio model, the capabilities and the base parameters carry over)."""
        p = self._finish(core)
        r = type(self)(p, self.n, self.m, self.joint_names, dict(self.info, inertia="replaced"))
        return self._carry(r)

    @property
    def param_names(self) -> tuple:
        """Per body j = 1..n (the link its joint j moves), in the joint's frame:
        ``m{j}`` kg, its centre of mass ``cx{j} cy{j} cz{j}`` m, its rotational inertia
        about that centre ``Ixx{j} Ixy{j} Iyy{j} Ixz{j} Iyz{j} Izz{j}`` kg m^2, and the
        joint's viscous damping ``d{j}`` N m s/rad."""
        return tuple(f"{f}{j}" for j in range(1, self.n + 1) for f in _BODY_FIELDS)

    def __getattr__(self, name):  # the named parameters above, e.g. panda.m7
        found = _BODY_NAME.match(name)
        params = self.__dict__.get("params")
        if found is None or params is None or not 1 <= int(found.group(2)) <= self.__dict__["n"]:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return float(params[_param_index(found.group(1), int(found.group(2)) - 1, self.n)])

    def replace(self, **changes) -> Self:
        """A copy with some body parameters changed by name (:attr:`param_names`),
        e.g. ``panda.replace(m7=1.2, Izz7=0.02)``: every mass stays positive, every
        inertia about its centre of mass positive definite, every damping >= 0."""
        names = set(self.param_names)
        p = self._core()
        for key, value in changes.items():
            if key not in names:
                raise InputError(f"{key}: unknown parameter of this {self.n}-joint URDF arm; expected "
                                 f"m1..m{self.n}, cx1.., Ixx1.., d1.. (UrdfRobot.param_names)")  # fmt: skip
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise InputError(f"{key}: expected a number, got {value!r}") from None
            if not math.isfinite(v):
                raise InputError(f"{key}: expected a finite number, got {v}")
            found = _BODY_NAME.match(key)
            p[_param_index(found.group(1), int(found.group(2)) - 1, self.n)] = v
        for j in range(self.n):
            o = chain.HDR + chain.STRIDE * j
            if not p[o + chain.J_MASS] > 0:
                raise InputError(f"m{j + 1}: expected a positive mass (kg), got {p[o + chain.J_MASS]:g}")
            I6 = p[o + chain.J_INERTIA : o + chain.J_INERTIA + 6]
            Ic = chain.inertia_matrix(I6)
            if np.linalg.eigvalsh(Ic).min() <= 0:
                raise InputError(f"Ixx{j + 1}..Izz{j + 1}: the inertia of body {j + 1} about its centre "
                                 "of mass is not positive definite")  # fmt: skip
        damping = p[chain.friction_at(self.n, chain.F_VISCOUS) :][: self.n]
        if np.any(damping < 0):
            j = int(np.argmax(damping < 0)) + 1
            raise InputError(f"d{j}: expected a damping >= 0 N m s/rad, got {damping[j - 1]:g}")
        return self._rebuilt(p) if changes else self

    def scaled(self, factor: float, names) -> Self:
        """Each named parameter multiplied by ``factor`` (a "measured" model)."""
        if isinstance(names, str):
            names = [names]
        return self.replace(**{k: float(factor) * getattr(self, k) if k in self.param_names else None
                               for k in names})  # fmt: skip

    def _columns(self, friction: bool, armature: bool) -> np.ndarray:
        """The regressor's columns in the full row: the standard 11 n, then each
        joint's Coulomb column sign(dq_j) (``friction``) and rotor column ddq_j
        (``armature``)."""
        n = self.n
        parts = [np.arange(11 * n)]
        if friction:
            parts.append(np.arange(11 * n, 12 * n))
        if armature:
            parts.append(np.arange(12 * n, 13 * n))
        return np.concatenate(parts)

    def base_parameters(
        self, samples: int = 60, seed: int = 0, tol: float | None = None, *,
        friction: bool = False, armature: bool = False,
    ) -> BaseParameters:  # fmt: skip
        """Base parameters by QR with column pivoting (Gautier 1990) on regressors
        stacked at ``samples`` random states; ``tol`` on ``|R_ii| / |R_00|`` defaults
        to ``1e3 * eps * rows``. ``friction`` and ``armature`` add the Coulomb and
        rotor columns to the standard ones (:meth:`parametrized`)."""
        import scipy.linalg

        full = self.parametrized("standard", friction=friction, armature=armature)
        rng = np.random.default_rng(seed)
        W = np.vstack(
            [
                full.regressor(*rng.uniform(-math.pi, math.pi, (4, self.n)) * [[1], [2], [2], [4]])
                for _ in range(samples)
            ]
        )
        Q, R, piv = scipy.linalg.qr(W, mode="economic", pivoting=True)
        d = np.abs(np.diag(R))
        tol = 1e3 * np.finfo(float).eps * W.shape[0] if tol is None else tol
        r = int(np.sum(d > tol * d[0]))
        indep = np.sort(piv[:r])
        # theta_b = theta_indep + K_d theta_dep from R11^-1 R12, in the pivoted order
        R11, R12 = R[:r, :r], R[:r, r:]
        Kd = scipy.linalg.solve_triangular(R11, R12)
        p = W.shape[1]
        K = np.zeros((r, p))
        K[np.arange(r), piv[:r]] = 1.0
        K[:, piv[r:]] = Kd
        order = np.argsort(piv[:r])  # rows in increasing column order
        cols = self._columns(friction, armature) if (friction or armature) else None
        return BaseParameters(r, indep, K[order], float(tol), samples, d, cols)

    def parametrized(self, kind: str, *, friction: bool = False, armature: bool = False,
                     **kw) -> Self:  # fmt: skip
        """The same robot with its laws' parameter vector the ``"base"`` parameters
        (regressor Y_b, ``dynamic_params`` theta_b; ``kw`` go to :meth:`base_parameters`)
        or the ``"standard"`` ones (Y, theta: 11 n). ``friction`` adds each joint's
        Coulomb column tanh(dq_j / v_s) (its parameter Fc_j), ``armature`` its rotor
        column ddq_j (Ia_j): then an adaptive law adapts them with the rest, and
        ``regressor @ dynamic_params`` is the inverse dynamics with that friction."""
        for key, v in (("friction", friction), ("armature", armature)):
            if not isinstance(v, (bool, np.bool_)):
                raise InputError(f"parametrized: {key}: expected true or false, got {v!r}")
        if kind == "payload":
            extra = set(kw) - {"frame"}
            if extra or friction or armature:
                raise InputError("parametrized: 'payload' takes only frame= (the arm's own friction is known)")
            frame = kw.get("frame") or self.info.get("tip")
            j, T = self.payload_map(frame)
            p = chain.finish(self._core(), self.n, [j, *T.ravel()], payload=True)
            info = dict(self.info, parameters=kind, payload_frame=frame)
            r = self._carry(type(self)(p, self.n, self.m, self.joint_names, info))
            r._base = None
            return r
        if kind == "base":
            base = self.base_parameters(friction=friction, armature=armature, **kw)
            p = chain.finish(self._core(), self.n, base.full_independent)
        elif kind == "standard" and not kw:
            extra = friction or armature
            base, p = None, chain.finish(self._core(), self.n, self._columns(friction, armature) if extra else ())
        else:
            raise InputError(f"parametrized: expected 'base', 'standard' (no options) or 'payload', got {kind!r}")
        info = dict(self.info, parameters=kind)
        if friction or armature:
            info["columns"] = [k for k, v in (("coulomb", friction), ("armature", armature)) if v]
        r = self._carry(type(self)(p, self.n, self.m, self.joint_names, info))
        r._base = base
        return r

    def with_standard_params(self, theta) -> Self:
        """Deprecated: :meth:`replace_standard_params`."""
        _deprecated("with_standard_params(theta)", "replace_standard_params(theta)")
        return self.replace_standard_params(theta)

    def with_base_parameters(self, **kw) -> Self:
        """Deprecated: :meth:`parametrized` ``("base")``."""
        _deprecated("with_base_parameters()", 'parametrized("base")')
        return self.parametrized("base", **kw)

    def with_standard_parameters(self) -> Self:
        """Deprecated: :meth:`parametrized` ``("standard")``."""
        _deprecated("with_standard_parameters()", 'parametrized("standard")')
        return self.parametrized("standard")

    def replace_kinematics(self, theta_k) -> Self:
        """A copy whose chain translations (``kinematic_params``, 3 (n + 1) m) are
        ``theta_k``: a wrong kinematic model, e.g. for an approximate Jacobian."""
        th = np.asarray(theta_k, dtype=float).reshape(-1)
        if th.shape != (self.p_k,) or not np.all(np.isfinite(th)):
            raise InputError(f"theta_k: expected {self.p_k} finite numbers (m)")
        p = self._core()
        for j in range(self.n):
            o = chain.HDR + chain.STRIDE * j
            p[o + chain.J_T : o + chain.J_T + 3] = th[3 * j : 3 * j + 3]
        p[chain.TIP_T : chain.TIP_T + 3] = th[-3:]
        p = self._finish(p)
        return self._carry(type(self)(p, self.n, self.m, self.joint_names, dict(self.info, kinematics="replaced")))

    def replace_damping(self, damping) -> Self:
        """A copy with other joint damping (N m s/rad)."""
        p = self._core()
        o = chain.friction_at(self.n, chain.F_VISCOUS)
        p[o : o + self.n] = np.broadcast_to(np.asarray(damping, float), (self.n,))
        p = self._finish(p)
        return self._carry(type(self)(p, self.n, self.m, self.joint_names, self.info))


def _moved(phi, R, t) -> np.ndarray:
    """A body's 10 standard parameters (m, h, I about the origin; six entries) given
    in a frame placed at (R, t) in joint coordinates, in the joint's: r = t + R rho
    gives h_j = R h + m t and I_j = R I R^T + m (|t|^2 E - t t^T)
    + 2 (t . R h) E - t (R h)^T - (R h) t^T."""
    m, h, I = phi[0], phi[1:4], chain.inertia_matrix(phi[4:10])
    Rh = R @ h
    E = np.eye(3)
    Ij = R @ I @ R.T + m * (t @ t * E - np.outer(t, t)) + 2 * (t @ Rh) * E - np.outer(t, Rh) - np.outer(Rh, t)
    return np.array([m, *(Rh + m * t), *chain.inertia_six(Ij)])


def _deprecated(old: str, new: str) -> None:
    import warnings

    warnings.warn(f"UrdfRobot.{old} is now UrdfRobot.{new}", DeprecationWarning, stacklevel=3)

