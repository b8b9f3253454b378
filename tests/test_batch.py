"""simulate_batch: B members in parallel equal B single runs; a diverging member
stops alone; members must share their kernels."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.simulate.batch import simulate_batch

ARM = mc.TwoLinkArm()
REF = mc.Reference.setpoint([np.pi / 2, np.pi / 3])


def test_batch_equals_single_runs_with_a_diverging_member():
    rng = np.random.default_rng(0)
    B = 6
    plants = [ARM.scaled(s, ["m1", "m2", "l1"]) for s in rng.uniform(0.8, 1.2, B)]
    models = [ARM.scaled(s, ["m1", "m2"]) for s in rng.uniform(0.9, 1.1, B)]
    ctrls = [
        mc.PIDGravity(mo, Kp=k, Ki=2, Kv=5)
        for mo, k in zip(models, rng.uniform(5, 20, B), strict=True)
    ]
    refs = [mc.Reference.setpoint(r) for r in rng.uniform(0.5, 1.5, (B, 2))]
    q0 = rng.uniform(-0.5, 0.5, (B, 2))
    ctrls[2] = mc.PIDGravity(
        models[2], Kp=10, Ki=2, Kv=-5 * np.eye(2) + 5.0000001 * np.eye(2)
    )  # tiny Kv: fine
    q0[4] = [2e6, 0.0]  # beyond the bound: diverged at once
    br = simulate_batch(plants, ctrls, refs, q0=q0, t_final=5)
    assert br.status[4] == "diverged" and br.status.count("ok") == B - 1
    for b in range(B):
        single = mc.simulate(plants[b], ctrls[b], refs[b], q0=q0[b], t_final=5)
        rb = br.result(b)
        assert rb.status == single.status
        assert rb.t.shape == single.t.shape
        assert np.abs(rb.q - single.q).max() <= 1e-12
        assert np.abs(rb.integral - single.integral).max() <= 1e-12
        assert np.abs(rb.u - single.u).max() <= 1e-12


def test_batch_adaptive_law_and_task_space():
    rng = np.random.default_rng(1)
    ctrls = [mc.SlotineLi(ARM, Ks=15, lam=10, L=L, theta_hat0=np.zeros(7)) for L in (20, 50, 80)]
    br = simulate_batch(ARM, ctrls, mc.Reference.eq107(), q0=np.zeros((3, 2)), t_final=3)
    for b, c in enumerate(ctrls):
        s = mc.simulate(ARM, c, mc.Reference.eq107(), q0=[0, 0], t_final=3)
        assert np.abs(br.result(b).theta_hat - s.theta_hat).max() <= 1e-12
    task = [mc.TaskPDGravity(ARM, Kp=k, Kv=50) for k in (100, 200)]
    ref = mc.Reference.setpoint([0.1, 0.3], space="task")
    q0 = rng.uniform(0.2, 1.0, (2, 2))
    br = simulate_batch(ARM, task, ref, q0=q0, t_final=2)
    for b in range(2):
        assert (
            np.abs(br.result(b).x - mc.simulate(ARM, task[b], ref, q0=q0[b], t_final=2).x).max()
            <= 1e-12
        )


def test_batch_refuses_mixed_kernels_and_bad_shapes():
    with pytest.raises(ValueError, match="^controllers: every member must share"):
        simulate_batch(ARM, [mc.PDGravity(ARM, Kp=1, Kv=1), mc.PIDGravity(ARM, Kp=1, Ki=1, Kv=1)], REF,
                       q0=np.zeros((2, 2)), t_final=1)  # fmt: skip
    with pytest.raises(ValueError, match="^q0: expected shape"):
        simulate_batch(ARM, mc.PDGravity(ARM, Kp=1, Kv=1), REF, q0=np.zeros((2, 3)), t_final=1)
    with pytest.raises(ValueError, match="^plants: expected 2 members"):
        simulate_batch(
            [ARM] * 3, mc.PDGravity(ARM, Kp=1, Kv=1), REF, q0=np.zeros((2, 2)), t_final=1
        )


@pytest.mark.parametrize("law", ["slotine-li", "pd-gravity"])
def test_results_in_one_parallel_pass_equal_results_one_by_one(law):
    """BatchResult.results() runs the output pass (u, x, dz, V) for every member at
    once; each member is bit-identical to result(b) (record's own pass)."""
    arm = mc.TwoLinkArm()
    plants = [arm.scaled(f, ["m1", "m2"]) for f in np.linspace(0.8, 1.2, 5)]
    ctrl = mc.SlotineLi(arm, Ks=20, lam=5, L=1.0) if law == "slotine-li" else mc.PDGravity(arm, 10, 5)
    br = simulate_batch(plants, ctrl, mc.Reference.setpoint([np.pi / 2, np.pi / 3]),
                        q0=np.tile([np.pi / 4, np.pi / 6], (5, 1)), t_final=3)  # fmt: skip
    together, alone = br.results(), [br.result(b) for b in range(5)]
    for a, b in zip(together, alone, strict=True):
        for field in ("t", "q", "dq", "u", "x", "dx", "dz", "pos_d", "vel_d"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
        assert a.V is not None and b.V is not None  # both laws have V (Eq. 22, Eq. 49)
        assert np.array_equal(a.V, b.V)
        assert a.metrics["final_error"] == b.metrics["final_error"]


@pytest.mark.parametrize("mode", ["stiff", "auto"])
def test_a_stiff_batch_equals_the_stiff_runs_one_by_one(mode):
    """simulate_batch(mode="stiff" | "auto"): each member its own Rosenbrock-W run (its
    own Jacobian, its own switches), the same numbers as simulate's."""
    ctrls = [mc.SlotineLi(ARM, Ks=15, lam=10, L=L, theta_hat0=np.zeros(7)) for L in (20, 50)]
    ctrls.append(mc.SlotineLi(ARM, Ks=15, lam=10, L=5000.0, theta_hat0=np.zeros(7)))  # stiff adaptation
    kw = {"t_final": 3.0, "mode": mode, "rtol": 1e-6, "atol": 1e-6}
    br = simulate_batch(ARM, ctrls, mc.Reference.eq107(), q0=np.zeros((3, 2)), **kw)
    assert br.info["mode"] == mode and br.status == ["ok"] * 3
    together = br.results()
    for b, c in enumerate(ctrls):
        s = mc.simulate(ARM, c, mc.Reference.eq107(), q0=[0, 0], **kw)
        rb = br.result(b)
        assert np.array_equal(rb.q, s.q) and np.array_equal(rb.theta_hat, s.theta_hat)
        assert np.array_equal(together[b].u, s.u)
        for k in ("n_steps", "stiff_steps", "jacobians", "switches_to_stiff", "switches_to_explicit"):
            assert rb.info[k] == s.info[k], k
    assert br.result(0).info["jacobians"] != br.result(2).info["jacobians"]  # each its own
    one = simulate_batch(ARM, ctrls[2], mc.Reference.eq107(), q0=np.zeros((1, 2)), **kw)  # a batch of one
    assert np.array_equal(one.result(0).q, br.result(2).q)


def test_a_stiff_batch_member_that_diverges_stops_alone():
    ctrl = mc.PIDGravity(ARM, Kp=10, Ki=2, Kv=5)
    q0 = np.zeros((3, 2))
    q0[1] = [2e6, 0.0]  # beyond the bound
    br = simulate_batch(ARM, ctrl, REF, q0=q0, t_final=2, mode="auto", rtol=1e-6, atol=1e-6)
    assert br.status == ["ok", "diverged", "ok"]
    alone = mc.simulate(ARM, ctrl, REF, q0=q0[0], t_final=2, mode="auto", rtol=1e-6, atol=1e-6)
    assert np.array_equal(br.result(0).q, alone.q) and np.array_equal(br.result(2).q, alone.q)


def test_a_batch_refuses_a_fixed_step_mode():
    with pytest.raises(ValueError, match="^mode: a batch runs one of adaptive, stiff, auto"):
        simulate_batch(ARM, mc.PDGravity(ARM, Kp=1, Kv=1), REF, q0=np.zeros((2, 2)), t_final=1, mode="zoh")
