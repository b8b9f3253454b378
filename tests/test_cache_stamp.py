"""numba's on-disk cache checks a kernel's own file only; manipctl stamps every cache
entry with the sources of manipctl and of the kernel's own package
(kernel_types.dependency_stamp), so an edited helper in another file is compiled
again, never run stale (issue 42). On a copy of the package: a user's law package
whose kernel calls its own helper in another file and manipctl's so3.exp_into."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

HELPERS = "from manipctl import kernel_types as kt\n\n\n@kt.jit(cache=True)\ndef gain():\n    return 2.0\n"
LAW = """import numpy as np

from manipctl import kernel_types as kt
from manipctl.so3 import exp_into

from .helpers import gain


@kt.jit(cache=True)
def law(x):
    R = np.empty((3, 3))
    exp_into(x, 0.0, 0.0, R)
    return gain() * R[1, 1]
"""
RUN = ("import userlaw.law as L; v = L.law(0.3); s = L.law.stats; "
       "print(repr(v), s.cache_hits.get((L.law.signatures or [None])[0], 0), len(s.cache_misses))")  # fmt: skip


def _run(site: Path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", RUN], env=env, cwd=site, capture_output=True, text=True,
                         timeout=300, check=True)  # fmt: skip
    value, hits, misses = out.stdout.split()
    return float(value), int(hits), int(misses)


@pytest.fixture
def site(tmp_path):
    site = tmp_path / "site"
    shutil.copytree(ROOT / "src" / "manipctl", site / "manipctl", ignore=shutil.ignore_patterns("__pycache__"))
    (site / "userlaw").mkdir()
    (site / "userlaw" / "__init__.py").write_text("")
    (site / "userlaw" / "helpers.py").write_text(HELPERS)
    (site / "userlaw" / "law.py").write_text(LAW)
    return site


def _cos_series(x: float) -> float:
    """R[1, 1] of exp_into by its small-angle series: 1 - (1/2 - x^2/24) x^2."""
    return 1.0 - (0.5 - x * x / 24.0) * x * x


def test_an_edited_helper_in_another_file_is_compiled_again(site):
    import math

    v, hits, misses = _run(site)  # compiled and cached
    assert v == pytest.approx(2.0 * math.cos(0.3), rel=1e-15) and misses == 1
    v, hits, misses = _run(site)  # the cache, nothing compiled
    assert v == pytest.approx(2.0 * math.cos(0.3), rel=1e-15) and (hits, misses) == (1, 0)
    # the user's own helper, in another file of their package: the new number
    (site / "userlaw" / "helpers.py").write_text(HELPERS.replace("2.0", "3.0"))
    v, hits, misses = _run(site)
    assert v == pytest.approx(3.0 * math.cos(0.3), rel=1e-15) and misses == 1
    # manipctl's helper (so3.exp_into's series threshold): the new number, not the cached one
    so3 = site / "manipctl" / "so3.py"
    text = so3.read_text()
    assert "\nSMALL = " in text
    lines = [("SMALL = 1.0  # edited by the test" if line.startswith("SMALL = ") else line)
             for line in text.splitlines()]  # fmt: skip
    so3.write_text("\n".join(lines) + "\n")
    v, hits, misses = _run(site)
    assert misses == 1 and v == pytest.approx(3.0 * _cos_series(0.3), rel=1e-15)
    assert abs(v - 3.0 * math.cos(0.3)) > 1e-6  # the two numbers differ: the test can tell them apart
    v, hits, misses = _run(site)  # and that compiled entry is the cache from now on
    assert (hits, misses) == (1, 0) and v == pytest.approx(3.0 * _cos_series(0.3), rel=1e-15)


def test_the_unstamped_folders_hold_no_compiled_code():
    from manipctl import kernel_types as kt

    for folder in kt.UNSTAMPED:
        for path in (kt.PACKAGE_ROOT / folder).rglob("*.py"):
            text = path.read_text()
            assert not any(w in text for w in ("jit(", "kernel(", "njit", "cfunc")), path
