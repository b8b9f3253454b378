"""
PD plus gravity: exact and wrong gravity (Figs. 12-15)
======================================================

Eq. 20, ``u = -Kp q~ - Kv dq + g^(q)``, drives the chapter's arm to the set-point
when g^ is exact (Figs. 12-14) and leaves an offset when the model is 10 % wrong
(Fig. 15): the root of ``Kp q~ = g^(q) - g(q)``.
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

plant = mc.TwoLinkArm()
ref = mc.Reference.setpoint([np.pi / 2, np.pi / 3])
runs = {}
for label, model in (("exact g", plant), ("10 % wrong g", plant.scaled(1.1, ["m1", "m2", "l1", "l2"]))):
    ctrl = mc.PDGravity(model, Kp=10, Kv=5)
    runs[label] = mc.simulate(plant, ctrl, ref, q0=[np.pi / 4, np.pi / 6], t_final=20)
    print(f"{label:14s} final error {runs[label].metrics['final_error']:.3g} rad")

fig, ax = plt.subplots(figsize=(7, 3.5))
for label, res in runs.items():
    ax.semilogy(res.t, np.linalg.norm(res.error, axis=1) + 1e-16, label=label)
ax.set(xlabel="t (s)", ylabel="|q - q_d| (rad)", title="PD + gravity (Eq. 20)")
ax.legend()
fig.tight_layout()
