"""Every claim of scenarios.md for the five set-point scenarios, and the torque
recomputed from the recorded states by the test's own implementation of each law."""

import math

import numpy as np
import pytest

import manipctl as mc
from manipctl.analysis import setpoint_offset
from manipctl.scenarios import builtin_names, load_scenario
from manipctl.scenarios.runner import run_scenario

NAMES = [
    "pd-gravity",
    "pd-gravity-mismatch",
    "pd-gravity-high-gain",
    "pid-gravity",
    "task-pd-gravity",
]


@pytest.fixture(scope="module")
def runs():
    cache = {}
    return {n: run_scenario(n, _cache=cache) for n in NAMES}


def test_builtins_are_shipped():
    assert set(NAMES) <= set(builtin_names())


@pytest.mark.parametrize("name", NAMES)
def test_every_claim_holds(runs, name):
    res = runs[name]
    assert res.status == "ok"
    assert res.metrics["claims"], "a scenario without claims checks nothing"
    for cname, c in res.metrics["claims"].items():
        assert c["passed"], (cname, c)


def test_pd_gravity_converges(runs):
    r = runs["pd-gravity"]
    assert r.t[-1] == pytest.approx(20.0)
    assert np.linalg.norm(r.q[-1] - np.array([math.pi / 2, math.pi / 3])) < 1e-6


def test_mismatch_offset_is_the_root():
    arm = mc.TwoLinkArm()
    wrong = arm.scaled(1.1, ["m1", "m2", "l1", "l2"])
    qd = np.array([math.pi / 2, math.pi / 3])
    root = setpoint_offset(arm, wrong, 10 * np.eye(2), qd)
    # the root satisfies Kp q~ = g^(q_d + q~) - g(q_d + q~) ...
    q = qd + root
    assert np.allclose(10 * root, wrong.gravity(q) - arm.gravity(q), rtol=0, atol=1e-12)
    # ... is the offset of Fig. 15: measured (-0.0323, -0.0406) rad ...
    assert np.all((root < -0.03) & (root > -0.045))
    # ... and the simulation settles onto it
    res = run_scenario("pd-gravity-mismatch")
    assert np.abs(res.q[-1] - q).max() < 1e-6


def test_high_gain_tradeoff(runs):
    lo, hi = runs["pd-gravity-mismatch"], runs["pd-gravity-high-gain"]
    assert hi.metrics["steady_state_error"] < 0.5 * lo.metrics["steady_state_error"]
    assert hi.metrics["peak_abs_u"] > 2 * lo.metrics["peak_abs_u"]


def test_pid_offset_decays(runs):
    r = runs["pid-gravity"]
    e = np.linalg.norm(r.error, axis=1)
    at = lambda t: e[np.searchsorted(r.t, t)]  # noqa: E731
    assert at(10) > at(20) > at(30) > at(40)
    assert at(40) < 1e-4


def test_task_pd_reaches_x_d(runs):
    r = runs["task-pd-gravity"]
    assert np.allclose(r.x[0], [0.4, 0.0], atol=1e-12)
    assert np.linalg.norm(r.x[-1] - [0.1, 0.3]) < 1e-6


# --- the laws, re-implemented here from the chapter ------------------------------
def _gravity(p, q):
    m1, m2, l1, l2, lc1, lc2, _, _, g = p
    c12 = np.cos(q[:, 0] + q[:, 1])
    return np.stack(
        [(m1 * lc1 + m2 * l1) * g * np.cos(q[:, 0]) + m2 * lc2 * g * c12, m2 * lc2 * g * c12], 1
    )


def _jacobian(p, q):
    l1, l2 = p[2], p[3]
    s1, c1 = np.sin(q[:, 0]), np.cos(q[:, 0])
    s12, c12 = np.sin(q[:, 0] + q[:, 1]), np.cos(q[:, 0] + q[:, 1])
    return np.stack(
        [
            np.stack([-l1 * s1 - l2 * s12, -l2 * s12], 1),
            np.stack([l1 * c1 + l2 * c12, l2 * c12], 1),
        ],
        1,
    )


def _recompute(name, r):
    sc = load_scenario(name)
    p = sc.model.params
    a = sc.controller_args
    if sc.law == "pd-gravity":  # Eq. 20
        return -r.dq * a["Kv"] - (r.q - r.q_d_) * a["Kp"] + _gravity(p, r.q)
    if sc.law == "pid-gravity":  # Eq. 106
        return -r.dq * a["Kv"] - (r.q - r.q_d_) * a["Kp"] - a["Ki"] * r.integral + _gravity(p, r.q)
    if sc.law == "task-pd-gravity":  # Eq. 28, corrected sign
        # x from the plant's kinematics (Eq. 17), J from the model's
        pp = sc.plant.params
        l1, l2 = pp[2], pp[3]
        x = np.stack(
            [
                l1 * np.cos(r.q[:, 0]) + l2 * np.cos(r.q.sum(1)),
                l1 * np.sin(r.q[:, 0]) + l2 * np.sin(r.q.sum(1)),
            ],
            1,
        )
        dx = np.einsum("kij,kj->ki", _jacobian(pp, r.q), r.dq)
        f = a["Kv"] * dx + a["Kp"] * (x - r.pos_d)
        return -np.einsum("kji,kj->ki", _jacobian(p, r.q), f) + _gravity(p, r.q)
    raise AssertionError(sc.law)


@pytest.mark.parametrize("name", NAMES)
def test_recorded_torque_recomputed_by_hand(runs, name):
    r = runs[name]
    r.q_d_ = r.pos_d
    u = _recompute(name, r)
    assert np.abs(u - r.u).max() < 1e-9
    # and the integral state really is the integral of q~ (PID)
    if "integral" in r.states:
        assert np.allclose(r.dz, r.q - r.pos_d, atol=1e-12)


def _pair(tmp_path, a, b, kp):
    """Scenario ``a`` with a compare claim on ``b`` (a file beside it)."""
    (tmp_path / f"{a}.toml").write_text(f"""
name = "{a}"
[plant]
robot = "two-link"
[controller]
law = "pd-gravity"
Kp = {kp}
Kv = 20
[reference]
kind = "setpoint"
q_d = [0.5, 0.5]
[initial]
q0 = [0.0, 0.0]
[simulation]
t_final = 2.0
[[claims]]
name = "peak torque compared with {b}"
kind = "versus"
metric = "peak_abs_u"
relation = "{'>' if kp > 50 else '<'}"
other = "{b}"
""")
    return tmp_path / f"{a}.toml"


def test_threads_sharing_a_cache_run_each_scenario_once_and_never_wait_on_each_other(
    tmp_path, monkeypatch
):
    """reproduce simulates in threads with one cache: a scenario another thread is
    running is waited for, not simulated again, and two scenarios whose claims name
    each other (a cycle) both finish."""
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    from manipctl.scenarios import runner

    calls, lock = [], threading.Lock()
    real = runner.simulate_scenario

    def counted(scenario, **kw):
        with lock:
            calls.append(scenario.name)
        time.sleep(0.5 if scenario.name == "soft" else 0.0)  # stiff needs soft in flight
        return real(scenario, **kw)

    monkeypatch.setattr(runner, "simulate_scenario", counted)
    paths = [_pair(tmp_path, "stiff", "soft", 100), _pair(tmp_path, "soft", "stiff", 10)]
    cache: dict = {}
    with ThreadPoolExecutor(2) as pool:
        runs = [pool.submit(runner.run_scenario, p, _cache=cache) for p in paths * 2]
        results = [f.result(timeout=120) for f in runs]
    assert sorted(calls) == ["soft", "stiff"]  # four requests, two simulations
    for res in results:
        (claim,) = res.metrics["claims"].values()
        assert claim["passed"] is True and res.metrics["all_claims_passed"]
    assert all(isinstance(v, runner.SimResult) for v in cache.values())
    # a run that raises leaves nothing behind: the next request runs it again
    monkeypatch.setattr(runner, "simulate_scenario", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        runner.run_scenario(paths[0], _cache=cache, t_final=1.0)
    assert len(cache) == 2
