"""The loop on an arm as one compiled cycle (issue 47): the same torques and the same
observer as the Python pieces it replaces, a quiet process, and a calibration that
says when a machine cannot keep a simulated arm's period. Its speed is in
benchmarks/loop_cost.py: no test here asserts a time."""

import gc
import sys
import threading

import numpy as np
import pytest

from manipctl.hardware import MomentumObserver, SimulatedArm, run_on_arm
from manipctl.hardware import cycle as cm
from manipctl.hardware.loop import stepper
from manipctl.hardware.quiet import SWITCH_INTERVAL_S, quiet_loop
from manipctl.hardware.safety import SafetyLayer
from manipctl.robots.urdf import UrdfRobot
from manipctl.scenarios import load_scenario

Q_SIM = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])


@pytest.fixture(scope="module")
def fr3():
    return UrdfRobot.from_example("fr3")


@pytest.mark.parametrize("adds_gravity", [True, False])
def test_the_compiled_cycle_sends_what_the_python_pieces_would(fr3, adds_gravity):
    """Replayed on the recorded states: the law through its own StepController, then
    SafetyLayer (saturation, rate limit, the ramp) and MomentumObserver (Python,
    the Christoffel C): the same torque sent to the last bit, the same r to 1e-7 N m
    (the cycle takes dM/dt dq by a central difference)."""
    sc = load_scenario("fr3-slotine-li")
    arm = SimulatedArm(fr3, q0=Q_SIM + 0.05, pace=False, adds_gravity=adds_gravity)
    ctrl = sc.controller()
    res = run_on_arm(arm, ctrl, sc.reference, duration=0.4, model=fr3, collision_threshold=1e3)
    assert res.status == "ok"
    ref_arm = SimulatedArm(fr3, q0=Q_SIM + 0.05, pace=False, adds_gravity=adds_gravity)
    step = stepper(ref_arm, sc.controller(), sc.reference, res.q[0], 1.0)
    step.reset(res.q[0], res.dq[0])
    hold0 = np.zeros(7) if adds_gravity else np.clip(fr3.gravity(res.q[0]), -arm.tau_max, arm.tau_max)
    safety = SafetyLayer(arm, hold0)
    obs = MomentumObserver(fr3, 100.0, 1e-3)
    obs.reset(res.q[0], res.dq[0])
    n_law = int(round(0.4 / 1e-3))
    sent, r = [], []
    for k in range(len(res.t)):
        q, dq = res.q[k], res.dq[k]
        r.append(obs.update(q, dq).copy() if k else np.zeros(7))
        g = fr3.gravity(q) if adds_gravity else 0.0
        if k < n_law:
            assert safety.law(step.step(res.t[k], q, dq) - g) is None
        else:
            hold = np.zeros(7) if adds_gravity else np.clip(fr3.gravity(q), -arm.tau_max, arm.tau_max)
            safety.ramp(hold)
        sent.append(safety.sent.copy())
        obs.applied(q, dq, safety.sent + g)
    assert len(res.t) >= n_law + 1  # the ramp is in the record
    np.testing.assert_array_equal(res.extra["tau_sent"], np.array(sent))
    np.testing.assert_allclose(res.extra["tau_ext_hat"], np.array(r), rtol=0, atol=1e-7)
    assert np.abs(res.extra["tau_ext_hat"]).max() > 1e-3  # r is not trivially zero


def test_the_cycle_refuses_a_state_of_the_wrong_size_and_ramps(fr3):
    class Short(SimulatedArm):
        def _state(self, missed=0, error=None):
            s = super()._state(missed, error)
            if self._k == 3:
                s.q = s.q[:5]
            return s

    res = run_on_arm(Short(fr3, q0=Q_SIM, pace=False, adds_gravity=True), load_scenario("fr3-pd-gravity").controller(),
                     load_scenario("fr3-pd-gravity").reference, duration=0.2)  # fmt: skip
    assert res.status == "fault"
    assert "expected q, dq and tau of 7 joints" in res.info["stop_reason"]
    sent = res.extra["tau_sent"]
    assert np.all(np.isfinite(sent)) and np.all(np.abs(np.diff(sent, axis=0)) <= 1.0 + 1e-12)
    assert np.allclose(sent[-1], 0.0)  # ramped to zero beyond gravity


def test_the_cycle_kernel_cannot_allocate():
    """The cycle is compiled without numba's reference counting: the compiler refuses
    any allocation in it (and in the step body it inlines)."""
    assert cm.cycle_kernel.targetoptions.get("_nrt") is False
    assert cm.cycle_kernel.declared_signature is cm.CYCLE_SIG


def test_quiet_loop_freezes_the_collector_and_gives_everything_back():
    calls, threads = [], []
    interval = sys.getswitchinterval()
    with quiet_loop(True, lambda f: (calls.append(f), threads.append(threading.current_thread())),
                    lambda: 0.5) as quiet:  # fmt: skip
        assert not gc.isenabled()
        assert gc.get_freeze_count() > 0
        assert sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL_S)
        import time

        time.sleep(0.6)  # two progress reports
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert sys.getswitchinterval() == interval
    assert quiet.report["gc"] == "frozen"
    assert "scheduler" in quiet.report and "cpu" in quiet.report and "idle" in quiet.report
    import os

    if os.path.exists("/dev/cpu_dma_latency") and os.access("/dev/cpu_dma_latency", os.W_OK):
        assert quiet.report["idle"].startswith("deep idle states off")
    with quiet_loop(True, hold_idle=False) as q2:
        pass
    assert q2.report["idle"].startswith("deep idle states left")
    assert len(calls) >= 2 and all(f == 0.5 for f in calls)
    assert any(t is not threading.main_thread() for t in threads)  # reported from a thread of its own
    if hasattr(os, "sched_getscheduler"):
        assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the priority given back


def test_a_machine_that_cannot_keep_the_period_is_told_at_the_start(fr3):
    """At 50 kHz (a 20 us period) no 2-core machine steps MuJoCo and the cycle in
    time: the calibration says so before the loop starts, with its numbers."""
    told = []
    sc = load_scenario("fr3-pd-gravity")
    arm = SimulatedArm(fr3, q0=Q_SIM, rate_hz=50_000.0, adds_gravity=True, max_missed=10**9, dtau_max=1e6)
    res = run_on_arm(arm, sc.controller(), sc.reference, duration=0.01, notice=told.append, blend=0.0)
    cal = res.info["calibration"]
    assert cal["period_ms"] == pytest.approx(0.02)
    assert cal["p99_ms"] > 0.8 * cal["period_ms"]
    assert len(told) == 1 and "expect missed cycles" in told[0] and "MuJoCo's step" in told[0]
    quiet = SimulatedArm(fr3, q0=Q_SIM, pace=False, adds_gravity=True)
    res = run_on_arm(quiet, sc.controller(), sc.reference, duration=0.01, notice=told.append)
    assert "calibration" not in res.info and len(told) == 1  # off the wall clock: nothing to keep
