"""The footprint grid (spec §7.11) against the brute force: the same cylinders, the same step."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.geometry import CX, CY, R
from mjlos.core.index import FootprintGrid, box_of
from mjlos.core.los import assess
from mjlos.core.params import pack_params
from mjlos.core.world import WorldConfig, sample_world
from mjlos.errors import InputError
from mjlos.experiments.episode import rollout
from mjlos.experiments.methods import make_policy


def _brute(tab, box, reach):
    lo_x, hi_x, lo_y, hi_y = box
    dx = np.maximum(np.maximum(lo_x - tab[CX], tab[CX] - hi_x), 0.0)
    dy = np.maximum(np.maximum(lo_y - tab[CY], tab[CY] - hi_y), 0.0)
    return np.flatnonzero(dx * dx + dy * dy <= (tab[R] + reach) ** 2)


@settings(max_examples=150, deadline=None)
@given(
    n=st.integers(0, 300),
    seed=st.integers(0, 2**32 - 1),
    cell=st.sampled_from([0.7, 5.0, 20.0, 300.0]),
    reach=st.floats(0.0, 80.0),
    box=st.tuples(*[st.floats(-50.0, 250.0)] * 4),
)
def test_grid_lists_exactly_the_cylinders_within_reach(n, seed, cell, reach, box):
    rng = np.random.default_rng(seed)
    tab = np.zeros((5, n))
    tab[CX], tab[CY] = rng.uniform(0.0, 200.0, (2, n))
    tab[R] = rng.uniform(0.1, 9.0, n)
    box = (min(box[0], box[1]), max(box[0], box[1]), min(box[2], box[3]), max(box[2], box[3]))
    got = FootprintGrid(tab, cell).within(box, reach)
    assert np.array_equal(got, _brute(tab, box, reach))  # ascending: the table's own order


def test_a_range_that_covers_the_field_changes_no_bit():
    """Nothing cut off: the same terms in the same order, so the same trajectory bit for bit."""
    world = sample_world("dense", 3)
    a = rollout(world, ControllerConfig(), max_steps=400)
    b = rollout(world, ControllerConfig(local_range=300.0), max_steps=400)
    assert np.array_equal(a.x_u, b.x_u) and np.array_equal(a.x_v, b.x_v)


@pytest.mark.parametrize("method", ["apf", "dwa", "vo"])
def test_the_baselines_share_the_local_table(method):
    """The baselines cut the same table: a covering range changes no bit, and in a big world
    they visit the nearby cylinders only."""
    world = sample_world("dense", 1)
    runs = [rollout(world, policy=make_policy(method, world, ControllerConfig(local_range=r)),
                    max_steps=120) for r in (None, 300.0)]  # fmt: skip
    assert np.array_equal(runs[0].x_u, runs[1].x_u) and np.array_equal(runs[0].x_v, runs[1].x_v)
    big = sample_world(WorldConfig(n_obstacles=720, field_size=400.0, goal_v=(400.0, 400.0)), 0)
    policy = make_policy(method, big, ControllerConfig(local_range=60.0))
    policy.step(big.start_u, big.start_v)
    assert 0 < policy.compiled_args()[0].shape[1] < 720 // 4


@pytest.fixture(scope="module")
def city_states():
    world = sample_world(WorldConfig(n_obstacles=720, field_size=400.0, goal_v=(400.0, 400.0)), 0)
    cfg = ControllerConfig(local_range=60.0)
    return world, cfg, rollout(world, cfg, max_steps=250)


def test_the_local_table_holds_every_cylinder_in_range_at_every_step(city_states):
    world, cfg, tr = city_states
    c = Controller.from_world(world, cfg)
    sizes = set()
    for a, b in zip(tr.x_u, tr.x_v):
        c.step(a, b)
        want = c._table[:, _brute(c._table, box_of(a, b), cfg.local_range)]
        have = {tuple(col) for col in c._local.T}
        assert {tuple(col) for col in want.T} <= have
        assert c._local.shape[1] < c._table.shape[1]  # and it cut something
        sizes.add(c._local.shape[1])
    assert len(sizes) > 1  # chosen again as the vehicles moved


def test_the_cut_terms_stay_below_the_stated_tolerance(city_states):
    """LOS (eqs. 14-24): the cut cylinders' terms vanish (Φ to 1e-9 relative, Δ_LOS^min and
    σ_blk exactly); the command differs only through the obstacle weights' far field."""
    world, cfg, tr = city_states
    full = Controller.from_world(world, dataclasses.replace(cfg, local_range=None))
    local = Controller.from_world(world, cfg)
    p = pack_params(cfg)[0]
    worst = 0.0
    for a, b in zip(tr.x_u[::10], tr.x_v[::10]):
        full.reset()
        local.reset()
        out_full, out_local = full.step(a, b), local.step(a, b)
        los = [assess(tuple(a), tuple(b), t, p, np.empty((cfg.n_samples, t.shape[1])),
                      np.empty(t.shape[1]), np.empty(t.shape[1])) for t in (full._table, local._local)]  # fmt: skip
        assert los[1].phi_los == pytest.approx(los[0].phi_los, rel=1e-9, abs=1e-12)
        assert los[1].delta_los_min == los[0].delta_los_min
        assert los[1].sigma_blk == los[0].sigma_blk
        worst = max(worst, float(np.abs(out_full.v_u - out_local.v_u).max()))
    assert worst < 0.02  # m/s (measured 2.6 mm/s at most on 2 880 cylinders: docs/scale.md)


def test_the_range_is_declared():
    with pytest.raises(
        InputError, match=r"ControllerConfig\.local_range: expected a number in \[30"
    ):
        ControllerConfig(local_range=5.0)
    with pytest.raises(ValueError, match="cell"):
        FootprintGrid(np.zeros((5, 1)), 0.0)


def test_the_scale_benchmark_measures_both_steps_side_by_side():
    """``mjlos bench --scale``'s library on two small sizes: every figure there, the local step
    visiting fewer cylinders as the world grows, the ratios to the first row's brute step."""
    from mjlos.experiments.scale import scale_table, task_floor

    rows = scale_table(sizes=((45, 100.0), (720, 400.0)), steps=40, repeat=1)
    assert [r["n"] for r in rows] == [45, 720] and rows[0]["step_ratio"] == 1.0
    assert all(r["sample_ms"] > 0 and r["step_us"] > 0 and r["local_step_us"] > 0 for r in rows)
    assert rows[0]["cylinders_visited"] <= 45 and rows[1]["cylinders_visited"] < 720
    floor = task_floor(steps=30, repeat=1)
    assert floor["steps"] == 30 and floor["substeps"] == 5  # the task's own control period
    assert floor["task_us"] > 0 and floor["floor_us"] > 0
