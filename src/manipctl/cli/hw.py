"""manipctl hw run: a scenario's law and reference on a torque-controlled arm; manipctl hw sim:
franka-sim on loopback, to rehearse on."""

from __future__ import annotations

import math
import signal
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..hardware.safety import StopSignals
from .common import command, console, option, positive_float, progress_bar, warn

BACKENDS = ("franka", "mujoco")


def add(sub) -> None:
    hw = command(
        sub,
        "hw",
        None,
        help="run a scenario's law on an arm (a Franka through libfranka, or MuJoCo paced to the clock)",
        description="Run a law on a torque-controlled arm at its rate (1 kHz).",
    )
    hsub = hw.add_subparsers(dest="hw_command", required=True)
    r = hsub.add_parser(
        "run",
        help="run a scenario on an arm",
        description="Move the arm from wherever it stands to the scenario's initial configuration "
        "q(0) on a time-optimal jerk-limited joint trajectory (ruckig; within 0.9 of the robot's "
        "velocity limits and 0.85 of its acceleration and jerk limits, the jerk also within what the "
        "arm's torque rate can follow; an arm whose acceleration and jerk limits are unknown is not "
        "moved), tracked through the same safety layer; then run the scenario's law and "
        "reference on the arm from there, as simulated, for the scenario's "
        "t_final (or --duration) s, then ramp the torque to zero. With --no-move the scenario starts "
        "where the arm stands, a joint-space reference blended in over --blend s. Every period: the joint limits "
        "watched, the momentum observer's external-torque estimate, the law through the step API, "
        "and the torque sent saturated to the arm's limits and rate-limited (1000 N m/s); a Franka "
        "adds gravity itself, so it is sent the law's torque minus the scenario plant's g(q). On "
        "any fault (a limit, a collision, the arm's reflex) the sent torque ramps to zero and the "
        "run stops cleanly. Writes DIR/NAME@hw-BACKEND/ (the move's own run in move-to-start/): "
        "trajectory.npz, metrics.json (with the "
        "deadline statistics) and report.md. A law's non-finite torque never reaches the arm: "
        "the last good torque is held, then ramped to zero (status fault). Ctrl-C or SIGTERM "
        "ramps the torque to zero and saves the run (status interrupted; a second Ctrl-C does "
        "not cut the ramp short). Each period is one compiled call; the loop's thread asks for "
        "real-time priority (SCHED_FIFO) and a CPU of its own where the system allows, and "
        "report.md says what it got. With --backend mujoco the plant's step and the cycle are "
        "timed first: a machine that cannot keep the period is told so before the run. "
        "Exit code 0 when the run completes, 1 when it stopped on a "
        "fault or the move to q(0) did not arrive (its run is saved, the scenario not started), "
        "2 on bad input, 130 (SIGINT) or 143 (SIGTERM) when interrupted.",
    )
    r.set_defaults(func=run)
    _add_sim(hsub)
    r.add_argument("scenario", metavar="NAME_OR_FILE", help="a built-in name or a .toml path")
    r.add_argument("--backend", choices=BACKENDS, default="franka",
                   help="franka: a Franka (or franka-sim) through pylibfranka at --host; mujoco: "
                   "the scenario's plant in MuJoCo in this process, paced to the wall clock "
                   "(default: franka)")  # fmt: skip
    r.add_argument("--host", help="the Franka's address (needed by --backend franka)")
    r.add_argument("--out", metavar="DIR", default="results", help="output folder (default: results)")
    option(r, "--duration", positive_float, metavar="S",
           help="seconds of the law (default: the scenario's t_final)")  # fmt: skip
    r.add_argument("--no-move", action="store_true",
                   help="start the scenario where the arm stands, without the move to q(0)")
    r.add_argument("--blend", type=float, default=None, metavar="S",
                   help="seconds over which a joint-space reference is blended in from the arm's pose "
                   "(default: 0 after the move to q(0), 1 with --no-move; 0: none)")  # fmt: skip
    option(r, "--collision-threshold", positive_float, metavar="NM",
           help="stop when the observer's external torque on a joint exceeds this (N m)")  # fmt: skip
    r.add_argument("--dry-run", action="store_true",
                   help="read the arm's state, print the torques the first cycles would send if "
                   "the arm stood still, and send nothing")  # fmt: skip
    r.add_argument("--start", metavar="Q1,...,QN",
                   help="with --backend mujoco: where the simulated arm stands before the move (rad, "
                   "comma-separated; default: the scenario's q(0))")  # fmt: skip
    r.add_argument("--view", action="store_true",
                   help="watch the arm and its joints live in the browser while the loop runs (the view "
                   "extra): a viewer process of its own on 127.0.0.1:--view-port, fed every 20th period "
                   "by one UDP datagram on loopback; it closes with the run")  # fmt: skip
    r.add_argument("--view-port", type=_view_port, default=8090, metavar="P",
                   help="the live view's port (default 8090; the next free one when it is taken)")
    r.add_argument("--no-pace", action="store_true",
                   help="with --backend mujoco: run as fast as it computes, not at the wall clock")


def _view_port(text: str) -> int:
    from .view import _port

    return _port(text, "--view-port")


def _add_sim(hsub) -> None:
    s = hsub.add_parser(
        "sim",
        help="start franka-sim (a simulated FR3 that speaks libfranka's protocol) on loopback, to rehearse on",
        description="Start franka-sim on HOST:1337 (libfranka's fixed port) serving the FR3 that "
        "`hw run --backend franka --host HOST` then drives: MuJoCo at 1 ms paced to the wall clock, torque "
        "mode, gravity compensated inside as the real FCI does. On first use franka-sim is installed into "
        "a virtual environment of its own (it pins numpy 1.26; --venv, default "
        "$MANIPCTL_FRANKA_SIM_VENV or ~/.cache/manipctl/franka-sim-venv), and its FR3 model is written from "
        "the FR3 URDF shipped with manipctl (or --scene), with a scenario's [plant.environment] in it with "
        "--environment (a table the arm touches, with the scenario's stiffness and damping). It listens on "
        "loopback only unless --host says "
        "otherwise (with a warning). Ctrl-C (or SIGTERM, or --lifetime) stops it, with nothing left running.",
    )
    s.set_defaults(func=run_sim)
    s.add_argument("--host", default="127.0.0.11", help="the address to listen on (default 127.0.0.11)")
    s.add_argument("--scene", metavar="FILE", help="an MJCF model of the FR3 to serve instead of manipctl's")
    s.add_argument("--environment", metavar="SCENARIO",
                   help="put this scenario's [plant.environment] (a table, wall or box) into the served FR3's scene")
    option(s, "--lifetime", positive_float, metavar="S", default=3600.0,
           help="stop by itself after S seconds (default 3600)")  # fmt: skip
    s.add_argument("--venv", metavar="DIR", help="franka-sim's virtual environment (made on first use)")


def sim_venv(given=None) -> Path:
    """Where franka-sim's own virtual environment lives (see ``hw sim --help``)."""
    import os

    if given:
        return Path(given)
    if os.environ.get("MANIPCTL_FRANKA_SIM_VENV"):
        return Path(os.environ["MANIPCTL_FRANKA_SIM_VENV"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "manipctl" / "franka-sim-venv"


def run_sim(args) -> int:
    import subprocess
    import tempfile
    import threading

    from ..hardware import franka_sim as fs

    loopback = args.host.startswith("127.") or args.host == "localhost"
    if not loopback:
        warn(f"--host {args.host}: franka-sim listens beyond this machine; anything that reaches "
             f"{args.host}:{fs.PORT} can drive the simulated arm")  # fmt: skip
    if args.scene and not Path(args.scene).is_file():
        raise InputError(f"--scene: no such file {args.scene!r} (expected an MJCF model of the FR3)")
    environment = None
    if args.environment:
        environment = _environment_of(args.environment)
        if args.scene:
            raise InputError("--environment: goes into manipctl's FR3 scene, not into --scene's")
    venv = sim_venv(args.venv)
    if not (venv / f".franka-sim-{fs.VERSION}").is_file():
        console.print(f"installing franka-sim {fs.VERSION} into {venv} (once)")
    try:
        py = fs.ensure_venv(venv)
    except (OSError, subprocess.CalledProcessError) as exc:
        raise InputError(f"--venv: franka-sim could not be installed into {venv}: {exc}") from None
    with tempfile.TemporaryDirectory(prefix="manipctl-hw-sim-") as tmp:
        mjcf = Path(args.scene) if args.scene else fs.write_fr3_mjcf(py, Path(tmp) / "fr3.xml", environment)
        proc = fs.start_server(py, mjcf, host=args.host, comm_check=True, lifetime=args.lifetime,
                               log=Path(tmp) / "server.log", anywhere=not loopback)  # fmt: skip
        stop = threading.Event()
        # both set here: a process started in the background inherits SIGINT ignored,
        # and Ctrl-C must stop it all the same
        previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
        print(f"franka-sim (pid {proc.pid}) on {args.host}:{fs.PORT}; rehearse with: manipctl hw run NAME "
              f"--backend franka --host {args.host}   (Ctrl-C stops it)", flush=True)  # fmt: skip
        try:
            while not stop.wait(0.2) and proc.poll() is None:
                pass
        except KeyboardInterrupt:
            pass
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            fs.stop_server(proc)
        console.print(f"franka-sim stopped (exit {proc.returncode})")
    return 0


def _environment_of(name: str) -> dict:
    """The [plant.environment] of scenario ``name``, as the scene takes it."""
    from ..robots.contact import ContactRobot
    from ..scenarios import load_scenario

    sc = load_scenario(name)
    if not isinstance(sc.plant, ContactRobot) or sc.plant.info.get("example") != "fr3":
        raise InputError(f"--environment: expected a scenario of the FR3 with a [plant.environment]; {name} has "
                         f"{'none' if not isinstance(sc.plant, ContactRobot) else 'another arm'}")  # fmt: skip
    return sc.plant.as_dict()["environment"]


def _arm(args, scenario):
    from ..hardware import FrankaArm, SimulatedArm

    robot = scenario.plant
    if not robot.has("joint_limits"):
        raise InputError(f"scenario: hw run needs a URDF arm as the plant; {scenario.name} has "
                         f"{type(robot).__name__}")  # fmt: skip
    if args.backend == "franka":
        if args.start is not None:
            raise InputError("--start: only for --backend mujoco (a real arm stands where it stands)")
        if not args.host:
            raise InputError("--host: expected the Franka's address with --backend franka")
        if robot.n != 7:
            raise InputError(f"scenario: a Franka has 7 joints, {scenario.name}'s plant {robot.n}")
        return FrankaArm(args.host, robot)
    if args.host:
        raise InputError("--host: only for --backend franka")
    q0 = scenario.q0 if args.start is None else _start(args.start, robot)
    return SimulatedArm(robot, q0=q0, pace=not args.no_pace)


def _start(text: str, robot) -> np.ndarray:
    """--start's joint positions, within the joint limits."""
    try:
        q = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise InputError(f"--start: expected {robot.n} comma-separated numbers (rad), got {text!r}") from None
    lo, hi = robot.joint_limits()
    if q.shape != (robot.n,) or not np.all(np.isfinite(q)):
        raise InputError(f"--start: expected {robot.n} finite joint positions (rad), got {text!r}")
    out = (q < lo) | (q > hi)
    if out.any():
        j = int(np.argmax(out))
        raise InputError(f"--start: joint {j + 1} at {q[j]:g} rad is outside its limits [{lo[j]:.4g}, {hi[j]:.4g}]")
    return q


def _limits_known(robot) -> bool:
    """Whether the move to q(0) knows the arm's acceleration and jerk limits."""
    from ..hardware.move import joint_limits

    try:
        joint_limits(robot)
    except InputError:
        return False
    return True


def _dry_run(arm, controller, scenario, blend, move: bool, cycles: int = 5) -> int:
    """What run_on_arm would send in its first ``cycles`` periods if the arm stood
    still where it is: its own compiled cycle (loop.cycle_for), on the state read; with
    ``move``, the first periods of the move to q(0) (its law and trajectory)."""
    from ..hardware.loop import cycle_for, holding_torque, stepper
    from ..hardware.move import move_law, plan_move

    state = arm.read()
    model = scenario.plant
    reference = scenario.reference
    if move and np.abs(state.q - scenario.q0).max() >= 1e-6:
        reference = plan_move(model, state.q, scenario.q0, torque_rate=arm.dtau_max)
        controller, blend = move_law(model, state.q), 0.0
        console.print(f"the first cycles of the move to q(0) ({reference.duration:.3f} s planned)")
    step = stepper(arm, controller, reference, state.q, blend)
    step.reset(state.q, state.dq)
    cycle = cycle_for(arm, step, model, n_law=cycles, cap=cycles)
    cycle.begin(holding_torque(arm, model, state.q))
    h = 1.0 / arm.rate_hz
    console.print(f"arm {arm.name}: q = {np.array2string(state.q, precision=4)} rad; gravity "
                  f"{'added by the arm: sent = u - g(q)' if arm.adds_gravity else 'not added: sent = u'}")  # fmt: skip
    q, dq, tau = (np.ascontiguousarray(a, dtype=float) for a in (state.q, state.dq, state.tau))
    for k in range(cycles):
        cycle(k, k * h, q, dq, tau, False)
        console.print(f"cycle {k}  t = {k * h:.3f} s  sent = {np.array2string(cycle.sent, precision=4)} N m")
    console.print("dry run: nothing was sent")
    arm.close()
    return 0


def _close_view(live, hook) -> None:
    """The live viewer stopped by its PID, and its sender closed; a viewer that had
    ended by itself during the run is reported."""
    if live is None:
        return
    why = live.failure()  # before it is stopped: did it end by itself?
    live.stop()
    hook.close()
    if why:
        warn(f"--view: the live view ended during the run: {why}")


def _live_view(args, scenario):
    """With --view: the live viewer started and the loop's hook that feeds it; else
    (None, None). The viewer runs on the CPUs the loop leaves to others (as franka-sim
    does): on its own CPU, the loop's real-time priority comes first, but the viewer
    beside a loop that spins to each deadline (the MuJoCo backend) would get nothing."""
    if not args.view:
        return None, None
    from ..hardware.franka_sim import server_cpus
    from ..viz.live import LiveSender, start_viewer

    live = start_viewer(scenario.plant.as_dict(), scenario.name, port=args.view_port, cpus=server_cpus())
    if not live.url.endswith(f":{args.view_port}"):
        warn(f"--view-port {args.view_port} is in use: the live view is on {live.url}")
    print(f"live view: {live.url}", flush=True)  # now, also into a pipe: the page is there while the loop runs
    return live, LiveSender(live.udp, scenario.plant.n)


def _move(arm, scenario, bar):
    """The move to the scenario's q(0) (:func:`manipctl.hardware.move.move_to`): (its
    MoveReport, its run)."""
    from ..hardware.move import move_to

    task = bar.add_task(f"move to q(0) on {arm.name}", total=None)
    move, res = move_to(arm, scenario.q0, scenario.plant, notice=warn)
    bar.update(task, total=1, completed=1)
    console.print(move_line(move.as_dict()))
    return move, res


def move_line(m: dict) -> str:
    """The move to the start in one line."""
    if m["planned_s"] == 0:
        return "move to q(0): the arm stands there already"
    worst = max(m["measured_ratio"].values())
    arrived = f"arrived in {m['arrived_s']:.3f} s" if math.isfinite(m["arrived_s"]) else "did not arrive"
    return (f"move to q(0): {arrived} ({m['arrived_s'] / m['optimal_s']:.2f}x ruckig's time-optimal "
            f"{m['optimal_s']:.3f} s within the robot's limits; planned {m['planned_s']:.3f} s); measured "
            f"velocity, acceleration and jerk at most {worst:.2f} of the limits")  # fmt: skip


def report(res) -> str:
    """The report.md of a run on an arm: status, tracking, deadline statistics."""
    d = res.metrics.get("deadline", {})
    lines = [f"# {res.name} on {res.info.get('backend')}", "",
             f"- status: **{res.status}**: {res.message}",
             f"- gravity: {'added by the arm; sent u - g(q) of ' + str(res.info.get('gravity_model')) if res.info.get('adds_gravity') else 'not added by the arm; sent u'}",  # noqa: E501
             f"- torque limits {res.info.get('tau_max')} N m, rate limit {res.info.get('dtau_max'):g} N m/s",
             f"- final error {res.metrics.get('final_error', float('nan')):.4g}, peak |u| "
             f"{res.metrics.get('peak_abs_u', float('nan')):.4g} N m, peak |r| (observer) "
             f"{float(np.abs(res.extra['tau_ext_hat']).max()):.3g} N m",
             f"- the loop's process: {realtime_line(res.info.get('realtime', {}))}",
             *([f"- calibration before the start: {calibration_summary(res.info['calibration'])}"]
               if "calibration" in res.info else []),
             *([f"- {move_line(res.info['move_to_start'])}"] if "move_to_start" in res.info else []), "",
             "## Deadlines", "",
             "| cycles | rate (Hz) | median (ms) | p99 (ms) | worst gap (ms) | missed | late |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    if d.get("cycles", 0) > 1:
        lines.append(f"| {d['cycles']} | {d['rate_hz']:.1f} | {d['median_ms']:.4f} | {d['p99_ms']:.4f} | "
                     f"{d['worst_gap_ms']:.3f} | {d['missed']} | {d['late']} |")  # fmt: skip
        lines += ["", "Cycle-time histogram (wall time between states):", "", "| ms | cycles |", "|---|---|"]
        e, c = d["histogram"]["edges_ms"], d["histogram"]["counts"]
        lines += [f"| {a:g} - {b:g} | {k} |" for a, b, k in zip(e[:-1], e[1:], c, strict=True) if k]
        if d.get("unreported"):
            lines += ["", unreported_line(d)]
    return "\n".join(lines) + "\n"


def realtime_line(r: dict) -> str:
    """What the loop's process got (run_on_arm's info["realtime"]), in one line."""
    parts = [r.get("scheduler", "default scheduler"), f"CPU {r['cpu']}" if "cpu" in r else "any CPU",
             r.get("idle", ""), f"garbage collector {r['gc']}" if "gc" in r else ""]  # fmt: skip
    return "; ".join(p for p in parts if p)


def calibration_summary(c: dict) -> str:
    return (f"MuJoCo's step {c['physics_median_ms']:.3g} ms median ({c['physics_p99_ms']:.3g} p99), manipctl's "
            f"cycle {c['cycle_median_ms'] * 1e3:.3g} us median ({c['cycle_p99_ms'] * 1e3:.3g} p99), of a "
            f"{c['period_ms']:.3g} ms period")  # fmt: skip


def unreported_line(d: dict) -> str:
    """What a run whose arm's clock fell behind the wall clock should be told."""
    return (f"The arm's clock advanced {d['arm_clock_s']:.3f} s in {d['wall_clock_s']:.3f} s of wall time: "
            f"{d['unreported']} periods passed that no state reported. A real FCI counts a lost cycle "
            "(missed); franka-sim's state stream, falling behind its wall-clock physics, does not, so the "
            "plant ran those periods on the held torque while the reference stood still, and the tracking "
            "error is larger than the loop's own.")  # fmt: skip


def run(args) -> int:
    from ..hardware import run_on_arm
    from ..io.writers import output_folder
    from ..scenarios import load_scenario

    out = output_folder(args.out, create=False)
    blend = args.blend if args.blend is not None else (1.0 if args.no_move else 0.0)
    if not (math.isfinite(blend) and blend >= 0):
        raise InputError(f"--blend: expected a number of seconds >= 0, got {args.blend!r}")
    scenario = load_scenario(args.scenario)
    controller = scenario.controller()
    arm = _arm(args, scenario)
    move = not args.no_move
    if move and not _limits_known(scenario.plant):
        warn(f"{scenario.name}: no acceleration and jerk limits are known for this arm (its URDF states none and "
             "it is not a Franka): no move to q(0); the scenario starts where the arm stands, blended in over "
             f"{args.blend if args.blend is not None else 1.0:g} s")  # fmt: skip
        move, blend = False, (args.blend if args.blend is not None else 1.0)
    if args.dry_run:
        return _dry_run(arm, controller, scenario, blend, move)
    duration = args.duration or float(scenario.sim["t_final"])
    folder = Path(out) / f"{scenario.name}@hw-{arm.name}"
    # before anything moves: a viewer that cannot start is bad input, and the arm stands
    live, hook = _live_view(args, scenario)
    try:
        # a signal from here on stops the loop in its ramp (run_on_arm's own StopSignals),
        # and one during the save waits for the run to be written whole
        with StopSignals() as stop, progress_bar(" s") as bar:
            moved = None
            if move:
                moved = _move(arm, scenario, bar)
                if not moved[0].ok:  # the scenario does not start: the move's run is saved, and why
                    report_, mres = moved
                    mres.info.update(scenario=scenario.name, move_to_start=report_.as_dict())
                    mres.save(folder, also=lambda tmp: (tmp / "report.md").write_text(report(mres)))
                    console.print(f"{scenario.name} on {arm.name}: the move to q(0) did not arrive: "
                                  f"{report_.message}; wrote {folder}")  # fmt: skip
                    if mres.status == "interrupted":
                        return 128 + int(signal.Signals[mres.info["signal"]])
                    return 1
            task = bar.add_task(f"{scenario.name} on {arm.name}", total=duration)
            res = run_on_arm(arm, controller, scenario.reference, duration=duration, model=scenario.plant,
                             blend=blend, collision_threshold=args.collision_threshold,
                             name=scenario.name, notice=warn, hook=hook,
                             progress=lambda f: bar.update(task, completed=round(f * duration, 2)))  # fmt: skip
            if hook is not None:
                res.info["view"] = {"url": live.url, "every": hook.every, "sent": hook.sent, "dropped": hook.dropped}
            res.info.update(scenario=scenario.name, source=scenario.source, law=controller.describe())
            if moved is not None:
                res.info["move_to_start"] = moved[0].as_dict()

            def also(tmp):
                (tmp / "report.md").write_text(report(res))
                if moved is not None and moved[1] is not None:  # the move's own run beside the scenario's
                    moved[1].save(tmp / "move-to-start")

            res.save(folder, also=also)
    finally:
        _close_view(live, hook)
    d = res.metrics["deadline"]
    console.print(f"{scenario.name} on {arm.name}: {res.status}: {res.message}; wrote {folder}")
    if d.get("cycles", 0) > 1:
        console.print(f"cycles {d['cycles']}: median {d['median_ms']:.3f} ms, p99 {d['p99_ms']:.3f} ms, "
                      f"worst gap {d['worst_gap_ms']:.2f} ms, missed {d['missed']}, late {d['late']}")  # fmt: skip
        if d.get("unreported", 0) > 0.01 * d["cycles"]:
            warn(unreported_line(d))
    if res.status == "interrupted":
        return 128 + int(signal.Signals[res.info["signal"]])
    if stop.requested:  # came while the run was being saved: it is saved whole
        return stop.exit_code
    return 0 if res.status == "ok" else 1
