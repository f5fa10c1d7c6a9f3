"""dm_control's ``control.Environment`` with what mjlos's tasks need on top.

- **Exact step limits**: an episode ends after exactly ``max_steps`` control steps (dm_control
  divides a time limit by the step, and the float quotient can round up to one step more).
- **A new world per episode** when the task has a ``world_sampler``: :meth:`Environment.reset`
  asks the task for this episode's world (``Reconnaissance.initialize_episode_mjcf``, drawn from
  the task's random state) and recompiles the physics for it, in place.
- **Closed is closed**: ``step()`` or ``reset()`` after ``close()`` raise an
  :class:`~mjlos.errors.InputError`.
- ``auto_reset=False``: ``step()`` after the last step (or before the first reset) raises
  instead of starting a new episode. The default keeps dm_env's contract (such a step *is* a
  reset and returns a ``FIRST`` time step).
"""

from __future__ import annotations

import dm_env
from dm_control.rl import control

from mjlos import checks
from mjlos.errors import InputError
from mjlos.sim import mjcf

__all__ = ["Environment"]


class Environment(control.Environment):
    """A ``dm_env.Environment`` over an :class:`~mjlos.sim.physics.LOSPhysics` and a task."""

    def __init__(
        self, physics, task, max_steps: int, control_timestep: float, auto_reset: bool = True
    ):
        max_steps = checks.max_steps(max_steps)
        if not isinstance(auto_reset, bool):
            raise InputError(f"auto_reset: expected True or False, got {auto_reset!r}")
        super().__init__(
            physics,
            task,
            time_limit=max_steps * control_timestep,
            control_timestep=control_timestep,
            flat_observation=False,
        )
        self._step_limit = max_steps  # exact, not a rounded quotient of times
        self.max_steps = max_steps
        self.auto_reset = auto_reset
        self._closed = False
        self._episodes = 0

    def reset(self) -> dm_env.TimeStep:
        self._check_open("reset")
        task = self._task
        if task.world_sampler is not None:
            world = task.initialize_episode_mjcf(task.random)
            self._physics.reload_from_xml_string(mjcf.to_xml(world, self._physics.fidelity))
        self._episodes += 1
        return super().reset()

    def use_world(self, world, seed: int | None = None) -> None:
        """Play ``world`` (of seed ``seed``) from the next reset: the task's and the physics'
        (recompiled from its MJCF)."""
        self._check_open("use_world")
        self._task.use_world(world, seed)
        self._physics.reload_from_xml_string(mjcf.to_xml(world, self._physics.fidelity))
        self._reset_next_step = True

    def set_step_limit(self, max_steps: int) -> None:
        """End episodes after exactly ``max_steps`` control steps from the next reset."""
        self._step_limit = self.max_steps = checks.max_steps(max_steps)
        self._reset_next_step = True

    def step(self, action) -> dm_env.TimeStep:
        self._check_open("step")
        if self._reset_next_step and not self.auto_reset:
            when = (
                f"episode {self._episodes} ended after {self._step_count} steps"
                if self._episodes
                else "no episode has begun"
            )
            raise InputError(f"step(): {when}; call reset() first")
        return super().step(action)

    def close(self) -> None:
        """Free the rendering contexts; the environment cannot be stepped afterwards."""
        if not self._closed:
            self._closed = True
            self._physics.free()
        super().close()

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self, what: str) -> None:
        if self._closed:
            raise InputError(f"{what}(): the environment is closed; make a new one")
