"""Property-based fuzzing of every place a user's input comes in (issue 9).

The property everywhere: nothing escapes but :class:`mjlos.errors.InputError` (or argparse's
``SystemExit`` with status 2, or 0 for ``--help``), and what is accepted gives finite results.
Each test is capped (``max_examples``) so that the file runs in well under a minute on two cores;
``MJLOS_FUZZ_SCALE=20`` multiplies every cap for a longer hunt. Every escape found became a
plain regression test at the end of this file.
"""

import argparse
import copy
import functools
import importlib
import json
import math
import os
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjlos import Controller, ControllerConfig, InputError, World, WorldConfig, sample_world
from mjlos.tools.cli import COMMANDS

SCALE = int(os.environ.get("MJLOS_FUZZ_SCALE", "1"))


def examples(n: int) -> settings:
    return settings(FAST, max_examples=n * SCALE)


FAST = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)

# --- value strategies --------------------------------------------------------------------------
odd_floats = st.sampled_from(
    [0.0, -0.0, 1e-300, -1.0, 1e6, 1e154, 1e155, 1e308, math.inf, -math.inf, math.nan]
)
numbers = st.one_of(
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    odd_floats,
    st.just(10**400),
)
scalars = st.one_of(numbers, st.booleans(), st.none(), st.text(max_size=5))
json_values = st.recursive(
    scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12,
)  # fmt: skip
config_values = st.one_of(
    scalars,
    st.tuples(numbers, numbers),
    st.lists(numbers, max_size=6).map(tuple),
    st.lists(numbers, max_size=3),
)

VALID = sample_world("sparse", 0).to_dict()


def _moving_scenario() -> dict:
    """A valid scenario with motions: moving obstacles and a sudden occluder."""
    from mjlos.core.missions import MISSIONS
    from mjlos.core.scenarios import scenario

    forward = MISSIONS["forward"]
    doc = json.loads(scenario("moving_obstacles", "sparse", 0, forward)[0].to_json())
    sudden = json.loads(scenario("sudden_occluder", "sparse", 0, forward)[0].to_json())
    return doc, sudden


VALIDS = (json.loads(json.dumps(VALID)), *_moving_scenario())


def _finite_world(w: World) -> None:
    for a in (w.start_u, w.start_v, w.goal_u, w.goal_v, w.obstacles.as_array(), w.bounds):
        assert np.all(np.isfinite(a))


# --- the scenario loader -----------------------------------------------------------------------
@examples(150)
@given(json_values)
def test_scenario_loader_random_documents(doc):
    try:
        w = World.from_dict(doc)
    except InputError:
        return
    _finite_world(w)


def _paths(d, prefix=()):
    """Every (path, container) inside a JSON document."""
    yield prefix
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _paths(v, (*prefix, i))


ALL_PATHS = [(k, path) for k, doc in enumerate(VALIDS) for path in list(_paths(doc))[1:]]


@examples(150)
@given(
    st.lists(
        st.tuples(st.sampled_from(ALL_PATHS), st.sampled_from(["set", "delete"]), json_values),
        min_size=1,
        max_size=4,
    )
)
def test_scenario_loader_mutations_of_a_valid_file(edits):
    doc = copy.deepcopy(VALIDS[edits[0][0][0]])
    for (k, path), how, value in edits:
        if k != edits[0][0][0]:
            continue  # a path of another document
        node = doc
        try:
            for key in path[:-1]:
                node = node[key]
            if how == "delete":
                del node[path[-1]]
            else:
                node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed this path
    try:
        w = World.from_dict(doc)
        w.validate(0.0)
    except InputError:
        return
    _finite_world(w)
    assert World.from_dict(json.loads(w.to_json())).to_json() == w.to_json()


@examples(60)
@given(st.binary(max_size=300) | json_values.map(lambda v: json.dumps(v, allow_nan=True).encode()))
def test_scenario_files_of_random_bytes(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("f") / "s.json"
    path.write_bytes(raw)
    try:
        World.load(path)
    except InputError:
        pass


# --- configurations ------------------------------------------------------------------------------
CONTROLLER_FIELDS = [f.name for f in fields(ControllerConfig)]
WORLD_FIELDS = [f.name for f in fields(WorldConfig)]
WORLD0 = sample_world("sparse", 0)


@examples(120)
@given(st.dictionaries(st.sampled_from(CONTROLLER_FIELDS), config_values, max_size=4))
def test_controller_config_random_fields(kw):
    try:
        cfg = ControllerConfig(**kw)
    except InputError:
        return
    # accepted: a controller takes a finite step from the world's start
    try:
        ctl = Controller.from_world(WORLD0, cfg)
    except InputError:
        return  # e.g. a buffer that swallows a goal
    out = ctl.step(WORLD0.start_u, WORLD0.start_v)
    assert np.all(np.isfinite(out.v_u)) and np.all(np.isfinite(out.v_v)) and out.v_v[2] == 0.0


@examples(150)
@given(st.dictionaries(st.sampled_from(WORLD_FIELDS), config_values, max_size=4))
def test_world_config_random_fields(kw):
    try:
        WorldConfig(**kw)
    except InputError:
        pass


@examples(40)
@given(
    st.fixed_dictionaries(
        {},
        optional={
            "n_obstacles": st.integers(0, 60),
            "r_min": st.floats(0.1, 10),
            "r_max": st.floats(0.1, 20),
            "field_size": st.floats(1, 300),
            "min_gap": st.floats(0, 10),
            "keep_out": st.floats(0, 20),
            "uav_ahead": st.floats(0, 200),
            "n_elevated": st.integers(0, 5),
            "start_v": st.tuples(st.floats(-50, 150), st.floats(-50, 150)),
            "max_tries": st.integers(0, 256),
        },
    ),
    st.integers(0, 2**40),
)
def test_sample_world_of_any_valid_config(kw, seed):
    try:
        cfg = WorldConfig(**kw)
    except InputError:
        return
    try:
        w = sample_world(cfg, seed)
    except InputError:
        return  # no room: said in one line
    _finite_world(w)
    assert len(w.obstacles) == cfg.n_obstacles + cfg.n_elevated


# --- Controller.step -----------------------------------------------------------------------------
@functools.cache
def _ctl() -> Controller:
    """One controller for the step tests, built at first use (not at collection: its kernel's
    cold compile would run in every test worker at once)."""
    return Controller.from_world(sample_world("dense", 0))


coord = st.one_of(st.floats(-200, 200), numbers)
position = st.one_of(
    st.tuples(coord, coord, coord).map(list),
    st.tuples(coord, coord, coord).map(lambda t: np.array(t, dtype=object)),
    st.tuples(st.floats(-200, 200), st.floats(-200, 200), st.floats(0, 60)).map(np.array),
    st.lists(coord, max_size=5),
    scalars,
    st.just(np.zeros((1, 3))),
    st.just(np.array([1, 2, 3], dtype=np.int32)),
    st.just(np.array([1.0, 2.0, 3.0], dtype=np.float32)),
    st.just(np.array(["1", "2", "3"])),
)


@examples(300)
@given(position, position, st.booleans())
def test_controller_step_random_positions(x_u, x_v, same):
    if same:
        x_v = copy.deepcopy(x_u)
    ctl = _ctl()
    try:
        out = ctl.step(x_u, x_v)
    except InputError:
        return
    assert np.all(np.isfinite(out.v_u)) and np.all(np.isfinite(out.v_v)) and out.v_v[2] == 0.0
    assert np.linalg.norm(out.v_u) <= ctl.config.v_max_u * (1 + 1e-9)  # the speed limits hold
    assert np.linalg.norm(out.v_v) <= ctl.config.v_max_v * (1 + 1e-9)


# --- the command-line parsers ------------------------------------------------------------------
def _parser_options(name: str) -> list[str]:
    """The option strings a command's parser knows, read from its --help."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        importlib.import_module(COMMANDS[name][0]).parse(["--help"])
    return sorted({w.strip("[],") for w in buf.getvalue().split() if w.startswith("--")})


argv_text = st.text(
    st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12
)
argv_values = st.one_of(
    argv_text,
    st.integers(-(10**30), 10**30).map(str),
    st.sampled_from(
        ["0", "-1", "1e309", "nan", "inf", "0-3", "3-0", "1,1", "", " ", "/dev/zero", "/", "."]
    ),
)


@pytest.mark.parametrize("name", list(COMMANDS))
def test_command_line_parsers(name, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing a parser does may write, but be safe
    module = importlib.import_module(COMMANDS[name][0])
    options = _parser_options(name)
    capsys.readouterr()

    @examples(40)
    @given(st.lists(st.one_of(st.sampled_from(options), argv_values), max_size=6))
    def check(argv):
        try:
            args = module.parse(argv)
        except InputError:
            return
        except SystemExit as e:
            assert e.code in (0, 2), e.code
            return
        assert isinstance(args, argparse.Namespace)

    check()
    assert list(tmp_path.iterdir()) == []


# --- what the fuzzing found, as plain regression tests ------------------------------------------
def test_found_a_huge_integer_radius_is_refused_not_an_overflow():
    doc = copy.deepcopy(VALID)
    doc["obstacles"][0]["radius"] = 10**400
    with pytest.raises(InputError, match="must be finite"):
        World.from_dict(doc)


def test_found_an_unsized_position_is_refused():
    for bad in (None, 0, 1.5):
        with pytest.raises(InputError, match="x_u"):
            _ctl().step(bad, np.zeros(3))


@pytest.mark.parametrize(
    "x_u,x_v",
    [
        ([16.0, 0.0, 0.0], [1.0, 2.0, 0.0]),  # the UAV 0.35 m from a cylinder: |v_u| = 4.07 m/s
        ([35.86, 48.36, 55.91], [54.96, 96.86, 0.0]),  # the rover inside one: |v_v| = 39 m/s
    ],
)
def test_found_commands_keep_the_speed_limits(x_u, x_v):
    """Found by fuzzing after the barrier landed: inside a vehicle's buffer (or an obstacle) the
    barrier's outward push exceeded v_max (up to 13×); it is now capped and saturated."""
    ctl = Controller.from_world(sample_world("dense", 0))
    out = ctl.step(np.array(x_u), np.array(x_v))
    assert np.linalg.norm(out.v_u) <= ctl.config.v_max_u * (1 + 1e-9)
    assert np.linalg.norm(out.v_v) <= ctl.config.v_max_v * (1 + 1e-9)


def test_found_a_huge_gain_is_refused_not_an_overflowing_step():
    with pytest.raises(InputError, match=r"ControllerConfig.mu_u: expected a finite number within"):
        ControllerConfig(mu_u=4.66820149302163e307)
    ctl = Controller.from_world(WORLD0, ControllerConfig(mu_u=1e9, kappa=1e9))  # the limit: finite
    out = ctl.step(WORLD0.start_u, WORLD0.start_v)
    assert np.all(np.isfinite(out.v_u)) and np.all(np.isfinite(out.v_v))


@pytest.mark.parametrize("to", [[10**400, 1.0], [1e300, 0.0], ["1", 2.0]])
def test_found_a_motion_target_out_of_range_is_refused(to):
    doc = copy.deepcopy(VALIDS[1])
    doc["motions"][0]["to"] = to
    with pytest.raises(InputError, match=r"Motion\.to"):
        World.from_dict(doc)


def test_positions_beyond_the_limit_are_refused_after_any_history():
    """A regression found by the fuzz test above under another test order: after some steps, a
    finite but huge coordinate (1e154) overflowed inside the step (a negative array size, a
    ValueError from deep inside). Now it is an InputError naming the limit, whatever came before."""
    from mjlos.core.step import POSITION_LIMIT

    ctl = Controller.from_world(sample_world("dense", 0))
    rng = np.random.default_rng(17)  # the first history that failed before the fix
    for _ in range(60):
        a = rng.uniform(-200, 200, 3)
        try:
            ctl.step(np.array([a[0], a[1], abs(a[2]) % 60]), rng.uniform(-200, 200, 3))
        except InputError:
            pass
        with pytest.raises(InputError, match="beyond"):
            ctl.step([-1.0, 1e154, 742169864.0], np.array([1.0, 2.0, 3.0], dtype=np.float32))
    with pytest.raises(InputError, match="beyond"):
        ctl.step([0.0, 0.0, 20.0], [POSITION_LIMIT * 1.5, 0.0, 0.0])
    ctl.step([0.0, 0.0, 20.0], [5.0, 5.0, 0.0])  # and it steps on
