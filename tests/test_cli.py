"""The command line, in process through ``main([...])``, with tiny settings."""

import json
import os

import numpy as np
import pytest

from mjlos.core.world import sample_world
from mjlos.io import atomic_write_text
from mjlos.tools.cli import main


def test_help_lists_commands(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    for name in ("run", "rollout", "eigen", "bench", "raycheck"):
        assert name in out


def test_unknown_command(capsys):
    assert main(["fly"]) == 2
    assert "unknown command" in capsys.readouterr().err


def test_eigen_json_matches_table2(capsys):
    assert main(["eigen", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["max_abs_diff"] <= 0.005
    assert r["rows"][1]["table2"]["lambda_u1"] == 1.56


def test_run_writes_every_output(tmp_path, capsys):
    out = tmp_path / "r"
    assert (
        main(["run", "--preset", "sparse", "--seed", "1", "--max-steps", "30", "--out", str(out)])
        == 0
    )
    assert "did NOT reach" in capsys.readouterr().out  # 30 steps is too short, and it says so
    m = json.loads((out / "metrics.json").read_text())
    for k in ("steps", "reached", "collisions", "los_fraction_ray", "los_fraction_analytic", "path_length_m",
              "smoothness_deg_uav", "smoothness_deg_ugv", "exec_time_s", "step_time_ms_mean", "step_time_ms_p95",
              "cost_per_meter_ms_per_m", "min_clearance_m_uav", "min_clearance_m_ugv", "seed", "preset",
              "method", "fidelity"):  # fmt: skip
        assert k in m, k
    assert (m["steps"], m["seed"], m["preset"], m["fidelity"]) == (30, 1, "sparse", "kinematic")
    z = np.load(out / "trajectory.npz")
    for k, shape in (("t", (31,)), ("x_u", (31, 3)), ("x_v", (31, 3)), ("v_u", (31, 3)), ("v_v", (31, 3)),
                     ("phi_bar", (31,)), ("eig_u", (31, 3)), ("eig_v", (31, 3)), ("los_ray", (31,)),
                     ("los_exact", (31,)), ("qpos", (31, 6)), ("basis_u", (31, 3, 3)), ("lead", (31,))):  # fmt: skip
        assert z[k].shape == shape, k
    assert z["los_ray"].dtype == bool
    xml = (out / "world.xml").read_text()
    assert "obstacle_000" in xml
    # the scenario file replays the same episode
    assert (
        main(
            [
                "run",
                "--scenario",
                str(out / "scenario.json"),
                "--max-steps",
                "30",
                "--out",
                str(tmp_path / "b"),
            ]
        )
        == 0
    )
    z2 = np.load(tmp_path / "b" / "trajectory.npz")
    assert np.array_equal(z["x_u"], z2["x_u"]) and np.array_equal(z["x_v"], z2["x_v"])
    assert (tmp_path / "b" / "world.xml").read_text() == xml


def test_run_same_seed_same_trajectory_and_xml(tmp_path):
    for name in ("a", "b"):
        assert main(["run", "--seed", "4", "--max-steps", "40", "--out", str(tmp_path / name)]) == 0
    za, zb = np.load(tmp_path / "a" / "trajectory.npz"), np.load(tmp_path / "b" / "trajectory.npz")
    for k in za.files:
        if k != "compute_time":
            assert np.array_equal(za[k], zb[k]), k
    assert (tmp_path / "a" / "world.xml").read_bytes() == (
        tmp_path / "b" / "world.xml"
    ).read_bytes()


@pytest.mark.parametrize(
    "edit,message",
    [
        (lambda d: d.pop("goal_u"), "missing field 'goal_u'"),
        (lambda d: d["obstacles"][0].update(height="tall"), "obstacles[0].height must be a number"),
        (lambda d: d.update(start_u=[1.0, float("nan"), 20.0]), "start_u: must be finite"),
        (lambda d: d.update(start_v=[*d["obstacles"][0]["center"][:2], 0.0]), "start_v"),
        (lambda d: d.update(start_u=[-500.0, 0.0, 20.0]), "outside the workspace"),
    ],
)
def test_run_bad_scenario_is_one_line_error(tmp_path, capsys, edit, message):
    d = sample_world("sparse", 0).to_dict()
    edit(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    assert main(["run", "--scenario", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_run_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["run", "--max-steps", "5", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "--out: cannot write" in err and "Traceback" not in err


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    p = tmp_path / "metrics.json"
    atomic_write_text(p, '{"ok": 1}')

    class Boom(str):
        def encode(self, *a):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(p, Boom("x"))
    assert json.loads(p.read_text()) == {"ok": 1}
    assert [f for f in os.listdir(tmp_path) if f != "metrics.json"] == []


def test_study_resumes_and_keeps_finished_seeds(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["rollout", "--seeds", "0-1", "--max-steps", "20", "--out", str(out)]) == 0
    lines = (out / "results.jsonl").read_text().splitlines()
    assert [json.loads(x)["seed"] for x in lines] == [0, 1]
    with (out / "results.jsonl").open("a") as fh:
        fh.write('{"seed": 2, "trunc')  # an interrupted write
    capsys.readouterr()
    assert main(["rollout", "--seeds", "0-2", "--max-steps", "20", "--out", str(out)]) == 0
    assert "2 of 3 rows kept" in capsys.readouterr().out
    seeds = []
    for x in (out / "results.jsonl").read_text().splitlines():
        try:
            seeds.append(json.loads(x)["seed"])
        except json.JSONDecodeError:
            pass
    assert seeds == [0, 1, 2]


def test_rollout_default_prints_metrics(capsys):
    assert main(["rollout", "--max-steps", "50"]) == 0
    out = capsys.readouterr().out
    assert "proposed on dense seed 0" in out and "los_fraction_exact" in out


def test_view_without_a_display_is_one_line_error(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no display" in err and "xvfb-run" in err
    assert len(err.splitlines()) == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["figure", "topview", "{missing}", "--out", "{tmp}/x.png"],
        ["video", "{missing}", "--out", "{tmp}/x.mp4"],
        ["replay", "{missing}", "--save", "{tmp}/x.rrd"],
    ],
)
def test_a_missing_run_directory_is_one_line(argv, tmp_path, capsys):
    """The viz commands read run directories: a missing one is bad input (exit 2, one line
    naming it), not a traceback."""
    missing = tmp_path / "no_such_run"
    args = [a.format(missing=missing, tmp=tmp_path) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(missing) in err[0]
