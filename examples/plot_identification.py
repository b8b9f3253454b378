"""
Identify an arm, then control it with what you found
=====================================================

Before trusting a model, engineers identify it: excite every parameter, record
torque and position, fit. Here the UR5 follows the excitation shipped with
manipctl (``manipctl excite --robot ur5`` designed it: a Fourier series whose
stacked base regressor is well conditioned, inside the joint limits) for 20 s at
1 kHz, with 0.5 % torque noise and 2^-16 rad encoder quantization. Weighted least
squares gives the 42 base parameters with their standard deviations; a physically
consistent fit (every body's mass positive, its inertia physical) turns them into
a Robot that any law takes as its model. The prediction is checked on a different
trajectory.
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc
from manipctl import identification as ident

ur5 = mc.UrdfRobot.from_example("ur5")
data, _ = ident.simulate_experiment(ur5, ident.shipped_excitation("ur5"), t_final=20.0)
other, _ = ident.simulate_experiment(ur5, ident.random_excitation(ur5, seed=5), t_final=10.0,
                                     seed=1)  # fmt: skip
found = mc.identify(data, ur5, validation=other)
true = ur5.parametrized("standard").base_parameters().K @ ur5.standard_params
sure = found.rel_std < 0.01
print(f"{len(found.beta)} base parameters, condition number {found.cond:.3g}; "
      f"{sure.sum()} with a relative std below 1 %, their worst error "
      f"{100 * np.max(np.abs(found.beta - true)[sure] / np.abs(true[sure])):.2f} %")
for key in ("base", "consistent"):
    print(f"{key} estimate: torque on the other trajectory within "
          f"{100 * found.validation[key]['relative_rms_error']:.2f} % (RMS)")

# %%
# The identified robot is a model like any other: here Slotine-Li starts from it.
model = found.robot_model()
q0 = np.array([0.0, -1.2, 1.4, -1.0, -1.5, 0.0])
track = mc.Reference(q0, terms=[(0.2 * np.ones(6), np.linspace(0.8, 1.3, 6), np.zeros(6))])
ctrl = mc.SlotineLi(model, Ks=20 * np.diag(model.inertia(q0)), lam=5.0, L=0.01)
res = mc.simulate(ur5, ctrl, track, q0=q0, dq0=track(0.0)[6:12], t_final=3)
print(f"tracking with the identified model: max |e| {np.abs(res.error).max():.2e} rad")

v = found.validation_series
fig, axes = plt.subplots(3, 1, figsize=(7, 5), sharex=True)
for j, ax in enumerate(axes):
    ax.plot(v["t"], v["measured"][:, j], lw=0.8, label="measured")
    ax.plot(v["t"], v["predicted"][:, j], "--", lw=0.8, label="predicted (consistent)")
    ax.set_ylabel(f"u{j + 1} (N m)")
axes[0].legend(fontsize=8)
axes[-1].set_xlabel("t (s)")
fig.suptitle("UR5: torque on a trajectory the fit never saw")
fig.tight_layout()
