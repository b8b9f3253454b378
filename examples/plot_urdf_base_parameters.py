"""
Your own URDF arm: Slotine-Li on base parameters
================================================

Any URDF arm is a Robot (Pinocchio reads it; manipctl's compiled recursions run
it). Its base parameters theta_b (the identifiable combinations) are a smaller
set than the 10 per link; Slotine-Li adapts them directly. Here the UR5 (from
example-robot-data) tracks a joint trajectory from a 30 % wrong initial estimate.
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

ur5 = mc.UrdfRobot.from_example("ur5").parametrized("base")
q0 = np.array([0.0, -1.2, 1.4, -1.0, -1.5, 0.0])
track = mc.Reference(q0, terms=[(0.2 * np.ones(6), np.linspace(0.8, 1.3, 6), np.zeros(6))])
M = np.diag(ur5.inertia(q0))
ctrl = mc.SlotineLi(ur5, Ks=20 * M, lam=5.0, L=0.5, theta_hat0=0.7 * ur5.dynamic_params)
res = mc.simulate(ur5, ctrl, track, q0=q0, t_final=3)
print(f"{len(ur5.dynamic_params)} base parameters; status {res.status}; "
      f"max |e| over the last second {np.abs(res.error[res.t >= 2]).max():.2e} rad")

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.semilogy(res.t, np.linalg.norm(res.error, axis=1) + 1e-16)
ax.set(xlabel="t (s)", ylabel="|q - q_d| (rad)", title="UR5, Slotine-Li on base parameters")
fig.tight_layout()
