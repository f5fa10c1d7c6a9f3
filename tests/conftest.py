import numpy as np
import pytest

from mjlos.core.world import sample_world

# The longest test files (seconds on 2 cores with a warm numba cache, 2026-12-24), run first so
# that pytest-xdist's workers finish together (`.ci/run` passes --no-loadscope-reorder, which
# keeps this order); the others follow in their usual order. Scheduling only: no result depends
# on it.
LONG_FILES = (
    "test_physics_bars.py",  # 72
    "test_compare.py",  # 45
    "test_web_viewer.py",  # 40
    "test_chain.py",  # 39
    "test_baselines.py",  # 38
    "test_episode.py",  # 28
    "test_vector.py",  # 25 (2026-12-24: the shared-memory link's tests)
    "test_scenarios.py",  # 25
    "test_tasks.py",  # 20
    "test_city.py",  # 19
    "test_viewer.py",  # 14
    "test_hardening.py",  # 14
    "test_viz_video.py",  # 11
)


def pytest_configure(config):
    """In a pytest-xdist worker, its share of numba's compile first (:mod:`tests.warmup`)."""
    from tests.warmup import run_share

    run_share()


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: files stay whole


@pytest.fixture(scope="session")
def dense0():
    return sample_world("dense", 0)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
