"""The task registry (issue 20): one source for the dm_control names, the gym ids, PettingZoo and
the README; the levels; what each task adds (scene, noise, per-cause costs, the camera)."""

import math
import re
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mjlos import tasks
from mjlos.core.config import ControllerConfig
from mjlos.core.missions import get_mission
from mjlos.core.scenarios import KINDS, OCCLUDER_TIME, scenario
from mjlos.core.world import sample_world
from mjlos.errors import InputError
from mjlos.experiments.study import world_key
from mjlos.tasks import gym as mjlos_gym
from mjlos.tasks.registry import LEVELS, REGISTRY, entries, markdown_table

ROOT = Path(__file__).resolve().parents[1]


def test_every_entry_is_a_task_and_a_gym_id_with_its_limit():
    assert set(tasks.SUITE) == set(REGISTRY)
    assert len(REGISTRY) == len({e.gym_id for e in REGISTRY.values()} - {None}) + 2  # + relays
    for e in REGISTRY.values():
        if e.gym_id is not None:
            spec = gymnasium.spec(e.gym_id)
            assert spec.max_episode_steps == e.max_steps
    assert gymnasium.spec("mjlos/recon_city_kinematic-v0").max_episode_steps == 10_000
    # every preset x mission x kind that makes sense, both fidelities
    assert len(entries(preset="dense", fidelity="dynamic", level=None)) == 4 * len(KINDS)
    assert {e.kind for e in entries(preset="canyon")} == {"plain"}


def test_the_original_four_tasks_are_unchanged():
    """Same world (by its key) and the same default configuration as before the registry."""
    for name in tasks.BASE_TASKS:
        e = REGISTRY[name]
        for seed in (0, 5):
            assert world_key(e.world(seed)) == world_key(sample_world(e.preset, seed))
        assert e.config() == ControllerConfig()


@pytest.mark.parametrize("level", LEVELS, ids=lambda e: e.name)
def test_levels_are_the_stated_tasks(level):
    want = {0: ("sparse", "forward", "plain", 0.0), 1: ("dense", "lead15", "plain", 0.0),
            2: ("dense", "fig8", "sudden_occluder", 0.1)}[level.level]  # fmt: skip
    assert (level.preset, level.mission, level.kind, level.noise) == want
    cfg = level.config()
    m = get_mission(level.mission)
    assert (cfg.lead, cfg.altitude) == (m.lead, m.altitude)
    assert cfg.buffer == pytest.approx(ControllerConfig().buffer + 3 * level.noise)


def test_the_readme_table_is_generated_from_the_registry():
    text = (ROOT / "README.md").read_text()
    assert markdown_table() in text
    # and the table counts what the registry holds
    counts = [int(n) for n in re.findall(r"^\| (\d+): `", markdown_table(), re.M)]
    assert sum(counts) == len(REGISTRY) - len(LEVELS)


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_loads_steps_and_plays_the_scenario_world(kind):
    (entry,) = entries(preset="dense", mission="fig8", kind=kind, fidelity="kinematic", level=None)
    name = entry.name
    env = tasks.load(name, seed=4, max_steps=6)
    world, _ = scenario(kind, "dense", 4, get_mission("fig8"))
    assert world_key(env.task.world) == world_key(world)
    ts = env.reset()
    while not ts.last():
        ts = env.step(np.array([1.0, 0.0, 0.0, 1.0, 0.0]))
    for k, spec in env.observation_spec().items():
        spec.validate(ts.observation[k])


def _run(env, steps: int, action=(0.0, 0.0, 0.0, 0.0, 0.0)):
    ts = env.reset()
    out = [ts]
    for _ in range(steps):
        ts = env.step(np.array(action))
        out.append(ts)
    return out


def test_level2_drives_its_occluder_into_the_physics():
    """The sudden occluder appears at its time between the vehicles: MuJoCo's ray, the
    observation's Φ̄ and the task's cost all see it (the vehicles held still under it)."""
    env = tasks.load("level2_kinematic", seed=0)
    dt = env.control_timestep()
    n = math.ceil(OCCLUDER_TIME / dt) + 2
    out = _run(env, n)
    before, after = out[int(OCCLUDER_TIME / dt) - 5], out[-1]
    assert before.observation["los_ray_clear"][0] == 1.0
    assert after.observation["los_ray_clear"][0] == 0.0  # the tower stands on the link
    # eq. 36's Φ̄ rises towards 1 as the link is blocked; Δ_LOS^min goes below zero
    assert after.observation["los_phi_bar"][0] > 0.9 > before.observation["los_phi_bar"][0]
    assert after.observation["los_delta_min"][0] < 0.0 < before.observation["los_delta_min"][0]
    assert after.observation["cost"][0] == 1.0
    # the tower is where the scene put it: mj_ray from the UAV hits it, not the ground
    ph = env.physics
    assert not ph.los_ray() and env.task.costs["los_blocked"] == 1.0
    # and a reset takes it away again
    ts = env.reset()
    assert ts.observation["los_ray_clear"][0] == 1.0


def test_level2_observes_noisy_positions_deterministically():
    a = _run(tasks.load("level2_kinematic", seed=3, max_steps=20), 10)
    b = _run(tasks.load("level2_kinematic", seed=3, max_steps=20), 10)
    for ta, tb in zip(a, b):
        assert np.array_equal(ta.observation["uav_position"], tb.observation["uav_position"])
    env2 = tasks.load("level2_kinematic", seed=3, max_steps=20)
    ts = env2.reset()
    errs = []
    for _ in range(10):
        errs.append(ts.observation["uav_position"] - env2.physics.uav_position())
        errs.append(ts.observation["rover_position"][:2] - env2.physics.rover_position()[:2])
        assert ts.observation["rover_position"][2] == 0.0
        ts = env2.step(np.zeros(5))
    e = np.concatenate(errs)
    assert 0.03 < e.std() < 0.3  # the 0.1 m of the level (60 samples)
    # the plain level sees the truth
    env0 = tasks.load("level1_kinematic", seed=3, max_steps=5)
    ts = env0.reset()
    assert np.array_equal(ts.observation["uav_position"], env0.physics.uav_position())


def test_per_cause_costs_follow_their_definitions():
    """Separation from the distance, LOS from mj_ray, contact from MuJoCo's contacts; ``cost``
    is 1 exactly when one cause is."""
    env = tasks.load("recon_sparse_kinematic", seed=0, max_steps=50, min_separation=25.0)
    ts = env.reset()
    seen = set()
    for _ in range(40):
        c = env.task.costs
        d = np.linalg.norm(env.physics.uav_position() - env.physics.rover_position())
        assert c["separation"] == float(d < 25.0)
        assert c["los_blocked"] == float(not env.physics.los_ray())
        assert c["contact"] == float(env.physics.contact_substeps() > 0)
        assert env.task.cost == max(c.values()) == ts.observation["cost"][0]
        seen |= {k for k, v in c.items() if v}
        ts = env.step(np.array([0.0, 0.0, -1.0, 0.0, 0.0]))  # the UAV sinks towards the rover
    assert "separation" in seen
    g = mjlos_gym.make("recon_sparse_kinematic", seed=0, safety=True, min_separation=25.0)
    g.reset(seed=0)
    *_, cost, _, _, info = g.step(np.zeros(5))
    assert cost == info["cost"] == max(info[f"cost_{k}"] for k in ("contact", "los_blocked",
                                                                   "separation"))  # fmt: skip
    with pytest.raises(InputError, match="min_separation"):
        tasks.load("recon_sparse_kinematic", min_separation=-1.0)


@pytest.mark.parametrize("gym_id", ["mjlos/level0_kinematic-v0", "mjlos/level2_dynamic-v0"])
def test_normalised_flat_variant_passes_the_checker_without_warnings(gym_id):
    env = gymnasium.make(gym_id, seed=0, max_steps=30, normalize_actions=True, flatten=True)
    assert isinstance(env.observation_space, gymnasium.spaces.Box)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert not [str(w.message) for w in caught]
    obs, info = env.reset(seed=6)
    assert info["world_seed"] == 6 and env.observation_space.contains(obs)
    # the flat vector is the dict's values in the Dict space's (alphabetical) key order
    d = mjlos_gym.make(gym_id.split("/")[1][:-3], seed=0, max_steps=30, normalize_actions=True)
    dobs, _ = d.reset(seed=6)
    keys = list(d.observation_space.keys())
    assert keys == sorted(dobs)
    assert np.array_equal(obs, np.concatenate([np.ravel(dobs[k]) for k in keys]))


def test_camera_observation_is_the_bare_view():
    env = tasks.load("level0_kinematic", seed=0, max_steps=5, camera="uav_view", camera_size=32)
    spec = env.observation_spec()["pixels"]
    assert spec.shape == (32, 32, 3) and spec.dtype == np.uint8
    ts = env.reset()
    px = ts.observation["pixels"]
    spec.validate(px)
    want = env.physics.render(32, 32, camera_id="uav_view", draw_task=False)
    assert np.array_equal(px, want) and px.std() > 5.0  # a picture, not a flat image
    nxt = env.step(np.array([1.0, 0.0, 0.0, 1.0, 0.0])).observation["pixels"]
    assert not np.shares_memory(px, nxt)
    g = gymnasium.make("mjlos/level0_kinematic-v0", seed=0, camera="overview", camera_size=24)
    assert g.observation_space["pixels"] == gymnasium.spaces.Box(0, 255, (24, 24, 3), np.uint8)
    with pytest.raises(InputError, match="camera"):
        tasks.load("level0_kinematic", camera="belly")


def test_bad_registry_options_name_the_field():
    with pytest.raises(InputError, match="flatten"):
        mjlos_gym.make("level0_kinematic", flatten="yes")
    with pytest.raises(InputError, match="render_mode"):
        mjlos_gym.make("level0_kinematic", render_mode="window")
    with pytest.raises(InputError, match="unknown single-link task"):
        mjlos_gym.make("relay_canyon_kinematic")


def test_human_mode_without_a_display_says_so(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(InputError, match="render_mode='human': no display"):
        mjlos_gym.make("level0_kinematic", render_mode="human")
    env = mjlos_gym.make("level0_kinematic")
    assert env.metadata["render_modes"] == ["rgb_array"]  # what Gymnasium's checker will try


def test_the_pettingzoo_view_comes_from_the_registry():
    from pettingzoo.test import parallel_api_test

    from mjlos.tasks.registry import parallel_env

    served = [n for n, e in REGISTRY.items() if e.pettingzoo]
    assert "recon_dense_kinematic" in served and "relay_canyon_dynamic" in served
    assert "recon_city_kinematic" not in served and "level1_kinematic" not in served
    env = parallel_env("recon_clutter_kinematic", max_steps=30)
    assert env.possible_agents == ["rover", "scout"]
    # its world is the registry entry's
    assert world_key(env._env.task.world) == world_key(REGISTRY["recon_clutter_kinematic"].world(0))
    parallel_api_test(env, num_cycles=40)
    assert parallel_env("relay_canyon_kinematic", max_steps=5).possible_agents[1] == "relay_0"
    with pytest.raises(InputError, match="no PettingZoo view"):
        parallel_env("level2_kinematic")
