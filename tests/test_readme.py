"""The README's code runs as written (the API example and the new-controller recipe)."""

import re
from pathlib import Path

import numpy as np

import manipctl as mc

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_api_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(_blocks()[0], ns)
    res = ns["res"]
    assert res.status == "ok"
    assert abs(res.metrics["final_error"] - 0.052) < 1e-3
    assert (tmp_path / "out" / "mine" / "trajectory.npz").is_file()


def test_identification_example_runs():
    ns: dict = {"mc": mc}
    exec(next(b for b in _blocks() if "mc.identify(" in b), ns)
    assert ns["found"].cond < 1e3 and ns["found"].rel_std.min() < 1e-3
    assert ns["model"].n == 6 and ns["ctrl"].name == "composite-adaptive"
    assert [r["label"] for r in ns["table"].rows] == ["adaptive-tracking-pe", "composite-adaptive-pe"]


def test_new_controller_recipe_runs(tmp_path, monkeypatch):
    # as a user would: the recipe saved as a module (numba's cache needs a file)
    (tmp_path / "my_controller.py").write_text(next(b for b in _blocks() if "class PGravity" in b))
    monkeypatch.syspath_prepend(str(tmp_path))
    import my_controller

    arm = mc.TwoLinkArm()
    ctrl = my_controller.PGravity(arm, Kp=10)
    q, ref = np.array([0.3, 0.2]), np.array([0.5, 0.1, 0, 0, 0, 0])
    u, _ = ctrl.law(0.0, q, [0, 0], [0, 0], [0, 0], [], ref)
    assert np.allclose(u, -10 * (q - ref[:2]) + arm.gravity(q))
    res = mc.simulate(arm, ctrl, mc.Reference.setpoint(ref[:2]), q0=q, t_final=1)
    assert res.status == "ok" and res.u.shape == (101, 2)


def test_plain_python_law_recipe_runs():
    ns: dict = {}
    exec(next(b for b in _blocks() if "PythonController" in b and "class PGravity" not in b), ns)
    res = ns["res"]
    assert res.status == "ok" and "python_law" in res.info
    # the exact model: e'' + 20 e' + 100 e = 0 from e(0) = -q_d, so after 5 s
    # |e| ~ 51 t exp(-10 t) |e(0)|, far below 1e-12 rad
    assert np.abs(res.error[-1]).max() < 1e-12
