"""
Fig. 7: how wrong may the Jacobian be?
======================================

The allowable Jacobian error γ against the gains ratio a (K_p = a k_v I) for the
chapter's condition (Eq. 56-68), with a coarse grid of simulated runs of Eq. 55
overlaid (Ĵ from link lengths L1 (1 + e), L2 (1 - e)).
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc
from manipctl.simulate.stability import analyse

out = analyse(mc.TwoLinkArm(), kv=50.0, a_values=np.geomspace(0.2, 10, 3),
              e_values=np.linspace(0.0, 0.6, 3))  # fmt: skip
print("outcomes of the simulated grid:", out["counts"])
print("analytic stable => converged:", out["consistent"]["chapter"])

fig, ax = plt.subplots(figsize=(6, 4))
ax.loglog(out["curve_a"], out["curves"]["chapter"], label="chapter (Eq. 68)")
ax.loglog(out["curve_a"], out["curves"]["full"], label="full proof")
for p in out["points"]:
    marker = {"converged": "o", "slow": "s", "failed": "x", "left_region": "."}[p["outcome"]]
    ax.plot(p["a"], max(p["gamma"], 1e-3), marker, color="k", ms=5)
ax.set(xlabel="a = Kp / kv", ylabel="allowable γ", title="Fig. 7 with simulated runs")
ax.legend()
fig.tight_layout()
