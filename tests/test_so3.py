"""SO(3), done once (issue 41): the maps, quaternions and orientation errors against
scipy.spatial.transform.Rotation and numerical derivatives, near 0 and near pi."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from manipctl import so3
from manipctl.errors import InputError

RNG = np.random.default_rng(41)


def _rotvecs(k=1000):
    """Random rotation vectors, with angles spread over [0, pi], and the hard ones:
    near 0, near pi, exactly pi about each axis and about a diagonal."""
    axes = RNG.standard_normal((k, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = RNG.uniform(0, np.pi, k)
    angles[:50] = 10.0 ** RNG.uniform(-12, -3, 50)
    angles[50:100] = np.pi - 10.0 ** RNG.uniform(-12, -3, 50)
    angles[100:103] = np.pi
    w = axes * angles[:, None]
    w[100:103] = np.pi * np.eye(3)
    w[103] = np.pi * np.ones(3) / np.sqrt(3)
    w[104] = 0.0
    return w


def test_exp_and_log_are_scipy_rotvec_maps():
    for w in _rotvecs():
        R = so3.exp(w)
        np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
        back = so3.log(R)
        assert np.linalg.norm(back) <= np.pi + 1e-12
        # the same rotation (near pi, w and -w both are: compare the rotations)
        np.testing.assert_allclose(so3.exp(back), R, atol=1e-13)
        if np.linalg.norm(w) < np.pi - 1e-6:
            np.testing.assert_allclose(back, w, atol=1e-10 * max(1.0, 1.0 / (np.pi - np.linalg.norm(w))))


def test_log_near_pi_keeps_its_accuracy():
    """2e-12 rad from pi the skew part holds almost no digits: the symmetric part
    gives the axis, and the angle is right to the digits the matrix has."""
    for _ in range(200):
        a = RNG.standard_normal(3)
        a /= np.linalg.norm(a)
        t = np.pi - 10.0 ** RNG.uniform(-12, -2)
        R = Rotation.from_rotvec(t * a).as_matrix()
        w = so3.log(R)
        assert abs(np.linalg.norm(w) - t) < 1e-7
        assert min(np.linalg.norm(w / np.linalg.norm(w) - a), np.linalg.norm(w / np.linalg.norm(w) + a)) < 1e-7
        np.testing.assert_allclose(so3.exp(w), R, atol=1e-12)


def test_quaternions_are_scipys_scalar_first_with_w_nonnegative():
    for w in _rotvecs(300):
        R = so3.exp(w)
        q = so3.matrix_to_quat(R)
        ref = Rotation.from_matrix(R).as_quat()  # scalar last
        ref = np.r_[ref[3], ref[:3]]
        ref = ref if ref[0] >= 0 else -ref
        if abs(q[0]) > 1e-9:  # at w = 0 both signs are the same rotation
            np.testing.assert_allclose(q, ref, atol=1e-12)
        np.testing.assert_allclose(so3.quat_to_matrix(q), R, atol=1e-13)
        np.testing.assert_allclose(so3.quat_to_matrix(-q), R, atol=1e-13)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-15
    a, b = Rotation.random(2, random_state=3)
    qa, qb = (np.r_[r.as_quat()[3], r.as_quat()[:3]] for r in (a, b))
    np.testing.assert_allclose(so3.quat_to_matrix(so3.quat_multiply(qa, qb)), (a * b).as_matrix(), atol=1e-14)


def test_the_errors_frames_and_signs():
    """e_R = log(R R_d^T): R = exp(e_R) R_d, the world-frame rotation from R_d to R;
    libfranka's e_o = sin(theta/2) times its axis, whatever the quaternions' signs."""
    for w in _rotvecs(300)[105:]:
        Rd = Rotation.random(random_state=int(RNG.integers(1 << 30))).as_matrix()
        R = so3.exp(w) @ Rd
        e = so3.rotation_error(R, Rd)
        np.testing.assert_allclose(so3.exp(e) @ Rd, R, atol=1e-12)
        eo = so3.quat_error(R, Rd)
        t = np.linalg.norm(w)
        np.testing.assert_allclose(eo, np.sin(t / 2) * w / t, atol=1e-12)


def test_the_quaternion_error_does_not_jump_at_the_sign_flip():
    """A fixed 0.1 rad error while the desired orientation turns through pi from the
    identity, so that its quaternion (w >= 0) flips sign there: both errors stay
    what they are (the raw vector part of q^-1 (x) q_d would flip with it, the bug
    of fairo #1223)."""
    a = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    b = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    err = 0.1 * b
    flips = 0
    last = None
    for t in np.linspace(np.pi - 0.05, np.pi + 0.05, 401):
        Rd = so3.exp(t * a) if t <= np.pi else so3.exp((t - 2 * np.pi) * a)
        qd = so3.matrix_to_quat(Rd)
        flips += last is not None and float(qd @ last) < 0
        last = qd
        R = so3.exp(err) @ Rd
        np.testing.assert_allclose(so3.quat_error(R, Rd), np.sin(0.05) * b, atol=1e-12)
        np.testing.assert_allclose(so3.rotation_error(R, Rd), err, atol=1e-12)
    assert flips == 1  # the desired quaternion did flip its sign on the way


def test_the_log_map_jacobian_is_the_numerical_derivative():
    for w in _rotvecs(200)[105:]:
        if np.linalg.norm(w) > np.pi - 1e-2:
            continue  # J_l^{-1} is singular at pi
        Rd = Rotation.random(random_state=int(RNG.integers(1 << 30))).as_matrix()
        R = so3.exp(w) @ Rd
        om, omd = RNG.standard_normal(3), RNG.standard_normal(3)
        h = 1e-6
        def e(s, om=om, omd=omd, R=R, Rd=Rd):
            return so3.rotation_error(so3.exp(s * om) @ R, so3.exp(s * omd) @ Rd)

        numeric = (e(h) - e(-h)) / (2 * h)
        np.testing.assert_allclose(so3.error_rate(R, Rd, om, omd), numeric, atol=1e-6)


def test_rpy_is_the_urdf_convention():
    for _ in range(100):
        r, p, y = RNG.uniform(-np.pi, np.pi, 3)
        np.testing.assert_allclose(so3.rpy_to_matrix(r, p, y),
                                   Rotation.from_euler("xyz", [r, p, y]).as_matrix(), atol=1e-14)  # fmt: skip


@pytest.mark.parametrize(("q", "match"), [
    ([0, 0, 0, 0], "got zero"), ([1, 0, float("nan"), 0], "expected a finite quaternion"),
    ([1, 0, 0], "got shape \\(3,\\)"), ([1.01, 0, 0, 0], "norm 1 within 1e-6"), ("abc", "4 numbers"),
])  # fmt: skip
def test_a_bad_quaternion_is_one_line_naming_the_field(q, match):
    with pytest.raises(InputError, match=f"^reference.orientation: .*{match}"):
        so3.normalized_quat("reference.orientation", q)
    q = so3.normalized_quat("q", [1 + 5e-7, 0, 0, 0])
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
