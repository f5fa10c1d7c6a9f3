"""The canyon (issue 19's problem): closed walls, towers over the ceiling, and the bounds of
``mjlos bound`` checked against MuJoCo's own ray cast."""

import json

import numpy as np
import pytest

from mjlos.core.canyon import CanyonConfig, centerline
from mjlos.core.controller import Controller
from mjlos.core.geometry import signed_distance
from mjlos.core.visibility import link_clear, spots_along
from mjlos.core.world import sample_world
from mjlos.errors import InputError
from mjlos.experiments.bounds import BoundSpec, world_bounds
from mjlos.experiments.metrics import route_lead
from mjlos.sim.physics import LOSPhysics
from mjlos.tools.cli import main


@pytest.fixture(scope="module", params=[0, 1, 2])
def canyon(request):
    return sample_world("canyon", request.param)


def test_the_towers_wall_the_streets_in_above_the_ceiling(canyon):
    o, cfg = canyon.obstacles, CanyonConfig()
    assert np.all(o.heights > cfg.ceiling) and np.all(o.centers[:, 2] == 0)
    gaps = np.hypot(*(o.centers[:, None, :2] - o.centers[None, :, :2]).transpose(2, 0, 1))
    gaps -= o.radii[:, None] + o.radii[None]
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= cfg.wall_gap - 1e-9
    line = np.array(canyon.meta["centerline"])
    pts = spots_along(line, np.arange(0.0, 400.0, 0.5), [0.0], [1.0])[:, 0]
    assert signed_distance(pts, o).min() >= cfg.half_width - 1e-9  # every street this wide


def test_the_walls_are_closed_so_the_route_is_the_serpentine(canyon):
    """No shortcut between streets: the rover's planned route runs down every street, and is
    the centreline pulled taut round the wall ends (each U-turn cut by its bay's depth)."""
    cfg = CanyonConfig()
    ctl = Controller.from_world(canyon)
    ctl.step(canyon.start_u, canyon.start_v)
    route = ctl.route[:, :2]
    dense = spots_along(route, np.arange(0.0, 500.0, 0.25), [0.0], [0.0])[:, 0, :2]
    for k in range(cfg.legs):  # the middle of every street is on the route
        mid = (0.5 * cfg.leg_length, k * cfg.pitch)
        assert np.hypot(*(dense - mid).T).min() < 0.5 * cfg.pitch, k
    length = np.hypot(*np.diff(route, axis=0).T).sum()
    line = centerline(cfg)
    taut = np.hypot(*np.diff(line, axis=0).T).sum() - (cfg.legs - 1) * cfg.pitch
    assert length >= 0.95 * taut
    assert not link_clear(
        canyon.start_v, canyon.goal_v, np.ascontiguousarray(canyon.obstacles.table())
    )


def test_the_exact_segment_test_agrees_with_mj_ray(canyon):
    """The bounds' visibility against MuJoCo's ray cast on the MJCF of the same world."""
    ph = LOSPhysics.from_world(canyon, "kinematic")
    tab = np.ascontiguousarray(canyon.obstacles.table())
    line = np.array(canyon.meta["centerline"])
    rng = np.random.default_rng(0)
    s = rng.uniform(0.0, 380.0, 120)
    rover = spots_along(line, s, [0.0], [0.0])[:, 0]
    scout = spots_along(line, s + rng.uniform(5.0, 40.0, 120), [-2.0, 2.0], [10.0, 25.0])
    verdicts = []
    for k in range(len(s)):
        for b in scout[k]:
            exact = link_clear(rover[k], b, tab)
            assert exact == ph.ray_clear(rover[k], b), (rover[k], b)
            verdicts.append(exact)
    assert 0.2 < np.mean(verdicts) < 0.95  # both answers are exercised


def test_bounds_of_a_straight_street_and_of_the_serpentine():
    straight = sample_world(CanyonConfig(legs=1), 0)
    assert world_bounds(straight) == {"single_link": 1.0, "two_hop": 1.0,
                                      "relays": [1.0, 0.0, 0.0, 0.0, 0.0], "positions": 41}  # fmt: skip
    b = world_bounds(sample_world("canyon", 0))
    assert b["single_link"] < 0.85 and b["two_hop"] == 1.0
    assert world_bounds(sample_world("canyon", 0), BoundSpec(lead=15.0))["single_link"] == 1.0
    with pytest.raises(InputError, match="no route centreline"):
        world_bounds(sample_world("dense", 0))
    with pytest.raises(InputError, match=r"CanyonConfig\.h_min: expected ceiling=30.0 < h_min"):
        CanyonConfig(h_min=20.0)


def test_mjlos_bound_prints_both_bounds(capsys):
    assert main(["bound", "--seeds", "0-2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lead"] == 30.0 and [r["seed"] for r in out["rows"]] == [0, 1, 2]
    assert all(0 < r["single_link"] <= r["two_hop"] <= 1 for r in out["rows"])


def test_the_lead_along_the_route_follows_the_serpentine():
    world = sample_world("canyon", 0)
    line = np.array(world.meta["centerline"])
    s = np.array([10.0, 45.0, 60.0, 120.0])
    x_v = spots_along(line, s, [0.0], [0.0])[:, 0]
    x_u = spots_along(line, s + 30.0, [2.0], [20.0])[:, 0]  # round the U-turn for the 2nd, 3rd
    assert np.allclose(route_lead(world, x_u, x_v), 30.0, atol=1e-9)


def test_the_fewest_relays_by_the_visibility_graph():
    """Short streets and a long lead: the scout two U-turns ahead needs two relays at some
    positions; the counts agree with the single-link and two-hop bounds."""
    world = sample_world(CanyonConfig(leg_length=30.0), 0)
    b = world_bounds(world, BoundSpec(lead=60.0, relay_range=25.0, step=3.0, relay_step=3.0))
    relays = np.array(b["relays"])
    assert relays.sum() == pytest.approx(1.0) and relays[2] > 0.1
    assert relays[0] == pytest.approx(b["single_link"])
    assert relays[0] + relays[1] == pytest.approx(b["two_hop"])


def test_the_canyon_picture_shows_where_a_relay_is_needed(tmp_path):
    import imageio.v2 as iio

    from mjlos.viz.docs_images import canyon_picture

    img = iio.imread(canyon_picture(0, tmp_path / "canyon.png"))[..., :3].astype(int)

    def share(rgb):
        return np.mean(np.all(np.abs(img - rgb) <= 12, axis=-1))

    assert share((0x27, 0xAE, 0x60)) > 1e-3  # green: the link holds
    assert share((0xE6, 0x7E, 0x22)) > 1e-4  # orange: one relay needed
