"""dm_control tasks of mjlos, in the style of ``dm_control.suite``.

``load(name, seed=None, **overrides) -> dm_env.Environment``. The tasks are the entries of
:data:`mjlos.tasks.registry.REGISTRY` (preset × mission × scenario kind × fidelity, the levels,
the relay chain): ``ALL_TASKS`` lists the single-link reconnaissance tasks, ``BASE_TASKS`` the
four original ones (sparse and dense, ``forward``, plain), ``LEVEL_TASKS`` the levels,
``RELAY_TASKS`` the relay chain's (``relay_canyon_*``, :mod:`mjlos.tasks.relay`: ``relays=K``
UAVs between the rover and the scout, 1 by default), and ``SUITE.tagged(tag)`` filters them
(tags: the preset, the mission, the kind, the fidelity, ``level<n>``, ``relay``). ``seed``
selects the world (the entry's world ``seed``, default 0) and seeds the task's random state.
With ``new_world_per_episode=True`` every reset draws a world of the entry for a seed taken from
that random state instead (so a seeded reset selects the world).
"""

from __future__ import annotations

import difflib
import functools
import inspect
from collections.abc import Callable

from dm_control.utils import containers

from mjlos import checks
from mjlos.core.config import ControllerConfig
from mjlos.core.world import World, sample_world
from mjlos.errors import InputError
from mjlos.sim.physics import LOSPhysics
from mjlos.tasks.environment import Environment
from mjlos.tasks.reconnaissance import MIN_SEPARATION, Reconnaissance
from mjlos.tasks.registry import FIDELITIES, LEVELS, REGISTRY
from mjlos.tasks.relay import Relay

__all__ = [
    "ALL_TASKS",
    "BASE_TASKS",
    "LEVEL_TASKS",
    "RELAY_TASKS",
    "SUITE",
    "Environment",
    "canyon_world",
    "load",
    "make_environment",
    "make_relay_environment",
]

SUITE = containers.TaggedTasks()
DEFAULT_MAX_STEPS = 4000  # Section 3.3


def _checked(world, fidelity: str, config, max_steps: int) -> int:
    """The arguments every environment takes, checked; ``max_steps`` as :mod:`mjlos.checks` has it."""
    if not isinstance(world, World):
        raise InputError(f"world: expected an mjlos World, got {type(world).__name__}")
    if fidelity not in FIDELITIES:
        raise InputError(f"fidelity: expected one of {FIDELITIES}, got {fidelity!r}")
    if config is not None and not isinstance(config, ControllerConfig):
        raise InputError(f"config: expected a ControllerConfig, got {type(config).__name__}")
    return checks.max_steps(max_steps)


def make_environment(
    world: World,
    fidelity: str = "kinematic",
    config: ControllerConfig | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    goal_tol: float = 1.0,
    stop_on_collision: bool = False,
    k_nearest: int = 5,
    random=None,
    world_sampler: Callable[[int], World] | None = None,
    auto_reset: bool = True,
    normalize_actions: bool = False,
    drive_scene: bool = False,
    position_noise: float = 0.0,
    min_separation: float = MIN_SEPARATION,
    camera: str | None = None,
    camera_size: int = 64,
    reward: str = "proximity",
) -> Environment:
    """The reconnaissance task on ``world`` as a ``dm_env.Environment`` (Δt = ``config.dt``):
    exactly ``max_steps`` steps per episode; ``world_sampler(seed) -> World`` draws a new world
    per episode; ``auto_reset=False`` refuses a step after the episode's end (see
    :mod:`mjlos.tasks.environment`). Actions are velocity commands limited to the speeds
    ``config.v_max_u`` / ``v_max_v``; ``normalize_actions=True`` takes them in ``[-1, 1]`` per
    axis instead (see :class:`~mjlos.tasks.reconnaissance.Reconnaissance`). ``drive_scene=True``
    moves the world's appearing and moving obstacles inside the task (the registry's tasks;
    :func:`mjlos.experiments.episode.run_episode` drives them itself); ``position_noise`` is
    the std per axis [m] of the noise on the observed positions; ``min_separation`` [m] the
    UAV–rover distance below which a step costs (``separation``); ``camera`` (one of
    :data:`~mjlos.tasks.reconnaissance.CAMERAS`) adds the observation ``pixels``, that camera's
    ``camera_size``² RGB image of the scene (no task overlay); ``reward`` one of
    :data:`~mjlos.tasks.reconnaissance.REWARDS` (``"progress"``: only headway pays, see
    :meth:`~mjlos.tasks.reconnaissance.Reconnaissance.get_reward`)."""
    max_steps = _checked(world, fidelity, config, max_steps)
    cfg = config if config is not None else ControllerConfig()
    world.validate(0.0)
    task = Reconnaissance(world, cfg, goal_tol, stop_on_collision, k_nearest, random,
                          world_sampler, normalize_actions, drive_scene, position_noise,
                          min_separation, camera, camera_size, reward)  # fmt: skip
    physics = LOSPhysics.from_world(world, fidelity)
    return Environment(physics, task, max_steps, cfg.dt, auto_reset)


_OPTIONS = tuple(p for p in inspect.signature(make_environment).parameters if p != "fidelity")


def _factory(entry, seed: int | None = None, **overrides) -> Environment:
    """Registry entry ``entry``'s environment: world ``seed`` (default 0) of its preset,
    mission and scenario kind; ``overrides`` replace its :func:`make_environment` keywords."""
    unknown = sorted(set(overrides) - {*_OPTIONS, "new_world_per_episode"})
    if unknown:
        raise InputError(
            f"task option {unknown[0]!r}: expected one of {', '.join(_OPTIONS)}, new_world_per_episode"
        )
    s = 0 if seed is None else checks.task_seed(seed)  # the random state: a numpy RandomState
    fresh = overrides.pop("new_world_per_episode", False)
    if not isinstance(fresh, bool):
        raise InputError(f"new_world_per_episode: expected True or False, got {fresh!r}")
    world = overrides.pop("world", None)
    if fresh:
        if world is not None:
            raise InputError("world: cannot be combined with new_world_per_episode=True")
        overrides.setdefault("world_sampler", entry.world)
    world = entry.world(s) if world is None else world
    overrides.setdefault("random", s)
    return make_environment(world, entry.fidelity, **{**entry.options(), **overrides})


# The canyon's own mission (``lead30`` of mjlos.core.missions; a test checks they agree).
CANYON_LEAD, CANYON_ALTITUDE, CANYON_START_AHEAD = 30.0, 20.0, 5.0


def canyon_world(seed: int) -> World:
    """Canyon world ``seed`` as the ``lead30`` mission flies it (the scout's start and altitude)."""
    return sample_world("canyon", seed, altitude=CANYON_ALTITUDE, uav_ahead=CANYON_START_AHEAD)


def make_relay_environment(
    world: World,
    relays: int = 1,
    fidelity: str = "kinematic",
    config: ControllerConfig | None = None,
    chain=None,
    max_steps: int = 4000,
    goal_tol: float = 1.0,
    stop_on_collision: bool = False,
    random=None,
    auto_reset: bool = True,
    normalize_actions: bool = False,
) -> Environment:
    """The relay task on ``world`` (:class:`~mjlos.tasks.relay.Relay`) as a ``dm_env.Environment``:
    ``relays`` quadrotors more in the scene, started behind the scout
    (:func:`~mjlos.core.chain.relay_starts`); ``config`` gives the speed limits and the LOS
    parameters (default: the canyon mission's, :data:`CANYON_LEAD` at :data:`CANYON_ALTITUDE`,
    with the fidelity's command limits, as ``mjlos relay`` runs), ``chain`` the
    :class:`~mjlos.core.chain.ChainConfig` (its separation enters the cost)."""
    from mjlos.core.chain import relay_starts
    from mjlos.sim.physics import ChainPhysics
    from mjlos.sim.vehicles import fidelity_config

    max_steps = _checked(world, fidelity, config, max_steps)
    cfg = (
        config
        if config is not None
        else ControllerConfig(lead=CANYON_LEAD, altitude=CANYON_ALTITUDE)
    )
    cfg = fidelity_config(cfg, fidelity)
    world.validate(0.0)
    task = Relay(world, relays, cfg, chain, goal_tol, stop_on_collision, random, normalize_actions)
    starts = relay_starts(world, task.relays, task.chain.separation)
    physics = ChainPhysics.from_chain(world, starts, fidelity)
    return Environment(physics, task, max_steps, cfg.dt, auto_reset)


_RELAY_OPTIONS = tuple(
    p
    for p in inspect.signature(make_relay_environment).parameters
    if p not in ("fidelity", "world")
)


def _relay_factory(fidelity: str, seed: int | None = None, **overrides) -> Environment:
    unknown = sorted(set(overrides) - {*_RELAY_OPTIONS, "world"})
    if unknown:
        raise InputError(
            f"task option {unknown[0]!r}: expected one of {', '.join(_RELAY_OPTIONS)}, world"
        )
    s = 0 if seed is None else checks.task_seed(seed)
    world = overrides.pop("world", None)
    world = canyon_world(s) if world is None else world
    overrides.setdefault("random", s)
    return make_relay_environment(world, fidelity=fidelity, **overrides)


for _e in REGISTRY.values():
    if _e.relays is None:
        _f = functools.partial(_factory, _e)
        _tags = (_e.preset, _e.mission, _e.kind, _e.fidelity)
        _tags += (f"level{_e.level}",) if _e.level is not None else ()
    else:
        _f = functools.partial(_relay_factory, _e.fidelity)
        _tags = (_e.preset, _e.fidelity, "relay")
    _f.__name__ = _e.name
    SUITE.add(*_tags)(_f)

ALL_TASKS = tuple(e.name for e in REGISTRY.values() if e.relays is None)
RELAY_TASKS = tuple(e.name for e in REGISTRY.values() if e.relays is not None)
BASE_TASKS = ("recon_sparse_kinematic", "recon_sparse_dynamic", "recon_dense_kinematic",
              "recon_dense_dynamic")  # fmt: skip
LEVEL_TASKS = tuple(e.name for e in LEVELS)


def load(name: str, seed: int | None = None, **overrides) -> Environment:
    """The named task; ``overrides`` go to :func:`make_environment` (``world=`` replaces the
    preset's world; ``new_world_per_episode=True`` draws a new one of the preset every episode;
    ``normalize_actions=True`` takes actions in ``[-1, 1]``)."""
    if name not in SUITE:
        near = difflib.get_close_matches(str(name), list(SUITE), n=4, cutoff=0.5)
        hint = f"; the nearest: {', '.join(near)}" if near else ""
        raise InputError(
            f"task: unknown name {name!r}{hint} (all {len(SUITE)}: mjlos.tasks.ALL_TASKS, "
            "RELAY_TASKS; the README's task table)"
        )
    return SUITE[name](seed=seed, **overrides)
