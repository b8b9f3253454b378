"""Composite adaptation (Slotine & Li 1989): its identities, its V, and the comparison
the issue asks for (beside Slotine-Li on the same persistently exciting reference)."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.control import CompositeAdaptive
from manipctl.scenarios.runner import run_scenario


@pytest.fixture(scope="module")
def setup():
    arm = mc.TwoLinkArm()
    ctrl = CompositeAdaptive(arm, Ks=[15.0, 9.0], lam=4.0, L=[50.0, 20, 30, 40, 10, 5, 60],
                             lam_f=7.0, R=[1.5, 0.5], theta_hat0=np.zeros(7))  # fmt: skip
    return arm, ctrl


def _momentum(arm, q, dq):
    """Y_M(q, dq) (n, p) from the regressor, as the law forms it: Y_M theta = M dq."""
    z = np.zeros(2)
    return arm.regressor(q, z, z, dq) - arm.regressor(q, z, z, z)


def test_the_momentum_regressor_gives_M_dq(setup, rng):
    arm, ctrl = setup
    for _ in range(10):
        q, dq = rng.uniform(-2, 2, (2, 2))
        assert np.allclose(_momentum(arm, q, dq) @ arm.dynamic_params, arm.inertia(q) @ dq,
                           atol=1e-12)  # fmt: skip
    # the law's other filter, Y_2 theta = -C^T dq + D dq + g, is checked by the two
    # identities below (dV/dt in closed form, and tau_f = W theta along a run)


def test_dV_dt_is_minus_s_Ks_s_minus_e_R_e(setup, rng):
    """At random states, with filters that satisfy tau_f = W theta: the closed loop's
    dV/dt (plant forward dynamics and the law's dz) equals the closed form."""
    arm, ctrl = setup
    n, p = 2, 7
    th = arm.dynamic_params
    ref = mc.Reference([0.3, -0.2], terms=[([0.5, 0.4], [1.1, 0.7], [0.2, 0.0])])
    for _ in range(10):
        q, dq = rng.uniform(-1.5, 1.5, (2, n))
        t = float(rng.uniform(0, 5))
        r = ref(t)
        hat = th * (1 + rng.uniform(-0.5, 0.5, p))
        Wa, Wb = rng.standard_normal((2, n, p))
        YM = _momentum(arm, q, dq)
        W = ctrl.lam_f * (YM - Wa) + Wb
        tau_f = W @ th  # the identity the filters keep along every trajectory
        z = np.concatenate([hat, Wa.ravel(), Wb.ravel(), tau_f])
        u, dz = ctrl.law(t, q, dq, np.zeros(2), np.zeros(2), z, r)
        ddq = arm.forward_dynamics(q, dq, u)
        s = dq - r[2:4] + ctrl.lam * (q - r[:2])
        ds = ddq - r[4:6] + ctrl.lam * (dq - r[2:4])
        h = 1e-6
        Mdot = (arm.inertia(q + h * dq) - arm.inertia(q - h * dq)) / (2 * h)
        M = arm.inertia(q)
        dtheta = hat - th
        Vdot = s @ M @ ds + 0.5 * s @ Mdot @ s + dtheta @ ctrl.Linv @ dz[:p]
        e = W @ hat - tau_f
        closed = -s @ (ctrl.Ks + arm.damping(q)) @ s - e @ ctrl.R @ e
        assert Vdot == pytest.approx(closed, rel=1e-6, abs=1e-8)
        assert e @ ctrl.R @ e > 0  # the prediction term is active


def test_the_filters_keep_tau_f_equal_to_W_theta(setup):
    """Simulated: tau_f (filtered applied torque) equals W theta (from q, dq and the
    regressor filters) at every sample, from t = 0 on (W_a starts at Y_M(q0, dq0))."""
    arm, ctrl = setup
    ref = mc.Reference([0.5, 0.5], terms=[([0.6, 0.6], [1.0, 1.3], [0.0, 0.0])])
    res = mc.simulate(arm, ctrl, ref, q0=[0.5, 0.5], dq0=[0.6, 0.78], t_final=3.0)
    assert res.status == "ok"
    th = arm.dynamic_params
    worst = 0.0
    for k in range(0, res.t.size, 25):
        YM = _momentum(arm, res.q[k], res.dq[k])
        Wa = res.states["W_a"][k].reshape(2, 7)
        Wb = res.states["W_b"][k].reshape(2, 7)
        W = ctrl.lam_f * (YM - Wa) + Wb
        worst = max(worst, np.abs(W @ th - res.states["tau_f"][k]).max())
    assert worst < 1e-6 * np.abs(res.u).max()
    # a filter that starts at zero instead breaks the identity at the start
    z0 = ctrl.z0.copy()
    bad = mc.simulate(arm, ctrl, ref, q0=[0.5, 0.5], dq0=[0.6, 0.78], z0=z0, t_final=0.1)
    YM = _momentum(arm, bad.q[0], bad.dq[0])
    assert np.abs(ctrl.lam_f * YM @ th).max() > 1e-2  # = W theta - tau_f at t = 0


def test_composite_converges_sooner_than_slotine_li_and_V_never_rises():
    cache = {}
    comp = run_scenario("composite-adaptive-pe", _cache=cache)
    sl = cache[next(k for k in cache if "adaptive-tracking-pe" in k[0])]
    claims = comp.metrics["claims"]
    assert all(c["passed"] for c in claims.values()), claims
    t_comp = claims["every parameter within 2 % from before 40 s on"]["value"]
    t_sl = sl.metrics["claims"]["every parameter within 2 % from before 80 s on (the time: "
                                "composite-adaptive-pe compares)"]["value"]  # fmt: skip
    assert t_comp < t_sl
    assert claims["within 2 % sooner than Slotine-Li (adaptive-tracking-pe)"]["threshold"] == t_sl
    assert comp.metrics["V_max_increase"] <= 1e-6 * comp.metrics["V0"]
