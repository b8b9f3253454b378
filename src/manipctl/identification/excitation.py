"""Excitation design: a finite Fourier series per joint (Swevers et al. 1997) scaled
into the joint limits, whose coefficients minimize the condition number of the
stacked base regressor."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .regressor import stacked_regressor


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
        from ..references import Reference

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
        from ..scenarios import read_toml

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

    from ..io.readers import check_count
    from ..robots.urdf import UrdfRobot

    _check_series(robot, harmonics, period)
    for name, v in (("samples", samples), ("starts", starts), ("random_trials", random_trials)):
        if not isinstance(v, int) or v < 1:
            raise InputError(f"{name}: expected a positive integer, got {v!r}")
    if not (isinstance(iterations, int) and iterations >= 0):
        raise InputError(f"iterations: expected an integer >= 0, got {iterations!r}")
    check_count(samples * robot.n * max(1, len(getattr(robot, "dynamic_params", ()))), "samples")
    limits = Limits.of(robot) if limits is None else limits
    base = robot.parametrized("base") if isinstance(robot, UrdfRobot) else robot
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


def _check_series(robot, harmonics, period) -> None:
    """A Fourier series' settings (design_excitation and random_excitation): a
    positive integer of harmonics, a positive period, and the limits grid (128
    points per harmonic, each of every joint's harmonics) within check_count's limit."""
    from ..io.readers import check_count

    if not isinstance(harmonics, int) or isinstance(harmonics, bool) or harmonics < 1:
        raise InputError(f"harmonics: expected a positive integer, got {harmonics!r}")
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise InputError(f"period: expected a positive number of seconds, got {period!r}")
    check_count(128 * harmonics * harmonics * robot.n, "harmonics")


def random_excitation(robot, *, harmonics=5, period=10.0, limits=None, seed=0):
    """A random Fourier series scaled into ``limits``: the baseline a designed
    excitation is compared against, and a validation trajectory."""
    _check_series(robot, harmonics, period)
    limits = Limits.of(robot) if limits is None else limits
    rng = np.random.default_rng(seed)
    a, b = _random_coefficients(rng, robot.n, harmonics)
    center = 0.5 * (limits.lower + limits.upper)
    return _fit_limits(FourierTrajectory(2 * math.pi / period, center, a, b), limits,
                       _limits_grid(period, harmonics))  # fmt: skip


