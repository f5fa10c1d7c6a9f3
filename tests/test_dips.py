"""Why the lead dips (issue 22): the stretches, the exact-geometry oracle behind their causes,
their agreement with the lead metric, and the mutual wait the pace penalty removed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mjlos.core.geometry import Cylinders
from mjlos.core.missions import get_mission
from mjlos.experiments.dips import CAUSES, classify_dips, dip_spans, open_spots, reachable
from mjlos.experiments.study import RunOptions, run
from mjlos.tools import dips as dips_tool

GOAL = np.array([100.0, 0.0, 0.0])
TOWER = Cylinders([[20.0, 0.0, 0.0]], [2.0], [30.0])  # on the rover's way, 20 m ahead


def test_spans_are_the_cruise_runs_under_half_the_target():
    lead = np.array([6, 4, 4, 6, 1, 2, 3, 9, 0, 0], float)
    cruise = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0, 0], bool)
    assert dip_spans(lead, cruise, 10.0) == [(1, 3), (4, 7)]  # the last two are past the cruise
    assert dip_spans(lead, cruise, 3.0) == [(4, 5)]  # only the 1 m step is under 1.5 m
    assert dip_spans(lead, np.zeros(10, bool), 10.0) == []


def test_spots_behind_a_tower_are_closed_and_beside_it_open():
    """Rover at the origin heading +x, spots at 20 m altitude. The tower stands from x = 18 to 22
    across y = ±2: a spot 30 m ahead on the axis sees the rover through it (the link is 12 m high
    there, under its 30 m top); 8 m to the side the link passes 8·20/30 ≈ 5.3 m off its axis."""
    x_v = np.zeros((1, 3))
    ok = open_spots(x_v, GOAL, [TOWER], np.array([10.0, 30.0]), np.array([-8.0, 0.0, 8.0]),
                    20.0, 0.5, 0.7)  # fmt: skip
    np.testing.assert_array_equal(ok, [[True, True, True], [True, False, True]])
    # the spot inside the tower does not fit the hull
    inside = open_spots(x_v, GOAL, [TOWER], np.array([20.0]), np.array([0.0]), 20.0, 0.5, 0.0)
    assert not inside.any()
    # carried along: once the rover has driven to x = 12, the 10 m spot (now at x = 22, inside the
    # tower's slab at 20 m) no longer fits
    path = np.array([[0.0, 0, 0], [12.0, 0, 0]])
    carried = open_spots(path, GOAL, [TOWER, TOWER], np.array([10.0]), np.array([0.0]), 20, 0.5, 0)
    assert not carried.any()


def test_the_way_to_a_spot_must_keep_the_link():
    """The UAV at (30, -8, 20) flying to (30, 8, 20): half-way, at (30, 0), the tower hides the
    rover. Flying to (10, -8, 20) instead keeps the tower out of every link."""
    x_u = np.array([30.0, -8.0, 20.0])
    x_v = np.zeros(3)
    spots = np.array([[30.0, 8.0, 20.0], [10.0, -8.0, 20.0]])
    np.testing.assert_array_equal(reachable(x_u, x_v, spots, TOWER, 0.5, 0.7), [False, True])
    assert reachable(x_u, x_v, spots, Cylinders(np.zeros((0, 3)), [], []), 0.5, 0.7).all()


@pytest.mark.parametrize("seed", [0, 14])
def test_the_causes_cover_exactly_the_metric_dips(seed):
    """The stretches hold every cruise step the metric counts under half the lead, no more."""
    m = get_mission("fig8")
    cfg = m.config()
    ep = run(m.world("dense", seed), RunOptions(fidelity="rollout", config=cfg))
    cruise, dips = classify_dips(ep.trajectory, ep.world, cfg.lead, 0.35 + cfg.buffer, 0.7)
    low = round((1.0 - ep.metrics["lead_fraction_half"]) * cruise)
    assert sum(d["steps"] for d in dips) == low
    assert all(d["cause"] in CAUSES and d["lead"] < 0.5 * cfg.lead for d in dips)
    starts = [d["start"] for d in dips]
    assert starts == sorted(starts) and len(set(starts)) == len(starts)


def test_the_forward_start_is_a_dip_of_its_own():
    """``forward`` starts the UAV at exactly half its 10 m lead; the rover moves off first."""
    m = get_mission("forward")
    ep = run(m.world("dense", 0), RunOptions(fidelity="rollout", config=m.config()))
    _, dips = classify_dips(ep.trajectory, ep.world, 10.0, 0.35 + m.config().buffer, 0.7)
    assert dips and dips[0]["start"] == 0 and dips[0]["cause"] == "start"
    assert dips[0]["steps"] <= 5


def _longest_mutual_wait(mission: str, seed: int, w_pace: float) -> int:
    """Steps in a row the rover was held at ``leash_min`` while its UAV sat at its spot."""
    m = get_mission(mission)
    cfg = dataclasses.replace(m.config(), w_pace=w_pace)
    ep = run(m.world("dense", seed), RunOptions(fidelity="rollout", config=cfg))
    d = ep.trajectory.diagnostics
    lag = np.linalg.norm(ep.trajectory.x_u[:, :2] - d["goal_u"][:, :2], axis=1)
    held = (d["leash"] <= cfg.leash_min + 1e-12) & (lag < cfg.leash_free)
    best = cur = 0
    for h in held:
        cur = cur + 1 if h else 0
        best = max(best, cur)
    return best


@pytest.mark.parametrize("mission, seed", [("fig8", 14), ("fig8", 19), ("lead15", 0)])
def test_w_pace_ends_the_wait_for_a_scout_that_does_not_move(mission, seed):
    """By default (``w_pace`` = 0) the search may keep a spot from which the rover's pace point is
    out of sight: the pace holds the rover, the spot (in the rover's frame) stands still, and the
    pair crawls for 6-16 s. ``w_pace`` = 20 ends every such wait within 1 s; it is off by default
    because it costs LOS at long leads (docs/reconnaissance.md, "Lead dips")."""
    assert get_mission(mission).config().w_pace == 0.0
    assert _longest_mutual_wait(mission, seed, 0.0) > 50
    assert _longest_mutual_wait(mission, seed, 20.0) <= 10


def test_the_tool_prints_every_cause(capsys):
    assert dips_tool.main(["--mission", "lead15", "--seeds", "0-1", "--list"]) == 0
    out = capsys.readouterr().out
    for c in CAUSES:
        assert f"| {c} |" in out
    total = [ln for ln in out.splitlines() if ln.startswith("| all |")]
    assert len(total) == 1
    listed = [ln for ln in out.splitlines() if ln.startswith("seed ")]
    assert int(total[0].split("|")[2]) == len(listed) > 0
