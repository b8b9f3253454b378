"""The URDF arm, :class:`UrdfRobot`: its constructors (a URDF file, an example, a
planar arm), the model build into the chain's parameter vector, friction and limits;
its frames (:mod:`.frames`) and parameters (:mod:`.parameters`) are its parts."""

from __future__ import annotations

import math
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np

from ...errors import InputError, number
from .. import chain
from ..base import KernelRobot, frozen
from .examples import EXAMPLES, FR3_ARMATURE, example_path
from .frames import FrameMethods
from .parameters import ParameterMethods
from .parse import _AXES, _CONTINUOUS, _REVOLUTE, UrdfError, _captured_stderr, _check_bodies, _pin


class UrdfRobot(FrameMethods, ParameterMethods, KernelRobot):
    """A Robot from a URDF. Use :meth:`from_urdf` or :meth:`from_example`."""

    capabilities = frozenset({"joint_limits", "velocity_limits", "friction"})

    def __init__(self, params: np.ndarray, n: int, m: int, names: tuple, info: dict):
        self.params = params = frozen(params)
        self.n, self.m = n, m
        mode = params[chain.REGMODE]
        self.p_d = 11 * n if mode == 0 else 10 if mode == chain.PAYLOAD else int(params[chain.NBASE])
        self._base = None  # BaseParameters where the regressor's columns are the base ones
        self.p_k = 3 * (n + 1)
        self.p_g = 4 * n
        self.kernels = chain.KERNELS
        self.joint_names = names
        self.info = info

    @classmethod
    def from_urdf(
        cls,
        path,
        tip: str,
        task: str = "position",
        damping=None,
        gravity=(0.0, 0.0, -9.81),
        lock=(),
    ) -> UrdfRobot:
        """Load ``path``; the task space is the world position of frame ``tip``.

        task : "position" (m = 3), two world axes such as "xz" (a planar arm, m = 2),
        or "pose" (m = 12: x = [p, vec R], R row-major, :meth:`pose_task`).
        damping : None (the URDF's <dynamics damping>), a number, or (n,) N m s/rad.
        The URDF's ``<dynamics friction>`` is each joint's Coulomb level (N m);
        :meth:`with_friction` sets any friction and the rotor inertia.
        gravity : (3,) m/s^2, the world gravity vector.
        lock : joint names to fix at 0 (e.g. gripper fingers).
        """
        pin = _pin()
        p = Path(path)
        if not p.is_file():
            raise UrdfError(f"urdf: no such file {str(p)!r}")
        with _captured_stderr() as said:  # urdfdom writes its own lines to fd 2
            try:
                model = pin.buildModelFromUrdf(str(p))
                error = None
            except Exception as exc:  # noqa: BLE001 - Pinocchio's parser errors are varied
                error = str(exc).splitlines()[0]
        if error is not None:
            why = said().strip().splitlines()
            detail = f" ({why[0].removeprefix('Error:').strip()})" if why else ""
            raise UrdfError(f"urdf: {p.name} cannot be read: {error}{detail}")
        if lock:
            ids = []
            for name in lock:
                if not model.existJointName(name):
                    raise UrdfError(f"lock: no joint named {name!r} in {p.name}")
                ids.append(model.getJointId(name))
            model = pin.buildReducedModel(model, ids, pin.neutral(model))
        robot = cls._from_model(model, tip, task, damping, gravity, source=str(p))
        robot.info["lock"] = list(lock)
        return robot

    @classmethod
    def from_example(cls, name: str, task: str = "position", damping=None) -> UrdfRobot:
        """An example robot: "panda" (fingers locked) or "ur5" from example-robot-data's
        wheel, or "fr3" (the Franka Research 3 arm, flange link8) shipped with manipctl."""
        if name not in EXAMPLES:
            raise UrdfError(f"robot: expected one of {', '.join(EXAMPLES)}, got {name!r}")
        rel, tip, lock = EXAMPLES[name]
        robot = cls.from_urdf(
            example_path(rel), tip=tip, task=task, damping=damping, lock=lock
        )
        if name == "fr3":
            robot = robot.with_friction(armature=FR3_ARMATURE)
        robot.info["example"] = name
        return robot

    @property
    def spec(self) -> dict:
        """What rebuilds this robot's structure (:meth:`from_spec`): the example's name,
        or the URDF path with its tip, task and locked joints."""
        if "example" in self.info:
            return {"example": self.info["example"], "task": self.info["task"]}
        keys = ("source", "tip", "task", "lock")
        return {k: self.info[k] for k in keys if k in self.info}

    @classmethod
    def from_spec(cls, spec: dict) -> UrdfRobot:
        """The robot a :attr:`spec` describes."""
        if not isinstance(spec, dict) or not ("example" in spec or "source" in spec):
            raise UrdfError(f"robot: expected an example name or a URDF source, got {spec!r}")
        if "example" in spec:
            return cls.from_example(spec["example"], task=spec.get("task", "position"))
        return cls.from_urdf(spec["source"], tip=spec.get("tip", ""),
                             task=spec.get("task", "position"), lock=spec.get("lock", ()))  # fmt: skip

    @classmethod
    def two_link(cls) -> UrdfRobot:
        """The chapter's arm from the URDF shipped with manipctl (planar task x-z)."""
        path = Path(str(resources.files("manipctl.robots") / "data" / "two_link.urdf"))
        return cls.from_urdf(path, tip="tip", task="xz")

    @classmethod
    def planar(cls, lengths, masses=None, damping=1.0, g: float = 9.81) -> UrdfRobot:
        """A planar arm of len(lengths) links in the world x-y plane, joints about z,
        gravity g along -y (like the chapter's arm): each link a thin rod of its
        length (m) and mass (kg, default 5 per link), its centre of mass at
        mid-length; the task space is the tip's [x, y]. It has the
        ``planar_links`` capability (``link_lengths()``), so a camera can watch it
        (:class:`manipctl.robots.visual_arm.VisualArm`)."""
        L = np.asarray(lengths, dtype=float).reshape(-1)
        n = L.size
        M = np.full(n, 5.0) if masses is None else np.asarray(masses, dtype=float).reshape(-1)
        if n < 1 or not np.all(np.isfinite(L)) or np.any(L <= 0):
            raise UrdfError(f"lengths: expected positive link lengths (m), got {L.tolist()}")
        if M.shape != (n,) or not np.all(np.isfinite(M)) or np.any(M <= 0):
            raise UrdfError(f"masses: expected {n} positive masses (kg), got {M.tolist()}")
        text = ['<robot name="planar">', '<link name="base"/>']
        parent, offset = "base", 0.0
        for i in range(n):
            mass, length = float(M[i]), float(L[i])  # plain floats: repr writes the number
            izz = mass * length**2 / 12
            text += [
                f'<joint name="j{i + 1}" type="revolute"><parent link="{parent}"/>'
                f'<child link="link{i + 1}"/><origin xyz="{offset!r} 0 0"/><axis xyz="0 0 1"/>'
                '<limit lower="-3.14159" upper="3.14159" effort="1000" velocity="100"/></joint>',
                f'<link name="link{i + 1}"><inertial><origin xyz="{length / 2!r} 0 0"/>'
                f'<mass value="{mass!r}"/><inertia ixx="{izz * 1e-3!r}" ixy="0" ixz="0" '
                f'iyy="{izz!r}" iyz="0" izz="{izz!r}"/></inertial></link>',
            ]
            parent, offset = f"link{i + 1}", length
        text += [
            f'<joint name="tip_joint" type="fixed"><parent link="{parent}"/><child link="tip"/>'
            f'<origin xyz="{offset!r} 0 0"/></joint>',
            '<link name="tip"/>',
            "</robot>",
        ]
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / f"planar{n}.urdf"
            path.write_text("\n".join(text))
            robot = cls.from_urdf(path, tip="tip", task="xy", damping=damping, gravity=(0, -g, 0))
        robot.info["source"] = f"UrdfRobot.planar({L.tolist()}, masses={M.tolist()})"
        robot.capabilities = cls.capabilities | {"planar_links"}
        robot._lengths = L
        return robot

    def skeleton(self, q) -> np.ndarray:
        """(n + 1, 3) m: the world origins of the joints at q, then the tip."""
        q = np.ascontiguousarray(q, dtype=float)
        out = np.empty((self.n + 1, 3))
        chain.chain_points(q, self.kernel_params(), out)
        return out

    def link_lengths(self) -> np.ndarray:
        """(n,) m of a planar arm (the ``planar_links`` capability)."""
        if not self.has("planar_links"):
            raise InputError("capability: this URDF robot is not a planar arm (see UrdfRobot.planar)")
        return self._lengths.copy()

    @classmethod
    def _from_model(cls, model, tip, task, damping, gravity, source) -> UrdfRobot:
        n = model.njoints - 1
        if n < 1:
            raise UrdfError("urdf: the model has no moving joints")
        names = tuple(model.names[j] for j in range(1, model.njoints))
        axes = []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            kind = jm.shortname()
            if kind in _REVOLUTE:
                axes.append(_REVOLUTE[kind])
            elif kind in _CONTINUOUS:
                axes.append(_CONTINUOUS[kind])
            elif kind in ("JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned"):
                axes.append(tuple(np.asarray(jm.extract().axis, dtype=float)))
            elif kind == "JointModelFreeFlyer":
                raise UrdfError(
                    f"urdf: joint {names[j - 1]!r} is a floating base; manipctl needs a fixed base"
                )
            elif kind.startswith("JointModelP"):
                raise UrdfError(
                    f"urdf: joint {names[j - 1]!r} is prismatic, which manipctl does not support; "
                    "lock it (lock=[...])"
                )
            else:
                raise UrdfError(f"urdf: joint {names[j - 1]!r} has an unsupported kind ({kind})")
            if jm.nv != 1:
                raise UrdfError(
                    f"urdf: joint {names[j - 1]!r} has {jm.nv} degrees of freedom; expected 1"
                )
        if not model.existFrame(tip):
            known = [f.name for f in model.frames][-5:]
            raise UrdfError(f"tip: no frame named {tip!r}; the last frames are {', '.join(known)}")
        frame = model.frames[model.getFrameId(tip)]
        tip_joint = int(frame.parentJoint) - 1  # -1: the base
        if task == "position":
            mode, ax0, ax1, m = chain.TASK_POSITION, 0, 0, 3
        elif task == "pose":
            mode, ax0, ax1, m = chain.TASK_POSE, 0, 0, 12
        elif isinstance(task, str) and len(task) == 2 and all(c in _AXES for c in task) and task[0] != task[1]:
            mode, ax0, ax1, m = chain.TASK_AXES, _AXES[task[0]], _AXES[task[1]], 2
        else:
            raise UrdfError(
                f"task: expected 'position', 'pose' or two world axes such as 'xz', got {task!r}"
            )
        if damping is None:
            d = np.asarray(model.damping, dtype=float).reshape(-1)
        else:
            d = np.broadcast_to(np.asarray(damping, dtype=float), (n,)).copy()
        if d.shape != (n,) or not np.all(np.isfinite(d)) or np.any(d < 0):
            raise UrdfError(f"damping: expected {n} non-negative numbers (N m s/rad)")
        fc = np.asarray(model.friction, dtype=float).reshape(-1)
        if fc.shape != (n,) or not np.all(np.isfinite(fc)) or np.any(fc < 0):
            raise UrdfError(f"urdf: <dynamics friction>: expected {n} non-negative numbers (N m)")
        g = np.asarray(gravity, dtype=float).reshape(3)
        p = np.zeros(chain.core_size(n))  # the rest: chain.finish
        p[chain.N] = n
        p[chain.TASK] = mode
        p[chain.AX0] = ax0
        p[chain.AX1] = ax1
        p[chain.TIP] = tip_joint
        p[chain.GRAV : chain.GRAV + 3] = g
        p[chain.TIP_T : chain.TIP_T + 3] = frame.placement.translation
        p[chain.TIP_R : chain.TIP_R + 9] = frame.placement.rotation.ravel()
        for j in range(1, model.njoints):
            o = chain.HDR + chain.STRIDE * (j - 1)
            pl = model.jointPlacements[j]
            inert = model.inertias[j]
            p[o + chain.J_PARENT] = model.parents[j] - 1
            p[o + chain.J_R : o + chain.J_R + 9] = pl.rotation.ravel()
            p[o + chain.J_T : o + chain.J_T + 3] = pl.translation
            a = np.asarray(axes[j - 1], dtype=float)
            p[o + chain.J_AXIS : o + chain.J_AXIS + 3] = a / np.linalg.norm(a)
            p[o + chain.J_MASS] = inert.mass
            p[o + chain.J_COM : o + chain.J_COM + 3] = inert.lever
            I = np.asarray(inert.inertia)
            p[o + chain.J_INERTIA : o + chain.J_INERTIA + 6] = chain.inertia_six(I)
        p[chain.friction_at(n, chain.F_VISCOUS) :][:n] = d
        p[chain.friction_at(n, chain.F_COULOMB) :][:n] = fc
        p[chain.friction_at(n, chain.F_WIDTH) :][:n] = chain.V_S
        p[chain.friction_settings(n) + chain.F_VST] = chain.V_STRIBECK
        _check_bodies(model, names)
        p = chain.finish(p, n)
        robot = cls(p, n, m, names, {"source": source, "tip": tip, "task": task})
        robot._check_inertia()
        robot._pin_model = model
        return robot

    def _check_inertia(self):
        """Refuse a chain whose M is singular: a link without inertia where one is needed."""
        rng = np.random.default_rng(0)
        for _ in range(5):
            q = rng.uniform(-math.pi, math.pi, self.n)
            M = self.inertia(q)
            w, V = np.linalg.eigh(M)
            if not w[0] > 1e-12 * max(1.0, w[-1]):
                j = int(np.argmax(np.abs(V[:, 0])))
                raise UrdfError(
                    f"urdf: M is singular (smallest eigenvalue {w[0]:.3g}): the link moved by "
                    f"joint {self.joint_names[j]!r} has no inertia about its axis"
                )

    @property
    def friction(self) -> dict:
        """Each joint's friction, tau_f = Fv dq + (Fc + Fs exp(-(dq/v_st)^2)) tanh(dq/v_s),
        and rotor inertia: ``viscous`` Fv (n,) N m s/rad, ``coulomb`` Fc (n,) N m,
        ``stribeck`` Fs (n,) N m (the breakaway torque is Fc + Fs), ``armature`` Ia (n,)
        kg m^2 (added to M's diagonal), ``v_s`` (n,) rad/s (each joint's smoothing
        velocity of the sign) and ``v_stribeck`` rad/s."""
        n, p = self.n, self.params
        f = {k: np.array(p[chain.friction_at(n, i) :][:n]) for k, i in
             (("viscous", chain.F_VISCOUS), ("coulomb", chain.F_COULOMB),
              ("armature", chain.F_ARMATURE), ("stribeck", chain.F_STRIBECK),
              ("v_s", chain.F_WIDTH))}  # fmt: skip
        s = chain.friction_settings(n)
        return f | {"v_stribeck": float(p[s + chain.F_VST])}

    def implicit_damping_data(self, h: float) -> np.ndarray:
        """The data whose forward dynamics takes the joint damping (the viscous Fv,
        diagonal) implicitly over a step h: the rotor inertia Ia + h Fv, which the
        articulated-body pass adds to M's diagonal, so it solves (M + h D) ddq =
        u - bias(q, dq) exactly (see :meth:`KernelRobot.implicit_damping_data`)."""
        f = self.friction
        if not np.any(f["viscous"]):
            return self.make_data()
        cache = self.__dict__.get("_implicit_damping")  # h -> the robot: a rebuild is ~0.4 ms
        if cache is None or len(cache) > 8:
            cache = {}
            object.__setattr__(self, "_implicit_damping", cache)
        h = float(h)
        if h not in cache:
            cache[h] = self.with_friction(armature=f["armature"] + h * f["viscous"])
        return cache[h].make_data()

    def joint_friction(self, dq) -> np.ndarray:
        """(n,) N m: the dry part of the friction, (Fc + Fs exp(-(dq/v_st)^2)) tanh(dq/v_s)
        (the viscous part is ``damping(q) @ dq``)."""
        f = self.friction
        dq = np.asarray(dq, dtype=float)
        if dq.shape != (self.n,):
            raise InputError(f"dq: expected shape ({self.n},), got {dq.shape}")
        level = f["coulomb"] + f["stribeck"] * np.exp(-((dq / f["v_stribeck"]) ** 2))
        return level * np.tanh(dq / f["v_s"])

    def with_friction(self, *, coulomb=None, viscous=None, armature=None, stribeck=None,
                      v_s=None, v_stribeck=None) -> UrdfRobot:  # fmt: skip
        """A copy with other friction or rotor inertia: each a number (every joint) or
        (n,); what is not given stays. ``coulomb`` Fc N m, ``viscous`` Fv N m s/rad,
        ``armature`` kg m^2 (reflected rotor inertia, MJCF's ``armature``),
        ``stribeck`` Fs N m (the breakaway excess), ``v_s`` the smoothing velocity of
        the sign (rad/s, default 0.05; a number or one per joint), ``v_stribeck``
        rad/s (default 0.1). The
        simulator, every mode, the batch, ``inverse_dynamics`` and the regressor's
        Coulomb and rotor columns (:meth:`parametrized`) follow."""
        n = self.n
        p = self._core()
        for key, value, field in (("coulomb", coulomb, chain.F_COULOMB), ("viscous", viscous, chain.F_VISCOUS),
                                  ("armature", armature, chain.F_ARMATURE),
                                  ("stribeck", stribeck, chain.F_STRIBECK),
                                  ("v_s", v_s, chain.F_WIDTH)):  # fmt: skip
            if value is None:
                continue
            try:
                raw = np.asarray(value)
                if raw.dtype.kind not in "iuf":  # True taken as 1 N m, "3" read as 3: refused
                    raise TypeError
                v = np.broadcast_to(raw.astype(float), (n,)).copy()
            except (TypeError, ValueError):
                raise InputError(f"friction.{key}: expected a number or {n} numbers, got {value!r}") from None
            bad = ~np.isfinite(v) | ((v <= 0) if key == "v_s" else (v < 0))
            if bad.any():
                j = int(np.argmax(bad))
                want = "velocities > 0 rad/s" if key == "v_s" else "values >= 0"
                raise InputError(f"friction.{key}: expected {want}, got {v[j]:g} at joint {j + 1}")
            if key in ("coulomb", "stribeck"):  # a dry friction the motors could never overcome
                limit = self.effort_limits() if self.has("joint_limits") else np.full(n, np.inf)
                over = v > limit
                if over.any():
                    j = int(np.argmax(over))
                    raise InputError(f"friction.{key}: expected at most joint {j + 1}'s effort limit "
                                     f"{limit[j]:g} N m (a friction its motor could never overcome), "
                                     f"got {v[j]:g}")  # fmt: skip
            p[chain.friction_at(n, field) :][:n] = v
        s = chain.friction_settings(n)
        if v_stribeck is not None:
            v = number("friction.v_stribeck", v_stribeck, "a velocity in rad/s")
            if not v > 0:
                raise InputError(f"friction.v_stribeck: expected a velocity > 0 rad/s, got {v:g}")
            p[s + chain.F_VST] = v
        return self._rebuilt(p)

    def joint_limits(self):
        """(lower, upper) rad from the URDF (infinite for continuous joints)."""
        m = self._pin_model
        return np.asarray(m.lowerPositionLimit), np.asarray(m.upperPositionLimit)

    def velocity_limits(self) -> np.ndarray:
        """(n,) rad/s from the URDF's <limit velocity> (inf where it states none)."""
        v = np.asarray(self._pin_model.velocityLimit, dtype=float)
        return np.where(v > 0, v, np.inf)

    def effort_limits(self) -> np.ndarray:
        """(n,) N m from the URDF's <limit effort> (inf where it states none)."""
        v = np.asarray(self._pin_model.effortLimit, dtype=float)
        return np.where(v > 0, v, np.inf)

    def as_dict(self) -> dict:
        return {"robot": "urdf", **self.info, "n": self.n, "m": self.m}

    def __repr__(self):
        return f"UrdfRobot({self.info.get('source', '?')!r}, n={self.n}, m={self.m})"

