"""Figures in the chapter's style (Figs. 12-21): plain line plots, one per quantity.

Every function takes a SimResult and a path, writes one PNG and returns the path.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 110


def _finish(fig, ax, path, title, square: bool = False):
    ax.grid(True, alpha=0.35)
    ax.set_title(title, fontsize=10)
    # fixed margins: tight_layout measured every tick label and was half the cost
    if square:
        fig.subplots_adjust(left=0.19, right=0.97, bottom=0.1, top=0.93)
    else:
        fig.subplots_adjust(left=0.16, right=0.97, bottom=0.15, top=0.9)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def _lines(res, data, labels, ylabel, path, title):
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    for i in range(data.shape[1]):
        ax.plot(res.t, data[:, i], label=labels[i], lw=1.4)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.legend(loc="best", fontsize=9)
    return _finish(fig, ax, path, title)


def error_series(res) -> list[tuple[str, str, list[str], np.ndarray]]:
    """The run's error as (title, unit, labels, data (N, k)) per panel: the one source of
    the error figure and of ``manipctl view``'s error plots. Joint errors q~ (rad), task
    errors x~ (m, or px on an image), or a pose law's position (mm) and orientation
    (deg) errors per world axis (``extra["pose_error"]``)."""
    if res.space == "pose" and "pose_error" in res.extra:
        err = res.extra["pose_error"]
        return [("position error", "mm", ["x", "y", "z"], err[:, :3] * 1e3),
                ("orientation error", "deg", ["x", "y", "z"], np.degrees(err[:, 3:]))]  # fmt: skip
    e = res.error
    if res.space == "joint":
        return [("joint error", "rad", [f"q{i + 1}" for i in range(e.shape[1])], e)]
    unit = res.metrics.get("error_unit", "m")
    return [("task error", unit, [f"x{i + 1}" for i in range(e.shape[1])], e)]


def plot_errors(res, path, title="Position error"):
    """Joint errors q~ (rad) or task errors x~ (m) against time (Figs. 12, 15, 16, 18)."""
    ((_, unit, labels, e),) = error_series(res)
    sym = "q" if res.space == "joint" else "x"
    labels = [f"$\\tilde {sym}_{label[1:]}$" for label in labels]
    return _lines(res, e, labels, f"error ({unit})", path, title)


def plot_pose_errors(res, path, title="Pose error"):
    """A pose law's error (``extra["pose_error"]``, world frame): the position error per
    axis in mm above, the orientation error log(R R_d^T) per axis in degrees below, each
    with its norm."""
    fig, axes = plt.subplots(2, 1, figsize=(6.0, 5.0), sharex=True)
    for ax, (_, unit, _, part), sym in zip(axes, error_series(res), ("p", "\\theta"), strict=True):
        for i, axis in enumerate("xyz"):
            ax.plot(res.t, part[:, i], lw=1.2, label=f"${sym}_{axis}$")
        ax.plot(res.t, np.linalg.norm(part, axis=1), "k--", lw=1.0, label="norm")
        ax.set_ylabel(f"error ({unit})")
        ax.grid(True, alpha=0.35)
        ax.legend(loc="best", fontsize=8, ncol=4)
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(title, fontsize=10)
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.1, top=0.93, hspace=0.12)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def plot_singular_value(res, path, title="Smallest singular value of J"):
    """J's smallest singular value along a pose run (``extra["sigma_min"]``), log scale,
    with the pseudo-inverse's damping (``extra["damping"]``)."""
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    ax.semilogy(res.t, np.maximum(res.extra["sigma_min"], 1e-12), lw=1.4, label="$\\sigma_{min}(J)$")
    lam = res.extra.get("damping")
    if lam is not None and np.nanmax(lam) > 0:
        ax.semilogy(res.t, lam, "r--", lw=1.0, label="damping $\\lambda$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("singular value")
    ax.legend(loc="best", fontsize=9)
    return _finish(fig, ax, path, title)


def plot_velocities(res, path, title="Joint velocities"):
    """Joint velocities dq (rad/s) against time (Fig. 13)."""
    labels = [f"$\\dot q_{i + 1}$" for i in range(res.dq.shape[1])]
    return _lines(res, res.dq, labels, "velocity (rad/s)", path, title)


def plot_torques(res, path, title="Actuator torques"):
    """Torques u (N m) against time (Figs. 14, 17, 19, 21)."""
    labels = [f"$u_{i + 1}$" for i in range(res.u.shape[1])]
    return _lines(res, res.u, labels, "torque (N m)", path, title)


def plot_lyapunov(res, path, title="Lyapunov function"):
    """V(t) on a log scale where it stays positive."""
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    V = res.V
    if np.all(V > 0):
        ax.semilogy(res.t, V, lw=1.4)
    else:
        ax.plot(res.t, V, lw=1.4)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("V")
    return _finish(fig, ax, path, title)


def plot_joint_tracking(res, joint: int, path, title=None, velocity: bool = False):
    """Joint ``joint`` (0-based) position (or velocity) against its reference
    (Figs. 22-25)."""
    i = joint
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    if velocity:
        ax.plot(res.t, res.dq[:, i], lw=1.4, label=f"$\\dot q_{i + 1}$")
        ax.plot(res.t, res.vel_d[:, i], "--", lw=1.2, label=f"$\\dot q_{{d{i + 1}}}$")
        ax.set_ylabel("velocity (rad/s)")
        kind = "velocity"
    else:
        ax.plot(res.t, res.q[:, i], lw=1.4, label=f"$q_{i + 1}$")
        ax.plot(res.t, res.pos_d[:, i], "--", lw=1.2, label=f"$q_{{d{i + 1}}}$")
        ax.set_ylabel("position (rad)")
        kind = "position"
    ax.set_xlabel("t (s)")
    ax.legend(loc="best", fontsize=9)
    return _finish(fig, ax, path, title or f"Joint {i + 1} {kind} and its reference")


def plot_estimates(res, name: str, true, path, title=None):
    """Each entry of an adaptive estimate (e.g. ``theta_hat``) against time, with
    its true value dashed; one small panel per parameter (their scales differ)."""
    est = res.states[name]
    true = np.asarray(true, dtype=float)
    p = est.shape[1]
    cols = min(p, 4)
    rows = -(-p // cols)
    height = 2.0 * rows + 0.5
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, height), squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= p:
            ax.axis("off")
            continue
        ax.plot(res.t, est[:, k], lw=1.3)
        ax.axhline(true[k], color="k", ls="--", lw=1.0)
        ax.set_title(f"{name}[{k}]  (true {true[k]:.3g})", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.35)
    fig.suptitle(title or f"{name}(t) and the true values (dashed)", fontsize=10)
    fig.subplots_adjust(
        left=0.06, right=0.98, bottom=0.4 / height, top=1 - 0.75 / height, wspace=0.35, hspace=0.55
    )
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


#: the most parameters whose curves the error plot names one by one
LEGEND_MAX = 16


def parameter_relative_error(estimate, true) -> np.ndarray:
    """(N, p) |theta^_i - theta_i| / |theta_i| of an estimate ``(N, p)`` against its
    true values ``(p,)`` (the parameter-error figure's and ``manipctl view``'s)."""
    true = np.asarray(true, dtype=float)
    return np.abs(np.asarray(estimate) - true) / np.maximum(np.abs(true), 1e-12)


def plot_parameter_error(res, name: str, true, path, title=None):
    """The relative error |theta^_i - theta_i| / |theta_i| of each parameter, log scale."""
    rel = parameter_relative_error(res.states[name], true)
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    p = rel.shape[1]
    named = p <= LEGEND_MAX  # beyond that a legend of indices hides the plot: only the max is named
    for k in range(p):
        ax.semilogy(res.t, np.maximum(rel[:, k], 1e-16), lw=0.9, alpha=0.7, label=f"{k}" if named else None)
    ax.semilogy(res.t, np.maximum(rel.max(axis=1), 1e-16), "k", lw=1.6, label="max")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("relative parameter error")
    ax.legend(loc="best", fontsize=7, ncol=4 if named else 1,
              title=name if named else f"{name} ({p} parameters)", title_fontsize=8)  # fmt: skip
    return _finish(fig, ax, path, title or f"Relative error of {name}")


def plot_path(res, plant, path, title="End-effector path", snapshots: int = 6):
    """The end-effector path in the plane with arm snapshots (Fig. 20)."""
    fig, ax = plt.subplots(figsize=(5.0, 5.0))
    ax.plot(res.x[:, 0], res.x[:, 1], lw=1.6, label="tip path")
    # snapshots denser early, where the arm moves
    t_end = float(res.t[-1])
    if res.t.size > 1 and t_end > 0:
        t_first = min(max(float(res.t[1]), 1e-3), t_end)
        tq = np.geomspace(t_first, t_end, snapshots - 1)
        idx = np.searchsorted(res.t, tq).clip(0, len(res.t) - 1)
        idx = np.unique(np.concatenate([[0], idx]))
    else:  # a run that stopped at once: the start only
        idx = np.array([0])
    planar = plant is not None and plant.has("planar_links")
    lengths = plant.link_lengths() if planar else np.zeros(0)
    for k, i in enumerate(idx if planar else []):  # snapshots of the planar arm
        sig = np.cumsum(res.q[i])
        links = lengths[:, None] * np.column_stack([np.cos(sig), np.sin(sig)])  # (n, 2) m
        pts = np.vstack([[0.0, 0.0], np.cumsum(links, axis=0)])  # base, joints, tip
        shade = 0.25 + 0.65 * k / max(1, len(idx) - 1)
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=str(1 - shade), ms=3, lw=2)
    if np.ptp(res.pos_d, axis=0).max() > 0:  # a trajectory (Fig. 29): its path, dashed
        ax.plot(res.pos_d[:, 0], res.pos_d[:, 1], "r--", lw=1.0, label="$x_d(t)$")
    else:
        ax.plot(*res.pos_d[-1], "r*", ms=12, label="$x_d$")
    ax.plot(*res.x[0], "ks", ms=6, label="$x(0)$")
    if planar:
        reach = float(lengths.sum())
        ax.set_xlim(-reach * 1.05, reach * 1.05)
        ax.set_ylim(-reach * 1.05, reach * 1.05)
    ax.set_aspect("equal")
    if res.metrics.get("error_unit") == "px":  # an image: v grows downwards
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
        ax.invert_yaxis()
    else:
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    ax.legend(loc="lower left", fontsize=9)
    return _finish(fig, ax, path, title, square=True)


def plot_path_3d(res, path, title="Tool path"):
    """A 3-D task: the tool path and the desired path in the x-y and x-z planes."""
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 4.2))
    for ax, (a, b, la, lb) in zip(axes, ((0, 1, "x", "y"), (0, 2, "x", "z")), strict=True):
        ax.plot(res.x[:, a], res.x[:, b], lw=1.5, label="tool path")
        ax.plot(res.pos_d[:, a], res.pos_d[:, b], "r--", lw=1.0, label="desired")
        ax.plot(res.x[0, a], res.x[0, b], "ks", ms=5, label="start")
        ax.set_xlabel(f"{la} (m)")
        ax.set_ylabel(f"{lb} (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.35)
    axes[0].legend(fontsize=8, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.13, top=0.88, wspace=0.3)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def plot_depth(res, path, title="Depth"):
    """The true depth of the feature and the controller's estimate ẑ (m)."""
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    ax.plot(res.t, res.extra["depth"], lw=1.4, label="true depth z")
    ax.plot(res.t, res.extra["depth_estimate"], "--", lw=1.4, label="estimate ẑ")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("depth (m)")
    ax.legend(fontsize=9)
    return _finish(fig, ax, path, title)


def plot_fig7(data: dict, path, title=None):
    """Fig. 7: the allowable Jacobian error γ (m) against the gains ratio a, for the
    chapter's condition (in m and in mm), the full proof and the unit-invariant
    optimal-Young form, over the simulated grid (each run marked by its outcome)."""
    fig, ax = plt.subplots(figsize=(7.2, 4.6))
    a = np.asarray(data["curve_a"])
    styles = {
        "chapter": ("k-", "Eq. 68 (chapter), lengths in m"),
        "chapter_mm": ("k:", "Eq. 68 (chapter), lengths in mm"),
        "full": ("b--", "Eq. 60 + 63 + 64 with c0, c1 over Ω"),
        "young": ("g-", "optimal-Young form (unit-invariant)"),
    }
    for key, (st, label) in styles.items():
        ax.plot(a, data["curves"][key], st, lw=1.6, label=label)
    marks = {
        "converged": ("o", "tab:green", "simulated: converged"),
        "slow": ("o", "gold", "simulated: slow (stable, not yet 1 mm)"),
        "failed": ("x", "tab:red", "simulated: failed"),
        "left_region": (".", "0.6", "simulated: left Ω (set aside)"),
    }
    pts = data["points"]
    for key, (mk, col, label) in marks.items():
        sel = [p for p in pts if p["outcome"] == key]
        if sel:
            ax.scatter(
                [p["a"] for p in sel],
                [p["gamma"] for p in sel],
                marker=mk,
                s=14,
                color=col,
                label=f"{label} ({len(sel)})",
                zorder=3,
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("gains ratio a = k_p / k_v (1/s)")
    ax.set_ylabel("Jacobian error γ = max ||J^T - Ĵ^T|| (m)")
    ax.legend(loc="lower left", fontsize=7, ncol=1)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(
        title or f"Fig. 7: allowable γ, k_v = {data['kv']:g} N s/m (length unit: m)", fontsize=10
    )
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.12, top=0.92)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def _thinned(res, max_points: int = 3000):
    """Every k-th sample (k = ceil(N / max_points)), the last one kept: line plots of
    8000 samples draw slowly and look the same."""
    import dataclasses

    N = res.t.size
    if N <= max_points:
        return res
    idx = np.unique(np.concatenate([np.arange(0, N, -(-N // max_points)), [N - 1]]))

    def cut(a):
        return a[idx] if isinstance(a, np.ndarray) and a.shape[:1] == (N,) else a

    return dataclasses.replace(
        res,
        **{
            f: cut(getattr(res, f))
            for f in ("t", "q", "dq", "u", "x", "dx", "pos_d", "vel_d", "acc_d", "dz", "V")
        },
        states={k: cut(v) for k, v in res.states.items()},
        extra={k: cut(v) for k, v in res.extra.items()},
    )


def scenario_figures(res, plant, directory, figures: str = "", key: str | None = None) -> dict[str, Path]:
    """All figures of one scenario run into ``directory``; returns name -> path.

    Figures are a pure function of the run: when ``directory`` already holds them
    for an identical run (same arrays, same arm, same plotting code: the
    fingerprint in ``figures.json``), they are kept, not drawn again. ``key`` is
    that fingerprint when the caller has computed it already."""
    from .figcache import cached_figures, digest, stamp_figures

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    key = digest(res, plant, figures) if key is None else key
    hit = cached_figures(d, key)
    if hit is not None:
        return hit
    out = _draw_figures(_thinned(res), plant, d, figures)
    stamp_figures(d, key, out)
    return out


def _draw_figures(res, plant, d: Path, figures: str) -> dict[str, Path]:
    tag = (f" (Fig. {figures})" if figures[:1].isdigit() else f" ({figures})") if figures else ""
    pose = res.space == "pose" and "pose_error" in res.extra
    if pose:  # the frame's position (mm) and orientation (deg) errors, and J's conditioning
        out = {"errors": plot_pose_errors(res, d / "errors.png", f"{res.name}: pose error{tag}")}
        if "sigma_min" in res.extra:
            out["sigma_min"] = plot_singular_value(res, d / "sigma_min.png", f"{res.name}: J's smallest singular value")
    else:
        out = {"errors": plot_errors(res, d / "errors.png", f"{res.name}: position error{tag}")}
    tracking = res.space == "joint" and np.ptp(res.pos_d, axis=0).max() > 0
    if tracking:  # Figs. 22-25: each joint against its reference
        for i in range(res.q.shape[1]):
            out[f"position_{i + 1}"] = plot_joint_tracking(
                res, i, d / f"position_{i + 1}.png", f"{res.name}: joint {i + 1} position"
            )
            out[f"velocity_{i + 1}"] = plot_joint_tracking(
                res,
                i,
                d / f"velocity_{i + 1}.png",
                f"{res.name}: joint {i + 1} velocity",
                velocity=True,
            )
    elif res.space == "joint":
        out["velocities"] = plot_velocities(
            res, d / "velocities.png", f"{res.name}: joint velocities"
        )
    elif pose:  # the law's frame (with its tool), not the robot's tip
        import dataclasses

        framed = dataclasses.replace(res, x=res.extra["pose"][:, :3], pos_d=res.pos_d[:, :3])
        out["path"] = plot_path_3d(framed, d / "path.png", f"{res.name}: the frame's path")
    else:
        if res.x.shape[1] == 3:
            out["path"] = plot_path_3d(res, d / "path.png", f"{res.name}: tool path")
        else:
            out["path"] = plot_path(res, plant, d / "path.png", f"{res.name}: end-effector path")
    out["torques"] = plot_torques(res, d / "torques.png", f"{res.name}: actuator torques")
    if res.V is not None:
        out["lyapunov"] = plot_lyapunov(res, d / "lyapunov.png", f"{res.name}: Lyapunov function")
    if "depth" in res.extra:
        out["depth"] = plot_depth(res, d / "depth.png", f"{res.name}: true and estimated depth")
    for name in res.states:
        true = res.metrics.get(f"{name}_true")
        if true is None:
            continue
        if len(true) <= 12:  # one panel per parameter; beyond that only the error plot
            out[name] = plot_estimates(res, name, true, d / f"{name}.png", f"{res.name}: {name}(t)")
        out[f"{name}_error"] = plot_parameter_error(
            res, name, true, d / f"{name}_error.png", f"{res.name}: relative error of {name}"
        )
    if figures[:1].isdigit() and plant is not None and plant.has("planar_links"):
        from .animate import animate  # a chapter experiment: the arm moving

        out["animation"] = animate(res, d, robot=plant, max_frames=ANIMATION_FRAMES)["gif"]
    return out


#: frames of the animation of each chapter experiment (``reproduce``)
ANIMATION_FRAMES = 80
