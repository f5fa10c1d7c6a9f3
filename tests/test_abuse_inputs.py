"""Issue 16's findings on inputs: the planner's memory, coincident vehicles, FIFOs, values that
raised deep inside a library, silent acceptance, and one rule per quantity (mjlos.checks).

Each test failed before its fix. Where the old behaviour killed or hung the process (MuJoCo's
abort, a FIFO, exhausted memory), the test runs in a subprocess with a timeout.
"""

import json
import math
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mjlos import checks
from mjlos.core.geometry import CX, CY, Cylinders, R
from mjlos.core.missions import needs
from mjlos.core.route import MAX_CELLS, MAX_WORK, _cells, _work, grid_step, plan_route
from mjlos.core.world import MAX_OBSTACLES, PRESETS, World, sample_world
from mjlos.errors import InputError
from mjlos.experiments.study import RunOptions, parse_seeds, run
from mjlos.tools.cli import main
from tests.helpers import one_line_error

GiB = 2**30


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """A run that should have been refused writes its default folder here, not in the repo."""
    monkeypatch.chdir(tmp_path)


def _scenario(tmp_path, edit, name="s.json") -> Path:
    d = sample_world("sparse", 0).to_dict()
    edit(d)
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def _refused(tmp_path, capsys, path, *needles) -> str:
    """``mjlos rollout --scenario path`` is one line naming ``needles``, and writes nothing."""
    out = tmp_path / "out"
    before = Path(path).read_bytes() if Path(path).is_file() else None
    assert main(["rollout", "--scenario", str(path), "--max-steps", "2", "--out", str(out)]) == 2
    err = one_line_error(capsys, *needles)
    assert not out.exists()
    if before is not None:
        assert Path(path).read_bytes() == before
    return err


def _far_goal(half: float):
    """A scenario edit: the workspace ``±half`` m, the goals near its corner."""

    def edit(d):
        d["bounds"] = [-half, half, -half, half, 0.0, 60.0]
        d["goal_v"] = [0.95 * half, 0.95 * half, 0.0]
        d["goal_u"] = [0.95 * half, 0.95 * half, 20.0]

    return edit


# --- 7: the planner's memory ------------------------------------------------------------------
def _route_window(world: World, border: float = 20.0) -> np.ndarray:
    """plan_route's window: the obstacles, start and goal grown by ``border``."""
    tab = world.obstacles.table()
    (sx, sy, _), (gx, gy, _) = world.start_v, world.goal_v
    xs = np.concatenate([tab[CX] - tab[R], tab[CX] + tab[R], [sx, gx]])
    ys = np.concatenate([tab[CY] - tab[R], tab[CY] + tab[R], [sy, gy]])
    return np.array([xs.min() - border, xs.max() + border, ys.min() - border, ys.max() + border])


@pytest.mark.parametrize("preset", sorted(p for p in PRESETS if not needs(p).own))
def test_the_presets_plan_on_the_grid_they_ask_for(preset):
    """The budgets never bite in the 100 m presets' worlds, so their routes are bitwise today's: the
    rover's route window, and the largest UAV detour window (the whole workspace grown by the
    third try's border, 15 m x 9) at every height band, keep the 0.5 m grid."""
    res = 0.5
    for seed in range(10):
        w = sample_world(preset, seed)
        tab = np.ascontiguousarray(w.obstacles.table())
        assert grid_step(tab, _route_window(w), res, 1.0, 0.0, 0.85, 2.0, 8.0) == res
        x0, x1, y0, y1 = w.bounds[:4]
        m = 15.0 * 9
        window = np.array([x0 - m, x1 + m, y0 - m, y1 + m])
        assert _cells(window[1] - window[0], window[3] - window[2], res) < MAX_CELLS / 3
        for lo, hi in ((0.0, 0.85), (5.0, 12.0), (18.0, 22.0)):
            assert grid_step(tab, window, res, 1.2, lo, hi, 1.0, 0.0) == res


def test_the_city_route_is_planned_on_a_coarser_grid_within_the_budget():
    """The 1 km city's route window exceeds MAX_CELLS at 0.5 m: planned at 0.75 m, finer than
    its narrowest street (5 m) by far."""
    w = sample_world("city", 0)
    tab = np.ascontiguousarray(w.obstacles.table())
    step = grid_step(tab, _route_window(w), 0.5, 1.0, 0.0, 0.85, 2.0, 8.0)
    assert 0.5 < step <= 0.8


def test_a_huge_window_is_planned_on_a_grid_within_the_budget():
    tab = np.ascontiguousarray(Cylinders(np.array([[0.0, 0.0, 0.0]]), [5.0], [30.0]).table())
    for half in (2e4, 1e5, 2e6):
        bounds = np.array([-half, half, -half, half])
        step = grid_step(tab, bounds, 0.5, 1.0, 0.0, 0.85, 2.0, 0.0)
        assert step > 0.5
        assert _cells(2 * half, 2 * half, step) <= MAX_CELLS
        assert _cells(2 * half, 2 * half, step / 1.02) > MAX_CELLS  # about the least that fits
    # a thin window (a line) fits too
    step = grid_step(tab, np.array([0.0, 2e6, 0.0, 1.0]), 0.5, 1.0, 0.0, 0.85, 2.0, 0.0)
    assert _cells(2e6, 1.0, step) <= MAX_CELLS


def test_many_huge_cylinders_bound_the_drawing_work():
    """10 000 cylinders each covering the whole window: drawn on a grid coarse enough to keep
    within MAX_WORK cell visits (before: about 100 s for one plan)."""
    n = MAX_OBSTACLES
    cyl = Cylinders(np.zeros((n, 3)), np.full(n, 9.9e5), np.full(n, 30.0))
    tab = np.ascontiguousarray(cyl.table())
    bounds = np.array([-1e6 - 20, 1e6 + 20, -1e6 - 20, 1e6 + 20])
    step = grid_step(tab, bounds, 0.5, 1.0, 0.0, 0.85, 2.0, 0.0)
    assert _work(tab, bounds, step, 1.0, 0.0, 0.85, 2.0, 0.0) <= MAX_WORK
    plan_route(tab[:, :1], (-1e6, -1e6), (1e6, -1e6), 1.0, 0.85)  # compiled
    t0 = time.perf_counter()
    route = plan_route(tab, (-1e6, -1e6), (1e6, -1e6), 1.0, 0.85)
    assert time.perf_counter() - t0 < 10.0
    assert route.shape[1] == 3 and len(route) >= 2


def test_the_scenario_loader_bounds_the_number_of_obstacles(tmp_path, capsys):
    def edit(d):
        d["obstacles"] = d["obstacles"][:1] * (MAX_OBSTACLES + 1)

    _refused(
        tmp_path, capsys, _scenario(tmp_path, edit), "field 'obstacles'", f"at most {MAX_OBSTACLES}"
    )


_LIMITED = """
import json, resource, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
from mjlos.core.config import ControllerConfig
from mjlos.core.route import plan_route
from mjlos.core.world import World
c = ControllerConfig()
out = {}
for path in sys.argv[2:]:
    w = World.load(path).validate(0.0)
    r = plan_route(w.obstacles.table(), w.start_v, w.goal_v, 1.0, 0.85, c.route_resolution,
                   c.route_margin, c.route_weight, c.route_shade)  # the rover's route
    out[path] = [len(r), bool(abs(r[-1, 0] - w.goal_v[0]) < 1e-9)]
from mjlos.io import peak_rss_mb  # this program's own peak, not its forking parent's
out["peak_mb"] = peak_rss_mb()
print(json.dumps(out))
"""


def test_the_planner_finishes_under_a_2_gib_address_space_limit(tmp_path):
    """A ±2·10⁴ m scenario grew to 23.5 GB and was killed; ±10⁵ m raised MemoryError. Both
    plan now under ``ulimit -v`` 2 GiB (imports included), the route ending at the goal."""
    paths = [str(_scenario(tmp_path, _far_goal(h), f"far{int(h)}.json")) for h in (2e4, 1e5)]
    r = subprocess.run(
        [sys.executable, "-c", _LIMITED, str(2 * GiB), *paths],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout)
    for p in paths:
        k, at_goal = out[p]
        assert k >= 2 and at_goal
    assert out["peak_mb"] < 1.5 * GiB / 2**20


def test_a_huge_workspace_runs_from_the_command_line(tmp_path, capsys):
    path = _scenario(tmp_path, _far_goal(1e5))
    out = tmp_path / "out"
    assert main(["rollout", "--scenario", str(path), "--max-steps", "3", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["steps"] == 3


# --- 8: the UAV where the rover is ------------------------------------------------------------
@pytest.mark.parametrize("pair", [("start_u", "start_v"), ("goal_u", "goal_v")])
def test_the_uav_at_the_rovers_start_or_goal_is_refused(tmp_path, capsys, pair):
    u, v = pair
    path = _scenario(tmp_path, lambda d: d.update({u: list(d[v])}))
    _refused(tmp_path, capsys, path, f"World.{u}, World.{v}", "same point", f"{u} = [")
    with pytest.raises(InputError, match="same point"):
        w = sample_world("sparse", 0)
        World(w.obstacles, w.start_v, w.start_v, w.goal_u, w.goal_v, w.bounds)


_RAY = """
import numpy as np
from mjlos.sim.physics import LOSPhysics
from mjlos.core.world import sample_world
p = LOSPhysics.from_world(sample_world("sparse", 0))
p.forward()
a = np.array([3.0, 4.0, 0.0])
print(p.ray_clear(a, a), p.ray_fraction(a, a + 1e-12), p.ray_clear(a, a + [0.0, 0.0, 5.0]))
xs = p.data.site_xpos  # the UAV on the rover's ground point: the per-step los_ray's own path
xs[p._uav_site] = xs[p._rover_site] * (1.0, 1.0, 0.0)
print(p.los_ray())
"""


def test_a_zero_length_ray_is_clear_not_an_abort():
    """mj_ray aborted the interpreter (exit 1, no traceback) on a zero-length ray."""
    r = subprocess.run([sys.executable, "-c", _RAY], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["True", "-1.0", "True", "True"]


# --- 9: inputs that are not regular files -----------------------------------------------------
def test_a_fifo_or_device_as_scenario_is_refused_without_opening_it(tmp_path):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    for path, kind in ((fifo, "a FIFO"), (tmp_path, "a directory"), ("/dev/null", "a character")):
        r = subprocess.run(
            [sys.executable, "-m", "mjlos.tools.cli", "rollout", "--scenario", str(path)],
            capture_output=True, text=True, timeout=60, cwd=tmp_path,
        )  # fmt: skip
        assert r.returncode == 2, r.stderr
        err = r.stderr.strip()
        assert len(err.splitlines()) == 1 and kind in err and "regular file" in err, err
    with pytest.raises(InputError, match="a FIFO"):
        World.load(fifo)


# --- 11: values that raised deep inside a library ---------------------------------------------
@pytest.mark.parametrize(
    "edit,needles",
    [
        (lambda d: d["obstacles"][0].update(radius=1e-300), ("obstacles[0].radius", "1e-300", "at least 0.001 m")),
        (lambda d: d["obstacles"][2].update(height=1e-9), ("obstacles[2].height", "at least 0.001 m")),
    ],
)  # fmt: skip
def test_obstacles_thinner_than_the_physical_minimum_are_refused(tmp_path, capsys, edit, needles):
    """MuJoCo refused the geom ("size 0 must be positive") with a traceback."""
    _refused(tmp_path, capsys, _scenario(tmp_path, edit), *needles)


def test_a_5000_digit_integer_is_one_line(tmp_path, capsys):
    p = tmp_path / "s.json"
    p.write_text(sample_world("sparse", 0).to_json().replace('"seed": 0', '"seed": ' + "9" * 5000))
    _refused(tmp_path, capsys, p, "an integer of 5000 digits", "at most 4300 digits")


@pytest.mark.parametrize("where", ["preset", "meta"])
def test_a_lone_surrogate_is_refused(tmp_path, capsys, where):
    """``"\\ud800"`` (a JSON escape) failed later: printing the preset, naming the MuJoCo model."""
    d = sample_world("sparse", 0).to_dict()
    if where == "preset":
        d["preset"] = "\ud800"
    else:
        d["meta"]["note"] = "x\udfffy"
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))  # ensure_ascii: the file holds the escape
    assert "\\ud800" in p.read_text() or "\\udfff" in p.read_text()
    field = "'preset'" if where == "preset" else "'meta.note'"
    _refused(tmp_path, capsys, p, field, "lone surrogate")
    with pytest.raises(InputError, match=r"World\.preset: expected text, got a lone surrogate"):
        w = sample_world("sparse", 0)
        World(w.obstacles, w.start_u, w.start_v, w.goal_u, w.goal_v, w.bounds, preset="\ud800")


# --- 12: silent acceptance ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "z,needle",
    [(-5.0, "a base at z >= 0"), (60.0, "a base below the workspace's top z = 60")],
)
def test_obstacles_buried_or_above_the_workspace_are_refused(tmp_path, capsys, z, needle):
    path = _scenario(tmp_path, lambda d: d["obstacles"][1]["center"].__setitem__(2, z))
    _refused(tmp_path, capsys, path, "obstacles[1].center", needle)


@pytest.mark.parametrize(
    "edit,needles",
    [
        (lambda d: d.update(colour="red"), ("unknown field 'colour'", "expected only format")),
        (lambda d: d["obstacles"][4].update(colour="red"), ("obstacles[4]: unknown field 'colour'",)),
        (lambda d: d.update(motions=[{"index": 0, "apear": 3.0}]), ("motions[0]: unknown field 'apear'",)),
    ],
)  # fmt: skip
def test_unknown_fields_are_refused_naming_them(tmp_path, capsys, edit, needles):
    _refused(tmp_path, capsys, _scenario(tmp_path, edit), *needles)


@pytest.mark.parametrize("text", ['"seed": 0, "seed": 1,', '"seed": 0, "meta": {}, "meta": {},'])
def test_duplicate_keys_are_refused_naming_them(tmp_path, capsys, text):
    p = tmp_path / "s.json"
    p.write_text(sample_world("sparse", 0).to_json().replace('"seed": 0,', text))
    key = text.split('"')[-2] if "meta" in text else "seed"
    _refused(tmp_path, capsys, p, f"key {key!r} appears twice")


def test_world_seeds_follow_one_rule_everywhere(tmp_path, capsys):
    """2⁶³ was drawn by sample_world, whose saved file World.load then refused."""
    with pytest.raises(
        InputError, match=r"seed: expected an integer in \[0, 9223372036854775807\]"
    ):
        sample_world("dense", 2**63)
    for bad in (True, -1, 3.0, "3"):
        with pytest.raises(InputError, match="seed: expected an integer"):
            sample_world("dense", bad)
    top = sample_world("sparse", 2**63 - 1)
    path = tmp_path / "top.json"
    top.save(path)
    assert World.load(path).seed == 2**63 - 1
    for seed in (np.int64(5), np.uint64(5), np.int8(5)):  # any integral type
        w = sample_world("sparse", seed)
        assert w.seed == 5 and type(w.seed) is int
        assert np.array_equal(w.obstacles.centers, sample_world("sparse", 5).obstacles.centers)
    assert main(["rollout", "--seeds", str(2**63), "--max-steps", "1"]) == 2
    one_line_error(capsys, "--seeds", "seeds must lie in [0, 9223372036854775807]")


def test_task_seeds_take_numpy_integers():
    import gymnasium  # noqa: F401

    from mjlos import tasks
    from mjlos.tasks import gym as mjlos_gym

    env = tasks.load("recon_sparse_kinematic", seed=np.int64(3), max_steps=np.int32(5))
    assert env.task.world_seed == 3 and env.max_steps == 5
    env.close()
    for bad in (True, 2**32, -1, 2.0):
        with pytest.raises(InputError, match=r"seed: expected an integer in \[0, 2\*\*32\)"):
            tasks.load("recon_sparse_kinematic", seed=bad)
    g = mjlos_gym.make("recon_sparse_kinematic", max_steps=5)
    try:
        a, _ = g.reset(seed=np.uint32(7))
        b, _ = g.reset(seed=7)
        assert all(np.array_equal(a[k], b[k]) for k in a)
        with pytest.raises(InputError, match=r"seed: expected an integer in \[0, 2\*\*32\)"):
            g.reset(seed=np.bool_(True))
    finally:
        g.close()


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--noise", "-1"], "--noise: expected a std in [0, 100) m, got -1.0"),
        (["--noise", "-1", "--kind", "noisy"], "--noise: expected a std in [0, 100) m, got -1.0"),
        (["--noise", "nan"], "--noise: expected a std in [0, 100) m, got nan"),
        (["--seeds", "٣"], "--seeds: expected N, A-B or a comma list of non-negative integers"),
        (["--seeds", "0-٣"], "(part '0-٣')"),
        (["--seeds", "1_0"], "(part '1_0')"),
        (["--seed", "٣"], "--seed: expected an integer in ASCII digits, got '٣'"),
        (["--max-steps", "٣"], "--max-steps: expected an integer in ASCII digits, got '٣'"),
        (["--max-steps", "0"], "--max-steps: expected an integer in [1, 1000000], got 0"),
        (["--max-steps", str(10**6 + 1)], "--max-steps: expected an integer in [1, 1000000]"),
    ],
)
def test_command_line_numbers_are_refused_naming_the_option(capsys, tmp_path, argv, needle):
    assert main(["rollout", *argv, "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, needle)
    assert not (tmp_path / "o").exists()


def test_raycheck_seeds_stay_world_seeds(capsys):
    """World i is drawn with seed 1000 × --seed + i: a --seed near 2⁶³ gave seeds beyond it."""
    from mjlos.tools.raycheck import parse

    assert main(["raycheck", "--seed", str(2**63 - 1)]) == 2
    one_line_error(capsys, "--seed: expected an integer in [0, 9223372036854775]")
    assert main(["raycheck", "--worlds", "٣"]) == 2
    one_line_error(capsys, "--worlds: expected an integer in ASCII digits")
    assert parse(["--seed", "9223372036854775", "--worlds", "8"]).seed == 9223372036854775


def test_one_rule_per_quantity():
    """max_steps, goal_tol and the noise: the same range at every entry point."""
    from mjlos.core.controller import Controller
    from mjlos.core.scenarios import NoisyPolicy
    from mjlos.experiments.episode import KinematicPlant, run_episode
    from mjlos.tasks import make_environment
    from mjlos.tasks.environment import Environment

    w = sample_world("sparse", 0)
    ctl = Controller.from_world(w)
    plant = KinematicPlant(w, 0.05)

    def episode(steps=1, tol=1.0):
        return run_episode(ctl, plant, w.goal_u, w.goal_v, steps, tol)

    steps_entry = {
        "RunOptions": lambda v: RunOptions(max_steps=v),
        "run_episode": lambda v: episode(steps=v),
        "make_environment": lambda v: make_environment(w, max_steps=v),
        "Environment": lambda v: Environment(None, None, v, 0.05),
    }
    for make in steps_entry.values():
        for bad in (0, -1, True, 1.0, checks.MAX_STEPS + 1):
            with pytest.raises(
                InputError, match=r"max_steps: expected an integer in \[1, 1000000\]"
            ):
                make(bad)
    assert RunOptions(max_steps=np.int64(7)).max_steps == 7
    assert episode(steps=np.int64(2)).steps == 2
    tol_entry = {
        "RunOptions": lambda v: RunOptions(goal_tol=v),
        "run_episode": lambda v: episode(tol=v),
        "make_environment": lambda v: make_environment(w, goal_tol=v),
    }
    for make in tol_entry.values():
        for bad in (0.0, -1.0, 1000.0, math.nan, math.inf, True, "1"):
            with pytest.raises(InputError, match=r"goal_tol: expected a number in \(0, 1000\) m"):
                make(bad)
    assert RunOptions(goal_tol=np.float32(0.5)).goal_tol == 0.5
    assert RunOptions(goal_tol=2).key()["goal_tol"] == 2  # a plain number is kept as given
    for bad in (-1.0, 100.0, math.nan, True):
        for make in (lambda v: RunOptions(noise=v), lambda v: NoisyPolicy(ctl, v)):
            with pytest.raises(InputError, match=r"noise: expected a std in \[0, 100\) m"):
                make(bad)
    # the seed lists read the same seed rule
    assert list(parse_seeds(f"{2**63 - 2}-{2**63 - 1}")) == [2**63 - 2, 2**63 - 1]


def test_the_rules_module_imports_nothing_of_the_controller():
    code = textwrap.dedent(
        """
        import sys
        import mjlos.checks
        print(sorted(m for m in sys.modules if m.startswith("mjlos.")))
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert set(eval(r.stdout)) <= {"mjlos.checks", "mjlos.errors", "mjlos.sim", "mjlos.sim.gl"}


def test_valid_runs_are_unchanged_by_the_rules(tmp_path):
    """A plain run at the limits of the rules still runs (and 4000 steps remain the default)."""
    ep = run(sample_world("sparse", 0), RunOptions(fidelity="rollout", max_steps=3, goal_tol=999.0))
    assert ep.trajectory.steps == 0 and ep.trajectory.reached  # 999 m: reached at once
    assert RunOptions().max_steps == 4000
