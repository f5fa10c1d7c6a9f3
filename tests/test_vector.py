"""WorkerVectorEnv (issue 20): the SyncVectorEnv's semantics over worker processes."""

import numpy as np
import pytest

from mjlos.errors import InputError
from mjlos.tasks.vector import BatchedSyncVectorEnv, WorkerVectorEnv, make_vector


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return np.array_equal(a, b)


@pytest.mark.parametrize(("flatten", "local"), [(True, True), (False, True), (True, False)])
def test_worker_vector_env_steps_like_the_sync_one(flatten, local):
    """Five copies in two shares (3 + 2: this process and a worker, or two workers) against
    SyncVectorEnv, through two episode ends: observations, rewards, ends and every info key,
    step for step."""
    from functools import partial

    from gymnasium.vector import SyncVectorEnv

    from mjlos.tasks.gym import make

    kw = dict(normalize_actions=True, flatten=flatten, max_steps=40)
    fns = [partial(make, "level0_kinematic", seed=i, **kw) for i in range(5)]
    a = SyncVectorEnv(fns)  # Gymnasium's own, the reference
    b = WorkerVectorEnv(fns, workers=2, local=local)
    c = make_vector("level0_kinematic", 5, workers=1, seed=0, **kw)  # BatchedSyncVectorEnv
    assert isinstance(b, WorkerVectorEnv) and sorted(b._sizes) == [2, 3]
    assert isinstance(c, BatchedSyncVectorEnv)
    try:
        assert b.observation_space == a.observation_space == c.observation_space
        assert b.action_space == a.action_space == c.action_space
        ra, rb, rc = a.reset(seed=3), b.reset(seed=3), c.reset(seed=3)
        assert _same(ra[0], rb[0]) and _same(ra[1], rb[1])
        assert _same(ra[0], rc[0]) and _same(ra[1], rc[1])
        assert list(rb[1]["world_seed"]) == [3, 4, 5, 6, 7]  # env i plays world seed + i
        rng = np.random.default_rng(0)
        ended = 0
        for _ in range(90):
            act = rng.uniform(-1, 1, (5, 5))
            ra, rb, rc = a.step(act), b.step(act), c.step(act)
            for x, y, z in zip(ra, rb, rc):
                assert _same(x, y) and _same(x, z)
            assert list(ra[4]) == list(rb[4]) == list(rc[4])  # the info keys, in order
            ended += int(ra[3].sum())
        assert ended >= 5  # every copy reached its step limit at least once
    finally:
        a.close()
        b.close()
        c.close()
    with pytest.raises(InputError, match="closed"):
        b.step(np.zeros((5, 5)))


def test_bad_arguments_and_worker_errors_are_clear():
    with pytest.raises(InputError, match="workers"):
        make_vector("level0_kinematic", 2, workers=3)
    with pytest.raises(InputError, match="num_envs"):
        make_vector("level0_kinematic", 0)
    env = make_vector("level0_kinematic", 2, workers=2, normalize_actions=True)
    try:
        env.reset(seed=0)
        bad = np.zeros((2, 5))
        bad[1, 2] = np.nan
        with pytest.raises(InputError, match=r"action\[2\]"):  # raised in a worker, named here
            env.step(bad)
    finally:
        env.close()


def test_batched_infos_are_gymnasiums_add_info():
    """The key-by-key merge equals ``VectorEnv._add_info`` applied environment by environment:
    values of every type (the array typed by the first value), keys some environments lack, the
    masks and the key order; a dict value is left to ``_add_info`` (None)."""
    from types import SimpleNamespace

    from gymnasium.vector import VectorEnv

    from mjlos.tasks.vector import _batched_infos

    infos = [
        {"a": 1.5, "b": 3, "c": True, "arr": np.arange(3.0), "obj": "x"},
        {"b": 4, "d": np.float32(2.0), "a": 2.5},
        {},
        {"c": False, "arr": np.ones(3), "obj": None, "d": 7},
    ]
    want, env = {}, SimpleNamespace(num_envs=len(infos))
    for i, info in enumerate(infos):
        want = VectorEnv._add_info(env, want, info, i)
    got = _batched_infos(infos, len(infos))
    assert list(got) == list(want)
    for k in want:
        assert got[k].dtype == want[k].dtype and got[k].shape == want[k].shape, k
        assert (
            np.array_equal(got[k], want[k])
            if got[k].dtype != object
            else list(got[k]) == list(want[k])
        )
    assert _batched_infos([{"nested": {"x": 1}}], 1) is None
