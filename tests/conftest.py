import numpy as np
import pytest

import manipctl as mc


@pytest.fixture(scope="session")
def arm():
    return mc.TwoLinkArm()


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(12345)
