"""The loop that runs a law on an arm (:func:`run_on_arm`).

Each period, from the arm's state:

1. the joint limits are watched (q inside [q_min + margin, q_max - margin], |dq|
   below ``velocity_fraction`` of its limit) and the momentum observer
   (:class:`~manipctl.hardware.observer.MomentumObserver`) updates its
   external-torque estimate r, which stops the loop above ``collision_threshold``;
2. the law runs through the step API (:class:`manipctl.realtime.StepController`,
   compiled before the arm starts): u (n,) N m, the joint torque it wants;
3. what is sent is u minus the model's g(q) where the arm adds its own gravity
   (``arm.adds_gravity``: the Franka), saturated to ``tau_max`` and rate-limited to
   ``dtau_max``: it never changes by more than dtau_max / rate_hz from one period to
   the next.

On any fault (a limit, a collision, a watchdog fault of the step API, an exception
of the law or of this loop, the arm's own reflex) the loop records why, and, where
the arm still listens, ramps the sent torque to zero at the rate limit and stops
cleanly: no exception leaves the loop. The run ends, after ``duration``, the same
way (a ramp to zero, then the arm's motion finished). "Zero" is zero beyond gravity:
zero sent where the arm adds its gravity, g(q) where it does not (a simulated arm
without it would otherwise fall); the same torque is the one taken to have held the
arm before the first period, from which the rate limit starts.

Garbage collection is off inside the loop. The run is a :class:`SimResult` like a
simulated one: t (the arm's clock), q, dq, u (the torque the arm applies in all:
what was sent, plus g where the arm adds it), the law's
states, V (with the model as the truth), the status, and in ``extra``: ``tau_sent``
(what the arm was sent), ``tau_measured`` (its torque sensors), ``tau_ext_hat``
(the observer), ``cycle_time`` and ``compute_time`` (s). The deadline statistics
are in ``metrics["deadline"]``.
"""

from __future__ import annotations

import gc
import math
import time

import numpy as np

from ..control.base import law_label
from ..errors import InputError, number
from ..realtime import StepController
from .observer import MomentumObserver
from .safety import SafetyLayer, StopSignals, holding_torque, limited

__all__ = ["STATUSES", "run_on_arm", "deadline_statistics", "stepper", "law_torque",
           "holding_torque", "limited", "record_bound"]  # fmt: skip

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


def law_torque(step: StepController, model, t: float, q, dq) -> np.ndarray:
    """The law's u (n,) N m at (t, q, dq); a task-space law is given x and dx from
    the model's kinematics."""
    if step.controller.needs_measurement:
        return step.step(t, q, dq, model.fkine(q), model.jacobian(q) @ dq)
    return step.step(t, q, dq)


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
               velocity_fraction: float = 0.95, hook=None, name: str = "", progress=None):  # fmt: skip
    """Run ``controller`` tracking ``reference`` on ``arm`` for ``duration`` s
    (module docstring); returns the :class:`~manipctl.results.SimResult`.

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
    record_bound(cap, 1 + (2 * n + nz) + 4 * n + 2, "duration", arm.rate_hz)
    step = stepper(arm, controller, reference, arm.read().q, blend)
    observer = MomentumObserver(model, observer_gain, h, collision_threshold)
    lo, hi = arm.q_min + position_margin, arm.q_max - position_margin
    dq_lim = velocity_fraction * arm.dq_max
    label = law_label(controller)
    T, Y = np.full(cap, np.nan), np.zeros((cap, 2 * n + nz))
    U, SENT, MEAS, R = (np.zeros((cap, n)) for _ in range(4))
    CYCLE, COMPUTE = np.zeros(cap), np.zeros(cap)
    status, why = "ok", ""
    missed = 0
    k = 0
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        with StopSignals() as stop:
            state = arm.start()
            t0 = state.t
            safety = SafetyLayer(arm, holding_torque(arm, model, state.q))  # what held the arm before
            step.reset(state.q, state.dq)
            observer.reset(state.q, state.dq)
            last = time.perf_counter()
            ramping = False
            while k < cap:
                arrived = time.perf_counter()
                CYCLE[k] = arrived - last
                last = arrived
                if state.error is not None:  # the arm stopped the motion: nothing more to send
                    status, why = "reflex", f"the arm stopped the motion: {state.error}"
                    break
                q, dq, t = state.q, state.dq, state.t - t0
                missed += state.missed
                T[k], Y[k, :n], Y[k, n : 2 * n], MEAS[k] = t, q, dq, state.tau
                Y[k, 2 * n :] = step._z
                if k:  # the observer starts at the first state with r = 0
                    R[k] = observer.update(q, dq)
                g = model.gravity(q) if arm.adds_gravity else 0.0
                if k >= n_law:  # the law's time is over: from here only the ramp moves the torque,
                    ramping = True  # so no period steps twice (the law's, then the ramp's)
                if stop.requested and not ramping:
                    status, why = "interrupted", f"{stop.requested} received: the torque ramped to zero"
                    ramping = True
                if not ramping:
                    try:
                        fault = _watch(q, dq, lo, hi, dq_lim, arm, position_margin, velocity_fraction)
                        if fault is None:
                            j = observer.detected()
                            if j is not None:
                                fault = ("collision", f"the external torque on joint {j + 1} reached "
                                         f"{R[k, j]:.3g} N m (threshold {observer.threshold[j]:g})")  # fmt: skip
                        if fault is None:
                            u = law_torque(step, model, t, q, dq)
                            fault = _step_fault(step, label)
                        if fault is None:
                            refused = safety.law(u - g)
                            if refused is not None:
                                fault = ("fault", f"the torque to send is not finite ({refused}); the "
                                         "last good torque was held, then ramped to zero")  # fmt: skip
                        if fault is not None:
                            status, why = fault
                            ramping = True
                    except Exception as exc:  # noqa: BLE001 - never an exception out of the loop
                        status, why = "fault", f"{type(exc).__name__}: {exc}"
                        ramping = True
                done = False
                if ramping:  # to zero beyond gravity: 0 where the arm adds it, g(q) where not
                    done = safety.ramp(holding_torque(arm, model, q))
                sent = safety.sent
                U[k] = sent + g  # what the arm applies in all
                SENT[k] = sent
                observer.applied(q, dq, U[k])
                if hook is not None:
                    try:
                        hook(k, t, q, dq)
                    except Exception as exc:  # noqa: BLE001
                        if not ramping:
                            status, why, ramping = "fault", f"hook: {type(exc).__name__}: {exc}", True
                COMPUTE[k] = time.perf_counter() - arrived
                k += 1
                state = arm.send(sent, finished=done)
                if done or state is None:
                    break
                if progress is not None and k % 250 == 0:
                    progress(min(k / n_law, 1.0))
    finally:
        try:
            arm.close()
        finally:
            if was_enabled:
                gc.enable()
    res = _result(arm, controller, step.reference, model, k, T, Y, U, SENT, MEAS, R, CYCLE, COMPUTE,
                  status, why, missed, h, duration, blend, name)  # fmt: skip
    if status == "interrupted":
        res.info["signal"] = stop.requested
    return res


def _step_fault(step: StepController, label: str):
    """("fault", why) where the step API's watchdog tripped on this step, else None."""
    if step.last_fault is None:
        return None
    t_fault, name = step.last_fault
    if name == "law_nonfinite":
        return "fault", (f"the law \"{label}\" returned a non-finite u or dz at t = {t_fault:.4g} s; the "
                         "last good torque was held, then ramped to zero")  # fmt: skip
    return "fault", f"the step API's watchdog: {name} input at t = {t_fault:.4g} s"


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


def _watch(q, dq, lo, hi, dq_lim, arm, margin, fraction):
    """("limit", why) for the first joint past its watched limits, else None."""
    bad = np.flatnonzero((q < lo) | (q > hi))
    if bad.size:
        j = int(bad[0])
        side, lim = ("lower", arm.q_min[j]) if q[j] < lo[j] else ("upper", arm.q_max[j])
        return "limit", (f"joint {j + 1} at {q[j]:.4f} rad came within {margin:g} rad of its "
                         f"{side} limit {lim:.4f} rad")  # fmt: skip
    bad = np.flatnonzero(np.abs(dq) > dq_lim)
    if bad.size:
        j = int(bad[0])
        return "limit", (f"joint {j + 1} at {dq[j]:.4f} rad/s passed {fraction:g} of its velocity "
                         f"limit {arm.dq_max[j]:g} rad/s")  # fmt: skip
    return None


def _result(arm, controller, ref, model, count, T, Y, U, SENT, MEAS, R, CYCLE, COMPUTE,
            status, why, missed, h, duration, blend, name):  # fmt: skip
    from ..simulate import record

    stats = deadline_statistics(CYCLE[:count], missed, h, T[:count])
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
    extra = {"tau_sent": SENT[:count].copy(), "tau_measured": MEAS[:count].copy(),
             "tau_ext_hat": R[:count].copy(), "cycle_time": CYCLE[:count].copy(),
             "compute_time": COMPUTE[:count].copy()}  # fmt: skip
    if count == 0:
        raise InputError(f"backend: {arm.name} gave no state ({why or 'nothing recorded'})")
    res = record(model, controller, ref, T[:count].copy(), Y[:count].copy(), status, info, name,
                 1e6, U_applied=U[:count].copy(), extra=extra)  # fmt: skip
    res.message = (f"completed {duration:g} s on {arm.name}" if status == "ok"
                   else f"{STATUSES[status]} at t = {T[count - 1]:.4g} s: {why}; the "
                   f"{count} cycles before are kept")  # fmt: skip
    res.metrics["deadline"] = stats
    for key in ("median_ms", "p99_ms", "worst_gap_ms", "missed", "late", "unreported"):
        if key in stats:
            res.metrics[f"cycle_{key}" if key.endswith("ms") else f"{key}_cycles"] = stats[key]
    return res
