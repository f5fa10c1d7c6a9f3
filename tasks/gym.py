"""A Gymnasium view of the mjlos tasks, through Farama's dm_control converter (``shimmy``).

Importing this module registers one id per single-link task of the registry
(:mod:`mjlos.tasks.registry`), ``mjlos/<task name>-v0``, the levels included::

    import gymnasium, mjlos.tasks.gym
    env = gymnasium.make("mjlos/level1_kinematic-v0", seed=3, normalize_actions=True)
    obs, info = env.reset(seed=7)  # world 7 of the task (fixed_world=True: world 3 always)
    env = gymnasium.make("mjlos/recon_dense_kinematic-v0", new_world_per_episode=True)

Observations are a ``gymnasium.spaces.Dict`` of the task's named arrays (``flatten=True``: one
``Box``; ``camera="uav_view"`` adds an image); actions the ``[v_u (3), v_v (2)]`` box in m/s
(``±v_max_u``, ``±v_max_v`` per axis), each vehicle's speed limited to its ``v_max`` on top;
``normalize_actions=True`` makes it the box ``[-1, 1]^5`` (±1 the same bounds, the speed limit
still applied). Keyword arguments reach :func:`mjlos.tasks.load`. ``info`` carries ``cost``
(1.0 when any cause costs, else 0.0, as safety-gymnasium users expect) and the causes apart,
``cost_contact`` (a vehicle–obstacle contact during the step), ``cost_los_blocked`` (the ray
finds LOS blocked) and ``cost_separation`` (the UAV within ``min_separation`` of the rover),
with ``los_ray_clear``, ``contact``, ``world_seed`` and ``action_limited`` (the step's action
was faster than a speed limit and was scaled back onto it); ``safety=True`` returns
``obs, reward, cost, terminated, truncated, info`` from ``step``.
``step()`` after ``terminated`` or ``truncated`` raises :class:`ResetNeeded` (no silent
auto-reset); any call after ``close()`` raises too. The spec's ``max_episode_steps`` is the
task's limit (4000, Section 3.3; the city's 10 000): ``gymnasium.make(id,
max_episode_steps=N)`` truncates at N through Gymnasium's ``TimeLimit``, ``max_steps=N``
through the task itself; either ends with ``truncated``. ``render_mode="human"`` shows the
scene in MuJoCo's passive viewer (a display is needed), the LOS segment drawn in.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable
from typing import ClassVar

import gymnasium
import numpy as np
from shimmy import DmControlCompatibilityV0

from mjlos import checks
from mjlos.core.world import World
from mjlos.errors import InputError
from mjlos.sim import gl
from mjlos.tasks import ALL_TASKS, load
from mjlos.tasks.reconnaissance import COST_CAUSES
from mjlos.tasks.registry import REGISTRY

__all__ = ["GYM_IDS", "INFO_KEYS", "GymEnvironment", "ResetNeeded", "SafetyGymEnvironment",
           "make"]  # fmt: skip

HUMAN_CAMERA = "chase"  # the camera the human window starts in (render_kwargs camera_id: another)
WINDOW_HEIGHT_PX = 720  # the height the human window's markers and LOS line are sized for
# the keys of every step's and reset's info, in order (GymEnvironment.step_packed: their values)
INFO_KEYS = ("timestep.discount", "timestep.step_type", "cost",
             *(f"cost_{cause}" for cause in COST_CAUSES), "los_ray_clear", "contact",
             "world_seed", "action_limited")  # fmt: skip


class ResetNeeded(gymnasium.error.ResetNeeded, InputError):
    """``step()`` with no episode running: call ``reset()`` first."""


class GymEnvironment(DmControlCompatibilityV0):
    """shimmy's converter with the episode's end enforced, the task's safety signals in
    ``info``, ``reset(seed=k)`` on world ``world_fn(k)`` (when given) and ``render_mode``
    ``"human"`` in MuJoCo's own passive viewer with the task drawn in."""

    metadata: ClassVar[dict] = {
        **DmControlCompatibilityV0.metadata,
        "render_modes": ["human", "rgb_array"],
    }

    def __init__(self, env, render_mode: str | None = None, render_kwargs: dict | None = None,
                 world_fn: Callable[[int], World] | None = None, flatten: bool = False):  # fmt: skip
        # set first: shimmy forwards unknown attributes to the dm_env environment
        self._running = False
        self._closed = False
        self._world_fn = world_fn
        self._window = None
        if render_mode not in (None, "human", "rgb_array"):
            raise InputError(
                f"render_mode: expected None, 'human' or 'rgb_array', got {render_mode!r}"
            )
        if render_mode == "human" and not display_available():
            raise InputError(
                "render_mode='human': no display (DISPLAY or WAYLAND_DISPLAY is not set); "
                "use render_mode='rgb_array', or run under a display (e.g. xvfb-run)"
            )
        # shimmy's own "human" is Gymnasium's window without the task drawn: ours is below
        super().__init__(env, render_mode=None if render_mode == "human" else render_mode,
                         render_kwargs=render_kwargs)  # fmt: skip
        self.render_mode = render_mode
        if not display_available():  # what this machine can show (Gymnasium's checker asks)
            self.metadata = {**self.metadata, "render_modes": ["rgb_array"]}
        self._dict_space = self.observation_space
        if flatten:  # one Box: the Dict space's keys (alphabetical), as FlattenObservation
            self.observation_space = gymnasium.spaces.flatten_space(self._dict_space)
        self._flatten = flatten
        self._flat = self.packed if flatten else None  # (size, index) where it packs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; with a ``world_fn`` (the default of :func:`make`) ``seed=k``
        plays its world ``k`` (recompiled when it changes, ≈ 50 ms)."""
        if self._flat is not None:  # the flat Box taken from the packed vector
            size, index = self._flat
            ts = self._reset(seed, options, np.empty(size))
            return ts.observation[index], self._info(ts)
        ts = self._reset(seed, options, None)
        return self._obs(dict(ts.observation)), self._info(ts)

    def reset_packed(self, out: np.ndarray, *, seed: int | None = None,
                     options: dict | None = None) -> tuple:  # fmt: skip
        """:meth:`reset` with the observation packed into ``out`` (:attr:`packed`); the info's
        values, in :data:`INFO_KEYS`' order (the vector environments batch them)."""
        return self._info_values(self._reset(seed, options, out))

    def _reset(self, seed, options, out):
        self._check_open("reset")
        seed = None if seed is None else checks.task_seed(seed)
        task = self._env.task
        if self._world_fn is not None and seed is not None and seed != task.world_seed:
            self._close_window()  # the viewer holds the old model
            self._env.use_world(self._world_fn(seed), seed)
        gymnasium.Env.reset(self, seed=seed)  # shimmy's reset, without its "human" window
        if seed is not None:
            self.np_random = np.random.RandomState(seed=seed)
        ts = self._env.reset() if out is None else self._env.reset_into(out)
        self._running = True
        if self.render_mode == "human":
            self.render()
        return ts

    def step(self, action):
        if self._flat is not None:
            size, index = self._flat
            ts, terminated, truncated = self._step(action, np.empty(size))
            obs = ts.observation[index]
        else:
            ts, terminated, truncated = self._step(action, None)
            obs = self._obs(dict(ts.observation))
        return obs, _reward(ts), terminated, truncated, self._info(ts)

    def step_packed(self, action, out: np.ndarray) -> tuple:
        """:meth:`step` with the observation packed into ``out`` (:attr:`packed`): the reward,
        ``terminated``, ``truncated`` and the info's values, in :data:`INFO_KEYS`' order."""
        ts, terminated, truncated = self._step(action, out)
        return _reward(ts), terminated, truncated, self._info_values(ts)

    def _step(self, action, out):
        """The step's time step, ``terminated`` and ``truncated``: shimmy's
        ``dm_env_step2gym_step`` (truncated where a ``LAST`` step's discount is above 0)
        without its per-key conversions of the observation (a quarter of a step's cost), which
        the mjlos tasks make new float64 arrays already."""
        self._check_open("step")
        if not self._running:
            raise ResetNeeded(
                "step(): the episode has ended (terminated or truncated) or never began; "
                "call reset() first"
            )
        env = self._env
        ts = env.step(action) if out is None else env.step_into(action, out)
        terminated = truncated = False
        if ts.last():
            truncated = ts.discount > 0
            terminated = not truncated
        self._running = not (terminated or truncated)
        if self.render_mode == "human":
            self.render()
        return ts, terminated, truncated

    @property
    def packed(self) -> tuple[int, np.ndarray | dict[str, tuple[int, tuple]]] | None:
        """How :meth:`step_packed` and :meth:`reset_packed` pack the observation: the packed
        vector's length, and where the observation lies in it (with ``flatten``, the packed
        index of each entry of the flat ``Box``; else ``{name: (offset, shape)}`` of the
        Dict's keys); None where the observation has an image (``camera``), which is not
        packed."""
        task = self._env.task
        if task.camera is not None:
            return None
        layout = {name: task.packed_layout[name] for name in self._dict_space.keys()}
        if not self._flatten:
            return task.packed_size, layout
        index = [np.arange(a, a + math.prod(shape)) for a, shape in layout.values()]
        return task.packed_size, np.concatenate(index)

    def render(self):
        """``rgb_array``: the frame (``render_kwargs``: height, width, camera_id), the task
        drawn in; ``human``: shows the scene in MuJoCo's viewer window (needs a display) and
        returns None."""
        self._check_open("render")
        if self.render_mode != "human":
            gl.check_rendering()
            return super().render()
        import mujoco.viewer

        physics = self._env.physics
        if self._window is None:
            before = set(threading.enumerate())
            self._window = mujoco.viewer.launch_passive(
                physics.model.ptr, physics.data.ptr, show_left_ui=False, show_right_ui=False
            )
            self._window_threads = set(threading.enumerate()) - before
            cam = self.render_kwargs.get("camera_id", HUMAN_CAMERA)
            with self._window.lock():  # a fixed camera of the scene: the free one starts lost
                self._window.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                self._window.cam.fixedcamid = (
                    physics.model.name2id(cam, "camera") if isinstance(cam, str) else cam
                )
        with self._window.lock():
            self._window.user_scn.ngeom = 0
            physics.draw_task(self._window.user_scn, WINDOW_HEIGHT_PX)
        self._window.sync()
        return None

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._running = False
            self._close_window()
            super().close()

    def _close_window(self) -> None:
        if self._window is not None:
            self._window.close()
            for t in self._window_threads:  # its GUI thread ends before GLFW is shut down
                t.join(timeout=10.0)
            self._window = None

    def _obs(self, obs: dict):
        if not self._flatten:
            return obs
        # gymnasium.spaces.flatten of the Dict space (a uint8 image is upcast, as flatten_space)
        return np.concatenate([obs[k].ravel() for k in self._dict_space.keys()])

    def _info(self, ts) -> dict:
        return dict(zip(INFO_KEYS, self._info_values(ts)))

    def _info_values(self, ts) -> tuple:
        """The info of time step ``ts``, its values in :data:`INFO_KEYS`' order."""
        task = self._env.task
        return (ts.discount, ts.step_type, task.cost, *task.cost_values, bool(task.ray_clear),
                bool(task.contact), task.world_seed, bool(task.action_limited))  # fmt: skip

    def _check_open(self, what: str) -> None:
        if self._closed:
            raise InputError(f"{what}(): the environment is closed; make a new one")


def display_available() -> bool:
    """Whether a window can open: a display is named (X11's ``DISPLAY``, Wayland's)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _reward(ts) -> float:
    return 0 if ts.reward is None else ts.reward


class SafetyGymEnvironment(gymnasium.Wrapper):
    """safety-gymnasium's step: ``obs, reward, cost, terminated, truncated, info`` (the cost
    as in ``info["cost"]``)."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, info["cost"], terminated, truncated, info


def make(
    name: str,
    seed: int | None = None,
    render_mode: str | None = None,
    flatten: bool = False,
    safety: bool = False,
    **overrides,
) -> gymnasium.Env:
    """The named task (:data:`mjlos.tasks.registry.REGISTRY`) as a Gymnasium environment.

    ``render_mode`` ``"rgb_array"`` renders offscreen, ``"human"`` in a window. ``reset(seed=k)``
    plays the task's world ``k``, unless ``fixed_world=True`` (the world of ``seed`` for every
    episode), ``world=`` or ``new_world_per_episode=True``. ``flatten=True`` gives one ``Box``
    observation (``gymnasium.spaces.flatten`` of the Dict space, its keys in alphabetical order); ``safety=True``
    returns safety-gymnasium's six-tuple from ``step``. Other keywords reach
    :func:`mjlos.tasks.load` (``normalize_actions=True``, ``camera="uav_view"``, ...)."""
    for field, value in (("fixed_world", overrides.get("fixed_world", False)),
                         ("flatten", flatten), ("safety", safety)):  # fmt: skip
        if not isinstance(value, bool):
            raise InputError(f"{field}: expected True or False, got {value!r}")
    fixed = overrides.pop("fixed_world", False)
    entry = REGISTRY.get(name)
    if entry is None or entry.relays is not None:
        raise InputError(f"task: unknown single-link task {name!r}; see mjlos.tasks.ALL_TASKS")
    by_seed = not fixed and "world" not in overrides and not overrides.get("new_world_per_episode")
    env = GymEnvironment(load(name, seed=seed, **overrides), render_mode=render_mode,
                         world_fn=entry.world if by_seed else None, flatten=flatten)  # fmt: skip
    return SafetyGymEnvironment(env) if safety else env


GYM_IDS = tuple(REGISTRY[name].gym_id for name in ALL_TASKS)

for _name, _id in zip(ALL_TASKS, GYM_IDS):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="mjlos.tasks.gym:make", kwargs={"name": _name},
                           max_episode_steps=REGISTRY[_name].max_steps)  # fmt: skip
