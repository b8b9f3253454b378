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


def _finish(fig, ax, path, title):
    ax.grid(True, alpha=0.35)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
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


def plot_errors(res, path, title="Position error"):
    """Joint errors q~ (rad) or task errors x~ (m) against time (Figs. 12, 15, 16, 18)."""
    e = res.error
    if res.space == "joint":
        labels = [f"$\\tilde q_{i + 1}$" for i in range(e.shape[1])]
        ylabel = "error (rad)"
    else:
        labels = [f"$\\tilde x_{i + 1}$" for i in range(e.shape[1])]
        ylabel = "error (m)"
    return _lines(res, e, labels, ylabel, path, title)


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


def plot_path(res, plant, path, title="End-effector path", snapshots: int = 6):
    """The end-effector path in the plane with arm snapshots (Fig. 20)."""
    fig, ax = plt.subplots(figsize=(5.0, 5.0))
    ax.plot(res.x[:, 0], res.x[:, 1], lw=1.6, label="tip path")
    # snapshots denser early, where the arm moves
    tq = np.geomspace(max(res.t[1], 1e-3), res.t[-1], snapshots - 1)
    idx = np.unique(np.concatenate([[0], np.searchsorted(res.t, tq).clip(0, len(res.t) - 1)]))
    for k, i in enumerate(idx):
        q = res.q[i]
        elbow = np.array([plant.l1 * np.cos(q[0]), plant.l1 * np.sin(q[0])])
        tip = plant.fkine(q)
        pts = np.array([[0, 0], elbow, tip])
        shade = 0.25 + 0.65 * k / max(1, len(idx) - 1)
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=str(1 - shade), ms=3, lw=2)
    ax.plot(*res.pos_d[-1], "r*", ms=12, label="$x_d$")
    ax.plot(*res.x[0], "ks", ms=6, label="$x(0)$")
    reach = plant.l1 + plant.l2
    ax.set_xlim(-reach * 1.05, reach * 1.05)
    ax.set_ylim(-reach * 1.05, reach * 1.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="lower left", fontsize=9)
    return _finish(fig, ax, path, title)


def scenario_figures(res, plant, directory, figures: str = "") -> dict[str, Path]:
    """All figures of one scenario run into ``directory``; returns name -> path."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    tag = f" (Fig. {figures})" if figures else ""
    out = {"errors": plot_errors(res, d / "errors.png", f"{res.name}: position error{tag}")}
    if res.space == "joint":
        out["velocities"] = plot_velocities(
            res, d / "velocities.png", f"{res.name}: joint velocities"
        )
    else:
        out["path"] = plot_path(res, plant, d / "path.png", f"{res.name}: end-effector path")
    out["torques"] = plot_torques(res, d / "torques.png", f"{res.name}: actuator torques")
    if res.V is not None:
        out["lyapunov"] = plot_lyapunov(res, d / "lyapunov.png", f"{res.name}: Lyapunov function")
    return out
