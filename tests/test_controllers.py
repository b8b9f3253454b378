"""The set-point laws: gains, models, equations."""

import math

import numpy as np
import pytest

import manipctl as mc

QD = [math.pi / 2, math.pi / 3]


def test_controller_uses_its_models_gravity(arm):
    wrong = arm.scaled(1.1, ["m1", "m2", "l1", "l2"])
    q = np.array([0.4, 0.2])
    ref = [*QD, 0, 0, 0, 0]
    u_true, _ = mc.PDGravity(arm, 10, 5).law(0.0, QD, [0, 0], [0, 0], [0, 0], [], ref)
    u_wrong, _ = mc.PDGravity(wrong, 10, 5).law(0.0, QD, [0, 0], [0, 0], [0, 0], [], ref)
    assert np.allclose(u_true, arm.gravity(QD))
    assert np.allclose(u_wrong, wrong.gravity(QD))
    assert not np.allclose(u_true, u_wrong)
    u, _ = mc.PDDesiredGravity(wrong, 10, 5).law(0.0, q, [0.1, 0], [0, 0], [0, 0], [], ref)
    assert np.allclose(u, -5 * np.array([0.1, 0]) - 10 * (q - QD) + wrong.gravity(QD))


def test_pid_family(arm):
    ref = [*QD, 0, 0, 0, 0]
    q, dq, z = np.array([1.0, 0.5]), np.array([0.2, -0.1]), np.array([0.3, -0.2])
    e = q - QD
    u, dz = mc.PID(arm, 10, 2, 5).law(0, q, dq, [0, 0], [0, 0], z, ref)
    assert np.allclose(u, -5 * dq - 10 * e - 2 * z) and np.allclose(dz, e)
    u, dz = mc.PIDGravity(arm, 10, 2, 5).law(0, q, dq, [0, 0], [0, 0], z, ref)
    assert np.allclose(u, -5 * dq - 10 * e - 2 * z + arm.gravity(q)) and np.allclose(dz, e)
    u, dz = mc.SaturatedPID(arm, 10, 2, 5, level=0.1).law(0, q, dq, [0, 0], [0, 0], z, ref)
    assert np.allclose(dz, 0.1 * np.tanh(e / 0.1))
    assert np.all(np.abs(dz) < 0.1)


def test_task_pd_law(arm):
    q, dq = np.array([0.3, 0.9]), np.array([0.5, -0.2])
    x, dx = arm.fkine(q), arm.jacobian(q) @ dq
    xd = np.array([0.1, 0.3])
    u, _ = mc.TaskPDGravity(arm, 200, 50).law(0, q, dq, x, dx, [], [*xd, 0, 0, 0, 0])
    assert np.allclose(u, -arm.jacobian(q).T @ (50 * dx + 200 * (x - xd)) + arm.gravity(q))


@pytest.mark.parametrize(
    "gain,value",
    [
        ("Kp", [[1, 2], [0, 1]]),
        ("Kp", -1),
        ("Kv", [1, 0]),
        ("Kv", [1, 2, 3]),
        ("Kp", float("nan")),
        ("Kv", "fast"),
    ],
)
def test_bad_gains_are_refused_by_name(arm, gain, value):
    kw = {"Kp": 10, "Kv": 5, gain: value}
    with pytest.raises(ValueError, match=rf"^{gain}:"):
        mc.PDGravity(arm, **kw)


def test_lyapunov_decreases_for_exact_pd_and_task_pd(arm):
    r = mc.simulate(
        arm, mc.PDGravity(arm, 10, 5), mc.Reference.setpoint(QD), q0=[0.7, 0.5], t_final=10
    )
    assert r.metrics["lyapunov_valid"] and np.diff(r.V).max() <= 1e-12 * r.V[0]
    tq = mc.TaskPDGravity(arm, 200, 50)
    r = mc.simulate(arm, tq, mc.Reference.setpoint([0.1, 0.3], space="task"), q0=[0, 0], t_final=5)
    assert np.diff(r.V).max() <= 1e-12 * r.V[0]
    # with a wrong gravity model, Eq. 22 is no Lyapunov function: flagged as such
    wrong = arm.scaled(1.1, ["m1", "m2", "l1", "l2"])
    r = mc.simulate(
        arm, mc.PDGravity(wrong, 10, 5), mc.Reference.setpoint(QD), q0=[0.7, 0.5], t_final=10
    )
    assert r.metrics["lyapunov_valid"] is False


def test_reference_kernels():
    r = mc.Reference.eq107()
    t = 1.3
    out = r(t)
    assert np.allclose(
        out[:2], [0.1 + 0.1 * t + 0.2 * math.sin(t), 0.1 + 0.1 * t + 0.2 * math.cos(t)]
    )
    assert np.allclose(out[2:4], [0.1 + 0.2 * math.cos(t), 0.1 - 0.2 * math.sin(t)])
    assert np.allclose(out[4:], [-0.2 * math.sin(t), -0.2 * math.cos(t)])
    x = mc.Reference.eq108()(t)
    assert np.allclose(x[:2], [0.15 + 0.05 * math.sin(t / 2), 0.15 + 0.05 * math.cos(t / 2)])
