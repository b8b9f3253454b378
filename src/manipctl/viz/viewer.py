"""``manipctl view``: saved runs in the browser, through viser (the ``view`` extra).

The page is viser's own client, served from this process on loopback: one request
for the page, then a websocket. It makes no other request (no CDN, no fonts, no
analytics). It shows the arm in 3-D (:mod:`manipctl.viz.scene` computes what), a
time slider with play, pause and speed (the focused slider also takes the arrow
keys, Home and End), and the linked plots, each with a cursor at the slider's time.
A second run is a ghost: the same robot drawn translucent on the same time axis.

:func:`save_html` writes one self-contained HTML file: viser's client with the
recorded scene embedded, which plays offline with viser's own timeline.
"""

from __future__ import annotations

import base64
import contextlib
import io
import threading
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.writers import write_atomic
from .scene import Scene

#: the ghost's colour and opacity
GHOST = ((235, 120, 40), 0.35)
#: the paths' lines: 2 pixels wide whatever the zoom
_LINE = {"thickness": 2.0, "thickness_units": "screen"}
#: the arm casts shadows (a second render pass: in a software-rendered browser it doubles each frame)
SHADOWS = False
#: playback speeds offered
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")


def _viser():
    try:
        import viser
    except ImportError:  # pragma: no cover - the view extra is installed by make test
        raise InputError("view: needs viser (pip install 'manipctl[view]')") from None
    return viser


def check_ghosts(scenes: list[Scene]) -> None:
    """Ghosts share the first run's robot: two runs of different robots are refused
    (their arms would not overlay), in one line naming both."""
    for s in scenes[1:]:
        if s.key != scenes[0].key:
            raise InputError(f"view: {s.name!r} ({s.robot}) cannot be a ghost of {scenes[0].name!r} "
                             f"({scenes[0].robot}): ghosts must be runs of the same robot")  # fmt: skip


class Viewer:
    """The scenes on a viser server at ``host:port`` (the next free port when that one is
    taken: ``port`` is the one it got). ``scenes[0]`` is drawn solid, the others as
    ghosts. ``show(k)`` moves everything to view frame ``k`` of the first scene."""

    def __init__(self, scenes: list[Scene], host: str = "127.0.0.1", port: int = 8080, gui: bool = True):
        if not scenes:
            raise InputError("view: expected at least one run")
        check_ghosts(scenes)
        viser = _viser()
        self.scenes = scenes
        self.requested_port = port
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: the caller says where it serves
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.port = self.server.get_port()
        self.host = host
        self._handles: list[list] = []  # per scene, per body
        self._frames: list[dict] = []
        self._plots: list = []
        self._tips: list = []
        self._playing = False
        self._speed = 1.0
        self._stop = threading.Event()
        self._build_scene()
        if gui:
            self._build_gui()
        self.show(0)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    # -- the 3-D scene -------------------------------------------------------------
    def _build_scene(self) -> None:
        sc = self.server.scene
        main = self.scenes[0]
        reach = max(float(np.linalg.norm(main.tip, axis=1).max()), 0.15)  # the arm fills the view
        self.server.initial_camera.position = (1.3 * reach + 0.1, -1.3 * reach - 0.1, 1.0 * reach + 0.1)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.3 * reach)
        sc.add_grid("/grid", width=3 * reach, height=3 * reach, cell_size=0.1 if reach > 0.5 else 0.05)
        for s, scene in enumerate(self.scenes):
            ghost = s > 0
            root = f"/run{s}"
            handles = []
            for b in scene.bodies:
                color, opacity = (GHOST[0], GHOST[1]) if ghost else (b.color, None)
                handles.append(sc.add_mesh_simple(f"{root}/{b.name}", b.vertices, b.faces, color=color,
                                                  opacity=opacity, flat_shading=False, cast_shadow=SHADOWS,
                                                  receive_shadow=SHADOWS))  # fmt: skip
            self._handles.append(handles)
            tip_color = (235, 120, 40) if ghost else (30, 120, 230)
            sc.add_spline_catmull_rom(f"{root}/tip_path", scene.tip, color=tip_color, **_LINE)
            self._tips.append(sc.add_icosphere(f"{root}/tip", radius=0.012, color=tip_color))
            frames = {}
            for name, poses in scene.frames.items():
                frames[name] = (sc.add_frame(f"{root}/{name.replace(' ', '_')}", axes_length=0.08,
                                             axes_radius=0.004), poses)  # fmt: skip
            self._frames.append(frames)
        if main.tip_desired is not None:
            sc.add_spline_catmull_rom("/desired_path", main.tip_desired, color=(220, 40, 40), **_LINE)
        if main.target is not None:
            sc.add_icosphere("/target", radius=0.016, color=(220, 40, 40), position=tuple(main.target))
        cam = main.camera
        if cam is not None:
            sc.add_camera_frustum("/camera", fov=cam["fov"], aspect=cam["aspect"], scale=0.12,
                                  position=tuple(cam["position"]), wxyz=tuple(cam["wxyz"]),
                                  color=(40, 40, 40), thickness=0.003)  # fmt: skip
            c = cam["corners"]
            sc.add_line_segments("/image_plane/border", np.stack([c[:-1], c[1:]], axis=1), colors=(40, 40, 40),
                                 thickness=0.002)  # fmt: skip
            sc.add_spline_catmull_rom("/image_plane/desired", cam["desired"], color=(220, 40, 40), **_LINE)
            sc.add_spline_catmull_rom("/image_plane/feature_path", cam["path"], color=(30, 120, 230), **_LINE)
            self._feature = sc.add_icosphere("/image_plane/feature", radius=0.004, color=(30, 120, 230))

    # -- the panel -----------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        main = self.scenes[0]
        lines = [f"**{main.name}**: {main.robot}"]
        lines += [f"ghost: {s.name} ({s.robot})" for s in self.scenes[1:]]
        self.info = gui.add_markdown("  \n".join(lines))
        t_end = float(main.t[-1])
        step = float(np.min(np.diff(main.t))) if main.t.size > 1 else 1.0
        self.slider = gui.add_slider("time (s)", min=0.0, max=max(t_end, step), step=step, initial_value=0.0,
                                     hint="drag, or focus it and use the arrow keys, Home and End")  # fmt: skip
        self.play = gui.add_checkbox("play", initial_value=False)
        self.speed = gui.add_dropdown("speed", SPEEDS, initial_value="1")
        self.slider.on_update(lambda _: self.show(main.frame_at(float(self.slider.value))))
        self.play.on_update(lambda _: self._toggle(bool(self.play.value)))
        self.speed.on_update(lambda _: setattr(self, "_speed", float(self.speed.value)))
        for ser in main.series:
            lo, hi = ser.limits()
            cursor = np.full(main.t.size, np.nan)
            data = (main.t, *[ser.data[:, i] for i in range(ser.data.shape[1])], cursor)
            series = ({"label": "t (s)"},
                      *[{"label": lab, "stroke": _COLORS[i % len(_COLORS)], "width": 1.2}
                        for i, lab in enumerate(ser.labels)],
                      {"label": "now", "stroke": "black", "width": 2, "spanGaps": False})  # fmt: skip
            scales = {"x": {"time": False, "range": [float(main.t[0]), float(main.t[-1])]},
                      "y": {"range": [lo, hi], **({"distr": 3} if ser.log else {})}}  # fmt: skip
            title = f"{ser.title} ({ser.unit})" if ser.unit else ser.title
            h = gui.add_uplot(data, series, title=title, scales=scales, aspect=1.6,
                              legend={"show": len(ser.labels) <= 8})  # fmt: skip
            self._plots.append((h, data, lo, hi))

    def _toggle(self, on: bool) -> None:
        self._playing = on

    # -- moving ----------------------------------------------------------------------
    def show(self, k: int) -> None:
        """Every drawn thing at view frame ``k`` of the first run (ghosts at the same time)."""
        main = self.scenes[0]
        k = int(np.clip(k, 0, main.t.size - 1))
        self.k = k
        time_s = float(main.t[k])
        with self.server.atomic():
            for s, scene in enumerate(self.scenes):
                j = k if s == 0 else scene.frame_at(time_s)
                for b, h in zip(scene.bodies, self._handles[s], strict=True):
                    h.position = b.poses[j, :3]
                    h.wxyz = b.poses[j, 3:]
                self._tips[s].position = scene.tip[j]
                for h, poses in self._frames[s].values():
                    h.position = poses[j, :3]
                    h.wxyz = poses[j, 3:]
            if main.camera is not None:
                self._feature.position = main.camera["path"][k]
            for h, data, lo, hi in self._plots:
                cursor = np.full(main.t.size, np.nan)
                nxt = min(k + 1, main.t.size - 1)
                cursor[k], cursor[nxt] = lo, hi
                if nxt == k:  # the last frame: the segment ends a sample early
                    cursor[k - 1 if k else k], cursor[k] = lo, hi
                h.data = (*data[:-1], cursor)

    def serve(self, stop: threading.Event | None = None) -> None:
        """Run until ``stop`` is set (or Ctrl-C): plays when "play" is ticked, at the
        chosen speed, from the slider's time; the slider follows."""
        stop = stop or self._stop
        main = self.scenes[0]
        last = time.perf_counter()
        try:
            while not stop.wait(1 / 30):
                now = time.perf_counter()
                if self._playing:
                    t_next = float(self.slider.value) + (now - last) * self._speed
                    if t_next >= float(main.t[-1]):
                        t_next = float(main.t[-1])
                        self.play.value = False
                        self._playing = False
                    self.slider.value = t_next  # its on_update moves the scene
                last = now
        finally:
            self.close()

    def close(self) -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()


_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#17becf")  # fmt: skip


def client_html() -> str:
    """viser's client page (one self-contained file inside its wheel)."""
    viser = _viser()
    page = Path(viser.__file__).parent / "client" / "build" / "index.html"
    if not page.is_file():  # pragma: no cover - a viser wheel always has it
        raise InputError(f"view: viser's client page is missing ({page}): reinstall viser")
    return page.read_text(encoding="utf-8")


def save_html(scenes: list[Scene], path, fps: float = 30.0) -> Path:
    """Write one self-contained HTML file that plays the runs offline (viser's client
    with the recording embedded; its timeline scrubs). Returns the path."""
    check_ghosts(scenes)
    viewer = Viewer(scenes, host="127.0.0.1", port=0, gui=False)
    try:
        serializer = viewer.server.get_scene_serializer()
        main = scenes[0]
        prev = float(main.t[0])
        k_last = -1
        t_end = float(main.t[-1])
        for time_s in np.arange(float(main.t[0]), t_end + 0.5 / fps, 1.0 / fps):
            k = main.frame_at(min(float(time_s), t_end))
            if k == k_last:
                continue
            serializer.insert_sleep(max(float(main.t[k]) - prev, 0.0))
            prev = float(main.t[k])
            viewer.show(k)
            k_last = k
        data = serializer.serialize()
    finally:
        viewer.close()
    page = client_html()
    embed = "<script>window.__VISER_EMBED_DATA__ = \"" + base64.b64encode(data).decode("ascii") + "\";</script>"
    head = page.find("<head>")
    if head < 0:  # pragma: no cover - viser's page has a head
        raise InputError("view: viser's client page has no <head>: cannot embed the recording")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(out, (page[: head + 6] + embed + page[head + 6 :]).encode("utf-8"))  # never half a page
