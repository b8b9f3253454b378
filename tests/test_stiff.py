"""The stiff solver (issue 28): mode = "stiff" (the Rosenbrock-W method ROS34PW2 with
a forward-difference Jacobian of the compiled loop) and mode = "auto" (Dormand-Prince
switching to it where its steps are limited by stability)."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.integrators import ROSW_A, ROSW_B, ROSW_BHAT, ROSW_G, ROSW_GAMMA
from manipctl.runner import run_scenario
from manipctl.scenarios import builtin_names, load_scenario

Q_READY = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])


def test_the_rosenbrock_tableau_has_its_order_conditions():
    # Hairer & Wanner IV.7 with beta_ij = alpha_ij + gamma_ij: order 3 needs
    # sum b = 1, sum b beta = 1/2 - gamma, sum b alpha^2 = 1/3,
    # sum b beta beta = 1/6 - gamma + gamma^2; the embedded solution order 2
    g = ROSW_GAMMA
    beta = ROSW_A + ROSW_G - np.diag(np.diag(ROSW_G))
    alpha = ROSW_A.sum(axis=1)
    bp = beta.sum(axis=1)
    for b, order in ((ROSW_B, 3), (ROSW_BHAT, 2)):
        assert b.sum() == pytest.approx(1.0, abs=1e-14)
        assert b @ bp == pytest.approx(0.5 - g, abs=1e-14)
        if order == 3:
            assert b @ alpha**2 == pytest.approx(1 / 3, abs=1e-14)
            assert b @ (beta @ bp) == pytest.approx(1 / 6 - g + g * g, abs=1e-14)
    # stiffly accurate: the solution is the last stage's argument
    assert np.allclose(ROSW_B, ROSW_A[3] + ROSW_G[3], atol=1e-14)


def test_the_error_falls_with_the_tolerance_at_third_order(panda):
    ctl = mc.PDGravity(panda, Kp=100.0, Kv=20.0)
    ref = mc.Reference.setpoint(Q_READY + 0.2)
    kw = dict(q0=Q_READY, t_final=2.0, dt_out=0.01)
    tight = mc.simulate(panda, ctl, ref, rtol=1e-12, atol=1e-12, **kw)
    errs = {}
    for tol in (1e-5, 1e-7, 1e-9):
        r = mc.simulate(panda, ctl, ref, mode="stiff", rtol=tol, atol=tol, **kw)
        assert r.status == "ok" and r.info["jacobians"] > 0 and r.info["stiff_steps"] == r.info["n_steps"]
        errs[tol] = np.abs(r.q - tight.q).max()
    assert errs[1e-9] < errs[1e-7] < errs[1e-5] < 1e-3


def test_auto_switches_where_the_explicit_steps_are_stability_limited(panda):
    # Kv / M77 ~ 3000 1/s: Dormand-Prince crawls at its stability limit (5000 steps
    # for 5 s whatever the tolerance), the Rosenbrock steps do not
    ctl = mc.PDGravity(panda, Kp=100.0, Kv=20.0)
    ref = mc.Reference.setpoint(Q_READY + 0.2)
    kw = dict(q0=Q_READY, t_final=5.0, dt_out=0.01, rtol=1e-8, atol=1e-8)
    tight = mc.simulate(panda, ctl, ref, **{**kw, "rtol": 1e-12, "atol": 1e-12})
    dp = mc.simulate(panda, ctl, ref, **kw)
    auto = mc.simulate(panda, ctl, ref, mode="auto", **kw)
    assert auto.status == "ok" and auto.info["switches_to_stiff"] >= 1
    assert auto.info["n_steps"] < dp.info["n_steps"] / 4
    assert np.abs(auto.q - tight.q).max() < 1e-7
    # a loop that is not stiff stays explicit: the same steps as Dormand-Prince
    arm = mc.TwoLinkArm()
    sl = mc.SlotineLi(arm, Ks=[50, 50], lam=2.0, L=1.0)
    args = (arm, sl, mc.Reference.eq107())
    a, b = mc.simulate(*args, q0=[0.0, 0.0], t_final=2.0), mc.simulate(*args, q0=[0.0, 0.0], t_final=2.0, mode="auto")
    assert b.info["switches_to_stiff"] == 0 and np.abs(a.q - b.q).max() < 1e-12


def test_an_adaptive_law_with_many_parameters_keeps_them_out_of_the_jacobian(panda, monkeypatch):
    # Slotine-Li on the Panda: 77 parameters against 14 states, so J has only the
    # q and dq columns (15 loop evaluations, a 14-square factorization instead of
    # 92 and 91): a W-method, of the same order with that J; the same steps and
    # error as with the whole J
    import manipctl.integrators as ig

    assert ig.jacobian_columns(7, 91) == 14 and ig.jacobian_columns(7, 14) == 14
    assert ig.jacobian_columns(2, 11) == 4 and ig.jacobian_columns(2, 6) == 6
    ctl = mc.SlotineLi(panda, Ks=100 * np.diag(panda.inertia(Q_READY)), lam=5, L=1e-12,
                       theta_hat0=panda.dynamic_params)  # fmt: skip
    ref = mc.Reference(Q_READY, terms=[(0.3 * np.ones(7), np.linspace(0.8, 1.6, 7), np.zeros(7))])
    kw = dict(q0=Q_READY, t_final=1.0, dt_out=0.01, rtol=1e-6, atol=1e-6, mode="stiff")
    tight = mc.simulate(panda, ctl, ref, **{**kw, "mode": "adaptive", "rtol": 1e-12, "atol": 1e-12})
    part = mc.simulate(panda, ctl, ref, **kw)
    monkeypatch.setattr(ig, "jacobian_columns", lambda n, ny: ny)
    whole = mc.simulate(panda, ctl, ref, **kw)
    assert part.info["jacobian_columns"] == 14 and whole.info["jacobian_columns"] == 91
    assert part.status == whole.status == "ok"
    e_part, e_whole = (np.abs(r.q - tight.q).max() for r in (part, whole))
    assert e_part < 1e-5 and e_part < 2 * e_whole
    assert abs(part.info["n_steps"] - whole.info["n_steps"]) <= 0.1 * whole.info["n_steps"]


def _continuous():
    scs = [load_scenario(n) for n in builtin_names()]
    return [s.name for s in scs if s.sim.get("mode", "adaptive") == "adaptive" and s.disturbance is None]


@pytest.mark.slow
@pytest.mark.parametrize("name", _continuous())
def test_every_continuous_scenario_holds_with_the_stiff_solver(name):
    sc = load_scenario(name)
    tol = sc.sim.get("rtol", 1e-10)
    tight = run_scenario(name, rtol=tol / 100, atol=sc.sim.get("atol", 1e-10) / 100)
    explicit = run_scenario(name)
    spread = np.abs(explicit.q - tight.q).max()  # what the explicit run itself misses by
    for mode in ("stiff", "auto"):
        r = run_scenario(name, mode=mode)
        assert r.status == "ok" and r.metrics["all_claims_passed"], (mode, r.metrics["claims"])
        assert np.abs(r.q - tight.q).max() <= max(1e3 * tol, 10 * spread), mode
