"""SimResult: the recorded closed loop, its metrics, and save/load.

Arrays are time-major: ``t (N,)``, ``q, dq, u (N, n)``, ``x, dx (N, m)``, the
reference ``pos_d, vel_d, acc_d (N, k)``, every controller state under its own name
(``integral``, ``theta_hat``, ...), and ``V (N,)`` where the controller has one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError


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
    status : "ok", "diverged", "singular", "max_steps" or "step_underflow"
    message : str, a human-readable account of how the run ended
    metrics : dict, see :func:`compute_metrics` (claims are added by scenarios)
    info : dict, integrator statistics and the run's settings
    extra : dict name -> (N, ...), further recorded arrays (e.g. with a sensor,
        ``x_measured`` and ``dx_measured``: what the controller saw; ``u`` is then
        the torque it applied)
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

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def error(self) -> np.ndarray:
        """(N, k): q - q_d in joint space (rad), x - x_d in task space (m)."""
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
        d = "q" if self.space == "joint" else "x"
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
        A missing or foreign folder is an ``InputError`` naming it."""
        path = Path(directory)
        traj, meta = path / "trajectory.npz", path / "metrics.json"
        for f in (traj, meta):
            if not f.is_file():
                raise InputError(f"directory: {str(path)!r} has no {f.name} (not a saved run)")
        doc = json.loads(meta.read_text())
        layout = doc.pop("layout", None)
        if layout is None:
            raise InputError(f"directory: {str(meta)!r} was written by an older manipctl "
                             "(no layout): run it again")  # fmt: skip
        with np.load(traj) as z:
            a = {k: z[k] for k in z.files}
        d = "q" if layout["space"] == "joint" else "x"
        info = doc.pop("info", {})
        name, status, message = doc.pop("name", ""), doc.pop("status", "ok"), doc.pop("message", "")
        return cls(
            t=a["t"], q=a["q"], dq=a["dq"], u=a["u"], x=a["x"], dx=a["dx"],
            pos_d=a[f"{d}_d"], vel_d=a[f"d{d}_d"], acc_d=a[f"dd{d}_d"], space=layout["space"],
            states={k: a[k] for k in layout["states"]}, dz=a.get("dz"), V=a.get("V"),
            status=status, message=message, metrics=doc, info=info, name=name,
            extra={k: a[k] for k in layout["extra"]},
        )  # fmt: skip

    def animate(self, directory, robot=None, fps: int = 20, max_frames: int = 200) -> dict:
        """Write ``directory``/animation.gif (and .mp4 with ffmpeg) of the arm
        moving; ``robot`` is the plant (default: the scenario's). See
        :mod:`manipctl.animate`."""
        from .animate import animate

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

    def save(self, directory) -> Path:
        """Write ``trajectory.npz`` and ``metrics.json`` into ``directory``.

        Both are written to temporary files first and renamed into place, the
        trajectory before the metrics, so that a run killed while saving never
        leaves a new file beside a stale one from an earlier run: either both are
        the new run's, or the old metrics.json is gone too. A ``directory`` that
        cannot be made (an existing file, no permission) is an ``InputError``."""
        path = output_folder(directory)
        stale = path / "metrics.json"
        if stale.exists():
            stale.unlink()  # from here on, no metrics.json belongs to an old run
        tmp = path / ".trajectory.npz.tmp"
        with open(tmp, "wb") as fh:
            np.savez(fh, **self.arrays())  # uncompressed: float64 deflates only to 60-80 %
        os.replace(tmp, path / "trajectory.npz")
        doc = {
            "name": self.name,
            "status": self.status,
            "message": self.message,
            **_jsonable(self.metrics),
            "info": _jsonable(self.info),
            "layout": self._layout(),
        }
        write_atomic(stale, json.dumps(doc, indent=2, allow_nan=False) + "\n")
        return path


def write_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file beside it and a rename, so
    a process killed while writing leaves the old file or the new one, never half."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def output_folder(directory, create: bool = True) -> Path:
    """``directory`` made (with its parents), or an ``InputError`` naming it. With
    ``create=False`` only checks that it could be made and written (nothing is
    created: the CLI checks --out before any work, and bad input leaves no folder)."""
    path = Path(directory)
    if path.exists() and not path.is_dir():
        raise InputError(f"--out: {str(path)!r} is a file, expected a folder")
    anchor = path
    while not anchor.exists():
        anchor = anchor.parent
    if not anchor.is_dir():
        raise InputError(f"--out: {str(path)!r} lies under the file {str(anchor)!r}")
    try:  # a real try (root passes os.access even where the kernel says no, e.g. /proc)
        os.rmdir(tempfile.mkdtemp(prefix=".manipctl-", dir=anchor))
    except OSError as exc:
        raise InputError(f"--out: cannot write into {str(anchor)!r}: {exc.strerror or exc}") from None
    if not create:
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out: cannot write into {str(path)!r}: {exc.strerror or exc}") from None
    return path


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def settling_time(t: np.ndarray, err_norm: np.ndarray, fraction: float = 0.02) -> float | None:
    """Earliest time after which ``err_norm`` stays within ``fraction`` of its
    initial value until the end; None if it never settles (or starts at zero)."""
    e0 = float(err_norm[0])
    if not e0 > 0:
        return None
    outside = np.nonzero(err_norm > fraction * e0)[0]
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last + 1 >= t.size:
        return None
    return float(t[last + 1])


def compute_metrics(res: SimResult, steady_fraction: float = 0.1) -> dict:
    """Final error, steady-state error, peak |u| per joint, 2 % settling time, and
    the largest rise of V between samples.

    ``steady_state_error`` is the largest error norm over the last
    ``steady_fraction`` of the run.
    """
    e = res.error
    en = np.linalg.norm(e, axis=1)
    t = res.t
    tail = t >= t[-1] - steady_fraction * (t[-1] - t[0])
    unit = "rad" if res.space == "joint" else "m"
    m = {
        "error_unit": unit,
        "t_final": float(t[-1]),
        "final_error": float(en[-1]),
        "final_error_vector": e[-1].tolist(),
        "steady_state_error": float(en[tail].max()),
        "peak_abs_u": np.abs(res.u).max(axis=0).tolist(),
        "settling_time_2pct": settling_time(t, en, 0.02),
    }
    if res.V is not None and res.V.size > 1:
        dV = np.diff(res.V)
        m["V0"] = float(res.V[0])
        m["V_final"] = float(res.V[-1])
        m["V_max_increase"] = float(max(dV.max(), 0.0))
        # relative to the largest |V| of the run: V(0) may be 0 (an estimate that starts
        # at the truth, at rest on the target), which would make the ratio meaningless
        rise, scale = float(max(dV.max(), 0.0)), float(np.abs(res.V).max())
        m["V_max_increase_relative"] = rise / scale if scale > 0 else (0.0 if rise == 0 else None)
    return m
