"""See the arm move: a run as a GIF (and an MP4 where ffmpeg is on PATH).

Three pictures, chosen by what the robot states it is (``robot.has``):

- a planar arm (``planar_links``: the chapter's arm, ``UrdfRobot.planar``): the
  links in the x-y plane, the desired tip path dashed, the tip's trace;
- an arm behind a camera (``depth``: ``VisualArm``): the arm beside the image
  plane, with the desired and the measured pixel paths;
- any other URDF arm: a 3-D skeleton of the joint origins (``UrdfRobot.skeleton``)
  with the desired tip path where the reference is in task space.

The frames are the recorded samples, thinned to at most ``max_frames``; a frame
shows the run's time. Nothing here changes a result: it reads q and the reference.
"""

from __future__ import annotations

import shutil

import numpy as np

from ..errors import InputError


def _planar_points(lengths, q) -> np.ndarray:
    """(n + 1, 2) m: the base, every joint and the tip of a planar arm at q."""
    angles = np.cumsum(q)
    steps = np.stack([lengths * np.cos(angles), lengths * np.sin(angles)], axis=1)
    return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])


def animate(res, directory, robot=None, fps: int = 20, max_frames: int = 200) -> dict:
    """Write ``directory``/animation.gif (and animation.mp4 with ffmpeg) of the run
    ``res`` (a SimResult); ``robot`` is its plant (default: ``res.plant``, the
    robot it was simulated with). Drawing takes a robot, never a scenario: a run
    loaded from disk has no plant, and ``manipctl.robot_of(res)`` (the scenarios
    layer) rebuilds a scenario run's. Returns {"gif": path, ("mp4": path)}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter, FuncAnimation

    from ..io.writers import output_folder
    from ..robots.urdf import UrdfRobot

    if not (isinstance(fps, int) and fps > 0):
        raise InputError(f"fps: expected a positive integer, got {fps!r}")
    if not (isinstance(max_frames, int) and max_frames >= 2):
        raise InputError(f"max_frames: expected an integer >= 2, got {max_frames!r}")
    robot = getattr(res, "plant", None) if robot is None else robot
    if robot is None:
        raise InputError("robot: this run carries no plant (a run loaded from disk): pass "
                         "robot=the plant, e.g. manipctl.robot_of(result) for a scenario's run")  # fmt: skip
    if robot.n != res.q.shape[1]:
        raise InputError(f"robot: it has {robot.n} joints, the run {res.q.shape[1]}")
    folder = output_folder(directory)
    frames = np.unique(np.linspace(0, res.t.size - 1, min(max_frames, res.t.size)).astype(int))
    if robot.has("depth"):
        fig, draw = _visual(plt, res, robot)
    elif robot.has("planar_links"):
        fig, draw = _planar(plt, res, robot)
    elif isinstance(robot, UrdfRobot):  # any URDF arm: its joints' skeleton
        fig, draw = _skeleton(plt, res, robot, frames)
    else:
        raise InputError(f"robot: cannot draw a {type(robot).__name__} (no planar links, no URDF)")
    out = {"gif": folder / "animation.gif"}
    _write_gif(fig, draw, frames, fps, out["gif"])
    if shutil.which("ffmpeg"):  # matplotlib's writer: a full redraw per frame
        anim = FuncAnimation(fig, draw, frames=frames, blit=False)
        tmp = folder / ".animation.mp4.tmp.mp4"
        anim.save(tmp, writer=FFMpegWriter(fps=fps))
        out["mp4"] = folder / "animation.mp4"
        tmp.replace(out["mp4"])
    plt.close(fig)
    return out


def _write_gif(fig, draw, frames, fps: int, path) -> None:
    """The frames by blitting (the axes, paths and labels drawn once; per frame only
    what moves), written with Pillow to a temporary file renamed into place."""
    from PIL import Image

    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)

    def frame(k):
        fig.canvas.restore_region(background)
        for artist in draw(k):
            artist.axes.draw_artist(artist)
        return Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())

    # one palette for all frames, from the last (every path drawn): fast and steady
    palette = frame(frames[-1]).quantize(colors=64, method=Image.Quantize.FASTOCTREE)
    images = [frame(k).quantize(palette=palette, dither=Image.Dither.NONE) for k in frames]
    tmp = path.with_name(f".{path.name}.tmp.gif")
    images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0)  # fmt: skip
    tmp.replace(path)


def _tip_path_planar(res, lengths) -> np.ndarray:
    if res.space == "task":
        return res.pos_d[:, :2]
    return np.array([_planar_points(lengths, qd)[-1] for qd in res.pos_d])


def _planar(plt, res, robot):
    lengths = np.asarray(robot.link_lengths(), dtype=float)
    reach = float(lengths.sum()) * 1.1
    fig, ax = plt.subplots(figsize=(5, 5))
    desired = _tip_path_planar(res, lengths)
    tips = np.array([_planar_points(lengths, q)[-1] for q in res.q])
    ax.plot(desired[:, 0], desired[:, 1], "--", color="0.6", label="desired tip")
    ax.plot([desired[-1, 0]], [desired[-1, 1]], "x", color="0.4", ms=8)  # (a set-point)
    (trace,) = ax.plot([], [], "-", color="C1", lw=1, label="tip", animated=True)
    (links,) = ax.plot([], [], "o-", color="C0", lw=4, ms=6, animated=True)
    label = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top", animated=True)
    ax.set(xlim=(-reach, reach), ylim=(-reach, reach), aspect="equal", xlabel="x (m)",
           ylabel="y (m)", title=res.name or "run")  # fmt: skip
    ax.legend(loc="lower right", fontsize=8)

    def draw(k):
        pts = _planar_points(lengths, res.q[k])
        links.set_data(pts[:, 0], pts[:, 1])
        trace.set_data(tips[: k + 1, 0], tips[: k + 1, 1])
        label.set_text(f"t = {res.t[k]:.2f} s")
        return links, trace, label

    return fig, draw


def _visual(plt, res, robot):
    lengths = np.asarray(robot.arm.link_lengths(), dtype=float)
    reach = float(lengths.sum()) * 1.1
    fig, (arm_ax, img_ax) = plt.subplots(1, 2, figsize=(9, 4.5))
    (links,) = arm_ax.plot([], [], "o-", color="C0", lw=4, ms=6, animated=True)
    arm_ax.set(xlim=(-reach, reach), ylim=(-reach, reach), aspect="equal", xlabel="x (m)",
               ylabel="y (m)", title="the arm")  # fmt: skip
    img_ax.plot(res.pos_d[:, 0], res.pos_d[:, 1], "--", color="0.6", label="desired")
    (trace,) = img_ax.plot([], [], "-", color="C1", lw=1, label="tip in the image",
                           animated=True)  # fmt: skip
    (dot,) = img_ax.plot([], [], "o", color="C1", animated=True)
    img_ax.set(xlabel="u (px)", ylabel="v (px)", title="the image plane")
    img_ax.invert_yaxis()  # image rows grow downwards
    img_ax.legend(loc="lower right", fontsize=8)
    pad = 20.0
    both = np.vstack([res.x, res.pos_d])
    img_ax.set_xlim(both[:, 0].min() - pad, both[:, 0].max() + pad)
    img_ax.set_ylim(both[:, 1].max() + pad, both[:, 1].min() - pad)
    label = arm_ax.text(0.02, 0.96, "", transform=arm_ax.transAxes, va="top", animated=True)

    def draw(k):
        pts = _planar_points(lengths, res.q[k])
        links.set_data(pts[:, 0], pts[:, 1])
        trace.set_data(res.x[: k + 1, 0], res.x[: k + 1, 1])
        dot.set_data([res.x[k, 0]], [res.x[k, 1]])
        label.set_text(f"t = {res.t[k]:.2f} s")
        return links, trace, dot, label

    return fig, draw


def _skeleton(plt, res, robot, frames):
    base = np.zeros((1, 3))  # the fixed base at the world origin, then the joints and the tip
    bones = {int(k): np.vstack([base, robot.skeleton(res.q[k])]) for k in frames}
    every = np.vstack(list(bones.values()))
    fig = plt.figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    if res.space == "task" and res.pos_d.shape[1] == 3:
        ax.plot(*res.pos_d.T, "--", color="0.6", label="desired tip")
        every = np.vstack([every, res.pos_d])
    tips = np.array([bones[int(k)][-1] for k in frames])
    (trace,) = ax.plot([], [], [], "-", color="C1", lw=1, label="tip", animated=True)
    (links,) = ax.plot([], [], [], "o-", color="C0", lw=3, ms=4, animated=True)
    lo, hi = every.min(axis=0), every.max(axis=0)
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.05) * 1.1
    ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half),
           zlim=(max(0.0, mid[2] - half), mid[2] + half), xlabel="x (m)", ylabel="y (m)",
           zlabel="z (m)", title=res.name or "run")  # fmt: skip
    ax.legend(loc="upper right", fontsize=8)
    label = ax.text2D(0.02, 0.96, "", transform=ax.transAxes, va="top", animated=True)
    index = {int(k): i for i, k in enumerate(frames)}

    def draw(k):
        pts = bones[int(k)]
        links.set_data(pts[:, 0], pts[:, 1])
        links.set_3d_properties(pts[:, 2])
        i = index[int(k)]
        trace.set_data(tips[: i + 1, 0], tips[: i + 1, 1])
        trace.set_3d_properties(tips[: i + 1, 2])
        label.set_text(f"t = {res.t[k]:.2f} s")
        return links, trace, label

    return fig, draw
