"""MuJoCo as an independent plant: its M and bias against the kernels, and the
chapter's scenarios run against MuJoCo's own integrator."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.cli import main
from manipctl.robots.urdf import UrdfRobot
from manipctl.scenarios import load_scenario
from manipctl.scenarios.runner import run_scenario, simulate_scenario
from manipctl.simulate.mujoco_plant import MujocoPlant, simulate_mujoco

SETPOINT = [
    "pd-gravity",
    "pd-gravity-mismatch",
    "pd-gravity-high-gain",
    "pid-gravity",
    "task-pd-gravity",
]


def test_shipped_mjcf_is_table_1():
    p = MujocoPlant.two_link()
    arm = mc.TwoLinkArm()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, dq = rng.normal(size=(2, 2)) * 2
        assert np.allclose(p.inertia(q), arm.inertia(q), atol=1e-12)
        assert np.allclose(p.bias(q, dq), arm.coriolis(q, dq) @ dq + arm.gravity(q), atol=1e-12)
        assert np.allclose(p.passive(q, dq), -arm.damping(q) @ dq, atol=1e-12)
        site = p.data.site_xpos[0]
        assert np.allclose(site[[0, 2]], arm.fkine(q), atol=1e-14)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_urdf_arms_in_mujoco_agree_with_the_kernels(name, tmp_path):
    robot = UrdfRobot.from_example(name)
    p = MujocoPlant.from_urdf_robot(robot, workdir=tmp_path)
    rng = np.random.default_rng(1)
    for _ in range(10):
        q, dq = rng.uniform(-1, 1, robot.n), rng.normal(size=robot.n)
        assert np.allclose(p.inertia(q), robot.inertia(q), atol=1e-9)
        assert np.allclose(p.bias(q, dq), robot.coriolis(q, dq) @ dq + robot.gravity(q), atol=1e-9)


def test_a_urdf_arm_read_into_mujoco_leaves_no_file_behind(tmp_path, monkeypatch):
    # its URDF copy (meshes dropped) goes into a temporary folder MuJoCo reads once
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    robot = UrdfRobot.from_example("panda")
    p = MujocoPlant.from_urdf_robot(robot)
    assert list(tmp_path.iterdir()) == []
    assert p.source == str(robot.info["source"]) and p.model.nv == robot.n
    # the model lives on in memory, its file gone
    assert np.allclose(p.inertia(np.full(7, 0.1)), robot.inertia(np.full(7, 0.1)), atol=1e-9)


@pytest.mark.parametrize("name", SETPOINT)
def test_setpoint_scenarios_on_mujoco(name):
    """The claims hold on MuJoCo at 1 kHz; the trajectory equals manipctl's own
    sample-and-hold (RK4, u held) to round-off and differs from the adaptive-step
    run by the sample-and-hold error (about 1e-3 rad, as in the foundation)."""
    r = run_scenario(name, plant="mujoco")
    assert r.ok and r.metrics["all_claims_passed"], r.metrics["claims"]
    sc = load_scenario(name)
    zoh = simulate_scenario(sc, mode="zoh", rate_hz=1000)
    ada = simulate_scenario(sc)
    assert np.abs(r.q - zoh.q).max() < 1e-12
    assert 1e-5 < np.abs(r.q - ada.q).max() < 2e-3
    assert r.info["plant"]["robot"] == "mujoco"


@pytest.mark.slow
def test_adaptive_tracking_on_mujoco():
    """Slotine-Li as a digital controller: at 1 kHz it diverges (in MuJoCo and in
    manipctl's own sample-and-hold alike); at 10 kHz it meets every claim."""
    fast = run_scenario("adaptive-tracking", plant="mujoco", rate_hz=10000)
    assert fast.ok and fast.metrics["all_claims_passed"], fast.metrics["claims"]
    zoh = simulate_scenario(load_scenario("adaptive-tracking"), mode="zoh", rate_hz=10000)
    assert np.abs(fast.q - zoh.q).max() < 1e-10
    slow = run_scenario("adaptive-tracking", plant="mujoco", rate_hz=1000, t_final=1.0)
    own = simulate_scenario(load_scenario("adaptive-tracking"), mode="zoh", rate_hz=1000, t_final=1.0)
    # both loops name why, alike: the digital loop at 1 kHz, with the rate that holds
    for res in (slow, own):
        assert res.status == "unstable_step" and res.info["instability"]["cause"] == "sampling"
    assert slow.info["instability"]["stable_rate_hz"] == pytest.approx(
        own.info["instability"]["stable_rate_hz"], rel=0.05)


def test_cli_plant_mujoco(tmp_path, capsys):
    assert (
        main(["run", "pd-gravity", "--plant", "mujoco", "--out", str(tmp_path), "--no-plots"]) == 0
    )
    assert (
        main(["run", "adaptive-jacobian-tracking-noisy", "--plant", "mujoco", "--out", str(tmp_path)]) == 2
    )
    assert "--plant mujoco runs the chapter's arm" in capsys.readouterr().err


def test_bad_mujoco_inputs(tmp_path):
    with pytest.raises(ValueError, match="^plant: no such MuJoCo model"):
        MujocoPlant(tmp_path / "none.xml", mc.TwoLinkArm())
    with pytest.raises(ValueError, match="^integrator:"):
        MujocoPlant.two_link(integrator="leapfrog")
    with pytest.raises(ValueError, match="^plant: .* 2 degrees of freedom, its twin 7"):
        MujocoPlant(MujocoPlant.two_link().source, UrdfRobot.from_example("panda"))
    p = MujocoPlant.two_link()
    c = mc.PDGravity(mc.TwoLinkArm(), Kp=10, Kv=5)
    with pytest.raises(ValueError, match="^dt_out:"):
        simulate_mujoco(p, c, mc.Reference.setpoint([1, 1]), q0=[0, 0], t_final=1, dt_out=0.0015)


# --- hardening, round three (issue 40) ------------------------------------------------


def _ur5_unstable():
    """The UR5 under a digital PD at 1 kHz whose damping the sampled loop cannot hold
    (Kv = 60 on a wrist of small inertia): MuJoCo finds a huge qacc and resets."""
    ur5 = UrdfRobot.from_example("ur5")
    q0 = np.array([0, -1.0, 1.0, -1.0, -1.0, 0.0])
    return ur5, q0, mc.PDGravity(ur5, Kp=100.0, Kv=60.0), mc.Reference.setpoint(q0 + 0.1)


def test_a_mujoco_reset_is_a_status_with_the_sampled_loops_diagnosis(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo's default handler would write MUJOCO_LOG.TXT here
    ur5, q0, ctl, ref = _ur5_unstable()
    res = simulate_mujoco(MujocoPlant.from_urdf_robot(ur5), ctl, ref, q0=q0, t_final=1.0)
    assert res.status == "unstable_step", res.message
    assert "MuJoCo reset its state" in res.message and "spectral radius" in res.message
    assert "plant_scheme" not in res.message  # not a remedy under MuJoCo
    assert res.info["instability"]["sampled_radius"] > 1 and res.t[-1] < 0.1
    assert np.abs(res.q).max() < 10  # what was kept is before the reset, not q0 again
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_a_mujoco_reset_on_the_simulated_arm_stops_the_loop():
    from manipctl.hardware import SimulatedArm, run_on_arm

    # the torque limits keep the law's own loop stable: a 1e12 N m pulse breaks MuJoCo
    ur5, q0, _, ref = _ur5_unstable()
    ctl = mc.PDGravity(ur5, Kp=100.0, Kv=10.0)
    arm = SimulatedArm(ur5, q0=q0, pace=False,
                       disturbance=lambda t: np.array([0, 1e12 if t >= 0.1 else 0, 0, 0, 0, 0]))  # fmt: skip
    res = run_on_arm(arm, ctl, ref, duration=1.0, blend=0)
    assert res.status == "reflex" and "simulation_unstable: MuJoCo reset its state" in res.message
    assert 0.1 <= res.t[-1] < 0.2


@pytest.mark.parametrize("flag", [["--mode", "stiff"], ["--mode", "zoh", "--plant-scheme", "implicit"]])
def test_options_mujoco_does_not_take_are_refused(flag, tmp_path, capsys):
    assert main(["run", "pd-gravity", "--plant", "mujoco", *flag, "--no-plots", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--plant mujoco" in err and "takes no" in err
    assert not any(tmp_path.iterdir())
