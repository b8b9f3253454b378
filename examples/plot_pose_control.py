"""
Pose control: Cartesian impedance and operational space
=======================================================

The full pose of the Panda's flange (position and orientation, docs/pose.md) as the
task. libfranka's Cartesian impedance turns it 170 degrees about the vertical to a
set point, and V, the arm's energy plus the pose potential, never rises. Then
Khatib's operational-space law follows a figure-8 at 0.2 m/s while the flange swings
30 degrees either way, at 1 kHz with the torque held over each period.
"""

import matplotlib.pyplot as plt
import numpy as np

import manipctl as mc

panda = mc.UrdfRobot.from_example("panda")
q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # the ready pose, rad
R0, p0 = panda.frame_pose(q0)  # the flange's rotation and position there

# a set point 170 degrees away, with libfranka's gains: K = diag(150 I, 10 I), D = 2 sqrt(K)
Rz = mc.so3.exp(np.radians([0.0, 0.0, 170.0]))
goal = mc.PoseReference(mc.PoseSetpoint(p0 + [0.05, 0.05, -0.05], Rz @ R0))
impedance = mc.CartesianImpedance(panda, K=[150, 150, 150, 10, 10, 10], D_ns=0.5)
turn = mc.simulate(panda, impedance, goal, q0=q0, t_final=15.0)
print(f"impedance: {turn.metrics['final_position_error_mm']:.2g} mm and "
      f"{turn.metrics['final_orientation_error_deg']:.2g} deg left; V rose by at most "
      f"{turn.metrics['V_max_increase']:.2g}")  # fmt: skip

# a figure-8 about the ready pose, 15 cm by 7.5 cm at 0.2 m/s, +-30 degrees about x
W = 2 * np.pi / 6.664
eight = mc.PoseReference(mc.PoseLissajous(p0, R0, A=0.15, B=0.075, W=W, e1=(0, 1, 0), e2=(1, 0, 0),
                                          theta_max=np.radians(30), axis=(1, 0, 0)))  # fmt: skip
osc = mc.OperationalSpace(panda, Kp=400.0, D_ns=2.0)
track = mc.simulate(panda, osc, eight, q0=q0, t_final=8.0, mode="zoh", rate_hz=1000, dt_out=0.001)
print(f"operational space at 1 kHz: RMS {track.metrics['rms_position_error_mm_last_5s']:.2g} mm and "
      f"{track.metrics['rms_orientation_error_deg_last_5s']:.2g} deg over the last 5 s")  # fmt: skip

fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
err = turn.extra["pose_error"]
axes[0].semilogy(turn.t, np.linalg.norm(err[:, :3], axis=1) * 1e3, label="position (mm)")
axes[0].semilogy(turn.t, np.degrees(np.linalg.norm(err[:, 3:], axis=1)), label="orientation (deg)")
axes[0].set(xlabel="t (s)", title="impedance: 170 degrees away")
axes[0].legend()
axes[1].plot(turn.t, turn.V)
axes[1].set(xlabel="t (s)", ylabel="V (J)", title="its V never rises")
pose = track.extra["pose"]
axes[2].plot(track.pos_d[:, 1], track.pos_d[:, 0], "--", color="0.5", label="desired")
axes[2].plot(pose[:, 1], pose[:, 0], label="flange")
axes[2].set(xlabel="y (m)", ylabel="x (m)", aspect="equal", title="operational space: the figure-8")
axes[2].legend(loc="upper right")
fig.tight_layout()
