"""Figures are kept when the run they are drawn from is identical, and redrawn
when anything they show changes (manipctl.viz.figcache)."""

import dataclasses
import json

from manipctl.scenarios.runner import run_scenario
from manipctl.viz.figcache import FIGURES_STAMP
from manipctl.viz.plots import scenario_figures


def test_identical_runs_keep_their_figures_and_changed_ones_redraw(tmp_path):
    res = run_scenario("pd-gravity", t_final=1.0)
    first = scenario_figures(res, None, tmp_path, "12")
    stamp = json.loads((tmp_path / FIGURES_STAMP).read_text())
    assert set(stamp["figures"]) == set(first) and all(p.is_file() for p in first.values())
    times = {k: p.stat().st_mtime_ns for k, p in first.items()}
    again = run_scenario("pd-gravity", t_final=1.0)  # a new run, the same numbers
    kept = scenario_figures(again, None, tmp_path, "12")
    assert kept == first
    assert {k: p.stat().st_mtime_ns for k, p in kept.items()} == times  # nothing drawn
    changed = dataclasses.replace(again, u=2.0 * again.u)  # the torques differ
    scenario_figures(changed, None, tmp_path, "12")
    assert json.loads((tmp_path / FIGURES_STAMP).read_text())["digest"] != stamp["digest"]
    assert first["torques"].stat().st_mtime_ns != times["torques"]  # redrawn
    # a missing file also redraws
    first["errors"].unlink()
    redrawn = scenario_figures(changed, None, tmp_path, "12")
    assert redrawn["errors"].is_file()
