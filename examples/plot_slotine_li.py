"""
Slotine-Li adaptive tracking (Figs. 22-26)
==========================================

Eq. 46-47 track the trajectory of Eq. 107 while the estimate theta^ adapts; V of
Eq. 49 never rises. The built-in scenario ``adaptive-tracking`` is the chapter's
experiment: its claims are checked as it runs.
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

res = mc.run_scenario("adaptive-tracking")
for claim, c in res.metrics["claims"].items():
    print(f"{claim}: {c['passed']}")

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.5))
ax1.plot(res.t, res.q[:, 0], label="q1")
ax1.plot(res.t, res.pos_d[:, 0], "--", label="q1 desired")
ax1.set(xlabel="t (s)", ylabel="rad", title="joint 1")
ax1.legend()
ax2.plot(res.t, res.V)
ax2.set(xlabel="t (s)", ylabel="V (Eq. 49)", title="V never rises")
print("largest rise of V:", float(np.diff(res.V).max()))
fig.tight_layout()
