"""The relay chain as a PettingZoo ``ParallelEnv`` (issue 19; the ``[multiagent]`` extra).

Agents ``rover``, ``relay_0`` … ``relay_{K-1}``, ``scout``, each commanding its own velocity, over
the relay task (:class:`~mjlos.tasks.relay.Relay`, both fidelities). Every agent observes a flat
``float64`` vector of :data:`OBS_SIZE` numbers, the same layout for all (:data:`OBS_FIELDS`):

- its position and velocity (3 + 3, m and m/s);
- the link below it and the link above it in the chain, 6 numbers each: the other end relative to
  the agent (3), Φ̄ of the link (eq. 36), the ray's verdict (1 clear), and 1 where the link exists
  (the rover has no link below, the scout none above: those six are 0);
- its goal relative to it (the rover's and the scout's; 0 for a relay);
- the shared ``cost``: 1 when the step had a contact, any link is blocked, or two UAVs are
  closer than the chain's separation.

Every agent gets the task's reward (the team's progress while the chain is clear); ``infos``
carry ``cost`` and the per-cause flags. ``reset(seed=k)`` plays world ``k`` of ``preset``
(the canyon's with the ``lead30`` mission by default, another preset's with the default
``forward`` one), ``reset()`` the current one; ``world=`` fixes a world of your own.
``relays=0`` is the two-agent game of the single link: ``rover`` and ``scout``.
"""

from __future__ import annotations

import functools
from typing import ClassVar

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from mjlos import checks
from mjlos.core.chain import MAX_RELAYS
from mjlos.core.missions import get_mission, needs
from mjlos.core.world import PRESETS, World
from mjlos.errors import InputError

__all__ = ["OBS_FIELDS", "OBS_SIZE", "ChainParallelEnv", "agent_names"]

OBS_FIELDS = (
    ("position", 3), ("velocity", 3),
    ("below_relative", 3), ("below_phi_bar", 1), ("below_ray_clear", 1), ("below_exists", 1),
    ("above_relative", 3), ("above_phi_bar", 1), ("above_ray_clear", 1), ("above_exists", 1),
    ("goal_relative", 3), ("cost", 1),
)  # fmt: skip
OBS_SIZE = sum(n for _, n in OBS_FIELDS)


def agent_names(relays: int) -> list[str]:
    """``["rover", "relay_0", …, "relay_{K-1}", "scout"]``: the chain's nodes from the ground up."""
    return ["rover", *(f"relay_{i}" for i in range(relays)), "scout"]


class ChainParallelEnv(ParallelEnv):
    """The rover, ``relays`` relay UAVs and the scout as agents of one parallel game (module doc).

    ``fidelity`` ``"kinematic"`` or ``"dynamic"``; ``max_steps`` truncates an episode;
    ``normalize_actions`` takes every action in ``[-1, 1]`` per axis; ``render_mode``
    ``"rgb_array"`` renders the overview camera offscreen (``MUJOCO_GL=egl`` without a display).
    The other keywords go to :func:`mjlos.tasks.make_relay_environment`."""

    metadata: ClassVar[dict] = {
        "name": "mjlos_relay_v0",
        "render_modes": ["rgb_array"],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        relays: int = 1,
        fidelity: str = "kinematic",
        preset: str = "canyon",
        seed: int = 0,
        world: World | None = None,
        max_steps: int = 4000,
        normalize_actions: bool = False,
        render_mode: str | None = None,
        **task_options,
    ):
        if isinstance(relays, bool) or not isinstance(relays, int) or not 0 <= relays <= MAX_RELAYS:
            raise InputError(f"relays: expected an integer in [0, {MAX_RELAYS}], got {relays!r}")
        if preset not in PRESETS:
            raise InputError(
                f"preset: expected one of {', '.join(sorted(PRESETS))}, got {preset!r}"
            )
        if render_mode not in (None, "rgb_array"):
            raise InputError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.relays = relays
        self.fidelity = fidelity
        self.preset = preset
        self.render_mode = render_mode
        self.max_steps = checks.max_steps(max_steps)
        self._options = dict(normalize_actions=normalize_actions, **task_options)
        self._fixed = world is not None
        self.possible_agents = agent_names(relays)
        self.agents: list[str] = []
        self._seed = checks.task_seed(seed)
        self._env = self._make(world if world is not None else self._world(self._seed))

    # --- spaces ------------------------------------------------------------------------------
    @functools.cache  # noqa: B019 (one per agent, as PettingZoo asks)
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return gymnasium.spaces.Box(-np.inf, np.inf, (OBS_SIZE,), np.float64)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        spec = self._env.action_spec()
        k = self.possible_agents.index(agent)
        sl = slice(-2, None) if k == 0 else slice(3 * (k - 1), 3 * k)
        return gymnasium.spaces.Box(spec.minimum[sl], spec.maximum[sl], dtype=np.float64)

    # --- the game ----------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode: on canyon world ``seed`` when given (unless a ``world`` was fixed),
        else on the current one. Returns ``(observations, infos)``."""
        if seed is not None and not self._fixed:
            seed = checks.task_seed(seed)
            if seed != self._seed:
                self._env.close()
                self._seed = seed
                self._env = self._make(self._world(seed))
        self._time_step = self._env.reset()
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(self, actions: dict):
        """One control step of every live agent's action. Returns PettingZoo's five dicts."""
        if not self.agents:
            raise InputError("step(): the episode has ended (or not begun); call reset() first")
        missing = sorted(set(self.agents) - set(actions))
        if missing:
            raise InputError(f"actions: no action for {', '.join(missing)}")
        extra = sorted(set(actions) - set(self.agents))
        if extra:
            raise InputError(
                f"actions: {extra[0]!r} is not a live agent ({', '.join(self.agents)})"
            )
        flat = [np.asarray(actions[a], dtype=float).reshape(-1) for a in self.possible_agents[1:]]
        flat.append(np.asarray(actions["rover"], dtype=float).reshape(-1))
        ts = self._env.step(np.concatenate(flat))
        self._time_step = ts
        obs, infos = self._observations(), self._infos()
        reward = float(ts.reward or 0.0)
        done = ts.last()
        terminated = done and ts.discount == 0.0
        rewards = {a: reward for a in self.agents}
        terms = {a: bool(terminated) for a in self.agents}
        truncs = {a: bool(done and not terminated) for a in self.agents}
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render(): no render_mode was given")
            return None
        return self._env.physics.render(height=480, width=640, camera_id=0)

    def close(self) -> None:
        self._env.close()

    def state(self) -> np.ndarray:
        """The global state: the UAVs' positions (relays, scout), the rover's, per link Φ̄."""
        o = self._time_step.observation
        return np.concatenate([o["uav_positions"].ravel(), o["rover_position"], o["link_phi_bar"]])

    @property
    def task(self):
        """The underlying :class:`~mjlos.tasks.relay.Relay` task."""
        return self._env.task

    # --- helpers -----------------------------------------------------------------------------
    def _world(self, seed: int) -> World:
        return get_mission(needs(self.preset).mission).world(self.preset, seed)

    def _make(self, world: World):
        from mjlos.tasks import make_relay_environment

        options = dict(self._options)  # the preset's own mission's config (the canyon: lead30)
        options.setdefault(
            "config", get_mission(needs(self.preset).mission).config(preset=self.preset)
        )
        return make_relay_environment(
            world, self.relays, self.fidelity, max_steps=self.max_steps, **options
        )

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise InputError(
                f"agent: expected one of {', '.join(self.possible_agents)}, got {agent!r}"
            )

    def _observations(self) -> dict[str, np.ndarray]:
        o = self._time_step.observation
        rover = o["rover_position"]
        nodes = [np.array([rover[0], rover[1], 0.0]), *o["uav_positions"]]
        vels = [o["rover_velocity"], *o["uav_velocities"]]
        goals = {0: o["goal_ugv"], len(nodes) - 1: o["goal_uav"]}
        phi, ray = o["link_phi_bar"], o["link_ray_clear"]
        cost = o["cost"][0]
        out = {}
        for n, agent in enumerate(self.possible_agents):
            if agent not in self.agents:
                continue
            here = rover if n == 0 else nodes[n]
            v = np.zeros(OBS_SIZE)
            v[0:3], v[3:6] = here, vels[n]
            for slot, link, other in ((6, n - 1, n - 1), (12, n, n + 1)):
                if 0 <= link < len(phi):
                    v[slot : slot + 3] = nodes[other] - nodes[n]
                    v[slot + 3], v[slot + 4], v[slot + 5] = phi[link], ray[link], 1.0
            if n in goals:
                v[18:21] = goals[n] - here
            v[21] = cost
            out[agent] = v
        return out

    def _infos(self) -> dict[str, dict]:
        t = self._env.task
        info = {
            "cost": t.cost,
            "cost_contact": float(t.contact),
            "cost_link_blocked": float(not t.chain_clear),
            "cost_separation": float(t.min_separation < t.chain.separation),
            "world_seed": None if self._fixed else self._seed,
        }
        return {a: dict(info) for a in self.agents}
