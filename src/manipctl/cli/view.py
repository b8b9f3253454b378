"""manipctl view: saved runs in the browser (the arm in 3-D, a time slider, linked plots)."""

from __future__ import annotations

import argparse
import signal
import threading

from ..errors import InputError
from .common import EXIT_OK, command, console, warn

#: hosts that stay on this machine
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def add(sub) -> None:
    v = command(
        sub,
        "view",
        run,
        help="open saved runs in the browser: the arm in 3-D, a time slider and linked plots",
        description="Serve RUN_DIR (written by `manipctl run`, `reproduce` or `hw run`) on "
        "http://HOST:PORT and keep serving until Ctrl-C: the arm in 3-D (a URDF arm with its "
        "meshes, rebuilt from metrics.json's info.plant by its example name; the chapter's planar "
        "arm and arms without meshes as cylinders), the tip's path beside the desired one, the "
        "task-space target, a pose law's tool and target frames, the visual scenarios' camera and "
        "image plane; a time slider with play, pause and speed (the focused slider takes the arrow "
        "keys, Home and End); and the error, torque, V and parameter-error plots, each with a cursor "
        "at the slider's time. Further runs are ghosts: the same robot drawn translucent on the same "
        "time axis (runs of different robots are refused). The page makes no request beyond HOST. "
        "With --save, write one self-contained HTML file that plays offline instead of serving. "
        "Needs the view extra (pip install 'manipctl[view]').",
    )
    v.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="saved runs' folders; the first is drawn solid")
    v.add_argument("--host", default="127.0.0.1",
                   help="the address to serve on (default 127.0.0.1: this machine only)")  # fmt: skip
    v.add_argument("--port", type=_port, default=8080,
                   help="the port (default 8080; when it is taken, the next free one, and it says so)")  # fmt: skip
    v.add_argument("--save", metavar="FILE.html", help="write one self-contained HTML file that plays offline")
    # stop by itself after S seconds (the tests' bound; a user stops it with Ctrl-C)
    v.add_argument("--lifetime", type=float, default=None, metavar="S", help=argparse.SUPPRESS)


def _port(text: str, flag: str = "--port") -> int:
    try:
        p = int(text)
    except ValueError:
        p = -1
    if not 1 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"{flag}: expected a port number 1-65535, got {text!r}")
    return p


def run(args) -> int:
    from ..simulate.results import SimResult
    from ..viz.scene import scene_of
    from ..viz.viewer import Viewer, save_html

    scenes = [scene_of(SimResult.load(d)) for d in args.run_dirs]  # Viewer and save_html check the ghosts
    if args.save:
        if not args.save.endswith((".html", ".htm")):
            raise InputError(f"--save: expected a FILE.html, got {args.save!r}")
        path = save_html(scenes, args.save)
        console.print(f"{scenes[0].name}: wrote {path} ({path.stat().st_size / 1e6:.1f} MB, plays offline)")
        return EXIT_OK
    if args.host not in LOOPBACK:
        warn(f"--host {args.host}: the viewer listens beyond this machine; anyone who reaches it sees the runs")
    viewer = Viewer(scenes, host=args.host, port=args.port)
    if viewer.port != args.port:
        warn(f"--port {args.port} is in use: serving on {viewer.port}")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):  # SIGINT too: a background start inherits it ignored
        signal.signal(sig, lambda *_: stop.set())
    if args.lifetime is not None:
        timer = threading.Timer(args.lifetime, stop.set)
        timer.daemon = True
        timer.start()
    print(f"manipctl view: {viewer.url} ({len(scenes)} run{'s' if len(scenes) > 1 else ''}; Ctrl-C to stop)",
          flush=True)  # fmt: skip
    try:
        viewer.serve(stop)
    except KeyboardInterrupt:
        viewer.close()
    return EXIT_OK


def view(*runs, host: str = "127.0.0.1", port: int = 8080, block: bool = True):
    """Open runs in the browser: ``runs`` are SimResults or saved runs' folders, the
    first drawn solid, the others as its ghosts (the same robot). Serves on
    ``host:port`` (the next free port when it is taken; ``viewer.url`` says where).
    With ``block`` it serves until Ctrl-C; otherwise it returns the live
    :class:`manipctl.viz.viewer.Viewer` (``viewer.close()`` stops it)."""
    from ..simulate.results import SimResult
    from ..viz.scene import scene_of
    from ..viz.viewer import Viewer

    if not runs:
        raise InputError("view: expected at least one run (a SimResult or a saved run's folder)")
    scenes = [scene_of(r if isinstance(r, SimResult) else SimResult.load(r)) for r in runs]
    viewer = Viewer(scenes, host=host, port=port)
    if block:
        print(f"manipctl view: {viewer.url} (Ctrl-C to stop)", flush=True)
        try:
            viewer.serve()
        except KeyboardInterrupt:
            viewer.close()
    return viewer
