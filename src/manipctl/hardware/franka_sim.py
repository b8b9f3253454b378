"""franka-sim on loopback: a simulated Franka that speaks the libfranka protocol.

franka-sim (PyPI, Apache-2.0) is a server that a libfranka client cannot tell from
an FR3: MuJoCo at 1 ms paced to the wall clock, torque mode, the FCI's gravity
compensation inside, and optional emulation of the communication-constraint and
motion-limit reflexes. It pins numpy 1.26, so it lives in a virtual environment of
its own (:func:`ensure_venv`). Offline, its first use would git-clone its FR3
model; :func:`write_fr3_mjcf` makes the model locally instead, from the FR3 URDF
shipped with manipctl (the same arm ``UrdfRobot.from_example("fr3")`` is, with its
rotor inertias), and the server reads it from ``$FR3_MJCF``.

Its command-line server listens on every interface; :func:`start_server` starts it
from Python on one loopback address (the port is libfranka's fixed 1337, so
parallel servers take 127.0.0.2, 127.0.0.3, ...) and :func:`stop_server` stops it
by its PID. A server runs for at most ``lifetime`` s, whatever happens to its
parent.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from ..errors import InputError

#: the franka-sim release these tools are tested with
VERSION = "1.1.7"
PORT = 1337

_MJCF_SCRIPT = r"""
import json, re, runpy, sys, mujoco
urdf, out, armature = sys.argv[1], sys.argv[2], [float(a) for a in sys.argv[3].split(",")]
text = open(urdf).read()
text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
text = text.replace("</robot>", '<mujoco><compiler fusestatic="false" discardvisual="true"/>'
                    "</mujoco></robot>")
spec = mujoco.MjSpec.from_string(text)
for j, a in zip([j for j in spec.joints if j.name.startswith("joint")], armature):
    j.armature = a
spec.compile()
if len(sys.argv) > 4:  # a contact plant's environment, by manipctl's one implementation of it
    runpy.run_path(sys.argv[4])["add_environment"](spec, json.loads(sys.argv[5]))
open(out, "w").write(spec.to_xml())
"""

_SERVER_SCRIPT = r"""
import logging, signal, sys, threading, os
if sys.argv[4]:  # the CPUs it may run on, before anything starts a thread (they inherit them)
    os.sched_setaffinity(0, {int(c) for c in sys.argv[4].split(",")})
logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
from franka_sim.franka_sim_server import FrankaSimServer
host, comm, lifetime = sys.argv[1], sys.argv[2] == "1", float(sys.argv[3])
server = FrankaSimServer(host=host, enable_gripper=False, enforce_comm_constraints=comm)
def _quit(*_):
    raise KeyboardInterrupt
signal.signal(signal.SIGTERM, _quit)
timer = threading.Timer(lifetime, lambda: os.kill(os.getpid(), signal.SIGTERM))
timer.daemon = True
timer.start()
try:
    server.start()
except KeyboardInterrupt:
    pass
finally:
    server.stop()
"""


def venv_python(venv: Path) -> Path:
    return Path(venv) / "bin" / "python"


def ensure_venv(venv, python: str | None = None, quiet: bool = True) -> Path:
    """A virtual environment at ``venv`` with franka-sim installed (made once; a
    stamp file marks it complete). Returns its python."""
    venv = Path(venv)
    py = venv_python(venv)
    stamp = venv / f".franka-sim-{VERSION}"
    if stamp.is_file() and py.is_file():
        return py
    base = python or sys.executable
    subprocess.run([base, "-m", "venv", "--clear", str(venv)], check=True)
    cmd = [str(py), "-m", "pip", "install", "--disable-pip-version-check",
           f"franka-sim=={VERSION}"]  # fmt: skip
    if quiet:
        cmd.insert(4, "--quiet")
    subprocess.run(cmd, check=True)
    stamp.write_text(VERSION + "\n")
    return py


def write_fr3_mjcf(python, out, environment=None) -> Path:
    """The FR3 as MuJoCo reads manipctl's FR3 URDF (meshes dropped, the rotor
    inertias of ``FR3_ARMATURE`` added), written to ``out`` with the MuJoCo of the
    environment whose interpreter is ``python`` (franka-sim's). ``environment``: a
    contact plant's (``ContactRobot.as_dict()["environment"]``), put into the scene as
    ``MujocoPlant`` puts it (:mod:`manipctl.simulate.contact_scene`: a table the arm
    touches on franka-sim, with the same stiffness and damping)."""
    import json
    from importlib import resources

    from ..robots.urdf import FR3_ARMATURE

    urdf = Path(str(resources.files("manipctl.robots") / "data" / "fr3.urdf"))
    out = Path(out)
    cmd = [str(python), "-c", _MJCF_SCRIPT, str(urdf), str(out), ",".join(map(str, FR3_ARMATURE))]
    if environment is not None:
        scene = Path(str(resources.files("manipctl.simulate") / "contact_scene.py"))
        cmd += [str(scene), json.dumps(environment)]
    subprocess.run(cmd, check=True)
    return out


def _listening(host: str, timeout: float = 0.2) -> bool:
    try:
        with socket.create_connection((host, PORT), timeout=timeout):
            return True
    except OSError:
        return False


def server_cpus() -> set | None:
    """The CPUs franka-sim runs on: all this process may use but the last, the one a
    run's loop takes (:mod:`manipctl.hardware.quiet`), as a real arm's controller
    is another machine; None (anywhere) with a single CPU or no affinity."""
    try:
        cpus = os.sched_getaffinity(0)
    except (AttributeError, OSError):
        return None
    return cpus - {max(cpus)} if len(cpus) > 1 else None


def start_server(python, mjcf, host: str = "127.0.0.1", comm_check: bool = True,
                 lifetime: float = 300.0, log=None, timeout: float = 60.0, cpus="auto",
                 anywhere: bool = False) -> subprocess.Popen:
    """Start franka-sim on ``host`` (a loopback address), port 1337, with the model
    ``mjcf``; ``comm_check``: it enforces the communication constraints (a stalled
    client's motion aborts with ``communication_constraints_violation``). Returns
    once it accepts connections; the process stops itself after ``lifetime`` s.
    ``cpus``: the CPUs it may run on ("auto": :func:`server_cpus`; None: any). On a
    2-core machine, franka-sim free to run on the loop's CPU cost the loop a median
    13-21 us of compute a cycle against 9-10 us with it on the other CPU, and
    984-997 Hz against 994-1000 Hz (three runs each, twice). ``anywhere``: ``host``
    may be an address beyond loopback (``hw sim --host``, which warns)."""
    if not anywhere and not host.startswith("127."):
        raise InputError(f"host: franka-sim is started on loopback only (127.x.x.x), got {host!r}")
    if _listening(host):
        raise InputError(f"host: something already listens on {host}:{PORT}")
    env = dict(os.environ, FR3_MJCF=str(mjcf), MUJOCO_GL="disable", PYTHONUNBUFFERED="1")
    cpus = server_cpus() if cpus == "auto" else cpus
    out = open(log, "w") if log else subprocess.DEVNULL  # noqa: SIM115 - closed below
    try:
        proc = subprocess.Popen([str(python), "-c", _SERVER_SCRIPT, host, "1" if comm_check else "0",
                                 str(lifetime), ",".join(str(c) for c in sorted(cpus or ()))], env=env,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
    finally:
        if log:
            out.close()  # the child has its own copy
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"franka-sim exited with code {proc.returncode} (log: {log})")
        if _listening(host):
            time.sleep(0.5)  # its physics settles before the first connection
            return proc
        time.sleep(0.1)
    stop_server(proc)
    raise RuntimeError(f"franka-sim did not listen on {host}:{PORT} within {timeout:g} s")


def stop_server(proc: subprocess.Popen, grace: float = 10.0) -> int:
    """Stop a server by its PID (SIGTERM, then SIGKILL after ``grace`` s)."""
    if proc.poll() is None:
        try:
            os.kill(proc.pid, signal.SIGTERM)
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(grace)
        except ProcessLookupError:
            pass
    return proc.returncode
