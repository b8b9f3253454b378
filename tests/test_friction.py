"""Joint friction and rotor inertia (issue 26): in the kernels (against Pinocchio's
armature and the regressor's own identities), in identification (the issue's
simulated Panda and UR5 data), and what bad input gets."""

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from manipctl import identification as ident
from manipctl.cli import main
from manipctl.errors import InputError
from manipctl.robots.urdf import UrdfRobot

#: the issue's sizes: Coulomb levels of 0.2-0.6 N m (Gaz et al. 2019), viscous alike
PANDA_FC = [0.55, 0.45, 0.6, 0.5, 0.35, 0.3, 0.2]
PANDA_FV = [0.6, 0.5, 0.55, 0.45, 0.3, 0.35, 0.2]
UR5_FC = [0.6, 0.55, 0.5, 0.3, 0.25, 0.2]
UR5_FV = [0.6, 0.55, 0.5, 0.3, 0.25, 0.2]




def test_rotor_inertia_is_on_the_diagonal_as_in_pinocchio(panda, rng):
    Ia = rng.uniform(0.05, 0.3, panda.n)
    arm = panda.with_friction(armature=Ia, coulomb=0.4, stribeck=0.1)
    model = pin.Model(panda._pin_model)  # a copy
    model.armature = Ia
    data = model.createData()
    for _ in range(10):
        q, dq, u = rng.uniform(-1, 1, (3, panda.n))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.allclose(arm.inertia(q), M, rtol=0, atol=1e-12)
        assert np.allclose(arm.inertia(q) - panda.inertia(q), np.diag(Ia), rtol=0, atol=1e-13)
        # the articulated-body algorithm with the rotor in D_j and the dry friction in
        # the bias: forward dynamics inverts M ddq + bias
        ddq = arm.forward_dynamics(q, dq, u)
        assert np.allclose(arm.inertia(q) @ ddq + arm.bias(q, dq), u, rtol=0, atol=1e-12)
        assert np.allclose(arm.inverse_dynamics(q, dq, ddq), u, rtol=0, atol=1e-12)
        dry = arm.bias(q, dq) - panda.bias(q, dq)
        assert np.allclose(dry, arm.joint_friction(dq), rtol=0, atol=1e-13)
        level = 0.4 + 0.1 * np.exp(-((dq / 0.1) ** 2))
        assert np.allclose(dry, level * np.tanh(dq / 0.05), rtol=0, atol=1e-13)
        # the dry friction only dissipates
        assert np.all(dry * dq >= 0)
    # none by default: the same kernels' numbers as before
    q, dq, u = rng.uniform(-1, 1, (3, panda.n))
    assert np.array_equal(panda.with_friction().forward_dynamics(q, dq, u), panda.forward_dynamics(q, dq, u))


@pytest.mark.parametrize("kind", ["standard", "base"])
@pytest.mark.parametrize("armature", [False, True])
def test_the_friction_columns_are_the_inverse_dynamics(panda, rng, kind, armature):
    arm = panda.with_friction(coulomb=PANDA_FC, viscous=PANDA_FV, armature=0.1 if armature else 0.0)
    model = arm.parametrized(kind, friction=True, armature=armature)
    assert model.p_d == (11 + 1 + armature) * 7 if kind == "standard" else model.p_d < (12 + armature) * 7
    for _ in range(5):
        q, dq, ddq, dq_r, s = rng.uniform(-1, 1, (5, panda.n))
        Y = model.regressor(q, dq, dq, ddq)
        assert np.allclose(Y @ model.dynamic_params, arm.inverse_dynamics(q, dq, ddq), rtol=0, atol=1e-11)
        # the adaptive laws' products equal the explicit regressor's (Coulomb column
        # sign(dq) from the measured dq, rotor column ddq_r)
        Y = model.regressor(q, dq, dq_r, ddq)
        tau, w = model.regressor_products(q, dq, dq_r, ddq, model.dynamic_params, s)
        assert np.allclose(tau, Y @ model.dynamic_params, rtol=0, atol=1e-11)
        assert np.allclose(w, Y.T @ s, rtol=0, atol=1e-11)
    # without the columns the laws see no friction (the standard 11 n, as before)
    plain = arm.parametrized("standard")
    assert plain.p_d == 77


def test_the_urdf_friction_is_the_coulomb_level(tmp_path):
    src = open(UrdfRobot.two_link().info["source"]).read()
    assert src.count('<dynamics damping="1"/>') == 2 and "friction" not in src
    path = tmp_path / "two_link_friction.urdf"
    path.write_text(src.replace('<dynamics damping="1"/>', '<dynamics damping="0.3" friction="0.7"/>'))
    arm = UrdfRobot.from_urdf(path, tip="tip", task="xz")
    assert np.allclose(arm.friction["coulomb"], 0.7) and np.allclose(arm.friction["viscous"], 0.3)
    assert np.allclose(arm.joint_friction(np.array([1.0, -1.0])), [0.7 * np.tanh(20), -0.7 * np.tanh(20)])


@pytest.mark.parametrize("kw,field", [
    ({"coulomb": -0.1}, "friction.coulomb: expected values >= 0"),
    ({"viscous": [0.1] * 6 + [-1]}, "friction.viscous: expected values >= 0, got -1 at joint 7"),
    ({"armature": "x"}, "friction.armature: expected a number or 7 numbers"),
    ({"v_s": 0}, "friction.v_s: expected velocities > 0 rad/s, got 0 at joint 1"),
    ({"coulomb": [0.1, 0.2]}, "friction.coulomb: expected a number or 7 numbers"),
])  # fmt: skip
def test_bad_friction_is_one_line_naming_the_field(panda, kw, field):
    with pytest.raises(InputError, match=field.replace("(", r"\(")) as err:
        panda.with_friction(**kw)
    assert "\n" not in str(err.value)


def _data(robot, name, fc, fv, seed=1):
    plant = robot.with_friction(coulomb=fc, viscous=fv)
    meas, _ = ident.simulate_experiment(plant, ident.shipped_excitation(name), t_final=20.0, seed=seed)
    val, _ = ident.simulate_experiment(plant, ident.random_excitation(robot, seed=5), t_final=10.0,
                                       seed=seed + 100)  # fmt: skip
    return plant, meas, val


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_coulomb_identification_recovers_the_friction_and_predicts(name, request, tmp_path):
    robot = request.getfixturevalue(name)
    fc, fv = (PANDA_FC, PANDA_FV) if name == "panda" else (UR5_FC, UR5_FV)
    plant, meas, val = _data(robot, name, fc, fv)
    viscous = ident.identify(meas, robot, validation=val)
    res = ident.identify(meas, robot, validation=val, friction="coulomb")
    for row, c, v in zip(res.friction_table(), fc, fv, strict=True):
        assert abs(row["coulomb"] / c - 1) < 0.05, row
        assert abs(row["viscous"] / v - 1) < 0.05, row
        assert row["coulomb_std"] < 0.02 * c  # and said with its standard deviation
    for key in ("base", "consistent"):
        per_joint = np.array(res.validation[key]["relative_rms_error_per_joint"])
        assert res.validation[key]["relative_rms_error"] < 0.015 and per_joint.max() < 0.05
    # viscous friction alone leaves the Coulomb part in the residual: some joint misses
    # by more than 5 % of its RMS torque (the note gives the numbers)
    assert max(viscous.validation["base"]["relative_rms_error_per_joint"]) > 0.05
    assert viscous.validation["base"]["relative_rms_error"] > 3 * res.validation["base"]["relative_rms_error"]
    # the identified robot carries the friction into inverse_dynamics
    model = ident.load_identified(res.save(tmp_path / "id"))
    assert np.allclose(model.friction["coulomb"], [r["coulomb_consistent"] for r in res.friction_table()])
    q, dq, ddq = val.q[3000], np.full(robot.n, 0.3), np.zeros(robot.n)
    truth = plant.inverse_dynamics(q, dq, ddq)
    assert np.abs(model.inverse_dynamics(q, dq, ddq) - truth).max() < 0.05 * np.abs(truth).max()


def test_identify_cli_friction_writes_the_table(ur5, tmp_path, capsys):
    _, meas, val = _data(ur5, "ur5", UR5_FC, UR5_FV, seed=3)
    meas.to_csv(tmp_path / "data.csv")
    val.to_csv(tmp_path / "val.csv")
    out = tmp_path / "id"
    assert main(["identify", str(tmp_path / "data.csv"), "--robot", "ur5", "--validate",
                 str(tmp_path / "val.csv"), "--friction", "coulomb", "--out", str(out)]) == 0  # fmt: skip
    doc = json.loads((out / "identified.json").read_text())
    assert [r["joint"] for r in doc["friction"]] == list(ur5.joint_names)
    assert all(abs(r["coulomb"] / c - 1) < 0.05 for r, c in zip(doc["friction"], UR5_FC, strict=True))
    assert "## Joint friction" in (out / "report.md").read_text()
    capsys.readouterr()
    # bad input: a friction kind, and data with another joint count
    with pytest.raises(SystemExit) as exit_:
        main(["identify", str(tmp_path / "data.csv"), "--robot", "ur5", "--friction", "dry"])
    assert exit_.value.code == 2 and "--friction: invalid choice: 'dry'" in capsys.readouterr().err
    assert main(["identify", str(tmp_path / "data.csv"), "--robot", "panda"]) == 2
    err = capsys.readouterr().err
    assert "7 joints" in err and "has 6" in err and err.count("\n") == 1


def test_slotine_li_with_friction_columns_tracks_5x_better_and_v_never_rises():
    from manipctl.scenarios import load_scenario
    from manipctl.scenarios.runner import run_scenario

    res = run_scenario("panda-friction-tracking")
    claims = res.metrics["claims"]
    assert all(c["passed"] for c in claims.values()), claims
    versus = next(c for name, c in claims.items() if "5x" in name)  # threshold: 0.2 x the other's
    assert versus["value"] < versus["threshold"] and versus["threshold"] > 0
    assert np.diff(res.V).max() <= 1e-6 * np.abs(res.V).max()
    sc = load_scenario("panda-friction-tracking")
    # the law's truth is the plant in its columns: bodies, Fv, then Fc
    truth = sc.plant.dynamic_params_like(sc.model)
    assert truth.shape == (84,) and np.allclose(truth[70:], PANDA_FV + PANDA_FC)
    cols = sc.model.friction_columns()
    assert np.array_equal(cols, np.arange(70, 84))
    hat = res.states["theta_hat"]
    assert np.all(hat[:, cols] >= 0)  # the projection keeps the friction >= 0
    # the Coulomb estimates approach the plant's: the error has fallen by more than half
    err = np.abs(hat[:, 77:84] - PANDA_FC)
    assert err[-1].sum() < 0.5 * err[0].sum()


@pytest.mark.parametrize("old,new,message", [
    ("coulomb = [0.55,", "coulomb = [-0.55,",
     "plant.friction.coulomb: expected a number >= 0, or one per joint, got -0.55 at joint 1"),
    ('columns = ["coulomb"]', 'columns = ["dry"]',
     "model.columns[0]: expected one of 'coulomb' or 'armature', got 'dry'"),
    ("projection = { friction = [0, 5] }", "projection = { friction = [5, 0] }",
     "controller.projection.friction: expected [low, high] with low < high"),
    ("L_friction = 50\n", "L_friction = -1\n", "controller.L_friction: expected a positive number, got -1"),
])  # fmt: skip
def test_bad_friction_scenarios_are_one_line(run_changed, old, new, message):
    code, err = run_changed("panda-friction-tracking", old, new)
    assert code == 2 and message in err and err.count("\n") == 1


def test_mujoco_takes_the_friction_and_the_rotor_inertia(panda, tmp_path):
    import mujoco as mj

    from manipctl.simulate.mujoco_plant import MujocoPlant

    arm = panda.with_friction(coulomb=0.5, viscous=0.1, armature=0.1)
    mp = MujocoPlant.from_urdf_robot(arm, workdir=tmp_path)  # its URDF as MuJoCo read it stays
    assert np.allclose(mp.model.dof_frictionloss, 0.5) and np.allclose(mp.model.dof_armature, 0.1)
    assert np.allclose(mp.model.dof_damping, 0.1)
    q = np.array([0, -0.3, 0, -2.2, 0, 2.0, 0.8])
    assert np.allclose(mp.inertia(q), arm.inertia(q), rtol=0, atol=1e-12)  # the rotor: the same model
    # the constants MuJoCo derives from the inertia are those of a model compiled with the
    # rotor inertia (mj_setConst after the armature is set)
    spec = mj.MjSpec.from_file(mp.source)
    for j in spec.joints:
        j.armature = 0.1
    assert np.allclose(mp.model.dof_invweight0, spec.compile().dof_invweight0, rtol=1e-9)
    # the dry friction: a different model (the docstring's numbers): under gravity held and
    # 0.25 N m more on the wrist, manipctl's joint creeps at v_s artanh(0.5); MuJoCo's too, by
    # its soft constraint, which below the bound Fc is a damping b d / ((1 - d) invweight0),
    # b = 2 / (solimp dmax * solref timeconst), d = solimp d0
    m, d = mp.model, mp.data
    d.qpos[:] = q
    m.opt.timestep = 1e-3
    speeds = []
    for _ in range(2000):
        d.qfrc_applied[:] = arm.gravity(d.qpos.copy()) + np.eye(7)[6] * 0.25
        mj.mj_step(m, d)
        speeds.append(d.qvel[6])
    (timeconst, _), (d0, dmax) = m.dof_solref[6], m.dof_solimp[6][:2]
    soft = 2 / (dmax * timeconst) * d0 / ((1 - d0) * m.dof_invweight0[6])
    assert np.mean(speeds[-500:]) == pytest.approx(0.25 / (0.1 + soft), rel=0.02)
    y, h = np.concatenate([q, np.zeros(7)]), 1e-3

    def f(y):
        u = arm.gravity(y[:7]) + np.eye(7)[6] * 0.25
        return np.concatenate([y[7:], arm.forward_dynamics(y[:7], y[7:], u)])

    for _ in range(2000):
        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + f(y + h * k3))
    # the creep: Fv dq + Fc tanh(dq / v_s) = 0.25
    creep = y[13]
    assert abs(0.1 * creep + 0.5 * np.tanh(creep / 0.05) - 0.25) < 1e-3
    with pytest.raises(InputError, match="MuJoCo has no Stribeck"):
        MujocoPlant.from_urdf_robot(arm.with_friction(stribeck=0.1))


def test_an_arm_seen_by_a_camera_keeps_its_friction(rng):
    from manipctl.robots.visual_arm import Camera, VisualArm

    arm = UrdfRobot.planar([0.3, 0.25]).with_friction(coulomb=[0.4, 0.2], armature=0.05)
    seen = VisualArm(arm, Camera.looking_at([0.3, 0.2, 0.0], 1.0, 0.1))
    for _ in range(3):
        q, dq, u = rng.uniform(-1, 1, (3, 2))
        ddq = seen.forward_dynamics(q, dq, u)
        assert np.allclose(seen.inverse_dynamics(q, dq, ddq), u, rtol=0, atol=1e-12)
        assert np.allclose(seen.joint_friction(dq), arm.joint_friction(dq), rtol=0, atol=0)


# -- the Coulomb edge: data made by Pinocchio alone ---------------------------------

def _pinocchio_panda():
    """The Panda of example-robot-data in Pinocchio, its fingers locked."""
    import sysconfig
    from pathlib import Path

    path = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots" \
        / "panda_description/urdf/panda.urdf"  # fmt: skip
    model = pin.buildModelFromUrdf(str(path))
    lock = [model.getJointId(name) for name in ("panda_finger_joint1", "panda_finger_joint2")]
    return pin.buildReducedModel(model, lock, pin.neutral(model))


def _edge_data(edge: float, t0: float, T: float, seed: int):
    """The shipped Panda excitation (its sine terms evaluated here) slowed 4x, so that
    the joints dwell near zero velocity, where the edge shows; the torque is
    Pinocchio's rnea plus Fv dq + Fc tanh(dq / edge), then 0.01 N m of noise."""
    import tomllib
    from importlib import resources

    doc = tomllib.loads((resources.files("manipctl") / "excitations" / "panda.toml").read_text())
    slow = 0.25
    t = np.arange(t0, t0 + T, 1e-3)
    q = np.tile(np.asarray(doc["reference"]["offset"]), (t.size, 1))
    dq, ddq = np.zeros_like(q), np.zeros_like(q)
    for term in doc["reference"]["terms"]:
        a, w, ph = (np.asarray(term[k]) for k in ("amp", "omega", "phase"))
        arg = np.outer(slow * t, w) + ph
        q += a * np.sin(arg)
        dq += slow * a * w * np.cos(arg)
        ddq -= slow**2 * a * w**2 * np.sin(arg)
    if t0 == 0:
        assert np.allclose(q[0], doc["excitation"]["q_start"], atol=1e-12)  # the series read right
    model = _pinocchio_panda()
    data = model.createData()
    u = np.array([pin.rnea(model, data, q[i], dq[i], ddq[i]) for i in range(t.size)])
    u += np.asarray(PANDA_FV) * dq + np.asarray(PANDA_FC) * np.tanh(dq / edge)
    rng = np.random.default_rng(seed)
    return ident.Recording.from_arrays(t - t0, q, u + rng.normal(0, 0.01, u.shape), source=f"edge {edge}")


@pytest.mark.parametrize("edge", [0.01, 0.1])
def test_the_coulomb_width_is_fitted_per_joint_whatever_the_edge(panda, edge, tmp_path):
    """Issue 40: with the default width (0.05 rad/s) a sharp or a wide edge leaves a
    joint's held-out torque off by more than 5 %; fitted per joint, every joint is
    within 5 %, the widths found are the edge, and the identified robot carries them."""
    meas, val = _edge_data(edge, 0.0, 20.0, 1), _edge_data(edge, 20.0, 10.0, 2)
    fixed = ident.identify(meas, panda, validation=val, friction="coulomb", coulomb_width=0.05)
    res = ident.identify(meas, panda, validation=val, friction="coulomb")
    worst = lambda r: max(r.validation["base"]["relative_rms_error_per_joint"])  # noqa: E731
    assert worst(fixed) > 0.05
    assert worst(res) <= 0.05
    assert max(res.validation["consistent"]["relative_rms_error_per_joint"]) <= 0.05
    table = res.friction_table()
    # the widths are the edge seen through the 10 Hz zero-phase filter: within 15 %
    assert all(abs(row["coulomb_width"] / edge - 1) < 0.15 for row in table), table
    assert all(abs(row["coulomb"] / c - 1) < 0.05 for row, c in zip(table, PANDA_FC, strict=True)), table
    model = ident.load_identified(res.save(tmp_path / "id"))
    assert np.allclose(model.friction["v_s"], [row["coulomb_width"] for row in table])
    dq = np.linspace(-3, 3, 7) * edge
    truth = np.asarray(PANDA_FC) * np.tanh(dq / edge)
    assert np.abs(model.joint_friction(dq) - truth).max() < 0.05 * max(PANDA_FC)


def test_the_report_gives_the_width_and_a_fixed_width_is_kept(tmp_path, capsys):
    meas = _edge_data(0.01, 0.0, 30.0, 3)  # 22.5 s fitted: each joint turns often enough
    meas.to_csv(tmp_path / "data.csv")
    out = tmp_path / "id"
    assert main(["identify", str(tmp_path / "data.csv"), "--robot", "panda", "--friction", "coulomb",
                 "--out", str(out)]) == 0  # fmt: skip
    report = (out / "report.md").read_text()
    assert "Coulomb width v_s of tanh(dq / v_s), fitted per joint" in report
    doc = json.loads((out / "identified.json").read_text())
    assert all(abs(r["coulomb_width"] / 0.01 - 1) < 0.15 for r in doc["friction"]), doc["friction"]
    assert main(["identify", str(tmp_path / "data.csv"), "--robot", "panda", "--friction", "coulomb",
                 "--coulomb-width", "0.05", "--out", str(tmp_path / "fixed")]) == 0  # fmt: skip
    doc = json.loads((tmp_path / "fixed" / "identified.json").read_text())
    assert [r["coulomb_width"] for r in doc["friction"]] == [0.05] * 7
    capsys.readouterr()
    assert main(["identify", str(tmp_path / "data.csv"), "--robot", "panda", "--coulomb-width", "0.05"]) == 2
    assert "--coulomb-width: goes with --friction coulomb" in capsys.readouterr().err
    # the API: a width per joint is kept as given; bad ones are one line naming the field
    res = ident.identify(meas, UrdfRobot.from_example("panda"), friction="coulomb", coulomb_width=np.full(7, 0.02))
    assert [r["coulomb_width"] for r in res.friction_table()] == [0.02] * 7
    for kw, field in (({"coulomb_width": 0.05}, "coulomb_width: goes with friction='coulomb'"),
                      ({"friction": "coulomb", "coulomb_width": "wide"}, "coulomb_width: expected 'fit'"),
                      ({"friction": "coulomb", "coulomb_width": [0.1, -1]}, "friction.v_s: expected a number or 7")):
        with pytest.raises(InputError, match=re.escape(field)):
            ident.identify(meas, UrdfRobot.from_example("panda"), **kw)
