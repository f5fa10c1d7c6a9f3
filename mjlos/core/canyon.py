"""Canyon worlds: a serpentine street between walls of tall towers, where one link cannot hold.

The route runs along ``legs`` parallel streets joined by U-turns (a boustrophedon). Every street
is lined by walls of towers taller than the UAV's altitude ceiling, so a scout a lead ahead of
the rover round a U-turn is behind the wall between two streets: the direct link is cut over
the last lead of every street, and one relay at the U-turn sees both (issue 19; the bounds are
:mod:`mjlos.experiments.bounds`). Towers in a wall stand ``wall_gap`` apart, radii and heights
drawn uniformly from one seeded stream.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from mjlos import checks
from mjlos.core.geometry import Cylinders
from mjlos.errors import InputError

if TYPE_CHECKING:
    from mjlos.core.world import World

__all__ = ["CanyonConfig", "centerline", "sample_canyon"]

_NUDGE = 0.25  # m: how far along its wall a tower that does not fit moves on
_FILL_MIN = 0.3  # m: the least radius of the tower that closes a wall's last gap


@dataclass(frozen=True)
class CanyonConfig:
    """The serpentine canyon. Lengths in m."""

    legs: int = 6  # parallel streets, joined by U-turns
    leg_length: float = 40.0  # each street's length between the U-turns
    half_width: float = 5.0  # from a street's centreline to its walls' tower faces (at r_max)
    r_min: float = 2.0  # tower radii
    r_max: float = 3.5
    h_min: float = 40.0  # tower heights: all above the ceiling
    h_max: float = 90.0
    wall_gap: float = 0.5  # between neighbouring towers of a wall
    ceiling: float = 30.0  # the UAVs' altitude ceiling (airspace rules); the bounds respect it
    altitude: float = 20.0  # UAV start and goal altitude (the mission's)
    uav_ahead: float = 5.0  # UAV start ahead of the rover along the first street (the mission's)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type == "int":
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 50:
                    raise InputError(
                        f"CanyonConfig.{f.name}: expected an integer in [1, 50], got {v!r}"
                    )
            elif isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1e4:
                raise InputError(
                    f"CanyonConfig.{f.name}: expected a number in (0, 10000], got {v!r}"
                )
        if not self.r_min <= self.r_max:
            raise InputError(
                f"CanyonConfig.r_min: expected <= r_max={self.r_max}, got {self.r_min!r}"
            )
        if not self.ceiling < self.h_min <= self.h_max:
            raise InputError(
                f"CanyonConfig.h_min: expected ceiling={self.ceiling} < h_min <= h_max={self.h_max}, "
                f"got {self.h_min!r}"
            )
        if not self.altitude <= self.ceiling:
            raise InputError(
                f"CanyonConfig.altitude: expected <= ceiling={self.ceiling}, got {self.altitude!r}"
            )
        if not self.uav_ahead < self.leg_length:
            raise InputError(
                f"CanyonConfig.uav_ahead: expected < leg_length={self.leg_length}, got {self.uav_ahead!r}"
            )

    @property
    def pitch(self) -> float:
        """The distance between neighbouring streets' centrelines (a wall's axis halfway)."""
        return 2.0 * (self.half_width + self.r_max)


def centerline(cfg: CanyonConfig) -> np.ndarray:
    """The route's centreline ``(K, 2)``: along street 0 from (0, 0), round each U-turn through
    the middle of its bay, to the end of the last street."""
    p, L = cfg.pitch, cfg.leg_length
    pts = [(0.0, 0.0)]
    for k in range(cfg.legs):
        y = k * p
        if k % 2 == 0:
            end = L + 0.5 * p if k < cfg.legs - 1 else L
        else:
            end = -0.5 * p if k < cfg.legs - 1 else 0.0
        pts.append((end, y))
        if k < cfg.legs - 1:
            pts.append((end, y + p))
    return np.array(pts)


def _walls(cfg: CanyonConfig) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The walls' axes: the outer box and one wall between each pair of streets, open at the
    U-turn's end."""
    p, L, n = cfg.pitch, cfg.leg_length, cfg.legs
    x_lo, x_hi = -p, L + p
    y_lo, y_hi = -0.5 * p, (n - 0.5) * p
    walls = [((x_lo, y_lo), (x_hi, y_lo)), ((x_lo, y_hi), (x_hi, y_hi)),
             ((x_lo, y_lo), (x_lo, y_hi)), ((x_hi, y_lo), (x_hi, y_hi))]  # fmt: skip
    for k in range(n - 1):
        y = (k + 0.5) * p
        walls.append(((x_lo, y), (L, y)) if k % 2 == 0 else ((0.0, y), (x_hi, y)))
    return walls


class _Towers:
    def __init__(self) -> None:
        self.xy: list[tuple[float, float]] = []
        self.r: list[float] = []

    def fits(self, c: np.ndarray, r: float, gap: float) -> bool:
        if not self.r:
            return True
        d = np.hypot(*(np.array(self.xy) - c).T)
        return bool(np.all(d >= np.array(self.r) + r + gap - 1e-9))

    def add(self, c: np.ndarray, r: float) -> None:
        self.xy.append((float(c[0]), float(c[1])))
        self.r.append(float(r))


def _wall(a: np.ndarray, b: np.ndarray, cfg: CanyonConfig, rng, placed: _Towers) -> None:
    """The towers of the wall from ``a`` to ``b``: one at each end (moved along the wall until it
    fits where walls meet), drawn radii between them ``wall_gap`` apart, and the last gap closed
    by a tower sized to fit it (at least :data:`_FILL_MIN`), so that no opening is wider than
    ``wall_gap`` plus a nudge."""
    g = cfg.wall_gap
    length = float(np.hypot(*(b - a)))
    u = (b - a) / length

    def draw() -> float:
        return cfg.r_min + (cfg.r_max - cfg.r_min) * rng.random()

    def first_fit(s: float, r: float, step: float) -> float:
        while 0.0 <= s <= length and not placed.fits(a + s * u, r, g):
            s += step
        return s

    r, r_end = draw(), draw()
    s = first_fit(0.0, r, _NUDGE)
    s_end = first_fit(length, r_end, -_NUDGE)
    if not 0.0 <= s <= length:
        return
    placed.add(a + s * u, r)
    if not (0.0 <= s_end <= length and s_end >= s + r + r_end + g):
        return
    while True:
        nxt = draw()
        s_next = s + r + nxt + g
        if s_next + nxt + r_end + g <= s_end:
            s_next = first_fit(s_next, nxt, _NUDGE)
            if s_next + nxt + r_end + g <= s_end:
                placed.add(a + s_next * u, nxt)
                s, r = s_next, nxt
                continue
        fill = 0.5 * ((s_end - r_end) - (s + r) - 2.0 * g)
        if fill >= _FILL_MIN:
            c = a + (s + r + g + fill) * u
            if placed.fits(c, fill, g):
                placed.add(c, fill)
        break
    placed.add(a + s_end * u, r_end)


def sample_canyon(cfg: CanyonConfig, seed: int = 0, preset: str = "canyon") -> World:
    """The canyon world of ``seed``: the towers of every wall, placed along its axis one after
    another, ``wall_gap`` apart, closed at both ends (:func:`_wall`). ``world.meta`` holds the
    config (the ceiling, the street's half width) and the centreline."""
    from mjlos.core.world import World  # world.py dispatches here: import it late

    seed = checks.world_seed(seed)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    placed = _Towers()
    for a, b in _walls(cfg):
        _wall(np.array(a), np.array(b), cfg, rng, placed)
    xy, rad = np.array(placed.xy), np.array(placed.r)
    n = len(rad)
    heights = cfg.h_min + (cfg.h_max - cfg.h_min) * rng.random(n)
    obstacles = Cylinders(np.column_stack([xy, np.zeros(n)]), rad, heights)
    line = centerline(cfg)
    start_v = np.array([0.0, 0.0, 0.0])
    goal_v = np.array([line[-1, 0], line[-1, 1], 0.0])
    start_u = np.array([cfg.uav_ahead, 0.0, cfg.altitude])
    goal_u = goal_v + [0.0, 0.0, cfg.altitude]
    p = cfg.pitch
    bounds = (-p - 5.0, cfg.leg_length + p + 5.0, -p - 5.0, cfg.legs * p + 5.0, 0.0,
              2.0 * max(cfg.h_max, cfg.altitude))  # fmt: skip
    meta = {"config": asdict(cfg), "centerline": line.tolist()}
    return World(obstacles, start_u, start_v, goal_u, goal_v, bounds, preset=preset,
                 seed=int(seed), meta=meta)  # fmt: skip
