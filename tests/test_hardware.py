"""The hardware path (issue 27): a law on a torque-controlled arm at 1 kHz.

The franka-sim tests drive a real libfranka client (pylibfranka, the hardware extra)
against franka-sim, which this module installs into a virtual environment of its own
under build/ (it pins numpy 1.26), with the FR3 model made locally, and starts on a
loopback address (127.0.0.5; port 1337 is libfranka's) and stops by its PID. Every
loop is bounded: a run lasts its duration, the server its lifetime (300 s).
"""

import json
from pathlib import Path

import numpy as np
import pytest

import manipctl as mc
from manipctl.cli import main
from manipctl.hardware import ArmState, FrankaArm, MomentumObserver, SimulatedArm, run_on_arm
from manipctl.hardware import franka_sim as fs
from manipctl.hardware.loop import deadline_statistics
from manipctl.references import Reference
from manipctl.robots.urdf import UrdfRobot
from manipctl.scenarios import load_scenario
from manipctl.simulate.results import SimResult

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.5"
#: franka-sim's start pose (its ARM_INITIAL_Q)
Q_SIM = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])


@pytest.fixture(scope="module")
def fr3():
    return UrdfRobot.from_example("fr3")


@pytest.fixture(scope="module")
def franka_sim(tmp_path_factory):
    """franka-sim serving the FR3 on HOST: installed (once) into build/franka-sim-venv,
    its model written here, started, and stopped by its PID at the end."""
    py = fs.ensure_venv(ROOT / "build" / "franka-sim-venv")
    d = tmp_path_factory.mktemp("franka-sim")
    mjcf = fs.write_fr3_mjcf(py, d / "fr3.xml")
    proc = fs.start_server(py, mjcf, host=HOST, comm_check=True, lifetime=300, log=d / "server.log")
    try:
        yield HOST
    finally:
        assert fs.stop_server(proc) is not None
        assert proc.poll() is not None  # the process is gone


def _rms_last(res, seconds):
    sel = res.t >= res.t[-1] - seconds - 1e-9
    return float(np.sqrt(np.mean(np.sum(res.error[sel] ** 2, axis=1))))


@pytest.mark.realtime
def test_hw_run_on_franka_sim_completes_and_tracks_like_the_simulation(franka_sim, tmp_path, capsys):
    out = tmp_path / "out"
    for name in ("fr3-pd-gravity", "fr3-slotine-li"):
        assert main(["hw", "run", name, "--host", franka_sim, "--out", str(out)]) == 0
        folder = out / f"{name}@hw-franka"
        hw = SimResult.load(folder)
        assert hw.status == "ok" and hw.info["backend"] == "franka" and hw.info["adds_gravity"]
        assert hw.t[-1] >= 5.0 - 1e-9 and np.all(np.diff(hw.t) > 0)
        # the sent torque is the law's minus the model's gravity, within the limits
        sent = hw.extra["tau_sent"]
        assert np.all(np.abs(sent) <= np.asarray(hw.info["tau_max"]) + 1e-12)
        assert np.abs(np.diff(sent, axis=0)).max() <= 1.0 + 1e-9  # 1000 N m/s at 1 kHz
        # the deadline statistics in the metrics and the report
        d = json.loads((folder / "metrics.json").read_text())["deadline"]
        # (no time is asserted: the numbers depend on the machine's load; they are in the note)
        c = hw.extra["cycle_time"][1:] * 1e3
        assert d["cycles"] == len(hw.t) and d["median_ms"] == pytest.approx(np.median(c))
        assert d["worst_gap_ms"] == pytest.approx(c.max())
        assert d["worst_gap_ms"] >= d["p99_ms"] >= d["median_ms"] > 0
        assert d["late"] == np.count_nonzero(c > 1.5) and d["missed"] >= 0
        assert sum(d["histogram"]["counts"]) == len(hw.t) - 1
        report = (folder / "report.md").read_text()
        assert "worst gap" in report and f"| {d['cycles']} |" in report
        # the arm's clock against the wall clock, and the periods it did not report, said
        assert d["wall_clock_s"] >= d["arm_clock_s"] - 0.01 and d["unreported"] >= 0
        assert (f"{d['unreported']} periods passed that no state reported" in report) == (d["unreported"] > 0)
    # Slotine-Li's tracking error over the last 2 s is within 3x of simulate's on the FR3
    sim = mc.run_scenario("fr3-slotine-li")
    hw = SimResult.load(out / "fr3-slotine-li@hw-franka")
    assert sim.status == "ok"
    ratio = _rms_last(hw, 2.0) / _rms_last(sim, 2.0)
    assert 1 / 3 <= ratio <= 3, ratio
    # the PD set point ends at it, to within the dry friction's hold (Fc / Kp <= 4 mrad);
    # its last 2 s are the creep against that friction, so they are set by the friction's
    # model: within 3x of simulate's on the FR3 with MuJoCo's soft dry friction (the model
    # franka-sim runs; the same URDF, friction levels and rotor inertias), where the smooth
    # Fc tanh(dq / v_s) of the kernel plant creeps to the set point 100x sooner
    pd = SimResult.load(out / "fr3-pd-gravity@hw-franka")
    assert np.abs(pd.error[-1]).max() < 0.2 / 50
    pd_sim = mc.run_scenario("fr3-pd-gravity", plant="mujoco")
    assert pd_sim.status == "ok"
    ratio = _rms_last(pd, 2.0) / _rms_last(pd_sim, 2.0)
    assert 1 / 3 <= ratio <= 3, ratio
    assert _rms_last(mc.run_scenario("fr3-pd-gravity"), 2.0) < _rms_last(pd_sim, 2.0) / 30
    # identify runs on a hardware run as on a simulated one
    assert main(["identify", str(out / "fr3-slotine-li@hw-franka"), "--robot", "fr3",
                 "--out", str(tmp_path / "id")]) == 0  # fmt: skip
    assert (tmp_path / "id" / "identified.json").is_file()
    capsys.readouterr()


@pytest.mark.realtime
def test_a_stalled_loop_ends_in_the_reflex_and_keeps_every_cycle(franka_sim, fr3):
    ctl = mc.PDGravity(fr3, Kp=[600, 600, 600, 600, 250, 150, 50], Kv=[50, 50, 50, 50, 30, 25, 15])
    ref = Reference.setpoint(Q_SIM + 0.05)

    def stall(k, t, q, dq):
        if k == 400:
            import time

            time.sleep(0.05)  # 50 ms inside the callback: the FCI's communication check trips

    res = run_on_arm(FrankaArm(franka_sim, fr3), ctl, ref, duration=3.0, hook=stall)
    assert res.status == "reflex"
    assert "communication_constraints_violation" in res.message
    assert len(res.t) >= 401 and np.all(np.isfinite(res.q))  # every cycle before the stop
    assert res.t[-1] < 1.0
    assert np.abs(np.diff(res.extra["tau_sent"], axis=0)).max() <= 1.0 + 1e-9
    # the arm recovers for the next run: a fresh connection reads it
    assert np.all(np.isfinite(FrankaArm(franka_sim, fr3).read().q))


def test_torque_is_saturated_and_rate_limited_and_a_joint_limit_stops_the_loop(fr3):
    # Kp 5000 towards a far set point asks for far more than the 87 / 12 N m limits
    ctl = mc.PDGravity(fr3, Kp=5000.0, Kv=50.0)
    target = Q_SIM + np.array([0.3, 0.3, -0.3, 0.3, 0.3, 0.3, 0.3])
    arm = SimulatedArm(fr3, q0=Q_SIM, pace=False)
    res = run_on_arm(arm, ctl, Reference.setpoint(target), duration=0.3, blend=0)
    sent = res.extra["tau_sent"]
    lim = fr3.effort_limits()
    assert np.all(np.abs(sent) <= lim + 1e-12)
    assert np.any(np.isclose(np.abs(sent), lim).any(axis=0))  # it did saturate
    steps = np.abs(np.diff(sent, axis=0))
    assert steps.max() <= 1.0 + 1e-12 and np.isclose(steps.max(), 1.0)  # and rate-limit
    # joint 4's upper limit is -0.1458 rad: a set point beyond it stops the loop there
    ctl = mc.PDGravity(fr3, Kp=100.0, Kv=20.0)
    beyond = Q_SIM.copy()
    beyond[3] = 0.2
    res = run_on_arm(SimulatedArm(fr3, q0=Q_SIM, pace=False), ctl, Reference.setpoint(beyond),
                     duration=6.0, blend=4.0)  # fmt: skip
    assert res.status == "limit" and "joint 4" in res.message and "upper limit" in res.message
    assert res.q[:, 3].max() < fr3.joint_limits()[1][3]
    assert res.t[-1] < 6.0 and np.abs(np.diff(res.extra["tau_sent"], axis=0)).max() <= 1.0 + 1e-12
    # the ramp ends at the holding torque (zero beyond gravity)
    assert np.allclose(res.extra["tau_sent"][-1], fr3.gravity(res.q[-1]), atol=1.0)


class _ScriptedArm:
    """An arm whose joint 1 is reported moving so that a PD's torque on it falls by
    0.9 N m a period towards zero (the holding torque of an arm that adds gravity):
    the law's last step and the ramp's first then point the same way."""

    name, rate_hz, adds_gravity, dtau_max, pace, simulated = "scripted", 1000.0, True, 1000.0, False, False

    def __init__(self, robot, q0):
        self.n, self.q0, self.k = robot.n, np.asarray(q0, float), 0
        self.tau_max, self.q_min, self.q_max, self.dq_max = (
            np.full(self.n, 87.0), self.q0 - 1.0, self.q0 + 1.0, np.full(self.n, 10.0))

    def _state(self):
        q = self.q0.copy()
        q[0] -= max(0.3 - 0.009 * self.k, 0.0)  # e = 0.3 - 0.009 k rad: Kp e falls 0.9 N m
        return ArmState(self.k * 1e-3, q, np.zeros(self.n), np.zeros(self.n))

    read = start = _state

    def send(self, tau, finished=False):
        self.k += 1
        return None if finished else self._state()

    def close(self):
        pass


def test_the_end_of_the_law_never_steps_the_torque_twice(fr3):
    # the sent torque climbs at the rate limit to meet the law's, which falls 0.9 N m a
    # period from 30 N m; the law is cut at 20 ms and the ramp to zero goes on at the
    # rate limit, never 0.9 + 1 in the period between
    ctl = mc.PDGravity(fr3, Kp=100.0, Kv=1.0)  # dq is reported 0
    res = run_on_arm(_ScriptedArm(fr3, Q_SIM), ctl, Reference.setpoint(Q_SIM), duration=0.02,
                     blend=0)  # fmt: skip
    sent = res.extra["tau_sent"][:, 0]
    assert res.status == "ok" and sent[0] == pytest.approx(1.0)  # from 0 at the rate limit
    steps = np.abs(np.diff(sent))
    assert np.isclose(steps, 0.9).sum() >= 3  # it followed the falling law
    assert steps.max() <= 1.0 + 1e-12 and sent[-1] == 0.0 and len(sent) > 25


def _pulse_run(panda, size):
    q0 = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    ctl = mc.PDGravity(panda, Kp=100.0, Kv=[20, 20, 20, 20, 5, 5, 2])

    def pulse(t):
        return np.array([0, size if 1.0 <= t < 1.2 else 0.0, 0, 0, 0, 0, 0])

    arm = SimulatedArm(panda, q0=q0, pace=False, disturbance=pulse)
    return run_on_arm(arm, ctl, Reference.setpoint(q0), duration=2.0, blend=0)


def test_the_momentum_observer_estimates_and_detects_a_pulse(panda):
    res = _pulse_run(panda, 5.0)
    r, t = res.extra["tau_ext_hat"], res.t
    assert res.status == "ok"
    late = (t >= 1.1) & (t < 1.2)  # after 10 time constants of K_O = 100 1/s
    assert np.abs(r[late, 1] - 5.0).max() < 0.1 * 5.0
    detected = t[np.abs(r[:, 1]) > 1.0]
    assert detected.size and 1.0 <= detected[0] <= 1.010
    quiet = (t < 1.0) | (t > 1.3)
    assert np.abs(r[quiet]).max() < 0.5
    assert np.abs(np.delete(r[late], 1, axis=1)).max() < 0.5  # on the other joints too
    # with no pulse the estimate stays below 0.5 N m
    assert np.abs(_pulse_run(panda, 0.0).extra["tau_ext_hat"]).max() < 0.5
    # and a collision threshold stops the loop within 10 ms, naming the joint
    q0 = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    arm = SimulatedArm(panda, q0=q0, pace=False,
                       disturbance=lambda t: np.array([0, 5.0 if t >= 1.0 else 0, 0, 0, 0, 0, 0]))  # fmt: skip
    res = run_on_arm(arm, mc.PDGravity(panda, Kp=100.0, Kv=[20, 20, 20, 20, 5, 5, 2]),
                     Reference.setpoint(q0), duration=2.0, blend=0, collision_threshold=2.0)  # fmt: skip
    assert res.status == "collision" and "joint 2" in res.message
    stop = float(res.t[np.flatnonzero(np.abs(res.extra["tau_ext_hat"][:, 1]) > 2.0)[0]])
    assert 1.0 <= stop <= 1.010


def test_observer_first_order_response(panda):
    """dr/dt = K_O (tau_ext - r): at rest under a constant tau_ext, r = tau_ext (1 -
    exp(-K_O t)) to the discretization's accuracy."""
    res = _pulse_run(panda, 5.0)
    r, t = res.extra["tau_ext_hat"][:, 1], res.t
    sel = (t > 1.0) & (t < 1.05)
    expected = 5.0 * (1 - np.exp(-100.0 * (t[sel] - 1.0)))
    assert np.abs(r[sel] - expected).max() < 0.1 * 5.0
    with pytest.raises(mc.InputError, match="observer.gain"):
        MomentumObserver(panda, gain=-1.0)


def test_blended_reference_starts_at_the_pose_at_rest_and_joins():
    r0 = Reference([0.0, 1.0], terms=[([0.2, 0.2], [1.0, 2.0], [0.0, 0.0])])
    r = r0.blended([0.5, 0.5], 1.0)
    assert np.allclose(r(0.0)[:4], [0.5, 0.5, 0.0, 0.0])
    for t in (1.0, 1.5, 3.0):
        assert np.array_equal(r(t), r0(t))
    h = 1e-6
    for t in (0.2, 0.7):  # velocity and acceleration are the derivatives
        assert np.allclose((r(t + h) - r(t - h))[:4] / (2 * h), r(t)[2:], atol=1e-7)
    assert np.allclose(r(1.0 - 1e-9), r0(1.0), atol=1e-6)  # joins continuously
    with pytest.raises(mc.InputError, match="blend"):
        r0.blended([0, 0], 0.0)


def test_hw_run_bad_input_and_dry_run(capsys, tmp_path):
    assert main(["hw", "run", "fr3-pd-gravity", "--out", str(tmp_path)]) == 2
    assert "--host" in capsys.readouterr().err
    assert main(["hw", "run", "pd-gravity", "--backend", "mujoco", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "URDF arm" in err and len(err.strip().splitlines()) == 1
    assert main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--blend", "-1"]) == 2
    assert "--blend" in capsys.readouterr().err
    with pytest.raises(mc.InputError, match="loopback"):
        fs.start_server("python", "x.xml", host="0.0.0.0")
    assert main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "cycle 4" in out and "nothing was sent" in out and not (tmp_path / "fr3-pd-gravity@hw-mujoco").exists()


def test_hw_run_on_the_mujoco_backend(tmp_path, capsys, fr3):
    assert main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--duration", "1", "--no-pace",
                 "--out", str(tmp_path)]) == 0  # fmt: skip
    res = SimResult.load(tmp_path / "fr3-pd-gravity@hw-mujoco")
    d = res.metrics["deadline"]
    assert res.status == "ok" and d["cycles"] == len(res.t) >= 1001 and d["missed"] == 0
    assert not res.info["adds_gravity"]
    capsys.readouterr()
    # paced to the wall clock (lost cycles tolerated here: a loaded test machine loses some)
    ctl = mc.PDGravity(fr3, Kp=100.0, Kv=20.0)
    arm = SimulatedArm(fr3, q0=Q_SIM, pace=True, max_missed=10**6)
    res = run_on_arm(arm, ctl, Reference.setpoint(Q_SIM), duration=0.5)
    lost = res.metrics["deadline"]["missed"]
    assert res.status == "ok" and res.t[-1] >= 0.5 and len(res.t) + lost >= 501
    # what the process got and what the calibration found are said (issue 47)
    assert res.info["realtime"]["gc"] == "frozen" and "scheduler" in res.info["realtime"]
    cal = res.info["calibration"]
    assert 0 < cal["cycle_median_ms"] <= cal["cycle_p99_ms"] and 0 < cal["physics_median_ms"]
    assert main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--duration", "0.3", "--out",
                 str(tmp_path / "paced")]) == 0  # fmt: skip
    text = (tmp_path / "paced" / "fr3-pd-gravity@hw-mujoco" / "report.md").read_text()
    assert "- the loop's process: " in text and "garbage collector frozen" in text
    assert "- calibration before the start: MuJoCo's step" in text


def test_a_disturbance_scenario_puts_the_observer_in_the_claims(run_changed):
    res = mc.run_scenario("panda-collision-pulse")
    rec = res.metrics["claims"] if "claims" in res.metrics else None
    assert res.status == "ok" and "tau_ext" in res.extra and "tau_ext_hat" in res.extra
    assert np.abs(res.extra["tau_ext"][:, 1]).max() == 5.0
    records = rec or {k: v for k, v in res.metrics.items() if isinstance(v, dict) and v.get("kind")}
    obs = [v for v in records.values() if v.get("kind") == "external_torque_estimated"]
    assert obs and obs[0]["passed"] and obs[0]["value"] < 0.1 and obs[0]["detection_s"] <= 0.01
    # a pulse on a joint the arm does not have is one line naming the field
    code, err = run_changed("panda-collision-pulse", "joint = 2", "joint = 9")
    assert code == 2 and "plant.disturbance[0].joint: expected 1 .. 7, got 9" in err
    assert len(err.strip().splitlines()) == 1


def test_a_disturbance_scenario_refuses_another_plant(capsys):
    assert main(["run", "panda-collision-pulse", "--plant", "mujoco", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "plant: --plant mujoco applies no disturbance" in err and len(err.strip().splitlines()) == 1


# --- hardening, round three (issue 40): the safety layer owns the torque -------------


def _nan_law(robot, after: float, Kp=300.0, Kv=30.0):
    """A PD + gravity plugin law in Python that returns NaN on joint 3 after ``after`` s."""

    def stiff_nan(t, q, dq, ref, model, z):
        u = model.gravity(q) + Kp * (ref[0] - q) - Kv * dq
        if t > after:
            u[2] = np.nan
        return u, np.zeros(0)

    return mc.PythonController(stiff_nan, robot)


def _check_ramp(res, hold_last, dtau=1.0):
    """tau_sent finite everywhere, within the rate limit every period, ending at the
    holding torque."""
    sent = res.extra["tau_sent"]
    assert np.all(np.isfinite(sent))
    assert np.abs(np.diff(sent, axis=0)).max() <= dtau + 1e-9
    assert np.allclose(sent[-1], hold_last, atol=1e-12)


def _nan_run(arm, robot, target):
    res = run_on_arm(arm, _nan_law(robot, 0.3), Reference.setpoint(target), duration=1.0, blend=0)
    assert res.status == "fault" and 'the law "stiff_nan" returned a non-finite u' in res.message
    sent, t = res.extra["tau_sent"], res.t
    k = int(np.flatnonzero(t > 0.3)[0])  # the first period of the NaN
    # the ramp starts from the last good torque
    assert np.abs(sent[k] - sent[k - 1]).max() <= 1.0 + 1e-12
    assert np.abs(sent[k - 1]).max() > 2.0  # a torque worth ramping: the law was working
    assert len(t) > k + 2  # the ramp took several periods at 1000 N m/s
    return res


def test_a_law_returning_nan_is_never_sent_on_mujoco(fr3):
    # the arm adds its gravity (as a Franka): the ramp goes to zero
    arm = SimulatedArm(fr3, q0=Q_SIM, pace=False, adds_gravity=True)
    res = _nan_run(arm, fr3, Q_SIM + 0.05)
    _check_ramp(res, np.zeros(7))
    k = int(np.flatnonzero(res.t > 0.3)[0])
    prev = res.extra["tau_sent"][k - 1]  # the last good torque, the ramp's first step from it
    assert np.array_equal(res.extra["tau_sent"][k], np.clip(0.0, prev - 1.0, prev + 1.0))
    # an arm without gravity: the ramp goes to g(q)
    res = _nan_run(SimulatedArm(fr3, q0=Q_SIM, pace=False), fr3, Q_SIM + 0.05)
    _check_ramp(res, np.clip(fr3.gravity(res.q[-1]), -fr3.effort_limits(), fr3.effort_limits()))


class _FailingArm(SimulatedArm):
    """MuJoCo's arm whose own send raises after ``after`` periods (a user's Arm, a driver bug)."""

    def __init__(self, *args, after: int, **kw):
        super().__init__(*args, **kw)
        self.after, self.sent = after, 0

    def send(self, tau, finished: bool = False):
        self.sent += 1
        if self.sent > self.after:
            raise RuntimeError("driver lost the link")
        return super().send(tau, finished)


def test_an_exception_in_the_arms_send_ends_as_a_reflex_with_the_run_kept(fr3, tmp_path):
    arm = _FailingArm(fr3, q0=Q_SIM, pace=False, adds_gravity=True, after=250)
    res = run_on_arm(arm, mc.PDGravity(fr3, Kp=50.0, Kv=10.0), Reference.setpoint(Q_SIM + 0.05),
                     duration=1.0, blend=0)  # fmt: skip
    assert res.status == "reflex"
    assert "the arm's send raised RuntimeError: driver lost the link" in res.message
    assert len(res.t) == 251  # every period computed, the one whose send failed included
    assert np.all(np.isfinite(res.extra["tau_sent"]))
    res.save(tmp_path / "run")
    assert SimResult.load(tmp_path / "run").status == "reflex"


@pytest.mark.realtime
def test_a_law_returning_nan_is_never_sent_on_franka_sim(franka_sim, fr3):
    res = _nan_run(FrankaArm(franka_sim, fr3), fr3, Q_SIM + 0.05)
    _check_ramp(res, np.zeros(7))


def _kill_at(ks, sig):
    """A hook that sends ``sig`` to this process at the periods in ``ks``."""
    import os

    def hook(k, t, q, dq):
        if k in ks:
            os.kill(os.getpid(), sig)

    return hook


def _signal_run(arm, robot, sig):
    ctl = mc.PDGravity(robot, Kp=300.0, Kv=30.0)
    # a step of the set point, the signal during its transient (a torque worth ramping);
    # a second signal 5 periods into the ramp changes nothing
    ref = Reference.setpoint(Q_SIM + 0.2)
    res = run_on_arm(arm, ctl, ref, duration=2.0, blend=0, hook=_kill_at({50, 55}, sig))
    assert res.status == "interrupted" and res.info["signal"] == sig.name, res.message
    assert f"{sig.name} received" in res.message
    assert 50 < len(res.t) < 300 and np.all(np.isfinite(res.q))
    sent = res.extra["tau_sent"]
    assert np.abs(sent[50]).max() > 10.0  # it had something to ramp
    assert (np.abs(np.diff(sent[50:], axis=0)).max(axis=1) > 0.99).sum() >= 10  # at the rate limit
    return res


@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_a_signal_ramps_the_torque_and_keeps_the_run_on_mujoco(fr3, name):
    import signal

    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    arm = SimulatedArm(fr3, q0=Q_SIM, pace=False, adds_gravity=True)
    res = _signal_run(arm, fr3, signal.Signals[name])
    _check_ramp(res, np.zeros(7))
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


@pytest.mark.realtime
@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_a_signal_ramps_the_torque_and_keeps_the_run_on_franka_sim(franka_sim, fr3, name):
    import signal

    res = _signal_run(FrankaArm(franka_sim, fr3), fr3, signal.Signals[name])
    _check_ramp(res, np.zeros(7))


def test_hw_run_saves_an_interrupted_run_with_its_ramp(tmp_path, capsys, monkeypatch):
    import os
    import signal

    calls = {"n": 0}
    send = SimulatedArm.send

    def send_then_term(self, tau, finished=False):
        calls["n"] += 1
        if calls["n"] in (200, 203):  # Ctrl-C twice mid-run (the second inside the ramp)
            os.kill(os.getpid(), signal.SIGINT)
        return send(self, tau, finished)

    monkeypatch.setattr(SimulatedArm, "send", send_then_term)
    code = main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--no-pace", "--duration", "3",
                 "--out", str(tmp_path)])  # fmt: skip
    assert code == 130
    res = SimResult.load(tmp_path / "fr3-pd-gravity@hw-mujoco")
    assert res.status == "interrupted" and len(res.t) < 1000
    sent = res.extra["tau_sent"]
    assert np.all(np.isfinite(sent)) and np.abs(np.diff(sent, axis=0)).max() <= 1.0 + 1e-9
    assert "interrupted" in (tmp_path / "fr3-pd-gravity@hw-mujoco" / "report.md").read_text()
    capsys.readouterr()


def test_hw_run_after_warmup_compiles_nothing(tmp_path):
    """`make test` runs `manipctl warmup --all` first: a hw run then prints nothing on
    stderr (no compile notice), with a built-in law and with a plain-Python plugin
    law run for the second time."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "MANIPCTL_QUIET_COMPILE"}
    subprocess.run([sys.executable, "-m", "manipctl.cli", "warmup", "--all"], env=env, check=True,
                   capture_output=True)  # fmt: skip
    out = subprocess.run([sys.executable, "-m", "manipctl.cli", "hw", "run", "fr3-pd-gravity",
                          "--backend", "mujoco", "--no-pace", "--duration", "0.2", "--out",
                          str(tmp_path)], env=env, capture_output=True, text=True)  # fmt: skip
    assert out.returncode == 0 and out.stderr == "", out.stderr


def test_run_on_arm_checks_its_settings_in_one_line(fr3, capsys):
    ctl, ref = mc.PDGravity(fr3, Kp=100.0, Kv=20.0), Reference.setpoint(Q_SIM)
    arm = SimulatedArm(fr3, q0=Q_SIM, pace=False)
    for kw, field in [({"position_margin": -0.1}, "position_margin"),
                      ({"position_margin": 5.0}, "position_margin"),
                      ({"velocity_fraction": 2.0}, "velocity_fraction"),
                      ({"velocity_fraction": "x"}, "velocity_fraction"),
                      ({"collision_threshold": [1.0, 2.0]}, "collision_threshold"),
                      ({"duration": 1e9}, "duration")]:  # fmt: skip
        kw = {"duration": 1.0, **kw}
        with pytest.raises(mc.InputError, match=rf"^{field}: expected") as err:
            run_on_arm(arm, ctl, ref, blend=0, **kw)
        assert "\n" not in str(err.value)
    assert main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--duration", "1e9"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "duration:" in err and "GiB" in err


def test_hw_run_with_no_room_for_its_report_leaves_no_half_run(tmp_path, capsys, monkeypatch):
    import errno
    import pathlib

    write_text = pathlib.Path.write_text

    def full(self, text, *a, **kw):
        if self.name == "report.md":
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_text(self, text, *a, **kw)

    monkeypatch.setattr(pathlib.Path, "write_text", full)
    code = main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--no-pace", "--duration", "0.1",
                 "--out", str(tmp_path)])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "No space left" in err
    assert list(tmp_path.iterdir()) == []  # no run without its report, no temporary


# -- a stiff law it never saw (issue 40): computed torque, Kp 400 and Kv 40 ------------

KP_CT, KV_CT = 400.0, 40.0
#: two tones on every joint about franka-sim's start pose
TWO_TONES = Reference(Q_SIM, terms=[([0.2] * 7, [1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2], [0.0] * 7),
                                    ([0.05] * 7, [4.0, 4.4, 4.8, 5.2, 5.6, 6.0, 6.4], [0.0] * 7)])  # fmt: skip


def _computed_torque(robot):
    """u = M(q) (acc_d + Kv (vel_d - dq) + Kp (pos_d - q)) + bias(q, dq): every joint a
    20 rad/s critically damped loop, compiled by numba as a user's law would be."""

    def computed_torque(t, q, dq, ref, model, z):
        v = ref[2] + KV_CT * (ref[1] - dq) + KP_CT * (ref[0] - q)
        return model.inertia(q) @ v + model.bias(q, dq), np.zeros(0)

    return mc.PythonController(computed_torque, robot, compile=True)


class _UnreportedArm(SimulatedArm):
    """The MuJoCo backend with franka-sim's fault: before the state of period k the
    plant runs ``extra[k]`` periods on the held torque that its clock does not count."""

    def __init__(self, robot, extra, **kw):
        super().__init__(robot, **kw)
        self._extra, self._reported = list(extra), 0

    def _state(self, missed=0, error=None):
        s = super()._state(missed, error)
        s.t = self._reported * self.h
        return s

    def send(self, tau, finished=False):
        for _ in range(self._extra[self._reported] if self._reported < len(self._extra) else 0):
            self._step(self._tau)
        self._reported += 1
        return super().send(tau, finished)


def _unreported_periods(res):
    """Per period, the periods of wall time beyond the arm's clock that began in it and
    were never made up: the lag that persists to the end of the run. A lag that a
    later cycle recovers (a state read late, the next one read at once from the
    buffer) is the loop's jitter, not a lost period, and the run's metric, taken
    from the two clocks at the end, does not count it either."""
    h = 1.0 / res.info["rate_hz"]
    behind = np.cumsum(res.extra["cycle_time"][1:]) - (res.t[1:] - res.t[0])
    lag = np.maximum(np.floor(behind / h + 1e-9).astype(int), 0)
    lost = np.minimum.accumulate(lag[::-1])[::-1]  # the lag still there at every later cycle
    return np.concatenate([[0, 0], np.diff(lost)])


def test_a_stiff_law_on_the_mujoco_backend_is_simulate_mujoco(fr3):
    """The loop adds nothing of its own: on the MuJoCo backend the stiff law tracks as
    simulate against MuJoCo does (the same blended reference), within 2 %."""
    from manipctl.simulate.mujoco_plant import MujocoPlant, simulate_mujoco

    arm = run_on_arm(SimulatedArm(fr3, q0=Q_SIM, pace=False, adds_gravity=True), _computed_torque(fr3),
                     TWO_TONES, duration=5.0, blend=1.0)  # fmt: skip
    sim = simulate_mujoco(MujocoPlant.from_urdf_robot(fr3), _computed_torque(fr3), TWO_TONES.blended(Q_SIM, 1.0),
                          q0=Q_SIM, t_final=5.0, dt_out=1e-3)  # fmt: skip
    assert arm.status == "ok" and sim.status == "ok"
    assert _rms_last(arm, 2.0) == pytest.approx(_rms_last(sim, 2.0), rel=0.02)
    assert _rms_last(arm, 2.0) < 5e-3  # 20 rad/s of bandwidth on a 0.2 rad, 2.2 rad/s tone
    assert arm.metrics["deadline"]["unreported"] == 0  # the simulated arm's clock is its plant's


def test_the_deadlines_count_periods_the_arm_did_not_report():
    h = 1e-3
    cycle = np.full(101, h)
    cycle[[10, 20, 30]] = 2 * h  # three periods late
    honest = deadline_statistics(cycle, 3, h, np.concatenate([[0.0], np.cumsum(cycle[1:])]))
    assert honest["unreported"] == 0 and honest["wall_clock_s"] == pytest.approx(0.103)
    silent = deadline_statistics(cycle, 0, h, np.arange(101) * h)  # its clock counted 1 ms each
    assert silent["unreported"] == 3 and silent["arm_clock_s"] == pytest.approx(0.1)
    assert silent["late"] == 3


@pytest.mark.realtime
def test_a_stiff_law_on_franka_sim_is_mujoco_but_for_the_unreported_periods(franka_sim, fr3):
    """On franka-sim the stiff law tracks worse than simulate against MuJoCo whenever
    franka-sim falls behind the wall clock (on a 2-core machine, a few to 35 periods in
    5,000). Its error lies between two runs on the MuJoCo backend: one that loses no
    period (simulate's error), and one in which every period of lag passes on the held
    torque, unreported. The lag is both kinds in franka-sim: its state stream skips
    physics steps (unreported periods), and its physics drops a backlog it cannot make
    up (no period at all). Measured over 18 runs here: franka-sim / lossless
    1.01-1.08, franka-sim / every-lag-a-period 0.80-1.03."""
    hw = run_on_arm(FrankaArm(franka_sim, fr3), _computed_torque(fr3), TWO_TONES, duration=5.0, blend=1.0)
    assert hw.status == "ok"
    sent = hw.extra["tau_sent"]
    assert np.all(np.isfinite(sent)) and np.abs(np.diff(sent, axis=0)).max() <= 1.0 + 1e-9
    extra = _unreported_periods(hw)
    assert abs(int(extra.sum()) - hw.metrics["deadline"]["unreported"]) <= 1  # floor and round of one lag

    def replay(lost):
        arm = _UnreportedArm(fr3, lost, q0=Q_SIM, pace=False, adds_gravity=True)
        res = run_on_arm(arm, _computed_torque(fr3), TWO_TONES, duration=5.0, blend=1.0)
        assert res.status == "ok"
        return _rms_last(res, 2.0)

    lossless, lossy, seen = replay(np.zeros_like(extra)), replay(extra), _rms_last(hw, 2.0)
    assert 0.97 * lossless <= seen <= 1.15 * lossy, (lossless, seen, lossy, int(extra.sum()))
    # the loop's own compute is not what falls behind: under a tenth of the period at
    # the median (no time is asserted beyond that order; the note has the numbers)
    assert np.median(hw.extra["compute_time"]) < 1e-3


# -- the move to the start (issue 41) ----------------------------------------------------
Q_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: 1 rad away from the ready pose on every joint (0.7 on joint 2, whose range is smaller)
Q_FAR = Q_READY + np.array([1.0, 0.7, 1.0, 1.0, 1.0, 1.0, 1.0])


def test_the_move_is_ruckigs_trajectory_exactly(fr3):
    from ruckig import Trajectory

    from manipctl.hardware.move import _ruckig, plan_move

    move = plan_move(fr3, Q_FAR, Q_READY, torque_rate=1000.0)
    traj = _ruckig(Q_FAR, Q_READY, move.limits)
    assert isinstance(traj, Trajectory) and move.duration == pytest.approx(traj.duration, rel=1e-12)
    for t in np.linspace(-0.1, move.duration + 0.1, 97):
        p, v, a = (np.array(x) for x in traj.at_time(min(max(t, 0.0), traj.duration)))
        r = move(t)
        assert np.allclose(r[:7], p, atol=1e-12) and np.allclose(r[7:14], v, atol=1e-11)
        assert np.allclose(r[14:], a, atol=1e-9)
    assert np.allclose(move(move.duration + 1.0)[:7], Q_READY, atol=1e-12)
    # within the fractions of the robot's limits, the jerk also within the torque rate's
    from manipctl.hardware.move import FRACTION, joint_limits, torque_rate_jerk

    full = joint_limits(fr3)
    assert np.allclose(move.limits[:2], np.array(FRACTION[:2])[:, None] * full[:2])
    cap = torque_rate_jerk(fr3, (Q_FAR, Q_READY), 1000.0)
    assert np.all(move.limits[2] <= FRACTION[2] * full[2] + 1e-9) and np.all(move.limits[2] <= FRACTION[2] * cap + 1e-9)
    assert cap[1] < 0.2 * full[2, 1]  # joint 2 cannot follow Franka's documented jerk at 1000 N m/s
    # starting from a drift: the plan starts from the measured velocity
    drift = np.zeros(7)
    drift[1] = -0.3
    moving = plan_move(fr3, Q_FAR, Q_READY, velocity=drift)
    assert np.allclose(moving(0.0)[7:14], drift, atol=1e-12)


def test_the_move_to_the_start_from_1_rad_away_within_the_limits(fr3):
    from manipctl.hardware.move import move_to

    arm = SimulatedArm(fr3, q0=Q_FAR, pace=False)
    report, res = move_to(arm, Q_READY, fr3, realtime=False)
    assert report.ok and res.status == "ok"
    assert np.abs(res.q[-1] - Q_READY).max() < 0.01
    assert report.arrived_s <= 1.2 * report.optimal_s, (report.arrived_s, report.optimal_s)
    for ratios in (report.commanded, report.measured):  # the robot's velocity, acceleration, jerk
        assert max(ratios.values()) <= 1.0, ratios
    assert report.commanded["velocity"] == pytest.approx(0.9, abs=1e-9)  # the plan uses its margin
    # the commanded motion checked here again, from the recorded reference
    from manipctl.hardware.move import joint_limits, ratios

    full = joint_limits(fr3)
    again = ratios(res.t, res.pos_d, res.vel_d, full, w=1)
    assert again["velocity"] <= 0.9 + 1e-9 and again["acceleration"] <= 0.85 + 1e-6
    # bad input, one line each
    from manipctl.hardware.move import plan_move

    with pytest.raises(mc.InputError, match=r"goal: joint 4 at 0.1 rad is outside its limits"):
        plan_move(fr3, Q_READY, np.where(np.arange(7) == 3, 0.1, Q_READY))
    with pytest.raises(mc.InputError, match="fraction: expected a number in"):
        plan_move(fr3, Q_READY, Q_FAR, fraction=1.5)
    with pytest.raises(mc.InputError, match="start: expected 7 finite"):
        plan_move(fr3, Q_READY[:6], Q_FAR)
    with pytest.raises(mc.InputError, match="acceleration: expected the arm's acceleration limits"):
        plan_move(UrdfRobot.from_example("ur5"), np.zeros(6), np.full(6, 0.1))


def test_hw_run_moves_to_the_start_then_runs_a_pose_law(tmp_path, capsys):
    start = ",".join(f"{v:.4f}" for v in Q_FAR)
    assert main(["hw", "run", "fr3-osc-figure8-1khz", "--backend", "mujoco", "--no-pace", "--start", start,
                 "--duration", "3", "--out", str(tmp_path)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "move to q(0): arrived in" in out
    folder = tmp_path / "fr3-osc-figure8-1khz@hw-mujoco"
    res = SimResult.load(folder)
    move = res.info["move_to_start"]
    assert move["arrived_s"] <= 1.2 * move["optimal_s"] and max(move["measured_ratio"].values()) <= 1.0
    assert np.abs(res.q[0] - Q_READY).max() < 0.01  # the scenario starts at its q(0)
    assert "move to q(0)" in (folder / "report.md").read_text()
    moved = SimResult.load(folder / "move-to-start")  # the move's own run, kept beside
    assert moved.status == "ok" and np.abs(moved.q[0] - Q_FAR).max() < 1e-9
    # the pose law on the arm tracks as simulated against the same plant (MuJoCo)
    sim = mc.run_scenario("fr3-osc-figure8-1khz", plant="mujoco", t_final=3.0)
    for key in ("pose", "pose_error"):
        assert res.extra[key].shape == (res.t.size, 6)
    a, b = (r.metrics["rms_position_error_mm_last_5s"] for r in (res, sim))
    assert 1 / 3 <= a / b <= 3, (a, b)
    # bad --start, one line each
    for args, what in ((["--start", "1,2"], "--start: expected 7 finite"),
                       (["--start", "9,0,0,-1,0,1,0"], "--start: joint 1 at 9 rad is outside its limits"),
                       (["--start", "a,b"], "--start: expected 7 comma-separated numbers")):  # fmt: skip
        assert main(["hw", "run", "fr3-osc-figure8-1khz", "--backend", "mujoco", *args]) == 2
        err = capsys.readouterr().err.strip()
        assert what in err and "\n" not in err, err
    assert main(["hw", "run", "fr3-pd-gravity", "--host", "127.0.0.9", "--start", "0,0,0,-1,0,1,0"]) == 2
    assert "--start: only for --backend mujoco" in capsys.readouterr().err


def test_a_pose_out_of_reach_stops_hw_run_before_the_arm_moves(tmp_path, capsys, fr3):
    from manipctl.references import pose as pr

    ctl = mc.CartesianImpedance(fr3, K=[600, 600, 600, 50, 50, 50])
    ref = pr.PoseReference(pr.PoseSetpoint([1.5, 0.0, 0.5], np.eye(3)))
    arm = SimulatedArm(fr3, q0=Q_READY, pace=False)
    with pytest.raises(mc.InputError, match=r"reference: the position \[1.5, 0.0, 0.5\] m is out of reach"):
        run_on_arm(arm, ctl, ref, duration=1.0)
    assert np.allclose(arm.read().q, Q_READY)  # nothing was sent


@pytest.mark.realtime
def test_hw_run_of_a_pose_law_on_franka_sim_tracks_like_the_simulation(franka_sim, tmp_path, capsys):
    name = "fr3-osc-figure8-1khz"
    assert main(["hw", "run", name, "--host", franka_sim, "--out", str(tmp_path)]) == 0
    hw = SimResult.load(tmp_path / f"{name}@hw-franka")
    assert hw.status == "ok" and hw.t[-1] >= 8.0 - 1e-9
    move = hw.info["move_to_start"]  # from franka-sim's start pose (or the last test's end) to q(0)
    assert move["status"] == "ok" and move["arrived_s"] <= 1.2 * move["optimal_s"]
    assert max(move["commanded_ratio"].values()) <= 1.0 and move["measured_ratio"]["velocity"] <= 0.95
    assert np.abs(hw.q[0] - load_scenario(name).q0).max() < 0.01
    # the figure-8's RMS over the last 5 s within 3x of simulate's against the same plant model (MuJoCo)
    sim = mc.run_scenario(name, plant="mujoco")
    a, b = (r.metrics["rms_position_error_mm_last_5s"] for r in (hw, sim))
    c, d = (r.metrics["rms_orientation_error_deg_last_5s"] for r in (hw, sim))
    assert 1 / 3 <= a / b <= 3 and 1 / 3 <= c / d <= 3, (a, b, c, d)
    assert a < 1.0 and c < 0.5  # and the tracking claim's own bounds
    capsys.readouterr()


@pytest.mark.realtime
def test_hw_run_of_the_adaptive_pose_law_on_franka_sim(franka_sim, tmp_path, capsys):
    """The law that reads the tool's pose runs on franka-sim through the same cycle:
    the loop's model is the plant measured by its tool (UrdfRobot.pose_task)."""
    name = "fr3-adaptive-pose"
    assert main(["hw", "run", name, "--host", franka_sim, "--duration", "6", "--out", str(tmp_path)]) == 0
    hw = SimResult.load(tmp_path / f"{name}@hw-franka")
    assert hw.status == "ok" and hw.t[-1] >= 6.0 - 1e-9
    assert hw.x.shape == (hw.t.size, 12) and hw.extra["pose_error"].shape == (hw.t.size, 6)
    k = hw.states["theta_k_hat"]
    assert np.abs(k[-1] - k[0]).max() > 1e-3  # it adapted
    sim = mc.run_scenario(name, plant="mujoco", t_final=6.0)
    a, b = (r.metrics["rms_position_error_mm"] for r in (hw, sim))
    assert 1 / 3 <= a / b <= 3, (a, b)
    capsys.readouterr()


def test_hw_run_dry_run_shows_the_move_and_an_arm_without_known_limits_blends(tmp_path, capsys):
    start = ",".join(f"{v:.4f}" for v in Q_FAR)
    assert main(["hw", "run", "fr3-osc-figure8-1khz", "--backend", "mujoco", "--start", start, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "the first cycles of the move to q(0)" in out and "cycle 4" in out and "nothing was sent" in out
    # the UR5's URDF states no acceleration or jerk limits: no move, the reference blended in, said once
    f = tmp_path / "ur5.toml"
    f.write_text('name = "ur5-hold"\n[plant]\nrobot = "ur5"\n[controller]\nlaw = "pd-gravity"\nKp = 100.0\n'
                 'Kv = 20.0\n[reference]\nkind = "setpoint"\nq_d = [0.0, -1.2, 1.2, -1.5, -1.5, 0.0]\n[initial]\n'
                 'q0 = [0.0, -1.2, 1.2, -1.5, -1.5, 0.0]\n[simulation]\nt_final = 0.2\n')  # fmt: skip
    assert main(["hw", "run", str(f), "--backend", "mujoco", "--no-pace", "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    assert "no acceleration and jerk limits are known for this arm" in captured.err
    res = SimResult.load(tmp_path / "out" / "ur5-hold@hw-mujoco")
    assert res.status == "ok" and "move_to_start" not in res.info and res.info["blend_s"] == 1.0


def test_a_move_that_does_not_arrive_saves_its_run_and_starts_nothing(tmp_path, capsys, monkeypatch):
    from manipctl.hardware import move as move_mod

    real = move_mod.move_to
    monkeypatch.setattr(move_mod, "move_to", lambda *a, **kw: real(*a, **{**kw, "tolerance": 1e-12}))
    start = ",".join(f"{v:.4f}" for v in Q_FAR)
    assert main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--no-pace", "--start", start,
                 "--out", str(tmp_path)]) == 1  # fmt: skip
    assert "the move to q(0) did not arrive" in capsys.readouterr().out
    res = SimResult.load(tmp_path / "fr3-pd-gravity@hw-mujoco")
    assert res.name == "move-to-start" and res.info["move_to_start"]["arrived_s"] is None  # never (JSON: null)
    assert res.t[-1] < 2.0  # the move's run only: the scenario's 5 s never started


def test_hw_runs_help_states_the_moves_fractions(capsys):
    from manipctl.hardware.move import FRACTION

    with pytest.raises(SystemExit):
        main(["hw", "run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"within {FRACTION[0]:g} of the robot's velocity limits and {FRACTION[1]:g} of its acceleration" in text
    assert FRACTION[1] == FRACTION[2]  # the help names one fraction for both
