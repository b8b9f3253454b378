"""Payloads (issue 26, items 4 and 5): an arm carrying one (against Pinocchio), its
identification on the issue's simulated Panda data, the payload file and the
vendors' forms, and what bad input gets."""

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from manipctl import identification as ident
from manipctl.cli import main
from manipctl.errors import InputError

MASS, COM = 1.5, np.array([0.03, -0.02, 0.08])  # kg; m in the TCP frame, off the TCP
INERTIA = np.array([[0.004, 0.0003, 0.0], [0.0003, 0.005, -0.0002], [0.0, -0.0002, 0.003]])



@pytest.fixture(scope="module")
def carrying(panda):
    return panda.with_payload(MASS, COM, INERTIA)


@pytest.fixture(scope="module")
def data(carrying, tmp_path_factory):
    meas, _ = ident.simulate_experiment(carrying, ident.shipped_excitation("panda"), t_final=20.0, seed=1)
    path = tmp_path_factory.mktemp("payload") / "data.csv"
    meas.to_csv(path)
    return meas, path


@pytest.mark.parametrize("frame", [None, "panda_link8"])
def test_an_arm_carrying_a_payload_is_pinocchio_s(panda, rng, frame):
    arm = panda.with_payload(MASS, COM, INERTIA, frame=frame)
    model = pin.Model(panda._pin_model)
    f = model.frames[model.getFrameId(frame or "panda_hand_tcp")]
    model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + f.placement.act(pin.Inertia(MASS, COM, INERTIA))
    data = model.createData()
    for _ in range(10):
        q, dq, ddq = rng.uniform(-1, 1, (3, panda.n))
        expected = pin.rnea(model, data, q, dq, ddq) + arm.damping(q) @ dq  # (rnea has no damping)
        assert np.allclose(arm.inverse_dynamics(q, dq, ddq), expected, rtol=0, atol=1e-11)
    assert arm.info["payload"]["mass"] == MASS


def test_payload_identification_recovers_mass_and_com(panda, carrying, data):
    meas, _ = data
    pl = ident.identify_payload(meas, panda)
    assert abs(pl.mass / MASS - 1) < 0.02
    assert np.abs(pl.com - COM).max() < 5e-3
    assert np.abs(pl.inertia - INERTIA).max() < 1e-3
    # physically consistent: inertia about the centre of mass positive definite, triangle
    w = np.linalg.eigvalsh(pl.inertia)
    assert pl.mass > 0 and w[0] > 0 and w[2] <= w[0] + w[1]
    # the standard deviations are of the errors' size (within a generous factor)
    assert 0 < pl.mass_std < 0.01 * MASS and np.all(pl.com_std < 1e-3)
    assert abs(pl.mass - MASS) < 6 * pl.mass_std + 1e-6
    # the estimate loaded into a model: the arm with that payload predicts the plant
    back = panda.with_payload(pl.mass, pl.com, pl.inertia)
    q = meas.q[4000]
    assert np.abs(back.gravity(q) - carrying.gravity(q)).max() < 0.01 * np.abs(carrying.gravity(q)).max()


def test_identify_payload_cli_writes_the_file_and_the_vendor_forms(panda, data, tmp_path, capsys):
    _, path = data
    out = tmp_path / "pl"
    assert main(["identify", str(path), "--robot", "panda", "--payload", "--out", str(out),
                 "--export", "ur"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    doc = json.loads((out / "payload.json").read_text())
    assert doc["frame"] == "panda_hand_tcp" and abs(doc["mass"] / MASS - 1) < 0.02
    assert np.abs(np.array(doc["com"]) - COM).max() < 5e-3
    assert np.asarray(doc["inertia"]).shape == (3, 3)
    found = re.search(r"set_target_payload\(([0-9.]+), \[([^]]*)\], \[([^]]*)\]\)", text)
    assert found and abs(float(found.group(1)) - doc["mass"]) < 1e-3
    assert np.allclose([float(x) for x in found.group(2).split(",")], doc["com"], atol=1e-5)
    I = np.asarray(doc["inertia"])  # UR's order: Ixx, Iyy, Izz, Ixy, Ixz, Iyz
    assert np.allclose([float(x) for x in found.group(3).split(",")],
                       [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]], rtol=1e-5, atol=1e-9)  # fmt: skip
    loaded = ident.load_payload(out)
    assert loaded["frame"] == "panda_hand_tcp" and loaded["inertia"].shape == (3, 3)
    # Franka's setLoad: the flange frame, the inertia column-major
    assert main(["identify", str(path), "--robot", "panda", "--payload", "--frame", "panda_link8",
                 "--export", "franka"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    found = re.search(r"robot.setLoad\(([0-9.]+), \{([^}]*)\}, \{([^}]*)\}\)", text)
    assert found and abs(float(found.group(1)) / MASS - 1) < 0.02 and "frame panda_link8" in text
    # the centre of mass in the flange frame: the TCP is 0.1034 m beyond it along z
    com = np.array([float(x) for x in found.group(2).split(",")])
    j, R, t = panda.frame_placement("panda_hand_tcp")
    _, R8, t8 = panda.frame_placement("panda_link8")
    assert np.abs(com - R8.T @ (t + R @ COM - t8)).max() < 5e-3


def test_payload_on_a_model_from_an_earlier_identification(panda, data, tmp_path, capsys):
    meas, path = data
    # the arm's model identified beforehand (from data without the payload)
    free, _ = ident.simulate_experiment(panda, ident.shipped_excitation("panda"), t_final=20.0, seed=2)
    ident.identify(free, panda).save(tmp_path / "arm")
    assert main(["identify", str(path), "--robot", "panda", "--payload", "--model", str(tmp_path / "arm"),
                 "--out", str(tmp_path / "pl")]) == 0  # fmt: skip
    doc = json.loads((tmp_path / "pl" / "payload.json").read_text())
    assert abs(doc["mass"] / MASS - 1) < 0.02 and np.abs(np.array(doc["com"]) - COM).max() < 5e-3


@pytest.mark.parametrize("args,message", [
    (["--payload", "--frame", "panda_link0"], "frame: 'panda_link0' is on the fixed base"),
    (["--payload", "--frame", "nowhere"], "frame: no frame named 'nowhere'"),
    (["--export", "ur"], "--export: goes with --payload"),
])  # fmt: skip
def test_bad_payload_input_is_one_line(data, capsys, args, message):
    _, path = data
    assert main(["identify", str(path), "--robot", "panda", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_bad_payloads_name_the_field(panda):
    for kw, msg in (({"mass": -1, "com": COM}, "payload.mass: expected a mass > 0"),
                    ({"mass": 1, "com": [0, 0]}, "payload.com: expected 3 finite numbers"),
                    ({"mass": 1, "com": COM, "inertia": np.diag([1.0, 0.1, 0.1])}, "payload.inertia")):
        with pytest.raises(InputError, match=msg):
            panda.with_payload(**kw)
    with pytest.raises(InputError, match="decimate: expected a positive integer"):
        ident.identify_payload(ident.Recording.from_arrays(np.arange(100) * 1e-3, np.zeros((100, 7)),
                                                           np.zeros((100, 7))), panda, decimate=0)  # fmt: skip
    with pytest.raises(InputError, match="robot: payload identification needs a URDF robot"):
        from manipctl.robots.two_link import TwoLinkArm

        ident.identify_payload(ident.Recording.from_arrays(np.arange(100) * 1e-3, np.zeros((100, 2)),
                                                           np.zeros((100, 2))), TwoLinkArm())  # fmt: skip


def test_the_payload_regressor_is_the_arm_carrying_it(panda, rng):
    from manipctl.references import Reference

    arm = panda.with_friction(coulomb=0.3, armature=0.1)  # the known arm's own friction stays in
    carrying = arm.with_payload(MASS, COM, INERTIA)
    model = arm.parametrized("payload")
    assert model.p_d == 10 and np.array_equal(model.dynamic_params, np.zeros(10))
    phi = carrying.dynamic_params_like(model)
    assert np.allclose(phi[:4], [MASS, *(MASS * COM)])
    full = carrying.parametrized("standard", friction=True, armature=True)
    for _ in range(5):
        q, dq, dq_r, ddq_r, s = rng.uniform(-1, 1, (5, panda.n))
        tau, w = model.regressor_products(q, dq, dq_r, ddq_r, phi, s)
        expected, _ = full.regressor_products(q, dq, dq_r, ddq_r, full.dynamic_params, s)
        assert np.allclose(tau, expected, rtol=0, atol=1e-12)
        Y = model.regressor(q, dq, dq_r, ddq_r)  # the payload's 10 columns (the arm's torque apart)
        tau0, _ = model.regressor_products(q, dq, dq_r, ddq_r, np.zeros(10), s)
        assert np.allclose(tau - tau0, Y @ phi, rtol=0, atol=1e-12)
        assert np.allclose(w, Y.T @ s, rtol=0, atol=1e-12)
    # the reference's clock shifted: r'(t) = r(t + t0)
    ref = Reference(np.ones(3), slope=[0.1, 0, 0], terms=[([0.2, 0.1, 0.3], [1.0, 2.0, 0.5], [0, 1, 2])])
    for t in (0.0, 0.37, 4.2):
        assert np.allclose(ref.shifted(10.0)(t), ref(t + 10.0), rtol=0, atol=1e-12)


def test_online_payload_adaptation_recovers_the_mass_and_the_tracking(tmp_path):
    from manipctl.scenarios.runner import run_scenario
    from manipctl.simulate.results import SimResult

    res = run_scenario("panda-payload-pickup")
    claims = res.metrics["claims"]
    assert all(c["passed"] for c in claims.values()), claims
    hat = res.states["theta_hat"]
    assert abs(hat[-1, 0] / 2.0 - 1) < 0.05
    # one sample per grid time across the pickup; V jumps there and nowhere else
    assert np.allclose(np.diff(res.t), 0.01)
    (b,) = res.info["segment_starts"]
    assert res.t[b] == pytest.approx(10.0)
    rises = np.diff(res.V)
    assert rises[b - 1] > 0 and np.delete(rises, b - 1).max() <= 1e-6 * res.V[0]
    e = np.linalg.norm(res.q - res.pos_d, axis=1)
    before = np.sqrt(np.mean(e[(res.t >= 5) & (res.t < 10)] ** 2))
    after = np.sqrt(np.mean(e[res.t >= 25] ** 2))
    peak = e[(res.t >= 10) & (res.t < 12)].max()
    assert after < before < peak  # the pickup disturbs, the adaptation recovers
    back = SimResult.load(res.save(tmp_path / "run"))
    assert np.array_equal(back.t, res.t) and back.info["segment_starts"] == [b]


@pytest.mark.parametrize("old,new,message", [
    ("time = 10.0", "time = 40.0", "plant.pickup.time: expected a time before t_final = 30 s, got 40"),
    ("mass = 2.0", "mass = -2.0", "plant.pickup.mass: expected a positive number, got -2"),
    ("com = [0.01, -0.01, 0.06]", "com = [0.01, 0.06]", "plant.pickup.com: expected 3 finite numbers"),
    ("inertia = [[0.01, 0, 0]", "inertia = [[0.01, 0]", "plant.pickup.inertia: expected a symmetric 3 x 3 matrix"),
])  # fmt: skip
def test_bad_pickups_are_one_line(run_changed, old, new, message):
    code, err = run_changed("panda-payload-pickup", old, new)
    assert code == 2 and message in err and err.count("\n") == 1


def test_two_payloads_are_recorded_as_one_body(panda, rng):
    both = panda.with_payload(MASS, COM, INERTIA).with_payload(0.5, [0.0, 0.0, 0.02], frame="panda_link8")
    rec = both.info["payload"]
    assert rec["frame"] == "panda_link8" and rec["mass"] == pytest.approx(MASS + 0.5)
    # the record is the truth a payload law on the bare arm converges to
    model = panda.parametrized("payload", frame="panda_link8")
    again = panda.with_payload(rec["mass"], rec["com"], rec["inertia"], frame="panda_link8")
    q, dq, ddq = rng.uniform(-1, 1, (3, panda.n))
    assert np.allclose(again.inverse_dynamics(q, dq, ddq), both.inverse_dynamics(q, dq, ddq), atol=1e-11)
    assert np.allclose(both.dynamic_params_like(model), again.dynamic_params_like(model), atol=1e-12)
    # new bodies drop the record: nothing says which part of them is a payload
    assert "payload" not in both.replace_standard_params(both.standard_params).info


def test_what_cannot_pick_up_a_payload_says_so(tmp_path, capsys):
    import manipctl as mc

    assert main(["run", "panda-payload-pickup", "--plant", "mujoco", "--no-plots", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--plant mujoco does not pick up a payload mid-run" in err and err.strip().count("\n") == 0
    with pytest.raises(InputError, match=r"compare runs every law on one plant"):
        mc.compare(["panda-payload-pickup"])
    # a sweep runs such a scenario one by one (simulate_scenario), never in a batch
    from manipctl.scenarios import load_scenario
    from manipctl.sweep.runs import _batchable

    sc = load_scenario("panda-payload-pickup")
    assert not _batchable(sc, sc.controller(), dict(sc.sim))
