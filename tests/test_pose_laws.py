"""The pose laws (issue 41, part 4): Cartesian impedance against an independent NumPy +
Pinocchio statement of libfranka's law (with franka_ros's null space), operational
space control's closed loop, no allocation per call, and V along runs."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

import manipctl as mc
from manipctl import so3
from manipctl.errors import InputError
from manipctl.references.pose import PoseReference, PoseSetpoint
from manipctl.robots.urdf import UrdfRobot

RNG = np.random.default_rng(4142)
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TOOL = (Rotation.from_rotvec([0.1, -0.2, 0.15]).as_matrix(), np.array([0.02, -0.01, 0.05]))
K_FRANKA = np.diag([150.0, 150.0, 150.0, 10.0, 10.0, 10.0])  # libfranka's example


@pytest.fixture(scope="module")
def panda():
    return UrdfRobot.from_example("panda")


def _pin(robot, tool):
    """Pinocchio's own model of the arm (the URDF's, fingers locked) with the tool frame."""
    model = pin.Model(robot._pin_model)
    fid0 = model.getFrameId(robot.info["tip"])
    f = model.frames[fid0]
    place = f.placement if tool is None else f.placement * pin.SE3(tool[0], tool[1])
    fid = model.addFrame(pin.Frame("tool_test", f.parentJoint, fid0, place, pin.FrameType.OP_FRAME))
    return model, model.createData(), fid


def _pinv_damped(A, lam):
    """franka_ros's pseudoInverse(M, damped=true): V S / (S^2 + lam^2) U^T by the SVD."""
    U, S, Vt = np.linalg.svd(A, full_matrices=False)
    return Vt.T @ np.diag(S / (S * S + lam * lam)) @ U.T


def libfranka_impedance(model, data, fid, q, dq, p_d, quat_d, K, D, q_ns=None, k_ns=0.0, lam=0.2,
                        coriolis=True):  # fmt: skip
    """libfranka's cartesian_impedance_control (and franka_ros's null space), in NumPy
    and Pinocchio, with Eigen's quaternions as scipy's (x, y, z, w), plus gravity
    (the FCI adds it on the arm; a simulated plant needs it)."""
    pin.forwardKinematics(model, data, q, dq)
    pin.updateFramePlacements(model, data)
    T = data.oMf[fid]
    J = pin.computeFrameJacobian(model, data, q, fid, LWA)
    position, Rm = T.translation, T.rotation
    orientation = Rotation.from_matrix(Rm).as_quat()  # x, y, z, w
    od = np.array(quat_d, float)
    if od @ orientation < 0.0:  # libfranka flips the measured one (same thing: the error is the same)
        orientation = -orientation
    error = np.empty(6)
    error[:3] = position - p_d
    # error_quaternion = orientation.inverse() * orientation_d
    x1, y1, z1, w1 = -orientation[0], -orientation[1], -orientation[2], orientation[3]
    x2, y2, z2, w2 = od
    eq = np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                   w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])  # fmt: skip
    error[3:] = -Rm @ eq[:3]
    tau_task = J.T @ (-K @ error - D @ (J @ dq))
    tau = tau_task + pin.computeGeneralizedGravity(model, data, q)
    if coriolis:
        tau = tau + pin.computeCoriolisMatrix(model, data, q, dq) @ dq
    if q_ns is not None:
        Jt_pinv = _pinv_damped(J.T, lam)
        tau = tau + (np.eye(len(q)) - J.T @ Jt_pinv) @ (k_ns * (q_ns - q) - 2.0 * np.sqrt(k_ns) * dq)
    return tau


def _ref(p_d, R_d):
    return PoseReference(PoseSetpoint(p_d, R_d))(0.0)


@pytest.mark.parametrize("variant", ["libfranka", "franka_ros", "tool"])
def test_impedance_is_libfrankas_law_at_1000_states(panda, variant):
    tool = TOOL if variant == "tool" else None
    model, data, fid = _pin(panda, tool)
    D = 2.0 * np.sqrt(K_FRANKA)
    q_ns = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]) if variant == "franka_ros" else None
    ctrl = mc.CartesianImpedance(panda, K=K_FRANKA, tool=tool, coriolis=True, q_ns=q_ns,
                                 K_ns=20.0 if q_ns is not None else None)  # fmt: skip
    assert np.allclose(ctrl.D, D, rtol=1e-15)  # damping ratio 1 is libfranka's 2 sqrt(K)
    lo, hi = (np.asarray(a, float) for a in panda.joint_limits())
    worst = 0.0
    for _ in range(1000):
        q = RNG.uniform(lo, hi)
        dq = RNG.uniform(-1.5, 1.5, 7)
        p_d = RNG.uniform([0.2, -0.4, 0.1], [0.7, 0.4, 0.8])
        R_d = Rotation.random(random_state=int(RNG.integers(1 << 30))).as_matrix()
        want = libfranka_impedance(model, data, fid, q, dq, p_d, Rotation.from_matrix(R_d).as_quat(), K_FRANKA, D,
                                   q_ns=q_ns, k_ns=20.0)  # fmt: skip
        u, _ = ctrl.law(0.0, q, dq, np.zeros(3), np.zeros(3), ctrl.z0, _ref(p_d, R_d))
        worst = max(worst, np.abs(u - want).max() / max(1.0, np.abs(want).max()))
    assert worst < 1e-9, worst


def _random_state(robot):
    lo, hi = (np.asarray(a, float) for a in robot.joint_limits())
    return RNG.uniform(lo, hi), RNG.uniform(-1.5, 1.5, robot.n)


def _moving_ref(robot):
    """A pose reference sample with velocity and acceleration (a move half way)."""
    from manipctl.references.pose import PoseMove

    p0 = RNG.uniform([0.2, -0.4, 0.2], [0.6, 0.4, 0.7])
    R0 = Rotation.random(random_state=int(RNG.integers(1 << 30))).as_matrix()
    move = PoseMove(p0, R0, p0 + RNG.uniform(-0.2, 0.2, 3), so3.exp(RNG.uniform(-1, 1, 3)) @ R0, 2.0)
    return PoseReference(move)(RNG.uniform(0.3, 1.7))


@pytest.mark.parametrize("null_space", [False, True], ids=["plain", "null-space"])
def test_operational_space_gives_the_frame_the_commanded_acceleration(panda, null_space):
    """With the model exact and no damping of Lambda: d/dt (J dq) = J ddq + dJ/dt dq =
    a_d - Kp e - Kd (J dq - v_d), the null-space torque adding nothing (dynamically
    consistent), at 200 random states and moving references."""
    Kp = np.diag([100.0, 120.0, 90.0, 60.0, 70.0, 80.0])
    q_ns = np.zeros(7) if null_space else None
    ctrl = mc.OperationalSpace(panda, Kp=Kp, damping=0.0, q_ns=q_ns, K_ns=25.0 if null_space else None)
    worst = 0.0
    for _ in range(200):
        q, dq = _random_state(panda)
        ref = _moving_ref(panda)
        u, _ = ctrl.law(0.0, q, dq, np.zeros(3), np.zeros(3), ctrl.z0, ref)
        ddq = panda.forward_dynamics(q, dq, u)
        J, drift = panda.frame_jacobian(q), panda.frame_drift(q, dq)
        R, x = panda.frame_pose(q)
        e = np.concatenate([x - ref[:3], so3.log(R @ so3.exp(ref[3:6]).T)])
        want = ref[12:18] - Kp @ e - ctrl.Kd @ (J @ dq - ref[6:12])
        got = J @ ddq + drift
        worst = max(worst, np.abs(got - want).max() / max(1.0, np.abs(want).max()))
    assert worst < 1e-7, worst


def test_the_torque_is_continuous_where_a_quaternion_changes_sign(panda):
    """R_d turned by pi - eps and by pi + eps about one axis: two rotations 2 eps apart
    whose rotation vectors (and quaternions with w >= 0) are opposite. The torque of
    each law moves by O(eps), never by the jump a sign flip would give."""
    laws = [mc.CartesianImpedance(panda, K=K_FRANKA), mc.CartesianImpedance(panda, K=K_FRANKA, error="rotvec"),
            mc.OperationalSpace(panda, Kp=100.0)]  # fmt: skip
    for _ in range(50):
        q, dq = _random_state(panda)
        R, x = panda.frame_pose(q)
        w = so3.log(R)
        axis = w / np.linalg.norm(w)  # the current orientation's axis: R_d near R when |w| is near pi
        for ctrl in laws:
            us = []
            for th in (np.pi - 1e-7, np.pi + 1e-7):
                R_d = so3.exp(th * axis)
                ref = _ref(x + 0.01, R_d)
                us.append(ctrl.law(0.0, q, dq, np.zeros(3), np.zeros(3), ctrl.z0, ref)[0])
            assert np.abs(us[0] - us[1]).max() < 1e-4 * max(1.0, np.abs(us[0]).max())


def test_bad_input_is_one_line_naming_the_field(panda):
    two = mc.TwoLinkArm()
    cases = [
        (lambda: mc.CartesianImpedance(two, K=100.0), "model: a pose law needs a URDF arm"),
        (lambda: mc.CartesianImpedance(panda, K=100.0, frame="nope"), "frame: 'nope' is not a frame of this URDF"),
        (lambda: mc.CartesianImpedance(panda, K=-np.eye(6)), "K: expected a positive definite matrix"),
        (lambda: mc.CartesianImpedance(panda, K=np.triu(np.ones((6, 6))) + 6 * np.eye(6)),
         "K: expected a symmetric matrix"),
        (lambda: mc.CartesianImpedance(panda, K=np.eye(3)), "K: expected a number, 6 numbers or an 6x6 matrix"),
        (lambda: mc.CartesianImpedance(panda, K=100.0, D=1.0, damping_ratio=1.0), "D: give the damping or"),
        (lambda: mc.CartesianImpedance(panda, K=100.0, q_ns=np.zeros(3)), "q_ns: expected 7 joint angles"),
        (lambda: mc.CartesianImpedance(panda, K=100.0, K_ns=1.0), "K_ns: a null-space stiffness pulls"),
        (lambda: mc.CartesianImpedance(panda, K=100.0, error="euler"), "error: expected one of"),
        (lambda: mc.CartesianImpedance(panda, K=100.0, tool={"orientation": {"quat": [0, 0, 0, 0]}}),
         "tool.orientation.quat: expected a unit quaternion (w, x, y, z), got zero"),
        (lambda: mc.CartesianImpedance(panda, K=100.0, tool={"position": [0, 0, np.nan]}),
         "tool.position: expected 3 finite numbers"),
        (lambda: mc.OperationalSpace(panda, Kp=100.0, damping=-1.0), "damping: expected a number >= 0"),
        (lambda: mc.CartesianImpedance(panda, K=100.0, clip_position=0.0), "clip_position: expected a positive"),
    ]
    for make, line in cases:
        with pytest.raises(InputError) as err:
            make()
        assert line in str(err.value) and "\n" not in str(err.value), (line, str(err.value))
    ctrl = mc.CartesianImpedance(panda, K=100.0)
    with pytest.raises(InputError, match="plant: a pose law needs a URDF arm"):
        ctrl.check_first_call(two, _pose_setpoint(panda), np.zeros(2), np.zeros(2), ctrl.z0)
    with pytest.raises(InputError, match="reference: a joint-space reference for a pose-space law"):
        mc.simulate(panda, ctrl, mc.Reference.setpoint(np.zeros(7)), q0=np.zeros(7), t_final=0.1)


def _pose_setpoint(robot, q=None):
    R, x = robot.frame_pose(np.zeros(robot.n) if q is None else q)
    return PoseReference(PoseSetpoint(x, R))


def test_impedance_from_the_nominal_pose_to_200_random_poses(panda):
    """200 targets, the FK of random configurations within 80 % of each joint's range
    (rotation errors past 150 degrees among them), each from the nominal pose, 10 s of
    the continuous plant: V never rises; most arrive within 1 mm and 0.1 degree;
    every other run is named (most stall at a singular configuration, where J^T K e
    vanishes with e not zero: the law descends the potential in joint space); no
    torque jump where the frame's own quaternion would change sign."""
    rng = np.random.default_rng(41)
    lo, hi = (np.asarray(a, float) for a in panda.joint_limits())
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    q_nom = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    R0, _ = panda.frame_pose(q_nom)
    targets = [mid + 0.8 * half * rng.uniform(-1, 1, 7) for _ in range(200)]
    refs = [_pose_setpoint(panda, q) for q in targets]
    angles = [np.degrees(np.linalg.norm(so3.log(panda.frame_pose(q)[0] @ R0.T))) for q in targets]
    assert max(angles) > 150
    ctrl = mc.CartesianImpedance(panda, K=np.diag([600.0] * 3 + [50.0] * 3), D_ns=3.0, ns_damping=1e-3)
    batch = mc.simulate_batch(panda, ctrl, refs, q0=np.tile(q_nom, (200, 1)), t_final=10.0, rtol=1e-8, atol=1e-8,
                              dt_out=0.01)  # fmt: skip
    kinds = {}
    flips = 0
    for b in range(200):
        res = batch.result(b)
        assert res.status == "ok" and res.metrics["lyapunov_valid"]
        assert res.metrics["V_max_increase_relative"] < 1e-9  # V never rises
        outcome = res.metrics["pose_outcome"]
        kind = outcome.split(":")[0].split(" (")[0]
        assert kind in ("converged", "stalled at a singularity", "still moving", "stalled at rest"), outcome
        kinds[kind] = kinds.get(kind, 0) + 1
        r = res.extra["pose"][:, 3:]
        du = np.abs(np.diff(res.u, axis=0)).max(axis=1)
        for k in np.flatnonzero(np.sum(r[1:] * r[:-1], axis=1) < 0):  # the rotation vector turns round
            if np.linalg.norm(r[k]) > 3.0 and 5 <= k < du.size - 5:  # |r| = pi: w changes sign
                flips += 1
                near = np.concatenate([du[k - 5 : k], du[k + 1 : k + 6]])
                assert du[k] <= 2 * near.max() + 1e-6, (b, k, du[k], near)
    assert kinds["converged"] >= 170, kinds  # 177 of 200 measured
    assert flips > 0


def test_a_pose_run_saves_and_loads_with_its_pose_records(panda, tmp_path):
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    R0, p0 = panda.frame_pose(q0)
    ref = PoseReference(PoseSetpoint(p0 + [0.05, 0.0, -0.05], so3.exp([0.0, 0.0, 0.3]) @ R0))
    res = mc.simulate(panda, mc.CartesianImpedance(panda, K=np.diag([600.0] * 3 + [50.0] * 3), D_ns=3.0), ref,
                      q0=q0, t_final=3.0)  # fmt: skip
    assert res.metrics["pose_outcome"] == "converged" and res.metrics["V_max_increase_relative"] < 1e-9
    res.save(tmp_path / "pose")
    back = mc.SimResult.load(tmp_path / "pose")
    assert back.space == "pose" and back.pos_d.shape == (res.t.size, 6)
    assert np.array_equal(back.extra["pose_error"], res.extra["pose_error"])
    assert np.array_equal(back.error, res.error)  # the position part, m
