"""MuJoCo as an independent plant (the ``mujoco`` extra).

:class:`MujocoPlant` wraps an MJCF (or a URDF, which MuJoCo reads) together with a
*twin*: the manipctl robot of the same arm (``TwoLinkArm`` or ``UrdfRobot``). The
controller runs as a digital controller at ``rate_hz`` against MuJoCo's own
integrator: at each sample it reads q, dq from MuJoCo, the law gives u, u is
applied as ``qfrc_applied`` and held for one ``mj_step`` of 1/rate_hz s, and the
controller state advances by forward Euler (as ``mode="zoh"`` does). Joint damping
is MuJoCo's passive force (``qfrc_passive``), never added twice.

The twin gives the task-space measurement (MuJoCo and the twin have the same
kinematics; a test checks it) and the true plant of the Lyapunov monitor.
:func:`simulate_mujoco` returns the usual :class:`~manipctl.simulate.results.SimResult`.
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import numpy as np

from ..control.base import Controller
from ..errors import InputError
from ..references import Reference
from ..robots.base import KernelRobot
from ..robots.contact import ContactRobot
from . import _explain_divergence, contact_scene, record, recorded_floats
from . import integrators as ig
from .realtime import StepController

INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")


#: MuJoCo's last warnings (its text), kept here by the handler _mujoco installs: by
#: default MuJoCo appends them to MUJOCO_LOG.TXT in the working folder
WARNINGS: list[str] = []
_WARNINGS_KEPT = 20


def _keep_warning(text: str) -> None:
    WARNINGS.append(" ".join(str(text).split()))
    del WARNINGS[:-_WARNINGS_KEPT]


def _mujoco():
    try:
        import mujoco
    except ImportError:  # pragma: no cover - the extra is installed by make
        raise InputError(
            "plant: MuJoCo needs the 'mujoco' extra (pip install manipctl[mujoco])"
        ) from None
    if mujoco.get_mju_user_warning() is None:  # ours, once (unless a user set their own)
        mujoco.set_mju_user_warning(_keep_warning)
    return mujoco


#: the warnings that mean the simulation broke down: MuJoCo then resets the state
#: (mj_resetData: q jumps back to the model's qpos0) and goes on as if nothing happened
UNSTABLE_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")


def warning_counts(data) -> int:
    """How many times MuJoCo found a non-finite or huge q, dq or ddq in ``data``
    (each time it reset the state)."""
    mj = _mujoco()
    return sum(int(data.warning[int(getattr(mj.mjtWarning, w))].number) for w in UNSTABLE_WARNINGS)


def unstable_message(data, t: float) -> str:
    """One line: MuJoCo found the simulation unstable at t (s) and reset it, with its
    own words where its handler kept them."""
    said = f" (MuJoCo: {WARNINGS[-1]})" if WARNINGS else ""
    return (f"MuJoCo found the simulation unstable at t = {t:.6g} s and reset its state{said}; "
            "the samples before are kept")


class MujocoPlant:
    """A MuJoCo model and its manipctl twin (same joints, same order)."""

    def __init__(self, path, twin: KernelRobot, integrator: str = "RK4"):
        mj = _mujoco()
        p = Path(path)
        if not p.is_file():
            raise InputError(f"plant: no such MuJoCo model {str(p)!r}")
        if integrator not in INTEGRATORS:
            raise InputError(
                f"integrator: expected one of {', '.join(INTEGRATORS)}, got {integrator!r}"
            )
        try:
            self.model = mj.MjModel.from_xml_path(str(p))
        except Exception as exc:  # noqa: BLE001 - MuJoCo's parser errors
            if "inertia must have positive eigenvalues" in str(exc):
                raise InputError(
                    f"plant: {twin.info.get('example') or p.name} is not supported by MuJoCo: its bodies "
                    "are thin rods with no inertia about their axes (MuJoCo needs every body's inertia "
                    "positive); the chapter's arm runs in MuJoCo from its own MJCF (--plant mujoco on a "
                    "two-link scenario)"
                ) from None
            raise InputError(
                f"plant: {p.name} cannot be loaded: {str(exc).splitlines()[0]}"
            ) from None
        if self.model.nv != twin.n or self.model.nq != twin.n:
            raise InputError(
                f"plant: {p.name} has {self.model.nv} degrees of freedom, its twin {twin.n}"
            )
        self.model.opt.integrator = getattr(mj.mjtIntegrator, f"mjINT_{integrator.upper()}")
        self.data = mj.MjData(self.model)
        self.twin = twin
        self.n, self.m = twin.n, twin.m
        self.source = str(p)
        self.integrator = integrator

    @classmethod
    def two_link(cls, integrator: str = "RK4") -> MujocoPlant:
        """The chapter's arm from the MJCF shipped with manipctl, twin ``TwoLinkArm()``."""
        from ..robots.two_link import TwoLinkArm

        path = Path(str(resources.files("manipctl.robots") / "data" / "two_link.xml"))
        return cls(path, TwoLinkArm(), integrator)

    @classmethod
    def from_urdf_robot(cls, robot, integrator: str = "RK4", workdir=None) -> MujocoPlant:
        """MuJoCo's reading of the URDF that a :class:`UrdfRobot` came from: meshes
        (visual and collision elements) dropped, the joints the robot locked made
        fixed, written to ``workdir``; by default to a temporary folder, removed once
        MuJoCo has read it (``source`` then names the robot's own URDF)."""
        import re
        import tempfile

        text = Path(robot.info["source"]).read_text()
        text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
        text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
        for name in robot.info.get("lock", []):
            text = re.sub(
                rf'(<joint\s+name="{re.escape(name)}"\s+)type="\w+"', r'\1type="fixed"', text
            )
        if workdir is None:  # MuJoCo keeps the model in memory: the file can go
            with tempfile.TemporaryDirectory(prefix="manipctl-mujoco-") as d:
                plant = cls.from_urdf_robot(robot, integrator, workdir=d)
            plant.source = str(robot.info["source"])
            return plant
        path = Path(workdir) / (Path(robot.info["source"]).stem + "_mujoco.urdf")
        path.write_text(text)
        if isinstance(robot, ContactRobot):
            path = _with_environment(path, robot)
        plant = cls(path, robot, integrator)
        plant._map_friction(robot.friction)
        if isinstance(robot, ContactRobot):
            plant._map_contact(robot)
        return plant

    def _map_contact(self, robot) -> None:
        """The contact pair's solref from the environment's stiffness k (N/m) and damping
        c (N s/m), on this model's invweight0 (after the rotor inertias changed it):
        :func:`manipctl.simulate.contact_scene.solref`. Friction: elliptic cones,
        MuJoCo's own Coulomb (its soft constraint, not manipctl's tanh)."""
        m = self.model
        env = robot.as_dict()["environment"]
        ref, imp = contact_scene.solref(env, float(m.body_invweight0[contact_scene.body_id(m), 0]))
        m.pair_solref[0], m.pair_solimp[0] = ref, imp
        self.contact_geoms = contact_scene.contact_ids(m)  # (the environment, the point)

    def contact_force(self) -> tuple[np.ndarray, float]:
        """MuJoCo's force of the environment on the arm now (3,) N (world), and its part
        along the contact normal (N); zeros out of contact."""
        mj = _mujoco()
        env_geom, point = self.contact_geoms
        F, fn, f6 = np.zeros(3), 0.0, np.zeros(6)
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            if {int(c.geom1), int(c.geom2)} != {env_geom, point}:
                continue
            mj.mj_contactForce(self.model, self.data, i, f6)
            frame = np.asarray(c.frame).reshape(3, 3)  # rows: the normal (geom1 to geom2), two tangents
            sign = 1.0 if int(c.geom1) == env_geom else -1.0  # the normal out of the environment
            F += sign * (frame.T @ f6[:3])
            fn += f6[0]
        return F, fn

    def _map_friction(self, fr: dict) -> None:
        """The twin's friction and rotor inertia in MuJoCo's terms: viscous Fv as
        ``dof_damping``, the rotor inertia as ``dof_armature`` (both the same model as
        manipctl's), and the Coulomb level Fc as ``dof_frictionloss``, which is *not*
        the same model: MuJoCo's dry friction is a constraint force bounded by Fc,
        made soft by its solver (``solref``, ``solimp``), where manipctl's is the
        smooth Fc tanh(dq / v_s), under which a steady torque u < Fc lets a joint creep
        at v_s artanh(u / Fc). Measured on the Panda's wrist (Fc = 0.5 N m, Fv = 0.1
        N m s/rad, rotor 0.1 kg m^2, gravity held, 0.25 N m more, 1 ms steps, MuJoCo's
        default solver settings): it creeps at 0.027 rad/s in manipctl (v_s = 0.05)
        and at 0.0025 rad/s in MuJoCo, whose soft constraint acts below Fc as a damping
        b d / ((1 - d) invweight0), b = 2 / (solimp dmax * solref timeconst) and d =
        solimp d0 (here 100 N m s/rad). A Stribeck excess has no MuJoCo counterpart
        and is refused.

        The armature changes the constants MuJoCo derives from the inertia at compile
        time, among them ``dof_invweight0``, which scales the softness of the dry
        friction's constraint; ``mj_setConst`` derives them again (without it the
        FR3's wrist kept the invweight of a wrist without its rotor, 9370 instead of
        13.5, and its friction was 700x too soft)."""
        if np.any(fr["stribeck"] != 0):
            raise InputError("plant: MuJoCo has no Stribeck friction; set friction.stribeck = 0")
        self.model.dof_damping[:] = fr["viscous"]
        armature = np.asarray(fr["armature"], dtype=float)
        changed = not np.array_equal(self.model.dof_armature, armature)
        self.model.dof_armature[:] = armature
        self.model.dof_frictionloss[:] = fr["coulomb"]
        if changed:
            _mujoco().mj_setConst(self.model, self.data)

    # -- the NumPy face MuJoCo can give ---------------------------------------
    def _set(self, q, dq=None):
        mj = _mujoco()
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0 if dq is None else dq
        mj.mj_forward(self.model, self.data)

    def inertia(self, q) -> np.ndarray:
        """M(q) (n, n) from MuJoCo (mj_fullM)."""
        mj = _mujoco()
        self._set(q)
        M = np.zeros((self.n, self.n))
        mj.mj_fullM(self.model, self.data, M)
        return M

    def bias(self, q, dq) -> np.ndarray:
        """C(q, dq) dq + g(q) (n,): MuJoCo's qfrc_bias (damping is passive, not here)."""
        self._set(q, dq)
        return np.array(self.data.qfrc_bias)

    def passive(self, q, dq) -> np.ndarray:
        """MuJoCo's passive force (n,): -D dq for joint damping."""
        self._set(q, dq)
        return np.array(self.data.qfrc_passive)

    def as_dict(self) -> dict:
        return {"robot": "mujoco", "source": self.source, "integrator": self.integrator}

    def __repr__(self):
        return f"MujocoPlant({self.source!r}, integrator={self.integrator!r})"


def _with_environment(urdf: Path, robot) -> Path:
    """The MJCF of ``urdf`` with the contact plant's environment
    (:func:`manipctl.simulate.contact_scene.add_environment`), written beside it."""
    mj = _mujoco()
    spec = mj.MjSpec.from_file(str(urdf))
    contact_scene.add_environment(spec, robot.as_dict()["environment"])
    out = urdf.with_suffix(".xml")
    out.write_text(spec.to_xml())
    return out


def simulate_mujoco(plant: MujocoPlant, controller: Controller, reference: Reference, *, q0,
                    dq0=None, z0=None, t_final: float, rate_hz: float = 1000.0,
                    dt_out: float = 0.01, bound: float = 1e6, name: str = "",
                    progress=None) -> object:  # fmt: skip
    """The closed loop with MuJoCo as the plant (module docstring); see ``simulate``
    for the arguments. Returns a SimResult whose ``info["plant"]`` is "mujoco"."""
    mj = _mujoco()
    if not isinstance(plant, MujocoPlant):
        raise InputError(f"plant: expected a MujocoPlant, got {type(plant).__name__}")
    n = plant.n
    twin = plant.twin
    h, every = ig.controller_rate(rate_hz, dt_out, float(t_final))
    n_out = ig.output_grid(float(t_final), dt_out, recorded_floats(twin, controller)).size - 1
    q0 = np.ascontiguousarray(q0, dtype=float).reshape(n)
    dq0 = np.zeros(n) if dq0 is None else np.ascontiguousarray(dq0, dtype=float).reshape(n)
    model, data = plant.model, plant.data
    model.opt.timestep = h
    mj.mj_resetData(model, data)
    data.qpos[:] = q0
    data.qvel[:] = dq0
    # the digital controller: the step API's compiled controller period (the one
    # simulate(mode="zoh") runs), MuJoCo's mj_step as the plant behind it
    step = StepController(controller, reference, rate_hz=rate_hz)
    step.reset(q0, dq0, z0=z0)
    measure = controller.needs_measurement
    T = np.empty(n_out + 2)
    Y = np.empty((n_out + 2, 2 * n + controller.nz))
    count = 0
    status = "ok"
    t = 0.0
    steps = n_out * every
    warned = warning_counts(data)  # 0 after mj_resetData
    touching = isinstance(twin, ContactRobot)
    if touching:  # MuJoCo's own contact force at each sample, beside the twin's geometry
        contact = np.zeros((n_out + 2, 4))
    for k in range(steps + 1):
        t = k * h
        q = np.array(data.qpos)
        dq = np.array(data.qvel)
        if k % every == 0:
            T[count] = t
            Y[count, :n], Y[count, n : 2 * n], Y[count, 2 * n :] = q, dq, step.z
            count += 1
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))) or np.abs(q).max() > bound:
            status = "diverged"
            break
        if k == steps:
            break
        if measure:
            u = step.step(t, q, dq, twin.fkine(q), twin.jacobian(q) @ dq)
        else:
            u = step.step(t, q, dq)
        data.qfrc_applied[:] = u
        if touching and k % every == 0:  # the contact of this state under this torque
            mj.mj_forward(model, data)
            contact[count - 1, :3], contact[count - 1, 3] = plant.contact_force()
        mj.mj_step(model, data)
        if warning_counts(data) > warned:  # MuJoCo reset the state: the run ends here
            status = "diverged"
            break
        if progress is not None and k % 1000 == 0:
            progress(k / steps)
    reset = warning_counts(data) > warned
    if status != "ok" and T[count - 1] != t and not reset:  # (after a reset, data holds qpos0)
        T[count] = t
        Y[count] = np.concatenate([data.qpos, data.qvel, step.z])
        count += 1
    info = {
        "mode": "mujoco",
        "plant": plant.as_dict(),
        "rate_hz": rate_hz,
        "t_final": t_final,
        "dt_out": dt_out,
        "n_steps": k,
        "watchdog_faults": dict(step.faults),
    }
    res = record(
        twin, controller, reference, T[:count].copy(), Y[:count].copy(), status, info, name, bound
    )
    if touching:  # the force MuJoCo applied, in place of the twin's model of it
        if k == steps or status != "ok":  # the last sample's: under the torque held
            mj.mj_forward(model, data)
            contact[count - 1, :3], contact[count - 1, 3] = plant.contact_force()
        F = np.ascontiguousarray(contact[:count, :3])
        res.extra.update(contact_force=F, normal_force=contact[:count, 3].copy(),
                         wrist_wrench=twin.wrist_wrench(res.q, F))  # fmt: skip
        res.info["contact"] = "MuJoCo's (its soft contact pair)"
    if reset:
        res.info["mujoco_warning"] = WARNINGS[-1] if WARNINGS else "unstable"
        res.message = unstable_message(data, t)
    if status == "diverged":  # why, as the built-in zero-order hold says it
        # the digital loop at rate_hz, the plant by one step a period (MuJoCo's RK4)
        _explain_divergence(res, twin, controller, reference, T[:count], Y[:count],
                            {**info, "mode": "zoh", "substeps": 1})  # fmt: skip
        res.info.pop("substeps", None)
        # MuJoCo has no implicit scheme for the law: only the rate remains a remedy
        res.message = re.sub(r"plant_scheme = 'implicit' \([^)]*\), or ", "", res.message)
        if reset:
            res.message = f"MuJoCo reset its state ({res.info['mujoco_warning']}); {res.message}"
    return res
