"""Pose references (issue 41, part 3): p, v, a, R, w and alpha consistent with one
another, checked by numerical differentiation; the orientation forms and their
errors."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from manipctl import so3
from manipctl.errors import InputError
from manipctl.references.pose import PoseLissajous, PoseMove, PoseSetpoint, TimedPoses, orientation

H = 1e-5


def _check_consistent(ref, times):
    """v = dp/dt, a = dv/dt, w = vee(dR/dt R^T), alpha = dw/dt by central differences."""
    for t in times:
        s, lo, hi = ref.at(t), ref.at(t - H), ref.at(t + H)
        np.testing.assert_allclose(s.v, (hi.p - lo.p) / (2 * H), atol=1e-7)
        np.testing.assert_allclose(s.a, (hi.v - lo.v) / (2 * H), atol=1e-6)
        np.testing.assert_allclose(s.w, so3.log(hi.R @ lo.R.T) / (2 * H), atol=1e-7)
        np.testing.assert_allclose(s.alpha, (hi.w - lo.w) / (2 * H), atol=1e-6)
        np.testing.assert_allclose(s.R @ s.R.T, np.eye(3), atol=1e-13)


def test_a_move_is_min_jerk_and_a_geodesic():
    R0 = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix()
    R1 = Rotation.from_rotvec([0.0, 0.0, 2.9]).as_matrix() @ R0  # 166 degrees away
    move = PoseMove([0.4, 0.0, 0.5], R0, [0.5, 0.2, 0.3], R1, T=2.0, t0=0.5)
    _check_consistent(move, np.linspace(0.51, 2.49, 37))
    start, end = move.at(0.0), move.at(3.0)
    np.testing.assert_allclose(start.p, [0.4, 0.0, 0.5])
    np.testing.assert_allclose(end.R, R1, atol=1e-12)
    assert np.all(end.v == 0) and np.all(end.w == 0)
    mid = move.at(1.5)  # half way in time and, by symmetry of the profile, in angle
    np.testing.assert_allclose(so3.rotation_error(mid.R, R0), 0.5 * so3.log(R1 @ R0.T), atol=1e-12)
    # the geodesic is slerp: scipy's Slerp between the same two rotations
    from scipy.spatial.transform import Slerp

    s = 0.5
    ref = Slerp([0, 1], Rotation.from_matrix([R0, R1]))([s]).as_matrix()[0]
    np.testing.assert_allclose(mid.R, ref, atol=1e-12)


def test_a_move_with_a_ramp_cruises_at_a_constant_speed_between_smooth_ramps():
    R0 = Rotation.from_rotvec([0.1, 0.0, 0.0]).as_matrix()
    move = PoseMove([0.3, 0.0, 0.5], R0, [0.5, 0.0, 0.5], R0, T=4.5, t0=1.5, ramp=0.5)
    _check_consistent(move, np.concatenate([np.linspace(1.51, 5.99, 45), [2.0 - 1e-3, 2.0 + 1e-3, 5.5 + 1e-3]]))
    speeds = [np.linalg.norm(move.at(t).v) for t in np.linspace(2.0, 5.5, 36)]
    np.testing.assert_allclose(speeds, 0.2 / 4.0, rtol=1e-12)  # 20 cm over T - ramp
    assert np.all(move.at(1.5).v == 0) and np.all(move.at(6.0).v == 0)
    np.testing.assert_allclose(move.at(6.0).p, [0.5, 0.0, 0.5], atol=1e-15)
    np.testing.assert_allclose(move.at(1.5 + 1e-9).a, 0.0, atol=1e-6)  # the ramp starts at zero acceleration
    # the compiled reference is the same profile
    from manipctl.references.pose import PoseReference

    ref, out = PoseReference(move), np.empty(18)
    for t in np.linspace(1.0, 6.5, 23):
        ref.kernel(t, ref.params, out)
        s = move.at(t)
        np.testing.assert_allclose(out[:3], s.p, atol=1e-14)
        np.testing.assert_allclose(out[6:9], s.v, atol=1e-13)
        np.testing.assert_allclose(out[12:15], s.a, atol=1e-12)
    with pytest.raises(InputError, match=r"^reference.ramp: expected a number of seconds from 0 to half"):
        PoseMove([0.3, 0.0, 0.5], R0, [0.5, 0.0, 0.5], R0, T=4.5, ramp=3.0)


@pytest.mark.parametrize("k, phase", [(2, 0.0), (1, np.pi / 2)], ids=["figure-8", "circle"])
def test_lissajous_paths_with_a_changing_orientation(k, phase):
    ref = PoseLissajous([0.5, 0.0, 0.4], {"rpy_deg": [180, 0, 0]}, A=0.1, B=0.05 if k == 2 else 0.1,
                        W=1.3, k=k, phase=phase, theta_max=np.radians(30), axis=[0, 1, 1])  # fmt: skip
    _check_consistent(ref, np.linspace(0, 5, 41))
    angles = [np.degrees(np.linalg.norm(so3.rotation_error(ref.at(t).R, ref.Rc))) for t in np.linspace(0, 5, 200)]
    assert 29.0 < max(angles) <= 30.0 + 1e-9


def test_timed_poses_rest_at_each_and_are_consistent_between():
    times = [0.0, 1.0, 2.5, 4.0]
    P = [[0.4, 0, 0.5], [0.5, 0.1, 0.5], [0.5, 0.1, 0.3], [0.4, -0.1, 0.4]]
    O = [{"quat": [1, 0, 0, 0]}, {"rotvec": [0, 0, 1.0]}, {"rpy_deg": [10, 20, 30]}, np.eye(3)]
    ref = TimedPoses(times, P, O)
    _check_consistent(ref, [0.3, 0.9, 1.7, 2.2, 3.1, 3.9])
    for t, p in zip(times, P, strict=True):
        s = ref.at(t)
        np.testing.assert_allclose(s.p, p, atol=1e-12)
        assert np.allclose(s.v, 0) and np.allclose(s.w, 0)


def test_the_orientation_forms_agree_with_scipy():
    r = Rotation.from_euler("xyz", [10, 20, 30], degrees=True)
    q = r.as_quat()  # scalar last
    np.testing.assert_allclose(orientation("o", {"rpy_deg": [10, 20, 30]}), r.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(orientation("o", {"quat": [q[3], *q[:3]]}), r.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(orientation("o", {"rotvec": r.as_rotvec()}), r.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(PoseSetpoint([0, 0, 1], r.as_matrix()).at(3.0).R, r.as_matrix())


@pytest.mark.parametrize(("value", "match"), [
    ({"quat": [0, 0, 0, 0]}, "^reference.orientation.quat: .*got zero"),
    ({"quat": [1, 0, 0, 0.1]}, "^reference.orientation.quat: .*norm 1 within 1e-6"),
    ({"euler": [0, 0, 0]}, "^reference.orientation: expected one of quat, rotvec or rpy_deg, got 'euler'"),
    ({"rotvec": [0, float("inf"), 0]}, "^reference.orientation.rotvec: expected 3 finite numbers"),
    (np.diag([1.0, 1.0, -1.0]), "^reference.orientation: expected a rotation"),
    ([1, 2], "^reference.orientation: expected \\{quat"),
])  # fmt: skip
def test_a_bad_orientation_is_one_line_naming_the_field(value, match):
    with pytest.raises(InputError, match=match):
        PoseSetpoint([0, 0, 0], value)


def test_a_move_of_exactly_pi_is_refused():
    R1 = Rotation.from_rotvec([0, 0, np.pi]).as_matrix()
    with pytest.raises(InputError, match="^reference.end.orientation: exactly pi"):
        PoseMove([0, 0, 0], np.eye(3), [0, 0, 0], R1, T=1.0)
    with pytest.raises(InputError, match="^reference.times: expected at least 2 increasing"):
        TimedPoses([0.0, 0.0], [[0, 0, 0]] * 2, [np.eye(3)] * 2)
