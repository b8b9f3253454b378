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
"""

from __future__ import annotations

import numpy as np

from .analysis import setpoint_offset
from .results import SimResult

#: metrics that a ``compare`` claim can use: name -> function of a SimResult
METRICS = {
    "final_error": lambda r: r.metrics["final_error"],
    "steady_state_error": lambda r: r.metrics["steady_state_error"],
    "peak_abs_u": lambda r: float(max(r.metrics["peak_abs_u"])),
}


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
    raise ValueError(f"claims: unknown kind {kind!r}")
