"""
A Monte Carlo sweep
===================

The shipped ``robustness`` sweep: plants with masses and lengths uniform within
±20 % of Table 1, PD + g^ against Slotine-Li from the same nominal model. Here 12
draws each (the shipped spec runs 100); the table loads back as a DataFrame.
"""

import dataclasses
import tempfile

import matplotlib.pyplot as plt

import manipctl as mc
from manipctl.sweep import load_sweep, run_sweep

spec = dataclasses.replace(load_sweep("robustness"), runs=12)
with tempfile.TemporaryDirectory() as out:
    run_sweep(spec, out)
    table = mc.load_sweep_results(out)
print(table.groupby("scenario")["steady_state_error"].describe()[["mean", "max"]])

fig, ax = plt.subplots(figsize=(7, 3.5))
for name, rows in table.groupby("scenario"):
    ax.hist(rows["steady_state_error"], bins=12, alpha=0.6, label=name, log=True)
ax.set(xlabel="steady-state error (rad)", ylabel="runs", title="robustness to ±20 % model error")
ax.legend()
fig.tight_layout()
