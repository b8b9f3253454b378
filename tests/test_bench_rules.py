"""The work-precision bench's rules (benchmarks/work_precision.py): what "at least as
accurate" means, and how rounds and Drake's lines combine. The bench itself times,
so it runs in ``make bench``, not here; its comparisons are tested."""

import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import work_precision as wp  # noqa: E402


def test_a_peer_point_is_matched_by_the_fastest_run_at_least_as_accurate():
    ours = [(1e-6, 0.010, "a"), (1e-7, 0.020, "b"), (1e-8, 0.040, "c")]
    # Drake at 5e-7 in 0.3 s: our 1e-7 run (0.02 s) is the fastest as accurate
    assert wp.ratios(ours, [(5e-7, 0.3, "x")]) == [(5e-7, 15.0)]
    # an error the same to a millionth is as accurate; 1e-5 more is not
    assert wp.ratios(ours, [(1e-6 * (1 - 1e-7), 0.1, "x")])[0][1] == 10.0
    assert wp.ratios(ours, [(1e-6 * (1 - 1e-5), 0.1, "x")])[0][1] == 5.0
    # nothing as accurate: None; a failed peer point (inf error) is no point
    assert wp.ratios(ours, [(1e-9, 1.0, "x"), (math.inf, 1.0, "y")]) == [(1e-9, None)]


def test_rounds_keep_each_points_best_time():
    r1 = {"t": {"m": [(1e-6, 0.3, "a"), (1e-7, 0.5, "b")]}}
    r2 = {"t": {"m": [(1e-6, 0.2, "a"), (1e-7, 0.6, "b")]}}
    assert wp.best_of_rounds([r1, r2]) == {"t": {"m": [(1e-6, 0.2, "a"), (1e-7, 0.5, "b")]}}


def test_drake_lines_of_several_rounds_keep_each_runs_fastest_and_its_failures():
    def line(wall, acc=1e-3, **kw):
        return json.dumps({"task": "ct", "method": "runge_kutta3", "accuracy": acc, "wall_s": wall, **kw})

    rounds = [line(0.5) + "\n" + line(1.0, acc=1e-4) + "\nnoise\n", line(0.4) + "\n" + line(1.2, acc=1e-4)]
    rounds.append(json.dumps({"task": "pd", "method": "runge_kutta5", "accuracy": 1e-3, "wall_s": math.nan,
                              "failed": "NaN"}))  # fmt: skip
    best = [json.loads(x) for x in wp.best_drake_lines(rounds).splitlines()]
    assert sorted((r["accuracy"], r["wall_s"]) for r in best if r["task"] == "ct") == [(1e-4, 1.0), (1e-3, 0.4)]
    assert [r["failed"] for r in best if r["task"] == "pd"] == ["NaN"]


def test_our_tolerances_span_the_peers_on_quarter_decades():
    tols = wp.OUR_TOLS
    assert tols[0] == 1e-3 and tols[-1] == 1e-10 and len(tols) == 29
    steps = [a / b for a, b in zip(tols, tols[1:], strict=False)]
    assert all(abs(math.log10(s) - 0.25) < 0.01 for s in steps)
