"""Seeded procedural worlds (eq. 51, Table 3, spec §1 and §7) and JSON scenario files.

A :class:`World` is a plain value: the obstacles, both vehicles' starts and goals, and the
workspace box. ``sample_world(preset, seed)`` draws one from a single seeded generator; the same
seed always gives the same world. ``World.save``/``World.load`` round-trip a JSON scenario a user
can write, edit or freeze.

What a world may hold (each refused with an :class:`InputError` naming the field and the value):
every coordinate, radius, height and bound within ±:data:`MAX_COORD`; at most
:data:`MAX_OBSTACLES` cylinders, each at least :data:`MIN_SIZE` wide and tall, based on the
ground or above it (z >= 0) and below the workspace's top; the UAV's start (and goal) at least
:data:`MIN_SEPARATION` from the rover's; a seed in [0, 2⁶³ − 1] (:mod:`mjlos.checks`). A scenario
file is a regular file of at most :data:`MAX_SCENARIO_BYTES` holding the fields of
:data:`FILE_FIELDS` (and each obstacle those of :data:`OBSTACLE_FIELDS`) and no others, each key
once, integers of at most :data:`MAX_DIGITS` digits, and no lone surrogates in its text.
"""

from __future__ import annotations

import functools
import json
import math
import os
import stat
import sys
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from mjlos import checks
from mjlos.core.canyon import CanyonConfig, sample_canyon
from mjlos.core.free_nodes import (
    _SET_MARGIN,
    MAX_SET_NODES,
    _bucket,
    _free_node,
    _free_rows,
    _per_m,
    _set_build,
    _set_classify,
    _set_lower,
    _set_pick,
)
from mjlos.core.geometry import Cylinders, check_outside
from mjlos.core.jit import njit
from mjlos.errors import InputError
from mjlos.io import atomic_write_text

__all__ = ["PRESETS", "Motion", "World", "WorldConfig", "sample_world"]

FORMAT = "mjlos.world/1"
MAX_SCENARIO_BYTES = 16 * 2**20  # World.load reads at most this much (16 MiB)
MAX_OBSTACLES = 20_000  # per world, sampled or loaded
MAX_COORD = 1e6  # m: every coordinate, radius, height and bound lies in [-MAX_COORD, MAX_COORD]
_MAX_LENGTH = 1e5  # m: every WorldConfig number (its worlds then stay within MAX_COORD)
MAX_FIELD = 2000.0  # m: the largest WorldConfig.field_size (its fallback grid: 64 MB)
_ATTEMPTS = 8  # whole-world redraws (from the seed's next streams) before giving up
_GRID = 0.25  # m, spacing of the fallback grid of candidate centres
PARK = 1.0e4  # m: where an obstacle waits before it appears (x = y = PARK, far outside any world)
MIN_SIZE = 1e-3  # m: the least obstacle radius and height (MuJoCo refuses geoms below 1e-15 m)
MIN_SEPARATION = 1e-3  # m: the UAV's and the rover's starts (and goals) are at least this apart
MAX_DIGITS = 4300  # a scenario file's integers have at most this many (Python's own limit)
# the fields of a scenario file, of one of its obstacles and of one of its motions
FILE_FIELDS = ("format", "preset", "seed", "bounds", "start_u", "start_v", "goal_u", "goal_v",
               "obstacles", "meta", "motions")  # fmt: skip
OBSTACLE_FIELDS = ("center", "radius", "height")
_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
               (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
               (stat.S_ISBLK, "a block device"))  # fmt: skip


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(
        x, (bool, np.bool_)
    )


def _number(value, name: str) -> float:
    """A JSON number as a float in [-MAX_COORD, MAX_COORD]; strings, bools, NaN refused."""
    if not _is_number(value):
        raise InputError(f"{name}: expected a number, got {value!r}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise InputError(f"{name}: must be finite, got {value!r}")
    if abs(x) > MAX_COORD:
        raise InputError(
            f"{name}: expected a number in [-{MAX_COORD:g}, {MAX_COORD:g}] m, got {x!r}"
        )
    return x


def _box(cfg: WorldConfig) -> tuple[float, float, float, float, float, float]:
    """The workspace: the field and both rover ends grown by the margin, z up to twice the
    tallest of ``h_max`` and the altitude."""
    (sx, sy), (gx, gy), L, m = cfg.start_v, cfg.goal_v, cfg.field_size, cfg.margin
    return (
        min(0.0, sx, gx) - m,
        max(L, sx, gx) + m,
        min(0.0, sy, gy) - m,
        max(L, sy, gy) + m,
        0.0,
        2.0 * max(cfg.h_max, cfg.altitude, cfg.tall_height[1] if cfg.tall_share > 0 else 0.0),
    )


@dataclass(frozen=True)
class WorldConfig:
    """Parameters of the procedural world generator. Lengths in m."""

    n_obstacles: int = 45  # N, Table 3 (30 "sparse", 45 "dense")
    r_min: float = 2.0  # Table 3
    r_max: float = 8.0  # Table 3
    h_min: float = 10.0  # Table 3
    h_max: float = 30.0  # Table 3
    field_size: float = 100.0  # obstacle centres drawn in [0, L]² (spec §7.10: ~100 m field)
    min_gap: float = 3.0  # minimum edge-to-edge gap between cylinders (spec §7.10); < 0: overlaps
    cluster: float = 0.0  # share of cylinders set against one already placed (clutter), [0, 1]
    keep_out: float = 8.0  # minimum edge distance from any start or goal
    start_v: tuple[float, float] = (0.0, 0.0)  # UGV start (x, y), z = 0
    goal_v: tuple[float, float] = (100.0, 100.0)  # UGV goal (x, y): a ~141 m mission
    # the mission's geometry (core.missions.Mission.world sets both from its mission)
    altitude: float = 20.0  # UAV start and goal altitude
    uav_ahead: float = 5.0  # UAV start ahead of the UGV along the mission heading
    n_elevated: int = 0  # extra elevated occluders (base z > 0) the rover drives under
    elevated_base: tuple[float, float] = (4.0, 10.0)  # their base height range
    elevated_height: tuple[float, float] = (4.0, 8.0)  # their height range
    margin: float = 20.0  # workspace box = field grown by this much, z in [0, 2 h_max]
    max_tries: int = 640  # uniform draws per cylinder before the grid fallback
    tall_share: float = 0.0  # share of the ground cylinders drawn from tall_height instead
    tall_height: tuple[float, float] = (50.0, 80.0)  # their height range (a tall-building tail)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            pair = "tuple" in str(f.type)
            if pair and not (isinstance(v, (tuple, list)) and len(v) == 2):
                raise InputError(f"WorldConfig.{f.name}: expected 2 numbers, got {v!r}")
            if pair:
                object.__setattr__(self, f.name, v := tuple(v))
            vals = v if pair else (v,)
            if f.type == "int":
                continue  # checked below
            if not all(_is_number(x) and abs(x) <= _MAX_LENGTH for x in vals):  # NaN fails too
                raise InputError(
                    f"WorldConfig.{f.name}: expected finite numbers in [-{_MAX_LENGTH:g}, "
                    f"{_MAX_LENGTH:g}], got {v!r}"
                )
        for name, top in (("n_obstacles", MAX_OBSTACLES), ("n_elevated", MAX_OBSTACLES),
                          ("max_tries", 10**6)):  # fmt: skip
            v = getattr(self, name)
            if not (_is_number(v) and isinstance(v, (int, np.integer))) or not 0 <= v <= top:
                raise InputError(
                    f"WorldConfig.{name}: expected an integer in [0, {top}], got {v!r}"
                )
        if self.n_obstacles + self.n_elevated > MAX_OBSTACLES:
            raise InputError(
                f"WorldConfig.n_obstacles: expected n_obstacles + n_elevated <= {MAX_OBSTACLES}, "
                f"got {self.n_obstacles} + {self.n_elevated}"
            )
        if not 0 < self.r_min <= self.r_max:
            raise InputError(
                f"WorldConfig.r_min: expected 0 < r_min <= r_max={self.r_max}, got {self.r_min!r}"
            )
        if not 0 < self.h_min <= self.h_max:
            raise InputError(
                f"WorldConfig.h_min: expected 0 < h_min <= h_max={self.h_max}, got {self.h_min!r}"
            )
        for name in ("field_size", "altitude"):
            if getattr(self, name) <= 0:
                raise InputError(f"WorldConfig.{name}: expected > 0, got {getattr(self, name)!r}")
        if self.field_size > MAX_FIELD:  # the placement's fallback grid grows with its square
            raise InputError(
                f"WorldConfig.field_size: expected at most {MAX_FIELD:g} m, got {self.field_size!r}"
            )
        if not -self.r_min <= self.min_gap:
            raise InputError(
                f"WorldConfig.min_gap: expected >= -r_min={-self.r_min} (overlaps shallower "
                f"than the smallest radius), got {self.min_gap!r}"
            )
        for name in ("cluster", "tall_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InputError(
                    f"WorldConfig.{name}: expected a share in [0, 1], got {getattr(self, name)!r}"
                )
        for name in ("keep_out", "uav_ahead", "margin"):
            if getattr(self, name) < 0:
                raise InputError(f"WorldConfig.{name}: expected >= 0, got {getattr(self, name)!r}")
        for name in ("elevated_base", "elevated_height", "tall_height"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise InputError(f"WorldConfig.{name}: expected 0 < low <= high, got {(lo, hi)!r}")
        (sx, sy), (gx, gy) = self.start_v, self.goal_v
        length = max(math.hypot(gx - sx, gy - sy), 1e-12)
        su = (sx + self.uav_ahead * (gx - sx) / length, sy + self.uav_ahead * (gy - sy) / length)
        box = _box(self)
        if not (box[0] <= su[0] <= box[1] and box[2] <= su[1] <= box[3]):
            raise InputError(
                f"WorldConfig.uav_ahead: the UAV would start at {list(su)}, outside the workspace "
                f"{box[:4]}; expected at most the mission length plus the margin, got "
                f"{self.uav_ahead!r}"
            )


PRESETS: dict[str, WorldConfig | CanyonConfig] = {
    "sparse": WorldConfig(n_obstacles=30),
    "dense": WorldConfig(n_obstacles=45),
    # touching and overlapping cylinders: half of them set against another, up to 2 m deep
    "clutter": WorldConfig(n_obstacles=45, min_gap=-2.0, cluster=0.5),
    # a 1 km city (spec §7.11): 3 000 towers 10-50 m tall, one in ten 50-80 m, streets >= 5 m
    "city": WorldConfig(
        n_obstacles=3000,
        r_min=2.5,
        r_max=7.0,
        h_min=10.0,
        h_max=50.0,
        field_size=1000.0,
        min_gap=5.0,
        goal_v=(1000.0, 1000.0),
        tall_share=0.1,
        tall_height=(50.0, 80.0),
    ),
    # a serpentine street between walls of 40-90 m towers under a 30 m ceiling (issue 19)
    "canyon": CanyonConfig(),
}


def _check_obstacles(obs: Cylinders, z_max: float) -> None:
    """Each cylinder at least :data:`MIN_SIZE` wide and tall, standing on the ground (base
    z >= 0, none buried) and based below the workspace's top ``z_max``."""
    z = obs.centers[:, 2] if len(obs) else np.zeros(0)
    for name, bad, expected in (
        ("radius", obs.radii < MIN_SIZE, f"at least {MIN_SIZE:g} m (MIN_SIZE)"),
        ("height", obs.heights < MIN_SIZE, f"at least {MIN_SIZE:g} m (MIN_SIZE)"),
        ("center", z < 0.0, "a base at z >= 0 (on the ground or above it, not buried)"),
        ("center", z >= z_max, f"a base below the workspace's top z = {z_max:g}"),
    ):
        if bad.any():
            i = int(np.argmax(bad))
            got = {"radius": obs.radii[i], "height": obs.heights[i]}.get(name, obs.centers[i])
            got = got.tolist() if name == "center" else float(got)
            raise InputError(f"World.obstacles[{i}].{name}: expected {expected}, got {got!r}")


def _check_text(text: str, name: str) -> None:
    """Refuse text that cannot be written (a lone surrogate, from a JSON escape like \\ud800)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as e:
        raise InputError(
            f"{name}: expected text, got a lone surrogate {text[e.start]!r} at position "
            f"{e.start} of {text!r}"
        ) from None


def _surrogate_field(data) -> str | None:
    """The path (``meta.note``, ``obstacles[2]``) of the first text in JSON ``data`` holding a
    lone surrogate, keys included; None when there is none."""
    todo = [("", data)]
    while todo:
        where, v = todo.pop()
        if isinstance(v, str):
            try:
                v.encode("utf-8")
            except UnicodeEncodeError:
                return where or "(the document)"
        elif isinstance(v, dict):
            for k, x in v.items():
                todo.append((where, k))
                todo.append((f"{where}.{k}" if where else str(k), x))
        elif isinstance(v, list):
            todo.extend((f"{where}[{i}]", x) for i, x in enumerate(v))
    return None


def _unknown(obj: dict, known, where: str) -> None:
    extra = [k for k in obj if k not in known]
    if extra:
        raise InputError(f"{where}: unknown field {extra[0]!r}; expected only {', '.join(known)}")


def _vec3(value, name: str) -> np.ndarray:
    """Three numbers (a list, tuple or array; not strings or bools) as a read-only (3,) array."""
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise InputError(f"{name}: expected 3 numbers, got {value!r}")
    a = np.array([_number(x, name) for x in value], dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Motion:
    """How obstacle ``index`` changes during an episode: absent before ``appear`` seconds (a
    sudden occluder), and its centre patrolling back and forth between where it stands and
    ``to`` (x, y) at ``speed`` m/s (a moving obstacle). ``between``: where it appears is decided
    during the run, midway between the vehicles (:class:`mjlos.core.scenarios.Scene` resolves it and
    records the place, so the finished episode's world says where it was).
    """

    index: int
    appear: float = 0.0  # [s]
    to: tuple[float, float] | None = None  # [m]
    speed: float = 0.0  # [m/s]
    between: bool = False  # placed, when it appears, midway between the two vehicles

    def __post_init__(self) -> None:
        if isinstance(self.index, bool) or not isinstance(self.index, int) or self.index < 0:
            raise InputError(f"Motion.index: expected an integer >= 0, got {self.index!r}")
        for name in ("appear", "speed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < 1e6:
                raise InputError(f"Motion.{name}: expected a number in [0, 1e6), got {v!r}")
        if not isinstance(self.between, bool):
            raise InputError(f"Motion.between: expected true or false, got {self.between!r}")
        if self.to is not None:
            to = tuple(self.to)
            if len(to) != 2:
                raise InputError(f"Motion.to: expected 2 finite numbers or null, got {self.to!r}")
            object.__setattr__(self, "to", tuple(_number(x, "Motion.to") for x in to))

    def centre(self, c0: np.ndarray, t: float) -> np.ndarray:
        """The centre ``(x, y)`` at time ``t`` of a cylinder that starts at ``c0``: a triangle
        wave between ``c0`` and ``to``."""
        if self.to is None or self.speed == 0.0:
            return c0[:2]
        d = np.array(self.to) - c0[:2]
        span = float(np.hypot(*d))
        if span == 0.0:
            return c0[:2]
        s = (self.speed * t) % (2.0 * span)
        return c0[:2] + min(s, 2.0 * span - s) / span * d


@dataclass(frozen=True, eq=False)
class World:
    """One scenario: obstacles, starts and goals (m), and the workspace box ``bounds``.

    ``bounds = (x_min, x_max, y_min, y_max, z_min, z_max)``. The UGV's z is 0. ``motions``
    make some obstacles appear or move (:class:`Motion`); :meth:`obstacles_at` gives the set
    present at a time.
    """

    obstacles: Cylinders
    start_u: np.ndarray
    start_v: np.ndarray
    goal_u: np.ndarray
    goal_v: np.ndarray
    bounds: tuple[float, float, float, float, float, float]
    preset: str = "custom"
    seed: int | None = None
    meta: dict = field(default_factory=dict)
    motions: tuple[Motion, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.obstacles, Cylinders):
            raise InputError(
                f"World.obstacles: expected Cylinders, got {type(self.obstacles).__name__}"
            )
        motions = tuple(self.motions)
        seen = set()
        for m in motions:
            if not isinstance(m, Motion):
                raise InputError(f"World.motions: expected Motion values, got {m!r}")
            if m.index >= len(self.obstacles) or m.index in seen:
                raise InputError(
                    f"World.motions: index {m.index} is not one of the {len(self.obstacles)} "
                    "obstacles, or appears twice"
                )
            seen.add(m.index)
        object.__setattr__(self, "motions", motions)
        for name in ("start_u", "start_v", "goal_u", "goal_v"):
            object.__setattr__(self, name, _vec3(getattr(self, name), f"World.{name}"))
        raw = self.bounds
        if not isinstance(raw, (list, tuple, np.ndarray)) or len(raw) != 6:
            raise InputError(
                f"World.bounds: expected (x_min, x_max, y_min, y_max, z_min, z_max), got {raw!r}"
            )
        b = tuple(_number(x, "World.bounds") for x in raw)
        if not (b[0] < b[1] and b[2] < b[3] and b[4] < b[5]):
            raise InputError(
                f"World.bounds: expected (x_min, x_max, y_min, y_max, z_min, z_max) increasing, got {self.bounds!r}"
            )
        object.__setattr__(self, "bounds", b)
        for name in ("start_v", "goal_v"):
            if getattr(self, name)[2] != 0.0:
                raise InputError(
                    f"World.{name}: the rover lives on z = 0, got z = {getattr(self, name)[2]}"
                )
        for u, v in (("start_u", "start_v"), ("goal_u", "goal_v")):
            a, c = getattr(self, u), getattr(self, v)
            if not float(np.linalg.norm(a - c)) >= MIN_SEPARATION:
                raise InputError(
                    f"World.{u}, World.{v}: the UAV and the rover cannot be at the same point "
                    f"(expected at least {MIN_SEPARATION:g} m apart), got {u} = {a.tolist()} and "
                    f"{v} = {c.tolist()}"
                )
        _check_obstacles(self.obstacles, b[5])
        if not isinstance(self.preset, str):
            raise InputError(f"World.preset: expected a string, got {self.preset!r}")
        _check_text(self.preset, "World.preset")
        if self.seed is not None:
            object.__setattr__(self, "seed", checks.world_seed(self.seed, "World.seed"))

    def validate(
        self,
        buffer: float = 0.0,
        radius_u: float = 0.0,
        radius_v: float = 0.0,
        height_v: float = 0.0,
    ) -> World:
        """Raise :class:`InputError` if a start or goal lies outside the box, or if a vehicle
        there (the UAV a ball of ``radius_u``, the rover an upright cylinder of ``radius_v`` and
        ``height_v``) would be closer than ``buffer`` to an obstacle."""
        lo = np.array(self.bounds[0::2])
        hi = np.array(self.bounds[1::2])
        for name in ("start_u", "start_v", "goal_u", "goal_v"):
            p = getattr(self, name)
            if np.any(p < lo) or np.any(p > hi):
                raise InputError(
                    f"World.{name}: {p.tolist()} lies outside the workspace bounds {self.bounds}"
                )
            rover = name.endswith("_v")
            margin = buffer + (radius_v if rover else radius_u)
            check_outside(f"World.{name}", p, self.obstacles, margin, rover, height_v + buffer)
        return self

    # --- obstacles over time ---------------------------------------------------------------
    @property
    def dynamic(self) -> bool:
        """Do some obstacles appear or move?"""
        return bool(self.motions)

    def obstacle_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(centers (N, 3), present (N,))`` of every obstacle at time ``t`` [s]."""
        obs = self.obstacles
        centers = obs.centers.copy()
        present = np.ones(len(obs), dtype=bool)
        for m in self.motions:
            present[m.index] = t >= m.appear
            centers[m.index, :2] = m.centre(obs.centers[m.index], max(t - m.appear, 0.0))
        return centers, present

    def obstacles_at(self, t: float) -> Cylinders:
        """The obstacles present at time ``t`` [s], where they are then (the static set itself
        when nothing moves)."""
        if not self.motions:
            return self.obstacles
        centers, keep = self.obstacle_state(t)
        obs = self.obstacles
        return Cylinders(centers[keep], obs.radii[keep], obs.heights[keep])

    # --- JSON -----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "preset": self.preset,
            "seed": self.seed,
            "bounds": list(self.bounds),
            "start_u": self.start_u.tolist(),
            "start_v": self.start_v.tolist(),
            "goal_u": self.goal_u.tolist(),
            "goal_v": self.goal_v.tolist(),
            "obstacles": [
                {"center": c.tolist(), "radius": float(r), "height": float(h)}
                for c, r, h in zip(
                    self.obstacles.centers, self.obstacles.radii, self.obstacles.heights
                )
            ],
            "meta": self.meta,
            **({"motions": [asdict(m) for m in self.motions]} if self.motions else {}),
        }

    @classmethod
    def from_dict(cls, data: dict, source: str = "scenario") -> World:
        """Build from :meth:`to_dict` output; every missing, unknown or mistyped field is
        named."""
        if not isinstance(data, dict):
            raise InputError(f"{source}: expected a JSON object, got {type(data).__name__}")
        _unknown(data, FILE_FIELDS, source)
        bad = _surrogate_field(data)
        if bad is not None:
            raise InputError(
                f"{source}: field {bad!r} holds a lone surrogate (a \\ud800-style escape that "
                "is no character); expected text"
            )
        if data.get("format", FORMAT) != FORMAT:
            raise InputError(
                f"{source}: field 'format' must be {FORMAT!r}, got {data.get('format')!r}"
            )
        for key in ("start_u", "start_v", "goal_u", "goal_v", "obstacles", "bounds"):
            if key not in data:
                raise InputError(f"{source}: missing field {key!r}")
        obs = data["obstacles"]
        if not isinstance(obs, list):
            raise InputError(
                f"{source}: field 'obstacles' must be a list, got {type(obs).__name__}"
            )
        if len(obs) > MAX_OBSTACLES:
            raise InputError(
                f"{source}: field 'obstacles': expected at most {MAX_OBSTACLES}, got {len(obs)}"
            )
        centers, radii, heights = [], [], []
        for i, o in enumerate(obs):
            if not isinstance(o, dict):
                raise InputError(f"{source}: obstacles[{i}] must be an object, got {o!r}")
            for key in OBSTACLE_FIELDS:
                if key not in o:
                    raise InputError(f"{source}: obstacles[{i}] is missing field {key!r}")
            _unknown(o, OBSTACLE_FIELDS, f"{source}: obstacles[{i}]")
            centers.append(_vec3(o["center"], f"{source}: obstacles[{i}].center"))
            for key, out in (("radius", radii), ("height", heights)):
                v = o[key]
                if not _is_number(v):
                    raise InputError(f"{source}: obstacles[{i}].{key} must be a number, got {v!r}")
                out.append(_number(v, f"{source}: obstacles[{i}].{key}"))
        try:
            cyl = Cylinders(np.array(centers).reshape(-1, 3), np.array(radii), np.array(heights))
        except ValueError as e:
            raise InputError(f"{source}: {e}") from None
        bounds = data["bounds"]
        if not isinstance(bounds, list) or len(bounds) != 6:
            raise InputError(f"{source}: field 'bounds' must be 6 numbers, got {bounds!r}")
        seed = data.get("seed")
        try:
            seed = None if seed is None else checks.world_seed(seed)
        except InputError:
            raise InputError(
                f"{source}: field 'seed' must be an integer in [0, {checks.MAX_SEED}] or null, "
                f"got {data.get('seed')!r}"
            ) from None
        preset, meta = data.get("preset", "custom"), data.get("meta", {})
        if not isinstance(preset, str):
            raise InputError(f"{source}: field 'preset' must be a string, got {preset!r}")
        if not isinstance(meta, dict):
            raise InputError(f"{source}: field 'meta' must be an object, got {meta!r}")
        motions = data.get("motions", [])
        if not isinstance(motions, list) or not all(isinstance(m, dict) for m in motions):
            raise InputError(
                f"{source}: field 'motions' must be a list of objects, got {motions!r}"
            )
        names = tuple(f.name for f in fields(Motion))
        for i, m in enumerate(motions):
            _unknown(m, names, f"{source}: motions[{i}]")
        try:
            motions = tuple(Motion(**m) for m in motions)
        except TypeError as e:
            raise InputError(f"{source}: motions: {e}") from None
        try:
            return cls(
                obstacles=cyl,
                motions=motions,
                start_u=data["start_u"],
                start_v=data["start_v"],
                goal_u=data["goal_u"],
                goal_v=data["goal_v"],
                bounds=tuple(bounds),
                preset=preset,
                seed=seed,
                meta=dict(meta),
            )
        except (ValueError, TypeError) as e:
            raise InputError(f"{source}: {e}") from None

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the scenario atomically (temporary file, then rename)."""
        return atomic_write_text(path, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike) -> World:
        """Read a scenario file (a regular file of UTF-8 JSON, at most
        :data:`MAX_SCENARIO_BYTES`, each key once); every problem is an :class:`InputError`
        naming the file and the field. Anything but a regular file (a FIFO, a device, a
        directory) is refused before it is opened."""
        path = Path(path)
        try:
            mode = os.stat(path).st_mode  # before opening: opening a FIFO blocks until a writer
            if not stat.S_ISREG(mode):
                kind = next((k for test, k in _FILE_KINDS if test(mode)), "not a regular file")
                raise InputError(
                    f"{path}: expected a scenario file (a regular file of at most "
                    f"{MAX_SCENARIO_BYTES // 2**20} MiB), got {kind}"
                )
            with path.open("rb") as fh:
                raw = fh.read(MAX_SCENARIO_BYTES + 1)
        except OSError as e:
            raise InputError(f"{path}: cannot read scenario ({e.strerror or e})") from None
        if len(raw) > MAX_SCENARIO_BYTES:
            raise InputError(
                f"{path}: a scenario file holds at most {MAX_SCENARIO_BYTES // 2**20} MiB; "
                "this one is larger (is it a scenario?)"
            )
        try:
            data = json.loads(
                raw.decode("utf-8"),
                object_pairs_hook=functools.partial(_object, str(path)),
                parse_int=functools.partial(_integer, str(path)),
            )
        except UnicodeDecodeError as e:
            raise InputError(f"{path}: not UTF-8 text (byte {e.start})") from None
        except json.JSONDecodeError as e:
            raise InputError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None
        except RecursionError:
            raise InputError(f"{path}: not a scenario (JSON nested too deeply)") from None
        return cls.from_dict(data, source=str(path))


def _object(source: str, pairs: list) -> dict:
    """A JSON object of a scenario file: each key once."""
    out = {}
    for k, v in pairs:
        if k in out:
            raise InputError(
                f"{source}: key {k!r} appears twice in one object; expected each key once"
            )
        out[k] = v
    return out


def _integer(source: str, text: str) -> int:
    """A JSON integer of a scenario file: at most :data:`MAX_DIGITS` digits (or Python's ``int``
    limit where that is set lower: beyond it ``json`` raises a bare ValueError)."""
    limit = min(MAX_DIGITS, sys.get_int_max_str_digits() or MAX_DIGITS)
    digits = len(text.lstrip("-"))
    if digits > limit:
        raise InputError(
            f"{source}: an integer of {digits} digits; expected numbers of at most {limit} digits"
        )
    return int(text)


def _mission(cfg: WorldConfig):
    sv = np.array([cfg.start_v[0], cfg.start_v[1], 0.0])
    gv = np.array([cfg.goal_v[0], cfg.goal_v[1], 0.0])
    heading = gv - sv
    heading /= max(np.linalg.norm(heading), 1e-12)
    su = sv + cfg.uav_ahead * heading + [0.0, 0.0, cfg.altitude]
    gu = gv + [0.0, 0.0, cfg.altitude]
    return su, sv, gu, gv


def _cells(cfg: WorldConfig) -> tuple[float, int]:
    """The bucket grid of :func:`_place_all`: a cell wider than any centre distance a placement
    can need (two radii and the gap), and the number of cells along a side of the field."""
    cell = 2.0 * cfg.r_max + max(cfg.min_gap, 0.0) + 1.0
    return cell, int(cfg.field_size // cell) + 1


@njit
def _first_free(c, r, keep, keep_need2, reach, xy, rad, head, nxt, cell, nx, side) -> int:
    """The index of the first of the candidate centres ``c (K, 2)`` for a cylinder of radius
    ``r`` that keeps ``keep_need2`` (squared) from the starts and goals ``keep`` and ``min_gap``
    from every placed cylinder (``xy``, ``rad``, bucketed as lists from ``head`` through
    ``nxt``), and lies in ``[0, side]²`` (``side`` < 0: anywhere); −1 if none does.

    A placed cylinder ``j`` needs the centre distance ``max(rad_j + reach, 0)`` (``reach = r +
    min_gap``); one outside the 3 × 3 cells around the candidate is farther than a cell, so more
    than any it needs."""
    for k in range(c.shape[0]):
        x, y = c[k, 0], c[k, 1]
        if side >= 0.0 and not (0.0 <= x <= side and 0.0 <= y <= side):
            continue
        ok = True
        for q in range(keep.shape[0]):
            dx, dy = x - keep[q, 0], y - keep[q, 1]
            if not dx * dx + dy * dy >= keep_need2:
                ok = False
        b = _bucket(x, y, cell, nx)
        bx, by = b % nx, b // nx
        for iy in range(max(by - 1, 0), min(by + 2, nx)):
            for ix in range(max(bx - 1, 0), min(bx + 2, nx)):
                j = head[iy * nx + ix]
                while ok and j >= 0:
                    need = max(rad[j] + reach, 0.0)
                    dx, dy = x - xy[j, 0], y - xy[j, 1]
                    if not dx * dx + dy * dy >= need * need:
                        ok = False
                    j = nxt[j]
        if ok:
            return k
    return -1


@njit
def _place_all(rng, radii, order, keep, keep_need2, cfg_numbers, grid, cell, nx, set_limit):
    """Centres ``(n, 2)`` of the cylinders of ``radii``, placed one by one in ``order``, each
    from the seeded stream ``rng``; the number placed (< n where one found no room at the grid's
    resolution) and the number of times the grid fallback was taken.

    A cylinder of radius ``r`` (``keep_need2`` its squared least centre distance from the starts
    and goals ``keep``): with probability ``cluster`` the first free one of 64 spots against
    placed cylinders; else the first free one of up to ``max_tries`` uniform draws (drawn 64 at
    a time), else a uniform pick among the free nodes of the ``grid`` (:data:`_GRID`) over the
    field, from the same stream. The placed cylinders are bucketed by cells of side ``cell``
    (``nx`` a side), so a candidate is checked against its own and the eight neighbouring cells
    only: O(N) in all, and the same decisions as the check against every placed cylinder
    (:func:`_first_free`). ``cfg_numbers`` = (side, keep_out, min_gap, cluster, max_tries).

    The first fallback lists the nodes that any radius still to be placed may find free, with
    their clearances (at most ``set_limit`` of them; else each fallback sweeps the whole grid);
    each cylinder placed after it lowers the clearances near it, and each fallback counts and
    picks from the list. Both give the same free nodes (:mod:`mjlos.core.free_nodes`).
    """
    side, keep_out, min_gap, cluster, max_tries = cfg_numbers
    n = radii.shape[0]
    out = np.zeros((n, 2))
    xy, rad = np.zeros((n, 2)), np.zeros(n)  # in placement order
    head = np.full(nx * nx, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    fallbacks = 0
    listing, cap, floor, per_m = 0, 0.0, 0.0, _per_m(grid)  # listing 0: not yet, 1: on, 2: off
    s_ix, s_t = np.empty(0, np.int32), np.empty(0)
    row_ptr, s_free = np.zeros(1, np.int64), np.empty(0, np.uint8)
    for count in range(n):
        i = order[count]
        r = radii[i]
        reach = r + min_gap
        k, c = -1, np.empty((64, 2))
        if cluster > 0.0 and count > 0 and rng.random() < cluster:
            # against a placed cylinder: edge gap uniform in [min_gap, 0] (touching or overlapping)
            j = rng.integers(0, count, 64)
            theta = rng.random(64) * (2.0 * np.pi)
            gap = min_gap * rng.random(64) if min_gap < 0 else np.full(64, min_gap)
            for q in range(64):
                dist = rad[j[q]] + r + gap[q] + 1e-9  # (no rounding below the minimum gap)
                c[q, 0] = xy[j[q], 0] + dist * np.cos(theta[q])
                c[q, 1] = xy[j[q], 1] + dist * np.sin(theta[q])
            k = _first_free(c, r, keep, keep_need2[i], reach, xy, rad, head, nxt, cell, nx, side)
        for _ in range(max(1, int(max_tries) // 64) if k < 0 else 0):
            c = rng.random((64, 2)) * side
            k = _first_free(c, r, keep, keep_need2[i], reach, xy, rad, head, nxt, cell, nx, -1.0)
            if k >= 0:
                break
        if k >= 0:
            x, y = c[k, 0], c[k, 1]
        else:
            fallbacks += 1
            if listing == 0:  # the radii still to be placed lie in [floor, r]
                floor, cap = radii[order[count:]].min(), r + _SET_MARGIN
                ok, s_ix, s_t, row_ptr = _set_build(grid, keep, keep_out, xy, rad, count,
                                                          floor, cap, min_gap, set_limit)  # fmt: skip
                listing, s_free = 1 if ok else 2, np.empty(len(s_t), np.uint8)
        if k < 0 and listing == 1:
            n_free = _set_classify(grid, s_ix, s_t, s_free, row_ptr, r, floor, keep,
                                           keep_out, xy, rad, head, nxt, cell, nx, min_gap)  # fmt: skip
            if n_free == 0:
                return out, count, fallbacks
            q, iy = _set_pick(s_free, row_ptr, rng.integers(0, n_free))
            x, y = grid[s_ix[q]], grid[iy]
        elif k < 0:
            centre = np.concatenate((keep, xy[:count]))
            need = np.empty(centre.shape[0])
            need[: keep.shape[0]] = r + keep_out
            for q in range(count):
                need[keep.shape[0] + q] = max(rad[q] + r + min_gap, 0.0)  # as (r_j + r) + gap
            free, span = _free_rows(grid, centre, need)
            n_free = free.sum()
            if n_free == 0:
                return out, count, fallbacks
            ix, iy = _free_node(grid, centre, need, free, span, rng.integers(0, n_free))
            x, y = grid[ix], grid[iy]
        out[i, 0], out[i, 1] = x, y
        xy[count, 0], xy[count, 1], rad[count] = x, y, r
        b = _bucket(x, y, cell, nx)
        nxt[count], head[b] = head[b], count
        if listing == 1:
            _set_lower(grid, per_m, s_ix, s_t, row_ptr, x, y, r + min_gap, cap)
    return out, n, fallbacks


def _centres(rng, radii: np.ndarray, keep: np.ndarray, cfg: WorldConfig):
    """:func:`_place_all` for a world's ``radii``, largest first: the centres ``(n, 2)``, or None
    where one cylinder found no room, and the number of grid fallbacks taken."""
    cell, nx = _cells(cfg)
    order = np.argsort(-radii, kind="stable")
    keep_need2 = np.array([(r + cfg.keep_out) ** 2 for r in radii])  # as the scalar ** 2 rounds
    numbers = (float(cfg.field_size), float(cfg.keep_out), float(cfg.min_gap),
               float(cfg.cluster), float(cfg.max_tries))  # fmt: skip
    grid = np.arange(0.0, cfg.field_size + 1e-9, _GRID)
    xy, placed, fallbacks = _place_all(rng, radii, order, keep, keep_need2, numbers, grid, cell,
                                       nx, MAX_SET_NODES)  # fmt: skip
    return (xy if placed == len(radii) else None), fallbacks


def sample_world(preset: str | WorldConfig = "dense", seed: int = 0, **overrides) -> World:
    """Draw a world: radii and heights by eq. 51 from one seeded stream, placed largest first.

    ``overrides`` replace fields of the preset's :class:`WorldConfig` (the preset's name stays).
    Radii and heights are drawn first (so their distribution is exactly Table 3's uniform), then
    each cylinder's centre is drawn uniformly until it keeps ``min_gap`` from the others and
    ``keep_out`` from every start and goal, falling back to a uniform choice among the free
    nodes of a fine grid (:func:`_place_all`). If even that finds no room, the whole world is drawn
    again from the seed's next stream (``SeedSequence(seed).spawn``), deterministically; the
    attempt is recorded in ``world.meta["attempt"]``. Every seed of the presets gives a world.
    """
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise InputError(f"preset: expected one of {sorted(PRESETS)}, got {preset!r}")
        name, cfg = preset, PRESETS[preset]
    elif isinstance(preset, (WorldConfig, CanyonConfig)):
        name, cfg = "custom", preset
    else:
        raise InputError(f"preset: expected a preset name or a WorldConfig, got {preset!r}")
    if overrides:
        unknown = sorted(set(overrides) - {f.name for f in fields(cfg)})
        if unknown:
            raise InputError(
                f"sample_world: the {name} preset's {type(cfg).__name__} has no field "
                f"{unknown[0]!r} (a scenario kind or option it does not take)"
            )
        cfg = replace(cfg, **overrides)
    if isinstance(cfg, CanyonConfig):
        return sample_canyon(cfg, seed, name)
    seed = checks.world_seed(seed)
    su, sv, gu, gv = _mission(cfg)
    keep = np.array([su[:2], sv[:2], gu[:2], gv[:2]])
    n, ne = cfg.n_obstacles, cfg.n_elevated
    for attempt, stream in enumerate(np.random.SeedSequence(int(seed)).spawn(_ATTEMPTS)):  # noqa: B007
        rng = np.random.default_rng(stream)
        radii = cfg.r_min + (cfg.r_max - cfg.r_min) * rng.random(n + ne)  # eq. 51
        heights = cfg.h_min + (cfg.h_max - cfg.h_min) * rng.random(n)  # eq. 51
        e_base = rng.uniform(*cfg.elevated_base, ne)
        e_height = rng.uniform(*cfg.elevated_height, ne)
        bases = np.concatenate([np.zeros(n), e_base])
        heights = np.concatenate([heights, e_height])
        xy, _ = _centres(rng, radii, keep, cfg)
        if xy is not None:
            if cfg.tall_share > 0.0:  # drawn last: worlds without a tail keep their stream
                tall = np.flatnonzero(rng.random(n) < cfg.tall_share)
                heights[tall] = rng.uniform(*cfg.tall_height, len(tall))
            break
    else:
        raise InputError(
            f"sample_world: no room for {n + ne} cylinders of radius up to {cfg.r_max} m with "
            f"min_gap={cfg.min_gap} m in a {cfg.field_size} m field (seed {seed}, {_ATTEMPTS} "
            "attempts); lower n_obstacles or min_gap"
        )
    cyl = Cylinders(np.column_stack([xy, bases]), radii, heights)
    bounds = _box(cfg)
    meta = {"config": asdict(cfg), "attempt": attempt}
    return World(cyl, su, sv, gu, gv, bounds, preset=name, seed=int(seed), meta=meta)
