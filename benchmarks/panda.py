"""Slotine-Li on the Panda: manipctl against a plain NumPy + Pinocchio implementation.

1. One Python-level controller evaluation (``Controller.law``: u and theta^' of
   Eq. 46-47 with the 77-parameter regressor) against the same in NumPy +
   Pinocchio (the regressor by polarization of ``computeJointTorqueRegressor``).
2. 10 s of the loop as a 1 kHz digital controller (sample-and-hold, RK4 on the
   plant, forward Euler on theta^) against the same loop in NumPy + Pinocchio
   (``aba`` for the plant).

Both run the same gains from the same state; the script prints the medians, the
ratios and the largest difference between the two trajectories.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import pinocchio as pin

import manipctl as mc
from manipctl.robots.urdf import UrdfRobot

Q0 = np.array([0, -0.5, 0, -2.0, 0, 1.5, 0.8])


def setup():
    r = UrdfRobot.from_example("panda")
    ref = mc.Reference(Q0, terms=[(0.3 * np.ones(7), np.linspace(0.8, 1.6, 7), np.zeros(7))])
    Ks = 100 * np.diag(r.inertia(Q0))  # per joint: the wrist is light
    ctrl = mc.SlotineLi(r, Ks=Ks, lam=5, L=1e-12, theta_hat0=r.dynamic_params)
    return r, ref, ctrl, Ks


def numpy_pinocchio(r, Ks, lam, L):
    model = r._pin_model
    data = model.createData()
    n = r.n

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

    D = np.diag(r.damping(Q0))

    def f(q, dq, u):
        return pin.aba(model, data, q, dq, u - D * dq)

    return law, f


def main():
    r, ref, ctrl, Ks = setup()
    n = r.n
    law, f = numpy_pinocchio(r, Ks, 5.0, 1e-12)
    q, dq = ref(0)[:n], ref(0)[n : 2 * n]
    theta = ctrl.z0.copy()
    x = np.zeros(3)
    ctrl.law(0.0, q, dq, x, x, theta, ref(0.0))
    # 1. one evaluation
    a, b = [], []
    for _ in range(2000):
        t0 = time.perf_counter()
        u1, dz1 = ctrl.law(0.3, q, dq, x, x, theta, ref(0.3))
        a.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        u2, dz2 = law(0.3, q, dq, theta, ref)
        b.append(time.perf_counter() - t0)
    ta, tb = statistics.median(a), statistics.median(b)
    print(
        f"Panda Slotine-Li, one Controller.law call: manipctl {1e6 * ta:.1f} us, "
        f"NumPy + Pinocchio {1e6 * tb:.1f} us, ratio {tb / ta:.1f}x "
        f"(|du| = {np.abs(u1 - u2).max():.1e}; target <= 30 us)"
    )
    # 2. 10 s at 1 kHz
    T, h = 10.0, 1e-3
    mc.simulate(r, ctrl, ref, q0=q, dq0=dq, t_final=0.01, mode="zoh", rate_hz=1000)  # warm
    t0 = time.perf_counter()
    res = mc.simulate(r, ctrl, ref, q0=q, dq0=dq, t_final=T, mode="zoh", rate_hz=1000, dt_out=h)
    t_mc = time.perf_counter() - t0
    t0 = time.perf_counter()
    qq, vv, th = q.copy(), dq.copy(), theta.copy()
    traj = [qq.copy()]
    for k in range(int(round(T / h))):
        t = k * h
        u, dth = law(t, qq, vv, th, ref)
        k1q, k1v = vv, f(qq, vv, u)
        k2q, k2v = vv + 0.5 * h * k1v, f(qq + 0.5 * h * k1q, vv + 0.5 * h * k1v, u)
        k3q, k3v = vv + 0.5 * h * k2v, f(qq + 0.5 * h * k2q, vv + 0.5 * h * k2v, u)
        k4q, k4v = vv + h * k3v, f(qq + h * k3q, vv + h * k3v, u)
        qq = qq + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        vv = vv + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        th = th + h * dth
        traj.append(qq.copy())
    t_np = time.perf_counter() - t0
    traj = np.array(traj)
    diff = np.abs(traj - res.q).max()
    diff1 = np.abs(traj[:1001] - res.q[:1001]).max()
    print(
        f"Panda Slotine-Li, 10 s at 1 kHz (sample-and-hold, RK4): manipctl {t_mc:.2f} s, "
        f"NumPy + Pinocchio {t_np:.2f} s, ratio {t_np / t_mc:.1f}x "
        f"(max |q diff| = {diff1:.1e} rad over the first 1 s, {diff:.1e} over 10 s; target < 2 s; "
        f"status {res.status})"
    )


if __name__ == "__main__":
    main()
