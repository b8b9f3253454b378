"""The arms a law can run on: one small protocol, two backends.

An :class:`Arm` is a torque-controlled arm behind a fixed-rate exchange: ``read()``
before control (the pose to start from), ``start()`` (torque control on; the first
state), then once a period ``send(tau)`` (the torque for this period: a view of
the loop's buffer, which the next period overwrites, so a backend copies what it
keeps; returns the next state, after the arm's clock has moved on one period), and
``close()``.
Each state is an :class:`ArmState`: the arm's clock, q, dq, the measured joint
torque, the cycles the arm lost before it, and the arm's error (a reflex) if it
stopped the motion. What the arm expects is declared, not guessed:

- ``adds_gravity``: whether the arm adds its own gravity torque to what it is sent
  (the Franka does, as its FCI documents; the loop then sends u - g(q));
- ``tau_max`` (n,) N m and ``dtau_max`` N m/s: the torque and torque-rate limits
  the loop holds what it sends to;
- ``q_min``, ``q_max`` (n,) rad, ``dq_max`` (n,) rad/s: the joint limits it watches;
- ``pace``: whether it runs on the wall clock (a real arm does; a simulated one may
  run free), and ``simulated``: whether its physics steps in this process (then it
  has ``physics_cost(periods)``, what the loop's calibration times).

Backends: :class:`FrankaArm` (``pylibfranka``, the ``hardware`` extra: a real
Franka or franka-sim) and :class:`SimulatedArm` (MuJoCo in-process, paced to the
wall clock or free-running), so one loop, :func:`manipctl.hardware.run_on_arm`,
runs against either.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..errors import InputError, numbers

#: the Franka's torque-rate limit (N m/s), from its FCI documentation
FRANKA_DTAU_MAX = 1000.0


@dataclass
class ArmState:
    """One sample of an arm: ``t`` s (its own clock), ``q`` (n,) rad, ``dq`` (n,)
    rad/s, ``tau`` (n,) N m the measured joint torque, ``missed`` the control cycles
    it lost before this one, ``error`` the reflex or fault that ended its motion
    (None while it runs)."""

    t: float
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    missed: int = 0
    error: str | None = None


class Arm(Protocol):
    """What :func:`~manipctl.hardware.run_on_arm` drives (module docstring)."""

    name: str
    n: int
    rate_hz: float
    adds_gravity: bool
    tau_max: np.ndarray
    dtau_max: float
    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    pace: bool
    simulated: bool

    def read(self) -> ArmState: ...
    def start(self) -> ArmState: ...
    def send(self, tau: np.ndarray, finished: bool = False) -> ArmState | None: ...
    def close(self) -> None: ...


def _limits_of(robot):
    """(tau_max, q_min, q_max, dq_max) of a robot with joint limits (a URDF arm: inf
    where its URDF states none); a robot without them has none (all inf)."""
    n = robot.n
    if not robot.has("joint_limits"):
        inf = np.full(n, np.inf)
        return inf, -inf, inf.copy(), inf.copy()
    lo, hi = (np.asarray(a, float) for a in robot.joint_limits())
    return robot.effort_limits(), lo, hi, robot.velocity_limits()


def _of_time_and_pose(f):
    """A disturbance as a function of (t, q): one of t alone is wrapped."""
    if f is None:
        return None
    import inspect

    try:
        params = [p for p in inspect.signature(f).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)]  # fmt: skip
    except (TypeError, ValueError):  # a builtin without a signature: called as documented first
        return lambda t, q: f(t)
    if len(params) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in params):
        return f
    return lambda t, q: f(t)


class SimulatedArm:
    """A URDF robot as MuJoCo simulates it (:class:`manipctl.MujocoPlant`), behind
    the :class:`Arm` protocol.

    Parameters
    ----------
    robot : UrdfRobot, the arm (MuJoCo reads its URDF; its friction and rotor
        inertia are mapped as ``MujocoPlant.from_urdf_robot`` does).
    q0 : (n,) rad, where it stands at the start (default: zeros clipped into the
        joint limits).
    rate_hz : the control rate; MuJoCo steps 1 / rate_hz per period.
    pace : True: each period takes one period of wall time, as a real arm's does
        (a late ``send`` loses cycles, the plant going on with the last torque);
        False: as fast as it computes (simulation).
    adds_gravity : True: it adds the robot's g(q) to what it is sent, as a Franka does.
    max_missed : with ``pace``, this many consecutive lost cycles end the motion
        with ``communication_constraints_violation`` (the Franka's reflex).
    disturbance : None, or a function t -> (n,) N m of external torque, or (t, q) ->
        (n,) N m, of the time and the pose (a push on the tool: J_p(q)^T F).
    spin_s : with ``pace``, the s before each deadline that pacing spins instead of
        sleeping (:func:`pace_until`); default: the whole period. A sleep costs the
        next cycle: on a 2-core virtual machine the loop's compiled cycle took a
        median 21 us after a 0.7 ms sleep, 13 us after 0.4 ms and 10 us without one
        (the CPU's caches and the host's scheduling), so the rehearsal spins, on the
        CPU the loop is given (:mod:`~manipctl.hardware.quiet`), but for one period
        in YIELD_EVERY, which sleeps to give the CPU's other tasks their turn.
    """

    name = "mujoco"
    simulated = True

    def __init__(self, robot, q0=None, rate_hz: float = 1000.0, pace: bool = True,
                 adds_gravity: bool = False, max_missed: int = 20, disturbance=None,
                 dtau_max: float = FRANKA_DTAU_MAX, spin_s: float | None = None):  # fmt: skip
        from ..robots.urdf import UrdfRobot
        from ..simulate.mujoco_plant import MujocoPlant, _mujoco, warning_counts

        mujoco = _mujoco()  # one line naming the extra where MuJoCo is missing
        if not isinstance(robot, UrdfRobot):
            raise InputError(f"robot: SimulatedArm needs an arm from a URDF (UrdfRobot, which MuJoCo "
                             f"reads), got {type(robot).__name__}")  # fmt: skip
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise InputError(f"rate_hz: expected a positive number, got {rate_hz!r}")
        self.plant = MujocoPlant.from_urdf_robot(robot)
        self._mj = mujoco
        self.robot, self.n, self.rate_hz, self.h = robot, robot.n, float(rate_hz), 1.0 / rate_hz
        self.pace, self.adds_gravity, self.max_missed = pace, adds_gravity, int(max_missed)
        self.disturbance = _of_time_and_pose(disturbance)
        self.tau_max, self.q_min, self.q_max, self.dq_max = _limits_of(robot)
        self.dtau_max = float(dtau_max)
        self.spin_s = self.h if spin_s is None else float(spin_s)
        if not (math.isfinite(self.spin_s) and self.spin_s >= 0):
            raise InputError(f"spin_s: expected a number of seconds >= 0, got {spin_s!r}")
        if q0 is None:
            q0 = np.clip(np.zeros(self.n), self.q_min, self.q_max)
        self.q0 = numbers("q0", q0, self.n, f"{self.n} finite joint positions (rad)")
        m, d = self.plant.model, self.plant.data
        m.opt.timestep = self.h
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self.q0
        mujoco.mj_forward(m, d)
        self._warnings = warning_counts
        self._warned = warning_counts(d)
        self._k = 0
        self._tau = np.zeros(self.n)
        self._deadline = None
        self._lost_run = 0

    def _state(self, missed=0, error=None) -> ArmState:
        d = self.plant.data
        return ArmState(self._k * self.h, np.array(d.qpos), np.array(d.qvel), self._tau.copy(),
                        missed, error)  # fmt: skip

    def read(self) -> ArmState:
        return self._state()

    def start(self) -> ArmState:
        self._deadline = time.perf_counter() + self.h
        return self._state()

    def _step(self, tau) -> None:
        d = self.plant.data
        applied = tau + self.robot.gravity(d.qpos) if self.adds_gravity else tau
        if self.disturbance is not None:
            applied = applied + self.disturbance(self._k * self.h, d.qpos)
        d.qfrc_applied[:] = applied
        self._mj.mj_step(self.plant.model, d)
        self._k += 1

    def send(self, tau, finished: bool = False) -> ArmState | None:
        missed = 0
        if self.pace:
            now = time.perf_counter()
            # the periods that ended before this command came: the plant went on with
            # the last torque, as a real arm holds it
            while now > self._deadline + self.h:
                self._step(self._tau)
                self._deadline += self.h
                missed += 1
            self._lost_run = self._lost_run + missed if missed else 0
            if self._lost_run > self.max_missed:
                return self._state(missed, "communication_constraints_violation")
        self._tau = np.asarray(tau, dtype=float).copy()
        self._step(self._tau)
        if self._warnings(self.plant.data) > self._warned:  # MuJoCo reset the state
            from ..simulate.mujoco_plant import WARNINGS

            said = WARNINGS[-1] if WARNINGS else "a non-finite or huge q, dq or ddq"
            return self._state(missed, f"simulation_unstable: MuJoCo reset its state ({said})")
        if finished:
            return None
        if self.pace:  # once a second it sleeps: the CPU's other tasks get it (the loop is SCHED_FIFO)
            pace_until(self._deadline, self.spin_s if self._k % YIELD_EVERY else min(self.spin_s, SPIN_S))
            self._deadline += self.h
        return self._state(missed)

    def physics_cost(self, periods: int = 200) -> np.ndarray:
        """The wall time (s) of ``periods`` physics steps as :meth:`send` takes them
        (the torque applied, gravity added where the arm adds it, ``mj_step``), on a
        copy of the plant's state: the arm itself does not move."""
        m, d = self.plant.model, self.plant.data
        scratch = self._mj.MjData(m)
        self._mj.mj_copyData(scratch, m, d)
        out = np.empty(periods)
        clock = time.perf_counter
        for k in range(periods):
            a = clock()
            applied = self._tau + self.robot.gravity(scratch.qpos) if self.adds_gravity else self._tau
            scratch.qfrc_applied[:] = applied
            self._mj.mj_step(m, scratch)
            np.array(scratch.qpos), np.array(scratch.qvel)
            out[k] = clock() - a
        return out

    def close(self) -> None:
        pass


#: s before a deadline at which pacing stops sleeping and spins: a sleep on Linux
#: overshoots by tens of microseconds (more on a virtual machine), a spin by none
SPIN_S = 3e-4
#: a simulated arm that spins its whole period sleeps until SPIN_S before the deadline
#: once every this many periods: at SCHED_FIFO a spinning thread would otherwise keep
#: its CPU from every other task on it (the kernel's per-CPU threads too) for the run
YIELD_EVERY = 1000


def pace_until(deadline: float, spin: float = SPIN_S) -> None:
    """Return at ``deadline`` (``time.perf_counter`` s): sleep until ``spin`` s before
    it, then spin to it."""
    clock = time.perf_counter
    wait = deadline - spin - clock()
    if wait > 0:
        time.sleep(wait)
    while clock() < deadline:
        pass


def _reflex_names(text: str) -> str:
    """The reflex names in a libfranka error message (e.g. ``["joint_reflex"]``), or
    the message's first line."""
    names = re.findall(r'"?([a-z]+(?:_[a-z0-9]+)+)"?', text)
    names = [n for n in names if n not in ("motion_aborted",)]
    return ", ".join(dict.fromkeys(names)) if names else text.strip().splitlines()[0]


class FrankaArm:
    """A Franka (FR3 or Panda) through ``pylibfranka`` (the ``hardware`` extra), in
    torque control: the FCI adds the gravity torque itself (``adds_gravity``), limits
    the torque rate to 1000 N m/s and stops on its reflexes, which end the motion
    with their names in :attr:`ArmState.error`.

    Parameters
    ----------
    host : the robot's (or franka-sim's) address.
    robot : the manipctl model of the arm, for its limits (default: the FR3,
        ``UrdfRobot.from_example("fr3")``).
    realtime : "ignore" (``RealtimeConfig.kIgnore``: no real-time kernel needed) or
        "enforce".
    """

    name = "franka"
    adds_gravity = True
    rate_hz = 1000.0
    pace = True  # a real arm (and franka-sim) runs on the wall clock
    simulated = False  # its physics is not in this process

    def __init__(self, host: str, robot=None, realtime: str = "ignore"):
        try:
            import pylibfranka as plf
        except ImportError:  # pragma: no cover - the extra is installed by make
            raise InputError("backend: franka needs the 'hardware' extra "
                             "(pip install manipctl[hardware])") from None  # fmt: skip
        if realtime not in ("ignore", "enforce"):
            raise InputError(f"realtime: expected 'ignore' or 'enforce', got {realtime!r}")
        if robot is None:
            from ..robots.urdf import UrdfRobot

            robot = UrdfRobot.from_example("fr3")
        self._plf = plf
        self.host, self.robot, self.n, self.h = host, robot, robot.n, 1e-3
        self.tau_max, self.q_min, self.q_max, self.dq_max = _limits_of(robot)
        self.dtau_max = FRANKA_DTAU_MAX
        cfg = plf.RealtimeConfig.kIgnore if realtime == "ignore" else plf.RealtimeConfig.kEnforce
        try:
            self._robot = plf.Robot(host, cfg)
        except Exception as exc:  # noqa: BLE001 - libfranka's network errors
            raise InputError(f"host: cannot connect to a Franka at {host!r}: "
                             f"{str(exc).splitlines()[0]}") from None  # fmt: skip
        self._ctl = None
        self._t = 0.0

    def _state(self, st, missed=0, error=None) -> ArmState:
        return ArmState(self._t, np.array(st.q), np.array(st.dq), np.array(st.tau_J), missed, error)

    def read(self) -> ArmState:
        st = self._robot.read_once()
        if str(st.robot_mode).endswith("Reflex"):
            self._robot.automatic_error_recovery()
            st = self._robot.read_once()
        return self._state(st)

    def start(self) -> ArmState:
        self._ctl = self._robot.start_torque_control()
        st, _ = self._ctl.readOnce()
        self._t = 0.0
        self._last = st
        return self._state(st)

    def send(self, tau, finished: bool = False) -> ArmState | None:
        plf = self._plf
        cmd = plf.Torques(np.asarray(tau, dtype=float).tolist())
        cmd.motion_finished = bool(finished)
        try:
            self._ctl.writeOnce(cmd)
            if finished:
                return None
            st, dt = self._ctl.readOnce()
        except Exception as exc:  # noqa: BLE001 - a reflex: libfranka's ControlException
            return self._state(self._last, 0, _reflex_names(str(exc)))
        period = dt.to_sec()
        self._t += period
        self._last = st
        missed = max(int(round(period / self.h)) - 1, 0)
        return self._state(st, missed)

    def close(self) -> None:
        """The end of one motion: the connection stays, and a later :meth:`start`
        begins another (the move to the start, then the scenario); :meth:`disconnect`
        ends it."""
        self._ctl = None

    def disconnect(self) -> None:
        self._ctl = None
        self._robot = None
