"""MuJoCo plants for :func:`mjlos.experiments.episode.run_episode`, and a dm_control-style policy adapter.

- :class:`TaskPlant`: the dm_control environment of :mod:`mjlos.tasks` (observation, reward,
  termination, time limit), the way an RL user meets it.
- :class:`PhysicsPlant`: the bare :class:`~mjlos.sim.physics.LOSPhysics`, commands held for the control
  period, one ``mj_ray`` per step: the floor under the task (``mjlos bench`` compares the two).

Both record per step the ray's verdict (``los_ray``), whether a vehicle touched an obstacle
during the step that led there (``contact``), the full ``qpos`` and both vehicles' velocities
(``uav_velocity``, ``rover_velocity``: what they made of the last command); their summary counts the
contact steps and the time spent advancing the plant (``plant_time_s``: the physics, and for
the task plant everything ``env.step`` does).
"""

from __future__ import annotations

import time

import numpy as np

from mjlos.sim.physics import LOSPhysics

__all__ = ["ChainPlant", "ControllerPolicy", "PhysicsPlant", "TaskPlant"]


class _MuJoCoPlant:
    def _columns(self, physics: LOSPhysics) -> dict:
        return {
            "los_ray": (np.bool_, ()),
            "contact": (np.bool_, ()),
            "qpos": (np.float64, (physics.model.nq,)),
            "uav_velocity": (np.float64, (3,)),
            "rover_velocity": (np.float64, (3,)),
        }

    def summary(self) -> dict:
        return {
            "collisions_contact": self.contact_steps,
            "contact_first": self.first_contact,
            "plant_time_s": self.plant_time,
        }

    def _note_contact(self, physics: LOSPhysics, touched: bool) -> None:
        self.contact = touched
        if touched:
            self.contact_steps += 1
            if self.first_contact is None:
                who, i = (physics.obstacle_contacts() or [("?", -1)])[0]
                self.first_contact = {
                    "time_s": float(physics.data.time),
                    "vehicle": who,
                    "obstacle": i,
                }

    def set_obstacles(self, scene) -> None:
        """Obstacles appeared or moved (:class:`mjlos.core.scenarios.Scene`): place them in the
        physics; the ray is then cast against them."""
        self._physics().set_obstacles(scene)
        self.scene = scene

    def _reset_counters(self) -> None:
        self.scene = None
        self.contact = False
        self.contact_steps = 0
        self.first_contact = None
        self.plant_time = 0.0


class TaskPlant(_MuJoCoPlant):
    """The dm_control environment ``env`` (a :mod:`mjlos.tasks` one) as a plant."""

    def __init__(self, env):
        self.env = env
        self.dt = float(env.control_timestep())
        self.columns = {**self._columns(env.physics), "reward": (np.float64, ())}

    def _physics(self) -> LOSPhysics:
        return self.env.physics

    def set_obstacles(self, scene) -> None:
        """As the bare physics, and the task's observation follows the new set too."""
        super().set_obstacles(scene)
        self.env.task.set_obstacles(scene.obstacles)

    def reset(self):
        self._reset_counters()
        self._ts = self.env.reset()
        return self._positions()

    def _positions(self):
        o = self._ts.observation
        return o["uav_position"], o["rover_position"]

    def apply(self, v_u, v_v):
        t0 = time.perf_counter()
        self._ts = self.env.step(np.array([v_u[0], v_u[1], v_u[2], v_v[0], v_v[1]]))
        self.plant_time += time.perf_counter() - t0
        self._note_contact(self.env.physics, self.env.task.contact)
        return self._positions()

    def extras(self) -> dict:
        ts = self._ts
        # with moving obstacles the observation's ray is from before they moved: cast it again
        los = (
            ts.observation["los_ray_clear"][0] if self.scene is None else self.env.physics.los_ray()
        )
        return {
            "los_ray": bool(los),
            "contact": self.contact,
            "qpos": self.env.physics.data.qpos,
            "uav_velocity": ts.observation["uav_velocity"],
            "rover_velocity": ts.observation["rover_velocity"],
            "reward": 0.0 if ts.reward is None else float(ts.reward),
        }

    def done(self) -> bool:
        return self._ts.last()


class PhysicsPlant(_MuJoCoPlant):
    """The bare physics: no task, no observation; commands held for ``dt``."""

    def __init__(self, physics: LOSPhysics, dt: float):
        self.physics = physics
        self.dt = float(dt)
        self.n_sub = max(1, round(self.dt / physics.model.opt.timestep))
        self.columns = self._columns(physics)

    def _physics(self) -> LOSPhysics:
        return self.physics

    def reset(self):
        self._reset_counters()
        self.physics.reset_to_start()
        return self.physics.uav_position(), self.physics.rover_position()

    def apply(self, v_u, v_v):
        ph = self.physics
        t0 = time.perf_counter()
        ph.set_command(v_u, v_v)
        ph.step(self.n_sub)
        self.plant_time += time.perf_counter() - t0
        self._note_contact(ph, ph.contact_substeps() > 0)
        return ph.uav_position(), ph.rover_position()

    def extras(self) -> dict:
        return {
            "los_ray": self.physics.los_ray(),
            "contact": self.contact,
            "qpos": self.physics.data.qpos,
            "uav_velocity": self.physics.uav_velocity(),
            "rover_velocity": self.physics.rover_velocity(),
        }

    def done(self) -> bool:
        return False


class ChainPlant(PhysicsPlant):
    """A relay chain's bare physics (:class:`~mjlos.sim.physics.ChainPhysics`): the UAVs' commands
    ``(K + 1, 3)`` held for ``dt``; per step the ray's verdict on every link (``los_ray_links``)
    and on the chain (``los_ray``: every link clear at once), the contact flag, ``qpos`` and the
    UAVs' and the rover's velocities."""

    def __init__(self, physics, dt: float):
        super().__init__(physics, dt)
        k = physics.relays + 1
        self.columns = {
            **self.columns,
            "los_ray_links": (np.bool_, (k,)),
            "uav_velocity": (np.float64, (k, 3)),
        }

    def reset(self):
        self._reset_counters()
        self.physics.reset_to_start()
        return self.physics.uav_positions(), self.physics.rover_position()

    def apply(self, v_u, v_v):
        ph = self.physics
        t0 = time.perf_counter()
        ph.set_commands(v_u, v_v)
        ph.step(self.n_sub)
        self.plant_time += time.perf_counter() - t0
        self._note_contact(ph, ph.contact_substeps() > 0)
        return ph.uav_positions(), ph.rover_position()

    def extras(self) -> dict:
        rays = self.physics.link_rays()
        return {
            "los_ray": bool(rays.all()),
            "los_ray_links": rays,
            "contact": self.contact,
            "qpos": self.physics.data.qpos,
            "uav_velocity": self.physics.uav_velocities(),
            "rover_velocity": self.physics.rover_velocity(),
        }


class ControllerPolicy:
    """``policy(time_step) -> action`` around a policy with ``step(x_u, x_v)``: for
    ``dm_control.viewer.launch`` and other loops over dm_env time steps."""

    def __init__(self, policy):
        self.policy = policy
        self.last = None

    @classmethod
    def for_env(cls, env, config=None) -> ControllerPolicy:
        """The proposed controller for ``env``'s world built as ``mjlos run`` builds it: the
        task's config (or ``config``) with the fidelity's command limits
        (:func:`mjlos.sim.vehicles.fidelity_config`) and the vehicles' sizes read from the
        fidelity's models, so that a dm_env loop and ``mjlos run`` fly the same episode."""
        from mjlos.core.controller import Controller
        from mjlos.sim import mjcf
        from mjlos.sim.vehicles import fidelity_config

        fidelity = env.physics.fidelity
        r_u, r_v, h_v = mjcf.vehicle_sizes(fidelity)
        cfg = fidelity_config(config if config is not None else env.task.config, fidelity)
        ctl = Controller.from_world(env.task.world, cfg, radius_u=r_u, radius_v=r_v, height_v=h_v)
        return cls(ctl)

    def reset(self) -> None:
        self.policy.reset()
        self.last = None

    def __call__(self, time_step) -> np.ndarray:
        if time_step.first():
            self.policy.reset()
        o = time_step.observation
        self.last = self.policy.step(o["uav_position"], o["rover_position"])
        return np.concatenate([self.last.v_u, self.last.v_v[:2]])
