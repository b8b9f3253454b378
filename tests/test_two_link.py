"""The chapter's arm against Appendix 2 written out by hand, and its constructor."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import manipctl as mc

STATES = [
    (np.array([0.3, -0.7]), np.array([1.1, -0.4])),
    (np.array([math.pi / 4, math.pi / 6]), np.array([0.0, 2.0])),
    (np.array([-2.0, 2.5]), np.array([-1.5, 0.25])),
]


def appendix2(q, dq, m1=5, m2=5, l1=0.2, l2=0.2, lc1=0.1, lc2=0.1, g=9.81):
    """Eq. 113-115 typed out from the chapter, independently of the package."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    M11 = 4 / 3 * m1 * lc1**2 + 4 / 3 * m2 * lc2**2 + m2 * l1**2 + 2 * m2 * l1 * lc2 * c2
    M12 = 4 / 3 * m2 * lc2**2 + m2 * l1 * lc2 * c2
    M22 = 4 / 3 * m2 * lc2**2
    C11 = -m2 * l1 * lc2 * dq[1] * s2
    C12 = -m2 * l1 * lc2 * (dq[0] + dq[1]) * s2
    C21 = m2 * l1 * lc2 * dq[0] * s2
    g1 = (m1 * lc1 + m2 * l1) * g * math.cos(q[0]) + m2 * lc2 * g * math.cos(q[0] + q[1])
    g2 = m2 * lc2 * g * math.cos(q[0] + q[1])
    return (
        np.array([[M11, M12], [M12, M22]]),
        np.array([[C11, C12], [C21, 0.0]]),
        np.array([g1, g2]),
    )


@pytest.mark.parametrize("q,dq", STATES)
def test_matches_appendix2_by_hand(arm, q, dq):
    M, C, g = appendix2(q, dq)
    assert np.allclose(arm.inertia(q), M, rtol=0, atol=1e-15)
    assert np.allclose(arm.coriolis(q, dq), C, rtol=0, atol=1e-15)
    assert np.allclose(arm.gravity(q), g, rtol=0, atol=1e-14)
    assert np.array_equal(arm.damping(q), np.eye(2))


def test_known_values(arm):
    # at q = 0 the whole arm is horizontal: g1 = (M1 Lc1 + M2 L1 + M2 Lc2) g
    assert arm.gravity([0, 0]) == pytest.approx([(0.5 + 1.0 + 0.5) * 9.81, 0.5 * 9.81])
    assert arm.fkine([0, 0]) == pytest.approx([0.4, 0.0])
    assert arm.fkine([math.pi / 2, 0]) == pytest.approx([0.0, 0.4], abs=1e-15)
    # J at q = 0 is singular (Fig. 20 starts there)
    assert abs(np.linalg.det(arm.jacobian([0.0, 0.0]))) < 1e-15


def test_parameter_vectors(arm):
    th = arm.dynamic_params
    assert th.shape == (7,)
    assert th[0] == pytest.approx(4 / 3 * 5 * 0.01 * 2 + 5 * 0.04)
    assert th[2] == pytest.approx(5 * 0.2 * 0.1)
    assert arm.kinematic_params.tolist() == [0.2, 0.2]
    assert arm.gravity_params == pytest.approx([(0.5 + 1.0) * 9.81, 0.5 * 9.81])


def test_regressor_identities_at_random_states(arm, rng):
    for _ in range(50):
        q, dq, dqr, ddqr = (rng.uniform(-3, 3, 2) for _ in range(4))
        Y = arm.regressor(q, dq, dqr, ddqr)
        rhs = (
            arm.inertia(q) @ ddqr
            + arm.coriolis(q, dq) @ dqr
            + arm.damping(q) @ dqr
            + arm.gravity(q)
        )
        assert np.allclose(Y @ arm.dynamic_params, rhs, rtol=1e-13, atol=1e-13)
        assert np.allclose(
            arm.kinematic_regressor(q, dq) @ arm.kinematic_params, arm.jacobian(q) @ dq
        )
        assert np.allclose(arm.gravity_regressor(q) @ arm.gravity_params, arm.gravity(q))
        ddq = arm.forward_dynamics(q, dq, arm.inverse_dynamics(q, dq, ddqr))
        assert np.allclose(ddq, ddqr, rtol=1e-12, atol=1e-12)


def test_replace_and_scaled(arm):
    wrong = arm.scaled(1.1, ["m1", "m2", "l1", "l2"])
    assert (wrong.m1, wrong.m2, wrong.l1, wrong.l2) == pytest.approx((5.5, 5.5, 0.22, 0.22))
    assert (wrong.lc1, wrong.d1) == (0.1, 1.0)
    assert arm.m1 == 5.0  # immutable
    assert arm.replace(l1=0.3).l1 == 0.3
    with pytest.raises(ValueError, match="mass"):
        arm.replace(m1=0)
    with pytest.raises(ValueError, match="unknown"):
        arm.replace(mass=1)


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_inverse_kinematics_round_trip(arm, rng, elbow):
    for _ in range(20):
        r = rng.uniform(0.01, 0.399)
        a = rng.uniform(-math.pi, math.pi)
        x = np.array([r * math.cos(a), r * math.sin(a)])
        q = arm.inverse_kinematics(x, elbow=elbow)
        assert np.allclose(arm.fkine(q), x, atol=1e-12)
        assert (q[1] <= 1e-12) if elbow == "up" else (q[1] >= -1e-12)
    with pytest.raises(ValueError, match="out of reach"):
        arm.inverse_kinematics([0.5, 0.0])


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"m1": 0}, "m1"),
        ({"m2": -1}, "m2"),
        ({"l1": 0}, "l1"),
        ({"l2": -0.1}, "l2"),
        ({"lc1": 0.3}, "lc1"),
        ({"lc2": 0}, "lc2"),
        ({"d1": -1}, "d1"),
        ({"d2": -0.5}, "d2"),
        ({"g": float("nan")}, "g"),
        ({"m1": float("inf")}, "m1"),
        ({"l1": "a"}, "l1"),
    ],
)
def test_bad_parameters_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}:"):
        mc.TwoLinkArm(**kwargs)


@settings(max_examples=60, deadline=None)
@given(
    m=st.floats(0.01, 100),
    l=st.floats(0.01, 5),
    frac=st.floats(0.01, 1.0),
    q=st.lists(st.floats(-10, 10), min_size=2, max_size=2),
)
def test_inertia_positive_definite_for_valid_arms(m, l, frac, q):
    arm = mc.TwoLinkArm(m1=m, m2=m, l1=l, l2=l, lc1=frac * l, lc2=frac * l)
    M = arm.inertia(q)
    assert np.allclose(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0


@settings(max_examples=60, deadline=None)
@given(value=st.one_of(st.floats(max_value=0), st.just(float("nan")), st.just(float("-inf"))))
def test_nonpositive_masses_rejected(value):
    with pytest.raises(ValueError, match="^m2:"):
        mc.TwoLinkArm(m2=value)
