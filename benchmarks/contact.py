"""Contact (issue 44): what the energy tank adds to a law's call, and what the contact
plant adds to a run.

- One call of the force-impedance law with its tank, beside the same law without it
  and beside Cartesian impedance (its compiled kernel from a compiled loop, as the
  1 kHz loop and the simulator call it: ``pose_laws.kernel_call_s``).
- The Panda under PD + gravity, continuous (Dormand-Prince at rtol 1e-6), 5 s, holding
  its pose: in free space, and pressing 2 mm into a table (10 kN/m, 100 N s/m, mu =
  0.3), in contact throughout.

Ratios are in the same run. Nothing here is asserted.
"""

from __future__ import annotations

import time

import numpy as np

import manipctl as mc
from manipctl import kernel_types as kt
from manipctl.references import Reference
from manipctl.references.pose import PoseReference, PoseSetpoint
from manipctl.robots.contact import Environment, with_environment
from manipctl.robots.urdf import UrdfRobot
from pose_laws import _drive

Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def kernel_call_s(ctrl, q, dq, ref, N=20_000, rounds=7) -> float:
    """Seconds per call of the compiled law from a compiled loop (pose_laws' harness,
    with the law's state rate dz of its size: this law has a state)."""
    z = ctrl.initial_state(q, dq)
    args = (kt.pointer(ctrl.law_kernel, kt.LAW_SIG), kt.model_pointers(ctrl.model.kernels), q, dq, np.zeros(3),
            z, ref, ctrl.gains.copy(), ctrl.model.kernel_params(), np.full(ctrl.work_size, np.nan),
            np.empty(ctrl.model.n), np.empty(ctrl.nz))  # fmt: skip
    _drive(10, *args)
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        _drive(N, *args)
        best = min(best, (time.perf_counter() - t0) / N)
    return best


def law_calls() -> dict:
    fr3 = UrdfRobot.from_example("fr3")
    R, x = fr3.frame_pose(Q0)
    ref = np.zeros(18)
    PoseReference(PoseSetpoint(x, R)).kernel(0.0, PoseReference(PoseSetpoint(x, R)).params, ref)
    q, dq = Q0 + 0.01, np.full(7, 0.05)
    K = [2000, 2000, 2000, 100, 100, 100]
    laws = {
        "cartesian-impedance": mc.CartesianImpedance(fr3, K=K, D_ns=2.0),
        "force-impedance": mc.ForceImpedance(fr3, K=K, force=10.0, D_ns=2.0),
        "force-impedance + tank": mc.ForceImpedance(fr3, K=K, force=10.0, D_ns=2.0, tank_energy=0.5),
    }
    best = {name: np.inf for name in laws}
    for _ in range(3):  # interleaved rounds: a slower minute touches all three alike
        for name, ctrl in laws.items():
            best[name] = min(best[name], kernel_call_s(ctrl, q, dq, ref))
    return best


def _best(fn, repeat=5) -> float:
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def plant_runs(quick=False) -> dict:
    panda = UrdfRobot.from_example("panda")
    x = panda.frame_pose(Q0)[1]
    table = Environment(origin=(x[0], 0.0, x[2] + 0.002), half=(0.2, 0.2), stiffness=1e4, damping=100.0,
                        friction=0.3)  # fmt: skip
    touching = with_environment(panda, table)
    ctrl = mc.PDGravity(panda, Kp=100.0, Kv=20.0)
    ref = Reference(Q0)
    out, res = {}, {}
    for name, plant in (("free", panda), ("in contact", touching)):
        def run(plant=plant, name=name):
            res[name] = mc.simulate(plant, ctrl, ref, q0=Q0, t_final=5.0, dt_out=0.01, mode="adaptive", rtol=1e-6,
                                    atol=1e-6)  # fmt: skip
        out[name] = _best(run, 3 if quick else 7)
    f = res["in contact"].extra["normal_force"]
    out["in contact for"] = float(np.mean(f > 0))
    out["force at the end (N)"] = float(f[-1])
    out["steps"] = {k: v.info.get("n_steps") for k, v in res.items()}
    return out


def main(argv=None) -> int:
    quick = "--quick" in (argv or [])
    calls = law_calls()
    base = calls["force-impedance"]
    print("FR3 force law, one call (us), compiled from a compiled loop; ratios against the bare force-impedance law")
    for name, t in calls.items():
        print(f"  {name:24s} {1e6 * t:6.2f}   {t / base:4.2f}x")
    runs = plant_runs(quick)
    print("Panda PD + gravity, 5 s continuous (rtol 1e-6): free space against resting on a table (ms)")
    print(f"  free {1e3 * runs['free']:.1f}   in contact {1e3 * runs['in contact']:.1f}   "
          f"ratio {runs['in contact'] / runs['free']:.2f}x (target <= 1.5x)   in contact for "
          f"{100 * runs['in contact for']:.0f} % of the samples, {runs['force at the end (N)']:.1f} N at the end; "
          f"steps {runs['steps']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
