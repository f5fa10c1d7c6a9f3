"""World sampling (eq. 51, spec §1, §7) and JSON scenario files."""

import json

import numpy as np
import pytest

from mjlos.core.geometry import planar_signed_distance, signed_distance
from mjlos.core.world import PRESETS, World, WorldConfig, sample_world
from mjlos.errors import InputError


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_same_seed_same_world_different_seed_differs(preset):
    a, b, c = sample_world(preset, 3), sample_world(preset, 3), sample_world(preset, 4)
    assert a.to_json() == b.to_json()
    assert not np.array_equal(a.obstacles.centers, c.obstacles.centers)


@pytest.mark.parametrize("preset,n", [("sparse", 30), ("dense", 45)])
def test_preset_counts_and_table3_bounds(preset, n):
    w = sample_world(preset, 0)
    assert len(w.obstacles) == n
    assert np.all((w.obstacles.radii >= 2) & (w.obstacles.radii <= 8))
    assert np.all((w.obstacles.heights >= 10) & (w.obstacles.heights <= 30))
    assert np.all(w.obstacles.centers[:, 2] == 0)


def test_radii_distribution_is_uniform_over_many_worlds():
    """Drawing sizes before placement keeps eq. 51's U(2, 8): mean 5, sd 6/sqrt(12)."""
    r = np.concatenate([sample_world("dense", s).obstacles.radii for s in range(40)])
    assert abs(r.mean() - 5.0) < 0.15
    assert abs(r.std() - 6 / np.sqrt(12)) < 0.1


@pytest.mark.parametrize("seed", range(10))
def test_gap_and_keep_out(seed):
    w = sample_world("dense", seed)
    c, r = w.obstacles.centers[:, :2], w.obstacles.radii
    gaps = np.hypot(*(c[:, None] - c[None]).transpose(2, 0, 1)) - r[:, None] - r[None]
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= 3.0
    for p in (w.start_u, w.goal_u):
        assert signed_distance(p, w.obstacles).min() >= 8.0 - 1e-9 or p[2] > w.obstacles.tops.max()
    for p in (w.start_v, w.goal_v):
        assert planar_signed_distance(p, w.obstacles).min() >= 8.0
    w.validate(buffer=0.5)


def test_elevated_occluders():
    w = sample_world(WorldConfig(n_elevated=6), 1)
    z = w.obstacles.centers[:, 2]
    assert np.sum(z > 0) == 6 and np.all(z[z > 0] >= 4.0)
    assert np.all(np.isinf(planar_signed_distance(w.start_v, w.obstacles)[z > 0]))


def test_json_round_trip(tmp_path):
    w = sample_world("sparse", 5)
    path = w.save(tmp_path / "s.json")
    back = World.load(path)
    assert back.to_json() == w.to_json()
    assert np.array_equal(back.obstacles.as_array(), w.obstacles.as_array())


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda d: d.pop("goal_v"), "missing field 'goal_v'"),
        (lambda d: d["obstacles"][0].pop("radius"), r"obstacles\[0\] is missing field 'radius'"),
        (
            lambda d: d["obstacles"][1].update(radius="big"),
            r"obstacles\[1\].radius must be a number",
        ),
        (lambda d: d["obstacles"][2].update(radius=-1.0), "radii: must be > 0"),
        (lambda d: d.update(start_u=[0, 0, float("nan")]), "start_u: must be finite"),
        (lambda d: d.update(start_u=[0, 0]), "start_u: expected 3 numbers"),
        (lambda d: d.update(start_v=[0, 0, 1.0]), "start_v: the rover lives on z = 0"),
    ],
)
def test_bad_scenarios_name_the_field(tmp_path, mutate, match):
    d = sample_world("sparse", 0).to_dict()
    mutate(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=match):
        World.load(p)


def test_start_inside_obstacle_or_outside_box_is_rejected():
    w = sample_world("sparse", 0)
    d = w.to_dict()
    d["start_v"] = [*w.obstacles.centers[0, :2].tolist(), 0.0]
    with pytest.raises(ValueError, match=r"start_v.*inside obstacle 0"):
        World.from_dict(d).validate()
    d = w.to_dict()
    d["goal_u"] = [1e4, 0.0, 20.0]
    with pytest.raises(ValueError, match=r"goal_u.*outside the workspace"):
        World.from_dict(d).validate()


def test_not_json(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{nope")
    with pytest.raises(ValueError, match="not valid JSON"):
        World.load(p)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(n_obstacles=-1), "n_obstacles"),
        (dict(r_min=9.0), "r_min"),
        (dict(min_gap=float("nan")), "min_gap"),
    ],
)
def test_bad_world_config(kw, match):
    with pytest.raises(ValueError, match=match):
        WorldConfig(**kw)


def test_impossible_packing_is_a_clear_error():
    """400 cylinders of radius >= 2 m with 3 m gaps cannot fit in 100 m x 100 m: after the grid
    fallback and every redraw, one line names the numbers to change."""
    with pytest.raises(InputError, match="no room for 400 cylinders"):
        sample_world(WorldConfig(n_obstacles=400, max_tries=64), 0)


def test_every_seed_gives_a_world_and_the_fallbacks_are_deterministic():
    """Seeds that needed the grid fallback (or a redraw) still give one world per seed, twice the
    same; a tight packing forces the fallback here (seed 4 is drawn again)."""
    cfg = WorldConfig(n_obstacles=52, max_tries=64)
    assert sample_world(cfg, 4).meta["attempt"] >= 1
    for s in range(5):
        a, b = sample_world(cfg, s), sample_world(cfg, s)
        assert len(a.obstacles) == 52
        assert np.array_equal(a.obstacles.centers, b.obstacles.centers)
        assert a.meta["attempt"] == b.meta["attempt"]
        gaps = np.linalg.norm(
            a.obstacles.centers[:, None, :2] - a.obstacles.centers[None, :, :2], axis=2
        )
        gaps -= a.obstacles.radii[:, None] + a.obstacles.radii[None, :]
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= cfg.min_gap - 1e-9
