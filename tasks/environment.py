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
- **Packed steps** for the vector environments: :meth:`Environment.step_into` and
  :meth:`Environment.reset_into` are ``step`` and ``reset`` with the observation's numbers written
  into a row of the caller's batch (the task's ``observe_into``) instead of a dict per step.

``step`` and ``reset`` are dm_control's (``control.Environment``, with ``flat_observation``
off), written out here so that the packed ones share them.
"""

from __future__ import annotations

import dm_env
import numpy as np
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
        self._begin()
        observation = self._task.get_observation(self._physics)
        return dm_env.TimeStep(dm_env.StepType.FIRST, None, None, observation)

    def reset_into(self, out: np.ndarray) -> dm_env.TimeStep:
        """:meth:`reset` with the observation packed into ``out`` (the task's ``observe_into``),
        which is the time step's observation."""
        self._begin()
        self._task.observe_into(self._physics, out)
        return dm_env.TimeStep(dm_env.StepType.FIRST, None, None, out)

    def _begin(self) -> None:
        """A new episode, up to its first observation: this episode's world (drawn, and
        compiled, with a ``world_sampler``), then the task's ``initialize_episode``."""
        self._check_open("reset")
        task = self._task
        if task.world_sampler is not None:
            world = task.initialize_episode_mjcf(task.random)
            self._physics.reload_from_xml_string(mjcf.to_xml(world, self._physics.fidelity))
        self._episodes += 1
        self._reset_next_step = False
        self._step_count = 0
        with self._physics.reset_context():
            task.initialize_episode(self._physics)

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
        if self._may_reset():
            return self.reset()
        reward = self._advance(action)
        return self._time_step(reward, self._task.get_observation(self._physics))

    def step_into(self, action, out: np.ndarray) -> dm_env.TimeStep:
        """:meth:`step` with the observation packed into ``out`` (the task's ``observe_into``),
        which is the time step's observation."""
        if self._may_reset():
            return self.reset_into(out)
        reward = self._advance(action)
        self._task.observe_into(self._physics, out)
        return self._time_step(reward, out)

    def _may_reset(self) -> bool:
        """Whether this step is a reset (the episode has ended, or none has begun); with
        ``auto_reset=False`` that is an error."""
        self._check_open("step")
        if self._reset_next_step and not self.auto_reset:
            when = (
                f"episode {self._episodes} ended after {self._step_count} steps"
                if self._episodes
                else "no episode has begun"
            )
            raise InputError(f"step(): {when}; call reset() first")
        return self._reset_next_step

    def _advance(self, action) -> float:
        """The task's action through one control step of the physics; the step's reward."""
        task, physics = self._task, self._physics
        task.before_step(action, physics)
        physics.step(self._n_sub_steps)
        task.after_step(physics)
        return task.get_reward(physics)

    def _time_step(self, reward: float, observation) -> dm_env.TimeStep:
        """The time step after :meth:`_advance`: ``LAST`` at the step limit (discount 1) or
        when the task ends the episode (its discount), else ``MID``."""
        self._step_count += 1
        if self._step_count >= self._step_limit:
            discount = 1.0
        else:
            discount = self._task.get_termination(self._physics)
        if discount is None:
            return dm_env.TimeStep(dm_env.StepType.MID, reward, 1.0, observation)
        self._reset_next_step = True
        return dm_env.TimeStep(dm_env.StepType.LAST, reward, discount, observation)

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
