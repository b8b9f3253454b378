"""
Looking at a run: ``manipctl view`` and a page that plays offline
=================================================================

``manipctl view DIR/NAME`` serves a saved run in the browser (viser, the ``view``
extra): the arm in 3-D, a time slider, and the error, torque and V plots with a
cursor at the slider's time. Here the same scene is built from a run made in Python
and written as one self-contained HTML file (``manipctl view ... --save``), and its
tip path is drawn with matplotlib beside the arm's frames the viewer would show.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc
from manipctl.viz.scene import scene_of
from manipctl.viz.viewer import save_html

arm = mc.TwoLinkArm()
res = mc.simulate(arm, mc.PDGravity(arm, Kp=10, Kv=5), mc.Reference.setpoint([np.pi / 2, np.pi / 3]),
                  q0=[np.pi / 4, np.pi / 6], t_final=10)  # fmt: skip
scene = scene_of(res)  # what the viewer draws: bodies and their poses over time, paths, plots
print(f"{scene.robot}: {len(scene.bodies)} bodies, {scene.t.size} frames, plots: "
      f"{', '.join(s.title for s in scene.series)}")  # fmt: skip

page = save_html([scene], Path(tempfile.mkdtemp()) / "pd-gravity.html")
print(f"{page.name}: {page.stat().st_size / 1e6:.2f} MB, plays offline")

fig, ax = plt.subplots(figsize=(5, 5))
ax.plot(scene.tip[:, 0], scene.tip[:, 1], label="tip path")
ax.plot(scene.tip_desired[-1, 0], scene.tip_desired[-1, 1], "r*", ms=12, label="target")
for k in np.linspace(0, scene.t.size - 1, 6).astype(int):
    joints = np.array([b.poses[k, :3] for b in scene.bodies[1:]] + [scene.tip[k]])
    ax.plot(joints[:, 0], joints[:, 1], "o-", color="0.5", lw=2)
ax.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title="the scene's arm, six of its frames")
ax.legend()
fig.tight_layout()
plt.show()
