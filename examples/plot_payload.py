"""
Estimate a payload, then give it to a law
==========================================

A tool's mass and centre of mass are rarely written down. With the arm's model
known, ``identify_payload`` (``manipctl identify --payload``) estimates only the
payload's 10 parameters at the tip frame from the torque the arm's model does not
explain, physically consistent, with standard deviations; ``export`` prints them
as UR's ``set_target_payload`` and Franka's ``setLoad`` take them. The estimate
loaded into the model (``with_payload``) removes the set-point offset that an
unmodelled tool leaves under PD + gravity.
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc
from manipctl import identification as ident

panda = mc.UrdfRobot.from_example("panda")
tool = dict(mass=1.5, com=[0.03, -0.02, 0.08], inertia=np.diag([0.004, 0.005, 0.003]))
carrying = panda.with_payload(**tool)
data, _ = ident.simulate_experiment(carrying, ident.shipped_excitation("panda"), t_final=20.0, seed=1)
pl = mc.identify_payload(data, panda)
print(f"mass {pl.mass:.4f} kg (std {pl.mass_std:.1e}), centre of mass {np.round(1000 * pl.com, 2)} mm")
print(pl.export("ur"))
print(pl.export("franka"))

# %%
# PD + gravity to a set-point: the model without the tool, and with the estimate.
q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
goal = mc.Reference.setpoint(q0 + 0.3)
models = {"model without the tool": panda, "model with the estimate": panda.with_payload(pl.mass, pl.com, pl.inertia)}
fig, ax = plt.subplots(figsize=(7, 3))
for label, model in models.items():
    ctrl = mc.PDGravity(model, Kp=100.0, Kv=20.0)
    res = mc.simulate(carrying, ctrl, goal, q0=q0, t_final=4.0)
    e = np.linalg.norm(res.q - res.pos_d, axis=1)
    print(f"{label}: final |e| {e[-1]:.2e} rad")
    ax.semilogy(res.t, e, label=label)
ax.set_xlabel("t (s)")
ax.set_ylabel("|q - q_d| (rad)")
ax.legend(fontsize=8)
ax.set_title("Panda carrying 1.5 kg: PD + gravity")
fig.tight_layout()
