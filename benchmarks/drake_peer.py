"""The Drake side of the work-precision benchmark (benchmarks/work_precision.py).

Runs inside the virtual environment that ``make bench-peers`` builds
(``build/drake-venv``: drake==1.51.1, numpy, example-robot-data), never inside
manipctl's. It reads a JSON list of runs on stdin and writes one JSON object per run
to stdout: the wall time of ``Simulator.AdvanceTo`` alone (the diagram built
before) and q on the 0.01 s grid.

The arm is example-robot-data's Panda, the fingers made fixed joints and the
geometry dropped (nothing here draws or touches), one actuator per arm joint, its
URDF damping (0.003 N m s/rad) kept, as manipctl's ``UrdfRobot.from_example``
reads it. Tasks (5 s from the ready pose):

- ``pd``: PD plus gravity to q0 + 0.2 rad, Kp = 100, Kd = 20: Drake's PidController
  and InverseDynamics in gravity-compensation mode (both C++).
- ``ct``: computed torque tracking q0 + 0.1 sin(w t), w = 0.8 .. 1.4 rad/s, Kp = 100,
  Kd = 20: Drake's InverseDynamicsController fed by a Sine source (C++).
- ``sl``: Slotine-Li tracking q0 + 0.3 sin(w t), w = 0.8 .. 1.6, lambda = 5, K = 100
  diag(M(q0)), the adaptation off (manipctl's L = 1e-12): a Python LeafSystem with
  u = M(q) ddq_r + C(q, dq) dq + g(q) - K s (Drake gives the bias C(q, dq) dq, not
  C(q, dq) dq_r: its run is measured against its own tight solution).
- ``pd1k``: PD plus gravity with the plant discrete at 1 ms (``method`` "discrete":
  the PD a PidController sampled by the plant's step, Kd as given; "discrete_implicit_pd":
  the gains as the actuators' implicit PD, SAP).

A continuous run names its integrator (``runge_kutta3``, ``runge_kutta5``,
``implicit_euler``, ``radau3``, ...) and its target accuracy.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import numpy as np

Q0 = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
T_FINAL = 5.0
DT_LOG = 0.01
#: the controllers' plants, held here: a Drake system keeps only a C++ pointer to the
#: plant it was given, and the Python object must outlive the diagram
_KEEP: list = []


def panda_urdf() -> str:
    # example-robot-data 6.0 is data only, under site-packages' cmeel.prefix
    roots = [Path(p) for p in sys.path if p.endswith("site-packages")]
    for r in roots:
        f = r / "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
        if f.is_file():
            text = f.read_text()
            break
    else:
        raise SystemExit("example-robot-data's panda.urdf not found")
    text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    text = re.sub(r"<collision>.*?</collision>", "", text, flags=re.S)
    text = re.sub(r"<safety_controller[^>]*/>|<mimic[^>]*/>", "", text)  # unused here
    text = re.sub(r'(<joint name="panda_finger_joint[12]" type=)"prismatic"', r'\1"fixed"', text)
    return text


def make_plant(time_step: float, gains=None):
    from pydrake.all import MultibodyPlant, Parser, PdControllerGains

    plant = MultibodyPlant(time_step)
    Parser(plant).AddModelsFromString(panda_urdf(), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0"))
    for i in range(7):
        a = plant.AddJointActuator(f"a{i + 1}", plant.GetJointByName(f"panda_joint{i + 1}"))
        if gains is not None:
            a.set_controller_gains(PdControllerGains(p=gains[0][i], d=gains[1][i]))
    plant.Finalize()
    _KEEP.append(plant)
    return plant


def _sine(builder, amp, omega):
    from pydrake.all import Adder, ConstantVectorSource, Multiplexer, Sine

    sine = builder.AddSystem(Sine(amp, omega, np.zeros(7)))
    off = builder.AddSystem(ConstantVectorSource(Q0))
    pos = builder.AddSystem(Adder(2, 7))
    builder.Connect(off.get_output_port(), pos.get_input_port(0))
    builder.Connect(sine.get_output_port(0), pos.get_input_port(1))
    mux = builder.AddSystem(Multiplexer([7, 7]))
    builder.Connect(pos.get_output_port(), mux.get_input_port(0))
    builder.Connect(sine.get_output_port(1), mux.get_input_port(1))
    return mux.get_output_port(), sine.get_output_port(2)


def build(run: dict):
    from pydrake.all import (
        Adder,
        ConstantVectorSource,
        DiagramBuilder,
        InverseDynamics,
        InverseDynamicsController,
        LeafSystem,
        LogVectorOutput,
        PidController,
    )

    task, method = run["task"], run["method"]
    b = DiagramBuilder()
    kp, kd = np.full(7, 100.0), np.full(7, float(run.get("kd", 20.0)))
    discrete = method.startswith("discrete")
    implicit_pd = method == "discrete_implicit_pd"
    plant = b.AddSystem(make_plant(1e-3 if discrete else 0.0, (kp, kd) if implicit_pd else None))
    state = plant.get_state_output_port()
    if task in ("pd", "pd1k"):
        ctrl_plant = make_plant(0.0)
        grav = b.AddSystem(InverseDynamics(ctrl_plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
        b.Connect(state, grav.get_input_port_estimated_state())
        target = b.AddSystem(ConstantVectorSource(np.concatenate([Q0 + 0.2, np.zeros(7)])))
        if implicit_pd:  # the gains act inside the plant's step; gravity as feed-forward
            panda = plant.GetModelInstanceByName("panda")
            b.Connect(target.get_output_port(), plant.get_desired_state_input_port(panda))
            b.Connect(grav.get_output_port_generalized_force(), plant.get_actuation_input_port())
        else:
            pid = b.AddSystem(PidController(kp, np.zeros(7), kd))
            b.Connect(state, pid.get_input_port_estimated_state())
            b.Connect(target.get_output_port(), pid.get_input_port_desired_state())
            add = b.AddSystem(Adder(2, 7))
            b.Connect(pid.get_output_port_control(), add.get_input_port(0))
            b.Connect(grav.get_output_port_generalized_force(), add.get_input_port(1))
            b.Connect(add.get_output_port(), plant.get_actuation_input_port())
    elif task == "ct":
        ctrl_plant = make_plant(0.0)
        idc = b.AddSystem(InverseDynamicsController(ctrl_plant, kp, np.zeros(7), kd, True))
        xd, ad = _sine(b, np.full(7, 0.1), np.linspace(0.8, 1.4, 7))
        b.Connect(state, idc.get_input_port_estimated_state())
        b.Connect(xd, idc.get_input_port_desired_state())
        b.Connect(ad, idc.get_input_port_desired_acceleration())
        b.Connect(idc.get_output_port_control(), plant.get_actuation_input_port())
    elif task == "sl":
        ctrl_plant = make_plant(0.0)
        cctx = ctrl_plant.CreateDefaultContext()
        ctrl_plant.SetPositions(cctx, Q0)
        K = 100.0 * np.diag(ctrl_plant.CalcMassMatrix(cctx))
        amp, omega, lam = np.full(7, 0.3), np.linspace(0.8, 1.6, 7), 5.0

        class SlotineLi(LeafSystem):
            def __init__(self):
                super().__init__()
                self.DeclareVectorInputPort("x", 14)
                self.DeclareVectorOutputPort("u", 7, self.calc)

            def calc(self, context, out):
                x = self.get_input_port(0).Eval(context)
                t = context.get_time()
                q, v = x[:7], x[7:]
                qd = Q0 + amp * np.sin(omega * t)
                dqd = amp * omega * np.cos(omega * t)
                ddqd = -amp * omega**2 * np.sin(omega * t)
                dqr = dqd - lam * (q - qd)
                ddqr = ddqd - lam * (v - dqd)
                s = v - dqr
                ctrl_plant.SetPositionsAndVelocities(cctx, x)
                M = ctrl_plant.CalcMassMatrix(cctx)
                c = ctrl_plant.CalcBiasTerm(cctx)
                g = -ctrl_plant.CalcGravityGeneralizedForces(cctx)
                out.SetFromVector(M @ ddqr + c + g - K * s)

        sl = b.AddSystem(SlotineLi())
        b.Connect(state, sl.get_input_port(0))
        b.Connect(sl.get_output_port(0), plant.get_actuation_input_port())
    else:
        raise SystemExit(f"unknown task {task!r}")
    log = LogVectorOutput(state, b, DT_LOG)
    diagram = b.Build()
    return diagram, plant, log


def simulate(run: dict) -> dict:
    from pydrake.all import ResetIntegratorFromFlags, Simulator

    diagram, plant, log = build(run)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), Q0)
    if not run["method"].startswith("discrete"):
        integ = ResetIntegratorFromFlags(sim, run["method"], 0.1)
        integ.set_target_accuracy(run["accuracy"])
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(T_FINAL)
    wall = time.perf_counter() - t0
    data = log.FindLog(ctx)
    t, x = data.sample_times(), data.data()
    grid = np.round(np.arange(0.0, T_FINAL + 1e-9, DT_LOG), 10)
    idx = [int(np.argmin(np.abs(t - g))) for g in grid]
    out = {**run, "wall_s": wall, "q": x[:7, idx].T.tolist()}
    if not run["method"].startswith("discrete"):
        out["steps"] = int(sim.get_integrator().get_num_steps_taken())
    return out


def main() -> int:
    runs = json.load(sys.stdin)
    for run in runs:
        best = None
        for _ in range(int(run.get("repeat", 1))):
            try:
                r = simulate(run)
            except RuntimeError as exc:  # a run that blew up (NaN torques): no point
                r = {**run, "wall_s": float("nan"), "q": None, "failed": str(exc).splitlines()[0]}
            best = r if best is None or not (r["wall_s"] >= best["wall_s"]) else best
        print(json.dumps(best), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
