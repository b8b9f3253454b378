"""Count numba runtime (NRT) allocations of every law and model kernel.

Run as a script with NUMBA_NRT_STATS=1 set before numba is imported (the test does
it in a subprocess). Each kernel is called N times from a compiled driver loop, for
N = 1000 and N = 3000; passing arrays into the driver costs a constant, so a kernel
that allocates nothing shows the same count for both. Prints one line per kernel:
``name count_1000 count_3000``. ``--control`` adds the polarization oracle of the
regressor, which allocates, as the proof that the probe sees an allocation.
"""

from __future__ import annotations

import sys

import numpy as np
from numba import njit
from numba.core.runtime import rtsys

import chain_oracle  # the first (polarization) kernels, kept as the tests' oracle
import manipctl as mc
from manipctl import kernel_types as kt
from manipctl.control.visual import VisualServo
from manipctl.robots.urdf import UrdfRobot
from manipctl.robots.visual_arm import Camera, VisualArm
from manipctl.scenarios import load_scenario
from manipctl.so3 import exp as so3_exp

T = 0.3


@njit
def drive_law(N, law, model, q, dq, x, dx, z, ref, gains, mp, work, u, dz):
    for _ in range(N):
        law(T, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz)


@njit
def drive_q_p_mat(N, k, q, p, out):
    for _ in range(N):
        k(q, p, out)


@njit
def drive_q_p_vec(N, k, q, p, out):
    for _ in range(N):
        k(q, p, out)


@njit
def drive_q_dq_p_mat(N, k, q, dq, p, out):
    for _ in range(N):
        k(q, dq, p, out)


@njit
def drive_q_dq_p_vec(N, k, q, dq, p, out):
    for _ in range(N):
        k(q, dq, p, out)


@njit
def drive_q_dq_v_p_mat(N, k, q, dq, v, p, out):
    for _ in range(N):
        k(q, dq, v, p, out)


@njit
def drive_fd(N, k, q, dq, u, p, out):
    for _ in range(N):
        k(q, dq, u, p, out)


@njit
def drive_regressor(N, k, q, dq, a, b, p, out):
    for _ in range(N):
        k(q, dq, a, b, p, out)


@njit
def drive_estimated_jacobian(N, k, q, dq, a, b, p, Jh, Jd):
    for _ in range(N):
        k(q, dq, a, b, p, Jh, Jd)


@njit
def drive_products(N, k, q, dq, a, b, th, s, p, tau, w):
    for _ in range(N):
        k(q, dq, a, b, th, s, p, tau, w)


def count(call) -> tuple[int, int]:
    call(2)  # compile
    out = []
    for N in (1000, 3000):
        before = rtsys.get_allocation_stats().alloc
        call(N)
        out.append(rtsys.get_allocation_stats().alloc - before)
    return out[0], out[1]


def model_calls(robot, kernels=None):
    """(name, call(N)) for every model kernel of ``robot``."""
    kernels = robot.kernels if kernels is None else kernels
    n, m = robot.n, robot.m
    rng = np.random.default_rng(0)
    q, dq, v, a, b, s = (np.ascontiguousarray(x) for x in rng.uniform(-1, 1, (6, n)))
    p = robot.kernel_params()
    th = np.ascontiguousarray(robot.dynamic_params)
    thk = np.ascontiguousarray(robot.kinematic_params)
    ptr = [kt.pointer(k, sig) for k, sig in zip(kernels, kt.MODEL_SIGNATURES, strict=True)]
    nn, mn = np.empty((n, n)), np.empty((m, n))
    calls = {
        "inertia": lambda N: drive_q_p_mat(N, ptr[kt.INERTIA], q, p, nn),
        "coriolis": lambda N: drive_q_dq_p_mat(N, ptr[kt.CORIOLIS], q, dq, p, nn),
        "damping": lambda N: drive_q_p_mat(N, ptr[kt.DAMPING], q, p, nn),
        "gravity": lambda N: drive_q_p_vec(N, ptr[kt.GRAVITY], q, p, np.empty(n)),
        "fkine": lambda N: drive_q_p_vec(N, ptr[kt.FKINE], q, p, np.empty(m)),
        "jacobian": lambda N: drive_q_p_mat(N, ptr[kt.JACOBIAN], q, p, mn),
        "regressor": lambda N: drive_regressor(
            N, ptr[kt.REGRESSOR], q, dq, a, b, p, np.empty((n, robot.p_d))
        ),
        "kinematic_regressor": lambda N: drive_q_dq_p_mat(
            N, ptr[kt.KINEMATIC_REGRESSOR], q, dq, p, np.empty((m, robot.p_k))
        ),
        "gravity_regressor": lambda N: drive_q_p_mat(
            N, ptr[kt.GRAVITY_REGRESSOR], q, p, np.empty((n, robot.p_g))
        ),
        "kinematic_regressor_dot": lambda N: drive_q_dq_v_p_mat(
            N, ptr[kt.KINEMATIC_REGRESSOR_DOT], q, dq, v, p, np.empty((m, robot.p_k))
        ),
        "forward_dynamics": lambda N: drive_fd(N, ptr[kt.FORWARD_DYNAMICS], q, dq, v, p, np.empty(n)),
        "bias": lambda N: drive_q_dq_p_vec(N, ptr[kt.BIAS], q, dq, p, np.empty(n)),
        "regressor_products": lambda N: drive_products(
            N, ptr[kt.REGRESSOR_PRODUCTS], q, dq, a, b, th, s, p, np.empty(n),
            np.empty(robot.p_d),
        ),  # fmt: skip
        "estimated_jacobian": lambda N: drive_estimated_jacobian(
            N, ptr[kt.ESTIMATED_JACOBIAN], q, dq, thk, thk, p, mn, np.empty((m, n))
        ),
    }
    return calls


def law_call(plant, ctrl, ref, q, dq):
    """call(N) of the controller's law at (q, dq) with the true measurement."""
    q = np.ascontiguousarray(q, dtype=float)
    dq = np.ascontiguousarray(dq, dtype=float)
    m = plant.m if ctrl.needs_measurement else 0
    x = plant.fkine(q)[:m] if m else np.empty(0)
    dx = (plant.jacobian(q) @ dq)[:m] if m else np.empty(0)
    r = np.ascontiguousarray(ref(T), dtype=float)
    z = np.ascontiguousarray(ctrl.z0, dtype=float).copy()
    work = np.full(ctrl.work_size, np.nan)
    u, dz = np.empty(ctrl.model.n), np.empty(z.size)
    law = kt.pointer(ctrl.law_kernel, kt.LAW_SIG)
    model = kt.model_pointers(ctrl.model.kernels)
    gains = np.ascontiguousarray(ctrl.gains, dtype=float).copy()
    mp = ctrl.model.kernel_params()
    return lambda N: drive_law(N, law, model, q, dq, x, dx, z, r, gains, mp, work, u, dz)


def laws():
    """(name, call(N)) for every built-in law: every shipped two-link scenario's
    controller, and the laws on the Panda (7 joints) and a 3-joint planar arm."""
    out = {}
    from importlib import resources
    from pathlib import Path

    folder = Path(str(resources.files("manipctl") / "scenarios"))
    for path in sorted(folder.glob("*.toml")):
        sc = load_scenario(path.stem)
        q0 = np.asarray(sc.q0, dtype=float) + 0.05
        out[f"{path.stem}"] = law_call(sc.plant, sc.controller(), sc.reference, q0, 0.1 + 0 * q0)
    r = UrdfRobot.from_example("panda")
    q0 = np.array([0, -0.5, 0, -2.0, 0, 1.5, 0.8])
    M = np.diag(r.inertia(q0))
    joint = mc.Reference(q0, terms=[(0.2 * np.ones(7), np.linspace(0.8, 1.4, 7), np.zeros(7))])
    task = mc.Reference.setpoint(r.fkine(q0) + 0.02, space="task")
    jh = r.replace_kinematics(1.1 * r.kinematic_params)
    rb = r.parametrized("base")
    panda = {
        "pd-gravity": (mc.PDGravity(r, Kp=100 * M, Kv=20 * M), joint),
        "pd-desired-gravity": (mc.PDDesiredGravity(r, Kp=100 * M, Kv=20 * M), joint),
        "pid-gravity": (mc.PIDGravity(r, Kp=100 * M, Ki=20 * M, Kv=20 * M), joint),
        "slotine-li": (mc.SlotineLi(r, Ks=20 * M, lam=5, L=1.0), joint),
        "slotine-li-base": (mc.SlotineLi(rb, Ks=20 * M, lam=5, L=1.0), joint),
        "adaptive-gravity": (mc.AdaptiveGravity(r, Kp=100 * M, Kv=20 * M, L=1.0), joint),
        "desired-regressor": (mc.DesiredRegressor(r, Kp=100 * M, Kv=20 * M, L=1.0), joint),
        "task-pd-gravity": (mc.TaskPDGravity(r, Kp=200, Kv=20), task),
        "approx-jacobian": (mc.ApproxJacobianPD(r, Kp=200, Kv=20, jacobian=jh), task),
        "adaptive-jacobian": (
            mc.AdaptiveJacobian(r, Kp=200, Kv=20, alpha=2, Lk=1.0, Ld=1.0), task
        ),
    }
    from manipctl.references.pose import PoseMove, PoseReference

    R0, x0 = r.frame_pose(q0)
    pose = PoseReference(PoseMove(x0, R0, x0 + 0.05, so3_exp([0.2, -0.1, 0.3]) @ R0, 2.0))
    K = np.diag([150.0] * 3 + [10.0] * 3)
    tool = (so3_exp([0.1, 0.0, 0.2]), np.array([0.0, 0.0, 0.05]))
    panda.update({
        "cartesian-impedance": (mc.CartesianImpedance(r, K=K), pose),
        "cartesian-impedance-full": (mc.CartesianImpedance(r, K=K, q_ns=q0, coriolis=True, error="rotvec",
                                                           clip_position=0.1, clip_orientation=0.25, tool=tool),
                                     pose),
        "operational-space": (mc.OperationalSpace(r, Kp=100.0), pose),
        "operational-space-full": (mc.OperationalSpace(r, Kp=100.0, q_ns=q0, split=True, error="quaternion"),
                                   pose),
    })  # fmt: skip
    for name, (ctrl, ref) in panda.items():
        out[f"panda:{name}"] = law_call(r, ctrl, ref, q0 + 0.05, 0.1 + 0 * q0)
    import math

    cam = Camera.looking_at([0.2, 0.15, 0], 0.55, math.radians(55), 400, 320, 240)
    va = VisualArm(UrdfRobot.planar([0.15, 0.12, 0.08]), cam)
    vs = VisualServo(va, Kp=1e-2, Kv=2e-3, alpha=5, Ld=np.full(va.p_d, 0.5), Lk_scale=0.3,
                     Lz_scale=0.3)  # fmt: skip
    q3 = np.array([0.4, 0.5, 0.3])
    ref = mc.Reference.setpoint(va.fkine(q3) + 2.0, space="task")
    out["planar3:visual"] = law_call(va, vs, ref, q3, np.array([0.1, -0.1, 0.05]))
    return out


def main(argv) -> int:
    rows = {}
    two = mc.TwoLinkArm()
    for name, call in model_calls(two).items():
        rows[f"model:two-link:{name}"] = count(call)
    panda = UrdfRobot.from_example("panda")
    for name, call in model_calls(panda).items():
        rows[f"model:panda:{name}"] = count(call)
    for name, call in model_calls(panda.parametrized("base")).items():
        rows[f"model:panda-base:{name}"] = count(call)
    for name, call in laws().items():
        rows[f"law:{name}"] = count(call)
    if "--control" in argv:
        kernels = list(panda.kernels)
        kernels[kt.REGRESSOR] = chain_oracle.chain_regressor
        rows["control:oracle-regressor"] = count(model_calls(panda, kernels)["regressor"])
    for name, (a, b) in rows.items():
        print(name, a, b)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
