"""The command line: runs, outputs, exit codes, and one-line errors on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest
from matplotlib import image

from manipctl.cli import main
from manipctl.scenarios import builtin_names

GOOD = """
name = "mine"
[plant]
robot = "two-link"
[controller]
law = "pd-gravity"
Kp = 10
Kv = 5
[reference]
kind = "setpoint"
q_d = ["pi/2", "pi/3"]
[initial]
q0 = ["pi/4", "pi/6"]
[simulation]
t_final = 2.0
"""


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in (
        "pd-gravity",
        "pd-gravity-mismatch",
        "pd-gravity-high-gain",
        "pid-gravity",
        "task-pd-gravity",
    ):
        assert name in out


def test_run_writes_outputs(tmp_path, capsys):
    assert main(["run", "pd-gravity", "--out", str(tmp_path)]) == 0
    d = tmp_path / "pd-gravity"
    with np.load(d / "trajectory.npz") as z:
        assert {"t", "q", "dq", "u", "x", "dx", "q_d", "dq_d", "V"} <= set(z.files)
        N = z["t"].shape[0]
        assert z["q"].shape == (N, 2) and z["x"].shape == (N, 2) and z["u"].shape == (N, 2)
    m = json.loads((d / "metrics.json").read_text())
    for key in ("final_error", "steady_state_error", "peak_abs_u", "settling_time_2pct", "claims"):
        assert key in m
    assert all({"passed", "value", "threshold"} <= set(c) for c in m["claims"].values())
    for png in ("errors.png", "velocities.png", "torques.png", "lyapunov.png"):
        img = image.imread(d / png)
        assert img.shape[0] > 200 and img.shape[1] > 400
        assert img.std() > 0.01  # not blank


def test_run_user_file_with_integral_state(tmp_path):
    text = GOOD.replace('law = "pd-gravity"', 'law = "pid-gravity"\nKi = 2')
    p = _write(tmp_path, text)
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 0
    with np.load(tmp_path / "out" / "mine" / "trajectory.npz") as z:
        assert z["integral"].shape == (z["t"].shape[0], 2)


def test_t_final_override_leaves_late_claims_not_evaluated(tmp_path, capsys):
    """A claim whose time lies beyond a shortened run neither holds nor fails it."""
    assert main(["run", "pd-gravity", "--out", str(tmp_path), "--t-final", "2"]) == 0
    out = capsys.readouterr().out
    assert "not evaluated: the run ends at 2 s" in out and "NO" not in out
    m = json.loads((tmp_path / "pd-gravity" / "metrics.json").read_text())
    late = [c for c in m["claims"].values() if c["passed"] is None]
    assert late and all(c["note"].startswith("not evaluated") for c in late)
    assert m["claims_not_evaluated"] == len(late) and m["all_claims_passed"]


@pytest.mark.slow
def test_reproduce_writes_report(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    assert report.count("| yes |") >= 12 and "**NO**" not in report
    for name in ("pd-gravity", "task-pd-gravity"):
        assert f"![{name} errors]({name}/errors.png)" in report
    assert image.imread(tmp_path / "task-pd-gravity" / "path.png").shape[0] > 300
    assert "claims" in capsys.readouterr().out
    # the scenarios run slowest first, but the report keeps their own order; the wall
    # times that order the next reproduce into this folder are kept beside it
    names = builtin_names()
    heads = [line[3:].split(":")[0] for line in report.splitlines() if line.startswith("## ")]
    assert [h for h in heads if h in names] == names
    took = json.loads((tmp_path / ".timings.json").read_text())
    assert sorted(took) == sorted(names) and all(v >= 0 for v in took.values())
    assert max(took.values()) > 0.01


def test_check_passes(capsys):
    assert main(["check", "--states", "20", "--random-arms", "3"]) == 0
    assert "Mdot - 2C" in capsys.readouterr().out


def test_diverging_run_exit_1_and_partial_trajectory(tmp_path):
    text = GOOD.replace("Kv = 5", "Kv = 500").replace(
        "t_final = 2.0", 't_final = 20.0\nmode = "zoh"\nrate_hz = 50\ndt_out = 0.02'
    )
    p = _write(tmp_path, text)
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 1
    m = json.loads((tmp_path / "out" / "mine" / "metrics.json").read_text())
    assert m["status"] == "unstable_step"  # the 50 Hz digital loop, named with its remedy
    with np.load(tmp_path / "out" / "mine" / "trajectory.npz") as z:
        assert 2 < z["t"].shape[0] < 1001 and z["t"][-1] < 20


BAD = [
    ("unknown top key", lambda s: s + "\ncolour = 1\n", "colour"),
    ("unknown controller key", lambda s: s.replace("Kv = 5", "Kv = 5\nKd = 3"), "controller.Kd"),
    ("unknown law", lambda s: s.replace('"pd-gravity"', '"lqr"'), "controller.law"),
    ("missing gain", lambda s: s.replace("Kv = 5\n", ""), "controller.Kv"),
    ("negative gain", lambda s: s.replace("Kp = 10", "Kp = -10"), "controller.Kp"),
    ("wrong gain shape", lambda s: s.replace("Kp = 10", "Kp = [1, 2, 3]"), "controller.Kp"),
    (
        "non-symmetric gain",
        lambda s: s.replace("Kp = 10", "Kp = [[1, 2], [0, 1]]"),
        "controller.Kp",
    ),
    ("non-finite number", lambda s: s.replace("Kv = 5", "Kv = nan"), "controller.Kv"),
    ("wrong q0 shape", lambda s: s.replace('q0 = ["pi/4", "pi/6"]', "q0 = [0.1]"), "initial.q0"),
    ("bad expression", lambda s: s.replace('"pi/4"', '"pie/4"'), "initial.q0[0]"),
    (
        "string instead of number",
        lambda s: s.replace("t_final = 2.0", 't_final = "long"'),
        "simulation.t_final",
    ),
    (
        "negative t_final",
        lambda s: s.replace("t_final = 2.0", "t_final = -2.0"),
        "simulation.t_final",
    ),
    ("missing t_final", lambda s: s.replace("t_final = 2.0", "rtol = 1e-8"), "simulation.t_final"),
    (
        "unknown mode",
        lambda s: s.replace("t_final = 2.0", 't_final = 2.0\nmode = "euler"'),
        "simulation.mode",
    ),
    (
        "bad plant parameter",
        lambda s: s.replace('robot = "two-link"', 'robot = "two-link"\nm1 = -5'),
        "plant.m1",
    ),
    (
        "lc beyond l",
        lambda s: s.replace('robot = "two-link"', 'robot = "two-link"\nlc2 = 0.5'),
        "plant.lc2",
    ),
    ("unknown robot", lambda s: s.replace('"two-link"', '"puma"'), "plant.robot"),
    ("missing section", lambda s: s.replace('[initial]\nq0 = ["pi/4", "pi/6"]\n', ""), "initial"),
    (
        "unknown scale name",
        lambda s: s + '\n[model]\nscale = 1.1\nscale_names = ["mass"]\n',
        "model.scale_names",
    ),
    ("invalid TOML", lambda s: s + "\n[[[\n", "s.toml"),
]
TASK = (
    GOOD.replace('law = "pd-gravity"', 'law = "task-pd-gravity"')
    .replace('q_d = ["pi/2", "pi/3"]', "x_d = [0.1, 0.3]")
    .replace('q0 = ["pi/4", "pi/6"]', "x0 = [0.4, 0.0]")
)
BAD_TASK = [
    (
        "unreachable x_d",
        lambda s: s.replace("x_d = [0.1, 0.3]", "x_d = [0.5, 0.3]"),
        "reference.x_d",
    ),
    ("unreachable x0", lambda s: s.replace("x0 = [0.4, 0.0]", "x0 = [0.0, 0.41]"), "initial.x0"),
    (
        "bad elbow",
        lambda s: s.replace("x0 = [0.4, 0.0]", 'x0 = [0.4, 0.0]\nelbow = "left"'),
        "initial.elbow",
    ),
]

ADAPTIVE = (
    GOOD.replace('law = "pd-gravity"', 'law = "slotine-li"')
    .replace("Kp = 10\nKv = 5", "Ks = 15\nlam = 10\nL = 50\ntheta_hat0 = [0, 0, 0, 0, 0, 0, 0]")
    .replace('kind = "setpoint"\nq_d = ["pi/2", "pi/3"]', 'kind = "eq107"')
)
BOUNDS = (
    "\n[controller.projection]\nlower = [0, 0, 0, 0, 0, 0, 0]\nupper = [9, 9, 9, 9, 9, 9, 60]\n"
)
BAD_ADAPTIVE = [
    (
        "non-symmetric Ks",
        lambda s: s.replace("Ks = 15", "Ks = [[15, 1], [0, 15]]"),
        "controller.Ks",
    ),
    ("negative lam", lambda s: s.replace("lam = 10", "lam = -10"), "controller.lam"),
    (
        "non-positive-definite L",
        lambda s: s.replace("L = 50", "L = [50, 50, 50, 50, 50, 50, 0]"),
        "controller.L",
    ),
    ("missing lam", lambda s: s.replace("lam = 10\n", ""), "controller.lam"),
    (
        "theta_hat0 of wrong length",
        lambda s: s.replace("[0, 0, 0, 0, 0, 0, 0]", "[0, 0, 0, 0, 0, 0]"),
        "controller.theta_hat0",
    ),
    (
        "bounds lower > upper",
        lambda s: s.replace(
            "[simulation]", BOUNDS.replace("upper = [9", "upper = [-1") + "[simulation]"
        ),
        "controller.projection",
    ),
    (
        "bounds of wrong length",
        lambda s: s.replace(
            "[simulation]", BOUNDS.replace("lower = [0, ", "lower = [") + "[simulation]"
        ),
        "controller.projection.lower",
    ),
    (
        "unknown projection key",
        lambda s: s.replace("[simulation]", BOUNDS + "kind = 'box'\n[simulation]"),
        "controller.projection.kind",
    ),
    (
        "unknown claim kind",
        lambda s: s + '\n[[claims]]\nkind = "converges"\n',
        "claims[0].kind",
    ),
    (
        "bad claim window",
        lambda s: s + '\n[[claims]]\nkind = "error_window"\nwindow = [5, 1]\nthreshold = 1\n',
        "claims[0].window",
    ),
]


def test_adaptive_base_file_is_good(tmp_path):
    assert main(["run", str(_write(tmp_path, ADAPTIVE)), "--out", str(tmp_path / "o")]) == 0
    with np.load(tmp_path / "o" / "mine" / "trajectory.npz") as z:
        assert z["theta_hat"].shape == (201, 7) and z["V"].shape == (201,)


ALL_BAD = BAD + BAD_TASK + BAD_ADAPTIVE


@pytest.mark.parametrize("label,edit,field", ALL_BAD, ids=[b[0] for b in ALL_BAD])
def test_bad_scenario_one_line_exit_2(tmp_path, capsys, label, edit, field):
    if (label, edit, field) in BAD_TASK:
        base = TASK
    elif (label, edit, field) in BAD_ADAPTIVE:
        base = ADAPTIVE
    else:
        base = GOOD
    p = _write(tmp_path, edit(base))
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert field in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_bad_input_through_the_real_command(tmp_path):
    """End to end: exit code 2, one line on stderr, no traceback."""
    for args in (
        ["run", "no-such-scenario"],
        ["run", "pd-gravity", "--t-final", "-1"],
        ["frobnicate"],
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "manipctl.cli", *args], capture_output=True, text=True
        )
        assert proc.returncode == 2, (args, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_help_on_each_command(capsys):
    # the real entry point once (a fresh interpreter), then every subcommand in-process
    proc = subprocess.run(
        [sys.executable, "-m", "manipctl.cli", "--help"], capture_output=True, text=True
    )
    assert proc.returncode == 0 and "usage: manipctl" in proc.stdout
    for command in ("run", "reproduce", "check", "list", "sweep", "stability", "schema", "excite",
                    "identify", "compare", "animate"):
        with pytest.raises(SystemExit) as info:
            main([command, "--help"])
        out = capsys.readouterr().out
        assert info.value.code == 0 and out.startswith(f"usage: manipctl {command}"), out
