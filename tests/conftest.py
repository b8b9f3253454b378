from pathlib import Path

import numpy as np
import pytest

import manipctl as mc


@pytest.fixture(scope="session")
def arm():
    return mc.TwoLinkArm()


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(12345)


#: the URDF test arm with a fixed joint in the middle of its chain
FIXED_URDF = Path(__file__).parent / "data" / "fixed_middle.urdf"


@pytest.fixture(scope="session")
def robots():
    """The four URDF arms the kernel tests compare (test_urdf, test_chain)."""
    from manipctl.robots.urdf import UrdfRobot

    return {
        "two-link": UrdfRobot.two_link(),
        "ur5": UrdfRobot.from_example("ur5"),
        "panda": UrdfRobot.from_example("panda"),
        "fixed-middle": UrdfRobot.from_urdf(FIXED_URDF, tip="tool"),
    }


@pytest.fixture(scope="session")
def panda(robots):
    return robots["panda"]


@pytest.fixture(scope="session")
def ur5(robots):
    return robots["ur5"]


@pytest.fixture
def run_changed(tmp_path, capsys):
    """``run(name, old, new)``: ``manipctl run`` of the built-in scenario ``name`` with
    its text ``old`` (which must be there) replaced once by ``new``; returns (exit code,
    stderr)."""
    from manipctl.cli import main
    from manipctl.scenarios import scenario_path

    def run(name, old, new):
        text = scenario_path(name).read_text()
        assert old in text
        (tmp_path / "changed.toml").write_text(text.replace(old, new, 1))
        code = main(["run", str(tmp_path / "changed.toml"), "--no-plots", "--out", str(tmp_path / "out")])
        return code, capsys.readouterr().err

    return run
