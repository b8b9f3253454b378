"""The scenario file format as pydantic models: what each table holds.

:func:`scenario_file` is the whole file. The controller table is one of the
laws of the registry (:mod:`manipctl.control.registry`: each law declares its keys
beside its class, and the union on ``law`` is made from them), the reference one of
the reference kinds (on ``kind``), the plant one of the robots (on ``robot``),
each claim one of :data:`manipctl.scenarios.claims.KINDS`. These models check the types,
the names and what a field can hold by itself (a positive number, a window);
what depends on the robot (vector lengths, reach, positive definite gains) is
checked when the scenario is built, by :func:`manipctl.scenarios.parse_scenario`
and the classes it calls. ``manipctl schema scenario`` prints the JSON Schema.
"""

from __future__ import annotations

import inspect
import math
import re
from typing import Annotated, Literal

from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    WithJsonSchema,
    create_model,
    model_validator,
)

from ..control import registry
from ..control.registry import LawFile
from ..control.saturation import KINDS as SATURATIONS
from ..errors import InputError
from ..io.filemodel import (
    Count,
    FileModel,
    Flag,
    Gain,
    NonNegative,
    Number,
    Positive,
    Seed,
    Text,
    Vector,
    _number,
    fail,
    tagged,
)
from ..robots.two_link import PARAM_NAMES, TwoLinkArm
from ..simulate.integrators import MODES, PLANT_SCHEMES
from ..simulate.sensors import DERIVATIVES
from .claims import AnyClaim

#: Table 1's parameters, in the file's units
_PARAM_HELP = {
    "m1": "link 1 mass (kg)",
    "m2": "link 2 mass (kg)",
    "l1": "link 1 length (m)",
    "l2": "link 2 length (m)",
    "lc1": "link 1 centre of mass from joint 1 (m)",
    "lc2": "link 2 centre of mass from joint 2 (m)",
    "d1": "joint 1 viscous damping (N m s/rad)",
    "d2": "joint 2 viscous damping (N m s/rad)",
    "g": "gravity (m/s^2)",
}
_PARAMS = {k: (Number | None, Field(None, description=_PARAM_HELP[k])) for k in PARAM_NAMES}

#: the two-link arm's parameters, each optional (default: Table 1)
ArmParameters = create_model(
    "ArmParameters",
    __base__=FileModel,
    __doc__="Parameters of the two-link arm (Table 1); those left out keep their value.",
    **_PARAMS,
)


class TwoLinkPlant(ArmParameters):
    """The chapter's two-link arm (Table 1, Appendix 2), parameters optional."""

    robot: Literal["two-link"] = Field("two-link", description="the robot")

    @model_validator(mode="after")
    def _physical(self):
        """The parameters make an arm (positive masses, centres of mass on the links...)."""
        try:
            TwoLinkArm(**{k: v for k, v in self.given().items() if k != "robot"})
        except InputError as exc:
            key, _, msg = str(exc).partition(": ")
            raise fail("arm", msg, key if key in PARAM_NAMES else None) from None
        return self

#: URDF robots shipped by the ``urdf`` extra
URDF_ROBOTS = ("two-link-urdf", "panda", "ur5", "fr3")


def _per_joint(v):
    """A number >= 0 for every joint, or a list of them (one per joint)."""
    values = v if isinstance(v, list) else [v]
    out = []
    for i, x in enumerate(values):
        try:
            y = _number(x)
        except Exception:  # noqa: BLE001 - a pydantic error of its own: say it for the whole field
            y = math.nan
        if not (math.isfinite(y) and y >= 0):
            where = f" at joint {i + 1}" if isinstance(v, list) else ""
            raise fail("per_joint", f"expected a number >= 0, or one per joint, got {x!r}{where}")
        out.append(y)
    return out if isinstance(v, list) else out[0]


#: a number >= 0 for every joint, or one per joint
PerJoint = Annotated[
    float | list[float],
    BeforeValidator(_per_joint),
    WithJsonSchema({"anyOf": [{"type": "number", "minimum": 0},
                              {"type": "array", "items": {"type": "number", "minimum": 0}}],
                    "description": "a number >= 0 for every joint, or one per joint"}),
]  # fmt: skip


class Friction(FileModel):
    """Each joint's friction tau_f = Fv dq + (Fc + Fs exp(-(dq/v_st)^2)) tanh(dq/v_s)
    and rotor inertia (each a number for every joint, or one per joint); what is
    left out keeps the URDF's (its <dynamics damping friction>) or none."""

    coulomb: PerJoint | None = Field(None, description="Coulomb level Fc (N m)")
    viscous: PerJoint | None = Field(None, description="viscous coefficient Fv (N m s/rad)")
    armature: PerJoint | None = Field(None, description="rotor inertia on M's diagonal (kg m^2)")
    stribeck: PerJoint | None = Field(None, description="Stribeck excess Fs: breakaway Fc + Fs (N m)")
    v_s: Positive | None = Field(None, description="smoothing velocity of sign(dq) (rad/s, default 0.05)")
    v_stribeck: Positive | None = Field(None, description="Stribeck velocity (rad/s, default 0.1)")


class Pickup(FileModel):
    """A rigid payload the arm picks up at ``time``: the run goes on from there with
    the arm carrying it (its mass, centre of mass and inertia about that centre, in
    ``frame``, default the tip frame). It runs in the error-controlled modes
    (adaptive, stiff, auto), whose two segments join at the pickup's sample exactly."""

    time: Positive = Field(description="when the payload is picked up (s; a sample of the output grid)")
    mass: Positive = Field(description="its mass (kg)")
    com: Vector = Field(description="its centre of mass in the frame (m, 3)")
    inertia: list[Vector] | None = Field(None, description="its inertia about the centre of mass "
                                         "(3 x 3 kg m^2, default 0: a point mass)")
    frame: Text | None = Field(None, description="the frame (default: the robot's tip frame)")


class Pulse(FileModel):
    """An external torque pulse on one joint: ``size`` N m from ``start`` for
    ``duration`` s (what a collision or a push does; the momentum observer's test)."""

    joint: int = Field(ge=1, description="the joint (1 .. n)")
    start: NonNegative = Field(description="when it starts (s)")
    duration: Positive = Field(description="how long it lasts (s)")
    size: Number = Field(description="the torque (N m)")


class Push(FileModel):
    """A push on the arm's tool (what a person does): a force ``force`` (N, 3, world) at
    the tip frame's origin, from ``start`` for ``duration`` s; its joint torque is
    J_p(q)^T F at the arm's pose. Like a pulse it runs on the arm in MuJoCo, whose
    hardware loop records the momentum observer's estimate and the wrench it means."""

    force: Vector = Field(description="the force (N, 3, world)")
    start: NonNegative = Field(description="when it starts (s)")
    duration: Positive = Field(description="how long it lasts (s)")


class Orientation(FileModel):
    """An orientation, by exactly one of: ``quat = [w, x, y, z]`` (scalar first, unit
    within 1e-6), ``rotvec = [x, y, z]`` (rad, the world-frame rotation vector) or
    ``rpy_deg = [roll, pitch, yaw]`` (degrees, about the fixed x, then y, then z axes:
    R = Rz(yaw) Ry(pitch) Rx(roll), the URDF's convention); docs/pose.md."""

    quat: Vector | None = Field(None, description="unit quaternion [w, x, y, z] (scalar first)")
    rotvec: Vector | None = Field(None, description="rotation vector (rad, world frame)")
    rpy_deg: Vector | None = Field(None, description="roll, pitch, yaw about the fixed x, y, z axes (deg)")

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("quat", "rotvec", "rpy_deg") if getattr(self, k) is not None]
        if len(given) != 1:
            raise fail("orientation", f"expected exactly one of quat, rotvec or rpy_deg, got "
                       f"{', '.join(given) or 'none'}")  # fmt: skip
        return self

    def value(self) -> dict:
        """``{kind: [...]}``, what :func:`manipctl.references.pose.orientation` reads."""
        return {k: v for k, v in self.given().items()}


class Tool(FileModel):
    """A rigid tool fixed to the tip frame: its point ``position`` (m, 3) and its
    ``orientation`` in the tip frame's coordinates (left out: none)."""

    position: Vector | None = Field(None, description="the tool point in the tip frame (m, 3)")
    orientation: Orientation | None = Field(None, description="the tool's rotation from the tip frame")


class ContactEnvironment(FileModel):
    """A rigid environment the arm's contact point meets, a compliant contact in the
    plant's dynamics (docs/contact.md): a plane (``shape = "plane"``, its frame's z axis
    the outward normal, the surface z = 0; bounded by ``half`` sizes along x and y,
    or not) or a box (``half`` its three half sizes, centred on ``origin``)."""

    shape: Literal["plane", "box"] = Field("plane", description="plane (a table or a wall) or box")
    origin: Vector = Field(description="the environment frame's origin in the world (m, 3): a plane's point")
    orientation: Orientation | None = Field(None, description="the frame's orientation (default: the world's, "
                                            "a horizontal table)")
    half: Vector | None = Field(None, description="half sizes (m): a plane's x and y (default unbounded; an "
                                "edge where contact is lost), a box's x, y and z")
    stiffness: Positive = Field(1e4, description="contact stiffness k (N/m)")
    damping: NonNegative = Field(100.0, description="contact damping c (N s/m)")
    friction: NonNegative = Field(0.0, description="Coulomb friction coefficient mu")
    v_s: Positive = Field(1e-3, description="the sliding speed over which friction's sign is smoothed (m/s)")
    point: Vector | None = Field(None, description="the contact point in the tip frame (m, 3; default the "
                                 "plant's tool position, or the tip frame's origin)")


class UrdfPlant(FileModel):
    """A URDF arm: the chapter's arm from its URDF, Panda / UR5 of example-robot-data
    (the ``urdf`` extra), or the FR3 shipped with manipctl."""

    robot: Literal[URDF_ROBOTS] = Field(description="the robot")
    tool: Tool | None = Field(None, description="a tool on the tip frame, unknown to the law: the pose a "
                              "pose-measuring law (adaptive-pose) reads is the tool's")
    friction: Friction | None = Field(None, description="joint friction and rotor inertia")
    pickup: Pickup | None = Field(None, description="a payload picked up during the run")
    environment: ContactEnvironment | None = Field(
        None, description="a table, wall or box the arm's contact point meets (docs/contact.md)")
    push: list[Push] | None = Field(None, description="pushes on the tool (forces at the tip), run as the "
                                    "disturbance pulses are")
    disturbance: list[Pulse] | None = Field(
        None, description="external torque pulses; the run is then the hardware loop on the arm "
        "in MuJoCo (manipctl.hardware), which records the momentum observer's estimate"
    )


Plant = tagged(
    "robot",
    {"two-link": TwoLinkPlant, **{r: UrdfPlant for r in URDF_ROBOTS}},
    default="two-link",
)


class Camera(FileModel):
    """A pinhole camera seeing the arm's plane: ``f`` and ``principal_point``, and
    either its pose ``R``, ``t`` (world to camera) or ``target``, ``distance`` and
    ``tilt``."""

    f: Positive | None = Field(None, description="focal length (px)")
    principal_point: Vector | None = Field(None, description="[u0, v0] (px)")
    R: list[Vector] | None = Field(None, description="world-to-camera rotation (3 x 3)")
    t: Vector | None = Field(None, description="world-to-camera translation (m, 3)")
    target: Vector | None = Field(None, description="the point looked at (m, 3)")
    distance: Positive | None = Field(None, description="distance to the target (m)")
    tilt: Number | None = Field(None, description="tilt from the plane normal (rad)")


Model = create_model(
    "Model",
    __base__=ArmParameters,
    __doc__="The controller's model of a two-link plant: the plant's parameters, "
    "changed (m1 = ...) or scaled (scale and scale_names), and its camera guess.",
    scale=(Number | None, Field(None, description="factor on the parameters in scale_names")),
    scale_names=(
        list[Literal[PARAM_NAMES]] | None,
        Field(None, description=f"parameters to scale: some of {', '.join(PARAM_NAMES)}"),
    ),
    camera=(Camera | None, Field(None, description="the camera the law believes in")),
    friction=(Flag | None, Field(None, description="a URDF plant's model: whether it knows the "
                                 "plant's friction (default true; false: none, the rotor inertia kept)")),
    payload=(Flag | None, Field(None, description="a URDF plant's model: the law's parameters are a "
                                "payload's 10 at the tip frame, on the known arm (parametrized('payload'))")),
    columns=(list[Literal["coulomb", "armature"]] | None,
             Field(None, description="a URDF plant's model: the regressor's extra columns, Coulomb "
                   "tanh(dq/v_s) and rotor ddq per joint (the adaptive laws adapt them)")),
)


class Projection(FileModel):
    """Box bounds on an estimate (the projection of Eq. 50): lower and upper, or on a
    URDF model only its friction and rotor parameters (friction = [low, high])."""

    lower: Vector | None = Field(None, description="lower bounds, one per parameter")
    upper: Vector | None = Field(None, description="upper bounds, one per parameter")
    friction: Vector | None = Field(None, description="[low, high] of the friction parameters alone")
    layer: Number | None = Field(None, description="width of the smooth layer (relative)")

    @model_validator(mode="after")
    def _bounds(self):
        if self.friction is not None:
            if self.lower is not None or self.upper is not None:
                raise fail("projection", "give lower and upper, or friction, not both", "friction")
            if len(self.friction) != 2 or not self.friction[0] < self.friction[1]:
                raise fail("interval", f"expected [low, high] with low < high, got {self.friction}", "friction")
        else:
            for k in ("lower", "upper"):
                if getattr(self, k) is None:
                    raise fail("projection", "missing bound (or friction = [low, high])", k)
        return self


def _low_high(v: list) -> list:
    if len(v) != 2 or not v[0] < v[1]:
        raise fail("interval", f"expected [low, high] with low < high, got {v}")
    return v


def _moderate(v: float) -> float:
    if not 0 < abs(v) < 1e100:
        raise fail("factor", f"expected a factor of moderate size, got {v:g}")
    return v


#: every controller key: (type, description); a law takes some of them
GAINS = {
    "Kp": (Gain, "position gain: a number, a diagonal (list) or a symmetric positive definite matrix"),
    "Ki": (Gain, "integral gain: a number, a diagonal or a matrix"),
    "Kv": (Gain, "velocity gain: a number, a diagonal or a matrix"),
    "Ks": (Gain, "gain on the sliding variable s: a number, a diagonal or a matrix"),
    "lam": (Positive, "lambda of Eq. 39 (1/s); also read as 'lambda'"),
    "L": (Gain, "adaptation gain: a number, a diagonal or a matrix"),
    "lam_f": (Positive, "bandwidth of the composite law's torque filter (1/s)"),
    "R": (Gain, "weight of the composite law's prediction error: a number, a diagonal or a matrix"),
    "alpha": (Gain, "weight of the position error in the update (1/s)"),
    "saturation": (Literal[tuple(SATURATIONS)], f"s(.) of the law: {', '.join(SATURATIONS)}"),
    "level": (Gain, "the saturation level gamma (rad or m)"),
    "phi_hat0": (Vector, "initial gravity-parameter estimate (default: the model's)"),
    "theta_hat0": (Vector, "initial parameter estimate (default: the model's)"),
    "projection": (Projection, "bounds on the estimate"),
    "desired": (Flag, "gravity regressor at q_d instead of q"),
    "jacobian": (ArmParameters, "the arm parameters of the law's estimated Jacobian"),
    "Lk": (Gain, "kinematic adaptation gain"),
    "Ld": (Gain, "dynamic adaptation gain"),
    "Lz": (Gain, "depth adaptation gain"),
    "Lk_scale": (Gain, "scale of the kinematic adaptation gain"),
    "Lz_scale": (Gain, "scale of the depth adaptation gain"),
    "theta_k_hat0": (Vector, "initial kinematic estimate (default: the model's)"),
    "theta_d_hat0": (Vector, "initial dynamic estimate (default: the model's)"),
    "projection_k": (Projection, "bounds on the kinematic estimate"),
    "projection_d": (Projection, "bounds on the dynamic estimate"),
    "theta_hat_uniform": (
        Annotated[Vector, AfterValidator(_low_high)],
        "[low, high]: draw both initial estimates uniformly (with seed)",
    ),
    "seed": (Seed, "seed of theta_hat_uniform's draw"),
    "theta_k_hat0_tip_error": (Vector, "error of the initial tool offset estimate (m, 3)"),
    "theta_d_hat0_scale": (
        Annotated[Number, AfterValidator(_moderate)],
        "initial dynamic estimate as a factor on the model's",
    ),
    "nullspace_gain": (Gain, "gain of the null-space motion"),
    "adapt_depth": (Flag, "adapt the depth parameters (false: the model's depth)"),
    "depth_floor": (Vector, "[floor, width, sharpness] of the depth barrier"),
}
#: gains sized by the robot (n in joint space, m in task space: the law's space, or
#: the space its declaration names in ``sizes``)
SIZED_GAINS = ("Kp", "Ki", "Kv", "Ks", "R")

#: the kinds a law's own keys are declared with (manipctl.control.registry.KEY_KINDS)
KEY_TYPES = {"number": Number, "positive": Positive, "gain": Gain, "vector": Vector,
             "flag": Flag, "count": Count, "text": Text}  # fmt: skip


def key_type(entry: LawFile, key: str) -> tuple:
    """(type, meaning) of ``key`` in the law's table: the law's own declaration, else
    the shared vocabulary :data:`GAINS`."""
    if key in entry.keys:
        kind, what = entry.keys[key]
        return KEY_TYPES[kind], what
    if key in GAINS:
        return GAINS[key]
    raise InputError(
        f"law {entry.name!r} ({entry.cls.__module__}.{entry.cls.__qualname__}): key {key!r} is "
        f"not a shared key ({', '.join(GAINS)}); declare it in keys={{{key!r}: (kind, meaning)}}"
    )


def _constructor_default(cls, key: str):
    """The constructor's default for ``key`` where it is a plain value (shown in the
    schema), else None."""
    try:
        param = inspect.signature(cls).parameters.get(key)
    except (TypeError, ValueError):
        return None
    d = None if param is None else param.default
    if isinstance(d, (bool, int, str)) or (isinstance(d, float) and math.isfinite(d)):
        return d
    return None


_LAW_MODELS: dict = {}


def law_model(entry: LawFile):
    """The pydantic model of one law's ``[controller]`` table (made once per entry)."""
    cached = _LAW_MODELS.get(entry.name)
    if cached is not None and cached[0] is entry:
        return cached[1]
    law = entry.name
    fields = {"law": (Literal[law], Field(description="the control law"))}
    for k in entry.required:
        kind, what = key_type(entry, k)
        fields[k] = (kind, Field(description=what))
    for k in entry.optional:
        kind, what = key_type(entry, k)
        fields[k] = (kind | None, Field(_constructor_default(entry.cls, k), description=what))
    name = "".join(w.capitalize() for w in re.split(r"[-_]", law)) + "Law"
    doc = f"law = {law!r}: " + (entry.cls.__doc__ or law).strip().splitlines()[0].rstrip(":")
    model = create_model(name, __base__=FileModel, __doc__=doc, **fields)
    _LAW_MODELS[law] = (entry, model)
    return model


def law_models(plugins: bool = True) -> dict:
    """law name -> its controller table, for every registered law (``plugins=False``:
    without loading the entry points of plugins not loaded yet)."""
    return {name: law_model(entry) for name, entry in registry.laws(plugins).items()}


class Setpoint(FileModel):
    """A constant set-point: ``q_d`` (rad) for a joint-space law, ``x_d`` (m) for a
    task-space law."""

    kind: Literal["setpoint"] = Field("setpoint", description="the reference kind")
    q_d: Vector | None = Field(None, description="joint set-point (rad)")
    x_d: Vector | None = Field(None, description="task set-point (m, or px for vision)")


class Eq107(FileModel):
    """The chapter's joint trajectory of Eq. 107."""

    kind: Literal["eq107"] = Field(description="the reference kind")


class Eq108(FileModel):
    """The chapter's task trajectory of Eq. 108."""

    kind: Literal["eq108"] = Field(description="the reference kind")


class Term(FileModel):
    """One term amp sin(omega t + phase), per coordinate."""

    amp: Vector = Field(description="amplitudes (rad or m)")
    omega: Vector = Field(description="angular frequencies (rad/s)")
    phase: Vector | None = Field(None, description="phases (rad; default 0)")


class Trig(FileModel):
    """offset + slope t + the sum of the terms."""

    kind: Literal["trig"] = Field(description="the reference kind")
    offset: Vector = Field(description="the constant part (rad or m)")
    slope: Vector | None = Field(None, description="a ramp (rad/s or m/s)")
    terms: list[Term] = Field([], description="sine terms")


class FileReference(FileModel):
    """The ``[reference]`` table of another TOML file (e.g. an excitation written by
    ``manipctl excite``), its path relative to the scenario's folder."""

    kind: Literal["file"] = Field(description="the reference kind")
    path: str = Field(description="a TOML file with a [reference] table")


class Pose(FileModel):
    """A pose of the law's frame: ``position`` (m, 3, world) and ``orientation``; what
    is left out is the frame's pose at q(0) (with ``relative``, each is an offset from it)."""

    position: Vector | None = Field(None, description="the frame origin (m, 3, world frame)")
    orientation: Orientation | None = Field(None, description="the frame's orientation")


class PoseSetpointTable(Pose):
    """A pose set point of a pose law (``cartesian-impedance``, ``operational-space``)."""

    kind: Literal["pose"] = Field(description="the reference kind")
    relative: Flag = Field(False, description="position and orientation as offsets from the pose at q(0): "
                           "p = p0 + position, R = R_o R0 (R_o the orientation, world frame)")


class PoseMoveTable(FileModel):
    """A move of a pose law's frame from ``start`` (default: its pose at q(0)) to
    ``end`` over ``duration`` s from ``t0``: minimum jerk in position, the geodesic
    (slerp) in orientation; with ``relative``, ``end`` is an offset from ``start``."""

    kind: Literal["pose-move"] = Field(description="the reference kind")
    start: Pose | None = Field(None, description="the first pose (default: the frame's pose at q(0))")
    end: Pose = Field(description="the last pose")
    duration: Positive = Field(description="the move's duration (s)")
    t0: NonNegative = Field(0.0, description="when the move starts (s)")
    ramp: NonNegative = Field(0.0, description="a constant speed between a smooth speed-up and slow-down of "
                              "this many s each (at most duration / 2; 0: minimum jerk throughout)")
    relative: Flag = Field(False, description="end as an offset from start (as reference kind 'pose')")


class PoseLissajousTable(FileModel):
    """A closed path of a pose law's frame about ``center`` (default: its pose at
    q(0)): p = p_c + A sin(W t) e1 + B sin(k W t + phase) e2 (k = 2, phase 0: a
    figure-8; k = 1, phase = pi/2, A = B: a circle), R = exp(theta(t) axis) R_c with
    theta = theta_max sin(W t); W = 2 pi / period."""

    kind: Literal["pose-lissajous"] = Field(description="the reference kind")
    center: Pose | None = Field(None, description="the centre pose (default: the frame's pose at q(0))")
    A: NonNegative = Field(description="amplitude along e1 (m)")
    B: NonNegative = Field(description="amplitude along e2 (m)")
    period: Positive = Field(description="the period of the e1 motion (s)")
    k: Count = Field(2, description="frequency ratio of the e2 motion (2: a figure-8)")
    phase: Number = Field(0.0, description="phase of the e2 motion (rad)")
    e1: Vector = Field([1.0, 0.0, 0.0], description="first direction (unit, world frame)")
    e2: Vector = Field([0.0, 1.0, 0.0], description="second direction (unit, world frame)")
    theta_max_deg: Number = Field(0.0, description="amplitude of the orientation swing (deg)")
    axis: Vector = Field([0.0, 0.0, 1.0], description="axis of the orientation swing (world frame)")


class TimedPosesTable(FileModel):
    """Timed poses of a pose law's frame: between two, a minimum-jerk and slerp move
    (the frame comes to rest at each); held before the first and after the last."""

    kind: Literal["pose-timed"] = Field(description="the reference kind")
    times: Vector = Field(description="increasing times (s)")
    positions: list[Vector] = Field(description="the positions (m, N x 3, world frame)")
    orientations: list[Orientation] = Field(description="the orientations (N tables)")


#: the reference kinds of the pose laws (space "pose")
POSE_REFERENCES = ("pose", "pose-move", "pose-lissajous", "pose-timed")

Reference = tagged(
    "kind",
    {"setpoint": Setpoint, "eq107": Eq107, "eq108": Eq108, "trig": Trig, "file": FileReference,
     "pose": PoseSetpointTable, "pose-move": PoseMoveTable, "pose-lissajous": PoseLissajousTable,
     "pose-timed": TimedPosesTable},
    "setpoint",
)  # fmt: skip


class Initial(FileModel):
    """The initial state: ``q0`` (rad), or ``x0`` (m, or px for vision) solved for q0."""

    q0: Vector | None = Field(None, description="initial joint positions (rad)")
    x0: Vector | None = Field(None, description="initial task position, instead of q0")
    elbow: Literal["up", "down"] = Field("up", description="the inverse-kinematics branch for x0")
    dq0: Vector | None = Field(None, description="initial joint velocities (rad/s; default 0)")


class SimulationSettings(FileModel):
    """Simulation settings, each optional (the keyword arguments of ``simulate``)."""

    t_final: Positive | None = Field(None, description="duration (s)")
    mode: Literal[MODES] | None = Field(None, description=f"the integrator: {', '.join(MODES)}")
    rtol: Positive | None = Field(None, description="relative tolerance (adaptive mode)")
    atol: Positive | None = Field(None, description="absolute tolerance (adaptive mode)")
    dt_out: Positive | None = Field(None, description="output sample period (s)")
    rate_hz: Positive | None = Field(None, description="controller rate (zoh and rk4 modes, Hz)")
    substeps: Count | None = Field(None, description="the plant's steps per controller period (zoh)")
    plant_scheme: Literal[PLANT_SCHEMES] | None = Field(
        None, description=f"the plant between samples (zoh): {', '.join(PLANT_SCHEMES)}"
    )
    bound: Positive | None = Field(None, description="divergence bound on |state|")
    max_steps: Count | None = Field(None, description="step budget of the adaptive integrator")

    def settings(self) -> dict:
        return self.given()


class Simulation(SimulationSettings):
    """The [simulation] table of a scenario: ``t_final`` and optional settings."""

    t_final: Positive = Field(description="duration (s)")


class SensorTable(FileModel):
    """The task-space sensor of a digital controller (:class:`manipctl.Sensor`)."""

    sigma: Number | None = Field(None, description="noise standard deviation (m)")
    delay: Seed | None = Field(None, description="delay in whole samples")
    derivative: Literal[tuple(DERIVATIVES)] | None = Field(
        None, description=f"velocity estimate: {', '.join(DERIVATIVES)}"
    )
    cutoff: Positive | None = Field(None, description="filter cut-off (rad/s)")
    seed: Seed | None = Field(None, description="noise seed")


def _scenario_fields(controller) -> dict:
    """The fields of a scenario file, with ``controller`` the union of the laws' tables."""
    return {
        "name": (Text | None, Field(None, description="the run's name (default: the file's stem)")),
        "title": (Text | None, Field(None, description="a one-line title")),
        "description": (Text | None, Field(None, description="what the scenario shows")),
        "figures": (Text | None, Field(None, description="the chapter's figures it reproduces")),
        "notes": (Text | None, Field(None, description="remarks shown in the report")),
        "plant": (Plant, Field(description="the true arm ([plant] robot = ...)")),
        "model": (Model | None, Field(None, description="the controller's model (default: the plant)")),
        "camera": (Camera | None, Field(None, description="a camera: the task space is the image")),
        "controller": (controller, Field(description="the law and its gains ([controller] law = ...)")),
        "reference": (Reference, Field(description="the desired motion")),
        "initial": (Initial, Field(description="the initial state")),
        "simulation": (Simulation, Field(description="how to simulate ([simulation] t_final = ...)")),
        "sensor": (SensorTable | None, Field(None, description="a task-space sensor (mode = 'zoh')")),
        "claims": (list[AnyClaim], Field([], description="what the run must show ([[claims]])")),
    }  # fmt: skip


_SCENARIO_FILE: dict = {}


def scenario_file(plugins: bool = True):
    """The model of a whole scenario file, for the laws registered now (remade when a
    law registers: :func:`manipctl.control.registry.version`); ``plugins=False`` does
    not load the plugins' entry points (the loader's fast path for shipped laws)."""
    if plugins:
        registry.laws()
    version = registry.version()
    if _SCENARIO_FILE.get("version") != version:
        model = create_model(
            "ScenarioFile",
            __base__=FileModel,
            __doc__="A scenario: a plant, the controller's model of it, a law with its gains, a "
            "reference, an initial state, simulation settings and the claims the run must satisfy.",
            **_scenario_fields(tagged("law", law_models(plugins=False))),
        )
        _SCENARIO_FILE.update(version=version, model=model)
    return _SCENARIO_FILE["model"]


def __getattr__(name: str):
    """``ScenarioFile``, ``Controller`` and ``LAW_MODELS``: made from the registry now."""
    if name == "ScenarioFile":
        return scenario_file()
    if name == "Controller":
        return tagged("law", law_models())
    if name == "LAW_MODELS":
        return law_models()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
