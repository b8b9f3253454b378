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
