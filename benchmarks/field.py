"""Batch throughput and step-API latency (issue: speed at scale and on hardware).

- manipctl batch: 10,000 runs of 20 s of PD + gravity with scattered initial
  states, against the same 10,000 runs one by one with ``manipctl.simulate``.
- the step API: the median and p99 latency of ``StepController.step`` for the
  two-link arm (PD + gravity) and the Panda (Slotine-Li, 77 parameters).
"""

from __future__ import annotations

import time

import numpy as np

import manipctl as mc
from manipctl.batch import simulate_batch
from manipctl.realtime import StepController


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


def latency(ctrl, ref, q, n=20_000):
    sc = StepController(ctrl, ref, rate_hz=1000)
    dq = np.zeros_like(q)
    ts = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        sc.step(k * 1e-3, q, dq)
        ts[k] = clock() - t0
    return np.median(ts) * 1e6, np.percentile(ts, 99) * 1e6


def main():
    batch()
    arm = mc.TwoLinkArm()
    med, p99 = latency(
        mc.PDGravity(arm, Kp=10, Kv=5), mc.Reference.setpoint([1.0, 0.5]), np.array([0.3, 0.2])
    )
    print(
        f"step API, two-link PD + gravity: median {med:.2f} us, p99 {p99:.2f} us (target <= 2 us, p99 <= 3x)"
    )
    panda = mc.UrdfRobot.from_example("panda")
    q0 = np.array([0, -0.5, 0, -2.0, 0, 1.5, 0.8])
    ref = mc.Reference(q0, terms=[(0.3 * np.ones(7), np.linspace(0.8, 1.6, 7), np.zeros(7))])
    ctrl = mc.SlotineLi(panda, Ks=20, lam=5, L=1.0, theta_hat0=np.zeros(panda.p_d))
    med, p99 = latency(ctrl, ref, q0, n=5000)
    print(
        f"step API, Panda Slotine-Li: median {med:.2f} us, p99 {p99:.2f} us (target <= 30 us, p99 <= 3x)"
    )


if __name__ == "__main__":
    main()
