"""
Contact: pressing, wiping and running off a table's edge, with an energy tank
=============================================================================

The FR3 comes down onto a table (a compliant contact inside the plant's compiled
dynamics), presses with 10 N read from the force law's own momentum observer, slides
along the table at 5 cm/s, and runs off its edge. With an energy tank on the force
task the tool stops about a centimetre past the surface; without it, it falls on at
the speed its damping allows (docs/contact.md).
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

tank = mc.run_scenario("fr3-edge")
bare = mc.run_scenario("fr3-edge-no-tank")
for res in (tank, bare):
    c = res.metrics["claims"]
    print(res.name, {k: f"{v['value']:.4g}" if isinstance(v["value"], float) else v["value"] for k, v in c.items()})

surface = 0.560270  # m: the table's height (the scenarios' [plant.environment] origin)
fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
ax = axes[0]
ax.plot(tank.t, tank.extra["normal_force"], label="contact force (the plant's)")
f_hat = tank.extra["force_hat"] @ np.array([0.0, 0.0, 1.0])
ax.plot(tank.t, f_hat, "--", label="the law's observer")
ax.axhline(10.0, color="0.6", lw=0.8)
ax.set(ylabel="force (N)", title="press, wipe at 5 cm/s, and the edge at x = 0.40 m")
ax.legend(loc="upper right")
ax = axes[1]
ax.plot(tank.t, tank.extra["tank_energy"], label="tank energy")
ax.axhline(0.03, color="r", lw=0.8, label="floor")
ax.set(ylabel="E (J)")
ax.legend(loc="upper right")
ax = axes[2]
for res, label in ((tank, "with the tank"), (bare, "without")):
    ax.plot(res.t, 1e3 * (res.extra["contact_point"][:, 2] - surface), label=label)
ax.set(xlabel="t (s)", ylabel="tool height over the table (mm)")
ax.legend(loc="lower left")
fig.tight_layout()
plt.show()
