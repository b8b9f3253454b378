"""The real-time step API: the same law as the simulator, the watchdog, torque
limits, no allocation, and the 1 kHz MuJoCo example against fixed-step simulation."""

import runpy
from pathlib import Path

import numpy as np
import pytest

import manipctl as mc
from manipctl.simulate.realtime import StepController

ARM = mc.TwoLinkArm()
REF = mc.Reference.setpoint([np.pi / 2, np.pi / 3])


def _pid():
    return mc.PIDGravity(ARM.scaled(1.1, ["m1", "m2", "l1", "l2"]), Kp=10, Ki=2, Kv=5)


def test_step_equals_the_law_and_euler_on_z():
    ctrl = _pid()
    sc = StepController(ctrl, REF, rate_hz=1000)
    q, dq = np.array([0.3, 0.1]), np.array([0.2, -0.1])
    u = sc.step(0.0, q, dq).copy()
    u_ref, dz = ctrl.law(0.0, q, dq, np.zeros(2), np.zeros(2), ctrl.z0, REF(0.0))
    assert np.array_equal(u, u_ref)
    assert np.allclose(sc.z, ctrl.z0 + 1e-3 * dz, atol=0)


def test_step_matches_zoh_simulation():
    """Driven by the simulator's own plant steps, the step API reproduces mode="zoh"."""
    ctrl = _pid()
    res = mc.simulate(
        ARM, ctrl, REF, q0=[0.8, 0.5], t_final=1.0, mode="zoh", rate_hz=1000, dt_out=0.001
    )
    sc = StepController(ctrl, REF, rate_hz=1000)
    sc.reset(res.q[0], res.dq[0])
    for k in range(0, 1000, 97):
        sc.reset(res.q[k], res.dq[k], z0=res.integral[k])
        sc._lay[sc._t_last] = np.nan
        u = sc.step(res.t[k], res.q[k], res.dq[k])
        assert np.allclose(u, res.u[k], atol=1e-12)
        assert np.allclose(sc.z, res.integral[k + 1], atol=1e-12)


def test_watchdog_nan_missing_late_and_limits():
    ctrl = _pid()
    sc = StepController(ctrl, REF, rate_hz=1000, u_max=[15.0, 5.0])
    q, dq = np.array([0.3, 0.1]), np.zeros(2)
    safe = np.clip(ctrl.model.gravity(q), [-15, -5], [15, 5])
    u = sc.step(0.0, q, dq).copy()
    assert np.all(np.abs(u) <= [15, 5]) and np.any(np.abs(u) == [15, 5])  # clipped
    z1 = sc.z
    assert np.allclose(sc.step(0.001, np.array([np.nan, 0.1]), dq), safe)
    assert sc.faults["nonfinite"] == 1 and np.array_equal(sc.z, z1)  # z held
    assert np.allclose(sc.step(0.002, None, None), safe)
    assert sc.faults["missing"] == 1
    assert np.allclose(sc.step(0.010, q, dq), safe)  # 9 periods late
    assert sc.faults["late"] == 1 and sc.last_fault == (0.010, "late")
    assert np.allclose(sc.step(0.010, q, dq), safe)  # time did not advance
    assert sc.faults["late"] == 2
    sc.reset(q, dq)
    sc.step(0.0, q, dq)
    u = sc.step(0.001, q, dq)
    assert sc.faults == {"missing": 0, "nonfinite": 0, "late": 0, "law_nonfinite": 0} and np.all(np.isfinite(u))


def test_task_space_law_needs_its_measurement():
    ctrl = mc.TaskPDGravity(ARM, Kp=200, Kv=50)
    sc = StepController(ctrl, mc.Reference.setpoint([0.1, 0.3], space="task"))
    q = np.array([0.3, 0.4])
    sc.step(0.0, q, np.zeros(2))
    assert sc.faults["missing"] == 1
    x, dx = ARM.fkine(q), np.zeros(2)
    u = sc.step(0.001, q, np.zeros(2), x, dx)
    u_ref, _ = ctrl.law(0.001, q, np.zeros(2), x, dx, np.zeros(0), np.array([0.1, 0.3, 0, 0, 0, 0]))
    assert np.array_equal(u, u_ref)


NRT_PROBE = """
import numpy as np
from numba import njit
from numba.core.runtime import rtsys
import manipctl as mc
from manipctl.simulate.realtime import StepController

@njit
def drive(step, t0, n, h, q, dq, x, dx, state):
    faults = 0
    for k in range(1, n + 1):
        faults += step(t0 + k * h, q, dq, x, dx, True, state)
    return faults

arm = mc.TwoLinkArm()
wrong = arm.scaled(1.1, ["m1", "m2", "l1", "l2"])
joint, task = mc.Reference.eq107(), mc.Reference.setpoint([0.1, 0.3], space="task")
laws = {
    "pid-gravity": (mc.PIDGravity(wrong, Kp=10, Ki=2, Kv=5), joint),
    "slotine-li": (mc.SlotineLi(wrong, Ks=15, lam=10, L=50, theta_hat0=np.zeros(7)), joint),
    "adaptive-jacobian": (mc.AdaptiveJacobian(wrong, Kp=800, Kv=80, alpha=2, Lk=5, Ld=5),
                          mc.Reference.eq108()),
}
q, dq = np.array([0.3, 0.1]), np.array([0.2, -0.1])
x, dx = arm.fkine(q), arm.jacobian(q) @ dq
for name, (ctrl, ref) in laws.items():
    s = StepController(ctrl, ref, rate_hz=1000)
    args = (s._state,)
    counts, t0, faults = [], 0.0, 0
    for n in (10, 1000, 3000):  # the first call compiles; then 1000 and 3000 steps
        before = rtsys.get_allocation_stats().alloc
        faults += drive(s._step, t0, n, 1e-3, q, dq, x, dx, *args)
        counts.append(rtsys.get_allocation_stats().alloc - before)
        t0 += n * 1e-3  # time goes on: every step runs the law (no watchdog fault)
    print(name, counts[1], counts[2], faults)
"""


@pytest.mark.slow
def test_no_allocation_in_the_hot_path():
    """NRT statistics over compiled loops of 1000 and 3000 steps of the whole step
    path (watchdog, law, torque limits): the count does not grow with the steps.
    Three laws (a PID with its integral state, an adaptive law, a task-space law with
    its measurement) exercise every branch of the step path; the laws themselves are
    all covered by tests/test_chain.py::test_no_law_or_model_kernel_allocates, which
    also shows with an allocating kernel that such a count does see allocations."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_NRT_STATS="1")
    out = subprocess.run([sys.executable, "-c", NRT_PROBE], capture_output=True, text=True,
                         env=env, check=True).stdout  # fmt: skip
    counts = {line.split()[0]: tuple(map(int, line.split()[1:])) for line in out.splitlines()}
    assert len(counts) == 3, out
    for name, (n1000, n3000, faults) in counts.items():
        assert faults == 0, name  # every step ran the law
        assert n3000 == n1000, (name, n1000, n3000)  # a constant: the call, not the steps


def test_step_returns_the_same_buffer():
    sc = StepController(_pid(), REF)
    q, dq = np.array([0.3, 0.1]), np.zeros(2)
    out = sc.step(0.0, q, dq)
    for k in range(1, 100):
        assert sc.step(k * 1e-3, q, dq) is out  # the same buffer, every step


def test_bad_step_setup():
    with pytest.raises(ValueError, match="^rate_hz:"):
        StepController(_pid(), REF, rate_hz=0)
    with pytest.raises(ValueError, match="^u_max:"):
        StepController(_pid(), REF, u_max=-1)
    with pytest.raises(ValueError, match="^reference:"):
        StepController(_pid(), mc.Reference.setpoint([0.1, 0.3], space="task"))


def test_mujoco_example_matches_fixed_step():
    mod = runpy.run_path(str(Path(__file__).parents[1] / "examples" / "step_api_mujoco.py"))
    qs, step = mod["run"](t_final=1.0)
    ref = mc.simulate(ARM, mc.PDGravity(ARM, Kp=10, Kv=5), REF, q0=[np.pi / 4, np.pi / 6], t_final=1.0,
                      mode="zoh", rate_hz=1000, dt_out=0.001)  # fmt: skip
    assert np.abs(qs - ref.q).max() < 1e-12
    assert step.faults == {"missing": 0, "nonfinite": 0, "late": 0, "law_nonfinite": 0}
