"""The claims of scenarios.md as numbers: one class per claim kind.

A ``[[claims]]`` table of a scenario file is one of the classes below, chosen by
its ``kind`` key; each holds its parameters (validated with the rest of the file)
and its :meth:`Claim.evaluate`, which returns a record ``{kind, passed, value,
threshold, ...}``. ``passed`` is None for a claim the run was too short to decide
(see :meth:`Claim.beyond`), which neither holds nor fails.

Error norms are ``|q - q_d|`` (rad) for joint-space laws and ``|x - x_d|`` (m)
for task-space laws.
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from .. import metrics
from ..analysis import setpoint_offset
from ..io.filemodel import FileModel, NonNegative, Number, Positive, Text, Window, fail, tagged
from ..simulate.results import SimResult

#: metrics that a ``versus`` claim can use: every metric of :mod:`manipctl.metrics`
METRICS = metrics.METRICS
#: the estimate's convergence time (the parameters_converge claim reads it)
convergence_time = metrics.convergence_time


def _selection(result: SimResult, window) -> np.ndarray | None:
    """The samples of the run in [start, end], or None if the run ended first."""
    b = window[1]
    if result.status != "ok" or result.t[-1] < b - 1e-9 * max(1.0, b):
        return None
    return metrics.window_mask(result.t, window)


def _window(result: SimResult, window) -> np.ndarray | None:
    """The error norms of the samples in [start, end], or None if the run ended first."""
    sel = _selection(result, window)
    return None if sel is None else np.linalg.norm(result.error[sel], axis=1)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2)))


def _statistic(e: np.ndarray, statistic: str) -> float:
    """``max`` or ``rms`` of the samples e."""
    return float(e.max()) if statistic == "max" else _rms(e)


class Claim(FileModel):
    """One claim of a scenario: its ``kind``, an optional ``name`` (the key of its
    record in metrics.json; default: the kind) and its parameters."""

    kind: str
    name: Text | None = Field(None, description="the claim's label (default: its kind)")
    #: whether the claim reads the end of the scenario's own run (its t_final)
    at_end: ClassVar[bool] = False
    #: whether the claim reads the continuous loop a digital run stands for, which the
    #: runner then simulates and passes in ``others[CONTINUOUS]``
    needs_continuous: ClassVar[bool] = False

    @property
    def label(self) -> str:
        return self.name or self.kind

    def needed_time(self, scenario) -> float | None:
        """The latest time (s) the claim reads, or None when any run length decides
        it (status, V, bounds). A claim with a ``window`` reads up to its end: a
        shorter run leaves it not evaluated (:meth:`beyond`), whatever its kind."""
        if self.at_end:
            return float(scenario.sim["t_final"])
        ends = [w[1] for w in (getattr(self, "window", None), getattr(self, "than", None)) if w]
        return float(max(ends)) if ends else None

    def beyond(self, scenario, result: SimResult) -> dict | None:
        """The record of a claim that a completed but shorter run (``--t-final``)
        cannot decide: ``passed`` None and why; None when the run reaches it."""
        need = self.needed_time(scenario)
        end = float(result.t[-1])
        if need is None or result.status != "ok" or end >= need - 1e-9 * max(1.0, need):
            return None
        return {
            "kind": self.kind,
            "value": None,
            "threshold": getattr(self, "threshold", None),
            "passed": None,
            "note": f"not evaluated: the run ends at {end:g} s, the claim needs {need:g} s",
        }

    def record(self, scenario, result: SimResult, others: dict) -> dict:
        """:meth:`beyond` if the run is too short, else :meth:`evaluate`."""
        return self.beyond(scenario, result) or self.evaluate(scenario, result, others)

    def evaluate(self, scenario, result: SimResult, others: dict) -> dict:
        """``{kind, passed, value, threshold, ...}``; ``others`` maps the names of
        other scenarios (``versus``) to their results."""
        raise NotImplementedError

    def _out(self, **fields) -> dict:
        return {"kind": self.kind, **fields}

    def _undecided(self, threshold, note: str, **fields) -> dict:
        """A claim the run cannot decide: no value, not passed, and why."""
        return self._out(**fields, value=None, threshold=threshold, passed=False, note=note)


class StatusOk(Claim):
    """The run completed without diverging."""

    kind: Literal["status_ok"]

    def evaluate(self, scenario, result, others):
        return self._out(value=result.status, threshold="ok", passed=result.status == "ok")


class ErrorBelow(Claim):
    """The error norm at time ``at`` (default: the end of the run) is below ``threshold``."""

    kind: Literal["error_below"]
    threshold: Positive = Field(description="the bound on the error norm (rad or m)")
    at: NonNegative | None = Field(None, description="the time (s); default: t_final")

    def needed_time(self, scenario):
        return float(self.at if self.at is not None else scenario.sim["t_final"])

    def evaluate(self, scenario, result, others):
        at = self.needed_time(scenario)
        idx = np.nonzero(np.abs(result.t - at) <= 1e-9 * max(1.0, at))[0]
        if result.status != "ok" or idx.size == 0:
            return self._undecided(self.threshold, f"the run has no sample at t = {at:g} s", at=at)
        v = float(np.linalg.norm(result.error[idx[0]]))
        return self._out(at=at, value=v, threshold=self.threshold, passed=v < self.threshold)


class OffsetMatchesRoot(Claim):
    """The final offset equals the root of ``Kp q~ = g^(q_d + q~) - g(q_d + q~)``
    (:func:`manipctl.analysis.setpoint_offset`) to ``threshold`` rad (max over joints)."""

    kind: Literal["offset_matches_root"]
    threshold: Positive = Field(description="the bound on |offset - root| (rad)")
    at_end: ClassVar[bool] = True

    def evaluate(self, scenario, result, others):
        root = setpoint_offset(
            scenario.plant,
            scenario.model,
            scenario.controller().Kp,
            scenario.reference(0.0)[: scenario.plant.n],
            desired_gravity=scenario.law == "pd-desired-gravity",
        )
        offset = result.error[-1]
        v = float(np.abs(offset - root).max())
        return self._out(
            value=v,
            threshold=self.threshold,
            passed=result.ok and v < self.threshold,
            root=root.tolist(),
            offset=offset.tolist(),
        )


def _metric_of(name: str, result) -> float | None:
    """A registered metric of ``result`` (:mod:`manipctl.metrics`) or a number of its
    law's metrics; None where it has neither."""
    if name in metrics.names():
        return metrics.value(name, result)
    v = result.metrics.get(name)
    return None if isinstance(v, bool) or not isinstance(v, (int, float)) else float(v)


class Versus(Claim):
    """``metric(this) relation factor * metric(other)``, where ``other`` is another
    scenario run with the same overrides. (Its first name, ``compare``, is still read,
    with a notice: ``manipctl compare`` is another idea, several laws on one task.)"""

    kind: Literal["versus"]
    metric: Literal[metrics.names()] | None = Field(
        None, description=f"a metric of manipctl.metrics: one of {', '.join(metrics.names())}"
    )
    law_metric: Text | None = Field(
        None, description="instead of metric: a number of the law's own in metrics.json (e.g. a pose "
        "law's rms_position_error_mm_last_5s)"
    )
    other: Text = Field(description="the other scenario (a file beside this one or a built-in)")
    relation: Literal["<", ">"] = Field(description="'<' or '>'")
    factor: Positive = Field(1.0, description="the factor on the other's metric")
    at_end: ClassVar[bool] = True

    @model_validator(mode="after")
    def _one_metric(self):
        if (self.metric is None) == (self.law_metric is None):
            raise fail("metric", "expected exactly one of metric (a metric of manipctl.metrics) or "
                       "law_metric (a number of the law's metrics.json)")  # fmt: skip
        return self

    def evaluate(self, scenario, result, others):
        other = others.get(self.other)
        name = self.metric or self.law_metric
        if other is None:
            return self._undecided(None, f"{self.other} was not run", metric=name)
        a, b = _metric_of(name, result), _metric_of(name, other)
        if a is None or b is None:
            return self._undecided(None, f"no number {name!r} in the metrics of "
                                   f"{'this run' if a is None else self.other}", metric=name)  # fmt: skip
        b *= self.factor
        passed = a < b if self.relation == "<" else a > b
        return self._out(
            value=a,
            threshold=b,
            relation=self.relation,
            other=self.other,
            metric=name,
            passed=bool(passed and result.ok and other.ok),
        )


class LyapunovNonincreasing(Claim):
    """V never rises between samples by more than ``relative_tolerance * V(0)``; in
    a run of segments (a payload picked up) only within each, V's truth changing
    where the next begins."""

    kind: Literal["lyapunov_nonincreasing"]
    relative_tolerance: Positive = Field(1e-6, description="the allowed rise, relative to V(0)")

    def evaluate(self, scenario, result, others):
        if result.V is None:
            return self._undecided(None, "the law has no V")
        tol = self.relative_tolerance * abs(float(result.V[0]))
        rises = np.diff(result.V)
        for start in result.info.get("segment_starts", []):  # sample indices where a segment begins
            rises[int(start) - 1] = 0.0
        v = float(max(rises.max(initial=0.0), 0.0))
        return self._out(value=v, threshold=tol, passed=bool(v <= tol))


class ErrorWindow(Claim):
    """The ``statistic`` (``max`` or ``rms``) of the error norm over the samples in
    ``window = [start, end]`` s is below ``threshold``."""

    kind: Literal["error_window"]
    window: Window = Field(description="[start, end] s")
    threshold: Positive = Field(description="the bound on the statistic (rad or m)")
    statistic: Literal["max", "rms"] = Field("max", description="'max' or 'rms'")

    def needed_time(self, scenario):
        return float(self.window[1])

    def evaluate(self, scenario, result, others):
        e = _window(result, self.window)
        fields = dict(window=self.window, statistic=self.statistic, relation="<")
        if e is None:
            return self._undecided(self.threshold, "the run ended before the window", **fields)
        v = _statistic(e, self.statistic)
        return self._out(**fields, value=v, threshold=self.threshold, passed=v < self.threshold)


class ErrorShrinks(Claim):
    """The RMS error norm over ``window`` is below the RMS over the earlier window ``than``."""

    kind: Literal["error_shrinks"]
    window: Window = Field(description="the later [start, end] s")
    than: Window = Field(description="the earlier [start, end] s")

    def needed_time(self, scenario):
        return float(max(self.window[1], self.than[1]))

    def evaluate(self, scenario, result, others):
        late, early = _window(result, self.window), _window(result, self.than)
        fields = dict(window=self.window, than=self.than, relation="<")
        if late is None or early is None:
            return self._undecided(None, "the run ended before the window", **fields)
        v, thr = _rms(late), _rms(early)
        return self._out(**fields, value=v, threshold=thr, passed=v < thr)


class SteadyStateBelow(Claim):
    """The largest error norm over the last 10 % of the run (the
    ``steady_state_error`` metric) is below ``threshold``."""

    kind: Literal["steady_state_below"]
    threshold: Positive = Field(description="the bound on the error norm (rad or m)")
    at_end: ClassVar[bool] = True

    def evaluate(self, scenario, result, others):
        v = result.metrics["steady_state_error"]
        passed = bool(result.ok and v < self.threshold)
        return self._out(value=v, threshold=self.threshold, relation="<", passed=passed)


class ParametersConverge(Claim):
    """Every entry of the adaptive estimate ends within ``threshold`` (a fraction)
    of the true parameter; with ``relation = ">"`` the claim is the opposite (some
    entry ends farther than that: Remark 5)."""

    kind: Literal["parameters_converge"]
    threshold: Positive = Field(description="the relative error of every entry (a fraction)")
    relation: Literal["<", ">"] = Field("<", description="'<' (converge) or '>' (do not)")
    entries: list[Annotated[int, Field(strict=True, ge=0)]] | None = Field(
        None, description="only these entries of the estimate (0-based; default every one)")
    at_end: ClassVar[bool] = True

    def evaluate(self, scenario, result, others):
        rel = result.metrics.get("parameter_error_relative_max_final")
        if rel is None:
            return self._undecided(self.threshold, "the law has no parameter estimate")
        if self.entries is not None:
            each = result.metrics["parameter_error_relative_final"]
            if max(self.entries) >= len(each):
                return self._undecided(self.threshold, f"the estimate has {len(each)} entries")
            rel = float(max(each[i] for i in self.entries))
        below = rel < self.threshold
        passed = bool(result.ok and (below if self.relation == "<" else not below))
        return self._out(value=rel, threshold=self.threshold, relation=self.relation, passed=passed)


class ParametersConvergeBy(Claim):
    """Every entry of the adaptive estimate is within ``threshold`` (a fraction) of
    its true value from some time on, and that time is before ``before`` s; the
    record's value is the time."""

    kind: Literal["parameters_converge_by"]
    threshold: Positive = Field(description="the relative error of every entry (a fraction)")
    before: Positive = Field(description="the time (s) by which the estimate must settle")

    def needed_time(self, scenario):
        return float(scenario.sim["t_final"])

    def evaluate(self, scenario, result, others):
        t = convergence_time(result, self.threshold)
        if np.isnan(t):
            return self._undecided(self.before, "the law has no parameter estimate")
        return self._out(value=t if np.isfinite(t) else "never", threshold=self.before,
                         relation="<", within=self.threshold,
                         passed=bool(result.ok and t < self.before))  # fmt: skip


class EstimateWithinBounds(Claim):
    """The estimate stays inside the projection bounds at every sample."""

    kind: Literal["estimate_within_bounds"]

    def evaluate(self, scenario, result, others):
        inside = result.metrics.get("projection_inside_bounds")
        if inside is None:
            return self._undecided(None, "the law has no projection")
        return self._out(
            value="inside" if inside else "outside",
            threshold="inside",
            relation="=",
            passed=bool(inside),
        )


class Diverges(Claim):
    """The run does not hold: it ends early (diverged, singular, ...), or its largest
    error over ``window`` exceeds ``threshold``. A scenario with this claim shows a
    failure on purpose (e.g. a sensor without its filter), so its ending early is
    not itself a failure."""

    kind: Literal["diverges"]
    window: Window = Field(description="[start, end] s")
    threshold: Positive = Field(description="the error norm it exceeds (rad or m)")

    def evaluate(self, scenario, result, others):
        fields = dict(window=self.window, relation=">")
        if result.status != "ok":
            return self._out(**fields, value=result.status, threshold=self.threshold, passed=True)
        e = _window(result, self.window)
        if e is None or e.size == 0:
            return self._undecided(self.threshold, "no samples in the window", **fields)
        v = float(e.max())
        return self._out(**fields, value=v, threshold=self.threshold, passed=v > self.threshold)


class ExternalTorqueEstimated(Claim):
    """The momentum observer (``extra["tau_ext_hat"]`` of a run with
    ``[[plant.disturbance]]`` pulses) estimates each pulse: over its last half, the
    estimate on its joint is within ``within`` of its size (relative); it passes
    ``threshold`` within ``detect_within`` s of the start; and away from the pulses
    (before the first, and from 0.1 s after each ends) no joint's estimate reaches
    ``quiet``. The value is the worst relative error."""

    kind: Literal["external_torque_estimated"]
    within: Positive = Field(0.1, description="relative error of the estimate over each pulse's last half")
    threshold: Positive = Field(1.0, description="the detection threshold on |r| (N m)")
    detect_within: Positive = Field(0.01, description="s from a pulse's start to its detection")
    quiet: Positive = Field(0.5, description="|r| (N m) no joint reaches away from the pulses")

    def evaluate(self, scenario, result, others):
        r = result.extra.get("tau_ext_hat")
        pulses = getattr(scenario, "disturbance", None)
        if r is None or not pulses:
            return self._undecided(self.within, "the run has no disturbance pulses or no observer")
        t = result.t
        away = np.ones(t.shape, dtype=bool)
        worst, delay = 0.0, 0.0
        for j, start, duration, size in pulses:
            away &= (t < start) | (t >= start + duration + 0.1)
            half = (t >= start + duration / 2) & (t < start + duration)
            if not half.any():
                return self._undecided(self.within, "the run ends before a pulse's second half")
            worst = max(worst, float(np.abs(r[half, j] - size).max() / abs(size)))
            over = t[(t >= start) & (np.abs(r[:, j]) > self.threshold)]
            delay = max(delay, float(over[0] - start) if over.size else np.inf)
        quiet = float(np.abs(r[away]).max()) if away.any() else 0.0
        return self._out(value=worst, threshold=self.within, relation="<=", detection_s=delay,
                         quiet_max=quiet, passed=bool(worst <= self.within and delay <= self.detect_within
                                                      and quiet < self.quiet))  # fmt: skip


def _onset(t, f, level):
    """The first time f reaches ``level``, or None."""
    hit = np.flatnonzero(f >= level)
    return float(t[hit[0]]) if hit.size else None


class ContactForce(Claim):
    """The contact force (``extra["normal_force"]``, N, a run on a plant with
    ``[plant.environment]``) settles at ``force``: from ``settle_within`` s after the
    contact's onset (the first sample in contact) to the end of ``window`` (default: the
    run) it stays within ``force +- tolerance``, and after the onset it peaks below
    ``force (1 + overshoot)``. With ``rms``, the RMS of its error over ``window`` is below
    that too. The value is the largest error after the settling time (N)."""

    kind: Literal["contact_force"]
    force: Positive = Field(description="the force it settles at (N)")
    tolerance: Positive = Field(description="the band about it (N)")
    settle_within: Positive = Field(0.5, description="s from the contact's onset to the band")
    overshoot: Positive = Field(0.3, description="the largest peak over force, relative")
    rms: Positive | None = Field(None, description="the largest RMS error over the window (N)")
    window: Window | None = Field(None, description="[start, end] s of the band (default: onset to the end)")

    def evaluate(self, scenario, result, others):
        f, pen = result.extra.get("normal_force"), result.extra.get("penetration")
        if f is None:
            return self._undecided(self.tolerance, "the run has no environment")
        t = result.t
        onset = _onset(t, pen, 1e-12)
        if onset is None:
            return self._out(value=np.inf, threshold=self.tolerance, relation="<=", onset_s=None, passed=False,
                             reason="the arm never touched the environment")  # fmt: skip
        a, b = (onset + self.settle_within, t[-1]) if self.window is None else self.window
        a = max(a, onset + self.settle_within)
        band = (t >= a - 1e-12) & (t <= b + 1e-12)
        if not band.any():
            return self._undecided(self.tolerance, "no samples after the settling time")
        err = np.abs(f[band] - self.force)
        peak = float(f[t >= onset].max())
        rms = float(np.sqrt(np.mean((f[band] - self.force) ** 2)))
        ok = err.max() <= self.tolerance and peak < self.force * (1 + self.overshoot)
        if self.rms is not None:
            ok = ok and rms < self.rms
        return self._out(value=float(err.max()), threshold=self.tolerance, relation="<=", onset_s=onset,
                         peak_n=peak, overshoot=peak / self.force - 1.0, rms_n=rms, passed=bool(ok))  # fmt: skip


class WrenchEstimated(Claim):
    """A force estimate (``extra[estimate]``, default ``force_hat``, the force law's
    observer's; ``wrench_hat``, the hardware loop's observer's, its first three columns)
    follows the true force (``extra[truth]``, default ``contact_force``; ``push_force``,
    the pushes'): over ``window`` its error is within ``within`` of the true force's
    norm (relative, at every sample), and at the onset its part along the true force
    reaches ``level`` N at most ``onset_within`` s after the true force's norm does. The
    value is the worst relative error."""

    kind: Literal["wrench_estimated"]
    window: Window = Field(description="[start, end] s of steady contact")
    within: Positive = Field(0.1, description="relative error in steady contact")
    onset_within: Positive = Field(0.02, description="s the estimate's onset may lag the true one")
    level: Positive = Field(1.0, description="the force (N) that marks the onset")
    estimate: Literal["force_hat", "wrench_hat"] = Field("force_hat", description="the estimate's record")
    truth: Literal["contact_force", "push_force"] = Field("contact_force", description="the true force's record")

    def evaluate(self, scenario, result, others):
        F, Fh = result.extra.get(self.truth), result.extra.get(self.estimate)
        if F is None or Fh is None:
            return self._undecided(self.within, f"the run has no {self.truth} or no {self.estimate}")
        Fh = Fh[:, :3]
        fn = np.linalg.norm(F, axis=1)
        sel = _selection(result, self.window)
        if sel is None or not sel.any():
            return self._undecided(self.within, "the run ends before the window")
        norm = np.linalg.norm(F[sel], axis=1)
        if not np.all(norm > 0):
            return self._out(value=np.inf, threshold=self.within, relation="<=", passed=False,
                             reason="not in contact throughout the window")  # fmt: skip
        worst = float((np.linalg.norm(Fh[sel] - F[sel], axis=1) / norm).max())
        n = F / np.maximum(fn, 1e-300)[:, None]  # the true force's direction
        t_true = _onset(result.t, fn, self.level)
        t_hat = _onset(result.t, np.einsum("ij,ij->i", Fh, np.nan_to_num(n)), self.level)
        lag = np.inf if t_true is None or t_hat is None else t_hat - t_true
        return self._out(value=worst, threshold=self.within, relation="<=", onset_lag_s=lag,
                         passed=bool(worst <= self.within and lag <= self.onset_within))  # fmt: skip


class ContactLoss(Claim):
    """Where the contact is lost for good (the first sample after which the contact point
    never touches the environment again, ``extra["penetration"]``), the contact point
    then goes less than ``travel`` (m) past the surface: its largest displacement from
    where it was at the loss against the surface's last outward normal (what a force
    task pushing into a surface that ends does: the fall past a table's edge), to the
    end of the run; or (``at_least``) at least that far, the claim of a run that shows
    what happens without a safeguard. The value is that distance; ``distance_m`` the
    whole travel (with the motion the reference commands)."""

    kind: Literal["contact_loss"]
    travel: Positive | None = Field(None, description="the largest travel after the contact is lost (m)")
    at_least: Positive | None = Field(None, description="instead: the least travel (m)")
    at_end: ClassVar[bool] = True

    @model_validator(mode="after")
    def _one_bound(self):
        if (self.travel is None) == (self.at_least is None):
            raise fail("contact_loss", "expected exactly one of travel or at_least")
        return self

    def evaluate(self, scenario, result, others):
        pen, X, N = (result.extra.get(k) for k in ("penetration", "contact_point", "contact_normal"))
        bound, relation = (self.travel, "<") if self.travel is not None else (self.at_least, ">=")
        if pen is None:
            return self._undecided(bound, "the run has no environment")
        touching = np.flatnonzero(pen > 0)
        if touching.size == 0 or touching[-1] == pen.size - 1:
            return self._out(value=None, threshold=bound, relation=relation, passed=False,
                             note="the contact is never lost" if touching.size else "never in contact")  # fmt: skip
        i = int(touching[-1]) + 1
        n = N[i - 1]  # the normal at the last sample in contact
        past = float(np.max((X[i] - X[i:]) @ n))
        ok = past < bound if self.travel is not None else past >= bound
        return self._out(value=past, threshold=bound, relation=relation, lost_at_s=float(result.t[i]),
                         distance_m=float(np.linalg.norm(X[i:] - X[i], axis=1).max()), passed=bool(ok))  # fmt: skip


class TankBooks(Claim):
    """An energy tank's books balance and it keeps its floor: at every sample, the energy
    it holds (``extra["tank_energy"]``, J) equals its initial energy less the energy it
    gave (the integral of ``extra["tank_power"]``, W, by the trapezoid rule over the
    samples) within ``tolerance`` J, and it never goes below ``floor`` J (default: the
    law's ``tank_floor``). The value is the largest imbalance."""

    kind: Literal["tank_books"]
    tolerance: Positive = Field(1e-3, description="the largest imbalance (J)")
    floor: Number | None = Field(None, description="the floor (J; default the law's tank_floor)")

    def evaluate(self, scenario, result, others):
        E, P = result.extra.get("tank_energy"), result.extra.get("tank_power")
        if E is None or P is None:
            return self._undecided(self.tolerance, "the run has no energy tank")
        t = result.t
        given = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(t))])
        imbalance = float(np.abs(E - (E[0] - given)).max())
        floor = result.metrics.get("tank_floor_j") if self.floor is None else float(self.floor)
        lowest = float(E.min())
        kept = floor is None or lowest >= floor - 1e-9
        return self._out(value=imbalance, threshold=self.tolerance, relation="<=", tank_min_j=lowest,
                         floor_j=floor, given_j=float(given[-1]), passed=bool(imbalance <= self.tolerance and kept))


#: the key of ``others`` under which the runner passes a claim the continuous loop a
#: digital run stands for (:attr:`Claim.needs_continuous`; manipctl.scenarios.runner.continuous_twin)
CONTINUOUS = "@continuous"


class MatchesContinuous(Claim):
    """A digital controller's run (``mode = "zoh"``) stays within ``threshold`` (rad,
    max over joints and samples) of the continuous loop it stands for: the same
    scenario simulated with ``mode = "adaptive"`` at its default tolerances, which the
    runner simulates and passes in ``others[CONTINUOUS]`` (claims are data: they
    never run a simulation themselves). The value is that largest difference."""

    kind: Literal["matches_continuous"]
    threshold: Positive = Field(description="the largest |q - q_continuous| (rad)")
    at_end: ClassVar[bool] = True
    needs_continuous: ClassVar[bool] = True

    def evaluate(self, scenario, result, others):
        if result.status != "ok":
            return self._undecided(self.threshold, f"the run ended {result.status}")
        cont = others.get(CONTINUOUS)
        if cont is None:
            return self._undecided(self.threshold, "the continuous loop was not run")
        if cont.status != "ok" or cont.t.shape != result.t.shape:
            return self._undecided(self.threshold, f"the continuous run ended {cont.status}")
        v = float(np.abs(result.q - cont.q).max())
        return self._out(value=v, threshold=self.threshold, relation="<=",
                         passed=bool(v <= self.threshold))  # fmt: skip


class PoseErrorWindow(Claim):
    """A pose law's run: the ``statistic`` (``max`` or ``rms``) over ``window = [start,
    end]`` s of the frame's position error norm is below ``position_mm`` and of its
    orientation error angle below ``orientation_deg`` (``extra["pose_error"]``: the true
    frame against the reference, whatever error the law feeds back). The value is the
    pair [mm, deg]."""

    kind: Literal["pose_error_window"]
    window: Window = Field(description="[start, end] s")
    position_mm: Positive = Field(description="the bound on the position error norm (mm)")
    orientation_deg: Positive = Field(description="the bound on the orientation error angle (deg)")
    statistic: Literal["max", "rms"] = Field("max", description="'max' or 'rms'")

    def needed_time(self, scenario):
        return float(self.window[1])

    def evaluate(self, scenario, result, others):
        thr = [self.position_mm, self.orientation_deg]
        fields = dict(window=self.window, statistic=self.statistic, relation="<")
        err = result.extra.get("pose_error")
        if err is None:
            return self._undecided(thr, "the run has no pose error (not a pose law)", **fields)
        sel = _selection(result, self.window)
        if sel is None:
            return self._undecided(thr, "the run ended before the window", **fields)
        v = [_statistic(x, self.statistic) for x in metrics.pose_error_norms(err[sel])]
        return self._out(**fields, value=v, threshold=thr, passed=bool(v[0] < thr[0] and v[1] < thr[1]))


class TorqueWithinLimits(Claim):
    """Every joint's commanded torque stays within ``factor`` times the plant's effort
    limit (the URDF's, tau_max) at every sample; the value is the largest ratio
    max_t |u_j| / tau_max_j."""

    kind: Literal["torque_within_limits"]
    factor: Positive = Field(1.0, description="the fraction of tau_max allowed")

    def evaluate(self, scenario, result, others):
        if not scenario.plant.has("joint_limits") or result.u.shape[0] == 0:
            return self._undecided(self.factor, "the plant has no effort limits")
        ratio = float((np.abs(result.u).max(axis=0) / scenario.plant.effort_limits()).max())
        ok = bool(np.all(np.isfinite(result.u)) and ratio <= self.factor)
        return self._out(value=ratio, threshold=self.factor, relation="<=", passed=ok)


class MetricBound(Claim):
    """``metric relation threshold`` for one number of the run's metrics.json (the
    metrics of :mod:`manipctl.metrics` and the law's own, e.g. a pose law's
    ``final_orientation_error_deg``)."""

    kind: Literal["metric"]
    metric: Text = Field(description="a number of the run's metrics.json")
    relation: Literal["<", ">"] = Field("<", description="'<' or '>'")
    threshold: Number = Field(description="the bound")
    at_end: ClassVar[bool] = True

    def evaluate(self, scenario, result, others):
        v = result.metrics.get(self.metric)
        fields = dict(metric=self.metric, relation=self.relation)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            have = ", ".join(k for k, x in result.metrics.items() if isinstance(x, float))
            return self._undecided(self.threshold, f"no number {self.metric!r} in the metrics (numbers: {have})",
                                   **fields)  # fmt: skip
        below = v < self.threshold
        passed = bool(result.ok and (below if self.relation == "<" else v > self.threshold))
        return self._out(**fields, value=float(v), threshold=self.threshold, passed=passed)


#: claim kind -> class (the ``kind`` key of a ``[[claims]]`` table)
KINDS = {
    c.model_fields["kind"].annotation.__args__[0]: c
    for c in (
        ErrorBelow,
        ErrorWindow,
        ContactForce,
        WrenchEstimated,
        ContactLoss,
        TankBooks,
        ErrorShrinks,
        SteadyStateBelow,
        ParametersConverge,
        ParametersConvergeBy,
        EstimateWithinBounds,
        Diverges,
        OffsetMatchesRoot,
        Versus,
        LyapunovNonincreasing,
        StatusOk,
        ExternalTorqueEstimated,
        MatchesContinuous,
        PoseErrorWindow,
        TorqueWithinLimits,
        MetricBound,
    )
}
#: a [[claims]] table: one of the kinds
AnyClaim = tagged("kind", KINDS)
#: claim kind -> its first name, read with a notice (scenarios.SPELLINGS)
OLD_KINDS = {"compare": "versus"}
#: the old name of Versus
Compare = Versus
