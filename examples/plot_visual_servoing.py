"""
Visual servoing with an uncertain depth
=======================================

A camera tilted 55° to the arm's plane watches the tip; the feature follows a
circle in the image while a 20-50 % wrong camera model, the depth and the dynamics
adapt (Eq. 97-104).
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

res = mc.run_scenario("visual-tracking-uncertain-depth", t_final=10)
err = np.linalg.norm(res.error, axis=1)
print(res.status, f"image error: {err[0]:.1f} px at 0 s, {err[-1]:.2f} px at {res.t[-1]:g} s")

fig, ax = plt.subplots(figsize=(5, 4))
ax.plot(res.pos_d[:, 0], res.pos_d[:, 1], "--", color="0.5", label="desired")
ax.plot(res.x[:, 0], res.x[:, 1], label="feature")
ax.invert_yaxis()
ax.set(xlabel="u (px)", ylabel="v (px)", title="the image plane")
ax.legend()
fig.tight_layout()
