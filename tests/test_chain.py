"""The relay chain (issue 19, spec §9): its settings and inputs refused with the field named,
the start, the discrete barriers of :func:`keep_apart` as invariants, canyon episodes checked
against exact geometry (every link recomputed by :func:`link_clear`, the hulls by the signed
distance), the single link (K = 0) equal to today's controller bit for bit, the midpoint
baseline's goals by their formula, MuJoCo's scene and ray, and the command line."""

import dataclasses
import json

import numpy as np
import pytest

from mjlos.core.chain import CHAIN, ChainConfig, ChainController, keep_apart, relay_starts
from mjlos.core.controller import Controller
from mjlos.core.declare import write_record
from mjlos.core.geometry import Cylinders, planar_signed_distance, signed_distance
from mjlos.core.jit import records
from mjlos.core.missions import get_mission
from mjlos.core.params import pack_params
from mjlos.core.visibility import link_clear
from mjlos.core.world import World
from mjlos.errors import InputError
from mjlos.experiments.episode import rollout
from mjlos.experiments.relays import run_chain
from mjlos.experiments.study import vehicle_sizes
from mjlos.sim import mjcf
from mjlos.sim.physics import ChainPhysics
from mjlos.tools.cli import main
from tests.helpers import one_line_error

MISSION = get_mission("lead30")
CFG = MISSION.config(preset="canyon")
SIZES = vehicle_sizes("rollout")
INFLATE_U = SIZES.radius_u + CFG.buffer  # the UAV's hull and its buffer (spec §9's ceiling)


@pytest.fixture(scope="module")
def canyon0():
    return MISSION.world("canyon", 0)


def _table(world) -> np.ndarray:
    return np.ascontiguousarray(world.obstacles.table())


def _exact_links(traj, world) -> np.ndarray:
    """``(T, K + 1) bool``: every link of every row by the exact segment test (link 0 the rover's)."""
    tab = _table(world)
    x_u = traj.x_u if traj.x_u.ndim == 3 else traj.x_u[:, None]
    nodes = np.concatenate([traj.x_v[:, None], x_u], axis=1)
    return np.array(
        [[link_clear(row[j + 1], row[j], tab) for j in range(len(row) - 1)] for row in nodes]
    )


def _same_diagnostics(a: np.ndarray, b: np.ndarray) -> None:
    """Bit for bit, every field but the wall-clock ``compute_time``."""
    assert a.dtype == b.dtype and a.shape == b.shape
    for name in a.dtype.names:
        if name != "compute_time":
            assert a[name].tobytes() == b[name].tobytes(), name


# --- settings and inputs ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [("relays", 0), ("relays", 5), ("relays", 1.5), ("spots_along", 0), ("spots_up", 9),
     ("ceiling", -1.0), ("ceiling", float("nan")), ("separation", -0.5), ("placement", "x")],
)  # fmt: skip
def test_chain_config_names_the_field_and_the_value(field, value):
    with pytest.raises(InputError) as e:
        ChainConfig(**{field: value})
    msg = str(e.value)
    assert f"ChainConfig.{field}" in msg and repr(value) in msg, msg


@pytest.mark.parametrize(
    "change, field",
    [(dict(route=False), "route"), (dict(local_range=50.0), "local_range"),
     (dict(los_feedback="predicted"), "los_feedback"), (dict(uav_goal="independent"), "uav_goal")],
)  # fmt: skip
def test_the_controller_refuses_what_the_chain_does_not_support(canyon0, change, field):
    with pytest.raises(InputError, match=rf"config\.{field}: .* not supported by the relay chain"):
        ChainController.from_world(canyon0, dataclasses.replace(CFG, **change))


def test_the_controller_takes_only_a_chain_config(canyon0):
    with pytest.raises(InputError, match="chain: expected a ChainConfig, got dict"):
        ChainController.from_world(canyon0, CFG, {"relays": 1})


@pytest.fixture(scope="module")
def controller(canyon0):
    return ChainController.from_world(canyon0, CFG, ChainConfig(relays=2), **SIZES._asdict())


def _starts3(world):
    return relay_starts(world, 2), np.asarray(world.start_v, dtype=float)


@pytest.mark.parametrize(
    "x_u, x_v, needle",
    [(np.zeros((2, 3)), np.zeros(3), r"expected shapes \(3, 3\) and \(3,\), got \(2, 3\)"),
     (np.zeros(3), np.zeros(3), r"expected shapes \(3, 3\) and \(3,\), got \(3,\)"),
     (None, np.zeros(2), r"got \(3, 3\) and \(2,\)"),
     ([["a", 0, 20], [2, 0, 20], [5, 0, 20]], np.zeros(3), "expected arrays of numbers"),
     ("nan", None, r"x_u: must be finite, got \[\[.*nan"),
     (None, [np.inf, 0.0, 0.0], r"x_v: must be finite, got \[inf"),
     ([[0, 0, 0], [2, 0, 20], [5, 0, 20]], None, "neighbouring nodes of the relay chain at one point")],
)  # fmt: skip
def test_a_bad_step_is_refused_and_leaves_the_controller_as_it_was(canyon0, controller, x_u, x_v,
                                                                   needle):  # fmt: skip
    """Wrong shapes, non-numbers, non-finite values and a relay on the rover's ground point are
    an :class:`InputError`; the next good steps are those of a controller never given it."""
    good_u, good_v = _starts3(canyon0)
    if x_u is None:
        x_u = good_u
    elif isinstance(x_u, str):
        x_u = good_u.copy()
        x_u[1, 0] = np.nan
    if x_v is None:
        x_v = good_v
    controller.reset()
    with pytest.raises(InputError, match=needle):
        controller.step(x_u, x_v)
    fresh = ChainController.from_world(canyon0, CFG, ChainConfig(relays=2), **SIZES._asdict())
    for _ in range(3):
        a, b = controller.step(good_u, good_v), fresh.step(good_u, good_v)
        assert a.v_u.tobytes() == b.v_u.tobytes() and a.v_v.tobytes() == b.v_v.tobytes()
        good_u = good_u + CFG.dt * a.v_u
        good_v = good_v + CFG.dt * a.v_v


def test_two_relays_at_one_point_are_not_called_the_ugv(canyon0, controller):
    x_u, x_v = _starts3(canyon0)
    x_u[0] = x_u[1]
    controller.reset()
    with pytest.raises(InputError) as e:
        controller.step(x_u, x_v)
    assert "UGV" not in str(e.value), str(e.value)


def test_the_step_returns_every_uavs_command_in_fresh_memory(canyon0, controller):
    x_u, x_v = _starts3(canyon0)
    controller.reset()
    a = controller.step(x_u, x_v)
    b = controller.step(x_u + CFG.dt * a.v_u, x_v + CFG.dt * a.v_v)
    assert a.v_u.shape == (3, 3) and a.v_v.shape == (3,)
    assert np.all(np.isfinite(a.v_u)) and np.all(np.isfinite(a.v_v))
    assert not np.shares_memory(a.v_u, b.v_u) and not np.shares_memory(a.v_v, b.v_v)
    assert np.linalg.norm(a.v_u, axis=1).max() <= CFG.v_max_u + 1e-9


# --- the start ---------------------------------------------------------------------------------


@pytest.mark.parametrize("relays, separation", [(1, 2.0), (2, 2.0), (3, 0.5), (4, 2.0)])
def test_relays_start_in_a_row_behind_the_scout(canyon0, relays, separation):
    s = relay_starts(canyon0, relays, separation)
    assert s.shape == (relays + 1, 3)
    assert s[-1].tolist() == canyon0.start_u.tolist()
    assert np.all(s[:, 2] == canyon0.start_u[2])
    steps = np.diff(s[:, :2], axis=0)
    assert np.allclose(np.hypot(*steps.T), separation + 1.0, rtol=0, atol=1e-12)
    back = canyon0.start_u[:2] - canyon0.start_v[:2]
    assert np.allclose(steps, (separation + 1.0) * back / np.hypot(*back), atol=1e-12)


def _world(obstacles, start_u, start_v=(0.0, 0.0, 0.0)):
    return World(obstacles, start_u, start_v, (40.0, 0.0, 20.0), (40.0, 0.0, 0.0),
                 (-30.0, 60.0, -30.0, 30.0, 0.0, 60.0))  # fmt: skip


def test_stacked_starts_put_the_relays_back_along_minus_x():
    s = relay_starts(
        _world(Cylinders(np.zeros((0, 3)), [], []), (3.0, 4.0, 20.0), (3.0, 4.0, 0.0)), 2
    )
    assert s.tolist() == [[-3.0, 4.0, 20.0], [0.0, 4.0, 20.0], [3.0, 4.0, 20.0]]


def test_a_relay_start_inside_an_obstacle_is_refused():
    tower = Cylinders([[-1.0, 0.0, 0.0]], [0.8], [50.0])  # where relay 0 of two would start
    world = _world(tower, (5.0, 0.0, 20.0), (0.0, 0.0, 0.0))
    relay_starts(world, 1)  # relay 0 of one at x = 2: clear
    with pytest.raises(
        InputError, match=r"relay_0 start: \[-1.0, 0.0, 20.0\] lies inside obstacle 0"
    ):
        relay_starts(world, 2)


# --- the discrete barriers: separation and ceiling ----------------------------------------------


@pytest.fixture(scope="module")
def barrier_records():
    """``(chain, params)`` records of the canyon mission for :func:`keep_apart`."""
    c = records(1, CHAIN)
    write_record(c[0], ChainConfig())
    p = pack_params(CFG, radius_u=SIZES.radius_u)
    return c[0], p[0]


def _apart(v, x, barrier_records):
    """Every UAV's command ``v (m, 3)`` at ``x (m, 3)`` through :func:`keep_apart`."""
    c, p = barrier_records
    nodes = np.vstack([[500.0, 500.0, 0.0], x])  # the rover (far: it does not enter)
    m = len(x)
    return np.array([keep_apart(i, tuple(map(float, v[i])), nodes, m, c, p) for i in range(m)])


def _pairs(x) -> np.ndarray:
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    return d[np.triu_indices(len(x), 1)]


def _scatter(rng, m, z_lo, z_hi, sep):
    while True:
        x = rng.uniform([-4.0, -4.0, z_lo], [4.0, 4.0, z_hi], size=(m, 3))
        if _pairs(x).min(initial=np.inf) >= sep:
            return x


def test_two_uavs_close_at_most_the_barrier_rate_of_their_excess(rng, barrier_records):
    """Below the ceiling, each UAV takes at most half of ``barrier_rate`` of the excess over
    ``separation``: after one step (both moving) the excess keeps ``1 − barrier_rate`` of itself."""
    sep, rate = ChainConfig().separation, CFG.barrier_rate
    for _ in range(3000):
        x = _scatter(rng, 2, 5.0, 15.0, sep)
        v = rng.normal(size=(2, 3)) * 2.0
        y = x + CFG.dt * _apart(v, x, barrier_records)
        before, after = _pairs(x)[0] - sep, _pairs(y)[0] - sep
        assert after >= (1.0 - rate) * before - 1e-12, (x, v)


def test_the_barrier_leaves_far_or_parting_uavs_alone(barrier_records):
    far = np.array([[0.0, 0.0, 10.0], [40.0, 0.0, 10.0]])
    v = np.array([[4.0, 0.0, 1.0], [-4.0, 0.0, -1.0]])  # head on, but 40 m apart
    assert _apart(v, far, barrier_records).tolist() == v.tolist()
    near = np.array([[0.0, 0.0, 10.0], [2.01, 0.0, 10.0]])
    v = np.array([[-4.0, 1.0, 0.5], [4.0, -1.0, 0.0]])  # 1 cm over the separation, parting
    assert _apart(v, near, barrier_records).tolist() == v.tolist()
    v = np.array([[0.0, 3.0, 0.0], [0.0, 3.0, 0.0]])  # side by side, in formation
    assert _apart(v, near, barrier_records).tolist() == v.tolist()


@pytest.mark.parametrize("m", [1, 2, 3])
def test_no_uav_climbs_through_the_ceiling(rng, barrier_records, m):
    """The hull's top is held at ``ceiling``: the centre's gap to ``ceiling − inflate`` shrinks by
    at most ``barrier_rate`` a step (a UAV under it never gets over), whatever the others do."""
    top = ChainConfig().ceiling - INFLATE_U
    for _ in range(1000):
        x = _scatter(rng, m, top - 3.0, top + 0.5, ChainConfig().separation)
        v = rng.normal(size=(m, 3)) * 3.0
        z = x[:, 2] + CFG.dt * _apart(v, x, barrier_records)[:, 2]
        assert np.all(z - top <= (1.0 - CFG.barrier_rate) * (x[:, 2] - top) + 1e-12), (x, v)


def test_the_ceiling_does_not_undo_the_separation(barrier_records):
    top = ChainConfig().ceiling - INFLATE_U
    x = np.array([[0.0, 0.0, top - 1.5], [1.5, 0.0, top]])  # 2.12 m apart, the scout at the top
    v = np.array([[0.0, 0.0, 0.0], [-3.0, 0.0, 3.0]])  # towards and up: no approach along the line
    y = x + CFG.dt * _apart(v, x, barrier_records)
    assert y[1, 2] <= top + 1e-12  # (the ceiling holds)
    assert _pairs(y).min() >= ChainConfig().separation, _pairs(y)


def test_a_uav_between_two_others_keeps_apart_from_both(barrier_records):
    a = np.radians(120.0)
    x = np.array([[0.0, 0.0, 10.0], [2.1, 0.0, 10.0], [2.1 * np.cos(a), 2.1 * np.sin(a), 10.0]])
    v = np.zeros((3, 3))
    v[0] = 4.0 * np.cos(a / 2), 4.0 * np.sin(a / 2), 0.0  # into the wedge, the others at rest
    y = x + CFG.dt * _apart(v, x, barrier_records)
    assert _pairs(y).min() >= ChainConfig().separation, _pairs(y)


# --- canyon episodes against exact geometry ------------------------------------------------------

EPISODES = {  # name: (seed, relays, chain settings, max_steps)
    "K=1 s0": (0, 1, {}, 6000),
    "K=2 s1": (1, 2, {}, 6000),
    "K=2 ceiling 23 s2": (2, 2, dict(ceiling=23.0), 6000),
    "midpoint K=1 s0": (0, 1, dict(placement="midpoint"), 600),
    "K=0 s0": (0, 0, {}, 6000),
}
CHAINS = [k for k, e in EPISODES.items() if e[1]]
SEARCHES = [k for k in CHAINS if "placement" not in EPISODES[k][2]]


@pytest.fixture(scope="module")
def episodes():
    cache = {}

    def get(name):
        if name not in cache:
            seed, relays, chain, steps = EPISODES[name]
            world = MISSION.world("canyon", seed)
            cache[name] = world, run_chain(world, relays, "rollout", CFG, ChainConfig(**chain),
                                           max_steps=steps)  # fmt: skip
        return cache[name]

    return get


@pytest.mark.parametrize("name", list(EPISODES))
def test_every_links_los_is_that_of_the_exact_segment_test(episodes, name):
    world, ep = episodes(name)
    links = _exact_links(ep.trajectory, world)
    m = ep.metrics
    assert m["los_link"] == pytest.approx(links.mean(axis=0).tolist(), abs=1e-12)
    assert m["los_chain"] == pytest.approx(links.all(axis=1).mean(), abs=1e-12)


@pytest.mark.parametrize("name", list(EPISODES))
def test_no_hull_ever_inside_an_obstacle(episodes, name):
    world, ep = episodes(name)
    tr, o = ep.trajectory, world.obstacles
    x_u = tr.x_u.reshape(len(tr.t), -1, 3)
    assert signed_distance(x_u, o).min() >= SIZES.radius_u
    assert planar_signed_distance(tr.x_v, o, 0.0, SIZES.height_v).min() >= SIZES.radius_v
    assert np.all(tr.x_v[:, 2] == 0.0)
    assert ep.metrics["collisions"] == 0


@pytest.mark.parametrize("name", CHAINS)
def test_uavs_keep_apart_and_under_the_ceiling(episodes, name):
    _, ep = episodes(name)
    chain = ChainConfig(**EPISODES[name][2])
    x_u = ep.trajectory.x_u
    pairs = np.array([_pairs(row).min() for row in x_u])
    assert pairs.min() >= chain.separation
    assert ep.metrics["min_separation_m"] == pytest.approx(pairs.min(), abs=1e-12)
    top = chain.ceiling - INFLATE_U
    assert x_u[:, :, 2].max() <= top + 1e-9
    assert ep.metrics["max_altitude_m"] == x_u[:, :, 2].max()


def test_a_low_ceiling_is_reached_and_held(episodes):
    """With the ceiling 3 m over the altitude the relays' highest spots are at the ceiling: it
    binds, and no UAV's hull goes through it."""
    _, ep = episodes("K=2 ceiling 23 s2")
    top = 23.0 - INFLATE_U
    assert ep.trajectory.x_u[:, :-1, 2].max() == pytest.approx(top, abs=0.01)


@pytest.mark.parametrize("name", SEARCHES)
def test_the_chain_reaches_both_goals_in_sight_with_the_lead(episodes, name):
    world, ep = episodes(name)
    m, tr = ep.metrics, ep.trajectory
    assert m["reached"] and tr.steps < 6000
    assert np.linalg.norm(tr.x_u[-1, -1] - world.goal_u) <= 1.0
    assert np.linalg.norm(tr.x_v[-1] - world.goal_v) <= 1.0
    assert m["los_chain"] >= 0.99
    assert m["route_lead_m_median"] >= 0.9 * MISSION.lead


def test_the_relay_buys_the_lead_the_single_link_gives_up(episodes):
    """The canyon's U-turns hide a scout 30 m ahead from the rover: the single link (same seed,
    same mission) keeps its sight by falling back, the chain of one relay keeps both."""
    single, chain = episodes("K=0 s0")[1].metrics, episodes("K=1 s0")[1].metrics
    assert single["route_lead_m_median"] < 0.9 * MISSION.lead <= chain["route_lead_m_median"]
    assert chain["route_lead_fraction"] > single["route_lead_fraction"] + 0.3


def test_each_found_spot_sees_both_of_its_neighbours(episodes):
    """A relay spot the search scored clear (clearance > 0) is clear by exact geometry to the
    rover and to the scout where they are at that step, and has room for the UAV's hull."""
    world, ep = episodes("K=1 s0")
    tr, tab = ep.trajectory, _table(world)
    d = tr.diagnostics
    found = (d["spot_found"][:, 0] == 1) & (d["spot_clearance"][:, 0] > 0.0)
    assert found.mean() > 0.9
    for k in np.flatnonzero(found):
        g = d["goal_u"][k, 0]
        assert link_clear(tr.x_v[k], g, tab) and link_clear(g, tr.x_u[k, 1], tab), k
    assert signed_distance(d["goal_u"][found, 0], world.obstacles).min() > INFLATE_U


@pytest.mark.parametrize("name", SEARCHES[:2])
def test_same_world_same_chain_same_trajectory(episodes, name):
    world, ep = episodes(name)
    _, relays, chain, steps = EPISODES[name]
    again = run_chain(world, relays, "rollout", CFG, ChainConfig(**chain), max_steps=steps)
    a, b = ep.trajectory, again.trajectory
    assert a.x_u.tobytes() == b.x_u.tobytes() and a.x_v.tobytes() == b.x_v.tobytes()
    _same_diagnostics(a.diagnostics, b.diagnostics)


def test_no_relays_is_todays_controller_bit_for_bit(episodes):
    world, ep = episodes("K=0 s0")
    policy = Controller.from_world(world, CFG, **SIZES._asdict())
    ref = rollout(world, CFG, policy=policy, max_steps=6000, goal_tol=1.0)
    tr = ep.trajectory
    assert tr.x_u.shape == ref.x_u.shape == (ref.steps + 1, 3)
    assert tr.x_u.tobytes() == ref.x_u.tobytes() and tr.x_v.tobytes() == ref.x_v.tobytes()
    assert tr.reached == ref.reached
    _same_diagnostics(tr.diagnostics, ref.diagnostics)
    assert ep.metrics["min_separation_m"] is None


def test_the_midpoint_relay_aims_at_the_midpoint_at_the_ceiling(episodes):
    """The baseline's relay goal: half way between the rover's ground point and the scout
    horizontally, at ``ceiling − inflate``; the relay gets there and stays under it."""
    _, ep = episodes("midpoint K=1 s0")
    tr = ep.trajectory
    top = ChainConfig().ceiling - INFLATE_U
    goal = tr.diagnostics["goal_u"][:, 0]
    mid = 0.5 * (tr.x_v[:, :2] + tr.x_u[:, 1, :2])
    assert np.allclose(goal[:, :2], mid, rtol=0, atol=1e-9)
    assert np.all(goal[:, 2] == top)
    z = tr.x_u[:, 0, 2]
    assert z.max() <= top + 1e-9 and np.median(np.abs(z[100:] - top)) < 0.01


def test_two_midpoint_relays_split_the_line_in_thirds(canyon0):
    tr = run_chain(canyon0, 2, "rollout", CFG, ChainConfig(placement="midpoint"),
                   max_steps=60).trajectory  # fmt: skip
    goal, x_v, x_s = tr.diagnostics["goal_u"], tr.x_v.copy(), tr.x_u[:, -1]
    x_v[:, 2] = 0.0
    for i in (0, 1):
        q = x_v + (i + 1) / 3.0 * (x_s - x_v)
        assert np.allclose(goal[:, i, :2], q[:, :2], rtol=0, atol=1e-9)
        assert np.all(goal[:, i, 2] == ChainConfig().ceiling - INFLATE_U)


# --- MuJoCo: the scene, the rays, the commands ----------------------------------------------------


@pytest.mark.parametrize("fidelity", ["kinematic", "dynamic"])
@pytest.mark.parametrize("relays", [1, 2])
def test_the_scene_has_a_quadrotor_per_uav_at_its_start(canyon0, relays, fidelity):
    starts = relay_starts(canyon0, relays)
    ph = ChainPhysics.from_chain(canyon0, starts, fidelity)
    m = ph.model.ptr
    assert ph.relays == relays and ph.fidelity == fidelity
    roots = {m.body(b).name for b in range(1, m.nbody) if m.body_parentid[b] == 0}
    quads = {mjcf.UAV_BODY} | {mjcf.relay_prefix(i) + "base" for i in range(relays)}
    assert roots == quads | {mjcf.ROVER_BODY}
    actuators = [m.actuator(i).name for i in range(m.nu)]
    per_quad = ("thrust_1", "thrust_2", "thrust_3", "thrust_4") if fidelity == "dynamic" else (
        "vx", "vy", "vz")  # fmt: skip
    for q in quads:
        prefix = q[: -len("base")]
        assert all(prefix + a in actuators for a in per_quad), (q, actuators)
    ph.reset_to_start()
    assert np.allclose(ph.uav_positions(), starts, rtol=0, atol=1e-9)
    assert np.allclose(ph.rover_position(), canyon0.start_v, rtol=0, atol=1e-9)


def _wall_tower(world):
    """The tower of the wall between the first two streets (y = 8.5) nearest x = 25."""
    o = world.obstacles
    wall = np.flatnonzero(np.abs(o.centers[:, 1] - 8.5) < 1e-9)
    return o.centers[wall[np.argmin(np.abs(o.centers[wall, 0] - 25.0))], :2]


def _placements(world):
    """``(rover, UAVs (K + 1, 3))`` by hand about one wall tower at ``(tx, 8.5)``: along the first
    street (clear), through the tower into the next street (blocked), and a link through
    another UAV's hull (clear: vehicles do not block)."""
    tx, ty = np.round(_wall_tower(world))  # (MJCF keeps 0.1 mm; the rays pass 2 m inside)
    up = 2 * ty  # the next street
    return [
        ((tx - 12, 0, 0), [(tx, 0, 20), (tx, up, 20)]),
        ((tx, up, 0), [(tx, 0, 20), (tx + 12, 0, 22)]),
        ((tx - 12, 0, 0), [(tx, 0, 20), (tx + 12, 0, 24)]),
        ((tx - 12, 0, 0), [(tx, 0, 20), (tx - 6, 0, 10), (tx - 6, up, 20)]),
        ((tx - 12, 0, 0), [(tx, up, 20), (tx, 0, 26), (tx + 12, 0, 20)]),
    ]


@pytest.mark.parametrize("fidelity", ["kinematic", "dynamic"])
def test_the_link_rays_agree_with_the_exact_segment_test(canyon0, fidelity):
    tab = _table(canyon0)
    verdicts = []
    for rover, uavs in _placements(canyon0):
        uavs = np.array(uavs, dtype=float)
        world = dataclasses.replace(canyon0, start_u=uavs[-1], start_v=rover)
        ph = ChainPhysics.from_chain(world, uavs, fidelity)
        ph.reset_to_start()
        assert np.allclose(ph.uav_positions(), uavs, rtol=0, atol=1e-9)
        nodes = [np.array(rover, dtype=float), *uavs]
        exact = [link_clear(nodes[j + 1], nodes[j], tab) for j in range(len(nodes) - 1)]
        assert ph.link_rays().tolist() == exact, (rover, uavs.tolist())
        verdicts += exact
    assert 0 < np.mean(verdicts) < 1  # both answers exercised


@pytest.mark.parametrize("relays", [1, 2])
def test_each_uav_follows_its_own_command_in_the_kinematic_scene(canyon0, relays):
    ph = ChainPhysics.from_chain(canyon0, relay_starts(canyon0, relays), "kinematic")
    ph.reset_to_start()
    x0 = ph.uav_positions()
    v = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.5], [-1.0, 0.0, -0.5]])[-(relays + 1) :]
    n = round(CFG.dt / ph.model.opt.timestep)
    for _ in range(10):  # 1 s
        ph.set_commands(v, np.zeros(2))
        ph.step(n)
    assert np.allclose(ph.uav_positions() - x0, v * 1.0, rtol=0, atol=0.01)
    held = ph.command()[0]
    assert held.tolist() == v[-1].tolist()  # the scout's is the held UAV command


def test_each_quadrotor_follows_its_own_command_in_the_dynamic_scene(canyon0):
    ph = ChainPhysics.from_chain(canyon0, relay_starts(canyon0, 2), "dynamic")
    ph.reset_to_start()
    x0 = ph.uav_positions()
    v = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.5], [-1.0, 0.0, -0.5]])
    n = round(CFG.dt / ph.model.opt.timestep)
    for _ in range(10):
        ph.set_commands(v, np.zeros(2))
        ph.step(n)
    d = ph.uav_positions() - x0
    cos = np.sum(d * v, axis=1) / np.linalg.norm(d, axis=1) / np.linalg.norm(v, axis=1)
    assert np.all(cos > 0.99) and np.all(np.linalg.norm(d, axis=1) > 0.5), d


@pytest.mark.parametrize(
    "fidelity, chain, steps",
    [("kinematic", dict(placement="midpoint"), 450), ("dynamic", {}, 400)],
)
def test_the_rays_of_a_mujoco_episode_agree_with_exact_geometry(canyon0, fidelity, chain, steps):
    """Every link's ``mj_ray`` verdict per step against the exact test on the same positions (the
    midpoint baseline loses sight of both links, so both answers occur); no contact, the
    UAVs apart and under the ceiling in MuJoCo too."""
    ep = run_chain(canyon0, 1, fidelity, CFG, ChainConfig(**chain), max_steps=steps)
    tr, m = ep.trajectory, ep.metrics
    exact = _exact_links(tr, canyon0)
    rays = tr.extras["los_ray_links"]
    assert rays.shape == exact.shape == (steps + 1, 2)
    assert np.all(np.mean(rays == exact, axis=0) >= 0.99)
    assert m["los_link_ray"] == pytest.approx(rays.mean(axis=0).tolist(), abs=1e-12)
    assert m["los_chain_ray"] == pytest.approx(rays.all(axis=1).mean(), abs=1e-12)
    if chain:
        assert np.all(exact.any(axis=0)) and not np.all(exact)
    assert m["collisions"] == 0 and m["collisions_contact"] == 0
    assert m["min_separation_m"] >= ChainConfig().separation
    assert m["max_altitude_m"] <= ChainConfig().ceiling - INFLATE_U + 1e-6


# --- the command line ----------------------------------------------------------------------------


@pytest.mark.parametrize("seeds", ["0", "0-1"])
def test_mjlos_relay_prints_a_row_per_method(capsys, seeds):
    assert main(["relay", "--seeds", seeds, "--fidelity", "rollout"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith(("chain K=1", "single K=0"))]
    assert len(rows) == 2, out


def test_mjlos_relay_json_has_a_summary_per_method(capsys):
    assert main(["relay", "--seeds", "0", "--fidelity", "rollout", "--baselines", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["summary"]) == {"chain K=1", "single K=0", "midpoint K=1", "graph K=1",
                                   "connectivity K=1"}  # fmt: skip
    s = out["summary"]["chain K=1"]
    assert s["runs"] == 1 and s["reached"] == 1 and s["collisions"] == 0
    assert {"los_chain_mean", "los_chain_ci", "worst_seed", "min_separation_m"} <= set(s)
    assert [r["seed"] for r in out["rows"]["single K=0"]] == [0]


@pytest.mark.parametrize("command", ["relay", "run"])
def test_too_many_relays_is_one_line_naming_the_flag(capsys, command):
    argv = [command, "--preset", "canyon", "--fidelity", "rollout", "--relays", "9"]
    assert main(argv) == 2
    one_line_error(capsys, "error", "--relays", "9")


def test_mjlos_run_relays_runs_the_chain(capsys):
    base = ["run", "--preset", "canyon", "--fidelity", "rollout", "--seed", "0", "--relays", "1",
            "--max-steps", "300"]  # fmt: skip
    assert main(base) == 0
    out = capsys.readouterr().out
    assert "| 0 | 1 | rollout | False | 0 |" in out and out.rstrip().endswith("| 300 |"), out
    assert main([*base, "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["relays"] == 1 and m["steps"] == 300 and m["seed"] == 0 and len(m["los_link"]) == 2
    assert m["min_separation_m"] >= 2.0 and m["collisions"] == 0


def test_mjlos_run_relays_over_seeds_prints_the_summary(capsys):
    argv = ["run", "--preset", "canyon", "--fidelity", "rollout", "--seeds", "0-1", "--relays",
            "1", "--max-steps", "100"]  # fmt: skip
    assert main(argv) == 0
    assert "0/2 reached, 0 collisions, chain LOS" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, flag",
    [(["--method", "apf"], "--method"), (["--noise", "0.1"], "--noise"),
     (["--kind", "nlos_start"], "--kind"), (["--out", "somewhere"], "--out"),
     (["--stop-on-collision"], "--stop-on-collision")],
)  # fmt: skip
def test_mjlos_run_relays_refuses_what_it_does_not_take(tmp_path, monkeypatch, capsys, extra,
                                                        flag):  # fmt: skip
    monkeypatch.chdir(tmp_path)  # nothing may be written, but if it were: not in the repository
    argv = ["run", "--preset", "canyon", "--fidelity", "rollout", "--seed", "0", "--relays", "1",
            "--max-steps", "20", *extra]  # fmt: skip
    assert main(argv) == 2
    one_line_error(capsys, "error", flag, "--relays 1")
    assert list(tmp_path.iterdir()) == []


def test_mjlos_bench_chain_times_both_on_their_own_rollouts(capsys):
    """Structure only (timings are the machine's): both ratios positive, and the steps replayed
    are those of the two controllers' own canyon episodes, seeds 0-2."""
    assert main(["bench", "--chain", "--repeat", "1", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["preset"] == "canyon" and r["seeds"] == [0, 1, 2] and r["relays"] == 1
    assert r["wall_ratio"] > 0 and r["cpu_ratio"] > 0
    for key, k in (("single", 0), ("chain", 1)):
        steps = sum(run_chain(MISSION.world("canyon", s), k, "rollout", CFG).metrics["steps"]
                    for s in (0, 1, 2))  # fmt: skip
        assert r[key]["steps"] == steps, key
        assert r[key]["wall_us"] > 0 and r[key]["cpu_us"] > 0


def test_mjlos_relay_takes_the_harder_canyon_and_names_bad_shapes(capsys):
    argv = ["relay", "--seeds", "0", "--relays", "2", "--lead", "60", "--relay-range", "25",
            "--leg-length", "30", "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["rows"]["chain K=2"]
    assert row["relays"] == 2 and len(row["los_link"]) == 3
    world = MISSION.world("canyon", 0, leg_length=30.0)
    assert row["steps"] == run_chain(world, 2, "rollout", dataclasses.replace(CFG, lead=60.0),
                                     ChainConfig(relays=2, relay_range=25.0)).metrics["steps"]  # fmt: skip
    assert main(["relay", "--preset", "dense", "--seeds", "0", "--leg-length", "30"]) == 2
    one_line_error(capsys, "error", "--leg-length", "dense")
    assert main(["relay", "--seeds", "0", "--relay-range", "-1"]) == 2
    one_line_error(capsys, "error", "--relay-range", "-1")


# --- the bars (README, docs/relay.md): K = 1 in the canyon, rollout and MuJoCo dynamic --


@pytest.mark.slow
@pytest.mark.bars
@pytest.mark.parametrize("fidelity, seeds", [("rollout", range(10)), ("dynamic", range(3))])
def test_the_chain_keeps_every_link_and_the_lead(fidelity, seeds):
    """Chain LOS ≥ 99 % on every seed (the README's 100 % on seeds 0–99), the scout ≥ 0.9× its
    30 m lead along the route at the median, both goals, 0 collisions, UAVs ≥ 2 m apart; the
    single link on the same worlds keeps LOS by giving the lead up (< 0.8×)."""
    for s in seeds:
        world = MISSION.world("canyon", s)
        m = run_chain(world, 1, fidelity, CFG).metrics
        assert m["reached"] and m["collisions"] == 0 and m["los_chain"] >= 0.99, (s, m)
        assert m["route_lead_m_median"] >= 0.9 * MISSION.lead and m["min_separation_m"] >= 2.0
        if fidelity == "dynamic":
            assert m["los_chain_ray"] >= 0.99 and m["collisions_contact"] == 0, (s, m)
        single = run_chain(world, 0, fidelity, CFG).metrics
        assert single["route_lead_m_median"] < 0.8 * MISSION.lead, (s, single)
