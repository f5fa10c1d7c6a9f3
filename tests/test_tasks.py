"""The dm_control tasks, parameterised over the registry: conformance, specs, determinism."""

import dataclasses

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mjlos import tasks
from mjlos.core.controller import Controller
from mjlos.core.geometry import Cylinders
from mjlos.core.world import sample_world
from mjlos.errors import InputError
from mjlos.experiments.episode import run_episode
from mjlos.experiments.study import RunOptions, run
from mjlos.tasks import gym as mjlos_gym
from mjlos.tasks.plants import TaskPlant
from tests.helpers import conformance_case

SHORT = 25  # steps per episode in the conformance runs, so that episodes also end


# the four original tasks and the levels (tests/test_registry.py covers the rest of the registry)
CONFORMANCE = tasks.BASE_TASKS + tasks.LEVEL_TASKS

for _name in CONFORMANCE:
    globals()[f"TestConformance_{_name}"] = conformance_case(
        _name, SHORT, 3 * SHORT
    )  # two episode ends


def test_registry_names_and_tags():
    assert set(tasks.BASE_TASKS) == {
        f"recon_{p}_{f}" for p in ("sparse", "dense") for f in ("kinematic", "dynamic")
    }
    assert set(tasks.BASE_TASKS) <= set(tasks.ALL_TASKS)
    assert set(tasks.SUITE.tagged("level1")) == {"level1_kinematic", "level1_dynamic"}
    assert set(tasks.SUITE.tagged("dense", "forward", "plain")) == {
        "recon_dense_kinematic", "recon_dense_dynamic"
    }  # fmt: skip
    assert set(tasks.RELAY_TASKS) == set(tasks.SUITE.tagged("relay")) == {
        "relay_canyon_kinematic", "relay_canyon_dynamic"
    }  # fmt: skip


def test_bad_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match="recon_dense_kinematic"):
        tasks.load("recon_dense_flying")


@pytest.mark.parametrize("name", CONFORMANCE)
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


@pytest.mark.parametrize("name", CONFORMANCE)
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
    assert m["los_fraction_ray"] >= 0.97  # issue 15: >= 97 % on every seed (measured: 100 %)


@pytest.mark.parametrize("gym_id", [f"mjlos/{n}-v0" for n in CONFORMANCE])
def test_gymnasium_view_passes_the_checker(gym_id):
    env = gymnasium.make(gym_id, seed=0, max_steps=SHORT)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) >= {"uav_position", "rover_position", "los_phi_bar"}
    _, reward, _, _, _ = env.step(env.action_space.sample())
    assert 0.0 <= reward <= 1.0


def test_nearest_obstacles_observation_matches_geometry():
    """The k-nearest rows equal a brute-force sort by mjlos.core.geometry's distances."""
    from mjlos.core.geometry import planar_signed_distance, signed_distance
    from mjlos.core.world import WorldConfig, sample_world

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


@pytest.mark.parametrize("name", CONFORMANCE)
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


# --- for RL users: the episode's end, closing, the safety signals, a world per episode (issue 9)
def _gym(name="recon_sparse_kinematic", **kw):
    return mjlos_gym.make(name, **kw)


def test_gymnasium_step_after_the_end_raises_instead_of_resetting():
    env = _gym(seed=0, max_steps=2)
    with pytest.raises(mjlos_gym.ResetNeeded, match="call reset"):
        env.step(np.zeros(5))  # before the first reset
    env.reset(seed=0)
    for _ in range(2):
        *_, truncated, _ = env.step(np.zeros(5))
    assert truncated
    with pytest.raises(gymnasium.error.ResetNeeded, match="has ended"):
        env.step(np.zeros(5))
    with pytest.raises(InputError):  # the same error is the documented type too
        env.step(np.zeros(5))
    env.reset()
    env.step(np.zeros(5))


def test_calls_after_close_raise_clearly():
    g = _gym(seed=0, max_steps=5)
    g.reset(seed=0)
    g.close()
    g.close()  # twice is fine
    for call in (lambda: g.step(np.zeros(5)), lambda: g.reset(seed=0)):
        with pytest.raises(InputError, match="the environment is closed"):
            call()
    env = tasks.load("recon_sparse_kinematic", seed=0, max_steps=5)
    env.reset()
    env.close()
    for call in (lambda: env.step(np.zeros(5)), env.reset):
        with pytest.raises(InputError, match="the environment is closed"):
            call()


def test_dm_env_keeps_its_auto_reset_and_can_refuse_it():
    env = tasks.load("recon_sparse_kinematic", seed=0, max_steps=2)
    ts = env.reset()
    while not ts.last():
        ts = env.step(np.zeros(5))
    assert env.step(np.zeros(5)).first()  # dm_env's contract: this step is a reset
    strict = tasks.load("recon_sparse_kinematic", seed=0, max_steps=2, auto_reset=False)
    with pytest.raises(InputError, match="no episode has begun; call reset"):
        strict.step(np.zeros(5))
    ts = strict.reset()
    while not ts.last():
        ts = strict.step(np.zeros(5))
    with pytest.raises(InputError, match="episode 1 ended after 2 steps; call reset"):
        strict.step(np.zeros(5))


def _probe_world(block_los: bool):
    """The sparse seed-0 mission with one thin cylinder: between the starts (LOS blocked), or
    0.37 m ahead of the rover's hull (it touches when driven forward)."""
    w = sample_world("sparse", 0)
    c = (w.start_u[:2] + w.start_v[:2]) / 2 if block_los else w.start_v[:2] + [1.2, 0.0]
    height = 30.0 if block_los else 2.0
    extra = Cylinders(np.array([[*c, 0.0]]), np.array([0.5]), np.array([height]))
    obs = Cylinders(
        np.vstack([w.obstacles.centers, extra.centers]),
        np.concatenate([w.obstacles.radii, extra.radii]),
        np.concatenate([w.obstacles.heights, extra.heights]),
    )
    return dataclasses.replace(w, obstacles=obs)


def test_cost_is_one_when_los_is_lost_in_observation_and_info():
    env = _gym(world=_probe_world(block_los=True))
    obs, info = env.reset(seed=0)
    assert obs["los_ray_clear"][0] == 0.0 and obs["contact"][0] == 0.0
    assert obs["cost"][0] == 1.0
    assert info["cost"] == 1.0 and info["los_ray_clear"] is False and info["contact"] is False
    clear = _gym(seed=0)
    obs, info = clear.reset(seed=0)
    assert (obs["cost"][0], info["cost"], info["los_ray_clear"]) == (0.0, 0.0, True)


def test_cost_is_one_on_a_step_with_a_contact():
    env = tasks.load("recon_sparse_kinematic", world=_probe_world(block_los=False), max_steps=20)
    ts = env.reset()
    assert ts.observation["cost"][0] == 0.0
    costs, contacts = [], []
    for _ in range(15):
        ts = env.step(np.array([0.0, 0.0, 0.0, 2.0, 0.0]))  # the rover drives into the cylinder
        o = ts.observation
        assert o["cost"][0] == max(o["contact"][0], 1.0 - o["los_ray_clear"][0])
        costs.append(o["cost"][0])
        contacts.append(o["contact"][0])
    assert contacts[0] == 0.0 and max(contacts) == 1.0  # free at first, then touching
    assert costs == contacts  # LOS stays clear: the cost here is the contact's


def _obstacle_xy(env):
    m = env.physics.model
    i = m.name2id("obstacle_000", "geom")
    return m.geom_pos[i][:2].copy()


def test_a_new_world_per_episode_is_selected_by_the_reset_seed():
    from mjlos.core.geometry import segment_intersects

    env = _gym("recon_dense_kinematic", new_world_per_episode=True, max_steps=3)
    worlds = {}
    for seed in (5, 6, 5):
        obs, info = env.reset(seed=seed)
        task = env.unwrapped._env.task
        w = task.world
        assert info["world_seed"] == task.world_seed
        worlds.setdefault(seed, []).append(w.obstacles.centers)
        # the physics was recompiled for this world: its geoms and its ray agree with it
        assert np.allclose(_obstacle_xy(env.unwrapped._env), w.obstacles.centers[0][:2])
        blocked = segment_intersects(w.start_u, w.start_v, w.obstacles).any()
        assert obs["los_ray_clear"][0] == (0.0 if blocked else 1.0)
        assert np.array_equal(obs["goal_uav"], w.goal_u)
        env.step(env.action_space.sample())
    assert np.array_equal(worlds[5][0], worlds[5][1])
    assert not np.array_equal(worlds[5][0], worlds[6][0])
    fixed = _gym("recon_dense_kinematic", seed=0, fixed_world=True)
    fixed.reset(seed=5)
    a = fixed.unwrapped._env.task.world.obstacles.centers
    fixed.reset(seed=6)
    assert np.array_equal(a, fixed.unwrapped._env.task.world.obstacles.centers)  # off: one world
    check_env(env.unwrapped, skip_render_check=True)  # seeded resets are deterministic


def test_dm_env_new_world_per_episode_draws_from_the_task_random_state():
    def sequence():
        env = tasks.load("recon_sparse_dynamic", seed=3, new_world_per_episode=True, max_steps=2)
        out = []
        for _ in range(3):
            env.reset()
            out.append(env.task.world_seed)
        return out

    a = sequence()
    assert a == sequence() and len(set(a)) == 3
    with pytest.raises(InputError, match="cannot be combined with new_world_per_episode"):
        tasks.load(
            "recon_sparse_kinematic", world=sample_world("sparse", 1), new_world_per_episode=True
        )


def test_the_gym_spec_carries_the_episode_limit():
    env = gymnasium.make("mjlos/recon_sparse_kinematic-v0", seed=0)
    assert env.spec.max_episode_steps == tasks.DEFAULT_MAX_STEPS
    short = gymnasium.make("mjlos/recon_sparse_kinematic-v0", seed=0, max_episode_steps=7)
    short.reset(seed=0)
    ends = [short.step(np.zeros(5))[3] for _ in range(7)]
    assert ends == [False] * 6 + [True]  # truncated at the 7th step, not terminated


@pytest.mark.parametrize("fidelity", ["kinematic", "dynamic"])
def test_one_episode_one_answer_a_dm_env_loop_equals_mjlos_run(fidelity):
    """A user's own dm_env loop with ``ControllerPolicy.for_env`` flies ``mjlos run``'s episode
    bit for bit (dense seed 0, 200 steps); a bare ``Controller.from_world`` does not (its
    vehicles have no size)."""
    from mjlos.tasks.plants import ControllerPolicy

    world = sample_world("dense", 0)
    ep = run(world, RunOptions(fidelity=fidelity, max_steps=200))
    env = tasks.load(f"recon_dense_{fidelity}", seed=0, max_steps=200)
    policy = ControllerPolicy.for_env(env)
    ts, xs = env.reset(), []
    while True:
        xs.append(np.r_[ts.observation["uav_position"], ts.observation["rover_position"]])
        if ts.last():
            break
        ts = env.step(policy(ts))
    assert np.array_equal(np.array(xs), np.c_[ep.trajectory.x_u, ep.trajectory.x_v])
    bare = ControllerPolicy(Controller.from_world(world))
    ts = env.reset()
    for _ in range(200):
        ts = env.step(bare(ts))
    assert not np.array_equal(ts.observation["uav_position"], xs[-1][:3])


def test_reset_seed_k_plays_world_k():
    """Gymnasium's convention (issue 20): ``reset(seed=k)`` is world ``k`` of the preset (the
    world ``tasks.load(name, seed=k)`` has), recompiled in place; ``reset()`` keeps it."""
    env = _gym("recon_sparse_kinematic", seed=0, max_steps=3)
    for k in (7, 2, 7):
        obs, info = env.reset(seed=k)
        task = env.unwrapped._env.task
        assert (
            info["world_seed"] == k and task.world.to_json() == sample_world("sparse", k).to_json()
        )
        assert np.allclose(_obstacle_xy(env.unwrapped._env), task.world.obstacles.centers[0][:2])
        assert np.array_equal(obs["goal_uav"], task.world.goal_u)
    again, _ = env.reset()
    assert np.array_equal(again["uav_position"], obs["uav_position"])
    with pytest.raises(InputError, match="fixed_world: expected True or False"):
        mjlos_gym.make("recon_sparse_kinematic", fixed_world="yes")
    check_env(env.unwrapped, skip_render_check=True)


def test_the_normalised_variant_passes_the_checker_without_a_warning():
    """Bounded observation boxes (tasks.reconnaissance.OBS_BOUNDS) and [-1, 1] actions: Gymnasium's
    checker has nothing to say (issue 20's bar)."""
    import warnings

    env = gymnasium.make("mjlos/recon_sparse_kinematic-v0", normalize_actions=True, max_steps=20)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_the_progress_reward_pays_headway_only():
    """``reward="progress"`` (the learning researchers' finding: the default pays every step
    near the goals, so hovering there beats ending the episode). Standing still earns exactly
    0; the controller's episode, the link clear on every step, earns the telescoping sum
    ``100 (φ_0 − φ_T) + 10`` (the reach bonus), about 110; the default reward is unchanged."""
    from mjlos.tasks.plants import ControllerPolicy
    from mjlos.tasks.reconnaissance import PROGRESS_SCALE, REACH_BONUS

    env = tasks.load("recon_sparse_kinematic", seed=0, max_steps=1000, reward="progress")
    ts = env.reset()
    still = sum(env.step(np.zeros(5)).reward for _ in range(30))
    assert still == 0.0
    policy = ControllerPolicy.for_env(env)
    ts, total, clear = env.reset(), 0.0, True
    phi0 = env.task._share_left()
    while not ts.last():
        ts = env.step(policy(ts))
        total += ts.reward
        clear &= env.task.ray_clear
    assert env.task.reached() and clear
    phi_end = env.task._share_left()
    assert total == pytest.approx(PROGRESS_SCALE * (phi0 - phi_end) + REACH_BONUS, abs=1e-9)
    default = tasks.load("recon_sparse_kinematic", seed=0, max_steps=5)
    rewards = [default.step(np.zeros(5)).reward for _ in range(5)]
    assert all(0.0 <= r <= 1.0 for r in rewards[1:])
    with pytest.raises(InputError, match="reward: expected one of proximity, progress"):
        tasks.load("recon_sparse_kinematic", seed=0, reward="sparse")
