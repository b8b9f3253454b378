"""Properties 1-4 checked numerically, and the checker catching a broken model."""

import numpy as np

import manipctl as mc
from manipctl.robots.checks import check_properties, random_two_link_arm


def test_table1_arm_passes(arm):
    rep = check_properties(arm, n_states=100)
    assert rep.passed, [(r.name, r.worst) for r in rep.rows]
    assert rep.min_eigenvalue > 0.01


def test_twenty_random_arms_pass():
    rng = np.random.default_rng(7)
    for _ in range(20):
        arm = random_two_link_arm(rng)
        rep = check_properties(arm, n_states=30, seed=1)
        assert rep.passed, (arm, [(r.name, r.worst) for r in rep.rows if not r.passed])


class _WrongCoriolis(mc.TwoLinkArm):
    """C with a doubled off-diagonal term: no longer the Christoffel form."""

    def coriolis(self, q, dq):
        C = super().coriolis(q, dq)
        C[0, 1] *= 2.0
        return C


class _WrongRegressor(mc.TwoLinkArm):
    def regressor(self, q, dq, dq_r, ddq_r):
        Y = super().regressor(q, dq, dq_r, ddq_r)
        Y[1, 2] = 0.0
        return Y


def test_checker_catches_broken_models():
    rep = check_properties(_WrongCoriolis(), n_states=20)
    failed = {r.name for r in rep.rows if not r.passed}
    assert "x^T (Mdot - 2C) x = 0" in failed
    assert "Mdot = C + C^T" in failed
    rep = check_properties(_WrongRegressor(), n_states=20)
    assert not rep.passed
    assert {r.name for r in rep.rows if not r.passed} == {"Y theta = M ddq_r + C dq_r + D dq_r + g"}
