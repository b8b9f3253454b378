"""
From simulation to a 1 kHz loop: the step API
=============================================

On a real arm the law runs as ``u = step.step(t, q, dq)`` once per period, with a
watchdog (gravity on missing, non-finite or late input) and torque limits. Here a
simulated arm stands in for the robot; the loop matches ``simulate(mode="zoh")``.
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

arm = mc.TwoLinkArm()
ctrl = mc.PDGravity(arm, Kp=10, Kv=5)
ref = mc.Reference.setpoint([np.pi / 2, np.pi / 3])
step = mc.StepController(ctrl, ref, rate_hz=1000, u_max=50)
q, dq = np.array([np.pi / 4, np.pi / 6]), np.zeros(2)
step.reset(q, dq)
h, qs = 1e-3, [q.copy()]


def f(y, u):
    return np.concatenate([y[2:], arm.forward_dynamics(y[:2], y[2:], u)])


for k in range(3000):  # the "robot": one RK4 step of the arm per period, u held
    u = step.step(k * h, q, dq).copy()
    y = np.concatenate([q, dq])
    k1 = f(y, u)
    k2 = f(y + h / 2 * k1, u)
    k3 = f(y + h / 2 * k2, u)
    k4 = f(y + h * k3, u)
    y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    q, dq = y[:2], y[2:]
    qs.append(q.copy())
qs = np.array(qs)
sim = mc.simulate(arm, ctrl, ref, q0=qs[0], t_final=3, mode="zoh", rate_hz=1000, dt_out=0.001)
print(f"faults {step.faults}; largest difference to simulate(mode='zoh'): "
      f"{np.abs(qs - sim.q).max():.1e} rad")

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(np.arange(len(qs)) * h, qs, label=["q1 (step loop)", "q2 (step loop)"])
ax.set(xlabel="t (s)", ylabel="rad", title="the step API at 1 kHz")
ax.legend()
fig.tight_layout()
