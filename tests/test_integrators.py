"""The compiled integrators: tableau, accuracy, fixed-step modes, divergence."""

import importlib
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.integrate._ivp.rk import RK45

import manipctl as mc
from manipctl.simulate import integrators as ig

Q0 = [math.pi / 4, math.pi / 6]
QD = [math.pi / 2, math.pi / 3]


def test_tableau_matches_scipy_rk45():
    assert np.allclose(ig.DENSE_P, RK45.P, rtol=0, atol=1e-15)
    assert np.allclose(ig.DP_A[:6, :5], RK45.A, rtol=0, atol=1e-16)
    assert np.allclose(ig.DP_A[6, :6], RK45.B, atol=1e-16)  # first same as last
    assert np.allclose(ig.DP_E, RK45.E, atol=1e-16)
    assert np.allclose(ig.DP_C[:6], RK45.C, atol=1e-16)
    assert ig.DP_C[6] == 1.0


def test_tableaux_are_consistent():
    """Row sums of A equal C (every stage at its own time), and the weights sum to 1."""
    for A, C in ((ig.DP_A, ig.DP_C), (ig.RK4_A, ig.RK4_C)):
        assert np.allclose(A.sum(axis=1), C, rtol=0, atol=1e-15)
        assert np.allclose(np.triu(A), 0)  # explicit
    assert abs(ig.RK4_B.sum() - 1) < 1e-15 and abs(ig.DP_E.sum()) < 1e-15


@pytest.fixture(scope="module")
def pd_runs():
    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, 10, 5)
    ref = mc.Reference.setpoint(QD)
    run = lambda **kw: mc.simulate(arm, ctrl, ref, q0=Q0, t_final=20, **kw)  # noqa: E731
    return {
        "adaptive": run(),
        "tight": run(rtol=1e-13, atol=1e-13),
        "rk4_1k": run(mode="rk4", rate_hz=1000),
        "rk4_2k": run(mode="rk4", rate_hz=2000),
        "zoh_1k": run(mode="zoh", rate_hz=1000),
    }


def test_adaptive_accuracy(pd_runs):
    err = np.abs(pd_runs["adaptive"].q - pd_runs["tight"].q).max()
    assert err < 1e-8, err


def test_adaptive_agrees_with_scipy_dop853():
    """An independent integrator (SciPy DOP853) on the same closed loop."""
    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, 10, 5)
    res = mc.simulate(arm, ctrl, mc.Reference.setpoint(QD), q0=Q0, t_final=5)

    def f(t, y):
        q, dq = y[:2], y[2:]
        u, _ = ctrl.law(t, q, dq, arm.fkine(q), arm.jacobian(q) @ dq, [], [*QD, 0, 0, 0, 0])
        return np.concatenate([dq, arm.forward_dynamics(q, dq, u)])

    sol = solve_ivp(f, (0, 5), [*Q0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=res.t)
    assert np.abs(sol.y[:2].T - res.q).max() < 1e-8


def test_rk4_at_every_stage_converges_at_fourth_order(pd_runs):
    tight = pd_runs["tight"].q
    e1 = np.abs(pd_runs["rk4_1k"].q - tight).max()
    e2 = np.abs(pd_runs["rk4_2k"].q - tight).max()
    # measured: 1.96e-8 rad at 1 kHz (the first 10 ms dominate), 1.07e-9 at 2 kHz
    assert e1 < 2.5e-8
    assert e2 < 1e-8
    assert 12 < e1 / e2 < 24  # order 4: halving h divides the error by ~16


def test_sample_and_hold_at_1khz(pd_runs):
    err = np.abs(pd_runs["zoh_1k"].q - pd_runs["adaptive"].q).max()
    assert 1e-5 < err < 1e-3  # a real (not zero) sample-and-hold effect, below 1 mrad


def test_zoh_integral_state_uses_forward_euler():
    arm = mc.TwoLinkArm()
    ctrl = mc.PIDGravity(arm, 10, 2, 5)
    res = mc.simulate(
        arm,
        ctrl,
        mc.Reference.setpoint(QD),
        q0=Q0,
        t_final=0.05,
        mode="zoh",
        rate_hz=1000,
        dt_out=0.001,
    )
    z = res.integral
    expected = z[:-1] + 1e-3 * (res.q[:-1] - np.array(QD))
    assert np.allclose(z[1:], expected, rtol=0, atol=1e-15)


def test_divergence_keeps_the_trajectory():
    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, 10, 500)  # Kv T / M22 >> 2: the 50 Hz digital loop is unstable
    res = mc.simulate(
        arm, ctrl, mc.Reference.setpoint(QD), q0=Q0, t_final=20, mode="zoh", rate_hz=50, dt_out=0.02
    )
    assert res.status == "unstable_step"  # the step's instability, with its cause and remedy
    assert "diverged at t" in res.message and "sampled loop" in res.message
    assert 0 < res.t[-1] < 20
    assert len(res.t) > 2 and np.all(np.isfinite(res.q[:-1]))
    assert np.all(np.diff(res.t) > 0)


def test_adaptive_divergence_is_reported_not_raised():
    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, 10, 5)
    res = mc.simulate(arm, ctrl, mc.Reference.setpoint(QD), q0=Q0, t_final=20, bound=1.2)
    assert res.status == "diverged"
    assert np.abs(res.q[-1]).max() > 1.2  # the last state reached is kept
    assert np.abs(res.q[:-2]).max() <= 1.2
    assert res.t[-1] < 20


def test_max_steps_is_a_status():
    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, 10, 5)
    res = mc.simulate(arm, ctrl, mc.Reference.setpoint(QD), q0=Q0, t_final=20, max_steps=50)
    assert res.status == "max_steps"
    assert res.t[-1] < 20


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"q0": [0.0]}, "q0"),
        ({"q0": [0.0, float("nan")]}, "q0"),
        ({"t_final": -1}, "t_final"),
        ({"mode": "euler"}, "mode"),
        ({"dt_out": 0.0}, "dt_out"),
        ({"mode": "rk4", "rate_hz": 1000, "dt_out": 0.0015, "t_final": 0.003}, "dt_out"),
        ({"dq0": [1, 2, 3]}, "dq0"),
        ({"t_final": 1.005}, "t_final"),
    ],
)
def test_bad_simulate_arguments(kwargs, field):
    arm = mc.TwoLinkArm()
    args = {"q0": Q0, "t_final": 1.0, **kwargs}
    with pytest.raises(ValueError, match=rf"^{field}:"):
        mc.simulate(arm, mc.PDGravity(arm, 10, 5), mc.Reference.setpoint(QD), **args)


def test_reference_space_must_match():
    arm = mc.TwoLinkArm()
    with pytest.raises(ValueError, match="^reference:"):
        mc.simulate(
            arm,
            mc.PDGravity(arm, 10, 5),
            mc.Reference.setpoint([0.1, 0.3], space="task"),
            q0=Q0,
            t_final=1,
        )


@pytest.mark.parametrize("mode", ["adaptive", "zoh"])
def test_progress_reports_the_fraction_and_changes_nothing(mode, pd_runs):
    """simulate(progress=...) runs the compiled loop on a worker thread: the result is
    bit-identical, and the fractions it reports rise from 0 to 1."""
    seen = []
    arm = mc.TwoLinkArm()
    res = mc.simulate(
        arm, mc.PDGravity(arm, 10, 5), mc.Reference.setpoint(QD), q0=Q0, t_final=20,
        mode=mode, rate_hz=1000, progress=seen.append,
    )  # fmt: skip
    base = pd_runs["adaptive" if mode == "adaptive" else "zoh_1k"]
    assert np.array_equal(res.t, base.t) and np.array_equal(res.q, base.q)
    assert np.array_equal(res.u, base.u)
    assert seen and seen[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in seen)
    assert seen == sorted(seen)


def test_progress_follows_the_samples_written():
    """The watcher reads how far T has been filled while the integrator runs (here a
    slow stand-in that writes one sample every 0.15 s)."""
    import time

    from manipctl.simulate import _watched

    T = np.zeros(6)

    def slow(T):
        for i in range(1, 5):
            time.sleep(0.15)
            T[i] = 2.0 * i
        return "done"

    seen = []
    assert _watched(seen.append, T, 8.0, slow, T) == "done"
    assert any(0.0 < f < 1.0 for f in seen), seen  # seen while it ran, not only at the end
    assert seen[-1] == 1.0 and sorted(seen) == seen

    def broken(T):
        raise RuntimeError("inside")

    with pytest.raises(RuntimeError, match="inside"):
        _watched(seen.append, T, 8.0, broken, T)  # an error in the worker reaches the caller


def _panda_slotine_li():
    """The Panda from its ready pose, a Slotine-Li law that knows it and a sine
    reference: (panda, q0, reference, controller)."""
    from manipctl.robots.urdf import UrdfRobot

    panda = UrdfRobot.from_example("panda")
    q0 = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    ref = mc.Reference(q0, terms=[(0.3 * np.ones(7), np.linspace(0.8, 1.6, 7), np.zeros(7))])
    return panda, q0, ref, mc.SlotineLi(panda, Ks=20.0, lam=5, L=1e-3, theta_hat0=panda.dynamic_params)


def test_output_pass_in_two_halves_or_alongside_gives_the_one_pass_numbers(monkeypatch):
    """The recorded u, x, dx, reference, dz and V of a run long enough to share its
    output pass between two threads equal one pass over all the samples after the
    run, bit for bit: in two halves after the run (each with its own loop and
    workspace; with a progress report), or alongside the run (this thread
    integrating, the worker taking the samples written so far, some OUTPUT_CHUNK or
    more at a time, the two sharing the rest). On one core it does neither. (The
    Panda's Slotine-Li at 2001 samples: a pass of some 5 ms, so the threads overlap.)
    With the worker busy until the run has ended, this thread takes every sample
    and the follower, started late, finds none left."""
    sim_mod = importlib.import_module("manipctl.simulate.outputs")  # the output pass (mc.simulate is the function)
    panda, q0, ref, ctrl = _panda_slotine_li()
    calls = []
    real = ig.evaluate_outputs

    def counted(L, W, lyap, truth, T, Y, count, *arrays):
        calls.append(count)
        real(L, W, lyap, truth, T, Y, count, *arrays)

    def run(**kw):
        return mc.simulate(panda, ctrl, ref, q0=q0, t_final=2.0, dt_out=1e-3, rtol=1e-6, atol=1e-6, **kw)

    monkeypatch.setattr(ig, "evaluate_outputs", counted)
    monkeypatch.setattr(sim_mod, "_cores", lambda: 1)
    one = run()
    n = one.t.size
    assert calls == [n] and n >= sim_mod.SPLIT_OUTPUTS
    monkeypatch.setattr(sim_mod, "_cores", lambda: 2)
    for kw in ({"progress": lambda f: None}, {}):
        for _ in range(4):  # several: the threads overlap once the worker is warm
            calls.clear()
            shared = run(**kw)
            if kw:
                assert sorted(calls) == [n // 2, n - n // 2]
            else:  # chunks while it ran, then the last two halves
                assert sum(calls) == n and len(calls) >= 3, calls
            for name in ("q", "u", "x", "dx", "pos_d", "vel_d", "acc_d", "dz", "V"):
                a, b = getattr(shared, name), getattr(one, name)
                assert a.shape == b.shape and np.array_equal(a, b), name
    assert np.isfinite(shared.V).all() and np.abs(shared.u).max() > 0
    import threading

    gate = threading.Event()
    blocker = sim_mod._pool().submit(gate.wait, 60)  # the one worker, busy
    calls.clear()
    try:
        late = run()
    finally:
        gate.set()
        blocker.result()
    assert calls == [n]  # all here, in one call; the follower found nothing left
    for name in ("u", "x", "dz", "V"):
        assert np.array_equal(getattr(late, name), getattr(one, name)), name


def test_an_error_in_the_output_pass_alongside_reaches_the_caller(monkeypatch):
    """The worker's part of the pass failing (it never does by design) ends the run
    with that error, in the calling thread, instead of a wait for a share the worker
    will not compute or outputs never written. Bounded: the run is on a thread
    joined for at most 120 s."""
    import threading

    sim_mod = importlib.import_module("manipctl.simulate.outputs")
    monkeypatch.setattr(sim_mod, "_cores", lambda: 2)
    real = ig.evaluate_outputs

    def failing(*args):
        if threading.current_thread().name.startswith("manipctl-outputs"):
            raise MemoryError("on the worker")
        real(*args)

    monkeypatch.setattr(ig, "evaluate_outputs", failing)
    arm = mc.TwoLinkArm()
    args = (arm, mc.SlotineLi(arm, Ks=15, lam=10, L=50, theta_hat0=np.zeros(7)), mc.Reference.eq107())
    out: dict = {}

    def run():
        try:
            mc.simulate(*args, q0=[0, 0], t_final=30.0, rtol=1e-8, atol=1e-8)
        except MemoryError as e:
            out["error"] = e

    th = threading.Thread(target=run)
    th.start()
    th.join(timeout=120)
    assert not th.is_alive() and str(out.get("error")) == "on the worker"


def test_a_run_that_stops_early_keeps_every_output_alongside(monkeypatch):
    """A run that diverges with the output pass alongside it (the Panda at 1 kHz, Kd =
    20, torque held: unstable at t = 0.016 s) records the outputs of every sample it
    kept, its last state included, as one pass after it would."""
    from manipctl.robots.urdf import UrdfRobot

    sim_mod = importlib.import_module("manipctl.simulate.outputs")
    panda = UrdfRobot.from_example("panda")
    q0 = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    args = (panda, mc.PDGravity(panda, Kp=100.0, Kv=20.0), mc.Reference.setpoint(q0 + 0.2))
    kw = dict(q0=q0, t_final=1.0, dt_out=1e-3, mode="zoh", rate_hz=1000)
    monkeypatch.setattr(sim_mod, "_cores", lambda: 2)
    along = mc.simulate(*args, **kw)
    monkeypatch.setattr(sim_mod, "_cores", lambda: 1)
    one = mc.simulate(*args, **kw)
    assert along.status == one.status == "unstable_step" and 10 < along.t.size < 100
    for name in ("t", "q", "u", "x", "dz"):
        assert np.array_equal(getattr(along, name), getattr(one, name), equal_nan=True), name


def test_ready_samples_counts_the_rows_whose_time_is_written():
    T = np.array([0.0, 0.1, 0.2, np.nan, np.nan])
    assert ig.ready_samples(T, 0) == 3 and ig.ready_samples(T, 3) == 3
    T[3:] = [0.3, 0.4]
    assert ig.ready_samples(T, 1) == 5 and ig.ready_samples(T, 5) == 5


FORKED = """
import os, sys
import numpy as np
import manipctl as mc
from manipctl import simulate as _  # noqa: F401
sim = sys.modules["manipctl.simulate"]
sim._cores = lambda: 2  # split on any machine
arm = mc.TwoLinkArm(); ctrl = mc.PDGravity(arm, 10, 5); ref = mc.Reference.setpoint([1, 1])
r = mc.simulate(arm, ctrl, ref, q0=[0, 0], t_final=5)  # the pool's thread starts here
pid = os.fork()
if pid == 0:  # the child inherits the pool, not its thread
    r2 = mc.simulate(arm, ctrl, ref, q0=[0, 0], t_final=5)
    os._exit(0 if np.array_equal(r.u, r2.u) else 3)
import signal, time
end = time.monotonic() + 120  # bounded: a child that hangs is killed by its PID
while time.monotonic() < end:
    done, st = os.waitpid(pid, os.WNOHANG)
    if done:
        sys.exit(os.waitstatus_to_exitcode(st))
    time.sleep(0.05)
os.kill(pid, signal.SIGKILL)
os.waitpid(pid, 0)
sys.exit(4)
"""


def test_a_forked_process_makes_its_own_output_thread():
    """A process forked after a split output pass (a sweep's worker) runs its own
    (before the pool was per process, the child's pass waited forever on a thread it
    did not have)."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", FORKED], timeout=600, capture_output=True, text=True)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])  # 4: the child hung


def test_one_data_for_a_law_that_knows_its_plant(monkeypatch):
    """Where the law's model is the plant (the same kernels and numbers), the loop
    gives both one data, so the plant's step reuses the law's kinematics at the same
    q: the run is bit for bit the run with two data. A model that differs keeps its
    own."""
    sim_mod = importlib.import_module("manipctl.simulate.setup")
    panda, q0, ref, ctrl = _panda_slotine_li()
    L = sim_mod.loop_pieces(panda, ctrl, ref)
    assert L.pp is L.mp
    other = type(panda).from_example("panda")  # another object, the same model
    L = sim_mod.loop_pieces(other, ctrl, ref)
    assert sim_mod.same_model(other, panda) and L.pp is L.mp
    heavier = panda.replace(m7=2.0)  # a wrong link mass
    L = sim_mod.loop_pieces(heavier, ctrl, ref)
    assert not sim_mod.same_model(heavier, panda) and L.pp is not L.mp
    run = lambda: mc.simulate(panda, ctrl, ref, q0=q0, t_final=0.5, rtol=1e-8, atol=1e-8)  # noqa: E731
    shared = run()
    monkeypatch.setattr(sim_mod, "same_model", lambda a, b: False)
    L = sim_mod.loop_pieces(panda, ctrl, ref)
    assert L.pp is not L.mp
    own = run()
    assert shared.info["n_steps"] == own.info["n_steps"] > 10
    for name in ("q", "dq", "u", "x", "dz", "V"):
        assert np.array_equal(getattr(shared, name), getattr(own, name)), name


def test_two_threads_simulating_at_once_get_their_own_numbers(monkeypatch):
    """Two threads that simulate at once share the one output worker, each waiting
    for its own half: both get the numbers of a run alone, bit for bit."""
    import threading

    sim_mod = importlib.import_module("manipctl.simulate.outputs")
    monkeypatch.setattr(sim_mod, "_cores", lambda: 2)
    arm = mc.TwoLinkArm()
    jobs = {
        "slotine-li": (mc.SlotineLi(arm, Ks=15, lam=10, L=50, theta_hat0=np.zeros(7)), mc.Reference.eq107()),
        "pd": (mc.PDGravity(arm, 10, 5), mc.Reference.setpoint(QD)),
    }
    run = lambda name: mc.simulate(arm, *jobs[name], q0=[0, 0], t_final=6.0, rtol=1e-8, atol=1e-8)  # noqa: E731
    alone = {name: run(name) for name in jobs}
    together: dict = {}
    threads = [threading.Thread(target=lambda k=name: together.__setitem__(k, [run(k) for _ in range(3)]))
               for name in jobs]  # fmt: skip
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=300)
    for name, res in alone.items():
        assert res.t.size >= sim_mod.SPLIT_OUTPUTS and len(together[name]) == 3
        for r in together[name]:
            for field in ("q", "u", "x", "dz"):
                assert np.array_equal(getattr(r, field), getattr(res, field)), (name, field)
