"""Batch throughput and step-API latency (issue: speed at scale and on hardware).

- manipctl batch: 10,000 runs of 20 s of PD + gravity with scattered initial
  states, against the same 10,000 runs one by one with ``manipctl.simulate``.
- the step API: the median and p99 latency of ``StepController.step`` for the
  two-link arm (PD + gravity); the Panda's is in ``real_arms.py``.
"""

from __future__ import annotations

import time

import numpy as np

import manipctl as mc
from manipctl.simulate.batch import simulate_batch
from real_arms import latency, rk4_held


def batch(B=10_000, T=20.0):
    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, Kp=10, Kv=5)
    ref = mc.Reference.setpoint([np.pi / 2, np.pi / 3])
    q0 = np.tile([np.pi / 4, np.pi / 6], (B, 1)) + np.random.default_rng(0).normal(
        scale=0.1, size=(B, 2)
    )
    simulate_batch(arm, ctrl, ref, q0=q0[:2], t_final=1.0)  # warm
    t0 = time.perf_counter()
    br = simulate_batch(arm, ctrl, ref, q0=q0, t_final=T, dt_out=0.1)
    t_batch = time.perf_counter() - t0
    k = 200  # singles: time a sample and scale
    t0 = time.perf_counter()
    for b in range(k):
        mc.simulate(arm, ctrl, ref, q0=q0[b], t_final=T, dt_out=0.1)
    t_single = (time.perf_counter() - t0) * B / k
    ok = br.status.count("ok")
    print(
        f"batch: {B} runs of {T:g} s (PD + gravity, rtol 1e-10) in {t_batch:.2f} s = "
        f"{B * T / t_batch:,.0f} simulated s per wall s ({ok} ok); one by one: {t_single:.1f} s "
        f"(estimated from {k}); ratio {t_single / t_batch:.1f}x (target >= 15,000 sim-s/s)"
    )


def pd_gravity_field(T=20.0, rate=1000.0):
    """PD + gravity, 20 s, on the chapter's arm: every way a user could run it.
    Returns rows (name, wall s, note)."""
    import mujoco
    import pinocchio as pin
    from scipy.integrate import solve_ivp

    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, Kp=10, Kv=5)
    ref = mc.Reference.setpoint([np.pi / 2, np.pi / 3])
    q0 = np.array([np.pi / 4, np.pi / 6])
    qd = ref(0)[:2]
    Kp, Kv = 10 * np.eye(2), 5 * np.eye(2)
    M, C, D, G = arm.inertia, arm.coriolis, arm.damping, arm.gravity

    def law(q, dq):
        return -Kv @ dq - Kp @ (q - qd) + G(q)

    def f_np(q, dq, u):
        return np.linalg.solve(M(q), u - (C(q, dq) + D(q)) @ dq - G(q))

    rows = []

    def timed(name, fn, note):
        fn()  # warm
        t0 = time.perf_counter()
        fn()
        rows.append((name, time.perf_counter() - t0, note))

    def scipy_run():
        def rhs(t, y):
            return np.concatenate([y[2:], f_np(y[:2], y[2:], law(y[:2], y[2:]))])

        solve_ivp(rhs, (0, T), np.concatenate([q0, [0, 0]]), rtol=1e-10, atol=1e-10,
                  t_eval=np.linspace(0, T, 2001))  # fmt: skip

    def rk4(f):
        h = 1.0 / rate
        q, dq = q0.copy(), np.zeros(2)
        for _ in range(int(T * rate)):
            u = law(q, dq)
            q, dq = rk4_held(f, q, dq, u, h)

    urdf = mc.UrdfRobot.two_link()
    model = urdf._pin_model
    data = model.createData()
    Dd = np.diag(urdf.damping(q0))

    def f_pin(q, dq, u):
        return pin.aba(model, data, q, dq, u - Dd * dq)

    mp = mc.MujocoPlant.two_link()

    def mj_loop():
        m, d = mp.model, mp.data
        m.opt.timestep = 1.0 / rate
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        for _ in range(int(T * rate)):
            d.qfrc_applied[:] = law(d.qpos, d.qvel)
            mujoco.mj_step(m, d)

    timed("SciPy solve_ivp (RK45) + NumPy", scipy_run, "rtol 1e-10")
    timed("Python RK4 loop + NumPy", lambda: rk4(f_np), "1 kHz, u held")
    timed("Pinocchio ABA RK4 loop", lambda: rk4(f_pin), "1 kHz, u held")
    timed("MuJoCo mj_step loop, controller in Python", mj_loop, "1 kHz, MuJoCo RK4")
    timed(
        "manipctl simulate (adaptive)",
        lambda: mc.simulate(arm, ctrl, ref, q0=q0, t_final=T),
        "rtol 1e-10",
    )
    timed("manipctl simulate (zoh, 1 kHz)",
          lambda: mc.simulate(arm, ctrl, ref, q0=q0, t_final=T, mode="zoh", rate_hz=rate), "1 kHz, u held")  # fmt: skip
    B = 2000
    Q0 = np.tile(q0, (B, 1))
    simulate_batch(arm, ctrl, ref, q0=Q0[:2], t_final=1.0)
    t0 = time.perf_counter()
    simulate_batch(arm, ctrl, ref, q0=Q0, t_final=T, dt_out=0.1)
    rows.append(
        (
            "manipctl simulate_batch, per run",
            (time.perf_counter() - t0) / B,
            f"{B} runs, rtol 1e-10",
        )
    )
    return rows


def field_table(out_dir: str | None = "results/bench"):
    """Print the Markdown table of every way to run PD + gravity and draw its plot."""
    rows = pd_gravity_field()
    base = rows[0][1]
    print("\n| PD + gravity, 20 s simulated | wall time | vs SciPy | note |\n|---|---|---|---|")
    for name, t, note in rows:
        print(f"| {name} | {t * 1e3:.2f} ms | {base / t:.1f}x | {note} |")
    if out_dir:
        import matplotlib

        matplotlib.use("Agg")
        from pathlib import Path

        import matplotlib.pyplot as plt

        Path(out_dir).mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(7.5, 3.6))
        ax.barh([r[0] for r in rows][::-1], [r[1] * 1e3 for r in rows][::-1])
        ax.set_xscale("log")
        ax.set_xlabel("wall time for 20 s of PD + gravity (ms, log)")
        fig.subplots_adjust(left=0.45, right=0.97, bottom=0.15, top=0.95)
        fig.savefig(Path(out_dir) / "field.png", dpi=110)
        plt.close(fig)
        print(f"\nwrote {Path(out_dir) / 'field.png'}")


def main():
    field_table()
    batch()
    arm = mc.TwoLinkArm()
    med, p99 = latency(
        mc.PDGravity(arm, Kp=10, Kv=5), mc.Reference.setpoint([1.0, 0.5]), np.array([0.3, 0.2])
    )
    print(
        f"step API, two-link PD + gravity: median {med:.2f} us, p99 {p99:.2f} us (target <= 2 us, p99 <= 3x)"
    )
    # the Panda's step API (Slotine-Li, adaptive Jacobian) is in real_arms.step_api


if __name__ == "__main__":
    main()
