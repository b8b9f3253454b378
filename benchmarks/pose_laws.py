"""The pose laws on the FR3 (issue 41): one call of Cartesian impedance and of
operational-space control, compiled, beside the same law in NumPy + Pinocchio (what
a user writes today: libfranka's example, deoxys's OSC_POSE), from the same states.

- "kernel": the law's compiled kernel called from a compiled loop, as the 1 kHz loop
  and the simulator call it (the cost per call of 20 000 calls);
- "Controller.law": one Python-level call (it allocates u, dz and the scratch);
- NumPy + Pinocchio: forward kinematics, the frame Jacobian, gravity, C dq (and for
  OSC M, the drift and h) by Pinocchio's bindings, the rest in NumPy. Its |du| is
  shown: OSC's h in manipctl holds the FR3 model's Coulomb friction as well (about
  0.2 N m), which Pinocchio's nonLinearEffects does not.

Ratios are in the same run. Nothing here is asserted.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import pinocchio as pin
from numba import njit
from scipy.spatial.transform import Rotation

import manipctl as mc
from manipctl import kernel_types as kt
from manipctl.references.pose import PoseMove, PoseReference
from manipctl.robots.urdf import UrdfRobot
from manipctl.so3 import exp as so3_exp
from manipctl.so3 import log as so3_log

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
Q = np.array([0.1, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])


@njit
def _drive(N, law, model, q, dq, x, z, ref, gains, mp, work, u, dz):
    for _ in range(N):
        law(0.3, q, dq, x, x, z, ref, gains, model, mp, work, u, dz)


def kernel_call_s(ctrl, q, dq, ref, N=20_000) -> float:
    """Seconds per call of the compiled law from a compiled loop."""
    args = (kt.pointer(ctrl.law_kernel, kt.LAW_SIG), kt.model_pointers(ctrl.model.kernels), q, dq, np.zeros(3),
            ctrl.z0.copy(), ref, ctrl.gains.copy(), ctrl.model.kernel_params(), np.full(ctrl.work_size, np.nan),
            np.empty(ctrl.model.n), np.empty(0))  # fmt: skip
    _drive(10, *args)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        _drive(N, *args)
        best = min(best, (time.perf_counter() - t0) / N)
    return best


def _pin(robot):
    """Pinocchio's model of the arm with manipctl's rotor inertias (as armature) and
    its joint damping (``model.damping``, which the baselines add: Pinocchio's
    algorithms leave it out)."""
    model = pin.Model(robot._pin_model)
    data = model.createData()
    M = pin.crba(model, data, Q)
    model.armature = np.diag(robot.inertia(Q)) - np.diag(M)
    model.damping = np.diag(robot.damping(Q)).copy()
    return model, model.createData(), model.getFrameId(robot.info["tip"])


def numpy_impedance(model, data, fid, q, dq, ref, K, D):
    """libfranka's cartesian_impedance_control with gravity, in NumPy + Pinocchio."""
    pin.forwardKinematics(model, data, q, dq)
    pin.updateFramePlacements(model, data)
    T = data.oMf[fid]
    J = pin.computeFrameJacobian(model, data, q, fid, LWA)
    qc = Rotation.from_matrix(T.rotation)
    qd = Rotation.from_rotvec(ref[3:6])
    e_q = (qc.inv() * qd).as_quat(canonical=True)  # x, y, z, w with w >= 0: the shorter way
    e = np.concatenate([T.translation - ref[:3], -T.rotation @ e_q[:3]])
    tau = J.T @ (-K @ e - D @ (J @ dq - ref[6:12]))
    return tau + pin.computeGeneralizedGravity(model, data, q) + pin.computeCoriolisMatrix(model, data, q, dq) @ dq


def numpy_osc(model, data, fid, q, dq, ref, Kp, Kd, lam=0.01):
    """Operational-space control (Khatib), deoxys's form, in NumPy + Pinocchio."""
    pin.forwardKinematics(model, data, q, dq, np.zeros_like(q))
    pin.updateFramePlacements(model, data)
    T = data.oMf[fid]
    J = pin.computeFrameJacobian(model, data, q, fid, LWA)
    drift = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, q, dq)
    e = np.concatenate([T.translation - ref[:3], so3_log(T.rotation @ so3_exp(ref[3:6]).T)])
    a = ref[12:18] - Kp @ e - Kd @ (J @ dq - ref[6:12]) - drift
    Li = J @ np.linalg.solve(M, J.T)
    Lam = np.linalg.solve(Li @ Li + lam * lam * np.eye(6), Li)
    return J.T @ (Lam @ a) + h + model.damping * dq


def python_call_s(f, N=2000) -> float:
    f()
    ts = []
    for _ in range(N):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main():
    fr3 = UrdfRobot.from_example("fr3")
    R0, x0 = fr3.frame_pose(Q)
    ref = PoseReference(PoseMove(x0, R0, x0 + 0.05, so3_exp([0.2, -0.1, 0.3]) @ R0, 2.0))(0.7)
    dq = np.linspace(-0.3, 0.3, 7)
    K = np.diag([150.0] * 3 + [10.0] * 3)
    imp = mc.CartesianImpedance(fr3, K=K, coriolis=True)
    osc = mc.OperationalSpace(fr3, Kp=100.0)
    model, data, fid = _pin(fr3)
    # the baselines are the same laws (a check, not a claim)
    du_i = np.abs(imp.law(0.0, Q, dq, x0, x0, imp.z0, ref)[0] - numpy_impedance(model, data, fid, Q, dq, ref, K,
                                                                                imp.D)).max()  # fmt: skip
    du_o = np.abs(osc.law(0.0, Q, dq, x0, x0, osc.z0, ref)[0] - numpy_osc(model, data, fid, Q, dq, ref, osc.Kp,
                                                                          osc.Kd)).max()  # fmt: skip
    rows = []
    for name, ctrl, base, du in (
        ("Cartesian impedance", imp, lambda: numpy_impedance(model, data, fid, Q, dq, ref, K, imp.D), du_i),
        ("operational space", osc, lambda: numpy_osc(model, data, fid, Q, dq, ref, osc.Kp, osc.Kd), du_o),
    ):
        tk = kernel_call_s(ctrl, Q, dq, ref)
        tl = python_call_s(lambda c=ctrl: c.law(0.3, Q, dq, x0, x0, c.z0, ref))
        tb = python_call_s(base)
        rows.append((name, tk, tl, tb, du))
    print("FR3 pose laws, one call (us): kernel / Controller.law / NumPy + Pinocchio, ratios against the baseline")
    for name, tk, tl, tb, du in rows:
        print(f"  {name:20s} {1e6 * tk:6.2f} / {1e6 * tl:6.2f} / {1e6 * tb:7.1f}   kernel {tb / tk:5.0f}x, "
              f"Controller.law {tb / tl:4.1f}x (target >= 5x; |du| = {du:.1e} N m)")  # fmt: skip


if __name__ == "__main__":
    main()
