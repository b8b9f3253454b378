"""Identify a real arm's dynamic parameters from recorded data.

The pipeline engineers run before they trust a model (Swevers et al. 1997;
Gautier 1990; Wensing et al. 2017), on the same regressor the adaptive laws use
(Eq. 45: ``Y(q, dq, dq, ddq) theta = M ddq + C dq + D dq + g``):

1. **Excitation** (:func:`design_excitation`): a finite Fourier series per joint,
   ``q_i(t) = q0_i + sum_l a_il/(l w) sin(l w t) - b_il/(l w) cos(l w t)``, whose
   coefficients minimize the condition number of the stacked *base* regressor,
   scaled per joint into the position, velocity and acceleration limits.
2. **Data** (:class:`Recording`): t, q, u (dq optional), from a saved run, a CSV
   (header ``t, q1..qn, u1..un`` and optionally ``dq1..dqn``) or arrays.
   :func:`simulate_experiment` makes such data in simulation, with torque noise and
   encoder quantization.
3. **Estimation** (:func:`identify`): zero-phase low-pass filtering
   (``scipy.signal.sosfiltfilt``) of q (and u, the same filter), dq and ddq by
   central differences of the filtered signals, decimation to twice the cut-off,
   then the base parameters by weighted least squares (one weight per joint, from
   its residual) with their relative standard deviations and the regressor's
   condition number; and a **physically consistent** estimate: every link's
   pseudo-inertia ``J = [[Sigma, h], [h^T, m]]`` (``Sigma = tr(I)/2 1 - I``) is
   written as ``U U^T`` with U upper triangular and a positive (exponential)
   diagonal (the log-Cholesky parameterization, Rucker & Wensing 2022), so every
   mass is positive and every inertia satisfies the triangle inequalities; it is
   fitted with ``scipy.optimize.least_squares`` to the same weighted data, reduced
   exactly to p_b rows through the QR factor of the weighted base regressor.
4. **Use** (:meth:`Identification.robot`, :func:`load_identified`): a Robot that
   carries the consistent estimate, so any law can take it as its model.

Units: t s, q rad, dq rad/s, ddq rad/s^2, u N m; the standard parameters per body
are Pinocchio's (m, m c (3), I about the joint origin (6)), then one viscous
coefficient per joint (N m s/rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import kernel_types as kt
from .errors import InputError, number

__all__ = [
    "FourierTrajectory",
    "Limits",
    "Excitation",
    "design_excitation",
    "random_excitation",
    "shipped_excitation",
    "Recording",
    "simulate_experiment",
    "Identification",
    "identify",
    "load_identified",
    "STANDARD_NAMES",
]

#: the 10 standard parameters of one body, in the regressor's column order
STANDARD_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


# --- the stacked regressor, compiled -------------------------------------------------
@kt.kernel(
    kt.types.void(
        kt.types.FunctionType(kt.REGRESSOR_SIG), kt.mat, kt.mat, kt.mat, kt.vec, kt.mat
    ),
    cache=True,
)
def _stack(regressor, Q, dQ, ddQ, p, out):
    """out[k n : (k + 1) n] = Y(q_k, dq_k, dq_k, ddq_k) for every sample k."""
    n = Q.shape[1]
    for k in range(Q.shape[0]):
        regressor(Q[k], dQ[k], dQ[k], ddQ[k], p, out[k * n : (k + 1) * n])


def stacked_regressor(robot, q, dq, ddq) -> np.ndarray:
    """The regressors at N samples stacked sample by sample: (N n, p_d).

    ``stacked_regressor(r, q, dq, ddq) @ r.dynamic_params`` is the inverse dynamics
    of every sample, ``u.ravel()`` of the torques that produce ddq at (q, dq).
    """
    q, dq, ddq = (np.ascontiguousarray(a, dtype=float) for a in (q, dq, ddq))
    out = np.empty((q.shape[0] * robot.n, robot.p_d))
    _stack(
        kt.pointer(robot.kernels[kt.REGRESSOR], kt.REGRESSOR_SIG),
        q, dq, ddq, robot.kernel_params(), out,
    )  # fmt: skip
    return out


# --- excitation ---------------------------------------------------------------------
@dataclass(frozen=True)
class FourierTrajectory:
    """A finite Fourier series per joint (Swevers et al. 1997).

    ``q_i(t) = q0_i + sum_{l=1}^{N} a_il / (l w) sin(l w t) - b_il / (l w) cos(l w t)``,
    so ``dq_i = sum a_il cos(l w t) + b_il sin(l w t)``: periodic with period 2 pi / w.

    Attributes
    ----------
    omega : float, the fundamental w (rad/s)
    q0 : (n,) rad
    a, b : (n, N) rad/s
    """

    omega: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray

    @property
    def n(self) -> int:
        return self.q0.shape[0]

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    @property
    def period(self) -> float:
        """2 pi / w (s)."""
        return 2 * math.pi / self.omega

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, dq, ddq), each (len(t), n), at the times t (s)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        wl = self.omega * np.arange(1, self.harmonics + 1)  # (N,)
        s, c = np.sin(np.outer(t, wl)), np.cos(np.outer(t, wl))  # (T, N)
        q = self.q0 + s @ (self.a / wl).T - c @ (self.b / wl).T
        dq = c @ self.a.T + s @ self.b.T
        ddq = (c * wl) @ self.b.T - (s * wl) @ self.a.T
        return q, dq, ddq

    def terms(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The series as the (amp, omega, phase) terms of :class:`manipctl.Reference`."""
        out = []
        for lidx in range(self.harmonics):
            wl = self.omega * (lidx + 1)
            alpha, beta = self.a[:, lidx] / wl, -self.b[:, lidx] / wl  # alpha sin + beta cos
            out.append((np.hypot(alpha, beta), np.full(self.n, wl), np.arctan2(beta, alpha)))
        return out

    def reference(self):
        """The trajectory as a joint-space :class:`manipctl.Reference` (the same kernel
        every scenario uses)."""
        from .references import Reference

        return Reference(self.q0, terms=self.terms(), space="joint", label="excitation")

    def scaled(self, factors) -> FourierTrajectory:
        """The same shape with each joint's coefficients times ``factors`` (n,)."""
        f = np.asarray(factors, dtype=float)[:, None]
        return FourierTrajectory(self.omega, self.q0, self.a * f, self.b * f)


@dataclass(frozen=True)
class Limits:
    """Joint limits an excitation must respect: position (lower, upper) rad,
    velocity magnitude rad/s and acceleration magnitude rad/s^2, each (n,)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def of(cls, robot, velocity=None, acceleration=10.0, margin: float = 0.05) -> Limits:
        """The robot's limits: positions from the URDF (shrunk by ``margin`` of the
        range at each end; +-pi where a joint has none), velocities from the URDF
        unless given, and ``acceleration`` (a URDF states none; default 10 rad/s^2)."""
        n = robot.n
        if robot.has("joint_limits"):
            lo, hi = (np.asarray(v, dtype=float) for v in robot.joint_limits())
        else:
            lo, hi = np.full(n, -math.pi), np.full(n, math.pi)
        lo, hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
        span = hi - lo
        lo, hi = lo + margin * span, hi - margin * span
        if velocity is None:
            velocity = robot.velocity_limits() if robot.has("velocity_limits") else 2.0
        out = cls(
            lo,
            hi,
            _positive("velocity limit", velocity, n),
            _positive("acceleration limit", acceleration, n),
        )
        if not np.all(hi > lo):
            raise InputError("joint limits: expected lower < upper for every joint")
        return out


def _positive(name: str, value, n: int) -> np.ndarray:
    try:
        v = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected one number or {n} numbers, got {value!r}") from None
    if not np.all(np.isfinite(v) & (v > 0)):
        raise InputError(f"{name}: expected positive numbers, got {value!r}")
    return v


def _limits_grid(period: float, harmonics: int) -> np.ndarray:
    """Where the limits are checked: 128 points per cycle of the highest harmonic,
    so a peak between two points is missed by at most 1 - cos(pi / 128) = 3e-4 of it."""
    return np.linspace(0.0, period, 128 * harmonics, endpoint=False)


def _fit_limits(traj: FourierTrajectory, limits: Limits, grid: np.ndarray) -> FourierTrajectory:
    """Each joint's coefficients scaled so the trajectory (about its q0, which must lie
    inside the limits) touches its tightest limit on ``grid`` (one period) and stays
    inside the others."""
    q, dq, ddq = traj.evaluate(grid)
    d = q - traj.q0
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.minimum.reduce(
            [
                (limits.upper - traj.q0) / d.max(0),
                (traj.q0 - limits.lower) / (-d).max(0),
                limits.velocity / np.abs(dq).max(0),
                limits.acceleration / np.abs(ddq).max(0),
            ]
        )
    return traj.scaled(np.where(np.isfinite(f) & (f > 0), f, 0.0))


@dataclass(frozen=True)
class Excitation:
    """A designed excitation: the trajectory, its limits, and the condition numbers
    of the stacked base regressor (over ``samples`` points of one period) for it and
    for random Fourier trajectories with the same limits (the same run)."""

    trajectory: FourierTrajectory
    limits: Limits
    cond: float
    random_cond: np.ndarray
    samples: int
    iterations: int
    robot: str = ""

    @property
    def improvement(self) -> float:
        """median(random_cond) / cond."""
        return float(np.median(self.random_cond) / self.cond)

    def toml(self) -> str:
        """The trajectory as a scenario's ``[reference]`` table (kind "trig"), with the
        design in an ``[excitation]`` table (a scenario reads it with
        ``[reference] kind = "file"``, ``path = "traj.toml"``)."""
        tr = self.trajectory
        start = tr.evaluate(0.0)

        def arr(v):
            return "[" + ", ".join(repr(float(x)) for x in v) + "]"

        lines = [
            "# An excitation trajectory designed by manipctl excite: a finite Fourier series",
            "# per joint (Swevers et al. 1997) that minimizes the condition number of the",
            "# stacked base regressor within the joint limits below.",
            "[excitation]",
            f'robot = "{self.robot}"',
            f"omega = {tr.omega!r}  # rad/s, the fundamental (period {tr.period:.6g} s)",
            f"harmonics = {tr.harmonics}",
            f"cond = {float(self.cond)!r}  # over {self.samples} points of one period",
            f"random_cond_median = {float(np.median(self.random_cond))!r}",
            "# the state on the trajectory at t = 0 (a scenario's [initial] q0, dq0):",
            f"q_start = {arr(start[0][0])}  # rad",
            f"dq_start = {arr(start[1][0])}  # rad/s",
            f"a = [{', '.join(arr(r) for r in tr.a)}]  # rad/s, (n, N)",
            f"b = [{', '.join(arr(r) for r in tr.b)}]",
            f"lower = {arr(self.limits.lower)}  # rad",
            f"upper = {arr(self.limits.upper)}",
            f"velocity = {arr(self.limits.velocity)}  # rad/s",
            f"acceleration = {arr(self.limits.acceleration)}  # rad/s^2",
            "",
            "[reference]",
            'kind = "trig"',
            f"offset = {arr(tr.q0)}  # rad",
            "terms = [",
        ]
        for amp, om, ph in tr.terms():
            lines.append(f"  {{ amp = {arr(amp)}, omega = {arr(om)}, phase = {arr(ph)} }},")
        lines.append("]")
        return "\n".join(lines) + "\n"

    @classmethod
    def read(cls, path) -> FourierTrajectory:
        """The trajectory of a file that :meth:`toml` wrote."""
        from .scenarios import read_toml

        doc = read_toml(Path(path))
        ex = doc.get("excitation")
        ref = doc.get("reference", {})
        if not isinstance(ex, dict) or "a" not in ex or "b" not in ex or "omega" not in ex:
            raise InputError(f"{path}: expected an [excitation] table with omega, a and b")
        a, b = np.asarray(ex["a"], float), np.asarray(ex["b"], float)
        q0 = np.asarray(ref.get("offset", []), float)
        if a.ndim != 2 or a.shape != b.shape or q0.shape != (a.shape[0],):
            raise InputError(f"{path}: excitation.a, .b and reference.offset disagree in shape")
        return FourierTrajectory(float(ex["omega"]), q0, a, b)


def shipped_excitation(name: str) -> FourierTrajectory:
    """The excitation shipped for an example robot ("panda", "ur5"): what
    ``manipctl excite --robot NAME`` writes with its defaults (seed 0)."""
    from importlib import resources

    path = Path(str(resources.files("manipctl") / "excitations" / f"{name}.toml"))
    if not path.is_file():
        raise InputError(f"excitation: none shipped for {name!r} (write one with manipctl excite)")
    return Excitation.read(path)


def _random_coefficients(rng, n: int, harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.standard_normal((n, harmonics)), rng.standard_normal((n, harmonics))


def design_excitation(
    robot,
    *,
    harmonics: int = 5,
    period: float = 10.0,
    limits: Limits | None = None,
    samples: int = 60,
    iterations: int = 30,
    starts: int = 8,
    random_trials: int = 20,
    seed: int = 0,
    progress=None,
) -> Excitation:
    """An excitation trajectory for ``robot`` (Swevers et al. 1997).

    Minimizes log cond(W) of the base regressor W stacked at ``samples`` points of
    one period (``period`` s, ``harmonics`` terms per joint) over the Fourier
    coefficients, every candidate scaled per joint into ``limits`` (default
    :meth:`Limits.of`): the best of ``starts`` random starts, then L-BFGS-B for
    ``iterations``. ``random_trials`` random series scaled into the same limits give
    the comparison (``Excitation.random_cond``). ``progress(fraction)`` is called
    as the search goes.
    """
    import scipy.optimize

    from .robots.urdf import UrdfRobot

    for name, v in (("harmonics", harmonics), ("samples", samples), ("starts", starts),
                    ("random_trials", random_trials)):  # fmt: skip
        if not isinstance(v, int) or v < 1:
            raise InputError(f"{name}: expected a positive integer, got {v!r}")
    if not (isinstance(iterations, int) and iterations >= 0):
        raise InputError(f"iterations: expected an integer >= 0, got {iterations!r}")
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise InputError(f"period: expected a positive number of seconds, got {period!r}")
    from .readers import check_count

    # the limits grid holds 128 points per harmonic, each of every joint's harmonics
    check_count(128 * harmonics * harmonics * robot.n, "harmonics")
    check_count(samples * robot.n * max(1, len(getattr(robot, "dynamic_params", ()))), "samples")
    limits = Limits.of(robot) if limits is None else limits
    base = robot.with_base_parameters() if isinstance(robot, UrdfRobot) else robot
    n, omega = robot.n, 2 * math.pi / period
    grid = _limits_grid(period, harmonics)
    pts = np.linspace(0.0, period, samples, endpoint=False)
    rng = np.random.default_rng(seed)

    center, room = 0.5 * (limits.lower + limits.upper), 0.5 * (limits.upper - limits.lower)

    def traj_of(x):
        # x = a, b (n N each), then the offsets q0 = centre + room tanh(y) / 2
        m = n * harmonics
        a, b = x[:m].reshape(n, harmonics), x[m : 2 * m].reshape(n, harmonics)
        q0 = center + 0.5 * room * np.tanh(x[2 * m :])
        return _fit_limits(FourierTrajectory(omega, q0, a, b), limits, grid)

    def cond_of(traj):
        W = stacked_regressor(base, *traj.evaluate(pts))
        s = np.linalg.svd(W, compute_uv=False)
        return s[0] / s[-1] if s[-1] > 0 else np.inf

    def objective(x):
        c = cond_of(traj_of(x))
        return math.log(c) if np.isfinite(c) else 1e3

    def draw():
        a, b = _random_coefficients(rng, n, harmonics)
        return np.concatenate([a.ravel(), b.ravel(), np.zeros(n)])

    random_cond = np.array([cond_of(traj_of(draw())) for _ in range(random_trials)])
    starts_x = [draw() for _ in range(starts)]
    x0 = min(starts_x, key=objective)
    done = [0]

    def tick(_xk):
        done[0] += 1
        if progress is not None:
            progress(min(1.0, done[0] / max(iterations, 1)))

    if iterations:
        res = scipy.optimize.minimize(
            objective, x0, method="L-BFGS-B", callback=tick,
            options={"maxiter": iterations, "eps": 1e-6},
        )  # fmt: skip
        x0 = res.x if res.fun <= objective(x0) else x0
    best = traj_of(x0)
    name = Path(robot.info.get("source", "")).stem if isinstance(robot, UrdfRobot) else type(robot).__name__
    return Excitation(best, limits, cond_of(best), random_cond, samples, iterations, name)


def random_excitation(robot, *, harmonics=5, period=10.0, limits=None, seed=0):
    """A random Fourier series scaled into ``limits``: the baseline a designed
    excitation is compared against, and a validation trajectory."""
    from .readers import check_count

    if not isinstance(harmonics, int) or isinstance(harmonics, bool) or harmonics < 1:
        raise InputError(f"harmonics: expected a positive integer, got {harmonics!r}")
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise InputError(f"period: expected a positive number of seconds, got {period!r}")
    check_count(128 * harmonics * harmonics * robot.n, "harmonics")
    limits = Limits.of(robot) if limits is None else limits
    rng = np.random.default_rng(seed)
    a, b = _random_coefficients(rng, robot.n, harmonics)
    center = 0.5 * (limits.lower + limits.upper)
    return _fit_limits(FourierTrajectory(2 * math.pi / period, center, a, b), limits,
                       _limits_grid(period, harmonics))  # fmt: skip


# --- data -----------------------------------------------------------------------------
def _columns(n: int, with_dq: bool) -> list[str]:
    """The CSV header: t, q1..qn, u1..un, then dq1..dqn when recorded."""
    names = ["t", *(f"q{i}" for i in range(1, n + 1)), *(f"u{i}" for i in range(1, n + 1))]
    return names + [f"dq{i}" for i in range(1, n + 1)] if with_dq else names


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
        from . import readers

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
        """A run saved by ``manipctl run`` or ``SimResult.save`` (its t, q, dq, u)."""
        from .results import SimResult

        r = SimResult.load(directory)
        return cls.from_arrays(r.t, r.q, r.u, r.dq, source=str(directory))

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
    exact model (so it tracks from the trajectory's start), sampled at ``rate_hz``.

    Returns (measured, exact): ``measured`` has Gaussian torque noise of
    ``torque_noise`` times each joint's RMS torque and encoder quantization of
    ``quantization`` rad; ``exact`` is what the simulator produced. No dq is given.
    The law runs in continuous time, so each sample's torque is the one acting at
    that instant (data from a digital controller lags by half a period: shift it).
    """
    from .control import SlotineLi
    from .simulate import simulate

    ref = trajectory.reference() if isinstance(trajectory, FourierTrajectory) else trajectory
    r0 = ref(0.0)
    n = robot.n
    # gains scaled by the arm's own inertia: about 20 rad/s of bandwidth on every joint
    Ks = 20.0 * np.diag(robot.inertia(r0[:n]))
    ctrl = SlotineLi(robot, Ks=np.diag(Ks), lam=20.0, L=1e-6, theta_hat0=robot.dynamic_params)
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


# --- estimation -----------------------------------------------------------------------
def _pseudo_inertia(phi10: np.ndarray) -> np.ndarray:
    m, h = phi10[0], phi10[1:4]
    xx, xy, yy, xz, yz, zz = phi10[4:10]
    inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def _from_pseudo_inertia(J: np.ndarray) -> np.ndarray:
    sigma = J[:3, :3]
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array([J[3, 3], *J[:3, 3], inertia[0, 0], inertia[0, 1], inertia[1, 1],
                     inertia[0, 2], inertia[1, 2], inertia[2, 2]])  # fmt: skip


_UPPER = np.triu_indices(4, 1)


def _chol_params(J: np.ndarray) -> np.ndarray:
    """xi (10,) with J = U U^T, U upper triangular, diag(U) = exp(xi[:4])."""
    P = np.eye(4)[::-1]
    L = np.linalg.cholesky(P @ J @ P)
    U = P @ L @ P
    return np.concatenate([np.log(np.diag(U)), U[_UPPER]])


def _phi_link(xi: np.ndarray) -> np.ndarray:
    U = np.zeros((4, 4))
    U[np.diag_indices(4)] = np.exp(xi[:4])
    U[_UPPER] = xi[4:]
    return _from_pseudo_inertia(U @ U.T)


def _phi_link_jacobian(xi: np.ndarray) -> np.ndarray:
    """d phi / d xi (10, 10): J = U U^T, so dJ = dU U^T + U dU^T, and phi is linear in J."""
    U = np.zeros((4, 4))
    U[np.diag_indices(4)] = np.exp(xi[:4])
    U[_UPPER] = xi[4:]
    out = np.empty((10, 10))
    cells = [(i, i) for i in range(4)] + list(zip(*_UPPER, strict=True))
    for k, (a, b) in enumerate(cells):
        dU = np.zeros((4, 4))
        dU[a, b] = U[a, b] if k < 4 else 1.0  # d exp(x) / dx = exp(x)
        dJ = dU @ U.T + U @ dU.T
        out[:, k] = _from_pseudo_inertia(dJ)
    return out


def physically_consistent(phi: np.ndarray, n: int, tol: float = 0.0) -> bool:
    """Every body's pseudo-inertia positive definite (mass > 0, inertia about the
    centre of mass positive definite: the triangle inequalities)."""
    return all(np.linalg.eigvalsh(_pseudo_inertia(phi[10 * j : 10 * j + 10])).min() > tol
               for j in range(n))  # fmt: skip


@dataclass
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    names : the base parameters, each named by the standard parameter whose column
        it keeps (it also carries the dependent ones: ``beta = K theta``)
    beta, std : (p_b,), the weighted-least-squares estimate and its standard deviation
    rel_std : (p_b,), std / abs(beta)
    cond : condition number of the weighted base regressor of the data
    sigma : (n,) N m, each joint's residual standard deviation (its weight is 1/sigma)
    phi : (11 n,) or None, the physically consistent standard parameters
    beta_consistent : (p_b,) or None, K phi
    samples : data samples used (after trimming and decimation)
    settings : the filter and decimation used
    """

    robot: object
    K: np.ndarray
    independent: np.ndarray
    names: list
    beta: np.ndarray
    std: np.ndarray
    rel_std: np.ndarray
    cond: float
    sigma: np.ndarray
    phi: np.ndarray | None
    beta_consistent: np.ndarray | None
    samples: int
    settings: dict = field(default_factory=dict)
    validation: dict | None = None
    validation_series: dict = field(default_factory=dict)

    def base_regressor(self, q, dq, ddq) -> np.ndarray:
        """The base regressor stacked at N samples: (N n, p_b)."""
        return stacked_regressor(self.robot.with_standard_parameters(), q, dq, ddq)[:, self.independent]

    def predict(self, q, dq, ddq, consistent: bool = False) -> np.ndarray:
        """Torque (N, n) N m that the estimate predicts at the samples."""
        beta = self.beta_consistent if consistent else self.beta
        return (self.base_regressor(q, dq, ddq) @ beta).reshape(-1, self.robot.n)

    def robot_model(self):
        """A copy of the robot carrying the physically consistent estimate (every
        kernel: M, C, g, the regressor and the parameters the laws adapt)."""
        if self.phi is None:
            raise InputError("identification: no physically consistent estimate (consistent=False)")
        return self.robot.with_standard_params(self.phi)

    def summary(self) -> dict:
        out = {
            "robot": self.robot.info.get("source", ""),
            "n": self.robot.n,
            "p_b": len(self.beta),
            "cond": self.cond,
            "samples": self.samples,
            "sigma": self.sigma.tolist(),
            "settings": self.settings,
            "base": [
                {"name": nm, "value": float(b), "std": float(s), "rel_std": float(r),
                 **({"consistent": float(c)} if self.beta_consistent is not None else {})}
                for nm, b, s, r, c in zip(self.names, self.beta, self.std, self.rel_std,
                                          self.beta_consistent if self.beta_consistent
                                          is not None else self.beta, strict=True)
            ],  # fmt: skip
        }
        if self.phi is not None:
            out["standard_consistent"] = self.phi.tolist()
        if self.validation is not None:
            out["validation"] = self.validation
        return out

    def save(self, directory) -> Path:
        """Write ``identified.json`` (everything :func:`load_identified` needs)."""
        from .writers import output_folder, write_json

        d = output_folder(directory)
        doc = dict(self.summary(), robot_spec=self.settings.get("robot_spec"),
                   K=self.K.tolist(), independent=self.independent.tolist())  # fmt: skip
        write_json(d / "identified.json", doc)
        return d


def _standard_names(robot) -> list[str]:
    names = [f"{j}.{s}" for j in robot.joint_names for s in STANDARD_NAMES]
    return names + [f"{j}.damping" for j in robot.joint_names]


def derivatives(rec: Recording, cutoff_hz: float = 10.0, order: int = 4):
    """(q, dq, ddq, u) filtered with one zero-phase Butterworth low-pass
    (``sosfiltfilt``), dq and ddq by central differences (``np.gradient``); a
    recorded dq is filtered and differentiated once."""
    import scipy.signal

    dt = rec.dt
    fs = 1.0 / dt
    if not (0 < cutoff_hz < 0.5 * fs):
        raise InputError(
            f"cutoff: expected a frequency between 0 and the Nyquist {0.5 * fs:g} Hz, got {cutoff_hz!r}"
        )
    sos = scipy.signal.butter(order, cutoff_hz, fs=fs, output="sos")
    # sosfiltfilt's default padding: the data must be longer than it
    zeros = min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    padlen = 3 * (2 * len(sos) + 1 - zeros)
    if len(rec.t) <= padlen:
        raise InputError(
            f"{rec.source}: t: the order-{order} zero-phase filter needs more than {padlen} "
            f"samples, got {len(rec.t)}"
        )
    filt = lambda x: scipy.signal.sosfiltfilt(sos, x, axis=0)  # noqa: E731
    q = filt(rec.q)
    dq = filt(rec.dq) if rec.dq is not None else np.gradient(q, dt, axis=0, edge_order=2)
    ddq = np.gradient(dq, dt, axis=0, edge_order=2)
    return q, dq, ddq, filt(rec.u)


def _prepared(rec: Recording, cutoff_hz: float, order: int, trim: float, step: int = 1):
    """(t, q, dq, ddq, u) of ``rec`` filtered and differentiated (:func:`derivatives`),
    ``trim`` s dropped at both ends (the filter's edges), every ``step``-th sample."""
    q, dq, ddq, u = derivatives(rec, cutoff_hz, order)
    edge = int(round(trim / rec.dt))
    if len(rec.t) - 2 * edge < 2:
        raise InputError(
            f"{rec.source}: t: {len(rec.t)} samples ({rec.t[-1] - rec.t[0]:g} s) leave nothing once "
            f"the filter's edges ({trim:g} s at each end) are dropped; expected a longer recording"
        )
    keep = slice(edge, len(rec.t) - edge, step)
    return rec.t[keep], q[keep], dq[keep], ddq[keep], u[keep]


def identify(
    data,
    robot,
    *,
    cutoff_hz: float = 10.0,
    order: int = 4,
    trim: float = 0.5,
    decimate: int | None = None,
    consistent: bool = True,
    validation=None,
    holdout: float = 0.0,
    prior=None,
) -> Identification:
    """Identify ``robot``'s base parameters from ``data`` (a Recording, or a path to
    a CSV or a saved run).

    Parameters
    ----------
    data : Recording or path
    robot : UrdfRobot, whose structure (kinematics, which joints) is trusted and
        whose inertial parameters are the unknowns
    cutoff_hz : the zero-phase low-pass (Hz) applied to q, dq and u
    trim : seconds dropped at each end (the filter's edges)
    decimate : keep every k-th sample after filtering; default fs / (2 cutoff), the
        Nyquist rate of the filtered band, so the residuals are close to independent
        and the standard deviations honest
    consistent : also fit the physically consistent estimate (log-Cholesky)
    validation : a Recording or path; its predicted-against-measured torque error
        goes into ``Identification.validation``
    holdout : a fraction in [0, 0.5): the last part of ``data`` kept out of the fit
        and validated on instead (when no ``validation`` is given)
    prior : (11 n,) standard parameters that start (and weakly regularize) the
        consistent fit; default one 1 kg body with 0.01 kg m^2 per link
    """
    from .robots.urdf import UrdfRobot

    if not isinstance(robot, UrdfRobot):
        raise InputError("robot: identification needs a URDF robot (its regressor and base parameters)")
    rec = data if isinstance(data, Recording) else Recording.load(data)
    if rec.n != robot.n:
        raise InputError(
            f"robot: {robot!r} has {robot.n} joints, the data {rec.source} has {rec.n} (q1..q{rec.n})"
        )
    if not (isinstance(holdout, (int, float)) and 0 <= holdout < 0.5):
        raise InputError(f"holdout: expected a fraction in [0, 0.5), got {holdout!r}")
    cutoff_hz = number("cutoff_hz", cutoff_hz, "a frequency in Hz")
    trim = number("trim", trim, "seconds dropped at each end")
    if trim < 0:
        raise InputError(f"trim: expected seconds >= 0, got {trim}")
    if decimate is not None and (not isinstance(decimate, (int, np.integer)) or isinstance(decimate, bool)
                                 or decimate < 1):  # fmt: skip
        raise InputError(f"decimate: expected a positive integer (keep every k-th sample), got {decimate!r}")
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= 12):
        raise InputError(f"order: expected the filter's order, an integer in 1..12, got {order!r}")
    if holdout > 0 and validation is None:
        cut = int(round((1 - holdout) * len(rec.t)))
        validation = rec.part(slice(cut, None), source=f"{rec.source} (its last "
                              f"{100 * holdout:g} %, held out of the fit)")  # fmt: skip
        rec = rec.part(slice(0, cut))
    full = robot.with_standard_parameters()
    base = full.base_parameters()
    k = decimate if decimate is not None else max(1, int(round(1.0 / (2 * cutoff_hz * rec.dt))))
    _, q, dq, ddq, u = _prepared(rec, cutoff_hz, order, trim, k)
    N, n = q.shape
    if N * n <= base.rank:
        raise InputError(f"data: {N} samples after trimming and decimation; need more than "
                         f"{base.rank / n:.0f} for {base.rank} base parameters")  # fmt: skip
    Wb = stacked_regressor(full, q, dq, ddq)[:, base.independent]
    y = u.ravel()
    # ordinary least squares, then one weight per joint from its residual (Gautier)
    beta0 = np.linalg.lstsq(Wb, y, rcond=None)[0]
    r = (y - Wb @ beta0).reshape(N, n)
    sigma = np.sqrt(np.sum(r**2, axis=0) / max(N - base.rank / n, 1))
    w = np.tile(1.0 / np.maximum(sigma, 1e-12 * np.abs(u).max()), N)
    Ww, yw = Wb * w[:, None], y * w
    Q, R = np.linalg.qr(Ww)
    beta = np.linalg.solve(R, Q.T @ yw)
    res = yw - Ww @ beta
    s2 = float(res @ res) / (N * n - base.rank)
    Rinv = np.linalg.inv(R)
    std = np.sqrt(s2 * np.sum(Rinv**2, axis=1))
    sv = np.linalg.svd(Ww, compute_uv=False)
    names = [_standard_names(robot)[i] for i in base.independent]
    out = Identification(
        robot=robot, K=base.K, independent=base.independent, names=names, beta=beta, std=std,
        rel_std=std / np.maximum(np.abs(beta), 1e-300), cond=float(sv[0] / sv[-1]), sigma=sigma,
        phi=None, beta_consistent=None, samples=N,
        settings={"cutoff_hz": cutoff_hz, "order": order, "trim_s": trim, "decimate": k,
                  "source": rec.source, "robot_spec": robot.spec},
    )  # fmt: skip
    if consistent:
        out.phi = _consistent(R / math.sqrt(s2), beta, base.K, n, prior)
        out.beta_consistent = base.K @ out.phi
    if validation is not None:
        out.validation = validate(out, validation, cutoff_hz=cutoff_hz, order=order, trim=trim)
    return out


def _consistent(A, beta, K, n, prior):
    """Standard parameters phi, every body's pseudo-inertia positive definite,
    minimizing |A (K phi - beta)|^2 (the weighted data residual, to a constant)
    plus a weak pull toward ``prior``."""
    import scipy.optimize

    if prior is None:
        prior = np.concatenate([np.tile([1.0, 0, 0, 0, 0.01, 0, 0.01, 0, 0, 0.01], n),
                                np.zeros(n)])  # fmt: skip
    prior = np.asarray(prior, dtype=float)
    if prior.shape != (11 * n,) or not physically_consistent(prior, n):
        raise InputError(f"prior: expected {11 * n} standard parameters of physical bodies")
    xi0 = np.concatenate([np.concatenate([_chol_params(_pseudo_inertia(prior[10 * j : 10 * j + 10]))
                                          for j in range(n)]),
                          np.sqrt(np.maximum(prior[10 * n :], 0.0))])  # fmt: skip
    lam = 1e-6 * np.linalg.norm(A, 2)  # regularization: only the unidentifiable directions feel it

    def phi_of(xi):
        links = [_phi_link(xi[10 * j : 10 * j + 10]) for j in range(n)]
        return np.concatenate(links + [xi[10 * n :] ** 2])

    def jac_phi(xi):
        D = np.zeros((11 * n, 11 * n))
        for j in range(n):
            D[10 * j : 10 * j + 10, 10 * j : 10 * j + 10] = _phi_link_jacobian(xi[10 * j : 10 * j + 10])
        D[10 * n :, 10 * n :] = np.diag(2 * xi[10 * n :])
        return D

    AK = A @ K

    def resid(xi):
        phi = phi_of(xi)
        return np.concatenate([AK @ phi - A @ beta, lam * (phi - prior)])

    def jac(xi):
        D = jac_phi(xi)
        return np.vstack([AK @ D, lam * D])

    sol = scipy.optimize.least_squares(resid, xi0, jac=jac, method="trf", x_scale="jac",
                                       max_nfev=400, xtol=1e-10, ftol=1e-10)  # fmt: skip
    return phi_of(sol.x)


def validate(ident: Identification, data, *, cutoff_hz=10.0, order=4, trim=0.5) -> dict:
    """Predicted against measured torque on other data: per joint and overall RMS
    error over RMS torque, for the base estimate and the consistent one (the
    series go into ``ident.validation_series``: t, measured, predicted)."""
    rec = data if isinstance(data, Recording) else Recording.load(data)
    if rec.n != ident.robot.n:
        raise InputError(f"validation: the data has {rec.n} joints, the robot {ident.robot.n}")
    t, q, dq, ddq, u = _prepared(rec, cutoff_hz, order, trim)
    out = {"source": rec.source, "samples": int(q.shape[0])}
    rms = np.sqrt(np.mean(u**2, axis=0))
    if not np.all(rms > 0):
        j = int(np.argmin(rms > 0)) + 1
        raise InputError(f"{rec.source}: u{j}: the measured torque is zero over the validation "
                         "samples; a relative error needs torque to compare with")  # fmt: skip
    W = ident.base_regressor(q, dq, ddq)  # once, for both estimates
    predicted = None
    for key, beta in (("base", ident.beta), ("consistent", ident.beta_consistent)):
        if beta is None:
            continue
        predicted = (W @ beta).reshape(u.shape)
        e = predicted - u
        out[key] = {
            "relative_rms_error": float(np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(u**2))),
            "relative_rms_error_per_joint": (np.sqrt(np.mean(e**2, axis=0)) / rms).tolist(),
        }
    # the series shown: the consistent estimate's where there is one (the last above)
    ident.validation_series = {"t": t, "measured": u, "predicted": predicted}
    return out


def load_identified(directory, robot=None):
    """The Robot that :meth:`Identification.save` (or ``manipctl identify --out``)
    described: ``robot`` (default: the URDF named in the file) carrying the
    physically consistent estimate."""
    path = Path(directory) / "identified.json"
    if not path.is_file():
        raise InputError(f"{directory}: no identified.json (write one with manipctl identify --out)")
    from . import readers

    doc = readers.read_json(path, "identified parameters")
    values = readers.field(doc, "standard_consistent", list, path, "a list of numbers")
    try:
        phi = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: standard_consistent: expected a list of numbers") from None
    if phi.ndim != 1 or not np.all(np.isfinite(phi)):
        raise InputError(f"{path}: standard_consistent: expected a flat list of finite numbers")
    if robot is None:
        from .robots.urdf import UrdfRobot

        spec = doc.get("robot_spec") or {}
        if not isinstance(spec, dict):
            raise InputError(f"{path}: robot_spec: expected an object, got {type(spec).__name__}")
        robot = UrdfRobot.from_spec(spec)
    if phi.shape != (11 * robot.n,):
        raise InputError(f"{path}: standard_consistent: expected {11 * robot.n} numbers for {robot!r}")
    return robot.with_standard_params(phi)
