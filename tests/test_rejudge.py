"""``mjlos rejudge`` (issue 21): an episode judged again from its trajectory by MuJoCo's ray and a
sampled distance of its own, against what the package's metrics reported."""

import numpy as np
import pytest

from mjlos.core.geometry import Cylinders, signed_distance
from mjlos.core.missions import get_mission
from mjlos.errors import InputError
from mjlos.experiments.compare import Sweep
from mjlos.experiments.rejudge import cylinder_distance, rejudge, sampled_collisions
from mjlos.experiments.study import run


def test_the_distance_of_its_own_is_the_clamped_signed_distance(rng):
    obs = Cylinders([[0.0, 0.0, 0.0], [10.0, 3.0, 5.0]], [2.0, 1.0], [20.0, 4.0])
    pts = rng.uniform([-5, -5, 0], [15, 8, 25], size=(2000, 3))  # (above the ground)
    got = cylinder_distance(pts, obs.centers, obs.radii, obs.heights)
    np.testing.assert_allclose(got, np.maximum(signed_distance(pts, obs), 0.0), atol=1e-12)


def test_sampled_collisions_find_a_move_through_a_thin_tower():
    """A UAV step that tunnels through a 0.1 m pole and a rover step that grazes one, each
    between two free end points."""
    obs = Cylinders([[5.0, 0.0, 0.0]], [0.05], [30.0])
    x_u = np.array([[0.0, 0.0, 10.0], [4.0, 0.0, 10.0], [6.0, 0.0, 10.0], [9.0, 0.0, 10.0]])
    x_v = np.array([[0.0, 3.0, 0.0], [4.0, 0.35, 0.0], [6.0, 0.35, 0.0], [9.0, 3.0, 0.0]])
    col_u, col_v = sampled_collisions(x_u, x_v, obs, 0.0, 0.4, 0.3)
    assert col_u.tolist() == [False, True, False] and col_v.tolist() == [False, True, False]


@pytest.fixture(scope="module")
def colliding_episode():
    """proposed_bare (no barrier) on hidden dense fig8 seed 7015: 9 collision steps."""
    job = Sweep(preset="dense", seeds=(7015,), methods=("proposed_bare",),
                mission=get_mission("fig8")).jobs()[0]  # fmt: skip
    return run(job.world(), job.episode_options())


def test_rejudge_agrees_with_the_package_where_it_collides(colliding_episode):
    r = rejudge(colliding_episode)
    assert r["collisions_reported"] == r["collisions_sampled"] == 9
    assert r["los_ray"] == r["los_reported"] and r["ray_vs_exact_rows"] == 0


def test_rejudge_command_and_its_refusals(capsys):
    from mjlos.tools.cli import main

    argv = ["rejudge", "--preset", "dense", "--seeds", "7000", "--methods", "cbf,apf_nav",
            "--max-steps", "200"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "2 runs: 0 with a missed collision" in out and "cbf " in out
    assert main([*argv[:-2], "--kind", "sudden_occluder"]) == 2
    assert "only static worlds" in capsys.readouterr().err
    with pytest.raises(InputError, match="--tolerance"):
        from mjlos.tools.rejudge import parse

        parse(["--tolerance", "2"])


def test_rejudge_help_is_its_own(capsys):
    from mjlos.tools.rejudge import parse

    with pytest.raises(SystemExit) as e:
        parse(["--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and out.startswith("usage: mjlos rejudge") and "--tolerance" in out
