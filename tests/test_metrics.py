"""One metrics registry: a name means one number in metrics.json, a compare claim,
the comparison table and a sweep's row; each metric against a hand-computed value."""

import math

import numpy as np
import pytest

from manipctl import metrics
from manipctl.errors import InputError
from manipctl.io.filemodel import validate
from manipctl.scenarios.claims import KINDS
from manipctl.scenarios.comparison import TABLE_METRICS, row_numbers
from manipctl.simulate.results import SimResult, compute_metrics
from manipctl.sweep.runs import _measured
from manipctl.sweep.spec import METRIC_NAMES, SweepSpec

T = np.linspace(0.0, 10.0, 101)


def _result(V=None, states=None, extra=None) -> SimResult:
    n = T.size
    err = np.exp(-T)
    q = np.column_stack([err, np.zeros(n)])
    u = np.column_stack([np.sin(T), -3 * np.cos(T)])
    zero = np.zeros((n, 2))
    res = SimResult(t=T, q=q, dq=zero, u=u, x=zero, dx=zero, pos_d=zero, vel_d=zero,
                    acc_d=zero, space="joint", V=V, states=states or {})  # fmt: skip
    res.metrics = compute_metrics(res)
    res.metrics.update(extra or {})
    return res


def test_each_metric_against_its_definition():
    V = np.array([5.0, 6.0, *np.linspace(4.0, 0.0, 99)])
    r = _result(V=V, extra={"rms_last_5s": 0.25})
    e = np.exp(-T)
    u2 = np.sin(T) ** 2 + 9 * np.cos(T) ** 2
    want = {
        "final_error": e[-1],
        "steady_state_error": e[T >= 9.0].max(),
        "peak_abs_u": 3.0,
        "rms_u": math.sqrt(u2.mean()),
        "energy": np.trapezoid(u2, T),
        "settling_time_2pct": 4.0,  # e = 0.0183 < 0.02 from t = 4.0 s (e(3.9) = 0.0202)
        "V_max_increase": 1.0,
        "error_at_10s": e[-1],
        "rms_last_5s": 0.25,
    }
    for name, v in want.items():
        assert metrics.value(name, r) == pytest.approx(v, rel=1e-12), name
    # numbers a run does not have are NaN, never an error
    assert math.isnan(metrics.value("error_at_30s", r))
    assert math.isnan(metrics.value("nullspace_cost_mean", r))
    assert math.isnan(metrics.value("V_max_increase", _result()))
    assert math.isnan(metrics.value("parameter_convergence_time_2pct", r))


def test_every_metric_has_a_unit_and_a_meaning():
    rows = metrics.describe()
    assert [name for name, _, _ in rows] == list(metrics.names())
    for name, unit, meaning in rows:
        assert unit and len(meaning) > 15, name
    assert metrics.unit("final_error", _result()) == "rad"
    assert metrics.unit("peak_abs_u") == "N m"


def test_one_name_one_number_everywhere():
    r, other = _result(V=np.linspace(1, 0, T.size)), _result()
    for name in ("final_error", "steady_state_error", "peak_abs_u", "settling_time_2pct",
                 "V_max_increase"):  # fmt: skip
        assert r.metrics[name] == metrics.value(name, r), name  # metrics.json
    assert r.metrics["peak_abs_u_joints"] == [pytest.approx(np.abs(np.sin(T)).max()), 3.0]
    row = row_numbers(r, [(0.0, 10.0)])  # the comparison table
    for name in TABLE_METRICS:
        assert row[name] == metrics.value(name, r)
    spec = SweepSpec(name="s", scenarios=["pd-gravity"], vary=[], metrics=list(METRIC_NAMES))
    swept = _measured(spec, {"run": 0}, r)  # a sweep's row
    for name in METRIC_NAMES:
        v = metrics.value(name, r)
        assert swept[name] == v or (math.isnan(v) and math.isnan(swept[name])), name
    assert set(METRIC_NAMES) == set(metrics.names())
    # a compare claim on each metric: a run against itself holds with relation "<=" only
    for name in ("final_error", "peak_abs_u", "rms_u", "energy"):
        claim = validate(KINDS["versus"], {"kind": "versus", "metric": name, "other": "b",
                                            "relation": "<", "factor": 1.0})  # fmt: skip
        rec = claim.evaluate(None, r, {"b": other})
        assert rec["passed"] is False and rec["value"] == metrics.value(name, r)


def test_an_unknown_metric_is_one_line():
    with pytest.raises(InputError, match=r"^metric: expected one of final_error, .*got 'speed'$"):
        metrics.value("speed", _result())
    with pytest.raises(InputError, match=r"^claims\[0\]\.metric: "):
        from manipctl.scenarios import schema

        validate(schema.scenario_file(), {
            "plant": {"robot": "two-link"}, "controller": {"law": "pd-gravity", "Kp": 1.0, "Kv": 1.0},
            "reference": {"q_d": [0, 0]}, "initial": {"q0": [0, 0]}, "simulation": {"t_final": 1},
            "claims": [{"kind": "versus", "metric": "speed", "other": "x"}]})  # fmt: skip


def test_a_metric_is_declared_once():
    with pytest.raises(ValueError, match="declared twice"):
        metrics.metric("final_error", "m", "again")(lambda r: 0.0)
