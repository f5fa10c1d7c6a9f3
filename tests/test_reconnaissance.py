"""Forward reconnaissance (issue 8): the UAV leads, keeps LOS, and nothing deadlocks.

Scripted scenes with one cylinder, where the answer is known, then the CI-sized closed-loop
studies that pin the README's figures (20 seeds; ``mjlos rollout --seeds 0-99`` gives the
docs' numbers). Every figure is judged by exact geometry on the true cylinders.
"""

import dataclasses

import numpy as np
import pytest

from mjlos.core.config import ControllerConfig
from mjlos.core.geometry import Cylinders, signed_distance
from mjlos.core.missions import MISSIONS
from mjlos.core.world import World
from mjlos.experiments.metrics import derived_columns, los_clear
from mjlos.experiments.study import RunOptions, run

TOWER = Cylinders([[12.0, 0.0, 0.0]], [2.5], [35.0])  # taller than the UAV ever flies


def _scene(start_u, cyl=TOWER) -> World:
    return World(cyl, start_u, (0.0, 0.0, 0.0), (70.0, 0.0, 20.0), (70.0, 0.0, 0.0),
                 bounds=(-20.0, 90.0, -40.0, 40.0, 0.0, 60.0), preset="scripted")  # fmt: skip


def _episode(world, **config):
    return run(world, RunOptions(fidelity="rollout", config=ControllerConfig(**config)))


def test_straight_ahead_blocked_a_lateral_spot_is_taken():
    """The spot 10 m straight ahead lies inside a tower in the rover's way: the UAV scouts from
    the side instead, never enters the tower, and the link holds while the rover passes it.
    (Without the route, so the rover's heading keeps pointing through the tower as it slides
    round it; with the route the heading bends round it and the spot ahead is clear.)"""
    world = _scene((5.0, 0.0, 20.0))
    assert signed_distance(np.array([10.0, 0.0, 20.0]), TOWER)[0] < 0  # straight ahead: inside
    ep = _episode(world, route=False)
    tr, m = ep.trajectory, ep.metrics
    assert m["reached"] and m["collisions"] == 0 and not m["stalled"], m["failure"]
    near = np.linalg.norm(tr.x_v[:, :2] - [12.0, 0.0], axis=1) < 12.0  # the rover passing
    lateral = np.abs(tr.diagnostics["viewpoint"][near, 1])
    assert np.mean(lateral > 0) > 0.5  # mostly from the side
    assert m["los_fraction_exact"] >= 0.99


def test_a_blocked_start_is_recovered_and_the_mission_goes_on():
    """The UAV starts 16 m ahead, the tower between it and the rover: LOS comes back within
    3 s (the stated time), the rover waits meanwhile, then both reach their goals."""
    world = _scene((16.0, 0.0, 20.0))
    assert not los_clear(world.start_u[None], world.start_v[None], TOWER)[0]
    ep = _episode(world)
    tr, m = ep.trajectory, ep.metrics
    los = derived_columns(tr, world)["los_exact"]
    regained = int(np.argmax(los))
    assert 0 < regained <= 30, regained  # within 3 s
    assert np.linalg.norm(tr.x_v[regained] - tr.x_v[0]) < 2.0  # the rover held back
    assert m["reached"] and m["collisions"] == 0 and not m["stalled"], m["failure"]
    assert los[regained:].mean() >= 0.99


# The controller before the viewpoint search (issue 8's starting point): the spot straight ahead,
# eq. 28's push, eq. 29's brake for as long as the link is blocked, no pace and no leash.
BEFORE = dict(uav_goal="ahead", recovery_push=True, brake_timeout=1e9, pace_steps=0,
              leash_free=1e9, feedforward=False)  # fmt: skip


def test_a_scene_that_deadlocked_before_does_not_now(dense0):
    """A 22 m lead (issue 8's d_d = 30 m at 20 m): the old controller loses LOS, eq. 29 brakes
    the rover to a stop and the UAV parks at its straight-ahead goal, blocked, for good (a stall);
    the viewpoint search reaches both goals on the same world."""
    before_cfg = ControllerConfig(lead=22.0, blockage_buffer=0.5, **BEFORE)  # σ_blk as it was
    before = run(dense0, RunOptions(fidelity="rollout", max_steps=1500, config=before_cfg)).metrics
    assert before["stalled"] and not before["reached"], before["failure"]
    assert "deadlock" in before["failure"] and before["los_fraction_exact"] < 0.1
    after = _episode(dense0, lead=22.0).metrics
    assert after["reached"] and not after["stalled"] and after["collisions"] == 0, after["failure"]
    assert after["los_fraction_exact"] >= 0.99


def test_the_lead_metric_is_the_ahead_score_along_the_heading():
    """lead = t̂_v · P(x_u − x_v) (eq. 4): 10 m ahead -> 10, 3 m behind -> −3, sideways -> 0."""
    world = _scene((5.0, 0.0, 20.0))
    tr = _episode(world).trajectory
    fake = dataclasses.replace(
        tr,
        x_u=np.array([[10.0, 0.0, 20.0], [-3.0, 4.0, 20.0], [0.0, 9.0, 20.0]]),
        x_v=np.zeros((3, 3)),
        t=tr.t[:3],
        diagnostics=tr.diagnostics[:3],
    )
    np.testing.assert_allclose(derived_columns(fake, world)["lead"], [10.0, -3.0, 0.0])


# --- CI-sized closed-loop studies (the docs run seeds 0-99) ----------------------------------


def _study(preset, mission, seeds=range(20)):
    m = MISSIONS[mission]
    rows = [
        run(m.world(preset, s), RunOptions(fidelity="rollout", config=m.config())).metrics
        for s in seeds
    ]
    for r in rows:
        if r["failure"] or r["los_fraction_exact"] < 0.97:
            print(f"{preset} {mission} seed {r['seed']}: LOS {r['los_fraction_exact']:.3f} "
                  f"lead {r['lead_m_median']:.1f} {r['failure']}")  # fmt: skip
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("mission", ["forward", "lead15", "fig8"])
@pytest.mark.parametrize("preset", ["dense", "sparse"])
def test_forward_reconnaissance_closed_loop(preset, mission):
    """Issue 8's bar: both goals on every seed, 0 collisions, 0 stalls, exact LOS on >= 95 % of
    the steps of every seed and on >= 99 % of them on average, and the median lead (over seeds,
    of each episode's median) at least 0.8 × the target. (On these 20 seeds the worst case,
    dense lead-15, keeps LOS on 99.7 % with a lead of 13.6 m; seeds 0-99 are in the docs.)"""
    los_mean, lead_ratio = 0.99, 0.8
    rows = _study(preset, mission)
    target = MISSIONS[mission].lead
    failures = [f"seed {r['seed']}: {r['failure']}" for r in rows if r["failure"]]
    assert all(r["reached"] for r in rows), failures
    assert sum(r["collisions"] for r in rows) == 0, failures
    assert not any(r["stalled"] for r in rows), failures
    los = np.array([r["los_fraction_exact"] for r in rows])
    assert los.mean() >= los_mean and los.min() >= 0.95, los
    assert np.median([r["lead_m_median"] for r in rows]) >= lead_ratio * target


@pytest.mark.slow
def test_overhead_is_labelled_and_trivially_connected():
    """lead 0 (Table 3's d_d = 20 m at 20 m): the UAV over the rover, LOS almost for free; the
    degenerate case, kept for reference and labelled as such."""
    m = MISSIONS["overhead"]
    assert m.lead == 0.0 and m.d_d == 20.0 and "degenerate" in m.description
    rows = _study("dense", "overhead", range(10))
    assert all(r["reached"] for r in rows)
    assert np.mean([r["los_fraction_exact"] for r in rows]) >= 0.999
    assert all(abs(r["lead_m_median"]) < 2.0 for r in rows)
