"""
Joint friction: identify it, then compensate it
================================================

Every joint of a real arm has dry (Coulomb) and viscous friction of the size of
its wrist torques. Here the Panda carries Coulomb levels of 0.2-0.6 N m and
viscous coefficients of 0.2-0.6 N m s/rad in every joint (``with_friction``).
Identified with viscous friction alone, the Coulomb part stays in the residual
and the light joints' torques are mispredicted; with ``friction="coulomb"`` each
joint's Fc tanh(dq / v_s) column joins the regressor and the prediction closes.
The same columns let Slotine-Li adapt the friction online (the scenario
``panda-friction-tracking``).
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc
from manipctl import identification as ident
from manipctl import metrics

panda = mc.UrdfRobot.from_example("panda")
fc = [0.55, 0.45, 0.6, 0.5, 0.35, 0.3, 0.2]  # N m
fv = [0.6, 0.5, 0.55, 0.45, 0.3, 0.35, 0.2]  # N m s/rad
plant = panda.with_friction(coulomb=fc, viscous=fv)
data, _ = ident.simulate_experiment(plant, ident.shipped_excitation("panda"), t_final=20.0, seed=1)
other, _ = ident.simulate_experiment(plant, ident.random_excitation(panda, seed=5), t_final=10.0, seed=101)

errors = {}
for friction in ("viscous", "coulomb"):
    found = mc.identify(data, panda, validation=other, friction=friction)
    v = found.validation["base"]
    errors[friction] = 100 * np.array(v["relative_rms_error_per_joint"])
    print(f"friction={friction}: torque on the other trajectory within {100 * v['relative_rms_error']:.2f} % "
          f"overall, worst joint {errors[friction].max():.1f} %")
for row, c in zip(found.friction_table(), fc, strict=True):
    print(f"  {row['joint']}: Fc {row['coulomb']:.3f} +- {row['coulomb_std']:.3f} N m (true {c})")

# %%
# Compensating it: Slotine-Li with the Coulomb columns against the same law without.
runs = {name: mc.run_scenario(name) for name in ("panda-friction-tracking", "panda-friction-tracking-no-columns")}
for name, res in runs.items():
    print(f"{name}: RMS error over the last half {metrics.value('rms_error_last_half', res):.2e} rad")

fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
x = np.arange(1, 8)
a.bar(x - 0.2, errors["viscous"], 0.4, label="viscous only")
a.bar(x + 0.2, errors["coulomb"], 0.4, label="Coulomb + viscous")
a.set_xlabel("joint")
a.set_ylabel("RMS torque error (% of RMS torque)")
a.legend(fontsize=8)
a.set_title("identification")
for name, res in runs.items():
    b.semilogy(res.t, np.linalg.norm(res.q - res.pos_d, axis=1), lw=0.8,
               label="with Coulomb columns" if name.endswith("tracking") else "without")
b.set_xlabel("t (s)")
b.set_ylabel("|q - q_d| (rad)")
b.legend(fontsize=8)
b.set_title("Slotine-Li on the Panda")
fig.tight_layout()
