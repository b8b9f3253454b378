"""The wheel ships what the package needs: built here, installed into a fresh
virtual environment outside the repository, it lists, runs and checks.

The fresh environment takes manipctl from the wheel only (``--no-deps``); its
dependencies (NumPy, numba, Pinocchio, ...) come from this environment's
site-packages through a .pth line, so the test needs no download. The test
asserts that ``manipctl`` is imported from the wheel's copy, not the checkout.

numba's on-disk cache of the checkout is copied beside the installed sources: the
wheel's files are the same, and compiling every kernel afresh takes minutes (390 s
for the first ``manipctl list`` on the 2-core development machine), which this
suite's time budget cannot hold."""

import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the wheel: built and installed into a fresh environment (make test-fast leaves it out)

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, timeout=600):
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert out.returncode in (0,), f"{cmd}: {out.returncode}\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    return out.stdout


def test_the_wheel_installs_and_runs_from_a_fresh_environment(tmp_path):
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(ROOT)], tmp_path)
    (wheel,) = dist.glob("manipctl-*.whl")
    env = tmp_path / "env"
    venv.EnvBuilder(with_pip=True).create(env)
    py = env / "bin" / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     tmp_path).strip())  # fmt: skip
    deps = sysconfig.get_paths()["purelib"]  # this environment's packages, .pth files included
    (site / "deps.pth").write_text(f"import site; site.addsitedir({deps!r})\n")
    _run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)], tmp_path)
    src, installed = ROOT / "src" / "manipctl", site / "manipctl"
    for f in [*src.rglob("*.nbi"), *src.rglob("*.nbc")]:  # before the first import
        target = installed / f.relative_to(src)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(f, target)
    where = _run([str(py), "-c", "import manipctl; print(manipctl.__file__)"], tmp_path).strip()
    assert where.startswith(str(site)), where  # the wheel's copy, not the checkout
    for data in ("scenarios/pd-gravity.toml", "sweeps/robustness.toml", "robots/data/two_link.urdf",
                 "robots/data/two_link.xml"):  # the package data, inside the wheel  # fmt: skip
        assert (installed / data).is_file(), data
    work = tmp_path / "elsewhere"
    work.mkdir()
    manipctl = str(env / "bin" / "manipctl")
    assert "pd-gravity" in _run([manipctl, "list"], work)
    _run([manipctl, "run", "pd-gravity", "--out", "out", "--no-plots"], work)  # its claims hold
    assert (work / "out" / "pd-gravity" / "trajectory.npz").is_file()
    _run([manipctl, "run", "pd-gravity", "--plant", "mujoco", "--out", "out", "--no-plots",
          "--t-final", "2"], work)  # the shipped MJCF, read by MuJoCo  # fmt: skip
    assert "panda" in _run([manipctl, "check", "--robot", "panda", "--states", "3"], work).lower()
    assert "robustness" in _run([manipctl, "sweep", "--help"], work)  # the shipped sweeps
