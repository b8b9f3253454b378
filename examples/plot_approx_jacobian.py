"""
Approximate Jacobian with adaptive gravity (Figs. 27-28)
========================================================

Eq. 75-76: the task-space regulator with an estimated Jacobian (wrong link
lengths) and an adapted gravity estimate reaches the task set-point.
"""

import matplotlib.pyplot as plt

import manipctl as mc

res = mc.run_scenario("approx-jacobian-adaptive-gravity", t_final=10)
print(res.status, f"final task error {res.metrics['final_error']:.2e} m")

fig, ax = plt.subplots(figsize=(4.5, 4.5))
ax.plot(res.x[:, 0], res.x[:, 1], label="tip")
ax.plot(res.pos_d[-1, 0], res.pos_d[-1, 1], "x", ms=10, label="target")
ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal", title="end-effector path")
ax.legend()
fig.tight_layout()
