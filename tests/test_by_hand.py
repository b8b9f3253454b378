"""Laws, dynamics and Lyapunov functions recomputed by hand, away from the states
where they are trivial: M, C, g from the hand regressor (tests/hand.py, Example 2)
instead of the kernels; PD + gravity, the saturated PID (tanh and flat) and Kelly's
adaptive gravity at random states with dq != 0; V of Eq. 22 and Eq. 30; and what the
projection does to dV/dt."""

import math

import numpy as np
import pytest

import manipctl as mc
from hand import gravity_regressor_by_hand, regressor_by_hand  # the tests' own formulas
from manipctl import kernel_types as kt
from manipctl.control.adaptive import AdaptiveGravity, SlotineLi

ARM = mc.TwoLinkArm()
THETA = ARM.dynamic_params
PHI = ARM.gravity_params
KP = np.array([[12.0, 2.0], [2.0, 8.0]])  # symmetric positive definite, not diagonal
KV = np.array([[5.0, 1.0], [1.0, 4.0]])
RNG = np.random.default_rng(11)
STATES = [(RNG.uniform(-3, 3, 2), RNG.normal(size=2), RNG.uniform(-2, 2, 2)) for _ in range(25)]
#: states near their set-point (|q - q_d| ~ 0.15 rad): inside a saturation's level
NEAR = [(qd + RNG.normal(scale=0.15, size=2), dq, qd) for _, dq, qd in STATES]


def _M(q):
    """M(q) from the hand regressor: Y(q, 0, 0, e_j) theta = M e_j + g."""
    g = regressor_by_hand(q, np.zeros(2), np.zeros(2), np.zeros(2)) @ THETA
    return np.column_stack([regressor_by_hand(q, np.zeros(2), np.zeros(2), e) @ THETA - g
                            for e in np.eye(2)])  # fmt: skip


def _bias(q, dq):
    """C(q, dq) dq + D dq + g(q) from the hand regressor."""
    return regressor_by_hand(q, dq, dq, np.zeros(2)) @ THETA


def _tip(q, arm=ARM):
    return np.array([arm.l1 * math.cos(q[0]) + arm.l2 * math.cos(q[0] + q[1]),
                     arm.l1 * math.sin(q[0]) + arm.l2 * math.sin(q[0] + q[1])])  # fmt: skip


def test_forward_dynamics_against_the_hand_model():
    """Eq. 3 solved with the hand M and bias: not the kernels' own M, C, g."""
    for q, dq, _ in STATES:
        u = RNG.normal(scale=20, size=2)
        ddq = np.linalg.solve(_M(q), u - _bias(q, dq))
        assert np.allclose(ARM.forward_dynamics(q, dq, u), ddq, rtol=1e-12, atol=1e-12)
        assert np.allclose(ARM.inverse_dynamics(q, dq, ddq), u, rtol=1e-12, atol=1e-11)


def test_pd_gravity_at_random_states():
    """Eq. 20: u = -Kv dq - Kp (q - q_d) + g^(q), with full gain matrices, away from rest."""
    wrong = ARM.scaled(1.1, ["m1", "m2", "l1", "l2"])
    ctrl = mc.PDGravity(wrong, KP, KV)
    for q, dq, qd in STATES:
        ref = [*qd, 0, 0, 0, 0]
        u, _ = ctrl.law(0.0, q, dq, [0, 0], [0, 0], [], ref)
        g_hat = gravity_regressor_by_hand(q) @ wrong.gravity_params
        assert np.allclose(u, -KV @ dq - KP @ (q - qd) + g_hat, rtol=1e-13, atol=1e-12)


def _s(kind, level, e):
    if kind == "tanh":
        return level * np.tanh(e / level)
    inside = np.abs(e) < level
    return np.where(inside, e - e * np.abs(e) / (2 * level), np.sign(e) * level / 2)


@pytest.mark.parametrize("kind", ["tanh", "flat"])
def test_saturated_pid_torque_and_integral(kind):
    """Eq. 36: u = -Kv dq - Kp q~ - Ki z, z' = s(q~), for both saturations; the flat
    one both inside its level and beyond it (where s is exactly +-level/2)."""
    Ki = np.array([[3.0, 0.5], [0.5, 2.0]])
    ctrl = mc.SaturatedPID(ARM, KP, Ki, KV, saturation=kind, level=0.3)
    beyond = inside = 0
    for q, dq, qd in STATES + NEAR:
        z = RNG.normal(size=2)
        e = q - qd
        u, dz = ctrl.law(0.0, q, dq, [0, 0], [0, 0], z, [*qd, 0, 0, 0, 0])
        assert np.allclose(u, -KV @ dq - KP @ e - Ki @ z, rtol=1e-13, atol=1e-12)
        assert np.allclose(dz, _s(kind, 0.3, e), rtol=1e-13, atol=1e-14)
        beyond += int(np.sum(np.abs(e) > 0.3))
        inside += int(np.sum(np.abs(e) < 0.3))
    assert beyond > 10 and inside > 10  # both branches of s(.) were exercised


def test_flat_saturation_inside_an_adaptive_law():
    """Eq. 38 with the flat s(.): phi^' = -L Z^T (dq + alpha s(q~))."""
    ctrl = AdaptiveGravity(ARM, KP, KV, L=[4.0, 3.0], alpha=2.0, saturation="flat", level=0.2)
    for q, dq, qd in STATES[:10] + NEAR[:10]:  # beyond the level and inside it
        z = PHI + RNG.normal(size=2)
        u, dz = ctrl.law(0.0, q, dq, [0, 0], [0, 0], z, [*qd, 0, 0, 0, 0])
        Z = gravity_regressor_by_hand(q)
        assert np.allclose(u, -KV @ dq - KP @ (q - qd) + Z @ z, rtol=1e-13, atol=1e-12)
        assert np.allclose(dz, -np.diag([4.0, 3.0]) @ Z.T @ (dq + 2.0 * _s("flat", 0.2, q - qd)),
                           rtol=1e-13, atol=1e-12)  # fmt: skip


def test_kelly_variant_with_motion():
    """Kelly's variant (Z at q_d) with dq != 0: u = -Kp q~ - Kv dq + Z(q_d) phi^ and
    phi^' = -L Z(q_d)^T (dq + alpha s(q~))."""
    ctrl = AdaptiveGravity(ARM, KP, KV, L=[4.0, 3.0], alpha=1.5, level=0.3, desired=True)
    for q, dq, qd in STATES[:10]:
        z = PHI * RNG.uniform(0.5, 1.5, 2)
        u, dz = ctrl.law(0.0, q, dq, [0, 0], [0, 0], z, [*qd, 0, 0, 0, 0])
        Zd = gravity_regressor_by_hand(qd)
        assert np.allclose(u, -KP @ (q - qd) - KV @ dq + Zd @ z, rtol=1e-13, atol=1e-12)
        assert np.allclose(dz, -np.diag([4.0, 3.0]) @ Zd.T @ (dq + 1.5 * _s("tanh", 0.3, q - qd)),
                           rtol=1e-13, atol=1e-12)  # fmt: skip


def _V(ctrl, q, dq, z, ref):
    x, dx = ARM.fkine(q), ARM.jacobian(q) @ dq
    pp = kt.model_pointers(ARM.kernels)
    truth = ctrl.lyapunov_truth(ARM)
    return ctrl.lyapunov_kernel(0.0, q, dq, x, dx, z, ref, ctrl.gains, pp, ARM.make_data(),
                                np.zeros(0) if truth is None else truth)  # fmt: skip


def test_V_of_eq_22_by_hand():
    """V = 1/2 dq^T M(q) dq + 1/2 q~^T Kp q~ with the hand M."""
    ctrl = mc.PDGravity(ARM, KP, KV)
    for q, dq, qd in STATES:
        e = q - qd
        expected = 0.5 * dq @ _M(q) @ dq + 0.5 * e @ KP @ e
        assert _V(ctrl, q, dq, np.zeros(0), np.array([*qd, 0, 0, 0, 0])) == pytest.approx(expected, rel=1e-13)


def test_V_of_eq_30_by_hand():
    """V = 1/2 dq^T M(q) dq + 1/2 x~^T Kp x~, x from the arm's geometry by hand."""
    ctrl = mc.TaskPDGravity(ARM, 100 * KP, 10 * KV)
    for q, dq, _ in STATES:
        xd = np.array([0.1, 0.25])
        ex = _tip(q) - xd
        expected = 0.5 * dq @ _M(q) @ dq + 0.5 * ex @ (100 * KP) @ ex
        assert _V(ctrl, q, dq, np.zeros(0), np.array([*xd, 0, 0, 0, 0])) == pytest.approx(expected, rel=1e-13)


def test_projection_only_lowers_dV():
    """Remark 6: with theta inside the bounds, the projected update changes dV/dt by
    (theta^ - theta)^T L^-1 (proj(tau) - tau) <= 0. Checked on Slotine-Li at estimates
    inside the boundary layer, where the projection acts: dV/dt = -s^T (Ks + D) s plus
    that term, and the term is negative where the update points outwards."""
    from test_adaptive import _closed_loop_dV

    L = np.array([50.0, 40.0, 30.0, 20.0, 10.0, 5.0, 60.0])
    lo, hi = 0.5 * THETA, 1.5 * THETA
    proj = SlotineLi(ARM, Ks=[15, 12], lam=10, L=L,
                     projection={"lower": lo, "upper": hi, "layer": 0.1})  # fmt: skip
    free = SlotineLi(ARM, Ks=[15, 12], lam=10, L=L)
    ref = mc.Reference.eq107()
    acted = 0
    for _ in range(40):
        t = RNG.uniform(0, 10)
        q, dq = RNG.normal(size=(2, 2))
        z = np.where(RNG.random(7) < 0.5, lo, hi) + RNG.uniform(-0.04, 0.04, 7) * (hi - lo)
        z = np.clip(z, lo, hi)  # in the outer layer of the box
        r = ref(t)
        x, dx = ARM.fkine(q), ARM.jacobian(q) @ dq
        _, dz = proj.law(t, q, dq, x, dx, z, r)
        _, tau = free.law(t, q, dq, x, dx, z, r)
        extra = (z - THETA) @ ((dz - tau) / L)
        assert extra <= 1e-12  # the projection never raises dV/dt
        acted += int(extra < -1e-9)
        s = dq - r[2:4] + 10 * (q - r[:2])
        expected = -s @ (ARM.damping(q) + np.diag([15.0, 12.0])) @ s + extra
        got = _closed_loop_dV(proj, ARM, ref, t, q, dq, z)
        assert got == pytest.approx(expected, rel=1e-6, abs=1e-6)
    assert acted > 10  # the projection was active in most of the draws


def test_eq_105_redundant_law_by_hand():
    """The redundant adaptive-Jacobian law on a 3-joint planar arm (m = 2) against
    NumPy: dq_r = Ĵ^+ dx_r + (I - Ĵ^+ Ĵ) psi (Eq. 105, psi = -k W (q - c)) built from
    the robot's regressors, ddq_r by a central difference of that dq_r along the flow,
    then u (Eq. 90), both updates (Eq. 91-92) and dV/dt (Eq. 96, which Eq. 105 keeps)."""
    from manipctl.robots.urdf import UrdfRobot
    from test_adaptive import _closed_loop_dV

    arm = UrdfRobot.planar([0.3, 0.25, 0.2])
    k, c, w = 2.0, np.array([0.3, -0.5, 0.4]), np.array([1.0, 0.5, 2.0])
    ctrl = mc.AdaptiveJacobian(arm, Kp=200, Kv=30, alpha=2, Lk=3, Ld=2, nullspace_gain=k,
                               nullspace_center=c, nullspace_weights=w)  # fmt: skip
    ref = mc.Reference([0.3, 0.2], terms=[([0.05, 0.05], [1.0, 1.0], [0.0, 1.5])], space="task")
    pk = arm.p_k
    alpha, Kp, Kv = 2.0, 200.0 * np.eye(2), 30.0 * np.eye(2)

    def dqr_of(t, q, z):
        thk = z[:pk]
        r = ref(t)
        Jh = np.column_stack([arm.kinematic_regressor(q, e) @ thk for e in np.eye(3)])
        xr = r[2:4] - alpha * (arm.fkine(q) - r[:2])
        Jp = np.linalg.pinv(Jh)
        return Jp @ xr + (np.eye(3) - Jp @ Jh) @ (-k * w * (q - c)), Jh

    for _ in range(5):
        t = RNG.uniform(0, 6)
        q, dq = np.array([0.4, 0.9, 0.6]) + RNG.normal(scale=0.2, size=3), RNG.normal(scale=0.3, size=3)
        z = ctrl.z0 * (1 + 0.05 * RNG.normal(size=ctrl.nz))
        x, dx = arm.fkine(q), arm.jacobian(q) @ dq
        r = ref(t)
        u, dz = ctrl.law(t, q, dq, x, dx, z, r)
        ddq = arm.forward_dynamics(q, dq, u)
        h = 1e-6
        ddqr = (dqr_of(t + h, q + h * dq, z + h * dz)[0] - dqr_of(t - h, q - h * dq, z - h * dz)[0]) / (2 * h)
        dqr, Jh = dqr_of(t, q, z)
        ex, edx = x - r[:2], dx - r[2:4]
        f = Kv @ edx + Kp @ ex
        s = dq - dqr
        Y = arm.regressor(q, dq, dqr, ddqr)
        u_hand = -Jh.T @ f + Y @ z[pk:]
        assert np.allclose(u, u_hand, rtol=1e-6, atol=1e-6 * np.abs(u).max()), (u, u_hand)
        assert np.allclose(dz[:pk], 3.0 * arm.kinematic_regressor(q, dq).T @ f, rtol=1e-12, atol=1e-10)
        assert np.allclose(dz[pk:], -2.0 * Y.T @ s, rtol=1e-6, atol=1e-6 * np.abs(dz[pk:]).max())
        expected = -s @ arm.damping(q) @ s - edx @ Kv @ edx - alpha * ex @ Kp @ ex
        assert _closed_loop_dV(ctrl, arm, ref, t, q, dq, z) == pytest.approx(expected, rel=1e-5)
        assert not np.allclose(ddq, 0)  # (a state in motion)
