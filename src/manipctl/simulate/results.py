"""SimResult: the recorded closed loop, its metrics, and save/load.

Arrays are time-major: ``t (N,)``, ``q, dq, u (N, n)``, ``x, dx (N, m)``, the
reference ``pos_d, vel_d, acc_d (N, k)``, every controller state under its own name
(``integral``, ``theta_hat``, ...), and ``V (N,)`` where the controller has one.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import metrics
from ..errors import InputError
from ..io import readers
from ..io.writers import jsonable, output_folder, run_folder, write_atomic  # noqa: F401 (write_atomic: the old home)

#: the stem of the reference's keys in trajectory.npz per space (q_d, dq_d, ddq_d; x_d ...;
#: pose_d = [p, r], dpose_d = [v, w], ddpose_d = [a, alpha])
_REFERENCE_KEY = {"joint": "q", "task": "x", "pose": "pose"}

#: the files a saved run consists of (the rest of its folder is carried over)
RUN_FILES = ("trajectory.npz", "metrics.json")


@dataclass
class SimResult:
    """One closed-loop run.

    Attributes
    ----------
    t : (N,) s
    q, dq : (N, n) rad, rad/s
    u : (N, n) N m, the torque the law gave at each sample
    x, dx : (N, m) m, m/s, the measured task-space position and velocity
    pos_d, vel_d, acc_d : (N, k), the reference (rad or m), ``space`` says which
    states : dict name -> (N, size), the controller's own state z
    dz : (N, nz), dz/dt at each sample
    V : (N,) or None, the controller's Lyapunov function, evaluated with the plant
    status : "ok", "diverged", "unstable_step" (a fixed step beyond its stability
        limit: the cause and remedy in ``message``), "singular", "max_steps" or
        "step_underflow"
    message : str, a human-readable account of how the run ended
    metrics : dict, see :func:`compute_metrics` (claims are added by scenarios)
    info : dict, integrator statistics and the run's settings
    extra : dict name -> (N, ...), further recorded arrays (e.g. with a sensor,
        ``x_measured`` and ``dx_measured``: what the controller saw; ``u`` is then
        the torque it applied)
    plant : the Robot it was simulated with (what :meth:`animate` draws); not
        saved: a loaded run has None (``manipctl.robot_of(result)`` rebuilds a
        scenario run's plant)
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    pos_d: np.ndarray
    vel_d: np.ndarray
    acc_d: np.ndarray
    space: str
    states: dict = field(default_factory=dict)
    dz: np.ndarray | None = None
    V: np.ndarray | None = None
    status: str = "ok"
    message: str = ""
    metrics: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    name: str = ""
    extra: dict = field(default_factory=dict)
    plant: object = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def error(self) -> np.ndarray:
        """(N, k): q - q_d in joint space (rad), x - x_d in task space (m); for a pose
        law (N, 3) the frame's position error p - p_d (m), its orientation error in
        ``extra["pose_error"][:, 3:]`` (rad)."""
        if self.space == "pose":  # without the frame's records (a plant without it): the tip's position
            pe = self.extra.get("pose_error")
            return pe[:, :3] if pe is not None else self.x - self.pos_d[:, :3]
        return (self.q if self.space == "joint" else self.x) - self.pos_d

    def __getattr__(self, item):
        # controller states by name: result.integral, result.theta_hat, ...
        for group in ("states", "extra"):
            d = self.__dict__.get(group, {})
            if item in d:
                return d[item]
        raise AttributeError(item)

    # -- files ---------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of trajectory.npz, under their documented keys."""
        d = _REFERENCE_KEY[self.space]
        out = {
            "t": self.t,
            "q": self.q,
            "dq": self.dq,
            "u": self.u,
            "x": self.x,
            "dx": self.dx,
            f"{d}_d": self.pos_d,
            f"d{d}_d": self.vel_d,
            f"dd{d}_d": self.acc_d,
        }
        out.update(self.states)
        out.update(self.extra)
        if self.dz is not None:
            out["dz"] = self.dz
        if self.V is not None:
            out["V"] = self.V
        return out

    def _layout(self) -> dict:
        """What ``load`` needs to tell the arrays apart (kept in metrics.json)."""
        return {"space": self.space, "states": list(self.states), "extra": list(self.extra)}

    @classmethod
    def load(cls, directory) -> SimResult:
        """The run that :meth:`save` wrote into ``directory`` (DIR/NAME): its arrays,
        states, V, dz, status, message, metrics and info. Values saved as JSON come
        back as JSON gives them (lists, and None where a metric was NaN or inf).
        A missing or foreign folder, a truncated or corrupt file, a missing field or
        arrays that disagree in length are an ``InputError`` naming the file and
        the field (read by :mod:`manipctl.io.readers`)."""
        path = Path(directory)
        traj, meta = (path / f for f in RUN_FILES)
        if path.exists() and not path.is_dir():
            raise InputError(f"directory: {str(path)!r} is a file, not a saved run's folder")
        for f in (traj, meta):
            if not f.is_file():
                raise InputError(f"directory: {str(path)!r} has no {f.name} (not a saved run)")
        doc = readers.read_json(meta, "a saved run's metrics")
        if not isinstance(doc, dict):
            raise InputError(f"{meta}: expected a JSON object, got {type(doc).__name__}")
        if "layout" not in doc:
            raise InputError(f"directory: {str(meta)!r} was written by an older manipctl "
                             "(no layout): run it again")  # fmt: skip
        layout = readers.field(doc, "layout", dict, meta)
        space = readers.field(layout, "space", str, meta, '"joint", "task" or "pose"')
        if space not in _REFERENCE_KEY:
            raise InputError(f'{meta}: layout.space: expected "joint", "task" or "pose", got {space!r}')
        names = {}
        for key in ("states", "extra"):
            names[key] = readers.field(layout, key, list, meta, "a list of array names")
            if not all(isinstance(k, str) for k in names[key]):
                raise InputError(f"{meta}: layout.{key}: expected a list of array names")
        d = _REFERENCE_KEY[space]
        required = ["t", "q", "dq", "u", "x", "dx", f"{d}_d", f"d{d}_d", f"dd{d}_d",
                    *names["states"], *names["extra"]]  # fmt: skip
        a = readers.read_npz(traj, required, "a saved trajectory")
        _check_trajectory(a, traj)
        info = doc.pop("info", {})
        if not isinstance(info, dict):
            raise InputError(f"{meta}: info: expected an object, got {type(info).__name__}")
        for key in ("name", "status", "message"):
            if key in doc:
                readers.field(doc, key, str, meta)
        doc.pop("layout")
        name, status, message = doc.pop("name", ""), doc.pop("status", "ok"), doc.pop("message", "")
        return cls(
            t=a["t"], q=a["q"], dq=a["dq"], u=a["u"], x=a["x"], dx=a["dx"],
            pos_d=a[f"{d}_d"], vel_d=a[f"d{d}_d"], acc_d=a[f"dd{d}_d"], space=space,
            states={k: a[k] for k in names["states"]}, dz=a.get("dz"), V=a.get("V"),
            status=status, message=message, metrics=doc, info=info, name=name,
            extra={k: a[k] for k in names["extra"]},
        )  # fmt: skip

    def animate(self, directory, robot=None, fps: int = 20, max_frames: int = 200) -> dict:
        """Write ``directory``/animation.gif (and .mp4 with ffmpeg) of the arm
        moving; ``robot`` is the plant (default: :attr:`plant`, the one it was
        simulated with; a loaded run needs it given, e.g. ``mc.robot_of(result)``).
        See :mod:`manipctl.viz.animate`."""
        from ..viz.animate import animate

        return animate(self, directory, robot=robot, fps=fps, max_frames=max_frames)

    def to_pandas(self):
        """A tidy pandas DataFrame: one row per sample, one column per scalar
        variable (``t``, ``q1`` .. ``qn``, ``dq1`` .., ``u1`` .., ``x1`` .., ``dx1`` ..,
        the reference ``q_d1`` .. (or ``x_d1`` ..), each controller state ``theta_hat1``
        .., ``dz1`` .. and ``V``), numbered from 1. Needs pandas (the ``sweep`` extra)."""
        try:
            import pandas as pd
        except ImportError:  # pragma: no cover - pandas is in the sweep extra
            raise InputError("to_pandas: needs pandas (pip install manipctl[sweep])") from None
        cols: dict = {"t": self.t}
        for key, arr in self.arrays().items():
            if key == "t":
                continue
            arr = np.asarray(arr)
            if arr.ndim == 1:
                cols[key] = arr
            else:
                flat = arr.reshape(arr.shape[0], -1)
                for j in range(flat.shape[1]):
                    cols[f"{key}{j + 1}"] = flat[:, j]
        return pd.DataFrame(cols)

    def save(self, directory, also=None) -> Path:
        """Write ``trajectory.npz`` and ``metrics.json`` into the folder ``directory``,
        whole: into a temporary sibling that then replaces ``directory``
        (:func:`manipctl.io.writers.run_folder`), so two processes saving the same run
        leave one complete run, and a run killed while saving or a full disk leaves
        the previous one as it was. ``also(folder)``, if given, writes more files
        (figures) into the new folder before it takes its place. Files of the old
        folder that the new run does not write are carried over. A ``directory``
        that cannot be made (an existing file, no permission, a full disk) is an
        ``InputError``."""
        doc = {
            "name": self.name,
            "status": self.status,
            "message": self.message,
            **jsonable(self.metrics),
            "info": jsonable(self.info),
            "layout": self._layout(),
        }
        text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
        final = Path(directory)
        output_folder(final.parent)
        with run_folder(final, carry=lambda name: name not in RUN_FILES) as tmp:
            traj, meta = (tmp / f for f in RUN_FILES)
            with open(traj, "wb") as fh:
                np.savez(fh, **self.arrays())  # uncompressed: float64 deflates only to 60-80 %
            meta.write_text(text)
            if also is not None:
                also(tmp)
        return final


def _check_trajectory(a: dict, path) -> None:
    """The arrays of a saved run agree: one sample per entry of t along the first
    axis, t increasing, q, dq and u of one joint count."""
    t = a["t"]
    if t.ndim != 1 or t.shape[0] == 0:
        raise InputError(f"{path}: t: expected a non-empty 1-D array of times, got shape {t.shape}")
    N = t.shape[0]
    for k, v in a.items():
        if v.ndim == 0 or v.shape[0] != N:
            raise InputError(f"{path}: {k}: expected {N} samples like t, got shape {v.shape}")
    if N > 1 and not np.all(np.diff(t) > 0):
        raise InputError(f"{path}: t: expected increasing times")
    n = a["q"].shape[1] if a["q"].ndim == 2 else None
    for k in ("q", "dq", "u"):
        if a[k].ndim != 2 or a[k].shape[1] != n:
            raise InputError(f"{path}: {k}: expected shape ({N}, n) like q, got {a[k].shape}")


def compute_metrics(res: SimResult) -> dict:
    """The run's metrics (:mod:`manipctl.metrics`: final and steady-state error, peak
    |u|, 2 % settling time, the largest rise of V), with the per-joint peak |u|
    (``peak_abs_u_joints``), the final error vector, and V's first and last values."""
    once = metrics.Measured(res)  # the error and its norm, computed once
    m = {
        "error_unit": "rad" if res.space == "joint" else "m",
        "t_final": float(res.t[-1]),
        "final_error": metrics.value("final_error", once),
        "final_error_vector": once.error[-1].tolist(),
        "steady_state_error": metrics.value("steady_state_error", once),
        "peak_abs_u": metrics.value("peak_abs_u", once),
        "peak_abs_u_joints": np.abs(res.u).max(axis=0).tolist(),
        "settling_time_2pct": metrics.METRICS["settling_time_2pct"].of(once),
    }
    if res.V is not None and res.V.size > 1:
        m["V0"] = float(res.V[0])
        m["V_final"] = float(res.V[-1])
        m["V_max_increase"] = rise = metrics.value("V_max_increase", once)
        # relative to the largest |V| of the run: V(0) may be 0 (an estimate that starts
        # at the truth, at rest on the target), which would make the ratio meaningless
        scale = float(np.abs(res.V).max())
        m["V_max_increase_relative"] = rise / scale if scale > 0 else (0.0 if rise == 0 else None)
    return m
