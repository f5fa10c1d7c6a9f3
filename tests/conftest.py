import numpy as np
import pytest

from mjlos.core.world import sample_world


@pytest.fixture(scope="session")
def dense0():
    return sample_world("dense", 0)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
