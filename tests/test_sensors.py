"""The task-space sensor of digital controllers (Remark 9): noise, delay, the
velocity filters, repeatability, and the noisy scenarios."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.control import ApproxJacobianPD
from manipctl.scenarios.runner import run_scenario
from manipctl.simulate.sensors import Sensor

ARM = mc.TwoLinkArm()


def _run(sensor, t_final=0.5, dt_out=0.001):
    ctrl = ApproxJacobianPD(ARM, Kp=1000, Kv=100, jacobian=ARM.replace(l1=0.22, l2=0.18))
    ref = mc.Reference.setpoint([0.1, 0.3], space="task")
    q0 = ARM.inverse_kinematics([0.3, 0.1])
    return mc.simulate(
        ARM,
        ctrl,
        ref,
        q0=q0,
        t_final=t_final,
        mode="zoh",
        rate_hz=1000,
        dt_out=dt_out,
        sensor=sensor,
    )


def test_noise_level_and_repeatability():
    r = _run(Sensor(sigma=1e-3, derivative="true", seed=4))
    noise = r.x_measured - r.x
    assert noise.std() == pytest.approx(1e-3, rel=0.1)
    assert abs(noise.mean()) < 2e-4
    again = _run(Sensor(sigma=1e-3, derivative="true", seed=4))
    assert np.array_equal(r.q, again.q) and np.array_equal(r.u, again.u)
    other = _run(Sensor(sigma=1e-3, derivative="true", seed=5))
    assert not np.array_equal(r.q, other.q)
    assert r.metrics["sensor"]["seed"] == 4 and r.info["sensor"]["sigma"] == 1e-3


def test_delay_in_whole_samples():
    r = _run(Sensor(sigma=0.0, delay=3, derivative="true"))
    assert np.array_equal(r.x_measured[3:], r.x[:-3])
    assert np.allclose(r.x_measured[:3], r.x[0])  # before the first sample: x(0)


@pytest.mark.parametrize("kind", ["difference", "dirty1", "dirty2"])
def test_velocity_estimates_follow_their_equations(kind):
    cutoff, T = 60.0, 1e-3
    r = _run(Sensor(sigma=2e-4, derivative=kind, cutoff=cutoff, seed=2))
    xm, v = r.x_measured, r.dx_measured
    a = np.exp(-cutoff * T)
    # before sample 0 the sensor saw x(0) at rest; the filters start at the true dx(0)
    raw = np.diff(np.vstack([r.x[:1], xm]), axis=0) / T
    v1 = r.dx[0].copy()
    v2 = r.dx[0].copy()
    for k in range(xm.shape[0]):
        v1 = a * v1 + (1 - a) * raw[k]
        v2 = a * v2 + (1 - a) * v1
        want = {"difference": raw[k], "dirty1": v1, "dirty2": v2}[kind]
        assert np.allclose(v[k], want, rtol=1e-12, atol=1e-12)


def test_filter_cuts_the_velocity_noise():
    rms = {
        k: _run(Sensor(sigma=5e-4, derivative=k, seed=1)).metrics["sensor_velocity_error_rms"]
        for k in ("difference", "dirty1", "dirty2")
    }
    assert rms["dirty1"] < rms["difference"] / 5
    assert rms["dirty2"] < rms["difference"] / 3  # less noise, more lag than dirty1


def test_recorded_torque_is_the_applied_one():
    """With a sensor, u is what the law gave on the measured x and dx."""
    r = _run(Sensor(sigma=5e-4, derivative="dirty1", seed=3))
    ctrl = ApproxJacobianPD(ARM, Kp=1000, Kv=100, jacobian=ARM.replace(l1=0.22, l2=0.18))
    ref = np.array([0.1, 0.3, 0, 0, 0, 0])
    for k in range(0, r.t.size, 37):
        u, _ = ctrl.law(
            r.t[k], r.q[k], r.dq[k], r.x_measured[k], r.dx_measured[k], np.zeros(0), ref
        )
        assert np.allclose(u, r.u[k], rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"sigma": -1}, "sensor.sigma"),
        ({"delay": 1.5}, "sensor.delay"),
        ({"derivative": "kalman"}, "sensor.derivative"),
        ({"cutoff": 0}, "sensor.cutoff"),
        ({"seed": -2}, "sensor.seed"),
    ],
)
def test_bad_sensor_settings(kw, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        Sensor(**kw)


def test_sensor_needs_a_digital_controller():
    ctrl = ApproxJacobianPD(ARM, Kp=1000, Kv=100, jacobian=ARM)
    with pytest.raises(ValueError, match="^sensor:"):
        mc.simulate(
            ARM,
            ctrl,
            mc.Reference.setpoint([0.1, 0.3], space="task"),
            q0=[0.3, 0.3],
            t_final=1,
            sensor=Sensor(),
        )


def test_noisy_scenarios():
    filt = run_scenario("adaptive-jacobian-tracking-noisy")
    raw = run_scenario("adaptive-jacobian-tracking-noisy-unfiltered")
    assert filt.ok and filt.metrics["all_claims_passed"]
    late = filt.t >= 30
    assert np.linalg.norm(filt.error[late], axis=1).max() < 0.01
    assert filt.metrics["sensor"] == {
        "sigma": 5e-4,
        "delay": 0,
        "derivative": "dirty1",
        "cutoff": 60.0,
        "seed": 1,
    }
    assert filt.info["rate_hz"] == 1000 and filt.info["mode"] == "zoh"
    # without the filter: it does not hold (here it diverges)
    assert raw.metrics["all_claims_passed"]
    assert raw.status != "ok" or np.linalg.norm(raw.error[raw.t >= 30], axis=1).max() > 0.01
