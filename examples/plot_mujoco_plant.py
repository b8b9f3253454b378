"""
MuJoCo as the plant
===================

The same law against an independent simulator: MuJoCo integrates the chapter's
arm from its shipped MJCF while the law runs as a 1 kHz digital controller. The
result agrees with manipctl's own sample-and-hold mode to the integrators'
difference.
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

arm = mc.TwoLinkArm()
ctrl = mc.PDGravity(arm, Kp=10, Kv=5)
ref = mc.Reference.setpoint([np.pi / 2, np.pi / 3])
q0 = [np.pi / 4, np.pi / 6]
mj = mc.simulate_mujoco(mc.MujocoPlant.two_link(), ctrl, ref, q0=q0, t_final=5)
own = mc.simulate(arm, ctrl, ref, q0=q0, t_final=5, mode="zoh", rate_hz=1000)
print(f"largest difference, MuJoCo against mode='zoh': {np.abs(mj.q - own.q).max():.2e} rad")

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(mj.t, mj.q, label=["q1 MuJoCo", "q2 MuJoCo"])
ax.plot(own.t, own.q, "--", label=["q1 manipctl", "q2 manipctl"])
ax.set(xlabel="t (s)", ylabel="rad", title="MuJoCo as the plant")
ax.legend()
fig.tight_layout()
