"""Scenario kinds (issue 9): each is what it says, seeded, and the controller's measured answer
to it (recovery time, LOS, collisions), with and without noise; MuJoCo places what moves."""

import json

import numpy as np
import pytest

from mjlos.core.geometry import signed_distance
from mjlos.core.missions import MISSIONS
from mjlos.core.scenarios import KINDS, NOISE_STD, NoisyPolicy, Scene, noise_buffer, scenario
from mjlos.core.world import World
from mjlos.experiments.metrics import derived_columns, los_clear
from mjlos.experiments.study import Job, RunOptions, run, run_job

FORWARD = MISSIONS["forward"]


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_is_seeded_and_round_trips(kind):
    a, noise = scenario(kind, "dense", 4, FORWARD)
    b, _ = scenario(kind, "dense", 4, FORWARD)
    assert a.to_json() == b.to_json()
    assert World.from_dict(a.to_dict()).to_json() == a.to_json()
    assert noise == (NOISE_STD if kind == "noisy" else 0.0)
    assert a.meta.get("kind", "plain") == kind


def test_nlos_start_blocks_the_link_and_it_comes_back():
    w, _ = scenario("nlos_start", "dense", 0, FORWARD)
    assert not los_clear(w.start_u[None], w.start_v[None], w.obstacles)[0]
    m = run(w, RunOptions(fidelity="rollout")).metrics
    assert m["reached"] and m["collisions"] == 0, m["failure"]
    assert 0 < m["los_recovery_s"] <= 3.0  # measured 1.5 s on seeds 0-49


def test_the_sudden_occluder_appears_between_the_vehicles_and_blocks_them():
    w, _ = scenario("sudden_occluder", "dense", 3, FORWARD)
    (motion,) = w.motions
    ep = run(w, RunOptions(fidelity="rollout"))
    real = ep.world
    assert not real.motions[0].between  # the place it took is written in the world
    k = round(motion.appear / ep.trajectory.dt)
    tower = real.obstacles_at(motion.appear)
    assert len(tower) == len(real.obstacles_at(0.0)) + 1
    t = ep.trajectory
    mid = 0.5 * (t.x_u[k, :2] + t.x_v[k, :2])
    np.testing.assert_allclose(real.obstacles.centers[motion.index, :2], mid, atol=1e-9)
    assert not los_clear(t.x_u[k : k + 1], t.x_v[k : k + 1], tower)[0]  # it blocks the link
    assert ep.metrics["collisions"] == 0 and ep.metrics["reached"], ep.metrics["failure"]
    assert ep.metrics["los_recovery_s"] is not None and ep.metrics["los_recovery_s"] < 5.0


def test_moving_obstacles_move_at_bounded_speed_and_are_never_entered():
    w, _ = scenario("moving_obstacles", "dense", 2, FORWARD)
    assert len(w.motions) == 6
    a, b = w.obstacles_at(0.0), w.obstacles_at(1.0)
    step = np.hypot(*(a.centers[:, :2] - b.centers[:, :2]).T)
    assert step.max() <= 0.8 + 1e-9 and (step > 0).sum() == 6
    ep = run(w, RunOptions(fidelity="rollout"))
    assert ep.metrics["collisions"] == 0 and ep.metrics["reached"], ep.metrics["failure"]
    cols = derived_columns(ep.trajectory, w)  # against the set present at each row
    assert np.all(cols["clearance_u"] > 0) and np.all(cols["clearance_v"] > 0)


def test_noise_grows_the_buffer_and_is_seeded():
    assert noise_buffer(0.1) == pytest.approx(0.3)
    calls = []

    class Echo:
        def reset(self):
            pass

        def step(self, x_u, x_v):
            calls.append((np.array(x_u), np.array(x_v)))
            return None

    for _ in range(2):
        p = NoisyPolicy(Echo(), 0.1, seed=7)
        p.step(np.zeros(3), np.ones(3))
    (u1, v1), (u2, _v2) = calls
    np.testing.assert_array_equal(u1, u2)
    assert v1[2] == 1.0 and np.linalg.norm(u1) > 0  # the rover stays on its plane (z as given)
    job = Job(
        "dense", 1, FORWARD, RunOptions(fidelity="rollout", config=FORWARD.config()), kind="noisy"
    )
    assert job.episode_options().noise == NOISE_STD
    row = run_job(job)
    assert row["collisions"] == 0 and row["reached"], row["failure"]


def test_the_scene_reports_changes_only():
    w, _ = scenario("sudden_occluder", "dense", 0, FORWARD)
    s = Scene(w)
    x_u, x_v = np.array([30.0, 30.0, 20.0]), np.array([22.0, 22.0, 0.0])
    assert s.update(0.0, x_u, x_v) and not s.update(0.1, x_u, x_v)
    assert s.update(20.0, x_u, x_v) and not s.update(20.1, x_u, x_v)
    assert signed_distance(x_u, s.obstacles).min() > 1.5 - 1e-9


def test_mujoco_places_what_moves_and_the_ray_sees_it():
    """The mocap bodies follow the scene, and after the occluder appears mj_ray agrees with
    the exact test on the set present then."""
    from mjlos.sim.physics import LOSPhysics

    w, _ = scenario("moving_obstacles", "sparse", 5, FORWARD)
    ph = LOSPhysics.from_world(w, "kinematic")
    ph.reset_to_start()
    s = Scene(w)
    s.update(7.3, w.start_u, w.start_v)
    ph.set_obstacles(s)
    for m in w.motions:
        gid = ph._obstacle_geoms[m.index]
        np.testing.assert_allclose(ph.data.geom_xpos[gid][:2], s.centers[m.index, :2], atol=1e-9)
    w2, _ = scenario("sudden_occluder", "dense", 0, FORWARD)
    ph2 = LOSPhysics.from_world(w2, "kinematic")
    ph2.reset_to_start()
    s2 = Scene(w2)
    x_u, x_v = np.array([30.0, 30.0, 20.0]), np.array([22.0, 22.0, 0.0])
    s2.update(20.0, x_u, x_v)
    ph2.set_obstacles(s2)
    exact = los_clear(x_u[None], x_v[None], s2.obstacles)[0]
    assert ph2.ray_clear(x_u, x_v) == exact and not exact


@pytest.mark.slow
@pytest.mark.parametrize(
    ("kind", "noise", "los_mean", "recovery_max"),
    [
        ("plain", 0.0, 0.99, None),
        ("nlos_start", 0.0, 0.97, 3.0),
        ("sudden_occluder", 0.0, 0.95, 12.0),
        ("moving_obstacles", 0.0, 0.99, None),
        ("elevated_occluders", 0.0, 0.99, None),
        ("noisy", 0.0, 0.99, None),
        # every kind with the noisy kind's 0.1 m of localisation noise on top
        ("nlos_start", 0.1, 0.97, 3.0),
        ("sudden_occluder", 0.1, 0.94, 13.0),
        ("moving_obstacles", 0.1, 0.99, None),
        ("elevated_occluders", 0.1, 0.99, None),
    ],
)
def test_scenario_kinds_closed_loop(kind, noise, los_mean, recovery_max):
    """Dense seeds 0-19, forward mission, rollouts: every goal, no collision, LOS and recovery
    as measured (seeds 0-49 in docs/robustness.md). The sudden occluder is the hard one: where it
    closes a wall with two big cylinders the UAV flies round the whole wall (up to 10.9 s
    without LOS; 12.0 s with noise)."""
    opts = RunOptions(fidelity="rollout", config=FORWARD.config(), noise=noise)
    rows = [run_job(Job("dense", s, FORWARD, opts, kind=kind)) for s in range(20)]
    bad = [r for r in rows if r.get("failure") or r.get("error")]
    failures = [f"seed {r['seed']}: {r.get('failure') or r.get('error')}" for r in bad]
    assert all(r["reached"] for r in rows), failures
    assert sum(r["collisions"] for r in rows) == 0, failures
    assert np.mean([r["los_fraction_exact"] for r in rows]) >= los_mean
    if recovery_max is not None:
        rec = [r["los_recovery_s"] for r in rows]
        assert all(x is not None and x <= recovery_max for x in rec), rec


def test_soak_grid_runs_every_preset_and_kind_on_the_seeds(tmp_path, capsys):
    """``mjlos soak --seeds``: one row per (preset, kind, seed), each the same episode a
    :class:`Job` gives, and a table line per (preset, kind); a bad kind is refused in one line."""
    from mjlos.tools.cli import main

    argv = ["soak", "--seeds", "0-1", "--presets", "sparse", "--kinds", "plain,nlos_start",
            "--jobs", "1", "--noise", "0.1", "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "crashes: 0" in out and "noise 0.1 m" in out
    assert "| sparse | nlos_start | 2 | 0 | 0 |" in out and "| sparse | plain | 2 | 0 | 0 |" in out
    rows = [json.loads(line) for line in (tmp_path / "soak.jsonl").read_text().splitlines()]
    assert sorted((r["kind"], r["seed"]) for r in rows) == [
        ("nlos_start", 0), ("nlos_start", 1), ("plain", 0), ("plain", 1)]  # fmt: skip
    row = next(r for r in rows if (r["kind"], r["seed"]) == ("nlos_start", 1))
    opts = RunOptions(fidelity="rollout", config=FORWARD.config(), noise=0.1)
    again = run_job(Job("sparse", 1, FORWARD, opts, kind="nlos_start"))
    assert again["los_fraction_exact"] == row["los_fraction_exact"]
    assert again["steps"] == row["steps"]
    assert main(["soak", "--seeds", "0", "--kinds", "plain,bogus"]) == 2
    assert "--kinds" in capsys.readouterr().err


def test_a_study_of_a_world_that_changes_resumes(tmp_path):
    """A row's keys are those of the scenario as given, not of the world the occluder's
    appearance realised, so a rerun of a ``sudden_occluder`` study reuses the finished row."""
    from mjlos.experiments.study import run_study

    opts = RunOptions(fidelity="rollout", config=FORWARD.config(), max_steps=300)

    def world_for(s):
        return scenario("sudden_occluder", "dense", s, FORWARD)[0]

    first = run_study([0], world_for, opts, out=tmp_path)
    reused = []
    again = run_study([0], world_for, opts, out=tmp_path, on_row=lambda r, u: reused.append(u))
    assert reused == [True]
    assert again[0]["run_key"] == first[0]["run_key"]
    assert first[0]["world_key"] == run(world_for(0), opts).metrics["world_key"]


def test_the_task_observation_follows_the_obstacles_that_appear():
    """Once the sudden occluder stands between the vehicles, the task's observed Φ̄ and nearest
    obstacles are those of the current set (an assessor of it says so), not of the world at
    t = 0; a reset goes back to the world's."""
    from mjlos.core.los import Assessor
    from mjlos.tasks import make_environment
    from mjlos.tasks.plants import TaskPlant

    w, _ = scenario("sudden_occluder", "dense", 0, FORWARD)
    cfg = FORWARD.config()
    plant = TaskPlant(make_environment(w, "kinematic", cfg, max_steps=50))
    x_u, x_v = plant.reset()
    scene = Scene(w)
    appear = max(m.appear for m in w.motions)
    assert scene.update(appear, x_u, x_v)
    plant.set_obstacles(scene)
    x_u, x_v = plant.apply(np.zeros(3), np.zeros(3))
    obs = plant._ts.observation
    now = Assessor(scene.obstacles, cfg)(x_u, x_v)
    before = Assessor(w.obstacles, cfg)(x_u, x_v)
    assert obs["los_phi_bar"][0] == pytest.approx(now.phi_bar, rel=1e-12)
    assert abs(now.phi_bar - before.phi_bar) > 0.05  # the occluder matters here
    assert obs["los_ray_clear"][0] == 0.0  # the ray sees it too
    plant.reset()
    again = plant._ts.observation
    start = Assessor(w.obstacles, cfg)(again["uav_position"], again["rover_position"])
    assert again["los_phi_bar"][0] == pytest.approx(start.phi_bar, rel=1e-12)


def test_a_link_that_never_comes_back_is_a_finite_lower_bound_not_an_error():
    """Issue 21: a baseline whose link the sudden occluder cuts for good was recorded as a failed
    run ("non-finite metrics"), its recovery time being inf. Now the time runs to the episode's
    end and ``los_recovered`` says it did not come back; a run recovered is ``True``, one with no
    blocking event ``None``."""
    from mjlos.experiments.metrics import los_recovery

    w, _ = scenario("nlos_start", "dense", 0, FORWARD)
    t = np.arange(6) * 0.1
    assert los_recovery(t, np.zeros(6, dtype=bool), w) == (0.5, False)
    assert los_recovery(t, np.array([0, 0, 1, 1, 0, 1], dtype=bool), w) == (0.2, True)
    assert los_recovery(t, np.ones(6, dtype=bool), w) == (None, None)
    row = run_job(Job("dense", 0, FORWARD, RunOptions(method="apf", fidelity="rollout",
                                                      max_steps=60), kind="nlos_start"))  # fmt: skip
    assert "error" not in row and row["los_recovered"] is False
    assert row["los_recovery_s"] == pytest.approx(row["steps"] * 0.1, abs=0.11)
