"""Scenarios as data: the chapter's experiments as TOML files, and their loader.

A scenario names a plant, the controller's model of it, a law with its gains, a
reference, an initial state, the simulation settings and the claims the run must
satisfy. See ``pd-gravity.toml`` for a commented example, and
``docs/formats/scenario.md`` (generated from :mod:`.schema`) for every key.

Loading is two steps. :func:`manipctl.io.filemodel.validate` checks the file
against :func:`.schema.scenario_file` (types, names, ranges); then
:func:`parse_scenario` builds the robots, the reference and the initial state
and checks what depends on the robot (vector lengths, reach, positive definite
gains). Either step raises :class:`~manipctl.errors.InputError` with one line
naming the field (its dotted path) and what was expected.

Numbers may be written as TOML numbers or as short expressions in ``pi``, e.g.
``"pi/4"`` or ``"-2*pi/3"``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..control import registry
from ..errors import InputError
from ..io.filemodel import number, validate
from ..references import Reference
from ..robots.base import Robot
from ..robots.contact import ContactRobot
from ..robots.two_link import PARAM_NAMES, TwoLinkArm
from ..robots.visual_arm import Camera, VisualArm
from ..simulate.sensors import Sensor
from . import schema
from .schema import SIZED_GAINS, URDF_ROBOTS, scenario_file

#: a scenario file is invalid (the project's one bad-input error, manipctl.errors)
ScenarioError = InputError
#: the keys of [simulation] (each can be overridden from the command line)
SIM_KEYS = tuple(schema.SimulationSettings.model_fields)
#: robots by name: the built-in arm and the URDF arms (the ``urdf`` extra)
ROBOTS = ("two-link", *URDF_ROBOTS)
#: the reference kinds
REFERENCES = ("setpoint", "eq107", "eq108", "trig")
#: file key -> the spelling the file format uses, accepted with a notice
SPELLINGS = {"lambda": "lam"}

__all__ = [
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
    "parse_sim",
    "builtin_names",
    "scenario_path",
    "number",
    "ROBOTS",
]


def __getattr__(name: str):
    """``LAWS``: the registered laws now (name -> manipctl.control.registry.LawFile)."""
    if name == "LAWS":
        return registry.laws()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _urdf(name: str):
    from ..robots.urdf import UrdfRobot

    return UrdfRobot.two_link() if name == "two-link-urdf" else UrdfRobot.from_example(name)


@dataclass
class Scenario:
    """A validated scenario: everything needed to build and run it."""

    name: str
    title: str
    description: str
    figures: str
    plant: Robot  #: the true arm (TwoLinkArm, UrdfRobot, VisualArm, ...)
    model: Robot  #: the controller's model of it
    law: str
    controller_args: dict
    reference: Reference
    q0: np.ndarray
    dq0: np.ndarray
    sim: dict
    claims: list = field(default_factory=list)  #: manipctl.scenarios.claims.Claim objects
    source: str = ""
    notes: str = ""
    initial: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    sensor: object = None
    #: what the loader accepted but wants the user to know (an old spelling, ...)
    notices: list = field(default_factory=list)
    #: a payload picked up during the run: (time s, the plant carrying it from then on)
    pickup: tuple | None = None
    #: external torque pulses: ((joint 0-based, start s, duration s, size N m), ...)
    disturbance: tuple | None = None
    #: pushes on the tool: ((start s, duration s, force (3,) N), ...)
    push: tuple | None = None

    @property
    def space(self) -> str:
        return registry.law_file(self.law).space

    @property
    def seed(self) -> int | None:
        """The seed of the random initial estimates, if the scenario draws them."""
        return self.random.get("seed")

    def controller(self):
        entry = registry.law_file(self.law)
        try:
            return entry.cls(self.model, **self.controller_args, **entry.fixed)
        except ValueError as exc:
            raise ScenarioError(f"controller.{exc}") from None


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with manipctl."""
    files = resources.files(__name__).iterdir()
    return sorted(p.name[:-5] for p in files if p.name.endswith(".toml"))


def scenario_path(name_or_path) -> Path:
    """The file of a built-in scenario name, or the given path."""
    p = Path(str(name_or_path))
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(f"scenario: no such file {str(p)!r}")
        return p
    candidate = Path(str(resources.files(__name__) / f"{name_or_path}.toml"))
    if candidate.is_file():
        return candidate
    raise ScenarioError(
        f"scenario: unknown name {str(name_or_path)!r}; expected a .toml file or one of "
        f"{', '.join(builtin_names())}"
    )


def read_toml(path: Path) -> dict:
    """A TOML file as a dict, or one InputError line naming the file
    (:func:`manipctl.io.readers.read_toml`)."""
    from ..io import readers

    return readers.read_toml(path, "a TOML file", shown=Path(path).name)


def robot_of(result):
    """The plant a saved run was simulated with, rebuilt from the scenario its info
    names (a built-in name or a TOML path); an InputError when it names none."""
    info = getattr(result, "info", None) or {}
    source = info.get("source") or info.get("scenario")
    if not source:
        raise ScenarioError(
            "robot: this run names no scenario (simulated from Python): pass robot=the plant"
        )
    try:
        return load_scenario(source).plant
    except ScenarioError:
        if not info.get("scenario"):
            raise
        return load_scenario(info["scenario"]).plant


def load_scenario(name_or_path) -> Scenario:
    """Read and validate a scenario (a built-in name or a TOML path)."""
    path = scenario_path(name_or_path)
    doc = read_toml(path)
    included = _included(doc, path)
    try:
        return parse_scenario(included, source=str(path))
    except InputError as exc:  # an error in the included table names its file
        msg = str(exc)
        if included is doc or not msg.startswith("reference"):
            raise
        target = (path.parent / doc["reference"]["path"]).resolve()
        raise ScenarioError(f"{target}: {msg} (the [reference] of {path.name})") from None


def _included(doc: dict, path: Path) -> dict:
    """``[reference] kind = "file"`` replaced by that file's [reference] table."""
    ref = doc.get("reference")
    if not (isinstance(ref, dict) and ref.get("kind") == "file" and isinstance(ref.get("path"), str)):
        return doc
    extra = set(ref) - {"kind", "path"}
    if extra:
        raise ScenarioError(f"reference.{sorted(extra)[0]}: a file reference takes only path")
    target = (path.parent / ref["path"]).resolve()
    if not target.is_file():
        raise ScenarioError(f"reference.path: no such file {str(target)!r}")
    table = read_toml(target).get("reference")
    if not isinstance(table, dict) or table.get("kind") == "file":
        raise ScenarioError(f"reference.path: {target.name} has no [reference] table of its own")
    return dict(doc, reference=table)


# -- sizes: what the file format cannot know before the robot is built ---------------


def vector(field_name: str, value, size: int) -> np.ndarray:
    """A validated list as a length-``size`` array."""
    if len(value) != size:
        raise ScenarioError(f"{field_name}: expected {size} numbers, got {len(value)}")
    return np.array(value, dtype=float)


def gain(field_name: str, value, size: int):
    """A validated gain: a number, ``size`` numbers (diagonal) or a size x size matrix."""
    if isinstance(value, list) and value and isinstance(value[0], list):
        if len(value) != size or len(value[0]) != size:
            raise ScenarioError(
                f"{field_name}: expected a {size}x{size} matrix, got "
                f"{len(value)}x{len(value[0])}"
            )
        return np.array(value, dtype=float)
    if isinstance(value, list):
        return vector(field_name, value, size)
    return float(value)


def _array(value):
    """A validated number, list or matrix as floats; the law checks the shape."""
    return value if isinstance(value, float) else np.array(value, dtype=float)


def _spelled(doc: dict, notices: list) -> dict:
    """The document with the format's spelling of each key (``lambda`` -> ``lam``):
    the other spelling is accepted with a notice; both at once is an error. A claim
    kind's first name is read as its name now, with a notice."""
    doc = {**doc, **_claim_kinds(doc, notices)}
    ctrl = doc.get("controller")
    if not isinstance(ctrl, dict):
        return doc
    for old, new in SPELLINGS.items():
        if old in ctrl:
            if new in ctrl:
                raise ScenarioError(f"controller.{old}: given twice (as {old} and {new}); write {new}")
            ctrl = {(new if k == old else k): v for k, v in ctrl.items()}
            notices.append(
                f"controller.{old}: read as controller.{new}, the spelling of the file format "
                f"and of the Python argument; write {new} = ..."
            )
    return {**doc, "controller": ctrl}


def _claim_kinds(doc: dict, notices: list) -> dict:
    """The claims with each claim kind's current name (``compare`` -> ``versus``)."""
    from .claims import OLD_KINDS

    claims = doc.get("claims")
    if not isinstance(claims, list):
        return {}
    out = []
    for i, c in enumerate(claims):
        kind = c.get("kind") if isinstance(c, dict) else None
        new = OLD_KINDS.get(kind) if isinstance(kind, str) else None  # the schema checks the rest
        if new is not None:
            notices.append(
                f"claims[{i}].kind: {c['kind']!r} is read as {new!r}, the claim's name now "
                f"(manipctl compare is another idea); write kind = {new!r}"
            )
            c = {**c, "kind": new}
        out.append(c)
    return {"claims": out}


# -- the build ------------------------------------------------------------------------


def parse_scenario(doc: dict, source: str = "") -> Scenario:
    """Validate a parsed TOML document into a :class:`Scenario`."""
    notices: list = []
    doc = _spelled(doc, notices)
    ctrl = doc.get("controller")
    tag = ctrl.get("law") if isinstance(ctrl, dict) else None
    # a law that is not registered yet may be a plugin's: find() loads the entry points
    known = isinstance(tag, str) and registry.find(tag) is not None
    f = validate(scenario_file(plugins=not known), doc)
    name = f.name if f.name is not None else (Path(source).stem if source else "scenario")
    if not name or re.search(r"[/\\\x00]", name) or name.startswith("."):
        # the results go to DIR/NAME: a name must not leave DIR
        raise ScenarioError(
            f"name: expected a plain file name (no folders, no leading dot), got {name!r}"
        )
    plant, model = _robots(f)
    law = f.controller.law
    cls = registry.law_file(law).cls
    plant = _measured_tool(f.plant, plant, cls)
    args, random_init = _controller_args(f.controller, plant, model)
    q0, dq0, initial = _initial(f.initial, plant, model)
    if isinstance(plant, ContactRobot):
        where = plant.inside(q0)
        if where is not None:
            raise ScenarioError(f"plant.environment: the arm at q(0) intersects it: {where}")
    if cls.space == "pose":
        reference = _pose_reference(f.reference, plant, args.get("frame"), q0)
    else:
        reference = _reference(f.reference, plant, cls.space)
    sim = f.simulation.settings()

    pickup = None
    if getattr(f.plant, "pickup", None) is not None:
        pickup = _pickup(f.plant.pickup, plant, sim)
    disturbance = None
    if getattr(f.plant, "disturbance", None):
        disturbance = _disturbance(f.plant.disturbance, plant, sim, pickup)
    push = None
    if getattr(f.plant, "push", None):
        push = _pushes(f.plant.push, sim, pickup)
    sensor = None
    if f.sensor is not None:
        sensor = Sensor(**f.sensor.given())
        if sim.get("mode") != "zoh":
            raise ScenarioError('sensor: a sensor needs [simulation] mode = "zoh"')
        if cls.space != "task":
            raise ScenarioError(f"sensor: law {law!r} does not read the task-space measurement")

    sc = Scenario(
        name=name, title=f.title or name, description=f.description or "",
        figures=f.figures or "", notes=f.notes or "", source=source, notices=notices,
        plant=plant, model=model, law=law, controller_args=args, reference=reference,
        q0=q0, dq0=dq0, initial=initial, random=random_init, sim=sim, sensor=sensor,
        claims=list(f.claims), pickup=pickup, disturbance=disturbance, push=push,
    )  # fmt: skip
    sc.controller()  # validates the gains (positive definite, ...)
    return sc


def _arm(section: str, params: dict, base: TwoLinkArm | None) -> TwoLinkArm:
    params = {k: v for k, v in params.items() if k in PARAM_NAMES and v is not None}
    try:
        return TwoLinkArm(**params) if base is None else base.replace(**params)
    except ValueError as exc:
        raise ScenarioError(f"{section}.{exc}") from None


def _robots(f):
    """The plant and the controller's model (with their camera, if any)."""
    if f.plant.robot in URDF_ROBOTS:
        plant = _urdf(f.plant.robot)
        if f.plant.friction is not None:
            try:
                plant = plant.with_friction(**f.plant.friction.given())
            except InputError as exc:
                raise ScenarioError(f"plant.{exc}") from None
        model = plant if f.model is None else _urdf_model(f.model, plant)
        if f.plant.environment is not None:  # last: the arm's own model is the law's
            plant = _environment(f.plant, plant)
    else:
        plant = _arm("plant", f.plant.given(), None)
        model = plant if f.model is None else _model(f.model, plant)
    cam_model = f.model.camera if f.model is not None else None
    if f.camera is not None:  # the arm seen by a camera: the task space is the image
        cam = _camera("camera", f.camera)
        guess = cam if cam_model is None else _camera("model.camera", cam_model, base=cam)
        plant, model = VisualArm(plant, cam), VisualArm(model, guess)
    elif cam_model is not None:
        raise ScenarioError("model.camera: there is no [camera] section")
    return plant, model


def _measured_tool(table, plant, cls):
    """The plant a pose-measuring law reads (``cls.measures_pose``): the arm measured
    by the pose of its tip with ``[plant] tool`` (:meth:`UrdfRobot.pose_task`); the
    model stays the arm without the tool."""
    tool = getattr(table, "tool", None)
    if not cls.measures_pose:
        if tool is not None:
            raise ScenarioError(f"plant.tool: law {cls.name!r} does not read the tool's pose; a tool on the plant "
                                "is for a pose-measuring law (adaptive-pose)")  # fmt: skip
        return plant
    from ..references.pose import orientation
    from ..robots.urdf import UrdfRobot

    if not isinstance(plant, UrdfRobot):
        raise ScenarioError(f"plant.robot: law {cls.name!r} reads the measured pose of a URDF arm's tool")
    pair = None
    if tool is not None:
        t = np.zeros(3) if tool.position is None else vector("plant.tool.position", tool.position, 3)
        R = np.eye(3) if tool.orientation is None else orientation("plant.tool.orientation",
                                                                   tool.orientation.value())  # fmt: skip
        pair = (R, t)
    return plant.pose_task(tool=pair)


def _environment(table, plant):
    """The plant meeting ``[plant.environment]`` at its contact point."""
    from ..references.pose import orientation
    from ..robots.contact import Environment, with_environment

    e = table.environment
    R = np.eye(3) if e.orientation is None else orientation("plant.environment.orientation",
                                                             e.orientation.value())  # fmt: skip
    if e.point is not None:
        point = vector("plant.environment.point", e.point, 3)
    elif table.tool is not None and table.tool.position is not None:
        point = vector("plant.tool.position", table.tool.position, 3)
    else:
        point = None
    try:
        env = Environment(shape=e.shape, origin=vector("plant.environment.origin", e.origin, 3), R=R,
                          half=e.half, stiffness=e.stiffness, damping=e.damping, friction=e.friction, v_s=e.v_s,
                          where="plant.environment")  # fmt: skip
    except InputError as exc:
        raise ScenarioError(str(exc)) from None
    return with_environment(plant, env, point)


def _disturbance(pulses, plant, sim, pickup) -> tuple:
    """The [[plant.disturbance]] pulses, checked against the arm and the run."""
    out = []
    for i, p in enumerate(pulses):
        if p.joint > plant.n:
            raise ScenarioError(f"plant.disturbance[{i}].joint: expected 1 .. {plant.n}, got {p.joint}")
        if p.start >= float(sim["t_final"]):
            raise ScenarioError(f"plant.disturbance[{i}].start: expected a time before t_final = "
                                f"{float(sim['t_final']):g} s, got {p.start:g}")  # fmt: skip
        out.append((p.joint - 1, float(p.start), float(p.duration), float(p.size)))
    if pickup is not None:
        raise ScenarioError("plant.disturbance: not with [plant.pickup] in the same run")
    return tuple(out)


def _pushes(pushes, sim, pickup) -> tuple:
    """The [[plant.push]] forces, checked against the run."""
    out = []
    for i, p in enumerate(pushes):
        F = vector(f"plant.push[{i}].force", p.force, 3)
        if p.start >= float(sim["t_final"]):
            raise ScenarioError(f"plant.push[{i}].start: expected a time before t_final = "
                                f"{float(sim['t_final']):g} s, got {p.start:g}")  # fmt: skip
        out.append((float(p.start), float(p.duration), F))
    if pickup is not None:
        raise ScenarioError("plant.push: not with [plant.pickup] in the same run")
    return tuple(out)


def push_force(pushes, t: float) -> np.ndarray:
    """(3,) N, the sum of the pushes acting at t."""
    out = np.zeros(3)
    for start, duration, F in pushes or ():
        if start <= t < start + duration:
            out += F
    return out


def disturbance_torque(pulses, n: int, pushes=None, robot=None):
    """(t, q) -> (n,) N m, the sum of the pulses acting at t and of the pushes' J_p(q)^T F
    (``robot``'s tip frame)."""

    def tau(t, q=None):
        out = np.zeros(n)
        for j, start, duration, size in pulses or ():
            if start <= t < start + duration:
                out[j] += size
        F = push_force(pushes, t)
        if np.any(F != 0):
            out += robot.frame_jacobian(q)[:3].T @ F
        return out

    return tau


#: the modes a pickup runs in: the error-controlled ones, whose two segments join at the
#: pickup's sample exactly (a digital controller's would restart its hold there)
PICKUP_MODES = ("adaptive", "stiff", "auto")


def pickup_mode_error(mode) -> str:
    return (f"plant.pickup: runs in the error-controlled modes ({', '.join(PICKUP_MODES)}), "
            f"got mode = {mode!r}")  # fmt: skip


def _pickup(v, plant, sim) -> tuple:
    """(time, the plant carrying the payload from then on)."""
    t_final = sim.get("t_final", 0.0)
    if not v.time < t_final:
        raise ScenarioError(f"plant.pickup.time: expected a time before t_final = {t_final:g} s, got {v.time:g}")
    if sim.get("mode", "adaptive") not in PICKUP_MODES:
        raise ScenarioError(pickup_mode_error(sim.get("mode")))
    try:
        after = plant.with_payload(v.mass, v.com, v.inertia, frame=v.frame)
    except InputError as exc:
        raise ScenarioError(f"plant.pickup.{str(exc).removeprefix('payload.')}") from None
    return float(v.time), after


def _urdf_model(m, plant):
    """The controller's model of a URDF plant: the plant, without its friction
    (``friction = false``), with the regressor's extra columns (``columns``)."""
    given = m.given()
    other = sorted(set(given) - {"friction", "columns", "payload"})
    if other:
        raise ScenarioError(f"model.{other[0]}: a URDF plant's model takes only friction, columns and "
                            "payload; give the law's initial estimates")  # fmt: skip
    if given.get("payload") and given.get("columns"):
        raise ScenarioError("model.columns: a payload's parameters have no friction columns")
    model = plant
    if given.get("friction") is False:
        fr = plant.friction
        model = plant.with_friction(coulomb=0.0, viscous=0.0, stribeck=0.0, armature=fr["armature"])
    if given.get("payload"):
        return model.parametrized("payload")
    cols = given.get("columns") or []
    if cols:
        model = model.parametrized("standard", friction="coulomb" in cols, armature="armature" in cols)
    return model


def _model(m, plant: TwoLinkArm) -> TwoLinkArm:
    """The controller's model of a two-link plant: the plant, changed or scaled."""
    for key in ("friction", "columns", "payload"):
        if m.given().get(key) is not None:
            raise ScenarioError(f"model.{key}: only a URDF plant's model has friction (plant.robot = "
                                "'two-link-urdf' is the chapter's arm from its URDF)")  # fmt: skip
    model = _arm("model", {k: v for k, v in m.given().items() if k not in ("friction", "columns", "payload")},
                 plant)  # fmt: skip
    if (m.scale is None) != (m.scale_names is None):
        raise ScenarioError("model.scale: 'scale' and 'scale_names' go together")
    if m.scale is not None:
        try:
            model = model.scaled(m.scale, list(m.scale_names))
        except ValueError as exc:
            raise ScenarioError(f"model.{exc}") from None
    return model


def _camera(field_name: str, t, base=None) -> Camera:
    """A camera from its table; ``base`` fills the keys it leaves out (the guess
    starts from the truth)."""
    look = {"target", "distance", "tilt"} & t.model_fields_set
    pose = {"R", "t"} & t.model_fields_set
    if look and pose:
        raise ScenarioError(f"{field_name}: give R and t, or target, distance and tilt")
    f = t.f if t.f is not None else (base.f if base else None)
    if f is None:
        raise ScenarioError(f"{field_name}.f: missing focal length (px)")
    if t.principal_point is not None:
        u0, v0 = vector(f"{field_name}.principal_point", t.principal_point, 2)
    elif base is not None:
        u0, v0 = base.u0, base.v0
    else:
        raise ScenarioError(f"{field_name}.principal_point: missing [u0, v0] (px)")
    try:
        if pose:
            for k in ("R", "t"):
                if getattr(t, k) is None:
                    raise ScenarioError(f"{field_name}.{k}: missing (R and t go together)")
            if len(t.R) != 3:
                raise ScenarioError(f"{field_name}.R: expected 3 rows, got {len(t.R)}")
            R = np.array([vector(f"{field_name}.R[{i}]", row, 3) for i, row in enumerate(t.R)])
            return Camera(f, u0, v0, R, vector(f"{field_name}.t", t.t, 3))
        for k in ("target", "distance", "tilt"):
            if getattr(t, k) is None and base is None:
                raise ScenarioError(f"{field_name}.{k}: missing")
        target = vector(f"{field_name}.target", t.target, 3) if t.target is not None else base._target
        dist = t.distance if t.distance is not None else base._distance
        tilt = t.tilt if t.tilt is not None else base._tilt
        cam = Camera.looking_at(target, dist, tilt, f, u0, v0)
        cam._target, cam._distance, cam._tilt = target, dist, tilt
        return cam
    except InputError as exc:  # Camera's own checks name camera.*: give the file's path
        msg = str(exc)
        if not msg.startswith("camera."):
            raise
        raise InputError(f"{field_name}.{msg[len('camera.'):]}") from None


def _jacobian(path, v, plant, model) -> dict:
    if not isinstance(model, TwoLinkArm):
        raise ScenarioError(f"{path}: wrong link lengths need the two-link arm")
    return {"jacobian": _arm(path, v.given(), model)}


def _tip_error(path, v, plant, model) -> dict:
    th = np.array(model.kinematic_params, dtype=float)
    if th.size < 3:
        raise ScenarioError(f"{path}: the model has no tip translation")
    th[-3:] += vector(path, v, 3)  # the tool offset (the last translation) is off by this
    return {"theta_k_hat0": th}


def _projection(key):
    def convert(path, v, plant, model) -> dict:
        return {key: {b: x if b == "layer" else np.array(x) for b, x in v.given().items()}}

    return convert


#: shared key -> how its validated value becomes constructor arguments
#: (path, value, plant, model) -> {argument: value}; the other keys: sized gains by
#: the law's space, strings and flags as they are, numbers and lists as floats
CONVERT = {
    "jacobian": _jacobian,
    "depth_floor": lambda path, v, plant, model: {"depth_floor": tuple(vector(path, v, 3))},
    "theta_k_hat0_tip_error": _tip_error,
    "theta_d_hat0_scale": lambda path, v, plant, model: {
        "theta_d_hat0": v * np.asarray(model.dynamic_params)
    },
    **{k: _projection(k) for k in ("projection", "projection_k", "projection_d")},
}
#: keys that set the random draw of the initial estimates: key -> its name in the record
RANDOM_KEYS = {"seed": "seed", "theta_hat_uniform": "uniform"}


def _controller_args(ctrl, plant, model) -> tuple[dict, dict]:
    """The law's constructor arguments from its table, and the random-draw record."""
    entry = registry.law_file(ctrl.law)
    args, random_init = {}, {}
    for k, v in ctrl.given().items():
        if k == "law":
            continue
        path = f"controller.{k}"
        own = k in entry.keys
        if k in entry.sizes or (k in SIZED_GAINS and not own):
            size = plant.n if entry.size_space(k) == "joint" else plant.m
            args[k] = gain(path, v, size)
        elif k in CONVERT and not own:
            args.update(CONVERT[k](path, v, plant, model))
        elif k in RANDOM_KEYS and not own:
            random_init[RANDOM_KEYS[k]] = v
        elif isinstance(v, (str, bool, int)):
            args[k] = v
        else:
            args[k] = _array(v)
    if random_init:
        if set(random_init) != {"seed", "uniform"}:
            raise ScenarioError(
                "controller.seed: theta_hat_uniform and seed go together "
                "(random initial estimates need both)"
            )
        for k in ("theta_k_hat0", "theta_d_hat0"):
            if k in args:
                raise ScenarioError(f"controller.{k}: given twice (and drawn by theta_hat_uniform)")
        rng = np.random.default_rng(random_init["seed"])
        lo, hi = random_init["uniform"]
        args["theta_k_hat0"] = rng.uniform(lo, hi, len(model.kinematic_params))
        args["theta_d_hat0"] = rng.uniform(lo, hi, len(model.dynamic_params))
    return args, random_init


def _out_of_reach(plant, value, label: str) -> ScenarioError:
    return ScenarioError(
        f"{label}: {np.asarray(value).tolist()} is out of reach of the plant "
        f"(|x| must lie in [{abs(plant.l1 - plant.l2):g}, {plant.l1 + plant.l2:g}] m)"
    )


def _pose_reference(r, plant, frame, q0) -> Reference:
    """A pose law's reference (kinds pose, pose-move, pose-lissajous, pose-timed): the
    NumPy statement of :mod:`manipctl.references.pose`, compiled; what a table leaves
    out is the law's frame at q(0)."""
    from ..references import pose as pr
    from ..references.pose import PoseReference

    if r.kind not in schema.POSE_REFERENCES:
        raise ScenarioError(f"reference.kind: a pose law takes a pose reference ({', '.join(schema.POSE_REFERENCES)}), "
                            f"got {r.kind!r}")  # fmt: skip
    try:  # a plant measured by its tool's pose: the tool's pose at q(0)
        R0, p0 = plant.task_pose(q0) if plant.info.get("task") == "pose" else plant.frame_pose(q0, frame)
    except InputError as exc:  # the law's frame, named in its table
        raise ScenarioError(f"controller.{exc}") from None

    def pose(path, table, relative=False, base=(p0, R0)):
        """(p, R) of a Pose table at ``path``; left out: ``base``; ``relative``: offsets from it."""
        bp, bR = base
        p, R = bp.copy(), bR.copy()
        if table is not None and table.position is not None:
            d = vector(f"{path}.position", table.position, 3)
            p = bp + d if relative else d
        if table is not None and table.orientation is not None:
            Ro = pr.orientation(f"{path}.orientation", table.orientation.value())
            R = Ro @ bR if relative else Ro
        return p, R

    try:
        if r.kind == "pose":
            p, R = pose("reference", r, r.relative)
            return PoseReference(pr.PoseSetpoint(p, R), label="pose set point")
        if r.kind == "pose-move":
            start = pose("reference.start", r.start)
            end = pose("reference.end", r.end, r.relative, base=start)
            return PoseReference(pr.PoseMove(*start, *end, r.duration, r.t0, r.ramp), label="pose move")
        if r.kind == "pose-lissajous":
            pc, Rc = pose("reference.center", r.center)
            e1, e2 = vector("reference.e1", r.e1, 3), vector("reference.e2", r.e2, 3)
            for name, e in (("e1", e1), ("e2", e2)):
                if abs(np.linalg.norm(e) - 1.0) > 1e-6:
                    raise ScenarioError(f"reference.{name}: expected a unit vector, got |{name}| = "
                                        f"{np.linalg.norm(e):.6g}")  # fmt: skip
            W = 2.0 * np.pi / r.period
            src = pr.PoseLissajous(pc, Rc, r.A, r.B, W, r.k, r.phase, e1, e2, np.radians(r.theta_max_deg), r.axis)
            return PoseReference(src, label="figure-8" if (r.k == 2 and r.phase == 0) else "pose lissajous")
        n = len(r.times)
        if len(r.positions) != n:
            raise ScenarioError(f"reference.positions: expected {n} positions (one per time), got {len(r.positions)}")
        P = [vector(f"reference.positions[{i}]", x, 3) for i, x in enumerate(r.positions)]
        return PoseReference(pr.TimedPoses(r.times, P, [o.value() for o in r.orientations]), label="timed poses")
    except InputError as exc:  # the NumPy references name reference.* already
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith("reference") else f"reference.{msg}") from None


def _reference(r, plant, space: str) -> Reference:
    if r.kind in schema.POSE_REFERENCES:
        raise ScenarioError(f"reference.kind: {r.kind!r} is a pose reference, for a pose law "
                            f"(cartesian-impedance, operational-space); this law is {space}-space")  # fmt: skip
    size = plant.n if space == "joint" else plant.m
    if r.kind == "setpoint":
        pos, other = ("q_d", "x_d") if space == "joint" else ("x_d", "q_d")
        if getattr(r, other) is not None:
            raise ScenarioError(f"reference.{other}: a {space}-space law reads {pos}")
        if getattr(r, pos) is None:
            raise ScenarioError(f"reference.{pos}: missing set-point for a {space}-space law")
        value = vector(f"reference.{pos}", getattr(r, pos), size)
        if space == "task" and plant.has("inverse_kinematics") and not plant.reachable(value):
            raise _out_of_reach(plant, value, "reference.x_d")
        return Reference.setpoint(value, space=space)
    if r.kind == "file":
        raise ScenarioError(
            "reference.path: a file reference is read with the scenario file (load_scenario)"
        )
    if r.kind in ("eq107", "eq108"):
        want = "joint" if r.kind == "eq107" else "task"
        if want != space:
            raise ScenarioError(
                f"reference.kind: {r.kind} is a {want}-space reference, the law is {space}-space"
            )
        return Reference.eq107() if r.kind == "eq107" else Reference.eq108()
    offset = vector("reference.offset", r.offset, size)
    slope = vector("reference.slope", r.slope, size) if r.slope is not None else None
    terms = []
    for i, term in enumerate(r.terms):
        p = f"reference.terms[{i}]"
        phase = term.phase if term.phase is not None else [0.0] * size
        terms.append(tuple(vector(f"{p}.{k}", x, size) for k, x in
                           (("amp", term.amp), ("omega", term.omega), ("phase", phase))))  # fmt: skip
    try:
        return Reference(offset, slope=slope, terms=terms, space=space, label="trig")
    except InputError as exc:  # Reference names its argument: give the file's path
        raise InputError(f"reference.{exc}") from None


def _initial(init, plant, model):
    """q(0), dq(0) and the record of how q(0) was given."""
    if (init.q0 is None) == (init.x0 is None):
        raise ScenarioError("initial.q0: give exactly one of q0 (rad) or x0 (m)")
    if init.q0 is not None:
        q0 = vector("initial.q0", init.q0, plant.n)
        initial = {"q0": q0.tolist()}
    elif plant.has("back_project"):  # a pixel: the ray to the arm's plane, elbow up
        x0 = vector("initial.x0", init.x0, plant.m)
        try:
            q0 = plant.back_project(x0)
        except ValueError:
            raise ScenarioError(f"initial.x0: pixel {x0.tolist()} is out of the arm's reach") from None
        initial = {"x0": x0.tolist(), "elbow": "up", "q0": q0.tolist()}
    else:
        if not plant.has("inverse_kinematics"):
            raise ScenarioError("initial.x0: this robot has no closed-form inverse kinematics; give q0")
        x0 = vector("initial.x0", init.x0, plant.m)
        try:
            q0 = plant.inverse_kinematics(x0, elbow=init.elbow)
        except ValueError:
            raise _out_of_reach(plant, x0, "initial.x0") from None
        initial = {"x0": x0.tolist(), "elbow": init.elbow, "q0": q0.tolist()}
    dq0 = vector("initial.dq0", init.dq0, plant.n) if init.dq0 is not None else np.zeros(plant.n)
    if plant.has("depth"):
        for label, robot in (("camera", plant), ("model.camera", model)):
            if not robot.depth(q0) > 0:
                raise ScenarioError(
                    f"{label}: the feature is behind the camera at q(0) (depth {robot.depth(q0):.3g} m)"
                )
    return q0, dq0, initial


def parse_sim(table: dict, prefix: str = "simulation") -> dict:
    """Simulation settings (a [simulation] table or overrides) as keyword arguments
    for ``simulate``; ``t_final`` is required in a scenario's own table."""
    model = schema.Simulation if prefix == "simulation" else schema.SimulationSettings
    return validate(model, table, prefix).settings()
