"""Any serial (or tree) arm from a URDF, on Pinocchio (the ``urdf`` extra).

Pinocchio reads the URDF (merging fixed joints into their parents, as it must: the
case of Robotics Toolbox issue #636); manipctl then packs the joint placements,
axes, inertias and damping into the flat parameter vector of
:mod:`manipctl.robots.chain`, whose compiled kernels implement the whole Robot
contract. Pinocchio is used to load and to check, never in the simulation loop.

Parameters (``dynamic_params``): per body, Pinocchio's standard 10 (m, m c (3),
I about the joint origin xx, xy, yy, xz, yz, zz, in the joint frame), then one
viscous coefficient per joint. ``kinematic_params``: the translations of every
joint placement (in its parent's frame) and of the tip (in the tip joint's
frame), 3 (n + 1); the tip position is linear in them. ``gravity_params``: m and
m c of every body, 4 n.

Supported joints: revolute (any axis) and continuous (taken as an unbounded
revolute angle). Prismatic, floating and other joints are refused by name; lock
them first (``lock=[...]``), as :meth:`UrdfRobot.from_example` does for the Panda's
fingers.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputError, number
from . import chain
from .base import KernelRobot, _vec, frozen

_REVOLUTE = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}
_CONTINUOUS = {
    "JointModelRUBX": (1, 0, 0),
    "JointModelRUBY": (0, 1, 0),
    "JointModelRUBZ": (0, 0, 1),
}
_AXES = {"x": 0, "y": 1, "z": 2}

#: example robots: (URDF path, tip frame, joints to lock); a relative path is under
#: example-robot-data's robots/ folder, "manipctl:" names a URDF shipped with manipctl
EXAMPLES = {
    "panda": (
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        ("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", ()),
    # the Franka Research 3 (franka-sim and a real FR3 are FR3s, not Pandas): the arm
    # without its hand, link8 the flange, and the URDF's joint friction
    "fr3": ("manipctl:fr3.urdf", "link8", ()),
}

#: the FR3's reflected rotor inertias (kg m^2), which its URDF does not state: MuJoCo
#: Menagerie's franka_fr3 model (Apache-2.0), 0.195 on joints 1-4 and 0.074 on 5-7.
#: Without them the wrist's M77 is 2e-4 kg m^2 and a 1 kHz loop cannot hold it.
FR3_ARMATURE = (0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074)


def example_path(rel: str) -> Path:
    """Where an :data:`EXAMPLES` entry's URDF lies on this machine."""
    if rel.startswith("manipctl:"):
        return Path(str(resources.files("manipctl.robots") / "data" / rel.split(":", 1)[1]))
    return example_robot_data_dir() / rel


UrdfError = InputError  # the project's one bad-input error (manipctl.errors)


def _pin():
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover - the extra is installed by make
        raise UrdfError("urdf: needs the 'urdf' extra (pip install manipctl[urdf])") from None
    return pin


def example_robot_data_dir() -> Path:
    """The robots/ folder that example-robot-data installs (no download)."""
    import sys
    import sysconfig

    candidates = [Path(sysconfig.get_paths()["purelib"]), *map(Path, sys.path)]
    for base in candidates:
        d = base / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if d.is_dir():
            return d
    raise UrdfError("urdf: example-robot-data is not installed (pip install manipctl[urdf])")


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


@contextlib.contextmanager
def _captured_stderr():
    """Capture what C/C++ code writes to file descriptor 2 (urdfdom's parser prints
    its complaints there); yields a function that returns the captured text."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        text = []
        try:
            yield lambda: "".join(text)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text.append(tmp.read().decode(errors="replace"))


def _check_bodies(model, names) -> None:
    """Each moving body (fixed joints merged) physically possible: mass >= 0 and its
    rotational inertia about the centre of mass positive semi-definite with the
    triangle inequalities; and not every body massless."""
    masses = []
    for j in range(1, model.njoints):
        inert = model.inertias[j]
        mass = float(inert.mass)
        joint = names[j - 1] if j - 1 < len(names) else str(j)
        if not (math.isfinite(mass) and mass >= 0):
            raise UrdfError(f"urdf: the link moved by joint {joint!r} has mass {mass:g} kg, expected >= 0")
        w = np.linalg.eigvalsh(0.5 * (np.asarray(inert.inertia) + np.asarray(inert.inertia).T))
        tol = 1e-12 * max(1.0, float(np.abs(w).max()))
        if not np.all(np.isfinite(w)) or w[0] < -tol or w[2] > w[0] + w[1] + tol:
            raise UrdfError(
                f"urdf: the link moved by joint {joint!r} has an impossible inertia "
                f"(principal moments {', '.join(f'{v:.3g}' for v in w)} kg m^2: expected >= 0 "
                "and each at most the sum of the other two)"
            )
        masses.append(mass)
    if not any(m > 0 for m in masses):
        raise UrdfError("urdf: every link has mass 0 kg: there is nothing to simulate")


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

class UrdfRobot(KernelRobot):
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

    # -- constructors ---------------------------------------------------------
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

    # -- parameters -------------------------------------------------------------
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

    def _carry(self, r: UrdfRobot) -> UrdfRobot:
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

    def dynamic_params_like(self, model: UrdfRobot) -> np.ndarray:
        """This arm's parameters in ``model``'s regressor columns (the same joints
        and structure): what an adaptive law on ``model`` should converge to."""
        if not isinstance(model, UrdfRobot) or model.n != self.n:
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

    # -- payloads -----------------------------------------------------------------
    def frame_placement(self, frame: str | None = None) -> tuple[int, np.ndarray, np.ndarray]:
        """(j, R (3, 3), t (3,)) of a frame on a moving body: the joint j (0-based)
        whose body carries it, and the frame's rotation and origin in that joint's
        frame. Default: the tip frame."""
        frame = self.info.get("tip") if frame is None else frame
        m = self._pin_model
        if not isinstance(frame, str) or not m.existFrame(frame):
            name = self.info.get("example") or Path(str(self.info.get("source", "?"))).name
            raise InputError(f"frame: no frame named {frame!r} on {name}")
        f = m.frames[m.getFrameId(frame)]
        j = int(f.parentJoint) - 1
        if j < 0:
            raise InputError(f"frame: {frame!r} is on the fixed base; a payload needs a frame on a moving link")
        return j, np.array(f.placement.rotation), np.array(f.placement.translation)

    # -- the pose of a frame (issue 41) ---------------------------------------------
    @property
    def kinematic_rows(self) -> int:
        """Rows of Y_k and Ĵ: the task's position rows (3 for the pose task, whose
        rotation rows do not depend on the translations theta_k)."""
        return 3 if self.params[chain.TASK] == chain.TASK_POSE else self.m

    def pose_task(self, frame: str | None = None, tool=None) -> UrdfRobot:
        """This arm measured by its pose: the task is ``frame`` (default: the tip) with
        ``tool`` = (R (3, 3), t (3,) m), a fixed offset in the frame's coordinates, and
        x = [p (3) m, vec R (9), row-major] (m = 12), dx = J dq = [v, vec([w]x R)]
        exactly: what a pose sensor (motion capture, a calibrated camera) reads of the
        tool. The last kinematic parameters (the tip translation) become the frame's
        origin with the tool in the carrying joint's frame; the dynamics are this
        arm's."""
        spec = self.frame_spec(frame, tool)
        j = int(spec[0])
        if j < 0:
            raise InputError(f"frame: {frame!r} is on the fixed base; a pose task needs a frame on a moving link")
        p = self._core()
        p[chain.TASK], p[chain.AX0], p[chain.AX1] = chain.TASK_POSE, 0, 0
        p[chain.TIP] = j
        p[chain.TIP_R : chain.TIP_R + 9] = spec[1:10]
        p[chain.TIP_T : chain.TIP_T + 3] = spec[10:13]
        info = dict(self.info, task="pose", tip=frame if frame is not None else self.info.get("tip"))
        if tool is not None:
            Rt, tt = (np.asarray(a, dtype=float) for a in tool)
            info["tool"] = {"R": Rt.tolist(), "t": tt.tolist()}
        return self._carry(UrdfRobot(self._finish(p), self.n, 12, self.joint_names, info))

    def task_frame_spec(self) -> np.ndarray:
        """The (13,) frame spec (:meth:`frame_spec`) of the task's tip: its joint, then
        its rotation and origin in that joint's frame (with the tool of :meth:`pose_task`)."""
        p = self.params
        return np.concatenate([[p[chain.TIP]], p[chain.TIP_R : chain.TIP_R + 9], p[chain.TIP_T : chain.TIP_T + 3]])

    def task_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), x (3,) m) of the task's tip at q (the tool of :meth:`pose_task`)."""
        R, x = np.empty((3, 3)), np.empty(3)
        chain.chain_frame_pose(_vec("q", q, self.n), self.thread_data(), self.task_frame_spec(), R, x)
        return R, x

    def tool(self):
        """The tool of :meth:`pose_task` as (R (3, 3), t (3,) m) in the tip frame, or None."""
        t = self.info.get("tool")
        return None if t is None else (np.asarray(t["R"], dtype=float), np.asarray(t["t"], dtype=float))

    def frame_names(self) -> list[str]:
        """The frames of the URDF (links, joints and fixed frames), in its order."""
        return [f.name for f in self._pin_model.frames][1:]  # [0] is Pinocchio's universe

    def frame_spec(self, frame: str | None = None, tool=None) -> np.ndarray:
        """The (13,) spec the pose kernels take (``chain.FRAME_SPEC_SIZE``): the joint
        (0-based, -1: the base) whose body carries ``frame`` (default: the tip), then
        the rotation (9) and origin (3) in that joint's frame of the frame composed
        with ``tool`` = (R (3, 3), t (3,) m), a fixed offset in the frame's coordinates
        (default: none)."""
        frame = self.info.get("tip") if frame is None else frame
        m = self._pin_model
        if not isinstance(frame, str) or not m.existFrame(frame):
            raise InputError(f"frame: {frame!r} is not a frame of this URDF; it has {', '.join(self.frame_names())}")
        f = m.frames[m.getFrameId(frame)]
        R, t = np.array(f.placement.rotation), np.array(f.placement.translation)
        if tool is not None:
            try:
                Rt, tt = (np.asarray(a, dtype=float) for a in tool)
            except (TypeError, ValueError):
                raise InputError("tool: expected (R (3, 3), t (3,) m), the tool's offset in the frame") from None
            if Rt.shape != (3, 3) or tt.shape != (3,) or not (np.all(np.isfinite(Rt)) and np.all(np.isfinite(tt))):
                raise InputError(f"tool: expected a finite R of shape (3, 3) and t of shape (3,), got shapes "
                                 f"{Rt.shape} and {tt.shape}")  # fmt: skip
            if not np.allclose(Rt @ Rt.T, np.eye(3), atol=1e-9) or np.linalg.det(Rt) < 0:
                raise InputError("tool: expected R a rotation (R R^T = I within 1e-9, det R = 1)")
            R, t = R @ Rt, t + R @ tt
        return np.concatenate([[int(f.parentJoint) - 1], R.ravel(), t])

    def frame_pose(self, q, frame: str | None = None, tool=None) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), x (3,) m): the world rotation and origin of ``frame`` (with
        ``tool``, :meth:`frame_spec`) at q (n,) rad."""
        R, x = np.empty((3, 3)), np.empty(3)
        chain.chain_frame_pose(_vec("q", q, self.n), self.thread_data(), self.frame_spec(frame, tool), R, x)
        return R, x

    def reach(self, frame: str | None = None, tool=None) -> tuple[np.ndarray, float]:
        """(c (3,) m, r m): a ball the origin of ``frame`` (with ``tool``) never leaves,
        whatever q: centred on joint 1's origin, of radius the sum of the distances
        between consecutive joint origins up to the frame's joint and of the frame's
        offset from that joint (each fixed in its link; the triangle inequality). A
        pose outside it is out of reach; one inside may still be (joint limits, the
        orientation)."""
        spec = self.frame_spec(frame, tool)
        j = int(spec[0])
        m = self._pin_model
        if j < 0:  # a frame on the base: it is where it is
            return spec[10:13].copy(), 0.0
        c = np.array(m.jointPlacements[1].translation)
        r = sum(float(np.linalg.norm(m.jointPlacements[i].translation)) for i in range(2, j + 2))
        return c, r + float(np.linalg.norm(spec[10:13]))

    def frame_jacobian(self, q, frame: str | None = None, tool=None) -> np.ndarray:
        """J (6, n): [v; omega] = J dq, the frame origin's velocity (m/s) and the
        frame's angular velocity (rad/s), both in world coordinates (Pinocchio's
        LOCAL_WORLD_ALIGNED; linear rows first)."""
        J = np.empty((6, self.n))
        chain.chain_frame_jacobian(_vec("q", q, self.n), self.thread_data(), self.frame_spec(frame, tool), J)
        return J

    def frame_drift(self, q, dq, frame: str | None = None, tool=None) -> np.ndarray:
        """dJ/dt dq (6,): the frame origin's acceleration (m/s^2) and the frame's angular
        acceleration (rad/s^2) at ddq = 0, world-aligned (so [a; alpha] = J ddq + this)."""
        out = np.empty(6)
        chain.chain_frame_drift(_vec("q", q, self.n), _vec("dq", dq, self.n), self.thread_data(),
                                self.frame_spec(frame, tool), out)  # fmt: skip
        return out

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

    def with_payload(self, mass: float, com, inertia=None, frame: str | None = None) -> UrdfRobot:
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

    # -- friction and rotor inertia ---------------------------------------------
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

    @property
    def kinematic_params(self) -> np.ndarray:
        t = [self._joint(j)[chain.J_T : chain.J_T + 3] for j in range(self.n)]
        t.append(self.params[chain.TIP_T : chain.TIP_T + 3])
        return np.concatenate(t)

    @property
    def gravity_params(self) -> np.ndarray:
        th = self.standard_params[: 10 * self.n].reshape(self.n, 10)
        return th[:, :4].ravel()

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

    def replace_standard_params(self, theta, columns=None) -> UrdfRobot:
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

    def _rebuilt(self, core) -> UrdfRobot:
        """This arm with the header, joints and friction ``core`` (its structure:
        the Pinocchio model, the capabilities and the base parameters carry over)."""
        p = self._finish(core)
        r = UrdfRobot(p, self.n, self.m, self.joint_names, dict(self.info, inertia="replaced"))
        return self._carry(r)

    # -- parameters by name (what scenarios' mismatches and sweeps vary) ----------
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

    def replace(self, **changes) -> UrdfRobot:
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

    def scaled(self, factor: float, names) -> UrdfRobot:
        """Each named parameter multiplied by ``factor`` (a "measured" model)."""
        if isinstance(names, str):
            names = [names]
        return self.replace(**{k: float(factor) * getattr(self, k) if k in self.param_names else None
                               for k in names})  # fmt: skip

    # -- base parameters --------------------------------------------------------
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
                     **kw) -> UrdfRobot:  # fmt: skip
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
            r = self._carry(UrdfRobot(p, self.n, self.m, self.joint_names, info))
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
        r = self._carry(UrdfRobot(p, self.n, self.m, self.joint_names, info))
        r._base = base
        return r

    # -- the old names (one name per idea: replace_standard_params, parametrized) -----
    def with_standard_params(self, theta) -> UrdfRobot:
        """Deprecated: :meth:`replace_standard_params`."""
        _deprecated("with_standard_params(theta)", "replace_standard_params(theta)")
        return self.replace_standard_params(theta)

    def with_base_parameters(self, **kw) -> UrdfRobot:
        """Deprecated: :meth:`parametrized` ``("base")``."""
        _deprecated("with_base_parameters()", 'parametrized("base")')
        return self.parametrized("base", **kw)

    def with_standard_parameters(self) -> UrdfRobot:
        """Deprecated: :meth:`parametrized` ``("standard")``."""
        _deprecated("with_standard_parameters()", 'parametrized("standard")')
        return self.parametrized("standard")

    def replace_kinematics(self, theta_k) -> UrdfRobot:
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
        return self._carry(UrdfRobot(p, self.n, self.m, self.joint_names, dict(self.info, kinematics="replaced")))

    def replace_damping(self, damping) -> UrdfRobot:
        """A copy with other joint damping (N m s/rad)."""
        p = self._core()
        o = chain.friction_at(self.n, chain.F_VISCOUS)
        p[o : o + self.n] = np.broadcast_to(np.asarray(damping, float), (self.n,))
        p = self._finish(p)
        return self._carry(UrdfRobot(p, self.n, self.m, self.joint_names, self.info))

    def as_dict(self) -> dict:
        return {"robot": "urdf", **self.info, "n": self.n, "m": self.m}

    def __repr__(self):
        return f"UrdfRobot({self.info.get('source', '?')!r}, n={self.n}, m={self.m})"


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

