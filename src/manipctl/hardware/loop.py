"""The loop that runs a law on an arm (:func:`run_on_arm`).

Each period, from the arm's state:

1. the joint limits are watched (q inside [q_min + margin, q_max - margin], |dq|
   below ``velocity_fraction`` of its limit) and the momentum observer
   (:class:`~manipctl.hardware.observer.MomentumObserver`) updates its
   external-torque estimate r, which stops the loop above ``collision_threshold``;
2. the law runs through the step API (:class:`manipctl.simulate.realtime.StepController`,
   compiled before the arm starts): u (n,) N m, the joint torque it wants;
3. what is sent is u minus the model's g(q) where the arm adds its own gravity
   (``arm.adds_gravity``: the Franka), saturated to ``tau_max`` and rate-limited to
   ``dtau_max``: it never changes by more than dtau_max / rate_hz from one period to
   the next.

On any fault (a limit, a collision, a watchdog fault of the step API, an exception
of the law or of this loop, the arm's own reflex, an exception of the arm's own
``send``, taken as a reflex: the run up to it is kept) the loop records why, and, where
the arm still listens, ramps the sent torque to zero at the rate limit and stops
cleanly: no exception leaves the loop. The run ends, after ``duration``, the same
way (a ramp to zero, then the arm's motion finished). "Zero" is zero beyond gravity:
zero sent where the arm adds its gravity, g(q) where it does not (a simulated arm
without it would otherwise fall); the same torque is the one taken to have held the
arm before the first period, from which the rate limit starts.

Steps 1-3 and the record are one compiled call a period
(:mod:`~manipctl.hardware.cycle`), in a quiet process (:mod:`~manipctl.hardware.quiet`:
the collector frozen, real-time priority where allowed, progress from another
thread). A paced simulated arm is calibrated first (:func:`calibrate`: its physics
and the cycle timed on copies; a law in Python is called on those copies too). The
run is a :class:`SimResult` like a
simulated one: t (the arm's clock), q, dq, u (the torque the arm applies in all:
what was sent, plus g where the arm adds it), the law's
states, V (with the model as the truth), the status, and in ``extra``: ``tau_sent``
(what the arm was sent), ``tau_measured`` (its torque sensors), ``tau_ext_hat``
(the observer), ``cycle_time`` and ``compute_time`` (s). The deadline statistics
are in ``metrics["deadline"]``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..control.base import law_label
from ..errors import InputError, number
from ..robots.contact import ContactRobot
from ..robots.urdf import UrdfRobot
from ..simulate.realtime import FAULTS, StepController
from . import cycle as cycle_mod
from .cycle import Cycle
from .observer import MomentumObserver, wrench_estimate
from .quiet import quiet_loop
from .safety import StopSignals, holding_torque, limited

__all__ = ["STATUSES", "run_on_arm", "deadline_statistics", "stepper", "holding_torque", "limited",
           "record_bound"]  # fmt: skip

#: the statuses of a run on an arm, and what each means
STATUSES = {
    "ok": "ran its duration",
    "reflex": "the arm stopped the motion (its reflex)",
    "limit": "a joint came to its position or velocity limit",
    "collision": "the observer's external torque passed the threshold",
    "fault": "the step API's watchdog, a non-finite torque or an exception stopped the loop",
    "interrupted": "a signal (Ctrl-C, SIGTERM) stopped the loop",
}

#: the share of the machine's free memory a run's record may take (the record, then
#: the result's arrays built from it)
RECORD_SHARE = 0.25



def deadline_statistics(cycle_time, missed: int, period: float, arm_time=None) -> dict:
    """The cycle-time statistics of a run: median, p99, worst gap (ms), the cycles
    the arm lost (``missed``), the late ones (a cycle longer than 1.5 periods of
    wall time) and a histogram (edges ms, counts).

    With ``arm_time`` (the arm's clock at each cycle, s): ``arm_clock_s`` and
    ``wall_clock_s``, how far the arm's clock and the wall clock advanced over the
    run, and ``unreported``, the periods of wall time beyond the arm's clock. A real
    FCI counts a lost cycle in its clock (``missed``), so these agree; franka-sim's
    clock counts the states it sent while its physics runs on the wall clock, so when
    its state stream falls behind, the plant runs periods that no state reports, on
    the held torque, while the reference (on the arm's clock) stands still."""
    c = np.asarray(cycle_time, dtype=float)[1:] * 1e3  # the first has no previous cycle
    h = period * 1e3
    if c.size == 0:
        return {"cycles": 0, "missed": int(missed), "late": 0}
    clocks = {}
    if arm_time is not None and len(arm_time) > 1:
        arm_s, wall_s = float(arm_time[-1] - arm_time[0]), float(c.sum() / 1e3)
        clocks = {"arm_clock_s": arm_s, "wall_clock_s": wall_s,
                  "unreported": max(int(round((wall_s - arm_s) / period)), 0)}  # fmt: skip
    edges = np.array([0, 0.5, 0.8, 0.9, 0.95, 1.05, 1.1, 1.2, 1.5, 2, 5, 10, 50, np.inf]) * h
    counts, _ = np.histogram(c, bins=edges)
    return {
        "cycles": int(c.size + 1),
        "period_ms": h,
        "median_ms": float(np.median(c)),
        "p99_ms": float(np.percentile(c, 99)),
        "worst_gap_ms": float(c.max()),
        "missed": int(missed),
        "late": int(np.count_nonzero(c > 1.5 * h)),
        "rate_hz": float(1e3 / np.mean(c)),
        "histogram": {"edges_ms": [float(e) for e in edges], "counts": [int(k) for k in counts]},
        **clocks,
    }


def stepper(arm, controller, reference, start, blend: float) -> StepController:
    """The law's :class:`StepController` for a run from the arm's pose ``start``
    (n,) rad: a joint-space reference blended in from it over ``blend`` s (0: none),
    compiled here, before the arm starts."""
    if blend > 0 and reference.space == "joint":
        reference = reference.blended(start, blend)
    return StepController(controller, reference, rate_hz=arm.rate_hz, late_factor=1e9)


#: the share of the period a simulated arm's physics and manipctl's cycle may take
#: at p99 (:func:`calibrate`) before the run is told to expect missed cycles
CALIBRATION_SHARE = 0.8


def calibrate(arm, cycle, periods: int = 200) -> dict:
    """What one period costs on this machine before a paced simulated arm starts: its
    physics step (``arm.physics_cost``) and the compiled cycle, each timed ``periods``
    times on copies of their states (neither the arm nor the law moves). Returns
    the medians and p99s in ms (``p99_ms``: their sum's)."""
    h = 1.0 / arm.rate_hz
    physics = arm.physics_cost(periods)
    st, cs = cycle.step._state.copy(), cycle.state.copy()
    rec = np.zeros((periods, cycle.record.shape[1]))
    s = arm.read()
    q, dq, tau = (np.ascontiguousarray(a, dtype=float) for a in (s.q, s.dq, s.tau))
    own = np.empty(periods)
    clock = time.perf_counter
    for k in range(periods):
        a = clock()
        cycle.kernel(k, k * h, q, dq, tau, False, st, cs, rec)
        own[k] = clock() - a
    total = physics + own
    ms = lambda v, p: float(np.percentile(v, p) * 1e3)  # noqa: E731
    return {"periods": periods, "period_ms": h * 1e3, "physics_median_ms": ms(physics, 50),
            "physics_p99_ms": ms(physics, 99), "cycle_median_ms": ms(own, 50), "cycle_p99_ms": ms(own, 99),
            "p99_ms": ms(total, 99)}  # fmt: skip


def calibration_line(c: dict) -> str:
    """What a run is told when the machine cannot keep a simulated arm's period."""
    return (f"this machine needs {c['p99_ms']:.3g} ms of each {c['period_ms']:.3g} ms period at p99 "
            f"(MuJoCo's step {c['physics_p99_ms']:.3g} ms, manipctl's cycle {c['cycle_p99_ms']:.3g} ms), more "
            f"than {CALIBRATION_SHARE:g} of it: expect missed cycles (--no-pace runs it off the wall clock)")


def cycle_for(arm, step, model, n_law: int, cap: int, observer_gain=100.0, collision_threshold=None,
              position_margin: float = 0.05, velocity_fraction: float = 0.95) -> Cycle:  # fmt: skip
    """The compiled :class:`~manipctl.hardware.cycle.Cycle` of a run of ``n_law``
    periods (``cap`` rows of record) with these settings (:func:`run_on_arm`'s),
    checked; compiled (or loaded from the cache) here, before the arm starts."""
    position_margin, velocity_fraction = _watch_settings(arm, position_margin, velocity_fraction)
    observer = MomentumObserver(model, observer_gain, 1.0 / arm.rate_hz, collision_threshold)  # checks them
    lo, hi = arm.q_min + position_margin, arm.q_max - position_margin
    return Cycle(arm, step, model, n_law, cap, lo, hi, velocity_fraction * arm.dq_max, observer.gain,
                 observer.threshold)  # fmt: skip


def record_bound(cycles: int, floats_per_cycle: int, field: str, rate_hz: float) -> None:
    """Refuse (InputError naming ``field``) a run whose record of ``cycles`` rows of
    ``floats_per_cycle`` floats would not fit in RECORD_SHARE of the free memory."""
    import os

    need = 8.0 * cycles * floats_per_cycle
    try:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not a POSIX sysconf: a fixed 4 GiB
        free = 4 * 2**30
    if need > RECORD_SHARE * free:
        most = RECORD_SHARE * free / (8.0 * floats_per_cycle) / rate_hz
        raise InputError(f"{field}: expected at most {most:.4g} s: {cycles:.3g} cycles at {rate_hz:g} Hz "
                         f"would need {need / 2**30:.3g} GiB of record, more than {RECORD_SHARE:g} of "
                         f"the {free / 2**30:.3g} GiB free")  # fmt: skip


def run_on_arm(arm, controller, reference, *, duration: float, model=None, blend: float = 1.0,
               observer_gain=100.0, collision_threshold=None, position_margin: float = 0.05,
               velocity_fraction: float = 0.95, hook=None, name: str = "", progress=None,
               realtime: bool = True, notice=None):  # fmt: skip
    """Run ``controller`` tracking ``reference`` on ``arm`` for ``duration`` s
    (module docstring); returns the :class:`~manipctl.simulate.results.SimResult`.

    Parameters
    ----------
    arm : an :class:`~manipctl.hardware.arm.Arm` (FrankaArm, SimulatedArm).
    controller, reference : the law and its reference (joint or task space).
    duration : s of the law, after which the torque ramps to zero.
    model : the arm's model (default ``controller.model``): its g(q) is the gravity
        taken out for an arm that adds its own, and the observer's dynamics.
    blend : s over which a joint-space reference is blended in from the arm's pose
        (:meth:`Reference.blended`); 0: none.
    observer_gain : K_O (1/s) of the momentum observer.
    collision_threshold : None, or N m (a number or (n,)): |r| above it stops the loop.
    position_margin : rad inside the joint limits at which the loop stops.
    velocity_fraction : the fraction of the velocity limits at which it stops.
    hook : None, or ``hook(k, t, q, dq)`` called every period before the torque is
        sent (e.g. to log, or in a test to stall the loop).
    progress : None, or ``progress(fraction)``, called about 4 times a second from a
        thread of its own (never from the loop's).
    realtime : ask for real-time priority (SCHED_FIFO) and one CPU for the loop's
        thread where the system allows (:func:`~manipctl.hardware.quiet.quiet_loop`);
        ``info["realtime"]`` says what it got.
    notice : None, or ``notice(text)``, told before the loop starts when a simulated
        arm's calibration (:func:`calibrate`) finds that this machine cannot keep its
        period (``info["calibration"]`` has the numbers either way).
    """
    model = controller.model if model is None else model
    n = arm.n
    if model.n != n or controller.model.n != n:
        raise InputError(f"model: the arm has {n} joints, the law's model {controller.model.n}")
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration: expected a positive number of seconds, got {duration!r}")
    if not (math.isfinite(blend) and blend >= 0):
        raise InputError(f"blend: expected a number of seconds >= 0, got {blend!r}")
    h = 1.0 / arm.rate_hz
    position_margin, velocity_fraction = _watch_settings(arm, position_margin, velocity_fraction)
    nz = controller.nz
    n_law = int(round(duration / h))
    dtau = arm.dtau_max * h
    tau_max = arm.tau_max
    ramp_cap = int(np.ceil(np.max(np.where(np.isfinite(tau_max), tau_max, 1e3)) / dtau)) + 2
    cap = n_law + ramp_cap + 2
    record_bound(cap, cycle_mod.record_columns.py_func(n, nz)[-1] + 2, "duration", arm.rate_hz)  # + CYCLE, COMPUTE
    first = arm.read()
    step = stepper(arm, controller, reference, first.q, blend)
    # the law's own checks before the first period (a pose out of reach, a Python law's first call)
    controller.check_first_call(model, step.reference, first.q, first.dq, controller.initial_state(first.q, first.dq))
    cycle = cycle_for(arm, step, model, n_law, cap, observer_gain, collision_threshold, position_margin,
                      velocity_fraction)  # fmt: skip
    python_law = step._python
    calibration = None
    if arm.pace and arm.simulated:  # a simulated arm on the wall clock
        calibration = calibrate(arm, cycle)
        if python_law:
            controller.take_error()  # what the law raised on the copies is not the run's
        if calibration["p99_ms"] > CALIBRATION_SHARE * h * 1e3 and notice is not None:
            notice(calibration_line(calibration))
    CYCLE, COMPUTE = np.full(cap, 0.0), np.full(cap, 0.0)  # written now: no page is first touched in the loop
    why = ""
    missed = 0
    k = 0
    code = cycle_mod.RUNNING
    reflexed = False
    clock = time.perf_counter
    realtime = realtime and arm.pace  # never a free-running plant at real-time priority
    # a simulated arm spins to its deadlines (its CPU never idles); a real one blocks
    with quiet_loop(realtime, progress, lambda: min(k / n_law, 1.0), hold_idle=not arm.simulated) as quiet, \
            StopSignals() as stop:
        try:
            state = arm.start()
            t0 = state.t
            step.reset(state.q, state.dq)
            cycle.begin(holding_torque(arm, model, state.q))  # what held the arm before
            last = clock()
            while k < cap:
                arrived = clock()
                CYCLE[k] = arrived - last
                last = arrived
                if state.error is not None:  # the arm stopped the motion: nothing more to send
                    why, reflexed = f"the arm stopped the motion: {state.error}", True
                    break
                missed += state.missed
                try:
                    code = cycle(k, state.t - t0, state.q, state.dq, state.tau, stop.requested is not None)
                except Exception as exc:  # noqa: BLE001 - never an exception out of the loop
                    why = why or f"{type(exc).__name__}: {exc}"
                    code = _python_ramp(cycle, arm, model, k, state.t - t0, state.q)
                if python_law:
                    err = controller.take_error()
                    if err is not None and not why:  # a law in Python raised
                        why = f"{type(err).__name__}: {err}"
                if hook is not None:
                    try:
                        hook(k, state.t - t0, state.q, state.dq)
                    except Exception as exc:  # noqa: BLE001
                        if cycle.status == cycle_mod.S_OK and code == cycle_mod.RUNNING:
                            why = f"hook: {type(exc).__name__}: {exc}"
                            cycle.stop()
                COMPUTE[k] = clock() - arrived
                k += 1
                try:
                    state = arm.send(cycle.sent, finished=code == cycle_mod.DONE)
                except Exception as exc:  # noqa: BLE001 - the arm's own failure: as a reflex, the run kept
                    why, reflexed = f"the arm's send raised {type(exc).__name__}: {exc}", True
                    break
                if code == cycle_mod.DONE or state is None:
                    break
        finally:
            arm.close()
    status, why = _status(cycle, why, reflexed, stop, controller, arm, position_margin, velocity_fraction)
    res = _result(arm, controller, step.reference, model, k, cycle, CYCLE, COMPUTE,
                  status, why, missed, h, duration, blend, name)  # fmt: skip
    res.info["realtime"] = quiet.report
    if calibration is not None:
        res.info["calibration"] = calibration
    if status == "interrupted":
        res.info["signal"] = stop.requested
    return res


def _python_ramp(cycle, arm, model, k, t, q) -> int:
    """The cycle's call raised (an arm's state it cannot take): the ramp from here on,
    one period of it in Python, as the kernel would (RAMPING or DONE); the record's
    row k has t, the sent torque and NaN for what could not be read."""
    cycle.stop()
    try:
        hold = holding_torque(arm, model, np.asarray(q, dtype=float))
    except Exception:  # noqa: BLE001 - a q the model cannot take: zero beyond gravity
        hold = np.zeros(arm.n)
    hold = np.where(np.isfinite(hold), hold, 0.0)
    cycle.sent[:] = limited(hold, cycle.sent, arm.tau_max, arm.dtau_max / arm.rate_hz)
    cq, _, _, cu, cs, cm, cr, end = cycle.columns
    row = cycle.record[k]
    row[cq:end] = np.nan
    row[0] = t
    row[cs:cm] = cycle.sent
    row[cr:end] = cycle._views["r"]
    row[cu:cs] = cycle.sent if arm.adds_gravity is False else np.nan
    return cycle_mod.DONE if np.array_equal(cycle.sent, np.clip(hold, -arm.tau_max, arm.tau_max)) else cycle_mod.RAMPING


def _status(cycle, why, reflexed, stop, controller, arm, margin, fraction) -> tuple[str, str]:
    """The run's status and why, from the cycle's state and what the loop saw."""
    s = cycle.status
    if reflexed:
        return "reflex", why
    if s == cycle_mod.S_OK:
        return "ok", why
    j, value, t = cycle.fault()
    if s == cycle_mod.S_LIMIT_Q:
        side, lim = ("lower", arm.q_min[j]) if value < cycle.lo[j] else ("upper", arm.q_max[j])
        return "limit", (f"joint {j + 1} at {value:.4f} rad came within {margin:g} rad of its "
                         f"{side} limit {lim:.4f} rad")  # fmt: skip
    if s == cycle_mod.S_LIMIT_DQ:
        return "limit", (f"joint {j + 1} at {value:.4f} rad/s passed {fraction:g} of its velocity "
                         f"limit {arm.dq_max[j]:g} rad/s")  # fmt: skip
    if s == cycle_mod.S_COLLISION:
        return "collision", (f"the external torque on joint {j + 1} reached {value:.3g} N m "
                             f"(threshold {cycle.threshold[j]:g})")  # fmt: skip
    if s == cycle_mod.S_INTERRUPTED:
        return "interrupted", f"{stop.requested} received: the torque ramped to zero"
    if why:  # a law in Python that raised, a hook, an exception of the loop
        return "fault", why
    if s == cycle_mod.S_LAW:
        return "fault", (f"the law \"{law_label(controller)}\" returned a non-finite u or dz at t = {t:.4g} s; "
                         "the last good torque was held, then ramped to zero")  # fmt: skip
    if s == cycle_mod.S_WATCHDOG:
        name = FAULTS.get(cycle.step_code, str(cycle.step_code))
        return "fault", f"the step API's watchdog: {name} input at t = {t:.4g} s"
    if s == cycle_mod.S_REFUSED:
        return "fault", (f"the torque to send is not finite (u[{j}] = {value!r}); the last good torque "
                         "was held, then ramped to zero")  # fmt: skip
    return "fault", why or "stopped"


def _watch_settings(arm, margin, fraction) -> tuple[float, float]:
    """The watched limits' settings, checked: a margin in [0, half the narrowest joint
    range) rad and a velocity fraction in (0, 1]."""
    span = np.asarray(arm.q_max, float) - np.asarray(arm.q_min, float)
    widest = float(np.min(span)) / 2 if np.all(np.isfinite(span)) else math.inf
    want = f"rad in [0, {widest:.4g}) (inside half the narrowest joint range)"
    margin = number("position_margin", margin, want)
    if not 0 <= margin < widest:
        raise InputError(f"position_margin: expected {want}, got {margin!r}")
    fraction = number("velocity_fraction", fraction, "a number in (0, 1]")
    if not 0 < fraction <= 1:
        raise InputError(f"velocity_fraction: expected a number in (0, 1], got {fraction!r}")
    return margin, fraction


def _result(arm, controller, ref, model, count, cycle, CYCLE, COMPUTE,
            status, why, missed, h, duration, blend, name):  # fmt: skip
    from ..simulate import record

    rec = cycle.columns_of(count)
    T = rec["t"]
    stats = deadline_statistics(CYCLE[:count], missed, h, T)
    info = {
        "mode": "hardware",
        "backend": arm.name,
        "host": getattr(arm, "host", None),
        "rate_hz": arm.rate_hz,
        "t_final": duration,
        "dt_out": h,
        "blend_s": blend,
        "adds_gravity": bool(arm.adds_gravity),
        "gravity_model": f"{getattr(model, 'info', {}).get('example', type(model).__name__)} (manipctl)",
        "tau_max": [float(v) for v in arm.tau_max],
        "dtau_max": arm.dtau_max,
        "n_steps": count,
        "stop_reason": why,
    }
    extra = {"tau_sent": rec["tau_sent"], "tau_measured": rec["tau_measured"],
             "tau_ext_hat": rec["tau_ext_hat"], "cycle_time": CYCLE[:count].copy(),
             "compute_time": COMPUTE[:count].copy()}  # fmt: skip
    if count == 0:
        raise InputError(f"backend: {arm.name} gave no state ({why or 'nothing recorded'})")
    if isinstance(model, UrdfRobot):  # the wrench the loop's observer means, at the tip
        extra["wrench_hat"] = wrench_estimate(model, rec["y"][:, : model.n], rec["tau_ext_hat"])
    if isinstance(model, ContactRobot):  # its records are the model's, at the measured states
        info["contact"] = ("manipctl's contact model of the declared environment at the measured states (the arm "
                           "reports no contact)")  # fmt: skip
    res = record(model, controller, ref, T, rec["y"], status, info, name,
                 1e6, U_applied=rec["u"], extra=extra)  # fmt: skip
    res.message = (f"completed {duration:g} s on {arm.name}" if status == "ok"
                   else f"{STATUSES[status]} at t = {T[count - 1]:.4g} s: {why}; the "
                   f"{count} cycles before are kept")  # fmt: skip
    res.metrics["deadline"] = stats
    for key in ("median_ms", "p99_ms", "worst_gap_ms", "missed", "late", "unreported"):
        if key in stats:
            res.metrics[f"cycle_{key}" if key.endswith("ms") else f"{key}_cycles"] = stats[key]
    return res
