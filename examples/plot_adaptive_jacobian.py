"""
Adaptive Jacobian tracking (Fig. 29)
====================================

Eq. 90-92: the kinematic and dynamic parameters both unknown; the tip follows a
circle while Ĵ and the dynamics adapt (random initial estimates from a seed).
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

res = mc.run_scenario("adaptive-jacobian-tracking", t_final=10)
err = np.linalg.norm(res.error, axis=1)
print(res.status, f"task error: {err[0]:.3g} m at 0 s, {err[-1]:.3g} m at {res.t[-1]:g} s")

fig, ax = plt.subplots(figsize=(4.5, 4.5))
ax.plot(res.pos_d[:, 0], res.pos_d[:, 1], "--", color="0.5", label="desired")
ax.plot(res.x[:, 0], res.x[:, 1], label="tip")
ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal", title="Fig. 29")
ax.legend()
fig.tight_layout()
