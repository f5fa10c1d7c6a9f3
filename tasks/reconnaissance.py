"""Forward reconnaissance: the UAV scouts ahead of the rover to both goals while keeping LOS.

By default one world per task instance, fixed by its seed: ``initialize_episode`` restores the
start keyframe of the compiled model instead of recompiling (a reset costs a ``mj_forward``, not
a compile). With a ``world_sampler`` the task draws a new world every episode from its own
random state (:meth:`Reconnaissance.initialize_episode_mjcf`, dm_control's composer pattern),
and :class:`mjlos.tasks.environment.Environment` recompiles the physics for it.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable

import numpy as np
from dm_control.suite import base
from dm_env import specs

from mjlos import checks
from mjlos.core.config import ControllerConfig
from mjlos.core.geometry import nearest_rows
from mjlos.core.jit import njit
from mjlos.core.los import Assessor, assess_checked
from mjlos.core.scenarios import Scene
from mjlos.core.world import World
from mjlos.errors import InputError
from mjlos.sim.physics import LOSPhysics

__all__ = ["CAMERAS", "COST_CAUSES", "MIN_SEPARATION", "OBS_BOUNDS", "REWARDS",
           "SPEED_TOLERANCE", "Reconnaissance", "action_array", "bounded_spec",
           "limit_speed", "packed_layout"]  # fmt: skip

# Relative excess over v_max let through untouched: the controllers saturate at v_max, and their
# rounding (measured: 2e-14 at most, every method) must not change a bit of what they command.
SPEED_TOLERANCE = 1e-9
_AXES = ("v_u x", "v_u y", "v_u z", "v_v x", "v_v y")
CAMERAS = ("overview", "uav_view", "chase")  # the scene's cameras (mjlos.sim.mjcf)
COST_CAUSES = ("contact", "los_blocked", "separation")
REWARDS = ("proximity", "progress")  # the task's rewards (Reconnaissance.get_reward)
PROGRESS_SCALE = 100.0  # "progress": a whole journey with LOS earns about this much ...
REACH_BONUS = 10.0  # ... and reaching both goals this once
MIN_SEPARATION = 2.0  # m: the UAV closer than this to the rover's reference point costs


def _shown(value, limit: int = 120) -> str:
    """``value`` for a message: small arrays as lists, one line, at most ``limit`` characters."""
    if isinstance(value, np.ndarray) and value.size <= 10:
        value = value.tolist()
    text = repr(value).replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def action_array(action) -> np.ndarray:
    """``action`` as a float64 ``(5,)`` array of finite numbers, or an
    :class:`~mjlos.errors.InputError` naming the entry and the value."""
    what = "action: expected 5 finite numbers [v_u (3), v_v planar (2)]"
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError):  # ragged nesting
        raise InputError(f"{what}, got {_shown(action)}") from None
    if raw.dtype.kind not in "iuf":  # strings, None, dicts, complex, bool
        raise InputError(f"{what}, got {_shown(action)}")
    if raw.shape != (5,):
        shown = _shown(action if raw.size <= 10 else raw)
        raise InputError(f"{what} of shape (5,), got shape {raw.shape}: {shown}")
    a = raw if raw.dtype == np.float64 else raw.astype(np.float64)
    values = a.tolist()  # Python floats: checked an order of magnitude faster than numpy's
    if not all(map(math.isfinite, values)):
        i = next(i for i, x in enumerate(values) if not math.isfinite(x))
        raise InputError(f"{what}, got {values[i]!r} at action[{i}] ({_AXES[i]})")
    return a


def limit_speed(v: np.ndarray, v_max: float) -> tuple[np.ndarray, bool]:
    """``v`` scaled back along its direction onto the norm ``v_max`` if faster by more than
    :data:`SPEED_TOLERANCE` (then clipped to ``±v_max`` per axis against rounding), else ``v``
    itself; and whether it was limited."""
    speed = math.hypot(*v.tolist())  # no overflow for finite entries, unlike np.linalg.norm
    if speed <= v_max * (1.0 + SPEED_TOLERANCE):
        return v, False
    return np.clip(v / speed * v_max, -v_max, v_max), True


# The scalars of one step's observation vector, then the nearest-obstacle rows of both vehicles.
_PHI_BAR, _DELTA_MIN, _DIST_U, _DIST_V, _YAW, _RAY, _CONTACT, _COST, _N_SCALARS = range(9)
# After them in the packed observation (Reconnaissance.observe_into): the vectors, 3 numbers each.
_VECTORS = ("uav_position", "uav_velocity", "rover_position", "rover_velocity", "goal_uav",
            "goal_ugv")  # fmt: skip


@njit
def _observe(x_u, x_v, tab, params, dmin, w, plain, goals, out) -> int:
    """The numbers of one observation into ``out``: the LOS assessment (its status returned),
    both distances to the goals, and the ``k`` nearest obstacles of each vehicle."""
    status, los = assess_checked(x_u, x_v, tab, params, dmin, w)
    out[_PHI_BAR] = los.phi_bar
    out[_DELTA_MIN] = min(los.delta_los_min, 1e3)
    out[_DIST_U] = math.sqrt(
        (x_u[0] - goals[0]) ** 2 + (x_u[1] - goals[1]) ** 2 + (x_u[2] - goals[2]) ** 2
    )
    out[_DIST_V] = math.sqrt(
        (x_v[0] - goals[3]) ** 2 + (x_v[1] - goals[4]) ** 2 + (x_v[2] - goals[5]) ** 2
    )
    k = (out.shape[0] - _N_SCALARS) // 10
    if k:
        nearest_rows(plain, x_u, False, out[_N_SCALARS : _N_SCALARS + 5 * k].reshape(k, 5))
        nearest_rows(plain, x_v, True, out[_N_SCALARS + 5 * k :].reshape(k, 5))
    return status


_OBS_SHAPES = (
    ("uav_position", (3,)),
    ("uav_velocity", (3,)),
    ("rover_position", (3,)),
    ("rover_velocity", (3,)),
    ("rover_heading", (1,)),
    ("goal_uav", (3,)),
    ("goal_ugv", (3,)),
    ("los_phi_bar", (1,)),
    ("los_delta_min", (1,)),
    ("los_ray_clear", (1,)),
    ("contact", (1,)),
    ("cost", (1,)),
)
# What each observation can be (finite, so that Gymnasium's Box is bounded): a position within
# ten times the largest workspace a scenario may have (±10⁶ m, mjlos.checks), a speed far above
# any vehicle's, Φ̄ and the flags in [0, 1], a heading in [−π, π], Δ_LOS^min capped at 1000 m.
_POSITION, _SPEED = 1e7, 1e3  # m, m/s
OBS_BOUNDS = {
    "position": (-_POSITION, _POSITION), "velocit": (-_SPEED, _SPEED), "goal": (-_POSITION, _POSITION),
    "heading": (-math.pi, math.pi), "phi_bar": (0.0, 1.0), "delta_min": (-_POSITION, 1e3),
    "clear": (0.0, 1.0), "contact": (0.0, 1.0), "cost": (0.0, 1.0), "obstacles": (-_POSITION, _POSITION),
    "separation": (0.0, 1e3),
}  # fmt: skip


def packed_layout(k_nearest: int) -> tuple[dict[str, tuple[int, tuple]], int]:
    """Where each observation lies in the packed vector of :meth:`Reconnaissance.observe_into`:
    ``{name: (offset, shape)}`` in the observation's order (``pixels`` aside), and the vector's
    length."""
    k, n_vals = k_nearest, _N_SCALARS + 10 * k_nearest
    at = {name: (n_vals + 3 * i, (3,)) for i, name in enumerate(_VECTORS)}
    at.update(rover_heading=(_YAW, (1,)), los_phi_bar=(_PHI_BAR, (1,)),
              los_delta_min=(_DELTA_MIN, (1,)), los_ray_clear=(_RAY, (1,)),
              contact=(_CONTACT, (1,)), cost=(_COST, (1,)))  # fmt: skip
    if k:
        at.update(obstacles_near_uav=(_N_SCALARS, (k, 5)),
                  obstacles_near_rover=(_N_SCALARS + 5 * k, (k, 5)))  # fmt: skip
    names = [name for name, _ in _OBS_SHAPES] + (
        ["obstacles_near_uav", "obstacles_near_rover"] if k else []
    )
    return {name: at[name] for name in names}, n_vals + 3 * len(_VECTORS)


def bounded_spec(name: str, shape: tuple) -> specs.BoundedArray:
    """The float64 spec of observation ``name``, bounded by :data:`OBS_BOUNDS` (the entry whose
    key the name contains; ``link_ray_clear`` is a ``clear``)."""
    key = next(k for k in OBS_BOUNDS if k in name)
    lo, hi = OBS_BOUNDS[key]
    return specs.BoundedArray(shape, np.float64, np.full(shape, lo), np.full(shape, hi), name)


class Reconnaissance(base.Task):
    """Action: velocity commands ``[v_u (3), v_v planar (2)]`` m/s within ``±v_max_u`` and
    ``±v_max_v`` per axis (``config``; 4 and 3 m/s by default); with ``normalize_actions=True``
    in ``[-1, 1]`` per axis, ±1 mapping to those bounds. The physical limit is each vehicle's
    speed (the norm of its part): a command faster than its ``v_max`` by more than a relative
    :data:`SPEED_TOLERANCE` is scaled back along its own direction onto ``v_max`` (the spec's
    corner ``[4, 4, 4, 3, 3]`` flies at 4 and 3 m/s, 50 m/s at 4); commands within the limit
    reach the physics bit for bit. ``action_limited`` says whether the last action was limited.
    An action that is not 5 finite numbers raises :class:`~mjlos.errors.InputError`.

    Observations (an ``OrderedDict`` of float64 arrays, views of one new vector each step, which
    :meth:`observe_into` fills): both vehicles' positions and
    velocities, the rover's heading, both goals, the LOS assessment (Φ̄, Δ_LOS^min, with the LOS
    parameters of ``config``, whatever policy runs), the ray's verdict, the contact flag (a
    vehicle touched an obstacle during the step), the safety ``cost`` (1 when any of
    :attr:`costs` is: a contact during the step, LOS blocked by the ray, the UAV within
    ``min_separation`` of the rover; at a reset no contact counts), the ``k_nearest`` obstacles
    relative to each vehicle, and with ``camera`` the image ``pixels`` of that camera. With
    ``position_noise`` the two positions are observed with Gaussian noise of that std per axis
    (from the task's random state; the rover's z stays 0), everything else is the truth; with
    ``drive_scene`` the task moves its world's appearing and moving obstacles itself. Reward in
    [0, 1]: the mean progress of the two vehicles towards their goals, given only while the ray
    sees LOS.

    ``world_sampler(seed) -> World``: draw a new world at every episode (see
    :meth:`initialize_episode_mjcf`); ``world`` is then only the first one compiled.
    """

    def __init__(
        self,
        world: World,
        config: ControllerConfig | None = None,
        goal_tol: float = 1.0,
        stop_on_collision: bool = False,
        k_nearest: int = 5,
        random=None,
        world_sampler: Callable[[int], World] | None = None,
        normalize_actions: bool = False,
        drive_scene: bool = False,
        position_noise: float = 0.0,
        min_separation: float = MIN_SEPARATION,
        camera: str | None = None,
        camera_size: int = 64,
        reward: str = "proximity",
    ):
        if reward not in REWARDS:
            raise InputError(f"reward: expected one of {', '.join(REWARDS)}, got {reward!r}")
        if camera is not None and camera not in CAMERAS:
            raise InputError(
                f"camera: expected None or one of {', '.join(CAMERAS)}, got {camera!r}"
            )
        if (
            isinstance(camera_size, bool)
            or not isinstance(camera_size, int)
            or not 16 <= camera_size <= 1024
        ):
            raise InputError(f"camera_size: expected an integer in [16, 1024], got {camera_size!r}")
        if not isinstance(drive_scene, bool):
            raise InputError(f"drive_scene: expected True or False, got {drive_scene!r}")
        if not isinstance(normalize_actions, bool):
            raise InputError(
                f"normalize_actions: expected True or False, got {normalize_actions!r}"
            )
        checks.goal_tol(goal_tol)
        if (
            isinstance(k_nearest, bool)
            or not isinstance(k_nearest, int)
            or not 0 <= k_nearest <= 64
        ):
            raise InputError(f"k_nearest: expected an integer in [0, 64], got {k_nearest!r}")
        if world_sampler is not None and not callable(world_sampler):
            raise InputError(f"world_sampler: expected a function of a seed, got {world_sampler!r}")
        super().__init__(random=random)
        self.config = config if config is not None else ControllerConfig()
        self.goal_tol = float(goal_tol)
        self.stop_on_collision = bool(stop_on_collision)
        self.k_nearest = k_nearest
        self.packed_layout, self.packed_size = packed_layout(k_nearest)
        self._views = [(name, slice(a, a + math.prod(shape)), shape if len(shape) > 1 else None)
                       for name, (a, shape) in self.packed_layout.items()]  # fmt: skip
        self.world_sampler = world_sampler
        self.normalize_actions = normalize_actions
        self.drive_scene = drive_scene
        self.position_noise = checks.noise(position_noise, "position_noise")
        self.scene = None  # the obstacles' state when the task drives them (drive_scene)
        self.min_separation = checks.distance(min_separation, "min_separation")
        self.camera, self.camera_size = camera, camera_size
        self.reward = reward
        self._potential = 1.0  # "progress": the journey's share left at the last step
        self.action_limited = False  # the last action was beyond a speed limit, and scaled back
        self.world_seed = world.seed  # the seed of the current world (drawn ones included)
        self._set_world(world)
        self.contact_steps = 0  # control steps with a vehicle-obstacle contact since the reset
        self.contact = False  # a contact during the last control step
        self._vals = np.empty(_N_SCALARS + 10 * k_nearest)  # the step's numbers (_observe)

    def _set_world(self, world: World) -> None:
        """Everything the task derives from its world."""
        self.world = world
        self._assessor = Assessor(world.obstacles, self.config)
        self._table = world.obstacles.table()
        self._goals = np.concatenate([world.goal_u, world.goal_v])
        self._d0 = (
            max(float(np.linalg.norm(world.start_u - world.goal_u)), 1e-9),
            max(float(np.linalg.norm(world.start_v - world.goal_v)), 1e-9),
        )

    def use_world(self, world: World, seed: int | None = None) -> None:
        """Play ``world`` from now on (:meth:`mjlos.tasks.environment.Environment.use_world`
        recompiles the physics for it)."""
        if not isinstance(world, World):
            raise InputError(f"world: expected a World, got {type(world).__name__}")
        world.validate(0.0)
        self.world_seed = seed
        self._set_world(world)

    def initialize_episode_mjcf(self, random_state: np.random.RandomState) -> World:
        """Draw this episode's world: ``world_sampler(seed)`` for a seed drawn from
        ``random_state`` (the task's own, so a seeded reset selects the world); the caller
        compiles it. Without a sampler, the current world."""
        if self.world_sampler is None:
            return self.world
        seed = int(random_state.randint(0, 2**31 - 1))
        world = self.world_sampler(seed)
        if not isinstance(world, World):
            raise InputError(f"world_sampler: expected a World, got {type(world).__name__}")
        world.validate(0.0)
        self.world_seed = seed
        self._set_world(world)
        return world

    # --- dm_control.rl.control.Task ----------------------------------------------------------
    def action_spec(self, physics: LOSPhysics) -> specs.BoundedArray:
        """``[v_u (3), v_v planar (2)]`` m/s within ``±v_max_u``, ``±v_max_v`` per axis (the
        speed limits of ``config``), or ``[-1, 1]`` with ``normalize_actions`` (±1 maps to those
        bounds). Besides the box, each vehicle's speed (the norm of its part) is limited to its
        ``v_max``: a faster action is scaled back onto it, see :meth:`before_step`."""
        if self.normalize_actions:
            return specs.BoundedArray(
                shape=(5,), dtype=np.float64, minimum=np.full(5, -1.0), maximum=np.ones(5),
                name="normalized_velocity_command",
            )  # fmt: skip
        vu, vv = self.speed_limits
        return specs.BoundedArray(
            shape=(5,),
            dtype=np.float64,
            minimum=[-vu, -vu, -vu, -vv, -vv],
            maximum=[vu, vu, vu, vv, vv],
            name="velocity_command",
        )

    @property
    def speed_limits(self) -> tuple[float, float]:
        """``(v_max_u, v_max_v)`` [m/s]: the fastest the UAV (3-D) and the rover (planar) are
        commanded, whatever the action."""
        return self.config.v_max_u, self.config.v_max_v

    def observation_spec(self, physics: LOSPhysics) -> collections.OrderedDict:
        """Names, shapes and dtypes of :meth:`get_observation` (all float64)."""
        shapes = dict(_OBS_SHAPES)
        if self.k_nearest:
            shapes.update(
                obstacles_near_uav=(self.k_nearest, 5), obstacles_near_rover=(self.k_nearest, 5)
            )
        out = collections.OrderedDict((k, bounded_spec(k, v)) for k, v in shapes.items())
        if self.camera is not None:
            n = self.camera_size
            out["pixels"] = specs.BoundedArray((n, n, 3), np.uint8, 0, 255, "pixels")
        return out

    def set_obstacles(self, obstacles) -> None:
        """The obstacles as they are now (some appeared or moved: :class:`mjlos.core.scenarios.Scene`,
        placed in the physics by the plant): the next observation's LOS assessment and nearest
        obstacles are of these. A reset goes back to the world's."""
        self._assessor.set_obstacles(obstacles)
        self._table = obstacles.table()

    def initialize_episode(self, physics: LOSPhysics) -> None:
        if self._assessor.obstacles is not self.world.obstacles:
            self.set_obstacles(self.world.obstacles)
        physics.reset_to_start()
        self.contact_steps = 0
        self.contact = False
        self.scene = None
        if self.drive_scene and self.world.dynamic:
            self.scene = Scene(self.world)
            self._move_obstacles(physics)
        self._assess(physics)
        self._potential = self._share_left()
        super().initialize_episode(physics)

    def before_step(self, action, physics: LOSPhysics) -> None:
        """Check the action (5 finite numbers), map it from ``[-1, 1]`` if normalised, limit
        each vehicle's speed to its ``v_max`` and hold the commands in the physics."""
        a = action_array(action)
        vu, vv = self.speed_limits
        unit = self.normalize_actions  # limit in the action's own units: no overflow from 1e308
        u, lim_u = limit_speed(a[:3], 1.0 if unit else vu)
        v, lim_v = limit_speed(a[3:5], 1.0 if unit else vv)
        if unit:
            u, v = u * vu, v * vv
        self.action_limited = lim_u or lim_v
        physics.set_command(u, v)

    def after_step(self, physics: LOSPhysics) -> None:
        self.contact = physics.contact_substeps() > 0
        self.contact_steps += self.contact
        if self.scene is not None:
            self._move_obstacles(physics)
        self._assess(physics)

    def _move_obstacles(self, physics: LOSPhysics) -> None:
        """With ``drive_scene``: the world's appearing and moving obstacles where they are at the
        physics' time, in the physics (the ray, the contacts) and in the observation."""
        scene = self.scene
        if scene.update(physics.data.time, physics.uav_position(), physics.rover_position()):
            physics.set_obstacles(scene)
            self.set_obstacles(scene.obstacles)

    def _assess(self, physics: LOSPhysics) -> None:
        """Everything the observation, reward and termination need, once per step: one
        compiled call (the LOS assessment, both goal distances, the nearest obstacles) and one
        ``mj_ray``."""
        x_u, x_v = physics.uav_position(), physics.rover_position()
        self._x = (x_u, x_v)
        vals = self._vals
        a = self._assessor
        if _observe(x_u, x_v, *a.compiled_args, self._table, self._goals, vals):
            a.update(x_u, x_v)  # raises the InputError naming the non-finite position
        self._ray_clear = physics.los_ray()
        self._too_close = math.dist(x_u.tolist(), x_v.tolist()) < self.min_separation
        # the costs' causes this step, in COST_CAUSES' order (the contact is the step's own)
        self._causes = (self.contact, not self._ray_clear, self._too_close)

    def observe_into(self, physics: LOSPhysics, out: np.ndarray) -> None:
        """The observation's numbers (``pixels`` aside) into the float64 vector ``out`` of
        length :attr:`packed_size`, each where :attr:`packed_layout` says: what
        :meth:`get_observation` returns, without the dict (the vector environments' step)."""
        x_u, x_v = self._x
        v = self._vals
        v[_YAW] = physics.rover_yaw()
        v[_RAY] = float(self._ray_clear)
        v[_CONTACT] = float(self.contact)
        v[_COST] = self.cost
        n = len(v)
        out[:n] = v
        if self.position_noise:  # what a noisy localisation reports (the rover's z stays 0)
            e = self.random.normal(0.0, self.position_noise, size=(2, 3))
            x_u, x_v = x_u + e[0], x_v + e[1] * (1.0, 1.0, 0.0)
        # the vectors in _VECTORS' order, as packed_layout places them
        out[n : n + 3] = x_u
        out[n + 3 : n + 6] = physics.uav_velocity()
        out[n + 6 : n + 9] = x_v
        out[n + 9 : n + 12] = physics.rover_velocity()
        out[n + 12 : n + 18] = self._goals

    def get_observation(self, physics: LOSPhysics) -> collections.OrderedDict:
        """The observation: views of a new packed vector (:meth:`observe_into`), which they
        share with nothing else, and with ``camera`` the image ``pixels``."""
        packed = np.empty(self.packed_size)
        self.observe_into(physics, packed)
        obs = collections.OrderedDict()
        for name, part, shape in self._views:
            obs[name] = packed[part] if shape is None else packed[part].reshape(shape)
        if self.camera is not None:  # what the camera sees: the bare scene, no task drawn in
            n = self.camera_size
            obs["pixels"] = physics.render(n, n, camera_id=self.camera, draw_task=False)
        return obs

    def nearest_obstacles(self, x: np.ndarray, planar: bool) -> np.ndarray:
        """``(k, 5)``: rows ``[dx, dy, dz_base, radius, height]`` of the k closest obstacles (by the
        UAV's signed distance, or the rover's horizontal one), zero rows when the world has fewer."""
        out = np.zeros((self.k_nearest, 5))
        nearest_rows(self._table, np.asarray(x, dtype=float), planar, out)
        return out

    @property
    def cost(self) -> float:
        """The safety cost of the current step: 1.0 if any of :attr:`costs` is, else 0.0."""
        return float(any(self._causes))

    @property
    def costs(self) -> dict[str, float]:
        """The cost of the current step by cause (:data:`COST_CAUSES`), each 0.0 or 1.0: a
        vehicle touched an obstacle during the step, the ray finds LOS blocked now, the UAV is
        closer than ``min_separation`` to the rover's reference point."""
        return dict(zip(COST_CAUSES, self.cost_values))

    @property
    def cost_values(self) -> tuple[float, ...]:
        """:attr:`costs`' values, in :data:`COST_CAUSES`' order."""
        c, ray, near = self._causes
        return float(c), float(ray), float(near)

    @property
    def ray_clear(self) -> bool:
        """The ``mj_ray`` LOS verdict at the current step."""
        return self._ray_clear

    def distances_to_goals(self) -> tuple[float, float]:
        """UAV and UGV distances to their final goals [m] at the current step."""
        return self._vals[_DIST_U], self._vals[_DIST_V]

    def reached(self) -> bool:
        du, dv = self.distances_to_goals()
        return du <= self.goal_tol and dv <= self.goal_tol

    def _share_left(self) -> float:
        """``φ = ½ (d_u / d_u0 + d_v / d_v0)``: the share of the journey still to go (1 at the
        start, 0 at both goals)."""
        du, dv = self.distances_to_goals()
        return 0.5 * (du / self._d0[0] + dv / self._d0[1])

    def get_reward(self, physics: LOSPhysics) -> float:
        """``"proximity"`` (the default): ``clip(1 − φ, 0, 1)`` while the ray sees LOS, else 0;
        every step near the goals pays, so a learner may hover there rather than end the
        episode. ``"progress"``: ``PROGRESS_SCALE (φ_prev − φ)`` while the ray sees LOS, else
        0, and ``REACH_BONUS`` on the step both goals are reached: only headway pays, the
        whole journey with LOS about ``PROGRESS_SCALE + REACH_BONUS``, hovering nothing."""
        phi = self._share_left()
        if self.reward == "progress":
            step, self._potential = self._potential - phi, phi
            r = PROGRESS_SCALE * step if self._ray_clear else 0.0
            return float(r + (REACH_BONUS if self.reached() else 0.0))
        if not self._ray_clear:
            return 0.0
        return float(min(max(1.0 - phi, 0.0), 1.0))

    def get_termination(self, physics: LOSPhysics):
        if self.reached():
            return 0.0
        if self.stop_on_collision and self.contact_steps:
            return 0.0
        return None
