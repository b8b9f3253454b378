"""Pose kinematics of any URDF arm (issue 41): a frame's pose, its 6 x n
world-aligned Jacobian and the drift dJ/dt dq, against Pinocchio to 1e-12 at 1000
random states, with and without a tool offset."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from manipctl.errors import InputError
from manipctl.robots.urdf import UrdfRobot

RNG = np.random.default_rng(4141)
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TOOL = (Rotation.from_rotvec([0.1, -0.2, 0.15]).as_matrix(), np.array([0.02, -0.01, 0.05]))


def _random_urdf(tmp_path, n=6):
    """A serial arm of n revolute joints with random placements, axes and inertias,
    and a tip frame on a fixed joint."""
    links = ['<link name="base"/>']
    joints = []
    for j in range(n):
        m = RNG.uniform(0.5, 3.0)
        c = RNG.uniform(-0.1, 0.1, 3)
        a, b, d = RNG.uniform(0.05, 0.4, 3)  # a box's, turned at random: a physical inertia
        Q = Rotation.random(random_state=int(RNG.integers(1 << 30))).as_matrix()
        I = Q @ np.diag([b * b + d * d, a * a + d * d, a * a + b * b]) @ Q.T * m / 12
        links.append(f'<link name="l{j}"><inertial><origin xyz="{c[0]} {c[1]} {c[2]}"/><mass value="{m}"/>'
                     f'<inertia ixx="{I[0, 0]}" ixy="{I[0, 1]}" ixz="{I[0, 2]}" iyy="{I[1, 1]}" iyz="{I[1, 2]}" '
                     f'izz="{I[2, 2]}"/></inertial></link>')  # fmt: skip
        xyz, rpy = RNG.uniform(-0.3, 0.3, 3), RNG.uniform(-np.pi, np.pi, 3)
        ax = RNG.standard_normal(3)
        ax /= np.linalg.norm(ax)
        parent = "base" if j == 0 else f"l{j - 1}"
        joints.append(f'<joint name="j{j}" type="revolute"><parent link="{parent}"/><child link="l{j}"/>'
                      f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
                      f'<axis xyz="{ax[0]} {ax[1]} {ax[2]}"/><limit lower="-3" upper="3" effort="50" '
                      'velocity="3"/></joint>')  # fmt: skip
    links.append('<link name="tip"/>')
    joints.append(f'<joint name="tip_joint" type="fixed"><parent link="l{n - 1}"/><child link="tip"/>'
                  '<origin xyz="0.05 0.02 0.1" rpy="0.3 -0.2 0.1"/></joint>')  # fmt: skip
    path = tmp_path / "random6.urdf"
    path.write_text(f'<robot name="random6">{"".join(links)}{"".join(joints)}</robot>')
    return UrdfRobot.from_urdf(path, tip="tip")


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    out = {name: UrdfRobot.from_example(name) for name in ("panda", "fr3", "ur5")}
    out["random6"] = _random_urdf(tmp_path_factory.mktemp("urdf"))
    return out


def _pinocchio_frame(robot, tool):
    """Pinocchio's model of the arm with a frame at the tip (and the tool), its id."""
    model = pin.Model(robot._pin_model)
    f = model.frames[model.getFrameId(robot.info["tip"])]
    place = f.placement if tool is None else f.placement * pin.SE3(tool[0], tool[1])
    fid = model.addFrame(pin.Frame("tool_test", f.parentJoint, model.getFrameId(robot.info["tip"]), place,
                                   pin.FrameType.OP_FRAME))  # fmt: skip
    return model, model.createData(), fid


@pytest.mark.parametrize("tool", [None, TOOL], ids=["frame", "tool"])
@pytest.mark.parametrize("name", ["panda", "fr3", "ur5", "random6"])
def test_pose_jacobian_and_drift_are_pinocchios(arms, name, tool):
    r = arms[name]
    model, data, fid = _pinocchio_frame(r, tool)
    lo, hi = (np.asarray(a, float) for a in r.joint_limits())
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    worst = np.zeros(4)
    for _ in range(1000):
        q = RNG.uniform(lo, hi)
        dq = RNG.uniform(-2, 2, r.n)
        R, x = r.frame_pose(q, tool=tool)
        J = r.frame_jacobian(q, tool=tool)
        a = r.frame_drift(q, dq, tool=tool)
        pin.forwardKinematics(model, data, q, dq, np.zeros(r.n))
        pin.updateFramePlacements(model, data)
        M = data.oMf[fid]
        Jp = pin.computeFrameJacobian(model, data, q, fid, LWA)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
        ap = np.r_[acc.linear, acc.angular]
        errs = [np.abs(R - M.rotation).max(), np.abs(x - M.translation).max(), np.abs(J - Jp).max(),
                np.abs(a - ap).max() / max(1.0, np.abs(ap).max())]  # fmt: skip
        worst = np.maximum(worst, errs)
    assert worst[0] < 1e-12 and worst[1] < 1e-12 and worst[2] < 1e-12, worst
    assert worst[3] < 1e-12, worst  # relative to the drift's size (up to tens of m/s^2)


def test_the_drift_is_the_jacobians_time_derivative(arms):
    """dJ/dt dq against a central difference of J along the motion (and Pinocchio's
    own getFrameJacobianTimeVariation): the same quantity, not only the same numbers."""
    r = arms["fr3"]
    model, data, fid = _pinocchio_frame(r, TOOL)
    for _ in range(20):
        q, dq = RNG.uniform(-1, 1, r.n), RNG.uniform(-2, 2, r.n)
        h = 1e-6
        dJ = (r.frame_jacobian(q + h * dq, tool=TOOL) - r.frame_jacobian(q - h * dq, tool=TOOL)) / (2 * h)
        np.testing.assert_allclose(r.frame_drift(q, dq, tool=TOOL), dJ @ dq, atol=1e-7)
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        pin.updateFramePlacements(model, data)
        dJp = pin.getFrameJacobianTimeVariation(model, data, fid, LWA)
        np.testing.assert_allclose(r.frame_drift(q, dq, tool=TOOL), dJp @ dq, atol=1e-12)


def test_the_position_rows_are_the_position_task_kinematics(arms):
    """The position-only laws stay as they are: fkine and jacobian are the pose's
    position rows."""
    for r in arms.values():
        q = RNG.uniform(-1, 1, r.n)
        np.testing.assert_allclose(r.frame_pose(q)[1], r.fkine(q), atol=1e-15)
        np.testing.assert_allclose(r.frame_jacobian(q)[:3], r.jacobian(q), atol=1e-15)


def test_the_pose_kernels_allocate_nothing():
    from manipctl.robots import chain

    for k in (chain.chain_frame_pose, chain.chain_frame_jacobian, chain.chain_frame_drift):
        assert k.targetoptions.get("_nrt") is False  # compiled without reference counting


def test_bad_frames_and_tools_are_one_line(arms):
    r = arms["fr3"]
    with pytest.raises(InputError, match="^frame: 'hand' is not a frame of this URDF; it has .*link7"):
        r.frame_pose(np.zeros(7), frame="hand")
    with pytest.raises(InputError, match="^tool: expected a finite R of shape \\(3, 3\\)"):
        r.frame_pose(np.zeros(7), tool=(np.eye(2), np.zeros(3)))
    with pytest.raises(InputError, match="^tool: expected R a rotation"):
        r.frame_pose(np.zeros(7), tool=(2 * np.eye(3), np.zeros(3)))
    with pytest.raises(InputError, match="^q: expected shape \\(7,\\), got \\(6,\\)"):
        r.frame_jacobian(np.zeros(6))
