"""
The step API against MuJoCo as a stand-in robot
===============================================

The loop a hardware driver would run: read q, dq, call ``step``, apply u for one
period. MuJoCo plays the robot (the shipped MJCF of the chapter's arm); the result
matches ``manipctl.simulate(mode="zoh")``, the simulator's fixed-step mode.

Run: .venv/bin/python examples/step_api_mujoco.py
"""

import mujoco
import numpy as np

import manipctl as mc
from manipctl.simulate.realtime import StepController


def run(t_final=2.0, rate_hz=1000.0):
    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, Kp=10, Kv=5)
    ref = mc.Reference.setpoint([np.pi / 2, np.pi / 3])
    robot = mc.MujocoPlant.two_link()
    m, d = robot.model, robot.data
    m.opt.timestep = 1.0 / rate_hz
    q0 = np.array([np.pi / 4, np.pi / 6])
    d.qpos[:] = q0
    d.qvel[:] = 0.0
    step = StepController(ctrl, ref, rate_hz=rate_hz, u_max=100.0)
    step.reset(q0, np.zeros(2))
    qs = [d.qpos.copy()]
    for k in range(int(round(t_final * rate_hz))):
        u = step.step(k / rate_hz, d.qpos, d.qvel)  # measurement in, torque out
        d.qfrc_applied[:] = u  # held for one period
        mujoco.mj_step(m, d)
        qs.append(d.qpos.copy())
    return np.array(qs), step


if __name__ == "__main__":
    qs, step = run()
    ref = mc.simulate(
        mc.TwoLinkArm(), mc.PDGravity(mc.TwoLinkArm(), Kp=10, Kv=5),
        mc.Reference.setpoint([np.pi / 2, np.pi / 3]),
        q0=[np.pi / 4, np.pi / 6], t_final=2.0, mode="zoh", rate_hz=1000, dt_out=0.001,
    )  # fmt: skip
    print(f"max |q_step_api - q_zoh| = {np.abs(qs - ref.q).max():.1e} rad; faults: {step.faults}")
