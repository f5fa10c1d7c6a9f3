"""Touching and overlapping cylinders, vehicles with size (issue 9): the barrier, the rover's
route, clutter worlds and the rover's height. Judged by exact geometry."""

import dataclasses

import numpy as np
import pytest

from mjlos import sample_world
from mjlos.core.avoidance import barrier_filter
from mjlos.core.config import ControllerConfig
from mjlos.core.geometry import Cylinders, planar_signed_distance, signed_distance
from mjlos.core.jit import records
from mjlos.core.los import controller_table
from mjlos.core.params import pack_params
from mjlos.core.route import plan_route, route_carrot, route_clear
from mjlos.core.step import STATE, keep_detour, uav_detour
from mjlos.core.world import World, WorldConfig
from mjlos.errors import InputError
from mjlos.experiments.metrics import rover_step_collisions
from mjlos.experiments.study import RunOptions, run

DT = 0.1


def _cluster(rng, k=4):
    """``k`` overlapping cylinders around the origin, a point outside them and a velocity."""
    c = rng.uniform(-3, 3, size=(k, 2))
    r = rng.uniform(1.0, 3.0, size=k)
    cyl = Cylinders(np.column_stack([c, np.zeros(k)]), r, rng.uniform(5, 30, size=k))
    return cyl


def _outside_point(rng, cyl, inflate, planar):
    """A point outside the grown cylinders, within 1 m of one."""
    while True:
        x = np.array([*rng.uniform(-8, 8, 2), 0.0 if planar else rng.uniform(0, 35)])
        d = planar_signed_distance(x, cyl, inflate) if planar else signed_distance(x, cyl) - inflate
        if 0 < d.min() < 1.0:
            return x


@pytest.mark.parametrize("planar", [True, False])
def test_the_barrier_keeps_a_share_of_every_clearance_exactly(planar):
    """Random commands at random points by random overlapping clusters: the filtered command
    keeps ``sdf_i(x + Δt w) >= (1 − rate) sdf_i(x)`` for every cylinder (the exact geometry, not
    the linearisation), is never longer than the command, and is the command when it was safe."""
    rng = np.random.default_rng(0)
    inflate, rate = 0.8, 0.5
    changed = 0
    for _ in range(400):
        cyl = _cluster(rng)
        tab = cyl.table()
        x = _outside_point(rng, cyl, inflate, planar)
        v = rng.normal(size=3) * 4.0
        if planar:
            v[2] = 0.0
        w = np.array(barrier_filter(tuple(x), tuple(v), tab, inflate, rate, DT, planar, 0.0))

        def sdf(p, cyl=cyl):
            if planar:
                return planar_signed_distance(p, cyl, inflate)
            return signed_distance(p, cyl) - inflate

        before, after = sdf(x), sdf(x + DT * w)
        assert np.all(after >= (1 - rate) * before - 1e-9), (after, before)
        assert np.linalg.norm(w) <= np.linalg.norm(v) + 1e-12
        if not np.allclose(w, v):
            changed += 1
        else:  # unchanged only when the linear constraints already held
            assert np.all(sdf(x + DT * v) >= (1 - rate) * before - 1e-9)
    assert changed > 40  # the test exercised the projection


def test_the_barrier_is_the_nearest_safe_command():
    """In a concave corner between two touching discs, the filtered command equals the
    projection onto the two half-planes computed independently (a fine search over commands)."""
    cyl = Cylinders([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]], [2.0, 2.0], [10.0, 10.0])
    x = np.array([2.0, 2.6, 0.0])  # above the seam, close to both
    v = np.array([0.3, -3.0, 0.0])  # into the seam
    inflate, rate = 0.2, 0.5
    w = np.array(barrier_filter(tuple(x), tuple(v), cyl.table(), inflate, rate, DT, True, 0.0))
    d = planar_signed_distance(x, cyl, inflate)
    n = (x[:2] - cyl.centers[:, :2]) / np.linalg.norm(x[:2] - cyl.centers[:, :2], axis=1)[:, None]
    g = np.linspace(-4, 4, 801)
    cand = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    ok = np.all(cand @ n.T >= -rate * d / DT - 1e-12, axis=1)
    best = cand[ok][np.argmin(np.linalg.norm(cand[ok] - v[:2], axis=1))]
    assert np.linalg.norm(w[:2] - best) < 0.02
    assert w[2] == 0.0


def test_the_route_goes_round_a_concave_cluster_and_keeps_clear():
    """A U of touching cylinders opening towards the rover, the goal behind it: the straight
    field leads into the pocket and stalls; the route goes round, every piece of it clear of the
    grown cylinders (exact segment distance), and the rover reaches its goal."""
    ang = np.linspace(-np.pi / 2, np.pi / 2, 7)
    c = np.column_stack([30.0 + 8.0 * np.cos(ang), 8.0 * np.sin(ang), np.zeros(7)])
    cyl = Cylinders(c, np.full(7, 2.6), np.full(7, 12.0))  # neighbours overlap by ~0.8 m
    world = World(cyl, (5.0, 0.0, 20.0), (0.0, 0.0, 0.0), (60.0, 0.0, 20.0), (60.0, 0.0, 0.0),
                  bounds=(-20.0, 80.0, -40.0, 40.0, 0.0, 60.0), preset="scripted")  # fmt: skip
    inflate = 0.36 + 0.5
    route = plan_route(cyl.table(), world.start_v, world.goal_v, inflate, 0.85)
    seg_a, seg_b = route[:-1], route[1:]
    for a, b in zip(seg_a, seg_b):
        s = np.linspace(0, 1, 200)[:, None]
        assert planar_signed_distance(a + s * (b - a), cyl, inflate).min() > 0
    length = np.sum(np.linalg.norm(np.diff(route, axis=0), axis=1))
    assert 60.0 < length < 90.0  # round the U, not through it
    opts = dict(fidelity="rollout", max_steps=1500)
    straight = run(world, RunOptions(config=ControllerConfig(route=False), **opts)).metrics
    assert straight["stalled"] and not straight["reached"], straight["failure"]
    assert straight["collisions"] == 0  # the barrier: stuck, but never inside
    routed = run(world, RunOptions(config=ControllerConfig(), **opts)).metrics
    assert routed["reached"] and routed["collisions"] == 0, routed["failure"]


def test_route_carrot_walks_the_lookahead_along_the_path():
    route = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]])
    aim, seg, off = route_carrot(route, (8.0, 1.0, 0.0), 0, 5.0)
    np.testing.assert_allclose(aim, (10.0, 3.0, 0.0))
    assert seg == 0 and off == pytest.approx(1.0)
    aim, seg, _ = route_carrot(route, (10.5, 9.0, 0.0), seg, 5.0)
    np.testing.assert_allclose(aim, (10.0, 10.0, 0.0))  # the end: the goal
    assert seg == 1


def test_clutter_worlds_touch_and_overlap_as_configured():
    w = sample_world("clutter", 3)
    c = w.obstacles
    gap = np.linalg.norm(c.centers[:, None, :2] - c.centers[None, :, :2], axis=-1)
    gap -= c.radii[:, None] + c.radii[None]
    np.fill_diagonal(gap, np.inf)
    cfg = WorldConfig(**w.meta["config"])
    assert cfg.min_gap == -2.0 and cfg.cluster == 0.5
    assert gap.min() >= cfg.min_gap - 1e-9  # no overlap deeper than allowed
    assert (gap < 0).sum() // 2 >= 10  # and many overlaps
    assert sample_world("clutter", 3).to_json() == w.to_json()  # same seed, same world
    with pytest.raises(InputError, match="min_gap"):
        WorldConfig(min_gap=-5.0)
    with pytest.raises(InputError, match="cluster"):
        WorldConfig(cluster=1.5)


def test_the_dense_and_sparse_worlds_are_unchanged_by_the_cluster_option():
    """The cluster draw is made only when clustering is on: existing seeds keep their worlds."""
    a = sample_world("dense", 7)
    b = sample_world("dense", 7, cluster=0.0)
    assert a.to_json() == b.to_json()


@pytest.mark.slow
def test_clutter_closed_loop():
    """Clutter worlds (touching and overlapping cylinders), 20 seeds: no hull collision, every
    goal reached (the docs run 0-99: 100/100)."""
    rows = [
        run(sample_world("clutter", s), RunOptions(fidelity="rollout")).metrics for s in range(20)
    ]
    failures = [f"seed {r['seed']}: {r['failure']}" for r in rows if r["failure"]]
    assert sum(r["collisions"] for r in rows) == 0, failures
    assert all(r["reached"] for r in rows), failures
    assert min(r["min_clearance_m_ugv"] for r in rows) > 0.3


def test_an_edited_scene_with_a_big_cylinder_over_three_others_is_never_entered():
    """A user scene: one r = 9 m cylinder overlapping three others on the way. Both vehicles
    keep out of every cylinder and reach their goals."""
    c = [[40.0, 40.0, 0.0], [33.0, 47.0, 0.0], [48.0, 36.0, 0.0], [41.0, 30.0, 0.0]]
    cyl = Cylinders(c, [9.0, 4.0, 3.5, 4.5], [30.0, 25.0, 28.0, 26.0])
    world = World(cyl, (3.5, 3.5, 20.0), (0.0, 0.0, 0.0), (100.0, 100.0, 20.0),
                  (100.0, 100.0, 0.0), bounds=(-20, 120, -20, 120, 0, 60), preset="scripted")  # fmt: skip
    m = run(world, RunOptions(fidelity="rollout")).metrics
    assert m["collisions"] == 0 and m["reached"] and not m["stalled"], m["failure"]
    assert m["min_clearance_m_ugv"] > 0.3 and m["min_clearance_m_uav"] > 0.3


def test_a_low_elevated_cylinder_is_an_obstacle_for_the_rover():
    """An elevated cylinder 0.3 m above the ground (below the rover's top) across the rover's
    way: the metric counts driving under it as a collision, the controller goes round it."""
    cyl = Cylinders([[20.0, 0.0, 0.3]], [3.0], [5.0])
    world = World(cyl, (5.0, 0.0, 20.0), (0.0, 0.0, 0.0), (40.0, 0.0, 20.0), (40.0, 0.0, 0.0),
                  bounds=(-20, 60, -30, 30, 0, 60), preset="scripted")  # fmt: skip
    straight = np.column_stack([np.linspace(0, 40, 81), np.zeros(81), np.zeros(81)])
    assert rover_step_collisions(straight, cyl, 0.36, 0.35).any()  # under it: the hull hits
    assert not rover_step_collisions(straight, cyl, 0.36, 0.0).any()  # a point rover would not
    m = run(world, RunOptions(fidelity="rollout")).metrics
    assert m["collisions"] == 0 and m["reached"], m["failure"]
    high = dataclasses.replace(world, obstacles=Cylinders([[20.0, 0.0, 1.5]], [3.0], [5.0]))
    assert not rover_step_collisions(straight, high.obstacles, 0.36, 0.35).any()


def test_a_rover_started_against_a_cylinder_is_refused():
    """The start's hull (radius from the rover model) would overlap a cylinder: one clear error,
    not an episode that never moves."""
    cyl = Cylinders([[1.2, 0.0, 0.0]], [1.0], [10.0])  # edge 0.2 m from the rover's centre
    world = World(cyl, (5.0, 5.0, 20.0), (0.0, 0.0, 0.0), (40.0, 0.0, 20.0), (40.0, 0.0, 0.0),
                  bounds=(-20, 60, -30, 30, 0, 60), preset="scripted")  # fmt: skip
    with pytest.raises(InputError, match=r"World\.start_v"):
        run(world, RunOptions(fidelity="rollout"))


def _wall_scene():
    """A straight wall of touching 40 m towers across x ∈ [-7, 7] at y = 0, the UAV south of it
    and its goal north: two ways round of about the same length."""
    xs = np.arange(-6.0, 6.1, 1.5)
    cyl = Cylinders(np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)]),
                    np.full(len(xs), 1.0), np.full(len(xs), 40.0))  # fmt: skip
    tab, _ = controller_table(cyl)
    return tab, pack_params(ControllerConfig(), radius_u=0.177)[0]


def test_the_uav_keeps_its_detour_while_the_positions_jitter():
    """Planned afresh from positions with 0.3 m of noise, the detour round a symmetric wall
    changes side; kept from the last step (the detour hysteresis) it is the same path, every
    time."""
    tab, p = _wall_scene()
    x, g = np.array([0.3, -8.0, 20.0]), np.array([0.0, 8.0, 20.0])
    s = records(1, STATE)
    _, detouring, path, seg, fresh = uav_detour(tuple(x), tuple(g), tab, p, s[0])
    assert detouring and fresh and path.shape[0] >= 2
    keep_detour(s[0], path, seg, tuple(g), fresh)
    assert s[0]["detour_len"] == path.shape[0]
    rng = np.random.default_rng(0)
    fresh_sides, kept_sides = set(), set()
    for _ in range(40):
        xj, gj = tuple(x + rng.normal(0, 0.3, 3)), tuple(g + rng.normal(0, 0.3, 3))
        aim = uav_detour(xj, gj, tab, p, records(1, STATE)[0])[0]
        fresh_sides.add(np.sign(aim[0]))
        aim, detouring, kept, _, fresh = uav_detour(xj, gj, tab, p, s[0])
        kept_sides.add(np.sign(aim[0]))
        assert detouring and not fresh and np.array_equal(kept, path)
    assert fresh_sides == {-1.0, 1.0}  # the chatter the hysteresis removes
    assert len(kept_sides) == 1


def test_the_uav_replans_its_detour_when_it_no_longer_serves():
    """A goal moved farther than ``detour_replan`` or a cylinder across the kept path ahead
    brings a new plan, clear of it; a clear straight way ends the detour."""
    tab, p = _wall_scene()
    x, g = (0.3, -8.0, 20.0), (0.0, 8.0, 20.0)
    s = records(1, STATE)
    _, _, path, seg, fresh = uav_detour(x, g, tab, p, s[0])
    keep_detour(s[0], path, seg, g, fresh)
    moved = (0.0, 8.0 + p["detour_replan"] + 0.5, 20.0)
    _, _, new, seg2, fresh = uav_detour(x, moved, tab, p, s[0])
    assert fresh and np.allclose(new[-1, :2], moved[:2], atol=p["route_resolution"])
    keep_detour(s[0], new, seg2, moved, fresh)
    assert np.allclose(s[0]["detour_goal"], moved)  # the goal the new plan was made for
    keep_detour(s[0], path, seg, g, True)  # back to the first plan
    # a tower on the kept path's far side: the new plan keeps clear of it
    k = int(np.argmax(path[:, 1] > 1.0))
    block = Cylinders(np.vstack([np.array([[x_, 0.0, 0.0] for x_ in np.arange(-6.0, 6.1, 1.5)]),
                                 [[path[k, 0], path[k, 1], 0.0]]]),
                      np.append(np.full(9, 1.0), 1.5), np.full(10, 40.0))  # fmt: skip
    tab2, _ = controller_table(block)
    _, detouring, new, _, fresh = uav_detour(x, g, tab2, p, s[0])
    assert detouring and fresh and not np.array_equal(new, path)
    assert route_clear(new[1:], tab2, p["inflate_u"], 0.0, 40.0)
    # round the wall's end the straight way is clear: no detour, nothing kept
    aim, detouring, new, seg, fresh = uav_detour((8.0, 3.0, 20.0), g, tab, p, s[0])
    keep_detour(s[0], new, seg, g, fresh)
    assert not detouring and aim == g and s[0]["detour_len"] == 0
