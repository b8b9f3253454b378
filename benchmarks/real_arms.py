"""Real arms at full speed (issue 12): every number a ratio against a baseline
measured in the same run.

1. Panda and UR5 Slotine-Li, 10 s at 1 kHz (sample-and-hold, RK4 on the plant)
   against the NumPy + Pinocchio loop (``aba`` plant, Pinocchio's regressor in the law).
2. The Panda step API (Slotine-Li, adaptive Jacobian): median and p99 per step, and
   the floor of any Slotine-Li step here (the call from Python, two Newton-Euler
   passes at Pinocchio's C++ speed).
3. One Panda closed-loop right-hand side (plant + Slotine-Li law) per evaluation,
   beside Pinocchio's ``aba`` and ``rnea`` per call from Python.
4. A 7-DOF ``simulate_batch`` (1000 Panda runs) against the same runs one by one.
5. The shipped ``robustness`` sweep, one by one (as before) against batched chunks,
   in simulated seconds per wall second.
6. The whole ``manipctl reproduce``, warm.

Run with ``make bench`` (all of benchmarks/run.py) or ``python benchmarks/real_arms.py``.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from numba import njit

import manipctl as mc
from manipctl.robots.urdf import UrdfRobot
from manipctl.simulate.batch import simulate_batch
from manipctl.simulate.realtime import StepController

Q0 = {
    "panda": np.array([0, -0.5, 0, -2.0, 0, 1.5, 0.8]),
    "ur5": np.array([0.1, -1.0, 1.2, -1.5, -1.5, 0.2]),
}


def setup(name):
    r = UrdfRobot.from_example(name)
    q0 = Q0[name]
    ref = mc.Reference(q0, terms=[(0.3 * np.ones(r.n), np.linspace(0.8, 1.6, r.n), np.zeros(r.n))])
    Ks = 100 * np.diag(r.inertia(q0))  # per joint: the wrist is light
    ctrl = mc.SlotineLi(r, Ks=Ks, lam=5, L=1e-12, theta_hat0=r.dynamic_params)
    return r, ref, ctrl, Ks


def rk4_held(f, q, dq, u, h):
    """One RK4 step of q'' = f(q, dq, u) with u held (the baselines' plant step)."""
    k1q, k1v = dq, f(q, dq, u)
    k2q, k2v = dq + 0.5 * h * k1v, f(q + 0.5 * h * k1q, dq + 0.5 * h * k1v, u)
    k3q, k3v = dq + 0.5 * h * k2v, f(q + 0.5 * h * k2q, dq + 0.5 * h * k2v, u)
    k4q, k4v = dq + h * k3v, f(q + h * k3q, dq + h * k3v, u)
    return q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)


def numpy_pinocchio(r, Ks, lam, L):
    """The Slotine-Li loop a user would write with NumPy and Pinocchio."""
    model = r._pin_model
    data = model.createData()
    n = r.n
    D = np.diag(r.damping(np.zeros(n)))

    def regressor(q, dq, dqr, ddqr):
        Yp = pin.computeJointTorqueRegressor(model, data, q, dq + dqr, np.zeros(n))
        Ym = pin.computeJointTorqueRegressor(model, data, q, dq - dqr, np.zeros(n))
        Yg = pin.computeJointTorqueRegressor(model, data, q, np.zeros(n), ddqr)
        return np.hstack([0.25 * (Yp - Ym) + Yg, np.diag(dqr)])

    def law(t, q, dq, theta, ref):
        r_ = ref(t)
        qd, dqd, ddqd = r_[:n], r_[n : 2 * n], r_[2 * n :]
        dqr = dqd - lam * (q - qd)
        ddqr = ddqd - lam * (dq - dqd)
        s = dq - dqr
        Y = regressor(q, dq, dqr, ddqr)
        return -Ks * s + Y @ theta, -L * (Y.T @ s)

    def f(q, dq, u):
        return pin.aba(model, data, q, dq, u - D * dq)

    return law, f


def loop_1khz(name, T=10.0, h=1e-3, rounds=3):
    """Slotine-Li 10 s at 1 kHz: manipctl (zoh) against NumPy + Pinocchio, run in
    alternation ``rounds`` times; the best of each (this machine is noisy)."""
    r, ref, ctrl, Ks = setup(name)
    n = r.n
    law, f = numpy_pinocchio(r, Ks, 5.0, 1e-12)
    q, dq = ref(0)[:n], ref(0)[n : 2 * n]
    mc.simulate(r, ctrl, ref, q0=q, dq0=dq, t_final=0.01, mode="zoh", rate_hz=1000)  # warm

    def numpy_loop():
        qq, vv, th = q.copy(), dq.copy(), ctrl.z0.copy()
        traj = [qq.copy()]
        for k in range(int(round(T / h))):
            u, dth = law(k * h, qq, vv, th, ref)
            qq, vv = rk4_held(f, qq, vv, u, h)
            th = th + h * dth
            traj.append(qq.copy())
        return np.array(traj)

    t_mc = t_np = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        res = mc.simulate(r, ctrl, ref, q0=q, dq0=dq, t_final=T, mode="zoh", rate_hz=1000,
                          dt_out=h)  # fmt: skip
        t_mc = min(t_mc, time.perf_counter() - t0)
        t0 = time.perf_counter()
        traj = numpy_loop()
        t_np = min(t_np, time.perf_counter() - t0)
    diff = np.abs(traj[:1001] - res.q[:1001]).max()
    print(
        f"{name} Slotine-Li, 10 s at 1 kHz (sample-and-hold, RK4): manipctl {t_mc:.3f} s, "
        f"NumPy + Pinocchio {t_np:.2f} s (best of {rounds}, alternating), ratio "
        f"{t_np / t_mc:.1f}x (target >= 3x; max |q diff| over the first 1 s {diff:.1e} rad; "
        f"status {res.status})"
    )
    return t_np / t_mc


def latency(ctrl, ref, q, n=20_000):
    """Median and p99 of StepController.step (us) with q, dq and the task-space
    measurement given; every step must run the law (no watchdog fault)."""
    sc = StepController(ctrl, ref, rate_hz=1000)
    robot = ctrl.model
    dq = np.full_like(q, 0.1)
    x, dx = robot.fkine(q), robot.jacobian(q) @ dq
    ts = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        sc.step(k * 1e-3, q, dq, x, dx)
        ts[k] = clock() - t0
    assert not any(sc.faults.values()), sc.faults  # the law ran at every step
    return np.median(ts) * 1e6, np.percentile(ts, 99) * 1e6


def step_api():
    r = UrdfRobot.from_example("panda")
    q0 = Q0["panda"]
    ref = mc.Reference(q0, terms=[(0.3 * np.ones(7), np.linspace(0.8, 1.6, 7), np.zeros(7))])
    sl = mc.SlotineLi(r, Ks=20, lam=5, L=1.0, theta_hat0=np.zeros(r.p_d))
    task = mc.Reference.setpoint(r.fkine(q0) + 0.02, space="task")
    aj = mc.AdaptiveJacobian(r, Kp=200, Kv=20, alpha=2, Lk=1.0, Ld=1.0)
    pd = mc.PDGravity(r, Kp=100, Kv=20)
    rows = []
    for name, ctrl, rr, target in (
        ("PD + gravity", pd, ref, None),
        ("Slotine-Li", sl, ref, 4.0),
        ("adaptive Jacobian", aj, task, 10.0),
    ):
        med, p99 = latency(ctrl, rr, q0 + 0.05)
        goal = f"target <= {target:g} us" if target else "baseline"
        rows.append((name, med, p99))
        print(f"step API, Panda {name}: median {med:.2f} us, p99 {p99:.2f} us ({goal})")
    base = rows[0][1]
    print(f"  (Slotine-Li / PD + gravity: {rows[1][1] / base:.2f}, adaptive Jacobian / PD + "
          f"gravity: {rows[2][1] / base:.2f}, same run)")  # fmt: skip
    step_floor(r)


def _median_call(f, *args, n=20_000):
    ts = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        f(*args)
        ts[k] = clock() - t0
    return float(np.median(ts)) * 1e6


@njit(nogil=True)
def _empty_step(t, q, dq, x, dx, have_x, state):
    return 0


def step_floor(r):
    """What any Slotine-Li step on the Panda must cost here: the call from Python
    into compiled code (an empty function with the step kernel's 7 arguments), and
    Y theta plus Y^T s, each at least one Newton-Euler pass, timed as Pinocchio's
    C++ rnea (the Panda's call minus a 1-joint model's call, which is the binding's
    own cost and one joint's work: so a little under the truth, as a floor should be)."""
    q = np.zeros(r.n)
    e = np.zeros(3)
    _empty_step(0.0, q, q, e, e, True, q)
    call = _median_call(_empty_step, 0.0, q, q, e, e, True, q)
    model = r._pin_model
    data = model.createData()
    one = pin.Model()
    j = one.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j")
    one.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    one_data = one.createData()
    z1 = np.zeros(1)
    rng = np.random.default_rng(0)
    qq, vv, aa = (rng.standard_normal(r.n) for _ in range(3))
    rnea = _median_call(pin.rnea, model, data, qq, vv, aa) - _median_call(pin.rnea, one, one_data, z1, z1, z1)
    floor = call + 2 * rnea
    side = "below" if floor > 4.0 else "above"
    print(f"  floor of a Slotine-Li step here: the Python-to-compiled call {call:.2f} us + 2 "
          f"Newton-Euler passes at Pinocchio's C++ speed (2 x {rnea:.2f} us) = {floor:.2f} us "
          f"(the 4 us target is {side} it by {abs(4.0 - floor):.2f} us)")  # fmt: skip


def rhs_cost():
    """Per evaluation of the closed-loop right-hand side: RK4 at 1 kHz calls it 4
    times per period, so 10 s is 40,000 evaluations (plus the law once per stage)."""
    r, ref, ctrl, _ = setup("panda")
    n = r.n
    q, dq = ref(0)[:n], ref(0)[n : 2 * n]
    mc.simulate(r, ctrl, ref, q0=q, dq0=dq, t_final=0.01, mode="rk4", rate_hz=1000)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        mc.simulate(r, ctrl, ref, q0=q, dq0=dq, t_final=10.0, mode="rk4", rate_hz=1000, dt_out=0.1)
        best = min(best, time.perf_counter() - t0)
    per = best / 40_000
    model = r._pin_model
    data = model.createData()
    u = r.gravity(q)
    ta, tr = [], []
    for _ in range(20_000):
        t0 = time.perf_counter()
        pin.aba(model, data, q, dq, u)
        ta.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        pin.rnea(model, data, q, dq, u)
        tr.append(time.perf_counter() - t0)
    a, b = statistics.median(ta), statistics.median(tr)
    print(
        f"Panda closed-loop right-hand side (ABA plant + Slotine-Li law, one-pass Y theta and "
        f"Y^T s): {per * 1e6:.2f} us per evaluation; Pinocchio from Python: aba {a * 1e6:.2f} us, "
        f"rnea {b * 1e6:.2f} us per call (ratio rhs / (aba + rnea) {per / (a + b):.2f})"
    )
    print(
        "  Newton-Euler passes per evaluation: 2 kinematics sweeps (plant, law), the 3 ABA "
        "sweeps, 1 bilinear Newton-Euler pass (forward + backward) and 1 forward pass for "
        "Y^T s; before: 7 (M) + 14 (C) + 1 (g) for the plant, 3 regressor passes, 4 kinematics"
    )


def batch_7dof(B=1000, T=2.0):
    r, ref, ctrl, _ = setup("panda")
    n = r.n
    rng = np.random.default_rng(0)
    q0 = ref(0)[:n] + rng.normal(scale=0.05, size=(B, n))
    dq0 = np.tile(ref(0)[n : 2 * n], (B, 1))
    kw = dict(t_final=T, rtol=1e-8, atol=1e-8, dt_out=0.1)
    simulate_batch(r, ctrl, ref, q0=q0[:2], dq0=dq0[:2], **{**kw, "t_final": 0.1})  # warm
    t0 = time.perf_counter()
    br = simulate_batch(r, ctrl, ref, q0=q0, dq0=dq0, **kw)
    t_batch = time.perf_counter() - t0
    k = 50
    t0 = time.perf_counter()
    for b in range(k):
        mc.simulate(r, ctrl, ref, q0=q0[b], dq0=dq0[b], **kw)
    t_single = (time.perf_counter() - t0) * B / k
    ok = br.status.count("ok")
    print(
        f"7-DOF batch: {B} Panda Slotine-Li runs of {T:g} s in {t_batch:.2f} s ({ok} ok); one by "
        f"one {t_single:.2f} s (estimated from {k}); ratio {t_single / t_batch:.1f}x"
    )


def sweep(repeat=2):
    from manipctl import sweep as sw

    spec = sw.load_sweep("robustness")
    rows = sw.design(spec)
    sim = len(rows) * spec.sim.get("t_final", 20.0)
    sw.run_chunk(spec, rows[:4], batch=True)  # warm both paths
    sw.run_chunk(spec, rows[:4], batch=False)
    size = spec.chunk_size
    chunks = [rows[i : i + size] for i in range(0, len(rows), size)]
    times = {}
    for batch in (False, True, False, True)[: 2 * repeat]:
        t0 = time.perf_counter()
        out = [r for c in chunks for r in sw.run_chunk(spec, c, batch=batch)]
        times.setdefault(batch, []).append(time.perf_counter() - t0)
        if batch:
            table_b = out
        else:
            table_1 = out
    same = all(
        a["steady_state_error"] == b["steady_state_error"] or a["status"] != "ok"
        for a, b in zip(table_1, table_b, strict=True)
    )
    before, after = min(times[False]), min(times[True])
    print(
        f"robustness sweep ({len(rows)} runs, {sim:g} simulated s): one by one "
        f"{sim / before:,.0f} sim-s per wall s, batched chunks {sim / after:,.0f}; ratio "
        f"{before / after:.1f}x (target >= 3x; identical metrics: {same})"
    )


def reproduce():
    """The whole ``manipctl reproduce`` into one folder, three times: the first draws
    every figure (numba's cache already warm), the next two find every run identical
    and keep its figures (manipctl.viz.figcache): the warm time."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [str(Path(sys.executable).with_name("manipctl")), "reproduce", "--out", out]
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
    print(f"manipctl reproduce: {times[0]:.1f} s drawing every figure; warm (identical runs, "
          f"figures kept) {min(times[1:]):.1f} s (target <= 10 s)")  # fmt: skip


def main():
    loop_1khz("panda")
    loop_1khz("ur5")
    step_api()
    rhs_cost()
    batch_7dof()
    sweep()
    reproduce()


if __name__ == "__main__":
    main()
