"""The dm_control tasks, parameterised over the registry: conformance, specs, determinism."""

import unittest

import gymnasium
import numpy as np
import pytest
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env
from mjlos.tasks import gym as mjlos_gym
from mjlos.tasks.plants import TaskPlant

from mjlos import tasks
from mjlos.controller import Controller
from mjlos.episode import run_episode
from mjlos.study import RunOptions, run

SHORT = 25  # steps per episode in the conformance runs, so that episodes also end


def _conformance_case(name):
    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            return tasks.load(name, seed=1, max_steps=SHORT)

        def make_action_sequence(self):
            rng = np.random.default_rng(0)
            spec = self.environment.action_spec()
            for _ in range(3 * SHORT):  # long enough to cross two episode ends
                yield rng.uniform(spec.minimum, spec.maximum)

    Case.__name__ = Case.__qualname__ = f"TestConformance_{name}"
    return Case


for _name in tasks.ALL_TASKS:
    globals()[f"TestConformance_{_name}"] = _conformance_case(_name)


def test_registry_names_and_tags():
    assert set(tasks.ALL_TASKS) == {
        f"recon_{p}_{f}" for p in ("sparse", "dense") for f in ("kinematic", "dynamic")
    }
    assert set(tasks.SUITE.tagged("dense")) == {"recon_dense_kinematic", "recon_dense_dynamic"}
    assert set(tasks.SUITE.tagged("dynamic")) == {"recon_sparse_dynamic", "recon_dense_dynamic"}


def test_bad_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match="recon_dense_kinematic"):
        tasks.load("recon_dense_flying")


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_observations_match_specs_and_rewards_in_unit_interval(name):
    env = tasks.load(name, seed=2, max_steps=40)
    spec = env.observation_spec()
    rng = np.random.default_rng(1)
    ts = env.reset()
    a_spec = env.action_spec()
    while True:
        assert set(ts.observation) == set(spec)
        for k, v in ts.observation.items():
            spec[k].validate(v)
            assert np.all(np.isfinite(v)), k
        if ts.reward is not None:
            assert 0.0 <= ts.reward <= 1.0
        if ts.last():
            break
        ts = env.step(rng.uniform(a_spec.minimum, a_spec.maximum))
    obs = ts.observation
    assert obs["obstacles_near_uav"].shape == (5, 5)
    assert 0.0 <= obs["los_phi_bar"][0] < 1.0


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_same_seed_same_episode(name):
    def episode():
        env = tasks.load(name, seed=3, max_steps=30)
        w = env.task.world
        tr = run_episode(Controller.from_world(w), TaskPlant(env), w.goal_u, w.goal_v)
        return tr.columns()

    a, b = episode(), episode()
    for k in a:
        if k != "compute_time":
            assert np.array_equal(a[k], b[k]), k


def test_different_seeds_are_different_worlds():
    a, b = tasks.load("recon_dense_kinematic", seed=0), tasks.load("recon_dense_kinematic", seed=1)
    assert not np.array_equal(a.task.world.obstacles.centers, b.task.world.obstacles.centers)


def test_action_outside_the_spec_is_rejected_clearly():
    env = tasks.load("recon_sparse_kinematic", seed=0, max_steps=5)
    env.reset()
    with pytest.raises(ValueError, match="action: expected 5 finite numbers"):
        env.step(np.array([np.nan, 0, 0, 0, 0]))


def test_reset_keeps_the_world_and_restores_the_start():
    env = tasks.load("recon_dense_dynamic", seed=0, max_steps=20)
    first = env.reset().observation
    for _ in range(10):
        env.step(np.array([1.0, 0.5, 0.0, 1.0, 0.0]))
    again = env.reset().observation
    for k in first:
        assert np.array_equal(first[k], again[k]), k


@pytest.mark.slow
@pytest.mark.parametrize("name", ["recon_dense_kinematic", "recon_dense_dynamic"])
def test_controller_policy_reaches_both_goals_without_collision(name):
    fidelity = name.split("_")[2]
    m = run(tasks.load(name, seed=0).task.world, RunOptions(fidelity=fidelity)).metrics
    assert m["reached"], m["failure"]
    assert m["collisions"] == 0 and m["collisions_contact"] == 0
    assert m["los_fraction_ray"] >= 0.99


@pytest.mark.parametrize("gym_id", mjlos_gym.GYM_IDS)
def test_gymnasium_view_passes_the_checker(gym_id):
    env = gymnasium.make(gym_id, seed=0, max_steps=SHORT)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) >= {"uav_position", "rover_position", "los_phi_bar"}
    _, reward, _, _, _ = env.step(env.action_space.sample())
    assert 0.0 <= reward <= 1.0


def test_nearest_obstacles_observation_matches_geometry():
    """The k-nearest rows equal a brute-force sort by mjlos.geometry's distances."""
    from mjlos.geometry import planar_signed_distance, signed_distance
    from mjlos.world import WorldConfig, sample_world

    w = sample_world(WorldConfig(n_obstacles=30, n_elevated=4), 0)
    env = tasks.make_environment(w, "kinematic")
    env.reset()
    rng = np.random.default_rng(0)
    table = w.obstacles.as_array()
    for _ in range(100):
        x = np.array([*rng.uniform(0, 100, 2), rng.uniform(0, 30)])
        for planar, fn in ((False, signed_distance), (True, planar_signed_distance)):
            order = np.argsort(fn(x, w.obstacles), kind="stable")[:5]
            expected = table[order].copy()
            expected[:, :3] -= x
            assert np.allclose(env.task.nearest_obstacles(x, planar), expected)


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_consecutive_observations_never_share_memory(name):
    """dm_control's suite check: an observation must not be a view a later step overwrites."""
    env = tasks.load(name, seed=0, max_steps=10)
    prev = env.reset().observation
    action = np.array([1.0, 0.5, 0.2, 1.0, 0.5])
    for _ in range(5):
        obs = env.step(action).observation
        for k in obs:
            assert not np.shares_memory(obs[k], prev[k]), k
        prev = obs


@pytest.mark.parametrize("fidelity", ["kinematic", "dynamic"])
def test_physics_copy_and_pickle_step_like_the_original(fidelity):
    """All of LOSPhysics's changing state lives in mjData: a copy (and an unpickled one) takes
    exactly the same next steps, held command and contact count included."""
    import pickle

    env = tasks.load(f"recon_dense_{fidelity}", seed=0)
    env.reset()
    for _ in range(8):
        env.step(np.array([1.5, 1.0, 0.3, 1.2, 0.8]))
    ph = env.physics
    twins = [ph.copy(), ph.copy(share_model=True), pickle.loads(pickle.dumps(ph))]
    for p in (ph, *twins):
        p.step(23)  # no new command: each must keep holding the last one
    for t in twins:
        assert np.array_equal(t.data.qpos, ph.data.qpos)
        assert np.array_equal(t.data.qvel, ph.data.qvel)
        assert t.command()[0].tolist() == [1.5, 1.0, 0.3]
        assert t.contact_substeps() == ph.contact_substeps()
