"""The claims of scenarios.md as numbers: each returns {passed, value, threshold}.

Claim kinds (the ``kind`` key of a ``[[claims]]`` table):

- ``error_below``: the error norm ``|q - q_d|`` (rad) or ``|x - x_d|`` (m) at time
  ``at`` (default: the end of the run) is below ``threshold``.
- ``offset_matches_root``: the final offset equals the root of
  ``Kp q~ = g^(q_d + q~) - g(q_d + q~)`` (:func:`manipctl.analysis.setpoint_offset`)
  to ``threshold`` rad (max over joints).
- ``compare``: ``metric(this) relation factor * metric(other)``, where ``other`` is
  another scenario run with the same overrides.
- ``lyapunov_nonincreasing``: V never rises between samples by more than
  ``relative_tolerance * V(0)``.
- ``status_ok``: the run completed without diverging.
- ``error_window``: the ``statistic`` (``max`` or ``rms``) of the error norm over
  the samples in ``window = [start, end]`` s is below ``threshold``.
- ``error_shrinks``: the RMS error norm over ``window`` is below the RMS over the
  earlier window ``than``.
- ``steady_state_below``: the largest error norm over the last 10 % of the run
  (the ``steady_state_error`` metric) is below ``threshold``.
- ``parameters_converge``: every entry of the adaptive estimate ends within
  ``threshold`` (a fraction) of the true parameter; with ``relation = ">"``, the
  claim is the opposite (some entry ends farther than that: Remark 5).
- ``estimate_within_bounds``: the estimate stays inside the projection bounds at
  every sample.
- ``diverges``: the run does not hold: it ends early (diverged, singular, ...), or
  its largest error over ``window`` exceeds ``threshold``. A scenario with this
  claim shows a failure on purpose (e.g. a sensor without its filter), so its
  ending early is not itself a failure.
"""

from __future__ import annotations

import numpy as np

from .analysis import setpoint_offset
from .errors import InputError
from .results import SimResult

#: metrics that a ``compare`` claim can use: name -> function of a SimResult
METRICS = {
    "final_error": lambda r: r.metrics["final_error"],
    "steady_state_error": lambda r: r.metrics["steady_state_error"],
    "peak_abs_u": lambda r: float(max(r.metrics["peak_abs_u"])),
    "error_at_10s": lambda r: _error_at(r, 10.0),
    "error_at_30s": lambda r: _error_at(r, 30.0),
    "nullspace_cost_mean": lambda r: r.metrics["nullspace_cost_mean"],
    "rms_last_5s": lambda r: r.metrics["rms_last_5s"],
}


def _error_at(result: SimResult, at: float) -> float:
    """The error norm at the sample at ``at`` s (NaN if the run has none)."""
    idx = np.nonzero(np.abs(result.t - at) <= 1e-9 * max(1.0, at))[0]
    return float(np.linalg.norm(result.error[idx[0]])) if idx.size else float("nan")


def _window(result: SimResult, window) -> np.ndarray | None:
    """The error norms of the samples in [start, end], or None if the run ended first."""
    a, b = window
    if result.status != "ok" or result.t[-1] < b - 1e-9 * max(1.0, b):
        return None
    sel = (result.t >= a - 1e-12) & (result.t <= b + 1e-12)
    return np.linalg.norm(result.error[sel], axis=1)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2)))


#: claims read at the end of the scenario's own run (its t_final)
END_OF_RUN = ("steady_state_below", "parameters_converge", "offset_matches_root", "compare")


def needed_time(claim: dict, scenario) -> float | None:
    """The latest time (s) a claim reads, or None for claims any run length decides
    (status, V, bounds, divergence)."""
    kind = claim["kind"]
    if kind == "error_below":
        return float(claim.get("at", scenario.sim["t_final"]))
    if kind == "error_window":
        return float(claim["window"][1])
    if kind == "error_shrinks":
        return float(max(claim["window"][1], claim["than"][1]))
    if kind in END_OF_RUN:
        return float(scenario.sim["t_final"])
    return None


def beyond_the_run(claim: dict, scenario, result: SimResult) -> dict | None:
    """The record of a claim that a completed but shorter run (e.g. ``--t-final``)
    cannot decide: ``passed`` None and why. None when the run reaches the claim."""
    need = needed_time(claim, scenario)
    end = float(result.t[-1])
    if need is None or result.status != "ok" or end >= need - 1e-9 * max(1.0, need):
        return None
    return {
        "kind": claim["kind"],
        "value": None,
        "threshold": claim.get("threshold"),
        "passed": None,
        "note": f"not evaluated: the run ends at {end:g} s, the claim needs {need:g} s",
    }


def _not_evaluated(out: dict, threshold, note: str) -> dict:
    """A claim that the run cannot decide: no value, not passed, and why."""
    out.update(value=None, threshold=threshold, passed=False, note=note)
    return out


def evaluate_claim(claim: dict, scenario, result: SimResult, others: dict) -> dict:
    """Evaluate one claim; ``others`` maps scenario names to their SimResults."""
    kind = claim["kind"]
    out = {"kind": kind}
    if kind == "status_ok":
        out.update(value=result.status, threshold="ok", passed=result.status == "ok")
        return out
    if kind == "error_below":
        at = claim.get("at", scenario.sim["t_final"])
        out["at"] = at
        err = np.linalg.norm(result.error, axis=1)
        idx = np.nonzero(np.abs(result.t - at) <= 1e-9 * max(1.0, at))[0]
        if result.status != "ok" or idx.size == 0:
            out.update(
                value=None,
                threshold=claim["threshold"],
                passed=False,
                note=f"the run has no sample at t = {at:g} s",
            )
            return out
        v = float(err[idx[0]])
        out.update(value=v, threshold=claim["threshold"], passed=v < claim["threshold"])
        return out
    if kind == "offset_matches_root":
        ctrl = scenario.controller()
        root = setpoint_offset(
            scenario.plant,
            scenario.model,
            ctrl.Kp,
            scenario.reference(0.0)[: scenario.plant.n],
            desired_gravity=scenario.law == "pd-desired-gravity",
        )
        offset = result.error[-1]
        v = float(np.abs(offset - root).max())
        out.update(
            value=v,
            threshold=claim["threshold"],
            passed=result.ok and v < claim["threshold"],
            root=root.tolist(),
            offset=offset.tolist(),
        )
        return out
    if kind == "compare":
        other = others.get(claim["other"])
        if other is None:
            out.update(
                value=None, threshold=None, passed=False, note=f"{claim['other']} was not run"
            )
            return out
        a = METRICS[claim["metric"]](result)
        b = claim["factor"] * METRICS[claim["metric"]](other)
        passed = a < b if claim["relation"] == "<" else a > b
        out.update(
            value=a,
            threshold=b,
            relation=claim["relation"],
            other=claim["other"],
            metric=claim["metric"],
            passed=bool(passed and result.ok and other.ok),
        )
        return out
    if kind == "lyapunov_nonincreasing":
        if result.V is None:
            out.update(value=None, threshold=None, passed=False, note="the law has no V")
            return out
        tol = claim["relative_tolerance"] * abs(float(result.V[0]))
        v = float(max(np.diff(result.V).max(initial=0.0), 0.0))
        out.update(value=v, threshold=tol, passed=bool(v <= tol))
        return out
    if kind == "error_window":
        e = _window(result, claim["window"])
        out.update(window=claim["window"], statistic=claim["statistic"], relation="<")
        if e is None:
            return _not_evaluated(out, claim["threshold"], "the run ended before the window")
        v = float(e.max()) if claim["statistic"] == "max" else _rms(e)
        out.update(value=v, threshold=claim["threshold"], passed=v < claim["threshold"])
        return out
    if kind == "error_shrinks":
        late, early = _window(result, claim["window"]), _window(result, claim["than"])
        out.update(window=claim["window"], than=claim["than"], relation="<")
        if late is None or early is None:
            return _not_evaluated(out, None, "the run ended before the window")
        v, thr = _rms(late), _rms(early)
        out.update(value=v, threshold=thr, passed=v < thr)
        return out
    if kind == "steady_state_below":
        v = result.metrics["steady_state_error"]
        out.update(
            value=v,
            threshold=claim["threshold"],
            relation="<",
            passed=bool(result.ok and v < claim["threshold"]),
        )
        return out
    if kind == "parameters_converge":
        rel = result.metrics.get("parameter_error_relative_max_final")
        if rel is None:
            return _not_evaluated(out, claim["threshold"], "the law has no parameter estimate")
        relation = claim.get("relation", "<")
        below = rel < claim["threshold"]
        out.update(
            value=rel,
            threshold=claim["threshold"],
            relation=relation,
            passed=bool(result.ok and (below if relation == "<" else not below)),
        )
        return out
    if kind == "estimate_within_bounds":
        inside = result.metrics.get("projection_inside_bounds")
        if inside is None:
            out.update(value=None, threshold=None, passed=False, note="the law has no projection")
            return out
        out.update(
            value="inside" if inside else "outside",
            threshold="inside",
            relation="=",
            passed=bool(inside),
        )
        return out
    if kind == "diverges":
        out.update(window=claim["window"], relation=">")
        if result.status != "ok":
            out.update(value=result.status, threshold=claim["threshold"], passed=True)
            return out
        e = _window(result, claim["window"])
        v = float(e.max())
        out.update(value=v, threshold=claim["threshold"], passed=v > claim["threshold"])
        return out
    raise InputError(f"claims: unknown kind {kind!r}")
