"""Recorded data: t, q, u (dq optional) from a saved run, a CSV or arrays, checked;
and experiments made in simulation."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from .excitation import FourierTrajectory


# --- data -----------------------------------------------------------------------------
def _fill_missed(t, q, u, dq):
    """(t, q, u, dq, filled): where t steps by whole periods (a hardware run's missed
    cycles: every step within 1 % of a multiple of the median one), the samples in
    between filled in, q and dq linear and u held; otherwise the arrays as they are."""
    d = np.diff(t)
    h = float(np.median(d)) if d.size and np.all(np.isfinite(d)) else 0.0
    if not h > 0:
        return t, q, u, dq, 0
    k = np.rint(d / h)
    if not (k.min() >= 1 and k.max() > 1 and np.all(np.abs(d - k * h) <= 0.01 * h)):
        return t, q, u, dq, 0
    idx = np.concatenate([[0], np.cumsum(k).astype(int)])  # each recorded sample's period
    grid = t[0] + h * np.arange(idx[-1] + 1)
    grid[idx] = t  # the recorded samples keep their own times and values
    held = np.searchsorted(idx, np.arange(idx[-1] + 1), side="right") - 1
    q = np.column_stack([np.interp(grid, t, c) for c in q.T])
    dq = None if dq is None else np.column_stack([np.interp(grid, t, c) for c in dq.T])
    return grid, q, u[held], dq, int(grid.shape[0] - t.shape[0])


def _columns(n: int, with_dq: bool) -> list[str]:
    """The CSV header: t, q1..qn, u1..un, then dq1..dqn when recorded."""
    names = ["t", *(f"q{i}" for i in range(1, n + 1)), *(f"u{i}" for i in range(1, n + 1))]
    return names + [f"dq{i}" for i in range(1, n + 1)] if with_dq else names


#: the largest |q| (rad), |dq| (rad/s) or |u| (N m) a recording may hold: no arm comes
#: near it, and the squares of much larger values overflow the fit
MAX_ABS = 1e6


@dataclass(frozen=True)
class Recording:
    """Recorded joint data: t (N,) s, q (N, n) rad, u (N, n) N m, dq (N, n) rad/s or
    None. Built with :meth:`from_arrays` (checks shapes and values), :meth:`from_csv`
    or :meth:`from_run`, or :meth:`load` (either)."""

    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    dq: np.ndarray | None = None
    source: str = ""
    #: samples :meth:`from_run` filled in where a hardware run missed cycles
    filled: int = 0

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def dt(self) -> float:
        """The sampling period (s), the mean spacing of t."""
        return float(np.mean(np.diff(self.t)))

    def part(self, samples: slice, source: str | None = None) -> Recording:
        """The samples ``samples`` of this recording (checked like any other)."""
        dq = None if self.dq is None else self.dq[samples]
        return Recording.from_arrays(self.t[samples], self.q[samples], self.u[samples], dq,
                                     source=self.source if source is None else source)  # fmt: skip

    @classmethod
    def from_arrays(cls, t, q, u, dq=None, source: str = "data") -> Recording:
        """Checks every array: ``u`` and ``dq`` (N, n) like ``q``, t increasing and
        equally spaced (to 1 %), no NaN or inf; an InputError names the field."""
        try:
            t = np.asarray(t, dtype=float).reshape(-1)
            q = np.atleast_2d(np.asarray(q, dtype=float))
            u = np.asarray(u, dtype=float)
            dq = None if dq is None else np.asarray(dq, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{source}: t, q, u and dq: expected arrays of numbers") from None
        if q.ndim != 2 or q.shape[0] != t.shape[0]:
            raise InputError(f"{source}: q: expected shape ({t.shape[0]}, n) like t, got {q.shape}")
        arrays = {"t": t, "q": q}
        for name, v in (("u", u), ("dq", dq)):
            if v is None:
                continue
            v = np.atleast_2d(np.asarray(v, dtype=float))
            if v.shape != q.shape:
                raise InputError(
                    f"{source}: {name}: expected shape {q.shape} like q, got {v.shape}"
                )
            arrays[name] = v
        if "u" not in arrays:
            raise InputError(f"{source}: u: the torques are missing")
        for name, v in arrays.items():
            bad = np.argwhere(~np.isfinite(v))
            if bad.size:
                row = int(bad[0][0])
                col = f"{name}{int(bad[0][1]) + 1}" if v.ndim == 2 else name
                raise InputError(f"{source}: {col}: not a finite number at sample {row} "
                                 f"(t = {t[row]:g} s)")  # fmt: skip
            big = np.argwhere(np.abs(v) > MAX_ABS)
            if big.size:  # finite, but its squares overflow the regressor's fit
                row = int(big[0][0])
                col = f"{name}{int(big[0][1]) + 1}" if v.ndim == 2 else name
                raise InputError(f"{source}: {col}: expected |value| <= {MAX_ABS:g} (rad, rad/s, N m), "
                                 f"got {v[tuple(big[0])]:g} at sample {row} (t = {t[row]:g} s)")  # fmt: skip
        if t.shape[0] < 10:
            raise InputError(f"{source}: t: expected at least 10 samples, got {t.shape[0]}")
        d = np.diff(t)
        if np.any(d <= 0):
            raise InputError(f"{source}: t: expected increasing times (sample {int(np.argmax(d <= 0)) + 1})")
        if np.ptp(d) > 0.01 * np.mean(d):
            raise InputError(f"{source}: t: expected equally spaced samples (to 1 %)")
        return cls(t, q, arrays["u"], arrays.get("dq"), source)

    @classmethod
    def from_csv(cls, path) -> Recording:
        """A CSV with the header ``t, q1..qn, u1..un`` (optionally ``dq1..dqn``)."""
        from ..io import readers

        path = Path(path)
        header, rows = readers.read_csv(path, "a CSV with the header t, q1..qn, u1..un")
        if "t" not in header:
            raise InputError(f"{path}: header: column t is missing (expected t, q1..qn, u1..un)")
        n = sum(1 for h in header if h.startswith("q") and h[1:].isdigit())
        if n == 0:
            raise InputError(f"{path}: header: no columns q1..qn")
        has_dq = any(h.startswith("dq") for h in header)
        want = _columns(n, has_dq)
        missing = [w for w in want if w not in header]
        if missing:
            raise InputError(f"{path}: header: missing columns {', '.join(missing)}")
        idx = [header.index(w) for w in want]
        data = np.empty((len(rows), len(want)))
        for r, row in enumerate(rows, start=2):
            for c, i in enumerate(idx):
                try:
                    data[r - 2, c] = float(row[i])
                except ValueError:
                    raise InputError(
                        f"{path}: line {r}: {want[c]}: expected a number, got {row[i]!r}"
                    ) from None
        t, q, u = data[:, 0], data[:, 1 : 1 + n], data[:, 1 + n : 1 + 2 * n]
        dq = data[:, 1 + 2 * n :] if has_dq else None
        return cls.from_arrays(t, q, u, dq, source=str(path))

    @classmethod
    def from_run(cls, directory) -> Recording:
        """A run saved by ``manipctl run``, ``manipctl hw run`` or ``SimResult.save``
        (its t, q, dq, u). Where a hardware run missed cycles, its t steps by whole
        periods: the missing samples are filled in (q and dq linear, u held, as the
        arm holds the last torque it was sent), and ``filled`` counts them."""
        from ..simulate.results import SimResult

        r = SimResult.load(directory)
        t, q, u, dq, filled = _fill_missed(r.t, r.q, r.u, r.dq)
        rec = cls.from_arrays(t, q, u, dq, source=str(directory))
        return replace(rec, filled=filled) if filled else rec

    @classmethod
    def load(cls, path) -> Recording:
        """A CSV file or a saved run's folder."""
        p = Path(path)
        if p.is_dir():
            return cls.from_run(p)
        if not p.exists():
            raise InputError(f"{path}: no such file or run folder")
        return cls.from_csv(p)

    def to_csv(self, path) -> None:
        """Write ``t, q1..qn, u1..un`` (and ``dq1..dqn``) with 17 significant digits."""
        cols = [self.t[:, None], self.q, self.u] + ([self.dq] if self.dq is not None else [])
        head = _columns(self.n, self.dq is not None)
        np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(head), comments="",
                   fmt="%.17g")  # fmt: skip


def simulate_experiment(
    robot,
    trajectory,
    *,
    t_final: float = 20.0,
    rate_hz: float = 1000.0,
    torque_noise: float = 0.005,
    quantization: float = 2.0**-16,
    seed: int = 0,
) -> tuple[Recording, Recording]:
    """An identification experiment in simulation: the true ``robot`` tracks
    ``trajectory`` (a FourierTrajectory or a Reference) under Slotine-Li with its
    exact model (so it tracks from the trajectory's start; with the arm's Coulomb and
    rotor columns where it has them), sampled at ``rate_hz``.

    Returns (measured, exact): ``measured`` has Gaussian torque noise of
    ``torque_noise`` times each joint's RMS torque and encoder quantization of
    ``quantization`` rad; ``exact`` is what the simulator produced. No dq is given.
    The law runs in continuous time, so each sample's torque is the one acting at
    that instant (data from a digital controller lags by half a period: shift it).
    """
    from ..control import SlotineLi
    from ..simulate import simulate

    ref = trajectory.reference() if isinstance(trajectory, FourierTrajectory) else trajectory
    r0 = ref(0.0)
    n = robot.n
    # gains scaled by the arm's own inertia: about 20 rad/s of bandwidth on every joint
    Ks = 20.0 * np.diag(robot.inertia(r0[:n]))
    model = robot
    fr = robot.friction if robot.has("friction") else None  # a URDF arm's Coulomb and rotor columns
    if fr is not None and (np.any(fr["coulomb"] > 0) or np.any(fr["armature"] > 0)):
        model = robot.parametrized("standard", friction=bool(np.any(fr["coulomb"] > 0)),
                                   armature=bool(np.any(fr["armature"] > 0)))  # fmt: skip
    ctrl = SlotineLi(model, Ks=np.diag(Ks), lam=20.0, L=1e-6, theta_hat0=model.dynamic_params)
    # continuous control (adaptive steps), sampled at rate_hz: u(t_k) is the torque at
    # t_k itself; a zero-order hold would lag the recorded torque by half a sample
    res = simulate(robot, ctrl, ref, q0=r0[:n], dq0=r0[n : 2 * n], t_final=t_final,
                   dt_out=1.0 / rate_hz, name="experiment")  # fmt: skip
    if res.status != "ok":
        raise InputError(f"experiment: the simulation ended with {res.status}: {res.message}")
    exact = Recording.from_arrays(res.t, res.q, res.u, res.dq, source="simulated")
    rng = np.random.default_rng(seed)
    rms = np.sqrt(np.mean(res.u**2, axis=0))
    u = res.u + rng.standard_normal(res.u.shape) * torque_noise * rms
    q = np.round(res.q / quantization) * quantization if quantization > 0 else res.q
    return Recording.from_arrays(res.t, q, u, None, source="simulated, noisy"), exact


