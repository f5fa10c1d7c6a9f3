"""dm_control tasks of mjlos, in the style of ``dm_control.suite``.

``load(name, seed=None, **overrides) -> dm_env.Environment``; ``ALL_TASKS`` lists the names and
``SUITE.tagged(tag)`` filters them (tags: the preset, the fidelity). ``seed`` selects the world
(``sample_world(preset, seed)``, default 0) and seeds the task's random state.
"""

from __future__ import annotations

import functools

from dm_control.rl import control
from dm_control.utils import containers
from mjlos.tasks.reconnaissance import Reconnaissance

from mjlos.config import ControllerConfig
from mjlos.errors import InputError
from mjlos.sim import LOSPhysics
from mjlos.world import World, sample_world

__all__ = ["ALL_TASKS", "SUITE", "load", "make_environment"]

SUITE = containers.TaggedTasks()
DEFAULT_MAX_STEPS = 4000  # Section 3.3


def make_environment(
    world: World,
    fidelity: str = "kinematic",
    config: ControllerConfig | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    goal_tol: float = 1.0,
    stop_on_collision: bool = False,
    k_nearest: int = 5,
    random=None,
) -> control.Environment:
    """The reconnaissance task on ``world`` as a ``dm_env.Environment`` (Δt = ``config.dt``)."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise InputError(f"max_steps: expected an integer >= 1, got {max_steps!r}")
    if not isinstance(world, World):
        raise InputError(f"world: expected an mjlos World, got {type(world).__name__}")
    cfg = config if config is not None else ControllerConfig()
    world.validate(0.0)
    physics = LOSPhysics.from_world(world, fidelity)
    task = Reconnaissance(world, cfg, goal_tol, stop_on_collision, k_nearest, random=random)
    # Half a control period short of max_steps: the physics clock, summed substep by substep,
    # must not round past the limit and allow one step more.
    return control.Environment(
        physics,
        task,
        time_limit=(max_steps - 0.5) * cfg.dt,
        control_timestep=cfg.dt,
        flat_observation=False,
    )


def _factory(
    preset: str, fidelity: str, seed: int | None = None, **overrides
) -> control.Environment:
    s = 0 if seed is None else seed
    world = overrides.pop("world", None)
    world = sample_world(preset, s) if world is None else world
    overrides.setdefault("random", s)
    return make_environment(world, fidelity, **overrides)


for _preset in ("sparse", "dense"):
    for _fidelity in ("kinematic", "dynamic"):
        _f = functools.partial(_factory, _preset, _fidelity)
        _f.__name__ = f"recon_{_preset}_{_fidelity}"
        SUITE.add(_preset, _fidelity)(_f)

ALL_TASKS = tuple(SUITE)


def load(name: str, seed: int | None = None, **overrides) -> control.Environment:
    """The named task; ``overrides`` go to :func:`make_environment` (``world=`` replaces the preset)."""
    if name not in SUITE:
        raise InputError(f"task: unknown name {name!r}; expected one of {', '.join(ALL_TASKS)}")
    return SUITE[name](seed=seed, **overrides)
