"""Scenarios as data: the chapter's experiments as TOML files, and their loader.

A scenario names a plant, the controller's model of it, a law with its gains, a
reference, an initial state, the simulation settings and the claims the run must
satisfy. See ``pd-gravity.toml`` for a commented example. The loader checks every
field and raises :class:`ScenarioError` with one line naming the field and what
was expected.

Numbers may be written as TOML numbers or as short expressions in ``pi``, e.g.
``"pi/4"`` or ``"-2*pi/3"``.
"""

from __future__ import annotations

import ast
import math
import operator
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..control import (
    PID,
    AdaptiveGravity,
    AdaptiveJacobian,
    ApproxJacobianInverse,
    ApproxJacobianJointDamping,
    ApproxJacobianPD,
    ApproxJacobianTranspose,
    DesiredRegressor,
    PDDesiredGravity,
    PDGravity,
    PIDGravity,
    SaturatedPID,
    SlotineLi,
    TaskPDGravity,
)
from ..control.saturation import KINDS as SATURATIONS
from ..control.visual import Camera, VisualArm, VisualServo
from ..errors import InputError
from ..references import Reference
from ..robots.base import Robot
from ..robots.two_link import PARAM_NAMES, TwoLinkArm
from ..sensors import Sensor
from ..simulate import MODES

#: a scenario file is invalid (the project's one bad-input error, manipctl.errors)
ScenarioError = InputError


# law name -> (class, required gains, optional gains)
LAWS = {
    "pd-gravity": (PDGravity, ("Kp", "Kv"), ()),
    "pd-desired-gravity": (PDDesiredGravity, ("Kp", "Kv"), ()),
    "pid": (PID, ("Kp", "Ki", "Kv"), ()),
    "saturated-pid": (SaturatedPID, ("Kp", "Ki", "Kv"), ("saturation", "level")),
    "pid-gravity": (PIDGravity, ("Kp", "Ki", "Kv"), ()),
    "task-pd-gravity": (TaskPDGravity, ("Kp", "Kv"), ()),
    "adaptive-gravity": (
        AdaptiveGravity,
        ("Kp", "Kv", "L"),
        ("alpha", "saturation", "level", "phi_hat0", "projection", "desired"),
    ),
    "slotine-li": (SlotineLi, ("Ks", "lambda", "L"), ("theta_hat0", "projection")),
    "desired-regressor": (
        DesiredRegressor,
        ("Kp", "Kv", "L"),
        ("alpha", "saturation", "level", "theta_hat0", "projection"),
    ),
    "approx-jacobian": (ApproxJacobianPD, ("Kp", "Kv", "jacobian"), ("saturation", "level")),
    "approx-jacobian-joint-damping": (
        ApproxJacobianJointDamping,
        ("Kp", "Kv", "jacobian"),
        ("saturation", "level"),
    ),
    "approx-jacobian-adaptive-gravity-inverse": (
        ApproxJacobianInverse,
        ("Kp", "Kv", "jacobian", "L"),
        ("alpha", "saturation", "level", "phi_hat0", "projection"),
    ),
    "approx-jacobian-adaptive-gravity": (
        ApproxJacobianTranspose,
        ("Kp", "Kv", "jacobian", "L"),
        ("alpha", "saturation", "level", "phi_hat0", "projection"),
    ),
    "approx-jacobian-adaptive-gravity-joint-damped": (
        ApproxJacobianTranspose,
        ("Kp", "Kv", "jacobian", "L"),
        ("alpha", "saturation", "level", "phi_hat0", "projection"),
        {"damping": "joint"},
    ),
    "adaptive-jacobian": (
        AdaptiveJacobian,
        ("Kp", "Kv", "alpha", "Lk", "Ld"),
        (
            "theta_k_hat0",
            "theta_d_hat0",
            "projection_k",
            "projection_d",
            "theta_hat_uniform",
            "seed",
            "theta_k_hat0_tip_error",
            "theta_d_hat0_scale",
            "nullspace_gain",
        ),
    ),
    "visual-servo": (
        VisualServo,
        ("Kp", "Kv", "alpha", "Ld"),
        ("Lk", "Lz", "Lk_scale", "Lz_scale", "adapt_depth", "depth_floor"),
    ),
}
#: laws whose Kv damps the joints (n x n); elsewhere Kv is sized like Kp
JOINT_KV = {"approx-jacobian-joint-damping", "approx-jacobian-adaptive-gravity-joint-damped"}
#: gains sized by the robot (n in joint space, m in task space); the others (L,
#: lambda, alpha, estimates) are read as numbers or arrays and checked by the law
SIZED_GAINS = ("Kp", "Ki", "Kv", "Ks")
#: TOML key -> constructor argument, where they differ
ARG_NAMES = {"lambda": "lam"}
ROBOTS = {"two-link": TwoLinkArm}
#: URDF robots (the ``urdf`` extra): name -> constructor
URDF_ROBOTS = {
    "two-link-urdf": lambda: _urdf().two_link(),
    "panda": lambda: _urdf().from_example("panda"),
    "ur5": lambda: _urdf().from_example("ur5"),
}


def _urdf():
    from ..robots.urdf import UrdfRobot

    return UrdfRobot


REFERENCES = ("setpoint", "eq107", "eq108", "trig")
CLAIM_KINDS = (
    "error_below",
    "error_window",
    "error_shrinks",
    "steady_state_below",
    "parameters_converge",
    "estimate_within_bounds",
    "diverges",
    "offset_matches_root",
    "compare",
    "lyapunov_nonincreasing",
    "status_ok",
)
SECTIONS = {
    "name",
    "title",
    "description",
    "figures",
    "plant",
    "model",
    "controller",
    "reference",
    "initial",
    "simulation",
    "claims",
    "notes",
    "sensor",
    "camera",
}
SIM_KEYS = {
    "t_final",
    "mode",
    "rtol",
    "atol",
    "dt_out",
    "rate_hz",
    "substeps",
    "bound",
    "max_steps",
}

_OPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
    ast.USub: operator.neg,
    ast.UAdd: operator.pos,
}


def _eval_expr(node):
    if isinstance(node, ast.Expression):
        return _eval_expr(node.body)
    if (
        isinstance(node, ast.Constant)
        and isinstance(node.value, (int, float))
        and not isinstance(node.value, bool)
    ):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval_expr(node.left), _eval_expr(node.right))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval_expr(node.operand))
    raise ValueError


def _one_of(value, options) -> bool:
    """Whether ``value`` is one of the names ``options`` (a list or a table typed
    where a name belongs is simply not one)."""
    return isinstance(value, str) and value in options


def number(field_name: str, value) -> float:
    """A finite float from a TOML number or a ``pi`` expression string."""
    if isinstance(value, bool):
        raise ScenarioError(f"{field_name}: expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        v = float(value)
    elif isinstance(value, str):
        try:
            v = _eval_expr(ast.parse(value.strip(), mode="eval"))
        except (SyntaxError, ValueError, ZeroDivisionError, OverflowError):
            raise ScenarioError(
                f'{field_name}: expected a number or an expression in pi such as "pi/4", got {value!r}'
            ) from None
    else:
        raise ScenarioError(f"{field_name}: expected a number, got {type(value).__name__}")
    if not math.isfinite(v):
        raise ScenarioError(f"{field_name}: expected a finite number, got {value!r}")
    return v


def vector(field_name: str, value, size: int) -> np.ndarray:
    """A length-``size`` vector of finite numbers."""
    if not isinstance(value, list):
        raise ScenarioError(f"{field_name}: expected a list of {size} numbers, got {value!r}")
    if len(value) != size:
        raise ScenarioError(f"{field_name}: expected {size} numbers, got {len(value)}")
    return np.array([number(f"{field_name}[{i}]", v) for i, v in enumerate(value)])


def gain(field_name: str, value, size: int):
    """A gain: a number, a list of ``size`` numbers (diagonal) or a size x size matrix."""
    if isinstance(value, list) and value and isinstance(value[0], list):
        if len(value) != size:
            raise ScenarioError(
                f"{field_name}: expected a {size}x{size} matrix, got {len(value)} rows"
            )
        return np.array([vector(f"{field_name}[{i}]", row, size) for i, row in enumerate(value)])
    if isinstance(value, list):
        return vector(field_name, value, size)
    return number(field_name, value)


def array(field_name: str, value):
    """A number, a list of numbers or a list of equal-length lists, as floats; the
    law checks the shape."""
    if isinstance(value, list) and value and isinstance(value[0], list):
        width = len(value[0])
        return np.array([vector(f"{field_name}[{i}]", row, width) for i, row in enumerate(value)])
    if isinstance(value, list):
        return vector(field_name, value, len(value))
    return number(field_name, value)


def _projection(field_name: str, value) -> dict:
    """A [controller.projection] table: lower, upper (lists) and an optional layer."""
    if not isinstance(value, dict):
        raise ScenarioError(f"{field_name}: expected a table with lower and upper")
    _unknown(field_name, value, {"lower", "upper", "layer"})
    out = {}
    for k in ("lower", "upper"):
        if k not in value:
            raise ScenarioError(f"{field_name}.{k}: missing bound")
        if not isinstance(value[k], list):
            raise ScenarioError(f"{field_name}.{k}: expected a list of numbers")
        out[k] = vector(f"{field_name}.{k}", value[k], len(value[k]))
    if "layer" in value:
        out["layer"] = number(f"{field_name}.layer", value["layer"])
    return out


def _table(doc: dict, key: str, required: bool = True) -> dict:
    if key not in doc:
        if required:
            raise ScenarioError(f"{key}: missing section [{key}]")
        return {}
    if not isinstance(doc[key], dict):
        raise ScenarioError(f"{key}: expected a table [{key}]")
    return doc[key]


def _unknown(section: str, table: dict, allowed) -> None:
    for k in table:
        if k not in allowed:
            raise ScenarioError(
                f"{section}.{k}: unknown key; expected one of {', '.join(sorted(allowed))}"
            )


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
    claims: list = field(default_factory=list)
    source: str = ""
    notes: str = ""
    initial: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    sensor: object = None

    @property
    def space(self) -> str:
        return LAWS[self.law][0].space

    @property
    def seed(self) -> int | None:
        """The seed of the random initial estimates, if the scenario draws them."""
        return self.random.get("seed")

    def controller(self):
        entry = LAWS[self.law]
        fixed = entry[3] if len(entry) > 3 else {}
        try:
            return entry[0](self.model, **self.controller_args, **fixed)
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


def load_scenario(name_or_path) -> Scenario:
    """Read and validate a scenario (a built-in name or a TOML path)."""
    path = scenario_path(name_or_path)
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path.name}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path.name}: cannot read: {exc}") from None
    return parse_scenario(doc, source=str(path))


def _arm(section: str, table: dict, base: TwoLinkArm | None) -> TwoLinkArm:
    params = {}
    for k, v in table.items():
        if k in PARAM_NAMES:
            params[k] = number(f"{section}.{k}", v)
    try:
        if base is None:
            return TwoLinkArm(**params)
        return base.replace(**params)
    except ValueError as exc:
        raise ScenarioError(f"{section}.{exc}") from None


def parse_scenario(doc: dict, source: str = "") -> Scenario:
    """Validate a parsed TOML document into a :class:`Scenario`."""
    _unknown("scenario", doc, SECTIONS)
    name = doc.get("name", Path(source).stem if source else "scenario")
    if not isinstance(name, str) or not name:
        raise ScenarioError("name: expected a non-empty string")
    if re.search(r"[/\\\x00]", name) or name.startswith("."):
        # the results go to DIR/NAME: a name must not leave DIR
        raise ScenarioError(f"name: expected a plain file name (no folders, no leading dot), got {name!r}")
    for key in ("title", "description", "figures", "notes"):
        if key in doc and not isinstance(doc[key], str):
            raise ScenarioError(f"{key}: expected a string")

    # plant
    plant_t = _table(doc, "plant")
    robot = plant_t.get("robot", "two-link")
    if not _one_of(robot, ROBOTS) and not _one_of(robot, URDF_ROBOTS):
        raise ScenarioError(
            f"plant.robot: expected one of {', '.join([*ROBOTS, *URDF_ROBOTS])}, got {robot!r}"
        )
    model_t = _table(doc, "model", required=False)
    if robot in URDF_ROBOTS:
        _unknown("plant", plant_t, {"robot"})
        if model_t:
            raise ScenarioError(
                "model: a URDF plant has no parameter overrides; give the law's initial estimates"
            )
        plant = URDF_ROBOTS[robot]()
        model_t = None
    else:
        _unknown("plant", plant_t, {"robot", *PARAM_NAMES})
        plant = _arm("plant", plant_t, None)
    cam_model = None
    if model_t is not None and "camera" in model_t:
        model_t = dict(model_t)
        cam_model = model_t.pop("camera")
    model = plant if model_t is None else _parse_model(model_t, plant)
    if "camera" in doc:  # the arm seen by a camera: the task space is the image
        cam = _camera("camera", doc["camera"])
        plant = VisualArm(plant, cam)
        guess = cam if cam_model is None else _camera("model.camera", cam_model, base=cam)
        model = VisualArm(model, guess)
    elif cam_model is not None:
        raise ScenarioError("model.camera: there is no [camera] section")
    return _parse_rest(doc, name, plant, model, source)


def _camera(field_name: str, t, base=None):
    """A [camera] table: f (px), principal_point [u0, v0] (px), and either R and t
    (world to camera) or target (m), distance (m) and tilt (rad from the plane normal).
    ``base`` fills keys that the table leaves out (the guess starts from the truth)."""
    if not isinstance(t, dict):
        raise ScenarioError(f"{field_name}: expected a table")
    _unknown(field_name, t, {"f", "principal_point", "R", "t", "target", "distance", "tilt"})
    look = {"target", "distance", "tilt"} & set(t)
    pose = {"R", "t"} & set(t)
    if look and pose:
        raise ScenarioError(f"{field_name}: give R and t, or target, distance and tilt")
    f = number(f"{field_name}.f", t["f"]) if "f" in t else (base.f if base else None)
    if f is None:
        raise ScenarioError(f"{field_name}.f: missing focal length (px)")
    if "principal_point" in t:
        u0, v0 = vector(f"{field_name}.principal_point", t["principal_point"], 2)
    elif base is not None:
        u0, v0 = base.u0, base.v0
    else:
        raise ScenarioError(f"{field_name}.principal_point: missing [u0, v0] (px)")
    try:
        if pose:
            for k in ("R", "t"):
                if k not in t:
                    raise ScenarioError(f"{field_name}.{k}: missing (R and t go together)")
            R = np.array([vector(f"{field_name}.R[{i}]", row, 3) for i, row in enumerate(t["R"])])
            return Camera(f, u0, v0, R, vector(f"{field_name}.t", t["t"], 3))
        for k in ("target", "distance", "tilt"):
            if k not in t and base is None:
                raise ScenarioError(f"{field_name}.{k}: missing")
        target = vector(f"{field_name}.target", t["target"], 3) if "target" in t else base._target
        dist = (
            number(f"{field_name}.distance", t["distance"]) if "distance" in t else base._distance
        )
        tilt = number(f"{field_name}.tilt", t["tilt"]) if "tilt" in t else base._tilt
        if not dist > 0:
            raise ScenarioError(f"{field_name}.distance: expected a positive distance (m)")
        cam = Camera.looking_at(target, dist, tilt, f, u0, v0)
        cam._target, cam._distance, cam._tilt = target, dist, tilt
        return cam
    except InputError as exc:  # Camera's own checks name camera.*: give the file's path
        msg = str(exc)
        if not msg.startswith("camera."):
            raise
        raise InputError(f"{field_name}.{msg[len('camera.'):]}") from None


def _parse_model(model_t: dict, plant):
    """The controller's model of a TwoLinkArm plant: the plant, changed or scaled."""
    _unknown("model", model_t, {"scale", "scale_names", *PARAM_NAMES})
    model = _arm("model", model_t, plant)
    if "scale" in model_t or "scale_names" in model_t:
        if "scale" not in model_t or "scale_names" not in model_t:
            raise ScenarioError("model.scale: 'scale' and 'scale_names' go together")
        factor = number("model.scale", model_t["scale"])
        names = model_t["scale_names"]
        if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
            raise ScenarioError("model.scale_names: expected a list of parameter names")
        for x in names:
            if not _one_of(x, PARAM_NAMES):
                raise ScenarioError(
                    f"model.scale_names: unknown parameter {x!r}; expected some of {', '.join(PARAM_NAMES)}"
                )
        try:
            model = model.scaled(factor, names)
        except ValueError as exc:
            raise ScenarioError(f"model.{exc}") from None
    return model


def _parse_rest(doc: dict, name: str, plant, model, source: str) -> Scenario:
    """Everything after the plant and the model."""
    # controller
    ctrl_t = _table(doc, "controller")
    law = ctrl_t.get("law")
    if not _one_of(law, LAWS):
        raise ScenarioError(f"controller.law: expected one of {', '.join(LAWS)}, got {law!r}")
    cls, required, optional = LAWS[law][:3]
    _unknown("controller", ctrl_t, {"law", *required, *optional})
    size = plant.n if cls.space == "joint" else plant.m
    args = {}
    random_init = {}
    for k in required:
        if k not in ctrl_t:
            raise ScenarioError(f"controller.{k}: missing gain for law {law!r}")
    for k in (*required, *optional):
        if k not in ctrl_t:
            continue
        field_name = f"controller.{k}"
        v = ctrl_t[k]
        if k in SIZED_GAINS:
            value = gain(field_name, v, plant.n if (k == "Kv" and law in JOINT_KV) else size)
        elif k == "jacobian":
            if not isinstance(model, TwoLinkArm):
                raise ScenarioError(f"{field_name}: wrong link lengths need the two-link arm")
            if not isinstance(v, dict):
                raise ScenarioError(
                    f"{field_name}: expected a table of the model's parameters to change, "
                    "e.g. {{ l1 = 0.22, l2 = 0.18 }}"
                )
            _unknown(field_name, v, set(PARAM_NAMES))
            value = _arm(field_name, v, model)
        elif k == "depth_floor":
            value = tuple(vector(field_name, v, 3))
        elif k == "seed":
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ScenarioError(f"{field_name}: expected a non-negative integer, got {v!r}")
            random_init["seed"] = v
            continue
        elif k == "theta_k_hat0_tip_error":
            err = vector(field_name, v, 3)
            th = np.array(model.kinematic_params, dtype=float)
            if th.size < 3:
                raise ScenarioError(f"{field_name}: the model has no tip translation")
            th[-3:] += err  # the tool offset (the last translation) is wrong by this much
            args["theta_k_hat0"] = th
            continue
        elif k == "theta_d_hat0_scale":
            scale = number(field_name, v)
            if not 0 < abs(scale) < 1e100:
                raise ScenarioError(f"{field_name}: expected a factor of moderate size, got {scale:g}")
            args["theta_d_hat0"] = scale * np.asarray(model.dynamic_params)
            continue
        elif k == "theta_hat_uniform":
            lo_hi = vector(field_name, v, 2)
            if not lo_hi[0] < lo_hi[1]:
                raise ScenarioError(f"{field_name}: expected [low, high] with low < high")
            random_init["uniform"] = lo_hi.tolist()
            continue
        elif k == "saturation":
            if not _one_of(v, SATURATIONS):
                raise ScenarioError(
                    f"{field_name}: expected one of {', '.join(SATURATIONS)}, got {v!r}"
                )
            value = v
        elif k in ("desired", "adapt_depth"):
            if not isinstance(v, bool):
                raise ScenarioError(f"{field_name}: expected true or false, got {v!r}")
            value = v
        elif k in ("projection", "projection_k", "projection_d"):
            value = _projection(field_name, v)
        else:
            value = array(field_name, v)
        args[ARG_NAMES.get(k, k)] = value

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

    # reference
    ref_t = _table(doc, "reference")
    kind = ref_t.get("kind", "setpoint")
    if not _one_of(kind, REFERENCES):
        raise ScenarioError(
            f"reference.kind: expected one of {', '.join(REFERENCES)}, got {kind!r}"
        )
    space = cls.space
    pos = "q_d" if space == "joint" else "x_d"
    if kind == "setpoint":
        _unknown("reference", ref_t, {"kind", pos})
        if pos not in ref_t:
            raise ScenarioError(f"reference.{pos}: missing set-point for a {space}-space law")
        value = vector(f"reference.{pos}", ref_t[pos], size)
        if space == "task" and plant.has("inverse_kinematics") and not plant.reachable(value):
            raise ScenarioError(
                f"reference.x_d: {value.tolist()} is out of reach of the plant "
                f"(|x| must lie in [{abs(plant.l1 - plant.l2):g}, {plant.l1 + plant.l2:g}] m)"
            )
        reference = Reference.setpoint(value, space=space)
    elif kind in ("eq107", "eq108"):
        _unknown("reference", ref_t, {"kind"})
        want = "joint" if kind == "eq107" else "task"
        if want != space:
            raise ScenarioError(
                f"reference.kind: {kind} is a {want}-space reference, the law is {space}-space"
            )
        reference = Reference.eq107() if kind == "eq107" else Reference.eq108()
    else:
        _unknown("reference", ref_t, {"kind", "offset", "slope", "terms"})
        offset = vector("reference.offset", ref_t.get("offset"), size)
        slope = vector("reference.slope", ref_t["slope"], size) if "slope" in ref_t else None
        terms = []
        raw_terms = ref_t.get("terms", [])
        if not isinstance(raw_terms, list):
            raise ScenarioError("reference.terms: expected a list of tables")
        for i, term in enumerate(raw_terms):
            if not isinstance(term, dict):
                raise ScenarioError(
                    f"reference.terms[{i}]: expected a table with amp, omega, phase"
                )
            _unknown(f"reference.terms[{i}]", term, {"amp", "omega", "phase"})
            for key in ("amp", "omega"):
                if key not in term:
                    raise ScenarioError(
                        f"reference.terms[{i}].{key}: missing; a term is amp sin(omega t + phase)"
                        " (phase defaults to 0)"
                    )
            terms.append(
                tuple(
                    vector(f"reference.terms[{i}].{k}", term.get(k, [0.0] * size), size)
                    for k in ("amp", "omega", "phase")
                )
            )
        try:
            reference = Reference(offset, slope=slope, terms=terms, space=space, label="trig")
        except InputError as exc:  # Reference names its argument: give the file's path
            raise InputError(f"reference.{exc}") from None

    # initial state
    init_t = _table(doc, "initial")
    _unknown("initial", init_t, {"q0", "x0", "elbow", "dq0"})
    initial = {}
    if ("q0" in init_t) == ("x0" in init_t):
        raise ScenarioError("initial.q0: give exactly one of q0 (rad) or x0 (m)")
    if "q0" in init_t:
        q0 = vector("initial.q0", init_t["q0"], plant.n)
        initial["q0"] = q0.tolist()
    elif plant.has("back_project"):  # a pixel: the ray to the arm's plane, elbow up
        x0 = vector("initial.x0", init_t["x0"], plant.m)
        try:
            q0 = plant.back_project(x0)
        except ValueError:
            raise ScenarioError(
                f"initial.x0: pixel {x0.tolist()} is out of the arm's reach"
            ) from None
        initial.update(x0=x0.tolist(), elbow="up", q0=q0.tolist())
    else:
        if not plant.has("inverse_kinematics"):
            raise ScenarioError(
                "initial.x0: this robot has no closed-form inverse kinematics; give q0"
            )
        x0 = vector("initial.x0", init_t["x0"], plant.m)
        elbow = init_t.get("elbow", "up")
        if not _one_of(elbow, ("up", "down")):
            raise ScenarioError(f"initial.elbow: expected 'up' or 'down', got {elbow!r}")
        try:
            q0 = plant.inverse_kinematics(x0, elbow=elbow)
        except ValueError:
            raise ScenarioError(
                f"initial.x0: {x0.tolist()} is out of reach of the plant "
                f"(|x| must lie in [{abs(plant.l1 - plant.l2):g}, {plant.l1 + plant.l2:g}] m)"
            ) from None
        initial.update(x0=x0.tolist(), elbow=elbow, q0=q0.tolist())
    dq0 = vector("initial.dq0", init_t["dq0"], plant.n) if "dq0" in init_t else np.zeros(plant.n)
    if plant.has("depth"):
        for label, robot in (("camera", plant), ("model.camera", model)):
            if not robot.depth(q0) > 0:
                raise ScenarioError(
                    f"{label}: the feature is behind the camera at q(0) (depth {robot.depth(q0):.3g} m)"
                )

    # simulation
    sim_t = _table(doc, "simulation")
    _unknown("simulation", sim_t, SIM_KEYS)
    sim = parse_sim(sim_t)

    # the task-space sensor (digital controllers only)
    sensor = None
    if "sensor" in doc:
        sens_t = _table(doc, "sensor")
        _unknown("sensor", sens_t, {"sigma", "delay", "derivative", "cutoff", "seed"})
        kw = {}
        for k in ("sigma", "cutoff"):
            if k in sens_t:
                kw[k] = number(f"sensor.{k}", sens_t[k])
        for k in ("delay", "seed"):
            if k in sens_t:
                v = sens_t[k]
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ScenarioError(f"sensor.{k}: expected an integer >= 0, got {v!r}")
                kw[k] = v
        if "derivative" in sens_t:
            kw["derivative"] = sens_t["derivative"]
        sensor = Sensor(**kw)
        if sim.get("mode") != "zoh":
            raise ScenarioError('sensor: a sensor needs [simulation] mode = "zoh"')
        if cls.space != "task":
            raise ScenarioError(f"sensor: law {law!r} does not read the task-space measurement")

    # claims
    claims = doc.get("claims", [])
    if not isinstance(claims, list):
        raise ScenarioError("claims: expected an array of tables [[claims]]")
    parsed = []
    for i, c in enumerate(claims):
        parsed.append(parse_claim(f"claims[{i}]", c))

    sc = Scenario(
        name=name,
        title=doc.get("title", name),
        description=doc.get("description", ""),
        figures=doc.get("figures", ""),
        plant=plant,
        model=model,
        law=law,
        controller_args=args,
        reference=reference,
        q0=q0,
        dq0=dq0,
        sim=sim,
        claims=parsed,
        source=source,
        notes=doc.get("notes", ""),
        initial=initial,
        random=random_init,
        sensor=sensor,
    )
    sc.controller()  # validates the gains (positive definite, ...)
    return sc


def parse_sim(sim_t: dict, prefix: str = "simulation") -> dict:
    """Validate the [simulation] table; returns keyword arguments for ``simulate``."""
    sim = {}
    if "t_final" not in sim_t and prefix == "simulation":
        raise ScenarioError("simulation.t_final: missing duration (s)")
    for k in ("t_final", "rtol", "atol", "dt_out", "rate_hz", "bound"):
        if k in sim_t:
            v = number(f"{prefix}.{k}", sim_t[k])
            if v <= 0:
                raise ScenarioError(f"{prefix}.{k}: expected a positive number, got {v:g}")
            sim[k] = v
    for k in ("substeps", "max_steps"):
        if k in sim_t:
            v = sim_t[k]
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ScenarioError(f"{prefix}.{k}: expected an integer >= 1, got {v!r}")
            sim[k] = v
    if "mode" in sim_t:
        if not _one_of(sim_t["mode"], MODES):
            raise ScenarioError(
                f"{prefix}.mode: expected one of {', '.join(MODES)}, got {sim_t['mode']!r}"
            )
        sim["mode"] = sim_t["mode"]
    return sim


def parse_claim(prefix: str, c) -> dict:
    """Validate one [[claims]] table."""
    if not isinstance(c, dict):
        raise ScenarioError(f"{prefix}: expected a table")
    kind = c.get("kind")
    if not _one_of(kind, CLAIM_KINDS):
        raise ScenarioError(
            f"{prefix}.kind: expected one of {', '.join(CLAIM_KINDS)}, got {kind!r}"
        )
    allowed = {
        "error_below": {"at", "threshold"},
        "error_window": {"window", "statistic", "threshold"},
        "error_shrinks": {"window", "than"},
        "steady_state_below": {"threshold"},
        "parameters_converge": {"threshold", "relation"},
        "estimate_within_bounds": set(),
        "diverges": {"window", "threshold"},
        "offset_matches_root": {"threshold"},
        "compare": {"metric", "other", "relation", "factor"},
        "lyapunov_nonincreasing": {"relative_tolerance"},
        "status_ok": set(),
    }[kind] | {"kind", "name"}
    _unknown(prefix, c, allowed)
    out = {"kind": kind, "name": c.get("name", kind)}
    if not isinstance(out["name"], str):
        raise ScenarioError(f"{prefix}.name: expected a string")
    for k in ("at", "threshold", "factor", "relative_tolerance"):
        if k in c:
            v = number(f"{prefix}.{k}", c[k])
            if v < 0 or (k != "at" and v == 0):
                raise ScenarioError(f"{prefix}.{k}: expected a positive number, got {v:g}")
            out[k] = v
    needs_threshold = (
        "error_below",
        "offset_matches_root",
        "error_window",
        "steady_state_below",
        "parameters_converge",
        "diverges",
    )
    if kind in needs_threshold and "threshold" not in out:
        raise ScenarioError(f"{prefix}.threshold: missing for claim {kind!r}")
    for k in ("window", "than"):
        if k in c:
            w = vector(f"{prefix}.{k}", c[k], 2)
            if not (0 <= w[0] < w[1]):
                raise ScenarioError(
                    f"{prefix}.{k}: expected [start, end] s with 0 <= start < end, got {w.tolist()}"
                )
            out[k] = w.tolist()
    if kind in ("error_window", "error_shrinks", "diverges") and "window" not in out:
        raise ScenarioError(f"{prefix}.window: missing [start, end] s for claim {kind!r}")
    if kind == "error_shrinks" and "than" not in out:
        raise ScenarioError(f"{prefix}.than: missing the earlier [start, end] s")
    if kind == "parameters_converge":
        rel = c.get("relation", "<")
        if not _one_of(rel, ("<", ">")):
            raise ScenarioError(f"{prefix}.relation: expected '<' or '>', got {rel!r}")
        out["relation"] = rel
    if kind == "error_window":
        stat = c.get("statistic", "max")
        if not _one_of(stat, ("max", "rms")):
            raise ScenarioError(f"{prefix}.statistic: expected 'max' or 'rms', got {stat!r}")
        out["statistic"] = stat
    if kind == "compare":
        from ..claims import METRICS

        for k in ("metric", "other", "relation"):
            if k not in c:
                raise ScenarioError(f"{prefix}.{k}: missing for claim 'compare'")
        if not _one_of(c["metric"], METRICS):
            raise ScenarioError(
                f"{prefix}.metric: expected one of {', '.join(METRICS)}, got {c['metric']!r}"
            )
        if not _one_of(c["relation"], ("<", ">")):
            raise ScenarioError(f"{prefix}.relation: expected '<' or '>', got {c['relation']!r}")
        if not isinstance(c["other"], str):
            raise ScenarioError(f"{prefix}.other: expected a scenario name")
        out.update(metric=c["metric"], other=c["other"], relation=c["relation"])
        out.setdefault("factor", 1.0)
    if kind == "lyapunov_nonincreasing":
        out.setdefault("relative_tolerance", 1e-6)
    return out
