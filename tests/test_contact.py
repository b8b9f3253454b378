"""Contact (issue 44): the compliant environment in the plant's compiled dynamics, the
force-impedance law with its momentum observer, the press scenario, bad input."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.cli import main
from manipctl.control import ForceImpedance
from manipctl.robots.contact import ENV_SIZE, Environment, contact_force, with_environment
from manipctl.robots.urdf import UrdfRobot
from manipctl.scenarios import parse_scenario

Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="module")
def panda():
    return UrdfRobot.from_example("panda")


def _force(env, x, v):
    F = np.empty(7)
    d = contact_force(np.asarray(x, float), np.asarray(v, float), env.block(np.zeros(13))[:ENV_SIZE], F)
    return d, F


def test_a_plane_pushes_out_along_its_normal_and_never_pulls():
    env = Environment(origin=(0, 0, 1.0), stiffness=2000.0, damping=50.0)
    d, F = _force(env, [0.3, -0.2, 0.99], [0, 0, -0.1])  # 1 cm in, moving in at 0.1 m/s
    assert d == pytest.approx(0.01) and np.allclose(F[:3], [0, 0, 2000 * 0.01 + 50 * 0.1]) and F[3] == F[2]
    assert np.allclose(F[4:], [0, 0, 1])  # the outward normal
    d, F = _force(env, [0, 0, 0.99], [0, 0, 1.0])  # leaving faster than the spring pushes
    assert d > 0 and np.all(F[:4] == 0)
    assert _force(env, [0, 0, 1.001], [0, 0, -1.0])[0] < 0 and np.all(_force(env, [0, 0, 1.001], [0, 0, 0])[1] == 0)
    # a tilted wall: the normal is its frame's z axis
    R = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])  # z -> world x
    wall = Environment(origin=(0.5, 0, 0), R=R, stiffness=1000.0, damping=0.0)
    d, F = _force(wall, [0.49, 0.1, 0.2], [0, 0, 0])
    assert d == pytest.approx(0.01) and np.allclose(F[:3], [10.0, 0, 0])


def test_a_bounded_plane_ends_at_its_edges_and_a_box_pushes_out_of_its_nearest_face():
    table = Environment(origin=(0.4, 0, 0.5), half=(0.1, 0.2))
    assert _force(table, [0.49, 0.19, 0.49], [0, 0, 0])[0] > 0
    assert _force(table, [0.51, 0.0, 0.49], [0, 0, 0])[0] < 0  # past the edge: no contact
    box = Environment(shape="box", origin=(0, 0, 0), half=(0.1, 0.2, 0.3), stiffness=100.0, damping=0.0)
    d, F = _force(box, [0.095, 0.0, 0.0], [0, 0, 0])  # 5 mm inside the +x face
    assert d == pytest.approx(0.005) and np.allclose(F[:3], [0.5, 0, 0])
    d, F = _force(box, [0.0, -0.19, 0.1], [0, 0, 0])  # nearest: the -y face
    assert d == pytest.approx(0.01) and np.allclose(F[:3], [0, -1.0, 0])


def test_friction_opposes_sliding_and_is_bounded_by_mu_times_the_normal_force():
    env = Environment(origin=(0, 0, 0), stiffness=1e4, damping=0.0, friction=0.4, v_s=1e-3)
    for v in ([0.05, 0, 0], [0.03, -0.04, 0], [1e-4, 0, 0]):
        d, F = _force(env, [0, 0, -0.001], v)
        ft = F[:2]
        assert F[2] == pytest.approx(10.0) and np.linalg.norm(ft) <= 0.4 * 10.0 + 1e-12
        assert ft @ np.asarray(v)[:2] < 0 and abs(ft[0] * v[1] - ft[1] * v[0]) < 1e-9
    assert np.linalg.norm(_force(env, [0, 0, -0.001], [0.05, 0, 0])[1][:2]) == pytest.approx(4.0, rel=1e-9)
    assert np.all(_force(env, [0, 0, -0.001], [0, 0, 0])[1][:2] == 0)


def test_the_contact_plant_is_the_arm_with_its_contact_torque_added(panda):
    R, x = panda.frame_pose(Q0)
    env = Environment(origin=(0.3, 0, x[2] + 0.002), half=(0.2, 0.2), stiffness=1e4, damping=80.0, friction=0.3)
    tool = np.array([0.0, 0.0, 0.01])
    plant = with_environment(panda, env, point=tool)
    rng = np.random.default_rng(3)
    for _ in range(5):
        dq, u = rng.normal(0, 0.3, 7), rng.normal(0, 5, 7)
        c = plant.contact(Q0[None], dq[None])
        J = panda.frame_jacobian(Q0, tool=(np.eye(3), tool))[:3]
        # the force from the docstring's formula, in NumPy
        xc = panda.frame_pose(Q0, tool=(np.eye(3), tool))[1]
        v = J @ dq
        d = env.origin[2] - xc[2]
        fn = max(0.0, 1e4 * d - 80.0 * v[2])
        vt = np.array([v[0], v[1], 0.0])
        ft = -0.3 * fn * np.tanh(np.linalg.norm(vt) / 1e-3) * vt / np.linalg.norm(vt)
        F = np.array([0, 0, fn]) + ft
        assert d > 0 and np.allclose(c["contact_force"][0], F, rtol=1e-10, atol=1e-10)
        assert np.allclose(c["contact_point"][0], xc) and c["normal_force"][0] == pytest.approx(fn)
        assert np.allclose(plant.forward_dynamics(Q0, dq, u), panda.forward_dynamics(Q0, dq, u + J.T @ F),
                           rtol=1e-12, atol=1e-9)  # fmt: skip
        m = c["wrist_wrench"][0, 3:]
        assert np.allclose(m, np.cross(xc - x, F))
    # out of contact, the arm itself
    clear = with_environment(panda, Environment(origin=(0, 0, 0.1), half=(0.05, 0.05)))
    dq = np.full(7, 0.2)
    assert np.array_equal(clear.forward_dynamics(Q0, dq, np.ones(7)), panda.forward_dynamics(Q0, dq, np.ones(7)))
    assert clear.as_dict()["environment"]["half"] == [0.05, 0.05]


def test_a_derived_contact_plant_keeps_its_environment(panda):
    env = Environment(origin=(0.3, 0, 0.45), half=(0.2, 0.2))
    plant = with_environment(panda, env).with_friction(viscous=0.1)
    assert type(plant).__name__ == "ContactRobot" and plant.environment == env
    assert plant.params[-1] == pytest.approx(plant.params.size - 1 - ENV_SIZE - (19 + 7 * 7))


@pytest.fixture(scope="module")
def press():
    return mc.run_scenario("fr3-press")


@pytest.fixture(scope="module")
def fr3():
    return UrdfRobot.from_example("fr3")


def test_the_compliant_plant_and_mujocos_contact_agree_on_the_press(press):
    """Same law, same gains: the built-in plant's steady force and MuJoCo's (its soft
    contact pair, solref mapped from k and c) agree within 5 %, their onsets within 10
    ms; MuJoCo's contact is the spring it was given (force over penetration = k)."""
    mj = mc.run_scenario("fr3-press", plant="mujoco")
    assert mj.status == "ok" and mj.info["contact"].startswith("MuJoCo")
    assert all(c["passed"] for c in mj.metrics["claims"].values()), mj.metrics["claims"]
    steady = [float(r.extra["normal_force"][r.t >= 2.0].mean()) for r in (press, mj)]
    assert steady[1] == pytest.approx(steady[0], rel=0.05)
    onsets = [r.metrics["claims"]["10 N +- 0.5 N within 0.5 s of contact, overshoot below 30 %"]["onset_s"]
              for r in (press, mj)]  # fmt: skip
    assert abs(onsets[1] - onsets[0]) <= 0.010
    sel = mj.t >= 2.5
    k = mj.extra["normal_force"][sel] / mj.extra["penetration"][sel]
    assert np.allclose(k, 1e4, rtol=0.01)
    # MuJoCo's force is its own, not the twin's model: the two differ where the dampers act
    twin = mc.run_scenario("fr3-press").plant.contact(mj.q, mj.dq)["normal_force"]
    assert not np.allclose(twin, mj.extra["normal_force"], atol=1e-6)


def test_the_press_holds_10_n_within_half_a_second_of_contact_with_every_claim(press):
    claims = press.metrics["claims"]
    assert all(c["passed"] for c in claims.values()), claims
    c = claims["10 N +- 0.5 N within 0.5 s of contact, overshoot below 30 %"]
    assert 0.7 < c["onset_s"] < 1.0  # 3 cm at (1 + k_f) f_d / D_f = 3.75 cm/s, from rest (and friction)
    assert c["overshoot"] < 0.3 and c["value"] <= 0.5
    f = press.extra["normal_force"]
    assert abs(f[-1] - 10.0) < 0.02 and np.all(press.extra["penetration"][: int(0.5 / 1e-3)] < 0)
    # the tangential position and the orientation held while pressing (within what the
    # joints' Coulomb friction, 0.2 N m, leaves against 100 N m/rad: 2 mrad at most)
    err = press.extra["pose_error"][-1]
    assert np.abs(err[:2]).max() < 1e-4 and np.abs(err[3:]).max() < 2e-3


@pytest.mark.parametrize("plant", ["builtin", "mujoco"])
def test_the_wipe_slides_20_cm_at_5_cm_s_within_1_n_and_2_mm(plant):
    res = mc.run_scenario("fr3-wipe", plant=plant)
    assert all(c["passed"] for c in res.metrics["claims"].values()), res.metrics["claims"]
    sel = (res.t >= 2.0) & (res.t <= 5.5)  # the cruise
    v = np.gradient(res.extra["contact_point"][:, 0], res.t)[sel]
    assert np.abs(v - 0.05).max() < 0.005  # sliding at 5 cm/s
    f = res.extra["normal_force"][sel]
    assert np.abs(f - 10.0).max() < 1.0 and np.sqrt(np.mean((f - 10.0) ** 2)) < 0.5
    assert np.abs(res.extra["pose_error"][sel, :2]).max() < 2e-3  # the tangential path error
    drag = -res.extra["contact_force"][sel, 0]  # the table's friction against the slide: mu f_n
    assert np.allclose(drag, 0.3 * res.extra["normal_force"][sel], rtol=0.05)
    assert res.extra["contact_point"][-1, 0] - res.extra["contact_point"][0, 0] == pytest.approx(0.2, abs=2e-3)


@pytest.mark.parametrize("plant", ["builtin", "mujoco"])
def test_at_the_edge_the_tank_bounds_the_fall_and_keeps_its_books(plant):
    """Off the table's edge the force task would push the tool down as long as the run
    lasts; its tank (0.55 J, the approach takes 0.45 J) empties to its floor within 2
    cm, never below it, and its energy is its initial energy less what it gave."""
    tank = mc.run_scenario("fr3-edge", plant=plant)
    bare = mc.run_scenario("fr3-edge-no-tank", plant=plant)
    for res in (tank, bare):
        assert all(c["passed"] for c in res.metrics["claims"].values()), res.metrics["claims"]
    fall = tank.metrics["claims"]["the tool travels less than 2 cm past the edge"]["value"]
    free = bare.metrics["claims"]["the tool falls more than 5 cm past the edge (what the tank prevents)"]["value"]
    assert fall < 0.02 and free > 4 * fall
    E = tank.extra["tank_energy"]
    assert E.min() >= 0.03 and E[0] == 0.55 and np.all(np.diff(E[tank.t < 0.85]) <= 1e-12)  # it pays the approach
    assert 0.4 < E[0] - E[tank.t <= 1.4][-1] < 0.5  # ~ (1 + k_f) f_d 3 cm
    # the tank funds the force alone: with it full, the press is the bare law's
    t = (tank.t > 1.2) & (tank.t < 3.5)
    assert np.allclose(tank.extra["normal_force"][t], bare.extra["normal_force"][t], atol=1e-6)


def test_a_tank_floor_above_its_initial_energy_is_refused(fr3):
    with pytest.raises(mc.InputError, match=r"^tank_floor: expected a number of joules from 0 to below the initial"):
        ForceImpedance(fr3, K=1000.0, force=10.0, tank_energy=0.5, tank_floor=0.6)
    with pytest.raises(mc.InputError, match=r"^tank_floor: a tank's floor and band need its initial energy"):
        ForceImpedance(fr3, K=1000.0, force=10.0, tank_floor=0.1)


def test_the_observer_in_the_law_reads_the_contact_torque_at_rest_in_contact(press, fr3):
    """In steady contact the observer's torque is the contact's J_p^T F (the model is
    the plant's arm exactly), and its force estimate is the contact force."""
    tau, F = press.extra["law_tau_ext_hat"][-1], press.extra["contact_force"][-1]
    J = fr3.frame_jacobian(press.q[-1])[:3]
    assert np.allclose(tau, J.T @ F, atol=0.01 * np.abs(J.T @ F).max())
    assert np.allclose(press.extra["force_hat"][-1], F, atol=0.02)
    lag = press.metrics["claims"]["the observer's force within 10 % in steady contact, its onset within 20 ms"]
    assert 0 <= lag["onset_lag_s"] <= 0.02  # K_o = 100 1/s: a 10 ms time constant


def test_without_its_integral_or_observer_gain_the_law_says_what_it_needs(panda):
    with pytest.raises(mc.InputError, match=r"^direction: expected a unit vector"):
        ForceImpedance(panda, K=1000.0, force=10.0, direction=[0, 0, -2])
    with pytest.raises(mc.InputError, match=r"^force: expected a positive number"):
        ForceImpedance(panda, K=1000.0, force=-1.0)
    with pytest.raises(mc.InputError, match=r"^xi_max: expected a number >= 0"):
        ForceImpedance(panda, K=1000.0, force=10.0, xi_max=-1)


def _press_doc(**changes):
    import tomllib
    from importlib import resources

    doc = tomllib.loads(resources.files("manipctl.scenarios").joinpath("fr3-press.toml").read_text())
    for path, value in changes.items():
        table, _, key = path.rpartition(".")
        d = doc
        for k in table.split("."):
            d = d[k]
        d[key] = value
    return doc


@pytest.mark.parametrize("path, value, message", [
    ("plant.environment.stiffness", -1.0, r"plant\.environment\.stiffness"),
    ("plant.environment.origin", [0.4, 0.0, 0.6], r"plant\.environment: the arm at q\(0\) intersects it: the "
                                                  r"contact point is 9.73 mm inside the plane"),
    ("plant.environment.half", [0.15, 0.3, 0.1], r"plant\.environment\.half: expected 2 numbers"),
    ("controller.direction", [0.0, 0.0, -0.5], r"controller\.direction|direction: expected a unit vector"),
])  # fmt: skip
def test_bad_environments_and_force_tasks_are_one_line_naming_the_field(path, value, message):
    with pytest.raises(mc.InputError, match=message):
        parse_scenario(_press_doc(**{path: value}))


def test_the_cli_says_a_bad_environment_in_one_line_and_exits_2(tmp_path, capsys):
    from importlib import resources

    text = resources.files("manipctl.scenarios").joinpath("fr3-press.toml").read_text()
    f = tmp_path / "bad.toml"
    f.write_text(text.replace("stiffness = 1e4", "stiffness = -5.0"))
    assert main(["run", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "plant.environment.stiffness" in err and "\n" not in err and "Traceback" not in err


# -- on franka-sim, a table in its scene (realtime: the server runs on the wall clock) --
@pytest.fixture
def sim_with(tmp_path):
    """start(name): franka-sim serving the FR3 with scenario name's environment on
    127.0.0.15, stopped by its PID at the end."""
    from pathlib import Path

    from manipctl.hardware import franka_sim as fs
    from manipctl.scenarios import load_scenario

    procs = []

    def start(name):
        py = fs.ensure_venv(Path(__file__).resolve().parents[1] / "build" / "franka-sim-venv")
        env = load_scenario(name).plant.as_dict()["environment"]
        mjcf = fs.write_fr3_mjcf(py, tmp_path / f"{name}.xml", env)
        assert "manipctl_environment" in mjcf.read_text() and 'solref="-' in mjcf.read_text()
        procs.append(fs.start_server(py, mjcf, host="127.0.0.15", comm_check=True, lifetime=120,
                                     log=tmp_path / f"{name}.log"))  # fmt: skip
        return "127.0.0.15"

    try:
        yield start
    finally:
        for p in procs:
            fs.stop_server(p)
            assert p.poll() is not None


@pytest.mark.realtime
def test_hw_run_of_the_press_on_franka_sim_holds_10_n_by_its_observer(sim_with, tmp_path):
    """franka-sim reports no external wrench: the law's own observer gives the force it
    holds, 10 N +- 1 N, and the table in the server's scene (its stiffness mapped as
    MujocoPlant maps it) is pressed 1 mm: k times the measured penetration, the force
    the scene's spring gives at the measured pose, is 10 N +- 1 N too."""
    from manipctl.simulate.results import SimResult

    host = sim_with("fr3-press")
    assert main(["hw", "run", "fr3-press", "--host", host, "--out", str(tmp_path / "out")]) == 0
    hw = SimResult.load(tmp_path / "out" / "fr3-press@hw-franka")
    assert hw.status == "ok" and hw.info["contact"].startswith("manipctl's contact model")
    last = hw.t >= hw.t[-1] - 1.0
    f_hat = -hw.extra["force_hat"][last] @ np.array([0.0, 0.0, -1.0])
    assert np.abs(f_hat - 10.0).max() < 1.0
    assert np.abs(1e4 * hw.extra["penetration"][last] - 10.0).max() < 1.0
    assert "tau_ext_hat" in hw.extra and "law_tau_ext_hat" in hw.extra  # the loop's observer and the law's


@pytest.mark.realtime
def test_hw_run_off_the_edge_on_franka_sim_ends_held_within_3_cm(sim_with, tmp_path):
    from manipctl.simulate.results import SimResult

    host = sim_with("fr3-edge")
    assert main(["hw", "run", "fr3-edge", "--host", host, "--out", str(tmp_path / "out")]) == 0
    hw = SimResult.load(tmp_path / "out" / "fr3-edge@hw-franka")
    assert hw.status == "ok"
    X = hw.extra["contact_point"]
    assert X[:, 0].max() > 0.45  # it went past the edge at 0.40 m
    assert 0.56027 - X[:, 2].min() < 0.03  # and fell less than 3 cm below the table's surface
    assert hw.extra["tank_energy"].min() >= 0.03


def test_hw_sim_takes_a_scenarios_environment_and_refuses_one_without(capsys):
    assert main(["hw", "sim", "--environment", "fr3-pd-gravity", "--lifetime", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--environment: expected a scenario of the FR3 with a [plant.environment]" in err and "\n" not in err
    assert main(["hw", "sim", "--environment", "fr3-press", "--scene", "/nonexistent.xml"]) == 2
    assert "--scene: no such file" in capsys.readouterr().err


def test_a_push_on_an_impedance_held_pose_is_estimated_by_the_loops_observer():
    res = mc.run_scenario("fr3-push")
    assert all(c["passed"] for c in res.metrics["claims"].values()), res.metrics["claims"]
    during = (res.t >= 1.25) & (res.t < 1.5)
    W, F = res.extra["wrench_hat"], res.extra["push_force"]
    assert np.allclose(W[during, :3], F[during], atol=0.1 * 20.0)
    assert np.abs(W[res.t < 0.99, :3]).max() < 0.5  # quiet before the push
    # the tool yields by about F / K along the push, and comes back
    dy = res.extra["pose_error"][:, 1]
    assert 0.8 * 20 / 600 < dy.max() < 1.2 * 20 / 600 and abs(dy[-1]) < 2e-3
    # the true torque is the push's J^T F at the arm's pose
    fr3 = UrdfRobot.from_example("fr3")
    i = int(np.argmax(res.t >= 1.3))
    assert np.allclose(res.extra["tau_ext"][i], fr3.frame_jacobian(res.q[i])[:3].T @ F[i])


def test_the_wrench_estimate_stays_finite_at_a_singular_pose(fr3):
    from manipctl.hardware.observer import wrench_estimate

    q = np.zeros(7)  # the arm stretched up: J loses rank
    J = fr3.frame_jacobian(q)
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-6
    tau = J[:3].T @ np.array([0.0, 5.0, 0.0])
    W = wrench_estimate(fr3, q[None], tau[None])
    assert np.all(np.isfinite(W)) and np.abs(W).max() < 100.0
    assert np.allclose(J.T @ W[0], tau, atol=0.05)  # it explains the torque


def test_a_push_after_the_run_is_refused_in_one_line():
    doc = _press_doc()
    doc["plant"].pop("environment")
    doc["plant"]["push"] = [{"force": [0, 10, 0], "start": 5.0, "duration": 0.5}]
    with pytest.raises(mc.InputError, match=r"^plant\.push\[0\]\.start: expected a time before t_final = 3 s"):
        parse_scenario(doc)


@pytest.mark.parametrize("plant", ["builtin", "mujoco"])
def test_the_admittance_press_holds_10_n_by_moving_its_virtual_position(plant):
    """The measured force moves the admittance's virtual position; the inner impedance
    tracks it: before contact it comes down at f_d / D_a = 4 cm/s, and on the table it
    stops where the force is f_d, below the surface by f_d over the two springs in
    series (the inner 3000 N/m, the table's 10 kN/m)."""
    res = mc.run_scenario("fr3-press-admittance", plant=plant)
    assert all(c["passed"] for c in res.metrics["claims"].values()), res.metrics["claims"]
    xa = res.extra["x_a"]
    v = np.gradient(xa[:, 2], res.t)[(res.t > 0.3) & (res.t < 0.7)]
    assert np.allclose(v, -10.0 / 250.0, rtol=0.05)
    depth = 0.560270 - xa[-1, 2]
    assert depth == pytest.approx(10.0 / 3000.0 + 10.0 / 1e4, rel=0.1)
    assert abs(res.extra["normal_force"][-1] - 10.0) < 0.1


def test_the_admittance_law_refuses_a_bad_gain(fr3):
    with pytest.raises(mc.InputError, match=r"^D_a: expected a number > 0 or three"):
        mc.Admittance(fr3, K=3000.0, D_a=[200, 0, 200])
    with pytest.raises(mc.InputError, match=r"^K_a: expected a number >= 0 or three"):
        mc.Admittance(fr3, K=3000.0, K_a=-1.0)
    with pytest.raises(mc.InputError, match=r"^direction: expected a unit vector"):
        mc.Admittance(fr3, K=3000.0, direction=[1, 1, 0])


def _wipe_stiffened(**tank):
    from manipctl.scenarios import load_scenario
    from manipctl.scenarios.runner import simulate_scenario

    sc = load_scenario("fr3-wipe")
    sc.controller_args = {**sc.controller_args, "K": [2000, 2000, 2000, 100, 100, 100],
                          "K_to": [5000, 5000, 2000, 100, 100, 100], "ramp": [2.5, 3.5], **tank}  # fmt: skip
    return simulate_scenario(sc)


def test_a_stiffness_schedule_is_paid_by_the_tank_or_waits():
    """Raising the tangential stiffness from 2000 to 5000 N/m mid-wipe stores energy in
    the spring: a tank with enough left pays it (the share sigma reaches 1, the friction's
    drag then leaves 1 mm instead of 2.4 mm); a tank near its floor does not, and the
    schedule waits. Both keep their books and their floor."""
    rich = _wipe_stiffened(tank_energy=0.6, tank_floor=0.03, tank_band=0.02)
    poor = _wipe_stiffened(tank_energy=0.47, tank_floor=0.03, tank_band=0.02)
    free = _wipe_stiffened()  # no tank: the schedule as it is
    assert rich.extra["stiffness_share"][-1] > 0.999 and free.extra["stiffness_share"][-1] > 0.999
    assert poor.extra["stiffness_share"][-1] < 0.2
    i, j = int(np.argmax(rich.t >= 2.4)), int(np.argmax(rich.t >= 4.0))
    assert abs(rich.extra["pose_error"][j, 0]) < 0.5 * abs(rich.extra["pose_error"][i, 0])
    from manipctl.scenarios.claims import KINDS

    books = KINDS["tank_books"](kind="tank_books")
    for res in (rich, poor):
        rec = books.evaluate(None, res, {})
        assert rec["passed"], rec
    paid = rich.extra["tank_energy"][int(np.argmax(rich.t >= 2.45))] - rich.extra["tank_energy"][j]
    assert 0 < paid < 0.02  # 1/2 e^T (K_to - K) e over the ramp: millijoules


def test_a_stiffness_schedule_needs_its_target_and_an_ordered_ramp(fr3):
    with pytest.raises(mc.InputError, match=r"^ramp: a stiffness schedule needs the stiffness it goes to"):
        ForceImpedance(fr3, K=1000.0, force=10.0, ramp=[1.0, 2.0])
    with pytest.raises(mc.InputError, match=r"^ramp: expected 0 <= t0 < t1"):
        ForceImpedance(fr3, K=1000.0, force=10.0, K_to=2000.0, ramp=[2.0, 1.0])


def test_the_admittance_with_a_tank_stops_near_the_edge_and_keeps_its_books():
    """The tank wraps the admittance's force setpoint as it does the force task: off the
    edge of fr3-edge's table the virtual position, and the tool, stop 1.2 cm past it (9.6
    cm and falling without); the books balance and the floor holds."""
    import tomllib
    from importlib import resources

    from manipctl.scenarios.claims import KINDS
    from manipctl.scenarios.runner import simulate_scenario

    doc = tomllib.loads(resources.files("manipctl.scenarios").joinpath("fr3-edge.toml").read_text())
    ctrl = {"law": "admittance", "K": [5000, 5000, 3000, 100, 100, 100], "D_a": [200, 200, 250],
            "K_a": [5000, 5000, 0], "force": 10.0, "D_ns": 2.0}  # fmt: skip
    falls = {}
    for tank in (True, False):
        c = {**ctrl, **({"tank_energy": 0.4, "tank_floor": 0.03, "tank_band": 0.02} if tank else {})}
        sc = parse_scenario({**doc, "name": "edge-admittance", "controller": c})
        res = simulate_scenario(sc)
        assert res.status == "ok"
        falls[tank] = KINDS["contact_loss"](kind="contact_loss", travel=0.02).evaluate(sc, res, {})["value"]
        if tank:
            books = KINDS["tank_books"](kind="tank_books").evaluate(sc, res, {})
            assert books["passed"] and books["tank_min_j"] >= 0.03, books
    assert falls[True] < 0.02 and falls[False] > 4 * falls[True]
