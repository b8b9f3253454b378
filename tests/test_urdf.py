"""UrdfRobot: the compiled Newton-Euler kernels against Pinocchio, MuJoCo and the
chapter's TwoLinkArm; base parameters; Slotine-Li on the Panda; bad URDFs."""

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import manipctl as mc
from manipctl.cli import main
from manipctl.control import SlotineLi
from manipctl.robots.checks import check_properties
from manipctl.robots.urdf import UrdfError, UrdfRobot
from manipctl.scenarios import load_scenario
from manipctl.scenarios.runner import simulate_scenario

DATA = Path(__file__).parent / "data"
FIXED = DATA / "fixed_middle.urdf"


@pytest.mark.parametrize("name", ["two-link", "ur5", "panda", "fixed-middle"])
def test_properties_at_50_states(robots, name):
    rep = check_properties(robots[name], 50, seed=3)
    assert rep.min_eigenvalue > 0
    for row in rep.rows:
        limit = 1e-8 if row.name.startswith("d/dt Y_k") else 1e-9
        assert row.worst < limit, (row.name, row.worst)


@pytest.mark.parametrize("name", ["two-link", "ur5", "panda", "fixed-middle"])
def test_against_pinocchio(robots, name):
    r = robots[name]
    model = r._pin_model
    data = model.createData()
    fid = model.getFrameId(r.info["tip"])
    theta = np.concatenate(
        [model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)]
    )
    assert np.allclose(r.standard_params[: 10 * r.n], theta, atol=1e-14)
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, r.n)
        v, a = rng.normal(size=(2, r.n))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.allclose(r.inertia(q), M, rtol=0, atol=1e-12)
        assert np.allclose(
            r.coriolis(q, v), pin.computeCoriolisMatrix(model, data, q, v), atol=1e-12
        )
        assert np.allclose(r.gravity(q), pin.computeGeneralizedGravity(model, data, q), atol=1e-12)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        x = data.oMf[fid].translation
        if r.m == 2:  # the planar two-link arm: world x and z
            J, x = J[[0, 2]], x[[0, 2]]
        assert np.allclose(r.fkine(q), x, atol=1e-14)
        assert np.allclose(r.jacobian(q), J, atol=1e-13)
        # with dq_r = dq the Slotine-Li regressor is Pinocchio's joint torque regressor
        Y = r.regressor(q, v, v, a)
        assert np.allclose(
            Y[:, : 10 * r.n], pin.computeJointTorqueRegressor(model, data, q, v, a), atol=1e-12
        )
        assert np.allclose(Y[:, 10 * r.n :], np.diag(v), atol=0)


def test_fixed_joint_urdf_against_mujoco(robots):
    r = robots["fixed-middle"]
    m = mujoco.MjModel.from_xml_path(str(FIXED))
    d = mujoco.MjData(m)
    assert m.nv == r.n and np.allclose(m.dof_damping, np.diag(r.damping(np.zeros(3))))
    rng = np.random.default_rng(0)
    for _ in range(10):
        q, v = rng.uniform(-1, 1, 3), rng.normal(size=3)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        M = np.zeros((3, 3))
        mujoco.mj_fullM(m, d, M)
        assert np.allclose(M, r.inertia(q), atol=1e-12)
        # MuJoCo keeps damping out of qfrc_bias (it is passive force)
        assert np.allclose(d.qfrc_bias, r.coriolis(q, v) @ v + r.gravity(q), atol=1e-12)
        assert np.allclose(d.qfrc_passive, -r.damping(q) @ v, atol=1e-12)


def test_two_link_urdf_is_table_1(robots):
    u, arm = robots["two-link"], mc.TwoLinkArm()
    rng = np.random.default_rng(4)
    for _ in range(50):
        q, dq, dqr, ddqr = rng.normal(size=(4, 2)) * 2
        for f, args in (
            ("inertia", (q,)),
            ("coriolis", (q, dq)),
            ("damping", (q,)),
            ("gravity", (q,)),
            ("fkine", (q,)),
            ("jacobian", (q,)),
        ):
            assert np.allclose(getattr(u, f)(*args), getattr(arm, f)(*args), rtol=0, atol=1e-12), f
        rhs = (
            arm.inertia(q) @ ddqr
            + arm.coriolis(q, dq) @ dqr
            + arm.damping(q) @ dqr
            + arm.gravity(q)
        )
        assert np.allclose(u.regressor(q, dq, dqr, ddqr) @ u.dynamic_params, rhs, atol=1e-12)
        assert np.allclose(u.gravity_regressor(q) @ u.gravity_params, arm.gravity(q), atol=1e-12)
        assert np.allclose(
            u.kinematic_regressor(q, dq) @ u.kinematic_params, arm.jacobian(q) @ dq, atol=1e-14
        )


@pytest.mark.parametrize(
    "name",
    [
        "pd-gravity",
        "pd-gravity-mismatch",
        "pd-gravity-high-gain",
        "pid-gravity",
        "task-pd-gravity",
        "adaptive-tracking",
        "adaptive-gravity-setpoint",
        "approx-jacobian-setpoint",
        "approx-jacobian-adaptive-gravity",
    ],
)
def test_chapter_scenarios_on_the_urdf_plant(robots, name):
    """The same scenario with the plant swapped for the URDF arm: trajectories agree to 1e-8."""
    sc = load_scenario(name)
    ref = simulate_scenario(sc)
    sc.plant = robots["two-link"]
    urdf = simulate_scenario(sc)
    assert urdf.status == "ok"
    assert np.abs(urdf.q - ref.q).max() < 1e-8
    assert np.abs(urdf.u - ref.u).max() < 1e-6


def test_random_estimate_scenario_on_the_urdf_plant(robots):
    """adaptive-jacobian-tracking starts from random estimates and passes a nearly
    singular Ĵ: perturbing q(0) by 1e-14 rad already moves its trajectory by about
    5e-6 rad. The URDF plant moves it by no more than that sensitivity, and meets
    the same claims."""
    import dataclasses

    from manipctl.scenarios.runner import run_scenario

    sc = load_scenario("adaptive-jacobian-tracking")
    ref = simulate_scenario(sc)
    nudged = simulate_scenario(dataclasses.replace(sc, q0=sc.q0 + 1e-14))
    sensitivity = np.abs(nudged.q - ref.q).max()
    urdf = simulate_scenario(dataclasses.replace(sc, plant=robots["two-link"]))
    assert np.abs(urdf.q - ref.q).max() < 10 * sensitivity
    late = urdf.t >= 30
    assert np.linalg.norm(urdf.error[late], axis=1).max() < 0.01
    assert run_scenario(sc).metrics["all_claims_passed"]


def test_base_parameters(robots):
    counts = {}
    for name in ("two-link", "ur5", "panda"):
        r = robots[name]
        ranks = {r.base_parameters(samples=s, seed=s).rank for s in (20, 40, 80)}
        assert len(ranks) == 1  # stable across sample sizes
        b = r.parametrized("base")
        counts[name] = (r.p_d, b.p_d)
        rng = np.random.default_rng(11)  # fresh states
        for _ in range(50):
            args = rng.normal(size=(4, r.n)) * 2
            assert np.allclose(
                b.regressor(*args) @ b.dynamic_params,
                r.regressor(*args) @ r.dynamic_params,
                atol=1e-9,
            )
    # two-link: Example 2's 7 plus m2 c_z of link 2 (Example 2 puts the centre of mass on the link)
    assert counts == {"two-link": (22, 8), "ur5": (66, 42), "panda": (77, 50)}


def test_base_rank_against_example_2(robots):
    """p_b = 8 = 7 - 1 + 2: Example 2 treats l1 and g as unknown (theta_3 = m2 l1 lc2 and
    theta_7 = m2 lc2 g apart), the URDF knows them (both come from m2 c_x2); the URDF
    allows centres of mass off the link axes (m c_z of both links). So the spans share
    7 - 1 = 6 + the merged column, and together have rank 9."""
    b = robots["two-link"].parametrized("base")
    arm = mc.TwoLinkArm()
    A = np.random.default_rng(5).normal(size=(40, 4, 2))
    Yb = np.vstack([b.regressor(*a) for a in A])
    Y7 = np.vstack([arm.regressor(*a) for a in A])

    def rank(X):
        return np.linalg.matrix_rank(X, tol=1e-9 * np.abs(X).max())

    assert (rank(Yb), rank(Y7), rank(np.hstack([Yb, Y7]))) == (8, 7, 9)
    # with theta_3 and theta_7 tied as the URDF ties them, Example 2 lies in span(Y_b)
    tied = np.column_stack([Y7[:, [0, 1, 3, 4, 5]], arm.l1 * Y7[:, 2] + arm.g * Y7[:, 6]])
    coef, *_ = np.linalg.lstsq(Yb, tied, rcond=None)
    assert np.abs(Yb @ coef - tied).max() < 1e-10


@pytest.mark.parametrize("params", ["standard", "base"])
def test_slotine_li_on_the_panda(robots, params):
    r = robots["panda"] if params == "standard" else robots["panda"].parametrized("base")
    q0 = np.array([0, -0.5, 0, -2.0, 0, 1.5, 0.8])
    ref = mc.Reference(q0, terms=[(0.3 * np.ones(7), np.linspace(0.8, 1.6, 7), np.zeros(7))])
    c = SlotineLi(r, Ks=20, lam=5, L=1.0, theta_hat0=np.zeros(r.p_d))
    res = mc.simulate(r, c, ref, q0=ref(0)[:7], dq0=ref(0)[7:14], t_final=6, rtol=1e-8, atol=1e-8)
    assert res.status == "ok"
    assert np.diff(res.V).max() <= 1e-6 * res.V[0]
    e = np.linalg.norm(res.error, axis=1)
    assert e[res.t >= 5].max() < 0.5 * e[(res.t >= 0.5) & (res.t <= 1.5)].max()  # it tracks


BAD = {
    "missing file": (lambda tmp: (tmp / "none.urdf", "tip"), "no such file"),
    "unknown tip": (lambda tmp: (FIXED, "gripper"), "tip: no frame named 'gripper'"),
}


def _write(tmp, name, text):
    p = tmp / f"{name}.urdf"
    p.write_text(text)
    return p


LINK = (
    '<link name="{n}"><inertial><mass value="1"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
)


def _urdf(joint_type, child_inertia=True, axis="0 0 1"):
    child = LINK.format(n="l1") if child_inertia else '<link name="l1"/>'
    limit = (
        '<limit lower="-1" upper="1" effort="1" velocity="1"/>' if joint_type != "floating" else ""
    )
    return f"""<?xml version="1.0"?><robot name="r"><link name="base"/>{child}<link name="tool"/>
<joint name="j1" type="{joint_type}"><parent link="base"/><child link="l1"/><axis xyz="{axis}"/>{limit}</joint>
<joint name="t" type="fixed"><parent link="l1"/><child link="tool"/><origin xyz="0.1 0 0"/></joint></robot>"""


@pytest.mark.parametrize(
    "label,text,message",
    [
        ("floating base", _urdf("floating"), "floating base"),
        ("prismatic", _urdf("prismatic"), "is prismatic"),
        ("all massless", _urdf("revolute", child_inertia=False), "every link has mass 0"),
        ("negative mass", _urdf("revolute").replace('mass value="1"', 'mass value="-1"'),
         "has mass -1 kg, expected >= 0"),  # fmt: skip
        ("impossible inertia", _urdf("revolute").replace('izz="0.01"', 'izz="0.05"'),
         "impossible inertia"),  # fmt: skip
    ],
)
def test_bad_urdfs_one_line(tmp_path, label, text, message):
    p = _write(tmp_path, label.replace(" ", "_"), text)
    with pytest.raises(UrdfError) as info:
        UrdfRobot.from_urdf(p, tip="tool")
    assert message in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("key", list(BAD))
def test_bad_paths_and_frames(tmp_path, key):
    make, message = BAD[key]
    path, tip = make(tmp_path)
    with pytest.raises(UrdfError, match=message):
        UrdfRobot.from_urdf(path, tip=tip)


def test_continuous_joints_are_revolute(tmp_path):
    p = _write(tmp_path, "cont", _urdf("continuous"))
    r = UrdfRobot.from_urdf(p, tip="tool")
    assert r.n == 1
    assert check_properties(r, 10).passed


def test_check_command_prints_p_and_p_b(capsys):
    assert main(["check", "--robot", "panda", "--states", "10"]) == 0
    out = capsys.readouterr().out
    assert "p = 77" in out and "p_b = 50" in out
    assert main(["check", "--robot", "nowhere.urdf", "--tip", "x"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_panda_adaptive_jacobian_scenarios():
    from manipctl.scenarios.runner import run_scenario

    res = run_scenario("panda-adaptive-jacobian")
    assert res.ok and res.metrics["all_claims_passed"], res.metrics["claims"]
    late = res.t >= 15
    assert np.linalg.norm(res.error[late], axis=1).max() < 0.01
    assert np.diff(res.V).max() <= 1e-6 * res.V[0]
    assert res.metrics["nullspace_gain"] == 2.0


def test_redundant_ddq_r_is_the_derivative_of_dq_r():
    """Eq. 105 on the Panda: the kernel's q_r'' against a central difference of q_r'
    recomputed in NumPy (pseudo-inverse and null-space projector) along a run."""
    from manipctl.control.adaptive_jacobian import _reference_rates

    sc = load_scenario("panda-adaptive-jacobian")
    ctrl = sc.controller()
    res = simulate_scenario(sc, t_final=0.4, dt_out=2e-4)
    r = sc.plant
    n, pk = r.n, r.p_k
    c, w = ctrl.nullspace.center, ctrl.nullspace.weights

    def dq_r(k):
        thk = res.theta_k_hat[k]
        Jh = np.column_stack([r.kinematic_regressor(res.q[k], e) @ thk for e in np.eye(n)])
        xr = res.vel_d[k] - 2.0 * (res.x[k] - res.pos_d[k])
        psi = -2.0 * w * (res.q[k] - c)
        Jp = np.linalg.pinv(Jh)
        return Jp @ xr + (np.eye(n) - Jp @ Jh) @ psi

    worst = scale = 0.0
    for k in range(50, res.t.size - 1, 200):
        fd = (dq_r(k + 1) - dq_r(k - 1)) / (res.t[k + 1] - res.t[k - 1])
        a, b = np.empty(n), np.empty(n)
        thk = np.ascontiguousarray(res.theta_k_hat[k])
        Jh, Jd = r.estimated_jacobian(res.q[k], res.dq[k], thk, res.dz[k, :pk])
        for i, e in enumerate(np.eye(n)):  # Ĵ is Y_k(q, e_i) theta_k, column by column
            assert np.allclose(Jh[:, i], r.kinematic_regressor(res.q[k], e) @ thk, atol=1e-14)
        ok = _reference_rates(
            res.x[k], res.dx[k], np.concatenate([res.pos_d[k], res.vel_d[k], res.acc_d[k]]), 2.0,
            res.q[k], res.dq[k], ctrl.gains, np.empty(ctrl.work_size), Jh, Jd, a, b,
        )  # fmt: skip
        assert ok
        assert np.allclose(a, dq_r(k), atol=1e-10)
        worst = max(worst, np.abs(b - fd).max())
        scale = max(scale, np.abs(b).max())
    assert worst < 1e-4 * scale, (worst, scale)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_every_law_runs_unchanged_on_urdf_arms(robots, name):
    """PD + gravity and PID regulate, Slotine-Li tracks, and the approximate-Jacobian
    regulator (Eq. 55) brings the 3-D tip to its set-point with Ĵ from wrong chain
    translations."""
    r = robots[name]
    q0 = {
        "ur5": np.array([0.1, -1.0, 1.2, -1.5, -1.5, 0.2]),
        "panda": np.array([0, -0.5, 0, -2.0, 0, 1.5, 0.8]),
    }[name]
    qd = q0 + 0.2
    M = np.diag(r.inertia(q0))
    # PD + gravity settles; PID + gravity (exact gravity, nothing to integrate away) too,
    # more slowly: its integral state decays with Ki
    for ctrl, tol in (
        (mc.PDGravity(r, Kp=100 * M, Kv=20 * M), 1e-3),
        (mc.PIDGravity(r, Kp=100 * M, Ki=20 * M, Kv=20 * M), 1e-2),
    ):
        res = mc.simulate(
            r, ctrl, mc.Reference.setpoint(qd), q0=q0, t_final=10, rtol=1e-8, atol=1e-8
        )
        e = np.linalg.norm(res.error, axis=1)
        assert res.ok and e[-1] < tol and e[-1] < 0.1 * e[0], (type(ctrl).__name__, e[-1])
    ref = mc.Reference(q0, terms=[(0.2 * np.ones(r.n), np.linspace(0.8, 1.4, r.n), np.zeros(r.n))])
    sl = mc.SlotineLi(r, Ks=20 * M, lam=5, L=1.0, theta_hat0=0.5 * r.dynamic_params)
    res = mc.simulate(
        r, sl, ref, q0=ref(0)[: r.n], dq0=ref(0)[r.n : 2 * r.n], t_final=6, rtol=1e-8, atol=1e-8
    )
    assert res.ok and np.diff(res.V).max() <= 1e-6 * res.V[0]
    # Eq. 55 on the tip position, Ĵ from translations 10 % long
    jh = r.replace_kinematics(1.1 * r.kinematic_params)
    xd = r.fkine(q0) + np.array([0.03, -0.02, 0.02])
    ctrl = mc.ApproxJacobianPD(r, Kp=200, Kv=20, jacobian=jh)
    res = mc.simulate(
        r, ctrl, mc.Reference.setpoint(xd, space="task"), q0=q0, t_final=10, rtol=1e-8, atol=1e-8
    )
    assert res.ok and res.metrics["final_error"] < 1e-4, res.metrics["final_error"]


def test_urdfdom_complaints_become_part_of_the_one_line(tmp_path, capfd):
    """urdfdom prints its own lines on file descriptor 2: they are captured, and the
    first one ends up in manipctl's single error line."""
    p = _write(tmp_path, "nolimit", _urdf("revolute").replace("<limit", "<nolimit"))
    with pytest.raises(UrdfError) as info:
        UrdfRobot.from_urdf(p, tip="tool")
    msg = str(info.value)
    assert "\n" not in msg and "does not specify limits" in msg, msg
    out, err = capfd.readouterr()
    assert err == "" and out == ""
