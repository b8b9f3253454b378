"""The gallery (examples/*.py) runs as it is, each script draws its figure, and
the documentation site builds without warnings (the gallery not executed there:
this file runs it)."""

import runpy
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import manipctl as mc  # noqa: E402
from manipctl import metrics  # noqa: E402

pytestmark = pytest.mark.slow  # the gallery examples and the docs build (make test-fast leaves it out)

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "examples").glob("plot_*.py"))


def test_the_gallery_has_at_least_ten_examples():
    assert len(SCRIPTS) >= 10, [s.name for s in SCRIPTS]
    for s in SCRIPTS:  # sphinx-gallery's format: a docstring with an underlined title
        lines = s.read_text().split('"""')[1].strip().splitlines()
        assert set(lines[1]) == {"="} and len(lines[1]) >= len(lines[0]), s.name


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_each_example_runs_and_draws(script, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    plt.close("all")
    ns = runpy.run_path(str(script), run_name="__main__")
    figs = [plt.figure(k) for k in plt.get_fignums()]
    assert figs, f"{script.name} drew no figure"
    assert all(any(ax.has_data() for ax in f.axes) for f in figs), script.name  # no empty plot
    lines = [ln for f in figs for ax in f.axes for ln in ax.lines]
    assert all(np.isfinite(np.asarray(ln.get_ydata(), float)).any() for ln in lines)
    plt.close("all")
    check = CHECKS.get(script.stem)
    if check is not None:
        check(ns)


def _computed_torque(ns):
    runs = ns["runs"]
    python, compiled = runs["computed torque (Python)"], runs["computed torque (compiled)"]
    assert "python_law" in python.info and "python_law" not in compiled.info
    assert np.abs(python.q - compiled.q).max() < 1e-9  # one function, two paths
    late = python.t >= 5.0
    ct, sl = (np.abs(r.error[late]).max() for r in (compiled, runs["Slotine-Li"]))
    assert sl < 0.1 * ct, (sl, ct)  # the wrong payload: adaptation beats the fixed model


def _pd_gravity(ns):
    assert ns["runs"]["exact g"].metrics["final_error"] < 1e-9
    assert abs(ns["runs"]["10 % wrong g"].metrics["final_error"] - 0.052) < 1e-3  # Fig. 15


def _step_api(ns):
    assert np.abs(ns["qs"] - ns["sim"].q).max() < 1e-12  # the loop is simulate(mode="zoh")


def _mujoco(ns):
    assert np.abs(ns["mj"].q - ns["own"].q).max() < 1e-9


def _slotine_li(ns):
    claims = ns["res"].metrics["claims"]
    assert claims and all(c["passed"] for c in claims.values()), claims


def _friction(ns):
    assert ns["errors"]["coulomb"].max() < 5.0 < ns["errors"]["viscous"].max()  # % of each joint's RMS torque
    with_cols, without = (metrics.value("rms_error_last_half", r) for r in ns["runs"].values())
    assert with_cols < 0.2 * without


def _payload(ns):
    assert abs(ns["pl"].mass / 1.5 - 1) < 0.02 and np.abs(ns["pl"].com - ns["tool"]["com"]).max() < 5e-3


CHECKS = {
    "plot_friction": _friction,
    "plot_payload": _payload,
    "plot_computed_torque_vs_slotine_li": _computed_torque,
    "plot_pd_gravity": _pd_gravity,
    "plot_step_api": _step_api,
    "plot_mujoco_plant": _mujoco,
    "plot_slotine_li": _slotine_li,
}


def test_the_docs_build_without_warnings(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-q",
         "-D", "plot_gallery=0", str(ROOT / "docs"), str(tmp_path / "html")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    api = (ROOT / "docs" / "api.rst").read_text()
    missing = [n for n in mc.__all__ if f":: {n}\n" not in api]
    assert not missing, missing  # every public name has its entry
    html = tmp_path / "html"
    for page in ("api.html", "guide.html", "formats/scenario.html", "formats/sweep.html",
                 "auto_examples/index.html"):  # fmt: skip
        assert (html / page).is_file(), page
    assert "SlotineLi" in (html / "api.html").read_text()
