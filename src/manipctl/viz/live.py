"""The live view of ``hw run --view``: the arm and its joints' plot as the loop runs.

One viser pose update costs about 1.6 ms of Python, more than a 1 kHz period, so the
viewer lives in another process (:func:`start_viewer`, ``python -m
manipctl.viz.live``). The loop feeds it through :class:`LiveSender`, the loop's
``hook``: every ``every``-th period one UDP datagram on loopback (t, q, dq as
float64), sent without blocking from a preallocated buffer. The sender swallows its
own errors (a full socket buffer, a viewer that is gone): an exception in the hook
is a fault that would ramp the torque down.

The viewer applies the newest state at most :data:`RATE_HZ` times a second and the
plot of q over the last :data:`WINDOW_S` s 5 times a second, and only while a page
is open; its page shows how many updates it applies a second. It sleeps in the
socket between datagrams, at normal priority: ``hw run`` starts it on the CPUs the
loop leaves to others. At a lower priority (nice 10) a browser on the same CPU
starved it (0 updates a second, measured).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque

import numpy as np

from ..errors import InputError

#: the most pose updates a second the viewer applies
RATE_HZ = 60.0
#: seconds of q the live plot shows
WINDOW_S = 10.0


class LiveSender:
    """The loop's hook ``(k, t, q, dq)``: every ``every``-th period, t, q and dq
    (float64, ``1 + 2n`` of them) in one datagram to ``addr`` on loopback. Never
    raises; ``sent`` and ``dropped`` count the datagrams."""

    def __init__(self, addr: tuple[str, int], n: int, every: int = 20):
        self.addr, self.n, self.every = addr, int(n), max(1, int(every))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.buf = np.zeros(1 + 2 * self.n)
        self.sent = self.dropped = 0

    def __call__(self, k, t, q, dq) -> None:
        if k % self.every:
            return
        try:
            b = self.buf
            b[0] = t
            b[1 : 1 + self.n] = q
            b[1 + self.n :] = dq
            self.sock.sendto(b, self.addr)
            self.sent += 1
        except Exception:  # noqa: BLE001 - the view is never the loop's fault
            self.dropped += 1

    def close(self) -> None:
        self.sock.close()


class LiveProcess:
    """A viewer process started by :func:`start_viewer`: ``url`` its page, ``udp`` the
    address the loop sends to; :meth:`stop` stops it by its PID."""

    def __init__(self, proc: subprocess.Popen, url: str, udp: tuple[str, int], log=None):
        self.proc, self.url, self.udp, self.log = proc, url, udp, log

    def failure(self) -> str | None:
        """Why the viewer ended before it was stopped (its last line of stderr), or None."""
        if self.proc.poll() is None or self.log is None:
            return None
        self.log.seek(0)
        lines = self.log.read().decode(errors="replace").strip().splitlines()
        return lines[-1] if lines else f"exit code {self.proc.returncode}"

    def stop(self, grace: float = 10.0) -> int | None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(grace)
        return self.proc.returncode


def start_viewer(plant: dict, name: str, port: int = 8090, lifetime: float = 3600.0,
                 cpus: set | None = None, timeout: float = 60.0) -> LiveProcess:
    """Start the live viewer of a run of ``plant`` (a run's ``info.plant``) on
    127.0.0.1:``port`` (the next free one when it is taken), on ``cpus`` (None: any);
    returns once it listens."""
    cmd = [sys.executable, "-m", "manipctl.viz.live", "--plant", json.dumps(plant), "--name", name,
           "--port", str(port), "--lifetime", str(lifetime)]  # fmt: skip
    if cpus:
        cmd += ["--cpus", ",".join(map(str, sorted(cpus)))]
    import tempfile

    log = tempfile.TemporaryFile()  # the viewer's stderr, read only when it failed
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True)
    line = [""]
    reader = threading.Thread(target=lambda: line.__setitem__(0, proc.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    parts = line[0].split()
    if len(parts) < 4 or parts[0] != "live":
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        why = LiveProcess(proc, "", ("", 0), log).failure()
        raise InputError(f"--view: the viewer did not start: {why or 'no output'}")
    host, udp = parts[3].rsplit(":", 1)
    return LiveProcess(proc, parts[1], (host, int(udp)), log)


def serve(plant: dict, name: str, port: int, lifetime: float, stop: threading.Event) -> None:
    """The viewer process's work (module docstring), until ``stop`` is set, ``lifetime``
    s have passed or the process that started it is gone."""
    from .scene import drawing_of
    from .viewer import _COLORS, _viser

    viser = _viser()
    drawing = drawing_of(plant, name)
    n = drawing.n_joints
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    server.initial_camera.position = (1.3, -1.3, 1.0)
    server.initial_camera.look_at = (0.0, 0.0, 0.35)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    q0 = np.zeros(n)
    handles = []
    for (shape, v, f, color), pose in zip(drawing.shapes, drawing.poses(q0), strict=True):
        # no shadows: a shadow map is a second render pass of every update, in the browser
        handles.append(server.scene.add_mesh_simple(f"/arm/{shape}", v, f, color=color, position=pose[:3],
                                                    wxyz=pose[3:], cast_shadow=False,
                                                    receive_shadow=False))  # fmt: skip
    server.scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1)
    tip_h = server.scene.add_icosphere("/tip", radius=0.012, color=(30, 120, 230))
    gui = server.gui
    gui.add_markdown(f"**{name}** live: {drawing.robot}")
    rate = gui.add_markdown("waiting for the loop")
    empty = (np.zeros(2), *[np.full(2, np.nan) for _ in range(n)])
    series = ({"label": "t (s)"}, *[{"label": f"q{i + 1}", "stroke": _COLORS[i % len(_COLORS)], "width": 1.2}
                                    for i in range(n)])  # fmt: skip
    plot = gui.add_uplot(empty, series, title="joint positions (rad)", aspect=1.6,
                         scales={"x": {"time": False}, "y": {"range": [-3.2, 3.2]}})  # fmt: skip
    print(f"live http://127.0.0.1:{server.get_port()} udp 127.0.0.1:{sock.getsockname()[1]}", flush=True)
    history: deque = deque(maxlen=int(WINDOW_S * RATE_HZ))
    newest, applied, last_apply, last_plot, last_rate = None, 0, 0.0, 0.0, time.monotonic()
    end = time.monotonic() + lifetime
    parent = os.getppid()
    sock.settimeout(0.05)  # woken by the loop's datagrams (50 a second), not by polling
    while not stop.is_set() and time.monotonic() < end and os.getppid() == parent:  # not beyond its run
        try:
            data = sock.recv(65536)
            sock.setblocking(False)
            while True:  # drain: only the newest state is drawn
                if len(data) == 8 * (1 + 2 * n):
                    newest = np.frombuffer(data, dtype=np.float64)
                data = sock.recv(65536)
        except (BlockingIOError, TimeoutError):
            pass
        finally:
            sock.settimeout(0.05)
        now = time.monotonic()
        if newest is not None and now - last_apply >= 1.0 / RATE_HZ:
            t, q = float(newest[0]), newest[1 : 1 + n]
            history.append(np.concatenate([[t], q]))
            if server.get_clients():  # nobody watching: nothing to draw
                poses = drawing.poses(q)
                with server.atomic():
                    for h, pose in zip(handles, poses, strict=True):
                        h.position = pose[:3]
                        h.wxyz = pose[3:]
                    tip_h.position = drawing.tip(q)
                applied += 1
            newest, last_apply = None, now
        if now - last_plot >= 0.2 and len(history) > 1 and server.get_clients():
            h = np.array(history)
            plot.data = (h[:, 0], *[h[:, 1 + i] for i in range(n)])
            plot.scales = {"x": {"time": False, "range": [float(h[-1, 0]) - WINDOW_S, float(h[-1, 0])]},
                           "y": {"range": [-3.2, 3.2]}}  # fmt: skip
            last_plot = now
        if now - last_rate >= 1.0:
            rate.content = f"{applied / (now - last_rate):.0f} updates/s"
            applied, last_rate = 0, now
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m manipctl.viz.live", description=__doc__.splitlines()[0])
    p.add_argument("--plant", required=True, help="the run's info.plant, as JSON")
    p.add_argument("--name", default="run")
    p.add_argument("--port", type=int, default=8090)
    p.add_argument("--lifetime", type=float, default=3600.0)
    p.add_argument("--cpus", default="")
    args = p.parse_args(argv)
    if args.cpus:
        with contextlib.suppress(OSError, AttributeError):
            os.sched_setaffinity(0, {int(c) for c in args.cpus.split(",")})
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        serve(json.loads(args.plant), args.name, args.port, args.lifetime, stop)
    except InputError as exc:
        print(f"manipctl: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
