"""The move to the start: a jerk-limited joint trajectory from wherever the arm
stands to a scenario's initial configuration q(0), before its law starts (issue 41).

:func:`plan_move` asks ruckig (``pip install ruckig``, the ``hardware`` extra) for
the time-optimal trajectory from the arm's state to rest within its velocity,
acceleration and jerk limits, scaled by ``fraction`` (the margin a tracking law
needs: the measured motion, not only the commanded one, must stay inside the
limits; by default 0.9 of the velocity and 0.85 of the acceleration and the jerk,
:data:`FRACTION`), the jerk also within what the arm's torque rate can follow
(:func:`torque_rate_jerk`: Franka's documented jerk is out of reach for its heavy
joints at 1000 N m/s).
:class:`JointMove` is that trajectory as a compiled reference: per joint, seven phases
of constant jerk, evaluated exactly (no sampling). :func:`move_to`
runs it on an arm through :func:`~manipctl.hardware.run_on_arm` (the same safety
layer as every run) with Slotine and Li's tracking law on the arm's own model, its
adaptation gain negligible (L = 1e-9: the model's parameters are used as they
are), and says whether the arm arrived.

The limits (:func:`joint_limits`): velocities from the URDF; accelerations and jerks
from Franka's documentation for the Panda and the FR3, which their URDFs do not
state, and for other arms given by the caller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kernel_types as kt
from ..errors import InputError
from ..references import Reference

__all__ = ["JointMove", "plan_move", "joint_limits", "move_to", "MoveReport", "FRANKA_LIMITS"]

#: (acceleration rad/s^2, jerk rad/s^3) per joint, from Franka's documentation
FRANKA_LIMITS = {
    "panda": ([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0], [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]),
    "fr3": ([10.0] * 7, [5000.0] * 7),
}
#: the fractions of the velocity, acceleration and jerk limits a move is planned within
#: (module docstring); on MuJoCo the measured acceleration then peaks at 0.90 of the limit
FRACTION = (0.9, 0.85, 0.85)
#: phases of one joint's ruckig profile
PHASES = 7
#: floats per joint in a JointMove's parameters: 7 durations, 7 jerks, 8 accelerations,
#: 8 velocities, 8 positions (the state at each phase boundary)
PER_JOINT = 7 + 7 + 8 + 8 + 8


@kt.kernel(kt.REFERENCE_SIG, cache=True, error_model="numpy", _nrt=False)
def joint_move_reference(t, rp, out):
    """rp = [n, T, per joint (durations (7), jerks (7), a (8), v (8), p (8))]: out =
    [q_d (n), dq_d (n), ddq_d (n)] at t, held at the start before 0 and at the end after T."""
    n = int(rp[0])
    for i in range(n):
        o = 2 + i * PER_JOINT
        tau = max(t, 0.0)
        k = 0
        while k < PHASES and tau > rp[o + k]:
            tau -= rp[o + k]
            k += 1
        if k == PHASES:  # past the end: at rest at the goal
            tau = 0.0
            j = 0.0
        else:
            j = rp[o + PHASES + k]
        a0 = rp[o + 2 * PHASES + k]
        v0 = rp[o + 2 * PHASES + 8 + k]
        p0 = rp[o + 2 * PHASES + 16 + k]
        out[i] = p0 + tau * (v0 + tau * (0.5 * a0 + tau * j / 6.0))
        out[n + i] = v0 + tau * (a0 + 0.5 * tau * j)
        out[2 * n + i] = a0 + tau * j


class JointMove(Reference):
    """A ruckig trajectory as a joint-space reference (``space = "joint"``, k = n):
    exact, its phases of constant jerk evaluated by :func:`joint_move_reference`.
    Made by :func:`plan_move`.

    Attributes: ``duration`` (s), ``limits`` ((3, n): the velocity, acceleration and
    jerk it was planned within), ``optimal`` (s: ruckig's time-optimal duration within
    the robot's own limits), ``robot_limits`` ((3, n): those limits), ``start`` and
    ``goal`` (n,) rad.
    """

    kernel = staticmethod(joint_move_reference)

    def __init__(self, trajectory, n: int, start, goal, limits, optimal: float, robot_limits):
        params = [float(n), float(trajectory.duration)]
        for i in range(n):
            p = trajectory.profiles[0][i]
            if p.brake.duration > 0 or abs(sum(p.t) - trajectory.duration) > 1e-9:
                raise InputError("start: the arm moves beyond its limits (ruckig planned a brake first)")
            params += [*p.t, *p.j, *p.a, *p.v, *p.p]
        self.params = np.ascontiguousarray(params, dtype=float)
        self.k, self.space, self.label, self.is_setpoint = n, "joint", "move to the start", False
        self.duration, self.optimal = float(trajectory.duration), float(optimal)
        self.start, self.goal = np.array(start, dtype=float), np.array(goal, dtype=float)
        self.limits = np.array(limits, dtype=float)
        self.robot_limits = np.array(robot_limits, dtype=float)

    @property
    def blend(self):
        return None

    def blended(self, start, duration: float):
        raise InputError("reference: a move to the start starts where the arm stands; it is not blended")

    def shifted(self, t0: float):
        raise InputError("reference: a move to the start is not shifted")


def joint_limits(robot, acceleration=None, jerk=None) -> np.ndarray:
    """(3, n): velocity (rad/s, the URDF's), acceleration (rad/s^2) and jerk (rad/s^3)
    limits of each joint; the last two are Franka's documented ones for the Panda and
    the FR3 (:data:`FRANKA_LIMITS`), else must be given (a number or one per joint)."""
    n = robot.n
    v = np.asarray(robot.velocity_limits(), dtype=float)
    known = FRANKA_LIMITS.get(robot.info.get("example"))
    out = [v]
    for i, (name, given) in enumerate((("acceleration", acceleration), ("jerk", jerk))):
        if given is None:
            if known is None:
                raise InputError(f"{name}: expected the arm's {name} limits (rad/s^{i + 2}, a number or {n}); "
                                 f"its URDF states none and it is not a Franka")  # fmt: skip
            given = known[i]
        a = np.broadcast_to(np.asarray(given, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(a) & (a > 0)):
            raise InputError(f"{name}: expected positive limits, got {a.tolist()}")
        out.append(a)
    if not np.all(np.isfinite(v) & (v > 0)):
        raise InputError(f"velocity: the URDF's velocity limits must be positive and finite, got {v.tolist()}")
    return np.array(out)


def _ruckig(start, goal, limits, velocity=None):
    try:
        from ruckig import InputParameter, Result, Ruckig, Trajectory
    except ImportError:  # pragma: no cover - the extra is installed by make
        raise InputError("move: the move to the start needs ruckig (pip install manipctl[hardware])") from None
    n = len(start)
    otg, inp, traj = Ruckig(n), InputParameter(n), Trajectory(n)
    inp.current_position, inp.target_position = list(map(float, start)), list(map(float, goal))
    inp.current_acceleration = inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.current_velocity = [0.0] * n if velocity is None else list(map(float, velocity))
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (list(map(float, row)) for row in limits)
    result = otg.calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise InputError(f"move: ruckig found no trajectory ({result})")
    return traj


def torque_rate_jerk(robot, points, torque_rate: float, share: float = 0.5) -> np.ndarray:
    """(n,) rad/s^3: the jerk each joint can follow when its torque may change by at
    most ``torque_rate`` N m/s (a Franka's 1000): dtau/dt = M q''' + ..., so joint i's
    jerk is kept to ``share`` torque_rate / sum_k max |M_ik| over ``points`` (the start
    and the goal; the rest of the rate is left to the velocity terms and the feedback)."""
    rows = np.max([np.abs(robot.inertia(np.asarray(q, dtype=float))).sum(axis=1) for q in points], axis=0)
    return share * float(torque_rate) / rows


def plan_move(robot, start, goal, fraction=FRACTION, acceleration=None, jerk=None,
              torque_rate: float | None = None, velocity=None) -> JointMove:  # fmt: skip
    """The time-optimal jerk-limited trajectory from ``start`` (n,) rad, moving at
    ``velocity`` (n,) rad/s (default: at rest), to rest
    at ``goal`` (n,) rad within ``fraction`` (a number, or 3: velocity, acceleration,
    jerk) of the arm's limits (:func:`joint_limits`;
    with ``torque_rate`` N m/s, each joint's jerk also within :func:`torque_rate_jerk`);
    its ``optimal`` is ruckig's duration within the robot's limits alone (the bound the
    move is judged against). ``goal`` must lie within the joint limits."""
    n = robot.n
    start, goal = (np.asarray(v, dtype=float).reshape(-1) for v in (start, goal))
    for name, v in (("start", start), ("goal", goal)):
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise InputError(f"{name}: expected {n} finite joint positions (rad)")
    f = np.broadcast_to(np.asarray(fraction, dtype=float), (3,))[:, None] if np.size(fraction) in (1, 3) else None
    if f is None or not np.all((f > 0) & (f <= 1)):
        raise InputError(f"fraction: expected a number in (0, 1], or 3 (velocity, acceleration, jerk), "
                         f"got {fraction!r}")  # fmt: skip
    lo, hi = robot.joint_limits()
    out = (goal < lo) | (goal > hi)
    if out.any():
        j = int(np.argmax(out))
        raise InputError(f"goal: joint {j + 1} at {goal[j]:.4g} rad is outside its limits [{lo[j]:.4g}, {hi[j]:.4g}]")
    if velocity is not None:
        velocity = np.asarray(velocity, dtype=float).reshape(-1)
        if velocity.shape != (n,) or not np.all(np.isfinite(velocity)):
            raise InputError(f"velocity: expected {n} finite joint velocities (rad/s)")
    own = joint_limits(robot, acceleration, jerk)
    optimal = _ruckig(start, goal, own, velocity).duration  # within the robot's limits alone
    limits = own.copy()
    if torque_rate is not None:
        limits[2] = np.minimum(limits[2], torque_rate_jerk(robot, (start, goal), torque_rate))
    if velocity is not None and np.any(np.abs(velocity) > f[0] * limits[0]):
        raise InputError(f"velocity: the arm moves at {np.round(velocity, 3).tolist()} rad/s, beyond "
                         f"{f[0, 0]:g} of its velocity limits: let it come to rest first")  # fmt: skip
    traj = _ruckig(start, goal, f * limits, velocity)
    return JointMove(traj, n, start, goal, f * limits, optimal, own)


@dataclass
class MoveReport:
    """What :func:`move_to` did: the planned and time-optimal durations (s), when the
    arm came within ``tolerance`` rad of the goal (s from the start; inf: never), and
    the largest ratios to the robot's limits of the commanded and of the measured
    velocity, acceleration and jerk (the measured ones by central differences of the
    recorded motion, :func:`ratios`, from :data:`LEFT_OVER` s on)."""

    planned_s: float
    optimal_s: float
    arrived_s: float
    tolerance: float
    commanded: dict
    measured: dict
    status: str
    message: str

    @property
    def ok(self) -> bool:
        return self.status == "ok" and math.isfinite(self.arrived_s)

    def as_dict(self) -> dict:
        return {"planned_s": self.planned_s, "optimal_s": self.optimal_s, "arrived_s": self.arrived_s,
                "tolerance_rad": self.tolerance, "commanded_ratio": self.commanded,
                "measured_ratio": self.measured, "status": self.status, "message": self.message}  # fmt: skip


#: s at the start of a move whose measured motion is the state the arm was left in
#: rather than the move's (franka-sim's wrist rings at +-0.06 rad/s after a run ends
#: with the torque ramped to zero; the move's torque rises at the rate limit)
LEFT_OVER = 0.02
#: rad/s below which a joint's measured velocity at the start of a move is taken as
#: rest (the ringing of LEFT_OVER is not a motion to plan from); above, the move
#: starts from it (an arm left drifting by the run before)
AT_REST = 0.1
#: samples either side of the central differences that estimate a measured motion's
#: acceleration and jerk (:func:`ratios`): 5, an 11-sample window (11 ms at 1 kHz;
#: franka-sim's state stream repeats a state in some periods, and a derivative over
#: fewer samples reads the stream's steps, not the joint's motion)
HALF_WINDOW = 5


def _central(t, y, w: int):
    """(t', dy/dt) by central differences over +-w samples."""
    return t[w:-w], (y[2 * w:] - y[:-2 * w]) / (t[2 * w:] - t[:-2 * w])[:, None]


def ratios(t, q, dq, limits, w: int = HALF_WINDOW) -> dict:
    """The largest |v| / v_max, |a| / a_max and |j| / j_max over the joints and
    samples of a measured motion sampled at t (s): v as measured, a and j by central
    differences over +-w samples (a single sample's glitch, the arm's ringing at the
    period, is not a motion of the joint)."""
    if t.size < 4 * w + 2:
        return {"velocity": float((np.abs(dq) / limits[0]).max(initial=0.0)), "acceleration": 0.0, "jerk": 0.0}
    ta, a = _central(t, dq, w)
    _, j = _central(ta, a, w)
    return {"velocity": float((np.abs(dq) / limits[0]).max()),
            "acceleration": float((np.abs(a) / limits[1]).max()),
            "jerk": float((np.abs(j) / limits[2]).max())}  # fmt: skip


#: the move's tracking law: Ks = KAPPA M_jj (1/s times kg m^2) and lambda (1/s)
KAPPA, LAMBDA = 40.0, 20.0


def move_law(robot, q):
    """Slotine and Li's tracking law on the arm's model (its rotor inertia and Coulomb
    friction among the regressor's columns), adaptation negligible (L = 1e-9): ``Ks`` =
    KAPPA M_jj(q) per joint (N m s/rad: the same 40 1/s bandwidth on every joint, however
    light its link; at 60 the Panda's torque chatters at the rate limit) and lambda =
    LAMBDA = 20 1/s."""
    from ..control import SlotineLi

    Ks = KAPPA * np.diag(robot.inertia(np.asarray(q, dtype=float)))
    model = robot.parametrized("standard", friction=True, armature=True)  # Y theta: with the rotors and friction
    return SlotineLi(model, Ks=Ks, lam=LAMBDA, L=1e-9)


def move_to(arm, goal, model, *, fraction=FRACTION, settle: float = 0.3, tolerance: float = 0.01,
            acceleration=None, jerk=None, notice=None, progress=None, realtime: bool = True):  # fmt: skip
    """Move ``arm`` from where it stands to ``goal`` (n,) rad on :func:`plan_move`'s
    trajectory, tracked for its duration plus ``settle`` s through
    :func:`~manipctl.hardware.run_on_arm` (the torque then ramps to zero, the arm
    holding itself as before); returns (:class:`MoveReport`, the run's SimResult, or
    None when the arm stands at ``goal`` already). ``model`` is the arm's UrdfRobot."""
    from .loop import run_on_arm

    now = arm.read()
    start = now.q
    if np.abs(start - np.asarray(goal, dtype=float)).max() < 1e-6:  # already there
        zero = {"velocity": 0.0, "acceleration": 0.0, "jerk": 0.0}
        return MoveReport(0.0, 0.0, 0.0, tolerance, zero, dict(zero), "ok", "already at q(0)"), None
    moving = np.where(np.abs(now.dq) > AT_REST, now.dq, 0.0)  # a joint's drift, not its ringing
    move = plan_move(model, start, goal, fraction, acceleration, jerk, torque_rate=arm.dtau_max, velocity=moving)
    law = move_law(model, start)
    res = run_on_arm(arm, law, move, duration=move.duration + settle, model=model, blend=0.0,
                     name="move-to-start", notice=notice, progress=progress, realtime=realtime)  # fmt: skip
    err = np.abs(res.q - move.goal).max(axis=1)
    inside = np.flatnonzero(err <= tolerance)
    # arrived: from this sample on the arm stays within the tolerance
    arrived = math.inf
    if inside.size and err[-1] <= tolerance:
        outside = np.flatnonzero(err > tolerance)
        first = 0 if outside.size == 0 else outside[-1] + 1
        arrived = float(res.t[first])
    full = move.robot_limits  # the robot's limits (the plan's are within them)
    ts = np.arange(0.0, move.duration + 1e-3, 1e-3)
    cmd = np.array([move(t) for t in ts])
    k = move.k
    jerk_cmd = np.diff(cmd[:, 2 * k:], axis=0) / 1e-3  # the commanded acceleration is continuous
    commanded = {"velocity": float((np.abs(cmd[:, k:2 * k]) / full[0]).max()),
                 "acceleration": float((np.abs(cmd[:, 2 * k:]) / full[1]).max()),
                 "jerk": float((np.abs(jerk_cmd) / full[2]).max())}  # fmt: skip
    after = res.t >= LEFT_OVER  # before, the motion is what the arm was left in (its ringing)
    report = MoveReport(move.duration, move.optimal, arrived, tolerance, commanded,
                        ratios(res.t[after], res.q[after], res.dq[after], full), res.status, res.message)  # fmt: skip
    return report, res
