"""The relay chain's interfaces (issue 19): the dm_control tasks ``relay_*`` and the PettingZoo
``ParallelEnv``; the dm_env loop and ``run_chain`` agree step for step."""

import numpy as np
import pytest

from mjlos import tasks
from mjlos.core.chain import ChainController
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.missions import get_mission
from mjlos.core.visibility import link_clear
from mjlos.core.world import sample_world
from mjlos.errors import InputError
from mjlos.experiments.relays import run_chain
from mjlos.experiments.study import vehicle_sizes

pettingzoo = pytest.importorskip("pettingzoo")
from pettingzoo.test import parallel_api_test  # noqa: E402

from mjlos.tasks.multiagent import OBS_SIZE, ChainParallelEnv, agent_names  # noqa: E402
from tests.helpers import conformance_case  # noqa: E402

SHORT = 20


def test_the_tasks_canyon_is_the_lead30_missions():
    m = get_mission("lead30")
    assert (tasks.CANYON_LEAD, tasks.CANYON_ALTITUDE, tasks.CANYON_START_AHEAD) == (
        m.lead, m.altitude, m.start_ahead
    )  # fmt: skip
    assert tasks.canyon_world(3).to_json() == m.world("canyon", 3).to_json()


for _name in tasks.RELAY_TASKS:
    globals()[f"TestConformance_{_name}"] = conformance_case(_name, SHORT, 2 * SHORT + 3)


def _controller(env, fidelity):
    r_u, r_v, h_v = vehicle_sizes(fidelity)
    t = env.task
    return ChainController.from_world(
        t.world, t.config, t.chain, radius_u=r_u, radius_v=r_v, height_v=h_v
    )


def _drive(env, ctl, steps=None):
    """The chain controller through the dm_env loop: positions, commands, observations."""
    ts = env.reset()
    xs, obs = [], []
    while not ts.last() and (steps is None or len(xs) < steps):
        o = ts.observation
        out = ctl.step(o["uav_positions"], o["rover_position"])
        xs.append(np.vstack([o["uav_positions"], o["rover_position"][None]]))
        obs.append(o)
        ts = env.step(np.concatenate([out.v_u.ravel(), out.v_v[:2]]))
    return np.array(xs), obs, ts


@pytest.mark.parametrize("fidelity", ["kinematic", "dynamic"])
def test_one_episode_one_answer_task_loop_equals_run_chain(fidelity):
    """The controller through ``relay_canyon_*`` and ``run_chain`` on the bare physics give the
    same positions bit for bit (200 steps of canyon seed 0)."""
    env = tasks.load(f"relay_canyon_{fidelity}", seed=0, max_steps=199)
    xs, _, _ = _drive(env, _controller(env, fidelity))
    m = get_mission("lead30")
    tr = run_chain(m.world("canyon", 0), 1, fidelity, m.config(preset="canyon"), max_steps=199)
    ref = np.concatenate([tr.trajectory.x_u, tr.trajectory.x_v[:, None]], axis=1)
    assert np.array_equal(xs, ref[: len(xs)])


@pytest.fixture(scope="module")
def kinematic_episode():
    env = tasks.load("relay_canyon_kinematic", seed=0)
    xs, obs, ts = _drive(env, _controller(env, "kinematic"))
    return env, xs, obs, ts


def test_the_controller_completes_the_task_with_the_chain_clear(kinematic_episode):
    env, _, obs, ts = kinematic_episode
    assert ts.last() and ts.discount == 0.0 and env.task.reached()  # terminated, not truncated
    ray = np.array([o["link_ray_clear"] for o in obs])
    assert ray.shape == (len(obs), 2) and ray.all(axis=1).mean() >= 0.99
    assert min(o["min_separation"][0] for o in obs) >= env.task.chain.separation
    assert sum(o["contact"][0] for o in obs) == 0


def test_observed_link_verdicts_match_the_exact_segment_test(kinematic_episode):
    env, _, obs, _ = kinematic_episode
    cyl = env.task.world.obstacles.table()
    rows = np.linspace(0, len(obs) - 1, 40).astype(int)
    for k in rows:
        o = obs[k]
        nodes = [np.r_[o["rover_position"][:2], 0.0], *o["uav_positions"]]
        exact = [bool(link_clear(nodes[j + 1], nodes[j], cyl)) for j in range(2)]
        assert o["link_ray_clear"].astype(bool).tolist() == exact, k
        assert np.all((o["link_phi_bar"] >= 0) & (o["link_phi_bar"] < 1))


def test_blocked_link_costs_and_gets_no_reward():
    env = tasks.load("relay_canyon_kinematic", seed=0, max_steps=50)
    env.reset()
    ph = env.physics
    # the scout across the wall from the rover: fly it sideways, through nothing, for 40 steps
    spec = env.action_spec()
    a = np.zeros(spec.shape)
    a[3:6] = (0.0, 4.0, 0.0)  # the scout: across the streets (+y)
    blocked = None
    for _ in range(40):
        ts = env.step(a)
        if not env.task.chain_clear:
            blocked = ts
            break
    assert blocked is not None, "the scout never lost the link"
    assert blocked.reward == 0.0 and blocked.observation["cost"][0] == 1.0
    rays = ph.link_rays()
    assert not rays.all() and blocked.observation["link_ray_clear"].tolist() == rays.tolist()


def test_bad_actions_name_the_entry():
    env = tasks.load("relay_canyon_kinematic", seed=0, max_steps=5)
    env.reset()
    with pytest.raises(InputError, match=r"8 finite numbers.*shape \(5,\)"):
        env.step(np.zeros(5))
    bad = np.zeros(8)
    bad[4] = np.nan
    with pytest.raises(InputError, match=r"action\[4\]"):
        env.step(bad)
    with pytest.raises(InputError, match=r"relays: expected an integer in \[0, 4\], got 5"):
        tasks.load("relay_canyon_kinematic", relays=5)
    with pytest.raises(InputError, match="task option 'relay'"):
        tasks.load("relay_canyon_kinematic", relay=2)


def test_speed_limits_hold_per_vehicle():
    env = tasks.load("relay_canyon_kinematic", seed=0, max_steps=5, relays=2)
    env.reset()
    a = np.full(env.action_spec().shape, 100.0)
    env.step(a)
    assert env.task.action_limited
    cmd = env.physics.data.ctrl
    assert np.all(np.isfinite(cmd))


@pytest.mark.parametrize("relays,fidelity", [(1, "kinematic"), (2, "dynamic")])
def test_parallel_api_test_passes(relays, fidelity):
    parallel_api_test(ChainParallelEnv(relays, fidelity, max_steps=40), num_cycles=60)


def test_parallel_env_agents_links_and_seeded_worlds():
    env = ChainParallelEnv(relays=2, max_steps=10)
    assert env.possible_agents == agent_names(2) == ["rover", "relay_0", "relay_1", "scout"]
    obs, infos = env.reset(seed=4)
    assert env.task.world.seed == get_mission("lead30").world("canyon", 4).seed
    assert np.array_equal(env.task.world.obstacles.centers,
                          get_mission("lead30").world("canyon", 4).obstacles.centers)  # fmt: skip
    assert all(o.shape == (OBS_SIZE,) for o in obs.values()) and infos["scout"]["world_seed"] == 4
    # the links each agent is part of: the rover only above, the scout only below
    assert obs["rover"][11] == 0 and obs["rover"][17] == 1
    assert obs["scout"][11] == 1 and obs["scout"][17] == 0
    assert obs["relay_0"][11] == obs["relay_0"][17] == 1
    # relay_0's link above is relay_1's link below, seen from the other end
    assert np.allclose(obs["relay_0"][12:15], -obs["relay_1"][6:9])
    assert obs["relay_0"][15] == obs["relay_1"][9]  # the same Φ̄
    # the scout's goal, relative
    o = env._time_step.observation
    assert np.allclose(obs["scout"][18:21], o["goal_uav"] - o["uav_positions"][-1])
    # truncation after max_steps; then step() refuses
    for _ in range(10):
        obs, _, term, trunc, infos = env.step({a: np.zeros(env.action_space(a).shape)
                                                 for a in env.agents})  # fmt: skip
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    with pytest.raises(InputError, match="reset"):
        env.step({})
    obs, _ = env.reset()
    with pytest.raises(InputError, match="no action for rover"):
        env.step({a: np.zeros(3) for a in env.agents if a != "rover"})


def test_the_two_agent_game_of_the_single_link():
    """``relays=0``: the rover and the scout alone, on any preset (issue 20's two-agent view);
    the single-link controller through it flies as ``run_chain(world, 0)`` on the bare physics."""
    env = ChainParallelEnv(relays=0, preset="dense", max_steps=30)
    assert env.possible_agents == ["rover", "scout"]
    parallel_api_test(env, num_cycles=40)
    obs, _ = env.reset(seed=5)
    assert env.task.world.to_json() == sample_world("dense", 5).to_json()
    assert obs["rover"][17] == obs["scout"][11] == 1 and obs["rover"][11] == obs["scout"][17] == 0
    world = sample_world("dense", 5)
    task_env = tasks.make_relay_environment(
        world, 0, "kinematic", ControllerConfig(), max_steps=150
    )
    r_u, r_v, h_v = vehicle_sizes("kinematic")
    ctl = Controller.from_world(world, task_env.task.config, radius_u=r_u, radius_v=r_v,
                                height_v=h_v)  # fmt: skip
    ts, xs = task_env.reset(), []
    while not ts.last():
        o = ts.observation
        out = ctl.step(o["uav_positions"][0], o["rover_position"])
        xs.append(np.r_[o["uav_positions"][0], o["rover_position"]])
        ts = task_env.step(np.r_[out.v_u, out.v_v[:2]])
    tr = run_chain(world, 0, "kinematic", ControllerConfig(), max_steps=150).trajectory
    assert np.array_equal(np.array(xs), np.c_[tr.x_u, tr.x_v][: len(xs)])
