"""The example scripts run as they are (so they cannot rot), and show what they say."""

import runpy
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).parents[1] / "examples"


def test_computed_torque_against_slotine_li():
    ns = runpy.run_path(str(EXAMPLES / "computed_torque_vs_slotine_li.py"))
    runs = ns["runs"]
    python, compiled = runs["computed torque (Python)"], runs["computed torque (compiled)"]
    assert "python_law" in python.info and "python_law" not in compiled.info
    assert np.abs(python.q - compiled.q).max() < 1e-10  # one function, two paths
    late = python.t >= 5.0
    ct, sl = (np.abs(r.error[late]).max() for r in (compiled, runs["Slotine-Li"]))
    assert sl < 0.1 * ct, (sl, ct)  # the wrong payload: adaptation beats the fixed model
