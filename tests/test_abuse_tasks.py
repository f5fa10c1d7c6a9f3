"""Issue 16's findings on the dm_control and Gymnasium tasks, one test each (they failed before
the fix): the action spec enforced (speed limits, normalised actions, junk refused) and
rendering from the environment failing in one line when the GL backend cannot make a context."""

import math
import os
import re
import subprocess
import sys
import textwrap
import warnings

import gymnasium
import numpy as np
import pytest
from dm_control.mujoco import engine

import mjlos.tasks.gym as mjlos_gym
from mjlos import tasks
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.errors import InputError
from mjlos.experiments.episode import run_episode
from mjlos.sim import gl
from mjlos.sim.physics import CMD_U, CMD_V, LOSPhysics
from mjlos.tasks.plants import PhysicsPlant, TaskPlant

V_U, V_V = ControllerConfig().v_max_u, ControllerConfig().v_max_v
FIDELITIES = ("kinematic", "dynamic")


def _env(fidelity: str = "kinematic", **kw):
    env = tasks.load(f"recon_sparse_{fidelity}", seed=0, max_steps=30, **kw)
    env.reset()
    return env


def held(env) -> tuple[np.ndarray, np.ndarray]:
    """The command the physics holds (what the vehicles were told), UAV (3,) and rover (2,)."""
    u = env.physics.data.userdata
    return u[CMD_U].copy(), u[CMD_V].copy()


# --- finding 10: the action spec is enforced -------------------------------------------------
@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize(
    "action",
    [[50.0, 0, 0, 0, 0], [0, 0, 50.0, 0, 0], [0, 0, 0, -50.0, 0], [-1e308, 0, 0, 0, 1e308]],
)
def test_an_action_far_outside_the_spec_is_limited_to_the_speed_limit(fidelity, action):
    env = _env(fidelity)
    for _ in range(15):
        ts = env.step(np.array(action))
    u, v = held(env)
    a = np.array(action)
    for cmd, want, limit in ((u, a[:3], V_U), (v, a[3:], V_V)):
        n = math.hypot(*want)
        if n == 0:
            assert not cmd.any()
        else:  # scaled back along its own direction onto the limit
            assert math.isclose(np.linalg.norm(cmd), limit, rel_tol=1e-12)
            assert np.allclose(cmd, want / n * limit, rtol=0, atol=1e-12), (cmd, want)
    assert env.task.action_limited
    # the vehicles fly what they were told: the spec's limit, not 26 or 34 m/s
    speed_u = np.linalg.norm(ts.observation["uav_velocity"])
    speed_v = np.linalg.norm(ts.observation["rover_velocity"])
    assert speed_u <= V_U * 1.05 and speed_v <= V_V * 1.05, (speed_u, speed_v)


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_the_spec_corner_is_held_to_the_speed_norm(fidelity):
    env = _env(fidelity)
    spec = env.action_spec()
    for _ in range(20):
        ts = env.step(spec.maximum)
    u, v = held(env)
    assert math.isclose(np.linalg.norm(u), V_U, rel_tol=1e-12)
    assert math.isclose(np.linalg.norm(v), V_V, rel_tol=1e-12)
    assert np.allclose(u, V_U / math.sqrt(3)) and np.allclose(v, V_V / math.sqrt(2))
    assert np.linalg.norm(ts.observation["uav_velocity"]) <= V_U * 1.05
    assert np.linalg.norm(ts.observation["rover_velocity"]) <= V_V * 1.05


def test_actions_within_the_limits_reach_the_physics_bit_for_bit():
    env = _env()
    rng = np.random.default_rng(4)
    inside = [rng.uniform(-1, 1, 5) * [V_U, V_U, V_U, V_V, V_V] / 2 for _ in range(5)]
    at_limit = [
        np.array([V_U * (1 + 5e-10), 0, 0, 0, -V_V * (1 + 5e-10)]),  # rounding above the limit
        np.r_[np.array([1.0, 2.0, -2.0]) / 3 * V_U, np.array([0.6, 0.8]) * V_V],
        np.array([-0.0, 0.0, -0.0, 0.0, -0.0]),
    ]
    for a in inside + at_limit:
        env.step(a)
        u, v = held(env)
        assert np.array_equal(np.r_[u, v], a) and not env.task.action_limited
        assert np.array_equal(np.signbit(np.r_[u, v]), np.signbit(a))


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_the_controller_through_the_task_is_the_bare_physics_bit_for_bit(fidelity):
    """The controller's commands (saturated at v_max) pass the task's limits untouched: the
    task plant's episode equals the bare physics plant's, array for array."""
    env = tasks.load(f"recon_dense_{fidelity}", seed=0, max_steps=40)
    w = env.task.world
    a = run_episode(Controller.from_world(w), TaskPlant(env), w.goal_u, w.goal_v).columns()
    ph = LOSPhysics.from_world(w, fidelity)
    plant = PhysicsPlant(ph, env.control_timestep())
    b = run_episode(Controller.from_world(w), plant, w.goal_u, w.goal_v, max_steps=40).columns()
    for k in ("x_u", "x_v", "v_u", "v_v", "qpos", "uav_velocity", "rover_velocity"):
        assert np.array_equal(a[k], b[k]), k


def test_the_speed_limits_are_part_of_the_task():
    env = _env(config=ControllerConfig(v_max_u=2.5, v_max_v=1.5))
    assert env.task.speed_limits == (2.5, 1.5)
    spec = env.action_spec()
    assert np.array_equal(spec.maximum, [2.5, 2.5, 2.5, 1.5, 1.5])
    assert np.array_equal(spec.minimum, -spec.maximum)
    assert "v_max_u" in type(env.task).__doc__ and "v_max_u" in type(env.task).action_spec.__doc__
    env.step(np.full(5, 9.0))
    u, v = held(env)
    assert math.isclose(np.linalg.norm(u), 2.5) and math.isclose(np.linalg.norm(v), 1.5)


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_normalised_actions_map_plus_minus_one_to_the_spec_bounds(fidelity):
    env = _env(fidelity, normalize_actions=True)
    spec = env.action_spec()
    assert np.array_equal(spec.minimum, -np.ones(5)) and np.array_equal(spec.maximum, np.ones(5))
    env.step(np.array([1.0, 0, 0, 0, -1.0]))
    assert np.array_equal(np.r_[held(env)], [V_U, 0, 0, 0, -V_V])
    env.step(np.array([0.25, -0.5, 0.5, 0.5, 0.5]))
    assert np.array_equal(np.r_[held(env)], [V_U / 4, -V_U / 2, V_U / 2, V_V / 2, V_V / 2])
    env.step(np.ones(5))  # the corner: still held to the speed norm
    u, v = held(env)
    assert math.isclose(np.linalg.norm(u), V_U, rel_tol=1e-12)
    assert math.isclose(np.linalg.norm(v), V_V, rel_tol=1e-12)
    env.step(np.array([1e308, 0, 0, 0, 0]))  # far outside: no overflow on the way
    assert np.array_equal(np.r_[held(env)], [V_U, 0, 0, 0, 0])


def test_normalised_actions_in_gymnasium_are_a_unit_box():
    env = gymnasium.make(mjlos_gym.GYM_IDS[0], seed=0, max_steps=5, normalize_actions=True)
    box = env.action_space
    assert np.array_equal(box.low, -np.ones(5)) and np.array_equal(box.high, np.ones(5))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([2.0, 0, 0, 0, 0], dtype=np.float32))
    assert np.array_equal(np.r_[held(env.unwrapped._env)], [V_U, 0, 0, 0, 0])
    assert info["action_limited"] is True
    plain = gymnasium.make(mjlos_gym.GYM_IDS[0], seed=0, max_steps=5)
    assert np.array_equal(plain.action_space.high, [V_U, V_U, V_U, V_V, V_V])


def test_normalised_gymnasium_view_passes_the_checker_without_the_box_advice():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(mjlos_gym.GYM_IDS[0], seed=0, max_steps=5, normalize_actions=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert not [w for w in caught if "normalized space" in str(w.message)]


@pytest.mark.parametrize("bad", ["yes", 1, None])
def test_normalize_actions_must_be_a_bool(bad):
    with pytest.raises(InputError, match=f"normalize_actions: expected True or False, got {bad!r}"):
        tasks.load("recon_sparse_kinematic", normalize_actions=bad)


@pytest.mark.parametrize(
    ("index", "value"), [(0, math.nan), (2, math.inf), (4, -math.inf), (3, math.nan)]
)
def test_a_non_finite_action_is_refused_naming_the_entry_and_value(index, value):
    env = _env()
    a = np.zeros(5)
    a[index] = value
    with pytest.raises(InputError) as e:
        env.step(a)
    msg = str(e.value)
    assert msg.startswith("action: expected 5 finite numbers"), msg
    assert f"got {value!r} at action[{index}]" in msg, msg
    assert not np.r_[held(env)].any()  # nothing reached the physics


@pytest.mark.parametrize(
    ("junk", "shown"),
    [
        ("abcde", "'abcde'"),
        (None, "None"),
        ({"a": 1}, "{'a': 1}"),
        (["a"] * 5, "['a', 'a', 'a', 'a', 'a']"),
        (["1", "2", "3", "4", "5"], "['1', '2'"),
        ([1.0, [2.0, 3.0], 0, 0, 0], "[1.0, [2.0, 3.0]"),
        (np.ones(5, dtype=complex), "(1+0j)"),
        (np.ones(5, dtype=bool), "True"),
    ],
)
def test_a_non_numeric_action_is_an_input_error(junk, shown):
    env = _env()
    with pytest.raises(InputError) as e:
        env.step(junk)
    msg = str(e.value)
    assert msg.startswith("action: expected 5 finite numbers") and shown in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    ("shape", "shown"),
    [((6,), "(6,)"), ((4,), "(4,)"), ((5, 1), "(5, 1)"), ((), "()"), ((0,), "(0,)")],
)
def test_an_action_of_the_wrong_shape_is_an_input_error(shape, shown):
    env = _env()
    want = rf"action: expected 5 finite numbers.* of shape \(5,\), got shape {re.escape(shown)}"
    with pytest.raises(InputError, match=want):
        env.step(np.zeros(shape))


def test_a_huge_action_array_is_shown_short():
    env = _env()
    with pytest.raises(InputError) as e:
        env.step(np.zeros(10**6))
    assert "(1000000,)" in str(e.value) and len(str(e.value)) < 300


def test_gymnasium_step_refuses_junk_with_an_input_error():
    env = gymnasium.make(mjlos_gym.GYM_IDS[0], seed=0, max_steps=5)
    env.reset(seed=0)
    with pytest.raises(InputError, match=r"action: expected 5 finite numbers.*'abcde'"):
        env.step("abcde")
    with pytest.raises(InputError, match=r"got nan at action\[1\] \(v_u y\)"):
        env.step(np.array([0, np.nan, 0, 0, 0]))


# --- finding 11: rendering from the environment without a working GL backend -----------------
def test_a_failing_gl_context_is_one_line_naming_mujoco_gl(monkeypatch):
    def broken(self):
        raise RuntimeError("Attempt to call an undefined function OSMesaCreateContextExt")

    monkeypatch.setattr(engine.Physics, "_make_rendering_contexts", broken)
    monkeypatch.setattr(gl, "probe", lambda backend: f"{backend} is not here")
    env = _env()
    with pytest.raises(gl.GLBackendError) as e:
        env.physics.render(48, 64)
    msg = str(e.value)
    assert isinstance(e.value, InputError) and "\n" not in msg
    assert "MUJOCO_GL=" in msg and "OSMesaCreateContextExt" in msg and "install" in msg, msg


def test_a_failing_gl_context_names_a_backend_that_works(monkeypatch):
    def broken(self):
        raise RuntimeError("no display")

    monkeypatch.setattr(engine.Physics, "_make_rendering_contexts", broken)
    monkeypatch.setattr(gl, "probe", lambda backend: None if backend == "egl" else "absent")
    monkeypatch.setattr(gl, "dm_control_backend", lambda: "glfw")
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    with pytest.raises(gl.GLBackendError, match=r"MUJOCO_GL=glfw .*set MUJOCO_GL=egl, which works"):
        _env().physics.render(48, 64)
    # MUJOCO_GL changed after dm_control read it: say so, not what to install
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.raises(gl.GLBackendError, match=r"imported with MUJOCO_GL=glfw.*MUJOCO_GL=osmesa"):
        _env().physics.render(48, 64)


def _osmesa_missing() -> bool:
    code = (
        "import os; os.environ['PYOPENGL_PLATFORM'] = 'osmesa'; from OpenGL import osmesa; "
        "assert bool(osmesa.OSMesaCreateContextExt)"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True).returncode != 0


@pytest.mark.skipif(not _osmesa_missing(), reason="OSMesa is installed here: it renders")
@pytest.mark.parametrize("how", ["physics", "gym"])
def test_mujoco_gl_osmesa_without_osmesa_renders_nothing_in_one_line(how):
    code = textwrap.dedent(f"""
        import numpy as np
        from mjlos import tasks
        from mjlos.errors import InputError
        import mjlos.tasks.gym as g
        try:
            if {how!r} == "physics":
                env = tasks.load("recon_sparse_kinematic", seed=0)
                env.reset()
                env.physics.render(48, 64)
            else:
                env = g.make("recon_sparse_kinematic", seed=0, render_mode="rgb_array")
                env.reset(seed=0)
                env.render()
        except InputError as e:
            print("error:", e)
    """)
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    env.pop("PYOPENGL_PLATFORM", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stdout
    assert "MUJOCO_GL=osmesa" in lines[0] and "libosmesa6" in lines[0], lines[0]
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr
