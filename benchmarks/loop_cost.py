"""The 1 kHz loop's own cost (issue 47), in one run: manipctl's share of a cycle on
both backends, beside the bare step-API call and a bare pylibfranka loop.

- the step API: one ``StepController.step`` of the same law, called back to back;
- the MuJoCo backend (paced, in this process) and franka-sim on loopback: the
  ``compute_time`` of each cycle of ``run_on_arm`` (everything between the arm's
  state arriving and the torque going out: the compiled cycle, its call, the loop's
  Python), median / p99 / p99.9, and the cycle rate;
- a bare pylibfranka loop against the same franka-sim: read a state, send zero
  torque (franka-sim adds gravity), nothing else, in the same quiet process
  (:func:`~manipctl.hardware.quiet.quiet_loop`): the floor of that path, whose
  rate the loop's is compared with (it runs before and after the loop).

The law is computed torque (Kp 400, Kv 40) compiled by numba as a user's law
would be, tracking two tones on every FR3 joint; then the two pose laws (issue 41)
along the figure-8 of ``fr3-osc-figure8-1khz`` on franka-sim, after the move to its
q(0). Nothing here is asserted.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import manipctl as mc
from manipctl.hardware import FrankaArm, SimulatedArm, run_on_arm
from manipctl.hardware import franka_sim as fs
from manipctl.hardware.loop import stepper
from manipctl.references import Reference
from manipctl.robots.urdf import UrdfRobot

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.7"
Q_SIM = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
TWO_TONES = Reference(Q_SIM, terms=[([0.2] * 7, [1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2], [0.0] * 7),
                                    ([0.05] * 7, [4.0, 4.4, 4.8, 5.2, 5.6, 6.0, 6.4], [0.0] * 7)])  # fmt: skip


def computed_torque(robot):
    def law(t, q, dq, ref, model, z):
        v = ref[2] + 40.0 * (ref[1] - dq) + 400.0 * (ref[0] - q)
        return model.inertia(q) @ v + model.bias(q, dq), np.zeros(0)

    return mc.PythonController(law, robot, compile=True)


def _stats(seconds) -> str:
    us = np.asarray(seconds)[1:] * 1e6
    return f"{np.median(us):6.1f} / {np.percentile(us, 99):6.1f} / {np.percentile(us, 99.9):6.1f}"


def step_api(fr3, ctrl, n=20_000) -> np.ndarray:
    arm = SimulatedArm(fr3, q0=Q_SIM, pace=False)
    step = stepper(arm, ctrl, TWO_TONES, Q_SIM, 1.0)
    step.reset(Q_SIM, np.zeros(7))
    q, dq = Q_SIM.copy(), np.zeros(7)
    ts = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        a = clock()
        step.step(k * 1e-3, q, dq)
        ts[k] = clock() - a
    return ts


def bare_pylibfranka(host: str, seconds: float) -> np.ndarray:
    """The cycle times (s) of a loop that only reads and sends zero torque."""
    import pylibfranka as plf

    from manipctl.hardware.quiet import quiet_loop

    with quiet_loop():  # the process as run_on_arm's: the same priority, CPU and idle states
        return _bare(plf, host, seconds)


def _bare(plf, host, seconds):
    robot = plf.Robot(host, plf.RealtimeConfig.kIgnore)
    ctl = robot.start_torque_control()
    ctl.readOnce()
    zero = [0.0] * 7
    n = int(seconds * 1000)
    ts = np.empty(n)
    clock = time.perf_counter
    last = clock()
    for k in range(n):
        cmd = plf.Torques(zero)
        cmd.motion_finished = k == n - 1
        ctl.writeOnce(cmd)
        if k < n - 1:
            ctl.readOnce()
        now = clock()
        ts[k] = now - last
        last = now
    return ts


def main(argv=None) -> int:
    seconds = 2.0 if "--quick" in (argv or sys.argv[1:]) else 4.0
    fr3 = UrdfRobot.from_example("fr3")
    ctrl = computed_torque(fr3)
    rows = [("step API call (the law alone)", _stats(step_api(fr3, ctrl)), "")]
    for name, py in (("compiled", ctrl), ("plain Python", None)):
        law = ctrl if py is not None else _python_law(fr3)
        res = run_on_arm(SimulatedArm(fr3, q0=Q_SIM, adds_gravity=True), law, TWO_TONES, duration=seconds)
        d = res.metrics["deadline"]
        rows.append((f"MuJoCo backend, paced, {name} law", _stats(res.extra["compute_time"]),
                     f"rate {d['rate_hz']:.1f} Hz, p99 cycle {d['p99_ms']:.3f} ms, missed {d['missed']}"))  # fmt: skip
    py = fs.ensure_venv(ROOT / "build" / "franka-sim-venv")
    with tempfile.TemporaryDirectory() as tmp:
        mjcf = fs.write_fr3_mjcf(py, Path(tmp) / "fr3.xml")
        proc = fs.start_server(py, mjcf, host=HOST, comm_check=True, lifetime=120, log=Path(tmp) / "server.log")
        try:
            bare = bare_pylibfranka(HOST, seconds)
            res = run_on_arm(FrankaArm(HOST, fr3), ctrl, TWO_TONES, duration=seconds)
            pose = {}
            for law in ("operational-space", "cartesian-impedance"):  # the pose laws, from the figure-8's q(0)
                pose[law] = _pose_run(fr3, law, seconds)
            bare2 = bare_pylibfranka(HOST, seconds)
        finally:
            fs.stop_server(proc)
    d = res.metrics["deadline"]
    bare_rate = 1.0 / np.mean(np.concatenate([bare[1:], bare2[1:]]))
    rows.append(("franka-sim, compiled law", _stats(res.extra["compute_time"]),
                 f"rate {d['rate_hz']:.1f} Hz = {d['rate_hz'] / bare_rate:.3f} of the bare loop's"))  # fmt: skip
    for law, r in pose.items():
        rows.append((f"franka-sim, {law}", _stats(r.extra["compute_time"]),
                     f"rate {r.metrics['deadline']['rate_hz']:.1f} Hz, fr3-osc-figure8-1khz's figure-8"))  # fmt: skip
    rows.append(("bare pylibfranka loop (read, send)", "-", f"rate {bare_rate:.1f} Hz, p99 cycle "
                 f"{np.percentile(np.concatenate([bare, bare2]), 99) * 1e3:.3f} ms"))  # fmt: skip
    print("The 1 kHz loop's own cost (issue 47): manipctl's compute per cycle, us (median / p99 / p99.9)")
    for name, st, note in rows:
        print(f"  {name:38s} {st:>24s}  {note}")
    return 0


def _pose_run(fr3, law: str, seconds: float):
    """A pose law along fr3-osc-figure8-1khz's figure-8 on franka-sim: the move to its q(0), then the law."""
    from manipctl.hardware.move import move_to
    from manipctl.scenarios import load_scenario

    sc = load_scenario("fr3-osc-figure8-1khz")
    arm = FrankaArm(HOST, fr3)
    move_to(arm, sc.q0, fr3)
    ctrl = sc.controller() if law == "operational-space" else mc.CartesianImpedance(fr3, K=[600] * 3 + [50] * 3,
                                                                                    D_ns=2.0)  # fmt: skip
    return run_on_arm(arm, ctrl, sc.reference, duration=seconds, model=sc.plant)


def _python_law(robot):
    def law(t, q, dq, ref, model, z):
        v = ref[2] + 40.0 * (ref[1] - dq) + 400.0 * (ref[0] - q)
        return model.inertia(q) @ v + model.bias(q, dq), np.zeros(0)

    return mc.PythonController(law, robot)


if __name__ == "__main__":
    sys.exit(main())
