"""Issue 9's findings on runs, studies and entry points, one test each (they failed before the fix).

Command lines run in process through ``main([...])`` with tiny settings, or in a subprocess where
the finding is about the process (a closed pipe, Ctrl-C, ``MUJOCO_GL`` read at import).
"""

import errno
import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import mjlos.io
from mjlos import Controller, ControllerConfig, InputError, World, WorldConfig, sample_world
from mjlos.core.geometry import Cylinders
from mjlos.core.world import MAX_SCENARIO_BYTES
from mjlos.experiments.study import RunOptions, parse_seeds, run, save
from mjlos.tools import cli
from mjlos.tools.cli import main
from tests.helpers import default_sigint, one_line_error

MJLOS = [sys.executable, "-m", "mjlos.tools.cli"]


def strict_json(path: Path):
    def refuse(token):
        raise AssertionError(f"{path} holds {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """A run that should have been refused writes its default folder here, not in the repo."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def scenario(tmp_path) -> Path:
    p = tmp_path / "a" / "scenario.json"
    p.parent.mkdir()
    sample_world("sparse", 0).save(p)
    return p


# --- runs and studies ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "change,named",
    [
        (["--max-steps", "6"], "max_steps 5 there, 6 now"),
        (["--max-steps", "5", "--stop-on-collision"], "stop_on_collision False there, True now"),
        (["--max-steps", "5", "--method", "paper"], "method 'proposed' there, 'paper' now"),
        (["--max-steps", "5", "--mission", "lead15"], "config.lead 10.0 there, 15.0 now"),
    ],
)
def test_resume_with_other_options_is_refused_naming_them(tmp_path, capsys, change, named):
    out = str(tmp_path / "study")
    assert main(["rollout", "--seeds", "0-1", "--max-steps", "5", "--out", out]) == 0
    before = (tmp_path / "study" / "results.jsonl").read_bytes()
    capsys.readouterr()
    assert main(["rollout", "--seeds", "0-2", *change, "--out", out]) == 2
    one_line_error(capsys, named, "use another --out folder")
    assert (tmp_path / "study" / "results.jsonl").read_bytes() == before


def test_resume_of_a_study_without_its_record_still_checks_every_row(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["rollout", "--seeds", "0", "--max-steps", "5", "--out", str(out)]) == 0
    (out / "study.json").unlink()  # a study folder from before the record existed
    capsys.readouterr()
    assert main(["rollout", "--seeds", "0", "--max-steps", "4", "--out", str(out)]) == 2
    one_line_error(capsys, "seed 0 was run in other options")


def old_limit_steps(n: int, dt: float, timestep: float) -> int:
    """How many steps dm_control took with ``time_limit = n * dt`` (the old code)."""
    n_sub = round(dt / timestep)
    limit = (n * dt) / (timestep * n_sub)
    return int(np.ceil(limit))


@pytest.mark.parametrize("fidelity,timestep", [("kinematic", 0.02), ("dynamic", 0.01)])
def test_max_steps_is_exact_in_mujoco_and_gymnasium(fidelity, timestep):
    import mjlos.tasks.gym
    from mjlos import tasks

    broken = [n for n in range(1, 60) if old_limit_steps(n, 0.1, timestep) != n]
    assert 3 in broken  # the finding: --max-steps 3 took 4 steps
    for n in (3, broken[-1]):
        env = tasks.load(f"recon_sparse_{fidelity}", seed=0, max_steps=n)
        ts, k = env.reset(), 0
        while not ts.last():
            ts, k = env.step(np.zeros(5)), k + 1
        assert k == n
        genv = mjlos.tasks.gym.make(f"recon_sparse_{fidelity}", seed=0, max_steps=n)
        genv.reset(seed=0)
        k, done = 0, False
        while not done:
            _, _, terminated, truncated, _ = genv.step(np.zeros(5))
            k, done = k + 1, terminated or truncated
        assert (k, truncated) == (n, True)
    m = run(sample_world("sparse", 0), RunOptions(fidelity=fidelity, max_steps=3)).metrics
    assert m["steps"] == 3


def test_default_folders_never_collide_and_are_reused_by_the_same_run(capsys):
    a, b = Path("a/scenario.json"), Path("b/scenario.json")
    for p, seed in ((a, 0), (b, 1)):
        p.parent.mkdir()
        sample_world("sparse", seed).save(p)
    for p in (a, b, a):
        assert main(["rollout", "--scenario", str(p), "--max-steps", "2"]) == 0
    out = capsys.readouterr().out
    assert "wrote runs/scenario_proposed_rollout/" in out
    assert "wrote runs/scenario_proposed_rollout-2/" in out
    assert sorted(os.listdir("runs")) == [
        "scenario_proposed_rollout",
        "scenario_proposed_rollout-2",
    ]
    for folder, src in (
        ("runs/scenario_proposed_rollout", a),
        ("runs/scenario_proposed_rollout-2", b),
    ):
        assert Path(folder, "scenario.json").read_text() == src.read_text()


def test_out_never_writes_over_the_input_scenario(scenario, capsys):
    before = scenario.read_bytes()
    assert main(["rollout", "--scenario", str(scenario), "--out", str(scenario.parent)]) == 2
    one_line_error(capsys, "--out", "over the input scenario")
    assert scenario.read_bytes() == before and os.listdir(scenario.parent) == ["scenario.json"]
    # a default folder holding the input is passed over too
    assert main(["rollout", "--max-steps", "2"]) == 0
    src = Path("runs/dense_s0_proposed_rollout/scenario.json")
    stamp = src.stat().st_mtime_ns
    capsys.readouterr()
    assert main(["rollout", "--scenario", str(src), "--max-steps", "2"]) == 0
    assert "wrote runs/scenario_proposed_rollout/" in capsys.readouterr().out
    assert src.stat().st_mtime_ns == stamp


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--scenario", ""], "--scenario: expected a scenario file"),
        (["--out", ""], "--out: expected a folder"),
        (["--out", " "], "--out: expected a folder"),
    ],
)
def test_empty_scenario_or_out_is_refused(argv, needle, capsys):
    assert main(["rollout", "--max-steps", "2", *argv]) == 2
    one_line_error(capsys, needle)


@pytest.mark.parametrize(
    "line",
    [b"42", b"null", b"[1, 2]", b'{"seed": 5}', b'{"seed": 0, "run_key": "x"}', b"\xff\xfe{"],
)
def test_a_damaged_results_file_is_skipped_line_by_line(tmp_path, capsys, caplog, line):
    out = tmp_path / "study"
    assert main(["rollout", "--seeds", "0-1", "--max-steps", "3", "--out", str(out)]) == 0
    path = out / "results.jsonl"
    rows = path.read_bytes().splitlines()
    path.write_bytes(line + b"\n" + rows[1] + b"\n")  # seed 0's row damaged, seed 1's intact
    capsys.readouterr()
    assert main(["rollout", "--seeds", "0-1", "--max-steps", "3", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "1 of 2 rows kept" in captured.out and "Traceback" not in captured.err
    assert "line 1: not a" in caplog.text and "its seed runs again" in caplog.text


def test_a_row_missing_a_metric_is_run_again(tmp_path, caplog):
    out = tmp_path / "study"
    assert main(["rollout", "--seeds", "0", "--max-steps", "3", "--out", str(out)]) == 0
    path = out / "results.jsonl"
    row = json.loads(path.read_text())
    del row["reached"]
    path.write_text(json.dumps(row) + "\n")
    assert main(["rollout", "--seeds", "0", "--max-steps", "3", "--out", str(out)]) == 0
    assert "field 'reached'" in caplog.text


def test_results_file_that_is_a_folder(tmp_path, capsys):
    (tmp_path / "s" / "results.jsonl").mkdir(parents=True)
    assert main(["rollout", "--seeds", "0", "--max-steps", "2", "--out", str(tmp_path / "s")]) == 2
    one_line_error(capsys, "found a directory")


# --- tracebacks instead of one-line errors ---------------------------------------------------
def test_broken_pipe_is_quiet(tmp_path):
    p = subprocess.Popen(
        [*MJLOS, "rollout", "--seeds", "0-40", "--max-steps", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=tmp_path,
    )
    p.stdout.readline()  # `| head -1`
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141
    assert err == ""


def test_ctrl_c_during_a_study_is_one_line_and_keeps_finished_rows(tmp_path):
    p = subprocess.Popen(
        [*MJLOS, "rollout", "--seeds", "0-40", "--max-steps", "300", "--out", "s"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=tmp_path,
        text=True,
        preexec_fn=default_sigint,
    )
    lines = [p.stdout.readline() for _ in range(3)]  # the title, the header, the first row
    assert lines[2].split()[0] == "0", lines
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130
    assert err.strip() == "mjlos rollout: interrupted"
    rows = [json.loads(x) for x in (tmp_path / "s" / "results.jsonl").read_text().splitlines()]
    assert rows and rows[0]["seed"] == 0


def test_ctrl_c_while_a_tool_loads_is_one_line(monkeypatch, capsys):
    def interrupted(name):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli.importlib, "import_module", interrupted)
    assert main(["run"]) == 130
    one_line_error(capsys, "mjlos run: interrupted")


def test_the_command_line_entry_imports_nothing_heavy():
    """Ctrl-C can only be caught once main runs: everything slow loads inside it."""
    heavy = ("numba", "numpy", "mujoco", "dm_control")
    code = f"import sys, mjlos.tools.cli; print(sorted(m for m in sys.modules if m.split('.')[0] in {heavy}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_huge_seed_range_is_lazy(monkeypatch, capsys):
    seeds = parse_seeds("0-100000000")
    assert len(seeds) == 100_000_001 and seeds[-1] == 100_000_000 and 12345 in seeds
    calls = []

    def fake_run(world, options):
        calls.append(world.seed)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return run(world, options)

    # imports and the first compile (or cache load) are not the seed range's: done before
    # tracing, so the test measures the same alone as after other tests
    assert main(["rollout", "--seeds", "0", "--max-steps", "1"]) == 0
    monkeypatch.setattr("mjlos.experiments.study.run", fake_run)
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        assert main(["rollout", "--seeds", "0-100000000", "--max-steps", "1"]) == 130
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert calls == [0, 1]
    assert peak < 50e6  # the old list of 10^8 seeds took 4 GB
    assert time.perf_counter() - t0 < 60


def test_deeply_nested_json_and_dev_zero_are_one_line_errors(tmp_path, capsys):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    assert main(["rollout", "--scenario", str(deep)]) == 2
    one_line_error(capsys, "nested too deeply")
    big = tmp_path / "big.json"
    big.write_bytes(b" " * (MAX_SCENARIO_BYTES + 1))
    assert main(["rollout", "--scenario", str(big)]) == 2
    one_line_error(capsys, "at most 16 MiB")
    if os.path.exists("/dev/zero"):
        assert main(["rollout", "--scenario", "/dev/zero"]) == 2
        one_line_error(capsys, "at most 16 MiB")
    bad = tmp_path / "latin1.json"
    bad.write_bytes(b'{"start_u": "\xe9"}')
    assert main(["rollout", "--scenario", str(bad)]) == 2
    one_line_error(capsys, "not UTF-8")


def _in_subprocess(env_gl: str, code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": env_gl}
    env.pop("PYOPENGL_PLATFORM", None)
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize("backend", ["bogus", "osmesa", "EGL"])
def test_mujoco_gl_troubles_only_where_rendering_is_needed(tmp_path, backend):
    code = (
        "import sys\n"
        "from mjlos.tools.cli import main\n"
        f"rc = main(['run', '--max-steps', '2', '--out', {str(tmp_path / 'r')!r}])\n"
        "print('run', rc)\n"
        f"rc = main(['video', {str(tmp_path / 'r')!r}, '--out', {str(tmp_path / 'v.mp4')!r}, '--quiet'])\n"
        "print('video', rc)\n"
    )
    r = _in_subprocess(backend, code)
    assert "run 0" in r.stdout, r.stderr
    assert "Traceback" not in r.stderr
    if backend == "bogus":
        assert "video 2" in r.stdout
        errors = [ln for ln in r.stderr.splitlines() if "error" in ln]
        assert errors == [
            "mjlos video: error: MUJOCO_GL: expected one of egl, osmesa, glfw to render, got 'bogus'"
        ]
    elif backend == "EGL":  # any case; Mesa's EGL renders on CPUs (CI's machine too)
        assert "video 0" in r.stdout, r.stderr
        assert (tmp_path / "v.mp4").stat().st_size > 0
    else:  # osmesa: renders where libOSMesa is installed, else says so in one line
        errors = [ln for ln in r.stderr.splitlines() if "error" in ln]
        assert "video 0" in r.stdout or (
            "video 2" in r.stdout and len(errors) == 1 and "osmesa" in errors[0].lower()
        ), r.stderr


class _FullDisk:
    """``mjlos.io``'s view of ``os`` on a full disk: every file written fails with ENOSPC."""

    def __getattr__(self, name):
        return getattr(os, name)

    @staticmethod
    def fdopen(fd, mode="r", *a, **k):
        fh = os.fdopen(fd, mode, *a, **k)

        class Full:
            def __enter__(self):
                return self

            def __exit__(self, *exc):
                fh.close()

            def write(self, data):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            def __getattr__(self, name):
                return getattr(fh, name)

        return Full()


def test_a_full_disk_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(mjlos.io, "os", _FullDisk())
    out = tmp_path / "r"
    assert main(["rollout", "--max-steps", "2", "--out", str(out)]) == 2
    one_line_error(capsys, "scenario.json: cannot write (No space left on device)")
    assert os.listdir(out) == []  # no temporary file left behind


def test_an_environment_oserror_anywhere_is_one_line(monkeypatch, capsys):
    def full(argv):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "results.jsonl")

    monkeypatch.setattr("mjlos.tools.eigen.main", full)
    assert main(["eigen"]) == 2
    one_line_error(capsys, "results.jsonl: No space left on device")


# --- silently accepted nonsense --------------------------------------------------------------
@pytest.mark.parametrize(
    "edit,needle",
    [
        (lambda d: d.update(start_u=["3", "3", "20"]), "start_u: expected a number, got '3'"),
        (lambda d: d.update(start_u=[True, True, True]), "start_u: expected a number, got True"),
        (lambda d: d.update(goal_v="100"), "goal_v: expected 3 numbers"),
        (lambda d: d["bounds"].__setitem__(1, "120"), "bounds: expected a number, got '120'"),
        (lambda d: d["obstacles"][0].update(radius=True), "obstacles[0].radius must be a number"),
        (lambda d: d["obstacles"][0].update(center=[1, True, 0]), "obstacles[0].center"),
        (lambda d: d["obstacles"][0].update(radius=10**400), "obstacles[0].radius: must be finite"),
        (
            lambda d: d["obstacles"][0].update(height=1e300),
            "obstacles[0].height: expected a number in",
        ),
        (lambda d: d.update(preset=["dense"]), "field 'preset' must be a string"),
        (lambda d: d.update(meta="x"), "field 'meta' must be an object"),
        (lambda d: d.update(seed=-1), "field 'seed' must be an integer"),
    ],
)
def test_scenario_values_of_the_wrong_type_are_refused(tmp_path, capsys, edit, needle):
    d = sample_world("sparse", 0).to_dict()
    edit(d)
    path = tmp_path / "s.json"
    path.write_text(json.dumps(d))
    assert main(["rollout", "--scenario", str(path), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, needle)


@pytest.mark.parametrize(
    "text,needle",
    [
        ("1,1,1", "seed 1 is listed twice"),
        ("0-5,3", "seed 3 is listed twice"),
        ("5-2,7", "the range '5-2' runs backwards"),
        ("-3", "non-negative integers"),
        ("1,,2", "part ''"),
        ("0-1-2", "part '0-1-2'"),
        (str(2**64), "seeds must lie in [0, "),
    ],
)
def test_seed_lists_with_duplicates_or_reversed_ranges_are_refused(text, needle, capsys):
    assert main(["rollout", "--seeds", text, "--max-steps", "1"]) == 2
    one_line_error(capsys, "--seeds", needle)


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--seeds", "0-3"], "--seeds: cannot be combined with --scenario"),
        (["--seed", "3"], "--seed: cannot be combined with --scenario"),
        (["--preset", "sparse"], "--preset: cannot be combined with --scenario"),
    ],
)
def test_options_a_scenario_would_ignore_are_refused(scenario, argv, needle, capsys):
    assert main(["rollout", "--scenario", str(scenario), *argv]) == 2
    one_line_error(capsys, needle)


def test_seed_and_seeds_together_are_refused(capsys):
    assert main(["rollout", "--seed", "1", "--seeds", "0-3"]) == 2
    one_line_error(capsys, "--seed: cannot be combined with --seeds")
    assert main(["rollout", "--seed", "-1"]) == 2
    one_line_error(capsys, "--seed: expected an integer in [0, 9223372036854775807], got -1")


@pytest.mark.parametrize(
    "make,needle",
    [
        (lambda: ControllerConfig(dt=True), "ControllerConfig.dt: expected a finite number within ±1e+09, got True"),
        (lambda: ControllerConfig(avoidance="no"), "ControllerConfig.avoidance: expected True or False"),
        (lambda: ControllerConfig(n_samples=10**6), "ControllerConfig.n_samples: expected an integer in [2, 10000]"),
        (lambda: WorldConfig(uav_ahead=1e6), "WorldConfig.uav_ahead"),
        (lambda: WorldConfig(uav_ahead=500.0), "WorldConfig.uav_ahead: the UAV would start at"),
        (lambda: sample_world("dense", 0, uav_ahead=1e6), "WorldConfig.uav_ahead"),
        (lambda: WorldConfig(n_obstacles=True), "WorldConfig.n_obstacles: expected an integer"),
        (lambda: WorldConfig(r_min=True), "WorldConfig.r_min"),
        (lambda: WorldConfig(start_v=(0.0,)), "WorldConfig.start_v: expected 2 numbers"),
        (lambda: WorldConfig(n_obstacles=10**7), "WorldConfig.n_obstacles: expected an integer in [0, 20000]"),
    ],
)  # fmt: skip
def test_configuration_nonsense_is_refused(make, needle):
    with pytest.raises(InputError) as e:
        make()
    assert needle in str(e.value)


def test_tasks_load_refuses_a_world_that_is_not_one():
    from mjlos import tasks

    with pytest.raises(InputError, match="world: expected an mjlos World, got dict"):
        tasks.load("recon_dense_kinematic", world={})
    with pytest.raises(InputError, match="task option 'wrold'"):
        tasks.load("recon_dense_kinematic", wrold=None)
    with pytest.raises(InputError, match=r"seed: expected an integer in \[0, 2\*\*32\)"):
        tasks.load("recon_dense_kinematic", seed=2**40)


@pytest.mark.parametrize("big", [1e155, 1e200, 1e300, -1e308])
def test_huge_positions_are_an_error_not_nan(dense0, big):
    ctl = Controller.from_world(dense0)
    with pytest.raises(InputError, match=r"beyond ±1e7 m"):  # refused before it can overflow
        ctl.step(np.array([big, 0.0, 20.0]), np.zeros(3))
    out = ctl.step(np.array([1e6, 0.0, 20.0]), np.zeros(3))  # far but sound: finite commands
    assert np.all(np.isfinite(out.v_u)) and np.all(np.isfinite(out.v_v))


@pytest.mark.parametrize("bad", [None, 5, "abc", b"abc", [1.0, 2.0], [[1.0], [2.0], [3.0]]])
def test_positions_that_are_not_three_numbers(dense0, bad):
    ctl = Controller.from_world(dense0)
    with pytest.raises(InputError, match="x_u"):
        ctl.step(bad, np.zeros(3))


def _bare_world(at_goal: bool) -> World:
    w = sample_world("sparse", 0)
    su, sv = (w.goal_u, w.goal_v) if at_goal else (w.start_u, w.start_v)
    return World(Cylinders.empty(), su, sv, w.goal_u, w.goal_v, w.bounds)


@pytest.mark.parametrize("at_goal", [False, True])
def test_metrics_json_never_holds_nan_or_infinity(tmp_path, at_goal):
    """No obstacles (an infinite clearance) and a 0-step episode (empty means)."""
    ep = run(_bare_world(at_goal), RunOptions(fidelity="rollout", max_steps=3))
    assert ep.metrics["steps"] == (0 if at_goal else 3)
    m = strict_json(save(ep, tmp_path / "r") / "metrics.json")
    assert m["min_clearance_m_uav"] is None and m["min_clearance_m_ugv"] is None
    assert m["reached"] is at_goal
