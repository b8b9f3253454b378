"""One bad-input error: InputError (a ValueError), wherever the input is checked."""

import numpy as np
import pytest

import manipctl as mc
from manipctl.errors import InputError, ScenarioError, UrdfError
from manipctl.robots.urdf import UrdfRobot
from manipctl.scenarios import load_scenario, parse_scenario
from manipctl.simulate.realtime import StepController

ARM = mc.TwoLinkArm()
REF = mc.Reference.setpoint([1.0, 0.5])
PD = mc.PDGravity(ARM, 10, 5)


def test_one_class_under_every_name():
    assert ScenarioError is InputError and UrdfError is InputError
    assert mc.ScenarioError is InputError
    assert issubclass(InputError, ValueError)


@pytest.mark.parametrize(
    "call,field",
    [
        (lambda: mc.TwoLinkArm(m1=-1.0), "m1"),
        (lambda: mc.PDGravity(ARM, -1.0, 5.0), "Kp"),
        (lambda: mc.SlotineLi(ARM, 5.0, -1.0, 1.0), "lam"),
        (lambda: mc.simulate(ARM, mc.PDGravity(ARM, 10, 5), REF, q0=[0.0], t_final=1), "q0"),
        (lambda: mc.simulate(ARM, mc.PDGravity(ARM, 10, 5), REF, q0=[0, 0], t_final=1,
                             mode="zoh", rate_hz=-5), "rate_hz"),  # fmt: skip
        (lambda: StepController(mc.PDGravity(ARM, 10, 5), REF).step(0.0, np.zeros(3), np.zeros(3)), "q"),
        (lambda: StepController(mc.PDGravity(ARM, 10, 5), REF, rate_hz=0), "rate_hz"),
        (lambda: UrdfRobot.from_example("kuka"), "robot"),
        (lambda: load_scenario("no-such-scenario"), "scenario"),
        (lambda: parse_scenario({"name": "x", "plant": {"m1": 0}}), "plant.m1"),
        (lambda: ARM.has("teleport"), "capability"),
        # the API's numbers (errors.number, errors.numbers): a string or None for a number
        (lambda: mc.simulate(ARM, PD, REF, q0=["a", "b"], t_final=0.1), "q0"),
        (lambda: mc.simulate(ARM, PD, REF, q0=[0, 0], dq0="fast", t_final=0.1), "dq0"),
        (lambda: mc.simulate(ARM, PD, REF, q0=[0, 0], t_final="long"), "t_final"),
        (lambda: mc.simulate(ARM, PD, REF, q0=[0, 0], t_final=0.1, rtol="tight"), "rtol"),
        (lambda: mc.simulate(ARM, PD, REF, q0=[0, 0], t_final=0.1, dt_out=None), "dt_out"),
        (lambda: mc.simulate(ARM, PD, REF, q0=[0, 0], t_final=0.1, max_steps=2.5), "max_steps"),
        (lambda: mc.simulate(ARM, PD, REF, q0=[0, 0], t_final=0.1, mode="zoh", substeps="2"), "substeps"),
        (lambda: StepController(PD, REF).step(0.0, ["a", "b"], [0, 0]), "q"),
        (lambda: mc.compare(["pd-gravity"], windows=[(1.0,)]), "windows[0]"),
        (lambda: mc.compare(["pd-gravity"], windows=["a"]), "windows[0]"),
    ],
)
def test_api_bad_input_is_an_input_error_naming_the_field(call, field):
    with pytest.raises(InputError) as info:
        call()
    msg = str(info.value)
    assert msg.startswith(f"{field}:") and "\n" not in msg, msg


def test_step_api_wrong_shape_is_an_error_not_a_fault():
    step = StepController(mc.PDGravity(ARM, 10, 5), REF)
    with pytest.raises(InputError, match=r"^q: expected 2 joint positions"):
        step.step(0.0, np.zeros(3), np.zeros(3))
    assert step.faults["missing"] == 0  # not logged as a sensor fault
    step.step(0.0, None, None)  # a missing sample still is one
    assert step.faults["missing"] == 1


@pytest.mark.parametrize(
    "argv,field",
    [
        (["stability", "--q2", "1.0", "10"], "--q2"),
        (["check", "--tip", "tool0"], "--tip"),
        (["check", "--robot", "kuka"], "--robot"),
        (["run", "pd-gravity", "--mode", "euler"], "argument --mode"),
        (["sweep", "robustness", "--out", "x", "--dask", "ftp://a"], "--dask"),
    ],
)
def test_cli_bad_input_is_one_line_naming_the_flag(argv, field, capsys, tmp_path, monkeypatch):
    _one_line_naming(argv, field, capsys, tmp_path, monkeypatch)


#: flags a user could mistype, command by command: (argv, what the one line starts with)
FLAGS = [
    (["run", "pd-gravity", "--t-final", "0"], "argument --t-final"),
    (["run", "pd-gravity", "--t-final", "abc"], "argument --t-final"),
    (["run", "pd-gravity", "--t-final", "nan"], "argument --t-final"),
    (["run", "pd-gravity", "--t-final", "inf"], "argument --t-final"),
    (["run", "pd-gravity", "--rate-hz", "0"], "argument --rate-hz"),
    (["run", "pd-gravity", "--rate-hz", "-1e3"], "argument --rate-hz"),
    (["run", "pd-gravity", "--plant", "gazebo"], "argument --plant"),
    (["run", "pd-gravity", "--mode", "zoh", "--rate-hz", "1e9"], "rate_hz"),
    (["run", "pd-gravity", "--t-final", "1e9"], "t_final"),
    (["run", "no-such-scenario"], "scenario"),
    (["run", "nowhere/file.toml"], "scenario"),
    (["run", "adaptive-tracking", "--plant", "mujoco", "--t-final", "1e9"], "rate_hz"),
    (["run", "visual-tracking-uncertain-depth", "--plant", "urdf"], "plant"),
    (["reproduce", "--t-final", "-2"], "argument --t-final"),
    (["check", "--states", "0"], "argument --states"),
    (["check", "--random-arms", "-1"], "--random-arms"),
    (["check", "--states", "many"], "argument --states"),
    (["check", "--robot", "nowhere.urdf", "--tip", "tool0"], "urdf"),
    (["sweep", "no-such-sweep", "--out", "o"], "sweep"),
    (["stability", "--kv", "-5"], "argument --kv"),
    (["stability", "--grid-a", "0"], "argument --grid-a"),
    (["stability", "--q2", "2.0", "1.0"], "--q2"),
    (["stability", "--q2", "a", "b"], "argument --q2"),
    (["schema", "robot"], "argument format"),
    (["list", "--all"], "unrecognized arguments"),
]


@pytest.mark.parametrize("argv,field", FLAGS, ids=[" ".join(a) for a, _ in FLAGS])
def test_cli_flags_corpus(argv, field, capsys, tmp_path, monkeypatch):
    _one_line_naming(argv, field, capsys, tmp_path, monkeypatch)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written for bad input


def _one_line_naming(argv, field, capsys, tmp_path, monkeypatch):
    from manipctl.cli import main

    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors exit through the parser
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith(f"manipctl: error: {field}"), err


# -- defects of the hardening issue, each with its regression test ------------------


@pytest.mark.parametrize(
    "call,field",
    [
        (lambda: mc.Reference.setpoint("abc"), "value"),
        (lambda: mc.Reference([0.0, 0.0], terms=[([0.2, 0.2], [0.0, 0.0], [0.0, 0.0])]),
         "terms[0].omega"),  # fmt: skip
        (lambda: mc.Reference([0.0, 0.0], slope=[1, 2, 3]), "slope"),
        (lambda: ARM.scaled(1.1, ["m9"]), "names"),
        (lambda: mc.simulate(ARM, mc.PDGravity(ARM, 10, 5), None, q0=[0, 0], t_final=1), "reference"),
    ],
)
def test_api_defects_name_their_argument(call, field):
    with pytest.raises(InputError) as info:
        call()
    assert str(info.value).startswith(f"{field}:"), str(info.value)


def _scenario(**over):
    doc = {
        "name": "x",
        "plant": {},
        "controller": {"law": "pd-gravity", "Kp": 10, "Kv": 5},
        "reference": {"kind": "trig", "offset": [0.1, 0.1],
                      "terms": [{"amp": [0.2, 0.2], "omega": [1.0, 1.0]}]},  # fmt: skip
        "initial": {"q0": [0.0, 0.0]},
        "simulation": {"t_final": 1.0},
    }
    doc.update(over)
    return doc


def test_trig_term_without_omega_is_refused_not_dropped():
    sc = parse_scenario(_scenario())
    assert np.ptp([sc.reference(t)[0] for t in np.linspace(0, 6, 50)]) > 0.3  # the term is there
    bad = _scenario(reference={"kind": "trig", "offset": [0.1, 0.1], "terms": [{"amp": [0.2, 0.2]}]})
    with pytest.raises(InputError, match=r"^reference\.terms\[0\]\.omega: missing"):
        parse_scenario(bad)
    zero = _scenario(reference={"kind": "trig", "offset": [0.1, 0.1],
                                "terms": [{"amp": [0.2, 0.2], "omega": [0.0, 1.0]}]})  # fmt: skip
    with pytest.raises(InputError, match=r"^reference\.terms\[0\]\.omega: an amplitude needs"):
        parse_scenario(zero)


@pytest.mark.parametrize("name", ["../../x", "a/b", ".hidden", "c:\\\\x"])
def test_scenario_names_cannot_leave_the_output_folder(name):
    with pytest.raises(InputError, match=r"^name: expected a plain file name"):
        parse_scenario(_scenario(name=name))
    assert parse_scenario(_scenario(name="my run@mujoco")).name == "my run@mujoco"


@pytest.mark.parametrize("kind", ["file", "under-a-file", "proc"])
def test_bad_out_is_one_line_before_any_work(kind, tmp_path, capsys):
    from manipctl.cli import main

    if kind == "file":
        out = tmp_path / "taken"
        out.write_text("x")
    elif kind == "under-a-file":
        (tmp_path / "f").write_text("x")
        out = tmp_path / "f" / "sub"
    else:
        out = "/proc/manipctl-cannot-write-here"
    assert main(["run", "pd-gravity", "--out", str(out), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("manipctl: error: --out:"), err


def test_each_plant_and_mode_gets_its_own_folder(tmp_path):
    from manipctl.cli import main

    args = ["--out", str(tmp_path), "--no-plots", "--t-final", "0.5"]
    assert main(["run", "pd-gravity", *args]) == 0  # the 20 s claims: not evaluated at 0.5 s
    assert main(["run", "pd-gravity", "--mode", "zoh", *args]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["pd-gravity", "pd-gravity@zoh"]
    import json

    assert json.loads((tmp_path / "pd-gravity@zoh" / "metrics.json").read_text())["info"]["mode"] == "zoh"


def test_save_replaces_both_files_and_leaves_no_temporaries(tmp_path):
    res = mc.simulate(ARM, mc.PDGravity(ARM, 10, 5), REF, q0=[0, 0], t_final=0.2)
    d = res.save(tmp_path / "run")
    first = (d / "metrics.json").read_text()
    res2 = mc.simulate(ARM, mc.PDGravity(ARM, 20, 5), REF, q0=[0, 0], t_final=0.3)
    res2.save(d)
    assert (d / "metrics.json").read_text() != first
    with np.load(d / "trajectory.npz") as z:
        assert z["t"].shape == (31,)  # the new run's, beside the new metrics
    assert sorted(p.name for p in d.iterdir()) == ["metrics.json", "trajectory.npz"]


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"t_final": 1e9}, "t_final"),  # 1e11 samples: refused before any allocation
        ({"t_final": 1e5, "mode": "zoh", "rate_hz": 1e9, "dt_out": 1e-3}, "t_final"),
        ({"t_final": 20.0, "mode": "zoh", "rate_hz": 1e9, "dt_out": 0.01}, "rate_hz"),
    ],
)
def test_runs_too_large_are_refused_up_front(kwargs, field):
    # refused from the sizes alone: without the check the first would need ~1e12 bytes
    # and the last 2e10 controller periods
    with pytest.raises(InputError, match=rf"^{field}: "):
        mc.simulate(ARM, mc.PDGravity(ARM, 10, 5), REF, q0=[0, 0], **kwargs)


def test_cli_refuses_a_huge_t_final_in_one_line(tmp_path, capsys):
    from manipctl.cli import main

    assert main(["run", "pd-gravity", "--t-final", "1e7", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("manipctl: error: t_final:"), err


def test_an_estimate_that_starts_at_the_truth_is_warned_and_V_metrics_stay_finite(tmp_path, capsys):
    """No [model] section and no theta_hat0: adaptation starts from the true values.
    Started on the trajectory (Eq. 107 at t = 0), V(0) = 0 and stays ~0."""
    import json

    from manipctl.cli import main

    path = tmp_path / "truth.toml"
    path.write_text(
        'name = "truth"\n[plant]\n[controller]\nlaw = "slotine-li"\nKs = 10\nlam = 5\nL = 1.0\n'
        '[reference]\nkind = "eq107"\n[initial]\nq0 = [0.1, 0.3]\ndq0 = [0.3, 0.1]\n'
        "[simulation]\nt_final = 0.5\n"
    )
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "warning: the initial estimate (theta_hat) equals the plant's true parameters" in err
    m = json.loads((tmp_path / "o" / "truth" / "metrics.json").read_text())
    assert m["info"]["warnings"] and m["V0"] < 1e-30  # round-off of the Eq. 107 start
    # relative to the largest |V| of the run, never to V(0) = 0 (which gave 8.6e278)
    assert m["V_max_increase_relative"] is not None and 0.0 <= m["V_max_increase_relative"] <= 1.0
