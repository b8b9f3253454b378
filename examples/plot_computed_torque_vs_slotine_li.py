"""
Writing your own law: computed torque against Slotine-Li
========================================================

A law in plain Python: ``law(t, q, dq, ref, model, z) -> (u, dz)``, with ``ref`` the
reference at t as rows ``[pos_d, vel_d, acc_d]`` and ``model`` the controller's
robot. Computed torque (inverse dynamics plus PD),

    u = M(q) (ddq_d - Kp e - Kv de) + (C(q, dq) + D) dq + g(q),

is exact when the model is, and loses its guarantees when it is not; Slotine-Li
(Eq. 46-47) adapts its estimate instead. Both track the same trajectory (Eq. 107)
on the chapter's arm, whose payload the controllers' model gets 30 % wrong.

``PythonController(law, model)`` runs the function inside the compiled loop (a
Python call per evaluation, and the result says so); with ``compile=True`` numba
compiles it into the built-in laws' fast path, the same function body.
"""

import numpy as np

import manipctl as mc

arm = mc.TwoLinkArm()  # the plant (Table 1)
model = arm.scaled(0.7, ["m2"])  # what the controllers believe: 30 % light
track = mc.Reference([0.8, 0.6], terms=[([0.4, 0.3], [1.0, 1.6], [0.0, 0.0])])


def computed_torque(t, q, dq, ref, model, z):
    e, de = q - ref[0], dq - ref[1]
    a = ref[2] - 100.0 * e - 20.0 * de  # critically damped error dynamics (w = 10 rad/s)
    u = model.inertia(q) @ a + (model.coriolis(q, dq) + model.damping(q)) @ dq
    return u + model.gravity(q), np.zeros(0)


laws = {
    "computed torque (Python)": mc.PythonController(computed_torque, model),
    "computed torque (compiled)": mc.PythonController(computed_torque, model, compile=True),
    "Slotine-Li": mc.SlotineLi(model, Ks=20.0, lam=5.0, L=2.0),
}
runs = {
    name: mc.simulate(arm, law, track, q0=[0.8, 0.6], t_final=10.0)
    for name, law in laws.items()
}
for name, res in runs.items():
    late = res.t >= 5.0
    how = "called back from Python" if "python_law" in res.info else "compiled"
    print(f"{name:28s} max |e| over [5, 10] s: {np.abs(res.error[late]).max():.2e} rad, "
          f"peak |u|: {np.abs(res.u).max():.3g} N m ({how})")  # fmt: skip

# %%
# The wrong payload leaves computed torque with an error of tenths of a radian (its
# gains act through the model's small M: 30 % of the elbow's gravity torque against
# M^ Kp), the same law in Python and compiled; Slotine-Li learns the payload and
# its error keeps falling.
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, ax = plt.subplots(figsize=(7, 3.5))
for name in ("computed torque (compiled)", "Slotine-Li"):
    res = runs[name]
    ax.semilogy(res.t, np.linalg.norm(res.error, axis=1) + 1e-16, label=name)
ax.set_xlabel("t (s)")
ax.set_ylabel("|q - q_d| (rad)")
ax.legend()
ax.set_title("the same trajectory, a 30 % wrong payload")
fig.tight_layout()
