"""``manipctl view`` in headless Chromium (Debian's chromium, driven by playwright), on
run folders written here (no simulation, no compilation): the page loads from
127.0.0.1 alone, names the robot's joint count, and the slider moves the arm and the
plots' cursors; the saved page plays offline; a ghost is drawn apart from its run.

The browser tests need /usr/bin/chromium: ``make test`` installs it where it is
missing (as root, as CI runs). Elsewhere they skip, with that reason printed (-rs)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

from manipctl.cli import main
from manipctl.errors import InputError
from manipctl.simulate.results import SimResult
from manipctl.viz import scene as vs

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
VIEWPORT = {"width": 960, "height": 640}
#: the panel's width on the right of the page (px), left out of the 3-D view's pixels
PANEL = 340

PANDA = {"robot": "urdf", "source": "/somewhere/else/panda.urdf", "tip": "panda_hand_tcp", "task": "position",
         "lock": ["panda_finger_joint1", "panda_finger_joint2"], "example": "panda", "n": 7, "m": 3}  # fmt: skip
PLANAR = {"m1": 5.0, "m2": 5.0, "l1": 0.2, "l2": 0.2, "lc1": 0.1, "lc2": 0.1, "d1": 1.0, "d2": 1.0, "g": 9.81}
CAMERA = {"f": 400.0, "u0": 320.0, "v0": 240.0, "t": [0.11, -0.15, 0.71],
          "R": [[-0.5736, 0.0, 0.8192], [0.0, 1.0, 0.0], [-0.8192, 0.0, -0.5736]]}  # fmt: skip


def _run(name, plant, space, q, x, pos_d, t, **extra):
    """A SimResult written as `run` writes one, from arrays made up here."""
    N, n = q.shape
    V = 1.0 + np.exp(-t)
    return SimResult(t=t, q=q, dq=np.gradient(q, t, axis=0), u=np.sin(t)[:, None] * np.arange(1, n + 1),
                     x=x, dx=np.gradient(x, t, axis=0), pos_d=pos_d, vel_d=np.zeros_like(pos_d),
                     acc_d=np.zeros_like(pos_d), space=space, V=V, name=name,
                     info={"plant": plant, "scenario": name},
                     metrics={"error_unit": "px" if "camera" in plant else "m"},
                     **extra)  # fmt: skip


def panda_run(name="panda-run", swing=1.0):
    t = np.linspace(0.0, 4.0, 801)
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    q = q0 + swing * np.outer(np.sin(np.pi * t / 8), [1.2, 0.5, 0.0, 0.6, 0.0, -0.4, 0.0])
    x = np.column_stack([0.3 + 0.1 * np.cos(t), 0.1 * np.sin(t), 0.5 + 0 * t])
    return _run(name, PANDA, "task", q, x, np.tile(x[-1], (t.size, 1)), t)


def planar_run():
    t = np.linspace(0.0, 3.0, 601)
    q = np.column_stack([1.5 * (1 - np.exp(-2 * t)), -1.2 * (1 - np.exp(-2 * t))])
    return _run("pd-gravity-made-up", PLANAR, "joint", q, np.zeros((t.size, 2)), np.tile(q[-1], (t.size, 1)), t)


def visual_run():
    t = np.linspace(0.0, 3.0, 601)
    q = np.column_stack([0.5 + 0.6 * np.sin(t), 1.0 - 0.3 * t])
    uv = np.column_stack([320 + 80 * np.cos(t), 240 + 60 * np.sin(t)])
    return _run("visual-made-up", {**PLANAR, "robot": "planar arm + camera", "camera": CAMERA}, "task", q, uv,
                np.column_stack([320 + 80 * np.cos(t + 0.3), 240 + 60 * np.sin(t + 0.3)]), t,
                extra={"depth": 0.7 + 0 * t, "depth_estimate": 0.6 + 0 * t})  # fmt: skip


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    out = {"panda": panda_run(), "planar": planar_run(), "visual": visual_run(),
           "panda-ghost": panda_run("panda-ghost", swing=-0.6)}  # fmt: skip
    return {k: r.save(d / r.name) for k, r in out.items()}


# -- without a browser ---------------------------------------------------------------
def test_the_scene_rebuilds_each_robot_from_its_run(runs):
    panda = vs.scene_of(SimResult.load(runs["panda"]))  # by its example, not the absolute source
    assert panda.n_joints == 7 and "7 joints" in panda.robot
    assert len(panda.bodies) > 8 and all(b.faces.max() < len(b.vertices) for b in panda.bodies)
    assert panda.t.size <= vs.FRAMES_MAX and panda.t[-1] == 4.0
    # the body poses are Pinocchio's: unit quaternions, and the arm moves
    quat = np.concatenate([b.poses[:, 3:] for b in panda.bodies])
    assert np.allclose(np.linalg.norm(quat, axis=1), 1.0)
    assert np.ptp(panda.bodies[-1].poses[:, :3], axis=0).max() > 0.05
    planar = vs.scene_of(SimResult.load(runs["planar"]))
    assert planar.n_joints == 2 and planar.camera is None
    q = SimResult.load(runs["planar"]).q[planar.index[-1]]  # the tip at the last frame is the arm's FK
    tip = 0.2 * np.array([np.cos(q[0]) + np.cos(q.sum()), np.sin(q[0]) + np.sin(q.sum()), 0.0])
    assert np.allclose(planar.tip[-1], tip)
    visual = vs.scene_of(SimResult.load(runs["visual"]))
    cam = visual.camera
    R = np.asarray(CAMERA["R"])
    # the image plane's points lie in front of the camera, on the optical axis's plane at 0.12 m
    depth = (cam["path"] - cam["position"]) @ R[2]
    assert np.allclose(depth, 0.12, atol=1e-3)
    titles = [s.title for s in panda.series]
    assert titles[:3] == ["task error", "torques", "Lyapunov function V"]


def test_bad_runs_get_one_line(runs, tmp_path, capsys):
    assert main(["view", str(tmp_path)]) == 2  # not a run
    assert "not a saved run" in capsys.readouterr().err
    r = SimResult.load(runs["panda"])
    r.info["plant"] = {**PANDA, "example": "no-such-arm", "source": "/nowhere/arm.urdf"}
    r.save(tmp_path / "lost")
    assert main(["view", str(tmp_path / "lost")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot" in err and "no-such-arm" in err
    assert main(["view", str(runs["panda"]), str(runs["planar"])]) == 2  # ghosts of another robot
    err = capsys.readouterr().err
    assert "same robot" in err and "planar arm (2 joints)" in err
    with pytest.raises(SystemExit) as exit_:
        main(["view", str(runs["panda"]), "--port", "0"])
    assert exit_.value.code == 2 and "expected a port number" in capsys.readouterr().err
    assert main(["view", str(runs["planar"]), "--save", str(tmp_path / "page.txt")]) == 2
    assert main(["hw", "sim", "--scene", str(tmp_path / "none.xml")]) == 2  # before anything starts
    assert "--scene: no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["hw", "run", "fr3-pd-gravity", "--backend", "mujoco", "--view", "--view-port", "70000"])
    assert exit_.value.code == 2 and "--view-port: expected a port number" in capsys.readouterr().err
    with pytest.raises(InputError, match="at least one run"):
        import manipctl as mc

        mc.view()


# -- in the browser ------------------------------------------------------------------
def _browser():
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"no {CHROMIUM}: `make test` installs Debian's chromium as root (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    return sync_playwright()


class Served:
    """``manipctl view`` in a process of its own, stopped by its PID."""

    def __init__(self, *dirs, port):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "manipctl.cli", "view", *map(str, dirs), "--port", str(port), "--lifetime", "120"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        line = self.proc.stdout.readline()
        if not line.startswith("manipctl view: http://127.0.0.1:"):
            self.stop()
            raise AssertionError(f"no URL from manipctl view: {line!r} {self.proc.stderr.read()}")
        self.url = line.split()[2]

    def stop(self):
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=20)
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def _pixels(page, locator, path, settle: float = 30.0) -> np.ndarray:
    """A screenshot of ``locator`` once the page has drawn it the same over a whole
    second (SwiftShader draws slowly, and viser fades new objects in: on a loaded
    machine two quick shots of a half-faded scene looked alike); at most ``settle`` s."""
    import matplotlib.image as mpimg

    box = locator.bounding_box()
    page.screenshot(path=str(path), clip=box)
    last = mpimg.imread(str(path))[..., :3]
    deadline = time.monotonic() + settle
    while True:
        page.wait_for_timeout(1000)
        page.screenshot(path=str(path), clip=box)
        img = mpimg.imread(str(path))[..., :3]
        if _changed(img, last) < 1e-3 or time.monotonic() > deadline:
            return img
        last = img


def _changed(a, b) -> float:
    """The fraction of pixels that differ between two screenshots."""
    return float(np.mean(np.abs(a - b).max(axis=-1) > 0.05))


def _open(browser, url, requests):
    page = browser.new_page(viewport=VIEWPORT)  # SwiftShader draws a smaller page faster
    page.on("request", lambda r: requests.append(r.url))
    page.goto(url)
    page.get_by_text("Connected").wait_for(timeout=90000)  # SwiftShader, beside a busy test worker
    return page


def _local(requests):
    """Every request stays on this machine: 127.0.0.1, or the page's own blob:/data:/file: URLs."""
    return [u for u in requests
            if urlparse(u).scheme not in ("blob", "data", "file") and urlparse(u).hostname != "127.0.0.1"]


def _to_the_end(page):
    slider = page.get_by_role("slider").first
    slider.focus()
    slider.press("End")
    return slider


def _orange(img) -> int:
    """The ghost's translucent orange (its orange at 0.35 over the light scene, about
    (0.97, 0.81, 0.70)), counted in the 3-D view left of the panel and below the
    renderer's notice: red over green over a pale blue. The solid red of the target and
    the notice's orange bar have almost no blue and do not count."""
    r = img[160:, : img.shape[1] - PANEL]
    return int(np.sum((r[..., 0] - r[..., 2] > 0.15) & (r[..., 1] - r[..., 2] > 0.04) & (r[..., 2] > 0.45)))


@pytest.mark.parametrize("which, joints", [("panda", 7), ("planar", 2), ("visual", 2)])
def test_the_page_shows_the_run_and_the_slider_moves_arm_and_cursors(runs, which, joints, tmp_path):
    port = {"panda": 8431, "planar": 8441, "visual": 8451}[which]
    requests = []
    with _browser() as pw, Served(runs[which], port=port) as served:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = _open(browser, served.url, requests)
        page.get_by_text(f"({joints} joints)").first.wait_for(timeout=60000)  # the panel names the robot
        scene = page.locator("canvas").first
        plots = page.locator(".uplot canvas")
        plots.nth(2).wait_for(timeout=60000)  # error, torques, V
        a3 = _pixels(page, scene, tmp_path / f"{which}-start.png")
        ap = _pixels(page, plots.first, tmp_path / f"{which}-plot0.png")
        slider = _to_the_end(page)
        at, end = (float(slider.get_attribute(a)) for a in ("aria-valuenow", "aria-valuemax"))
        assert at == pytest.approx(end)
        b3 = _pixels(page, scene, tmp_path / f"{which}-end.png")
        bp = _pixels(page, plots.first, tmp_path / f"{which}-plot1.png")
        page.screenshot(path=str(tmp_path / f"{which}-page.png"))
        page.close()  # one page drawing at a time
        if which == "panda":  # and a ghost beside it, at the end, where the two runs differ most
            with Served(runs["panda"], runs["panda-ghost"], port=port + 5) as both:
                ghost_page = _open(browser, both.url, requests)
                ghost_page.get_by_text("ghost: panda-ghost").wait_for(timeout=60000)
                _to_the_end(ghost_page)
                ghost = _pixels(ghost_page, ghost_page.locator("canvas").first, tmp_path / "ghost.png")
                ghost_page.screenshot(path=str(tmp_path / "ghost-page.png"))
        browser.close()
    assert _changed(a3, b3) > 0.002, "the 3-D view did not change"
    # the cursor moved from the left edge to the right: the plot's columns that changed lie at both ends
    cols = np.flatnonzero(np.abs(ap - bp).max(axis=(0, 2)) > 0.05)
    assert cols.size and cols.min() < 0.3 * ap.shape[1] and cols.max() > 0.7 * ap.shape[1]
    assert _local(requests) == [] and requests
    if which == "panda":
        assert _orange(ghost) > 1000 + 20 * _orange(b3)
        assert _changed(b3, ghost) > 0.01


def test_the_saved_page_plays_offline_and_scrubs(runs, tmp_path):
    panda_file, page_file = tmp_path / "panda.html", tmp_path / "planar.html"
    assert main(["view", str(runs["panda"]), "--save", str(panda_file)]) == 0
    assert 0.8e6 < panda_file.stat().st_size < 20e6  # viser's client (0.8 MB) and the Panda's meshes
    assert main(["view", str(runs["planar"]), "--save", str(page_file)]) == 0  # lighter to play here
    requests, loaded = [], []
    with _browser() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on("request", lambda r: requests.append(r.url))
        page.on("console", lambda m: loaded.append(m.text))
        page.goto(page_file.as_uri())
        deadline = time.monotonic() + 30
        while not any("Embedded data loaded" in m for m in loaded) and time.monotonic() < deadline:
            page.wait_for_timeout(200)
        assert any("Embedded data loaded" in m for m in loaded)
        page.wait_for_timeout(1500)
        clock = page.locator(".mantine-Slider-root input")  # the timeline slider's own value (s)
        for _ in range(3):  # pause (the space bar toggles it): the clock stands still
            page.keyboard.press("Space")
            before = clock.input_value()
            page.wait_for_timeout(400)
            if clock.input_value() == before:
                break
        else:
            raise AssertionError("the saved page did not pause")
        box = page.locator(".mantine-Slider-root").first.bounding_box()
        scene = page.locator("canvas").first
        shots, times = [], []
        for frac in (0.02, 0.98):  # drag the timeline to its start, then to its end
            x, y = box["x"] + frac * box["width"], box["y"] + box["height"] / 2
            page.mouse.move(x, y)
            page.mouse.down()
            page.mouse.move(x + 1, y)
            page.mouse.up()
            page.wait_for_timeout(300)
            times.append(float(clock.input_value()))
            shots.append(_pixels(page, scene, tmp_path / f"saved-{frac}.png"))
        browser.close()
    assert times[0] < 0.15 and times[1] > 2.85  # the run is 3 s long
    assert _changed(*shots) > 0.002
    assert _local(requests) == []


def test_without_the_browser_the_reason_is_printed(monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM", "/nowhere/chromium")
    with pytest.raises(pytest.skip.Exception, match="make test. installs Debian's chromium"):
        _browser()


def test_chromium_is_here_when_make_test_ran_as_root():
    if os.geteuid() != 0 or not os.environ.get("CI"):
        pytest.skip("only CI, as root, must have it (make test installs it there)")
    assert shutil.which("chromium") or Path(CHROMIUM).is_file()


# -- rehearsal: hw sim, and the live view of hw run -----------------------------------
ROOT = Path(__file__).resolve().parents[1]


def _sim_env():
    return dict(os.environ, MANIPCTL_FRANKA_SIM_VENV=str(ROOT / "build" / "franka-sim-venv"))


def _plain_scheduling():
    """This process back to SCHED_OTHER: libfranka, connected in-process by an earlier
    test, leaves the calling thread at SCHED_FIFO 99, and every process started from
    it would inherit that (a software-rendered browser at FIFO 99 hung the machine)."""
    if os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.realtime
def test_hw_sim_serves_a_run_and_ctrl_c_leaves_nothing_running(tmp_path):
    import socket

    from manipctl.hardware import franka_sim as fs

    _plain_scheduling()
    fs.ensure_venv(ROOT / "build" / "franka-sim-venv")  # the tests' own, installed once
    host = "127.0.0.13"
    sim = subprocess.Popen([sys.executable, "-m", "manipctl.cli", "hw", "sim", "--host", host, "--lifetime", "120"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_sim_env())  # fmt: skip
    try:
        line = sim.stdout.readline()
        assert f"on {host}:1337" in line and f"--host {host}" in line, line + sim.stderr.read()
        server = int(line.split("(pid ")[1].split(")")[0])
        assert main(["hw", "run", "fr3-pd-gravity", "--backend", "franka", "--host", host, "--duration", "2",
                     "--out", str(tmp_path)]) == 0  # fmt: skip
        res = SimResult.load(tmp_path / "fr3-pd-gravity@hw-franka")
        assert res.status == "ok" and res.t[-1] >= 1.99
    finally:
        if sim.poll() is None:
            os.kill(sim.pid, signal.SIGINT)  # Ctrl-C
        try:
            sim.wait(timeout=30)
        except subprocess.TimeoutExpired:  # it ignored Ctrl-C: nothing may outlive the test
            sim.kill()
            sim.wait(timeout=30)
            if "server" in locals() and not _gone(server):
                os.kill(server, signal.SIGKILL)
            raise
    assert sim.returncode == 0 and "franka-sim stopped" in sim.stdout.read()
    deadline = time.monotonic() + 10
    while not _gone(server) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _gone(server), "franka-sim outlived hw sim"
    with pytest.raises(OSError):
        socket.create_connection((host, 1337), timeout=0.5).close()


@pytest.mark.realtime
def test_the_live_view_of_hw_run_gets_30_updates_a_second(tmp_path):
    from manipctl.hardware import franka_sim as fs

    _plain_scheduling()
    stamps = []
    run = subprocess.Popen([sys.executable, "-m", "manipctl.cli", "hw", "run", "fr3-pd-gravity", "--backend", "mujoco",
                            "--duration", "12", "--view", "--view-port", "8491", "--out", str(tmp_path)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        url = None
        for line in run.stdout:
            if line.startswith("live view: "):
                url = line.split()[2]
                break
        assert url, run.stderr.read()
        # the browser where a lab puts it: off the CPU the loop spins on (a software-rendered
        # page beside the loop's SCHED_FIFO thread ended runs in the communication reflex)
        mine = os.sched_getaffinity(0)
        os.sched_setaffinity(0, fs.server_cpus() or mine)
        try:
            pw_cm = _browser()
            pw = pw_cm.__enter__()
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        finally:
            os.sched_setaffinity(0, mine)  # the browser and its driver keep theirs
        try:
            page = browser.new_page(viewport={"width": 800, "height": 600})
            page.on("websocket", lambda ws: ws.on("framereceived", lambda _: stamps.append(time.monotonic())))
            page.goto(url)
            page.get_by_text("live: fr3 (7 joints)").wait_for(timeout=60000)
            page.wait_for_timeout(1000)
            start = time.monotonic()
            page.wait_for_timeout(3000)  # a window well inside the 12 s run
            window = (start, time.monotonic())
            page.screenshot(path=str(tmp_path / "live.png"))
            browser.close()
        finally:
            pw_cm.__exit__(None, None, None)
        out, err = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            os.kill(run.pid, signal.SIGTERM)
            run.wait(timeout=30)
    assert run.returncode == 0, err
    rate = sum(window[0] <= s <= window[1] for s in stamps) / (window[1] - window[0])
    assert rate >= 30, f"{rate:.0f} updates/s"
    res = SimResult.load(tmp_path / "fr3-pd-gravity@hw-mujoco")
    view = res.info["view"]
    assert view["dropped"] == 0 and view["sent"] >= 0.9 * res.t.size / view["every"]


def test_the_live_sender_never_raises_and_a_step_api_loop_feeds_the_viewer():
    import socket

    from manipctl.viz.live import LiveSender, start_viewer

    # nobody listening, then a closed socket: counted, never raised (a raise would be a fault)
    spare = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    spare.bind(("127.0.0.1", 0))
    gone = spare.getsockname()
    spare.close()
    send = LiveSender(gone, 2, every=3)
    for k in range(9):
        send(k, k * 1e-3, np.zeros(2), np.zeros(2))
    assert send.sent + send.dropped == 3  # every third period
    send.sock.close()
    send(0, 0.0, np.zeros(2), np.zeros(2))
    assert send.dropped >= 1
    # a step-API loop of your own, fed to the viewer process
    import manipctl as mc

    arm = mc.TwoLinkArm()
    live = start_viewer(arm.as_dict(), "my loop", port=8497, lifetime=60)
    try:
        feed = LiveSender(live.udp, arm.n, every=20)
        step = mc.StepController(mc.PDGravity(arm, Kp=10, Kv=5), mc.Reference.setpoint([1.0, 0.5]))
        q, dq = np.array([0.2, 0.1]), np.zeros(2)
        for k in range(400):
            u = step.step(k * 1e-3, q, dq)
            feed(k, k * 1e-3, q, dq)
        assert np.all(np.isfinite(u)) and feed.sent == 20 and feed.dropped == 0
        assert live.failure() is None  # still serving
    finally:
        live.stop()
    assert live.proc.poll() is not None
