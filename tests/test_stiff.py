"""The stiff solver (issue 28): mode = "stiff" (the Rosenbrock method Rodas5P with a
forward-difference Jacobian of the compiled loop at every step; the Rosenbrock-W
method ROS34PW2 where J leaves out an adaptation that moves) and mode = "auto"
(Dormand-Prince switching to it where its steps are limited by stability)."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.scenarios import builtin_names, load_scenario
from manipctl.scenarios.runner import run_scenario
from manipctl.simulate.integrators import (
    RODAS_A,
    RODAS_B,
    RODAS_C,
    RODAS_CC,
    RODAS_D,
    RODAS_GAMMA,
    RODAS_H,
    ROSW_A,
    ROSW_B,
    ROSW_BHAT,
    ROSW_G,
    ROSW_GAMMA,
)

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


def _rodas(f, jac, ft, t, y, h):
    """One Rodas5P step of the tableau in NumPy, as the kernel takes it (Hairer &
    Wanner's transformed form): (y1, the embedded solution, the dense output at th)."""
    M = np.eye(y.size) - RODAS_GAMMA * h * jac(t, y)
    k = np.zeros((8, y.size))
    for s in range(8):
        r = f(t + RODAS_C[s] * h, y + RODAS_A[s, :s] @ k[:s]) + RODAS_D[s] * h * ft(t, y)
        k[s] = np.linalg.solve(M, RODAS_GAMMA * h * (r + RODAS_CC[s, :s] @ k[:s] / h))
    y1 = y + RODAS_B @ k
    e = RODAS_H @ k

    def dense(th):
        return (1 - th) * y + th * (y1 + (1 - th) * (e[0] + th * (e[1] + th * e[2])))

    return y1, y1 - k[7], dense


def _test_problem(a):
    """y' = f(t, y), its J and df/dt: nonlinear, non-autonomous, stiff for a large a."""

    def f(t, y):
        return np.array([-a * (y[0] - np.cos(t)) - y[1] ** 2, y[0] - y[1] + np.sin(3 * t) * y[0]])

    def jac(t, y):
        return np.array([[-a, -2 * y[1]], [1 + np.sin(3 * t), -1.0]])

    def ft(t, y):
        return np.array([-a * np.sin(t), 3 * np.cos(3 * t) * y[0]])

    return f, jac, ft


def test_rodas5p_has_order_5_its_embedded_order_4_and_its_dense_output_order_4():
    from scipy.integrate import solve_ivp

    y0 = np.array([1.0, 0.5])
    # the global error over [0, 1] on the stiff problem (h a = 2.5 to 0.6): order 5
    f, jac, ft = _test_problem(50.0)
    exact = solve_ivp(f, (0, 1.5), y0, method="DOP853", rtol=1e-13, atol=1e-13, dense_output=True).sol
    glob = []
    for N in (20, 40, 80):
        h, y = 1.0 / N, y0.copy()
        for i in range(N):
            y = _rodas(f, jac, ft, i * h, y, h)[0]
        glob.append(np.abs(y - exact(1.0)).max())
    orders = np.log2(np.array(glob[:-1]) / glob[1:])
    assert np.all(orders > 4.6), orders  # 4.8 and 4.9 measured
    # one step from the exact solution on the mild problem: the local errors of y1,
    # of the embedded solution and of the dense output fall as h^6, h^5 and h^5
    # (measured 5.3-5.8, 4.4-5.5 and 4.6-4.9 over these steps)
    f, jac, ft = _test_problem(2.0)
    exact = solve_ivp(f, (0, 1.5), y0, method="DOP853", rtol=1e-13, atol=1e-13, dense_output=True).sol
    loc, emb, den = [], [], []
    for h in (0.1, 0.05, 0.025):
        y1, y_emb, dense = _rodas(f, jac, ft, 0.3, exact(0.3), h)
        loc.append(np.abs(y1 - exact(0.3 + h)).max())
        emb.append(np.abs(y_emb - exact(0.3 + h)).max())
        den.append(np.abs(dense(0.4) - exact(0.3 + 0.4 * h)).max())
    for errs, p in ((loc, 5.0), (emb, 4.0), (den, 4.0)):
        assert np.all(np.log2(np.array(errs[:-1]) / errs[1:]) > p), (p, errs)
    # stiffly accurate (y1 is the last stage's argument plus its k) and L-stable:
    # on y' = lambda y with h lambda = -1e8 one step leaves nothing of y
    assert np.allclose(RODAS_B[:7], RODAS_A[7, :7], atol=0) and RODAS_B[7] == 1.0
    lam = -1e8
    y1 = _rodas(lambda t, y: lam * y, lambda t, y: np.array([[lam]]), lambda t, y: 0 * y, 0.0,
                np.array([1.0]), 1.0)[0]  # fmt: skip
    assert abs(y1[0]) < 1e-6
    for w in (0.1, 1.0, 10.0, 100.0):  # and A-stable on the imaginary axis: |R(i w)| <= 1
        A = np.array([[0.0, w], [-w, 0.0]])
        y1 = _rodas(lambda t, y, A=A: A @ y, lambda t, y, A=A: A, lambda t, y: 0 * y, 0.0,
                    np.array([1.0, 0.0]), 1.0)[0]  # fmt: skip
        assert np.linalg.norm(y1) <= 1.0 + 1e-12, w


def test_the_error_falls_with_the_tolerance(panda):
    ctl = mc.PDGravity(panda, Kp=100.0, Kv=20.0)
    ref = mc.Reference.setpoint(Q_READY + 0.2)
    kw = dict(q0=Q_READY, t_final=2.0, dt_out=0.01)
    tight = mc.simulate(panda, ctl, ref, rtol=1e-12, atol=1e-12, **kw)
    errs = {}
    for tol in (1e-5, 1e-7, 1e-9):
        r = mc.simulate(panda, ctl, ref, mode="stiff", rtol=tol, atol=tol, **kw)
        assert r.status == "ok" and r.info["jacobians"] > 0 and r.info["stiff_steps"] == r.info["n_steps"]
        # the whole J (14 states): Rodas5P takes every step, a Jacobian each
        assert r.info["rodas5p_steps"] == r.info["n_steps"] and r.info["jacobians"] >= r.info["n_steps"]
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
    # 92 and 91). The adaptation is all but frozen (L = 1e-12), so what the missing
    # columns would add is nothing and Rodas5P takes every step with that J: the
    # same steps and error as with the whole J
    from manipctl.simulate import integrators as ig

    assert ig.jacobian_columns(7, 91) == 14 and ig.jacobian_columns(7, 14) == 14
    # the whole J where it costs at most twice a Rodas5P step with the partial one
    assert ig.jacobian_columns(2, 11) == 11 and ig.jacobian_columns(2, 6) == 6
    assert ig.jacobian_columns(2, 25) == 25 and ig.jacobian_columns(2, 26) == 4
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
    assert part.info["rodas5p_steps"] == part.info["stiff_steps"] == part.info["n_steps"]


def test_an_adaptation_that_moves_takes_the_w_method_where_j_leaves_it_out(monkeypatch):
    # the chapter's adaptive-tracking (L = 50: the parameters move fast) with J's z
    # columns left out: Rodas5P, whose order needs the true J, would crawl (its error
    # estimate sees what J misses); the coupling test hands the steps to ROS34PW2,
    # which keeps its order with any J. With the whole J, Rodas5P takes them all
    from manipctl.simulate import integrators as ig

    name = "adaptive-tracking"
    kw = dict(mode="stiff", rtol=1e-6, atol=1e-6)
    tight = run_scenario(name, rtol=1e-12, atol=1e-12)
    whole = run_scenario(name, **kw)
    monkeypatch.setattr(ig, "jacobian_columns", lambda n, ny: 2 * n)
    part = run_scenario(name, **kw)
    assert whole.info["jacobian_columns"] == 11 and part.info["jacobian_columns"] == 4
    assert whole.info["rodas5p_steps"] == whole.info["n_steps"]
    assert part.info["rodas5p_steps"] < 0.2 * part.info["n_steps"]
    for r in (whole, part):
        assert r.status == "ok" and np.abs(r.q - tight.q).max() < 1e-5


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
