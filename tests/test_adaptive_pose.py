"""Adaptive pose tracking (issue 41): the plant measured by its tool's pose, the law's
exact reference rate, dV/dt of docs/pose.md along the flow, the shipped pair of
scenarios (adaptation on and off) and the law's bad input."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import manipctl as mc
from manipctl import kernel_types as kt
from manipctl import so3
from manipctl.control.adaptive_pose import AdaptivePose
from manipctl.errors import InputError
from manipctl.references.pose import PoseLissajous, PoseReference
from manipctl.robots.urdf import UrdfRobot
from manipctl.scenarios import load_scenario, parse_scenario
from manipctl.scenarios.runner import run_scenario

Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
TOOL = (Rotation.from_euler("xyz", [10, 0, 0], degrees=True).as_matrix(), np.array([0.0, 0.03, 0.04]))


@pytest.fixture(scope="module")
def fr3():
    arm = UrdfRobot.from_example("fr3")
    return arm, arm.pose_task(tool=TOOL)


def test_the_pose_task_measures_the_tool_and_its_exact_rate(fr3):
    arm, plant = fr3
    assert (plant.m, plant.kinematic_rows, arm.kinematic_rows) == (12, 3, 3)
    rng = np.random.default_rng(4)
    for _ in range(50):
        q, dq = rng.uniform(-2.5, 2.5, 7), rng.normal(size=7)
        x = plant.fkine(q)
        R, p = arm.frame_pose(q, None, TOOL)  # the frame kernels (equal to Pinocchio's: test_pose_kinematics)
        assert np.allclose(x[:3], p, atol=1e-14) and np.allclose(x[3:].reshape(3, 3), R, atol=1e-14)
        dx = plant.jacobian(q) @ dq
        h = 1e-6
        assert np.allclose(dx, (plant.fkine(q + h * dq) - plant.fkine(q - h * dq)) / (2 * h), atol=1e-8)
        w = arm.frame_jacobian(q, None, TOOL)[3:] @ dq
        assert np.allclose(dx[3:].reshape(3, 3), so3.hat(w) @ R, atol=1e-13)  # dR/dt = [w]x R
        # the tool point is linear in the translations: Y_k theta_k = v, the tool's among them
        assert np.allclose(plant.kinematic_regressor(q, dq) @ plant.kinematic_params, dx[:3], atol=1e-13)
    assert np.allclose(plant.kinematic_params[:-3], arm.kinematic_params[:-3])
    assert np.allclose(plant.kinematic_params[-3:], arm.kinematic_params[-3:] + TOOL[1], atol=1e-15)  # link8 is
    # not turned from joint 7's frame


def _law(arm, **kw):
    model = arm.parametrized("standard", friction=True, armature=True)
    args = dict(Kp=30, Kv=10, Ko=3, Do=1, alpha=0.5, Lk=5, Ld=0.5,
                theta_k_hat0_scale=[0.8, 1.2, 0.8, 0.8, 1.2, 0.8, 0.8, 1.2], nullspace_gain=2.0)  # fmt: skip
    args.update(kw)
    return AdaptivePose(model, **args)


def _reference(plant):
    R0, p0 = plant.task_pose(Q0)
    return PoseReference(PoseLissajous(p0, R0, 0.15, 0.075, 2 * np.pi / 6.664, e1=(0, 1, 0), e2=(1, 0, 0),
                                       theta_max=np.radians(30), axis=(1, 0, 0)))  # fmt: skip


def _work(ctrl, t, q, dq, z, plant, ref):
    """The law's work after one call at (t, q, dq, z), and its u, dz."""
    x, dx = plant.fkine(q), plant.jacobian(q) @ dq
    work, u, dz = np.zeros(ctrl.work_size), np.empty(7), np.empty(ctrl.nz)
    kt.bound_law(ctrl.law_kernel, ctrl.model.kernels)(t, q, dq, x, dx, z, ref(t), ctrl.gains,
                                                      ctrl.model.thread_data(), work, u, dz)  # fmt: skip
    return work, u, dz


def _block(ctrl, work, name):
    a, b = ctrl.layout.offsets(ctrl.dims)[1][name]
    return work[a:b]


def test_ddq_r_is_the_exact_rate_of_dq_r(fr3):
    """dq_r depends on (t, q, theta_k^) only; its central difference along (1, dq,
    theta_k^') is the law's ddq_r (xi_r', dJ_w/dt, J_l^-1 and dJ^_p/dt all in it)."""
    arm, plant = fr3
    ctrl, ref = _law(arm), _reference(plant)
    rng = np.random.default_rng(11)
    for _ in range(8):
        t = rng.uniform(0, 6)
        q = Q0 + rng.uniform(-0.3, 0.3, 7)
        dq = rng.normal(scale=0.5, size=7)
        z = ctrl.z0 + np.concatenate([rng.normal(scale=0.01, size=24), np.zeros(ctrl.nz - 24)])
        work, _, dz = _work(ctrl, t, q, dq, z, plant, ref)
        ddqr = _block(ctrl, work, "ddq_r").copy()
        h = 1e-6
        plus = _block(ctrl, _work(ctrl, t + h, q + h * dq, dq, z + h * dz, plant, ref)[0], "dq_r").copy()
        minus = _block(ctrl, _work(ctrl, t - h, q - h * dq, dq, z - h * dz, plant, ref)[0], "dq_r").copy()
        fd = (plus - minus) / (2 * h)
        assert np.abs(fd - ddqr).max() < 1e-6 * max(1.0, np.abs(ddqr).max()), np.abs(fd - ddqr).max()


def test_dV_along_the_flow_is_the_proofs(fr3):
    """dV/dt (central difference along the closed loop) = -s^T D s - e_v^T Kv e_v
    - alpha e_p^T Kp e_p - d_o |e_w|^2 - alpha k_o |e_o|^2 (docs/pose.md)."""
    arm, plant = fr3
    ctrl, ref = _law(arm), _reference(plant)
    truth = ctrl.lyapunov_truth(plant)
    assert truth is not None and ctrl.lyapunov_valid(plant)
    pp = kt.model_pointers(plant.kernels)
    D = plant.friction["viscous"]

    def V(t, y):
        q, dq, z = y[:7], y[7:14], y[14:]
        x, dx = plant.fkine(q), plant.jacobian(q) @ dq
        return ctrl.lyapunov_kernel(t, q, dq, x, dx, z, ref(t), ctrl.gains, pp, plant.make_data(), truth)

    rng = np.random.default_rng(5)
    for _ in range(6):
        t = rng.uniform(0, 6)
        q = Q0 + rng.uniform(-0.3, 0.3, 7)
        dq = rng.normal(scale=0.5, size=7)
        z = ctrl.z0 + np.concatenate([rng.normal(scale=0.01, size=24), rng.normal(scale=0.01, size=ctrl.nz - 24)])
        work, u, dz = _work(ctrl, t, q, dq, z, plant, ref)
        ddq = plant.forward_dynamics(q, dq, u)
        y, f = np.concatenate([q, dq, z]), np.concatenate([dq, ddq, dz])
        fd = [(V(t + h, y + h * f) - V(t - h, y - h * f)) / (2 * h) for h in (1e-6, 2e-6)]
        rate = (4 * fd[0] - fd[1]) / 3  # Richardson: the h^2 error (large here) cancels
        s = dq - _block(ctrl, work, "dq_r")
        ep, eo, ev, ew = (_block(ctrl, work, k) for k in ("ep", "eo", "ev", "ew"))
        want = -(s * D) @ s - 10 * ev @ ev - 0.5 * 30 * ep @ ep - 1 * ew @ ew - 0.5 * 3 * eo @ eo
        assert want < 0
        assert rate == pytest.approx(want, rel=1e-7, abs=1e-9)


@pytest.fixture(scope="module")
def pair():
    return {name: run_scenario(name) for name in ("fr3-adaptive-pose", "fr3-adaptive-pose-fixed")}


def test_adaptation_removes_the_error_that_fixed_estimates_leave(pair):
    on, off = pair["fr3-adaptive-pose"], pair["fr3-adaptive-pose-fixed"]
    for res in (on, off):
        assert res.status == "ok"
        for cname, c in res.metrics["claims"].items():
            assert c["passed"], (cname, c)
    m_on, m_off = on.metrics, off.metrics
    assert m_on["rms_position_error_mm_last_5s"] < 2.0 and m_on["rms_orientation_error_deg_last_5s"] < 0.5
    assert m_off["rms_position_error_mm_last_5s"] > 10.0
    assert m_on["lyapunov_valid"] and not m_off["lyapunov_valid"]
    # the estimates moved with adaptation on, not with it off
    k_on, k_off = on.states["theta_k_hat"], off.states["theta_k_hat"]
    assert np.abs(k_on[-1] - k_on[0]).max() > 1e-3 and np.array_equal(k_off[-1], k_off[0])
    # the records are the true tool's pose (the plant's), and their error the reference's
    plant = load_scenario("fr3-adaptive-pose").plant
    R, p = plant.task_pose(np.ascontiguousarray(on.q[-1]))
    assert np.allclose(on.extra["pose"][-1, :3], p, atol=1e-14)
    assert np.allclose(on.extra["pose_error"][-1, :3], p - on.pos_d[-1, :3], atol=1e-14)


def test_compare_shows_the_pair_side_by_side():
    from manipctl.scenarios.comparison import compare

    table = compare(["fr3-adaptive-pose", "fr3-adaptive-pose-fixed"], windows=[(35.0, 40.0)])
    assert table.pose
    on, off = (row["windows"][0] for row in table.rows)
    assert on["rms_mm"] < 2.0 < 10.0 < off["rms_mm"]


def test_bad_input_of_the_adaptive_pose_law(fr3):
    arm, plant = fr3
    with pytest.raises(InputError, match=r"^theta_k_hat0_scale: expected one positive factor or 8"):
        _law(arm, theta_k_hat0_scale=[1.0, 2.0])
    with pytest.raises(InputError, match=r"^Ko: "):
        _law(arm, Ko=-1)
    with pytest.raises(InputError, match=r"^model: the adaptive pose law's model is the arm with its position"):
        AdaptivePose(plant, Kp=30, Kv=10, Ko=3, Do=1, alpha=0.5, Lk=5, Ld=0.5)
    ctrl = _law(arm)
    with pytest.raises(InputError, match=r"^plant: the adaptive pose law reads the measured pose"):
        mc.simulate(arm, ctrl, _reference(plant), q0=Q0, t_final=0.1)
    doc = {"plant": {"robot": "fr3", "tool": {"position": [0, 0, 0.05]}},
           "controller": {"law": "cartesian-impedance", "K": 100},
           "reference": {"kind": "pose"}, "initial": {"q0": Q0.tolist()}, "simulation": {"t_final": 1.0}}  # fmt: skip
    with pytest.raises(InputError, match=r"^plant.tool: law 'cartesian-impedance' does not read the tool's pose"):
        parse_scenario(doc)
    doc["plant"]["tool"] = {"orientation": {"quat": [0, 0, 0, 0]}}
    doc["controller"] = {"law": "adaptive-pose", "Kp": 30, "Kv": 10, "Ko": 3, "Do": 1, "alpha": 0.5, "Lk": 5,
                         "Ld": 0.5}  # fmt: skip
    with pytest.raises(InputError, match=r"^plant.tool.orientation"):
        parse_scenario(doc)


def test_hw_run_of_the_adaptive_pose_law_on_the_mujoco_backend(tmp_path, capsys):
    from manipctl.cli import main
    from manipctl.simulate.results import SimResult

    name = "fr3-adaptive-pose"
    assert main(["hw", "run", name, "--backend", "mujoco", "--no-pace", "--duration", "10",
                 "--out", str(tmp_path)]) == 0  # fmt: skip
    hw = SimResult.load(tmp_path / f"{name}@hw-mujoco")
    assert hw.status == "ok" and hw.x.shape == (hw.t.size, 12)
    sim = mc.run_scenario(name, plant="mujoco", t_final=10.0)
    a, b = (r.metrics["rms_position_error_mm"] for r in (hw, sim))
    assert 1 / 3 <= a / b <= 3, (a, b)
    capsys.readouterr()
