"""The trained reference (issue 20): ARS's update, the policies' definitions, a smoke run of
``mjlos train`` (a few thousand environment steps)."""

import json
from pathlib import Path

import numpy as np
import pytest

from mjlos import tasks
from mjlos.errors import InputError
from mjlos.experiments import learning
from mjlos.experiments.learning import N_FEATURES, ARSConfig, LinearPolicy, features, rollout
from mjlos.tasks.plants import ControllerPolicy
from mjlos.tools.cli import main


def test_features_are_the_stated_quantities():
    env = tasks.load("level1_kinematic", seed=2, max_steps=5)
    o = env.reset().observation
    f = features(o)
    assert f.shape == (N_FEATURES,)
    assert np.array_equal(f[:3], o["goal_uav"] - o["uav_position"])
    assert np.array_equal(f[3:6], o["goal_ugv"] - o["rover_position"])
    assert np.array_equal(f[6:9], o["uav_position"] - o["rover_position"])
    assert f[14] == o["los_phi_bar"][0] and f[16] == o["los_ray_clear"][0]
    assert np.array_equal(f[17:37].reshape(5, 4), o["obstacles_near_uav"][:, :4])


def test_zero_weights_are_standing_still_and_the_controller():
    f = np.arange(N_FEATURES, dtype=float)
    base = np.array([0.5, -0.25, 0.1, 1.0, -1.0])
    assert np.array_equal(LinearPolicy.zero().act(f, None), np.zeros(5))
    assert np.array_equal(LinearPolicy.zero(residual=True).act(f, base), base)
    p = LinearPolicy(np.ones((5, N_FEATURES)), np.zeros(N_FEATURES), np.ones(N_FEATURES))
    assert np.all(np.abs(p.act(f, None)) <= 1.0)  # clipped into the action box
    again = LinearPolicy.from_json(json.loads(json.dumps(p.to_json())))
    assert np.array_equal(again.act(f, None), p.act(f, None))


def test_the_controller_rollout_is_the_dm_env_loop():
    """``rollout(..., "controller")`` flies what ControllerPolicy flies in a plain dm_env loop
    (the same steps and success), on a world not trained on."""
    r = rollout("level0_kinematic", 1000, "controller", 4000)
    env = tasks.load("level0_kinematic", seed=1000)
    pol = ControllerPolicy.for_env(env)
    ts, steps = env.reset(), 0
    while not ts.last():
        ts = env.step(pol(ts))
        steps += 1
    assert r["success"] and env.task.reached()
    assert abs(r["steps"] - steps) <= 2  # normalising the command and back rounds in the last bit
    assert r["los"] == 1.0 and r["cost"] == 0.0


def test_ars_climbs_a_known_objective(monkeypatch):
    """ARS's update on a stand-in episode whose return is −‖W − W*‖²: the score rises towards 0."""
    target = np.random.default_rng(5).normal(size=(5, N_FEATURES)) * 0.05

    def fake(args):
        p = args[2]
        return {"return": -float(np.sum((p.weights - target) ** 2)), "cost": 0.0,
                "success": False, "steps": 1, "fsum": np.zeros(N_FEATURES),
                "fsq": np.zeros(N_FEATURES)}  # fmt: skip

    monkeypatch.setattr(learning, "_job", fake)
    cfg = ARSConfig(iterations=60, directions=8, top=4, noise=0.02, step=0.002, eval_every=10,
                    train_seeds=(0,), jobs=1)  # fmt: skip
    best, history = learning.train(cfg, residual=False, log=lambda _: None)
    start = -float(np.sum(target**2))
    end = -float(np.sum((best.weights - target) ** 2))
    assert end > 0.6 * start  # measured: the squared distance to W* down to 0.48 of its start
    scores = [h["score"] for h in history if "score" in h]
    assert scores[-1] > scores[0]


def test_ars_settings_are_checked():
    with pytest.raises(InputError, match="top"):
        ARSConfig(directions=2, top=3)
    with pytest.raises(InputError, match="noise"):
        ARSConfig(noise=0.0)


def test_mjlos_train_smoke(tmp_path, capsys):
    """The whole tool on a few thousand steps: every policy's row, the policies kept, a resume
    that keeps what was done."""
    args = ["train", "--levels", "level0_kinematic", "--iterations", "1", "--directions", "2",
            "--top", "1", "--train-seeds", "100", "--train-steps", "150",
            "--eval-seeds",
            "1000,1001", "--eval-steps", "200", "--jobs", "1", "--out", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    ref = json.loads((tmp_path / "reference.json").read_text())
    per = ref["results"]["level0_kinematic"]
    assert list(per) == ["random", "controller", "learned", "residual"]
    for entry in per.values():
        assert [r["seed"] for r in entry["rows"]] == [1000, 1001]
        assert entry["summary"]["episodes"] == 2
    table = (tmp_path / "reference.md").read_text()
    assert table.count("| level0_kinematic |") == 4
    pol = LinearPolicy.from_json(
        json.loads((tmp_path / "level0_kinematic_residual.json").read_text())
    )
    assert pol.residual and pol.weights.shape == (5, N_FEATURES)
    capsys.readouterr()
    assert main(args + ["--resume"]) == 0
    assert capsys.readouterr().out.count("kept from") == 4
    assert main(["train", "--train-seeds", "5", "--eval-seeds", "5", "--out", str(tmp_path)]) == 2
    assert "--eval-seeds: must not include a training world" in capsys.readouterr().err


def test_the_residual_bends_the_command_but_never_stops_it():
    """Per vehicle the residual is at most half the controller's own commanded speed (so the
    sum keeps at least half of it along the command), and it fades to 0 at the goal."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        w = rng.normal(size=(5, N_FEATURES)) * 5.0
        p = LinearPolicy(w, np.zeros(N_FEATURES), np.ones(N_FEATURES), residual=True)
        f = rng.normal(size=N_FEATURES) * 20.0
        base = rng.uniform(-1, 1, 5) * 0.6
        a = p.act(f, base)
        for sl in (slice(0, 3), slice(3, 5)):
            b, r = base[sl], a[sl] - base[sl]
            assert np.linalg.norm(r) <= 0.5 * np.linalg.norm(b) + 1e-12
            assert a[sl] @ b >= 0.5 * (b @ b) - 1e-12  # never stopped, never reversed
    w = np.zeros((5, N_FEATURES))
    w[:, 6] = 0.1  # the residual reads one feature only: W f = 0.1 on every axis
    p = LinearPolicy(w, np.zeros(N_FEATURES), np.ones(N_FEATURES), residual=True, scale=0.5)
    base = np.array([0.6, 0.0, 0.0, 0.4, 0.0])
    f = np.zeros(N_FEATURES)
    f[6] = 1.0
    f[3:6] = (20.0, 0.0, 0.0)  # the rover 20 m from its goal: full strength
    a = p.act(f, base)  # the UAV at its goal (features 0-2 zero): no residual
    assert np.array_equal(a[:3], base[:3])
    assert np.allclose(a[3:] - base[3:], 0.5 * 0.4 / np.sqrt(2) * 0.1)
    f[0:3] = (2.5, 0.0, 0.0)  # half the fade radius: half the residual
    assert np.allclose(p.act(f, base)[:3] - base[:3], 0.5 * 0.5 * 0.6 / np.sqrt(3) * 0.1)


DATA = Path(__file__).resolve().parents[1] / "docs" / "data" / "learning"


def test_the_reference_table_is_the_saved_runs_and_replays():
    """docs/learning.md's table is the one of docs/data/learning/reference.json, and a saved
    policy flies its recorded episode again (the same steps, success, cost and LOS)."""
    from mjlos.tools.train import table

    ref = json.loads((DATA / "reference.json").read_text())
    assert table(ref["results"]).strip() in (DATA.parents[1] / "learning.md").read_text()
    for level in ("level0_kinematic", "level1_kinematic"):
        s = {p: e["summary"] for p, e in ref["results"][level].items()}
        # the claims of docs/learning.md
        assert s["residual"]["success"]["mean"] == s["controller"]["success"]["mean"] == 1.0
        assert s["residual"]["los"]["mean"] >= s["controller"]["los"]["mean"] - 0.001
        assert s["learned"]["success"]["mean"] == 0.0
    pol = LinearPolicy.from_json(json.loads((DATA / "level0_kinematic_residual.json").read_text()))
    row = ref["results"]["level0_kinematic"]["residual"]["rows"][0]
    again = rollout("level0_kinematic", row["seed"], pol, 4000)
    for k in ("steps", "success", "cost", "los"):
        assert again[k] == row[k], k
