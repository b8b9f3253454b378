"""The plant between a digital controller's samples (issue 28): plant_scheme =
"rk4" | "adaptive" | "implicit", and a fixed step's instability reported with its
cause and remedy (status "unstable_step")."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.errors import InputError
from manipctl.simulate.integrators import ROS2_GAMMA
from manipctl.simulate.step_stability import linearize, rk4_amplification, sampled_radius

ARM = mc.TwoLinkArm()
PD = mc.PDGravity(ARM, Kp=100.0, Kv=20.0)
SET = mc.Reference.setpoint([1.0, 0.5])
Q_READY = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])


def _zoh(scheme, substeps=1, **kw):
    kw = {"t_final": 2.0, "dt_out": 0.01, **kw}
    return mc.simulate(ARM, PD, SET, q0=[0.0, 0.0], mode="zoh", plant_scheme=scheme,
                       substeps=substeps, **kw)  # fmt: skip


def test_the_adaptive_scheme_is_the_held_torque_integrated_exactly():
    # u held over each period: RK4 with many sub-steps converges to the same run
    ada = _zoh("adaptive", rtol=1e-11, atol=1e-11)
    fine = _zoh("rk4", substeps=64)
    assert ada.status == fine.status == "ok"
    assert np.abs(ada.q - fine.q).max() < 1e-9
    assert ada.info["plant_scheme"] == "adaptive" and ada.info["plant_steps"] >= 200
    assert ada.info["n_steps"] == 2000  # controller periods, as rk4's
    # and the coarse rk4 is a different (less accurate) integration of the same loop
    assert 0 < np.abs(_zoh("rk4").q - fine.q).max()


def test_the_euler_scheme_is_symplectic_euler_with_the_torque_held():
    # one period by hand: dq <- dq + h ddq(q, dq, u_k), then q <- q + h dq (the new dq)
    r = _zoh("euler", t_final=0.01, dt_out=0.001)
    q, dq = np.zeros(2), np.zeros(2)
    for k in range(10):
        u = r.u[k]  # the law at sample k (the output pass evaluates it at the same state)
        dq = dq + 1e-3 * ARM.forward_dynamics(q, dq, u)
        q = q + 1e-3 * dq
        assert np.abs(r.q[k + 1] - q).max() < 1e-13 and np.abs(r.dq[k + 1] - dq).max() < 1e-12
    # first order in its sub-steps: against the torque held exactly, each halving of
    # the sub-step halves the error
    exact = _zoh("adaptive", rtol=1e-11, atol=1e-11)
    err = [np.abs(_zoh("euler", substeps=s).q - exact.q).max() for s in (4, 8, 16)]
    assert 1.8 < err[0] / err[1] < 2.2 and 1.8 < err[1] / err[2] < 2.2, err
    assert _zoh("euler").info["plant_scheme"] == "euler"
    assert _zoh("euler").info["joint_damping"].startswith("explicit")  # the closed forms


def test_the_euler_scheme_takes_a_urdf_arms_joint_damping_implicitly():
    # Drake's discrete step: (M + hs D) (dq' - dq) / hs = u - C dq - D dq - g, then q by
    # the new dq; the Panda's URDF damping 0.003 N m s/rad, raised here so it counts
    panda = mc.UrdfRobot.from_example("panda").with_friction(viscous=0.5)
    ctl = mc.PDGravity(panda, Kp=100.0, Kv=10.0)
    ref = mc.Reference.setpoint(Q_READY + 0.2)
    r = mc.simulate(panda, ctl, ref, q0=Q_READY, t_final=0.01, dt_out=0.001, mode="zoh",
                    plant_scheme="euler", substeps=2)  # fmt: skip
    assert r.info["joint_damping"] == "implicit"
    q, dq, hs = Q_READY.copy(), np.zeros(7), 5e-4
    for k in range(10):
        for _ in range(2):
            M = panda.inertia(q) + hs * panda.damping(q)
            dq = dq + hs * np.linalg.solve(M, r.u[k] - panda.bias(q, dq))
            q = q + hs * dq
        assert np.abs(r.q[k + 1] - q).max() < 1e-12 and np.abs(r.dq[k + 1] - dq).max() < 1e-10
    # and not the explicit step: that one differs by h D / M's share
    explicit = Q_READY.copy(), np.zeros(7)
    qe, dqe = explicit
    for _ in range(2):
        dqe = dqe + hs * panda.forward_dynamics(qe, dqe, r.u[0])
        qe = qe + hs * dqe
    assert np.abs(r.dq[1] - dqe).max() > 1e-3 * np.abs(dqe).max()


def test_the_implicit_scheme_is_second_order_in_its_substeps():
    # ROS2 is a W-method of order 2: halving the sub-step quarters the error against
    # a fine solution of the same linearized loop
    runs = {s: _zoh("implicit", substeps=s) for s in (1, 2, 4, 256)}
    err = {s: np.abs(runs[s].q - runs[256].q).max() for s in (1, 2, 4)}
    assert all(r.status == "ok" for r in runs.values())
    for a, b in ((1, 2), (2, 4)):
        assert 3.0 < err[a] / err[b] < 5.0, err
    # linearly implicit Euler (semi-implicit) is of order 1: halving halves
    runs = {s: _zoh("semi-implicit", substeps=s) for s in (2, 4, 8, 256)}
    err = {s: np.abs(runs[s].q - runs[256].q).max() for s in (2, 4, 8)}
    for a, b in ((2, 4), (4, 8)):
        assert 1.6 < err[a] / err[b] < 2.5, err


def test_the_implicit_scheme_follows_the_continuous_loop_where_held_torque_diverges(panda):
    # Panda, Kp = 100, Kv = 20 at 1 kHz: Kv / M77 ~ 3000 1/s, beyond a 1 ms hold
    ref = mc.Reference.setpoint(Q_READY + 0.2)
    for Kp, Kv in ((100.0, 20.0), ([600, 600, 600, 600, 250, 150, 50], [50, 50, 50, 50, 30, 25, 15])):
        ctl = mc.PDGravity(panda, Kp=Kp, Kv=Kv)
        kw = dict(q0=Q_READY, t_final=5.0, dt_out=0.01)
        cont = mc.simulate(panda, ctl, ref, **kw)
        imp = mc.simulate(panda, ctl, ref, mode="zoh", plant_scheme="implicit", **kw)
        assert cont.status == imp.status == "ok"
        assert np.abs(imp.q - cont.q).max() < 1e-3
        semi = mc.simulate(panda, ctl, ref, mode="zoh", plant_scheme="semi-implicit", substeps=2, **kw)
        assert semi.status == "ok" and np.abs(semi.q - cont.q).max() < 1e-3
        held = mc.simulate(panda, ctl, ref, mode="zoh", **{**kw, "t_final": 0.5})
        assert held.status == "unstable_step" and held.t[-1] < 0.5
        assert "sampled loop" in held.message and "plant_scheme = 'implicit'" in held.message
        assert held.info["instability"]["cause"] == "sampling"
        assert np.isfinite(held.q[:-1]).all()  # the samples before are kept


def test_the_rate_the_diagnosis_names_is_the_stability_limit(panda):
    ctl = mc.PDGravity(panda, Kp=100.0, Kv=20.0)
    ref = mc.Reference.setpoint(Q_READY + 0.2)
    held = mc.simulate(panda, ctl, ref, q0=Q_READY, t_final=0.2, mode="zoh", dt_out=0.01)
    rate = held.info["instability"]["stable_rate_hz"]
    assert 1000 < rate < 2000 and f"rate_hz above {np.ceil(rate / 10) * 10:.0f}" in held.message
    # below the rate the held torque diverges, above it the same run holds
    lo, hi = 100 * np.floor(0.95 * rate / 100), 100 * np.ceil(1.05 * rate / 100)
    for r, ok in ((lo, False), (hi, True)):
        res = mc.simulate(panda, ctl, ref, q0=Q_READY, t_final=1.0, mode="zoh", rate_hz=r,
                          dt_out=10 / r)  # fmt: skip
        assert (res.status == "ok") is ok, (r, res.status)


def test_the_sampled_loop_by_hand():
    # a unit mass with u = -k_d dq held over h: dq_{k+1} = (1 - k_d h) dq_k, so the
    # radius is |1 - k_d h| (and 1 for the position); RK4's factor by its polynomial
    class Damper:
        needs_measurement = False

        def law(self, t, q, dq, x, dx, z, ref):
            return -4.0 * dq, np.zeros(0)

    class Mass:
        n, m = 1, 1

        def gravity(self, q):
            return np.zeros(1)

        def inertia(self, q):
            return np.eye(1)

        def damping(self, q):
            return np.zeros((1, 1))

    lin = linearize(Mass(), Damper(), lambda t: np.zeros(3), 0.0, [0.0], [0.0], [])
    assert np.allclose(lin["Gd"], [[-4.0]]) and np.allclose(lin["Gq"], [[0.0]])
    for h in (0.1, 0.4, 0.6):
        assert sampled_radius(lin, h) == pytest.approx(max(1.0, abs(1 - 4 * h)), rel=1e-6)
    z = -2.0
    assert rk4_amplification(np.array([-1.0]), 2.0) == pytest.approx(abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24))
    assert ROS2_GAMMA == pytest.approx(1 + 1 / np.sqrt(2))


def test_rk4_mode_names_its_step_limit(panda):
    ctl = mc.PDGravity(panda, Kp=100.0, Kv=20.0)
    res = mc.simulate(panda, ctl, mc.Reference.setpoint(Q_READY + 0.2), q0=Q_READY, t_final=0.3,
                      mode="rk4", dt_out=0.01)  # fmt: skip
    assert res.status == "unstable_step" and res.info["instability"]["cause"] == "rk4_step"
    assert "mode = 'adaptive'" in res.message


def test_a_continuous_loop_that_is_itself_unstable_stays_diverged():
    # negative damping: the loop, not the step, diverges
    law = mc.PythonController(lambda t, q, dq, ref, model, z: (model.gravity(q) + 5.0 * dq, np.zeros(0)), ARM)
    res = mc.simulate(ARM, law, SET, q0=[0.0, 0.0], dq0=[0.1, 0.1], t_final=20.0, mode="zoh", dt_out=0.01,
                      bound=1e3)  # fmt: skip
    assert res.status == "diverged" and "instability" not in res.info


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"mode": "zoh", "plant_scheme": "backward-euler"}, "plant_scheme"),
        ({"mode": "adaptive", "plant_scheme": "implicit"}, "plant_scheme"),
        ({"mode": "rk4", "plant_scheme": "adaptive"}, "plant_scheme"),
        ({"mode": "zoh", "plant_scheme": "implicit", "substeps": 0}, "substeps"),
    ],
)
def test_bad_plant_scheme_input_names_the_field(kw, field):
    with pytest.raises(InputError, match=rf"^{field}:"):
        mc.simulate(ARM, PD, SET, q0=[0.0, 0.0], t_final=1.0, **kw)


def test_a_scenario_and_the_command_line_take_the_scheme(tmp_path, capsys):
    from manipctl.cli import main
    from manipctl.scenarios.runner import run_scenario

    res = run_scenario("pd-gravity", mode="zoh", plant_scheme="implicit", t_final=1.0)
    assert res.status == "ok" and res.info["plant_scheme"] == "implicit"
    assert main(["run", "pd-gravity", "--mode", "zoh", "--plant-scheme", "adaptive", "--t-final", "1",
                 "--out", str(tmp_path), "--no-plots"]) in (0, 1)  # fmt: skip
    assert (tmp_path / "pd-gravity@zoh@adaptive" / "trajectory.npz").is_file()
    capsys.readouterr()
    with pytest.raises(SystemExit) as bad:
        main(["run", "pd-gravity", "--plant-scheme", "bogus", "--out", str(tmp_path)])
    assert bad.value.code == 2 and "--plant-scheme" in capsys.readouterr().err


def _sensed(scheme, sensor):
    from manipctl.control import ApproxJacobianPD

    ctrl = ApproxJacobianPD(ARM, Kp=1000, Kv=100, jacobian=ARM.replace(l1=0.22, l2=0.18))
    ref = mc.Reference.setpoint([0.1, 0.3], space="task")
    return mc.simulate(ARM, ctrl, ref, q0=ARM.inverse_kinematics([0.3, 0.1]), t_final=0.5, mode="zoh",
                       rate_hz=1000, dt_out=0.001, plant_scheme=scheme, substeps=2, sensor=sensor)  # fmt: skip


@pytest.mark.parametrize("scheme", ["euler", "adaptive"])
def test_a_sensed_digital_controller_takes_the_held_torque_schemes(scheme):
    from manipctl.simulate.sensors import Sensor

    # an ideal sensor (no noise, no delay, the true velocity) is the law on the true state
    ideal, plain = _sensed(scheme, Sensor(sigma=0.0, derivative="true")), _sensed(scheme, None)
    assert ideal.status == plain.status == "ok"
    assert np.array_equal(ideal.q, plain.q) and np.array_equal(ideal.x_measured, plain.x)
    assert np.array_equal(ideal.u, plain.u)  # the torque applied, as the output pass finds it
    # a delayed one: the law sees x three samples old, and the arm moves otherwise
    late = _sensed(scheme, Sensor(sigma=0.0, delay=3, derivative="true"))
    assert np.array_equal(late.x_measured[3:], late.x[:-3]) and np.abs(late.q - plain.q).max() > 1e-6
    assert late.info["plant_scheme"] == scheme and late.info["sensor"]["delay"] == 3


@pytest.mark.parametrize("scheme", ["implicit", "semi-implicit"])
def test_a_sensed_law_is_not_linearized(scheme):
    from manipctl.simulate.sensors import Sensor

    with pytest.raises(InputError, match=f"^plant_scheme: '{scheme}' linearizes the law"):
        _sensed(scheme, Sensor(sigma=0.0, derivative="true"))
