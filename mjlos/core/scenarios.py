"""Scenario kinds (issue 9): what can go wrong on a mission, each drawn from the seed.

| kind | what happens |
|---|---|
| ``plain`` | the preset's world |
| ``nlos_start`` | the UAV starts behind a tower: LOS is blocked at t = 0 |
| ``sudden_occluder`` | a tower appears midway between the vehicles at ``OCCLUDER_TIME`` |
| ``moving_obstacles`` | ``N_MOVING`` cylinders patrol back and forth at up to ``MOVING_SPEED`` |
| ``elevated_occluders`` | ``N_ELEVATED`` more cylinders hang 4-10 m up: they block LOS, not the rover |
| ``noisy`` | the controller sees both positions with Gaussian noise of ``NOISE_STD`` per axis |

:func:`scenario` builds the world and the noise of a kind; :class:`Scene` is the obstacle set
during a run (what appears where, and when); :class:`NoisyPolicy` gives a policy noisy positions
while the plant moves the true vehicles.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjlos import checks
from mjlos.core.geometry import Cylinders, signed_distance
from mjlos.core.missions import Mission
from mjlos.core.world import PARK, Motion, World
from mjlos.errors import InputError

__all__ = [
    "KINDS",
    "NOISE_STD",
    "NoisyPolicy",
    "Scene",
    "noise_buffer",
    "scenario",
    "scenario_noise",
]

KINDS = (
    "plain",
    "nlos_start",
    "sudden_occluder",
    "moving_obstacles",
    "elevated_occluders",
    "noisy",
)
TOWER_RADIUS = 2.5  # m: the occluding towers ...
TOWER_HEIGHT = 40.0  # ... taller than any cruise altitude here
NLOS_AHEAD = (9.0, 16.0)  # the tower's and the UAV's distance ahead of the rover at the start [m]
OCCLUDER_TIME = 20.0  # s: the sudden occluder appears (a third of a dense mission)
N_MOVING = 6
MOVING_SPEED = (0.3, 0.8)  # m/s
MOVING_SPAN = (8.0, 20.0)  # m: patrol length
N_ELEVATED = 8
NOISE_STD = 0.1  # m per axis


def noise_buffer(std: float) -> float:
    """The extra buffer for localisation noise of ``std`` per axis: 3σ (a position error along
    any one direction stays below it with probability 99.7 %)."""
    return 3.0 * float(std)


def scenario_noise(kind: str) -> float:
    """The localisation noise (std per axis, m) the controller sees in ``kind``."""
    _check(kind)
    return NOISE_STD if kind == "noisy" else 0.0


def _check(kind: str) -> None:
    if kind not in KINDS:
        raise InputError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")


def scenario(kind: str, preset: str, seed: int, mission: Mission) -> tuple[World, float]:
    """The world of ``kind`` for the preset, seed and mission, and the controller's position
    noise (std per axis, m). The same arguments always give the same world."""
    _check(kind)
    if kind == "elevated_occluders":
        return _tag(mission.world(preset, seed, n_elevated=N_ELEVATED), kind), 0.0
    world = mission.world(preset, seed)
    if kind == "plain":
        return world, 0.0
    if kind == "noisy":
        return _tag(world, kind), scenario_noise(kind)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), KINDS.index(kind)]))
    if kind == "nlos_start":
        return _tag(_nlos_start(world, mission), kind), 0.0
    if kind == "sudden_occluder":
        obs = world.obstacles
        tower = _append(obs, [[PARK, PARK, 0.0]], [TOWER_RADIUS], [TOWER_HEIGHT])
        motion = Motion(len(obs), appear=OCCLUDER_TIME, between=True)
        return _tag(dataclasses.replace(world, obstacles=tower, motions=(motion,)), kind), 0.0
    return _tag(_moving(world, rng), kind), 0.0


def _tag(world: World, kind: str) -> World:
    return dataclasses.replace(world, meta={**world.meta, "kind": kind})


def _append(obs: Cylinders, centers, radii, heights) -> Cylinders:
    return Cylinders(
        np.vstack([obs.centers, centers]),
        np.concatenate([obs.radii, radii]),
        np.concatenate([obs.heights, heights]),
    )


def _heading(world: World) -> np.ndarray:
    h = world.goal_v[:2] - world.start_v[:2]
    return h / max(float(np.hypot(*h)), 1e-12)


def _nlos_start(world: World, mission: Mission) -> World:
    """A tower ``NLOS_AHEAD[0]`` m ahead of the rover, the UAV ``NLOS_AHEAD[1]`` m ahead behind
    it at the cruise altitude; cylinders the tower would touch are removed."""
    h = _heading(world)
    c = world.start_v[:2] + NLOS_AHEAD[0] * h
    obs = world.obstacles
    gap = np.hypot(*(obs.centers[:, :2] - c).T) - obs.radii - TOWER_RADIUS
    keep = gap > 1.0
    kept = Cylinders(obs.centers[keep], obs.radii[keep], obs.heights[keep])
    start_u = np.array([*(world.start_v[:2] + NLOS_AHEAD[1] * h), mission.altitude])
    tower = _append(kept, [[c[0], c[1], 0.0]], [TOWER_RADIUS], [TOWER_HEIGHT])
    clear = signed_distance(start_u, tower) > 2.0
    far = Cylinders(tower.centers[clear], tower.radii[clear], tower.heights[clear])
    return dataclasses.replace(world, obstacles=far, start_u=start_u)


def _moving(world: World, rng: np.random.Generator) -> World:
    """``N_MOVING`` ground cylinders, drawn from the seed, patrol a straight line that keeps
    clear of every start and goal (the keep-out of the world generator)."""
    obs = world.obstacles
    ground = np.flatnonzero(obs.centers[:, 2] <= 0.0)
    order = rng.permutation(ground)
    keep_out = float(world.meta.get("config", {}).get("keep_out", 8.0))
    points = np.array([world.start_u[:2], world.start_v[:2], world.goal_u[:2], world.goal_v[:2]])
    motions = []
    for i in order:
        if len(motions) == N_MOVING:
            break
        c0 = obs.centers[i, :2]
        for _ in range(16):
            theta = rng.uniform(0.0, 2.0 * math.pi)
            span = rng.uniform(*MOVING_SPAN)
            to = c0 + span * np.array([math.cos(theta), math.sin(theta)])
            if _segment_clear(c0, to, points, obs.radii[i] + keep_out):
                speed = float(rng.uniform(*MOVING_SPEED))
                motions.append(Motion(int(i), to=(float(to[0]), float(to[1])), speed=speed))
                break
    return dataclasses.replace(world, motions=tuple(motions))


def _segment_clear(a, b, points, radius: float) -> bool:
    d = b - a
    s = np.clip(((points - a) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
    return bool(np.all(np.hypot(*(a + s[:, None] * d - points).T) >= radius))


class Scene:
    """The obstacle set during one run of ``world``: :meth:`update` at each control step says
    whether it changed; ``between`` occluders are placed when they appear, midway between the
    vehicles, and :meth:`realised` is the world with those places written in."""

    def __init__(self, world: World, clearance: float = 1.5):
        self.world = world
        self.clearance = float(clearance)  # an occluder's edge stays this far from a vehicle
        self._placed: dict[int, tuple[float, float, float]] = {}  # index -> (x, y, radius)
        self._key: tuple | None = None
        self._real = world  # the world with the places so far (rebuilt only when one is added)
        self.obstacles = world.obstacles_at(0.0)
        self.centers = world.obstacles.centers.copy()
        self.present = np.ones(len(world.obstacles), dtype=bool)

    @property
    def dynamic(self) -> bool:
        return self.world.dynamic

    def update(self, t: float, x_u, x_v) -> bool:
        """The set at time ``t`` with the vehicles at ``x_u``, ``x_v``; True if it changed."""
        for m in self.world.motions:
            if m.between and t >= m.appear and m.index not in self._placed:
                self._placed[m.index] = self._between(m.index, x_u, x_v)
                self._real = self._realise()
        real = self._real
        obs = real.obstacles
        centers, present = real.obstacle_state(t)
        key = (present.tobytes(), centers.tobytes())
        if key == self._key:
            return False
        self._key = key
        self.centers, self.present = centers, present
        self.obstacles = Cylinders(centers[present], obs.radii[present], obs.heights[present])
        return True

    def radius(self, i: int) -> float:
        """Obstacle ``i``'s radius now (an occluder's is set when it appears)."""
        placed = self._placed.get(i)
        return float(self.world.obstacles.radii[i]) if placed is None else placed[2]

    def _between(self, i: int, x_u, x_v) -> tuple[float, float, float]:
        """Centre and radius for occluder ``i``: the midpoint of the link's ground track, the
        radius shrunk so its edge keeps :attr:`clearance` from both vehicles."""
        a, b = np.asarray(x_u, dtype=float)[:2], np.asarray(x_v, dtype=float)[:2]
        c = 0.5 * (a + b)
        half = 0.5 * float(np.hypot(*(a - b)))
        r = min(float(self.world.obstacles.radii[i]), half - self.clearance)
        if r < 0.5:  # the vehicles are nearly above each other: nothing fits between them
            return (PARK, PARK, float(self.world.obstacles.radii[i]))
        return (float(c[0]), float(c[1]), r)

    def realised(self) -> World:
        """The world with every placed occluder at its place (and its radius)."""
        return self._real

    def _realise(self) -> World:
        if not self._placed:
            return self.world
        obs = self.world.obstacles
        centers, radii = obs.centers.copy(), obs.radii.copy()
        for i, (x, y, r) in self._placed.items():
            centers[i, :2] = (x, y)
            radii[i] = r
        motions = tuple(
            dataclasses.replace(m, between=False) if m.index in self._placed else m
            for m in self.world.motions
        )
        return dataclasses.replace(
            self.world, obstacles=Cylinders(centers, radii, obs.heights), motions=motions
        )


class NoisyPolicy:
    """``policy`` fed positions with Gaussian noise of ``std`` per axis (the rover's z stays 0),
    from its own seeded stream; the commands go to the true vehicles."""

    def __init__(self, policy, std: float, seed: int = 0):
        self.policy, self.std, self.seed = policy, checks.noise(std), checks.world_seed(seed)
        self.config = getattr(policy, "config", None)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x4E01]))
        self.policy.reset()

    def set_obstacles(self, obstacles: Cylinders) -> None:
        self.policy.set_obstacles(obstacles)

    def step(self, x_u, x_v):
        e = self._rng.normal(0.0, self.std, size=(2, 3))
        e[1, 2] = 0.0
        return self.policy.step(np.asarray(x_u) + e[0], np.asarray(x_v) + e[1])
