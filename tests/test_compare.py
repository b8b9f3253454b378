"""manipctl compare: several controllers (built-in and a plain-Python law) on one task."""

import json

import numpy as np

from manipctl.cli import main
from manipctl.scenarios.comparison import row_numbers
from manipctl.simulate.results import SimResult

LAW = '''
import numpy as np
import manipctl as mc


def computed_torque(model):
    def law(t, q, dq, ref, m, z):
        a = ref[2] - 100.0 * (q - ref[0]) - 20.0 * (dq - ref[1])
        return m.inertia(q) @ a + (m.coriolis(q, dq) + m.damping(q)) @ dq + m.gravity(q), np.zeros(0)

    return mc.PythonController(law, model, name="computed-torque")
'''


def test_compare_three_scenarios_and_a_python_law(tmp_path, capsys):
    law = tmp_path / "ct.py"
    law.write_text(LAW)
    T = 4.0
    code = main(["compare", "adaptive-tracking-pe", "composite-adaptive-pe", "pid-gravity",
                 "--law", f"{law}:computed_torque", "--t-final", str(T), "--window", "0,4",
                 "--window", "3.6,4", "--out", str(tmp_path)])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0, out
    d = tmp_path / "compare"
    doc = json.loads((d / "comparison.json").read_text())
    rows = {r["label"]: r for r in doc["rows"]}
    assert list(rows) == ["adaptive-tracking-pe", "composite-adaptive-pe", "pid-gravity",
                          "computed_torque (ct.py)"]  # fmt: skip
    report = (d / "report.md").read_text()
    for label in rows:
        assert f"| {label} |" in report
    for f in ("errors.png", "torques.png"):
        assert (d / f).stat().st_size > 2000
    # the table's numbers against each run's own metrics, recomputed here from its arrays
    for r in rows.values():
        res = SimResult.load(d / r["run"])
        assert r["peak_abs_u"] == res.metrics["peak_abs_u"] == max(res.metrics["peak_abs_u_joints"])
        # the last 10 % of the run is the window [3.6, 4]: the run's steady_state_error
        assert np.isclose(r["windows"][1]["max"], res.metrics["steady_state_error"], rtol=1e-12)
        en = np.linalg.norm(res.error, axis=1)
        assert np.isclose(r["windows"][0]["rms"], np.sqrt(np.mean(en**2)), rtol=1e-12)
        assert np.isclose(r["energy"], np.trapezoid(np.sum(res.u**2, axis=1), res.t), rtol=1e-12)
        assert r == {**r, **json.loads(json.dumps(row_numbers(res, [(0.0, 4.0), (3.6, 4.0)])))}
    # the scenarios on their own task carry their claims; the others say why not
    assert rows["adaptive-tracking-pe"]["claims"] is not None
    assert rows["pid-gravity"]["claims"] is None and rows["pid-gravity"]["same_task"] is False
    assert rows["computed_torque (ct.py)"]["claims"] is None
    # computed torque with the exact model tracks far better than Slotine-Li from zero
    assert rows["computed_torque (ct.py)"]["windows"][0]["max"] < 1e-6
    assert rows["composite-adaptive-pe"]["windows"][1]["max"] < rows["adaptive-tracking-pe"]["windows"][1]["max"]


def test_compare_bad_input_is_one_line(tmp_path, capsys):
    for argv, field in (
        (["compare", "pd-gravity", "task-pd-gravity"], "task-pd-gravity"),
        (["compare", "pd-gravity", "--law", "nofile.py:x"], "--law"),
        (["compare", "pd-gravity", "--window", "3,1"], "--window"),
        (["compare", "pd-gravity", "--window", "a"], "--window"),
    ):
        assert main([*argv, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and field in err, err
